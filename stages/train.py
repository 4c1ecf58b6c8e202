"""Stage `train`: fit one learner of the follower's feedback dynamics, tracked in MLflow.

    python stages/train.py learner=koopman train.n=10000 seed=0 [data.path=...] [out=...]
    python stages/train.py -m learner=koopman,nn seed=0,1,2 [hydra/launcher=joblib]

The model folder defaults to models/<learner>/n<N>/s<seed>; see stackguide.training.
"""

from stackguide.pipeline import training
from stackguide.pipeline.cli import stage_main

training.register_configs()
main = stage_main("train", training.TrainConfig, training.run)

if __name__ == "__main__":
    main()
