# Paper start B: [x, y, theta] with theta in radians
name: B
leader: [1.0, 2.5, 1.5]
follower: [0.5, 3.0, 0.5]
