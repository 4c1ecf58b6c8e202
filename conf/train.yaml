# Stage `train`: python stages/train.py learner=<name> train.n=<N> seed=<s> [data.path=...] [out=...]
# A multirun (-m) gets an MLflow parent run; hydra/launcher=joblib runs its jobs in parallel.
defaults:
  - train_schema
  - common
  - learner: koopman
  - _self_
train:
  n: 10000          # data size N: the model trains on 0.8 N trajectories, tests on the fixed 20%
  threads: 2        # torch threads, shared by the jobs of a sweep that run at once (joblib)
  progress: true
data:
  path: data/interactions.npz
seed: 0
models_dir: models  # the model folder is <models_dir>/<learner>/n<N>/s<seed> unless out= is given
out: ${models_dir}/${learner.name}/n${train.n}/s${seed}
hydra:
  callbacks:
    mlflow_parent:
      _target_: stackguide.pipeline.training.ParentRunCallback
