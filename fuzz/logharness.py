"""What the log-reader harnesses share: the property on a read log, beside :mod:`harness`'s.

The property (that of ``tests/test_logs_hostile.py``): for any bytes, the reader returns a
:class:`~mapbench.logs.SensorLog` whose arrays agree in shape and hold finite numbers within
the documented limits (:mod:`mapbench.logs.core`), on which ``findings`` (what ``mapbench log
info`` prints) runs, or it raises a :class:`~mapbench.errors.FileFormatError` of bounded
length on one line. Anything else escaping is a finding. Reads run with ``max_bytes`` of 64 MiB
(:data:`harness.MAX_BYTES`), decompressed.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import atheris
import numpy as np
from harness import MAX_BYTES, SCRATCH, run

with atheris.instrument_imports(include=["mapbench"]):
    from mapbench.errors import FileFormatError
    from mapbench.logs import SensorLog, findings, read_log
    from mapbench.logs.core import POSE_LIMIT, RANGE_LIMIT_M, TIME_LIMIT_S


def check_log(read: Callable[[], SensorLog]) -> None:
    """Runs ``read`` and checks the property on what it returns or raises."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            log = read()
        except FileFormatError as e:
            if len(str(e)) > 2000:
                raise AssertionError(f"unbounded message of {len(str(e))} characters") from e
            if "\n" in str(e):
                raise AssertionError("a message of several lines (the CLI prints one)") from e
            return
        findings(log)
    steps, n = log.ranges_m.shape
    assert n == len(log.rig.transducers) and log.no_echo.shape == (steps, n)
    assert log.times_s.shape == (steps,) and log.odom_poses.shape == (steps, 3)
    assert np.isfinite(log.times_s).all() and (np.abs(log.times_s) <= TIME_LIMIT_S).all()
    assert np.isfinite(log.ranges_m).all()
    assert ((log.ranges_m >= 0) & (log.ranges_m <= RANGE_LIMIT_M)).all()
    for poses in (log.odom_poses, log.true_poses):
        if poses is not None:
            assert np.isfinite(poses).all() and (np.abs(poses) <= POSE_LIMIT).all()


__all__ = ["MAX_BYTES", "SCRATCH", "check_log", "read_log", "run"]
