description: "Direct force control, P and PI (section 5.2), across the wall's stiffness k_e and the compliance C_F: the P loop's force against C_F k_e f_d / (1 + C_F k_e), the PI loop's error zero (the map around figure 5.5)"
scenario: force_p
set: {duration: 6.0}   # the PI loop within 1e-3 N of f_d at every point (4 s leaves 3e-3 N at k_e 250, C_F 0.01)
vary:
  controller.params.variant: {values: [P, PI]}
  environment.stiffness: {values: [250.0, 500.0, 1000.0, 2000.0]}
  controller.params.CF: {values: [0.001, 0.0025, 0.005, 0.01]}
metrics:
  force: experiment.final_force.x
  force_error: experiment.final_force_error.x
  predicted_force_p: experiment.predicted_force_p
  f_d: experiment.f_d.x
derived:
  # the P loop's static balance, f_e = C_F k_e f_d / (1 + C_F k_e) (section 5.2); for PI, f_d itself
  deviation_from_p_prediction: "force - predicted_force_p"
figures:
  - {kind: heatmap, x: environment.stiffness, y: controller.params.CF, value: force_error,
     title: "force error f_d - f_e [N]: P (left), f_d / (1 + C_F k_e); PI (right), zero"}
  - {kind: heatmap, x: environment.stiffness, y: controller.params.CF, value: deviation_from_p_prediction,
     only: {controller.params.variant: P}, title: "P: f_e - C_F k_e f_d / (1 + C_F k_e) [N] (the tests' tolerance: 1e-3 N)"}
  - {kind: line, x: controller.params.CF, value: force, prediction: predicted_force_p, band: 0.001, logx: true,
     only: {controller.params.variant: P}, title: "P: final force f_e [N] against C_F, one line per k_e; dashed: C_F k_e f_d / (1 + C_F k_e)"}
