description: "Fig 3.5: inverse dynamics with the controller's C(q, q̇) scaled by [1.1, 1.2, -1.2]: a persistent, bounded error"
figure: "3.5"
robot: rpr
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# start on the reference (zero initial error): all the error comes from the mismatch
initial: {q: [0.0, 0.0, 0.0], qd: [0.7539822368615503, 0.2827433388230814, 1.2566370614359172]}
reference:
  joint: {type: sum_of_sines, offset: [0.0, 0.0, 0.0], amplitude: [0.6, 0.15, 0.8], frequency_hz: [0.2, 0.3, 0.25]}
controller:
  scheme: joint_inverse_dynamics
  params: {KP: [100, 100, 100], KD: [20, 20, 20], C_scale: [1.1, 1.2, -1.2]}
metrics:
  experiment: mismatch_bounded
  options: {windows: [[0.0, 5.0], [5.0, 10.0]]}
  settle_tolerance: 0.001
  steady_state_window: 5.0
