description: "Benchmark (make bench): joint inverse dynamics tracking q0 + A sin(2 pi f t) from q0 = [0, 0.15, 0], 1 kHz RK4, 10 s"
robot: rpr
duration: 10.0
mode: lockstep
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {q: [0.0, 0.15, 0.0], qd: [0.0, 0.0, 0.0]}
reference:
  # q_d(t) = q0 + A sin(2 pi f t), with analytic qd_d and qdd_d; q2 = 0.15 + 0.05 sin stays in [0.10, 0.20]
  joint: {type: sum_of_sines, offset: [0.0, 0.15, 0.0], amplitude: [0.5, 0.05, 0.5], frequency_hz: [0.5, 0.4, 0.3]}
# no contact, but the environment node runs (issue 8: plant, trajectory, controller, environment, recorder)
environment: {type: none, node: true}
controller:
  scheme: joint_inverse_dynamics
  params: {KP: 100, KD: 20}
