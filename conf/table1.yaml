# Stage `table1`: python stages/table1.py [models=models] [out=reports/tables]
defaults:
  - table1_schema
  - common
  - _self_
models: models
out: reports/tables
