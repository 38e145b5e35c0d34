description: "Compliance control against a spring plane: T_d inside the plane, a deeper T_d at t = 5 s; force = K_P x~ = k_e delta"
figure: "5.3"
robot: rpr
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {position: [0.45, 0.0, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  # T_d 2 cm inside the plane, then (t = 5 s) 5 cm inside: forces in the ratio 5/2
  cartesian: {type: setpoint_sequence, times: [0.0, 5.0], values: [[0.45, 0.0, 0.42], [0.45, 0.0, 0.45]]}
environment:
  # DECISION: the plane is above the end effector (free space z < 0.40, side -1), so that the force the
  # environment applies on the end effector (/contact_wrench) is negative along z, as the report's
  # last panel of figure 5.3 ("the force the environment makes to counteract the end effector, that's
  # why it is negative"); h_e (/ee_wrench, the end effector on the environment) is then positive.
  type: spring_plane
  axis: z
  side: -1
  position: 0.40
  stiffness: 1000.0
controller:
  scheme: compliance
  params: {KP: 500.0, KD: 40.0}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: compliance_equilibrium
  options: {times: [4.999, 10.0], window: 0.5}
