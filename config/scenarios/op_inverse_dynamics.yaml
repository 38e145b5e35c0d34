description: "Operational-space inverse dynamics tracking the section 4.2 circle (omega = t) from an offset start: error = the double integrator's"
figure: "4.4, 4.5"
robot: rpr
duration: 3.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# x_d(0) = (0.45, 0.08, 0.55); the arm starts with the error x_d(0) - x(0) = (0.03, -0.02, 0.04):
# x(0) = (0.42, 0.10, 0.51), q0 = [-0.0539, -0.0428, -0.6751]
initial: {position: [0.42, 0.10, 0.51], q_hint: [0.0, 0.0, 0.0]}
reference:
  # the report gives no centre, radius or plane: a circle tilted 45 deg about y, theta(t) = t^2 / 2
  cartesian: {type: section_4_2, center: [0.45, 0.0, 0.55], radius: 0.08, normal: [1.0, 0.0, 1.0]}
controller:
  scheme: op_inverse_dynamics
  params: {KP: 100.0, KD: 20.0}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: op_tracking_ode
  options: {ode_window: 1.5, transient: 2.0}
