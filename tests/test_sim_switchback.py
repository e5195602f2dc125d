"""Switchback tracks (drivesim.switchback) and RandomTrack-v0's track_generator (the fast
circuits' own checks: test_sim_fast_tracks.py)."""

import hashlib
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import drivesim
from drivesim.config import EnvConfigError
from drivesim.evaluation import lap_trials
from drivesim.polyline import smoothed_curvature
from drivesim.registration import fixed_track_env
from drivesim.switchback import HAIRPIN_MARGIN, generate_switchback_track
from drivesim.tracks import TrackError, generate_track, load_track


def digest(track) -> str:
    return hashlib.sha256(np.ascontiguousarray(track.centerline).tobytes()).hexdigest()


def hairpins(track) -> list[tuple[float, float]]:
    """(arc length at its apex, signed curvature) of each bend tighter than 20 m of radius."""
    k = smoothed_curvature(track.centerline)
    tight = np.abs(k) > 1 / 20.0
    out = []
    i = 0
    n = len(k)
    start = int(np.argmin(tight))  # begin outside a bend, so none is split across the seam
    while i < n:
        j = (start + i) % n
        if tight[j]:
            run = []
            while i < n and tight[(start + i) % n]:
                run.append((start + i) % n)
                i += 1
            apex = max(run, key=lambda m: abs(k[m]))
            out.append((float(track.cum_s[apex]), float(k[apex])))
        i += 1
    return out


def digest_in_another_process(track_name: str) -> str:
    """:func:`digest` of ``load_track(track_name)``, computed by a fresh Python process."""
    code = ("import hashlib, numpy as np; from drivesim.tracks import load_track; "
            f"print(hashlib.sha256(np.ascontiguousarray(load_track({track_name!r}).centerline).tobytes()).hexdigest())")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_a_seed_gives_the_same_track_in_another_process_and_seeds_differ():
    assert digest_in_another_process("switchback:77") == digest(generate_switchback_track(77))
    assert len({digest(generate_switchback_track(s)) for s in range(20)}) == 20


def test_every_draw_is_a_valid_track_with_hairpins_in_a_row():
    """Two hundred seeds: each builds (Track.from_points validates walls and curvature), and
    its tight bends come as hairpins that turn one way, then the other, a short way apart."""
    for seed in range(200):
        track = generate_switchback_track(seed)
        assert 8.0 <= track.width <= 12.0
        bends = hairpins(track)
        assert len(bends) >= 2, seed
        radii = [1 / abs(k) for _, k in bends]
        assert min(radii) >= track.width / 2 + HAIRPIN_MARGIN - 0.5, (seed, min(radii))
        pairs = zip(bends, bends[1:] + bends[:1])  # the last bend and the first, across the start line, too
        in_a_row = [(a, b) for a, b in pairs if a[1] * b[1] < 0 and (b[0] - a[0]) % track.length < 160.0]
        assert in_a_row, seed  # a right hairpin soon followed by a left one (or the reverse)


def test_the_layout_is_varied():
    tracks = [generate_switchback_track(s) for s in range(60)]
    counts = {sum(1 for _, k in hairpins(t) if 1 / abs(k) < t.width / 2 + 8.5) for t in tracks}
    assert {2, 4, 6} <= counts  # 3, 5 and 7 legs
    first_turn = {np.sign(hairpins(t)[0][1]) for t in tracks}
    assert first_turn == {-1.0, 1.0}  # mirrored and reversed: both ways
    headings = np.array([t.start_pose[2] for t in tracks])
    assert np.ptp(np.cos(headings)) > 1.5 and np.ptp(np.sin(headings)) > 1.5  # rotated anywhere
    assert 300 < min(t.length for t in tracks) and max(t.length for t in tracks) < 2000


def test_switchback_seed_names_load_and_bad_ones_are_refused():
    assert digest(load_track("switchback:12")) == digest(generate_switchback_track(12))
    assert load_track("switchback:12").name == "switchback:12"
    with pytest.raises(TrackError, match="after 'switchback:' must be an integer"):
        load_track("switchback:twelve")
    with pytest.raises(EnvConfigError, match="switchback:SEED") as info:
        gym.make("drivesim/Track-v0", track="switchback:-3")
    assert info.value.key == "track"
    env = gym.make("drivesim/Track-v0", track="switchback:12")
    env.reset(seed=0)
    assert env.unwrapped.track.name == "switchback:12"
    env.close()


def test_the_reference_driver_laps_switchback_tracks_cleanly():
    results = lap_trials(drivesim.ReferenceDriver, [f"switchback:{2_000_000 + i}" for i in range(4)])
    assert [r.completed for r in results] == [True] * 4, results
    assert all(r.collisions == 0 for r in results)


def track_names(env, resets: int) -> list[str]:
    names = []
    for i in range(resets):
        env.reset(seed=i)
        names.append(env.unwrapped.track.name)
    return names


@pytest.mark.parametrize("kind", ["switchback", "fast"])
def test_random_track_env_draws_from_the_chosen_generators(kind):
    env = gym.make("drivesim/RandomTrack-v0", track_generator=kind)
    names = track_names(env, 5)
    assert all(n.startswith(f"{kind}:") for n in names)
    assert names[-1] == f"{kind}:{env.unwrapped.track_seed}"
    env.close()
    env = gym.make("drivesim/RandomTrack-v0", track_generator={"random": 3, kind: 1})
    names = track_names(env, 200)
    share = sum(n.startswith(f"{kind}:") for n in names) / len(names)
    assert 0.15 < share < 0.35, share
    assert {n.split(":")[0] for n in names} == {"random", kind}
    env.close()


def test_the_default_generator_draws_the_tracks_it_always_drew():
    """One generator draws no choice, so "random" (the default) takes the same seeds as ever:
    the seed from np_random after reset(seed), and that seed's star-shaped track."""
    env = gym.make("drivesim/RandomTrack-v0")
    named = gym.make("drivesim/RandomTrack-v0", track_generator={"random": 1, "switchback": 0})
    for seed in (0, 5):
        env.reset(seed=seed)
        named.reset(seed=seed)
        expected = int(np.random.Generator(np.random.PCG64(seed)).integers(0, 1_000_000))
        assert env.unwrapped.track_seed == named.unwrapped.track_seed == expected
        assert digest(env.unwrapped.track) == digest(generate_track(expected))
    env.close()
    named.close()


@pytest.mark.parametrize("value, words", [
    ("spiral", "unknown generator 'spiral'"),
    ({"random": -1}, "must be a finite number >= 0"),
    ({"random": 0, "switchback": 0}, "at least one generator"),
    ({"random": True}, "must be a finite number >= 0"),
    (3, "a generator's name"),
    ({}, "a generator's name"),
])
def test_a_bad_track_generator_is_refused_by_name(value, words):
    with pytest.raises(EnvConfigError, match=words) as info:
        gym.make("drivesim/RandomTrack-v0", track_generator=value)
    assert info.value.key == "track_generator"


def test_a_fixed_track_twin_drops_the_generator():
    env_id, kwargs = fixed_track_env("drivesim/RandomTrack-v0", {"track_generator": "switchback", "friction": 0.8},
                                     "switchback:3")
    assert env_id == "drivesim/Track-v0"
    assert kwargs == {"friction": 0.8, "track": "switchback:3"}
