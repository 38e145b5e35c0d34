description: "Force/position control (PI) losing and regaining the contact: x_d retreats off the wall and comes back; no integral wind-up spike"
figure: ""
robot: rpr
duration: 4.5
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {position: [-0.44, 0.0, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  # the force loop pushes with f_d = -2 N the whole time; x_d (the parallel scheme's position
  # reference) steps 4 cm off the wall at t = 1.2 s, so that the contact is lost while the force error
  # is still -2 N (the case that winds an ungated integral up), and back at t = 2.2 s
  cartesian: {type: setpoint_sequence, times: [0.0, 1.2, 2.2],
              values: [[-0.48, 0.0, 0.35], [-0.42, 0.0, 0.35], [-0.48, 0.0, 0.35]]}
  force: {type: setpoint, value: [-2.0, 0.0, 0.0]}
environment: {type: spring_damper, axis: x, side: 1, position: -0.46, stiffness: 1000.0, damping: [10.0, 10.0, 10.0]}
controller:
  scheme: parallel_force_position
  # integral_gate: contact (the default): integrate only while a wrench is measured; out of contact
  # the integral may only unwind toward 0, so it neither winds up nor deadlocks after a bounce
  params: {variant: PI, Md: 1.0, KP: 400.0, KD: 40.0, CF: 0.005, CI: 0.02, integral_gate: contact}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: force_recontact
  options: {axis: 0, free: [1.2, 2.2]}
