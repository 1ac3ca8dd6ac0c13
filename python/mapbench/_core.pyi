"""Type stubs of the compiled kernels (crate ``mapbench-py``). Inputs are validated by the
Python callers: arrays are C-contiguous and of the dtypes given here."""

import numpy as np
from numpy.typing import NDArray

_Spec = tuple[float, float, float, float, int, int]

def build_git_rev() -> str: ...
def set_default_threads(n: int) -> int: ...
def world_to_cell(
    spec: _Spec, x_m: NDArray[np.float64], y_m: NDArray[np.float64]
) -> NDArray[np.int64]: ...
def world_to_local(
    spec: _Spec, x_m: NDArray[np.float64], y_m: NDArray[np.float64]
) -> NDArray[np.float64]: ...
def cell_to_world(
    spec: _Spec, rows: NDArray[np.int64], cols: NDArray[np.int64]
) -> NDArray[np.float64]: ...
def fill_even_odd(spec: _Spec, rings: list[NDArray[np.float64]]) -> NDArray[np.uint8]: ...
def distance_transform(
    features: NDArray[np.uint8], resolution_m: float, return_indices: bool
) -> tuple[NDArray[np.float64], NDArray[np.int64] | None]: ...
def distance_transform_into(
    features: NDArray[np.uint8], resolution_m: float, out: NDArray[np.float64]
) -> None: ...
def voronoi_graph(
    free: NDArray[np.uint8], min_clearance_cells: float, min_branch_cells: float
) -> tuple[
    NDArray[np.uint8],
    NDArray[np.int64],
    NDArray[np.uint8],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.int64],
]: ...
def clear_of_nonfree(
    free: NDArray[np.uint8], resolution_m: float, min_m: float
) -> NDArray[np.uint8]: ...
def label(mask: NDArray[np.uint8], eight_connected: bool) -> tuple[NDArray[np.uint32], int]: ...
def line_support(
    points: NDArray[np.float64],
    origins: NDArray[np.float64],
    normals: NDArray[np.float64],
    tol: float,
) -> NDArray[np.uint32]: ...
def fit_segments(
    points: NDArray[np.float64],
    uniforms: NDArray[np.float64],
    inlier: float,
    min_inliers: int,
    max_gap: float,
) -> NDArray[np.float64]: ...
def nearest_crossings(
    rays: NDArray[np.float64], segments: NDArray[np.float64], max_range: float, margin: float
) -> NDArray[np.float64]: ...

class LfpState:
    def __init__(
        self,
        mount: NDArray[np.float64],
        settings: dict[str, float],
        action: str,
        rng: tuple[tuple[int, int], tuple[int, int]],
    ) -> None: ...
    def steps(
        self, poses: NDArray[np.float64], ranges: NDArray[np.float64]
    ) -> tuple[
        NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]
    ]: ...
    def segments(self) -> NDArray[np.float64]: ...
    @property
    def step_count(self) -> int: ...

def grid_distances_to(
    traversable: NDArray[np.uint8],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    resolution_m: float,
) -> NDArray[np.float64]: ...
def grid_distances(
    traversable: NDArray[np.uint8], sources: NDArray[np.int64], resolution_m: float
) -> NDArray[np.float64]: ...
def seen_from(
    region: NDArray[np.uint8], occluders: NDArray[np.uint8], range_cells: float
) -> NDArray[np.uint8]: ...
def shortest_path(
    traversable: NDArray[np.uint8], source: int, target: int
) -> NDArray[np.int64]: ...
def line_of_sight(occluders: NDArray[np.uint8], a: int, b: int) -> bool: ...
def cast_rays(
    occ: NDArray[np.uint8],
    dist: NDArray[np.float64] | None,
    poses: NDArray[np.float64],
    max_range: float,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]: ...

class RayCaster:
    def __init__(self, occ: NDArray[np.uint8]) -> None: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    def cast(
        self, poses: NDArray[np.float64], max_range: float, threads: int = 0
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]: ...

def sonar_scan(
    occ: NDArray[np.uint8],
    dist: NDArray[np.float64] | None,
    poses: NDArray[np.float64],
    beam_width: float,
    ray_step: float,
    critical_angle: float,
    max_bounces: int,
    min_range: float,
    max_range: float,
    normal_radius: int,
    diffuse: float,
    salts: NDArray[np.uint64] | None,
    materials: NDArray[np.uint8] | None = None,
    material_diffuse: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.float64]]: ...

# Monte Carlo localisation (crates/mapbench-core/src/localise.rs); `settings` holds the
# model's, the sensors' and (for mcl_run) the filter's parameters by name.
_Spec = tuple[float, float, float, float, int, int]

def mcl_log_likelihood(
    spec: _Spec,
    occ: NDArray[np.uint8],
    dist: NDArray[np.float64],
    model: str,
    settings: dict[str, float],
    transducers: NDArray[np.float64],
    particles: NDArray[np.float64],
    ranges: NDArray[np.float64],
    no_echo: NDArray[np.bool_],
) -> NDArray[np.float64]: ...
def mcl_motion(
    particles: NDArray[np.float64],
    prev: tuple[float, float, float],
    cur: tuple[float, float, float],
    noise: tuple[float, float, float, float],
    min_translation_m: float,
    normals: NDArray[np.float64] | None,
    seed: int,
    step: int,
) -> NDArray[np.float64]: ...
def mcl_beam_probability(
    z: NDArray[np.float64],
    no_echo: NDArray[np.bool_],
    z_star: NDArray[np.float64],
    settings: dict[str, float],
) -> NDArray[np.float64]: ...
def mcl_low_variance(weights: NDArray[np.float64], n: int, u0: float) -> NDArray[np.int64]: ...
def mcl_kld_bound(k: int, epsilon: float, z_quantile: float) -> float: ...
def mcl_run(
    spec: _Spec,
    occ: NDArray[np.uint8],
    dist: NDArray[np.float64],
    model: str,
    settings: dict[str, float],
    transducers: NDArray[np.float64],
    odom: NDArray[np.float64],
    ranges: NDArray[np.float64],
    no_echo: NDArray[np.bool_],
    initial: NDArray[np.float64],
    snapshot_steps: list[int],
    seed: int,
    threads: int,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.bool_],
    NDArray[np.float64],
    list[tuple[int, NDArray[np.float64], NDArray[np.float64]]],
]: ...

# Pursuit-evasion (crates/mapbench-core/src/pursuit.rs); cells are coarse (row, col) of the
# game grid, directions 0 stay, 1 row + 1, 2 row - 1, 3 col + 1, 4 col - 1.
class PursuitGame:
    def __init__(
        self,
        ideal_clear: NDArray[np.uint8],
        map_clear: NDArray[np.uint8],
        ideal_occ: NDArray[np.uint8],
        map_occ: NDArray[np.uint8],
        k: int,
        settings: dict[str, float],
        pursuer: str,
        evader: str,
    ) -> None: ...
    def reset(self, seed: int, episode: int) -> None: ...
    def start_at(
        self, pursuer: tuple[int, int], evader: tuple[int, int], seed: int, episode: int
    ) -> None: ...
    def step(self, pursuer: int | None = None, evader: int | None = None) -> bool: ...
    def moves_now(self) -> tuple[bool, bool]: ...
    def play(
        self, seed: int, first: int, count: int
    ) -> tuple[
        NDArray[np.int64],
        NDArray[np.int64],
        NDArray[np.int64],
        NDArray[np.int64],
        NDArray[np.float32],
    ]: ...
    def belief(self) -> NDArray[np.float32]: ...
    def traversable(self, ideal: bool = False) -> NDArray[np.uint8]: ...
    def reachable(self) -> NDArray[np.int64]: ...
    @property
    def pursuer(self) -> tuple[int, int]: ...
    @property
    def evader(self) -> tuple[int, int]: ...
    @property
    def t(self) -> int: ...
    @property
    def tagged(self) -> bool: ...
    @property
    def seen(self) -> bool: ...
    @property
    def bumps(self) -> int: ...
    @property
    def seen_steps(self) -> int: ...
    @property
    def done(self) -> bool: ...
    @property
    def entropy(self) -> float: ...
    @property
    def entropy_trace(self) -> NDArray[np.float32]: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    @property
    def k(self) -> int: ...
