"""The kernels' own allocations are fallible (issue 16): a kernel that cannot get its working
memory raises ResourceLimitError instead of aborting the interpreter (Rust's ``vec!`` aborts).

Each check runs in a child whose address space is capped just above what its inputs already
use, so the kernel's first grid-sized buffer cannot be had: without the fallible allocation the
child dies with SIGABRT (rc -6 here)."""

from __future__ import annotations

import os

import pytest

from memcap import run_capped

# The child makes its inputs, then, for each call, caps its address space at what it uses
# now plus the call's headroom.
CHILD = """
    import resource, sys
    import numpy as np
    from mapbench import _core, kernels
    n = 4096  # 16 MiB a mask
    region = np.zeros((n, n), np.uint8)
    region[1:-1, 1:-1] = 1
    occluders = np.zeros((n, n), np.uint8)
    occ, dist = np.zeros((n, n), np.uint8), np.full((n, n), np.inf)
    region_b, occluders_b = region != 0, occluders != 0
    def vm_size():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    mib = 1 << 20
    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    # name: (call, headroom): room for the Python layer's own copies, not for the kernel's
    # first grid-sized buffer (16 MiB).
    calls = {
        "_core.seen_from": (lambda: _core.seen_from(region, occluders, 3.0), 8 * mib),
        # kernels.seen_from first copies both masks to C-contiguous bytes (32 MiB).
        "kernels.seen_from": (
            lambda: kernels.seen_from(region_b, occluders_b, range_m=3.0), 40 * mib
        ),
        "_core.mcl_log_likelihood": (lambda: _core.mcl_log_likelihood(
            (1.0, 0.0, 0.0, 0.0, n, n), occ, dist, "likelihood_field",
            {"z_hit": 0.9, "z_rand": 0.1, "sigma_hit_m": 0.2, "beam_width_rad": 0.5,
             "rays_per_beam": 1, "max_range_m": 5.0},
            np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1), np.zeros(1, bool),
        ), 8 * mib),
    }
    for name, (call, headroom) in calls.items():
        resource.setrlimit(resource.RLIMIT_AS, (vm_size() + headroom, hard))
        try:
            call()
        except Exception as e:
            print(name, type(e).__name__, str(e)[:160])
        else:
            print(name, "ran")
        finally:
            resource.setrlimit(resource.RLIMIT_AS, (hard, hard))
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc")
def test_kernel_buffers_beyond_the_address_space_are_errors_not_aborts() -> None:
    done = run_capped(CHILD)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    lines = done.stdout.splitlines()
    assert [line.split()[0] for line in lines] == [
        "_core.seen_from",
        "kernels.seen_from",
        "_core.mcl_log_likelihood",
    ], done.stdout
    for line in lines:
        assert line.split()[1] == "ResourceLimitError", line
    # The kernels name the buffer they could not have.
    assert "seen_from's output needs" in lines[0]
    assert "seen_from's" in lines[1]
    assert "the likelihood field needs" in lines[2]
