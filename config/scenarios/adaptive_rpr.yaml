description: "Beyond the report: Slotine-Li adaptive control of the 3-DOF arm (33 parameters), estimates start 50% off, three sines"
figure: ""
robot: rpr
duration: 10.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# start on the reference (zero initial error), as adaptive_rpr_fixed
initial: {q: [0.0, 0.0, 0.0], qd: [0.7539822368615503, 0.2827433388230814, 1.2566370614359172]}
reference:
  joint: {type: sum_of_sines, offset: [0.0, 0.0, 0.0], amplitude: [0.6, 0.15, 0.8], frequency_hz: [0.2, 0.3, 0.25]}
controller:
  scheme: adaptive
  robot: rpr                 # the true θ of the diagnostics comes from this model: keep it the plant's
  # θ̂(0) = 0.5 θ: every inertial parameter half its true value (friction is zero on this arm)
  params: {Lambda: 5.0, KD: [10.0, 20.0, 0.5], gamma: 20.0, theta0_scale: 0.5}
metrics:
  experiment: adaptive
  options: {early: [0.0, 2.0], late: [8.0, 10.0], stride: 5, theta_error_at: [0.0, 2.0, 5.0, 10.0]}
  settle_tolerance: 0.001
  steady_state_window: 2.0
