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
    ("drivesim/Track-v0", {"sensor_noise": 0.4, "sensor_dropout": 0.1, "action_delay": 2, "max_steps": 120}, 250),
    ("drivesim/Track-v0", {"traffic": 4, "ray_hit_info": True, "max_steps": 120}, 200),
    ("drivesim/RandomTrack-v0", {"observe_motion": True, "max_steps": 80}, 250),
    ("drivesim/RandomTrack-v0", {"randomize": {"base": "full", "track_scale": [1, 2]}, "observe_motion": True,
                                 "max_steps": 100}, 250),
    ("drivesim/RandomTrack-v0", {"randomize": "full", "observe_grip": True, "max_steps": 100}, 250),
    ("drivesim/RandomTrack-v0", {"randomize": "full", "observe_route": True, "max_steps": 100}, 250),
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


def test_fast_path_covers_plain_settings_and_leaves_the_others_to_the_env():
    plain = _batched("drivesim/Track-v0", 2)
    plain.reset(seed=0)
    assert plain.unwrapped._core.fast.all()
    for kw in ({"sensor_noise": 0.1, "sensor_dropout": 0.1}, {"action_delay": 2}):
        envs = _batched("drivesim/Track-v0", 2, **kw)
        envs.reset(seed=0)
        assert envs.unwrapped._core.fast.all(), kw
    for kw in ({"traffic": 2}, {"ray_hit_info": True}, {"render_mode": "rgb_array"}):
        envs = _batched("drivesim/Track-v0", 2, **kw)
        envs.reset(seed=0)
        assert not envs.unwrapped._core.fast.any(), kw


def test_mixed_fast_and_plain_stepping_sub_envs_match_lone_envs(monkeypatch):
    """Sub-envs on the fast path and sub-envs stepped by DriveEnv.step in one batch."""
    from drivesim import _batch

    real = _batch.is_fast
    monkeypatch.setattr(_batch, "is_fast", lambda env: real(env) and env.track_seed % 2 == 0)  # varies by episode
    assert _assert_same_run("drivesim/RandomTrack-v0", 4, 200, seed=3, max_steps=70) >= 4


def test_contacts_without_termination_and_a_car_off_the_track():
    kw = {"track": "oval", "obstacles": [{"s": 40.0, "offset": 0.0, "length": 2.0, "width": 3.0}],
          "terminate_on_collision": False, "contact_penalty": 0.5, "max_steps": 300}
    batched, lone = _batched("drivesim/Track-v0", 3, **kw), _lone_envs("drivesim/Track-v0", 3, **kw)
    assert data_equivalence(batched.reset(seed=4), lone.reset(seed=4), exact=True)
    straight = np.tile(np.array([[0.0, 0.8]], np.float32), (3, 1))
    hits = 0
    for t in range(260):
        if t == 120:  # sub-env 1's car tunnels out of the world: the env's own code ends the episode
            for envs in (batched.unwrapped.envs, [e.unwrapped for e in lone.envs]):
                envs[1].car.body.position = (0.0, 500.0)
        out_b, out_l = batched.step(straight), lone.step(straight)
        for x, y in zip(out_b, out_l):
            assert data_equivalence(x, y, exact=True), t
        hits += int(out_b[4]["collisions"].sum())
        if t == 120:
            assert out_b[2][1] and out_b[4]["final_info"]["collisions_by"]["off_track"][1] == 1
    assert hits > 0


def test_a_lap_driven_by_the_reference_driver_is_counted_alike():
    lone = gym.make("drivesim/Track-v0", track="oval", max_steps=900)
    driver = drivesim.ReferenceDriver(lone)
    obs, _ = lone.reset(seed=2)
    actions = []
    for _ in range(800):
        actions.append(driver(obs))
        obs, *_ = lone.step(actions[-1])
    assert lone.unwrapped.progress.laps >= 1
    batched, lones = _batched("drivesim/Track-v0", 2, track="oval", max_steps=900), _lone_envs("drivesim/Track-v0", 2, track="oval", max_steps=900)
    assert data_equivalence(batched.reset(seed=[2, 2]), lones.reset(seed=[2, 2]), exact=True)
    for a in actions:
        out_b, out_l = batched.step(np.stack([a, a])), lones.step(np.stack([a, a]))
        for x, y in zip(out_b, out_l):
            assert data_equivalence(x, y, exact=True)
    assert list(out_b[4]["laps"]) == [1, 1] and len(out_b[4]["lap_times"][0]) == 1


def test_ray_and_clearance_kernels_read_what_chipmunk_reads():
    from drivesim import _batch, _batch_kernels as K

    rng = np.random.default_rng(1)
    for track, obstacles in (("hairpins", None), ("oval", [{"s": 60.0, "offset": 2.0, "length": 2.0, "width": 2.0},
                                                          {"s": 160.0, "offset": -3.0, "length": 1.0, "width": 3.0, "angle": 30.0}])):
        env = drivesim.DriveEnv(track=track, obstacles=obstacles)
        env.reset(seed=0)
        geo = _batch.pack_geometry(env)[None, :]
        params = np.zeros((1, K.N_PARAMS))
        params[0, K.P_CLEAR_MAX] = env._clear_max
        idx = np.zeros(1, dtype=np.int64)
        frac, clear, ties = np.zeros((1, env.config.num_rays)), np.zeros(1), np.zeros(1, bool)
        zero = np.zeros(1, dtype=np.int64)  # no collision, nothing flagged
        for k in range(600):
            if obstacles and k % 3 == 0:
                ob = env.track.obstacles[k % 2]
                x, y, h = ob.x + rng.uniform(-4, 4), ob.y + rng.uniform(-4, 4), 0.0
            else:  # on the track, on and in the walls
                x, y, h = env.track.point_at(rng.uniform(0, env.track.length), rng.uniform(-1.2, 1.2) * env.track.half_width)
            state = np.array([[h + rng.uniform(-3, 3), x, y, 0.0, 0.0, 0.0]])
            K.cast_rays(idx, state, np.array(env.sensor._dirs), env.config.ray_range, geo, frac)
            assert frac[0].tolist() == env.sensor.cast_fractions(x, y, state[0, 0])
            K.clearance(idx, state, geo, params, env.car.p.length, env.car.p.width, clear, ties, zero, zero)
            assert ties[0] or clear[0] == env._clearance(x, y, state[0, 0])


def test_reset_mask_resets_only_the_marked_sub_envs_as_sync_vector_env_does():
    batched, lone = _batched("drivesim/Track-v0", 3, max_steps=50), _lone_envs("drivesim/Track-v0", 3, max_steps=50)
    batched.reset(seed=1), lone.reset(seed=1)
    rng = np.random.default_rng(2)
    for a in _actions(rng, 3, 30):
        batched.step(a), lone.step(a)
    mask = np.array([False, True, False])
    out_b = batched.reset(seed=[None, 9, None], options={"reset_mask": mask})
    out_l = lone.reset(seed=[None, 9, None], options={"reset_mask": mask.copy()})
    assert data_equivalence(out_b, out_l, exact=True) and list(out_b[1]["_laps"]) == [False, True, False]
    for a in _actions(rng, 3, 40):
        assert data_equivalence(batched.step(a), lone.step(a), exact=True)
    with pytest.raises(ValueError, match="reset_mask"):
        batched.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
