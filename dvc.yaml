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
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/generate.yaml
      - conf/world
      - conf/follower
      - conf/data
    params:
      - ${profile.params}:
          - data
    outs:
      - ${profile.out}/data/interactions.npz

  # One cell per learner: its data sizes and seeds run as one Hydra multirun (2 parallel jobs
  # of one torch thread each), into models/<learner>/n<N>/s<seed>. koopman_paper is the authors'
  # Koopman protocol (1000 epochs), the reference for the fast preset, at one size. A cell
  # depends on its own learner's config only, so editing conf/learner/nn.yaml reruns the nn cell.
  train:
    foreach:
      koopman: {learner: koopman, sizes: "${train.sizes}", seeds: "${train.seeds}", epochs: ""}
      nn: {learner: nn, sizes: "${train.sizes}", seeds: "${train.seeds}", epochs: ""}
      dmd: {learner: dmd, sizes: "${train.sizes}", seeds: "${train.seeds}", epochs: ""}
      edmdc: {learner: edmdc, sizes: "${train.sizes}", seeds: "${train.seeds}", epochs: ""}
      koopman_paper: {learner: koopman_paper, sizes: "${train.ablation_n}",
                      seeds: "${train.ablation_seeds}",
                      epochs: "learner.optim.epochs=${train.ablation_epochs}"}
    do:
      wdir: ${profile.wdir}
      cmd: >-
        python stages/train.py -m hydra/launcher=${train.launcher}
        train.threads=${train.threads} learner=${item.learner}
        train.n=${item.sizes} seed=${item.seeds} models_dir=${profile.out}/models
        data.path=${profile.out}/data/interactions.npz ${item.epochs}
      deps:
        - stages/train.py
        - src/stackguide/__init__.py
        - src/stackguide/base
        - src/stackguide/sim
        - src/stackguide/data
        - src/stackguide/models
        - src/stackguide/pipeline/__init__.py
        - src/stackguide/pipeline/cli.py
        - src/stackguide/pipeline/sweeps.py
        - src/stackguide/pipeline/tracking.py
        - src/stackguide/pipeline/training.py
        - conf/train.yaml
        - conf/common.yaml
        - conf/hydra
        - conf/learner/${item.learner}.yaml
        - ${profile.out}/data/interactions.npz
      outs:
        - ${profile.out}/models/${item.learner}

  table1:
    wdir: ${profile.wdir}
    cmd: python stages/table1.py models=${profile.out}/models out=${profile.out}/reports/tables
    deps:
      - stages/table1.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/table1.yaml
      - ${profile.out}/models
    outs:
      - ${profile.out}/reports/tables/table1.csv:
          cache: false
      - ${profile.out}/reports/tables/table1.md:
          cache: false
      - ${profile.out}/reports/tables/spectrum.csv:
          cache: false

  # Guidance of the true follower: one cell per planner, its leader problems (`paper`;
  # `geodesic`: ours, the target term measured along the shortest free path; `lead`: ours, the
  # search over lead policies scored by the follower's progress) and starts A, B, C run one
  # after the other as one Hydra multirun (so planning times are measured on a quiet core),
  # into runs/guide/<planner>/<leader>/<start>. The learned planners and the model-based
  # baseline are two stages only because their dependencies differ (the learned ones depend on
  # their trained models; DVC cannot vary a dependency list by item).
  guide:
    wdir: ${profile.wdir}
    matrix:
      planner: ${guide.learned}
    cmd: >-
      python stages/guide.py -m planner=${item.planner} leader=${guide.leaders}
      start=${guide.starts} model.path=${profile.out}/models/${item.planner}/n${guide.n}/s${guide.seed}
      bounds.path=${profile.out}/runs/calibrate/${item.planner}
      'out=${profile.out}/runs/guide/${item.planner}/\${leader.name}/\${start.name}'
    deps:
      - stages/guide.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/plots
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/guide.yaml
      - conf/common.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner/${item.planner}.yaml
      - conf/planner_base
      - conf/start
      - ${profile.out}/models/${item.planner}/n${guide.n}
      - ${profile.out}/runs/calibrate/${item.planner}
    params:
      - ${profile.params}:
          - guide.n
          - guide.seed
          - guide.leaders
          - guide.starts
    outs:
      - ${profile.out}/runs/guide/${item.planner}
  guide_model_based:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/guide.py -m planner=model_based leader=${guide.leaders} start=${guide.starts}
      'out=${profile.out}/runs/guide/model_based/\${leader.name}/\${start.name}'
    deps:
      - stages/guide.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/plots
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/guide.yaml
      - conf/common.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner/model_based.yaml
      - conf/start
    params:
      - ${profile.params}:
          - guide.leaders
          - guide.starts
    outs:
      - ${profile.out}/runs/guide/model_based
  # Split-conformal bounds of each learned model's k-step position errors (k = 1..H, H the
  # lead planner's horizon) from closed loops of the lead planner with that model, on start
  # sets of their own seeds (disjoint from every reported one): the radii in
  # runs/calibrate/<learner>/bounds.json, their held-out coverage beside them
  # (stackguide.analysis.conformal). The model is the guide's (N = guide.n, seed guide.seed).
  calibrate:
    foreach: ${guide.learned}
    do:
      wdir: ${profile.wdir}
      cmd: >-
        python stages/calibrate.py planner=${item} delta=${calibrate.delta}
        calibration.seed=${calibrate.calibration_seed}
        calibration.runs=${calibrate.calibration_runs}
        coverage.seed=${calibrate.coverage_seed} coverage.runs=${calibrate.coverage_runs}
        workers=${calibrate.workers}
        model.path=${profile.out}/models/${item}/n${guide.n}/s${guide.seed}
        out=${profile.out}/runs/calibrate/${item}
      deps:
        - stages/calibrate.py
        - src/stackguide/__init__.py
        - src/stackguide/base
        - src/stackguide/sim
        - src/stackguide/data
        - src/stackguide/models
        - src/stackguide/control
        - src/stackguide/analysis
        - src/stackguide/pipeline/__init__.py
        - src/stackguide/pipeline/cli.py
        - src/stackguide/pipeline/sweeps.py
        - src/stackguide/pipeline/tracking.py
        - conf/calibrate.yaml
        - conf/common.yaml
        - conf/world
        - conf/follower
        - conf/leader
        - conf/planner/${item}.yaml
        - conf/planner_base
        - ${profile.out}/models/${item}/n${guide.n}/s${guide.seed}
      params:
        - ${profile.params}:
            - calibrate
            - guide.n
            - guide.seed
      outs:
        - ${profile.out}/runs/calibrate/${item}

  # Planning time per step of every planner under every leader problem, in one process and one
  # thread, interleaved by start (A, B, C and the first bench.random hard pairs of the evaluation
  # seed): the report's timing tables and the planning-time claim read it. Its times are the
  # machine's of the day: a rerun changes them (dvc repro bench -f to measure again).
  bench:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/bench.py named=[${bench.named}] random.count=${bench.random} random.seed=${study.evaluation_seed}
      models.dir=${profile.out}/models models.n=${guide.n} models.seed=${guide.seed}
      models.bounds=${profile.out}/runs/calibrate out=${profile.out}/metrics
    deps:
      - stages/bench.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/bench
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/bench.yaml
      - conf/common.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - conf/start
      - ${profile.out}/models/koopman/n${guide.n}/s${guide.seed}
      - ${profile.out}/models/nn/n${guide.n}/s${guide.seed}
      - ${profile.out}/models/dmd/n${guide.n}/s${guide.seed}
      - ${profile.out}/models/edmdc/n${guide.n}/s${guide.seed}
      - ${profile.out}/runs/calibrate
    params:
      - ${profile.params}:
          - bench
          - guide.n
          - guide.seed
          - study.evaluation_seed
    outs:  # in git, not the DVC cache; not DVC metrics (dvc metrics show: the headline files)
      - ${profile.out}/metrics/bench.json:
          cache: false
      - ${profile.out}/metrics/bench_steps.csv:
          cache: false

  # Open-loop prediction errors of every trained model on the fixed held-out 20%.
  evaluate:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/evaluate.py data.path=${profile.out}/data/interactions.npz
      models=${profile.out}/models out=${profile.out}/metrics
    deps:
      - stages/evaluate.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/evaluate.yaml
      - ${profile.out}/data/interactions.npz
      - ${profile.out}/models
    plots:
      - ${profile.out}/metrics/prediction_steps.csv:
          cache: false
          x: k
          y: pos_mean
      - ${profile.out}/metrics/prediction_single.csv:
          cache: false
          x: k
          y: position
    outs:
      - ${profile.out}/metrics/prediction.json:
          cache: false
      - ${profile.out}/metrics/prediction_models.csv:
          cache: false
      - ${profile.out}/metrics/prediction_paper.csv:
          cache: false

  # The fast Koopman preset against the authors' protocol on the same data size and seeds.
  ablation:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/ablation.py models=${profile.out}/models n=${train.ablation_n}
      seeds=[${train.ablation_seeds}] out=${profile.out}/metrics
    deps:
      - stages/ablation.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/ablation.yaml
      - ${profile.out}/models/koopman/n${train.ablation_n}
      - ${profile.out}/models/koopman_paper/n${train.ablation_n}
    params:
      - ${profile.params}:
          - train.ablation_n
          - train.ablation_seeds
    outs:
      - ${profile.out}/metrics/ablation.json:
          cache: false
      - ${profile.out}/metrics/ablation.csv:
          cache: false

  # The three studies beyond the paper: many random starts (every planner, same starts), the
  # follower without guidance from the same starts, and robustness to a mis-modelled follower.
  random_starts:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name random_starts workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.starts}
      spread.seeds=[${study.spread_seeds}] spread.starts=${study.spread_starts}
      models.dir=${profile.out}/models models.n=${guide.n} models.seed=${guide.seed}
      out=${profile.out}/runs/random_starts
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/random_starts.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - ${profile.out}/models/koopman/n${guide.n}
      - ${profile.out}/models/nn/n${guide.n}
      - ${profile.out}/models/dmd/n${guide.n}
      - ${profile.out}/models/edmdc/n${guide.n}
    params:
      - ${profile.params}:
          - study
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/random_starts/summary.json:
          cache: false
      - ${profile.out}/runs/random_starts/results.csv:
          cache: false
      - ${profile.out}/runs/random_starts/summary.csv:
          cache: false
      - ${profile.out}/runs/random_starts/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/random_starts/trajectories.npz

  # The same starts with the geodesic target cost (conf/random_starts_geodesic.yaml).
  random_starts_geodesic:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name random_starts_geodesic workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.starts} models.dir=${profile.out}/models models.n=${guide.n}
      models.seed=${guide.seed} out=${profile.out}/runs/random_starts_geodesic
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/random_starts_geodesic.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - ${profile.out}/models/koopman/n${guide.n}
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.starts
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/random_starts_geodesic/summary.json:
          cache: false
      - ${profile.out}/runs/random_starts_geodesic/results.csv:
          cache: false
      - ${profile.out}/runs/random_starts_geodesic/summary.csv:
          cache: false
      - ${profile.out}/runs/random_starts_geodesic/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/random_starts_geodesic/trajectories.npz

  # Our lead planner (conf/leader/lead.yaml) on the random-start study's hard starts (every
  # planner, the model-seed spread), and on starts drawn like the paper's.
  random_starts_lead:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name random_starts_lead workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.starts} spread.seeds=[${study.spread_seeds}]
      spread.starts=${study.spread_starts} models.dir=${profile.out}/models models.n=${guide.n}
      models.seed=${guide.seed} models.bounds=${profile.out}/runs/calibrate
      out=${profile.out}/runs/random_starts_lead
    deps: &lead_study_deps
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/random_starts.yaml
      - conf/random_starts_lead.yaml
      - conf/random_starts_lead_paper_like.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - ${profile.out}/models/koopman/n${guide.n}
      - ${profile.out}/models/nn/n${guide.n}
      - ${profile.out}/models/dmd/n${guide.n}
      - ${profile.out}/models/edmdc/n${guide.n}
      - ${profile.out}/runs/calibrate/koopman
      - ${profile.out}/runs/calibrate/nn
      - ${profile.out}/runs/calibrate/dmd
      - ${profile.out}/runs/calibrate/edmdc
    params:
      - ${profile.params}:
          - study
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/random_starts_lead/summary.json:
          cache: false
      - ${profile.out}/runs/random_starts_lead/results.csv:
          cache: false
      - ${profile.out}/runs/random_starts_lead/summary.csv:
          cache: false
      - ${profile.out}/runs/random_starts_lead/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/random_starts_lead/trajectories.npz

  random_starts_lead_paper_like:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name random_starts_lead_paper_like workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.starts} models.dir=${profile.out}/models models.n=${guide.n}
      models.seed=${guide.seed} models.bounds=${profile.out}/runs/calibrate
      out=${profile.out}/runs/random_starts_lead_paper_like
    deps: *lead_study_deps
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.starts
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/random_starts_lead_paper_like/summary.json:
          cache: false
      - ${profile.out}/runs/random_starts_lead_paper_like/results.csv:
          cache: false
      - ${profile.out}/runs/random_starts_lead_paper_like/summary.csv:
          cache: false
      - ${profile.out}/runs/random_starts_lead_paper_like/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/random_starts_lead_paper_like/trajectories.npz

  peer_mppi:
    matrix:
      kind: [hard, paper_like]
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py -m --config-name peer_mppi workers=${study.workers}
      starts.kind=${item.kind} starts.seed=${study.evaluation_seed} starts.count=${study.starts}
      leader.mppi.samples=${peer.samples} models.dir=${profile.out}/models models.n=${guide.n}
      models.seed=${guide.seed} models.bounds=${profile.out}/runs/calibrate
      'out=${profile.out}/runs/peer_mppi/${item.kind}/k\${leader.mppi.samples}'
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - conf/peer_mppi.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - ${profile.out}/models/koopman/n${guide.n}
      - ${profile.out}/runs/calibrate/koopman
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.starts
          - peer
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/peer_mppi/${item.kind}

  no_guidance:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name no_guidance workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.starts}
      out=${profile.out}/runs/no_guidance
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/no_guidance.yaml
      - conf/world
      - conf/follower
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.starts
    outs:
      - ${profile.out}/runs/no_guidance/summary.json:
          cache: false
      - ${profile.out}/runs/no_guidance/results.csv:
          cache: false
      - ${profile.out}/runs/no_guidance/summary.csv:
          cache: false
      - ${profile.out}/runs/no_guidance/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/no_guidance/trajectories.npz

  robustness:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name robustness workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.robustness_starts}
      models.dir=${profile.out}/models models.n=${guide.n} models.seed=${guide.seed}
      out=${profile.out}/runs/robustness
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/robustness.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner/koopman.yaml
      - conf/planner/model_based.yaml
      - ${profile.out}/models/koopman/n${guide.n}
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.robustness_starts
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/robustness/summary.json:
          cache: false
      - ${profile.out}/runs/robustness/results.csv:
          cache: false
      - ${profile.out}/runs/robustness/summary.csv:
          cache: false
      - ${profile.out}/runs/robustness/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/robustness/trajectories.npz

  # Robustness with our lead planner: the same starts, conditions and paired draws.
  robustness_lead:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name robustness_lead workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.robustness_starts} models.dir=${profile.out}/models
      models.n=${guide.n} models.seed=${guide.seed} models.bounds=${profile.out}/runs/calibrate
      out=${profile.out}/runs/robustness_lead
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/robustness.yaml
      - conf/robustness_lead.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner/koopman.yaml
      - conf/planner/model_based.yaml
      - conf/planner/no_model.yaml
      - ${profile.out}/models/koopman/n${guide.n}
      - ${profile.out}/runs/calibrate/koopman
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.robustness_starts
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/robustness_lead/summary.json:
          cache: false
      - ${profile.out}/runs/robustness_lead/results.csv:
          cache: false
      - ${profile.out}/runs/robustness_lead/summary.csv:
          cache: false
      - ${profile.out}/runs/robustness_lead/config.json:   # its resolved settings, for the report
          cache: false
      - ${profile.out}/runs/robustness_lead/trajectories.npz

  # Our cluttered world (conf/world/cluttered.yaml) through the same stages: its own data (N =
  # cluttered.n), models (every learner at N = n, seeds cluttered.seeds), error bounds and the two
  # lead studies, on the paper world's settings otherwise, every stage with world=cluttered.
  # The models go to models_cluttered/, not under models/, which table1 and evaluate read whole
  # (a cluttered model there would rerun both, and evaluate refuses a model of other data).
  # Several followers: one leader guides a group of k home (conf/multi_follower.yaml), every
  # planner of the lead problem with the herding baseline, the same start sets for every
  # planner of a k (evaluation seed), each k its own; the models of seed guide.seed.
  multi_follower:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name multi_follower workers=${study.workers}
      starts.seed=${study.evaluation_seed} starts.count=${multi_follower.starts}
      'conditions=${multi_follower.conditions}' models.dir=${profile.out}/models
      models.n=${guide.n} models.seed=${guide.seed} models.bounds=${profile.out}/runs/calibrate
      out=${profile.out}/runs/multi_follower
    deps:
      - stages/study.py
      - conf/study_base.yaml
      - conf/multi_follower.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - ${profile.out}/models/koopman/n${guide.n}/s${guide.seed}
      - ${profile.out}/models/nn/n${guide.n}/s${guide.seed}
      - ${profile.out}/models/dmd/n${guide.n}/s${guide.seed}
      - ${profile.out}/models/edmdc/n${guide.n}/s${guide.seed}
      - ${profile.out}/runs/calibrate/koopman
      - ${profile.out}/runs/calibrate/nn
      - ${profile.out}/runs/calibrate/dmd
      - ${profile.out}/runs/calibrate/edmdc
    params:
      - ${profile.params}:
          - multi_follower
          - study.workers
          - study.evaluation_seed
          - guide.n
          - guide.seed
    outs:
      - ${profile.out}/runs/multi_follower/summary.json:
          cache: false
      - ${profile.out}/runs/multi_follower/results.csv:
          cache: false
      - ${profile.out}/runs/multi_follower/summary.csv:
          cache: false
      - ${profile.out}/runs/multi_follower/config.json:
          cache: false
      - ${profile.out}/runs/multi_follower/trajectories.npz

  generate_cluttered:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/generate.py world=cluttered data.n=${cluttered.n} data.length=${data.length}
      data.seed=${data.seed} data.out=${profile.out}/data/cluttered/interactions.npz
    deps:
      - stages/generate.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/generate.yaml
      - conf/world
      - conf/follower
      - conf/data
    params:
      - ${profile.params}:
          - cluttered.n
          - data.length
          - data.seed
    outs:
      - ${profile.out}/data/cluttered/interactions.npz

  # One cell per learner of the lead studies' planners, its seeds one Hydra multirun as in
  # `train`, into models_cluttered/<learner>/n<N>/s<seed>; each model.json records the cluttered
  # world (from its data file), so only planners in that world take it.
  train_cluttered:
    foreach: [koopman, nn, dmd, edmdc]
    do:
      wdir: ${profile.wdir}
      cmd: >-
        python stages/train.py -m hydra/launcher=${train.launcher}
        train.threads=${train.threads} learner=${item}
        train.n=${cluttered.n} seed=${cluttered.seeds} models_dir=${profile.out}/models_cluttered
        data.path=${profile.out}/data/cluttered/interactions.npz
      deps:
        - stages/train.py
        - src/stackguide/__init__.py
        - src/stackguide/base
        - src/stackguide/sim
        - src/stackguide/data
        - src/stackguide/models
        - src/stackguide/pipeline/__init__.py
        - src/stackguide/pipeline/cli.py
        - src/stackguide/pipeline/sweeps.py
        - src/stackguide/pipeline/tracking.py
        - src/stackguide/pipeline/training.py
        - conf/train.yaml
        - conf/common.yaml
        - conf/hydra
        - conf/learner/${item}.yaml
        - ${profile.out}/data/cluttered/interactions.npz
      outs:
        - ${profile.out}/models_cluttered/${item}

  # As `calibrate`, in the cluttered world with its model (N = cluttered.n, seed cluttered.seed).
  calibrate_cluttered:
    foreach: [koopman, nn, dmd, edmdc]
    do:
      wdir: ${profile.wdir}
      cmd: >-
        python stages/calibrate.py world=cluttered planner=${item} delta=${calibrate.delta}
        calibration.seed=${calibrate.calibration_seed}
        calibration.runs=${calibrate.calibration_runs}
        coverage.seed=${calibrate.coverage_seed} coverage.runs=${calibrate.coverage_runs}
        workers=${calibrate.workers}
        model.path=${profile.out}/models_cluttered/${item}/n${cluttered.n}/s${cluttered.seed}
        out=${profile.out}/runs/cluttered/calibrate/${item}
      deps:
        - stages/calibrate.py
        - src/stackguide/__init__.py
        - src/stackguide/base
        - src/stackguide/sim
        - src/stackguide/data
        - src/stackguide/models
        - src/stackguide/control
        - src/stackguide/analysis
        - src/stackguide/pipeline/__init__.py
        - src/stackguide/pipeline/cli.py
        - src/stackguide/pipeline/sweeps.py
        - src/stackguide/pipeline/tracking.py
        - conf/calibrate.yaml
        - conf/common.yaml
        - conf/world
        - conf/follower
        - conf/leader
        - conf/planner/${item}.yaml
        - conf/planner_base
        - ${profile.out}/models_cluttered/${item}/n${cluttered.n}/s${cluttered.seed}
      params:
        - ${profile.params}:
            - calibrate
            - cluttered.n
            - cluttered.seed
      outs:
        - ${profile.out}/runs/cluttered/calibrate/${item}

  # The lead studies in the cluttered world: random_starts_lead (hard starts, every planner, the
  # model-seed spread over cluttered.spread_seeds) and random_starts_lead_paper_like, on the
  # evaluation seed's starts, with the cluttered models and their bounds.
  random_starts_lead_cluttered:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name random_starts_lead world=cluttered
      name=random_starts_lead_cluttered workers=${study.workers} starts.seed=${study.evaluation_seed}
      starts.count=${study.starts} spread.seeds=[${cluttered.spread_seeds}]
      spread.starts=${study.spread_starts} models.dir=${profile.out}/models_cluttered
      models.n=${cluttered.n} models.seed=${cluttered.seed}
      models.bounds=${profile.out}/runs/cluttered/calibrate
      out=${profile.out}/runs/cluttered/random_starts_lead
    deps: &lead_study_cluttered_deps
      - stages/study.py
      - conf/study_base.yaml
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/control
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/studies.py
      - src/stackguide/pipeline/tracking.py
      - conf/random_starts.yaml
      - conf/random_starts_lead.yaml
      - conf/random_starts_lead_paper_like.yaml
      - conf/world
      - conf/follower
      - conf/leader
      - conf/planner
      - conf/planner_base
      - ${profile.out}/models_cluttered/koopman/n${cluttered.n}
      - ${profile.out}/models_cluttered/nn/n${cluttered.n}
      - ${profile.out}/models_cluttered/dmd/n${cluttered.n}
      - ${profile.out}/models_cluttered/edmdc/n${cluttered.n}
      - ${profile.out}/runs/cluttered/calibrate/koopman
      - ${profile.out}/runs/cluttered/calibrate/nn
      - ${profile.out}/runs/cluttered/calibrate/dmd
      - ${profile.out}/runs/cluttered/calibrate/edmdc
    params:
      - ${profile.params}:
          - study
          - cluttered.n
          - cluttered.seed
          - cluttered.spread_seeds
    outs:
      - ${profile.out}/runs/cluttered/random_starts_lead/summary.json:
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead/results.csv:
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead/summary.csv:
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead/config.json:   # its resolved settings
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead/trajectories.npz

  random_starts_lead_paper_like_cluttered:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/study.py --config-name random_starts_lead_paper_like world=cluttered
      name=random_starts_lead_paper_like_cluttered workers=${study.workers}
      starts.seed=${study.evaluation_seed} starts.count=${study.starts}
      models.dir=${profile.out}/models_cluttered models.n=${cluttered.n}
      models.seed=${cluttered.seed} models.bounds=${profile.out}/runs/cluttered/calibrate
      out=${profile.out}/runs/cluttered/random_starts_lead_paper_like
    deps: *lead_study_cluttered_deps
    params:
      - ${profile.params}:
          - study.evaluation_seed
          - study.starts
          - cluttered.n
          - cluttered.seed
    outs:
      - ${profile.out}/runs/cluttered/random_starts_lead_paper_like/summary.json:
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead_paper_like/results.csv:
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead_paper_like/summary.csv:
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead_paper_like/config.json:   # its resolved settings
          cache: false
      - ${profile.out}/runs/cluttered/random_starts_lead_paper_like/trajectories.npz

  # The report: reproduces Table 1 and Figs. 3-5 and the studies, from the outputs above only.
  report:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/report.py profile=${profile.name} tables=${profile.out}/reports/tables
      metrics=${profile.out}/metrics runs=${profile.out}/runs out=${profile.out}/reports
    deps:
      - stages/report.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/sim
      - src/stackguide/data
      - src/stackguide/models
      - src/stackguide/analysis
      - src/stackguide/plots
      - src/stackguide/report
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/report.yaml
      - ${profile.out}/reports/tables/table1.csv
      - ${profile.out}/reports/tables/spectrum.csv
      - ${profile.out}/metrics/prediction.json
      - ${profile.out}/metrics/prediction_steps.csv
      - ${profile.out}/metrics/prediction_models.csv
      - ${profile.out}/metrics/prediction_single.csv
      - ${profile.out}/metrics/ablation.csv
      - ${profile.out}/metrics/bench.json
      - ${profile.out}/metrics/bench_steps.csv
      - ${profile.out}/runs/guide
      - ${profile.out}/runs/random_starts/summary.csv
      - ${profile.out}/runs/random_starts/results.csv
      - ${profile.out}/runs/random_starts/trajectories.npz
      - ${profile.out}/runs/random_starts_geodesic/summary.csv
      - ${profile.out}/runs/random_starts_geodesic/results.csv
      - ${profile.out}/runs/no_guidance/summary.csv
      - ${profile.out}/runs/no_guidance/results.csv
      - ${profile.out}/runs/robustness/summary.csv
      - ${profile.out}/runs/robustness/results.csv
      - ${profile.out}/runs/random_starts_lead/summary.csv
      - ${profile.out}/runs/random_starts_lead/results.csv
      - ${profile.out}/runs/random_starts_lead_paper_like/summary.csv
      - ${profile.out}/runs/random_starts_lead_paper_like/results.csv
      - ${profile.out}/runs/robustness_lead/summary.csv
      - ${profile.out}/runs/robustness_lead/results.csv
      # the studies' resolved settings (the guide runs' are in runs/guide, above), and the
      # trajectories the report measures or draws (start geometry, the follower alone never
      # turning, the lead study's starts by outcome)
      - ${profile.out}/runs/random_starts/config.json
      - ${profile.out}/runs/random_starts_geodesic/config.json
      - ${profile.out}/runs/random_starts_lead/config.json
      - ${profile.out}/runs/random_starts_lead_paper_like/config.json
      - ${profile.out}/runs/no_guidance/config.json
      - ${profile.out}/runs/robustness/config.json
      - ${profile.out}/runs/robustness_lead/config.json
      - ${profile.out}/runs/no_guidance/trajectories.npz
      - ${profile.out}/runs/random_starts_lead/trajectories.npz
      # the MPPI peer at every K, beside the lead studies
      - ${profile.out}/runs/peer_mppi/hard
      - ${profile.out}/runs/peer_mppi/paper_like
      # the learned planners' error bounds (radii and held-out coverage), and the cluttered
      # world's bounds and lead studies
      - ${profile.out}/runs/calibrate
      - ${profile.out}/runs/cluttered
      # several followers: the group study's cells, runs, settings and trajectories (its GIF)
      - ${profile.out}/runs/multi_follower/summary.csv
      - ${profile.out}/runs/multi_follower/results.csv
      - ${profile.out}/runs/multi_follower/config.json
      - ${profile.out}/runs/multi_follower/trajectories.npz
    outs:
      - ${profile.out}/reports/numbers.json:
          cache: false
      - ${profile.out}/reports/study.md:
          cache: false
      - ${profile.out}/reports/study.html:
          cache: false
      - ${profile.out}/reports/figures:   # in git with study.md, so the report reads on GitHub
          cache: false

  # The few headline numbers `dvc metrics show` prints, one row per file (the file names the
  # number; stackguide.analysis.headline); the detail stays in the files they are read from.
  headline:
    wdir: ${profile.wdir}
    cmd: >-
      python stages/headline.py metrics=${profile.out}/metrics runs=${profile.out}/runs
      numbers=${profile.out}/reports/numbers.json out=${profile.out}/metrics/headline
    deps:
      - stages/headline.py
      - src/stackguide/__init__.py
      - src/stackguide/base
      - src/stackguide/analysis
      - src/stackguide/pipeline/__init__.py
      - src/stackguide/pipeline/cli.py
      - src/stackguide/pipeline/sweeps.py
      - src/stackguide/pipeline/tracking.py
      - conf/headline.yaml
      - ${profile.out}/metrics/prediction.json
      - ${profile.out}/metrics/ablation.json
      - ${profile.out}/runs/random_starts/summary.csv
      - ${profile.out}/runs/random_starts_geodesic/summary.csv
      - ${profile.out}/runs/random_starts_lead/summary.csv
      - ${profile.out}/runs/random_starts_lead_paper_like/summary.csv
      - ${profile.out}/runs/no_guidance/summary.csv
      - ${profile.out}/runs/robustness/summary.csv
      - ${profile.out}/runs/robustness_lead/summary.csv
      - ${profile.out}/runs/multi_follower/summary.csv
      - ${profile.out}/reports/numbers.json
    metrics:
      - ${profile.out}/metrics/headline/prediction_pos_err_10.json:
          cache: false
      - ${profile.out}/metrics/headline/ablation_pos_err_10.json:
          cache: false
      - ${profile.out}/metrics/headline/random_starts_success.json:
          cache: false
      - ${profile.out}/metrics/headline/random_starts_geodesic_success.json:
          cache: false
      - ${profile.out}/metrics/headline/random_starts_lead_success.json:
          cache: false
      - ${profile.out}/metrics/headline/random_starts_lead_paper_like_success.json:
          cache: false
      - ${profile.out}/metrics/headline/no_guidance_success.json:
          cache: false
      - ${profile.out}/metrics/headline/robustness_success.json:
          cache: false
      - ${profile.out}/metrics/headline/robustness_lead_success.json:
          cache: false
      - ${profile.out}/metrics/headline/multi_follower_k3_success.json:
          cache: false
      - ${profile.out}/metrics/headline/claims.json:
          cache: false
