description: "sliding mode (Slotine-Li, boundary layer) on the report's trajectory of fig 3.5, the controller's link masses and inertias off by [0.6, 1.4, 1.5]"
robot: rpr
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# the reference and the start of config/scenarios/joint_inverse_dynamics_mismatch.yaml (figure 3.5):
# on the reference at t = 0, so all the error comes from the mismatch
initial: {q: [0.0, 0.0, 0.0], qd: [0.7539822368615503, 0.2827433388230814, 1.2566370614359172]}
reference:
  joint: {type: sum_of_sines, offset: [0.0, 0.0, 0.0], amplitude: [0.6, 0.15, 0.8], frequency_hz: [0.2, 0.3, 0.25]}
controller:
  scheme: sliding_mode          # the rpr_arm.laws entry point of this package (rpr-run --list-laws)
  params: {Lambda: [10, 10, 10], KD: [20, 20, 1], K: [5, 20, 0.3], phi: [0.05, 0.05, 0.2], mass_scale: [0.6, 1.4, 1.5]}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 5.0
