# The rotor-loss envelope in PX4 SITL's world (config/worlds/px4_sitl.yaml: lagging rotors,
# IMU and motion-capture noise, a 10 ms delay, Dryden gusts): case 5's hover at 1 m on the
# rigid body, every rotor losing 0 to 100 % of its thrust at 5 s, each row flown with 5
# seeds of noise and gusts. The paper's laws, their bounded-adaptation variants and
# active_ftc (the robust MASMC, the IMU fault detector, the reduced-attitude law).
# 4 rotors x 6 losses x 5 seeds x 5 laws = 600 flights of 15 s (the Python tick loop: the
# rigid body is not in the compiled kernel; about 4 min on 2 cores).
name: realistic
description: 'loss 0-1 on every rotor in hover, px4_sitl, 5 seeds: paper, robust and active laws'
base: {case: case5}
world: px4_sitl
controllers: [nasmc, masmc, nasmc_robust, masmc_robust, active_ftc]
seed: 2023
seeds: 5
grid:
  case.duration_s: {values: [15.0]}
  case.faults[0].rotor: {values: [1, 2, 3, 4]}
  case.faults[0].loss: {linspace: [0.0, 1.0, 6]}
