//! Tabulated model terms for the fast kernels: cubic Hermite interpolation of smooth
//! one-dimensional functions on a uniform grid.
//!
//! A [`Hermite`] table holds a function's values `y_k` and derivatives `m_k` at `x_k = lo + k
//! step` and evaluates the cubic that matches both at the ends of the interval holding `x`:
//! with `s = (x - x_k) / step`, `y = h00(s) y_k + h10(s) step m_k + h01(s) y_{k+1} + h11(s) step
//! m_{k+1}`, where `h00 = 2s^3 - 3s^2 + 1`, `h10 = s^3 - 2s^2 + s`, `h01 = -2s^3 + 3s^2` and
//! `h11 = s^3 - s^2`. Its error is at most `step^4 / 384 max |f''''|` for a function with exact
//! derivatives (de Boor, "A Practical Guide to Splines", 1978, ch. IV); the tests measure each
//! table's error against its function.
//!
//! [`MatthiesTables`] are the terms of Matthies and Elfes's Gaussian model
//! ([`super::models::matthies_elfes`]) for the fast kernel, see there.

use super::models::{logit, normal_cdf};
use super::Params;

/// A cubic Hermite table of a function on `[lo, hi]`.
#[derive(Debug, Clone)]
pub struct Hermite {
    lo: f64,
    inv_step: f64,
    /// `(y_k, step m_k)` per node.
    nodes: Vec<(f64, f64)>,
}

impl Hermite {
    /// The table of `f` (with derivative `df`) on `[lo, hi]` at `n` intervals.
    pub fn new(
        f: impl Fn(f64) -> f64,
        df: impl Fn(f64) -> f64,
        lo: f64,
        hi: f64,
        n: usize,
    ) -> Self {
        assert!(n >= 1, "a Hermite table needs at least one interval");
        let step = (hi - lo) / n as f64;
        let nodes = (0..=n)
            .map(|k| {
                let x = if k == n { hi } else { lo + k as f64 * step };
                (f(x), step * df(x))
            })
            .collect();
        Hermite {
            lo,
            inv_step: 1.0 / step,
            nodes,
        }
    }

    /// The table of `f` on `[lo, hi]` at `n` intervals with its derivative by differences at
    /// `h`, `f` evaluated strictly inside `[lo, hi]` at the ends (where it may jump or have a
    /// kink): inside, the value and the central difference; at an end, the value and slope of
    /// the quadratic through `f` at 1, 2 and 3 steps `h` inward (`3 f1 - 3 f2 + f3` and `(-2.5 f1
    /// + 4 f2 - 1.5 f3) / h` at `lo`, mirrored at `hi`).
    pub fn by_differences(f: impl Fn(f64) -> f64, lo: f64, hi: f64, n: usize, h: f64) -> Self {
        assert!(n >= 1, "a Hermite table needs at least one interval");
        let step = (hi - lo) / n as f64;
        let nodes = (0..=n)
            .map(|k| {
                let (x, inward) = match k {
                    0 => (lo, h),
                    k if k == n => (hi, -h),
                    _ => (lo + k as f64 * step, 0.0),
                };
                let (y, slope) = if inward == 0.0 {
                    (f(x), (f(x + h) - f(x - h)) / (2.0 * h))
                } else {
                    let (f1, f2, f3) = (f(x + inward), f(x + 2.0 * inward), f(x + 3.0 * inward));
                    (
                        3.0 * f1 - 3.0 * f2 + f3,
                        (-2.5 * f1 + 4.0 * f2 - 1.5 * f3) / inward,
                    )
                };
                (y, step * slope)
            })
            .collect();
        Hermite {
            lo,
            inv_step: 1.0 / step,
            nodes,
        }
    }

    /// The interpolated value at `x`, which must lie in `[lo, hi]` (a value outside is taken
    /// at the nearer end's interval, extrapolating).
    #[inline(always)]
    pub fn at(&self, x: f64) -> f64 {
        let (k, t) = self.locate(x);
        cubic(t, self.nodes[k], self.nodes[k + 1])
    }

    /// [`Hermite::at`], the same expressions, with the node reads unchecked so that a loop of
    /// them compiles to vector gathers (the index is clamped to the table as in `at`).
    #[inline(always)]
    pub fn at_gathered(&self, x: f64) -> f64 {
        let (k, t) = self.locate(x);
        // SAFETY: a table has at least two nodes (one interval: asserted in the constructors),
        // so `k <= len - 2` and `k + 1 <= len - 1` index it.
        let (a, b) = unsafe {
            (
                *self.nodes.get_unchecked(k),
                *self.nodes.get_unchecked(k + 1),
            )
        };
        cubic(t, a, b)
    }

    /// The interval `k` holding `x` (the end intervals beyond the table) and `x`'s position `t`
    /// in it, in steps.
    #[inline(always)]
    fn locate(&self, x: f64) -> (usize, f64) {
        let s = (x - self.lo) * self.inv_step;
        let last = self.nodes.len() - 2;
        let k = (s.max(0.0) as usize).min(last);
        (k, s - k as f64)
    }
}

/// The cubic of the nodes `(y0, step m0)` and `(y1, step m1)` at `t` in `[0, 1]` (see the module
/// documentation).
#[inline(always)]
fn cubic(t: f64, (y0, m0): (f64, f64), (y1, m1): (f64, f64)) -> f64 {
    let t2 = t * t;
    let t3 = t2 * t;
    let h01 = 3.0 * t2 - 2.0 * t3;
    y0 + h01 * (y1 - y0) + (t3 - 2.0 * t2 + t) * m0 + (t3 - t2) * m1
}

/// Hermite tables of a function that is smooth between breaks: piece `k` covers `[breaks[k -
/// 1], breaks[k]]`.
#[derive(Debug, Clone)]
pub struct Pieces {
    breaks: Vec<f64>,
    pieces: Vec<Hermite>,
}

impl Pieces {
    /// Tables of `f` on `[lo, hi]` cut at `cuts` (increasing, inside), each piece at `per`
    /// intervals per unit of `x` (at least 4), derivatives by differences at `h`.
    pub fn new(f: impl Fn(f64) -> f64, lo: f64, cuts: &[f64], hi: f64, per: f64, h: f64) -> Self {
        let mut ends = vec![lo];
        ends.extend(cuts.iter().copied().filter(|&c| c > lo && c < hi));
        ends.push(hi);
        let pieces = ends
            .windows(2)
            .map(|w| {
                let n = (((w[1] - w[0]) * per).ceil() as usize).max(4);
                Hermite::by_differences(&f, w[0], w[1], n, h)
            })
            .collect();
        Pieces {
            breaks: ends[1..ends.len() - 1].to_vec(),
            pieces,
        }
    }

    /// The interpolated value at `x`.
    #[inline(always)]
    pub fn at(&self, x: f64) -> f64 {
        let k = self.breaks.iter().take_while(|&&b| x > b).count();
        self.pieces[k].at(x)
    }
}

/// Intervals per `sigma_range` of the range tables, and over `[0, half^2]` of the angle tables.
const PER_SIGMA: f64 = 256.0;
const ANGLE_STEPS: usize = 4096;

/// The terms of the Gaussian model of [`super::models::matthies_elfes`] that the fast kernel
/// reads from tables instead of evaluating `erf`, `exp` and `ln` per cell.
///
/// With `x = d - R` the model's range profile `p_conv` depends on `x` alone (for an echo; a
/// no-echo reading has `R = max_range`), and its angular factor `exp(-a^2 / (2 sigma_a^2))`
/// on `u = a^2` alone:
///
/// - in front of the band (`x <= band_offset - 9 sigma_r` for an echo, `x <= -9 sigma_r`
///   without one) `p_conv` is exactly 0 (its `Phi` terms have saturated, see
///   [`super::models::normal_cdf`]) and the increment is the function of `u` alone `front(u) =
///   logit(max(p_min, (1 - exp(-u / (2 sigma_a^2))) / 2))`: exactly `logit(p_min)` up to `u_c`,
///   where the clamp lets go, a table beyond;
/// - elsewhere `p_conv(x)` and the angular factor come from tables and the increment is
///   `logit(clamp(0.5 + (p_conv - 0.5) ang, p_min, p_max))` as in the model.
///
/// The tables interpolate the model's own `p_conv` (with `Phi` by Abramowitz and Stegun's
/// `erf`, absolute error 1.5e-7), with its slope by central differences; the error this adds
/// is measured by the test `matthies_tables_are_the_model` (the bound it asserts is in the
/// test, several orders below the `erf` approximation's own error).
#[derive(Debug, Clone)]
pub struct MatthiesTables {
    /// `x` at and below which `p_conv` is exactly 0: echo, no echo.
    pub front_echo: f64,
    pub front_none: f64,
    /// `p_conv(x)` for an echo, on `[front_echo, band_offset + thickness + 3 sigma_r]`.
    pub conv_echo: Pieces,
    /// `p_conv(x)` without an echo, on `[front_none, 0]`.
    pub conv_none: Pieces,
    /// The angular factor on `u in [0, half^2]`.
    pub ang: Hermite,
    /// `u_c`: up to it the front's increment is `logit(p_min)`.
    pub clamp_u: f64,
    /// The front's increment on `[u_c, half^2]` (empty when `u_c >= half^2`).
    pub front: Option<Hermite>,
}

impl MatthiesTables {
    /// The tables for the resolved parameters `p` of `matthies-elfes`.
    pub fn new(p: &Params) -> MatthiesTables {
        let s = p.sigma_range;
        let (b0, t) = (p.band_offset, p.thickness);
        // Echo: p_conv(x) = Phi(b) - Phi(a') + 0.5 (1 - Phi(b)), a' = (b0 - x) / s, b = (b0 + t
        // - x) / s; d/dx = (phi(a') - 0.5 phi(b)) / s.
        let conv_echo = move |x: f64| {
            let lo = normal_cdf((b0 - x) / s);
            let hi = normal_cdf((b0 + t - x) / s);
            hi - lo + 0.5 * (1.0 - hi)
        };
        let front_echo = b0 - 9.0 * s;
        let end_echo = b0 + t + 3.0 * s;
        // No echo: p_conv(x) = 0.5 (1 - Phi(-x / s)).
        let conv_none = move |x: f64| 0.5 * (1.0 - normal_cdf(-x / s));
        let front_none = -9.0 * s;
        // The model's erf (Abramowitz and Stegun's) has a kink at 0, so p_conv has kinks where
        // an argument of Phi is 0 (x = band_offset and band_offset + thickness for an echo,
        // x = 0 without one): the tables break there. Slopes by differences at 1e-5 sigma_r
        // (truncation and rounding both near 1e-11).
        let (per, h) = (PER_SIGMA / s, 1e-5 * s);
        let sa2 = 2.0 * p.sigma_angle * p.sigma_angle;
        let half2 = (p.beam_width / 2.0) * (p.beam_width / 2.0);
        let ang = Hermite::new(
            move |u| (-u / sa2).exp(),
            move |u| -(-u / sa2).exp() / sa2,
            0.0,
            half2,
            ANGLE_STEPS,
        );
        // The front: q(u) = (1 - E(u)) / 2 reaches p_min at E = 1 - 2 p_min.
        let clamp_u = if p.p_min >= 0.5 {
            f64::INFINITY
        } else {
            -sa2 * (1.0 - 2.0 * p.p_min).ln()
        };
        let front = (clamp_u < half2).then(|| {
            let q = move |u: f64| 0.5 * (1.0 - (-u / sa2).exp());
            let dq = move |u: f64| 0.5 * (-u / sa2).exp() / sa2;
            Hermite::new(
                move |u| logit(q(u)),
                move |u| dq(u) / (q(u) * (1.0 - q(u))),
                clamp_u,
                half2,
                ANGLE_STEPS,
            )
        });
        MatthiesTables {
            front_echo,
            front_none,
            conv_echo: Pieces::new(conv_echo, front_echo, &[b0, b0 + t], end_echo, per, h),
            conv_none: Pieces::new(conv_none, front_none, &[], 0.0, per, h),
            ang,
            clamp_u,
            front,
        }
    }

    /// The log-odds increment `logit(p)` of the model at `(d, a)` for a reading `r`, from the
    /// tables; `logit_lo`, `logit_hi` are `logit(p_min)`, `logit(p_max)`. The caller has the
    /// cell in the cone and at or beyond `min_range`.
    #[inline(always)]
    pub fn increment(
        &self,
        d: f64,
        a: f64,
        r: f64,
        echo: bool,
        p: &Params,
        ends: (f64, f64),
    ) -> f64 {
        let x = d - r;
        let u = a * a;
        let (front, conv) = if echo {
            (self.front_echo, &self.conv_echo)
        } else {
            (self.front_none, &self.conv_none)
        };
        if x <= front {
            return match &self.front {
                Some(table) if u > self.clamp_u => table.at(u),
                _ => ends.0,
            };
        }
        let pm = (0.5 + (conv.at(x) - 0.5) * self.ang.at(u)).clamp(p.p_min, p.p_max);
        logit_clamped(pm, p, ends)
    }
}

/// `logit(pm)` for a model value `pm` in `[p_min, p_max]`, the ends' `ends = (logit(p_min),
/// logit(p_max))` worked out once.
#[inline(always)]
pub fn logit_clamped(pm: f64, p: &Params, ends: (f64, f64)) -> f64 {
    if pm == p.p_min {
        ends.0
    } else if pm == p.p_max {
        ends.1
    } else {
        logit(pm)
    }
}
