description: "Inverse dynamics (eq 3.3) with a wrong model: the controller's B, C and g scaled (the map around figure 3.5, C_scale [1.1, 1.2, -1.2]); the error stays bounded, and is smallest where every scale is 1 (3e-4: the 1 kHz loop's sampled-data floor; it halves at dt 0.5 ms)"
scenario: joint_inverse_dynamics_mismatch
vary:
  controller.params.g_scale: {values: [0.9, 1.0, 1.1]}
  controller.params.B_scale: {values: [0.6, 0.8, 1.0, 1.2, 1.4]}
  controller.params.C_scale: {values: [-1.0, 0.0, 1.0, 2.0, 3.0]}
metrics:
  late_rms_norm: experiment.late_rms_norm
  late_rms_q1: experiment.late_rms[0]
  late_rms_q2: experiment.late_rms[1]
  late_rms_q3: experiment.late_rms[2]
  growth_q3: experiment.growth[2]
  saturated: experiment.saturated
figures:
  - {kind: heatmap, x: controller.params.C_scale, y: controller.params.B_scale, value: late_rms_norm,
     title: "|RMS q~| over 5-10 s [rad, m], one panel per g_scale: smallest at B = C = g = 1 (the sampled-data floor)"}
  - {kind: heatmap, x: controller.params.C_scale, y: controller.params.B_scale, value: growth_q3,
     title: "joint 3: RMS(5-10 s) / RMS(0-5 s): about 1, the error is bounded, not growing"}
