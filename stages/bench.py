"""Stage `bench`: planning time per step of every planner under every leader problem, in one
process and one thread, interleaved by start (stackguide.bench.timing).

    python stages/bench.py [random.count=20] [random.seed=2027] [models.dir=models] [out=metrics]

Writes into ``<out>/`` (both or neither): ``bench.json`` (per problem and planner the pooled
median, p95 and max of the whole ``plan()`` call [ms] and the runs reached; every ratio of
medians with its bootstrap interval over starts; the machine's cores and load) and
``bench_steps.csv`` (one row per step: order, start, problem, planner, step, plan_ms,
solver_ms, status, reason). One MLflow run (experiment ``bench``) with the medians and ratios.
"""

import logging

from stackguide.base.io import atomic_files, write_json
from stackguide.bench.timing import NS_DIGITS, STAGE, BenchConfig, run_bench, summarize
from stackguide.pipeline.cli import stage_main
from stackguide.pipeline.tracking import tracked_run

log = logging.getLogger("stackguide.bench")


def run(cfg: BenchConfig) -> None:
    import mlflow  # heavy: see stackguide.pipeline.tracking
    import pandas as pd  # after the package's import (its CPU kernel pins)

    pairs = cfg.pairs()
    with tracked_run(STAGE, cell=f"{STAGE}:{cfg.out}", run_name=STAGE,
                     params={"pairs": len(pairs), "random_starts": cfg.random.count,
                             "random_seed": cfg.random.seed, "named": list(cfg.named)}):
        rows, machine = run_bench(cfg)
        summary = summarize(cfg, rows, machine)
        with atomic_files(cfg.out) as tmp:
            pd.DataFrame(rows).to_csv(tmp / "bench_steps.csv", index=False,
                                      float_format=f"%.{NS_DIGITS}f")
            write_json(tmp / "bench.json", summary)
        metrics = {f"{problem}.{name}.median_ms": v["median_ms"]
                   for problem, named in summary["planners"].items() for name, v in named.items()}
        metrics |= {f"lead_over_paper.{name}": v["ratio"]
                    for name, v in summary["lead_over_paper"].items()}
        mlflow.log_metrics(metrics | {"seconds": machine["seconds"]})
    for problem, named in summary["planners"].items():
        for name, v in named.items():
            log.info("%s/%s: median %.2f ms, p95 %.2f ms over %d steps, reached %d/%d", problem,
                     name, v["median_ms"], v["p95_ms"], v["steps"], v["reached"], v["runs"])
    log.info("%d closed loops in %.0f s (load %.2f -> %.2f) -> %s/bench.json",
             len(pairs) * len(summary["starts"]), machine["seconds"], machine["load_before"][0],
             machine["load_after"][0], cfg.out)


main = stage_main(STAGE, BenchConfig, run)

if __name__ == "__main__":
    main()
