description: "inverse dynamics on the report's trajectory of fig 3.5 under the mismatch of sliding_mode_mismatch (link masses and inertias off by [0.6, 1.4, 1.5])"
robot: rpr
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.0, 0.0], qd: [0.7539822368615503, 0.2827433388230814, 1.2566370614359172]}
reference:
  joint: {type: sum_of_sines, offset: [0.0, 0.0, 0.0], amplitude: [0.6, 0.15, 0.8], frequency_hz: [0.2, 0.3, 0.25]}
controller:
  scheme: joint_inverse_dynamics
  params: {KP: [100, 100, 100], KD: [20, 20, 20], mass_scale: [0.6, 1.4, 1.5]}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 5.0
