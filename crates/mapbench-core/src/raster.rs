//! Exact rasterisation of polygons onto a grid.
//!
//! A cell belongs to a polygon when its centre lies inside it by the even-odd rule (scanline
//! polygon filling, Foley & van Dam, "Computer Graphics: Principles and Practice", 2nd ed.,
//! section 3.6). Edges use the half-open rule `v0 <= y < v1`, so a centre exactly on a shared
//! edge belongs to exactly one of the two polygons that share it. Because the test is on cell
//! centres, the result is exact at any resolution: no cell is filled by approximation.

use crate::error::{Error, Result};
use crate::grid::GridSpec;

/// Fills the cells whose centres lie inside the region bounded by `rings` (even-odd rule over
/// all rings together, so holes are rings inside rings). Each ring is a closed sequence of world
/// points `(x_m, y_m)`; the closing edge from the last point back to the first is implied.
///
/// Returns a row-major mask of `spec.rows * spec.cols` cells: 1 inside, 0 outside.
pub fn fill_even_odd(spec: &GridSpec, rings: &[Vec<(f64, f64)>]) -> Result<Vec<u8>> {
    let mut mask = crate::alloc::filled(spec.cells(), 0u8, "the polygon mask")?;
    // (row, u) for every crossing of an edge with a row's centre line y = row + 0.5.
    let mut crossings: Vec<(usize, f64)> = Vec::new();
    for ring in rings {
        if ring.iter().any(|&(x, y)| !(x.is_finite() && y.is_finite())) {
            return Err(Error::InvalidArgument(
                "polygon vertices must be finite".into(),
            ));
        }
        let local: Vec<(f64, f64)> = ring
            .iter()
            .map(|&(x, y)| spec.world_to_local(x, y))
            .collect();
        for i in 0..local.len() {
            let (u0, v0) = local[i];
            let (u1, v1) = local[(i + 1) % local.len()];
            if v0 == v1 {
                continue;
            }
            let (ua, va, ub, vb) = if v0 < v1 {
                (u0, v0, u1, v1)
            } else {
                (u1, v1, u0, v0)
            };
            // Rows whose centre line satisfies va <= r + 0.5 < vb.
            let first = (va - 0.5).ceil().max(0.0);
            let last = ((vb - 0.5).ceil() - 1.0).min(spec.rows as f64 - 1.0);
            if first > last {
                continue;
            }
            let slope = (ub - ua) / (vb - va);
            let (first, last) = (first as usize, last as usize);
            crate::alloc::reserve(
                &mut crossings,
                last - first + 1,
                "the polygon edge crossings",
            )?;
            for r in first..=last {
                let y = r as f64 + 0.5;
                crossings.push((r, ua + (y - va) * slope));
            }
        }
    }
    crossings.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cols = spec.cols as f64;
    for row_crossings in crossings.chunk_by(|a, b| a.0 == b.0) {
        let row = row_crossings[0].0;
        for pair in row_crossings.chunks_exact(2) {
            // Cells with centre c + 0.5 in [ua, ub).
            let c0 = (pair[0].1 - 0.5).ceil().clamp(0.0, cols) as usize;
            let c1 = (pair[1].1 - 0.5).ceil().clamp(0.0, cols) as usize;
            if c1 > c0 {
                mask[row * spec.cols + c0..row * spec.cols + c1].fill(1);
            }
        }
    }
    Ok(mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_grid(rows: usize, cols: usize) -> GridSpec {
        GridSpec::new(1.0, 0.0, 0.0, 0.0, rows, cols).unwrap()
    }

    #[test]
    fn axis_aligned_square() {
        // Square [1, 3] x [1, 3] on a 4 x 4 grid of 1 m cells: the centres (1.5, 1.5), (2.5, 1.5),
        // (1.5, 2.5), (2.5, 2.5) are inside, i.e. cells [1..3, 1..3].
        let g = unit_grid(4, 4);
        let sq = vec![(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (1.0, 3.0)];
        let m = fill_even_odd(&g, &[sq]).unwrap();
        #[rustfmt::skip]
        let want = [0, 0, 0, 0,
                    0, 1, 1, 0,
                    0, 1, 1, 0,
                    0, 0, 0, 0];
        assert_eq!(m, want);
    }

    #[test]
    fn triangle_and_hole() {
        // Right triangle (0,0) (4,0) (0,4): centre (c+0.5, r+0.5) is inside iff c + r + 1 < 4.
        let g = unit_grid(4, 4);
        let tri = vec![(0.0, 0.0), (4.0, 0.0), (0.0, 4.0)];
        let m = fill_even_odd(&g, &[tri]).unwrap();
        for r in 0..4 {
            for c in 0..4 {
                assert_eq!(m[r * 4 + c] == 1, c + r + 1 < 4, "cell [{r}, {c}]");
            }
        }
        // A 4 x 4 square with a hole [1, 3] x [1, 3]: a ring of 12 cells.
        let outer = vec![(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)];
        let hole = vec![(1.0, 1.0), (1.0, 3.0), (3.0, 3.0), (3.0, 1.0)];
        let m = fill_even_odd(&g, &[outer, hole]).unwrap();
        assert_eq!(m.iter().map(|&x| x as usize).sum::<usize>(), 12);
        assert_eq!(m[5], 0);
    }

    #[test]
    fn polygon_outside_and_partly_outside_is_clipped_to_grid() {
        let g = unit_grid(3, 3);
        let big = vec![(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)];
        assert_eq!(fill_even_odd(&g, &[big]).unwrap(), vec![1; 9]);
        let away = vec![(20.0, 20.0), (21.0, 20.0), (21.0, 21.0)];
        assert_eq!(fill_even_odd(&g, &[away]).unwrap(), vec![0; 9]);
    }

    #[test]
    fn rejects_non_finite_vertices() {
        let g = unit_grid(2, 2);
        assert!(fill_even_odd(&g, &[vec![(0.0, 0.0), (f64::NAN, 1.0), (1.0, 1.0)]]).is_err());
    }
}
