description: "Joint PD + gravity compensation: a Latin-hypercube sample of joint 1's K_P and K_D (log-uniform), and the share of gain pairs whose joint 1 settles within 1 s"
scenario: joint_pd_gravity
sample: {method: latin_hypercube, runs: 40, seed: 3}
vary:
  controller.params.KP[0]: {range: [25.0, 400.0], log: true}
  controller.params.KD[0]: {range: [2.5, 80.0], log: true}
metrics:
  settling_time: experiment.joints.joint1.settling_time
  overshoot: experiment.joints.joint1.overshoot
criterion: {column: settling_time, max: 1.0, label: "settles within 1 s"}
