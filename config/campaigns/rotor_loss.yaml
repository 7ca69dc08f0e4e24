# The envelope of a rotor's loss in hover (case 5's hover at 1 m, the rigid body), from a
# healthy rotor to none: every rotor x loss 0 to 1 in 0.1 steps at 5 s, MASMC alone and
# active_ftc (MASMC, the fault detector, the reduced-attitude law). 88 flights of 20 s.
name: rotor_loss
description: 'loss 0-1 on every rotor in hover, MASMC vs active_ftc'
base: {case: case5}
controllers: [masmc, active_ftc]
seed: 0
grid:
  case.duration_s: {values: [20.0]}
  case.faults[0].rotor: {values: [1, 2, 3, 4]}
  case.faults[0].loss: {linspace: [0.0, 1.0, 11]}
