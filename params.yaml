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
train:
  sizes: 2500,5000,7500,10000           # data sizes N, a Hydra sweep in each learner's cell
                                        # (trains on 0.8 N, tests on the fixed 20%)
  seeds: 0,1,2,3,4,5,6,7,8,9            # a Hydra sweep: the seeds of one cell, in one process
  ablation_n: 10000                     # koopman_paper (the authors' protocol) at this N,
  ablation_seeds: 0                     # with these seeds: one 1000-epoch run (~6 min) in the
                                        # full study; three seeds (`dvc repro ablation` after
                                        # setting 0,1,2) for a spread (docs/results.md)
  ablation_epochs: 1000                 # koopman_paper epochs: the authors' 1000
  launcher: joblib                      # Hydra launcher of a cell's sweep: 2 jobs at once
  threads: 2                            # torch threads of a cell, shared by its parallel jobs
guide:
  learned: [koopman, nn, dmd, edmdc]   # planners with a learned model: models/<learner>/n<n>/s<seed>
  starts: A,B,C                       # conf/start/<name>.yaml, a Hydra sweep: one process
  leaders: paper,geodesic,lead        # conf/leader/<name>.yaml, a Hydra sweep in the same process:
                                      # the paper's problem, and two of ours
  n: 10000
  seed: 0
study:
  starts: 100               # random_starts and no_guidance: start pairs (the same for every planner)
  spread_seeds: 1,2         # random_starts: the learned planners also with these model seeds,
  spread_starts: 30         # on the first this many starts
  robustness_starts: 50     # robustness: start pairs per condition
  workers: 2                # processes a study's closed loops run on
  evaluation_seed: 2027     # the start seed of every reported study: no decision used its starts
  tuning_seeds: 0,1,3       # hard sets (and paper-like 0) the lead knobs and the no-model law
                            # were chosen on (benchmarks/tune_no_model.py); reported apart
calibrate:                  # stage calibrate (stackguide.analysis.conformal), one cell per learner
  delta: 0.05               # the radii bound each k-step position error with probability 1 - delta
  calibration_seed: 1001    # start seeds disjoint from every reported and tuning set (0-5, 11, 2027)
  calibration_runs: 400     # closed loops (half hard, half paper-like starts) the radii come from
  coverage_seed: 1002       # and the held-out ones that check them: ~25 s a learner; at 100 + 100
  coverage_runs: 400        # the held-out coverage's sd over runs is ~0.015 and one learner in
                            # eight missed 0.95 +- 0.02 by chance (docs/decisions.md)
  workers: 2                # processes the closed loops run on
bench:                      # stage bench (stackguide.bench.timing): one process, one thread
  named: A,B,C              # conf/start presets, then ...
  random: 20                # ... the first this many hard pairs of study.evaluation_seed
cluttered:                  # our cluttered world (conf/world/cluttered.yaml) through the same stages:
                            # its own data, models, error bounds and lead studies (the *_cluttered
                            # stages); every other size and setting is the paper world's above
  n: 10000                  # trajectories of its data stage (S = data.length, seed data.seed); its
                            # models train at N = n (0.8 n trajectories, the fixed 20% held out)
  seeds: 0,1,2              # model seeds per learner, a Hydra sweep in each learner's cell
  seed: 0                   # the model seed calibrate and the lead studies plan with ...
  spread_seeds: 1,2         # ... and the lead study's model-seed spread (on study.spread_starts)
multi_follower:             # stage multi_follower (conf/multi_follower.yaml): start sets per k,
  starts: 100               # start sets per k, from study.evaluation_seed
  conditions: "[{name:k1,followers:1},{name:k2,followers:2},{name:k3,followers:3},{name:k5,followers:5}]"
peer:                       # stage peer_mppi (conf/peer_mppi.yaml): the MPPI peer of the lead planner,
  samples: 16,256,2048      # K per step, a Hydra sweep: its floor (~3.5 ms a step, 16), ~5 ms (256) and
                            # ~20 ms (2048), by benchmarks/bench_mppi_budget.py (one thread, quiet)
