# The envelope the paper lacks: every rotor, loss of effectiveness 0 to 1 in 0.05 steps, three
# onsets, NASMC against MASMC, on case 1's hover-and-roll flight (30 s). 504 flights.
name: severity
description: every rotor x loss 0..1 (0.05 steps) x onset 5, 14, 20 s, case 1, both laws
base: {case: case1}
controllers: [nasmc, masmc]
seed: 2019
grid:
  case.faults[0].rotor: {values: [1, 2, 3, 4]}
  case.faults[0].loss: {linspace: [0.0, 1.0, 21]}
  case.faults[0].onset_s: {values: [5.0, 14.0, 20.0]}
