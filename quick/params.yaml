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
  learners: [koopman, nn, dmd, edmdc]
  sizes: [1000]
  seeds: 0,1
  ablation_n: 1000
  ablation_seeds: 0
guide:
  learned: [koopman, nn, dmd, edmdc]
  starts: [A, B, C]
  n: 1000
  seed: 0
