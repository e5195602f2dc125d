"""Ray beyond one process: a two-node cluster simulated by `ray.cluster_utils.Cluster`, and
the real command line against a head started with `ray start --head` (`--ray auto`). In the "ray" xdist group with tests/test_ray.py (one at a time).
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # read at `import ray`: bind to loopback

import agents  # noqa: E402
from agents.checkpoint import load_checkpoint  # noqa: E402
from agents.validate import run_one, run_validation  # noqa: E402
from drivesim_cli.ray_support import session  # noqa: E402

pytestmark = [pytest.mark.xdist_group("ray"), pytest.mark.slow]
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def two_nodes():
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        with session(cluster.address) as s:  # HOST:PORT, the code path of --ray auto once resolved
            yield s
    finally:
        cluster.shutdown()


def test_env_workers_and_validate_runs_spread_over_two_nodes(two_nodes, tmp_path):
    assert two_nodes.cpus == 2
    made, log = [], []
    factory = two_nodes.collector(2, log.append)
    nodes = []

    def make(*args):
        made.append(factory(*args))
        nodes.extend(w["node"] for w in made[-1].where())
        return made[-1]

    result = agents.train("CartPole-v1", "hybrid", seed=0, steps=512, out_dir=tmp_path / "train", make_collector=make,
                          overrides={"num_envs": 2, "n_steps": 128, "n_epochs": 1}, progress=False, tensorboard=False)
    assert len(set(nodes)) == 2, "one env worker per node"
    assert load_checkpoint(result.checkpoint)["collector"]["workers"] == 2

    # validate: one Ray task per (env, algorithm, seed); a task's record is the local run's
    lines = []
    report = run_validation(tmp_path / "validate", seeds=2, quick=True, algos=("hybrid",), env_ids=("CartPole-v1",),
                            log=lines.append, mapper=two_nodes.mapper(2))
    assert report.is_file() and "Ray task" in lines[0]
    on_ray = json.loads((tmp_path / "validate/runs/CartPole-v1_hybrid_seed1/result.json").read_text())
    local = run_one("CartPole-v1", "hybrid", 1, 100, str(tmp_path / "local"), 10)
    assert on_ray["returns"] == local["returns"] and on_ray["eval_mean"] == local["eval_mean"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1):
            return True
    except OSError:
        return False


@pytest.fixture
def ray_head():
    """`ray start --head` on free loopback ports, in its own process group, which is ended
    afterwards (only what this fixture started: not `ray stop`, which ends every Ray on the machine)."""
    ports = {name: _free_port() for name in ("gcs", "client")}
    temp_dir = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths must stay under 108 bytes
    env = {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    env.pop("RAY_ADDRESS", None)
    log = open(os.path.join(temp_dir, "head.log"), "w")
    head = subprocess.Popen(
        [str(BIN / "ray"), "start", "--head", "--block", f"--port={ports['gcs']}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats", f"--ray-client-server-port={ports['client']}",
         f"--temp-dir={temp_dir}"],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while not (_listening(ports["gcs"]) and _listening(ports["client"])):
            assert head.poll() is None and time.monotonic() < deadline, open(log.name).read()[-2000:]
            time.sleep(0.5)
        yield ports, env
    finally:
        for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 15)):
            try:
                os.killpg(head.pid, sig)
                head.wait(wait)
                break
            except ProcessLookupError:
                break
            except subprocess.TimeoutExpired:
                continue
        log.close()
        shutil.rmtree(temp_dir, ignore_errors=True)


def test_cli_trains_resumes_and_evaluates_on_ray_auto(ray_head, tmp_path):
    ports, env = ray_head
    env = {**env, "RAY_ADDRESS": f"127.0.0.1:{ports['gcs']}"}  # what `--ray auto` joins
    run = tmp_path / "run"

    def drivesim(*args):
        done = subprocess.run([str(BIN / "drivesim"), *args, "--ray", "auto"], env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        return done

    train = drivesim("train", "--env", "CartPole-v1", "--algo", "hybrid", "--steps", "512", "--num-envs", "2", "--set", "n_steps=128",
                     "--out", str(run), "--workers", "2", "--no-progress", "--no-tensorboard")
    assert "2 Ray env worker(s)" in train.stderr
    resumed = drivesim("resume", "--out", str(run), "--steps", "256", "--no-progress", "--no-tensorboard")
    assert "2 Ray env worker(s)" in resumed.stderr, "resume keeps the checkpoint's worker count"
    ckpt = load_checkpoint(run / "checkpoint.pt")
    assert ckpt["collector"]["workers"] == 2 and ckpt["counters"]["steps"] == 768
    drivesim("eval", "--checkpoint", str(run), "--episodes", "5", "--json", str(tmp_path / "eval.json"))
    local = agents.evaluate(agents.load_policy(run), episodes=5, seed=1_000_000)
    np.testing.assert_array_equal(json.loads((tmp_path / "eval.json").read_text())["returns"], local)
