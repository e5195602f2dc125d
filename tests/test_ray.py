"""Training, evaluation and regression on a local Ray instance (`--ray local`, 2 CPUs).

All Ray tests share one xdist group (`--dist loadgroup`): they run one after another in
one pytest worker, so two Ray instances never compete for the 2 cores. This module starts
Ray once for all its tests.
"""

import json
import os
import signal
import textwrap

import gymnasium as gym
import numpy as np
import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # read at `import ray`: bind to loopback

import agents  # noqa: E402
import scenarios  # noqa: E402
from agents.checkpoint import load_checkpoint  # noqa: E402
from agents.distributed import RayCollector, ray_collector_factory, sub_env_seeds  # noqa: E402
from agents.rollout import make_vector_env  # noqa: E402
from drivesim_cli import main  # noqa: E402
from drivesim_cli.checkpoints import resolve_checkpoint  # noqa: E402
from drivesim_cli.ray_support import session  # noqa: E402

pytestmark = [pytest.mark.xdist_group("ray"), pytest.mark.slow]


@pytest.fixture(scope="module")
def ray_session():
    with session("local", num_cpus=2) as s:  # the code path of `--ray local`
        yield s


def _act(obs, episode_start):
    """A deterministic policy of the observation (so a wrong observation changes the actions),
    a bad one: it pushes the pole over, so that episodes end within the rollout."""
    a = (np.asarray(obs)[:, 2] < 0).astype(np.int64)
    return a, a, {}


def _rollout(seed: int, workers: int, steps: int = 60):
    """A rollout, what the collector describes, and a rollout during which worker 1 is killed."""
    log, calls = [], []
    collector = RayCollector("CartPole-v1", None, 4, seed=seed, workers=workers, log=log.append)

    def act_and_kill(obs, start):
        calls.append(1)
        if len(calls) == 10:  # mid-rollout, after 9 steps
            os.kill(collector.where()[1]["pid"], signal.SIGKILL)
        return _act(obs, start)

    try:
        rollout, described = collector.collect(_act, steps), collector.describe()
        return rollout, described, (collector.collect(act_and_kill, steps), collector.describe(), log)
    finally:
        collector.close()


def test_sub_envs_are_seeded_per_worker_and_step_as_local_envs(ray_session):
    rollout, described, (after_kill, described_after, log) = _rollout(seed=11, workers=2)
    assert described == {"kind": "ray", "workers": 2, "envs_per_worker": [2, 2], "restarts": 0}
    assert len({tuple(o) for o in rollout.obs[0]}) == 4, "two sub-envs share a seed"
    assert rollout.dones.sum() >= 2, "the rollout should cross episode ends"
    # sub-env j of worker w is a local env reset with sub_env_seeds(seed, w, .)[j] and fed the same
    # actions, step for step (so the run is reproducible for this worker count, in any process)
    for w in range(2):
        for j, seed in enumerate(sub_env_seeds(11, w, 2)):
            k = 2 * w + j
            local = make_vector_env("CartPole-v1", None, 1)
            obs, _ = local.reset(seed=[seed])
            for t in range(len(rollout.obs)):
                np.testing.assert_allclose(rollout.obs[t, k], obs[0], rtol=0, atol=0)
                obs, r, te, tr, info = local.step(rollout.actions[t, k:k + 1])
                assert (rollout.rewards[t, k], rollout.terminated[t, k], rollout.truncated[t, k]) == (r[0], te[0], tr[0])
                np.testing.assert_array_equal(rollout.next_obs[t, k], info["final_obs"][0] if te[0] or tr[0] else obs[0])
            local.close()
    # killed mid-rollout: the whole rollout is collected again, from sub-envs reset with the next recovery's seeds
    assert described_after["restarts"] == 1 and after_kill.obs.shape == rollout.obs.shape
    assert any("9 steps x 4 envs of it thrown away" in line for line in log), log
    fresh = [gym.make("CartPole-v1").reset(seed=s)[0] for w in range(2) for s in sub_env_seeds(11, w, 2, recovery=1)]
    np.testing.assert_array_equal(after_kill.obs[0], np.array(fresh))
    assert sub_env_seeds(11, 0, 4) != sub_env_seeds(11, 0, 2) + sub_env_seeds(11, 1, 2), "one worker: other seeds"
    assert sub_env_seeds(11, 0, 2, recovery=1) != sub_env_seeds(11, 0, 2), "a recovery: fresh seeds"


def test_a_killed_worker_is_restarted_and_the_run_finishes(ray_session, tmp_path):
    made, log, seen = [], [], []
    factory = ray_collector_factory(2, log=log.append)

    def make(*args):
        made.append(factory(*args))
        return made[-1]

    def kill_worker_once(state):
        seen.append(made[0].where()[0]["pid"])
        if len(seen) == 1:
            os.kill(seen[0], signal.SIGKILL)

    overrides = {"num_envs": 4, "n_steps": 64, "n_epochs": 1}
    result = agents.train("CartPole-v1", "hybrid", seed=0, steps=4 * 256, out_dir=tmp_path, overrides=overrides, progress=False,
                          tensorboard=False, callback=kill_worker_once, callback_every=256, make_collector=make)
    assert result.steps == 1024
    assert len(set(seen)) == 2, "the killed worker should come back in a new process"
    assert any("Ray restarted it" in line and "collected again" in line for line in log), log
    ckpt = load_checkpoint(result.checkpoint)
    assert ckpt["collector"] == {"kind": "ray", "workers": 2, "envs_per_worker": [2, 2], "restarts": 1}
    assert ckpt["counters"]["steps"] == 1024
    returns = agents.evaluate(agents.load_policy(result.checkpoint), episodes=2)
    assert np.isfinite(returns).all()


SUITE = {
    "oval": """
        description = "a lap of the oval"
        seeds = [0, 1]
        [env]
        track = "oval"
        max_steps = 900
        [criteria]
        min_laps = 1
    """,
    "race": """
        description = "highway-env racetrack, shortened"
        seeds = [0]
        [env]
        id = "scenario/racetrack-v0"
        config = {duration = 8}
        [criteria]
        max_collisions = 0
    """,
}


def test_regress_on_ray_gives_the_local_metrics_and_hashes(ray_session, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, text in SUITE.items():
        (tmp_path / f"{name}.toml").write_text(textwrap.dedent(text))
    (tmp_path / "suite.toml").write_text('name = "mini"\nscenarios = ["oval.toml", "race.toml"]\n')
    from scenarios.runner import run_suite

    local = run_suite(scenarios.load_suite(str(tmp_path / "suite.toml")), "reference", workers=1)
    assert main(["regress", "--suite", str(tmp_path / "suite.toml"), "--driver", "reference", "--ray", "local",
                 "--json", str(tmp_path / "ray.json"), "-q"]) == 0
    on_ray = {r["key"]: r for r in json.loads((tmp_path / "ray.json").read_text())["runs"]}
    assert sorted(on_ray) == sorted(r.key for r in local.runs)
    for r in local.runs:
        assert on_ray[r.key]["trajectory_hash"] == r.trajectory_hash, r.key
        assert on_ray[r.key]["metrics"] == json.loads(json.dumps(r.metrics)), r.key


def test_eval_and_heldout_trials_on_ray_match_local(ray_session, tmp_path, capsys):
    from drivesim import observation_settings
    from drivesim.evaluation import heldout_tracks, lap_trials

    run = tmp_path / "cartpole"
    agents.train("CartPole-v1", "hybrid", seed=0, steps=512, out_dir=run, overrides={"num_envs": 2, "n_steps": 128},
                 progress=False, tensorboard=False)
    track = ["--track", "oval", "--env-kwargs", '{"max_steps": 150}']
    for name, args in (("cartpole", ["--checkpoint", str(run), "--episodes", "7"]),
                       ("driver", ["--checkpoint", "pretrained", "--episodes", "3", *track]),
                       ("heldout", ["--checkpoint", "pretrained", "--episodes", "3", "--track-set", "test",
                                    "--env-kwargs", '{"max_steps": 150, "randomize": "full"}'])):
        assert main(["eval", *args, "--json", str(tmp_path / f"{name}.local.json")]) == 0
        assert main(["eval", *args, "--ray", "local", "--workers", "2", "--json", str(tmp_path / f"{name}.ray.json")]) == 0
        local, on_ray = (json.loads((tmp_path / f"{name}.{kind}.json").read_text()) for kind in ("local", "ray"))
        assert on_ray == local and len(local["returns"]) == int(args[3])
    assert main(["eval", "--checkpoint", str(run), "--episodes", "1", "--track-set", "test"]) == 2
    assert "apply to drivesim envs only" in capsys.readouterr().err
    policy = agents.load_policy(resolve_checkpoint("pretrained"))
    tracks, kwargs = heldout_tracks(3), {"max_steps": 150, **observation_settings(policy.env_kwargs)}
    on_ray = [t.to_dict() for t in ray_session.lap_trials(policy, tracks, "drivesim/Track-v0", kwargs)]
    assert on_ray == [t.to_dict() for t in lap_trials(lambda env: policy, tracks, **kwargs)]
