# Multirun jobs as local processes (joblib/loky):  python stages/train.py -m hydra/launcher=joblib ...
# Two jobs at once; each job's torch threads are its share of train.threads (the run's budget,
# 2 = this machine's cores): train.threads // n_jobs = 1, or all of it for a sweep of one job
# (training.parallel_jobs: never more jobs at once than the sweep has). On a bigger machine
# give both, e.g.
#   hydra.launcher.n_jobs=4 train.threads=16        (4 jobs of 4 torch threads)
# This file shadows the plugin's config of the same name, so `hydra/launcher=joblib` (dvc.yaml)
# resolves to it; Hydra still checks it against the plugin's schema (JobLibLauncherConf).
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: 2
prefer: processes
