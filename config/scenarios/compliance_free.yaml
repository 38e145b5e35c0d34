description: "Compliance control with both T_d in free space, below the same spring plane: no contact, so the error goes to zero"
figure: ""
robot: rpr
duration: 4.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
initial: {position: [0.45, 0.0, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  # both desired frames below the plane (z < 0.40): h_e^d = 0, so x~ -> 0 (section 5.1)
  cartesian: {type: setpoint_sequence, times: [0.0, 2.0], values: [[0.45, 0.0, 0.37], [0.45, 0.0, 0.385]]}
environment: {type: spring_plane, axis: z, side: -1, position: 0.40, stiffness: 1000.0}
controller:
  scheme: compliance
  params: {KP: 500.0, KD: 40.0}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 0.5
  experiment: compliance_equilibrium
  options: {times: [1.999, 4.0], window: 0.5}
