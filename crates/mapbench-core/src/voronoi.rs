//! Generalised Voronoi diagram of a grid's traversable space, as a pixel skeleton and a graph.
//!
//! The skeleton is computed in three steps, each linear or near-linear in the number of cells:
//!
//! 1. The exact Euclidean feature transform of the obstacles (every non-free cell), from
//!    [`crate::edt`]: each cell's clearance and a nearest obstacle cell.
//! 2. Anchors, the cells where the nearest obstacle point jumps: for 4-neighbours `p`, `q` with
//!    nearest obstacles `fp`, `fq`, the bisector of `fp` and `fq` passes between them; the one of
//!    the two closer to that bisector is marked, as in the integer medial axis of W. H.
//!    Hesselink and J. B. T. M. Roerdink, "Euclidean Skeletons of Digital Image and Volume Data
//!    in Linear Time by the Integer Medial Axis Transform", IEEE TPAMI 30(12) (2008) 2204-2217.
//!    A pair counts only when `|fp - fq|` exceeds both `sqrt(2)` cells and the clearance `d` of
//!    the pair, i.e. when the two obstacle points subtend more than 60 degrees: a cell with two
//!    nearest obstacle points in the sense of the GVD. The second condition keeps the staircase
//!    of a digitised oblique wall, whose nearest cell jumps by a few cells, from seeding branches
//!    in the middle of a room; it also drops the GVD's branches into corners of more than 120
//!    degrees.
//! 3. Distance-ordered homotopic thinning (C. Pudney, "Distance-Ordered Homotopic Thinning: A
//!    Skeletonization Algorithm for 3D Digital Images", CVIU 72(3) (1998) 404-413) of the
//!    traversable cells: cells are peeled in order of increasing clearance while they are simple
//!    (removing them changes neither the 8-connected foreground nor the 4-connected background)
//!    and are not anchors. The skeleton therefore has exactly the topology of the traversable
//!    space (one connected skeleton per component, one loop per hole), lies on its ridge of
//!    clearance, and reaches into every corridor and corner that holds anchors.
//!
//! The graph turns the skeleton into nodes (clusters of skeleton cells with other than two
//! skeleton neighbours: junctions and dead ends) and edges (the chains of cells between them),
//! then prunes spurs shorter than a given length.
//!
//! The thinning keeps its per-cell state in two bit planes (foreground; queueable) over the grid
//! framed by empty cells, so that a cell's eight neighbours are three reads of a few bits from
//! memory an eighth the size of a byte a cell, with no bounds tests; the graph keeps one byte a
//! cell (skeleton, node cluster, walked) over the framed grid, and finds a cluster's number by
//! binary search in the sorted list of cluster cells.

use crate::alloc::{filled, push, zeroed};
use crate::edt::{column_pass, RowPass, RowStore};
use crate::error::{Error, Result};

/// Offsets of the 8 neighbours, clockwise from north: N, NE, E, SE, S, SW, W, NW as (drow, dcol).
const N8: [(i64, i64); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// For each of the 256 configurations of the 8 neighbours (bit i set = neighbour `N8[i]` is
/// foreground), whether the centre is a simple point for (8, 4) connectivity.
fn simple_table() -> [bool; 256] {
    let mut table = [false; 256];
    let adjacent8 = |a: usize, b: usize| {
        let (ra, ca) = N8[a];
        let (rb, cb) = N8[b];
        (ra - rb).abs() <= 1 && (ca - cb).abs() <= 1
    };
    let adjacent4 = |a: usize, b: usize| {
        let (ra, ca) = N8[a];
        let (rb, cb) = N8[b];
        (ra - rb).abs() + (ca - cb).abs() == 1
    };
    for (config, entry) in table.iter_mut().enumerate() {
        let fg: Vec<usize> = (0..8).filter(|&i| config >> i & 1 == 1).collect();
        let bg: Vec<usize> = (0..8).filter(|&i| config >> i & 1 == 0).collect();
        let components = |set: &[usize], adj: &dyn Fn(usize, usize) -> bool, need_edge: bool| {
            let mut seen = [false; 8];
            let mut count = 0;
            for &start in set {
                if seen[start] {
                    continue;
                }
                let mut stack = vec![start];
                seen[start] = true;
                let mut touches = false;
                while let Some(a) = stack.pop() {
                    // Edge neighbours (N, E, S, W) are the even indices.
                    touches |= a % 2 == 0;
                    for &b in set {
                        if !seen[b] && adj(a, b) {
                            seen[b] = true;
                            stack.push(b);
                        }
                    }
                }
                if touches || !need_edge {
                    count += 1;
                }
            }
            count
        };
        *entry = components(&fg, &adjacent8, false) == 1 && components(&bg, &adjacent4, true) == 1;
    }
    table
}

/// Bit of the 3 x 3 window index (see [`Planes::window`]) that holds neighbour `N8[i]`: the
/// window's bits 0-2 are the row above (dr = +1) from west to east, 3-5 the cell's own row,
/// 6-8 the row below.
const WINDOW_BIT: [usize; 8] = [1, 2, 5, 8, 7, 6, 3, 0];

/// The neighbour configuration (bit i = neighbour `N8[i]`, as in [`simple_table`]) of each
/// 3 x 3 window index.
fn window_configs() -> [u8; 512] {
    let mut out = [0u8; 512];
    for (w, o) in out.iter_mut().enumerate() {
        for (i, &b) in WINDOW_BIT.iter().enumerate() {
            *o |= ((w >> b & 1) as u8) << i;
        }
    }
    out
}

/// Exact `n / d` and `n % d` for `n, d < 2^32` by one multiplication: `floor(n * m / 2^64)`
/// with `m = ceil(2^64 / d)` errs by less than `n / 2^64 < 2^-32 <= 1 / d` above `n / d`,
/// too little to pass the next whole number.
#[derive(Clone, Copy)]
struct Divider {
    d: usize,
    m: u128,
}

impl Divider {
    fn new(d: usize) -> Self {
        let d = d.max(1);
        Divider {
            d,
            m: (1u128 << 64).div_ceil(d as u128),
        }
    }

    #[inline]
    fn div_rem(self, n: usize) -> (usize, usize) {
        let q = ((n as u128 * self.m) >> 64) as usize;
        (q, n - q * self.d)
    }
}

/// A squared clearance [cells²] as stored: `u32` (`u32::MAX` for none) or `f64`
/// (`INFINITY` for none); finite values are whole numbers.
trait Sq: Copy {
    /// The value for "no non-free cell at all".
    const NONE: Self;
    /// The value as `f64` (`INFINITY` for none).
    fn value(self) -> f64;
    /// The whole number of cells², `None` for none.
    fn whole(self) -> Option<u64>;
    /// From a squared distance of [`RowPass`] (a whole number or `INFINITY`).
    fn from_f64(d: f64) -> Self;
}

impl Sq for u32 {
    const NONE: Self = u32::MAX;
    #[inline]
    fn value(self) -> f64 {
        if self == u32::MAX {
            f64::INFINITY
        } else {
            f64::from(self)
        }
    }
    #[inline]
    fn whole(self) -> Option<u64> {
        (self != u32::MAX).then_some(u64::from(self))
    }
    #[inline]
    fn from_f64(d: f64) -> Self {
        // Finite values are whole numbers below the squared diagonal, under u32::MAX.
        if d.is_finite() {
            d as u32
        } else {
            u32::MAX
        }
    }
}

impl Sq for f64 {
    const NONE: Self = f64::INFINITY;
    #[inline]
    fn value(self) -> f64 {
        self
    }
    #[inline]
    fn whole(self) -> Option<u64> {
        self.is_finite().then_some(self as u64)
    }
    #[inline]
    fn from_f64(d: f64) -> Self {
        d
    }
}

/// Squared clearances [cells²], whole numbers, one per cell: 4 bytes a cell when every finite
/// one fits a `u32` (grids whose diagonal is under 65536 cells), else 8.
pub enum SquaredClearance {
    /// `u32::MAX` for infinity.
    Small(Vec<u32>),
    /// As `f64`.
    Large(Vec<f64>),
}

impl SquaredClearance {
    /// The squared clearance of cell `i` (`INFINITY` when the grid has no non-free cell).
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match self {
            SquaredClearance::Small(v) => v[i].value(),
            SquaredClearance::Large(v) => v[i],
        }
    }
}

/// The Voronoi skeleton and the clearance it was computed from.
pub struct Skeleton {
    /// 1 on skeleton cells, row-major.
    pub mask: Vec<u8>,
    /// Squared clearance [cells²] of every cell: the distance to the nearest non-free cell.
    pub clearance_sq: SquaredClearance,
}

/// How many cells ahead in its bucket the thinning asks for a cell's memory.
const PREFETCH_AHEAD: usize = 16;

/// Asks the processor to bring the cache line of `v[i]` closer (a hint: no effect on results).
#[inline(always)]
fn prefetch<T>(v: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if i < v.len() {
        // SAFETY: a prefetch never faults and changes no memory; the address is in `v`.
        unsafe {
            std::arch::x86_64::_mm_prefetch(
                v.as_ptr().add(i) as *const i8,
                std::arch::x86_64::_MM_HINT_T0,
            )
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (v, i);
}

/// The foreground plane of [`Planes`].
const FG: usize = 0;
/// The queueable plane of [`Planes`]: foreground, not an anchor, not in the queue (during the
/// feature transform, before the thinning starts: the anchors).
const PUSH: usize = 1;

/// Two bit planes over the grid framed by empty cells: each row of `wr` words per plane starts
/// with one empty word (the frame on the west: column `c` is bit `64 + c` of its row), ends with
/// at least one empty bit, and the rows are framed by an empty row above and below (grid row `r`
/// is plane row `r + 1`). The planes' words are interleaved (foreground, queueable) so that one
/// cell's bits of both share a cache line.
struct Planes {
    wr: usize,
    bits: Vec<u64>,
}

impl Planes {
    fn new(rows: usize, cols: usize) -> Result<Self> {
        let wr = 1 + (cols + 1).div_ceil(64);
        // Two words more, read (never used) by the window of the last row's last word.
        let words = (rows + 2)
            .checked_mul(2 * wr)
            .and_then(|w| w.checked_add(2))
            .ok_or_else(|| Error::TooLarge("the Voronoi skeleton's bit planes".into()))?;
        Ok(Planes {
            wr,
            bits: zeroed(words, "the Voronoi skeleton's bit planes")?,
        })
    }

    /// Index of the word of `plane` holding bit `b` of plane row `r1`.
    #[inline]
    fn word(&self, plane: usize, r1: usize, b: usize) -> usize {
        (r1 * self.wr + (b >> 6)) * 2 + plane
    }

    /// The 3 x 3 window of `plane` around grid cell `(r, c)`: bits 0-2 the row above (r + 1)
    /// from west to east, 3-5 the cell's row, 6-8 the row below.
    #[inline]
    fn window(&self, plane: usize, r: usize, c: usize) -> usize {
        // Bits 64 + c - 1 ..= 64 + c + 1 of each row, from the word holding the first and the
        // next (which the planes' two spare words give the last word of the last row).
        let b = 63 + c;
        let mid = self.word(plane, r + 1, b);
        let row = 2 * self.wr;
        let triple = |i: usize| {
            let pair = (u128::from(self.bits[i + 2]) << 64) | u128::from(self.bits[i]);
            (pair >> (b & 63)) as usize & 7
        };
        triple(mid + row) | triple(mid) << 3 | triple(mid - row) << 6
    }

    #[inline]
    fn set(&mut self, plane: usize, r: usize, c: usize) {
        let i = self.word(plane, r + 1, 64 + c);
        self.bits[i] |= 1 << (c & 63);
    }

    #[inline]
    fn clear(&mut self, plane: usize, r: usize, c: usize) {
        let i = self.word(plane, r + 1, 64 + c);
        self.bits[i] &= !(1 << (c & 63));
    }

    #[inline]
    fn get(&self, plane: usize, r: usize, c: usize) -> bool {
        self.bits[self.word(plane, r + 1, 64 + c)] >> (c & 63) & 1 == 1
    }
}

/// Marks the anchors of row `r` in the `PUSH` plane: of each pair of foreground neighbours `p`
/// (in row `r`, flat nearest obstacles `here`, -1 for none) and `q` (right of it, or below it in
/// row `r + 1`, whose nearest obstacles are `below`) whose nearest obstacles are far apart, the
/// one on the far side of their bisector.
fn mark_anchors<T: Sq>(
    planes: &mut Planes,
    sq: &[T],
    div: Divider,
    r: usize,
    here: &[i64],
    below: Option<&[i64]>,
) {
    let cols = div.d;
    let ri = r as i64;
    let mark = |planes: &mut Planes, c: usize, qr: usize, qc: usize, np: i64, nq: i64| {
        let (fpr, fpc) = div.div_rem(np as usize);
        let (fqr, fqc) = div.div_rem(nq as usize);
        let (fpr, fpc, fqr, fqc) = (fpr as i64, fpc as i64, fqr as i64, fqc as i64);
        let (dr, dc) = (fpr - fqr, fpc - fqc);
        let chord_sq = (dr * dr + dc * dc) as f64;
        let (p, q) = (r * cols + c, qr * cols + qc);
        if chord_sq <= 2.0 || chord_sq <= sq[p].value().min(sq[q].value()) {
            return;
        }
        let crit = (ri + qr as i64 - fpr - fqr) * dr + (c as i64 + qc as i64 - fpc - fqc) * dc;
        if crit > 0 {
            planes.set(PUSH, qr, qc);
        } else {
            planes.set(PUSH, r, c);
        }
    };
    for j in 1..planes.wr {
        let mut word = planes.bits[planes.word(FG, r + 1, 64 * j)];
        while word != 0 {
            let c = 64 * (j - 1) + word.trailing_zeros() as usize;
            word &= word - 1;
            let np = here[c];
            if np < 0 {
                continue;
            }
            if c + 1 < cols {
                let nq = here[c + 1];
                if nq >= 0 && nq != np && planes.get(FG, r, c + 1) {
                    mark(planes, c, r, c + 1, np, nq);
                }
            }
            if let Some(below) = below {
                let nq = below[c];
                if nq >= 0 && nq != np && planes.get(FG, r + 1, c) {
                    mark(planes, c, r + 1, c, np, nq);
                }
            }
        }
    }
}

/// The foreground bits of row `r` (free cells whose squared clearance is at least `min_sq`)
/// into the `FG` plane; returns the largest finite squared clearance among them.
fn foreground_row<T: Sq>(planes: &mut Planes, free: &[u8], sq: &[T], min_sq: f64, r: usize) -> u64 {
    // For whole numbers v, v >= min_sq exactly when v >= ceil(min_sq).
    let least = if min_sq.is_nan() {
        u64::MAX
    } else if min_sq <= 0.0 {
        0
    } else {
        min_sq.ceil() as u64
    };
    let none_fg = f64::INFINITY >= min_sq;
    let mut max_sq = 0u64;
    let first = planes.word(FG, r + 1, 64);
    for (j, (f, s)) in free.chunks(64).zip(sq.chunks(64)).enumerate() {
        let mut word = 0u64;
        for (i, (&fi, &si)) in f.iter().zip(s).enumerate() {
            let fg = fi != 0
                && match si.whole() {
                    Some(v) => {
                        max_sq = max_sq.max(if v >= least { v } else { 0 });
                        v >= least
                    }
                    None => none_fg,
                };
            word |= u64::from(fg) << i;
        }
        planes.bits[first + 2 * j] = word;
    }
    max_sq
}

/// The Voronoi skeleton of the traversable space: free cells (`free != 0`) whose clearance, the
/// distance to the nearest non-free cell, is at least `min_clearance_cells`.
///
/// # Errors
/// [`Error::TooLarge`] when the grid has `2^32` cells or more, or the clearance (4 or 8 bytes a
/// cell), the bit planes (1/4 byte), the skeleton (1) or the thinning's queue cannot be
/// allocated.
pub fn skeleton(
    free: &[u8],
    rows: usize,
    cols: usize,
    min_clearance_cells: f64,
) -> Result<Skeleton> {
    let n = rows * cols;
    assert_eq!(free.len(), n, "mask size does not match rows x cols");
    if n > u32::MAX as usize {
        return Err(Error::TooLarge(format!(
            "the Voronoi skeleton takes grids of fewer than 2^32 cells, not {rows} x {cols}"
        )));
    }
    // The column pass keeps its rows in the clearance buffer, which each row of the second pass
    // reads (through a copy of the row) before overwriting it.
    let diag_sq = (rows.saturating_sub(1) as u128).pow(2) + (cols.saturating_sub(1) as u128).pow(2);
    const CLEARANCE: &str = "the Voronoi skeleton's clearance";
    if diag_sq < u32::MAX as u128 {
        // The column pass writes every cell before it reads any.
        let mut v = zeroed(n, CLEARANCE)?;
        column_pass(free, rows, cols, |f| f == 0, v.as_mut_slice());
        let mask = thinned(free, rows, cols, min_clearance_cells, &mut v)?;
        Ok(Skeleton {
            mask,
            clearance_sq: SquaredClearance::Small(v),
        })
    } else {
        let mut v = zeroed(n, CLEARANCE)?;
        column_pass(free, rows, cols, |f| f == 0, v.as_mut_slice());
        let mask = thinned(free, rows, cols, min_clearance_cells, &mut v)?;
        Ok(Skeleton {
            mask,
            clearance_sq: SquaredClearance::Large(v),
        })
    }
}

/// The skeleton mask, from the column pass's rows in `sq`, which it turns into the squared
/// clearances.
fn thinned<T: Sq>(
    free: &[u8],
    rows: usize,
    cols: usize,
    min_clearance_cells: f64,
    sq: &mut [T],
) -> Result<Vec<u8>>
where
    [T]: RowStore,
{
    let n = rows * cols;
    let min_sq = min_clearance_cells * min_clearance_cells;
    let div = Divider::new(cols);
    let mut planes = Planes::new(rows, cols)?;
    // The squared clearance, the foreground and the anchors row by row as the distance
    // transform's second pass completes each row: the anchor test of row r needs the nearest
    // obstacles of rows r and r + 1 only, so two rows of them are kept instead of a full-size
    // array.
    let mut max_sq = 0u64;
    {
        let mut pass = RowPass::new(cols);
        let mut copy = vec![T::NONE; cols];
        let mut line = vec![f64::INFINITY; cols];
        let mut prev = vec![-1i64; cols];
        let mut cur = vec![-1i64; cols];
        for r in 0..rows {
            let span = r * cols..(r + 1) * cols;
            let out = &mut sq[span.clone()];
            copy.copy_from_slice(out);
            pass.run(
                r,
                |c| RowStore::get(copy.as_slice(), c),
                &mut line,
                Some(&mut cur),
            );
            for (o, &d) in out.iter_mut().zip(&line) {
                *o = T::from_f64(d);
            }
            max_sq = max_sq.max(foreground_row(
                &mut planes,
                &free[span.clone()],
                out,
                min_sq,
                r,
            ));
            if r > 0 {
                mark_anchors(&mut planes, sq, div, r - 1, &prev, Some(&cur));
            }
            std::mem::swap(&mut prev, &mut cur);
        }
        if rows > 0 {
            mark_anchors(&mut planes, sq, div, rows - 1, &prev, None);
        }
    }
    // The queueable plane: foreground cells that are not anchors.
    for pair in planes.bits.chunks_exact_mut(2) {
        pair[1] = pair[0] & !pair[1];
    }

    // Distance-ordered homotopic thinning with a bucket queue over the squared clearance (whole
    // numbers of cells², so the order is exact); cells within a bucket go in the order they were
    // queued, which keeps the result deterministic. A cell re-queued below the current level
    // (a neighbour of a removed cell that was not simple before) is taken at the current level,
    // as in Pudney's algorithm. Very open maps (clearance over 1024 cells) share buckets
    // between neighbouring clearances, so the bucket table stays small.
    const MAX_BUCKETS: u64 = 1 << 20;
    let levels = (max_sq + 2).min(MAX_BUCKETS) as usize;
    let key = |v: T| -> usize {
        let k = v.whole().unwrap_or(max_sq + 1);
        if max_sq + 2 <= MAX_BUCKETS {
            k as usize
        } else {
            (k as u128 * (MAX_BUCKETS - 1) as u128 / (max_sq + 1) as u128) as usize
        }
    };
    const QUEUE: &str = "the Voronoi skeleton's thinning queue";
    let mut buckets: Vec<Vec<u32>> = filled(levels, Vec::new(), QUEUE)?;
    // The first cells queued, in raster order: queueable cells with a neighbour outside the
    // foreground.
    let wr = planes.wr;
    for r in 0..rows {
        for j in 1..wr {
            let w = |dr: usize, dj: usize| planes.bits[planes.word(FG, r + dr, 64 * (j + dj - 1))];
            // The foreground of a row shifted so that bit i holds column i - 1 (west) / i + 1.
            let west = |dr: usize| w(dr, 1) << 1 | w(dr, 0) >> 63;
            let east = |dr: usize| w(dr, 1) >> 1 | w(dr, 2) << 63;
            let inner = (0..3).fold(!0u64, |acc, dr| acc & west(dr) & east(dr)) & w(0, 1) & w(2, 1);
            let i = planes.word(PUSH, r + 1, 64 * j);
            let mut first = planes.bits[i] & !inner;
            planes.bits[i] &= !first;
            while first != 0 {
                let c = 64 * (j - 1) + first.trailing_zeros() as usize;
                first &= first - 1;
                let p = r * cols + c;
                push(&mut buckets[key(sq[p])], p as u32, QUEUE)?;
            }
        }
    }
    let simple = simple_table();
    let configs = window_configs();
    let simple_window: Vec<bool> = configs.iter().map(|&k| simple[k as usize]).collect();
    // Flat offsets of the neighbours.
    let step = N8.map(|(dr, dc)| dr as isize * cols as isize + dc as isize);
    for level in 0..levels {
        let mut i = 0;
        while i < buckets[level].len() {
            let p = buckets[level][i] as usize;
            if let Some(&ahead) = buckets[level].get(i + PREFETCH_AHEAD) {
                let (ar, ac) = div.div_rem(ahead as usize);
                for dr in 0..3 {
                    prefetch(&planes.bits, planes.word(FG, ar + dr, 64 + ac));
                }
                let ahead = ahead as usize;
                prefetch(sq, ahead.saturating_sub(cols));
                prefetch(sq, ahead);
                prefetch(sq, ahead + cols);
            }
            i += 1;
            let (r, c) = div.div_rem(p);
            if !simple_window[planes.window(FG, r, c)] {
                // Out of the queue, still foreground: queueable again.
                planes.set(PUSH, r, c);
                continue;
            }
            planes.clear(FG, r, c);
            let mut around = configs[planes.window(PUSH, r, c)];
            while around != 0 {
                let k = around.trailing_zeros() as usize;
                around &= around - 1;
                let (dr, dc) = N8[k];
                let (qr, qc) = ((r as i64 + dr) as usize, (c as i64 + dc) as usize);
                planes.clear(PUSH, qr, qc);
                let q = p.wrapping_add_signed(step[k]);
                push(&mut buckets[key(sq[q]).max(level)], q as u32, QUEUE)?;
            }
        }
        buckets[level] = Vec::new();
    }
    drop(buckets);
    // The skeleton: the foreground left.
    let mut mask: Vec<u8> = zeroed(n, "the Voronoi skeleton")?;
    for r in 0..rows {
        for j in 1..wr {
            let mut word = planes.bits[planes.word(FG, r + 1, 64 * j)];
            while word != 0 {
                let c = 64 * (j - 1) + word.trailing_zeros() as usize;
                word &= word - 1;
                mask[r * cols + c] = 1;
            }
        }
    }
    Ok(mask)
}

/// What a graph node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// One skeleton neighbour: the end of a branch.
    DeadEnd = 0,
    /// Three or more branches meet.
    Junction = 1,
    /// A node placed on a cycle that has no junction, so that the cycle is represented.
    Loop = 2,
    /// A skeleton of a single cluster with no branches (a round room).
    Isolated = 3,
}

/// A node of the Voronoi graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Flat index of the node's cell (its cluster's cell of largest clearance).
    pub cell: usize,
    /// What the node is, after pruning.
    pub kind: NodeKind,
}

/// An edge of the Voronoi graph: the chain of skeleton cells between two nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// Index of the first node.
    pub a: usize,
    /// Index of the second node (may equal `a` for a loop).
    pub b: usize,
    /// Flat indices of the cells from node `a`'s cell to node `b`'s cell.
    pub cells: Vec<usize>,
    /// Length of the polyline [cells]: 1 per edge step, sqrt(2) per diagonal step.
    pub length_cells: f64,
    /// Smallest clearance along the edge [cells].
    pub min_clearance_cells: f64,
    /// For an edge from a node to itself, the length of the closed chain of skeleton cells it
    /// runs along [cells] (without the steps inside the node's cluster to its cell); for other
    /// edges equal to `length_cells`.
    pub loop_length_cells: f64,
}

/// A Voronoi graph: nodes and edges.
#[derive(Debug, Clone, Default)]
pub struct Graph {
    /// The nodes.
    pub nodes: Vec<Node>,
    /// The edges.
    pub edges: Vec<Edge>,
}

/// Length of the step between cells `a` and `b` [cells] (row and column by `div`, dividing by
/// the grid's columns): 1 along an axis, sqrt(2) diagonally, the Euclidean distance otherwise.
fn step_length(a: usize, b: usize, div: Divider) -> f64 {
    let (ar, ac) = div.div_rem(a);
    let (br, bc) = div.div_rem(b);
    let (dr, dc) = ((ar as i64 - br as i64).abs(), (ac as i64 - bc as i64).abs());
    match dr + dc {
        0 => 0.0,
        1 => 1.0,
        2 if dr == 1 => std::f64::consts::SQRT_2,
        _ => ((dr * dr + dc * dc) as f64).sqrt(),
    }
}

fn polyline_length(cells: &[usize], div: Divider) -> f64 {
    cells.windows(2).map(|w| step_length(w[0], w[1], div)).sum()
}

/// Bits of the graph's per-cell state over the framed grid: skeleton cell, node cluster cell,
/// walked chain cell; bits 4-7 the number of skeleton neighbours.
const SKEL: u8 = 1;
const CLUSTER: u8 = 2;
const VISITED: u8 = 4;
const DEGREE_SHIFT: u8 = 4;

/// A cell as its index in the framed grid (`f`) and in the grid (`p`).
#[derive(Clone, Copy, PartialEq, Eq)]
struct Cell {
    f: usize,
    p: usize,
}

/// The skeleton over the framed grid (one empty cell around it, so that every skeleton cell
/// has 8 neighbours in the grid), with the node cluster of each cluster cell.
struct Walker<'a> {
    state: Vec<u8>,
    /// Offsets of the neighbours `N8` in the framed grid and in the grid.
    framed_step: [isize; 8],
    step: [isize; 8],
    /// (framed cell, cluster) of every cluster cell, sorted by cell: the first clusters, then the
    /// loop nodes (made in raster order, so sorted too).
    clusters: Vec<(u32, u32)>,
    loops: Vec<(u32, u32)>,
    clearance_sq: &'a SquaredClearance,
    div: Divider,
    /// The cells of the edge being walked.
    scratch: Vec<usize>,
}

impl Walker<'_> {
    #[inline]
    fn neighbour(&self, a: Cell, k: usize) -> Cell {
        Cell {
            f: a.f.wrapping_add_signed(self.framed_step[k]),
            p: a.p.wrapping_add_signed(self.step[k]),
        }
    }

    /// The skeleton neighbours of `a`, in the order of `N8`.
    fn neighbours(&self, a: Cell) -> impl Iterator<Item = Cell> + '_ {
        (0..8)
            .map(move |k| self.neighbour(a, k))
            .filter(|q| self.state[q.f] & SKEL != 0)
    }

    #[inline]
    fn in_cluster(&self, a: Cell) -> bool {
        self.state[a.f] & CLUSTER != 0
    }

    /// The node of cluster cell `a`.
    fn cluster(&self, a: Cell) -> usize {
        let f = a.f as u32;
        let find = |list: &[(u32, u32)]| {
            list.binary_search_by_key(&f, |&(cell, _)| cell)
                .ok()
                .map(|i| list[i].1 as usize)
        };
        find(&self.clusters)
            .or_else(|| find(&self.loops))
            .expect("a cluster cell is listed")
    }

    /// Walks the chain that leaves node `start_node`'s cluster cell `from` through `first`,
    /// until it enters a cluster.
    fn trace(
        &mut self,
        start_node: usize,
        first: Cell,
        from: Cell,
        nodes: &[Node],
    ) -> Result<Edge> {
        const CELLS: &str = "a Voronoi graph edge's cells";
        // Walked in the walker's scratch vector, copied out at its final length.
        let mut cells = std::mem::take(&mut self.scratch);
        cells.clear();
        push(&mut cells, nodes[start_node].cell, CELLS)?;
        push(&mut cells, from.p, CELLS)?;
        let (mut prev, mut cur) = (from, first);
        let end_node;
        loop {
            push(&mut cells, cur.p, CELLS)?;
            if self.in_cluster(cur) {
                end_node = self.cluster(cur);
                break;
            }
            self.state[cur.f] |= VISITED;
            // A chain cell has exactly two skeleton neighbours: the next one is the one that is
            // neither `prev` nor walked already (nor the start cell).
            match self
                .neighbours(cur)
                .find(|&q| q != prev && q != from && self.state[q.f] & VISITED == 0)
            {
                Some(q) => {
                    prev = cur;
                    cur = q;
                }
                None => {
                    // The chain ends next to a node cell (possibly the one it started from).
                    match self
                        .neighbours(cur)
                        .find(|&q| self.in_cluster(q) && q != prev)
                    {
                        Some(q) => {
                            push(&mut cells, q.p, CELLS)?;
                            end_node = self.cluster(q);
                        }
                        None => end_node = start_node,
                    }
                    break;
                }
            }
        }
        // The closed chain from `from` to the last cell walked (a cell of the end cluster) and
        // back in one step, when the edge returns to its own node.
        let loop_length_cells = if end_node == start_node {
            let chain = &cells[1..];
            polyline_length(chain, self.div)
                + step_length(*chain.last().unwrap(), chain[0], self.div)
        } else {
            0.0
        };
        push(&mut cells, nodes[end_node].cell, CELLS)?;
        cells.dedup();
        let min_sq = cells
            .iter()
            .map(|&i| self.clearance_sq.get(i))
            .fold(f64::INFINITY, f64::min);
        let length_cells = polyline_length(&cells, self.div);
        let walked = cells;
        let cells = filled(walked.len(), 0usize, CELLS).map(|mut v| {
            v.copy_from_slice(&walked);
            v
        })?;
        self.scratch = walked;
        Ok(Edge {
            a: start_node,
            b: end_node,
            length_cells,
            min_clearance_cells: min_sq.sqrt(),
            loop_length_cells: if end_node == start_node {
                loop_length_cells
            } else {
                length_cells
            },
            cells,
        })
    }
}

/// Turns a skeleton into a graph and prunes spurs: an edge from a dead end to a junction shorter
/// than `min_branch_cells` is removed (the longest branches of a junction are kept so that it
/// keeps at least two), then nodes left with two edges are merged away.
///
/// # Errors
/// [`Error::TooLarge`] when the state of the framed grid (1 byte a cell), the list of skeleton
/// cells (4 bytes each), the node clusters or an edge's cells cannot be allocated.
pub fn graph(skel: &Skeleton, rows: usize, cols: usize, min_branch_cells: f64) -> Result<Graph> {
    let n = rows * cols;
    let mask = &skel.mask;
    assert_eq!(mask.len(), n, "skeleton size does not match rows x cols");
    let w = cols + 2;
    let framed = (rows + 2)
        .checked_mul(w)
        .filter(|&f| f <= u32::MAX as usize)
        .ok_or_else(|| {
            Error::TooLarge(format!(
                "the Voronoi graph takes grids of fewer than 2^32 cells, not {rows} x {cols}"
            ))
        })?;
    let framed_step = N8.map(|(dr, dc)| dr as isize * w as isize + dc as isize);
    let step = N8.map(|(dr, dc)| dr as isize * cols as isize + dc as isize);
    let mut walker = Walker {
        state: zeroed(framed, "the Voronoi graph's cell states")?,
        framed_step,
        step,
        clusters: Vec::new(),
        loops: Vec::new(),
        clearance_sq: &skel.clearance_sq,
        div: Divider::new(cols),
        scratch: Vec::new(),
    };
    // The skeleton cells in raster order, and their degrees.
    const SKELETON: &str = "the Voronoi graph's skeleton cells";
    let mut skeleton: Vec<Cell> = Vec::new();
    for r in 0..rows {
        let row = &mask[r * cols..(r + 1) * cols];
        let mut c0 = 0;
        for chunk in row.chunks(8) {
            let any = match <[u8; 8]>::try_from(chunk) {
                Ok(bytes) => u64::from_ne_bytes(bytes) != 0,
                Err(_) => chunk.iter().any(|&m| m != 0),
            };
            if any {
                for (i, &m) in chunk.iter().enumerate() {
                    if m != 0 {
                        let c = c0 + i;
                        let a = Cell {
                            f: (r + 1) * w + c + 1,
                            p: r * cols + c,
                        };
                        walker.state[a.f] = SKEL;
                        push(&mut skeleton, a, SKELETON)?;
                    }
                }
            }
            c0 += chunk.len();
        }
    }
    for &a in &skeleton {
        let degree = walker.neighbours(a).count() as u8;
        walker.state[a.f] |= degree << DEGREE_SHIFT;
    }
    let degree = |state: &[u8], a: Cell| state[a.f] >> DEGREE_SHIFT;
    // Node clusters: 8-connected groups of skeleton cells with a degree other than 2.
    const CLUSTERS: &str = "the Voronoi graph's node clusters";
    let mut nodes: Vec<Node> = Vec::new();
    let mut stack: Vec<Cell> = Vec::new();
    let mut clusters: Vec<(u32, u32)> = Vec::new();
    for &p in &skeleton {
        if degree(&walker.state, p) == 2 || walker.in_cluster(p) {
            continue;
        }
        let id = nodes.len();
        walker.state[p.f] |= CLUSTER;
        push(&mut clusters, (p.f as u32, id as u32), CLUSTERS)?;
        push(&mut stack, p, "the Voronoi graph's cluster search")?;
        while let Some(a) = stack.pop() {
            for k in 0..8 {
                let b = walker.neighbour(a, k);
                let s = walker.state[b.f];
                if s & (SKEL | CLUSTER) == SKEL && s >> DEGREE_SHIFT != 2 {
                    walker.state[b.f] |= CLUSTER;
                    push(&mut clusters, (b.f as u32, id as u32), CLUSTERS)?;
                    push(&mut stack, b, "the Voronoi graph's cluster search")?;
                }
            }
        }
        let kind = if degree(&walker.state, p) == 0 {
            NodeKind::Isolated
        } else {
            NodeKind::Junction
        };
        // The node's cell, its cluster's cell of largest clearance, is set below.
        push(
            &mut nodes,
            Node { cell: p.p, kind },
            "the Voronoi graph's nodes",
        )?;
    }
    drop(stack);
    clusters.sort_unstable();
    walker.clusters = clusters;
    // Each cluster's cell of largest clearance (the smallest such cell on a tie: an order of
    // the cells that does not depend on the order they are visited in), visiting the cluster
    // cells in raster order, so that the clearances are read in order of address.
    let framed_div = Divider::new(w);
    let unframed = |f: usize| {
        let (r1, c1) = framed_div.div_rem(f);
        (r1 - 1) * cols + c1 - 1
    };
    for &(f, id) in &walker.clusters {
        let (a, node) = (unframed(f as usize), &mut nodes[id as usize]);
        let (ca, cb) = (skel.clearance_sq.get(a), skel.clearance_sq.get(node.cell));
        if ca > cb || (ca == cb && a < node.cell) {
            node.cell = a;
        }
    }
    let mut edges: Vec<Edge> = Vec::new();
    // Edges leaving each cluster, in raster order of the cluster cells.
    for i in 0..walker.clusters.len() {
        let (f, id) = walker.clusters[i];
        let (f, id) = (f as usize, id as usize);
        let p = Cell { f, p: unframed(f) };
        for k in 0..8 {
            let q = walker.neighbour(p, k);
            if walker.state[q.f] & (SKEL | CLUSTER | VISITED) == SKEL {
                let e = walker.trace(id, q, p, &nodes)?;
                push(&mut edges, e, "the Voronoi graph's edges")?;
            }
        }
    }
    // Cycles of chain cells with no node: place a loop node on the cycle's first cell.
    for &p in &skeleton {
        if walker.state[p.f] & (CLUSTER | VISITED) == 0 {
            let id = nodes.len();
            let node = Node {
                cell: p.p,
                kind: NodeKind::Loop,
            };
            push(&mut nodes, node, "the Voronoi graph's nodes")?;
            walker.state[p.f] |= CLUSTER | VISITED;
            push(&mut walker.loops, (p.f as u32, id as u32), CLUSTERS)?;
            let first = walker
                .neighbours(p)
                .next()
                .expect("a chain cell has two neighbours");
            let mut e = walker.trace(id, first, p, &nodes)?;
            e.b = id;
            push(&mut edges, e, "the Voronoi graph's edges")?;
        }
    }
    let mut g = Graph { nodes, edges };
    prune(&mut g, walker.div, min_branch_cells);
    Ok(g)
}

fn node_degrees(g: &Graph) -> Vec<usize> {
    let mut deg = vec![0usize; g.nodes.len()];
    for e in &g.edges {
        deg[e.a] += 1;
        deg[e.b] += 1;
    }
    deg
}

/// The shortest 8-connected cycle of cells that encloses a cell: the four diagonal steps around
/// it. Shorter cycles of the skeleton enclose no hole.
const MIN_HOLE_CYCLE_CELLS: f64 = 4.0 * std::f64::consts::SQRT_2 - 1e-9;

/// Removes short spurs, merges nodes of degree two, drops unused nodes and sets node kinds.
fn prune(g: &mut Graph, div: Divider, min_branch_cells: f64) {
    let deg = node_degrees(g);
    // Spurs per junction, shortest first; keep the junction at degree >= 2.
    let mut remove_edge = vec![false; g.edges.len()];
    let mut remove_node = vec![false; g.nodes.len()];
    // (junction, length, edge, dead end) of each spur.
    let mut spurs: Vec<(usize, f64, usize, usize)> = Vec::new();
    for (i, e) in g.edges.iter().enumerate() {
        if e.a == e.b && e.loop_length_cells < min_branch_cells.max(MIN_HOLE_CYCLE_CELLS) {
            // A cycle shorter than a branch, or too short to enclose even one cell, goes
            // around nothing a robot could pass on both sides: an artefact of a thick cluster
            // of skeleton cells.
            remove_edge[i] = true;
            continue;
        }
        if e.length_cells >= min_branch_cells {
            continue;
        }
        let (end, hub) = if deg[e.a] == 1 && deg[e.b] >= 3 {
            (e.a, e.b)
        } else if deg[e.b] == 1 && deg[e.a] >= 3 {
            (e.b, e.a)
        } else {
            continue;
        };
        spurs.push((hub, e.length_cells, i, end));
    }
    // Two edges between the same two nodes whose cycle is too short to enclose a cell: a
    // bubble in a thick cluster; the longer one goes.
    let mut by_pair: PairMap = Default::default();
    for (i, e) in g.edges.iter().enumerate() {
        if e.a == e.b || remove_edge[i] {
            continue;
        }
        let key = (e.a.min(e.b), e.a.max(e.b));
        if let Some(&j) = by_pair.get(&key) {
            let other = &g.edges[j];
            if e.length_cells + other.length_cells < MIN_HOLE_CYCLE_CELLS {
                let longer = if e.length_cells > other.length_cells {
                    i
                } else {
                    j
                };
                remove_edge[longer] = true;
                by_pair.insert(key, i + j - longer);
                continue;
            }
        }
        by_pair.insert(key, i);
    }
    drop(by_pair);
    // Each junction's spurs, shortest first (ties by edge).
    spurs.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)).then(x.2.cmp(&y.2)));
    let mut at = 0;
    while at < spurs.len() {
        let hub = spurs[at].0;
        let mut d = deg[hub];
        while at < spurs.len() && spurs[at].0 == hub {
            let (_, _, i, end) = spurs[at];
            at += 1;
            if d <= 2 {
                continue;
            }
            remove_edge[i] = true;
            remove_node[end] = true;
            d -= 1;
        }
    }
    // Merge nodes of degree two (not loop nodes on their own cycle). Merging a node leaves the
    // degree of every other node as it was, so one pass in node order does them all; the
    // incidence lists (one flat array, node v's at `start[v]..start[v] + count[v]`) make each
    // merge cost the degree of the two far ends, not the graph.
    // The edges kept, in their order; a removed edge leaves an empty slot.
    let mut slots: Vec<Option<Edge>> = g
        .edges
        .drain(..)
        .zip(remove_edge)
        .map(|(e, removed)| (!removed).then_some(e))
        .collect();
    let mut count = vec![0usize; g.nodes.len()];
    for e in slots.iter().flatten() {
        count[e.a] += 1;
        count[e.b] += 1;
    }
    let mut start = vec![0usize; g.nodes.len() + 1];
    for v in 0..g.nodes.len() {
        start[v + 1] = start[v] + count[v];
    }
    let mut incident = vec![0usize; start[g.nodes.len()]];
    let mut fill = start.clone();
    for (i, e) in slots.iter().enumerate() {
        let Some(e) = e else { continue };
        for end in [e.a, e.b] {
            incident[fill[end]] = i;
            fill[end] += 1;
        }
    }
    drop(fill);
    for v in 0..g.nodes.len() {
        let at = start[v];
        if remove_node[v] || count[v] != 2 || incident[at] == incident[at + 1] {
            continue;
        }
        let (i, j) = (incident[at], incident[at + 1]);
        let mut e1 = slots[i].take().expect("incident edges are alive");
        let mut e2 = slots[j].take().expect("incident edges are alive");
        let e1_turned = e1.b != v;
        if e1_turned {
            e1.cells.reverse();
            std::mem::swap(&mut e1.a, &mut e1.b);
        }
        if e2.a != v {
            e2.cells.reverse();
            std::mem::swap(&mut e2.a, &mut e2.b);
        }
        let mut cells = e1.cells;
        let joint = cells.len() - 1;
        cells.extend_from_slice(&e2.cells[1..]);
        // The length is the sum of the steps in order (`polyline_length`): when e1 kept its
        // direction, its length is that sum over its own cells, to be continued over e2's.
        let length_cells = if e1_turned {
            polyline_length(&cells, div)
        } else {
            cells[joint..]
                .windows(2)
                .map(|w| step_length(w[0], w[1], div))
                .fold(e1.length_cells, |sum, x| sum + x)
        };
        let k = slots.len();
        let (a, b) = (e1.a, e2.b);
        slots.push(Some(Edge {
            a,
            b,
            length_cells,
            loop_length_cells: length_cells,
            min_clearance_cells: e1.min_clearance_cells.min(e2.min_clearance_cells),
            cells,
        }));
        // The far ends now hold the merged edge where they held i and j.
        for end in [a, b] {
            let list = &mut incident[start[end]..start[end] + count[end]];
            if let Some(slot) = list.iter_mut().find(|x| **x == i || **x == j) {
                *slot = k;
            }
        }
        count[v] = 0;
        remove_node[v] = true;
    }
    let mut edges: Vec<Edge> = slots.into_iter().flatten().collect();
    // Renumber the kept nodes and set their kinds from their degree.
    let mut new_id = vec![usize::MAX; g.nodes.len()];
    let mut nodes = Vec::new();
    for (v, node) in g.nodes.iter().enumerate() {
        if !remove_node[v] {
            new_id[v] = nodes.len();
            nodes.push(node.clone());
        }
    }
    for e in edges.iter_mut() {
        e.a = new_id[e.a];
        e.b = new_id[e.b];
    }
    let mut deg = vec![0usize; nodes.len()];
    for e in &edges {
        deg[e.a] += 1;
        deg[e.b] += 1;
    }
    for (v, node) in nodes.iter_mut().enumerate() {
        node.kind = match deg[v] {
            0 => NodeKind::Isolated,
            1 => NodeKind::DeadEnd,
            2 => NodeKind::Loop,
            _ => NodeKind::Junction,
        };
    }
    // Deterministic order: edges by their endpoints and first cells (a stable sort of the
    // edges' numbers, so that equal edges keep their order).
    // The ends (fewer than 2^32 nodes: fewer than the grid's cells) packed in one number.
    let ends = |e: &Edge| ((e.a.min(e.b) as u64) << 32) | e.a.max(e.b) as u64;
    let mut order: Vec<(u64, usize)> = edges.iter().map(ends).zip(0..).collect();
    order.sort_by(|x, y| {
        x.0.cmp(&y.0)
            .then_with(|| edges[x.1].cells.cmp(&edges[y.1].cells))
    });
    let mut taken: Vec<Option<Edge>> = edges.drain(..).map(Some).collect();
    edges.extend(
        order
            .iter()
            .map(|&(_, i)| taken[i].take().expect("each edge once")),
    );
    g.nodes = nodes;
    g.edges = edges;
}

/// Multiplicative hashing of node pairs (the "Fx" hash of the Rust compiler): the pairs are not
/// chosen by an adversary, so the standard library's keyed SipHash buys nothing here.
#[derive(Default)]
struct PairHasher(u64);

impl std::hash::Hasher for PairHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    #[inline]
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x517c_c1b7_2722_0a95);
    }

    #[inline]
    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

type PairMap =
    std::collections::HashMap<(usize, usize), usize, std::hash::BuildHasherDefault<PairHasher>>;

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses a hand-drawn grid: '.' free, '#' obstacle; the first text line is the top row.
    fn parse(drawing: &str) -> (Vec<u8>, usize, usize) {
        let lines: Vec<&str> = drawing
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        let (rows, cols) = (lines.len(), lines[0].len());
        let mut free = vec![0u8; rows * cols];
        for (i, line) in lines.iter().enumerate() {
            let r = rows - 1 - i;
            for (c, ch) in line.chars().enumerate() {
                free[r * cols + c] = (ch == '.') as u8;
            }
        }
        (free, rows, cols)
    }

    fn draw(mask: &[u8], free: &[u8], rows: usize, cols: usize) -> String {
        let mut out = String::new();
        for r in (0..rows).rev() {
            for c in 0..cols {
                let i = r * cols + c;
                out.push(if mask[i] != 0 {
                    'o'
                } else if free[i] != 0 {
                    '.'
                } else {
                    '#'
                });
            }
            out.push('\n');
        }
        out
    }

    fn components(mask: &[u8], rows: usize, cols: usize) -> usize {
        let mut seen = vec![false; mask.len()];
        let mut count = 0;
        for s in 0..mask.len() {
            if mask[s] == 0 || seen[s] {
                continue;
            }
            count += 1;
            let mut stack = vec![s];
            seen[s] = true;
            while let Some(p) = stack.pop() {
                let (r, c) = ((p / cols) as i64, (p % cols) as i64);
                for (dr, dc) in N8 {
                    let (rr, cc) = (r + dr, c + dc);
                    if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                        let q = rr as usize * cols + cc as usize;
                        if mask[q] != 0 && !seen[q] {
                            seen[q] = true;
                            stack.push(q);
                        }
                    }
                }
            }
        }
        count
    }

    /// The thinning as it was before its state moved to bit planes (commit 90acffe: one byte a
    /// cell, bounds-tested neighbours), kept as the reference the bit planes must equal.
    mod reference {
        use super::super::*;

        /// Bits of the per-cell state of the thinning: foreground, anchor, queued (one byte a cell for
        /// the three).
        const FG: u8 = 1;
        const ANCHOR: u8 = 2;
        const QUEUED: u8 = 4;

        /// The foreground (bit `FG`) configuration of the 8 neighbours of `(r, c)`.
        #[inline]
        fn neighbour_config(mask: &[u8], rows: usize, cols: usize, r: usize, c: usize) -> usize {
            let mut config = 0usize;
            for (i, &(dr, dc)) in N8.iter().enumerate() {
                let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                    config |= ((mask[rr as usize * cols + cc as usize] & FG) as usize) << i;
                }
            }
            config
        }

        /// Marks the anchors of row `r`: of each pair of foreground neighbours `p` (in row `r`) and `q`
        /// (right of it, or below it in row `r + 1`, whose nearest obstacles are `below`) whose nearest
        /// obstacles are far apart, the one on the far side of their bisector.
        #[allow(clippy::too_many_arguments)]
        fn mark_anchors(
            free: &[u8],
            sq: &SquaredClearance,
            min_sq: f64,
            cols: usize,
            r: usize,
            here: &[i64],
            below: Option<&[i64]>,
            state: &mut [u8],
        ) {
            let fg = |i: usize| free[i] != 0 && sq.get(i) >= min_sq;
            let coords = |i: i64| (i / cols as i64, i % cols as i64);
            for c in 0..cols {
                let p = r * cols + c;
                let np = here[c];
                if !fg(p) || np < 0 {
                    continue;
                }
                let right = (c + 1 < cols).then(|| (p + 1, here[c + 1]));
                let down = below.map(|b| (p + cols, b[c]));
                for (q, nq) in [right, down].into_iter().flatten() {
                    if !fg(q) || nq == np || nq < 0 {
                        continue;
                    }
                    let (fpr, fpc) = coords(np);
                    let (fqr, fqc) = coords(nq);
                    let (dr, dc) = (fpr - fqr, fpc - fqc);
                    let chord_sq = (dr * dr + dc * dc) as f64;
                    if chord_sq <= 2.0 || chord_sq <= sq.get(p).min(sq.get(q)) {
                        continue;
                    }
                    let (pr, pc) = coords(p as i64);
                    let (qr, qc) = coords(q as i64);
                    let crit = (pr + qr - fpr - fqr) * dr + (pc + qc - fpc - fqc) * dc;
                    if crit > 0 {
                        state[q] |= ANCHOR;
                    } else {
                        state[p] |= ANCHOR;
                    }
                }
            }
        }

        /// The skeleton as the old kernel computed it.
        pub fn skeleton(
            free: &[u8],
            rows: usize,
            cols: usize,
            min_clearance_cells: f64,
        ) -> Result<Skeleton> {
            let n = rows * cols;
            assert_eq!(free.len(), n, "mask size does not match rows x cols");
            // The squared clearance, with the anchors found row by row as the distance transform's
            // second pass completes each row: the anchor test of row r needs the nearest obstacles of
            // rows r and r + 1 only, so two rows of them are kept instead of a full-size array. The
            // column pass keeps its rows in the clearance buffer, which each row of the second pass
            // reads (through a copy of the row) before overwriting it.
            let diag_sq =
                (rows.saturating_sub(1) as u128).pow(2) + (cols.saturating_sub(1) as u128).pow(2);
            let mut sq = if diag_sq < u32::MAX as u128 {
                let mut v = filled(n, u32::MAX, "the Voronoi skeleton's clearance")?;
                column_pass(free, rows, cols, |f| f == 0, v.as_mut_slice());
                SquaredClearance::Small(v)
            } else {
                let mut v = filled(n, f64::INFINITY, "the Voronoi skeleton's clearance")?;
                column_pass(free, rows, cols, |f| f == 0, v.as_mut_slice());
                SquaredClearance::Large(v)
            };
            let min_sq = min_clearance_cells * min_clearance_cells;
            let mut state = zeroed(n, "the Voronoi skeleton's state")?;
            let mut pass = RowPass::new(cols);
            let mut line_u32 = vec![u32::MAX; cols];
            let mut line = vec![f64::INFINITY; cols];
            let mut prev = vec![-1i64; cols];
            let mut cur = vec![-1i64; cols];
            for r in 0..rows {
                let span = r * cols..(r + 1) * cols;
                match &mut sq {
                    SquaredClearance::Small(v) => {
                        let out = &mut v[span];
                        line_u32.copy_from_slice(out);
                        pass.run(
                            r,
                            |c| RowStore::get(line_u32.as_slice(), c),
                            &mut line,
                            Some(&mut cur),
                        );
                        for (o, &d) in out.iter_mut().zip(&line) {
                            // Finite values are whole numbers below diag_sq < u32::MAX.
                            *o = if d.is_finite() { d as u32 } else { u32::MAX };
                        }
                    }
                    SquaredClearance::Large(v) => {
                        let out = &mut v[span];
                        line.copy_from_slice(out);
                        pass.run(
                            r,
                            |c| RowStore::get(line.as_slice(), c),
                            out,
                            Some(&mut cur),
                        );
                    }
                }
                if r > 0 {
                    mark_anchors(
                        free,
                        &sq,
                        min_sq,
                        cols,
                        r - 1,
                        &prev,
                        Some(&cur),
                        &mut state,
                    );
                }
                std::mem::swap(&mut prev, &mut cur);
            }
            if rows > 0 {
                mark_anchors(free, &sq, min_sq, cols, rows - 1, &prev, None, &mut state);
            }
            for (i, s) in state.iter_mut().enumerate() {
                if free[i] != 0 && sq.get(i) >= min_sq {
                    *s |= FG;
                }
            }

            // Distance-ordered homotopic thinning with a bucket queue over the squared clearance (whole
            // numbers of cells², so the order is exact); cells within a bucket go in the order they were
            // queued, which keeps the result deterministic. A cell re-queued below the current level
            // (a neighbour of a removed cell that was not simple before) is taken at the current level,
            // as in Pudney's algorithm. Very open maps (clearance over 1024 cells) share buckets
            // between neighbouring clearances, so the bucket table stays small.
            let simple = simple_table();
            let max_sq = (0..n)
                .filter(|&i| state[i] & FG != 0 && sq.get(i).is_finite())
                .map(|i| sq.get(i) as u64)
                .max()
                .unwrap_or(0);
            const MAX_BUCKETS: u64 = 1 << 20;
            let levels = (max_sq + 2).min(MAX_BUCKETS) as usize;
            let key = |i: usize| -> usize {
                let k = if sq.get(i).is_finite() {
                    sq.get(i) as u64
                } else {
                    max_sq + 1
                };
                if max_sq + 2 <= MAX_BUCKETS {
                    k as usize
                } else {
                    (k as u128 * (MAX_BUCKETS - 1) as u128 / (max_sq + 1) as u128) as usize
                }
            };
            const QUEUE: &str = "the Voronoi skeleton's thinning queue";
            let mut buckets: Vec<Vec<u32>> = filled(levels, Vec::new(), QUEUE)?;
            for r in 0..rows {
                for c in 0..cols {
                    let p = r * cols + c;
                    if state[p] & (FG | ANCHOR) == FG
                        && neighbour_config(&state, rows, cols, r, c) != 255
                    {
                        state[p] |= QUEUED;
                        push(&mut buckets[key(p)], p as u32, QUEUE)?;
                    }
                }
            }
            for level in 0..levels {
                let mut i = 0;
                while i < buckets[level].len() {
                    let p = buckets[level][i] as usize;
                    i += 1;
                    state[p] &= !QUEUED;
                    let (r, c) = (p / cols, p % cols);
                    if state[p] & FG == 0 || !simple[neighbour_config(&state, rows, cols, r, c)] {
                        continue;
                    }
                    state[p] &= !FG;
                    for &(dr, dc) in &N8 {
                        let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                        if rr < 0 || cc < 0 || rr as usize >= rows || cc as usize >= cols {
                            continue;
                        }
                        let q = rr as usize * cols + cc as usize;
                        if state[q] & (FG | ANCHOR | QUEUED) == FG {
                            state[q] |= QUEUED;
                            push(&mut buckets[key(q).max(level)], q as u32, QUEUE)?;
                        }
                    }
                }
                buckets[level] = Vec::new();
            }
            for s in state.iter_mut() {
                *s &= FG;
            }
            Ok(Skeleton {
                mask: state,
                clearance_sq: sq,
            })
        }
    }

    use crate::testing::Lcg;

    /// Random rooms: free rectangles carved in obstacles, then obstacle blocks and single
    /// cells dropped in, with the border free on some grids (no frame: cells outside the grid
    /// are then not foreground, as in the reference).
    fn random_grid(rng: &mut Lcg) -> (Vec<u8>, usize, usize) {
        let (rows, cols) = (1 + rng.below(40) as usize, 1 + rng.below(48) as usize);
        let mut free = vec![0u8; rows * cols];
        let open = rng.below(3) == 0;
        for _ in 0..1 + rng.below(5) {
            let (r0, c0) = (
                rng.below(rows as u64) as usize,
                rng.below(cols as u64) as usize,
            );
            let (h, w) = (1 + rng.below(30) as usize, 1 + rng.below(30) as usize);
            for r in r0..(r0 + h).min(rows) {
                for c in c0..(c0 + w).min(cols) {
                    free[r * cols + c] = 1;
                }
            }
        }
        if open {
            free.fill(1);
        }
        for _ in 0..rng.below(8) {
            let (r0, c0) = (
                rng.below(rows as u64) as usize,
                rng.below(cols as u64) as usize,
            );
            let (h, w) = (1 + rng.below(4) as usize, 1 + rng.below(4) as usize);
            for r in r0..(r0 + h).min(rows) {
                for c in c0..(c0 + w).min(cols) {
                    free[r * cols + c] = 0;
                }
            }
        }
        for _ in 0..rng.below(20) {
            free[rng.below((rows * cols) as u64) as usize] = 0;
        }
        (free, rows, cols)
    }

    #[test]
    fn bit_plane_thinning_equals_the_byte_state_reference() {
        // 600 random grids (free borders on a third of them, some all free, single rows and
        // columns) at four clearance thresholds: the same skeleton and clearance, cell for cell.
        let mut rng = Lcg(17);
        for case in 0..600 {
            let (free, rows, cols) = random_grid(&mut rng);
            for min_clearance in [0.0, 1.0, 1.5, 2.6] {
                let ours = skeleton(&free, rows, cols, min_clearance).unwrap();
                let theirs = reference::skeleton(&free, rows, cols, min_clearance).unwrap();
                let at = format!("case {case}, {rows} x {cols}, clearance {min_clearance}");
                assert_eq!(
                    ours.mask,
                    theirs.mask,
                    "{at}\nours:\n{}reference:\n{}",
                    draw(&ours.mask, &free, rows, cols),
                    draw(&theirs.mask, &free, rows, cols)
                );
                for i in 0..rows * cols {
                    assert_eq!(
                        ours.clearance_sq.get(i).to_bits(),
                        theirs.clearance_sq.get(i).to_bits(),
                        "{at}, cell {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn empty_and_thin_grids() {
        // All free, no obstacle: the clearance is infinite everywhere, so there is no anchor
        // and the thinning peels the grid (one piece, no hole) down to a single cell: one
        // isolated node (none for an empty grid), as in the reference.
        for (rows, cols) in [(0, 0), (0, 5), (5, 0), (1, 1), (1, 7), (7, 1), (2, 2)] {
            let free = vec![1u8; rows * cols];
            let ours = skeleton(&free, rows, cols, 0.0).unwrap();
            let theirs = reference::skeleton(&free, rows, cols, 0.0).unwrap();
            assert_eq!(ours.mask, theirs.mask, "{rows} x {cols}");
            let cells = ours.mask.iter().filter(|&&m| m != 0).count();
            assert_eq!(cells, usize::from(rows * cols > 0), "{rows} x {cols}");
            let g = graph(&ours, rows, cols, 0.0).unwrap();
            assert_eq!(
                g.nodes.len(),
                usize::from(rows * cols > 0),
                "{rows} x {cols}"
            );
        }
    }

    #[test]
    fn division_by_multiplication_is_exact() {
        // Near the divisor's multiples and at the ends of the range, for small, odd, even,
        // power-of-two and large divisors.
        for d in [
            1usize,
            2,
            3,
            7,
            64,
            1000,
            4098,
            65537,
            (1 << 31) + 11,
            u32::MAX as usize,
        ] {
            let div = Divider::new(d);
            let mut rng = Lcg(d as u64);
            let near = (1..2000u64).map(|k| (k * d as u64).saturating_sub(1 + k % 3));
            let far = (0..2000).map(|_| rng.below(u32::MAX as u64 + 1));
            for n in near
                .chain(far)
                .chain([0, 1, u32::MAX as u64 - 1, u32::MAX as u64])
            {
                let n = n.min(u32::MAX as u64) as usize;
                assert_eq!(div.div_rem(n), (n / d, n % d), "{n} / {d}");
            }
        }
    }

    #[test]
    fn windows_read_the_eight_neighbours() {
        // A random foreground in the planes: each cell's window configuration equals the
        // configuration read neighbour by neighbour (cells outside the grid not foreground).
        let mut rng = Lcg(5);
        let (rows, cols) = (9, 131);
        let fg: Vec<bool> = (0..rows * cols).map(|_| rng.below(2) == 1).collect();
        let mut planes = Planes::new(rows, cols).unwrap();
        for (i, _) in fg.iter().enumerate().filter(|(_, &f)| f) {
            planes.set(FG, i / cols, i % cols);
        }
        let configs = window_configs();
        for r in 0..rows {
            for c in 0..cols {
                let mut want = 0u8;
                for (k, &(dr, dc)) in N8.iter().enumerate() {
                    let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                    if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                        want |= u8::from(fg[rr as usize * cols + cc as usize]) << k;
                    }
                }
                assert_eq!(configs[planes.window(FG, r, c)], want, "({r}, {c})");
                assert_eq!(planes.get(FG, r, c), fg[r * cols + c]);
            }
        }
    }

    #[test]
    fn simple_points() {
        let t = simple_table();
        assert!(!t[0], "an isolated cell is not simple");
        assert!(!t[255], "an interior cell is not simple");
        assert!(t[1], "the end of a line (one neighbour, N) is simple");
        assert!(
            !t[1 | 1 << 4],
            "the middle of a vertical line (N and S) is not simple"
        );
        assert!(
            t[1 | 1 << 1 | 1 << 2],
            "N, NE, E: a corner of a blob is simple"
        );
    }

    #[test]
    fn corridor_is_one_edge_between_two_dead_ends() {
        // A corridor 5 cells wide and 20 long: the skeleton is its middle row; both ends reach
        // into the corners as short spurs, which the pruning (6 cells) removes.
        let (free, rows, cols) = parse(
            "
            ######################
            #....................#
            #....................#
            #....................#
            #....................#
            #....................#
            ######################",
        );
        let s = skeleton(&free, rows, cols, 0.0).unwrap();
        let picture = draw(&s.mask, &free, rows, cols);
        assert_eq!(components(&s.mask, rows, cols), 1, "{picture}");
        // The middle row (row 3) is on the skeleton from column 4 to 17 at least.
        for c in 4..18 {
            assert_eq!(s.mask[3 * cols + c], 1, "{picture}");
        }
        let g = graph(&s, rows, cols, 6.0).unwrap();
        assert_eq!(g.edges.len(), 1, "{picture}{g:?}");
        assert_eq!(g.nodes.len(), 2);
        assert!(g.nodes.iter().all(|n| n.kind == NodeKind::DeadEnd));
        assert!(g.edges[0].length_cells >= 14.0);
        assert!(
            (g.edges[0].min_clearance_cells - 1.0).abs() < 1e-9
                || g.edges[0].min_clearance_cells >= 1.0
        );
    }

    #[test]
    fn ring_keeps_its_hole() {
        // A square ring corridor around a solid block: one loop in the skeleton.
        let (free, rows, cols) = parse(
            "
            ##############
            #............#
            #............#
            #............#
            #...######...#
            #...######...#
            #...######...#
            #...######...#
            #............#
            #............#
            #............#
            ##############",
        );
        let s = skeleton(&free, rows, cols, 0.0).unwrap();
        let picture = draw(&s.mask, &free, rows, cols);
        assert_eq!(components(&s.mask, rows, cols), 1, "{picture}");
        let g = graph(&s, rows, cols, 4.0).unwrap();
        let cycles = g.edges.len() as i64 - g.nodes.len() as i64 + 1;
        assert_eq!(cycles, 1, "{picture}{g:?}");
    }

    #[test]
    fn t_junction_has_three_branches() {
        // A T of corridors 3 cells wide: one junction, three dead ends.
        let (free, rows, cols) = parse(
            "
            #######################
            #.....................#
            #.....................#
            #.....................#
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #######################",
        );
        let s = skeleton(&free, rows, cols, 0.0).unwrap();
        let picture = draw(&s.mask, &free, rows, cols);
        let g = graph(&s, rows, cols, 3.0).unwrap();
        let kinds: Vec<NodeKind> = g.nodes.iter().map(|n| n.kind).collect();
        assert_eq!(
            kinds.iter().filter(|&&k| k == NodeKind::Junction).count(),
            1,
            "{picture}{g:?}"
        );
        assert_eq!(
            kinds.iter().filter(|&&k| k == NodeKind::DeadEnd).count(),
            3,
            "{picture}{g:?}"
        );
        assert_eq!(g.edges.len(), 3);
    }

    #[test]
    fn clearance_threshold_cuts_a_narrow_door() {
        // Two rooms joined by a door one cell wide: with a clearance of 1.5 cells the door is
        // not traversable and the skeleton falls apart into one piece per room.
        let (free, rows, cols) = parse(
            "
            ###############
            #.....#.......#
            #.....#.......#
            #.............#
            #.....#.......#
            #.....#.......#
            ###############",
        );
        let open = skeleton(&free, rows, cols, 0.0).unwrap();
        assert_eq!(components(&open.mask, rows, cols), 1);
        let narrow = skeleton(&free, rows, cols, 1.5).unwrap();
        assert_eq!(
            components(&narrow.mask, rows, cols),
            2,
            "{}",
            draw(&narrow.mask, &free, rows, cols)
        );
    }
}
