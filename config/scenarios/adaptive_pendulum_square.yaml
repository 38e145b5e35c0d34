description: "Fig 3.8: adaptive control of the 1-DOF arm on a periodic square-wave acceleration (a = 4, T = 2 s)"
figure: "3.8"
robot: pendulum
duration: 20.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# the arm starts on the reference (q = 0, q̇ = -2)
initial: {q: [0.0], qd: [-2.0]}
reference:
  # q̇_d(0) = -a T / 4 makes the position periodic, within [-0.5, 0.5] rad
  joint: {type: square_wave_acceleration, q0: [0.0], qd0: [-2.0], amplitude: [4.0], period: [2.0]}
controller:
  scheme: adaptive
  robot: pendulum
  params: {Lambda: 5.0, KD: 20.0, gamma: 10.0, gamma_vector: [1.0, 2.0, 50.0], theta0: [1.0, 1.0, -9.81]}
metrics:
  experiment: adaptive
  options: {early: [0.0, 2.0], late: [18.0, 20.0], theta_error_at: [0.0, 5.0, 10.0, 15.0, 20.0]}
  settle_tolerance: 0.001
  steady_state_window: 2.0
