<?xml version='1.0' encoding='UTF-8'?>
<!-- rpr_arm: the arm's joint positions and references, the controller errors and the forces of a bag.
     PlotJuggler: File > Load data (the .mcap in runs/<name>/bag), then File > Load layout (this file).
     Curves a scenario does not have (task-space curves in a joint-space run, /contact_wrench in free
     space, x_t without admittance) are reported missing: choose to remove them. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="joints" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.250000;0.250000;0.250000;0.250000" count="4">
     <DockSplitter orientation="|" sizes="0.333333;0.333333;0.333333" count="3">
      <DockArea name="joint1 q and q_d">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/joint_states/joint1/position" color="#1f77b4"/>
        <curve name="/joint_reference/points[0]/positions[0]" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="joint2 q and q_d">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/joint_states/joint2/position" color="#1f77b4"/>
        <curve name="/joint_reference/points[0]/positions[1]" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="joint3 q and q_d">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/joint_states/joint3/position" color="#1f77b4"/>
        <curve name="/joint_reference/points[0]/positions[2]" color="#ff7f0e"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" sizes="0.333333;0.333333;0.333333" count="3">
      <DockArea name="joint1 error (joint laws)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/error_joint1/position" color="#1f77b4"/>
       </plot>
      </DockArea>
      <DockArea name="joint2 error (joint laws)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/error_joint2/position" color="#1f77b4"/>
       </plot>
      </DockArea>
      <DockArea name="joint3 error (joint laws)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/error_joint3/position" color="#1f77b4"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" sizes="0.333333;0.333333;0.333333" count="3">
      <DockArea name="joint1 effort: applied and commanded">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/joint_states/joint1/effort" color="#1f77b4"/>
        <curve name="/effort_command/joint1/effort" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="joint2 effort: applied and commanded">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/joint_states/joint2/effort" color="#1f77b4"/>
        <curve name="/effort_command/joint2/effort" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="joint3 effort: applied and commanded">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/joint_states/joint3/effort" color="#1f77b4"/>
        <curve name="/effort_command/joint3/effort" color="#ff7f0e"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" sizes="0.500000;0.500000" count="2">
      <DockArea name="h_e = /ee_wrench force (N, ee on env)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/ee_wrench/wrench/force/x" color="#1f77b4"/>
        <curve name="/ee_wrench/wrench/force/y" color="#ff7f0e"/>
        <curve name="/ee_wrench/wrench/force/z" color="#2ca02c"/>
       </plot>
      </DockArea>
      <DockArea name="/contact_wrench force (N, env on ee)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/contact_wrench/wrench/force/x" color="#1f77b4"/>
        <curve name="/contact_wrench/wrench/force/y" color="#ff7f0e"/>
        <curve name="/contact_wrench/wrench/force/z" color="#2ca02c"/>
       </plot>
      </DockArea>
     </DockSplitter>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="task space" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.250000;0.250000;0.250000;0.250000" count="4">
     <DockSplitter orientation="|" sizes="0.333333;0.333333;0.333333" count="3">
      <DockArea name="ee x and x_d (m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/ee_pose/pose/position/x" color="#1f77b4"/>
        <curve name="/cartesian_reference/points[0]/transforms[0]/translation/x" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="ee y and y_d (m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/ee_pose/pose/position/y" color="#1f77b4"/>
        <curve name="/cartesian_reference/points[0]/transforms[0]/translation/y" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="ee z and z_d (m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/ee_pose/pose/position/z" color="#1f77b4"/>
        <curve name="/cartesian_reference/points[0]/transforms[0]/translation/z" color="#ff7f0e"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" sizes="0.333333;0.333333;0.333333" count="3">
      <DockArea name="error_x (task-space laws, m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/error_x/position" color="#1f77b4"/>
       </plot>
      </DockArea>
      <DockArea name="error_y (task-space laws, m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/error_y/position" color="#1f77b4"/>
       </plot>
      </DockArea>
      <DockArea name="error_z (task-space laws, m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/error_z/position" color="#1f77b4"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" sizes="0.333333;0.333333;0.333333" count="3">
      <DockArea name="compliant frame x_t x (admittance, m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/x_t_x/position" color="#1f77b4"/>
        <curve name="/ee_pose/pose/position/x" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="compliant frame x_t y (admittance, m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/x_t_y/position" color="#1f77b4"/>
        <curve name="/ee_pose/pose/position/y" color="#ff7f0e"/>
       </plot>
      </DockArea>
      <DockArea name="compliant frame x_t z (admittance, m)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/controller/state/x_t_z/position" color="#1f77b4"/>
        <curve name="/ee_pose/pose/position/z" color="#ff7f0e"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" sizes="0.500000;0.500000" count="2">
      <DockArea name="h_e = /ee_wrench force (N, ee on env)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/ee_wrench/wrench/force/x" color="#1f77b4"/>
        <curve name="/ee_wrench/wrench/force/y" color="#ff7f0e"/>
        <curve name="/ee_wrench/wrench/force/z" color="#2ca02c"/>
       </plot>
      </DockArea>
      <DockArea name="/contact_wrench force (N, env on ee)">
       <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
        <range left="0.000000" right="1.000000" bottom="-1.000000" top="1.000000"/>
        <limitY/>
        <curve name="/contact_wrench/wrench/force/x" color="#1f77b4"/>
        <curve name="/contact_wrench/wrench/force/y" color="#ff7f0e"/>
        <curve name="/contact_wrench/wrench/force/z" color="#2ca02c"/>
       </plot>
      </DockArea>
     </DockSplitter>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <!-- - - - - - - - - - - - - - - -->
 <Plugins>
  <plugin ID="DataLoad MCAP"/>
 </Plugins>
 <!-- - - - - - - - - - - - - - - -->
 <previouslyLoaded_Datafiles/>
 <!-- - - - - - - - - - - - - - - -->
 <customMathEquations/>
 <snippets/>
</root>
