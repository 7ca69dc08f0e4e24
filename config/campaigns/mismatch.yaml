# Model error against fault severity: the plant's inertia and mass differ from the nominal
# values both laws are tuned with (case 2's 1.2 x inertia generalised), on case 1's flight.
# 7 inertia scales x 3 mass scales x 8 losses x 2 laws = 336 flights.
name: mismatch
description: plant inertia 0.7..1.9 x mass 0.9, 1.0, 1.15 x loss 0..0.7 on rotor 2, case 1
base: {case: case1}
controllers: [nasmc, masmc]
seed: 2019
grid:
  case.mass_scale: {values: [0.9, 1.0, 1.15]}
  case.inertia_scale: {linspace: [0.7, 1.9, 7]}
  case.faults[0].loss: {linspace: [0.0, 0.7, 8]}
