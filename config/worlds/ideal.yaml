# The ideal world (the default): perfect state, instant thrust, still air. Every part of a
# world (rotors, imu, odometry, command_delay_ticks, wind) is off, so a flight in it runs the
# code path of the paper's reproduction unchanged: cases 1-6 keep their numbers to the bit.
name: ideal
description: 'perfect state, instant thrust, still air (the paper''s world)'
