description: "Fig 3.2 (left): PD + gravity compensation (eq 3.1), set-point regulation from the zero pose"
figure: "3.2 (left)"
robot: rpr
duration: 5.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.0, 0.0], qd: [0.0, 0.0, 0.0]}
reference:
  joint: {type: setpoint, value: [0.4, 0.1, 0.3]}
controller:
  scheme: joint_pd_gravity
  # K_D on joint 3 stays small: B33 = 5.2e-3 kg m^2, and K_D T / B33 must be well under 2 at 1 kHz
  params: {KP: [100, 500, 5], KD: [20, 80, 0.5], gravity_compensation: true, integral: false,
           velocity_feedback: q_dot}
metrics:
  experiment: pd_steady_state
  options: {settle_fraction: 0.02}
  settle_tolerance: 0.002
  steady_state_window: 1.0
