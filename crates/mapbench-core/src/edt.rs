//! Exact Euclidean distance transform.
//!
//! P. F. Felzenszwalb and D. P. Huttenlocher, "Distance Transforms of Sampled Functions",
//! Theory of Computing 8 (2012) 415-428: the squared distance is separable, so one exact 1-D
//! pass down the columns (a two-way scan) and one lower-envelope-of-parabolas pass along the
//! rows give the exact squared distance in time linear in the number of cells. Squared
//! distances are whole numbers of cells, held exactly in `f64`, so `sqrt` of them equals what
//! `scipy.ndimage.distance_transform_edt` computes.
//!
//! The grid-sized buffers are asked for through [`crate::alloc`], so a grid whose working
//! memory cannot be had is [`crate::Error::TooLarge`] naming the buffer, not an abort.

use crate::alloc::{filled, zeroed};
use crate::error::{Error, Result};

/// Squared distances and nearest features of a mask; see [`squared_edt`].
pub struct Edt {
    /// Squared distance in cells² to the nearest feature cell (`f64::INFINITY` when the mask has
    /// no feature), row-major.
    pub squared: Vec<f64>,
    /// Flat index `row * cols + col` of a nearest feature cell (-1 when the mask has none),
    /// present when asked for.
    pub nearest: Option<Vec<i64>>,
}

/// Where the column pass keeps, for every cell, the row of the nearest feature in its column:
/// a `u32` per cell, or the `f64` output buffer itself (whole numbers, `INFINITY` for none),
/// which the row pass then overwrites row by row, so that no second full-size array is needed.
pub(crate) trait RowStore {
    fn put(&mut self, i: usize, row: Option<u32>);
    fn get(&self, i: usize) -> Option<u32>;
}

impl RowStore for [u32] {
    fn put(&mut self, i: usize, row: Option<u32>) {
        self[i] = row.unwrap_or(u32::MAX);
    }
    fn get(&self, i: usize) -> Option<u32> {
        (self[i] != u32::MAX).then_some(self[i])
    }
}

impl RowStore for [f64] {
    fn put(&mut self, i: usize, row: Option<u32>) {
        self[i] = row.map_or(f64::INFINITY, f64::from);
    }
    fn get(&self, i: usize) -> Option<u32> {
        self[i].is_finite().then_some(self[i] as u32)
    }
}

/// Pass 1, per column: the row of the nearest feature (`is_feature(mask value)`) in the same
/// column, scanned downwards then upwards row by row so memory is read in order.
pub(crate) fn column_pass<S: RowStore + ?Sized>(
    mask: &[u8],
    rows: usize,
    cols: usize,
    is_feature: impl Fn(u8) -> bool,
    store: &mut S,
) {
    let none = u32::MAX;
    let mut last = vec![none; cols];
    for r in 0..rows {
        let line = &mask[r * cols..(r + 1) * cols];
        for c in 0..cols {
            if is_feature(line[c]) {
                last[c] = r as u32;
            }
            store.put(r * cols + c, (last[c] != none).then_some(last[c]));
        }
    }
    last.fill(none);
    for r in (0..rows).rev() {
        let line = &mask[r * cols..(r + 1) * cols];
        for c in 0..cols {
            if is_feature(line[c]) {
                last[c] = r as u32;
            }
            let below = store.get(r * cols + c);
            let above = last[c];
            let closer = match below {
                None => true,
                Some(b) => (above as usize - r) < (r - b as usize),
            };
            if above != none && closer {
                store.put(r * cols + c, Some(above));
            }
        }
    }
}

/// Pass 2 for one row: the lower envelope of the parabolas `(c - q)² + f(q)`.
///
/// In integers: `f(q)` is a squared whole number of cells, and the abscissa where parabolas `p`
/// and `q > p` meet is the fraction `s = ((f(q) + q²) - (f(p) + p²)) / (2 (q - p))`, kept as its
/// numerator and denominator and compared by cross-multiplication, so the envelope is built
/// without a division (the divisions were most of the pass). The comparisons are exact, as the
/// floating-point ones they replace were (each side is a correctly rounded quotient of whole
/// numbers that differ, when they differ, by far more than a rounding), so the envelope, its
/// ties and the nearest features are the same. Products stay below 2^63 for sides up to 10^6.
pub(crate) struct RowPass {
    cols: usize,
    /// `f(q)`, `i64::MAX` where there is no feature in the column.
    f: Vec<i64>,
    /// Columns of the parabolas on the envelope.
    v: Vec<u32>,
    /// `z[k] = zn[k] / zd[k]`: where parabola `k` starts to be lowest (`zd > 0`; `k >= 1`).
    zn: Vec<i64>,
    zd: Vec<i64>,
    br: Vec<u32>,
}

/// No feature in the column (pass 1) or the row (pass 2).
const NONE: i64 = i64::MAX;

impl RowPass {
    pub(crate) fn new(cols: usize) -> Self {
        RowPass {
            cols,
            f: vec![NONE; cols],
            v: vec![0; cols],
            zn: vec![0; cols + 1],
            zd: vec![1; cols + 1],
            br: vec![0; cols],
        }
    }

    /// The lower envelope of the parabolas of `self.f`; returns the index of its last
    /// parabola, `None` when the row has no feature.
    #[inline]
    fn envelope(&mut self) -> Option<usize> {
        let (f, v, zn, zd) = (&self.f, &mut self.v, &mut self.zn, &mut self.zd);
        let mut k = usize::MAX;
        for (q, &fq) in f.iter().enumerate() {
            if fq == NONE {
                continue;
            }
            let qi = q as i64;
            let hq = fq + qi * qi;
            if k == usize::MAX {
                v[0] = q as u32;
                k = 0;
                continue;
            }
            loop {
                let p = v[k] as i64;
                let (num, den) = (hq - (f[p as usize] + p * p), 2 * (qi - p));
                // s <= z[k] (z[0] is minus infinity): parabola k is nowhere lowest.
                if k > 0 && num as i128 * zd[k] as i128 <= zn[k] as i128 * den as i128 {
                    k -= 1;
                    continue;
                }
                k += 1;
                v[k] = q as u32;
                zn[k] = num;
                zd[k] = den;
                break;
            }
        }
        (k != usize::MAX).then_some(k)
    }

    /// Row `r`, whose column-pass rows are `br_of(c)`: writes the squared distances to `out`
    /// and, when given, the flat nearest feature (-1 for none) to `nearest`.
    pub(crate) fn run(
        &mut self,
        r: usize,
        br_of: impl Fn(usize) -> Option<u32>,
        out: &mut [f64],
        nearest: Option<&mut [i64]>,
    ) {
        let cols = self.cols;
        for c in 0..cols {
            let b = br_of(c);
            self.br[c] = b.unwrap_or(u32::MAX);
            self.f[c] = match b {
                None => NONE,
                Some(b) => {
                    let d = b as i64 - r as i64;
                    d * d
                }
            };
        }
        let Some(top) = self.envelope() else {
            out.fill(f64::INFINITY);
            if let Some(nn) = nearest {
                nn.fill(-1);
            }
            return;
        };
        self.fill(top, out);
        if let Some(line) = nearest {
            let (v, zn, zd, br) = (&self.v, &self.zn, &self.zd, &self.br);
            let mut k = 0;
            for (c, o) in line.iter_mut().enumerate() {
                while k < top && zn[k + 1] < c as i64 * zd[k + 1] {
                    k += 1;
                }
                let p = v[k] as usize;
                *o = br[p] as i64 * cols as i64 + p as i64;
            }
        }
    }

    /// The envelope's values at every column, as `f64`.
    #[inline]
    fn fill(&self, top: usize, out: &mut [f64]) {
        let (f, v, zn, zd) = (&self.f, &self.v, &self.zn, &self.zd);
        let mut k = 0;
        for (c, o) in out.iter_mut().enumerate() {
            let ci = c as i64;
            while k < top && zn[k + 1] < ci * zd[k + 1] {
                k += 1;
            }
            let p = v[k] as i64;
            *o = ((ci - p) * (ci - p) + f[p as usize]) as f64;
        }
    }
}

/// Exact squared Euclidean distance, in cells², from every cell of a `rows x cols` row-major
/// grid to the nearest cell where `features` is non-zero.
///
/// # Errors
/// [`crate::Error::TooLarge`] when the squared distances (8 bytes a cell) or the nearest
/// features (8 more) cannot be allocated; without nearest features, as [`distance_into`].
pub fn squared_edt(features: &[u8], rows: usize, cols: usize, want_nearest: bool) -> Result<Edt> {
    assert_eq!(
        features.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    let n = rows * cols;
    if !want_nearest {
        let mut squared = zeroed(n, "the distance transform's squared distances")?;
        transform(features, rows, cols, Output::Squared, &mut squared)?;
        return Ok(Edt {
            squared,
            nearest: None,
        });
    }
    // The column pass keeps its rows in the output buffer, which row r of pass 2 reads (through
    // a copy of the row) before overwriting it.
    let mut squared = filled(
        n,
        f64::INFINITY,
        "the distance transform's squared distances",
    )?;
    column_pass(features, rows, cols, |f| f != 0, squared.as_mut_slice());
    let mut nearest = filled(n, -1i64, "the distance transform's nearest features")?;
    let mut pass = RowPass::new(cols);
    let mut line = vec![f64::INFINITY; cols];
    for r in 0..rows {
        let out = &mut squared[r * cols..(r + 1) * cols];
        line.copy_from_slice(out);
        let nn = &mut nearest[r * cols..(r + 1) * cols];
        pass.run(r, |c| RowStore::get(line.as_slice(), c), out, Some(nn));
    }
    Ok(Edt {
        squared,
        nearest: Some(nearest),
    })
}

/// Pass-1 vertical distances at or above this mean no feature in the column: a column's
/// distance starts here and counts up, and real distances are below `rows <= MAX_SIDE`, so it
/// stays below `i32::MAX` (signed, for the vector instructions that SSE2 has).
const NO_FEATURE: i32 = 1 << 30;

/// The largest side the distance-only path takes: vertical distances then fit below
/// [`NO_FEATURE`], and `f + q²` (at most `rows² + cols²`) fits `i64`.
const MAX_SIDE: usize = (1 << 30) - 1;

/// Up to this side the envelope's cross-products fit `i64`: `|num| <= rows² + cols² <= 2^41`
/// and `den <= 2 cols <= 2^21`, so a product is below 2^62. Larger sides compare in `i128`.
const NARROW_SIDE: usize = 1 << 20;

/// What the distance-only path writes for each cell: the squared distance in cells², or
/// `sqrt(d²) * resolution_m`.
#[derive(Clone, Copy)]
enum Output {
    Squared,
    Metres(f64),
}

/// Pass 1 keeps the vertical distances of about this many bytes of rows (a strip, of 16 to 256
/// rows) at a time, so that they are written and read again in cache rather than in memory.
const STRIP_BYTES: usize = 256 << 10;

/// [`squared_edt`] without nearest features, and [`distance_into`], into `out`.
///
/// Pass 1 (vertical distances) runs by strips of rows, top to bottom: a branch-free downward
/// sweep over the strip's rows (the compiler's vector code), then an upward one that starts
/// from the upward distances just below the strip (found beforehand by one upward sweep over
/// the mask that keeps them at every strip's lower edge) and keeps the smaller of the two; the
/// strip's rows then go through pass 2, so the output is written once and the vertical
/// distances never leave the cache.
///
/// Pass 2 splits each row at its feature cells (vertical distance 0): a feature between a cell
/// and a column is nearer to the cell than anything in that column (`|c - a| < |c - q|`), so
/// each run of non-feature cells needs only the lower envelope of its own columns and of the
/// two features that bound it, and the feature cells are 0 without an envelope. In a run
/// bounded on both sides, a column whose vertical distance is at least half the run's span
/// `(b - a) / 2` is never strictly below the nearer bounding feature, so it is left out of the
/// envelope (the distances are the same; only which of two equally near features is nearest
/// could change, and this path returns none).
fn transform(
    features: &[u8],
    rows: usize,
    cols: usize,
    output: Output,
    out: &mut [f64],
) -> Result<()> {
    assert_eq!(
        features.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    assert_eq!(
        out.len(),
        rows * cols,
        "output size does not match rows x cols"
    );
    if rows > MAX_SIDE || cols > MAX_SIDE {
        return Err(Error::TooLarge(format!(
            "the distance transform takes at most {MAX_SIDE} rows and columns, got {rows} x {cols}"
        )));
    }
    if rows * cols == 0 {
        return Ok(());
    }
    let strip = (STRIP_BYTES / (4 * cols)).clamp(16, 256).min(rows);
    let wide = rows.max(cols) > NARROW_SIDE;
    transform_by(features, rows, cols, output, out, strip, wide)
}

/// [`transform`] of a non-empty grid by strips of `strip` rows, comparing in `i128` if `wide`.
fn transform_by(
    features: &[u8],
    rows: usize,
    cols: usize,
    output: Output,
    out: &mut [f64],
    strip: usize,
    wide: bool,
) -> Result<()> {
    let strips = rows.div_ceil(strip);
    let line = |r: usize| &features[r * cols..(r + 1) * cols];
    // below[s]: the upward sweep's distances at the row just below strip s.
    let mut below = filled(
        strips * cols,
        NO_FEATURE,
        "the distance transform's strip edges",
    )?;
    let mut run = filled(cols, NO_FEATURE, "the distance transform's row of sweeps")?;
    for s in (1..strips).rev() {
        for r in (s * strip..((s + 1) * strip).min(rows)).rev() {
            sweep(&mut run, line(r));
        }
        below[(s - 1) * cols..s * cols].copy_from_slice(&run);
    }
    run.fill(NO_FEATURE);
    let mut g = filled(strip * cols, 0i32, "the distance transform's strip")?;
    let mut env = Envelope::new(cols)?;
    let values = Values::new(output, rows, cols);
    for (s, up) in below.chunks_exact_mut(cols).enumerate() {
        let r0 = s * strip;
        let g = &mut g[..(strip.min(rows - r0)) * cols];
        for (i, gr) in g.chunks_exact_mut(cols).enumerate() {
            sweep(&mut run, line(r0 + i));
            gr.copy_from_slice(&run);
        }
        for (i, gr) in g.chunks_exact_mut(cols).enumerate().rev() {
            sweep(up, line(r0 + i));
            for (x, &u) in gr.iter_mut().zip(up.iter()) {
                *x = (*x).min(u);
            }
        }
        for (i, gr) in g.chunks_exact(cols).enumerate() {
            let dst = &mut out[(r0 + i) * cols..(r0 + i + 1) * cols];
            if wide {
                row_pass::<true>(line(r0 + i), gr, dst, &mut env, &values);
            } else {
                row_pass::<false>(line(r0 + i), gr, dst, &mut env, &values);
            }
        }
    }
    Ok(())
}

/// One row of a branch-free sweep of vertical distances: 0 at a feature, one more than the
/// previous row's elsewhere.
#[inline]
fn sweep(run: &mut [i32], line: &[u8]) {
    for (d, &m) in run.iter_mut().zip(line) {
        *d = (*d + 1) & -i32::from(m == 0);
    }
}

/// Pass 2 of [`transform`] for one row: the mask's `line` and its vertical distances `g` give
/// the row's output values in `out`.
fn row_pass<const WIDE: bool>(
    line: &[u8],
    g: &[i32],
    out: &mut [f64],
    env: &mut Envelope,
    values: &Values,
) {
    let cols = g.len();
    let mut c = 0;
    while c < cols {
        let start = next_byte(line, c, false);
        out[c..start].fill(0.0);
        if start == cols {
            break;
        }
        let end = next_byte(line, start, true);
        env.run::<WIDE>(g, start, end, &mut out[start..end], values);
        c = end;
    }
}

/// The first index at or after `from` where `line` is non-zero (`nonzero`) or zero
/// (`!nonzero`), else `line.len()`; eight bytes at a time.
#[inline]
fn next_byte(line: &[u8], from: usize, nonzero: bool) -> usize {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let flip = if nonzero { 0 } else { HIGH };
    let mut i = from;
    let mut words = line[from..].chunks_exact(8);
    for w in words.by_ref() {
        let w = u64::from_le_bytes(w.try_into().expect("8 bytes"));
        // The high bit of each byte of `hit`: that byte is non-zero (or, flipped, zero).
        let hit = ((((w & LOW7) + LOW7) | w) & HIGH) ^ flip;
        if hit != 0 {
            return i + (hit.trailing_zeros() / 8) as usize;
        }
        i += 8;
    }
    for &b in words.remainder() {
        if (b != 0) == nonzero {
            return i;
        }
        i += 1;
    }
    line.len()
}

/// Output values from squared distances `f` (whole cells²): `f` itself, or `sqrt(f) *
/// resolution_m`, taken for the smaller `f` from a table of those same products.
struct Values {
    table: Vec<f64>,
    resolution_m: Option<f64>,
}

/// The squared distances [`Values`] tabulates: 32 KiB, enough for most floor plans' rooms.
const TABLE_LEN: usize = 4096;

impl Values {
    fn new(output: Output, rows: usize, cols: usize) -> Self {
        match output {
            Output::Squared => Values {
                table: Vec::new(),
                resolution_m: None,
            },
            Output::Metres(resolution_m) => {
                // No squared distance exceeds (rows - 1)² + (cols - 1)².
                let (r, c) = ((rows - 1) as f64, (cols - 1) as f64);
                let len = (r * r + c * c + 1.0).min(TABLE_LEN as f64) as usize;
                Values {
                    table: (0..len).map(|f| (f as f64).sqrt() * resolution_m).collect(),
                    resolution_m: Some(resolution_m),
                }
            }
        }
    }

    #[inline(always)]
    fn get(&self, f: i64) -> f64 {
        match self.table.get(f as usize) {
            Some(&x) => x,
            None => match self.resolution_m {
                Some(resolution_m) => (f as f64).sqrt() * resolution_m,
                None => f as f64,
            },
        }
    }
}

/// The lower envelope of the parabolas `(c - v)² + f` of one run of non-feature cells, in
/// integers as [`RowPass`]'s (no division), with its scratch sized for a whole row.
struct Envelope {
    /// Column and height of each parabola on the envelope.
    v: Vec<i64>,
    f: Vec<i64>,
    /// `z[k] = zn[k] / zd[k]`: where parabola `k` starts to be lowest (`zd > 0`; `k >= 1`).
    zn: Vec<i64>,
    zd: Vec<i64>,
    /// A short run's squared distances while they are found by [`Envelope::short_run`], and
    /// the numbers `0, 1, 2, ...` as `f32`, one for each of its cells.
    best: [f32; SHORT_RUN],
    iota: [f32; SHORT_RUN],
}

/// Runs of at most this many cells, bounded by features on both sides, are found by comparing
/// every cell with every column ([`Envelope::short_run`]) rather than by the envelope.
const SHORT_RUN: usize = 32;

impl Envelope {
    fn new(cols: usize) -> Result<Self> {
        // A run's columns and its two bounding features.
        let n = cols + 2;
        let what = "the distance transform's lower envelope";
        Ok(Envelope {
            v: filled(n, 0, what)?,
            f: filled(n, 0, what)?,
            zn: filled(n, 0, what)?,
            zd: filled(n, 1, what)?,
            best: [0.0; SHORT_RUN],
            iota: std::array::from_fn(|i| i as f32),
        })
    }

    /// [`Envelope::run`] for a run of at most [`SHORT_RUN`] cells bounded by features on both
    /// sides, by brute force in the compiler's vector code: each cell's squared distance is the
    /// smallest of those to the two bounding features and `(c - q)² + g(q)²` over the run's
    /// columns `q` below `cap` (the others are never strictly lowest). Every one of these
    /// numbers is a whole number below `2 * SHORT_RUN²` (`g(q) < cap <= SHORT_RUN / 2 + 1`),
    /// held and compared exactly in `f32`.
    #[inline]
    fn short_run(&mut self, g: &[i32], cap: i32, out: &mut [f64], values: &Values) {
        let n = g.len();
        let (best, iota) = (&mut self.best[..n], &self.iota[..n]);
        let span = (n + 1) as f32;
        for (b, &c) in best.iter_mut().zip(iota) {
            // To the feature before the run (c + 1 cells) and after it (n - c cells).
            let (left, right) = (c + 1.0, span - (c + 1.0));
            *b = if left < right {
                left * left
            } else {
                right * right
            };
        }
        for (q, &gq) in g.iter().enumerate() {
            if gq < cap {
                let (q, fq) = (q as f32, (gq * gq) as f32);
                for (b, &c) in best.iter_mut().zip(iota) {
                    let x = c - q;
                    let d = x * x + fq;
                    *b = if d < *b { d } else { *b };
                }
            }
        }
        for (o, &b) in out.iter_mut().zip(best.iter()) {
            *o = values.get(b as i64);
        }
    }

    /// The output values of the cells `start..end` of a row with vertical distances `g`, none
    /// of them 0, bounded by features at `start - 1` and `end` where those are in the row.
    #[inline]
    fn run<const WIDE: bool>(
        &mut self,
        g: &[i32],
        start: usize,
        end: usize,
        out: &mut [f64],
        values: &Values,
    ) {
        let (left, right) = (start > 0, end < g.len());
        // Columns at least this high are never strictly lowest (see `transform`); with an
        // open side, only the columns without a feature are left out.
        let cap = if left && right {
            // Half the span from the feature at start - 1 to the one at end.
            ((end - (start - 1)) / 2) as i32
        } else {
            NO_FEATURE
        };
        if left && right && end - start <= SHORT_RUN {
            return self.short_run(&g[start..end], cap, out, values);
        }
        let mut top = usize::MAX;
        if left {
            self.push::<WIDE>(&mut top, start as i64 - 1, 0);
        }
        for (q, &gq) in g[start..end].iter().enumerate() {
            if gq < cap {
                let gq = i64::from(gq);
                self.push::<WIDE>(&mut top, (start + q) as i64, gq * gq);
            }
        }
        if right {
            self.push::<WIDE>(&mut top, end as i64, 0);
        }
        if top == usize::MAX {
            out.fill(f64::INFINITY);
            return;
        }
        let (v, f, zn, zd) = (&self.v, &self.f, &self.zn, &self.zd);
        let mut k = 0;
        for (c, o) in (start as i64..).zip(out.iter_mut()) {
            while k < top && zn[k + 1] < c * zd[k + 1] {
                k += 1;
            }
            let x = c - v[k];
            *o = values.get(x * x + f[k]);
        }
    }

    /// Adds the parabola `(c - q)² + fq` (`q` right of every parabola so far) to the envelope
    /// whose last parabola is `top` (`usize::MAX` when empty).
    #[inline(always)]
    fn push<const WIDE: bool>(&mut self, top: &mut usize, q: i64, fq: i64) {
        let hq = fq + q * q;
        let mut k = *top;
        if k == usize::MAX {
            self.v[0] = q;
            self.f[0] = fq;
            *top = 0;
            return;
        }
        loop {
            let p = self.v[k];
            let (num, den) = (hq - (self.f[k] + p * p), 2 * (q - p));
            // s <= z[k] (z[0] is minus infinity): parabola k is nowhere lowest.
            let below = if WIDE {
                num as i128 * self.zd[k] as i128 <= self.zn[k] as i128 * den as i128
            } else {
                num * self.zd[k] <= self.zn[k] * den
            };
            if k > 0 && below {
                k -= 1;
                continue;
            }
            k += 1;
            self.v[k] = q;
            self.f[k] = fq;
            self.zn[k] = num;
            self.zd[k] = den;
            *top = k;
            return;
        }
    }
}

/// Whether each cell's distance to the nearest non-free cell is at least `min_m`, for square
/// cells of `resolution_m`, where the non-free cells are those where `free` is 0 and every cell
/// outside the grid (the world ends at the grid's border): 1 where `sqrt(d²) * resolution_m >=
/// min_m`, with `d²` the smaller of the squared distance to the nearest zero of `free` (exactly
/// [`distance`] of the non-free cells) and the squared distance to the nearest cell outside,
/// `min(r + 1, rows - r, c + 1, cols - c)²`; 0 elsewhere. Needs 4 bytes a cell besides its
/// output, not the 8 of a distance map.
///
/// # Errors
/// [`crate::Error::TooLarge`] when those 4 bytes a cell or the output cannot be allocated.
pub fn clear_of_nonfree(
    free: &[u8],
    rows: usize,
    cols: usize,
    resolution_m: f64,
    min_m: f64,
) -> Result<Vec<u8>> {
    assert_eq!(
        free.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    let mut best_row = filled(rows * cols, u32::MAX, "clear_of_nonfree's nearest rows")?;
    column_pass(free, rows, cols, |f| f == 0, best_row.as_mut_slice());
    let mut out = zeroed(rows * cols, "clear_of_nonfree's output")?;
    let mut pass = RowPass::new(cols);
    let mut line = vec![0.0f64; cols];
    for r in 0..rows {
        let br = &best_row[r * cols..(r + 1) * cols];
        pass.run(r, |c| RowStore::get(br, c), &mut line, None);
        let to_row_border = (r + 1).min(rows - r);
        for (c, (o, &d)) in out[r * cols..(r + 1) * cols]
            .iter_mut()
            .zip(&line)
            .enumerate()
        {
            let border = to_row_border.min(c + 1).min(cols - c) as f64;
            *o = (d.min(border * border).sqrt() * resolution_m >= min_m) as u8;
        }
    }
    Ok(out)
}

/// Exact Euclidean distance [m] from every cell to the nearest feature cell, for square cells of
/// `resolution_m`; `f64::INFINITY` everywhere when there is no feature.
///
/// # Errors
/// [`crate::Error::TooLarge`] when the distances (8 bytes a cell) or the working memory of
/// [`distance_into`] cannot be allocated, or a side exceeds 2^30 - 1.
pub fn distance(features: &[u8], rows: usize, cols: usize, resolution_m: f64) -> Result<Vec<f64>> {
    let mut d = zeroed(rows * cols, "the distance transform's distances")?;
    distance_into(features, rows, cols, resolution_m, &mut d)?;
    Ok(d)
}

/// [`distance`] into `out` (`rows * cols` values, whatever they hold, all overwritten), for a
/// caller that has the output's memory already (a NumPy array, which asks the kernel for huge
/// pages).
///
/// # Errors
/// [`crate::Error::TooLarge`] when a side exceeds 2^30 - 1, or the working memory cannot be
/// allocated: 4 bytes a column for every strip of 16 to 256 rows (a quarter of a byte a cell
/// at most), a strip of 4-byte vertical distances (256 KiB, or 64 bytes a column for 4096
/// columns and more) and 32 bytes a column for the envelope.
pub fn distance_into(
    features: &[u8],
    rows: usize,
    cols: usize,
    resolution_m: f64,
    out: &mut [f64],
) -> Result<()> {
    transform(features, rows, cols, Output::Metres(resolution_m), out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: the minimum over all features of the squared distance.
    fn brute(features: &[u8], rows: usize, cols: usize) -> Vec<f64> {
        let mut out = vec![f64::INFINITY; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                for fr in 0..rows {
                    for fc in 0..cols {
                        if features[fr * cols + fc] != 0 {
                            let d = (r as f64 - fr as f64).powi(2) + (c as f64 - fc as f64).powi(2);
                            out[r * cols + c] = out[r * cols + c].min(d);
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn single_feature_by_hand() {
        // One feature at [1, 2] on a 3 x 4 grid: squared distances are (r-1)² + (c-2)².
        let mut m = vec![0u8; 12];
        m[6] = 1;
        let e = squared_edt(&m, 3, 4, true).unwrap();
        #[rustfmt::skip]
        let want = [5.0, 2.0, 1.0, 2.0,
                    4.0, 1.0, 0.0, 1.0,
                    5.0, 2.0, 1.0, 2.0];
        assert_eq!(e.squared, want);
        assert!(e.nearest.unwrap().iter().all(|&i| i == 6));
    }

    #[test]
    fn empty_mask_is_infinite() {
        let e = squared_edt(&[0; 6], 2, 3, true).unwrap();
        assert!(e.squared.iter().all(|x| x.is_infinite()));
        assert!(e.nearest.unwrap().iter().all(|&i| i == -1));
    }

    #[test]
    fn matches_brute_force_on_pseudo_random_masks() {
        // A small linear congruential generator keeps the test free of dependencies.
        let mut state = 12345u64;
        for trial in 0..200 {
            let rows = 1 + trial % 13;
            let cols = 1 + (trial * 7) % 17;
            let density = [1u64, 5, 20, 60][trial % 4];
            let m: Vec<u8> = (0..rows * cols)
                .map(|_| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((state >> 33) % 100 < density) as u8
                })
                .collect();
            let e = squared_edt(&m, rows, cols, true).unwrap();
            let want = brute(&m, rows, cols);
            assert_eq!(e.squared, want, "trial {trial}");
            // The path without nearest features (its own pass 1) gives the same distances.
            assert_eq!(
                squared_edt(&m, rows, cols, false).unwrap().squared,
                want,
                "trial {trial}"
            );
            let nn = e.nearest.unwrap();
            for (i, &j) in nn.iter().enumerate() {
                if j < 0 {
                    assert!(e.squared[i].is_infinite());
                    continue;
                }
                let (r, c, fr, fc) = (i / cols, i % cols, j as usize / cols, j as usize % cols);
                assert_eq!(m[j as usize], 1);
                let d = (r as f64 - fr as f64).powi(2) + (c as f64 - fc as f64).powi(2);
                assert_eq!(d, e.squared[i]);
            }
        }
    }

    /// A pseudo-random mask with about `per_mille` features in a thousand cells.
    fn random_mask(state: &mut u64, n: usize, per_mille: u64) -> Vec<u8> {
        (0..n)
            .map(|_| {
                *state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((*state >> 33) % 1000 < per_mille) as u8
            })
            .collect()
    }

    /// The distance-only path with a given strip height and comparison width.
    fn by(
        m: &[u8],
        rows: usize,
        cols: usize,
        output: Output,
        strip: usize,
        wide: bool,
    ) -> Vec<f64> {
        let mut out = vec![f64::NAN; rows * cols];
        transform_by(m, rows, cols, output, &mut out, strip, wide).unwrap();
        out
    }

    #[test]
    fn distance_only_path_matches_brute_force_for_every_strip_height() {
        // Strips of 1, 2, 3 and 7 rows and the whole grid, so strips end at every offset and
        // the last one is partial; both comparison widths; squared and in metres, bit for bit.
        let mut state = 777u64;
        for trial in 0..120 {
            let rows = 1 + trial % 23;
            let cols = 1 + (trial * 5) % 29;
            let m = random_mask(&mut state, rows * cols, [0, 5, 30, 150, 600][trial % 5]);
            let want = brute(&m, rows, cols);
            let metres: Vec<f64> = want.iter().map(|d| d.sqrt() * 0.05).collect();
            for strip in [1, 2, 3, 7, rows] {
                for wide in [false, true] {
                    let got = by(&m, rows, cols, Output::Squared, strip.min(rows), wide);
                    assert_eq!(got, want, "trial {trial} strip {strip} wide {wide}");
                    let got = by(&m, rows, cols, Output::Metres(0.05), strip.min(rows), wide);
                    assert_eq!(got, metres, "trial {trial} strip {strip} wide {wide}");
                }
            }
        }
    }

    #[test]
    fn distance_only_path_matches_the_nearest_feature_path_on_large_masks() {
        // Grids with several strips at their own strip heights (300 columns: strips of 218
        // rows; 40 columns: 256), sparse to dense; the path with nearest features is the
        // column pass and RowPass, code that shares nothing with the distance-only path.
        let mut state = 4242u64;
        for (rows, cols) in [(300, 300), (700, 40), (20, 3000), (5, 9000)] {
            for per_mille in [1, 10, 200, 700] {
                let m = random_mask(&mut state, rows * cols, per_mille);
                let want = squared_edt(&m, rows, cols, true).unwrap().squared;
                let got = squared_edt(&m, rows, cols, false).unwrap().squared;
                assert!(got == want, "{rows} x {cols} at {per_mille} per mille");
                let d = distance(&m, rows, cols, 0.1).unwrap();
                assert!(d.iter().zip(&want).all(|(&d, &w)| d == w.sqrt() * 0.1));
            }
        }
    }

    #[test]
    fn distances_beyond_the_square_root_table() {
        // One feature at the left end of a 2 x 5000 grid: the squared distance of [r, c] is
        // r² + c², up to 1 + 4999² (far beyond the 4096 tabulated), and the distance in metres
        // is computed as sqrt(r² + c²) * 0.25 whichever way it is found.
        let cols = 5000;
        let mut m = vec![0u8; 2 * cols];
        m[0] = 1;
        let d = distance(&m, 2, cols, 0.25).unwrap();
        for (i, &x) in d.iter().enumerate() {
            let (r, c) = ((i / cols) as f64, (i % cols) as f64);
            assert_eq!(x, (r * r + c * c).sqrt() * 0.25, "cell {i}");
        }
    }

    #[test]
    fn rows_split_at_features_by_hand() {
        // A 4 x 5 grid, features '#':       squared distances:
        //   . . # . .                        4 1 0 1 4
        //   . . . . .                        4 2 1 2 4   ([1, 0]: 2² from [3, 0], not 1 + 2²)
        //   . . . . .                        1 2 4 2 1   ([2, 1]: 1 + 1 from [3, 0])
        //   # . . . #                        0 1 4 1 0
        // Row 3 is one run, columns 1 to 3, between the features at 0 and 4 (span 4): column
        // 2's vertical distance, 3, is at least half the span, so it is left out, and [3, 2]
        // is 4 from the features at its ends, as the brute force says.
        #[rustfmt::skip]
        let m = [0, 0, 1, 0, 0,
                 0, 0, 0, 0, 0,
                 0, 0, 0, 0, 0,
                 1, 0, 0, 0, 1];
        #[rustfmt::skip]
        let want = [4.0, 1.0, 0.0, 1.0, 4.0,
                    4.0, 2.0, 1.0, 2.0, 4.0,
                    1.0, 2.0, 4.0, 2.0, 1.0,
                    0.0, 1.0, 4.0, 1.0, 0.0];
        assert_eq!(want.as_slice(), brute(&m, 4, 5));
        assert_eq!(squared_edt(&m, 4, 5, false).unwrap().squared, want);
    }

    #[test]
    fn next_byte_reads_across_words() {
        // Non-zero at 3 and 17 (a byte of 2 counts too) in 20 bytes: two words and a tail.
        let mut line = [0u8; 20];
        line[3] = 1;
        line[17] = 2;
        assert_eq!(next_byte(&line, 0, true), 3);
        assert_eq!(next_byte(&line, 4, true), 17);
        assert_eq!(next_byte(&line, 18, true), 20);
        assert_eq!(next_byte(&line, 3, false), 4);
        let ones = [1u8; 20];
        assert_eq!(next_byte(&ones, 0, false), 20);
        assert_eq!(next_byte(&ones, 19, true), 19);
    }

    #[test]
    fn distance_into_overwrites_every_value() {
        let mut state = 99u64;
        let m = random_mask(&mut state, 37 * 61, 20);
        let mut out = vec![f64::NAN; 37 * 61];
        distance_into(&m, 37, 61, 0.5, &mut out).unwrap();
        assert_eq!(out, distance(&m, 37, 61, 0.5).unwrap());
        // No feature: infinite everywhere; an empty grid: nothing to write.
        distance_into(&[0; 6], 2, 3, 0.5, &mut out[..6]).unwrap();
        assert!(out[..6].iter().all(|x| *x == f64::INFINITY));
        distance_into(&[], 0, 5, 0.5, &mut []).unwrap();
    }

    #[test]
    fn sides_beyond_the_limit_are_too_large() {
        // 2^30 rows of no columns: nothing to allocate, but a side the kernel does not take.
        let e = distance_into(&[], 1 << 30, 0, 1.0, &mut []).unwrap_err();
        assert!(matches!(e, Error::TooLarge(m) if m.contains("at most 1073741823 rows")));
    }

    #[test]
    fn clear_of_nonfree_counts_the_grid_border_as_non_free() {
        // A 5 x 7 grid all free: the only non-free cells are outside it, so a cell's clearance
        // is its distance to the nearest outside cell, min(r + 1, 5 - r, c + 1, 7 - c):
        //   1 1 1 1 1 1 1
        //   1 2 2 2 2 2 1
        //   1 2 3 3 3 2 1
        //   1 2 2 2 2 2 1
        //   1 1 1 1 1 1 1
        // so at 0.1 m a cell, a clearance of 0.25 m leaves the 5 cells of value 3 (the middle row,
        // columns 2 to 4), and 0.15 m the 15 cells of value 2 or 3.
        let free = [1u8; 35];
        let clear = clear_of_nonfree(&free, 5, 7, 0.1, 0.25).unwrap();
        let want: Vec<u8> = (0..35)
            .map(|i| (i / 7 == 2 && (2..=4).contains(&(i % 7))) as u8)
            .collect();
        assert_eq!(clear, want);
        let clear = clear_of_nonfree(&free, 5, 7, 0.1, 0.15).unwrap();
        assert_eq!(clear.iter().map(|&v| v as usize).sum::<usize>(), 15);
        // An interior obstacle nearer than the border still counts: a non-free cell at [2, 3]
        // takes its 3 x 3 block (distances 0, 1 and 1.41 cells, below 1.5) out of those 15.
        let mut free = free;
        free[2 * 7 + 3] = 0;
        let clear = clear_of_nonfree(&free, 5, 7, 0.1, 0.15).unwrap();
        assert_eq!(clear.iter().map(|&v| v as usize).sum::<usize>(), 6);
    }
}
