# The default sensor noise of the rpr arm (docs/sensors.md): what a scenario gets with
# `sensors: {preset: default}`. Standard deviations of zero-mean Gaussian noise, per joint in the
# joint's unit (joint1 rad, joint2 m, joint3 rad), and of the F/T sensor per base axis.
description: "17-bit rotary encoders, a 1 um linear scale, filtered velocities, motor-current torques, a small F/T sensor"
encoder_resolution: [2*pi/2**17, 1.0e-6, 2*pi/2**17]   # rad, m, rad per count (17 bits a turn; a 1 um scale)
position_std: [1.0e-5, 2.0e-7, 1.0e-5]                 # rad, m, rad: before the encoder's rounding
velocity_std: [2.0e-3, 5.0e-4, 2.0e-3]                 # rad/s, m/s, rad/s
effort_std: [0.1, 0.2, 0.02]                           # N m, N, N m: 0.1-0.2 % of the effort limits
force_std: 0.1                                         # N, each base axis
torque_std: 0.005                                      # N m, each base axis
