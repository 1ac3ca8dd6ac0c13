"""Pursuit-evasion speed: ``python -m benchmarks.pursuit [--sizes 1024 4096] [--episodes N]``.

DESIGN section 13 / issue 15's goal: 1000 episodes of 120 s at 10 Hz on a 4096^2 map in
under a minute on one core. The map is the shared real floor plan ``willow-full.yaml`` tiled
to N x N cells (the built-in office world when the shared data folder is absent); the
pursuer plays on the map itself (a built map only changes which cells it may plan through).
The game is single-threaded Rust; on a shared machine the process's CPU time is the
figure to hold against the goal (wall time is given too). Times include building the game
(the configuration spaces, one distance transform per map), once per map. Beside it, in
the same run, the peer: the belief filter
written out over the whole grid with numpy (prediction by array shifts, negative update by a
mask, entropy), per time step, on the same game grid: what a convolution-style grid filter
costs, against the whole Rust game (belief, planning, sight, both policies) per time step.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import mapbench
from mapbench import worlds
from mapbench.pursuit import PursuitSettings, make_game, play

MAP_NAME = "willow-full.yaml"
DEFAULT_SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
GOAL_S = 60.0
PEER_STEPS = 30


def _source() -> tuple[mapbench.OccupancyGrid, str]:
    path = Path(os.environ.get("MAPBENCH_SHARED_DATA", DEFAULT_SHARED_DATA)) / "maps" / MAP_NAME
    if path.is_file():
        return mapbench.read_map(path), path.name
    return worlds.ideal_map("office"), f"built-in office world ({path} not found)"


def _tiled(src: mapbench.OccupancyGrid, side: int) -> mapbench.OccupancyGrid:
    rows, cols = src.shape
    data = np.tile(src.data, (-(-side // rows), -(-side // cols)))[:side, :side]
    return mapbench.OccupancyGrid(data, mapbench.GridSpec(src.resolution_m, rows=side, cols=side))


def _peer_steps_per_s(trav: np.ndarray, steps: int) -> float:
    """The numpy whole-grid filter: shift prediction, a disc of cells cleared, renormalise,
    entropy, once per time step."""
    b = trav / trav.sum()
    rows, cols = b.shape
    rr, cc = np.indices(b.shape)
    cover = (rr - rows // 2) ** 2 + (cc - cols // 2) ** 2 <= 20**2
    t = time.perf_counter()
    for _ in range(steps):
        out = np.zeros_like(b)
        for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
            dest = np.roll(trav, -shift, axis=axis)
            out += np.roll(b / 4 * dest, shift, axis=axis) + b / 4 * ~dest
        b = out
        b[cover] = 0
        b /= b.sum()
        nz = b[b > 0]
        float(-(nz * np.log2(nz)).sum())
    return steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 2048, 4096])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument(
        "--pairs", nargs="+", default=["greedy:flee", "information:flee", "random:random"]
    )
    args = ap.parse_args()
    src, label = _source()
    s = PursuitSettings()
    print("# Pursuit-evasion speed\n")
    print(f"- {os.cpu_count()} cores, one used; mapbench {mapbench.__version__}; load average "
          f"{os.getloadavg()[0]:.2f} at the start")  # fmt: skip
    print(f"- map: {label} tiled to N x N cells at {src.resolution_m:g} m; episodes of "
          f"{s.duration_s:g} s at {s.rate_hz:g} Hz ({s.steps} time steps), robot radius "
          f"{s.robot_radius_m} m, sensor range {s.sensor_range_m} m\n")  # fmt: skip
    print("| N | game grid | pursuer : evader | episodes | wall [s] | CPU [s] | 1000 episodes, "
          "wall [s] | 1000 episodes, CPU [s] | Rust steps/s | numpy filter steps/s | ratio | "
          "goal (CPU < 60 s at 4096) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for side in args.sizes:
        grid = _tiled(src, side)
        game = make_game(grid, grid, s)
        shape = game.shape
        peer = _peer_steps_per_s(game.traversable().astype(bool), PEER_STEPS)
        for pair in args.pairs:
            pursuer, evader = pair.split(":")
            t, cpu = time.perf_counter(), time.process_time()
            ep = play(grid, grid, pursuer=pursuer, evader=evader, episodes=args.episodes, seed=0,
                      settings=s)  # fmt: skip
            dt, cpu = time.perf_counter() - t, time.process_time() - cpu
            played = int(np.where(ep.tagged, ep.tag_steps, s.steps).sum())
            rate = played / dt
            per_1000, cpu_1000 = dt / ep.count * 1000, cpu / ep.count * 1000
            goal = ("met" if cpu_1000 < GOAL_S else "missed") if side >= 4096 else ""
            print(f"| {side} | {shape[0]} x {shape[1]} | {pair} | {ep.count} | {dt:.1f} | "
                  f"{cpu:.1f} | {per_1000:.1f} | {cpu_1000:.1f} | {rate:,.0f} | {peer:,.1f} | "
                  f"{rate / peer:,.0f} | {goal} |", flush=True)  # fmt: skip
    print(f"\n- load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
