# The report's 1-DOF arm of section 3.3:  I qdd + F qd + G sin(q) = tau,  [I, F, G] = [3, 2, -3.924].
# G = -m g c: a point at c = 0.4 m above the pivot with m = 1 kg gives G = -3.924 N m (q = 0 is upright).
name: pendulum
description: 1-DOF arm of the report's adaptive-control example (section 3.3)
type: pendulum
gravity: [0, 0, -9.81]
inertia: 3.0                 # I, kg m^2 about the pivot
viscous_friction: 2.0        # F, N m s/rad
gravity_torque: -3.924       # G, N m
mass: 1.0                    # kg; with G this fixes the COM distance c = -G / (m g)
length: 0.8                  # m, pivot to tip (the end effector), for kinematics and drawing
joints:
  names: [joint1]
  position_lower: [-6.3]
  position_upper: [6.3]
  velocity_limit: [20.0]
  effort_limit: [200.0]
