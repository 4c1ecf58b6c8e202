# Multirun jobs as SLURM jobs through submitit:  python stages/train.py -m hydra/launcher=slurm ...
# Set partition / account for your cluster on the command line, e.g.
#   hydra.launcher.partition=cpu hydra.launcher.additional_parameters.account=myproj
# Jobs need the same checkout and venv on a shared file system, and a shared tracking server:
#   export MLFLOW_TRACKING_URI=http://<server>:5000   (see README, "Scaling out").
defaults:
  - submitit_slurm
timeout_min: 60
cpus_per_task: 2
mem_gb: 8
nodes: 1
tasks_per_node: 1
submitit_folder: ${oc.env:TMPDIR,/tmp}/stackguide-submitit/%j
