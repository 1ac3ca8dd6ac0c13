//! Straight lines of sight between cell centres, and the cells visible from a region.
//!
//! Definition. A segment between two cell centres is blocked by an occluder cell when it meets
//! the cell's closed square: besides the cells whose interior it crosses, a segment that passes
//! exactly through a corner shared by four cells also meets the two cells beside that corner, so
//! an occluder on either side of the corner blocks it. A diagonal line of occluders (an
//! 8-connected wall) therefore never lets sight through, and sight does not graze past an
//! occluder's corner, as `crate::paths` does not let a path cut one. Cell `t` is visible from
//! cell `s` when the segment between their centres meets no occluder other than `s` (where the
//! sensor stands) and `t` (the first occluder on a line of sight is seen, what lies behind it is
//! not). A consequence worth knowing: the inner corner cell of an L-shaped wall is never visible
//! from the room, since every segment to its centre meets one of the two wall cells beside it.
//!
//! Every decision is made in integer arithmetic (offsets between centres, and square corners at
//! half-integer offsets, doubled; squared distances are whole numbers, exact in `f64`), so both
//! functions agree with the definition exactly, without rounding.

use crate::alloc;
use crate::error::Result;

/// Whether the centres of cells `a` and `b` (flat indices `row * cols + col`) see each other:
/// the segment between them meets no occluder cell other than `a` and `b` (closed squares, so
/// a segment through a corner exactly is blocked by an occluder on either side of it; see the
/// module documentation).
///
/// The cells are visited with the traversal of J. Amanatides and A. Woo, "A Fast Voxel Traversal
/// Algorithm for Ray Tracing", Eurographics 1987: from a centre, the k-th vertical cell boundary
/// is crossed at parameter (2k - 1) / (2 |dx|) and the k-th horizontal one at (2k - 1) / (2 |dy|),
/// so comparing crossings is comparing the integers (2k - 1) |dy| and (2j - 1) |dx|, and a tie is
/// exactly a corner. Time linear in the segment's length in cells.
///
/// # Panics
///
/// When `occluders.len() != rows * cols` or `a` or `b` is out of the grid.
pub fn line_of_sight(occluders: &[u8], rows: usize, cols: usize, a: usize, b: usize) -> bool {
    assert_eq!(
        occluders.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    assert!(
        a < rows * cols && b < rows * cols,
        "cells {a}, {b} are out of the {rows} x {cols} grid"
    );
    let (ar, ac) = ((a / cols) as i64, (a % cols) as i64);
    let (br, bc) = ((b / cols) as i64, (b % cols) as i64);
    let (dx, dy) = (bc - ac, br - ar);
    let (sx, sy) = (dx.signum(), dy.signum());
    let (nx, ny) = (dx.abs(), dy.abs());
    let occ = |r: i64, c: i64| occluders[r as usize * cols + c as usize] != 0;
    let (mut r, mut c) = (ar, ac);
    let (mut ix, mut iy) = (0i64, 0i64);
    while ix < nx || iy < ny {
        // When one axis has no crossing left, its comparison always loses, so the walk ends at b.
        let tx = (2 * ix + 1) * ny;
        let ty = (2 * iy + 1) * nx;
        if tx < ty {
            c += sx;
            ix += 1;
        } else if tx > ty {
            r += sy;
            iy += 1;
        } else {
            // Through the corner: it meets the two cells beside it (both inside the bounding box
            // of a and b, so on the grid), then enters the diagonal one.
            if occ(r, c + sx) || occ(r + sy, c) {
                return false;
            }
            c += sx;
            r += sy;
            ix += 1;
            iy += 1;
        }
        if (ix < nx || iy < ny) && occ(r, c) {
            return false;
        }
    }
    true
}

/// An angular interval of directions in one quadrant, closed, from `lo` to `hi` counter-clockwise;
/// directions are integer vectors (doubled offsets) in quadrant-local coordinates.
#[derive(Clone, Copy, Debug)]
struct Span {
    lo: (i64, i64),
    hi: (i64, i64),
}

/// `z` of `u x v`: positive when `v` is counter-clockwise of `u`. Every direction used here lies
/// strictly between -45 and 135 degrees, so the sign orders them correctly.
#[inline]
fn cross(u: (i64, i64), v: (i64, i64)) -> i64 {
    u.0 * v.1 - u.1 * v.0
}

/// Cell kinds for the sweep, one byte per cell.
const PLAIN: u8 = 0;
const OCCLUDER: u8 = 1;
const REGION: u8 = 2;

/// Working memory of [`seen_from`], reused for every sweep so that sweeping does not allocate
/// once the buffers have grown.
struct Sweep<'a> {
    /// PLAIN, OCCLUDER or REGION per cell (a region cell that is also an occluder is OCCLUDER).
    kind: &'a [u8],
    rows: usize,
    cols: usize,
    /// `disc[m]`: the run of `x` of ring `m` within range (see [`disc_run`]), for every ring
    /// that has one.
    disc: &'a [(i64, i64)],
    /// Shadows of the blocking cells of earlier rings: sorted, disjoint, not touching.
    blocked: Vec<Span>,
    /// Shadows of the blocking cells of the current ring, by increasing angle.
    fresh: Vec<Span>,
    merged: Vec<Span>,
}

impl Sweep<'_> {
    /// Marks in `seen` the cells within range of source cell `s` in the quadrant of directions
    /// `(sx, sy)` (signs of the column and row offsets) whose centres are visible from the centre
    /// of `s`, with region cells off the quadrant's x axis (`stop_off_x_axis`) or off its y axis
    /// blocking like occluders.
    ///
    /// In quadrant-local coordinates `(x, y)`, both >= 0, cells are visited in rings of equal
    /// `x + y`. The segment from the source to a centre `(x, y)` only meets cells `(x', y')` with
    /// `x' <= x` and `y' <= y`, so every cell that can block a cell lies in an earlier ring, and
    /// is no farther from the source. A cell is blocked exactly when the direction of its centre
    /// lies in the closed angular span of such a blocking cell (the ray in that direction meets
    /// the blocking square before the centre), so the sweep keeps the union of the spans met so
    /// far and only visits, in each ring, the cells whose span reaches outside it; each gap of
    /// the union gives its run of cells by integer division. It ends when the union covers the
    /// quadrant or the rings leave the range.
    fn run(&mut self, s: usize, sx: i64, sy: i64, stop_off_x_axis: bool, seen: &mut [u8]) {
        let (sr, sc) = ((s / self.cols) as i64, (s % self.cols) as i64);
        let x_lim = if sx > 0 {
            self.cols as i64 - 1 - sc
        } else {
            sc
        };
        let y_lim = if sy > 0 {
            self.rows as i64 - 1 - sr
        } else {
            sr
        };
        // Moving one cell along a ring: x - 1, y + 1.
        let stride = (sy * self.cols as i64 - sx) as isize;
        self.blocked.clear();
        for m in 1..=(x_lim + y_lim).min(self.disc.len() as i64 - 1) {
            let (disc_lo, disc_hi) = self.disc[m as usize];
            let lo = disc_lo.max(m - y_lim);
            let hi = disc_hi.min(x_lim);
            if lo > hi {
                break; // the disc and the grid only drift apart as m grows
            }
            // Region cells block for x in region_lo..=region_hi: off the x axis (y >= 1) or
            // off the y axis (x >= 1).
            let (region_lo, region_hi) = if stop_off_x_axis { (0, m - 1) } else { (1, m) };
            self.fresh.clear();
            for k in 0..=self.blocked.len() {
                let after = k.checked_sub(1).map(|j| self.blocked[j].hi);
                let before = self.blocked.get(k).map(|b| b.lo);
                // Cells whose span reaches into the open gap (after, before): x in bot..=top,
                // and those whose centre lies in it: x in c_bot..=c_top.
                let (mut top, mut c_top) = (hi, hi);
                if let Some((a, b)) = after {
                    top = top.min(floor_div(a * (2 * m + 1) + b - 1, 2 * (a + b)));
                    c_top = c_top.min(floor_div(a * m - 1, a + b));
                }
                let (mut bot, mut c_bot) = (lo, lo);
                if let Some((a, b)) = before {
                    bot = bot.max(floor_div(a * (2 * m - 1) - b, 2 * (a + b)) + 1);
                    c_bot = c_bot.max(floor_div(a * m, a + b) + 1);
                }
                if bot > top {
                    continue;
                }
                let mut idx = (sr + sy * (m - top)) as usize * self.cols + (sc + sx * top) as usize;
                for x in (bot..=top).rev() {
                    let kind = self.kind[idx];
                    if x >= c_bot && x <= c_top {
                        seen[idx] = 1;
                    }
                    if kind == OCCLUDER || (kind == REGION && x >= region_lo && x <= region_hi) {
                        let y = m - x;
                        self.fresh.push(Span {
                            lo: (2 * x + 1, 2 * y - 1),
                            hi: (2 * x - 1, 2 * y + 1),
                        });
                    }
                    idx = idx.wrapping_add_signed(stride);
                }
            }
            if !self.fresh.is_empty() {
                self.merge();
                let first = self.blocked[0];
                if first.lo.1 <= 0 && first.lo.0 > 0 && first.hi.0 <= 0 {
                    break; // the whole quadrant is in shadow
                }
            }
        }
    }

    /// `blocked` := union of `blocked` and `fresh`, both sorted by `lo`.
    fn merge(&mut self) {
        self.merged.clear();
        let (mut i, mut j) = (0, 0);
        while i < self.blocked.len() || j < self.fresh.len() {
            let take_old = j == self.fresh.len()
                || (i < self.blocked.len() && cross(self.blocked[i].lo, self.fresh[j].lo) >= 0);
            let next = if take_old {
                i += 1;
                self.blocked[i - 1]
            } else {
                j += 1;
                self.fresh[j - 1]
            };
            match self.merged.last_mut() {
                // Overlapping or touching: one closed interval.
                Some(last) if cross(next.lo, last.hi) >= 0 => {
                    if cross(last.hi, next.hi) > 0 {
                        last.hi = next.hi;
                    }
                }
                _ => self.merged.push(next),
            }
        }
        std::mem::swap(&mut self.blocked, &mut self.merged);
    }
}

/// `floor(n / d)` for `d > 0`, exactly: the quotient in `f64` is within one of it (operands far
/// below 2^53), and integer products settle it. Much cheaper than a 64-bit integer division,
/// which the sweep would otherwise do four times per gap and ring.
#[inline]
fn floor_div(n: i64, d: i64) -> i64 {
    let mut q = (n as f64 / d as f64) as i64;
    while q * d > n {
        q -= 1;
    }
    while (q + 1) * d <= n {
        q += 1;
    }
    q
}

/// The `x` of ring `x + y = m` with `x, y >= 0` and `x^2 + y^2 <= range2`, as an inclusive run,
/// or `None` when the ring has left the disc.
fn disc_run(m: i64, range2: f64) -> Option<(i64, i64)> {
    let mf = m as f64;
    let d2 = |x: i64| {
        let (xf, yf) = (x as f64, (m - x) as f64);
        xf * xf + yf * yf
    };
    let disc = 2.0 * range2 - mf * mf; // never NaN: range2 is >= 0, possibly infinite
    if disc < 0.0 {
        return None;
    }
    let w = disc.sqrt();
    // The float estimate is within a cell of the answer; exact integer checks settle it.
    let mut lo = ((mf - w) / 2.0).ceil().clamp(0.0, mf) as i64;
    let mut hi = ((mf + w) / 2.0).floor().clamp(0.0, mf) as i64;
    while lo > 0 && d2(lo - 1) <= range2 {
        lo -= 1;
    }
    while lo <= hi && d2(lo) > range2 {
        lo += 1;
    }
    while hi < m && d2(hi + 1) <= range2 {
        hi += 1;
    }
    while hi >= lo && d2(hi) > range2 {
        hi -= 1;
    }
    (lo <= hi).then_some((lo, hi))
}

/// The cells a sensor standing anywhere in `region` could see within `range_cells` (distance
/// between cell centres, in cells): every region cell, and every cell `t` visible (see the module
/// documentation) from some region cell `s` with `|t - s| <= range_cells`. Returns a row-major
/// mask, 1 seen, 0 not.
///
/// Sources. Evaluating every pair of region cell and target is too slow for real maps, and
/// needless: in the continuous plane, a segment from a sensor inside the region to a target
/// outside it leaves the region through its boundary for the last time at some point `q`, and
/// the rest of the segment, from `q`, is shorter and still unobstructed. The boundary is made of
/// edges between a region cell and an outside cell of the grid (the grid's own edge is never
/// crossed: both ends are inside it). Where that outside cell is an occluder, the segment ends
/// in it: the target is that 4-neighbour of a region cell, and is marked directly. Every other
/// exit edge is swept from the centre of its region cell, over the two quadrants on the far side
/// of the edge (the target lies beyond the edge's line), with region cells beyond that line
/// blocking like
/// occluders: a segment from `q` that meets the region again leaves it again later, and that
/// later exit accounts for the target. Region cells of the source's own row (or column, for a
/// side edge) do not block, as they lie on the inner side of the line: only the shift of the
/// source from `q` to the centre of its cell puts them on the segment.
///
/// All of this is exact in the continuum. On the grid the source stands at the centre of its
/// boundary cell instead of at `q`, so a target visible only from elsewhere can be missed; none
/// is ever added, since every cell marked is visible from the centre of a region cell within
/// range. A single-cell region is answered exactly; outside the region, the sweeps find about
/// 98 % of the exactly visible cells of random maps with small random regions, and all of them
/// with regions of free space shrunk by a clearance, as the metrics use (see the tests).
///
/// Sweep. From each source the visible cells within range are found exactly by a shadow sweep,
/// one quadrant at a time: rings of cells at equal Manhattan distance in increasing order,
/// keeping the union of the closed angular spans of the blocking cells met so far; a cell is
/// seen when the direction of its centre lies outside that union (`Sweep::run` gives the
/// argument). It replaces sampled ray casting (rays from the centre at a fixed angular step,
/// traversed cell by cell with Amanatides & Woo, marking every cell crossed), which marks cells
/// whose centres are hidden: from cell `[0, 0]`, a ray of slope 0.19 reaches `[1, 3]` below an
/// occluder at `[1, 2]` that the segment to the centre of `[1, 3]` (slope 1/3) crosses. The
/// sweep visits each visible cell of a half-disc once, where rays 0.5 cells apart at range `r`
/// would take about 2 pi r^2 steps per half-disc, and the region cells beyond the edge cut
/// it down to the cells near the region's boundary; the work per cell is a few integer
/// operations, and there is no allocation per source.
///
/// Time O(exit edges x (range + visible cells within range beyond each)); memory one byte per
/// cell besides the output. On a 2000 x 2000 floor plan of 100-cell rooms with range 100 cells it
/// takes about 0.6 s (see the ignored timing test).
///
/// # Errors
///
/// [`Error::TooLarge`] when the output and the one byte a cell of working memory cannot be
/// allocated.
///
/// # Panics
///
/// When a mask's length differs from `rows * cols`, or `range_cells` is negative or NaN.
pub fn seen_from(
    region: &[u8],
    occluders: &[u8],
    rows: usize,
    cols: usize,
    range_cells: f64,
) -> Result<Vec<u8>> {
    let n = rows * cols;
    assert_eq!(region.len(), n, "region size does not match rows x cols");
    assert_eq!(
        occluders.len(),
        n,
        "occluders size does not match rows x cols"
    );
    assert!(
        range_cells >= 0.0,
        "range_cells must be >= 0, got {range_cells}"
    );
    let mut seen = alloc::mapped(region, "seen_from's output", |&x| (x != 0) as u8)?;
    let range2 = range_cells * range_cells;
    if range2 < 1.0 {
        return Ok(seen); // no other centre is within range
    }
    let mut kind = alloc::filled(n, PLAIN, "seen_from's cell kinds")?;
    for ((k, &r), &o) in kind.iter_mut().zip(region).zip(occluders) {
        *k = match (r != 0, o != 0) {
            (_, true) => OCCLUDER,
            (true, false) => REGION,
            (false, false) => PLAIN,
        };
    }
    // Rings with a cell within range; they end at floor(range * sqrt 2), or at the grid's
    // diagonal extent.
    let disc: Vec<(i64, i64)> = (0..=(rows + cols) as i64)
        .map_while(|m| disc_run(m, range2))
        .collect();
    let mut sweep = Sweep {
        kind: &kind,
        rows,
        cols,
        disc: &disc,
        blocked: Vec::new(),
        fresh: Vec::new(),
        merged: Vec::new(),
    };
    for r in 0..rows {
        for c in 0..cols {
            let i = r * cols + c;
            if region[i] == 0 {
                continue;
            }
            // Per exit edge: the neighbour across it, the two quadrants beyond it, and whether
            // the edge is a top or bottom one (its line parallel to the x axis).
            let edges = [
                ((r + 1 < rows).then(|| i + cols), [(1, 1), (-1, 1)], true),
                ((r > 0).then(|| i - cols), [(1, -1), (-1, -1)], true),
                ((c + 1 < cols).then(|| i + 1), [(1, 1), (1, -1)], false),
                ((c > 0).then(|| i - 1), [(-1, 1), (-1, -1)], false),
            ];
            for (neighbour, quadrants, horizontal) in edges {
                let Some(j) = neighbour else { continue };
                match kind[j] {
                    REGION => {}
                    OCCLUDER => seen[j] = 1,
                    _ => {
                        for (sx, sy) in quadrants {
                            sweep.run(i, sx, sy, horizontal, &mut seen);
                        }
                    }
                }
            }
        }
    }
    Ok(seen)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::testing::Lcg;

    /// The definition, pair by pair: region cells, and cells within range of a region cell with
    /// a line of sight to it.
    fn brute(region: &[u8], occ: &[u8], rows: usize, cols: usize, range: f64) -> Vec<u8> {
        let sources: Vec<usize> = (0..rows * cols).filter(|&s| region[s] != 0).collect();
        (0..rows * cols)
            .map(|t| {
                let (tr, tc) = ((t / cols) as f64, (t % cols) as f64);
                sources.iter().any(|&s| {
                    let (sr, sc) = ((s / cols) as f64, (s % cols) as f64);
                    let d2 = (tr - sr).powi(2) + (tc - sc).powi(2);
                    s == t || (d2 <= range * range && line_of_sight(occ, rows, cols, s, t))
                }) as u8
            })
            .collect()
    }

    /// Draws a picture given top row first (as printed) into a row-major mask with row 0 at the
    /// bottom, returning the cells marked with `ch`.
    fn picture(lines: &[&str], ch: u8) -> Vec<u8> {
        lines
            .iter()
            .rev()
            .flat_map(|l| l.bytes().filter(|b| !b.is_ascii_whitespace()))
            .map(|b| (b == ch) as u8)
            .collect()
    }

    #[test]
    fn line_of_sight_by_hand() {
        // 3 x 3, occluder at [1, 1] (the centre).
        let mut occ = vec![0u8; 9];
        occ[4] = 1;
        // [0, 0] -> [2, 2] crosses the centre cell: blocked; [0, 0] -> [0, 2] along row 0: clear.
        assert!(!line_of_sight(&occ, 3, 3, 0, 8));
        assert!(line_of_sight(&occ, 3, 3, 0, 2));
        // The occluder itself is seen, and so is anything from itself.
        assert!(line_of_sight(&occ, 3, 3, 0, 4));
        assert!(line_of_sight(&occ, 3, 3, 4, 8));
        // [0, 0] -> [1, 2]: the segment from (0.5, 0.5) to (2.5, 1.5) (x = col, y = row) rises
        // to y = 1 at x = 1.5 and so crosses the lower left of the centre cell: blocked.
        assert!(!line_of_sight(&occ, 3, 3, 0, 5));
        // A diagonal pair of occluders [0, 1] and [1, 0]: [0, 0] -> [1, 1] passes between
        // them through their shared corner, blocked; with only one of them, still blocked
        // (grazing a corner); with neither, clear.
        assert!(!line_of_sight(&[0, 1, 0, 1, 0, 0, 0, 0, 0], 3, 3, 0, 4));
        assert!(!line_of_sight(&[0, 1, 0, 0, 0, 0, 0, 0, 0], 3, 3, 0, 4));
        assert!(line_of_sight(&[0; 9], 3, 3, 0, 4));
        assert!(line_of_sight(&[1; 9], 3, 3, 4, 4));
    }

    #[test]
    fn line_of_sight_is_symmetric_on_pseudo_random_grids() {
        let mut rng = Lcg(99);
        for trial in 0..60 {
            let (rows, cols) = (1 + trial % 7, 1 + (trial * 3) % 9);
            let occ: Vec<u8> = (0..rows * cols)
                .map(|_| (rng.below(100) < 25) as u8)
                .collect();
            for a in 0..rows * cols {
                for b in 0..rows * cols {
                    assert_eq!(
                        line_of_sight(&occ, rows, cols, a, b),
                        line_of_sight(&occ, rows, cols, b, a),
                        "trial {trial}: {a} {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn room_with_a_pillar() {
        // A 9 x 9 room: a wall ring (#), a pillar P at [4, 6], the sensor S alone in the
        // region at [4, 4], range 10 (the whole room). Seen cells marked 'o' or upper case,
        // unseen ones '.' or lower case.
        //
        // Walls. From S, the wall at perpendicular distance D = 4 is entered, at distance
        // D - 0.5, at lateral offset dy (D - 0.5) / D = dy - dy / 8 for the wall cell at offset
        // dy, which stays in that cell's row for |dy| < 4 and falls on a corner shared with the
        // next wall cell for |dy| = 4: the cells at offsets -3..=3 on each wall are seen (28
        // cells) and the 4 corner cells are not.
        //
        // Shadow. From S the pillar's near corners are at (1.5, +-0.5), so its shadow is the
        // closed cone |dy| <= dx / 3 behind it: on the east wall (dx = 4) the offsets
        // dy = -1, 0, 1, i.e. wall cells [3..=5, 8] ('w'), and in the room at dx = 3 the cells
        // dy = -1, 0, 1 ('x'; dy = +-1 lies exactly on the cone's edge: the segment to (3, +-1)
        // passes the pillar's corner (1.5, +-0.5), so blocked). Everything else is seen.
        let room = [
            "c # # # # # # # c",
            "# o o o o o o o #",
            "# o o o o o o o #",
            "# o o o o o o x w",
            "# o o o S o P x w",
            "# o o o o o o x w",
            "# o o o o o o o #",
            "# o o o o o o o #",
            "c # # # # # # # c",
        ];
        let occ: Vec<u8> = ["#", "c", "w", "P"]
            .iter()
            .map(|s| picture(&room, s.as_bytes()[0]))
            .fold(vec![0; 81], |acc, m| {
                acc.iter().zip(m).map(|(a, b)| a | b).collect()
            });
        let region = picture(&room, b'S');
        let want: Vec<u8> = ["o", "#", "S", "P"]
            .iter()
            .map(|s| picture(&room, s.as_bytes()[0]))
            .fold(vec![0; 81], |acc, m| {
                acc.iter().zip(m).map(|(a, b)| a | b).collect()
            });
        assert_eq!(want.iter().filter(|&&x| x == 1).count(), 81 - 4 - 3 - 3);
        let got = seen_from(&region, &occ, 9, 9, 10.0).unwrap();
        assert_eq!(got, want);
        assert_eq!(got, brute(&region, &occ, 9, 9, 10.0));
        // Range 4 cuts the far corners of the room: [1, 1] is at distance sqrt(18) > 4.
        let got = seen_from(&region, &occ, 9, 9, 4.0).unwrap();
        assert_eq!(got, brute(&region, &occ, 9, 9, 4.0));
        assert_eq!(got[9 + 1], 0);
        assert_eq!(got[4 * 9], 1); // [4, 0], at distance 4
    }

    #[test]
    fn region_against_walls_needs_no_sweep() {
        // The region fills the room inside the ring: it has no outside neighbour but walls, so no
        // source sweeps; the walls next to it are seen, the four corners not.
        let mut occ = vec![1u8; 25];
        let mut region = vec![0u8; 25];
        for r in 1..4 {
            for c in 1..4 {
                occ[r * 5 + c] = 0;
                region[r * 5 + c] = 1;
            }
        }
        let got = seen_from(&region, &occ, 5, 5, 3.0).unwrap();
        let mut want = vec![1u8; 25];
        for corner in [0, 4, 20, 24] {
            want[corner] = 0;
        }
        assert_eq!(got, want);
        assert_eq!(got, brute(&region, &occ, 5, 5, 3.0));
        // Range below one cell: only the region.
        assert_eq!(seen_from(&region, &occ, 5, 5, 0.9).unwrap(), region);
    }

    #[test]
    fn single_cell_regions_are_exact() {
        // With one region cell, its sweeps are the definition itself. The last trials are larger
        // and sparser, for long rings and many shadows to merge.
        let mut rng = Lcg(4242);
        for trial in 0..330 {
            let big = trial >= 300;
            let rows = if big {
                31 + trial % 11
            } else {
                1 + (trial % 14)
            };
            let cols = if big {
                29 + trial % 13
            } else {
                1 + (trial * 5) % 15
            };
            let density = if big {
                [2u64, 6, 12][trial % 3]
            } else {
                [0u64, 10, 25, 40, 60][trial % 5]
            };
            let occ: Vec<u8> = (0..rows * cols)
                .map(|_| (rng.below(100) < density) as u8)
                .collect();
            let mut region = vec![0u8; rows * cols];
            region[rng.below((rows * cols) as u64) as usize] = 1;
            let range = if big {
                [12.5, 25.0, f64::INFINITY][trial % 3]
            } else {
                [1.0, 1.5, 2.9, 4.0, 6.5, 30.0][trial % 6]
            };
            let (r0, o0) = (region.clone(), occ.clone());
            let got = seen_from(&region, &occ, rows, cols, range).unwrap();
            assert_eq!((region.clone(), occ.clone()), (r0, o0), "input modified");
            assert_eq!(
                got,
                brute(&region, &occ, rows, cols, range),
                "trial {trial}"
            );
        }
    }

    #[test]
    fn no_false_positives_and_few_misses_on_pseudo_random_maps() {
        let mut rng = Lcg(31337);
        let (mut exact, mut found) = (0usize, 0usize);
        for trial in 0..200 {
            let rows = 6 + (trial % 10);
            let cols = 6 + (trial * 7) % 11;
            let density = [5u64, 15, 30][trial % 3];
            let occ: Vec<u8> = (0..rows * cols)
                .map(|_| (rng.below(100) < density) as u8)
                .collect();
            // A small blob: a random rectangle of up to 4 x 4 cells, minus its occluders.
            let (h, w) = (1 + rng.below(4) as usize, 1 + rng.below(4) as usize);
            let (r0, c0) = (
                rng.below((rows - h + 1) as u64) as usize,
                rng.below((cols - w + 1) as u64) as usize,
            );
            let mut region = vec![0u8; rows * cols];
            for r in r0..r0 + h {
                for c in c0..c0 + w {
                    region[r * cols + c] = (occ[r * cols + c] == 0) as u8;
                }
            }
            let range = [2.0, 3.5, 5.0][trial % 3];
            let got = seen_from(&region, &occ, rows, cols, range).unwrap();
            let want = brute(&region, &occ, rows, cols, range);
            for i in 0..rows * cols {
                assert!(
                    got[i] <= want[i],
                    "trial {trial}: cell {i} seen but not visible"
                );
            }
            // Region cells are seen by definition: count the others.
            exact += (0..rows * cols)
                .filter(|&i| want[i] != 0 && region[i] == 0)
                .count();
            found += (0..rows * cols)
                .filter(|&i| got[i] != 0 && region[i] == 0)
                .count();
        }
        let recall = found as f64 / exact as f64;
        println!(
            "small regions: seen_from found {found} of {exact} exactly visible cells outside the region ({:.2} %)",
            100.0 * recall
        );
        assert!(recall >= 0.95, "recall {recall}");
    }

    #[test]
    fn no_false_positives_and_few_misses_with_clearance_regions() {
        // As the metrics use it: walls of random rectangles, the region the free cells at
        // clearance >= 2 cells, so that a band of free cells lies between region and walls.
        let mut rng = Lcg(8086);
        let (mut exact, mut found) = (0usize, 0usize);
        for trial in 0..12 {
            let (rows, cols) = (24 + trial % 5, 30 - trial % 4);
            let mut occ = vec![0u8; rows * cols];
            for _ in 0..6 + trial % 4 {
                let (h, w) = (1 + rng.below(6) as usize, 1 + rng.below(6) as usize);
                let r0 = rng.below((rows - h) as u64) as usize;
                let c0 = rng.below((cols - w) as u64) as usize;
                for r in r0..r0 + h {
                    for c in c0..c0 + w {
                        occ[r * cols + c] = 1;
                    }
                }
            }
            let clearance = crate::edt::squared_edt(&occ, rows, cols, false)
                .unwrap()
                .squared;
            let region: Vec<u8> = clearance.iter().map(|&d2| (d2 >= 4.0) as u8).collect();
            let range = [4.0, 6.0, 9.0][trial % 3];
            let got = seen_from(&region, &occ, rows, cols, range).unwrap();
            let want = brute(&region, &occ, rows, cols, range);
            for i in 0..rows * cols {
                assert!(
                    got[i] <= want[i],
                    "trial {trial}: cell {i} seen but not visible"
                );
            }
            // Region cells are seen by definition: count the others.
            exact += (0..rows * cols)
                .filter(|&i| want[i] != 0 && region[i] == 0)
                .count();
            found += (0..rows * cols)
                .filter(|&i| got[i] != 0 && region[i] == 0)
                .count();
        }
        let recall = found as f64 / exact as f64;
        println!(
            "clearance regions: seen_from found {found} of {exact} exactly visible cells outside the region ({:.2} %)",
            100.0 * recall
        );
        assert!(recall >= 0.95, "recall {recall}");
    }

    /// Timing on a 2000 x 2000 floor plan, not a test of speed (those live in benchmarks/): run
    /// with `cargo test --release -p mapbench-core -- --ignored --nocapture timing`.
    #[test]
    #[ignore]
    fn timing_on_a_large_floor_plan() {
        let (rows, cols) = (2000usize, 2000usize);
        let mut rng = Lcg(5);
        // Rooms of 100 x 100 cells: 2-cell walls with a 12-cell door in each, a pillar in each
        // room; the region is the free space at clearance >= 5 cells, as the metrics use it.
        let mut occ = vec![0u8; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                let (rr, cc) = (r % 100, c % 100);
                let wall =
                    (rr < 2 && !(40..52).contains(&cc)) || (cc < 2 && !(40..52).contains(&rr));
                occ[r * cols + c] = wall as u8;
            }
        }
        for _ in 0..400 {
            let (r, c) = (
                rng.below(rows as u64 - 4) as usize,
                rng.below(cols as u64 - 4) as usize,
            );
            for k in 0..16 {
                occ[(r + k / 4) * cols + c + k % 4] = 1;
            }
        }
        let clearance = crate::edt::squared_edt(&occ, rows, cols, false)
            .unwrap()
            .squared;
        let region: Vec<u8> = clearance.iter().map(|&d2| (d2 >= 25.0) as u8).collect();
        let t = std::time::Instant::now();
        let seen = seen_from(&region, &occ, rows, cols, 100.0).unwrap();
        let secs = t.elapsed().as_secs_f64();
        let count = |m: &[u8]| m.iter().filter(|&&x| x != 0).count();
        println!(
            "floor plan: region {} cells, seen {} cells, seen_from {secs:.2} s",
            count(&region),
            count(&seen)
        );
        // One open square region of 1600 x 1600 cells amid scattered occluders.
        let mut occ = vec![0u8; rows * cols];
        for x in occ.iter_mut() {
            *x = (rng.below(100) < 3) as u8;
        }
        let mut region = vec![0u8; rows * cols];
        for r in 200..1800 {
            for c in 200..1800 {
                occ[r * cols + c] = 0;
                region[r * cols + c] = 1;
            }
        }
        let t = std::time::Instant::now();
        let seen = seen_from(&region, &occ, rows, cols, 100.0).unwrap();
        let secs = t.elapsed().as_secs_f64();
        println!(
            "open square: seen {} cells, seen_from {secs:.2} s",
            count(&seen)
        );
    }
}
