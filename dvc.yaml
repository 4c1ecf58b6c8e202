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

  # One cell per learner x N; its seeds run as one Hydra multirun (2 parallel jobs of one
  # torch thread). A cell depends on its own learner's config and module only, so editing
  # conf/learner/nn.yaml reruns the nn cells and nothing else.
  train:
    wdir: ${profile.wdir}
    matrix:
      learner: ${train.learners}
      n: ${train.sizes}
    cmd: >-
      python stages/train.py -m hydra/launcher=joblib learner=${item.learner}
      train.n=${item.n} seed=${train.seeds} models_dir=${profile.out}/models
      data.path=${profile.out}/data/interactions.npz
    deps:
      - stages/train.py
      - src/stackguide/training.py
      - src/stackguide/models/__init__.py
      - src/stackguide/models/base.py
      - src/stackguide/models/config.py
      - src/stackguide/models/errors.py
      - src/stackguide/models/lifted.py
      - src/stackguide/models/mlp.py
      - src/stackguide/models/optim.py
      - src/stackguide/models/${item.learner}.py
      - src/stackguide/data.py
      - src/stackguide/io.py
      - src/stackguide/cli.py
      - src/stackguide/config.py
      - conf/train.yaml
      - conf/common.yaml
      - conf/learner/${item.learner}.yaml
      - ${profile.out}/data/interactions.npz
    params:
      - ${profile.params}:
          - train.seeds
    outs:
      - ${profile.out}/models/${item.learner}/n${item.n}

  # The authors' Koopman protocol at full size, as the reference for the fast preset.
  train_koopman_paper:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/train.py -m hydra/launcher=joblib learner=koopman_paper
      train.n=${train.ablation_n} seed=${train.ablation_seeds} models_dir=${profile.out}/models
      data.path=${profile.out}/data/interactions.npz
    deps:
      - stages/train.py
      - src/stackguide/training.py
      - src/stackguide/models/__init__.py
      - src/stackguide/models/base.py
      - src/stackguide/models/config.py
      - src/stackguide/models/errors.py
      - src/stackguide/models/lifted.py
      - src/stackguide/models/mlp.py
      - src/stackguide/models/optim.py
      - src/stackguide/models/koopman.py
      - src/stackguide/data.py
      - src/stackguide/io.py
      - src/stackguide/cli.py
      - src/stackguide/config.py
      - conf/train.yaml
      - conf/common.yaml
      - conf/learner/koopman_paper.yaml
      - ${profile.out}/data/interactions.npz
    params:
      - ${profile.params}:
          - train.ablation_seeds
          - train.ablation_n
    outs:
      - ${profile.out}/models/koopman_paper/n${train.ablation_n}

  table1:
    wdir: ${profile.wdir}
    cmd: python stages/table1.py models=${profile.out}/models out=${profile.out}/reports/tables
    deps:
      - stages/table1.py
      - src/stackguide/summary.py
      - conf/table1.yaml
      - ${profile.out}/models
    outs:
      - ${profile.out}/reports/tables/table1.csv:
          cache: false
      - ${profile.out}/reports/tables/table1.md:
          cache: false
      - ${profile.out}/reports/tables/spectrum.csv:
          cache: false
