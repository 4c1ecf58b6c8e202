# Learned-model planner (paper eq. 10) with the nn model at model.path.
defaults:
  - /planner_base/learned@_here_
  - _self_
name: nn
learner: nn
solver:
  name: fatrop          # the tanh MLP is nonlinear: SQP needed the IPOPT retry on 126 of 150
                        # steps from A (141 ms median); FATROP solved every step, 26 ms median
  jit: false            # jit of a 10-30-30-4 MLP composed 5 times with its exact Hessian
                        # took 199 s of gcc (0.7 s to build without jit); docs/results.md
