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
  # Guidance of the true follower: one cell per planner and start. The learned planners and the
  # model-based baseline are two matrix stages only because their dependencies differ (the
  # learned ones depend on their trained models; DVC cannot vary a dependency list by item).
  guide:
    matrix:
      planner: ${guide.learned}
      start: ${guide.starts}
    cmd: >-
      python stages/guide.py planner=${item.planner} start=${item.start}
      model.path=models/${item.planner}/n${guide.n}/s${guide.seed}
      out=runs/guide/${item.planner}/${item.start}
    deps:
      - stages/guide.py
      - src/stackguide/world.py
      - src/stackguide/follower.py
      - src/stackguide/config.py
      - src/stackguide/guidance.py
      - src/stackguide/plots.py
      - src/stackguide/io.py
      - src/stackguide/planners
      - src/stackguide/models
      - conf/guide.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner/${item.planner}.yaml
      - conf/start/${item.start}.yaml
      - models/${item.planner}/n${guide.n}
    params:
      - guide.n
      - guide.seed
    outs:
      - runs/guide/${item.planner}/${item.start}
  guide_model_based:
    matrix:
      start: ${guide.starts}
    cmd: >-
      python stages/guide.py planner=model_based start=${item.start}
      out=runs/guide/model_based/${item.start}
    deps:
      - stages/guide.py
      - src/stackguide/world.py
      - src/stackguide/follower.py
      - src/stackguide/config.py
      - src/stackguide/guidance.py
      - src/stackguide/plots.py
      - src/stackguide/io.py
      - src/stackguide/planners
      - conf/guide.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner/model_based.yaml
      - conf/start/${item.start}.yaml
    outs:
      - runs/guide/model_based/${item.start}
