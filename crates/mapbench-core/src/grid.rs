//! `GridSpec`: the one place that converts between world and cell coordinates.
//!
//! Convention (that of ROS `nav_msgs/OccupancyGrid` and map_server): the origin is the world pose
//! `(x, y, yaw)` of the lower-left corner of cell `[0, 0]`; columns grow along the grid's x axis
//! and rows along its y axis, so row 0 is at the bottom of the map. Cell `[row, col]` covers
//! `[col, col + 1) x [row, row + 1)` in grid-local cell units, and its centre is at
//! `(col + 0.5, row + 0.5)`.

use crate::error::{Error, Result};

/// The geometry of an occupancy grid: resolution, origin pose and size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    /// Edge length of a square cell [m], finite and > 0.
    pub resolution_m: f64,
    /// World x of the lower-left corner of cell [0, 0] [m].
    pub origin_x_m: f64,
    /// World y of the lower-left corner of cell [0, 0] [m].
    pub origin_y_m: f64,
    /// Rotation of the grid's x axis against the world's x axis [rad].
    pub origin_yaw_rad: f64,
    /// Number of rows (cells along the grid's y axis).
    pub rows: usize,
    /// Number of columns (cells along the grid's x axis).
    pub cols: usize,
}

impl GridSpec {
    /// A checked `GridSpec`: the resolution must be finite and positive, the origin finite.
    pub fn new(
        resolution_m: f64,
        origin_x_m: f64,
        origin_y_m: f64,
        origin_yaw_rad: f64,
        rows: usize,
        cols: usize,
    ) -> Result<Self> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(Error::InvalidArgument(format!(
                "resolution_m must be finite and > 0, got {resolution_m}"
            )));
        }
        if !(origin_x_m.is_finite() && origin_y_m.is_finite() && origin_yaw_rad.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "origin must be finite, got ({origin_x_m}, {origin_y_m}, {origin_yaw_rad})"
            )));
        }
        if rows.checked_mul(cols).is_none() {
            return Err(Error::TooLarge(format!("{rows} x {cols} cells overflow")));
        }
        Ok(Self {
            resolution_m,
            origin_x_m,
            origin_y_m,
            origin_yaw_rad,
            rows,
            cols,
        })
    }

    /// Number of cells, `rows * cols`.
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// World point -> continuous grid-local coordinates `(u, v)` in cells (u along columns,
    /// v along rows), so that the cell holding the point is `[floor(v), floor(u)]`.
    #[inline]
    pub fn world_to_local(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (s, c) = self.origin_yaw_rad.sin_cos();
        let dx = x_m - self.origin_x_m;
        let dy = y_m - self.origin_y_m;
        (
            (c * dx + s * dy) / self.resolution_m,
            (-s * dx + c * dy) / self.resolution_m,
        )
    }

    /// Continuous grid-local coordinates in cells -> world point [m].
    #[inline]
    pub fn local_to_world(&self, u: f64, v: f64) -> (f64, f64) {
        let (s, c) = self.origin_yaw_rad.sin_cos();
        let lx = u * self.resolution_m;
        let ly = v * self.resolution_m;
        (
            self.origin_x_m + c * lx - s * ly,
            self.origin_y_m + s * lx + c * ly,
        )
    }

    /// World point -> `(row, col)` of the cell holding it. The result may lie outside the grid;
    /// check it with [`GridSpec::contains`].
    #[inline]
    pub fn world_to_cell(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        let (u, v) = self.world_to_local(x_m, y_m);
        (v.floor() as i64, u.floor() as i64)
    }

    /// `(row, col)` -> world point of the cell's centre [m].
    #[inline]
    pub fn cell_to_world(&self, row: i64, col: i64) -> (f64, f64) {
        self.local_to_world(col as f64 + 0.5, row as f64 + 0.5)
    }

    /// Whether `(row, col)` is a cell of the grid.
    #[inline]
    pub fn contains(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && (row as u64) < self.rows as u64 && (col as u64) < self.cols as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_resolution() {
        assert!(GridSpec::new(0.0, 0.0, 0.0, 0.0, 1, 1).is_err());
        assert!(GridSpec::new(-0.1, 0.0, 0.0, 0.0, 1, 1).is_err());
        assert!(GridSpec::new(f64::NAN, 0.0, 0.0, 0.0, 1, 1).is_err());
        assert!(GridSpec::new(0.1, f64::INFINITY, 0.0, 0.0, 1, 1).is_err());
    }

    #[test]
    fn cell_centres_and_origin() {
        // 0.5 m cells, origin at (-1, 2): cell [0, 0] spans x in [-1, -0.5), y in [2, 2.5).
        let g = GridSpec::new(0.5, -1.0, 2.0, 0.0, 4, 3).unwrap();
        assert_eq!(g.cell_to_world(0, 0), (-0.75, 2.25));
        assert_eq!(g.world_to_cell(-0.75, 2.25), (0, 0));
        assert_eq!(g.world_to_cell(-1.0, 2.0), (0, 0));
        assert_eq!(g.world_to_cell(-1.0001, 2.0), (0, -1));
        // Row 3 is the top: y in [3.5, 4).
        assert_eq!(g.world_to_cell(0.2, 3.9), (3, 2));
        assert!(g.contains(3, 2) && !g.contains(4, 0) && !g.contains(0, -1));
    }

    #[test]
    fn yaw_rotates_the_axes() {
        // A quarter turn: the grid's x axis points along world +y, its y axis along world -x.
        let g = GridSpec::new(1.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 2, 2).unwrap();
        let (x, y) = g.cell_to_world(0, 1);
        assert!((x - -0.5).abs() < 1e-12 && (y - 1.5).abs() < 1e-12);
        assert_eq!(g.world_to_cell(-0.5, 1.5), (0, 1));
    }
}
