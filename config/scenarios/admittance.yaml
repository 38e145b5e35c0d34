description: "Admittance control: x_d a circle in the (y, z) plane 1 cm inside a spring wall with viscous friction; the arm tracks the compliant frame x_t"
figure: "5.11"
robot: rpr
duration: 4.0
physics: {dt: 0.001, substeps: 1, integrator: rk4}
# x_d(0) = (-0.47, 0.05, 0.35); the arm starts 2 cm off it on the free side (1 cm off the wall):
# q0 = [2.1006, -0.1648, -0.3178]
initial: {position: [-0.45, 0.05, 0.35], q_hint: [0.0, 0.0, 0.0]}
reference:
  # normal x: u = y, v = z, so theta turns from +y toward +z; 2 rad/s after a 1 s smooth ramp
  cartesian: {type: circle, center: [-0.47, 0.0, 0.35], radius: 0.05, normal: [1.0, 0.0, 0.0],
              angular_velocity: 2.0, ramp_time: 1.0}
environment:
  # section 5.4: a spring on x (the wall x < -0.46 m) and viscous friction on y and z
  type: spring_friction
  axis: x
  side: 1
  position: -0.46
  stiffness: 1000.0
  friction: 10.0
controller:
  scheme: admittance
  params: {Mt: 1.0, KDt: 60.0, KPt: 500.0, KP: 400.0, KD: 40.0}
metrics:
  settle_tolerance: 0.001
  steady_state_window: 1.0
  experiment: admittance
  options: {transient: 1.0}
