description: "Identification, closed loop: inverse dynamics on rpr_payload with the default sensor noise, a held-out trajectory; the controller's model is the model rpr-identify found (config/robots/rpr_payload_identified.yaml)"
robot: rpr_payload
duration: 8.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# on the reference at t = 0: q(0) = offset, q̇(0) = 2π A f
initial: {q: [0.3, -0.05, 0.2], qd: [0.7539822368615503, 0.18849555921538758, 2.199114857512855]}
sensors: {preset: default, seed: 2}
reference:
  # not the excitation: three sines of other frequencies, around another pose
  joint: {type: sum_of_sines, offset: [0.3, -0.05, 0.2], amplitude: [0.8, 0.12, 1.0], frequency_hz: [0.15, 0.25, 0.35]}
controller:
  scheme: joint_inverse_dynamics
  robot: rpr_payload_identified
  params: {KP: [10000, 10000, 10000], KD: [200, 200, 200]}
