"""`drivesim scenarios` (list the registry) and `drivesim regress` (run a suite as a regression test)."""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from drivesim_cli import CLIError
from drivesim_cli.checkpoints import resolve_checkpoint, shipped_name, split_checkpoints
from drivesim_cli.checks import writable_file
from drivesim_cli.ray_support import add_ray_arguments, session


# -- drivesim scenarios ---------------------------------------------------------------

def add_scenarios_parser(subparsers) -> None:
    p = subparsers.add_parser("scenarios", help="list the scenario registry",
                              description="List every scenario in the registry (drivesim situations and "
                                          "highway-env scenarios) with a one-line description, and the built-in suites.")
    p.add_argument("--family", choices=["drivesim", "highway-env"], help="only this family")
    p.set_defaults(func=run_scenarios)


def run_scenarios(args) -> int:
    import scenarios
    from scenarios.registry import builtin_suite_names

    try:
        items = scenarios.list_scenarios(family=args.family)
        suites = [scenarios.load_suite(n) for n in builtin_suite_names()]
    except scenarios.ScenarioError as err:
        raise CLIError(str(err)) from None
    width = max((len(s.name) for s in items), default=8)
    fam = max((len(s.family) for s in items), default=8)
    print(f"{'NAME'.ljust(width)}  {'FAMILY'.ljust(fam)}  DESCRIPTION")
    for s in items:
        print(f"{s.name.ljust(width)}  {s.family.ljust(fam)}  {s.description}")
    print()
    print("use: scenarios.make(NAME), gymnasium.make('scenarios:scenario/NAME-v0'), drivesim train --env scenario:NAME")
    if suites and args.family is None:
        print()
        print("suites (drivesim regress --suite NAME):")
        for s in suites:
            print(f"  {s.name}: {len(s.scenarios)} scenarios. {s.description}")
    return 0


# -- drivesim regress -----------------------------------------------------------------

def add_regress_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "regress", help="run a scenario suite as a regression test",
        description="Run every scenario of a suite on its seeds in parallel processes, check the success "
                    "criteria, compare the metrics and trajectory hashes with a baseline, print a table, "
                    "write JSON / JUnit XML and exit 1 on any failure or regression.")
    p.add_argument("--suite", default=None, metavar="FILE|NAME",
                   help="a suite file, a built-in suite name, or a single scenario "
                        "(default: builtin; with --checkpoint pretrained, the pretrained driver's suite)")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--driver", choices=["reference", "random", "zero"], default=None,
                     help="a built-in driver (default: reference)")
    who.add_argument("--checkpoint", metavar="PATH",
                     help="drive with a trained checkpoint (agents.load_policy), or 'pretrained' for the shipped driver; "
                          "several, comma-separated, drive as one: the mean of their actions (an ensemble)")
    p.add_argument("--baseline", metavar="FILE",
                   help="compare with this baseline (default: the suite's, when recorded with the same driver)")
    p.add_argument("--update-baseline", action="store_true",
                   help="write the measured runs as the new baseline (atomically) instead of comparing; only when every "
                        "run passed its criteria and the driver is the baseline's (else the file is left as it was)")
    p.add_argument("--force", action="store_true",
                   help="with --update-baseline: write it even with failed runs, another driver or entries dropped, "
                        "printing what it replaces")
    p.add_argument("--junit", metavar="FILE", help="write JUnit XML here")
    p.add_argument("--json", metavar="FILE",
                   help="write the full result as JSON here (default: runs/regress/SUITE.DRIVER.json)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"parallel processes (default: {min(2, os.cpu_count() or 1)}); with --ray, Ray tasks at a time "
                        "(default: the cluster's CPUs)")
    p.add_argument("--no-hash", action="store_true", help="do not compare trajectory hashes")
    p.add_argument("--report", metavar="DIR",
                   help="write a static HTML report to DIR/index.html (trajectory pictures, plots, clips of the failing runs)")
    p.add_argument("--clips", choices=["failing", "all", "none"], default="failing",
                   help="with --report: clips of the failing or regressed runs (default), of every run, or none")
    p.add_argument("--repeat", type=int, default=1, metavar="K",
                   help="run every (scenario, seed) K times: nondeterminism (hashes that disagree) fails the run; "
                        "pass rate per scenario, flaky scenarios flagged")
    p.add_argument("-q", "--quiet", action="store_true", help="no per-run progress lines")
    add_ray_arguments(p)
    p.set_defaults(func=run_regress)


def _checkpoint_policy(paths: tuple[str, ...], env):
    """Driver factory for a checkpoint, or an ensemble of several driven as one by their mean
    action (module level, so that worker processes can unpickle it). An env of other spaces than
    the checkpoints' (agents.check_compatible, here in the CLI because scenarios never imports
    agents) is not applicable: the run is skipped."""
    import agents
    from scenarios.drivers import NotApplicable

    members = [agents.load_policy(path) for path in paths]
    try:
        for policy in members:
            agents.check_compatible(policy, env, env.spec.id if env.spec else "this scenario's env")
    except agents.CheckpointError as err:
        raise NotApplicable(str(err)) from None
    return agents.MeanPolicy.of(members)


def _checkpoint_driver(spec: str):
    from scenarios import Driver

    from agents import load_policy

    from drivesim import observation_settings

    names = split_checkpoints(spec, "--checkpoint")
    paths, settings = [], None
    for name in names:
        p = resolve_checkpoint(name)
        try:
            policy = load_policy(str(p))  # fail early, in this process, on a bad file
        except Exception as err:  # noqa: BLE001
            raise CLIError(f"--checkpoint {name}: cannot load: {err}") from None
        # the readings it was trained with (observe_motion...) are added to every drivesim scenario's env
        readings = tuple(sorted(observation_settings(policy.env_kwargs).items()))
        if settings is not None and readings != settings:
            raise CLIError(f"--checkpoint {spec}: {name} was trained with other readings than {names[0]}'s "
                           f"({dict(readings)} against {dict(settings)}); an ensemble's members must see the same "
                           "observation")
        paths.append(p.resolve())
        settings = readings
    # a shipped checkpoint is named as such, so that its suite's baseline matches it
    name = shipped_name(spec) or ("checkpoint" if len(paths) == 1 else "ensemble")
    return Driver(name, functools.partial(_checkpoint_policy, tuple(str(p) for p in paths)), settings)


def run_regress(args) -> int:
    from drivesim_cli.portable import pin

    pin()  # before torch loads: trajectories (and their hashes) the same on every CPU as in the baselines
    import dataclasses

    import scenarios
    from scenarios.baseline import load_baseline
    from scenarios.html_report import ReportError, check_report_dir, write_report
    from scenarios.repeat import run_repeated
    from scenarios.report import format_table, write_json, write_junit
    from scenarios.runner import run_suite

    if args.workers is not None and args.workers < 1:
        raise CLIError("--workers must be at least 1")
    if args.repeat < 1:
        raise CLIError(f"--repeat must be at least 1, got {args.repeat}")
    if args.report:
        try:
            check_report_dir(args.report)  # before any run
        except ReportError as err:
            raise CLIError(str(err)) from None
    if args.suite is None:
        args.suite = "pretrained" if args.checkpoint and shipped_name(args.checkpoint) == "pretrained" else "builtin"
    try:
        suite = scenarios.load_suite(args.suite)
    except scenarios.ScenarioError as err:
        raise CLIError(str(err)) from None
    if args.no_hash:
        suite = dataclasses.replace(suite, check_hash=False)
    driver = _checkpoint_driver(args.checkpoint) if args.checkpoint else (args.driver or "reference")
    dname = driver.name if args.checkpoint else driver

    notes = []
    baseline = None
    old_baseline = None
    baseline_path = args.baseline or suite.baseline
    if args.force and not args.update_baseline:
        raise CLIError("--force applies to --update-baseline only")
    json_path = args.json or str(Path("runs") / "regress" / f"{suite.name}.{dname}.json")
    writable_file(json_path, "--json")
    if args.junit:
        writable_file(args.junit, "--junit")
    if args.update_baseline:
        if not baseline_path:
            raise CLIError(f"--update-baseline: suite {suite.name!r} names no baseline file; give --baseline FILE")
        writable_file(baseline_path, "--baseline")
        old_baseline = _old_baseline(baseline_path, dname, args.force)
    elif args.baseline:
        try:
            baseline = load_baseline(args.baseline)
        except scenarios.ScenarioError as err:
            raise CLIError(str(err)) from None
        if baseline.get("driver") != dname:
            notes.append(f"baseline {args.baseline} was recorded with driver {baseline.get('driver')!r}, "
                         f"this run uses {dname!r}")
    elif baseline_path:
        if not Path(baseline_path).exists():
            notes.append(f"no baseline at {baseline_path} yet (create it with --update-baseline)")
        else:
            try:
                candidate = load_baseline(baseline_path)
            except scenarios.ScenarioError as err:
                raise CLIError(str(err)) from None
            if candidate.get("driver") == dname:
                baseline = candidate
            else:
                notes.append(f"the suite's baseline was recorded with driver {candidate.get('driver')!r}: "
                             f"not compared for driver {dname!r} (criteria still apply)")

    def progress(r, done, total):
        if not args.quiet:
            print(f"[{done}/{total}] {r.key}: {r.status.upper()} ({r.wall_time:.1f} s)", file=sys.stderr, flush=True)

    record = bool(args.report)
    with session(args.ray) as ray_session:  # with --ray: one Ray task per (scenario, seed)
        args.workers = ray_session.workers(args.workers) if ray_session else (args.workers or min(2, os.cpu_count() or 1))
        mapper = ray_session.mapper(args.workers) if ray_session else None
        if args.repeat > 1:
            result = run_repeated(suite, driver=driver, repeat=args.repeat, workers=args.workers, baseline=baseline,
                                  progress=progress, record=record, mapper=mapper)
        else:
            result = run_suite(suite, driver=driver, workers=args.workers, baseline=baseline, progress=progress,
                               record=record, mapper=mapper)
    if result.runs and all(r.status == "n/a" for r in result.runs):
        why = result.runs[0].notes[0] if result.runs[0].notes else ""
        raise CLIError(f"driver {dname!r} can drive no scenario of suite {suite.name!r} ({why})")
    if baseline is not None:
        result.baseline = str(args.baseline or baseline_path)
    result.notes.extend(notes)
    refused = args.update_baseline and not _update_baseline(baseline_path, result, old_baseline, args.force)

    try:
        write_json(json_path, result)
        if args.junit:
            write_junit(args.junit, result)
    except OSError as err:
        raise CLIError(f"cannot write the report: {err}") from None
    print(format_table(result))
    print(f"wrote {json_path}" + (f" and {args.junit}" if args.junit else ""))
    if args.report:
        try:
            rep = write_report(args.report, result, suite, driver, baseline=baseline, clips=args.clips,
                               workers=args.workers, repeat=result.repeat)
        except (ReportError, OSError) as err:
            raise CLIError(f"cannot write the report: {err}") from None
        print(f"wrote {rep['path']} ({rep['bytes'] / 1e6:.1f} MB, {rep['images']} pictures, {rep['clips']} clips, "
              f"built in {rep['seconds']:.1f} s)")
    return 1 if result.failures or refused else 0


def _old_baseline(path: str, dname: str, force: bool) -> dict | None:
    """The baseline an update would replace (None if there is none yet); refuses up front,
    before the suite runs, to replace another driver's baseline without --force."""
    import scenarios
    from scenarios.baseline import load_baseline

    if not Path(path).exists():
        return None
    try:
        old = load_baseline(path)
    except scenarios.ScenarioError as err:
        if force:
            print(f"drivesim regress: --force: replacing an unreadable baseline ({err})", file=sys.stderr)
            return None
        raise CLIError(f"{err}; not replacing it (--force replaces it)") from None
    if old.get("driver") != dname and not force:
        raise CLIError(f"--update-baseline: {path} was recorded with driver {old.get('driver')!r}, this run uses "
                       f"{dname!r}; not replacing it (give another --baseline FILE, or --force)")
    return old


def _update_baseline(path: str, result, old: dict | None, force: bool) -> bool:
    """Write the new baseline if nothing would be lost (or --force); say why not otherwise."""
    from scenarios.baseline import baseline_dict, describe_replacement, update_problems, write_json_atomic

    problems = update_problems(result, old)
    if problems and not force:
        result.notes.append(f"baseline {path} NOT updated (left as it was; --force writes it anyway): " + "; ".join(problems))
        return False
    data = baseline_dict(result)
    if problems:
        print("drivesim regress: --force: writing the baseline despite: " + "; ".join(problems), file=sys.stderr)
    if force:
        print("\n".join(describe_replacement(old, data)), file=sys.stderr)
    write_json_atomic(path, data, allow_nan=False)
    result.notes.append(f"wrote baseline {path} ({len(data['runs'])} runs, driver {result.driver!r})")
    return True
