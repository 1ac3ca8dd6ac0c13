//! Sensor models: pure functions of one cell and one reading.
//!
//! Arguments, in the units of [`crate::mapping`]: `d` is the distance from the sensor to the
//! cell centre [cells], `a` the signed angle of the cell centre off the beam axis [rad], `r` the
//! range reading [cells], and `p` the resolved [`Params`]. A cell outside the cone
//! (`|a| > beam_width / 2`) gets no evidence from any model.

use super::Params;
use std::f64::consts::PI;

/// `erf(x)` by M. Abramowitz and I. A. Stegun, "Handbook of Mathematical Functions" (1964),
/// formula 7.1.26: `1 - (a1 t + a2 t^2 + a3 t^3 + a4 t^4 + a5 t^5) exp(-x^2)`, `t = 1 / (1 +
/// 0.3275911 x)`, extended to `x < 0` by oddness; absolute error at most 1.5e-7.
pub fn erf(x: f64) -> f64 {
    let s = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * s);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let y = 1.0 - poly * (-s * s).exp();
    if x < 0.0 {
        -y
    } else {
        y
    }
}

/// The standard normal distribution function `Phi(x) = (1 + erf(x / sqrt 2)) / 2`.
///
/// From `|x| >= 9` on the formula rounds to exactly 1 or 0 (its `exp(-x^2 / 2)` term is below
/// 1e-17), so those values are returned without evaluating it (a test checks the formula).
pub fn normal_cdf(x: f64) -> f64 {
    if x >= CDF_SATURATES {
        1.0
    } else if x <= -CDF_SATURATES {
        0.0
    } else {
        0.5 * (1.0 + erf(x / std::f64::consts::SQRT_2))
    }
}

/// Where [`normal_cdf`]'s formula has reached exactly 0 or 1.
pub(crate) const CDF_SATURATES: f64 = 9.0;

/// Where `exp(-x^2 / 2)` underflows to exactly 0 (`exp(-760.5)`; the smallest subnormal is
/// about `exp(-744.4)`).
const GAUSS_UNDERFLOWS: f64 = 39.0;

/// `ln(p / (1 - p))`.
pub fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// `1 / (1 + exp(-l))`.
pub fn logistic(l: f64) -> f64 {
    1.0 / (1.0 + (-l).exp())
}

fn in_cone(a: f64, p: &Params) -> bool {
    a.abs() <= p.beam_width / 2.0
}

/// Angular factor of Moravec and Elfes, `1 - (2a / w)^2` (0 outside the cone).
fn me_angular(a: f64, p: &Params) -> f64 {
    if in_cone(a, p) {
        let x = 2.0 * a / p.beam_width;
        1.0 - x * x
    } else {
        0.0
    }
}

/// Empty-probability profile of H. P. Moravec and A. Elfes, "High Resolution Maps from Wide
/// Angle Sonar", ICRA 1985:
/// `pE = (1 - ((d - Rmin) / (R - eps - Rmin))^2) (1 - (2a / w)^2)` for `Rmin <= d <= R - eps`
/// and `|a| <= w / 2`, 0 elsewhere (`w = beam_width`, `eps = range_error`, `Rmin =
/// min_range`). No cell is empty when `R - eps <= Rmin`.
pub fn moravec_elfes_empty(d: f64, a: f64, r: f64, p: &Params) -> f64 {
    let end = r - p.range_error;
    if d < p.min_range || d > end || end <= p.min_range {
        return 0.0;
    }
    let x = (d - p.min_range) / (end - p.min_range);
    (1.0 - x * x) * me_angular(a, p)
}

/// Occupied-probability profile of Moravec and Elfes 1985 (before normalisation over the beam
/// front): `pO = (1 - ((d - R) / eps)^2) (1 - (2a / w)^2)` for `|d - R| <= eps` and `|a| <= w /
/// 2`, 0 elsewhere.
pub fn moravec_elfes_occupied(d: f64, a: f64, r: f64, p: &Params) -> f64 {
    if (d - r).abs() > p.range_error || d < p.min_range {
        return 0.0;
    }
    let x = (d - r) / p.range_error;
    (1.0 - x * x) * me_angular(a, p)
}

/// The Gaussian inverse sonar model after L. Matthies and A. Elfes, "Integration of Sonar and
/// Stereo Range Data Using a Grid-Based Representation", ICRA 1988, as a probability of
/// occupancy in `[p_min, p_max]`.
///
/// The ideal profile is 0 before the reading, 1 on the surface and 0.5 beyond. To give the
/// surface mass under a convolution it is a band of width `t = thickness` starting at
/// `R_0 = R + band_offset` (reconstruction: the paper's ideal profile is 1 in the cell holding
/// the return): `ideal(x) = 0` for `x < R_0`, 1 for `R_0 <= x < R_0 + t`, 0.5 beyond. The default
/// `band_offset = 0` starts it at the surface and reaches behind it; `-t/2` centres it on `R`
/// (this model's form before), which puts half the surface in front of the surface: the cell in
/// front of a wall got `p = 0.66` from every echo, which thickened every wall toward the robot
/// by a cell or two and closed the corners of rooms even with a perfect narrow sensor.
/// Convolved along the range with `N(0, sigma_r^2)` (`sigma_r = sigma_range`), with `Phi` the
/// normal distribution function:
///
/// `p_conv(d) = Phi(b) - Phi(a') + 0.5 (1 - Phi(b))`, `a' = (R_0 - d) / sigma_r`,
/// `b = (R_0 + t - d) / sigma_r`.
///
/// A no-echo reading (`echo == false`, `R` = max range) has no band: `p_conv(d) = 0.5 (1 -
/// Phi((R - d) / sigma_r))`. The angular Gaussian blends it toward 0.5 off the axis, and the
/// result is clamped:
///
/// `p = clamp(0.5 + (p_conv(d) - 0.5) exp(-a^2 / (2 sigma_a^2)), p_min, p_max)` for `|a| <= w /
/// 2` and `d >= min_range`, 0.5 elsewhere (`sigma_a = sigma_angle`).
pub fn matthies_elfes(d: f64, a: f64, r: f64, echo: bool, p: &Params) -> f64 {
    if !in_cone(a, p) || d < p.min_range {
        return 0.5;
    }
    let s = p.sigma_range;
    let conv = if echo {
        let start = r + p.band_offset;
        let lo = normal_cdf((start - d) / s);
        let hi = normal_cdf((start + p.thickness - d) / s);
        hi - lo + 0.5 * (1.0 - hi)
    } else {
        0.5 * (1.0 - normal_cdf((r - d) / s))
    };
    let ang = (-a * a / (2.0 * p.sigma_angle * p.sigma_angle)).exp();
    (0.5 + (conv - 0.5) * ang).clamp(p.p_min, p.p_max)
}

/// Spread of Konolige's range model at range `z` [cells]: `delta(z) = delta0 + delta1 z` (the
/// Polaroid figures 0.01 m + 0.015 z, i.e. `delta0 = 0.01 m / resolution`).
pub fn konolige_delta(z: f64, p: &Params) -> f64 {
    p.delta0 + p.delta1 * z
}

/// Detection probability of Konolige's range model at range `z` [cells]:
/// `alpha(z) = max(alpha_min, alpha0 (1 - min(1, alpha1 z)))`. The paper's `0.6 (1 - min(1,
/// 0.25 r))` is read with `r` the range in metres (decision: DESIGN 7.3 leaves open whether `r`
/// is range or angle), so `alpha1 = 0.25 / m * resolution`. That fit vanishes at 4 m; the floor
/// `alpha_min` is ours (a reconstruction): a rig whose readings reach beyond 4 m (the Pioneer's
/// reach 5 m) does detect there, and with `alpha = 0` a cell beyond 4 m could never be seen,
/// neither cleared by a no-echo reading nor credited with an echo. `alpha_min = 0` is the fit
/// as quoted.
pub fn konolige_alpha(z: f64, p: &Params) -> f64 {
    (p.alpha0 * (1.0 - (p.alpha1 * z).min(1.0))).max(p.alpha_min)
}

/// The Normal range model of K. Konolige, "Improved Occupancy Grids for Map Building",
/// Autonomous Robots 4 (1997) 351-367: the density of a return at range `D` from a target at
/// range `z` [1/cells], `p(r = D | z) = alpha(z) / (sqrt(2 pi) delta(z)) exp(-(D - z)^2 / (2
/// delta(z)^2))`. Its mass is `alpha(z)`: with probability `1 - alpha(z)` the target returns
/// nothing.
pub fn konolige_range_density(big_d: f64, z: f64, p: &Params) -> f64 {
    let delta = konolige_delta(z, p);
    let x = (big_d - z) / delta;
    if x.abs() > GAUSS_UNDERFLOWS {
        return 0.0; // exactly what the formula gives there
    }
    konolige_alpha(z, p) / ((2.0 * PI).sqrt() * delta) * (-0.5 * x * x).exp()
}

/// Konolige's angular detection factor (a parameter of this reconstruction: the paper's beam
/// pattern is not public): `g(a) = 1 - angle_falloff (2a / w)^2` inside the cone (`w =
/// beam_width`), 0 outside. `angle_falloff = 0` detects as well at the cone's edge as on its
/// axis; 1 is Moravec and Elfes's quadratic profile, which vanishes at the edge.
pub fn konolige_angular(a: f64, p: &Params) -> f64 {
    if in_cone(a, p) {
        let x = 2.0 * a / p.beam_width;
        1.0 - p.angle_falloff * x * x
    } else {
        0.0
    }
}

/// The first-return terms of one cell at range `z`, angle `a`, for a reading `D`: `(F_z(D),
/// p_z(D))`, the probability that the cell, if occupied, returned an echo before `D` and the
/// density of its echo at `D` (0 without an echo, where `F` is taken at `max_range`).
///
/// The cell's detection probability is `alpha(z) g(a)` ([`konolige_alpha`],
/// [`konolige_angular`]), its echo spread Normally about `z` ([`konolige_range_density`]
/// scaled by `g(a)`): `F_z(D) = alpha(z) g(a) (Phi((D - z) / delta(z)) - Phi(-z / delta(z)))`.
/// Both are 0 outside the cone and before `min_range`.
pub fn konolige_first_return(z: f64, a: f64, big_d: f64, echo: bool, p: &Params) -> (f64, f64) {
    if !in_cone(a, p) || z < p.min_range {
        return (0.0, 0.0);
    }
    let g = konolige_angular(a, p);
    let delta = konolige_delta(z, p);
    let until = if echo { big_d } else { p.max_range };
    let alpha = konolige_alpha(z, p) * g;
    let f = alpha * (normal_cdf((until - z) / delta) - normal_cdf(-z / delta));
    let dens = if echo {
        g * konolige_range_density(big_d, z, p)
    } else {
        0.0
    };
    (f, dens)
}

/// Where the fast kernel takes Konolige's range density as 0: `|D - z| > 9 delta(z)`.
///
/// There the density is below `alpha / (sqrt(2 pi) delta) exp(-40.5) <= 6.2e-19 / delta`
/// (`alpha <= alpha0 < 1`), so it changes a cell's ratio `Lambda` by less
/// than `p(D) / h <= 6.2e-19 / (h delta0)`, 3.1e-16 at the defaults (`h = 0.01`, `delta0 =
/// 0.2`), against `Lambda >= 1 - alpha0 = 0.4`: below a unit in the last place of most ratios.
/// Its hazard `P p(D) / (1 - P F)` is as small beside the arc's. [`konolige_range_density`]
/// computes the exponential out to 39 spreads, where it underflows.
pub const KONOLIGE_DENSITY_NEGLIGIBLE: f64 = 9.0;

/// [`konolige_first_return`] as the fast kernel computes it: the range density taken as 0
/// beyond [`KONOLIGE_DENSITY_NEGLIGIBLE`] spreads of the reading (the difference is bounded in
/// the documentation of that constant), `(2a / w)^2` as `a^2` times `4 / w^2`
/// (`inv_half2 = 1 / (w/2)^2`), and the saturation of `Phi` decided on `D - z` against `9
/// delta` before any division (where `Phi` is exactly 0 or 1 either way), so that a cell well
/// before the reading costs no division. Tested against [`konolige_first_return`].
pub fn konolige_first_return_fast(
    z: f64,
    a: f64,
    big_d: f64,
    echo: bool,
    p: &Params,
    inv_half2: f64,
) -> (f64, f64) {
    if z < p.min_range || a.abs() > p.beam_width / 2.0 {
        return (0.0, 0.0);
    }
    let g = 1.0 - p.angle_falloff * (a * a * inv_half2);
    let delta = konolige_delta(z, p);
    let until = if echo { big_d } else { p.max_range };
    let alpha_z = konolige_alpha(z, p);
    let alpha = alpha_z * g;
    let cut = KONOLIGE_DENSITY_NEGLIGIBLE * delta;
    let near = echo && (big_d - z).abs() <= cut;
    if until - z >= CDF_SATURATES * delta && z >= CDF_SATURATES * delta && !near {
        return (alpha, 0.0); // Phi((until - z) / delta) = 1, Phi(-z / delta) = 0
    }
    let inv = 1.0 / delta;
    let f = alpha * (normal_cdf((until - z) * inv) - normal_cdf(-z * inv));
    let dens = if near {
        let x = (big_d - z) * inv;
        g * alpha_z * inv * FRAC_1_SQRT_2PI * (-0.5 * x * x).exp()
    } else {
        0.0
    };
    (f, dens)
}

/// `1 / sqrt(2 pi)`.
const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// The Moravec-Elfes profiles `(pE, pO)` ([`moravec_elfes_empty`], [`moravec_elfes_occupied`])
/// as the fast kernel computes them: with the reciprocals `inv_span = 1 / (R - eps - Rmin)`
/// (per reading), `inv_eps = 1 / eps` and `inv_half2 = 1 / (w/2)^2` instead of divisions per
/// cell. Tested against the two profiles.
#[inline(always)]
pub fn moravec_elfes_fast(
    d: f64,
    a: f64,
    r: f64,
    p: &Params,
    (inv_span, inv_eps, inv_half2): (f64, f64, f64),
) -> (f64, f64) {
    if d < p.min_range || a.abs() > p.beam_width / 2.0 {
        return (0.0, 0.0);
    }
    let ang = 1.0 - a * a * inv_half2;
    let end = r - p.range_error;
    let pe = if d > end || end <= p.min_range {
        0.0
    } else {
        let x = (d - p.min_range) * inv_span;
        (1.0 - x * x) * ang
    };
    let po = if (d - r).abs() > p.range_error {
        0.0
    } else {
        let x = (d - r) * inv_eps;
        (1.0 - x * x) * ang
    };
    (pe, po)
}

/// The likelihood ratio `Lambda` of a reading for a cell occupied against empty, given its
/// first-return terms `(f, dens)` = [`konolige_first_return`], the summed hazard `others` of
/// the other cells of the cone at the reading (0 when they are taken as empty) and the
/// background hazard `h`:
///
/// `Lambda = (1 - F(D)) + p(D) / (h + others)` for an echo, `1 - F(max_range)` without one.
///
/// The derivation is in the documentation of [`crate::mapping`] (`hit_credit`).
pub fn konolige_ratio(f: f64, dens: f64, others: f64, echo: bool, h: f64) -> f64 {
    if echo {
        (1.0 - f) + dens / (h + others)
    } else {
        1.0 - f
    }
}

/// Log-odds increment of one reading for a cell at range `z` inside the cone under
/// Konolige's Normal model, with every other cell of the cone taken as empty (`hit_credit =
/// "cell"`; the derivation is a reconstruction: the paper's exact formula is not public).
///
/// Let the cell, when occupied, return an echo with the density `p_z(x)` (see
/// [`konolige_first_return`]), and let returns from the rest of the beam arrive with a constant
/// hazard `h` (`hazard` [1/cells]: the density of a first return at `D` over the probability of
/// none before it). The reading is the first return. Then the likelihood ratio of the reading
/// `D` for the cell occupied against empty is
///
/// `Lambda = (1 - F_z(D)) + p_z(D) / h`,
///
/// the first term for "the cell did not return before `D`" (the probability that no earlier
/// return came back, DESIGN 7.3) and the second for "the return at `D` came from the cell". A
/// no-echo reading (`echo == false`) has no return: `Lambda = 1 - F_z(max_range)`. The
/// increment is `ln Lambda` (0 outside the cone and before `min_range`): negative before the
/// reading (`ln(1 - alpha(z))` well before it), positive around it, 0 beyond it.
pub fn konolige_increment(z: f64, a: f64, big_d: f64, echo: bool, p: &Params) -> f64 {
    let (f, dens) = konolige_first_return(z, a, big_d, echo, p);
    konolige_ratio(f, dens, 0.0, echo, p.hazard).ln()
}

/// Konolige's dynamic mixture, in likelihood space: the log-odds evidence of a reading whose
/// normal-model ratio is `lambda` when it is specular with probability `w`.
///
/// The specular model: a beam mirrored away by the surface does not see the cell, so the
/// reading's likelihood is the same whether the cell is occupied or not. With pose buckets, "the
/// reading does not count" means the bucket keeps the evidence `old` of its previous reading
/// (`old = 0` without buckets or in an empty bucket), i.e. the specular likelihood ratio is
/// `exp(old)`. Mixing the likelihoods, `(1 - w) p_normal + w p_specular`, and dividing by the
/// likelihood with the cell empty:
///
/// `ln((1 - w) Lambda + w exp(old))`,
///
/// `ln Lambda` for `w = 0`, `old` for `w = 1`.
pub fn konolige_mixture(lambda: f64, w: f64, old: f64) -> f64 {
    if w == 0.0 {
        lambda.ln()
    } else {
        ((1.0 - w) * lambda + w * old.exp()).ln()
    }
}

/// The inverse range sensor model of S. Thrun, W. Burgard and D. Fox, "Probabilistic
/// Robotics", MIT Press 2005, table 9.2 (`inverse_range_sensor_model`), as a log-odds
/// increment over the prior `l_0 = 0`, for a cell at distance `d` along the beam:
///
/// - `l_0` (0) when `d > min(max_range, R + alpha/2)` or `d < min_range`, or the cell is off
///   the beam (`|a| > beta / 2`, `beta = beam_width`);
/// - `l_occ` when the reading is an echo (`R < max_range` in the book) and `|d - R| < alpha /
///   2` (`alpha = thickness`);
/// - `l_free` when `d <= R`;
/// - `l_0` otherwise.
///
/// For the laser, `d` is the distance along the ray and `a` is taken as on the axis by the
/// caller (the builder's ray is `ray_width` wide, see [`crate::mapping`]).
pub fn inverse_range_sensor_model(d: f64, a: f64, r: f64, echo: bool, p: &Params) -> f64 {
    if !in_cone(a, p) || d < p.min_range || d > p.max_range.min(r + p.thickness / 2.0) {
        0.0
    } else if echo && (d - r).abs() < p.thickness / 2.0 {
        p.l_occ
    } else if d <= r {
        p.l_free
    } else {
        0.0
    }
}

/// `smoothstep(lo, hi, x) = t^2 (3 - 2t)`, `t = clamp((x - lo) / (hi - lo), 0, 1)`.
pub fn smoothstep(lo: f64, hi: f64, x: f64) -> f64 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{Paradigm, Params};

    fn params(kind: Paradigm) -> Params {
        Params::resolve(kind, &[]).unwrap()
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn erf_matches_tables() {
        // erf(0.5) = 0.520499878, erf(1) = 0.842700793, erf(2) = 0.995322265.
        assert!(close(erf(0.5), 0.520_499_878, 2e-7));
        assert!(close(erf(1.0), 0.842_700_793, 2e-7));
        assert!(close(erf(-2.0), -0.995_322_265, 2e-7));
        assert!(close(erf(0.0), 0.0, 2e-7));
    }

    #[test]
    fn shortcuts_give_what_the_formulas_give() {
        // normal_cdf returns 1 / 0 from |x| >= 9 on without the formula: the formula must
        // already be exactly there, at every x from 9 to 60 in steps of 1/1024.
        let formula = |x: f64| 0.5 * (1.0 + erf(x / std::f64::consts::SQRT_2));
        let mut k = 0;
        loop {
            let x = CDF_SATURATES + k as f64 / 1024.0;
            if x > 60.0 {
                break;
            }
            assert_eq!(formula(x), 1.0, "x = {x}");
            assert_eq!(formula(-x), 0.0, "x = -{x}");
            k += 1;
        }
        assert!(formula(CDF_SATURATES - 3.0) < 1.0);
        // The Gaussian of the range density underflows from 39 on.
        let x = GAUSS_UNDERFLOWS;
        assert_eq!((-0.5 * x * x).exp(), 0.0);
        assert!((-0.5 * 38.0f64 * 38.0).exp() > 0.0);
    }

    #[test]
    fn moravec_elfes_profiles_by_hand() {
        let mut p = params(Paradigm::MoravecElfes);
        (p.min_range, p.range_error, p.beam_width) = (1.0, 1.0, 1.0);
        // R = 6: empty on [1, 5], pE = 1 - ((d - 1) / 4)^2 on the axis.
        assert_eq!(moravec_elfes_empty(1.0, 0.0, 6.0, &p), 1.0);
        assert_eq!(moravec_elfes_empty(3.0, 0.0, 6.0, &p), 0.75);
        assert_eq!(moravec_elfes_empty(5.0, 0.0, 6.0, &p), 0.0);
        assert_eq!(moravec_elfes_empty(0.5, 0.0, 6.0, &p), 0.0);
        // At a = w/4 the angular factor is 1 - (1/2)^2 = 0.75.
        assert_eq!(moravec_elfes_empty(3.0, 0.25, 6.0, &p), 0.75 * 0.75);
        assert_eq!(moravec_elfes_empty(3.0, 0.51, 6.0, &p), 0.0);
        // Occupied on [5, 7]: 1 - (d - 6)^2.
        assert_eq!(moravec_elfes_occupied(6.0, 0.0, 6.0, &p), 1.0);
        assert_eq!(moravec_elfes_occupied(6.5, 0.0, 6.0, &p), 0.75);
        assert_eq!(moravec_elfes_occupied(6.5, -0.25, 6.0, &p), 0.75 * 0.75);
        assert_eq!(moravec_elfes_occupied(7.01, 0.0, 6.0, &p), 0.0);
        assert_eq!(moravec_elfes_occupied(4.0, 0.0, 6.0, &p), 0.0);
    }

    #[test]
    fn matthies_elfes_by_hand() {
        let mut p = params(Paradigm::MatthiesElfes);
        (p.sigma_range, p.thickness, p.sigma_angle) = (1.0, 2.0, 0.1);
        // d = R + 1, the middle of the band [R, R + 2): a' = -1, b = 1: Phi(1) - Phi(-1) +
        // 0.5 (1 - Phi(1)) = 0.682689 + 0.079328 = 0.762017.
        assert!(close(
            matthies_elfes(21.0, 0.0, 20.0, true, &p),
            0.762_017,
            1e-6
        ));
        // d = R: a' = 0, b = 2: 0.977250 - 0.5 + 0.5 x 0.022750 = 0.488625.
        assert!(close(
            matthies_elfes(20.0, 0.0, 20.0, true, &p),
            0.488_625,
            1e-6
        ));
        // d = R - 1, in front of the surface: a' = 1, b = 3: 0.998650 - 0.841345 + 0.000675 =
        // 0.157980.
        assert!(close(
            matthies_elfes(19.0, 0.0, 20.0, true, &p),
            0.157_980,
            1e-6
        ));
        // The band centred on R (band_offset = -1): d = R is its middle, 0.762017.
        let centred = Params {
            band_offset: -1.0,
            ..p
        };
        assert!(close(
            matthies_elfes(20.0, 0.0, 20.0, true, &centred),
            0.762_017,
            1e-6
        ));
        // At a = sigma_a: 0.5 + 0.262017 exp(-1/2) = 0.658921.
        assert!(close(
            matthies_elfes(21.0, 0.1, 20.0, true, &p),
            0.658_921,
            1e-6
        ));
        // Well before the reading p_conv = 3.2e-5, clamped to p_min; far beyond it, 0.5.
        assert_eq!(matthies_elfes(15.0, 0.0, 20.0, true, &p), p.p_min);
        assert!(close(matthies_elfes(40.0, 0.0, 20.0, true, &p), 0.5, 1e-9));
        // No echo: free up to the max range; at it, 0.5 (1 - Phi(0)) = 0.25.
        assert_eq!(matthies_elfes(50.0, 0.0, p.max_range, false, &p), p.p_min);
        assert!(close(
            matthies_elfes(p.max_range, 0.0, p.max_range, false, &p),
            0.25,
            1e-7
        ));
        // Outside the cone: no information.
        assert_eq!(matthies_elfes(20.0, 0.3, 20.0, true, &p), 0.5);
    }

    #[test]
    fn konolige_by_hand() {
        let p = params(Paradigm::Konolige);
        // z = D = 40: delta = 0.2 + 0.6 = 0.8, alpha = 0.6 (1 - 0.5) = 0.3; p_z(D) = 0.3 /
        // (sqrt(2 pi) 0.8) = 0.149603, F = 0.15: ln(0.85 + 14.9603) = 2.760664.
        assert!(close(
            konolige_range_density(40.0, 40.0, &p),
            0.149_603,
            1e-6
        ));
        assert!(close(
            konolige_increment(40.0, 0.0, 40.0, true, &p),
            2.760_664,
            1e-5
        ));
        // z = 20 before D = 40: alpha = 0.45, ln(0.55) = -0.597837; the same without an echo.
        assert!(close(
            konolige_increment(20.0, 0.0, 40.0, true, &p),
            -0.597_837,
            1e-6
        ));
        assert!(close(
            konolige_increment(20.0, 0.0, 100.0, false, &p),
            -0.597_837,
            1e-6
        ));
        // One cell past the reading, 2.025650; far past it, nothing.
        assert!(close(
            konolige_increment(40.0, 0.0, 41.0, true, &p),
            2.025_650,
            1e-5
        ));
        assert!(close(
            konolige_increment(60.0, 0.0, 40.0, true, &p),
            0.0,
            1e-9
        ));
        // From 1 / alpha1 = 80 cells (4 m) on, alpha is the floor alpha_min = 0.05: well
        // before the reading ln(0.95) = -0.051293.
        assert_eq!(konolige_alpha(90.0, &p), 0.05);
        assert!(close(
            konolige_increment(90.0, 0.0, 99.0, true, &p),
            -0.051_293,
            1e-6
        ));
        // Without the floor (the fit as quoted) alpha vanishes there: no evidence at all.
        let quoted = Params {
            alpha_min: 0.0,
            ..p
        };
        assert_eq!(konolige_alpha(90.0, &quoted), 0.0);
        assert_eq!(konolige_increment(90.0, 0.0, 95.0, true, &quoted), 0.0);
        assert_eq!(konolige_increment(40.0, 0.3, 40.0, true, &p), 0.0);
    }

    #[test]
    fn inverse_range_sensor_model_by_hand() {
        let p = params(Paradigm::LogOddsSonar);
        // thickness 2: occupied for |d - R| < 1, free before, nothing from R + 1 on.
        let l = |d: f64, r: f64, echo: bool| inverse_range_sensor_model(d, 0.0, r, echo, &p);
        assert_eq!(l(10.0, 30.0, true), p.l_free);
        assert_eq!(l(29.5, 30.0, true), p.l_occ);
        assert_eq!(l(30.9, 30.0, true), p.l_occ);
        assert_eq!(l(31.0, 30.0, true), 0.0);
        assert_eq!(l(1.0, 30.0, true), 0.0); // before min_range
                                             // No echo: free up to the max range.
        assert_eq!(l(99.5, p.max_range, false), p.l_free);
        assert_eq!(inverse_range_sensor_model(10.0, 0.27, 30.0, true, &p), 0.0);
    }

    #[test]
    fn smoothstep_ends() {
        assert_eq!(smoothstep(1.0, 2.0, 0.5), 0.0);
        assert_eq!(smoothstep(1.0, 2.0, 1.5), 0.5);
        assert_eq!(smoothstep(1.0, 2.0, 3.0), 1.0);
    }
}
