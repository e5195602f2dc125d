"""The batched env (drivesim.batched): the vector entry point of Track-v0 and RandomTrack-v0.

Its sub-env i seeded s_i must give bitwise the trajectory of a lone env seeded s_i (obs,
reward, terminated, truncated, info), also across autoresets; checked against Gymnasium's own
SyncVectorEnv over lone envs in SAME_STEP mode, which batches the same trajectories."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import drivesim
from drivesim.batched import DriveVectorEnv, RandomTrackVectorEnv, TrackVectorEnv

SAME_STEP = gym.vector.AutoresetMode.SAME_STEP


def _batched(env_id, n, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def _lone_envs(env_id, n, **kw):
    return gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kw) for _ in range(n)], autoreset_mode=SAME_STEP)


def _actions(rng, n, steps):
    """Random driving: mostly forward, so that episodes last a while but some end on walls."""
    a = rng.uniform(-1.0, 1.0, (steps, n, 2)).astype(np.float32)
    a[..., 1] = 0.3 + 0.7 * np.abs(a[..., 1])
    return a


def _assert_same_run(env_id, n, steps, seed, **kw):
    """Both vector envs from the same seed and actions: identical in every output; returns the
    number of episodes that ended."""
    batched, lone = _batched(env_id, n, **kw), _lone_envs(env_id, n, **kw)
    out_b, out_l = batched.reset(seed=seed), lone.reset(seed=seed)
    assert data_equivalence(out_b, out_l, exact=True)
    ended = 0
    for t, a in enumerate(_actions(np.random.default_rng(seed), n, steps)):
        out_b, out_l = batched.step(a), lone.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out_b, out_l):
            assert data_equivalence(x, y, exact=True), f"step {t}: {name} differs:\n{x}\n{y}"
        ended += int(out_b[2].sum() + out_b[3].sum())
    batched.close()
    lone.close()
    return ended


def test_make_vec_returns_the_batched_env_with_same_step_autoreset():
    for env_id, cls in (("drivesim/Track-v0", TrackVectorEnv), ("drivesim/RandomTrack-v0", RandomTrackVectorEnv)):
        envs = _batched(env_id, 3)
        assert isinstance(envs, cls) and envs.num_envs == 3
        assert envs.metadata["autoreset_mode"] == SAME_STEP
        assert envs.single_observation_space == gym.make(env_id).observation_space
        assert envs.observation_space.shape == (3, 19) and envs.action_space.shape == (3, 2)
        envs.close()


@pytest.mark.parametrize("env_id, kw, steps", [
    ("drivesim/Track-v0", {"track": "hairpins", "max_steps": 150}, 400),
    ("drivesim/RandomTrack-v0", {"max_steps": 80}, 250),
    ("drivesim/Track-v0", {"obstacles": [{"s": 60.0, "offset": 2.0, "length": 2.0, "width": 2.0}]}, 250),
    ("drivesim/RandomTrack-v0", {"randomize": "full", "max_steps": 100}, 250),
    ("drivesim/Track-v0", {"traffic": 4, "ray_hit_info": True, "max_steps": 120}, 200),
])
def test_sub_envs_reproduce_lone_envs_bitwise_across_autoresets(env_id, kw, steps):
    ended = _assert_same_run(env_id, 3, steps, seed=11, **kw)
    assert ended >= 3  # the autoreset path was exercised


def test_sub_env_i_is_a_lone_env_seeded_seed_plus_i():
    envs = _batched("drivesim/RandomTrack-v0", 3, max_steps=50)
    obs, infos = envs.reset(seed=[7, 40, 7])
    assert np.array_equal(obs[0], obs[2]) and not np.array_equal(obs[0], obs[1])
    lone = gym.make("drivesim/RandomTrack-v0", max_steps=50)
    lone_obs, lone_info = lone.reset(seed=40)
    assert np.array_equal(obs[1], lone_obs) and infos["track"][1] == lone_info["track"]
    rng = np.random.default_rng(0)
    for a in _actions(rng, 3, 120):
        obs, rew, term, trunc, infos = envs.step(a)
        lone_obs, lone_rew, lone_term, lone_trunc, _ = lone.step(a[1])
        final = infos["final_obs"][1] if term[1] or trunc[1] else obs[1]
        assert np.array_equal(final, lone_obs) and rew[1] == lone_rew and (term[1], trunc[1]) == (lone_term, lone_trunc)
        if lone_term or lone_trunc:
            lone_obs, _ = lone.reset()
            assert np.array_equal(obs[1], lone_obs)
    obs_int, _ = envs.reset(seed=5)
    assert np.array_equal(obs_int[2], gym.make("drivesim/RandomTrack-v0").reset(seed=7)[0])


def test_bad_input_is_a_named_error():
    envs = _batched("drivesim/Track-v0", 2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 2), np.float32))
    envs.reset(seed=0)
    with pytest.raises(drivesim.ActionError, match=r"shape \(2, 2\)"):
        envs.step(np.zeros((3, 2), np.float32))
    with pytest.raises(drivesim.ActionError, match=r"finite \(sub-envs \[1\]"):
        envs.step(np.array([[0.0, 1.0], [np.nan, 0.0]], np.float32))
    with pytest.raises(drivesim.ActionError, match="strings"):
        envs.step(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(ValueError, match="num_envs=2"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs"):
        DriveVectorEnv(num_envs=0)
    with pytest.raises(drivesim.EnvConfigError, match="num_rays"):
        _batched("drivesim/Track-v0", 2, num_rays=0)
