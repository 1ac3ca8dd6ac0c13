//! mapbench-core: the computing kernels of mapbench, in pure Rust (no Python).
//!
//! Every kernel takes plain slices in row-major (C) order, indexed `[row, col]` with row 0 at
//! the map origin, and never modifies its input. The Python package `mapbench` validates its
//! inputs and calls these through the thin bindings crate `mapbench-py`.

pub mod alloc;
pub mod edt;
pub mod error;
pub mod grid;
pub mod label;
pub mod lfp;
pub mod lines;
pub mod localise;
pub mod mapping;
pub mod paths;
pub mod pursuit;
pub mod raster;
pub mod raycast;
pub mod sonar;
#[cfg(test)]
mod testing;
pub mod visibility;
pub mod voronoi;

pub use error::{Error, Result};
pub use grid::GridSpec;
