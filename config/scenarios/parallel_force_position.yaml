description: "Parallel force/position control (PI): f_d = -2 N along x against a spring on x only, x_d 2 cm inside the wall and 5 cm off in y, z"
figure: "5.8, 5.9"
robot: rpr
duration: 3.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {position: [-0.44, 0.0, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  cartesian: {type: setpoint, value: [-0.48, 0.05, 0.40]}
  force: {type: setpoint, value: [-2.0, 0.0, 0.0]}    # N (the report's "N/m" is an erratum), h_e convention
environment:
  # section 5.3: "back to a spring on the X axis", so no interaction along y and z (no damping)
  type: spring_plane
  axis: x
  side: 1
  position: -0.46
  stiffness: 1000.0
controller:
  scheme: parallel_force_position
  params: {variant: PI, Md: 1.0, KP: 400.0, KD: 40.0, CF: 0.005, CI: 0.02, velocity_feedback: x_dot}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: parallel
  options: {axis: 0}
