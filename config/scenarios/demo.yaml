description: "Joint-space tracking demo: PD + gravity compensation following three sines (one per joint)"
robot: rpr
duration: 5.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.0, 0.0]}
reference:
  joint: {type: sum_of_sines, offset: [0.0, 0.05, 0.0], amplitude: [0.4, 0.05, 0.5], frequency_hz: [0.3, 0.25, 0.4]}
controller:
  scheme: joint_pd_gravity
  params: {KP: [400, 2000, 40], KD: [40, 120, 4], gravity_compensation: true, velocity_feedback: error_rate}
metrics: {settle_tolerance: 0.02, steady_state_window: 1.0}
