# The slurm launcher's code path (submitit), run as local processes: for testing the cluster
# set-up on one machine.  python stages/train.py -m hydra/launcher=slurm_local ...
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
mem_gb: 4
nodes: 1
tasks_per_node: 1
submitit_folder: ${oc.env:TMPDIR,/tmp}/stackguide-submitit/%j
