"""issue 9: `drivesim train` and `resume` never lose a run, never save a diverged one, and
refuse bad input with exit status 2 naming it."""

import os
import warnings

import pytest
import torch

import agents
from cli_run import TINY, run
from drivesim_cli import main


def train(out, *extra, algo="ppo", env="CartPole-v1", steps="128"):
    return ["train", "--env", env, "--algo", algo, "--steps", steps, "--out", str(out), *TINY, *extra]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(train(out)) == 0
    return out


def set_key(config_toml, line):
    """Replace the `key = ...` line of config.toml (or append it, for a new key)."""
    key = line.split("=")[0].strip()
    lines = [l for l in config_toml.read_text().splitlines() if l.split("=")[0].strip() != key]
    config_toml.write_text("\n".join(lines + [line]) + "\n")


def snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_train_into_a_finished_run_is_refused_and_suggests_resume(finished_run, capsys):
    before = snapshot(finished_run)
    code, _, err = run(capsys, *train(finished_run, algo="hybrid"))
    assert code == 2 and "drivesim resume" in err and "--overwrite" in err
    assert snapshot(finished_run) == before


def test_train_into_a_folder_of_unrelated_files_is_refused(tmp_path, capsys):
    (tmp_path / "thesis.tex").write_text("my work")
    for extra in ((), ("--overwrite",)):
        code, _, err = run(capsys, *train(tmp_path, *extra))
        assert code == 2 and "thesis.tex" in err
    assert os.listdir(tmp_path) == ["thesis.tex"] and (tmp_path / "thesis.tex").read_text() == "my work"


def test_overwrite_replaces_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(train(out)) == 0
    (out / "best.pt").write_bytes((out / "checkpoint.pt").read_bytes())  # as if trained with --heldout
    code, _, err = run(capsys, *train(out, "--overwrite", algo="hybrid"))
    assert code == 0 and "removed the previous run" in err
    assert agents.load_checkpoint(out / "checkpoint.pt")["algo"] == "hybrid" and not (out / "best.pt").exists()


@pytest.mark.parametrize("out, message", [("a-file", "is a file"), ("a-file/run", "is a file"), ("/proc/drivesim-run", "cannot write")])
def test_out_that_cannot_be_a_run_directory_is_refused(tmp_path, capsys, out, message):
    (tmp_path / "a-file").write_text("x")
    path = out if out.startswith("/") else tmp_path / out
    code, _, err = run(capsys, *train(path))
    assert code == 2 and message in err and "--out" in err and "Traceback" not in err


def test_a_diverging_run_never_saves_nan_over_a_good_checkpoint(finished_run, tmp_path, capsys):
    good = (finished_run / "checkpoint.pt").read_bytes()
    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.pt").write_bytes(good)
    code, _, err = run(capsys, *train(out, "--overwrite", "--set", "lr=1e308", steps="1024"))
    assert code == 2 and "diverged by step" in err and "Traceback" not in err
    assert not (out / "checkpoint.pt").exists()  # --overwrite removed the old one; no NaN one replaced it
    # resuming a good run with a diverging learning rate keeps the good checkpoint byte-identical
    run_dir = tmp_path / "good"
    run_dir.mkdir()
    for name in ("checkpoint.pt", "config.toml"):
        (run_dir / name).write_bytes((finished_run / name).read_bytes())
    set_key(run_dir / "config.toml", "lr = 1e308")  # an edit that resume applies
    before = (run_dir / "checkpoint.pt").read_bytes()
    code, _, err = run(capsys, "resume", "--out", str(run_dir), "--steps", "512", "--no-progress", "--no-tensorboard")
    assert code == 2 and "diverged" in err
    assert (run_dir / "checkpoint.pt").read_bytes() == before


def test_divergence_names_the_step_and_the_loss():
    agent = type("A", (), {"state_dict": lambda self: {"actor": {"w": torch.ones(2)}}})()
    with pytest.raises(agents.DivergenceError, match=r"by step 2,048: value_loss = inf"):
        agents.train.__globals__["check_finite"](agent, {"policy_loss": 0.1, "value_loss": float("inf")}, 2048)


def test_checkpoints_respect_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(train(tmp_path / "run")) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "run" / "checkpoint.pt").stat().st_mode & 0o777 == 0o644


def test_torch_threads_is_capped_at_the_cores_with_a_warning(tmp_path):
    before = torch.get_num_threads()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert main(train(tmp_path / "run", "--set", "torch_threads=1000")) == 0
        assert torch.get_num_threads() <= len(os.sched_getaffinity(0))
    finally:
        torch.set_num_threads(before)
    assert any("torch_threads" in str(w.message) and "1000" in str(w.message) for w in caught)


@pytest.mark.parametrize("edit, message", [
    ("hidden_sizes = [128]", "hidden_sizes = [128] (the run was trained with [64, 64])"),
    ("no_such_key = 1", "unknown config key 'no_such_key'"),
    ("gamma = 2.0", "'gamma'"),
    ("lr = = 1", "not valid TOML"),
])
def test_resume_refuses_an_edited_config_naming_what_differs(finished_run, tmp_path, capsys, edit, message):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    for name in ("checkpoint.pt", "config.toml", "episodes.csv", "metrics.csv"):
        (run_dir / name).write_bytes((finished_run / name).read_bytes())
    set_key(run_dir / "config.toml", edit)
    before = snapshot(run_dir)
    code, _, err = run(capsys, "resume", "--out", str(run_dir), "--steps", "64", "--no-progress", "--no-tensorboard")
    assert code == 2 and message in err and "config.toml" in err and "Traceback" not in err, err
    assert snapshot(run_dir) == before


def test_resume_applies_allowed_config_changes_and_says_so(finished_run, tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    for name in ("checkpoint.pt", "config.toml"):
        (run_dir / name).write_bytes((finished_run / name).read_bytes())
    old_lr = agents.load_checkpoint(run_dir / "checkpoint.pt")["config"]["lr"]
    set_key(run_dir / "config.toml", "lr = 1e-05")
    set_key(run_dir / "config.toml", "n_epochs = 2")
    code, _, err = run(capsys, "resume", "--out", str(run_dir), "--steps", "64", "--no-progress", "--no-tensorboard")
    assert code == 0 and f"lr: {old_lr!r} -> 1e-05" in err and "n_epochs: 1 -> 2" in err
    config = agents.load_checkpoint(run_dir / "checkpoint.pt")["config"]
    assert config["lr"] == 1e-05 and config["n_epochs"] == 2
    assert "lr = 1e-05" in (run_dir / "config.toml").read_text()


def test_resume_heldout_extends_heldout_csv_and_best(tmp_path, capsys):
    import csv

    out = tmp_path / "run"
    flags = ["--heldout", "1", "--eval-every", "64"]
    assert main(train(out, *flags, env="drivesim/RandomTrack-v0")) == 0
    best_before = agents.load_checkpoint(out / "best.pt")["counters"]["steps"]
    code, _, err = run(capsys, "resume", "--out", str(out), "--steps", "128", "--no-progress", "--no-tensorboard", *flags)
    assert code == 0, err
    with open(out / "heldout.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in rows] == [64, 128, 192, 256]
    best_rows = [r for r in rows if r["best"] == "1"]
    best = max(best_rows, key=lambda r: int(r["step"]))
    assert agents.load_checkpoint(out / "best.pt")["counters"]["steps"] == int(best["step"]) >= best_before
    # a resumed row is "best" only if it beats every earlier row
    for i, r in enumerate(rows[2:], start=2):
        key = (float(r["completion"]), float(r["mean_return"]))
        assert (r["best"] == "1") == all(key > (float(e["completion"]), float(e["mean_return"])) for e in rows[:i])
    # without --heldout, resume says that heldout.csv is not extended
    code, _, err = run(capsys, "resume", "--out", str(out), "--steps", "64", "--no-progress", "--no-tensorboard")
    assert code == 0 and "without --heldout" in err


def test_init_from_starts_a_new_run_from_a_checkpoints_weights(finished_run, tmp_path, capsys):
    start = torch.load(finished_run / "checkpoint.pt", weights_only=True)
    out = tmp_path / "warm"
    code, _, err = run(capsys, *train(out, "--init-from", str(finished_run / "checkpoint.pt"), "--seed", "3", steps="256"))
    assert code == 0, err
    assert "--init-from" in err  # the config's source
    warm = torch.load(out / "checkpoint.pt", weights_only=True)
    assert warm["counters"]["steps"] == 256 and warm["counters"]["seed"] == 3  # a new run: its own budget and seed
    assert warm["config"]["hidden_sizes"] == start["config"]["hidden_sizes"]
    before, after = start["agent"]["actor"], warm["agent"]["actor"]
    assert set(before) == set(after) and any(not torch.equal(before[k], after[k]) for k in before)  # trained on
    # a fresh run from the same seed does not start where the checkpoint stood
    fresh = tmp_path / "fresh"
    assert main(train(fresh, "--seed", "3", steps="256")) == 0
    first = next(iter(before))
    assert not torch.equal(torch.load(fresh / "checkpoint.pt", weights_only=True)["agent"]["actor"][first], after[first])


@pytest.mark.parametrize("extra, message", [
    (["--set", "hidden_sizes=[8]"], "do not fit this config"),
    (["--algo", "hybrid"], "a checkpoint of 'ppo'"),
])
def test_init_from_a_checkpoint_that_does_not_fit_is_a_clear_error(finished_run, tmp_path, capsys, extra, message):
    argv = train(tmp_path / "x", "--init-from", str(finished_run / "checkpoint.pt"))
    if extra[0] == "--algo":
        argv[argv.index("--algo") + 1] = "hybrid"
    else:
        argv += extra
    code, _, err = run(capsys, *argv)
    assert code == 2 and message in err and not (tmp_path / "x").exists()


def test_init_from_into_an_env_of_other_spaces_is_a_clear_error(finished_run, tmp_path, capsys):
    argv = train(tmp_path / "x", "--init-from", str(finished_run / "checkpoint.pt"))
    argv[argv.index("--env") + 1] = "Acrobot-v1"
    code, _, err = run(capsys, *argv)
    assert code == 2 and "does not match" in err
