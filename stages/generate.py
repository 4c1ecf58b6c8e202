"""Stage `generate`: N interactive trajectories of length S with the exact follower.

    python stages/generate.py data.n=10000 data.length=30 data.seed=0 data.out=data/interactions.npz
"""

import dataclasses
import logging
import time

from stackguide.base.io import md5
from stackguide.data import trajectories as datamod
from stackguide.data.config import GenerateConfig
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import flatten, tracked_run

log = logging.getLogger("stackguide.generate")


def run(cfg: GenerateConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    world, cost = cfg.world, cfg.follower
    record = dataclasses.asdict(cfg)
    del record["data"]["out"]  # the file describes its content, not where it was written
    with tracked_run("generate", cell=f"generate:{cfg.data.out}", run_name="generate",
                     params=flatten(record), tags={"out": cfg.data.out}):
        start = time.perf_counter()
        leader = cfg.data.leader.generator(world)
        data = datamod.generate(world, cost, cfg.data.n, cfg.data.length, cfg.data.seed, leader,
                                cfg.data.leader.goal_fraction, cfg.data.follower_start_half_width,
                                config=record)
        seconds = time.perf_counter() - start
        datamod.save(cfg.data.out, data)
        digest = md5(cfg.data.out)
        mlflow.set_tag("output_md5", digest)
        mlflow.log_metrics({"generate_seconds": seconds, "trajectories": data.n,
                            **{f"dropped_{k}": v for k, v in data.meta["dropped"].items()}})
        log.info("wrote %s: %d trajectories of %d steps in %.1f s (md5 %s, dropped %s)",
                 cfg.data.out, data.n, data.length, seconds, digest, data.meta["dropped"])


main = stage_main("generate", GenerateConfig, run)

if __name__ == "__main__":
    main()
