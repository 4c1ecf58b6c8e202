# Our cluttered workspace (not the paper's): the paper's box, target (9, 9), Euler unicycle with
# dt = 0.2, control bounds and margins, and nine obstacles of all four kinds. Two chains of them,
# each from wall to wall, lie between the open lower left and the target (top wall, 1, 2, 3, 4,
# bottom wall; top wall, 6, 7, 8, right wall), so every way to the target leads through narrow
# passages: any two bodies, and a body and the wall it faces, are 0.7-1.15 m apart or at least
# 1.5 m, the target is 1.25 m from the nearest body, and every valid position is connected to
# it (tests/test_cluttered_world.py measures all of it). Every stage takes it: world=cluttered.
obstacles:
  # the first chain: 1 faces the left and top walls, 4 the bottom wall
  - {centre: [1.6, 8.0], radius: 1.0, norm: l2, scale: [0.7, 1.1]}  # 1: ellipse [0.9,2.3] x [6.9,9.1]
  - {centre: [3.55, 6.35], radius: 0.9, norm: l2, scale: [1.0, 1.0]}  # 2: circle
  - {centre: [5.3, 4.4], radius: 1.0, norm: linf, scale: [0.9, 0.6]}  # 3: rectangle [4.4,6.2] x [3.8,5]
  - {centre: [6.9, 2.2], radius: 1.0, norm: l1, scale: [1.0, 1.0]}  # 4: diamond [5.9,7.9] x [1.2,3.2]
  # around the target: 5 and 8 face the right wall, 6 and 9 the top wall
  - {centre: [8.5, 4.3], radius: 1.0, norm: l2, scale: [0.55, 0.95]}  # 5: ellipse [7.95,9.05] x [3.35,5.25]
  - {centre: [4.6, 8.6], radius: 1.0, norm: linf, scale: [0.6, 0.5]}  # 6: rectangle [4,5.2] x [8.1,9.1]
  - {centre: [6.1, 6.9], radius: 0.8, norm: l1, scale: [1.0, 1.0]}  # 7: diamond [5.3,6.9] x [6.1,7.7]
  - {centre: [8.3, 6.6], radius: 0.6, norm: l2, scale: [1.0, 1.0]}  # 8: circle
  - {centre: [7.4, 8.6], radius: 1.0, norm: linf, scale: [0.35, 0.4]}  # 9: rectangle [7.05,7.75] x [8.2,9]
margin: 0.1      # safety margin, in the obstacle's scaled norm
lower: 0.1       # positions must stay in [lower, upper]^2
upper: 9.9
target: [9.0, 9.0]
dt: 0.2
v_max: 2.0       # v in [0, v_max]
w_max: 2.0       # w in [-w_max, w_max]
separation: 0.2  # m: the robots' least centre distance (World's default, the paper world's too)
