# DMD with control, as the paper: x' = A x + B1 xL + B2 uL, gamma-discounted least squares.
defaults:
  - dmd_schema
  - _self_
name: dmd
gamma: 0.9
