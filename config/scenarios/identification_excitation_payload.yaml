# Written by: rpr-identify design --robot rpr --plant-robot rpr_payload --sensors default
# A finite Fourier series per joint (5 harmonics of 0.1 Hz) whose coefficients minimise
# the condition number of the stacked base regressor within the limits: 4.255 (from 35.35 at the seeded start).
# The plant starts on the trajectory; rpr-identify leaves out the first --skip seconds (0.5).
description: "Identification: Swevers' Fourier-series excitation, tracked by inverse dynamics (2 periods of 10 s); the plant is rpr_payload, the controller's model rpr; sensors {preset: default, seed: 1}"
robot: rpr_payload
duration: 20.5
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [-0.5884578549, 0.163245929, -1.332517588], qd: [-2.092094579, -0.2479188255, -1.417247019]}
sensors: {preset: default, seed: 1}
reference:
  joint: {type: fourier_series, offset: [0, 0, 0], base_frequency_hz: 0.1,
          a: [[-1.176473793, 0.03357595875, -0.8686369158, -1.080766882, 1.000207053], [-0.04519198492, -0.1148216289, 0.06970425588, -0.02116062021, -0.1364488474], [0.1190502828, -1.781635524, -0.1233936938, -0.3200290394, 0.688760956]],
          b: [[0.172439722, 0.5821427227, 0.6239219798, -0.001673575582, -1.50663854], [-0.003807151088, -0.03595913674, -0.09535650628, -0.1903137056, -0.007098971675], [0.2350687445, 0.5804813292, 0.3845111964, 0.1119762429, 0.7788581212]]}
controller:
  scheme: joint_inverse_dynamics
  robot: rpr
  params: {KP: [400, 400, 400], KD: [40, 40, 40]}
