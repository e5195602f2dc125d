"""The paper-protocol statistics and report (on synthetic runs: no training)."""

import json

import numpy as np
import pytest

from agents.validate import PAPER, block_stats, run_validation, solved_episode


def test_block_stats_mean_std_variance_cv():
    r = np.array([1, 3, 10, 10], float)
    b = block_stats(r, 2)
    np.testing.assert_allclose(b[0], [2.0, 1.0, 1.0, 0.5])
    np.testing.assert_allclose(b[1], [10.0, 0.0, 0.0, 0.0])


def test_solved_episode_is_the_first_full_window_reaching_the_threshold():
    r = [0] * 50 + [500] * 200
    # mean of the last 100 episodes first reaches 475 when 95 of them are 500
    assert solved_episode(r, 475, 100) == 50 + 95
    assert solved_episode([100] * 300, 475, 100) is None
    assert solved_episode([500] * 99, 475, 100) is None


def test_report_from_finished_runs(tmp_path):
    rng = np.random.default_rng(0)
    for p in PAPER:
        for algo in ("ac", "hybrid"):
            for seed in range(2):
                d = tmp_path / "runs" / f"{p.env_id}_{algo}_seed{seed}"
                d.mkdir(parents=True)
                level = p.threshold + 10 if algo == "hybrid" else p.threshold / 4
                returns = (level + rng.normal(0, 5, p.episodes)).tolist()
                (d / "result.json").write_text(json.dumps({"env_id": p.env_id, "algo": algo, "seed": seed, "returns": returns,
                                                          "steps": 1000, "train_seconds": 1.0, "wall_seconds": 1.0,
                                                          "eval_mean": level, "eval_std": 0.0, "eval_episodes": 100}))
    report = run_validation(tmp_path, report_only=True, log=lambda m: None)
    text = report.read_text()
    assert "## CartPole-v1: 1000 episodes, blocks of 100" in text and "## MountainCarContinuous-v0: 200 episodes, blocks of 20" in text
    assert "| hybrid | 2 | 2/2: 100, 100 |" in text and "| ac | 2 | 0/2: -, - |" in text
    assert "### CartPole-v1 — ac" in text and "| 901–1000 |" in text and "| 181–200 |" in text
    assert "The paper's claims against the spread" in text
    assert (tmp_path / "CartPole-v1.png").stat().st_size > 1000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["CartPole-v1"]["hybrid"]["block_means"][0]) == 10
