# One pipeline for every profile: paths are templated on ${profile.*} from the params.yaml next
# to the dvc.yaml that is run (params.yaml here: the full study; quick/ links to this file).
stages:
  generate:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/generate.py data.n=${data.n} data.length=${data.length}
      data.seed=${data.seed} data.out=${profile.out}/data/interactions.npz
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
      - ${profile.params}:
          - data
    outs:
      - ${profile.out}/data/interactions.npz
