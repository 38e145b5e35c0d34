description: "Eq 3.1 without g(q) and without integral: the arm stops where K_P q~ = g(q) (Lyapunov claim)"
figure: ""
robot: rpr
duration: 5.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.0, 0.0], qd: [0.0, 0.0, 0.0]}
reference:
  joint: {type: setpoint, value: [0.4, 0.1, 0.3]}
controller:
  scheme: joint_pd_gravity
  # K_P2 = 500 N/m keeps the sag g2/K_P2 ~ 0.045 m well inside the prismatic stroke
  params: {KP: [100, 500, 5], KD: [20, 80, 0.5], gravity_compensation: false, integral: false,
           velocity_feedback: q_dot}
metrics:
  experiment: pd_steady_state
  options: {settle_fraction: 0.02}
  settle_tolerance: 0.002
  steady_state_window: 1.0
