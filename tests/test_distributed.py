"""`--ray` without a Ray cluster: nothing imports Ray unless asked, bad `--ray`/`--workers`
input is a clear error, and the env workers' vector env is the env's batched one where it
has a SAME_STEP one."""

import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

from agents.distributed import sub_env_seeds
from agents.rollout import make_vector_env
from drivesim_cli import main


def test_without_ray_no_command_imports_ray(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        from drivesim_cli import main
        run, quiet = {str(tmp_path / 'run')!r}, ["--no-progress", "--no-tensorboard"]
        assert main(["train", "--env", "CartPole-v1", "--algo", "hybrid", "--steps", "256", "--num-envs", "2",
                     "--set", "n_steps=128", "--out", run, *quiet]) == 0
        assert main(["resume", "--out", run, "--steps", "256", *quiet]) == 0
        assert main(["eval", "--checkpoint", run, "--episodes", "2"]) == 0
        assert main(["regress", "--suite", "lap-oval", "--driver", "reference", "--workers", "1", "-q",
                     "--json", {str(tmp_path / 'r.json')!r}]) == 0
        assert main(["validate", "--out", {str(tmp_path / 'v')!r}, "--report-only"]) == 0
        print("RAY:", sorted(m for m in sys.modules if m == "ray" or m.startswith("ray.")))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "RAY: []" in out.stdout


@pytest.mark.parametrize("argv, message", [
    (["train", "--env", "CartPole-v1", "--algo", "hybrid", "--steps", "10", "--out", "{tmp}", "--workers", "2"], "--workers needs --ray"),
    (["train", "--env", "CartPole-v1", "--algo", "hybrid", "--steps", "10", "--out", "{tmp}", "--num-envs", "2", "--set", "n_steps=128", "--ray", "local",
      "--workers", "3"], "more env workers than the run's 2 envs"),
    (["train", "--env", "CartPole-v1", "--algo", "hybrid", "--steps", "10", "--out", "{tmp}", "--ray", "local", "--workers", "0"],
     "at least 1"),
    (["eval", "--checkpoint", "pretrained", "--episodes", "1", "--ray", "tcp://head"], "give 'local', 'auto', 'ray://HOST:PORT'"),
    (["regress", "--suite", "lap-oval", "--ray", "head node"], "give 'local', 'auto'"),
    (["validate", "--out", "{tmp}", "--quick", "--ray", "ray://no-port"], "give 'local', 'auto'"),
])
def test_bad_ray_arguments_are_clear_errors(argv, message, tmp_path, capsys):
    assert main([a.replace("{tmp}", str(tmp_path / "out")) for a in argv]) == 2
    assert message in capsys.readouterr().err


def test_seeds_differ_per_worker_sub_env_and_recovery():
    seeds = [s for w in range(3) for s in sub_env_seeds(5, w, 4)] + sub_env_seeds(5, 0, 4, recovery=1) + sub_env_seeds(6, 0, 4)
    assert len(set(seeds)) == len(seeds) == 20
    assert sub_env_seeds(5, 1, 4) == sub_env_seeds(5, 1, 4) and sub_env_seeds(-3, 0, 1)[0] >= 0
    assert sub_env_seeds(None, 0, 2) == [None, None]


class _CountEnv(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)


class _BatchedCount(gym.vector.VectorEnv):
    """A batched env in SAME_STEP mode: the one `vectorization="auto"` should pick."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, start: float = 0.0):
        self.num_envs, self.start = num_envs, start
        self.single_observation_space, self.single_action_space = _CountEnv.observation_space, _CountEnv.action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)


def test_auto_vectorization_takes_the_batched_env_only_in_same_step_mode():
    gym.register("test_distributed/Count-v0", entry_point=_CountEnv, vector_entry_point=_BatchedCount)
    try:
        envs = make_vector_env("test_distributed/Count-v0", {"start": 2.0}, 3, "auto")
        assert isinstance(envs, _BatchedCount) and envs.num_envs == 3 and envs.start == 2.0
    finally:
        del gym.registry["test_distributed/Count-v0"]
    # CartPole's batched env autoresets on the next step: the workers use Gymnasium's sync vector env
    assert isinstance(make_vector_env("CartPole-v1", None, 2, "auto"), gym.vector.SyncVectorEnv)
