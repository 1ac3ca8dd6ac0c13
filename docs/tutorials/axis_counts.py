"""A map builder in 20 lines: along each beam's axis the cells before an echo are misses and the
echo's cell a hit; a cell's p is hits / (hits + misses), 0.5 where no beam passed."""

import numpy as np


class AxisCounts:
    def __init__(self, grid, rig, *, step_m=0.02):
        self.grid, self.rig, self.step_m = grid, rig, step_m
        self.hits, self.seen = np.zeros(grid.shape), np.zeros(grid.shape)

    def integrate(self, pose, ranges_m):
        x, y, theta = pose
        for (sx, sy, yaw), r in zip(self.rig.poses(), ranges_m, strict=True):
            if not r < self.rig.max_range_m:  # no echo, or no reading at all (NaN)
                continue
            ox = x + np.cos(theta) * sx - np.sin(theta) * sy  # the sonar in the world
            oy = y + np.sin(theta) * sx + np.cos(theta) * sy
            d = np.append(np.arange(0.0, r, self.step_m), r)  # along the axis, to the echo
            along = theta + yaw
            rows, cols = self.grid.world_to_cell(ox + d * np.cos(along), oy + d * np.sin(along))
            inside = self.grid.contains(rows, cols)
            cells = np.unique(np.stack([rows[inside], cols[inside]]), axis=1)
            self.seen[cells[0], cells[1]] += 1
            if inside[-1]:
                self.hits[rows[-1], cols[-1]] += 1

    def occupancy(self):
        p = np.divide(self.hits, self.seen, out=np.full(self.grid.shape, 0.5), where=self.seen > 0)
        return p.astype(np.float32)
