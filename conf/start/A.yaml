# Paper start A: [x, y, theta] with theta in radians
name: A
leader: [1.0, 8.0, 1.0]
follower: [0.1, 8.5, 0.1]
