"""Test-session set-up: torch's CPU kernels pinned before any test module loads torch (see
drivesim_cli/portable.py), so that the recorded fingerprints and baselines hold on any x86-64 CPU."""

from drivesim_cli.portable import pin

pin()
