# @package _global_
# Hydra settings shared by every stage: no timestamped run folders or log files in the tree.
defaults:
  - override /hydra/job_logging: console
  - override /hydra/hydra_logging: none
hydra:
  output_subdir: null
  run:
    dir: .
  sweep:
    dir: ${oc.env:TMPDIR,/tmp}/stackguide-hydra/${hydra.job.name}
    subdir: ${hydra.job.num}
  job:
    chdir: false
