description: "Fig 3.2 (right): PD without gravity compensation, integral action with anti-windup instead"
figure: "3.2 (right)"
robot: rpr
duration: 5.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.0, 0.0], qd: [0.0, 0.0, 0.0]}
reference:
  joint: {type: setpoint, value: [0.4, 0.1, 0.3]}
controller:
  scheme: joint_pd_gravity
  # the same K_P and K_D as joint_pd_gravity; K_I removes the gravity-induced error
  params: {KP: [100, 500, 5], KD: [20, 80, 0.5], KI: [200, 2000, 10], gravity_compensation: false,
           integral: true, integral_limit: 0.5, velocity_feedback: q_dot}
metrics:
  experiment: pd_steady_state
  options: {settle_fraction: 0.02}
  settle_tolerance: 0.002
  steady_state_window: 1.0
