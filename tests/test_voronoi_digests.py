"""The Voronoi graph kernel's faster state (issue 13, goal 4: bit planes, a byte a cell for the
graph, clusters by binary search, flat incidence lists) gives the graphs and scores of the kernel
before it, bit for bit.

The fixtures were computed with the build of commit 90acffe (before the change) on every shared
map, as it is and tiled to 1024 x 1024 (willow), ideal and with salt-and-pepper noise: for each
graph, the first 20 hex digits of a SHA-256 over the skeleton, node cells and kinds, edges, edge
lengths and minimum clearances (float64 bits), and edge cells, with the node, edge and skeleton
cell counts; for each prepared score, the digest of its JSON. The Rust test
``bit_plane_thinning_equals_the_byte_state_reference`` checks the skeleton against the old
thinning on random grids; these check the whole kernel, through the API, on real maps.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import mapbench
from mapbench import kernels, metrics
from mapbench.distort import distort
from mapbench.metrics.common import MetricWarning

#: "map:side:ideal|noisy:radius:branch" (side 0: the map as it is; "unknown": the defaults with
#: unknown cells traversable) -> (digest, nodes, edges, skeleton cells).
GRAPHS = {
    "stage-autolab:0:ideal:0.0:0.0": ("6e0ad2257c76909eddb1", 88, 86, 7718),
    "stage-autolab:0:ideal:0.1:0.0": ("3265f94af11a433356f6", 94, 89, 6124),
    "stage-autolab:0:ideal:0.26:0.5": ("5f53d73c203ebcdbefd0", 82, 79, 5563),
    "stage-autolab:0:ideal:unknown": ("5f53d73c203ebcdbefd0", 82, 79, 5563),
    "stage-autolab:0:noisy:0.0:0.0": ("aed09d8fd4545622d3bb", 12393, 30041, 167169),
    "stage-autolab:0:noisy:0.1:0.0": ("51a750f8260a712c48a3", 5979, 2699, 27262),
    "stage-autolab:0:noisy:0.26:0.5": ("b09c174f5d5a71271040", 0, 0, 0),
    "stage-autolab:0:noisy:unknown": ("b09c174f5d5a71271040", 0, 0, 0),
    "stage-cave:0:ideal:0.0:0.0": ("2a3ab331f37641e51303", 783, 779, 13298),
    "stage-cave:0:ideal:0.1:0.0": ("d957bc3b30526abcf285", 116, 112, 4328),
    "stage-cave:0:ideal:0.26:0.5": ("8b4c7a452362a8399aa7", 75, 71, 3826),
    "stage-cave:0:ideal:unknown": ("8b4c7a452362a8399aa7", 75, 71, 3826),
    "stage-cave:0:noisy:0.0:0.0": ("5b025c99ad9169b07950", 5593, 13894, 76845),
    "stage-cave:0:noisy:0.1:0.0": ("2b6fd86aff2d6a196597", 4501, 2836, 26531),
    "stage-cave:0:noisy:0.26:0.5": ("c6650fccd6ebad882946", 7, 2, 18),
    "stage-cave:0:noisy:unknown": ("c6650fccd6ebad882946", 7, 2, 18),
    "stage-hospital_section:0:ideal:0.0:0.0": ("023e44a11de32cb9b19f", 1369, 1317, 25607),
    "stage-hospital_section:0:ideal:0.1:0.0": ("ff9bc262b93c0fbd1096", 1196, 1136, 20398),
    "stage-hospital_section:0:ideal:0.26:0.5": ("56280f51665882b888b9", 536, 508, 13561),
    "stage-hospital_section:0:ideal:unknown": ("56280f51665882b888b9", 536, 508, 13561),
    "stage-hospital_section:0:noisy:0.0:0.0": ("827efead60ddb5703ec5", 10740, 26176, 149130),
    "stage-hospital_section:0:noisy:0.1:0.0": ("4bff9a4ea01d94851364", 9138, 8443, 70367),
    "stage-hospital_section:0:noisy:0.26:0.5": ("029ad6616d9099ac612b", 109, 13, 271),
    "stage-hospital_section:0:noisy:unknown": ("029ad6616d9099ac612b", 109, 13, 271),
    "stage-simple_rooms:0:ideal:0.0:0.0": ("e57b57a05f1ac33043a9", 51, 50, 2049),
    "stage-simple_rooms:0:ideal:0.1:0.0": ("7b7a92c28353cecd4187", 51, 50, 2021),
    "stage-simple_rooms:0:ideal:0.26:0.5": ("1b9d74b06cf65eca2ca6", 51, 50, 1909),
    "stage-simple_rooms:0:ideal:unknown": ("1b9d74b06cf65eca2ca6", 51, 50, 1909),
    "stage-simple_rooms:0:noisy:0.0:0.0": ("528b2ddd21e2d9ebe612", 3095, 4782, 27447),
    "stage-simple_rooms:0:noisy:0.1:0.0": ("49f580f0c62599406eaf", 2078, 3079, 20667),
    "stage-simple_rooms:0:noisy:0.26:0.5": ("99a3207dc4dfed8560ec", 210, 38, 761),
    "stage-simple_rooms:0:noisy:unknown": ("99a3207dc4dfed8560ec", 210, 38, 761),
    "stage-uoa_robotics_lab:0:ideal:0.0:0.0": ("899e0fd1764950795368", 61, 60, 7698),
    "stage-uoa_robotics_lab:0:ideal:0.1:0.0": ("d622a0eb7734d6c88d5f", 61, 60, 7442),
    "stage-uoa_robotics_lab:0:ideal:0.26:0.5": ("075e4571e72f089ecf46", 33, 29, 4367),
    "stage-uoa_robotics_lab:0:ideal:unknown": ("d7305ed45d66e368e4f8", 33, 29, 4374),
    "stage-uoa_robotics_lab:0:noisy:0.0:0.0": ("b7233e6481b675ab9dd4", 16434, 36746, 203958),
    "stage-uoa_robotics_lab:0:noisy:0.1:0.0": ("5fa7069ce7a2be73c8d9", 23, 4, 47),
    "stage-uoa_robotics_lab:0:noisy:0.26:0.5": ("d6970a1009550aa8effb", 0, 0, 0),
    "stage-uoa_robotics_lab:0:noisy:unknown": ("d6970a1009550aa8effb", 0, 0, 0),
    "willow-full:0:ideal:0.0:0.0": ("38afa95d518f51714bed", 3481, 3834, 28296),
    "willow-full:0:ideal:0.1:0.0": ("38afa95d518f51714bed", 3481, 3834, 28296),
    "willow-full:0:ideal:0.26:0.5": ("afde9a20f4f56d98502e", 1699, 1716, 16369),
    "willow-full:0:ideal:unknown": ("127ea3034c60b52058dc", 2324, 2728, 29776),
    "willow-full:0:noisy:0.0:0.0": ("8395bb0ca43f6b7b5c3b", 6238, 7384, 51953),
    "willow-full:0:noisy:0.1:0.0": ("8395bb0ca43f6b7b5c3b", 6238, 7384, 51953),
    "willow-full:0:noisy:0.26:0.5": ("67d5e7c90ef956f305b4", 1772, 1132, 16694),
    "willow-full:0:noisy:unknown": ("9d2a185e87d478ec74f2", 4342, 4593, 47705),
    "willow-full:1024:ideal:0.0:0.0": ("b2320717c83407d33d0f", 12443, 13701, 100993),
    "willow-full:1024:ideal:0.1:0.0": ("b2320717c83407d33d0f", 12443, 13701, 100993),
    "willow-full:1024:ideal:0.26:0.5": ("e133a3875789c5bd9555", 6028, 6071, 58117),
    "willow-full:1024:ideal:unknown": ("ca56200accb070c6a594", 8100, 9516, 105094),
    "willow-full:1024:noisy:0.0:0.0": ("005f0c1166c554d9af19", 21013, 25981, 183956),
    "willow-full:1024:noisy:0.1:0.0": ("005f0c1166c554d9af19", 21013, 25981, 183956),
    "willow-full:1024:noisy:0.26:0.5": ("b27af192427b8c42bc42", 6310, 3920, 59127),
    "willow-full:1024:noisy:unknown": ("f575d4f3e0fd46b31931", 14673, 15272, 163290),
}

#: "map:0:score:distortion" -> digest of ``score(prepare(ideal), distort(ideal, kind, 0.3,
#: seed=2)).to_dict()`` as sorted JSON.
SCORES = {
    "stage-autolab:0:score:blur": "68c757f7a5de34535119",
    "stage-autolab:0:score:ghost_wall": "d3a79add25bc73d972b7",
    "stage-autolab:0:score:missing_wall": "cd6042bc538b7498a678",
    "stage-autolab:0:score:salt_and_pepper": "be87c67745b89bc8853b",
    "stage-cave:0:score:blur": "43bbe396843941be459a",
    "stage-cave:0:score:ghost_wall": "a3a9ae553dafa43074f6",
    "stage-cave:0:score:missing_wall": "54752067bae37efed938",
    "stage-cave:0:score:salt_and_pepper": "22e9ccba02ead841fd6c",
    "stage-hospital_section:0:score:blur": "cfa91a3b572682fa32c9",
    "stage-hospital_section:0:score:ghost_wall": "a0cb93b5e229010a4638",
    "stage-hospital_section:0:score:missing_wall": "9ea74e86cd4184b914ab",
    "stage-hospital_section:0:score:salt_and_pepper": "049c865bce1589a4d8b8",
    "stage-simple_rooms:0:score:blur": "987b4177c46a4103dd37",
    "stage-simple_rooms:0:score:ghost_wall": "e6496e36178b00d19e8d",
    "stage-simple_rooms:0:score:missing_wall": "77cd37719d40c24738f1",
    "stage-simple_rooms:0:score:salt_and_pepper": "01725d4f62c300130404",
    "stage-uoa_robotics_lab:0:score:blur": "060612fed77f91829815",
    "stage-uoa_robotics_lab:0:score:ghost_wall": "57c960eb650111b7adde",
    "stage-uoa_robotics_lab:0:score:missing_wall": "7d09c24a5dacebff6d1d",
    "stage-uoa_robotics_lab:0:score:salt_and_pepper": "138fdd2ee14a2d286ec6",
    "willow-full:0:score:blur": "1aec4b2f7b054f33ed72",
    "willow-full:0:score:ghost_wall": "1ba30284c1d1ea5c86af",
    "willow-full:0:score:missing_wall": "1d206b30d0cadbcb3b19",
    "willow-full:0:score:salt_and_pepper": "2fb76cf8f39e8bc7ccb1",
}


def tiled(grid: mapbench.OccupancyGrid, side: int) -> mapbench.OccupancyGrid:
    """The map tiled with ``np.tile`` and cropped to ``side x side`` (as the benchmarks do)."""
    rows, cols = grid.shape
    data = np.tile(np.asarray(grid.data), (-(-side // rows), -(-side // cols)))[:side, :side]
    return mapbench.OccupancyGrid(data, mapbench.GridSpec(grid.resolution_m, rows=side, cols=side))


def graph_digest(g: kernels.VoronoiGraph) -> tuple[str, int, int, int]:
    h = hashlib.sha256()
    for a in (
        g.skeleton,
        g.node_cells,
        g.edges,
        g.edge_lengths_m,
        g.edge_min_clearance_m,
        g.edge_cells_flat,
        g.edge_offsets,
    ):
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(repr(g.node_kinds).encode())
    return h.hexdigest()[:20], g.n_nodes, g.n_edges, int(g.skeleton.sum())


def the_map(shared_data: Path, name: str, side: int) -> mapbench.OccupancyGrid:
    grid = mapbench.read_map(shared_data / "maps" / f"{name}.yaml")
    return grid if side == 0 else tiled(grid, side)


MAPS = sorted({(k.split(":")[0], int(k.split(":")[1])) for k in GRAPHS})


@pytest.mark.shared_data
@pytest.mark.parametrize(("name", "side"), MAPS, ids=[f"{n}-{s}" for n, s in MAPS])
def test_graphs_are_the_old_kernels(shared_data: Path, name: str, side: int) -> None:
    ideal = the_map(shared_data, name, side)
    noisy = distort(ideal, "salt_and_pepper", 0.2, seed=1)
    checked = 0
    for label, grid in (("ideal", ideal), ("noisy", noisy)):
        for radius, branch in ((0.0, 0.0), (0.26, 0.5), (0.1, 0.0)):
            got = graph_digest(
                kernels.voronoi_graph(grid, robot_radius_m=radius, min_branch_m=branch)
            )
            assert got == GRAPHS[f"{name}:{side}:{label}:{radius}:{branch}"], (
                label,
                radius,
                branch,
            )
            checked += 1
        got = graph_digest(kernels.voronoi_graph(grid, unknown_traversable=True))
        assert got == GRAPHS[f"{name}:{side}:{label}:unknown"], label
        checked += 1
    assert checked == 8
    # The graphs are graphs, not empty: the digests pin real work.
    assert GRAPHS[f"{name}:{side}:ideal:0.0:0.0"][2] > 0


SCORED = sorted({k.split(":")[0] for k in SCORES})


@pytest.mark.shared_data
@pytest.mark.parametrize("name", SCORED)
def test_prepared_scores_are_the_old_kernels(shared_data: Path, name: str) -> None:
    ideal = the_map(shared_data, name, 0)
    prepared = metrics.prepare(ideal)
    for kind in ("salt_and_pepper", "blur", "ghost_wall", "missing_wall"):
        generated = distort(ideal, kind, 0.3, seed=2)
        with warnings.catch_warnings():
            # Some distortions leave a figure undefined (NaN, warned about): pinned as well.
            warnings.simplefilter("ignore", MetricWarning)
            result = metrics.score(prepared, generated).to_dict()
        got = hashlib.sha256(json.dumps(result, sort_keys=True).encode()).hexdigest()[:20]
        assert got == SCORES[f"{name}:0:score:{kind}"], kind
