description: "Joint PD + gravity compensation (eq 3.1) over joint 1's K_P and K_D: settling time and overshoot of the set-point step (figure 3.2, left)"
scenario: joint_pd_gravity
vary:
  controller.params.KP[0]: {values: [25.0, 50.0, 100.0, 200.0, 400.0]}
  controller.params.KD[0]: {values: [2.5, 5.0, 10.0, 20.0, 40.0, 80.0]}
metrics:
  settling_time: experiment.joints.joint1.settling_time
  overshoot: experiment.joints.joint1.overshoot
  final_error: experiment.joints.joint1.final_error
  settling_time_max: experiment.settling_time_max
figures:
  - {kind: heatmap, x: "controller.params.KP[0]", y: "controller.params.KD[0]", value: settling_time,
     title: "joint 1: settling time [s] into the 2 % band (NaN: not settled in 5 s)"}
  - {kind: heatmap, x: "controller.params.KP[0]", y: "controller.params.KD[0]", value: overshoot,
     title: "joint 1: overshoot (fraction of the 0.4 rad step)"}
