"""What every map-reader harness shares: a scratch folder, the one property, and the start.

The property (the same as ``tests/test_fuzz.py``'s): for any bytes, the reader returns a grid of
finite probabilities in [0, 1] of its spec's shape, or raises a
:class:`~mapbench.errors.FileFormatError` of bounded length. Anything else escaping (a
``ValueError``, ``MemoryError``, a crash) is a finding: atheris stops and saves the input.
Reads run with ``max_bytes`` of 64 MiB, and libFuzzer's own RSS limit (``fuzz/run.sh``) catches
a reader that spends more than its cap.
"""

from __future__ import annotations

import os
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import atheris

with atheris.instrument_imports(include=["mapbench"]):
    from mapbench import mapfiles
    from mapbench.errors import FileFormatError
    from mapbench.grid import OccupancyGrid

import numpy as np

#: The decoded-bytes cap of every read here [bytes].
MAX_BYTES = 64 << 20

# Under run.sh's scratch folder (removed with it) when given, else a new temporary folder.
SCRATCH = Path(tempfile.mkdtemp(prefix="harness-", dir=os.environ.get("MAPBENCH_FUZZ_SCRATCH")))

# A valid 3 x 2 PGM, for the YAML harness to point at.
VALID_PGM = b"P5\n3 2\n255\n" + bytes([0, 255, 205, 254, 100, 50])


def check(read: Callable[[], object]) -> None:
    """Runs ``read`` and checks the property on what it returns or raises."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            result = read()
        except FileFormatError as e:
            if len(str(e)) > 2000:
                raise AssertionError(f"unbounded message of {len(str(e))} characters") from e
            return
    if isinstance(result, OccupancyGrid):
        data = result.data
        assert data.dtype == np.float32 and data.shape == result.spec.shape
        assert np.isfinite(data).all() and ((data >= 0) & (data <= 1)).all()


def run(test_one_input: Callable[[bytes], None]) -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


__all__ = ["MAX_BYTES", "SCRATCH", "VALID_PGM", "check", "mapfiles", "run"]
