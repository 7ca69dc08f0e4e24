# The fault detector's threshold sweep (its ROC: false alarms against detection delay) in
# the harsh world (config/worlds/harsh.yaml: twice px4_sitl's noise, 50 ms rotors, 4 m/s
# wind with 2 m/s gusts, one tick of command delay), with its 20 ms measurement delay and
# with px4_sitl's 10 ms: active_ftc in case 5's hover, rotor 2 healthy, half lost or lost
# at 5 s, 3 seeds each. At 20 ms the nominal law loses the vehicle within seconds, before
# the fault (docs/results.md): the report's survival shows where the laws end.
# 5 thresholds x 3 losses x 2 delays x 3 seeds = 90 flights of 8 s.
name: harsh
description: 'detector threshold sweep in the harsh world (20 ms and 10 ms delay), active_ftc'
base: {case: case5}
world: harsh
controllers: [active_ftc]
seed: 2024
seeds: 3
grid:
  case.duration_s: {values: [8.0]}
  case.faults[0].loss: {values: [0.0, 0.5, 1.0]}
  world.odometry.delay_s: {values: [0.01, 0.02]}
  controller.detector_threshold_sigmas: {values: [3.0, 5.0, 8.0, 12.0, 20.0]}
