"""The same float results on every x86-64 CPU: torch's CPU kernels are chosen by the CPU, and
the AVX-512 and AVX2 paths (ATen's vectorised ops, MKL's GEMM) round differently. Measured: on
an AVX2 machine every preset fingerprint recorded on an AVX-512 one differed, and so did the
pretrained driver's scenario trajectories. The scenario baselines must reproduce on a user's
CI machine, and the tests' records on any machine, so before torch loads :func:`pin` selects
ATen's AVX2 kernels (every x86-64 CPU of the last decade has AVX2) and MKL's vendor-independent
code path (``MKL_CBWR=COMPATIBLE``; Intel's AVX2 mode is not honoured on AMD CPUs).

Who pins: ``drivesim regress`` (it compares against committed baselines) and the test suite
(``tests/conftest.py``). Training does not: the pinned kernels cost it about 20 % more CPU per
step (bench/RESULTS.md), and a seed's run reproduces on one machine either way. A value the
user set is kept; ``DRIVESIM_NATIVE_CPU=1`` leaves torch's own choice everywhere.
"""

from __future__ import annotations

import os
import sys

PINNED = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "COMPATIBLE"}


def pin() -> bool:
    """Set :data:`PINNED` where unset; False if torch was already loaded or the user opted out."""
    if os.environ.get("DRIVESIM_NATIVE_CPU") == "1" or "torch" in sys.modules:
        return False
    for key, value in PINNED.items():
        os.environ.setdefault(key, value)
    return True
