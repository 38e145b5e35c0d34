description: "Operational-space PD + gravity compensation (eq 4.1): set-point regulation from an offset start, zero steady-state error"
figure: "4.2"
figure_note: "Why some axes converge slowly (the report's observation): with the same K_P, K_D on every axis, each direction of the operational-space inertia Λ(q) = (J B⁻¹ Jᵀ)⁻¹ is its own mass-spring-damper. Here Λ has eigenvalues 2.84 kg (mostly z), 1.24 kg (x) and 0.20 kg (y): the heavy directions decay like exp(−K_D t / 2Λ), so z settles last, then x; y is fast but carries part of the slow z mode."
robot: rpr
duration: 6.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# start (0.35, -0.05, 0.70): q0 = [0.0938, 0.0628, 0.3178], the branch within the joint limits nearest q = 0
initial: {position: [0.35, -0.05, 0.70], q_hint: [0.0, 0.0, 0.0]}
reference:
  cartesian: {type: setpoint, value: [0.45, 0.05, 0.55]}
controller:
  scheme: op_pd_gravity
  params: {KP: 50.0, KD: 10.0, gravity_compensation: true, velocity_feedback: x_dot}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: op_steady_state
  options: {tolerance: 0.001}
