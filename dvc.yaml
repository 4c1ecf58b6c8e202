stages:
  generate:
    cmd: >-
      python stages/generate.py data.n=${data.n} data.length=${data.length}
      data.seed=${data.seed} data.out=data/interactions.npz
    deps:
      - stages/generate.py
      - src/stackguide/world.py
      - src/stackguide/follower.py
      - src/stackguide/leader.py
      - src/stackguide/data.py
      - src/stackguide/io.py
      - src/stackguide/config.py
      - conf/generate.yaml
      - conf/world
      - conf/follower
      - conf/data
    params:
      - data
    outs:
      - data/interactions.npz
