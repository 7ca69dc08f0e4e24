# MASMC's RBF network: the width b_k of its Gaussians and its adaptation rate alpha1, on the
# paper's cases 1 and 2. The paper gives neither width nor centres; this decides the
# project's default width (README, "The RBF width"). 2 cases x 10 widths x 6 rates.
name: rbf
description: RBF width 0.5..3 x alpha1 10..200 on cases 1-2, MASMC
base: {case: case1}
controllers: [masmc]
seed: 2019
grid:
  case: {values: [case1, case2]}
  controller.rbf_widths[*]: {values: [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 3.0]}
  controller.network_adaptation_alpha1[*]: {values: [10.0, 25.0, 50.0, 100.0, 150.0, 200.0]}
