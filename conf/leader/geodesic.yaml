# The paper's leader problem with one change (ours): the target term measures the shortest
# obstacle-free path to the destination, not the straight line, so obstacles facing the
# destination are no longer local minima of her cost (docs/results.md).
defaults:
  - paper
  - _self_
name: geodesic
target_cost: geodesic
field_spacing: 0.1     # m, the grid of the distance field behind the B-spline
