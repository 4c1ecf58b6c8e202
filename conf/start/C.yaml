# Paper start C: [x, y, theta] with theta in radians
name: C
leader: [6.0, 0.5, 2.36]
follower: [5.5, 0.1, 3.0]
