"""`drivesim validate`: the seed paper's protocol for all four algorithms over seeds."""

from __future__ import annotations

import os

from drivesim_cli import CLIError
from drivesim_cli.ray_support import add_ray_arguments, session


def add_validate_parser(sub) -> None:
    from agents import ALGORITHMS

    p = sub.add_parser("validate", help="the seed paper's protocol on CartPole and MountainCarContinuous",
                       description="CartPole-v1 (1000 episodes, blocks of 100) and MountainCarContinuous-v0 (200 episodes, "
                                   f"blocks of 20) for {', '.join(ALGORITHMS)} over N seeds, seeds in parallel processes; "
                                   "writes DIR/report.md with block tables, solved episodes, a final 100-episode deterministic "
                                   "evaluation and PNG plots. Finished runs in DIR are reused, so an interrupted run can be completed.")
    p.add_argument("--out", required=True, help="output directory (report.md, *.png, runs/)")
    p.add_argument("--seeds", type=int, default=None, help="seeds per algorithm (default 5, or 2 with --quick)")
    p.add_argument("--quick", action="store_true", help="a minutes-long smoke version (short budgets, 10-episode evaluation)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel processes (default: min(2, cores)); with --ray, Ray tasks at a time (default: the cluster's CPUs)")
    p.add_argument("--algos", default=",".join(ALGORITHMS), help="comma-separated subset of the algorithms")
    p.add_argument("--envs", default="CartPole-v1,MountainCarContinuous-v0", help="comma-separated subset of the two envs")
    p.add_argument("--report-only", action="store_true", help="train nothing: write the report from the finished runs in DIR")
    add_ray_arguments(p)
    p.set_defaults(func=run_validate)


def run_validate(args) -> int:
    from agents import ALGORITHMS
    from agents.validate import PAPER, run_validation

    if args.seeds is None:
        args.seeds = 2 if args.quick else 5
    if args.seeds <= 0 or (args.workers is not None and args.workers <= 0):
        raise CLIError("--seeds and --workers must be positive")
    algos = tuple(a.strip() for a in args.algos.split(",") if a.strip())
    bad = [a for a in algos if a not in ALGORITHMS]
    if bad:
        raise CLIError(f"unknown algorithm {bad[0]!r}; choose from {', '.join(ALGORITHMS)}")
    envs = tuple(e.strip() for e in args.envs.split(",") if e.strip())
    known = {p.env_id for p in PAPER}
    bad = [e for e in envs if e not in known]
    if bad:
        raise CLIError(f"unknown env {bad[0]!r} for validate; the protocol covers {', '.join(sorted(known))}")
    with session(None if args.report_only else args.ray) as ray_session:  # with --ray: one Ray task per run
        workers = ray_session.workers(args.workers) if ray_session else (args.workers or min(2, os.cpu_count() or 1))
        run_validation(args.out, seeds=args.seeds, quick=args.quick, workers=workers, algos=algos, env_ids=envs,
                       report_only=args.report_only, mapper=ray_session.mapper(workers) if ray_session else None)
    return 0
