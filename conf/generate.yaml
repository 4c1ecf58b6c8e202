# Stage `generate`: python stages/generate.py [data.n=... data.length=... data.seed=... data.out=...]
defaults:
  - generate_schema
  - common
  - world: paper
  - follower: paper
  - data: paper
  - _self_
