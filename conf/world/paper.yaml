# The paper's workspace: four obstacles, target (9, 9), Euler unicycle with dt = 0.2.
obstacles:
  - {centre: [2.5, 2.8], radius: 1.0, norm: linf, scale: [0.5, 1.2]}  # rectangle x in [2,3], y in [1.6,4]
  - {centre: [7.0, 2.0], radius: 1.0, norm: l2, scale: [1.0, 1.0]}    # circle
  - {centre: [2.0, 7.0], radius: 1.0, norm: l2, scale: [1.0, 1.0]}    # circle
  - {centre: [6.0, 8.0], radius: 1.0, norm: l1, scale: [1.0, 1.0]}    # diamond
margin: 0.1      # safety margin, in the obstacle's scaled norm
lower: 0.1       # positions must stay in [lower, upper]^2
upper: 9.9
target: [9.0, 9.0]
dt: 0.2
v_max: 2.0       # v in [0, v_max]
w_max: 2.0       # w in [-w_max, w_max]
