"""The `drivesim` command line: the one place that wires the simulator, the agents
and the scenarios together (none of those three packages imports the CLI, and
`drivesim/` imports neither `agents/` nor `scenarios/`).

Each subcommand NAME is registered by ``add_NAME_parser(subparsers)`` in the module
listed below; it adds the subparser and sets ``func`` to the function that runs it.
Only the module of the command being run is imported, so `drivesim --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading

# subcommand name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "train": ("drivesim_cli.train", "train an agent on a Gymnasium env"),
    "eval": ("drivesim_cli.evaluate", "evaluate a checkpoint deterministically"),
    "resume": ("drivesim_cli.train", "continue a training run from its checkpoint"),
    "validate": ("drivesim_cli.validate", "the seed paper's protocol on CartPole and MountainCarContinuous"),
    "render": ("drivesim_cli.render", "render an episode to an H.264 mp4"),
    "scenarios": ("drivesim_cli.regress", "list the scenario registry"),
    "regress": ("drivesim_cli.regress", "run a scenario suite as a regression test"),
    "quickstart": ("drivesim_cli.quickstart", "the main job: train a driver, plot, evaluate, render"),
}


class CLIError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every command stops the same way: the ``finally``
    blocks run, temporary files are removed, a training run saves its checkpoint."""


def _raise_terminated(signum, frame):
    raise Terminated()


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drivesim", description="drivesim: a top-down driving simulator and the agents that learn to drive in it.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        if name != only:
            # Cheap placeholder so `--help` lists every command without importing torch.
            sub.add_parser(name, help=help_text, add_help=False)
            continue
        module = importlib.import_module(module_name)
        getattr(module, f"add_{name}_parser")(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    only = command if command in SUBCOMMANDS else None
    parser = build_parser(only)
    if only is None:
        parser.parse_args(argv)  # prints help or the unknown-command error
        return 2
    args = parser.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        result = args.func(args)
    except CLIError as err:
        print(f"drivesim {args.command}: error: {err}", file=sys.stderr)
        return 2
    except Terminated:
        print("terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `drivesim ... | head`: the reader left, which is no error
        sys.stderr.close()
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return int(result or 0)
