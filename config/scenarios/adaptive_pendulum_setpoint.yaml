description: "Adaptive control of the 1-DOF arm to a set point: the error vanishes, only G is identified (no persistent excitation)"
figure: ""
robot: pendulum
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0], qd: [0.0]}
reference:
  joint: {type: setpoint, value: [0.5]}
controller:
  scheme: adaptive
  robot: pendulum
  params: {Lambda: 5.0, KD: 20.0, gamma: 10.0, gamma_vector: [1.0, 1.0, 10.0], theta0: [1.0, 1.0, -9.81]}
metrics:
  experiment: adaptive
  options: {early: [0.0, 2.0], late: [7.0, 10.0]}
  settle_tolerance: 0.001
  steady_state_window: 3.0
