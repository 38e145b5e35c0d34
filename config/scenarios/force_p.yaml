description: "Direct force control, P variant (section 5.2): push f_d = -2 N along x on a spring-damper wall, a steady-state force error C_F k_e f_d / (1 + C_F k_e)"
figure: "5.5b"
robot: rpr
duration: 3.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# 2 cm off the wall: q0 = [2.119, -0.1887, 0]
initial: {position: [-0.44, 0.0, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  # f_d in the h_e convention (what the end effector exerts on the wall): -2 N along x.
  # ERRATUM: the report writes the unit as N/m; a force is in N.
  force: {type: setpoint, value: [-2.0, 0.0, 0.0]}
environment:
  # ERRATUM: the report puts the spring on z but regulates the force along x; a force can only be
  # regulated along a direction in which the environment resists (the report's own argument, and
  # section 5.3 goes "back to" a spring on x), so the spring is on x: the wall x < -0.46 m.
  type: spring_damper
  axis: x
  side: 1
  position: -0.46
  stiffness: 1000.0
  damping: [10.0, 10.0, 10.0]
controller:
  scheme: force_control
  # x_f is measured from the undeformed surface (the report's x_f = C_F (f_d - f_e) from the base
  # origin would pull the arm toward a point outside its workspace)
  params: {variant: P, Md: 1.0, KP: 400.0, KD: 40.0, CF: 0.005, CI: 0.02,
           origin_mode: parameter, origin: [-0.46, 0.0, 0.35]}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: force_regulation
  options: {axis: 0}
