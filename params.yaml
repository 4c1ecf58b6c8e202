# The full study: its axes and scale. `dvc repro` passes these to the Hydra stages as overrides;
# everything else about a stage lives in conf/ (whose files are the stages' deps).
# quick/params.yaml holds the same keys for the small profile (`make quick`).
profile:
  name: full
  wdir: .                # the repo root, seen from this file's dvc.yaml
  out: .                 # outputs go under this folder (relative to the repo root)
  params: params.yaml    # this file, relative to the repo root
data:
  n: 10000        # trajectories
  length: 30      # steps per trajectory (S)
  seed: 0
