description: "Direct force control (PI) with an off-diagonal M_d (M_d[0][1] = M_d[1][0] = 0.5): the x motion drives y"
figure: ""
robot: rpr
duration: 2.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {position: [-0.44, 0.0, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  force: {type: setpoint, value: [-2.0, 0.0, 0.0]}   # N, h_e convention (the report's "N/m" is an erratum)
environment: {type: spring_damper, axis: x, side: 1, position: -0.46, stiffness: 1000.0, damping: [10.0, 10.0, 10.0]}
controller:
  scheme: force_control
  params: {variant: PI, Md: [1.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0], KP: 400.0, KD: 40.0, CF: 0.005, CI: 0.02,
           origin_mode: parameter, origin: [-0.46, 0.0, 0.35]}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: force_regulation
  options: {axis: 0}
