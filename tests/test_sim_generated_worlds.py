"""Generated tracks, their worlds and the trajectories driven on them are exactly as recorded.

A new track is generated at every reset of ``drivesim/RandomTrack-v0``, so the generator, the
world build (walls, the query copy, the batched env's packed geometry) and the trajectories
are on the training loop's critical path, and a speed-up there must change no number:

- the generator's accept/reject decision of every draw is the one of the plain algorithm (every
  draw through :meth:`Track.from_points`, the generator before its cheap pre-check), compared
  here for many seeds, on any CPU;
- SHA-256 digests of the tracks, worlds and packed geometry of generated and built-in tracks, and
  of seeded batched and lone trajectories with many resets, match
  ``tests/data/generated_worlds.json``: one set of digests per machine they were recorded on
  (x86-64 CPUs without AVX-512, as the preset fingerprints are). Two such machines gave two
  sets for the same code: on an AMD EPYC (family 25 model 1) with numpy 2.4.6 and pymunk 7.4.0,
  every world digest and 3 of the 4 trajectories differ from the first record (while every
  scenario baseline and preset fingerprint holds). The cause is not found: it is none of numpy's
  SIMD dispatch, OpenBLAS's kernel, pymunk 7.1-7.4, numpy 2.3.5 or 2.4.6, or numba's JIT (each
  was tried). A test passes when every digest it checks matches one recorded set, so a change of
  the code that moves a number still fails on both machines.

    python tests/test_sim_generated_worlds.py          # record the digests of the current code (replaces every set)
    python tests/test_sim_generated_worlds.py --add    # add this machine's set (the code unchanged, a new machine)
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import drivesim  # noqa: E402,F401  (registers the envs)
from drivesim._batch import FAST_PATH_AVAILABLE, pack_geometry  # noqa: E402
from drivesim.polyline import _simplify_closed_loop, simplify_closed  # noqa: E402
from drivesim.tracks import Track, TrackError, generate_track, list_tracks, load_track  # noqa: E402

RECORD = Path(__file__).parent / "data" / "generated_worlds.json"
#: generated tracks whose worlds are recorded: the first seeds, the 20 held-out tracks of the
#: driving benchmark (seeds from 1,000,000) and seeds spread over the training range
WORLD_SEEDS = (list(range(60)) + list(range(1_000_000, 1_000_020))
               + [int(s) for s in np.random.default_rng(12).integers(0, 1_000_000, 40)])
TRAJECTORY_STEPS = 1500


def reference_generate_track(seed: int) -> Track:
    """The generator as it was before its cheap pre-check: every draw through ``Track.from_points``."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        k = int(rng.integers(8, 15))
        base = rng.uniform(90.0, 170.0)
        ang = 2 * np.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, k)) / k
        rad = base * rng.uniform(0.35, 1.0, k)
        width = float(rng.uniform(10.0, 14.0))
        pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        pts = np.round(pts, 2)
        if rng.random() < 0.5:
            pts = pts[::-1]
        pts = np.roll(pts, -int(rng.integers(0, k)), axis=0)
        try:
            return Track.from_points(f"random:{seed}", width, pts, description=f"generated from seed {seed}",
                                     source=f"random:{seed}", min_radius=max(12.0, width))
        except TrackError:
            pass
    raise AssertionError(f"no valid track for seed {seed}")


def _digest(h, value) -> None:
    if isinstance(value, dict):
        for key in sorted(value, key=str):
            h.update(str(key).encode())
            _digest(h, value[key])
    elif isinstance(value, (list, tuple)):
        h.update(f"[{len(value)}".encode())
        for item in value:
            _digest(h, item)
    elif isinstance(value, np.ndarray):
        h.update(f"{value.dtype}{value.shape}".encode())
        if value.dtype == object:
            _digest(h, value.tolist())
        else:
            h.update(np.ascontiguousarray(value).tobytes())
    else:
        h.update(repr(value).encode())


def track_fields(t: Track) -> list:
    return [t.name, t.width, t.control_points, t.centerline, t.obstacles, t.start, t.start_pose, t.length, t.seg_len,
            t.cum_s, t.tangents, t.normals, t.headings, t.curvature, t.description, t.source, t.traffic]


def world_digest(spec: str) -> str:
    """The track ``spec`` (a built-in name or ``random:SEED``), its world and its packed geometry."""
    h = hashlib.sha256()
    env = gym.make("drivesim/Track-v0", track=spec).unwrapped
    world = env.world
    _digest(h, track_fields(world.track))
    _digest(h, [world.segments, world.polys, world.bounds, world.corridor])
    if FAST_PATH_AVAILABLE:
        _digest(h, pack_geometry(env))
    env.close()
    return h.hexdigest()


def trajectory_digest(kind: str, seed: int) -> str:
    """A seeded run of ``RandomTrack-v0`` with random, mostly forward actions (many crashes and
    resets, so many new tracks): every output of every step."""
    if kind == "batched":
        envs = gym.make_vec("drivesim/RandomTrack-v0", num_envs=6, vectorization_mode="vector_entry_point")
    else:
        envs = gym.vector.SyncVectorEnv([lambda: gym.make("drivesim/RandomTrack-v0")],
                                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    rng = np.random.default_rng(seed)
    h = hashlib.sha256()
    _digest(h, envs.reset(seed=seed))
    for _ in range(TRAJECTORY_STEPS):
        a = rng.uniform(-1.0, 1.0, (envs.num_envs, 2))
        a[:, 1] = 0.3 + 0.7 * np.abs(a[:, 1])
        _digest(h, envs.step(a))
    envs.close()
    return h.hexdigest()


def record() -> dict:
    return {"worlds": {spec: world_digest(spec) for spec in list_tracks() + [f"random:{s}" for s in WORLD_SEEDS]},
            "trajectories": {f"{kind}:{seed}": trajectory_digest(kind, seed) for kind in ("batched", "lone")
                             for seed in (0, 7)}}


def test_the_generator_decides_every_draw_as_the_plain_algorithm():
    for seed in list(range(300)) + list(range(1_000_000, 1_000_040)) + [2**31 - 1, 987654321]:
        got, want = generate_track.__wrapped__(seed), reference_generate_track(seed)
        assert got.width == want.width, seed
        assert np.array_equal(got.control_points, want.control_points), seed
        assert np.array_equal(got.centerline, want.centerline), seed


def test_the_wall_simplification_keeps_the_same_vertices_as_the_plain_loop():
    for spec in list_tracks() + [f"random:{s}" for s in range(40)]:
        track = load_track(spec)
        for offset in (track.half_width + 0.5, track.half_width, 0.0):
            for edge in track.edges(offset):
                assert np.array_equal(simplify_closed(edge, 0.02), _simplify_closed_loop(edge, 0.02)), spec


def test_the_compiled_crossing_search_finds_the_numpy_sweeps_pairs():
    from drivesim.polyline import _crossing_pairs_sweep, crossing_pairs

    rng = np.random.default_rng(3)
    cases = []
    for _ in range(300):  # random segments, some on a coarse grid (collinear, touching, shared ends)
        m = int(rng.integers(2, 60))
        grid = rng.random() < 0.5
        pts = rng.integers(0, 6, (m, 4)).astype(float) if grid else rng.uniform(-50, 50, (m, 4))
        cases.append((pts[:, :2], pts[:, 2:], int(rng.integers(0, 3)), None, None))
    for spec in list_tracks() + [f"random:{s}" for s in range(20)]:  # track edges, near and crossing
        track = load_track(spec)
        for offset in (track.half_width + 0.25, 3 * track.width):
            left, right = track.edges(offset)
            n = len(left)
            ends = np.concatenate([np.roll(left, -1, axis=0), np.roll(right, -1, axis=0)])
            cases.append((np.concatenate([left, right]), ends, 2, n, np.repeat([0, 1], n)))
    crossing = 0
    for p0, p1, adjacent, closed_n, ring in cases:
        want = _crossing_pairs_sweep(p0, p1, adjacent, closed_n, ring, first_only=False)
        assert crossing_pairs(p0, p1, adjacent, closed_n, ring, first_only=False) == want
        assert crossing_pairs(p0, p1, adjacent, closed_n, ring) == want[:1]
        crossing += bool(want)
    assert 100 < crossing < len(cases)  # both outcomes are exercised


@pytest.fixture(scope="module")
def recorded() -> list[dict]:
    """The recorded sets: the first record, then one per machine added with --add."""
    assert RECORD.exists(), f"no recorded digests: record them (python {__file__})"
    data = json.loads(RECORD.read_text())
    return [data] + data.get("other_machines", [])


@pytest.mark.parametrize("chunk", range(4))
def test_tracks_worlds_and_packed_geometry_are_as_recorded(recorded, chunk):
    specs = sorted(recorded[0]["worlds"])[chunk::4]
    digests = {spec: world_digest(spec) for spec in specs}
    wrong = [[spec for spec in specs if digests[spec] != record["worlds"][spec]] for record in recorded]
    assert not all(wrong), f"tracks or worlds no longer as recorded (by recorded set): {wrong}"


@pytest.mark.parametrize("run", ["batched:0", "batched:7", "lone:0", "lone:7"])
def test_random_track_trajectories_are_as_recorded(recorded, run):
    kind, seed = run.split(":")
    assert trajectory_digest(kind, int(seed)) in [r["trajectories"][run] for r in recorded], f"{run} no longer as recorded"


if __name__ == "__main__":
    import platform

    RECORD.parent.mkdir(parents=True, exist_ok=True)
    if "--add" in sys.argv[1:]:
        data = json.loads(RECORD.read_text())
        import pymunk

        cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")), platform.processor())
        this = record() | {"machine": f"{platform.machine()} {cpu}, numpy {np.__version__}, pymunk {pymunk.version}"}
        data["other_machines"] = data.get("other_machines", []) + [this]
    else:
        data = record()
    RECORD.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"recorded {RECORD}")
