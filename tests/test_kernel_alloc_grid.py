"""The grid kernels' own allocations are fallible (issue 16): the distance transform, the
labelling, the path search, the Voronoi skeleton and graph and the map builders raise
ResourceLimitError naming the buffer they could not have, instead of aborting the interpreter
(Rust's ``vec!`` aborts), and no probe before the kernel is needed for it.

As in ``test_kernel_alloc.py``, each call runs in a child whose address space is capped just
above what it already uses plus room for the Python layer's own copies (a few 16 MiB masks),
so the kernel's first grid-sized buffer (64 MiB or more on the 4096 x 4096 grid) cannot be had.
Before, the bindings probed the memory first (a message naming the kernel, not the buffer), and
``GridBuilder`` and its ``occupancy`` had none: their child died with SIGABRT."""

from __future__ import annotations

import os

import pytest

from memcap import run_capped

CHILD = """
    import resource
    import numpy as np
    from mapbench import _core, kernels
    n = 4096  # 16 Mi cells: 16 MiB a byte mask, 64 MiB at 4 bytes a cell, 128 MiB at 8
    region = np.zeros((n, n), np.uint8)
    region[1:-1, 1:-1] = 1
    region_b = region != 0
    inner, far = n + 1, (n - 2) * n + n - 2  # flat indices of two traversable cells
    # A map of 128 MiB of zeroed log-odds: virtual, its pages never touched.
    builder = _core.GridBuilder("log-odds-sonar", n, n, {})
    # Untouched ballast (address space, no memory), so that the capped limit stays above what
    # voronoi_graph's Python layer checks for its copies and the kernel (33 bytes a cell).
    ballast = np.empty(256 << 20, np.uint8)
    def vm_size():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    mib = 1 << 20
    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    # name: (call, headroom): room for the Python layer's copies (the 0/1 byte mask kernels
    # makes, 16 MiB; voronoi_graph also frames it and packs its bits), not for the kernel's
    # first grid-sized buffer.
    calls = {
        "_core.distance_transform": (lambda: _core.distance_transform(region, 1.0, False), 8),
        "kernels.distance_transform": (
            lambda: kernels.distance_transform(region_b, resolution_m=0.1), 40),
        # Room for the squared distances (128 MiB), not for the nearest features besides.
        "_core.distance_transform(return_indices)": (
            lambda: _core.distance_transform(region, 1.0, True), 136),
        "kernels.clear_of_nonfree": (
            lambda: kernels.clear_of_nonfree(region_b, resolution_m=0.1, min_m=0.3), 40),
        "kernels.label": (lambda: kernels.label(region_b), 40),
        "_core.label": (lambda: _core.label(region, False), 8),
        "kernels.grid_distances": (lambda: kernels.grid_distances(region_b, [inner]), 40),
        "kernels.grid_distances_to": (
            lambda: kernels.grid_distances_to(region_b, [inner], [far]), 40),
        "kernels.shortest_path": (
            lambda: kernels.shortest_path(region_b, (1, 1), (n - 2, n - 2)), 40),
        "kernels.voronoi_graph": (
            lambda: kernels.voronoi_graph(region_b, robot_radius_m=0.0), 56),
        "_core.GridBuilder": (lambda: _core.GridBuilder("konolige", n, n, {}), 8),
        "GridBuilder.occupancy": (builder.occupancy, 8),
    }
    for name, (call, headroom) in calls.items():
        resource.setrlimit(resource.RLIMIT_AS, (vm_size() + headroom * mib, hard))
        try:
            call()
        except Exception as e:
            print(name, "|", type(e).__name__, "|", str(e)[:200])
        else:
            print(name, "| ran |")
        finally:
            resource.setrlimit(resource.RLIMIT_AS, (hard, hard))
"""

# Each call and the start of the message naming the buffer it could not have.
EXPECTED = {
    "_core.distance_transform": "the distance transform's distances needs 0.1 GiB",
    # Its output is a NumPy array (for the huge pages NumPy asks for), refused as NumPy fails.
    "kernels.distance_transform": "the distance transform's distances needs 0.1 GiB",
    "_core.distance_transform(return_indices)": "the distance transform's nearest features needs",
    "kernels.clear_of_nonfree": "clear_of_nonfree's nearest rows needs 0.1 GiB",
    "kernels.label": "label's labels needs 0.1 GiB",
    "_core.label": "label's labels needs 0.1 GiB",
    "kernels.grid_distances": "the path search's distances needs 0.1 GiB",
    "kernels.grid_distances_to": "the path search's distances needs 0.1 GiB",
    "kernels.shortest_path": "the path search's distances needs 0.1 GiB",
    "kernels.voronoi_graph": "the Voronoi skeleton's clearance needs 0.1 GiB",
    "_core.GridBuilder": "the map's log-odds needs 0.1 GiB",
    "GridBuilder.occupancy": "the occupancy map needs 0.1 GiB",
}


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc")
def test_grid_kernel_buffers_beyond_the_address_space_are_errors_not_aborts() -> None:
    done = run_capped(CHILD)
    assert done.returncode == 0, (done.returncode, done.stdout, done.stderr[-2000:])
    rows = [[part.strip() for part in line.split("|")] for line in done.stdout.splitlines()]
    assert [r[0] for r in rows] == list(EXPECTED), done.stdout
    for name, kind, message in rows:
        assert kind == "ResourceLimitError", (name, kind, message)
        assert message.startswith(EXPECTED[name]), (name, message)
        assert "more than can be allocated" in message, (name, message)
