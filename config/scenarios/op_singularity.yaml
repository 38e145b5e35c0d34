description: "Operational-space inverse dynamics driven onto the workspace edge |y| = l3 (q3 = -pi/2, J_P singular): DLS keeps torques bounded"
figure: ""
robot: rpr
duration: 2.5
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {position: [0.45, 0.05, 0.55], q_hint: [0.0, 0.0, 0.0]}
reference:
  # y = l3 = 0.16 m is the edge of the workspace: still reachable (validation accepts it), but there
  # q3 = -pi/2 and the smallest singular value of J_P, l3 |cos q3|, is 0
  cartesian: {type: quintic, start: [0.45, 0.05, 0.55], goal: [0.45, 0.16, 0.55], t0: 0.2, duration: 1.0}
controller:
  scheme: op_inverse_dynamics
  params: {KP: 100.0, KD: 20.0, sigma_threshold: 0.08, damping_max: 0.04, singular_damping: 30.0}
metrics:
  settle_tolerance: 0.002
  steady_state_window: 0.5
  experiment: singularity
