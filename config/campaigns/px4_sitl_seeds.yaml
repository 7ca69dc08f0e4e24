# The paper's cases 1 and 2 in PX4 SITL's world (config/worlds/px4_sitl.yaml: lagging rotors,
# IMU and motion-capture noise, a 10 ms measurement delay, Dryden gusts), with its sensor
# noise scaled 0, 1 and 2 times, each row flown 5 times with its own noise and gusts
# (replicate r of grid point g draws from the entropy (2019, g, 0, r)). NASMC against MASMC.
# 2 cases x 3 noise scales x 5 seeds x 2 laws = 60 flights of 30 s.
name: px4_sitl_seeds
description: 'cases 1-2 in px4_sitl, noise scale 0, 1, 2, 5 seeds each, NASMC vs MASMC'
base: {case: case1}
world: px4_sitl
controllers: [nasmc, masmc]
seed: 2019
seeds: 5
grid:
  case: {values: [case1, case2]}
  world.noise_scale: {values: [0.0, 1.0, 2.0]}
