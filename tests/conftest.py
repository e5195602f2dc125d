"""Test-session set-up: torch's CPU kernels pinned before any test module loads torch (see
agents/portable.py), so that the recorded fingerprints and baselines hold on any x86-64 CPU."""

import agents  # noqa: F401  (agents/__init__ pins the kernels first, then loads torch)
