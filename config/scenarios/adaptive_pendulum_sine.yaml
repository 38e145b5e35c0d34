description: "Fig 3.7: Slotine-Li adaptive control (eq 3.4) of the 1-DOF arm, q_d = 0.5 sin(pi t); estimates settle off the true [I, F, G]"
figure: "3.7"
robot: pendulum
duration: 20.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0], qd: [0.0]}
reference:
  joint: {type: sum_of_sines, offset: [0.0], amplitude: [0.5], frequency_hz: [0.5]}
controller:
  scheme: adaptive
  robot: pendulum            # the true θ of the diagnostics (‖θ̂ − θ‖) comes from this model
  # true [I, F, G] = [3, 2, -3.924]; the report's initial estimate [1, 1, -9.81]
  params: {Lambda: 5.0, KD: 20.0, gamma: 10.0, gamma_vector: [1.0, 1.0, 10.0], theta0: [1.0, 1.0, -9.81]}
metrics:
  experiment: adaptive
  options: {early: [0.0, 5.0], late: [15.0, 20.0], theta_error_at: [0.0, 5.0, 10.0, 20.0]}
  settle_tolerance: 0.001
  steady_state_window: 5.0
