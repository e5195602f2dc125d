"""Shared by the reliability tests: run the `drivesim` CLI in-process and a tiny training budget."""

from drivesim_cli import main

TINY = ["--no-progress", "--no-tensorboard", "--set", "n_steps=32", "--set", "batch_size=32", "--set", "n_epochs=1",
        "--set", "num_envs=2"]


def run(capsys, *argv):
    """`(exit status, stdout, stderr)` of `drivesim *argv`, argparse's exits included."""
    try:
        code = main(list(argv))
    except SystemExit as exit_:  # argparse's errors (exit status 2)
        code = exit_.code
    out = capsys.readouterr()
    return code, out.out, out.err
