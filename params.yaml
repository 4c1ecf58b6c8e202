# The study's axes and scale. `dvc repro` passes these to the Hydra stages as overrides;
# everything else about a stage lives in conf/ (whose files are the stages' deps).
data:
  n: 10000        # trajectories
  length: 30      # steps per trajectory (S)
  seed: 0
