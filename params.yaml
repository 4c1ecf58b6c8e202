# The study's axes and scale. `dvc repro` passes these to the Hydra stages as overrides;
# everything else about a stage lives in conf/ (whose files are the stages' deps).
data:
  n: 10000        # trajectories
  length: 30      # steps per trajectory (S)
  seed: 0
guide:
  learned: [koopman, nn, dmd, edmdc]   # planners with a learned model: models/<learner>/n<n>/s<seed>
  starts: [A, B, C]                   # conf/start/<name>.yaml
  n: 10000
  seed: 0
