# The report's 3-DOF Revolute-Prismatic-Revolute arm (sections 1 and 2).
# Numbers may be written as expressions: 3/20, -pi/2, l1/2 (see rpr_sim.model.config.evaluate).
name: rpr
description: Revolute-Prismatic-Revolute arm of the report (DH table 1, eq 1.1)
gravity: [0, 0, -9.81]          # m/s^2, along -z of the base

lengths:                        # m
  l0: 3/20                      # base offset
  l1: 2/5                       # first revolute link
  l2: 3/10                      # prismatic bar
  l3: 4/25                      # last revolute link

# Standard DH: A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha). A joint variable q1..q3 appears in theta
# (revolute) or d (prismatic) with unit coefficient; rows without one are fixed.
# ERRATUM: the report prints theta = 0 on row 2-3. With it the arm is planar (y = 0 always) and
# eq 1.1 is not reproduced; theta = -pi/2 on that row reproduces eq 1.1 exactly (test_kinematics).
dh:
  - {frame: b-1,  a: 0,  alpha: pi/2,  d: l0,      theta: 0}
  - {frame: 1-2,  a: l1, alpha: -pi/2, d: 0,       theta: q1}
  - {frame: 2-3,  a: 0,  alpha: -pi/2, d: q2 + l2, theta: -pi/2}
  - {frame: 3-ee, a: l3, alpha: 0,     d: 0,       theta: q3 - pi/2}

# One entry per moving link, in joint order. The centre of mass is the middle of each link
# (the report's middle frames): halfway between a joint and the next one. The slider is a bar of
# length l2 that moves with q2 (d = q2 + l2), so its COM is l2/2 from its base end.
links:
  - name: link1
    mass: 2.0
    com: middle
    inertia: {shape: hollow_cylinder, outer_radius: 0.030, inner_radius: 0.025}
  - name: link2
    mass: 2.0
    com: middle
    inertia: {shape: bar, width: 0.040, height: 0.040}
  - name: link3
    mass: 0.6
    com: middle
    inertia: {shape: hollow_cylinder, outer_radius: 0.020, inner_radius: 0.016}

joints:
  names: [joint1, joint2, joint3]
  position_lower: [-pi, -0.25, -2.0]     # rad, m, rad. The prismatic stroke: d = q2 + l2 in [0.05, 0.55] m
  position_upper: [pi, 0.25, 2.0]
  velocity_limit: [5.0, 1.0, 5.0]        # rad/s, m/s, rad/s
  effort_limit: [60.0, 150.0, 20.0]      # N m, N, N m
  viscous_friction: [0.0, 0.0, 0.0]      # F_v: N m s/rad, N s/m, N m s/rad
  coulomb_friction: [0.0, 0.0, 0.0]      # F_s: N m, N, N m
  coulomb_smoothing: 0.001               # F_s tanh(qd / v_s): v_s in rad/s or m/s; 0 for a sharp sign()
  # Stiff, damped end stops (unilateral spring-damper beyond the limit); 0 means no stop.
  stop_stiffness: [0.0, 1.0e5, 0.0]      # N/m on the prismatic stroke
  stop_damping: [0.0, 1.0e3, 0.0]        # N s/m

ik: rpr_closed_form                      # section 1.2, with the errata fixed (atan2, all branches)
