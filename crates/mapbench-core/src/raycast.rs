//! Ray casting on occupancy grids: an exact grid traversal, a variant on a distance field that
//! returns exactly the same hits, and a surface-normal estimate for specular rules.
//!
//! Geometry. Everything is in grid-local cell units: a point `(u, v)` has `u` along the columns
//! and `v` along the rows, cell `[r, c]` covers `[c, c + 1) x [r, r + 1)` (row 0 at the bottom,
//! see [`crate::grid::GridSpec::world_to_local`]), and angles are radians in the grid frame (0
//! along `+u`, counter-clockwise). A cell is a surface when its byte in the `occ` mask is
//! non-zero.
//!
//! What a ray hits. A ray from `origin` stops at the first occupied cell whose closed square it
//! meets: its hit distance is the parameter at which it enters that square (the exact crossing
//! of the ray with the cell's boundary), and the hit normal is the unit normal of the face
//! entered, pointing back toward the origin. A ray passing exactly through a corner shared by
//! four cells meets the two cells beside the corner too, so, as in [`crate::visibility`], a
//! diagonal line of occupied cells never lets a ray through (of two such cells, both at the same
//! distance, the one in the column the ray leaves is reported, or in the row for a ray nearer
//! vertical). A ray with a direction component exactly zero (angle 0, say) that runs along a
//! grid line meets the cells on the side the half-open rule gives the line to. When the origin
//! lies in an occupied cell, the hit is that cell at distance 0 and the normal is the reversed
//! ray direction. A ray that leaves the grid, or whose next entry lies beyond `max_range`, hits
//! nothing: its [`Hit`] has no cell, distance `max_range` (the reading of a range sensor with no
//! return) and normal `(0, 0)`. The space outside the grid is empty; an origin outside it is
//! allowed, and the ray is traced from where it enters the grid (distances still count from the
//! origin).
//!
//! Speed (single thread, 100-cell rays from random free points at random angles, see the
//! ignored timing test, on a 2-core virtual machine): about 7 M rays/s on a 1200 x 1200 floor
//! plan and 3 M rays/s on a 4096 x 4096 one for [`cast_exact`], whose reads of the one-byte mask are independent and
//! pipelined. [`cast_distance_field`] is exact too but slower on such maps: each of its steps is
//! a dependent random read of an eight-byte-per-cell field, which costs more than the columns it
//! skips unless the free space is far wider than rooms of a few metres. [`RayCaster`] gives the
//! same hits as [`cast_exact`] faster on a prepared mask (one bit a cell, plus a map of empty
//! 8 x 8 blocks to leap over): about 2x the rate of [`cast_exact`] on 4096 x 4096 floor plans
//! for random queries, measured side by side with range_libc in `benchmarks/raycast.py`.

use std::f64::consts::SQRT_2;
use std::sync::atomic::{AtomicUsize, Ordering};

/// `floor(x)` without a call into libm (baseline x86-64 has no rounding instruction).
#[inline(always)]
pub(crate) fn floor(x: f64) -> f64 {
    if x.abs() < 4503599627370496.0 {
        let t = x as i64 as f64;
        t - (t > x) as i64 as f64
    } else {
        x // a whole number already, or infinite or NaN
    }
}

/// `ceil(x)`, as [`floor`].
#[inline(always)]
pub(crate) fn ceil(x: f64) -> f64 {
    -floor(-x)
}

/// A mask's cells by flat index `row * cols + col`: non-zero where occupied.
pub(crate) trait Mask {
    fn at(&self, k: usize) -> u8;
}

impl Mask for [u8] {
    #[inline(always)]
    fn at(&self, k: usize) -> u8 {
        self[k]
    }
}

/// A mask packed one bit a cell, bit `k % 64` of word `k / 64` for flat index `k` (rows run on
/// from word to word without padding): 1/8 of the bytes, so a 4096 x 4096 mask (2 MiB) stays in
/// a core's second-level cache where the byte mask (16 MiB) does not.
pub(crate) struct Bits<'a>(&'a [u64]);

impl Mask for Bits<'_> {
    #[inline(always)]
    fn at(&self, k: usize) -> u8 {
        ((self.0[k >> 6] >> (k & 63)) & 1) as u8
    }
}

/// What a ray met.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance in cells from the origin to the point where the ray enters the hit cell; the
    /// `max_range` of the cast when nothing was hit.
    pub distance: f64,
    /// Flat index `row * cols + col` of the occupied cell hit; `None` when the ray reached its
    /// maximum range or left the grid first.
    pub cell: Option<usize>,
    /// Unit normal of the face of the cell entered, pointing back toward the origin: `(-1, 0)`
    /// for a west face, `(0, -1)` for a south face, the diagonal `(-sx, -sy) / sqrt 2` for a cell
    /// entered through its corner, the reversed ray direction when the origin is inside the cell,
    /// and `(0, 0)` when nothing was hit. Exact for axis-aligned walls; see [`surface_normal`]
    /// for oblique ones.
    pub normal: (f64, f64),
}

impl Hit {
    fn miss(max_range: f64) -> Hit {
        Hit {
            distance: max_range,
            cell: None,
            normal: (0.0, 0.0),
        }
    }
}

/// The traversal of one ray, organised along its major axis (the one its direction is nearer
/// to): the ray crosses every column of that axis (a "major cell": a column for a ray nearer
/// horizontal, a row for one nearer vertical) one after the other, and within each it meets one
/// to three cells of the minor axis, found from where it enters and leaves the column. These are
/// the cells, in the order, that the traversal of J. Amanatides and A. Woo, "A Fast Voxel
/// Traversal Algorithm for Ray Tracing", Eurographics 1987, visits; the choice between stepping
/// along either axis is made once per column, from the ray's minor coordinate at the column's
/// boundary, instead of once per cell by comparing crossing parameters, a branch no processor
/// predicts (casts were half as fast with it). Runs of free columns are passed by a fast
/// path ([`Dda::skim`]) whose columns are independent of each other, so they overlap in the
/// pipeline; the exact [`Dda::column`] resolves the column where it stops.
///
/// Every decision is a function of one boundary only (`b_at(e)` for column boundary `e`), and
/// every distance is computed by one expression per face (`t_major`, `t_minor`), so traversals of
/// the same ray started from different columns make bit-identical decisions and report
/// bit-identical distances; [`cast_distance_field`] relies on it.
#[derive(Clone, Copy, Debug)]
struct Dda {
    /// Origin along the major (`a`) and minor (`b`) axes [cells].
    a0: f64,
    b0: f64,
    /// Direction components along the major and minor axes.
    da: f64,
    db: f64,
    inv_da: f64,
    inv_db: f64,
    /// Slope `db / da`, in [-1, 1].
    m: f64,
    /// Steps of the major and minor indices along the ray: `si` is -1 or 1, `sj` -1, 0 or 1.
    si: i64,
    sj: i64,
    /// `(si > 0) as i64`: column `i` is left through boundary `i + up`, entered through
    /// `i + 1 - up`.
    up: i64,
    /// Cells along the major and minor axes, and their strides in the flat index.
    na: i64,
    nb: i64,
    stride_a: i64,
    stride_b: i64,
    x_major: bool,
    dir: (f64, f64),
}

/// Fixed-point scale of the fast path's minor coordinate: 2^32 units per cell.
const FIX: f64 = 4294967296.0;
/// Tolerance of the fast path, 2^-16 cells: more than its fixed-point rounding over `SKIM_MAX`
/// columns.
const FIX_EPS: i64 = 1 << 16;
/// Most columns one call of the fast path covers.
const SKIM_MAX: i64 = 1 << 14;

/// How the traversal of one column ended.
enum Col {
    Done(Hit),
    /// All its cells free; the ray leaves it at minor coordinate `b_out`.
    Next(f64),
}

impl Dda {
    /// `None` for a non-finite origin or direction, or a zero direction.
    fn new(origin: (f64, f64), dir: (f64, f64), rows: usize, cols: usize) -> Option<Dda> {
        let finite =
            origin.0.is_finite() && origin.1.is_finite() && dir.0.is_finite() && dir.1.is_finite();
        if !finite || (dir.0 == 0.0 && dir.1 == 0.0) {
            return None;
        }
        let x_major = dir.0.abs() >= dir.1.abs();
        let (a0, b0, da, db, na, nb, stride_a, stride_b) = if x_major {
            (origin.0, origin.1, dir.0, dir.1, cols, rows, 1, cols)
        } else {
            (origin.1, origin.0, dir.1, dir.0, rows, cols, cols, 1)
        };
        let sign = |d: f64| (d > 0.0) as i64 - (d < 0.0) as i64;
        // One division instead of three (they are a good part of a short cast's latency).
        let (inv_da, inv_db, m) = if db.abs() > 1e-100 {
            let r = 1.0 / (da * db);
            (db * r, da * r, db * db * r)
        } else {
            (1.0 / da, 1.0 / db, db / da)
        };
        Some(Dda {
            a0,
            b0,
            da,
            db,
            inv_da,
            inv_db,
            m,
            si: sign(da),
            sj: sign(db),
            up: (da > 0.0) as i64,
            na: na as i64,
            nb: nb as i64,
            stride_a: stride_a as i64,
            stride_b: stride_b as i64,
            x_major,
            dir,
        })
    }

    /// Minor coordinate of the ray at major boundary `e`.
    #[inline(always)]
    fn b_at(&self, e: i64) -> f64 {
        self.b0 + (e as f64 - self.a0) * self.m
    }

    /// Ray parameter at major boundary `e`.
    #[inline(always)]
    fn t_major(&self, e: i64) -> f64 {
        (e as f64 - self.a0) * self.inv_da
    }

    /// Ray parameter at minor boundary `f`.
    #[inline(always)]
    fn t_minor(&self, f: i64) -> f64 {
        (f as f64 - self.b0) * self.inv_db
    }

    #[inline(always)]
    fn idx(&self, i: i64, j: i64) -> usize {
        (i * self.stride_a + j * self.stride_b) as usize
    }

    /// Unit normals, in grid `(u, v)`, of a major face, a minor face and a corner entered.
    fn normal_major(&self) -> (f64, f64) {
        let n = -self.si as f64;
        if self.x_major {
            (n, 0.0)
        } else {
            (0.0, n)
        }
    }

    fn normal_minor(&self) -> (f64, f64) {
        let n = -self.sj as f64;
        if self.x_major {
            (0.0, n)
        } else {
            (n, 0.0)
        }
    }

    fn normal_corner(&self) -> (f64, f64) {
        let (na, nb) = (-self.si as f64 / SQRT_2, -self.sj as f64 / SQRT_2);
        if self.x_major {
            (na, nb)
        } else {
            (nb, na)
        }
    }

    /// Whether the ray enters a column at minor coordinate `b_in` exactly through a corner.
    #[inline(always)]
    fn corner(&self, b_in: f64, origin: bool) -> bool {
        !origin && self.sj != 0 && b_in == floor(b_in)
    }

    /// Major cell `i`, exactly: its cells in the order the ray meets them, from where it enters
    /// it at minor coordinate `b_in` (from the origin when `origin`). `entered` says whether the
    /// ray has been inside the grid yet: cells outside it before that are skipped, after it the
    /// ray has left.
    fn column<M: Mask + ?Sized>(
        &self,
        occ: &M,
        i: i64,
        b_in: f64,
        origin: bool,
        entered: &mut bool,
        max_range: f64,
    ) -> Col {
        let miss = Col::Done(Hit::miss(max_range));
        if !(0..self.na).contains(&i) {
            return miss;
        }
        let b_out = self.b_at(i + self.up);
        let corner_in = self.corner(b_in, origin);
        // Closed squares: a cell touched only at a corner of the ray's path through the column
        // counts; the origin's own cell is the one holding it (half-open).
        let (first, last) = match self.sj {
            1 => (
                if origin {
                    floor(b_in)
                } else {
                    ceil(b_in) - 1.0
                },
                floor(b_out),
            ),
            -1 => (floor(b_in), ceil(b_out) - 1.0),
            _ => (floor(self.b0), floor(self.b0)),
        };
        let (first, last) = (
            first.clamp(-2.0, self.nb as f64 + 1.0) as i64,
            last.clamp(-2.0, self.nb as f64 + 1.0) as i64,
        );
        let t_in = if origin {
            0.0
        } else {
            self.t_major(i + 1 - self.up)
        };
        let mut j = first;
        let mut k = 0;
        loop {
            if (0..self.nb).contains(&j) {
                *entered = true;
                let (t, normal) = if k == 0 && origin {
                    (0.0, (-self.dir.0, -self.dir.1))
                } else if k == 0 {
                    (t_in, self.normal_major())
                } else if k == 1 && corner_in {
                    (t_in, self.normal_corner())
                } else {
                    (self.t_minor(j + (self.sj < 0) as i64), self.normal_minor())
                };
                if t > max_range {
                    return miss;
                }
                let idx = self.idx(i, j);
                if occ.at(idx) != 0 {
                    return Col::Done(Hit {
                        distance: t,
                        cell: Some(idx),
                        normal,
                    });
                }
            } else if *entered {
                return miss;
            }
            if j == last {
                return Col::Next(b_out);
            }
            j += self.sj;
            k += 1;
        }
    }

    /// The fast path: up to `n` columns from `i` (entered at `b_in`, or from the origin at
    /// `b_in` when `origin`), all inside the grid and within range (see [`Dda::fast_end`]).
    /// Returns the number of columns passed, all of whose cells are free; the traversal goes on
    /// with the exact [`Dda::column`] at the next.
    ///
    /// It looks at two cells per column, a superset of the cells the exact traversal meets
    /// there: with the ray's minor coordinate `b` at the column's boundaries known to within
    /// `FIX_EPS`, the rows of `b_in - FIX_EPS` and `b_out + FIX_EPS` (for a ray going up) bound
    /// the rows met, corners included; a column spanning three rows is left to the exact
    /// traversal. `b` is tracked in fixed point (2^32 per cell) by one integer addition per
    /// column, so the loop has no branch the processor cannot predict and no conversion.
    #[inline(always)]
    fn skim<const UP: bool, M: Mask + ?Sized>(
        &self,
        occ: &M,
        i: i64,
        b_in: f64,
        origin: bool,
        n: i64,
    ) -> i64 {
        let n = n.min(SKIM_MAX);
        // Truncation errs by under one unit per column, SKIM_MAX units in all: within FIX_EPS.
        let step = (self.m * self.si as f64 * FIX) as i64;
        // A ray along a row (no minor component) meets the origin's row only, exactly: no
        // tolerance, which for an origin on the grid's bottom edge would look at row -1.
        let eps = if self.sj == 0 { 0 } else { FIX_EPS };
        let (behind, ahead) = if UP { (-eps, eps) } else { (eps, -eps) };
        let mut b_out = (self.b_at(i + self.up) * FIX) as i64;
        // The origin's row exactly (the origin may lie anywhere in its cell), else with the
        // tolerance.
        // The tolerance behind may reach past the grid's edge (a ray from its bottom edge at a
        // slope of 1e-16, say): clamped to it, it still bounds the rows met.
        let clamp = |p: i64| if UP { p.max(0) } else { p.min(self.nb - 1) };
        let mut p = if origin {
            floor(b_in) as i64
        } else {
            clamp(((b_in * FIX) as i64 + behind) >> 32)
        };
        let mut base = i * self.stride_a;
        let (sb, next) = (self.stride_b, self.si * self.stride_a);
        let mut passed = 0;
        while passed < n {
            let q = (b_out + ahead) >> 32;
            let wide = if UP { q - p >= 2 } else { p - q >= 2 };
            let seen = occ.at((base + p * sb) as usize) | occ.at((base + q * sb) as usize);
            if seen != 0 || wide {
                break;
            }
            p = clamp((b_out + behind) >> 32);
            b_out += step;
            base += next;
            passed += 1;
        }
        passed
    }

    /// [`Dda::skim`] for the ray's direction.
    #[inline(always)]
    fn skim_any<M: Mask + ?Sized>(&self, occ: &M, i: i64, b_in: f64, origin: bool, n: i64) -> i64 {
        if self.sj >= 0 {
            self.skim::<true, M>(occ, i, b_in, origin, n)
        } else {
            self.skim::<false, M>(occ, i, b_in, origin, n)
        }
    }

    /// The column at which the fast path of a ray from inside the grid, starting in column
    /// `i0`, stops: every column before it is inside the grid and keeps the ray's minor
    /// coordinate a thousandth of a cell inside it (more than the fast path's tolerance, so that
    /// it never looks outside), with a column to spare, and is entered within `max_range` (a
    /// column more or less there only costs time: the fast path finds free cells, and the exact
    /// column after it applies the range).
    fn fast_end(&self, i0: i64, max_range: f64) -> i64 {
        let mut count = if self.si > 0 { self.na - i0 } else { i0 + 1 } as f64;
        // Column i0 + k is entered at major distance d1 + k - 1 from the origin (k >= 1) and
        // left at d1 + k.
        let d1 = ((i0 + self.up) as f64 - self.a0).abs();
        let da = self.da.abs();
        count = count.min(floor(max_range * da - d1) + 2.0);
        if self.sj != 0 {
            let edge = if self.sj > 0 {
                self.nb as f64 - 1e-3
            } else {
                1e-3
            };
            count = count.min(floor((edge - self.b0) * self.inv_db * da - d1));
        }
        // NaN (never for finite rays) and negatives give no fast columns.
        let count = if count >= 1.0 { count as i64 } else { 0 };
        i0 + self.si * count
    }
}

/// Where a traversal starts: done already, or at column `i` entered at `b_in` (`origin` when it
/// is the origin's column), `inside` when the origin is a free cell of the grid.
enum Start {
    Done(Hit),
    At {
        i: i64,
        b_in: f64,
        origin: bool,
        inside: bool,
    },
}

fn start(dda: &Dda, max_range: f64) -> Start {
    let miss = Start::Done(Hit::miss(max_range));
    let (ia, jb) = (floor(dda.a0), floor(dda.b0));
    let (na, nb) = (dda.na as f64, dda.nb as f64);
    if ia >= 0.0 && jb >= 0.0 && ia < na && jb < nb {
        // An occupied origin cell is found by the traversal's first look (Dda::column).
        return Start::At {
            i: ia as i64,
            b_in: dda.b0,
            origin: true,
            inside: true,
        };
    }
    if dda.na == 0 || dda.nb == 0 {
        return miss;
    }
    // From outside: where the ray enters the grid's box (slab method), then the column there,
    // one back in case of rounding.
    let slab = |p: f64, d: f64, n: f64| {
        if d == 0.0 {
            if p >= 0.0 && p < n {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            }
        } else {
            let (x, y) = (-p / d, (n - p) / d);
            (x.min(y), x.max(y))
        }
    };
    let (ea, xa) = slab(dda.a0, dda.da, na);
    let (eb, xb) = slab(dda.b0, dda.db, nb);
    let (t_in, t_out) = (ea.max(eb).max(0.0), xa.min(xb));
    if !(t_in < t_out && t_in <= max_range) {
        return miss;
    }
    let entry = floor(dda.a0 + t_in * dda.da).clamp(0.0, na - 1.0) as i64;
    let mut i = entry - dda.si;
    if !(0..dda.na).contains(&i) {
        i = entry;
    }
    if ia >= 0.0 && ia < na && (i - ia as i64) * dda.si <= 0 {
        return Start::At {
            i: ia as i64,
            b_in: dda.b0,
            origin: true,
            inside: false,
        };
    }
    Start::At {
        i,
        b_in: dda.b_at(i + 1 - dda.up),
        origin: false,
        inside: false,
    }
}

/// The traversal from `start` to the end, exact columns only (rays from outside the grid).
fn walk_columns<M: Mask + ?Sized>(
    occ: &M,
    dda: &Dda,
    mut i: i64,
    mut b_in: f64,
    mut origin: bool,
    max_range: f64,
) -> Hit {
    let mut entered = false;
    loop {
        match dda.column(occ, i, b_in, origin, &mut entered, max_range) {
            Col::Done(hit) => return hit,
            Col::Next(b_out) => {
                i += dda.si;
                b_in = b_out;
                origin = false;
            }
        }
    }
}

/// `(cos, sin)` of `angle`.
fn unit(angle: f64) -> (f64, f64) {
    let (s, c) = sin_cos(angle);
    (c, s)
}

/// `(sin x, cos x)` within an ulp, several times faster than the C library's `sincos` here (it
/// is a good part of a short cast's time): the argument reduction by pi/2 and the kernels of
/// musl's `__rem_pio2`, `__sin` and `__cos` (after FreeBSD's msun, from Sun's fdlibm), for
/// |x| < 2^20 pi/2; the standard library beyond.
#[allow(clippy::excessive_precision)] // musl's literals, digit for digit
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= std::f64::consts::FRAC_PI_4 {
        return (kernel_sin(x, 0.0), kernel_cos(x, 0.0));
    }
    if x.abs() >= 1.6e6 || x.is_nan() {
        return x.sin_cos();
    }
    const TOINT: f64 = 1.5 / f64::EPSILON;
    const INVPIO2: f64 = std::f64::consts::FRAC_2_PI;
    const PIO2_1: f64 = 1.57079632673412561417e+00;
    const PIO2_1T: f64 = 6.07710050650619224932e-11;
    const PIO2_2: f64 = 6.07710050630396597660e-11;
    const PIO2_2T: f64 = 2.02226624879595063154e-21;
    const PIO2_3: f64 = 2.02226624871116645580e-21;
    const PIO2_3T: f64 = 8.47842766036889956997e-32;
    let fn_ = x * INVPIO2 + TOINT - TOINT;
    let n = fn_ as i64;
    let mut r = x - fn_ * PIO2_1;
    let mut w = fn_ * PIO2_1T;
    let mut y0 = r - w;
    let exponent = |v: f64| ((v.to_bits() >> 52) & 0x7ff) as i64;
    let ex = exponent(x);
    if ex - exponent(y0) > 16 {
        // Cancellation: a second (and third) round of the reduction.
        let t = r;
        w = fn_ * PIO2_2;
        r = t - w;
        w = fn_ * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        if ex - exponent(y0) > 49 {
            let t = r;
            w = fn_ * PIO2_3;
            r = t - w;
            w = fn_ * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    let y1 = (r - y0) - w;
    let (s, c) = (kernel_sin(y0, y1), kernel_cos(y0, y1));
    match n & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// sin(x + y) for |x + y| <= pi/4, `y` the tail of `x` (musl `__sin` with `iy = 1`).
#[inline]
#[allow(clippy::excessive_precision)]
fn kernel_sin(x: f64, y: f64) -> f64 {
    const S1: f64 = -1.66666666666666324348e-01;
    const S2: f64 = 8.33333333332248946124e-03;
    const S3: f64 = -1.98412698298579493134e-04;
    const S4: f64 = 2.75573137070700676789e-06;
    const S5: f64 = -2.50507602534068634195e-08;
    const S6: f64 = 1.58969099521155010221e-10;
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// cos(x + y) for |x + y| <= pi/4 (musl `__cos`).
#[inline]
#[allow(clippy::excessive_precision)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    const C1: f64 = 4.16666666666666019037e-02;
    const C2: f64 = -1.38888888888741095749e-03;
    const C3: f64 = 2.48015872894767294178e-05;
    const C4: f64 = -2.75573143513906633035e-07;
    const C5: f64 = 2.08757232129817482790e-09;
    const C6: f64 = -1.13596475577881948265e-11;
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// The exact traversal from column `i` (entered at `b_in`, or from the origin when `origin`)
/// of a ray from inside the grid to its end: the fast path over runs of free columns, the exact
/// column where it stops.
fn finish(
    occ: &[u8],
    dda: &Dda,
    mut i: i64,
    mut b_in: f64,
    mut origin: bool,
    max_range: f64,
) -> Hit {
    let end = dda.fast_end(floor(dda.a0) as i64, max_range);
    let mut entered = true;
    loop {
        let n = (end - i) * dda.si;
        if n > 0 {
            let passed = dda.skim_any(occ, i, b_in, origin, n);
            if passed > 0 {
                i += dda.si * passed;
                b_in = dda.b_at(i + 1 - dda.up);
                origin = false;
            }
        }
        if !origin && dda.t_major(i + 1 - dda.up) > max_range {
            return Hit::miss(max_range); // the next column is entered beyond range
        }
        match dda.column(occ, i, b_in, origin, &mut entered, max_range) {
            Col::Done(hit) => return hit,
            Col::Next(b_out) => {
                i += dda.si;
                b_in = b_out;
                origin = false;
            }
        }
    }
}

/// [`cast_exact`] for a direction vector (any non-zero length; distances are in units of its
/// length, so pass a unit vector for cells).
pub(crate) fn cast_dir_exact(
    occ: &[u8],
    rows: usize,
    cols: usize,
    origin: (f64, f64),
    dir: (f64, f64),
    max_range: f64,
) -> Hit {
    let Some(dda) = Dda::new(origin, dir, rows, cols) else {
        return Hit::miss(max_range);
    };
    traverse(occ, &dda, max_range, |i, b_in, origin| {
        finish(occ, &dda, i, b_in, origin, max_range)
    })
}

/// The hit of the ray `dda` on `occ` within `max_range`, from where [`start`] puts it: the
/// column walk ([`walk_columns`]) when the ray's start is not inside the grid, else
/// `from_inside(i, b_in, origin)` (the traversal with a fast path: [`finish`] or
/// [`RayCaster`]'s).
#[inline(always)]
fn traverse<M: Mask + ?Sized>(
    occ: &M,
    dda: &Dda,
    max_range: f64,
    from_inside: impl FnOnce(i64, f64, bool) -> Hit,
) -> Hit {
    match start(dda, max_range) {
        Start::Done(hit) => hit,
        Start::At {
            i,
            b_in,
            origin,
            inside: false,
        } => walk_columns(occ, dda, i, b_in, origin, max_range),
        Start::At {
            i, b_in, origin, ..
        } => from_inside(i, b_in, origin),
    }
}

fn check_range(max_range: f64) {
    assert!(
        max_range >= 0.0,
        "max_range must be >= 0 (infinite allowed), got {max_range}"
    );
}

fn check_sizes(occ: &[u8], rows: usize, cols: usize, max_range: f64) {
    assert_eq!(
        occ.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    assert!(
        max_range >= 0.0,
        "max_range must be >= 0 (infinite allowed), got {max_range}"
    );
}

/// The first occupied cell met by the ray from `origin` (cells) at `angle` (radians, grid frame)
/// within `max_range` cells: the traversal of J. Amanatides and A. Woo, "A Fast Voxel Traversal
/// Algorithm for Ray Tracing", Eurographics 1987, which visits the cells the ray meets in the
/// order it meets them (here organised column by column along the ray's major axis, see
/// `Dda`).
///
/// See the module documentation for what counts as a hit: the distance is to the entry point into
/// the hit cell; leaving the grid is no hit (distance `max_range`, no cell); an origin inside an
/// occupied cell hits it at distance 0. Time linear in the number of cells crossed.
///
/// # Panics
///
/// When `occ.len() != rows * cols` or `max_range` is negative or NaN.
pub fn cast_exact(
    occ: &[u8],
    rows: usize,
    cols: usize,
    origin: (f64, f64),
    angle: f64,
    max_range: f64,
) -> Hit {
    check_sizes(occ, rows, cols, max_range);
    cast_dir_exact(occ, rows, cols, origin, unit(angle), max_range)
}

/// Safety margin of the distance-field steps: one cell diagonal (the ray's point and the nearest
/// obstacle's nearest point each lie within half a diagonal of their cell centres), plus a
/// millionth of a cell for the rounding of the distances and of the ray's points.
const MARGIN: f64 = SQRT_2 + 1e-6;
/// Distance-field steps shorter than this many cells are not taken: from there on the exact
/// traversal, at a few nanoseconds a column, is cheaper than looking the distance up again.
const MIN_STEP: f64 = 8.0;

/// [`cast_distance_field`] for a direction vector, with the safe step of a cell given by `step`
/// (cells the ray may advance from any point of that cell without meeting an occupied square).
pub(crate) fn cast_dir_field<S: Fn(usize) -> f64>(
    occ: &[u8],
    step: S,
    rows: usize,
    cols: usize,
    origin: (f64, f64),
    dir: (f64, f64),
    max_range: f64,
) -> Hit {
    let Some(dda) = Dda::new(origin, dir, rows, cols) else {
        return Hit::miss(max_range);
    };
    let i0 = match start(&dda, max_range) {
        Start::Done(hit) => return hit,
        Start::At {
            i,
            b_in,
            origin,
            inside: false,
        } => return walk_columns(occ, &dda, i, b_in, origin, max_range),
        Start::At { i, .. } => i,
    };
    // Sphere tracing while the steps are long. The ray's point at parameter t lies in cell
    // (ic, jc) (in its closed square), and every cell the ray meets before t is free.
    let mut t = 0.0f64;
    let (mut ic, mut jc) = (i0, floor(dda.b0) as i64);
    loop {
        let s = step(dda.idx(ic, jc));
        if s.is_nan() || s < MIN_STEP {
            break;
        }
        // No occupied square lies within s of the ray's point at t: every cell the ray meets
        // before t + s is free.
        let tn = t + s;
        if tn.is_nan() || tn > max_range {
            return Hit::miss(max_range);
        }
        let (a, b) = (floor(dda.a0 + tn * dda.da), floor(dda.b0 + tn * dda.db));
        if !(a >= 0.0 && b >= 0.0 && a < dda.na as f64 && b < dda.nb as f64) {
            return Hit::miss(max_range);
        }
        (ic, jc, t) = (a as i64, b as i64, tn);
    }
    // The exact traversal from the whole column holding that point (re-checking its free cells
    // met before t costs nothing wrong).
    if ic == i0 {
        finish(occ, &dda, i0, dda.b0, true, max_range)
    } else {
        finish(occ, &dda, ic, dda.b_at(ic + 1 - dda.up), false, max_range)
    }
}

/// The hit of [`cast_exact`], found faster on a distance field: sphere tracing (J. C. Hart,
/// "Sphere tracing: a geometric method for the antialiased ray tracing of implicit surfaces",
/// The Visual Computer 12 (1996) 527-545) on the grid, as range_libc's ray marching does, made
/// exact.
///
/// `dist_cells[i]` must be the Euclidean distance in cells from the centre of cell `i` to the
/// centre of the nearest occupied cell (0 on occupied cells, infinite when there is none), as
/// `crate::edt::distance(occ, rows, cols, 1.0)` gives. From a point of the ray in cell `i`, no
/// occupied square is nearer than `dist_cells[i] - sqrt 2` (the point and the obstacle's nearest
/// point each lie within half a diagonal of their cell centres), so the ray advances by that
/// much at once: every cell it meets on the way is free. Once the step would be short (under
/// six cells, where the exact traversal is cheaper), the exact traversal finishes the ray. Both
/// walks make every decision and compute every distance by the same expressions, so the hit cell,
/// distance and normal are bit-identical to those of [`cast_exact`] (tested on random grids); a
/// `dist_cells` that overstates a distance breaks this.
///
/// # Panics
///
/// When a slice's length differs from `rows * cols` or `max_range` is negative or NaN.
pub fn cast_distance_field(
    occ: &[u8],
    dist_cells: &[f64],
    rows: usize,
    cols: usize,
    origin: (f64, f64),
    angle: f64,
    max_range: f64,
) -> Hit {
    check_sizes(occ, rows, cols, max_range);
    assert_eq!(
        dist_cells.len(),
        rows * cols,
        "distance field size does not match rows x cols"
    );
    cast_dir_field(
        occ,
        |i| dist_cells[i] - MARGIN,
        rows,
        cols,
        origin,
        unit(angle),
        max_range,
    )
}

/// One cast with or without a distance field (identical results either way).
pub(crate) fn cast_dir(
    occ: &[u8],
    dist_cells: Option<&[f64]>,
    rows: usize,
    cols: usize,
    origin: (f64, f64),
    dir: (f64, f64),
    max_range: f64,
) -> Hit {
    match dist_cells {
        Some(d) => cast_dir_field(occ, |i| d[i] - MARGIN, rows, cols, origin, dir, max_range),
        None => cast_dir_exact(occ, rows, cols, origin, dir, max_range),
    }
}

/// Calls `f(0..n)` and collects the results in order, on up to [`default_threads`] threads in
/// contiguous chunks (`std::thread::scope`) when there are at least `min_per_thread` items per
/// thread; the results do not depend on the number of threads.
pub(crate) fn par_map<T: Send, F: Fn(usize) -> T + Sync>(
    n: usize,
    min_per_thread: usize,
    f: F,
) -> Vec<T> {
    par_map_on(n, min_per_thread, 0, f)
}

/// The threads a kernel asked for "all cores" (`max_threads` 0) starts at most: what
/// [`set_default_threads`] set, else the cores this process may run on.
static DEFAULT_THREADS: AtomicUsize = AtomicUsize::new(0);

/// Caps the threads of every kernel called with "all cores" (`max_threads` 0, and those
/// without the argument: [`cast_many`], [`crate::sonar::sonar_scan`]) at `n`, for this
/// process; `n = 0` restores all cores. A suite's worker processes already keep every core
/// busy, one run each, and threads of their own would only contend. The kernels' results do
/// not depend on the number of threads.
pub fn set_default_threads(n: usize) {
    DEFAULT_THREADS.store(n, Ordering::Relaxed);
}

/// What [`set_default_threads`] set last (0: never, or all cores restored).
pub fn default_threads_setting() -> usize {
    DEFAULT_THREADS.load(Ordering::Relaxed)
}

/// The threads "all cores" means now (see [`set_default_threads`]), at least 1.
pub fn default_threads() -> usize {
    match DEFAULT_THREADS.load(Ordering::Relaxed) {
        0 => std::thread::available_parallelism().map_or(1, |c| c.get()),
        n => n,
    }
}

/// [`par_map`] on at most `max_threads` threads (0: [`default_threads`]).
pub(crate) fn par_map_on<T: Send, F: Fn(usize) -> T + Sync>(
    n: usize,
    min_per_thread: usize,
    max_threads: usize,
    f: F,
) -> Vec<T> {
    let cores = if max_threads == 0 {
        default_threads()
    } else {
        max_threads
    };
    let threads = cores.min(n / min_per_thread.max(1));
    if threads <= 1 {
        return (0..n).map(f).collect();
    }
    let chunk = n.div_ceil(threads);
    let f = &f;
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..n)
            .step_by(chunk)
            .map(|lo| s.spawn(move || (lo..(lo + chunk).min(n)).map(f).collect::<Vec<T>>()))
            .collect();
        let mut out = Vec::with_capacity(n);
        for h in handles {
            out.extend(h.join().expect("a worker thread panicked"));
        }
        out
    })
}

/// Rays cast by [`cast_many`] per thread at least, so that starting a thread pays.
const RAYS_PER_THREAD: usize = 8192;

/// Casts ray `i` from `origins[i]` at `angles[i]`, with [`cast_distance_field`] when `dist_cells`
/// is given and [`cast_exact`] otherwise (the results are the same; on floor plans of rooms a
/// few metres wide the exact traversal is the faster, see the module documentation). Large
/// batches are spread over [`default_threads`] threads (`std::thread::scope`, contiguous
/// chunks); the output is in input order and does not depend on the number of threads.
///
/// # Panics
///
/// When a slice's length is inconsistent or `max_range` is negative or NaN.
pub fn cast_many(
    occ: &[u8],
    dist_cells: Option<&[f64]>,
    rows: usize,
    cols: usize,
    origins: &[(f64, f64)],
    angles: &[f64],
    max_range: f64,
) -> Vec<Hit> {
    check_sizes(occ, rows, cols, max_range);
    if let Some(d) = dist_cells {
        assert_eq!(
            d.len(),
            rows * cols,
            "distance field size does not match rows x cols"
        );
    }
    assert_eq!(
        origins.len(),
        angles.len(),
        "origins and angles differ in length"
    );
    par_map(origins.len(), RAYS_PER_THREAD, |i| {
        cast_dir(
            occ,
            dist_cells,
            rows,
            cols,
            origins[i],
            unit(angles[i]),
            max_range,
        )
    })
}

/// Log2 of the side of the blocks of [`RayCaster`]'s coarse map: 8 x 8 cells.
const BLOCK_SHIFT: u32 = 3;
/// Side of a block [cells].
const BLOCK: i64 = 1 << BLOCK_SHIFT;
/// Tolerance of the coarse fast path's row bounds [cells]: the bounds are computed by the same
/// expression as the exact traversal's ([`Dda::b_at`]), so any margin is safe; a small one only
/// costs a block looked at needlessly now and then.
const LEAP_EPS: f64 = 1e-7;

/// A mask prepared for many casts: the mask packed one bit a cell and a coarse map of blocks of
/// 8 x 8 cells, one byte each, non-zero where any cell of the block is occupied (cells beyond the grid's
/// edge count as free). The casts of [`RayCaster::cast`] are exactly those of [`cast_exact`]
/// (the same cell, distance and normal, bit for bit; tested against it on random and real
/// maps), found faster: runs of empty blocks along a ray are passed a block at a time, reading
/// the coarse map (1/64 of the mask: 256 KiB for 4096 x 4096, which stays in the cache)
/// instead of the mask, the empty-space skipping of hierarchical grid traversal (F. K. Musgrave,
/// "Grid Tracing: Fast Ray Tracing for Height Fields", Yale University technical report
/// YALEU/DCS/RR-639, 1988). Where a block holds
/// an occupied cell the column-by-column traversal of [`cast_exact`] takes over, with the same
/// expressions, so it makes the same decisions.
pub struct RayCaster {
    /// The mask, one bit a cell ([`Bits`]).
    bits: Vec<u64>,
    blocks: Vec<u8>,
    rows: usize,
    cols: usize,
    block_cols: usize,
}

impl RayCaster {
    /// Packs `occ` (non-zero: occupied) and builds its block map.
    ///
    /// # Errors
    ///
    /// [`crate::error::Error::InvalidArgument`] when `occ.len() != rows * cols`,
    /// [`crate::error::Error::TooLarge`] when the copy or the block map cannot be allocated.
    pub fn new(occ: &[u8], rows: usize, cols: usize) -> crate::error::Result<RayCaster> {
        if rows.checked_mul(cols) != Some(occ.len()) {
            return Err(crate::error::Error::InvalidArgument(format!(
                "mask of {} cells does not match {rows} x {cols}",
                occ.len()
            )));
        }
        let (block_rows, block_cols) =
            (rows.div_ceil(BLOCK as usize), cols.div_ceil(BLOCK as usize));
        let mut bits = crate::alloc::filled(occ.len().div_ceil(64), 0u64, "ray caster mask")?;
        let mut blocks = crate::alloc::filled(block_rows * block_cols, 0u8, "ray caster blocks")?;
        for (w, chunk) in bits.iter_mut().zip(occ.chunks(64)) {
            *w = chunk
                .iter()
                .enumerate()
                .fold(0u64, |a, (k, &c)| a | ((c != 0) as u64) << k);
        }
        for r in 0..rows {
            let line = &occ[r * cols..(r + 1) * cols];
            let out = &mut blocks[(r >> BLOCK_SHIFT) * block_cols..][..block_cols];
            for (b, chunk) in out.iter_mut().zip(line.chunks(BLOCK as usize)) {
                *b |= chunk.iter().fold(0u8, |a, &c| a | (c != 0) as u8);
            }
        }
        Ok(RayCaster {
            bits,
            blocks,
            rows,
            cols,
            block_cols,
        })
    }

    /// Rows and columns of the grid.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// The hit of [`cast_exact`] for the ray from `origin` at `angle` (grid frame) within
    /// `max_range` cells.
    ///
    /// # Panics
    ///
    /// When `max_range` is negative or NaN.
    pub fn cast(&self, origin: (f64, f64), angle: f64, max_range: f64) -> Hit {
        check_range(max_range);
        self.cast_dir(origin, unit(angle), max_range)
    }

    /// [`RayCaster::cast`] for a direction vector, as [`cast_dir_exact`].
    pub(crate) fn cast_dir(&self, origin: (f64, f64), dir: (f64, f64), max_range: f64) -> Hit {
        let (occ, rows, cols) = (&Bits(&self.bits), self.rows, self.cols);
        let Some(dda) = Dda::new(origin, dir, rows, cols) else {
            return Hit::miss(max_range);
        };
        traverse(occ, &dda, max_range, |i, b_in, origin| {
            self.finish(&dda, i, b_in, origin, max_range)
        })
    }

    /// [`finish`] with the coarse fast path first at every block.
    fn finish(
        &self,
        dda: &Dda,
        mut i: i64,
        mut b_in: f64,
        mut origin: bool,
        max_range: f64,
    ) -> Hit {
        let occ = &Bits(&self.bits);
        let end = dda.fast_end(floor(dda.a0) as i64, max_range);
        let (bsa, bsb) = if dda.x_major {
            (1, self.block_cols as i64)
        } else {
            (self.block_cols as i64, 1)
        };
        let mut entered = true;
        loop {
            let n = (end - i) * dda.si;
            if n > 0 {
                let leapt = self.leap(dda, i, b_in, end, bsa, bsb);
                if leapt > 0 {
                    i += dda.si * leapt;
                    b_in = dda.b_at(i + 1 - dda.up);
                    origin = false;
                }
                // The fine fast path to the end of the block at most, then the coarse one again.
                let to_block_end = if dda.si > 0 {
                    (i | (BLOCK - 1)) - i + 1
                } else {
                    i - (i & !(BLOCK - 1)) + 1
                };
                let n = ((end - i) * dda.si).min(to_block_end);
                if n > 0 {
                    let passed = dda.skim_any(occ, i, b_in, origin, n);
                    if passed > 0 {
                        i += dda.si * passed;
                        b_in = dda.b_at(i + 1 - dda.up);
                        origin = false;
                        if passed == n {
                            continue; // a block boundary: try the coarse path again
                        }
                    }
                }
            }
            if !origin && dda.t_major(i + 1 - dda.up) > max_range {
                return Hit::miss(max_range); // the next column is entered beyond range
            }
            match dda.column(occ, i, b_in, origin, &mut entered, max_range) {
                Col::Done(hit) => return hit,
                Col::Next(b_out) => {
                    i += dda.si;
                    b_in = b_out;
                    origin = false;
                }
            }
        }
    }

    /// The coarse fast path: from column `i` (entered at minor coordinate `b_in`, or holding
    /// the origin there), whole runs of columns to the far edge of their block, as long as
    /// every block holding a cell the ray may meet in them is empty and the run ends before
    /// column `end` (see [`Dda::fast_end`]: inside the grid and within range). The rows met in
    /// a run of columns lie between the ray's minor coordinates where it enters and leaves it,
    /// corners included (see [`Dda::column`]), so the blocks of the rows from
    /// `floor(min - eps)` to `floor(max + eps)` hold them all. Returns the number of columns
    /// passed, all of whose cells are free.
    #[inline(always)]
    fn leap(&self, dda: &Dda, i0: i64, b_in: f64, end: i64, bsa: i64, bsb: i64) -> i64 {
        let blocks = &self.blocks[..];
        let (mut i, mut b) = (i0, b_in);
        loop {
            let last = if dda.si > 0 {
                i | (BLOCK - 1)
            } else {
                i & !(BLOCK - 1)
            };
            if (end - last) * dda.si <= 0 {
                break;
            }
            let b_out = dda.b_at(last + dda.up);
            let (lo, hi) = if b_out >= b { (b, b_out) } else { (b_out, b) };
            // Inside the grid (fast_end keeps b a thousandth of a cell inside), so truncation
            // is floor; a bound a hair below zero truncates to row 0, the origin's own row.
            let (p, q) = (
                ((lo - LEAP_EPS) as i64) >> BLOCK_SHIFT,
                (((hi + LEAP_EPS) as i64).min(dda.nb - 1)) >> BLOCK_SHIFT,
            );
            let base = (i >> BLOCK_SHIFT) * bsa;
            let mut seen = blocks[(base + p * bsb) as usize] | blocks[(base + q * bsb) as usize];
            if q - p >= 2 {
                seen |= blocks[(base + (p + 1) * bsb) as usize];
            }
            if seen != 0 {
                break;
            }
            i = last + dda.si;
            b = b_out;
        }
        (i - i0) * dda.si
    }

    /// Casts one ray per pose `(u, v, angle)` of `poses` (three values each), writing its hit
    /// to `distance[k]`, `cell[2k..2k + 2]` (`(row, col)`, or `(-1, -1)` for none) and
    /// `normal[2k..2k + 2]`, without intermediate arrays, on up to `max_threads` threads (0: all
    /// cores) in contiguous chunks when there are at least 8192 rays a thread. The same hits as
    /// [`RayCaster::cast_many`].
    ///
    /// # Panics
    ///
    /// When the slices' lengths do not match or `max_range` is negative or NaN.
    pub fn cast_into(
        &self,
        poses: &[f64],
        max_range: f64,
        max_threads: usize,
        distance: &mut [f64],
        cell: &mut [i64],
        normal: &mut [f64],
    ) {
        check_range(max_range);
        assert!(
            poses.len() == 3 * distance.len(),
            "poses and outputs differ in length"
        );
        self.write_hits(max_threads, distance, cell, normal, |k| {
            let p = &poses[3 * k..3 * k + 3];
            self.cast_dir((p[0], p[1]), unit(p[2]), max_range)
        });
    }

    /// [`RayCaster::cast_into`] in the world frame of `spec` (the grid this caster was made
    /// for): ray `k` from world point `(origins[2k], origins[2k + 1])` [m] at world heading
    /// `angles[k]` [rad], within `max_range_m` [m]. `distance[k]` is the hit's range in metres,
    /// at most `max_range_m`, and `normal` is in the world frame; the cells are the grid's.
    /// Exactly the hits of [`RayCaster::cast_into`] for the poses `spec.world_to_local` of the
    /// origins and the headings less the grid's yaw, with the range taken as `max_range_m /
    /// resolution` cells, the distances multiplied by the resolution and the normals turned
    /// by the yaw (the operations of the API's conversion in Python, in the same order, so the
    /// same numbers to the bit), without building the poses or converting the hits in separate
    /// passes.
    ///
    /// # Errors
    ///
    /// [`crate::error::Error::InvalidArgument`] when `spec` is not this caster's shape, an
    /// origin or heading is not finite, or a pose in the grid's frame is not finite (a point
    /// or heading too large for the grid's origin and resolution); checked before any ray is
    /// cast.
    ///
    /// # Panics
    ///
    /// When the slices' lengths do not match or `max_range_m` is negative or NaN.
    #[allow(clippy::too_many_arguments)]
    pub fn cast_world_into(
        &self,
        spec: &crate::grid::GridSpec,
        origins: &[f64],
        angles: &[f64],
        max_range_m: f64,
        max_threads: usize,
        distance: &mut [f64],
        cell: &mut [i64],
        normal: &mut [f64],
    ) -> crate::error::Result<()> {
        check_range(max_range_m);
        assert!(
            origins.len() == 2 * angles.len() && angles.len() == distance.len(),
            "origins, angles and outputs differ in length"
        );
        if (spec.rows, spec.cols) != (self.rows, self.cols) {
            return Err(crate::error::Error::InvalidArgument(format!(
                "grid of {} x {} cells for a ray caster of {} x {}",
                spec.rows, spec.cols, self.rows, self.cols
            )));
        }
        if !(origins.iter().all(|x| x.is_finite()) && angles.iter().all(|x| x.is_finite())) {
            return Err(crate::error::Error::InvalidArgument(
                "origins and angles must be finite".into(),
            ));
        }
        let (res, yaw) = (spec.resolution_m, spec.origin_yaw_rad);
        let pose = |k: usize| {
            let (u, v) = spec.world_to_local(origins[2 * k], origins[2 * k + 1]);
            (u, v, angles[k] - yaw)
        };
        if let Some((u, v, a)) = (0..angles.len())
            .map(pose)
            .find(|&(u, v, a)| !(u.is_finite() && v.is_finite() && a.is_finite()))
        {
            let shown = if u.is_finite() { v } else { u };
            return Err(crate::error::Error::InvalidArgument(if shown.is_finite() {
                format!("the headings in the grid's frame are not finite ({a})")
            } else {
                format!(
                    "world_to_local: the points in cells of the grid is not finite ({shown}): \
                     the numbers are too large or too small for each other"
                )
            }));
        }
        let max_range = max_range_m / res;
        let (c, s) = (yaw.cos(), yaw.sin());
        self.write_hits(max_threads, distance, cell, normal, |k| {
            let (u, v, a) = pose(k);
            let mut h = self.cast_dir((u, v), unit(a), max_range);
            h.distance = (h.distance * res).min(max_range_m);
            if yaw != 0.0 {
                let (x, y) = h.normal;
                h.normal = (c * x - s * y, s * x + c * y);
            }
            h
        });
        Ok(())
    }

    /// Writes `hit(k)` for every `k < distance.len()` as [`RayCaster::cast_into`] describes, on
    /// up to `max_threads` threads (0: [`default_threads`]) in contiguous chunks when there are at least
    /// 8192 rays a thread.
    fn write_hits(
        &self,
        max_threads: usize,
        distance: &mut [f64],
        cell: &mut [i64],
        normal: &mut [f64],
        hit: impl Fn(usize) -> Hit + Sync,
    ) {
        let n = distance.len();
        assert!(
            cell.len() == 2 * n && normal.len() == 2 * n,
            "poses and outputs differ in length"
        );
        let cols = self.cols;
        let run = |lo: usize, distance: &mut [f64], cell: &mut [i64], normal: &mut [f64]| {
            for (k, d) in distance.iter_mut().enumerate() {
                let h = hit(lo + k);
                *d = h.distance;
                let (r, c) = h
                    .cell
                    .map_or((-1, -1), |i| ((i / cols) as i64, (i % cols) as i64));
                cell[2 * k] = r;
                cell[2 * k + 1] = c;
                normal[2 * k] = h.normal.0;
                normal[2 * k + 1] = h.normal.1;
            }
        };
        let cores = if max_threads == 0 {
            default_threads()
        } else {
            max_threads
        };
        let threads = cores.min(n / RAYS_PER_THREAD).max(1);
        if threads == 1 {
            run(0, distance, cell, normal);
            return;
        }
        let chunk = n.div_ceil(threads);
        std::thread::scope(|s| {
            let parts = distance
                .chunks_mut(chunk)
                .zip(cell.chunks_mut(2 * chunk))
                .zip(normal.chunks_mut(2 * chunk));
            for (t, ((d, c), nm)) in parts.enumerate() {
                let run = &run;
                s.spawn(move || run(t * chunk, d, c, nm));
            }
        });
    }

    /// Casts ray `k` from `origins[k]` at `angles[k]`, as [`cast_many`] without a distance
    /// field (the same hits), spread over up to `max_threads` threads (0: [`default_threads`]) for large
    /// batches; the output is in input order and does not depend on the number of threads.
    ///
    /// # Panics
    ///
    /// When the slices differ in length or `max_range` is negative or NaN.
    pub fn cast_many(
        &self,
        origins: &[(f64, f64)],
        angles: &[f64],
        max_range: f64,
        max_threads: usize,
    ) -> Vec<Hit> {
        check_range(max_range);
        assert_eq!(
            origins.len(),
            angles.len(),
            "origins and angles differ in length"
        );
        par_map_on(origins.len(), RAYS_PER_THREAD, max_threads, |k| {
            self.cast_dir(origins[k], unit(angles[k]), max_range)
        })
    }
}

/// Largest `radius` accepted by [`surface_normal`].
pub const MAX_NORMAL_RADIUS: i64 = 16;

/// Unit normal of the surface at occupied cell `cell`, seen from the side `toward` points to
/// (any non-zero vector; pass the reversed ray direction), estimated from the cells within
/// `radius` (Chebyshev distance) of it. Grid walls are staircases, so the face a ray enters is
/// a poor normal for an oblique wall (a 30-degree wall is made of faces at 0 and 90 degrees).
///
/// Estimate. The *near side* is the free space of the window 4-connected, inside the window, to
/// the free 4-neighbours of `cell` on the `toward` side (so the free space behind a thin wall
/// does not count); the *surface* is the set of occupied window cells 4-adjacent to it, and the
/// *front* the near cells 4-adjacent to the surface. Every line separating the centres of front
/// and surface cells is a continuous wall whose digitisation agrees with the window: the
/// window's preimage, in the sense of L. Dorst and A. W. M. Smeulders, "Discrete Representation
/// of Straight Lines", IEEE TPAMI 6(4) (1984) 450-463. Its normals form an arc, bounded by the
/// perpendiculars of the two extreme directions of the differences `front - surface`; the
/// estimate is the middle of that arc (the bisector of the two extreme differences, found in
/// exact integer arithmetic), the minimax choice: its error is at most half the arc, whatever the
/// true wall. For straight walls drawn by cell centres, a radius of 3 gives errors of 0 at 0 and
/// 45 degrees, at most 2.5 degrees at 20 degrees and 3.7 degrees at 30 and 60 degrees, and at
/// most atan(1/6) = 9.5 degrees at any angle (a window of 7 columns can agree with walls that far
/// apart: a flat run of 7 cells of a wall 9 degrees off an axis, one step of one at 18 degrees);
/// a radius of 5 gives at most 5.4 degrees at any angle; see the tests. Where no line separates them (a concave corner, a wall's end, clutter)
/// the estimate falls back to the direction from the cell to the centroid of the near side,
/// which is the bisector in a right-angled corner.
///
/// The normal points from the surface into the near side, so it faces the viewer. Without a free
/// 4-neighbour on the `toward` side the free 8-neighbours on that side seed the near side, and
/// without those the result is `toward` normalised (`(0, 0)` for a zero `toward`).
///
/// # Panics
///
/// When `occ.len() != rows * cols`, `cell` is outside the grid or not occupied, or `radius` is
/// outside `1..=MAX_NORMAL_RADIUS`.
pub fn surface_normal(
    occ: &[u8],
    rows: usize,
    cols: usize,
    cell: usize,
    toward: (f64, f64),
    radius: i64,
) -> (f64, f64) {
    surface_normal_on_side(occ, rows, cols, cell, viewer_side(toward), radius)
        .unwrap_or_else(|| unit_toward(toward))
}

/// [`surface_normal`]'s fallback: `toward` normalised, `(0, 0)` for a zero or infinite one.
pub(crate) fn unit_toward(toward: (f64, f64)) -> (f64, f64) {
    let len = (toward.0 * toward.0 + toward.1 * toward.1).sqrt();
    if len > 0.0 && len.is_finite() {
        (toward.0 / len, toward.1 / len)
    } else {
        (0.0, 0.0)
    }
}

/// The neighbour offsets of [`surface_normal`]'s seeds: the 4-neighbours, then the diagonals.
const SEED_OFFSETS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Which of the 8 neighbours of a cell lie on the viewer's side of it for the direction
/// `toward`: bit `k` set when `dc toward.0 + dr toward.1 > 0` for the `k`-th of
/// [`SEED_OFFSETS`] `(dr, dc)`. All that [`surface_normal`] takes of `toward` besides its
/// fallback, so a normal depends on the cell and these 8 bits only (a cache key).
pub(crate) fn viewer_side(toward: (f64, f64)) -> u8 {
    let mut side = 0u8;
    for (k, &(dr, dc)) in SEED_OFFSETS.iter().enumerate() {
        if dc as f64 * toward.0 + dr as f64 * toward.1 > 0.0 {
            side |= 1 << k;
        }
    }
    side
}

/// [`surface_normal`] for the neighbours `side` ([`viewer_side`]) on the viewer's side:
/// `None` where it falls back to the direction toward the viewer.
pub(crate) fn surface_normal_on_side(
    occ: &[u8],
    rows: usize,
    cols: usize,
    cell: usize,
    side: u8,
    radius: i64,
) -> Option<(f64, f64)> {
    assert_eq!(
        occ.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    assert!(
        cell < rows * cols,
        "cell {cell} is out of the {rows} x {cols} grid"
    );
    assert!(occ[cell] != 0, "cell {cell} is not occupied");
    assert!(
        (1..=MAX_NORMAL_RADIUS).contains(&radius),
        "radius must be in 1..={MAX_NORMAL_RADIUS}, got {radius}"
    );
    // The window as bit rows: bit `dc + radius` of row `dr + radius` is cell (hr + dr, hc + dc).
    const SIDE: usize = 2 * MAX_NORMAL_RADIUS as usize + 1;
    let w = (2 * radius + 1) as usize;
    let (hr, hc) = ((cell / cols) as i64, (cell % cols) as i64);
    let (mut occupied, mut free) = ([0u64; SIDE], [0u64; SIDE]);
    for k in 0..w {
        let r = hr + k as i64 - radius;
        if r < 0 || r >= rows as i64 {
            continue;
        }
        let line = &occ[r as usize * cols..(r as usize + 1) * cols];
        for j in 0..w {
            let c = hc + j as i64 - radius;
            if c >= 0 && c < cols as i64 {
                if line[c as usize] != 0 {
                    occupied[k] |= 1 << j;
                } else {
                    free[k] |= 1 << j;
                }
            }
        }
    }
    // Seed the near side with the free 4-neighbours on the viewer's side (8-neighbours when
    // there are none), then flood it, 4-connected, within the window.
    let (rc, jc) = (radius as usize, radius as u32);
    let mut near = [0u64; SIDE];
    for seeds in [0..4, 4..8] {
        for k in seeds {
            let (dr, dc) = SEED_OFFSETS[k];
            let (row, j) = ((rc as i64 + dr) as usize, (jc as i64 + dc) as u32);
            if side >> k & 1 == 1 && free[row] >> j & 1 == 1 {
                near[row] |= 1 << j;
            }
        }
        if near.iter().any(|&m| m != 0) {
            break;
        }
    }
    if near.iter().all(|&m| m == 0) {
        return None;
    }
    let around = |m: &[u64; SIDE], k: usize| {
        let mut a = m[k] << 1 | m[k] >> 1;
        if k > 0 {
            a |= m[k - 1];
        }
        if k + 1 < w {
            a |= m[k + 1];
        }
        a
    };
    loop {
        let mut grew = false;
        // Sweeps up and down the rows, so that most shapes fill in one or two rounds.
        for k in (0..w).chain((0..w).rev()) {
            let grown = (near[k] | around(&near, k)) & free[k];
            grew |= grown != near[k];
            near[k] = grown;
        }
        if !grew {
            break;
        }
    }
    let (mut front, mut surface) = ([0u64; SIDE], [0u64; SIDE]);
    for k in 0..w {
        front[k] = near[k] & around(&occupied, k);
        surface[k] = occupied[k] & around(&near, k);
    }
    // Offsets (dc, dr) of the set bits of a window mask.
    fn bits_of(m: &[u64], radius: i64) -> impl Iterator<Item = (i64, i64)> + '_ {
        m.iter().enumerate().flat_map(move |(k, &row)| {
            let mut bits = row;
            std::iter::from_fn(move || {
                (bits != 0).then(|| {
                    let j = bits.trailing_zeros() as i64;
                    bits &= bits - 1;
                    (j - radius, k as i64 - radius)
                })
            })
        })
    }
    let cross = |a: (i64, i64), b: (i64, i64)| a.0 * b.1 - a.1 * b.0;
    let first = bits_of(&front[..w], radius)
        .next()
        .zip(bits_of(&surface[..w], radius).next());
    if let Some((f0, s0)) = first {
        // Extreme directions of the differences front - surface, exactly; correct whenever all
        // differences lie in an open half-plane, which the check below confirms.
        let d0 = (f0.0 - s0.0, f0.1 - s0.1);
        let (mut lo, mut hi) = (d0, d0);
        for f in bits_of(&front[..w], radius) {
            for s in bits_of(&surface[..w], radius) {
                let d = (f.0 - s.0, f.1 - s.1);
                if cross(hi, d) > 0 {
                    hi = d;
                } else if cross(lo, d) < 0 {
                    lo = d;
                }
            }
        }
        let len = |v: (i64, i64)| ((v.0 * v.0 + v.1 * v.1) as f64).sqrt();
        let (lo_len, hi_len) = (len(lo), len(hi));
        let n = (
            lo.0 as f64 / lo_len + hi.0 as f64 / hi_len,
            lo.1 as f64 / lo_len + hi.1 as f64 / hi_len,
        );
        let n_len = (n.0 * n.0 + n.1 * n.1).sqrt();
        let separates = n_len > 1e-9
            && bits_of(&front[..w], radius).all(|f| {
                bits_of(&surface[..w], radius)
                    .all(|s| (f.0 - s.0) as f64 * n.0 + (f.1 - s.1) as f64 * n.1 > 1e-9 * n_len)
            });
        if separates {
            return Some((n.0 / n_len, n.1 / n_len));
        }
    }
    let (sum_c, sum_r) = bits_of(&near[..w], radius).fold((0, 0), |a, c| (a.0 + c.0, a.1 + c.1));
    let len = ((sum_c * sum_c + sum_r * sum_r) as f64).sqrt();
    (len > 0.0).then(|| (sum_c as f64 / len, sum_r as f64 / len))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small linear congruential generator keeps the tests free of dependencies.
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 11
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
        /// Uniform in [0, 1).
        fn unit(&mut self) -> f64 {
            self.next() as f64 / (1u64 << 53) as f64
        }
    }

    /// Draws a picture given top row first (as printed) into a row-major mask with row 0 at the
    /// bottom: '#' occupied, anything else free.
    fn picture(lines: &[&str]) -> (Vec<u8>, usize, usize) {
        let rows = lines.len();
        let cols = lines[0].split_whitespace().count();
        let m = lines
            .iter()
            .rev()
            .flat_map(|l| l.split_whitespace().map(|s| (s == "#") as u8))
            .collect();
        (m, rows, cols)
    }

    /// Reference by another method: the ray against every occupied cell's closed square (the
    /// slab test), the nearest entry within range and before the ray leaves the grid.
    fn slab_reference(
        occ: &[u8],
        rows: usize,
        cols: usize,
        origin: (f64, f64),
        angle: f64,
        max_range: f64,
    ) -> Option<(usize, f64)> {
        let (dx, dy) = unit(angle);
        let interval = |p: f64, d: f64, lo: f64, hi: f64| {
            if d == 0.0 {
                if p >= lo && p <= hi {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (f64::INFINITY, f64::NEG_INFINITY)
                }
            } else {
                let (a, b) = ((lo - p) / d, (hi - p) / d);
                (a.min(b), a.max(b))
            }
        };
        // The ray is inside the grid (half-open) until it leaves it.
        let (gu0, gu1) = interval(origin.0, dx, 0.0, cols as f64);
        let (gv0, gv1) = interval(origin.1, dy, 0.0, rows as f64);
        let t_out = gu1.min(gv1);
        let _ = (gu0, gv0);
        let (c0, r0) = (origin.0.floor(), origin.1.floor());
        if c0 >= 0.0 && r0 >= 0.0 && c0 < cols as f64 && r0 < rows as f64 {
            let own = r0 as usize * cols + c0 as usize;
            if occ[own] != 0 {
                return Some((own, 0.0));
            }
        }
        let mut best: Option<(usize, f64)> = None;
        for (i, &o) in occ.iter().enumerate() {
            if o == 0 {
                continue;
            }
            let (r, c) = ((i / cols) as f64, (i % cols) as f64);
            let (a0, a1) = interval(origin.0, dx, c, c + 1.0);
            let (b0, b1) = interval(origin.1, dy, r, r + 1.0);
            let (t0, t1) = (a0.max(b0).max(0.0), a1.min(b1));
            // Met when entered, or touched at a corner ahead; a square the origin only touches
            // (on its boundary, moving away) is not met.
            let met = t0 < t1 || (t0 == t1 && t0 > 0.0);
            let nearer = match best {
                Some((_, b)) => t0 < b,
                None => true,
            };
            if met && t0 <= t1 && t0 <= max_range && t0 < t_out && nearer {
                best = Some((i, t0));
            }
        }
        best
    }

    /// Reference by brute force: points of the ray every `h` cells, the first in an occupied
    /// cell.
    fn sampled_reference(
        occ: &[u8],
        rows: usize,
        cols: usize,
        origin: (f64, f64),
        angle: f64,
        max_range: f64,
        h: f64,
    ) -> Option<usize> {
        let (dx, dy) = unit(angle);
        let mut t = 0.0;
        while t <= max_range {
            let (u, v) = (origin.0 + t * dx, origin.1 + t * dy);
            if u < 0.0 || v < 0.0 || u >= cols as f64 || v >= rows as f64 {
                return None;
            }
            let i = v as usize * cols + u as usize;
            if occ[i] != 0 {
                return Some(i);
            }
            t += h;
        }
        None
    }

    fn dist_field(occ: &[u8], rows: usize, cols: usize) -> Vec<f64> {
        crate::edt::distance(occ, rows, cols, 1.0).unwrap()
    }

    #[test]
    fn sin_cos_is_within_an_ulp_of_the_library() {
        // Angles of every size a caller passes (headings accumulate turns), and the special
        // points of the reduction.
        let mut rng = Lcg(3);
        let ulp = |a: f64, b: f64| (a - b).abs() / f64::EPSILON.max(b.abs() * f64::EPSILON);
        let specials = [
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
        ];
        let mut worst = 0.0f64;
        for k in 0..200_000 {
            let x = if k < specials.len() {
                specials[k]
            } else {
                let scale = [1.0, 10.0, 1e3, 1e6, 1e9][k % 5];
                (rng.unit() - 0.5) * 2.0 * scale
            };
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max(ulp(s, s0)).max(ulp(c, c0));
        }
        assert!(worst <= 1.0, "{worst} ulp");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert!(sin_cos(f64::NAN).0.is_nan());
    }

    #[test]
    fn hits_by_hand() {
        // Row 1 of a 3 x 6 grid, looking east from the centre of [1, 0]: the wall cell [1, 4]
        // is entered through its west face at u = 4, 3.5 cells away.
        let (occ, rows, cols) = picture(&[
            ". . . . . .", //
            ". . . . # .", //
            ". . . . . .",
        ]);
        let d = dist_field(&occ, rows, cols);
        for hit in [
            cast_exact(&occ, rows, cols, (0.5, 1.5), 0.0, 10.0),
            cast_distance_field(&occ, &d, rows, cols, (0.5, 1.5), 0.0, 10.0),
        ] {
            assert_eq!(hit.cell, Some(cols + 4));
            assert_eq!(hit.distance, 3.5);
            assert_eq!(hit.normal, (-1.0, 0.0));
        }
        // The range is inclusive: 3.5 hits, 3.49 does not (distance max_range, no cell).
        assert_eq!(
            cast_exact(&occ, rows, cols, (0.5, 1.5), 0.0, 3.5).cell,
            Some(cols + 4)
        );
        let miss = cast_exact(&occ, rows, cols, (0.5, 1.5), 0.0, 3.49);
        assert_eq!(miss, Hit::miss(3.49));
        // Looking west along row 1 from [1, 5]: the same cell from its east face, 0.5 away.
        let hit = cast_exact(&occ, rows, cols, (5.5, 1.5), std::f64::consts::PI, 10.0);
        assert_eq!(hit.cell, Some(cols + 4));
        assert!((hit.distance - 0.5).abs() < 1e-12);
        assert_eq!(hit.normal, (1.0, 0.0));
        // Looking up from (4.25, 0.0), the bottom edge of [0, 4]: the south face at v = 1.
        let hit = cast_exact(
            &occ,
            rows,
            cols,
            (4.25, 0.0),
            std::f64::consts::FRAC_PI_2,
            9.0,
        );
        assert_eq!((hit.cell, hit.distance), (Some(cols + 4), 1.0));
        assert_eq!(hit.normal, (0.0, -1.0));
        // Row 0 is empty: the ray leaves the grid after 5.5 cells, which is no hit.
        assert_eq!(
            cast_exact(&occ, rows, cols, (0.5, 0.5), 0.0, 100.0),
            Hit::miss(100.0)
        );
        // An origin in the wall cell hits it at once, normal against the ray.
        let hit = cast_exact(&occ, rows, cols, (4.5, 1.5), 0.0, 10.0);
        assert_eq!((hit.cell, hit.distance), (Some(cols + 4), 0.0));
        assert_eq!(hit.normal, (-1.0, -0.0));
    }

    #[test]
    fn a_ray_through_a_corner_meets_the_cells_beside_it() {
        // From the centre of [0, 0] along the exact diagonal (1, 1) / sqrt 2 (equal components,
        // so the crossings of u = 1 and v = 1 tie at t = sqrt(2) / 2): the ray passes through the
        // corner (1, 1) shared by [0, 1] and [1, 0], which it meets as closed squares.
        let d = 1.0 / SQRT_2;
        let cast = |occ: &[u8]| cast_dir_exact(occ, 3, 3, (0.5, 0.5), (d, d), 10.0);
        // A diagonal wall [0, 1], [1, 0]: blocked at the corner, both at distance sqrt(2) / 2;
        // the ray counts as nearer horizontal (|dx| >= |dy|), so the cell of the column it
        // leaves, [1, 0], comes first, met through (the corner of) its south face.
        let hit = cast(&[0, 1, 0, 1, 0, 0, 0, 0, 0]);
        assert_eq!((hit.cell, hit.normal), (Some(3), (0.0, -1.0)));
        assert!((hit.distance - SQRT_2 / 2.0).abs() < 1e-15);
        // Only [0, 1]: blocked by it, through its west face.
        let hit = cast(&[0, 1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!((hit.cell, hit.normal), (Some(1), (-1.0, 0.0)));
        assert!((hit.distance - SQRT_2 / 2.0).abs() < 1e-15);
        // Only [1, 1]: entered through its corner, diagonal normal.
        let hit = cast(&[0, 0, 0, 0, 1, 0, 0, 0, 0]);
        assert_eq!(hit.cell, Some(4));
        assert!((hit.normal.0 + d).abs() < 1e-15 && (hit.normal.1 + d).abs() < 1e-15);
        // Nothing: it leaves the grid at the far corner (3, 3).
        assert_eq!(cast(&[0; 9]).cell, None);
    }

    #[test]
    fn origins_outside_the_grid_enter_it() {
        // From (-2.5, 1.5) looking east into a 3 x 4 grid whose [1, 2] is occupied: it enters at
        // u = 0 (t = 2.5) and meets [1, 2] at u = 2, 4.5 from the origin.
        let mut occ = vec![0u8; 12];
        occ[4 + 2] = 1;
        let d = dist_field(&occ, 3, 4);
        let hit = cast_exact(&occ, 3, 4, (-2.5, 1.5), 0.0, 10.0);
        assert_eq!((hit.cell, hit.distance), (Some(6), 4.5));
        assert_eq!(
            cast_distance_field(&occ, &d, 3, 4, (-2.5, 1.5), 0.0, 10.0),
            hit
        );
        // Within 4 cells it stops short: no hit.
        assert_eq!(cast_exact(&occ, 3, 4, (-2.5, 1.5), 0.0, 4.0).cell, None);
        // Looking away, or passing above the grid: no hit.
        assert_eq!(cast_exact(&occ, 3, 4, (-2.5, 1.5), 3.0, 10.0).cell, None);
        assert_eq!(cast_exact(&occ, 3, 4, (-2.5, 3.5), 0.0, 10.0).cell, None);
        // The entry cell itself can be the hit: [1, 0] occupied, entered through its west face.
        occ[4] = 1;
        let hit = cast_exact(&occ, 3, 4, (-2.5, 1.5), 0.0, 10.0);
        assert_eq!(
            (hit.cell, hit.distance, hit.normal),
            (Some(4), 2.5, (-1.0, 0.0))
        );
    }

    #[test]
    fn matches_references_on_pseudo_random_grids() {
        let mut rng = Lcg(2024);
        let (mut rays, mut hits, mut corner_clips) = (0usize, 0usize, 0usize);
        for trial in 0..120 {
            let rows = 2 + (trial % 23);
            let cols = 2 + (trial * 7) % 29;
            let density = [0u64, 3, 10, 25, 45][trial % 5];
            let occ: Vec<u8> = (0..rows * cols)
                .map(|_| (rng.below(100) < density) as u8)
                .collect();
            let snapshot = occ.clone();
            let d = dist_field(&occ, rows, cols);
            for k in 0..40 {
                let origin = if k % 10 == 9 {
                    // On a cell boundary, to exercise crossings at t = 0.
                    (rng.below(cols as u64) as f64, rng.unit() * rows as f64)
                } else {
                    (rng.unit() * cols as f64, rng.unit() * rows as f64)
                };
                let angle = rng.unit() * std::f64::consts::TAU;
                let max_range = [3.0, 12.5, 40.0, f64::INFINITY][k % 4];
                let exact = cast_exact(&occ, rows, cols, origin, angle, max_range);
                let field = cast_distance_field(&occ, &d, rows, cols, origin, angle, max_range);
                assert_eq!(
                    field, exact,
                    "trial {trial} ray {k}: distance field differs"
                );
                let slab = slab_reference(&occ, rows, cols, origin, angle, max_range);
                assert_eq!(exact.cell, slab.map(|s| s.0), "trial {trial} ray {k}");
                if let Some((_, t)) = slab {
                    assert!(
                        (exact.distance - t).abs() <= 1e-9 * (1.0 + t),
                        "trial {trial}"
                    );
                    hits += 1;
                }
                // Sampling every 1e-4 cells sees the same first cell unless the ray clips the
                // corner of a cell over less than two samples.
                let sampled =
                    sampled_reference(&occ, rows, cols, origin, angle, max_range.min(60.0), 1e-4);
                if max_range <= 60.0 && sampled != exact.cell {
                    let (i, _) = slab.expect("sampling found a hit the traversal missed");
                    let (r, c) = ((i / cols) as f64, (i % cols) as f64);
                    let (dx, dy) = unit(angle);
                    let span = |p: f64, d: f64, lo: f64| {
                        let (a, b) = ((lo - p) / d, (lo + 1.0 - p) / d);
                        (a.min(b), a.max(b))
                    };
                    let (a0, a1) = span(origin.0, dx, c);
                    let (b0, b1) = span(origin.1, dy, r);
                    let chord = a1.min(b1) - a0.max(b0);
                    assert!(chord < 2e-4, "trial {trial} ray {k}: chord {chord}");
                    corner_clips += 1;
                }
                rays += 1;
            }
            assert_eq!(occ, snapshot, "input modified");
        }
        println!("{rays} rays, {hits} hits, {corner_clips} corner clips below the sampling step");
        assert!(hits > rays / 3);
        assert!(corner_clips * 100 <= rays);
    }

    #[test]
    fn distance_field_is_exact_on_large_sparse_grids() {
        // Long rays over open space, where the distance field takes long steps, near walls and
        // pillars, where it hands over to the exact traversal.
        let mut rng = Lcg(77);
        for trial in 0..6 {
            let (rows, cols) = (150 + 20 * trial, 170 - 10 * trial);
            let mut occ = vec![0u8; rows * cols];
            for _ in 0..30 {
                let (h, w) = (1 + rng.below(6) as usize, 1 + rng.below(6) as usize);
                let r0 = rng.below((rows - h) as u64) as usize;
                let c0 = rng.below((cols - w) as u64) as usize;
                for r in r0..r0 + h {
                    for c in c0..c0 + w {
                        occ[r * cols + c] = 1;
                    }
                }
            }
            let d = dist_field(&occ, rows, cols);
            let (mut same_hit, mut total) = (0, 0);
            for k in 0..500 {
                let origin = (rng.unit() * cols as f64, rng.unit() * rows as f64);
                let angle = rng.unit() * std::f64::consts::TAU;
                let max_range = if k % 2 == 0 { 80.0 } else { f64::INFINITY };
                let exact = cast_exact(&occ, rows, cols, origin, angle, max_range);
                let field = cast_distance_field(&occ, &d, rows, cols, origin, angle, max_range);
                assert_eq!(field, exact, "trial {trial} ray {k}");
                let slab = slab_reference(&occ, rows, cols, origin, angle, max_range);
                same_hit += (slab.map(|s| s.0) == exact.cell) as usize;
                total += 1;
            }
            assert_eq!(same_hit, total, "trial {trial}");
        }
    }

    /// Rays for the caster checks: origins anywhere (inside, outside, on cell boundaries and
    /// block boundaries), angles uniform plus the axes and diagonals, ranges short to infinite.
    fn mixed_ray(rng: &mut Lcg, rows: usize, cols: usize, k: usize) -> ((f64, f64), f64, f64) {
        let origin = match k % 7 {
            0 => (rng.below(cols as u64 + 1) as f64, rng.unit() * rows as f64),
            1 => (
                rng.unit() * cols as f64,
                (rng.below(rows as u64 / 8 + 1) * 8) as f64,
            ),
            2 => (
                (rng.unit() - 0.25) * 2.0 * cols as f64,
                (rng.unit() - 0.25) * 2.0 * rows as f64,
            ),
            _ => (rng.unit() * cols as f64, rng.unit() * rows as f64),
        };
        let angle = if k % 11 == 3 {
            rng.below(8) as f64 * std::f64::consts::FRAC_PI_4
        } else {
            rng.unit() * std::f64::consts::TAU
        };
        let max_range = [3.0, 12.5, 40.0, 100.0, 1000.0, f64::INFINITY][k % 6];
        (origin, angle, max_range)
    }

    #[test]
    fn ray_caster_matches_the_exact_kernel_bit_for_bit_on_random_grids() {
        // Grids from 1 cell to a few blocks, densities from empty to cluttered, sides that are
        // not multiples of the block: every hit, distance and normal identical to cast_exact's.
        let mut rng = Lcg(99);
        let mut hits = 0usize;
        for trial in 0..300 {
            let rows = 1 + (trial * 13) % 71;
            let cols = 1 + (trial * 7) % 83;
            let density = [0u64, 1, 3, 10, 30][trial % 5];
            let occ: Vec<u8> = (0..rows * cols)
                .map(|_| {
                    if rng.below(1000) < density * 10 {
                        1 + rng.below(255) as u8
                    } else {
                        0
                    }
                })
                .collect();
            let caster = RayCaster::new(&occ, rows, cols).unwrap();
            for k in 0..60 {
                let (origin, angle, max_range) = mixed_ray(&mut rng, rows, cols, k);
                let old = cast_exact(&occ, rows, cols, origin, angle, max_range);
                let new = caster.cast(origin, angle, max_range);
                assert_eq!(
                    new, old,
                    "trial {trial} ray {k}: {origin:?} {angle} {max_range}"
                );
                hits += old.cell.is_some() as usize;
            }
        }
        assert!(hits > 3000, "{hits} hits");
    }

    #[test]
    fn ray_caster_matches_the_exact_kernel_on_floor_plans_and_open_space() {
        // Large grids where the coarse path leaps far: rooms with doors, scattered pillars,
        // an empty grid (every ray leaves it or runs out of range).
        let mut rng = Lcg(5);
        let plans: Vec<(Vec<u8>, usize, usize)> = vec![
            (floor_plan(300, 60, 4, 20), 300, 300),
            (floor_plan(257, 37, 1, 9), 257, 257),
            (vec![0u8; 200 * 333], 200, 333),
            {
                let (rows, cols) = (301, 203);
                let mut occ = vec![0u8; rows * cols];
                for _ in 0..60 {
                    let (r, c) = (
                        rng.below(rows as u64) as usize,
                        rng.below(cols as u64) as usize,
                    );
                    occ[r * cols + c] = 1;
                }
                (occ, rows, cols)
            },
        ];
        for (p, (occ, rows, cols)) in plans.iter().enumerate() {
            let caster = RayCaster::new(occ, *rows, *cols).unwrap();
            assert_eq!(caster.shape(), (*rows, *cols));
            let origins: Vec<(f64, f64)> = (0..3000)
                .map(|k| mixed_ray(&mut rng, *rows, *cols, k).0)
                .collect();
            let angles: Vec<f64> = (0..3000).map(|_| rng.unit() * 7.0 - 0.5).collect();
            for max_range in [100.0, f64::INFINITY] {
                let many = caster.cast_many(&origins, &angles, max_range, 0);
                let old = cast_many(occ, None, *rows, *cols, &origins, &angles, max_range);
                assert_eq!(many, old, "plan {p}");
                // The same hits written in place, on one thread and on two.
                let poses: Vec<f64> = origins
                    .iter()
                    .zip(&angles)
                    .flat_map(|(o, &a)| [o.0, o.1, a])
                    .collect();
                for threads in [1, 2] {
                    let n = origins.len();
                    let (mut d, mut c, mut nm) =
                        (vec![0.0; n], vec![0i64; 2 * n], vec![0.0; 2 * n]);
                    caster.cast_into(&poses, max_range, threads, &mut d, &mut c, &mut nm);
                    for (k, h) in old.iter().enumerate() {
                        let rc = h
                            .cell
                            .map_or((-1, -1), |i| ((i / cols) as i64, (i % cols) as i64));
                        assert_eq!(d[k], h.distance);
                        assert_eq!((c[2 * k], c[2 * k + 1]), rc);
                        assert_eq!((nm[2 * k], nm[2 * k + 1]), h.normal);
                    }
                }
            }
        }
    }

    #[test]
    fn world_frame_casts_by_hand() {
        // A 2 x 4 grid of 0.5 m cells at (1, 2) turned by 90 degrees: grid +u is world +y, so a
        // ray from world (0.75, 2.25) (grid (0.5, 0.5), the centre of cell [0, 0]) heading
        // world +y runs along row 0 to the wall at column 3, which it enters at u = 3: 2.5
        // cells, 1.25 m; the face's normal, grid (-1, 0), is world (0, -1).
        let mut occ = vec![0u8; 8];
        occ[3] = 1;
        let caster = RayCaster::new(&occ, 2, 4).unwrap();
        let spec =
            crate::grid::GridSpec::new(0.5, 1.0, 2.0, std::f64::consts::FRAC_PI_2, 2, 4).unwrap();
        let (mut d, mut c, mut n) = ([0.0; 2], [0i64; 4], [0.0; 4]);
        let origins = [0.75, 2.25, 0.75, 2.25];
        let angles = [std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2];
        caster
            .cast_world_into(&spec, &origins, &angles, 5.0, 1, &mut d, &mut c, &mut n)
            .unwrap();
        assert!((d[0] - 1.25).abs() < 1e-12, "{d:?}");
        assert_eq!(&c[..2], &[0, 3]);
        assert!(n[0].abs() < 1e-12 && (n[1] + 1.0).abs() < 1e-12, "{n:?}");
        // Short of the wall: the range, no cell, no normal.
        caster
            .cast_world_into(&spec, &origins, &angles, 1.0, 1, &mut d, &mut c, &mut n)
            .unwrap();
        assert_eq!(
            (d[0], &c[..2], &n[..2]),
            (1.0, &[-1i64, -1][..], &[0.0, 0.0][..])
        );
        // Refused before casting: another grid's shape, a non-finite input, an overflow.
        let other = crate::grid::GridSpec::new(0.5, 1.0, 2.0, 0.0, 4, 2).unwrap();
        let err = |spec: &crate::grid::GridSpec, o: &[f64]| {
            let (mut d, mut c, mut n) = ([0.0; 1], [0i64; 2], [0.0; 2]);
            caster
                .cast_world_into(spec, o, &[0.0], 5.0, 1, &mut d, &mut c, &mut n)
                .unwrap_err()
                .to_string()
        };
        assert!(err(&other, &[0.0, 0.0]).contains("4 x 2"));
        assert!(err(&spec, &[f64::NAN, 0.0]).contains("must be finite"));
        let tiny = crate::grid::GridSpec::new(1e-300, 0.0, 0.0, 0.0, 2, 4).unwrap();
        assert!(err(&tiny, &[1e300, 0.0]).contains("world_to_local"));
    }

    #[test]
    fn ray_caster_by_hand() {
        // 16 x 16, one occupied cell at row 11, col 13 (block (1, 1)); blocks (0, 0), (0, 1) and
        // (1, 0) are empty. A ray from (0.5, 11.5) along +u leaps block column 0 and enters
        // the cell's west face at u = 13: distance 12.5, normal (-1, 0).
        let mut occ = vec![0u8; 256];
        occ[11 * 16 + 13] = 1;
        let caster = RayCaster::new(&occ, 16, 16).unwrap();
        let hit = caster.cast((0.5, 11.5), 0.0, 100.0);
        assert_eq!(hit.cell, Some(11 * 16 + 13));
        assert_eq!(hit.distance, 12.5);
        assert_eq!(hit.normal, (-1.0, 0.0));
        // Along +v from (13.5, 0.5): enters the south face at v = 11, distance 10.5.
        let up = caster.cast((13.5, 0.5), std::f64::consts::FRAC_PI_2, 100.0);
        assert_eq!((up.cell, up.distance), (Some(11 * 16 + 13), 10.5));
        // Short of it: a miss at the range; along row 5: leaves the grid, a miss.
        assert_eq!(caster.cast((0.5, 11.5), 0.0, 12.0), Hit::miss(12.0));
        assert_eq!(caster.cast((0.5, 5.5), 0.0, 100.0), Hit::miss(100.0));
        // Along the bottom edge of the grid (v = 0 exactly, angle 0): the old fast path looked
        // at row -1 there and panicked; the ray runs along row 0 and leaves the grid.
        assert_eq!(
            cast_exact(&occ, 16, 16, (11.0, 0.0), 0.0, 3.0),
            Hit::miss(3.0)
        );
        assert_eq!(caster.cast((11.0, 0.0), 0.0, 3.0), Hit::miss(3.0));
        assert_eq!(caster.cast((0.5, 0.0), 0.0, 100.0), Hit::miss(100.0));
        // At angle pi the direction's minor component is 1.2e-16, not 0: the tolerance behind
        // the ray reached row -1 (a panic too); it now stops at the grid's edge. The ray runs
        // along row 0 to the west edge.
        let west = std::f64::consts::PI;
        assert_eq!(
            cast_exact(&occ, 16, 16, (12.5, 0.0), west, 3.0),
            Hit::miss(3.0)
        );
        assert_eq!(caster.cast((12.5, 0.0), west, 30.0), Hit::miss(30.0));
        assert_eq!(
            caster.cast((3.5, 16.0 - 1e-12), -1e-17, 30.0),
            Hit::miss(30.0)
        );
        // A size that does not match is an error, not a panic.
        assert!(RayCaster::new(&occ, 16, 15).is_err());
    }

    #[test]
    fn cast_many_keeps_order_and_agrees_with_single_casts() {
        let mut rng = Lcg(5);
        let (rows, cols) = (60, 80);
        let occ: Vec<u8> = (0..rows * cols)
            .map(|_| (rng.below(100) < 4) as u8)
            .collect();
        let d = dist_field(&occ, rows, cols);
        // More rays than one thread takes, so that the batch is split when there are cores.
        let n = 3 * RAYS_PER_THREAD + 17;
        let origins: Vec<(f64, f64)> = (0..n)
            .map(|_| (rng.unit() * cols as f64, rng.unit() * rows as f64))
            .collect();
        let angles: Vec<f64> = (0..n).map(|_| rng.unit() * 7.0 - 0.5).collect();
        let with_field = cast_many(&occ, Some(&d), rows, cols, &origins, &angles, 50.0);
        let without = cast_many(&occ, None, rows, cols, &origins, &angles, 50.0);
        assert_eq!(with_field, without);
        for i in (0..n).step_by(97) {
            assert_eq!(
                without[i],
                cast_exact(&occ, rows, cols, origins[i], angles[i], 50.0)
            );
        }
        assert!(cast_many(&occ, None, rows, cols, &[], &[], 1.0).is_empty());
    }

    /// Occupied cells of a straight wall at `deg` degrees through `(u, v)`, four cells thick,
    /// drawn by cell centres as the rasteriser does: the wall's free side is the side its normal
    /// `(-sin, cos)` points to.
    fn oblique_wall(rows: usize, cols: usize, deg: f64, through: (f64, f64)) -> Vec<u8> {
        let (s, c) = deg.to_radians().sin_cos();
        (0..rows * cols)
            .map(|i| {
                let (u, v) = ((i % cols) as f64 + 0.5, (i / cols) as f64 + 0.5);
                let h = -s * (u - through.0) + c * (v - through.1);
                (h < 0.0 && h > -4.0) as u8
            })
            .collect()
    }

    #[test]
    fn normals_of_digitised_walls_are_within_five_degrees() {
        // Walls at 0, 20, 30, 45 and 60 degrees, shifted by fractions of a cell so that every
        // phase of their staircases occurs; every surface cell near the middle that a ray from
        // the free side can enter (a free 4-neighbour on that side) is estimated with radius 3.
        let (rows, cols) = (41, 41);
        let mut rng = Lcg(9);
        for deg in [0.0f64, 20.0, 30.0, 45.0, 60.0] {
            let truth = (-deg.to_radians().sin(), deg.to_radians().cos());
            let mut worst = 0.0f64;
            let mut count = 0;
            for _ in 0..40 {
                let through = (20.0 + rng.unit(), 20.0 + rng.unit());
                let occ = oblique_wall(rows, cols, deg, through);
                for r in 14..27 {
                    for c in 14..27 {
                        let i = r * cols + c;
                        let open =
                            [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
                                .iter()
                                .any(|&(a, b)| {
                                    let j = ((r as i64 + a) * cols as i64 + c as i64 + b) as usize;
                                    occ[j] == 0 && b as f64 * truth.0 + a as f64 * truth.1 > 0.0
                                });
                        if occ[i] == 0 || !open {
                            continue;
                        }
                        let n = surface_normal(&occ, rows, cols, i, truth, 3);
                        let err = (n.0 * truth.0 + n.1 * truth.1).clamp(-1.0, 1.0).acos();
                        worst = worst.max(err.to_degrees());
                        count += 1;
                    }
                }
            }
            println!("wall at {deg} degrees: {count} cells, worst error {worst:.2} degrees");
            assert!(count > 100);
            assert!(worst <= 5.0, "wall at {deg} degrees: error {worst} degrees");
            if deg == 0.0 || deg == 45.0 {
                assert!(worst < 1e-6, "symmetric staircase, error {worst}");
            }
        }
        // Every whole degree. With radius 3 a window of 7 columns can agree with walls up to
        // atan(1/6) = 9.46 degrees apart (a flat run of 7 cells, at 9 degrees from an axis; one
        // of two steps, at 18); radius 5 narrows that to about 5 degrees.
        let (mut worst3, mut worst5) = (0.0f64, 0.0f64);
        for deg in (0..=90).map(f64::from) {
            let truth = (-deg.to_radians().sin(), deg.to_radians().cos());
            for _ in 0..8 {
                let through = (20.0 + rng.unit(), 20.0 + rng.unit());
                let occ = oblique_wall(rows, cols, deg, through);
                for r in 17..24 {
                    for c in 17..24 {
                        let i = r * cols + c;
                        let open =
                            [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
                                .iter()
                                .any(|&(a, b)| {
                                    let j = ((r as i64 + a) * cols as i64 + c as i64 + b) as usize;
                                    occ[j] == 0 && b as f64 * truth.0 + a as f64 * truth.1 > 0.0
                                });
                        if occ[i] == 0 || !open {
                            continue;
                        }
                        let error = |radius| {
                            let n = surface_normal(&occ, rows, cols, i, truth, radius);
                            let cos = (n.0 * truth.0 + n.1 * truth.1).clamp(-1.0, 1.0);
                            cos.acos().to_degrees()
                        };
                        worst3 = worst3.max(error(3));
                        worst5 = worst5.max(error(5));
                    }
                }
            }
        }
        println!(
            "walls at 0..=90 degrees: worst error {worst3:.2} (radius 3), {worst5:.2} (radius 5)"
        );
        assert!(
            worst3 <= (1.0f64 / 6.0).atan().to_degrees() + 1e-9,
            "{worst3}"
        );
        assert!(worst5 <= 5.5, "{worst5}");
    }

    #[test]
    fn normals_by_hand() {
        // A horizontal wall seen from above: (0, 1) exactly, whatever the viewer's direction on
        // that side; the free space behind a thin wall does not count.
        let (occ, rows, cols) = picture(&[
            ". . . . . . . . .", //
            ". . . . . . . . .", //
            ". . . . . . . . .", //
            ". . . . . . . . .", //
            "# # # # # # # # #", //
            ". . . . . . . . .", //
            ". . . . . . . . .", //
        ]);
        let cell = 2 * cols + 4;
        assert_eq!(
            surface_normal(&occ, rows, cols, cell, (0.3, 1.0), 3),
            (0.0, 1.0)
        );
        assert_eq!(
            surface_normal(&occ, rows, cols, cell, (-2.0, 0.1), 2),
            (0.0, 1.0)
        );
        // From below, the other face.
        assert_eq!(
            surface_normal(&occ, rows, cols, cell, (0.0, -1.0), 3),
            (0.0, -1.0)
        );
        // A concave right-angled corner: no line separates the L of wall cells from the free
        // quadrant, so the normal is the direction to the near side's centroid, the bisector.
        let (occ, rows, cols) = picture(&[
            "# . . . . . .", //
            "# . . . . . .", //
            "# . . . . . .", //
            "# . . . . . .", //
            "# # # # # # #",
        ]);
        let n = surface_normal(&occ, rows, cols, 0, (1.0, 1.0), 3);
        assert!((n.0 - n.1).abs() < 1e-12 && (n.0 - 1.0 / SQRT_2).abs() < 1e-12);
        // No free neighbour on the viewer's side: the viewer's direction itself.
        assert_eq!(surface_normal(&[1; 9], 3, 3, 4, (0.0, 2.0), 1), (0.0, 1.0));
    }

    /// A floor plan of square rooms with walls `wall` cells thick and a door in each wall.
    fn floor_plan(side: usize, room: usize, wall: usize, door: usize) -> Vec<u8> {
        let mut occ = vec![0u8; side * side];
        for r in 0..side {
            for c in 0..side {
                let (rr, cc) = (r % room, c % room);
                let mid = (room - door) / 2..(room + door) / 2;
                let w = (rr < wall && !mid.contains(&cc)) || (cc < wall && !mid.contains(&rr));
                let border = r < wall || c < wall || r >= side - wall || c >= side - wall;
                occ[r * side + c] = (w || border) as u8;
            }
        }
        occ
    }

    /// Timing, not a test of speed (those live in benchmarks/): run with
    /// `cargo test --release -p mapbench-core -- --ignored --nocapture raycast_timing`.
    #[test]
    #[ignore]
    fn raycast_timing() {
        for side in [1200usize, 4096] {
            // Rooms of 3 m (60 cells at 0.05 m) with 4-cell walls and 1 m doors.
            let occ = floor_plan(side, 60, 4, 20);
            let t = std::time::Instant::now();
            let d = dist_field(&occ, side, side);
            let edt_secs = t.elapsed().as_secs_f64();
            // Rays drawn on the fly (arrays of them would compete with the map for the caches):
            // origins uniform in free space, angles uniform, 5 m at 0.05 m.
            let range = 100.0;
            let n = 4_000_000;
            let occ_ref = &occ;
            let rays = |seed: u64| {
                let mut rng = Lcg(seed);
                std::iter::repeat_with(move || loop {
                    let (u, v) = (rng.unit() * side as f64, rng.unit() * side as f64);
                    let a = rng.unit() * std::f64::consts::TAU;
                    if occ_ref[v as usize * side + u as usize] == 0 {
                        break ((u, v), a);
                    }
                })
                .take(n)
            };
            let t = std::time::Instant::now();
            let mut rng_secs = 0.0;
            for (o, a) in rays(1) {
                rng_secs += o.0 + a;
            }
            let draw_secs = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let mut sum_exact = 0.0;
            for (o, a) in rays(1) {
                sum_exact += cast_exact(&occ, side, side, o, a, range).distance;
            }
            let exact_secs = t.elapsed().as_secs_f64() - draw_secs;
            let t = std::time::Instant::now();
            let mut sum_field = 0.0;
            for (o, a) in rays(1) {
                sum_field += cast_distance_field(&occ, &d, side, side, o, a, range).distance;
            }
            let field_secs = t.elapsed().as_secs_f64() - draw_secs;
            assert_eq!(sum_exact, sum_field);
            let caster = RayCaster::new(&occ, side, side).unwrap();
            let t = std::time::Instant::now();
            let mut sum_caster = 0.0;
            for (o, a) in rays(1) {
                sum_caster += caster.cast(o, a, range).distance;
            }
            let caster_secs = t.elapsed().as_secs_f64() - draw_secs;
            assert_eq!(sum_exact, sum_caster);
            println!(
                "{side} x {side}: RayCaster {:.1} M rays/s (single thread)",
                n as f64 / caster_secs / 1e6
            );
            let (origins, angles): (Vec<_>, Vec<_>) = rays(1).take(n / 4).unzip();
            let t = std::time::Instant::now();
            let many = cast_many(&occ, Some(&d), side, side, &origins, &angles, range);
            let many_secs = t.elapsed().as_secs_f64();
            assert_eq!(many.len(), n / 4);
            println!(
                "{side} x {side} floor plan, rays of {range} cells (mean distance {:.1}): \
                 cast_exact {:.1} M rays/s, cast_distance_field {:.1} M rays/s (single \
                 thread); cast_many {:.1} M rays/s on {} threads; EDT {:.2} s ({rng_secs:.0})",
                sum_exact / n as f64,
                n as f64 / exact_secs / 1e6,
                n as f64 / field_secs / 1e6,
                (n / 4) as f64 / many_secs / 1e6,
                std::thread::available_parallelism().map_or(1, |c| c.get()),
                edt_secs
            );
        }
    }
}
