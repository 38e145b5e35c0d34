description: "Comparison for adaptive_rpr: fixed-parameter inverse dynamics with the same 50%-off model (mass_scale 0.5)"
figure: ""
robot: rpr
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.0, 0.0], qd: [0.7539822368615503, 0.2827433388230814, 1.2566370614359172]}
reference:
  joint: {type: sum_of_sines, offset: [0.0, 0.0, 0.0], amplitude: [0.6, 0.15, 0.8], frequency_hz: [0.2, 0.3, 0.25]}
controller:
  scheme: joint_inverse_dynamics
  # mass_scale 0.5 scales all 10 inertial parameters of every link by 0.5: the controller's θ is
  # 0.5 θ, adaptive_rpr's θ̂(0) (the same model because the arm has no friction)
  params: {KP: [100, 100, 100], KD: [20, 20, 20], mass_scale: [0.5, 0.5, 0.5]}
metrics:
  experiment: mismatch_bounded
  options: {windows: [[0.0, 2.0], [8.0, 10.0]]}
  settle_tolerance: 0.001
  steady_state_window: 2.0
