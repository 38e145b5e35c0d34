description: "Fig 3.4: inverse dynamics (eq 3.2), perfect model, three sines; the error follows eq 3.3"
figure: "3.4"
robot: rpr
duration: 6.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# q(0) = q_d(0) - e0 with e0 = [0.1, 0.03, -0.1]; q̇(0) = q̇_d(0) = 2π A f (zero initial error rate)
initial: {q: [-0.1, -0.03, 0.1], qd: [0.7539822368615503, 0.2827433388230814, 1.2566370614359172]}
reference:
  # one sine per joint; the prismatic stays within ±0.15 m of its stroke [-0.25, 0.25] m
  joint: {type: sum_of_sines, offset: [0.0, 0.0, 0.0], amplitude: [0.6, 0.15, 0.8], frequency_hz: [0.2, 0.3, 0.25]}
controller:
  scheme: joint_inverse_dynamics
  # K_D = 2 sqrt(K_P): the error system (eq 3.3) is critically damped on every joint
  params: {KP: [100, 100, 100], KD: [20, 20, 20]}
metrics:
  experiment: inverse_dynamics_ode
  options: {late_after: 2.0}
  settle_tolerance: 0.001
  steady_state_window: 1.0
