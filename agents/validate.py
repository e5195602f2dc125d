"""The seed paper's evaluation protocol (section 6), over several seeds.

CartPole-v1 for 1000 episodes (block statistics every 100) and MountainCarContinuous-v0 for
200 episodes (every 20), for each algorithm and seed, each run in its own process; then a
final 100-episode deterministic evaluation of every run. The report gives the block
tables (mean, std, variance, coefficient of variation of the episode returns), the
episode at which each run was solved (first time the mean of the last 100 training
episodes reaches the threshold), the final evaluation, plots, and the paper's claims
checked against the spread across seeds.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from .config import ALGORITHMS, ONLINE_ALGORITHMS


@dataclass(frozen=True)
class Protocol:
    env_id: str
    episodes: int
    block: int
    threshold: float
    window: int = 100  # "solved": mean over this many consecutive episodes >= threshold


PAPER = (Protocol("CartPole-v1", 1000, 100, 475.0), Protocol("MountainCarContinuous-v0", 200, 20, 90.0))
QUICK = (Protocol("CartPole-v1", 100, 20, 475.0), Protocol("MountainCarContinuous-v0", 10, 5, 90.0))


def run_one(env_id: str, algo: str, seed: int, episodes: int, run_dir: str, eval_episodes: int) -> dict[str, Any]:
    """One training run + its final deterministic evaluation (runs in a worker process)."""
    import torch

    import agents

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    result = agents.train(env_id, algo, seed=seed, episodes=episodes, out_dir=run_dir, progress=False, tensorboard=False)
    policy = agents.load_policy(result.checkpoint)
    final = agents.evaluate(policy, episodes=eval_episodes, seed=1_000_000)
    record = {"env_id": env_id, "algo": algo, "seed": seed, "returns": result.episode_returns, "steps": result.steps,
              "train_seconds": result.train_seconds, "wall_seconds": time.perf_counter() - t0,
              "eval_mean": float(final.mean()), "eval_std": float(final.std()), "eval_episodes": eval_episodes}
    Path(run_dir, "result.json").write_text(json.dumps(record))
    return record


def run_validation(out_dir: str | Path, seeds: int = 5, quick: bool = False, workers: int = 2, algos=ALGORITHMS,
                   env_ids: tuple[str, ...] | None = None, log: Callable[[str], None] = print, report_only: bool = False,
                   mapper: Callable[[Callable, list[tuple]], Iterable[dict]] | None = None) -> Path:
    """Run (or complete: finished runs with a result.json are reused) the protocol and
    write out_dir/report.md with PNG plots. Returns the report path. With report_only,
    nothing is trained: the report covers whatever finished runs out_dir holds.
    `mapper(run_one, arg_tuples)`, if given, runs the runs instead of a process pool and
    yields their records as they finish (e.g. as Ray tasks: `drivesim validate --ray`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    protocols = [p for p in (QUICK if quick else PAPER) if env_ids is None or p.env_id in env_ids]
    eval_episodes = 10 if quick else 100
    records: list[dict] = []
    jobs = []
    if report_only:
        for done in sorted((out / "runs").glob("*/result.json")):
            rec = json.loads(done.read_text())
            p = next((p for p in protocols if p.env_id == rec["env_id"]), None)
            if p is not None and rec["algo"] in algos and len(rec["returns"]) == p.episodes and rec["eval_episodes"] == eval_episodes:
                records.append(rec)
        seeds = max((r["seed"] + 1 for r in records), default=0)
        report = write_report(out, protocols, records, seeds, quick)
        log(f"validate: report {report} ({len(records)} runs)")
        return report
    for p in protocols:
        for algo in algos:
            for seed in range(seeds):
                run_dir = out / "runs" / f"{p.env_id}_{algo}_seed{seed}"
                done = run_dir / "result.json"
                if done.is_file():
                    rec = json.loads(done.read_text())
                    if len(rec["returns"]) == p.episodes and rec["eval_episodes"] == eval_episodes:
                        records.append(rec)
                        continue
                # online runs are the slow ones: start them first
                cost = (p.episodes * (10 if algo in ONLINE_ALGORITHMS else 1)) * (3 if "Mountain" in p.env_id else 1)
                jobs.append((cost, (p.env_id, algo, seed, p.episodes, str(run_dir), eval_episodes)))
    jobs.sort(key=lambda j: -j[0])
    if jobs:
        log(f"validate: {len(jobs)} runs on {workers} {'Ray task(s) at a time' if mapper else 'worker process(es)'} ({len(records)} reused)")
        t0 = time.perf_counter()
        for i, rec in enumerate((mapper or _process_pool(workers))(run_one, [args for _, args in jobs]), 1):
            records.append(rec)
            log(f"  [{i}/{len(jobs)}] {rec['env_id']} {rec['algo']} seed {rec['seed']}: last-{min(100, len(rec['returns']))} mean "
                f"{np.mean(rec['returns'][-100:]):.1f}, final eval {rec['eval_mean']:.1f}  ({time.perf_counter() - t0:.0f} s)")
    report = write_report(out, protocols, records, seeds, quick)
    log(f"validate: report {report}")
    return report


def _process_pool(workers: int) -> Callable[[Callable, list[tuple]], Iterator[dict]]:
    """The default mapper: fn(*args) for each tuple in `workers` spawned processes, as they finish."""
    def run(fn: Callable, arg_tuples: list[tuple]) -> Iterator[dict]:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(fn, *args) for args in arg_tuples]):
                yield fut.result()
    return run


# ----- statistics ---------------------------------------------------------------------
def block_stats(returns: np.ndarray, block: int) -> np.ndarray:
    """(n_blocks, 4): mean, std, variance, CV (std / |mean|) of each block of episodes."""
    r = np.asarray(returns, np.float64)
    rows = []
    for start in range(0, len(r) - block + 1, block):
        b = r[start:start + block]
        m, s = b.mean(), b.std()
        rows.append((m, s, s * s, s / abs(m) if m != 0 else float("inf")))
    return np.array(rows)


def solved_episode(returns, threshold: float, window: int) -> int | None:
    """First episode (1-based) at which the mean of the last `window` episodes >= threshold."""
    r = np.asarray(returns, np.float64)
    if len(r) < window:
        return None
    c = np.convolve(r, np.ones(window) / window, mode="valid")
    hit = np.flatnonzero(c >= threshold)
    return int(hit[0] + window) if len(hit) else None


def moving_average(x, w: int) -> np.ndarray:
    x = np.asarray(x, np.float64)
    c = np.cumsum(np.insert(x, 0, 0.0))
    out = np.empty_like(x)
    for i in range(len(x)):
        lo = max(0, i + 1 - w)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def _ms(values, fmt="{:.1f}") -> str:
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return "n/a"
    return (fmt + " ± " + fmt).format(v.mean(), v.std()) if len(v) > 1 else fmt.format(v[0])


# ----- report -------------------------------------------------------------------------
def write_report(out: Path, protocols, records: list[dict], seeds: int, quick: bool) -> Path:
    lines = ["# The seed paper's protocol, reproduced over seeds", ""]
    lines += [f"Generated by `drivesim validate --out {out}{' --quick' if quick else ''}` (the number of seeds of each algorithm is in its table). "
              "Each cell *a ± b* is the mean ± standard deviation **across seeds** of the per-seed statistic; "
              "block statistics are over the training episodes of the block (stochastic policy, as in the paper). "
              "Solved: first episode at which the mean of the last 100 training episodes reaches the threshold. "
              "Final evaluation: the trained policy, deterministic, 100 episodes (seeds 1,000,000 + i).", ""]
    claims: dict[str, dict] = {}
    for p in protocols:
        recs = {a: sorted([r for r in records if r["env_id"] == p.env_id and r["algo"] == a], key=lambda r: r["seed"]) for a in ALGORITHMS}
        recs = {a: rs for a, rs in recs.items() if rs}
        if not recs:
            continue
        lines += [f"## {p.env_id}: {p.episodes} episodes, blocks of {p.block}, solved at {p.threshold:g}", ""]
        lines += ["| algorithm | seeds | solved (episode per seed) | last-block mean | whole-run CV | final eval (deterministic, per seed) | final eval mean | env steps | wall s / run |",
                  "|---|---|---|---|---|---|---|---|---|"]
        summary = {}
        for a, rs in recs.items():
            sol = [solved_episode(r["returns"], p.threshold, min(p.window, p.episodes)) for r in rs]
            bs = [block_stats(r["returns"], p.block) for r in rs]
            last = [b[-1, 0] for b in bs]
            cv = [np.std(r["returns"]) / abs(np.mean(r["returns"])) if np.mean(r["returns"]) else np.inf for r in rs]
            evals = [r["eval_mean"] for r in rs]
            summary[a] = {"solved": sol, "blocks": bs, "evals": evals, "cv": cv, "block": p.block}
            lines.append(f"| {a} | {len(rs)} | {sum(s is not None for s in sol)}/{len(rs)}: {', '.join('-' if s is None else str(s) for s in sol)} | "
                         f"{_ms(last)} | {_ms(cv, '{:.2f}')} | {', '.join(f'{e:.1f}' for e in evals)} | {_ms(evals)} | "
                         f"{_ms([r['steps'] for r in rs], '{:.0f}')} | {_ms([r['wall_seconds'] for r in rs], '{:.0f}')} |")
        lines.append("")
        png = _plot(out, p, recs)
        if png:
            lines += [f"![{p.env_id}]({png.name})", ""]
        for a, rs in recs.items():
            bs = summary[a]["blocks"]
            n_blocks = min(len(b) for b in bs)
            lines += [f"### {p.env_id} — {a}", "", "| episodes | mean | std | variance | CV |", "|---|---|---|---|---|"]
            for k in range(n_blocks):
                col = lambda j: [b[k, j] for b in bs]  # noqa: E731
                lines.append(f"| {k * p.block + 1}–{(k + 1) * p.block} | {_ms(col(0))} | {_ms(col(1))} | {_ms(col(2), '{:.0f}')} | {_ms(col(3), '{:.2f}')} |")
            lines.append("")
        claims[p.env_id] = summary
    lines += _claims(claims, protocols)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    (out / "summary.json").write_text(json.dumps({env: {a: {"solved": s["solved"], "evals": s["evals"], "cv": s["cv"],
                                                            "block_means": [b[:, 0].tolist() for b in s["blocks"]]}
                                                        for a, s in d.items()} for env, d in claims.items()}, indent=1))
    return path


def _claims(claims: dict, protocols) -> list[str]:
    lines = ["## The paper's claims against the spread", ""]
    cp, mc = claims.get("CartPole-v1"), claims.get("MountainCarContinuous-v0")

    def blocks_mean(s, lo=0, hi=None):
        return [float(np.mean(b[lo:hi, 0])) for b in s["blocks"]]

    def cv_after(s, lo):
        return [float(np.mean(b[lo:, 3][np.isfinite(b[lo:, 3])])) if np.isfinite(b[lo:, 3]).any() else np.nan for b in s["blocks"]]

    if cp:
        n = min(len(b) for s in cp.values() for b in s["blocks"])
        half = n // 2
        if "ac" in cp:
            lines.append(f"- *Vanilla actor-critic plateaus (about 60) on CartPole.* `ac` block means over the second half of training: "
                         f"{_ms(blocks_mean(cp['ac'], half))} (per seed: {', '.join(f'{x:.0f}' for x in blocks_mean(cp['ac'], half))}); "
                         f"solved by {sum(x is not None for x in cp['ac']['solved'])}/{len(cp['ac']['solved'])} seeds.")
        for a in ("hybrid-online", "hybrid"):
            if a in cp:
                k = int(n * 0.4)
                lines.append(f"- *The hybrid reaches about 200 from episode 400 on.* `{a}` block means from episode "
                             f"{k * cp[a]['block'] + 1} on: {_ms(blocks_mean(cp[a], k))}; solved by "
                             f"{sum(x is not None for x in cp[a]['solved'])}/{len(cp[a]['solved'])} seeds.")
        if "ac" in cp:
            for a in ("hybrid-online", "hybrid"):
                if a in cp:
                    lines.append(f"- *Lower CV for the hybrid (\"consistent policy update\").* Mean block CV over the second half: "
                                 f"`ac` {_ms(cv_after(cp['ac'], half), '{:.2f}')} vs `{a}` {_ms(cv_after(cp[a], half), '{:.2f}')}.")
    if mc:
        for a in ALGORITHMS:
            if a not in mc:
                continue
            s = mc[a]
            best = [float(b[:, 0].max()) for b in s["blocks"]]
            last = [float(b[-1, 0]) for b in s["blocks"]]
            first_good = [next((k for k, v in enumerate(b[:, 0]) if v >= 80), None) for b in s["blocks"]]
            collapsed = [bb >= 80 and lb < bb - 30 for bb, lb in zip(best, last)]
            lines.append(f"- MountainCarContinuous `{a}`: best block mean {_ms(best)}, last block mean {_ms(last)}; "
                         f"first block with mean >= 80 (per seed): {', '.join('-' if k is None else str(k + 1) for k in first_good)}; "
                         f"collapsed (best block >= 80, last block 30 below it): {sum(collapsed)}/{len(collapsed)} seeds; "
                         f"final deterministic eval {_ms(s['evals'])}.")
        if "ac" in mc and "hybrid-online" in mc:
            lines.append(f"- *Hybrid steadier on MountainCarContinuous (lower CV).* Mean block CV: `ac` {_ms(cv_after(mc['ac'], 0), '{:.2f}')} "
                         f"vs `hybrid-online` {_ms(cv_after(mc['hybrid-online'], 0), '{:.2f}')}"
                         + (f" vs `hybrid` {_ms(cv_after(mc['hybrid'], 0), '{:.2f}')}" if "hybrid" in mc else "") +
                         " (CV is unstable where block means are near 0, as they are in the do-nothing regime).")
    lines.append("")
    return lines


def _plot(out: Path, p: Protocol, recs: dict) -> Path | None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover
        return None
    fig, axes = plt.subplots(1, len(recs), figsize=(4.2 * len(recs), 3.4), sharey=True, squeeze=False)
    for ax, (a, rs) in zip(axes[0], recs.items()):
        n = min(len(r["returns"]) for r in rs)
        raw = np.array([r["returns"][:n] for r in rs])
        ma = np.array([moving_average(x, p.block) for x in raw])
        ep = np.arange(1, n + 1)
        for x in raw:
            ax.plot(ep, x, color="0.75", lw=0.4, alpha=0.6)
        m, s = ma.mean(0), ma.std(0)
        ax.fill_between(ep, ma.min(0), ma.max(0), color="C0", alpha=0.15, label="min–max across seeds")
        ax.fill_between(ep, m - s, m + s, color="C0", alpha=0.3, label="±1 std across seeds")
        ax.plot(ep, m, color="C0", lw=1.6, label=f"moving average ({p.block} ep), mean of seeds")
        ax.axhline(p.threshold, color="C3", ls="--", lw=0.8, label=f"solved ({p.threshold:g})")
        ax.set_title(f"{a} ({len(rs)} seeds)")
        ax.set_xlabel("episode")
    axes[0][0].set_ylabel("episode return")
    axes[0][0].legend(fontsize=6, loc="best")
    fig.suptitle(p.env_id)
    fig.tight_layout()
    path = out / f"{p.env_id}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
