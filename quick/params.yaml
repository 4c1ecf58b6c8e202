# The quick profile: the whole study at toy scale, outputs under quick/ (never the full study's).
# Run it with `make quick` (or `dvc repro quick/dvc.yaml`); the slow end-to-end test uses it.
# quick/dvc.yaml is a link to the top-level dvc.yaml: one pipeline, two sets of axes.
profile:
  name: quick
  wdir: ..
  out: quick
  params: quick/params.yaml
data:
  n: 1000
  length: 30
  seed: 0
train:
  sizes: 1000
  seeds: 0,1
  ablation_n: 1000
  ablation_seeds: 0
  ablation_epochs: 50                   # koopman_paper epochs (the authors' 1000 took 104 s of the e2e test)
  launcher: basic                       # the sweep's jobs one after another in the cell's process
  threads: 1                            # (no worker processes to start at toy scale)
guide:
  learned: [koopman, nn, dmd, edmdc]
  starts: A,B,C
  leaders: paper,geodesic,lead
  n: 1000
  seed: 0
study:
  starts: 3                 # random_starts and no_guidance: start pairs (the same for every planner)
  spread_seeds: 1           # random_starts: the learned planners also with these model seeds,
  spread_starts: 2          # on the first this many starts
  robustness_starts: 2      # robustness: start pairs per condition
  evaluation_seed: 2027     # as the full study's
  tuning_seeds: 0,1,3
  workers: 1                # the closed loops in the stage's process
calibrate:
  delta: 0.05
  calibration_seed: 1001
  calibration_runs: 4       # a handful: the stage runs, its coverage is not judged at this size
  coverage_seed: 1002
  coverage_runs: 2
  workers: 1                # the closed loops in the stage's process
bench:                      # stage bench: one named start and one random pair
  named: A
  random: 1
cluttered:                  # the cluttered world's stages, at the quick data size
  n: 1000
  seeds: 0,1
  seed: 0
  spread_seeds: 1           # as study.spread_seeds: one other model seed
multi_follower:             # stage multi_follower (conf/multi_follower.yaml): start sets per k,
  starts: 2                 # from study.evaluation_seed, and one condition per group size k
  conditions: "[{name:k3,followers:3}]"
peer:                       # stage peer_mppi: the MPPI peer at two sample sizes K (toy scale)
  samples: 8,32
