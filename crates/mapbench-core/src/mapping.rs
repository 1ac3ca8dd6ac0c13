//! Map building from range readings (DESIGN section 7): sensor models ([`models`]), update
//! rules and the builder state [`GridBuilder`].
//!
//! Geometry is that of [`crate::raycast`]: grid-local cells, `u` along the columns and `v` along
//! the rows, cell `[r, c]` with its centre at `(c + 0.5, r + 0.5)`, angles in radians in the grid
//! frame. A reading is a sensor pose `(u, v, heading)`, a range `R` [cells] and a no-echo flag
//! (no echo means "nothing within `max_range`": `R` is then taken as `max_range`, whatever the
//! array holds; an echo beyond `max_range` is read as `max_range`).
//!
//! For a cell, `d` is the distance from the sensor to its centre [cells] and `a` the signed
//! angle of its centre off the beam axis [rad]. A sonar reading touches the cells of its cone,
//! `|a| <= beam_width / 2` and `d <= extent`, where the extent is where the model's evidence
//! ends (`min(R + eps, max_range)` for Moravec-Elfes, `R + band_offset + thickness + 3 sigma_range`
//! for Matthies-Elfes, `R + 3 delta(R)` for Konolige, `R + thickness / 2` for the plain model, and
//! `max_range` for no-echo readings, each capped at `max_range`; Konolige's also at `1 / alpha1`,
//! where `alpha` and so the evidence vanish); each row of the sector is cut to its span and
//! the cells of the span are tested exactly. A laser reading touches the cells whose centres lie
//! within `ray_width / 2` of its ray (lateral distance), with `d` the distance along the ray.
//!
//! # Update rules
//!
//! - `moravec-elfes` (Moravec and Elfes 1985, exactly DESIGN 7.1): arrays `Emp` and `Occ` start
//!   at 0. Per reading, in one pass over the cone: `Emp <- Emp + pE - Emp pE`, and `pO' = pO (1 -
//!   Emp)` (with the updated `Emp`) summed over the beam front; then in a second pass `pO'' = pO'
//!   / sum pO'` and `Occ <- Occ + pO'' - Occ pO''`. The occupied step is skipped for no-echo
//!   readings (and when the sum is 0). The map is `Occ` where `Occ >= Emp`, else `-Emp`, mapped
//!   to `p = 0.5 + value / 2`.
//! - `matthies-elfes` (Matthies and Elfes 1988): recursive Bayes in log-odds, `L <- clamp(L +
//!   logit(p), -l_max, l_max)` with `p` the clamped Gaussian inverse model
//!   [`models::matthies_elfes`] and the prior 0.5 (`L = 0`). Ours (`blind_zone = 1`): a
//!   no-echo reading is also what a sonar gives when a surface lies inside its blind zone
//!   (nearer than `min_range`: the echo comes back while the receiver is blanked, and the
//!   surface hides everything behind it), and then it says nothing about the cone. With `b`
//!   the map's probability of such a surface ([`blind_zone_occupancy`]), the likelihood ratio
//!   `Lambda = p / (1 - p)` of a no-echo reading is mixed as `(1 - b) Lambda + b`. Without
//!   it, a robot turning on the spot beside a well-seen wall, its rear transducers a few
//!   centimetres from it, clears the wall with every no-echo reading (each at the clamp
//!   `logit(p_min) = -2.2`, against `+1.2` at most for an echo on it).
//! - `konolige` (Konolige 1997): `L <- clamp(L + ln Lambda_mix, -l_max, l_max)`, with the
//!   likelihood ratio of the reading below, in two passes over the cone: first every cell's
//!   first-return terms and hazard under the map before the reading, then the updates.
//!   - *Konolige's ingredients* (K. Konolige, "Improved occupancy grids for map building",
//!     Autonomous Robots 4, 1997): each occupied cell of the cone returns the first echo
//!     independently, with the Normal range model `p_i(x)` of mass `alpha(z_i)` about its
//!     range `z_i` ([`models::konolige_range_density`]), the reading being the first return;
//!     the probability that no earlier return came back, `1 - F_i(D)`, `F_i(D) = integral_0^D
//!     p_i`; returns from elsewhere at a constant hazard `h` (`hazard`).
//!   - *Ours (reconstruction)*: the likelihood of a reading `D` given every cell's state `s`,
//!     with the background's survival `S_h` and each cell's `S_j = 1 - s_j F_j(D)`, is
//!     `prod_j S_j S_h (h + sum_j s_j p_j(D) / S_j)` (first return: nothing before `D`, then
//!     a return at `D` from the background or a cell). For cell `i`, occupied against empty,
//!     with the other cells independent with the map's probabilities `P_j` (`E[S_j] = 1 -
//!     P_j F_j`, `E[s_j p_j] = P_j p_j`, and `E[prod_j S_j (c + sum_j s_j p_j / S_j)] = prod_j
//!     E[S_j] (c + sum_j E[s_j p_j] / E[S_j])` for independent cells), the other cells'
//!     factors cancel and
//!
//!     `Lambda_i = (1 - F_i(D)) + p_i(D) / (h + sum_{j != i} P_j p_j(D) / (1 - P_j F_j(D)))`
//!
//!     (`hit_credit = 1`, "arc", the default): exact under the map's independent
//!     probabilities, the form of DESIGN 7.3 (the issue called it mean-field). On an unknown
//!     arc of `N` cells each cell gets about `1/N` of the echo's credit; a well-seen wall on
//!     the arc explains the echo away for the others (the Bayesian counterpart of
//!     Moravec-Elfes's beam-front normalisation). With every other `P_j = 0` it is the
//!     single-cell form `(1 - F_i(D)) + p_i(D) / h` ([`models::konolige_increment`], `hit_credit
//!     = 0`, "cell", kept for ablation), which gives every cell of the arc the full credit. A
//!     no-echo reading has no return to share: `Lambda_i = 1 - F_i(max_range)` in both forms.
//!   - *Ours*: an angular detection factor `g(a) = 1 - angle_falloff (2a / w)^2` scales each
//!     cell's detection probability ([`models::konolige_angular`]), and `alpha` has a floor
//!     `alpha_min` ([`models::konolige_alpha`]).
//!   - dynamic mixture (`mixture = 1`), in likelihood space: the reading is specular with
//!     probability `w`, and a mirrored beam does not see the cell, so its likelihood does not
//!     depend on the cell (with buckets: the bucket keeps its previous reading's evidence
//!     `b`); `Lambda_mix = (1 - w) Lambda + w exp(b)` ([`models::konolige_mixture`], `b = 0`
//!     without buckets). A reading with a confidence `c` below 1
//!     ([`GridBuilder::integrate_weighted`]) is specular with probability `1 - (1 - w) c`.
//!     `w` comes from the current map, before the reading: march the beam axis from
//!     `min_range` to `min(R, max_range)` in steps of 0.5 cells; the first cell with `L >
//!     logit(mixture_occupied)` is the predicted hit (none: `w = 0`); the surface normal there
//!     is the Sobel gradient `g` of `p = logistic(L)` over its 3 x 3 neighbourhood (border
//!     cells repeated), the incidence `phi = acos(|dir . g| / |g|)` (`w = 0` when `|g| <
//!     1e-9`), and `w = smoothstep(incidence_lo, incidence_hi, phi)`. This estimate is a
//!     reconstruction (the paper's is not public).
//!   - pose buckets (`pose_buckets = n > 0`, DESIGN 7.3): each cell keeps `n x range_bands`
//!     bins, by the bearing of the sensor as seen from the cell, `atan2(v_s - v_c, u_s -
//!     u_c)`, bin `floor((bearing + pi) n / (2 pi))`, and by the range band of the cell,
//!     `floor(d range_bands / max_range)`. Each bin holds the evidence of the last reading
//!     that fell in it, `L` is the sum of the bins, and a new reading replaces its bin's value
//!     by `ln Lambda_mix` (adding the difference to `L`), so one pose cannot drive a cell past
//!     `n range_bands` readings' worth of evidence. Cells to which a reading gives exactly no
//!     evidence (`Lambda = 1`) keep their bin. `L` is clamped only on output.
//! - `log-odds-sonar`, `log-odds-laser` (Thrun, Burgard and Fox, table 9.2): `L <- clamp(L +
//!   l, -l_max, l_max)` with `l` of [`models::inverse_range_sensor_model`] (prior `l_0 = 0`).
//!
//! The occupancy of the log-odds paradigms is `logistic(clamp(L, -l_max, l_max))`; untouched
//! cells are 0.5.
//!
//! # Fast and reference kernels
//!
//! [`GridBuilder`] runs a fast kernel that changes roundings only; [`GridBuilder::reference`]
//! runs the formulas above as written for every cell (the kernels before the fast one), and
//! the fast kernel is tested against it: the angle of a cell clearly inside the cone by
//! [`atan_small`] (the membership test is unchanged, so are the cells), reciprocals instead of
//! divisions per cell ([`models::moravec_elfes_fast`], [`models::konolige_first_return_fast`]),
//! Matthies and Elfes's terms from [`tables::MatthiesTables`], Konolige's density dropped beyond
//! [`models::KONOLIGE_DENSITY_NEGLIGIBLE`] spreads, and Konolige's cells without density updated
//! in the first pass over the cone (their ratio does not depend on the others'). The plain
//! log-odds models change no rounding at all: the sonar's cells decided inside the cone are
//! updated a row block at a time (`log_odds_block`), the laser's a window of 8 contiguous
//! cells at a time (`laser_ray`), with the same expressions as cell by cell.
//!
//! # Parameters
//!
//! In cells and radians (the caller converts metres with the resolution; the defaults assume
//! 0.05 m cells and the Pioneer sonar of DESIGN section 6). Every paradigm takes only its own
//! names, see [`param_table`]:
//!
//! | name | default | unit | paradigms |
//! |---|---|---|---|
//! | `beam_width` | 0.5236 (30 deg) | rad, in (0, pi] | all sonar |
//! | `ray_width` | 1.0 | cells, > 0 | log-odds-laser |
//! | `min_range` | 2.0 (0.1 m); 0 for the laser | cells, >= 0 | all |
//! | `max_range` | 100.0 (5 m) | cells, > `min_range` | all |
//! | `range_error` | 2.0 (0.1 m), `eps` | cells, > 0 | moravec-elfes |
//! | `sigma_range` | 1.0 (0.05 m) | cells, > 0 | matthies-elfes |
//! | `sigma_angle` | 0.1309 (7.5 deg) | rad, > 0 | matthies-elfes |
//! | `thickness` | 2.0 (0.1 m); 1.0 for the laser | cells, > 0 | matthies-elfes, log-odds-* |
//! | `band_offset` | 0.0 | cells, in [-thickness, 0] | matthies-elfes |
//! | `p_min`, `p_max` | 0.1, 0.9 | probability, 0 < p_min <= 0.5 <= p_max < 1 | matthies-elfes |
//! | `blind_zone` | 1 | switch, 0 or 1 | matthies-elfes |
//! | `delta0` | 0.2 (0.01 m) | cells, > 0 | konolige |
//! | `delta1` | 0.015 | 1, >= 0 | konolige |
//! | `alpha0` | 0.6 | probability, in [0, 1) | konolige |
//! | `alpha1` | 0.0125 (0.25 / m) | 1/cells, >= 0 | konolige |
//! | `alpha_min` | 0.05 | probability, in [0, alpha0] | konolige |
//! | `hazard` | 0.01 (1 / max_range) | 1/cells, > 0 | konolige |
//! | `hit_credit` | 1 (arc) | 0 = cell, 1 = arc | konolige |
//! | `angle_falloff` | 1 | 1, in [0, 1] | konolige |
//! | `pose_buckets` | 8 | count, integer in 0..=64, 0 = off | konolige |
//! | `range_bands` | 2 | count, integer in 1..=16 | konolige |
//! | `mixture` | 1 | switch, 0 or 1 | konolige |
//! | `incidence_lo`, `incidence_hi` | 0.2618, 0.5236 (15, 30 deg) | rad, 0 <= lo < hi <= pi/2 | konolige |
//! | `mixture_occupied` | 0.7 | probability, in (0.5, 1) | konolige |
//! | `l_occ` | 0.85 (p = 0.70) | log-odds, >= 0 | log-odds-* |
//! | `l_free` | -0.4 (p = 0.40) | log-odds, <= 0 | log-odds-* |
//! | `l_max` | 4.6 (p = 0.990) | log-odds, > 0 | all but moravec-elfes |

pub mod models;
pub mod tables;

use crate::alloc::{mapped, zeroed};
use crate::error::{Error, Result};
use models::{logistic, logit, smoothstep};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// A map-building paradigm (DESIGN section 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Paradigm {
    /// `moravec-elfes`: Moravec and Elfes 1985.
    MoravecElfes,
    /// `matthies-elfes`: Matthies and Elfes 1988, Gaussian model.
    MatthiesElfes,
    /// `konolige`: Konolige 1997, with pose buckets and the dynamic mixture.
    Konolige,
    /// `log-odds-sonar`: Probabilistic Robotics table 9.2 over a cone.
    LogOddsSonar,
    /// `log-odds-laser`: Probabilistic Robotics table 9.2 along one ray.
    LogOddsLaser,
}

impl Paradigm {
    /// Every paradigm, in the order of DESIGN section 7.
    pub const ALL: [Paradigm; 5] = [
        Paradigm::MoravecElfes,
        Paradigm::MatthiesElfes,
        Paradigm::Konolige,
        Paradigm::LogOddsSonar,
        Paradigm::LogOddsLaser,
    ];

    /// The paradigm's name, as Python spells it.
    pub fn name(self) -> &'static str {
        match self {
            Paradigm::MoravecElfes => "moravec-elfes",
            Paradigm::MatthiesElfes => "matthies-elfes",
            Paradigm::Konolige => "konolige",
            Paradigm::LogOddsSonar => "log-odds-sonar",
            Paradigm::LogOddsLaser => "log-odds-laser",
        }
    }
}

impl std::str::FromStr for Paradigm {
    type Err = Error;

    fn from_str(s: &str) -> Result<Paradigm> {
        Paradigm::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Paradigm::ALL.iter().map(|k| k.name()).collect();
                Error::InvalidArgument(format!(
                    "unknown map-building kind {s:?}; expected one of {}",
                    names.join(", ")
                ))
            })
    }
}

/// Every parameter of every paradigm; see the module documentation for units and ranges. A
/// paradigm reads only the fields [`param_table`] lists for it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(missing_docs)]
pub struct Params {
    pub beam_width: f64,
    pub ray_width: f64,
    pub min_range: f64,
    pub max_range: f64,
    pub range_error: f64,
    pub sigma_range: f64,
    pub sigma_angle: f64,
    pub thickness: f64,
    pub band_offset: f64,
    pub p_min: f64,
    pub p_max: f64,
    pub blind_zone: f64,
    pub delta0: f64,
    pub delta1: f64,
    pub alpha0: f64,
    pub alpha1: f64,
    pub alpha_min: f64,
    pub hazard: f64,
    pub pose_buckets: f64,
    pub range_bands: f64,
    pub hit_credit: f64,
    pub angle_falloff: f64,
    pub mixture: f64,
    pub incidence_lo: f64,
    pub incidence_hi: f64,
    pub mixture_occupied: f64,
    pub l_occ: f64,
    pub l_free: f64,
    pub l_max: f64,
}

/// 30 degrees, the Pioneer's sonar beam.
const BEAM: f64 = std::f64::consts::FRAC_PI_6;

/// The parameters of a paradigm with their defaults, in a fixed order.
pub fn param_table(kind: Paradigm) -> &'static [(&'static str, f64)] {
    match kind {
        Paradigm::MoravecElfes => &[
            ("beam_width", BEAM),
            ("min_range", 2.0),
            ("max_range", 100.0),
            ("range_error", 2.0),
        ],
        Paradigm::MatthiesElfes => &[
            ("beam_width", BEAM),
            ("min_range", 2.0),
            ("max_range", 100.0),
            ("sigma_range", 1.0),
            ("sigma_angle", BEAM / 4.0),
            ("thickness", 2.0),
            ("band_offset", 0.0),
            ("p_min", 0.1),
            ("p_max", 0.9),
            ("blind_zone", 1.0),
            ("l_max", 4.6),
        ],
        Paradigm::Konolige => &[
            ("beam_width", BEAM),
            ("min_range", 2.0),
            ("max_range", 100.0),
            ("delta0", 0.2),
            ("delta1", 0.015),
            ("alpha0", 0.6),
            ("alpha1", 0.0125),
            ("alpha_min", 0.05),
            ("hazard", 0.01),
            ("hit_credit", 1.0),
            ("angle_falloff", 1.0),
            ("pose_buckets", 8.0),
            ("range_bands", 2.0),
            ("mixture", 1.0),
            ("incidence_lo", BEAM / 2.0),
            ("incidence_hi", BEAM),
            ("mixture_occupied", 0.7),
            ("l_max", 4.6),
        ],
        Paradigm::LogOddsSonar => &[
            ("beam_width", BEAM),
            ("min_range", 2.0),
            ("max_range", 100.0),
            ("thickness", 2.0),
            ("l_occ", 0.85),
            ("l_free", -0.4),
            ("l_max", 4.6),
        ],
        Paradigm::LogOddsLaser => &[
            ("ray_width", 1.0),
            ("min_range", 0.0),
            ("max_range", 100.0),
            ("thickness", 1.0),
            ("l_occ", 0.85),
            ("l_free", -0.4),
            ("l_max", 4.6),
        ],
    }
}

impl Params {
    fn field(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "beam_width" => &mut self.beam_width,
            "ray_width" => &mut self.ray_width,
            "min_range" => &mut self.min_range,
            "max_range" => &mut self.max_range,
            "range_error" => &mut self.range_error,
            "sigma_range" => &mut self.sigma_range,
            "sigma_angle" => &mut self.sigma_angle,
            "thickness" => &mut self.thickness,
            "band_offset" => &mut self.band_offset,
            "p_min" => &mut self.p_min,
            "p_max" => &mut self.p_max,
            "blind_zone" => &mut self.blind_zone,
            "delta0" => &mut self.delta0,
            "delta1" => &mut self.delta1,
            "alpha0" => &mut self.alpha0,
            "alpha1" => &mut self.alpha1,
            "alpha_min" => &mut self.alpha_min,
            "hazard" => &mut self.hazard,
            "pose_buckets" => &mut self.pose_buckets,
            "range_bands" => &mut self.range_bands,
            "hit_credit" => &mut self.hit_credit,
            "angle_falloff" => &mut self.angle_falloff,
            "mixture" => &mut self.mixture,
            "incidence_lo" => &mut self.incidence_lo,
            "incidence_hi" => &mut self.incidence_hi,
            "mixture_occupied" => &mut self.mixture_occupied,
            "l_occ" => &mut self.l_occ,
            "l_free" => &mut self.l_free,
            "l_max" => &mut self.l_max,
            _ => return None,
        })
    }

    /// The parameters of `kind`: its defaults ([`param_table`]) overridden by `given`. Errors
    /// name every unknown parameter, or the first out of its valid range.
    pub fn resolve(kind: Paradigm, given: &[(&str, f64)]) -> Result<Params> {
        let mut p = Params {
            beam_width: BEAM,
            ray_width: 1.0,
            min_range: 2.0,
            max_range: 100.0,
            range_error: 2.0,
            sigma_range: 1.0,
            sigma_angle: BEAM / 4.0,
            thickness: 2.0,
            band_offset: 0.0,
            p_min: 0.1,
            p_max: 0.9,
            blind_zone: 1.0,
            delta0: 0.2,
            delta1: 0.015,
            alpha0: 0.6,
            alpha1: 0.0125,
            alpha_min: 0.05,
            hazard: 0.01,
            pose_buckets: 8.0,
            range_bands: 2.0,
            hit_credit: 1.0,
            angle_falloff: 1.0,
            mixture: 1.0,
            incidence_lo: BEAM / 2.0,
            incidence_hi: BEAM,
            mixture_occupied: 0.7,
            l_occ: 0.85,
            l_free: -0.4,
            l_max: 4.6,
        };
        let table = param_table(kind);
        for &(name, value) in table {
            *p.field(name).expect("the table names fields") = value;
        }
        let mut unknown: Vec<&str> = given
            .iter()
            .map(|&(n, _)| n)
            .filter(|n| !table.iter().any(|&(t, _)| t == *n))
            .collect();
        if !unknown.is_empty() {
            unknown.sort_unstable();
            let known: Vec<&str> = table.iter().map(|&(n, _)| n).collect();
            return Err(Error::InvalidArgument(format!(
                "unknown parameter(s) for {}: {}; expected some of {}",
                kind.name(),
                unknown.join(", "),
                known.join(", ")
            )));
        }
        for &(name, value) in given {
            *p.field(name).expect("checked above") = value;
        }
        p.check(kind)?;
        Ok(p)
    }

    /// The parameters `kind` uses, with their values, in the order of [`param_table`].
    pub fn named(&self, kind: Paradigm) -> Vec<(&'static str, f64)> {
        let mut p = *self;
        param_table(kind)
            .iter()
            .map(|&(n, _)| (n, *p.field(n).expect("the table names fields")))
            .collect()
    }

    fn check(&self, kind: Paradigm) -> Result<()> {
        let mut me = *self;
        for &(name, _) in param_table(kind) {
            let v = *me.field(name).expect("the table names fields");
            if !v.is_finite() {
                return Err(Error::InvalidArgument(format!(
                    "{name} must be finite, got {v}"
                )));
            }
        }
        let used = |n: &str| param_table(kind).iter().any(|&(t, _)| t == n);
        let rules: [(&str, bool, &str); 26] = [
            (
                "beam_width",
                self.beam_width > 0.0 && self.beam_width <= PI,
                "in (0, pi] rad",
            ),
            ("ray_width", self.ray_width > 0.0, "> 0 cells"),
            ("min_range", self.min_range >= 0.0, ">= 0 cells"),
            ("max_range", self.max_range > self.min_range, "> min_range"),
            ("range_error", self.range_error > 0.0, "> 0 cells"),
            ("sigma_range", self.sigma_range > 0.0, "> 0 cells"),
            ("sigma_angle", self.sigma_angle > 0.0, "> 0 rad"),
            ("thickness", self.thickness > 0.0, "> 0 cells"),
            (
                "band_offset",
                self.band_offset <= 0.0 && self.band_offset >= -self.thickness,
                "in [-thickness, 0] cells",
            ),
            (
                "p_min",
                self.p_min > 0.0 && self.p_min <= 0.5,
                "in (0, 0.5]",
            ),
            (
                "p_max",
                self.p_max >= 0.5 && self.p_max < 1.0,
                "in [0.5, 1)",
            ),
            (
                "blind_zone",
                self.blind_zone == 0.0 || self.blind_zone == 1.0,
                "0 or 1",
            ),
            ("delta0", self.delta0 > 0.0, "> 0 cells"),
            ("delta1", self.delta1 >= 0.0, ">= 0"),
            ("alpha0", (0.0..1.0).contains(&self.alpha0), "in [0, 1)"),
            ("alpha1", self.alpha1 >= 0.0, ">= 0 per cell"),
            (
                "alpha_min",
                (0.0..=self.alpha0).contains(&self.alpha_min),
                "in [0, alpha0]",
            ),
            ("hazard", self.hazard > 0.0, "> 0 per cell"),
            (
                "pose_buckets",
                self.pose_buckets.fract() == 0.0 && (0.0..=64.0).contains(&self.pose_buckets),
                "an integer in 0..=64",
            ),
            (
                "range_bands",
                self.range_bands.fract() == 0.0 && (1.0..=16.0).contains(&self.range_bands),
                "an integer in 1..=16",
            ),
            (
                "hit_credit",
                self.hit_credit == 0.0 || self.hit_credit == 1.0,
                "0 (cell) or 1 (arc)",
            ),
            (
                "angle_falloff",
                (0.0..=1.0).contains(&self.angle_falloff),
                "in [0, 1]",
            ),
            (
                "mixture",
                self.mixture == 0.0 || self.mixture == 1.0,
                "0 or 1",
            ),
            (
                "incidence_hi",
                self.incidence_lo >= 0.0
                    && self.incidence_lo < self.incidence_hi
                    && self.incidence_hi <= FRAC_PI_2,
                "such that 0 <= incidence_lo < incidence_hi <= pi/2",
            ),
            (
                "mixture_occupied",
                self.mixture_occupied > 0.5 && self.mixture_occupied < 1.0,
                "in (0.5, 1)",
            ),
            ("l_max", self.l_max > 0.0, "> 0"),
        ];
        for (name, ok, what) in rules {
            if used(name) && !ok {
                let v = *me.field(name).expect("rules name fields");
                return Err(Error::InvalidArgument(format!(
                    "{name} must be {what}, got {v}"
                )));
            }
        }
        if used("l_occ") && !(self.l_occ >= 0.0 && self.l_free <= 0.0) {
            return Err(Error::InvalidArgument(format!(
                "l_occ must be >= 0 and l_free <= 0, got {} and {}",
                self.l_occ, self.l_free
            )));
        }
        Ok(())
    }
}

/// Calls `f(index, d, a, dx, dy)` for every cell of the grid whose centre lies in the sector of
/// the sensor at `pose`, within `half` (at most pi/2) of its heading and `extent` of its
/// position; `(dx, dy)` is the centre minus the sensor position. Cells come row by row, in
/// increasing index order.
///
/// Each row is cut to the span of the sector on it (the sector is convex: a disc intersected
/// with the two half-planes of its edges), widened by a small slack; the cells of the span are
/// then tested exactly, so the cells and their `(d, a)` do not depend on the span.
///
/// The membership test `|a| <= half` is decided without `atan2` wherever `|cross| / dot` is
/// clearly (by a relative margin of 1e-9) on one side of `tan(half)`, with `atan2` only for
/// the cells in between, so exactly the same cells are visited whatever the mode.
///
/// With `ANGLE = false` the caller does not need the angle: `a` is passed as 0. With `ANGLE =
/// true` and `FAST = true` (the builders' kernel) a cell clearly inside the cone takes `a =`
/// [`atan_small`]`(cross / dot)` when `tan(half) <= 0.66` (every sonar narrower than 66
/// degrees), within a few units in the last place of `atan2(cross, dot)` (tested); with
/// `FAST = false` (the reference kernel, [`GridBuilder::reference`]) every cell takes `atan2`,
/// as the kernel did before.
fn cone_cells<const ANGLE: bool, const FAST: bool>(
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    half: f64,
    extent: f64,
    f: &mut impl ConeSink,
) {
    let (u, v, h) = pose;
    let Some((r0, r1)) = span(v - extent, v + extent, rows) else {
        return;
    };
    let (s, c) = h.sin_cos();
    // Edges of the sector: `lo` at h - half, `hi` at h + half. A point p lies inside when
    // cross(lo, p) >= 0 and cross(p, hi) >= 0 (and within the disc).
    let (lo_y, lo_x) = (h - half).sin_cos();
    let (hi_y, hi_x) = (h + half).sin_cos();
    const SLACK: f64 = 1e-6;
    let (e2, cos_half) = (extent * extent, half.cos());
    // The atan2-free test needs a sector narrower than a half-plane (dot > 0 inside).
    let fast_test = half < FRAC_PI_2 - 1e-6;
    let tan_half = half.tan();
    let (tan_in, tan_out) = (tan_half * (1.0 - 1e-9), tan_half * (1.0 + 1e-9));
    // The rational approximation holds for |t| <= 0.66; inside the cone |t| <= tan_in.
    let poly = fast_test && tan_out <= ATAN_SMALL_MAX;
    for r in r0..=r1 {
        let dy = r as f64 + 0.5 - v;
        let reach2 = e2 - dy * dy;
        if reach2 < 0.0 {
            continue;
        }
        let reach = reach2.sqrt();
        let (mut x0, mut x1) = (-reach, reach);
        // cross(lo, p) = lo_x dy - lo_y dx >= -SLACK (the edges are unit vectors, so a cross
        // product is the distance from the edge's line; the slack keeps the cells on an edge
        // whatever the rounding, and the exact test below decides).
        if lo_y > 0.0 {
            x1 = x1.min((lo_x * dy + SLACK) / lo_y);
        } else if lo_y < 0.0 {
            x0 = x0.max((lo_x * dy + SLACK) / lo_y);
        } else if lo_x * dy < -SLACK {
            continue;
        }
        // cross(p, hi) = dx hi_y - dy hi_x >= -SLACK.
        if hi_y > 0.0 {
            x0 = x0.max((dy * hi_x - SLACK) / hi_y);
        } else if hi_y < 0.0 {
            x1 = x1.min((dy * hi_x - SLACK) / hi_y);
        } else if -dy * hi_x < -SLACK {
            continue;
        }
        let Some((c0, c1)) = span(u + x0 - SLACK, u + x1 + SLACK, cols) else {
            continue;
        };
        if ANGLE && FAST && poly {
            let geometry = Geometry {
                u,
                dy,
                c,
                s,
                e2,
                cos_half,
                tan_in,
                tan_out,
            };
            row_fast(&geometry, r * cols, c0, c1, half, f);
            continue;
        }
        for col in c0..=c1 {
            // (Through i64: one conversion instruction; the same value, exactly.)
            let dx = col as i64 as f64 + 0.5 - u;
            let d2 = dx * dx + dy * dy;
            if d2 > e2 {
                continue;
            }
            let dot = dx * c + dy * s;
            let d = d2.sqrt();
            // A cheap pre-test with slack; the exact test is on the angle below.
            if dot < cos_half * d - 1e-9 {
                continue;
            }
            if d2 == 0.0 {
                f.cell(r * cols + col, d, 0.0, dx, dy);
                continue;
            }
            let cross = c * dy - s * dx;
            // (With ANGLE, FAST and `poly` the row went to `row_fast` above.)
            if !ANGLE && fast_test {
                let reach = cross.abs();
                if dot > 0.0 && reach <= dot * tan_in {
                    f.cell(r * cols + col, d, 0.0, dx, dy);
                    continue;
                }
                if dot <= 0.0 || reach >= dot * tan_out {
                    continue;
                }
            }
            let a = cross.atan2(dot);
            if a.abs() <= half {
                f.cell(r * cols + col, d, if ANGLE { a } else { 0.0 }, dx, dy);
            }
        }
    }
}

/// What [`cone_cells`] hands a cone's cells to: a closure `f(index, d, a, dx, dy)` (any
/// `FnMut` of those arguments is a sink), or a sink that also looks at the blocks of cells the
/// fast row pass ([`row_fast`]) classifies before their cells are handed over, to work out its
/// own terms for a whole block in vector instructions ([`KonoligeCone`]).
trait ConeSink {
    /// The cell at `index`, at distance `d` and angle `a` off the axis, offset `(dx, dy)` from
    /// the sensor.
    fn cell(&mut self, index: usize, d: f64, a: f64, dx: f64, dy: f64);

    /// The fast row pass classified the `n` cells of `block`, at indices `first..first + n`;
    /// their cells inside the cone follow in order, through [`ConeSink::block_cell`] (those
    /// decided by the tangent test) or [`ConeSink::cell`] (the undecided ones at the edges,
    /// after `atan2`).
    #[inline(always)]
    fn block(&mut self, _first: usize, _block: &RowBlock, _n: usize) {}

    /// Cell `k` of the last [`ConeSink::block`], decided inside (or the sensor's own cell,
    /// `a = 0`).
    #[inline(always)]
    fn block_cell(&mut self, _k: usize, index: usize, d: f64, a: f64, dx: f64, dy: f64) {
        self.cell(index, d, a, dx, dy)
    }
}

impl<F: FnMut(usize, f64, f64, f64, f64)> ConeSink for F {
    #[inline(always)]
    fn cell(&mut self, index: usize, d: f64, a: f64, dx: f64, dy: f64) {
        self(index, d, a, dx, dy)
    }
}

/// What [`row_fast`] needs of a row of a cone.
struct Geometry {
    u: f64,
    dy: f64,
    c: f64,
    s: f64,
    e2: f64,
    cos_half: f64,
    tan_in: f64,
    tan_out: f64,
}

/// Cells of a row of a cone that [`row_fast`] classifies at a time.
const ROW_BLOCK: usize = 64;

/// `k as f64` for `k < ROW_BLOCK`: `(start + k) as f64` is `start as f64 + k as f64` from this
/// table (both are whole numbers below 2^53, so the sum is exact and the same value), with no
/// conversion in the loop, which the compiler can then vectorise.
const OFFSETS: [f64; ROW_BLOCK] = {
    let mut t = [0.0; ROW_BLOCK];
    let mut k = 0;
    while k < ROW_BLOCK {
        t[k] = k as f64;
        k += 1;
    }
    t
};

/// One block of a row as [`classify`] leaves it: per cell its distance, angle (`atan_small` of
/// `cross / dot`), `dx` and class (0 outside, 1 inside, 2 the sensor's own cell, 3 undecided).
struct RowBlock {
    dist: [f64; ROW_BLOCK],
    angle: [f64; ROW_BLOCK],
    dxs: [f64; ROW_BLOCK],
    class: [u8; ROW_BLOCK],
}

impl RowBlock {
    fn new() -> RowBlock {
        RowBlock {
            dist: [0.0; ROW_BLOCK],
            angle: [0.0; ROW_BLOCK],
            dxs: [0.0; ROW_BLOCK],
            class: [0; ROW_BLOCK],
        }
    }
}

/// The branch-free part of [`row_fast`] for the `n <= ROW_BLOCK` cells from column `first`:
/// every cell's distance, angle and class, in two loops the compiler vectorises (the angles in
/// a loop of their own: its iterations overlap in the processor, where in the first loop the
/// polynomial's chain of dependent operations held each block back).
///
/// Only additions, multiplications, divisions, square roots and comparisons, each rounded as
/// IEEE 754 prescribes (Rust never fuses a multiplication and an addition): the results are the
/// same to the bit whatever the vector width, so the variants compiled for wider vectors
/// ([`classify_wide`]) give exactly what the baseline build gives (tested).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index over five arrays, which LLVM vectorises
fn classify(g: &Geometry, first: f64, n: usize, out: &mut RowBlock) {
    for k in 0..n {
        let dx = (first + OFFSETS[k]) + 0.5 - g.u;
        let d2 = dx * dx + g.dy * g.dy;
        let dot = dx * g.c + g.dy * g.s;
        let d = d2.sqrt();
        let cross = g.c * g.dy - g.s * dx;
        let reach = cross.abs();
        let candidate = (d2 <= g.e2) & (dot >= g.cos_half * d - 1e-9);
        let centre = d2 == 0.0;
        let inside = (dot > 0.0) & (reach <= dot * g.tan_in);
        let outside = (dot <= 0.0) | (reach >= dot * g.tan_out);
        let code = if centre {
            2
        } else if inside {
            1
        } else if outside {
            0
        } else {
            3
        };
        out.class[k] = if candidate { code } else { 0 };
        out.dist[k] = d;
        out.dxs[k] = dx;
        out.angle[k] = cross / dot;
    }
    for t in &mut out.angle[..n] {
        *t = atan_small(*t);
    }
}

/// Defines `$wide(args)`, the function `$base(args)` (which must be `#[inline(always)]`)
/// compiled also for AVX-512 and for AVX2 and chosen by [`vector_level`] at run time, and
/// `$at(level, args)`, the variant of `level` (at most what the processor has: a higher level
/// takes the baseline).
macro_rules! widened {
    ($(#[$meta:meta])* fn $wide:ident, $at:ident = $base:ident($($arg:ident: $ty:ty),* $(,)?)) => {
        $(#[$meta])*
        #[inline(always)]
        fn $wide($($arg: $ty),*) {
            $at(vector_level(), $($arg),*)
        }

        /// The variant of `level` of the function above (see [`widened`]).
        #[inline(always)]
        #[allow(dead_code)] // outside the tests, only through the function above
        fn $at(level: VectorLevel, $($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                ///
                /// The processor must have AVX-512 F, VL and DQ, and AVX2.
                #[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq")]
                unsafe fn avx512($($arg: $ty),*) {
                    $base($($arg),*)
                }
                /// # Safety
                ///
                /// The processor must have AVX2.
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) {
                    $base($($arg),*)
                }
                if (level as u8) <= (detected_level() as u8) {
                    match level {
                        // SAFETY: the processor has the features (detected_level).
                        VectorLevel::Avx512 => return unsafe { avx512($($arg),*) },
                        // SAFETY: as above.
                        VectorLevel::Avx2 => return unsafe { avx2($($arg),*) },
                        VectorLevel::Baseline => {}
                    }
                }
            }
            $base($($arg),*)
        }
    };
}

widened! {
    /// [`classify`] in the widest vectors this processor has (AVX-512, else AVX2, else the
    /// baseline build's two lanes of SSE2 or another architecture's): the same results to the
    /// bit (see [`classify`]).
    fn classify_wide, classify_at = classify(g: &Geometry, first: f64, n: usize, out: &mut RowBlock)
}

/// The vector instructions the kernels' wide variants may use on this processor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum VectorLevel {
    Baseline,
    Avx2,
    Avx512,
}

/// What this processor has, found once; `MAPBENCH_VECTORS=baseline` (or `avx2`) caps it, for
/// comparing the variants (any other value, or none, leaves the processor's best).
pub(crate) fn vector_level() -> VectorLevel {
    static LEVEL: std::sync::OnceLock<VectorLevel> = std::sync::OnceLock::new();
    *LEVEL.get_or_init(|| {
        let cap = match std::env::var("MAPBENCH_VECTORS").as_deref() {
            Ok("baseline") => VectorLevel::Baseline,
            Ok("avx2") => VectorLevel::Avx2,
            _ => VectorLevel::Avx512,
        };
        let found = detected_level();
        if (cap as u8) < (found as u8) {
            cap
        } else {
            found
        }
    })
}

#[cfg(target_arch = "x86_64")]
fn detected_level() -> VectorLevel {
    if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx2")
    {
        VectorLevel::Avx512
    } else if std::arch::is_x86_feature_detected!("avx2") {
        VectorLevel::Avx2
    } else {
        VectorLevel::Baseline
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detected_level() -> VectorLevel {
    VectorLevel::Baseline
}

/// The cells of a cone's row `c0..=c1` (indices from `base`), as [`cone_cells`] visits them
/// with `ANGLE` and `FAST` where [`atan_small`] holds, in two passes per block of cells: a
/// pass without branches ([`classify`], in the processor's widest vectors) works out every
/// cell's distance, angle and class (outside, inside, at the sensor, or undecided); then the
/// cells inside are visited and the undecided ones (within a relative 1e-9 of the cone's edge)
/// take `atan2` as in [`cone_cells`]. The same cells with the same `d` and `a` as
/// [`cone_cells`]'s loop (the expressions are the same; tested).
#[inline(always)]
fn row_fast(g: &Geometry, base: usize, c0: usize, c1: usize, half: f64, f: &mut impl ConeSink) {
    let mut block = RowBlock::new();
    let mut start = c0;
    while start <= c1 {
        let n = (c1 + 1 - start).min(ROW_BLOCK);
        classify_wide(g, start as i64 as f64, n, &mut block);
        f.block(base + start, &block, n);
        for k in 0..n {
            let code = block.class[k];
            if code == 0 {
                continue;
            }
            let (index, d, dx) = (base + start + k, block.dist[k], block.dxs[k]);
            match code {
                1 => f.block_cell(k, index, d, block.angle[k], dx, g.dy),
                2 => f.block_cell(k, index, d, 0.0, dx, g.dy),
                _ => {
                    let cross = g.c * g.dy - g.s * dx;
                    let dot = dx * g.c + g.dy * g.s;
                    let a = cross.atan2(dot);
                    if a.abs() <= half {
                        f.cell(index, d, a, dx, g.dy);
                    }
                }
            }
        }
        start += n;
    }
}

/// The largest `|t|` for which [`atan_small`] holds.
const ATAN_SMALL_MAX: f64 = 0.66;

/// `atan(t)` for `|t| <= 0.66`, by the rational approximation of S. L. Moshier's Cephes Math
/// Library (`atan.c`, 1984-2000): `atan(t) = t + t^3 P(t^2) / Q(t^2)` with `P` of degree 4 and
/// `Q` of degree 5 (monic), peak relative error 2.6e-18 in exact arithmetic; in `f64` it is
/// within a few units in the last place of `f64::atan` (test `atan_small_is_atan`) and costs a
/// fraction of `atan2`. Not for `|t| > 0.66` (Cephes reduces those first; the cone never needs
/// it).
#[inline(always)]
fn atan_small(t: f64) -> f64 {
    let z = t * t;
    let p = (((-8.750_608_600_031_904e-1 * z - 1.615_753_718_733_365e1) * z
        - 7.500_855_792_314_705e1)
        * z
        - 1.228_866_684_490_136e2)
        * z
        - 6.485_021_904_942_025e1;
    let q = ((((z + 2.485_846_490_142_306e1) * z + 1.650_270_098_316_988_5e2) * z
        + 4.328_810_604_912_903e2)
        * z
        + 4.853_903_996_359_137e2)
        * z
        + 1.945_506_571_482_614e2;
    t + t * z * (p / q)
}

/// The cells whose centres lie in `[lo, hi]` along an axis of `n` cells, or `None`.
fn span(lo: f64, hi: f64, n: usize) -> Option<(usize, usize)> {
    // Rounding without a call into libm (baseline x86-64 has no rounding instruction); the
    // same whole numbers (at most the sign of a zero differs, which the conversion drops).
    let a = crate::raycast::ceil(lo - 0.5).max(0.0);
    let b = crate::raycast::floor(hi - 0.5).min(n as f64 - 1.0);
    (a <= b).then_some((a as usize, b as usize))
}

/// Calls `f(index, s)` for every cell whose centre lies within `half_width` of the ray from
/// the sensor at `pose`, at a distance `s` in `[0, extent]` along it, each once, line by line
/// along the ray's major axis (rows for a ray nearer the `u` axis, else columns).
///
/// The cells are those of the beam's strip, traversed line by line: each line of the ray's
/// bounding box is cut to the span where the strip (`|cross| <= half_width`) and the slab (`0
/// <= s <= extent`) meet (both are linear in the column for a fixed row), widened by a small
/// slack, and the cells of the span are tested exactly, so the cells and their `s` are those of
/// a test of every cell of the box (the kernel before, kept as a test reference), for about
/// `2 half_width + 1` cells per cell of the ray's length instead of the box's area.
fn ray_cells(
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    half_width: f64,
    extent: f64,
    mut f: impl FnMut(usize, f64),
) {
    ray_spans(rows, cols, pose, half_width, extent, |span| {
        let Span {
            base,
            stride,
            a,
            b,
            dy,
            u,
            c,
            s,
        } = span;
        for k in a..=b {
            let dx = k as f64 + 0.5 - u;
            let along = dx * c + dy * s;
            if along >= 0.0 && along <= extent && (c * dy - s * dx).abs() <= half_width {
                f(base + k * stride, along);
            }
        }
    });
}

/// The candidate cells of one line of a ray's strip ([`ray_spans`]): cells `k` in `a..=b` of
/// the line, at flat index `base + k stride`, the cell's centre offset `(k + 0.5 - u, dy)`
/// from the sensor in the line's frame, where the ray runs along the unit vector `(c, s)`. A
/// cell is the ray's when its centre's `along = dx c + dy s` lies in `[0, extent]` and its
/// `|c dy - s dx|` is at most the half width: [`ray_cells`]'s test, which the caller makes.
#[derive(Clone, Copy)]
struct Span {
    base: usize,
    stride: usize,
    a: usize,
    b: usize,
    dy: f64,
    u: f64,
    c: f64,
    s: f64,
}

/// Calls `f` with the candidate span of every line of the ray's strip ([`ray_cells`]'s
/// cells, before their exact test), line by line along the ray's major axis.
#[inline(always)]
fn ray_spans(
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    half_width: f64,
    extent: f64,
    mut f: impl FnMut(Span),
) {
    let (u, v, h) = pose;
    let (s, c) = h.sin_cos();
    // Lines along the ray's major axis: rows for a ray nearer the u axis, columns otherwise
    // (the same cells and `s`: the transposed tests are the same sums and products).
    if s.abs() <= c.abs() {
        strip_lines(
            rows,
            cols,
            (u, v, c, s),
            half_width,
            extent,
            |r, a, b, dy| {
                f(Span {
                    base: r * cols,
                    stride: 1,
                    a,
                    b,
                    dy,
                    u,
                    c,
                    s,
                })
            },
        );
    } else {
        strip_lines(
            cols,
            rows,
            (v, u, s, c),
            half_width,
            extent,
            |col, a, b, dy| {
                f(Span {
                    base: col,
                    stride: cols,
                    a,
                    b,
                    dy,
                    u: v,
                    c: s,
                    s: c,
                })
            },
        );
    }
}

/// The laser's log-odds update of the cells of one span ([`Span`]) on a grid narrower than a
/// window ([`laser_ray`]'s way there): the span's cells copied into a window, updated by
/// [`LaserWindow::update`] (its idle lanes not the ray's), and copied back.
fn laser_span(l: &mut [f64], span: &Span, t: &LaserWindow) {
    let Span {
        base,
        stride,
        a,
        b,
        dy,
        u,
        c,
        s,
    } = *span;
    let mut k = a;
    while k <= b {
        let n = (b + 1 - k).min(WINDOW);
        let (mut cells, mut dx, mut mine) = ([0.0; WINDOW], [0.0; WINDOW], [false; WINDOW]);
        for q in 0..n {
            cells[q] = l[base + (k + q) * stride];
            dx[q] = (k + q) as i64 as f64 + 0.5 - u;
            mine[q] = true;
        }
        t.update(&mut cells, &dx, &[dy; WINDOW], &mine, (c, s));
        for (q, &cell) in cells[..n].iter().enumerate() {
            l[base + (k + q) * stride] = cell;
        }
        k += n;
    }
}

/// Cells of a grid row that [`laser_ray`] updates at once.
const WINDOW: usize = 8;

/// The laser's log-odds update of one ray (the cell-by-cell one over [`ray_cells`], to the
/// bit) in windows of
/// [`WINDOW`] contiguous cells of a grid row, each a few vector instructions: for a ray nearer
/// the `u` axis, its lines are rows and a window covers up to 8 cells of a line's span; for one
/// nearer the `v` axis, its lines are columns, and a window covers a row of a group of 8
/// consecutive lines, from the lowest to the highest candidate row of the group. Every cell of
/// a window takes [`ray_cells`]' exact test (a cell outside the lines' candidate spans fails
/// it: the spans hold every cell that passes), and each cell of the ray is assigned to one
/// window only, so it is updated once. Grids narrower than a window take [`laser_span`].
#[inline(always)]
fn laser_ray(l: &mut [f64], rows: usize, cols: usize, pose: (f64, f64, f64), m: &LaserTerms) {
    let (u, v, h) = pose;
    let (s, c) = h.sin_cos();
    let (half_width, extent) = (m.half_width, m.extent);
    if cols < WINDOW {
        let t = LaserWindow::new(m);
        ray_spans(rows, cols, pose, half_width, extent, |span| {
            laser_span(l, &span, &t)
        });
        return;
    }
    let t = LaserWindow::new(m);
    // The lines' spans block by block, in this function's body (no closure: a closure would be
    // compiled apart, without the wide variant's vector instructions).
    let row_major = s.abs() <= c.abs();
    let prepared = if row_major {
        strip_prepare(rows, cols, (u, v, c, s), half_width, extent)
    } else {
        strip_prepare(cols, rows, (v, u, s, c), half_width, extent)
    };
    let Some((bounds, r0, r1)) = prepared else {
        return;
    };
    let mut spans = LineSpans::new();
    // Lines are columns: the group of WINDOW lines being gathered, (first column, rows lo..=hi).
    let mut group: Option<(usize, usize, usize)> = None;
    let mut start = r0;
    while start <= r1 {
        let n = (r1 + 1 - start).min(ROW_BLOCK);
        strip_bounds(&bounds, start as i64 as f64, n, &mut spans);
        for j in 0..n {
            let (a, b) = (spans.a[j], spans.b[j]);
            if b < a {
                continue;
            }
            let (line, a, b) = (start + j, a as usize, b as usize);
            if row_major {
                let dy = spans.dy[j];
                let mut k = a;
                while k <= b {
                    let first = k.min(cols - WINDOW);
                    let hi = b.min(first + WINDOW - 1);
                    let mut dx = [0.0; WINDOW];
                    let mut mine = [false; WINDOW];
                    let at = first as i64 as f64;
                    for q in 0..WINDOW {
                        dx[q] = (at + OFFSETS[q]) + 0.5 - u;
                        mine[q] = (first + q >= k) & (first + q <= hi);
                    }
                    let i = line * cols + first;
                    t.update(&mut l[i..i + WINDOW], &dx, &[dy; WINDOW], &mine, (c, s));
                    k = hi + 1;
                }
            } else {
                // Groups of WINDOW columns from the strip's first line r0.
                let g0 = r0 + (line - r0) / WINDOW * WINDOW;
                group = match group {
                    Some((g, lo, hi)) if g == g0 => Some((g, lo.min(a), hi.max(b))),
                    Some(done) => {
                        t.columns(l, cols, done, (u, v), (s, c));
                        Some((g0, a, b))
                    }
                    None => Some((g0, a, b)),
                };
            }
        }
        start += n;
    }
    if let Some(done) = group {
        t.columns(l, cols, done, (u, v), (s, c));
    }
}

/// One laser reading's constants of [`laser_ray`]'s windows, the model's tests with the
/// reading-wide ones folded in: no cell is in the band of a no-echo reading (`band = -1`:
/// `|along - R| < -1` never holds), nor within the limit off the axis (`limit = -inf`).
struct LaserWindow {
    extent: f64,
    half_width: f64,
    min_range: f64,
    limit: f64,
    r: f64,
    band: f64,
    l_occ: f64,
    l_free: f64,
    weight: f64,
    l_max: f64,
}

impl LaserWindow {
    fn new(m: &LaserTerms) -> LaserWindow {
        LaserWindow {
            extent: m.extent,
            half_width: m.half_width,
            min_range: m.min_range,
            limit: if m.cone { m.limit } else { f64::NEG_INFINITY },
            r: m.r,
            band: if m.echo { m.half_thickness } else { -1.0 },
            l_occ: m.l_occ,
            l_free: m.l_free,
            weight: m.weight,
            l_max: m.l_max,
        }
    }

    /// The windows of a group of WINDOW lines that are columns `g0..g0 + WINDOW` of the grid
    /// (a ray nearer the `v` axis), one per grid row from `lo` to `hi`: the strip's frame is
    /// the grid's transposed, its line offset `dy = col + 0.5 - u`, its cells' `dx = row + 0.5 -
    /// v`, its direction `(s, c)`.
    #[inline(always)]
    fn columns(
        &self,
        l: &mut [f64],
        cols: usize,
        (g0, lo, hi): (usize, usize, usize),
        (u, v): (f64, f64),
        sc: (f64, f64),
    ) {
        let first = g0.min(cols - WINDOW);
        let mut dy = [0.0; WINDOW];
        let mut mine = [false; WINDOW];
        let at = first as i64 as f64;
        for q in 0..WINDOW {
            dy[q] = (at + OFFSETS[q]) + 0.5 - u;
            mine[q] = (first + q >= g0) & (first + q < g0 + WINDOW);
        }
        for row in lo..=hi {
            let dx = row as i64 as f64 + 0.5 - v;
            let i = row * cols + first;
            self.update(&mut l[i..i + WINDOW], &[dx; WINDOW], &dy, &mine, sc);
        }
    }

    /// The window's cells `cells[j]` at offsets `(dx[j], dy[j])` in the strip's frame (the ray
    /// along `(c, s)`): `clamp(l + weight inc)` for those of `mine` inside the ray, the others
    /// as they are. The expressions of [`ray_cells`]' test and of
    /// [`models::inverse_range_sensor_model`], in the same order.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // one index over four arrays, which LLVM vectorises
    fn update(
        &self,
        cells: &mut [f64],
        dx: &[f64; WINDOW],
        dy: &[f64; WINDOW],
        mine: &[bool; WINDOW],
        (c, s): (f64, f64),
    ) {
        let cells: &mut [f64; WINDOW] = cells.try_into().expect("a window of WINDOW cells");
        for j in 0..WINDOW {
            let (dx, dy, old) = (dx[j], dy[j], cells[j]);
            let along = dx * c + dy * s;
            let inside = mine[j]
                & (along >= 0.0)
                & (along <= self.extent)
                & ((c * dy - s * dx).abs() <= self.half_width);
            let zero = (along < self.min_range) | (along > self.limit);
            let free = if along <= self.r { self.l_free } else { 0.0 };
            let inc = if (along - self.r).abs() < self.band {
                self.l_occ
            } else {
                free
            };
            let inc = if zero { 0.0 } else { inc };
            let new = (old + self.weight * inc).clamp(-self.l_max, self.l_max);
            cells[j] = if inside { new } else { old };
        }
    }
}

widened! {
    /// [`laser_ray`] in the widest vectors this processor has (see [`widened`]).
    fn laser_ray_wide, laser_ray_at = laser_ray(
        l: &mut [f64],
        rows: usize,
        cols: usize,
        pose: (f64, f64, f64),
        m: &LaserTerms,
    )
}

/// One laser reading's constants: [`models::inverse_range_sensor_model`]'s
/// (`cone` its test of the axis, `limit = min(max_range, R + thickness / 2)`), the strip's
/// extent and half width, and the reading's weight.
/// ([`laser_ray`] folds them into its [`LaserWindow`] itself: built by the caller and passed in,
/// the window loop measured 1.1-1.2x slower.)
struct LaserTerms {
    cone: bool,
    min_range: f64,
    limit: f64,
    echo: bool,
    r: f64,
    half_thickness: f64,
    l_occ: f64,
    l_free: f64,
    weight: f64,
    l_max: f64,
    extent: f64,
    half_width: f64,
}

impl LaserTerms {
    fn new(p: &Params, r: f64, echo: bool, weight: f64, extent: f64, half_width: f64) -> Self {
        LaserTerms {
            cone: 0.0f64 <= p.beam_width / 2.0,
            min_range: p.min_range,
            limit: p.max_range.min(r + p.thickness / 2.0),
            echo,
            r,
            half_thickness: p.thickness / 2.0,
            l_occ: p.l_occ,
            l_free: p.l_free,
            weight,
            l_max: p.l_max,
            extent,
            half_width,
        }
    }
}

/// [`ray_spans`] on lines `0..lines` (a coordinate `y`, the line's centre at `line + 0.5`) of
/// `n` cells each (`x`), for the ray from `(x, y)` along the unit vector `(c, s)`: calls
/// `f(line, a, b, dy)` with the candidate cells `a..=b` of each line that may hold a cell whose
/// centre `(k + 0.5, line + 0.5)` lies within `half_width` of the ray and at `t` in `[0,
/// extent]` along it (every such cell is a candidate), `dy = line + 0.5 - y`.
#[inline(always)]
fn strip_lines(
    lines: usize,
    n: usize,
    ray: (f64, f64, f64, f64),
    half_width: f64,
    extent: f64,
    mut f: impl FnMut(usize, usize, usize, f64),
) {
    let Some((t, r0, r1)) = strip_prepare(lines, n, ray, half_width, extent) else {
        return;
    };
    let mut spans = LineSpans::new();
    let mut start = r0;
    while start <= r1 {
        let n = (r1 + 1 - start).min(ROW_BLOCK);
        strip_bounds_wide(&t, start as i64 as f64, n, &mut spans);
        for j in 0..n {
            let (a, b) = (spans.a[j], spans.b[j]);
            if b >= a {
                f(start + j, a as usize, b as usize, spans.dy[j]);
            }
        }
        start += n;
    }
}

/// [`strip_lines`]' constraints of the ray and its lines `r0..=r1` (`None`: the ray's box
/// misses the grid).
#[inline(always)]
fn strip_prepare(
    lines: usize,
    n: usize,
    (u, v, c, s): (f64, f64, f64, f64),
    half_width: f64,
    extent: f64,
) -> Option<(StripBounds, usize, usize)> {
    let (rows, cols) = (lines, n);
    let (u1, v1) = (u + extent * c, v + extent * s);
    let (c0, c1) = span(u.min(u1) - half_width, u.max(u1) + half_width, cols)?;
    let (r0, r1) = span(v.min(v1) - half_width, v.max(v1) + half_width, rows)?;
    const SLACK: f64 = 1e-6;
    // Each constraint `k dx <= m0 + m1 dy` bounds dx on one side for a row (k != 0), at
    // `(m0 + m1 dy) / k`, widened by the slack (and computed with the reciprocal of `k`:
    // the bound is only a candidate, the exact test below decides), or decides the row.
    let constraints = [
        (-c, 0.0, s),         // along = dx c + dy s >= 0
        (c, extent, -s),      // along <= extent
        (-s, half_width, -c), // cross = c dy - s dx <= half_width
        (s, half_width, c),   // cross >= -half_width
    ];
    // At most two of each kind (one per pair of opposite constraints); the unused ones are
    // neutral: a lower bound of -inf, an upper bound of +inf, a fixed test that always holds.
    let mut t = StripBounds {
        lower: [(f64::NEG_INFINITY, 0.0, 1.0); 2],
        upper: [(f64::INFINITY, 0.0, 1.0); 2],
        fixed: [(f64::INFINITY, 0.0); 2],
        box0: c0 as f64 + 0.5 - u,
        box1: c1 as f64 + 0.5 - u,
        u,
        v,
        c0: c0 as i64,
        c1: c1 as i64,
    };
    let (mut nl, mut nu, mut nf) = (0, 0, 0);
    for (k, m0, m1) in constraints {
        if k > 0.0 {
            t.upper[nu] = (m0 + SLACK, m1, 1.0 / k);
            nu += 1;
        } else if k < 0.0 {
            t.lower[nl] = (m0 + SLACK, m1, 1.0 / k);
            nl += 1;
        } else {
            t.fixed[nf] = (m0, m1);
            nf += 1;
        }
    }
    Some((t, r0, r1))
}

/// [`strip_lines`]' constraints of one ray: per line, the lower and upper bounds `(m0 + m1
/// dy) inv` of the cells' `dx` and the tests `m0 + m1 dy >= -SLACK` that decide a whole line
/// (see there), the box's first and last cell centres `box0`, `box1` (offsets from `u`), the
/// ray's origin `(u, v)` and the box's first and last cells.
struct StripBounds {
    lower: [(f64, f64, f64); 2],
    upper: [(f64, f64, f64); 2],
    fixed: [(f64, f64); 2],
    box0: f64,
    box1: f64,
    u: f64,
    v: f64,
    c0: i64,
    c1: i64,
}

/// Of a block of lines: each line's candidate cells `a..=b` (`b < a`: none) and `dy`.
struct LineSpans {
    a: [i64; ROW_BLOCK],
    b: [i64; ROW_BLOCK],
    dy: [f64; ROW_BLOCK],
}

impl LineSpans {
    fn new() -> LineSpans {
        LineSpans {
            a: [0; ROW_BLOCK],
            b: [0; ROW_BLOCK],
            dy: [0.0; ROW_BLOCK],
        }
    }
}

/// [`strip_lines`]' candidate span of each of the `n <= ROW_BLOCK` lines from line `first`,
/// without branches so that the compiler vectorises it: the same bounds, in the same
/// arithmetic, as a loop over the constraints line by line (the neutral constraints change
/// nothing: `max` and `min` are exact).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index over three arrays, which LLVM vectorises
fn strip_bounds(t: &StripBounds, first: f64, n: usize, out: &mut LineSpans) {
    const SLACK: f64 = 1e-6;
    for j in 0..n {
        // (first + j) as f64 + 0.5 - v, exactly (see OFFSETS).
        let dy = (first + OFFSETS[j]) + 0.5 - t.v;
        let mut skip = false;
        for &(m0, m1) in &t.fixed {
            skip |= m0 + m1 * dy < -SLACK;
        }
        let (mut x0, mut x1) = (t.box0, t.box1);
        for &(m0, m1, inv) in &t.lower {
            x0 = x0.max((m0 + m1 * dy) * inv);
        }
        for &(m0, m1, inv) in &t.upper {
            x1 = x1.min((m0 + m1 * dy) * inv);
        }
        skip |= x0 > x1 + 2.0 * SLACK;
        // The candidate cells, by truncation (at most one cell wider than the span of cell
        // centres in [x0, x1], which the exact test trims).
        let a = ((t.u + x0 - SLACK - 0.5) as i64).max(t.c0);
        let b = ((t.u + x1 + SLACK + 0.5) as i64).min(t.c1);
        out.a[j] = a;
        out.b[j] = if skip { a - 1 } else { b };
        out.dy[j] = dy;
    }
}

widened! {
    /// [`strip_bounds`] in the widest vectors this processor has (see [`widened`]).
    fn strip_bounds_wide, strip_bounds_at = strip_bounds(
        t: &StripBounds,
        first: f64,
        n: usize,
        out: &mut LineSpans,
    )
}

/// What the builder keeps per cell.
#[derive(Debug, Clone)]
enum State {
    MoravecElfes {
        emp: Vec<f64>,
        occ: Vec<f64>,
        /// Scratch: the beam front of the current reading, `(cell, pO')`.
        front: Vec<(usize, f64)>,
    },
    LogOdds {
        l: Vec<f64>,
    },
    Konolige {
        l: Vec<f64>,
        /// The pose buckets, `pose_buckets x range_bands` values per cell, bin-major (bin `b`
        /// of cell `i` at `b n + i`, `n` cells); empty when off.
        buckets: Vec<f32>,
        /// Scratch: the cells of the current reading's cone.
        cone: Vec<ArcCell>,
    },
}

/// One cell of a Konolige reading's cone, from the first pass over the cone.
#[derive(Debug, Clone, Copy)]
struct ArcCell {
    index: usize,
    /// Its pose bucket (0 without buckets).
    bin: usize,
    /// `F_i(D)` and `p_i(D)` of [`models::konolige_first_return`].
    f: f64,
    dens: f64,
    /// Its hazard at the reading under the current map, `P_i p_i(D) / (1 - P_i F_i(D))`.
    hazard: f64,
}

/// The state of one map being built by one paradigm; see the module documentation.
#[derive(Debug, Clone)]
pub struct GridBuilder {
    kind: Paradigm,
    rows: usize,
    cols: usize,
    params: Params,
    state: State,
    /// Whether the reference kernel runs ([`GridBuilder::reference`]).
    reference: bool,
    /// The fast kernel's tables of Matthies and Elfes's model.
    matthies: Option<Box<tables::MatthiesTables>>,
}

impl GridBuilder {
    /// An empty map (every cell unknown) of `rows x cols` cells built by `kind` with `params`
    /// overriding its defaults (see [`Params::resolve`]).
    pub fn new(kind: Paradigm, rows: usize, cols: usize, params: &[(&str, f64)]) -> Result<Self> {
        let params = Params::resolve(kind, params)?;
        let n = rows
            .checked_mul(cols)
            .filter(|&n| n <= isize::MAX as usize / 8)
            .ok_or_else(|| Error::TooLarge(format!("a {rows} x {cols} grid is too large")))?;
        let state = match kind {
            Paradigm::MoravecElfes => State::MoravecElfes {
                // Zeroed memory, as vec![0.0; n] is: the pages of cells no reading reaches are
                // never written.
                emp: zeroed(n, "the Moravec-Elfes map's empty evidence")?,
                occ: zeroed(n, "the Moravec-Elfes map's occupied evidence")?,
                front: Vec::new(),
            },
            Paradigm::Konolige => {
                let bins = params.pose_buckets as usize * params.range_bands as usize;
                let bins = if params.pose_buckets == 0.0 { 0 } else { bins };
                let len = n
                    .checked_mul(bins)
                    .filter(|&m| m <= isize::MAX as usize / 4);
                let len = len.ok_or_else(|| {
                    Error::TooLarge(format!("{bins} pose buckets on {rows} x {cols} cells"))
                })?;
                State::Konolige {
                    l: zeroed(n, "the map's log-odds")?,
                    buckets: zeroed(len, "Konolige's pose buckets")?,
                    cone: Vec::new(),
                }
            }
            _ => State::LogOdds {
                l: zeroed(n, "the map's log-odds")?,
            },
        };
        Ok(GridBuilder {
            kind,
            rows,
            cols,
            params,
            state,
            reference: false,
            matthies: (kind == Paradigm::MatthiesElfes)
                .then(|| Box::new(tables::MatthiesTables::new(&params))),
        })
    }

    /// This builder with the reference kernel: the closed-form models and libm's `atan2` for
    /// every cell, as the kernels were before the fast path (issue 13). Slower; the fast
    /// kernel is tested against it (within the tolerances the tests state).
    pub fn reference(mut self) -> Self {
        self.reference = true;
        self
    }

    /// The paradigm.
    pub fn kind(&self) -> Paradigm {
        self.kind
    }

    /// The resolved parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Integrates readings in order: reading `i` is the range `ranges[i]` [cells] of the sensor
    /// at `sensors[i] = (u, v, heading)` (cells, radians, grid frame), with no echo when
    /// `no_echo[i]`.
    ///
    /// # Panics
    ///
    /// When the slices differ in length, or a pose or range is not finite or a range is
    /// negative (the bindings check these first).
    pub fn integrate(&mut self, sensors: &[(f64, f64, f64)], ranges: &[f64], no_echo: &[bool]) {
        self.integrate_weighted(sensors, ranges, no_echo, None);
    }

    /// [`GridBuilder::integrate`] with a confidence `weights[i]` in `[0, 1]` per reading (all
    /// 1 when `None`, which is [`GridBuilder::integrate`]): the reading counts as a reading that
    /// is specular with probability `1 - weights[i]`. For Konolige's paradigm that is its
    /// mixture, `w <- 1 - (1 - w) c`; the other paradigms have no specular model and scale the
    /// reading's evidence by `c`: the log-odds increments (a tempered likelihood), and
    /// Moravec-Elfes's `pE` and `pO''`. A weight of 0 leaves the map as it is.
    ///
    /// # Panics
    ///
    /// As [`GridBuilder::integrate`], and when a weight is not in `[0, 1]` or the weights differ
    /// in length from the readings.
    pub fn integrate_weighted(
        &mut self,
        sensors: &[(f64, f64, f64)],
        ranges: &[f64],
        no_echo: &[bool],
        weights: Option<&[f64]>,
    ) {
        assert!(
            sensors.len() == ranges.len() && ranges.len() == no_echo.len(),
            "sensors, ranges and no_echo differ in length"
        );
        if let Some(w) = weights {
            assert_eq!(w.len(), ranges.len(), "weights differ in length");
        }
        for (k, ((&pose, &r), &none)) in sensors.iter().zip(ranges).zip(no_echo).enumerate() {
            let c = weights.map_or(1.0, |w| w[k]);
            assert!(
                (0.0..=1.0).contains(&c),
                "weight must be in [0, 1], got {c}"
            );
            assert!(
                pose.0.is_finite() && pose.1.is_finite() && pose.2.is_finite(),
                "pose must be finite, got {pose:?}"
            );
            assert!(
                r.is_finite() && r >= 0.0,
                "range must be finite and >= 0, got {r}"
            );
            let r = if none {
                self.params.max_range
            } else {
                r.min(self.params.max_range)
            };
            if c > 0.0 {
                if self.reference {
                    self.reading::<false>(pose, r, !none, c);
                } else {
                    self.reading::<true>(pose, r, !none, c);
                }
            }
        }
    }

    fn reading<const FAST: bool>(&mut self, pose: (f64, f64, f64), r: f64, echo: bool, c: f64) {
        let (rows, cols, kind) = (self.rows, self.cols, self.kind);
        let p = self.params;
        let half = p.beam_width / 2.0;
        let matthies = self.matthies.as_deref();
        match &mut self.state {
            State::MoravecElfes { emp, occ, front } => {
                let extent = (r + p.range_error).min(p.max_range);
                front.clear();
                let inv = (
                    1.0 / (r - p.range_error - p.min_range),
                    1.0 / p.range_error,
                    1.0 / (half * half),
                );
                let mut sink = MoravecCone::<FAST> {
                    emp,
                    front,
                    sum: 0.0,
                    p: &p,
                    echo,
                    terms: MoravecTerms {
                        min_range: p.min_range,
                        half: p.beam_width / 2.0,
                        end: r - p.range_error,
                        r,
                        range_error: p.range_error,
                        inv,
                        c,
                    },
                    po: [0.0; ROW_BLOCK],
                    done: [0; ROW_BLOCK],
                };
                cone_cells::<true, FAST>(rows, cols, pose, half, extent, &mut sink);
                let MoravecCone { front, sum, .. } = sink;
                if sum > 0.0 {
                    for &(i, po) in front.iter() {
                        let q = c * (po / sum);
                        occ[i] += q - occ[i] * q;
                    }
                }
            }
            State::LogOdds { l } => {
                let clamp = |x: f64| x.clamp(-p.l_max, p.l_max);
                match kind {
                    Paradigm::MatthiesElfes => {
                        let extent = if echo {
                            (r + p.band_offset + p.thickness + 3.0 * p.sigma_range).min(p.max_range)
                        } else {
                            p.max_range
                        };
                        let blind = if echo || p.blind_zone == 0.0 {
                            0.0
                        } else {
                            blind_zone_occupancy(l, rows, cols, pose, &p)
                        };
                        if blind >= 1.0 {
                            return;
                        }
                        // The model is clamped to [p_min, p_max] on much of the cone: the
                        // logits of the two ends are worked out once.
                        let ends = (logit(p.p_min), logit(p.p_max));
                        let mut sink = MatthiesCone::<FAST> {
                            l,
                            tables: if FAST { matthies } else { None },
                            p: &p,
                            r,
                            echo,
                            ends,
                            blind,
                            c,
                            front_terms: matthies
                                .filter(|_| FAST)
                                .map(|t| MatthiesFront::new(t, &p, r, echo, ends.0)),
                            front_inc: [0.0; ROW_BLOCK],
                            front: [0; ROW_BLOCK],
                        };
                        cone_cells::<true, FAST>(rows, cols, pose, half, extent, &mut sink);
                    }
                    Paradigm::LogOddsSonar => {
                        let extent = (r + p.thickness / 2.0).min(p.max_range);
                        let mut sink = LogOddsCone::<FAST> {
                            l,
                            p: &p,
                            r,
                            echo,
                            c,
                            terms: LogOddsTerms::new(&p, r, echo, c),
                            done: [false; ROW_BLOCK],
                        };
                        // With the angles (the fast row pass and its vector update): the
                        // model reads the angle only to test it against the cone, which every
                        // cell handed over passes, so the cells and increments are those of
                        // the pass without angles.
                        cone_cells::<true, FAST>(rows, cols, pose, half, extent, &mut sink);
                    }
                    Paradigm::LogOddsLaser => {
                        let extent = (r + p.thickness / 2.0).min(p.max_range);
                        let half_width = p.ray_width / 2.0;
                        if FAST {
                            let m = LaserTerms::new(&p, r, echo, c, extent, half_width);
                            laser_ray_wide(l, rows, cols, pose, &m);
                        } else {
                            ray_cells(rows, cols, pose, half_width, extent, |i, s| {
                                let inc = models::inverse_range_sensor_model(s, 0.0, r, echo, &p);
                                l[i] = clamp(l[i] + c * inc);
                            });
                        }
                    }
                    Paradigm::MoravecElfes | Paradigm::Konolige => {
                        unreachable!("{kind:?} has its own state")
                    }
                }
            }
            State::Konolige { l, buckets, cone } => {
                konolige_reading::<FAST>(l, buckets, cone, (rows, cols), pose, r, echo, c, &p);
            }
        }
    }

    /// The map, `rows x cols` probabilities of occupancy in `[0, 1]` in row-major order, 0.5
    /// for unknown (untouched) cells; see the module documentation.
    ///
    /// # Errors
    /// [`Error::TooLarge`] when the map (4 bytes a cell) cannot be allocated.
    pub fn occupancy(&self) -> Result<Vec<f32>> {
        const WHAT: &str = "the occupancy map";
        match &self.state {
            State::MoravecElfes { emp, occ, .. } => {
                let mut out = mapped(emp, WHAT, |&e| e as f32)?;
                for ((o, &e), &oc) in out.iter_mut().zip(emp).zip(occ) {
                    let value = if oc >= e { oc } else { -e };
                    *o = (0.5 + value / 2.0) as f32;
                }
                Ok(out)
            }
            State::LogOdds { l } | State::Konolige { l, .. } => {
                let m = self.params.l_max;
                mapped(l, WHAT, |&x| logistic(x.clamp(-m, m)) as f32)
            }
        }
    }
}

/// The probability, from the current log-odds `l`, that a surface inside the sensor's blind
/// zone (nearer than `min_range`, where the receiver is blanked while the transducer rings
/// down) blocks the beam: the largest occupancy of the cells met by marching the beam axis
/// from the sensor to `min_range` in steps of 0.5 cells, counting only the cells the map holds
/// as occupied (`p > 0.5`; 0 when there is none): an unseen cell beside the robot's body has
/// the prior 0.5, which is no evidence of a surface there. Cells off the grid do not count.
fn blind_zone_occupancy(
    l: &[f64],
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    p: &Params,
) -> f64 {
    let (s, c) = pose.2.sin_cos();
    let mut most: f64 = 0.0;
    let mut t = 0.0;
    while t <= p.min_range {
        let (u, v) = (pose.0 + t * c, pose.1 + t * s);
        t += 0.5;
        if u >= 0.0 && v >= 0.0 && u < cols as f64 && v < rows as f64 {
            let occ = logistic(l[v as usize * cols + u as usize].clamp(-p.l_max, p.l_max));
            if occ > 0.5 {
                most = most.max(occ);
            }
        }
    }
    most
}

/// The cells of one Moravec-Elfes reading's cone as [`cone_cells`] hands them over: each
/// cell's empty evidence `pE` combined into `emp` at once, and the cells with occupied
/// evidence `pO (1 - emp)` kept in `front` (with their sum) for the normalisation after the
/// cone. In the fast kernel the cells of each block the row pass classified inside the cone are
/// first updated in vector instructions ([`moravec_block_wide`]), which leaves their `pO (1 -
/// emp)`; the visit in order then only keeps the front, so the sum is taken in the same order.
struct MoravecCone<'a, const FAST: bool> {
    emp: &'a mut [f64],
    front: &'a mut Vec<(usize, f64)>,
    sum: f64,
    p: &'a Params,
    echo: bool,
    /// The reading's constants (its range `r`, weight `c` and reciprocals among them).
    terms: MoravecTerms,
    /// Of the last block: `pO (1 - emp)` where `done` is 1 (see [`moravec_block`]).
    po: [f64; ROW_BLOCK],
    done: [u8; ROW_BLOCK],
}

impl<const FAST: bool> MoravecCone<'_, FAST> {
    #[inline(always)]
    fn keep(&mut self, i: usize, po: f64) {
        if po > 0.0 {
            self.front.push((i, po));
            self.sum += po;
        }
    }
}

impl<const FAST: bool> ConeSink for MoravecCone<'_, FAST> {
    #[inline(always)]
    fn cell(&mut self, i: usize, d: f64, a: f64, _dx: f64, _dy: f64) {
        let (p, r, echo) = (self.p, self.terms.r, self.echo);
        let (pe, po) = if FAST {
            models::moravec_elfes_fast(d, a, r, p, self.terms.inv)
        } else {
            let po = if echo {
                models::moravec_elfes_occupied(d, a, r, p)
            } else {
                0.0
            };
            (models::moravec_elfes_empty(d, a, r, p), po)
        };
        let pe = self.terms.c * pe;
        if pe > 0.0 {
            self.emp[i] += pe - self.emp[i] * pe;
        }
        if echo {
            let po = po * (1.0 - self.emp[i]);
            self.keep(i, po);
        }
    }

    #[inline(always)]
    fn block(&mut self, first: usize, block: &RowBlock, n: usize) {
        if FAST {
            let emp = &mut self.emp[first..first + n];
            moravec_block_wide(&self.terms, block, n, emp, &mut self.po, &mut self.done);
        }
    }

    #[inline(always)]
    fn block_cell(&mut self, k: usize, i: usize, d: f64, a: f64, dx: f64, dy: f64) {
        if FAST && self.done[k] != 0 {
            if self.echo {
                self.keep(i, self.po[k]);
            }
        } else {
            self.cell(i, d, a, dx, dy);
        }
    }
}

/// The constants of [`models::moravec_elfes_fast`] for one reading, and the weight `c`.
struct MoravecTerms {
    min_range: f64,
    half: f64,
    /// `R - eps`.
    end: f64,
    r: f64,
    range_error: f64,
    inv: (f64, f64, f64),
    c: f64,
}

/// For the cells of a classified block decided inside the cone (class 1; `done[k] = 1`, else
/// 0): their profiles `(pE, pO)` ([`models::moravec_elfes_fast`]'s expressions, without
/// branches), the empty evidence `c pE` combined into `emp[k]` where it is positive (`emp +=
/// pE - emp pE`, as [`MoravecCone::cell`] does; the other cells' `emp` written back as read),
/// and `po[k] = pO (1 - emp[k])` after it. Each cell's update touches only its own values, so
/// the same numbers to the bit as the cell-by-cell visit, in any vector width.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index over five arrays, which LLVM vectorises
fn moravec_block(
    t: &MoravecTerms,
    block: &RowBlock,
    n: usize,
    emp: &mut [f64],
    po: &mut [f64; ROW_BLOCK],
    done: &mut [u8; ROW_BLOCK],
) {
    let emp = &mut emp[..n];
    let (inv_span, inv_eps, inv_half2) = t.inv;
    for k in 0..n {
        let (d, a) = (block.dist[k], block.angle[k]);
        let on = block.class[k] == 1;
        let inside = (d >= t.min_range) & (a.abs() <= t.half);
        let ang = 1.0 - a * a * inv_half2;
        let x = (d - t.min_range) * inv_span;
        let pe = if (d > t.end) | (t.end <= t.min_range) {
            0.0
        } else {
            (1.0 - x * x) * ang
        };
        let y = (d - t.r) * inv_eps;
        let p_o = if (d - t.r).abs() > t.range_error {
            0.0
        } else {
            (1.0 - y * y) * ang
        };
        let (pe, p_o) = if inside { (pe, p_o) } else { (0.0, 0.0) };
        let pe = t.c * pe;
        let e = emp[k];
        let e = if on & (pe > 0.0) {
            e + (pe - e * pe)
        } else {
            e
        };
        emp[k] = e;
        po[k] = p_o * (1.0 - e);
        done[k] = on as u8;
    }
}

widened! {
    /// [`moravec_block`] in the widest vectors this processor has (see [`widened`]).
    fn moravec_block_wide, moravec_block_at = moravec_block(
        t: &MoravecTerms,
        block: &RowBlock,
        n: usize,
        emp: &mut [f64],
        po: &mut [f64; ROW_BLOCK],
        done: &mut [u8; ROW_BLOCK],
    )
}

/// The cells of one Matthies-Elfes reading's cone as [`cone_cells`] hands them over: each
/// cell's log-odds increment (the fast kernel's tables, else the model) added to its log-odds
/// and clamped. In the fast kernel the cells of each block the row pass classified are first
/// taken in vector instructions where the model is its front ([`matthies_front_wide`]: the
/// cells before the reading's band, the most of a cone), whose increment is a function of the
/// angle only; those take that increment, the same number
/// [`tables::MatthiesTables::increment`] gives.
struct MatthiesCone<'a, const FAST: bool> {
    l: &'a mut [f64],
    /// The fast kernel's tables (`None`: the reference kernel's model).
    tables: Option<&'a tables::MatthiesTables>,
    p: &'a Params,
    r: f64,
    echo: bool,
    /// `logit(p_min)`, `logit(p_max)`.
    ends: (f64, f64),
    blind: f64,
    c: f64,
    /// The reading's constants of the front pass (the fast kernel's only).
    front_terms: Option<MatthiesFront<'a>>,
    /// Of the last block: the increment where `front` is 1 (see [`matthies_front`]).
    front_inc: [f64; ROW_BLOCK],
    front: [u8; ROW_BLOCK],
}

impl<const FAST: bool> MatthiesCone<'_, FAST> {
    /// Adds the increment `inc` of cell `i` (through the blind zone's mixture).
    #[inline(always)]
    fn add(&mut self, i: usize, inc: f64) {
        let blind = self.blind;
        let inc = if blind > 0.0 {
            ((1.0 - blind) * inc.exp() + blind).ln()
        } else {
            inc
        };
        let l_max = self.p.l_max;
        self.l[i] = (self.l[i] + self.c * inc).clamp(-l_max, l_max);
    }
}

impl<const FAST: bool> ConeSink for MatthiesCone<'_, FAST> {
    #[inline(always)]
    fn cell(&mut self, i: usize, d: f64, a: f64, _dx: f64, _dy: f64) {
        let (p, r, echo, ends) = (self.p, self.r, self.echo, self.ends);
        let inc = if let Some(t) = self.tables {
            if d < p.min_range {
                0.0 // the model's 0.5: no evidence
            } else {
                t.increment(d, a, r, echo, p, ends)
            }
        } else {
            tables::logit_clamped(models::matthies_elfes(d, a, r, echo, p), p, ends)
        };
        self.add(i, inc);
    }

    #[inline(always)]
    fn block(&mut self, _first: usize, block: &RowBlock, n: usize) {
        if let Some(f) = &self.front_terms {
            matthies_front_wide(f, block, n, &mut self.front_inc, &mut self.front);
        }
    }

    #[inline(always)]
    fn block_cell(&mut self, k: usize, i: usize, d: f64, a: f64, dx: f64, dy: f64) {
        if FAST && self.front[k] != 0 {
            self.add(i, self.front_inc[k]);
        } else {
            self.cell(i, d, a, dx, dy);
        }
    }
}

/// The plain log-odds model's sink ([`models::inverse_range_sensor_model`], `l = clamp(l + c
/// inc)` a cell): in the fast kernel, the cells of each classified block decided inside the
/// cone (class 1) are updated in vector instructions first ([`log_odds_block`]: a row's block
/// is contiguous in the grid), the others (the sensor's own cell, the undecided edge cells)
/// cell by cell after; each cell is updated once, so the order is free.
struct LogOddsCone<'a, const FAST: bool> {
    l: &'a mut [f64],
    p: &'a Params,
    r: f64,
    echo: bool,
    c: f64,
    terms: LogOddsTerms,
    /// Of the last block: the cells [`log_odds_block`] has updated.
    done: [bool; ROW_BLOCK],
}

impl<const FAST: bool> ConeSink for LogOddsCone<'_, FAST> {
    #[inline(always)]
    fn cell(&mut self, i: usize, d: f64, a: f64, _dx: f64, _dy: f64) {
        let p = self.p;
        let inc = models::inverse_range_sensor_model(d, a, self.r, self.echo, p);
        self.l[i] = (self.l[i] + self.c * inc).clamp(-p.l_max, p.l_max);
    }

    #[inline(always)]
    fn block(&mut self, first: usize, block: &RowBlock, n: usize) {
        if FAST {
            let cells = &mut self.l[first..first + n];
            log_odds_block_wide(&self.terms, block, n, cells, &mut self.done);
        }
    }

    #[inline(always)]
    fn block_cell(&mut self, k: usize, i: usize, d: f64, a: f64, dx: f64, dy: f64) {
        if FAST && self.done[k] {
            return;
        }
        self.cell(i, d, a, dx, dy)
    }
}

/// One reading's constants of [`log_odds_block`]: [`models::inverse_range_sensor_model`]'s
/// tests (`half = beam_width / 2`, `limit = min(max_range, R + thickness / 2)`, `band` half
/// the thickness for an echo and -1 for none, which no `|d - R|` is below), its values, the
/// reading's weight and the clamp.
struct LogOddsTerms {
    half: f64,
    min_range: f64,
    limit: f64,
    r: f64,
    band: f64,
    l_occ: f64,
    l_free: f64,
    weight: f64,
    l_max: f64,
}

impl LogOddsTerms {
    fn new(p: &Params, r: f64, echo: bool, weight: f64) -> LogOddsTerms {
        LogOddsTerms {
            half: p.beam_width / 2.0,
            min_range: p.min_range,
            limit: p.max_range.min(r + p.thickness / 2.0),
            r,
            band: if echo { p.thickness / 2.0 } else { -1.0 },
            l_occ: p.l_occ,
            l_free: p.l_free,
            weight,
            l_max: p.l_max,
        }
    }
}

/// The update of the cells of a classified block decided inside the cone (class 1; `done[k]`
/// then, the others keep their value and take the scalar path): the model's expressions
/// without branches, the same numbers to the bit in any vector width.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index over four arrays, which LLVM vectorises
fn log_odds_block(
    t: &LogOddsTerms,
    block: &RowBlock,
    n: usize,
    cells: &mut [f64],
    done: &mut [bool; ROW_BLOCK],
) {
    let n = n.min(ROW_BLOCK).min(cells.len());
    for k in 0..n {
        let (d, a, old) = (block.dist[k], block.angle[k], cells[k]);
        let zero = (a.abs() > t.half) | (d < t.min_range) | (d > t.limit);
        let free = if d <= t.r { t.l_free } else { 0.0 };
        let inc = if (d - t.r).abs() < t.band {
            t.l_occ
        } else {
            free
        };
        let inc = if zero { 0.0 } else { inc };
        let new = (old + t.weight * inc).clamp(-t.l_max, t.l_max);
        let inside = block.class[k] == 1;
        cells[k] = if inside { new } else { old };
        done[k] = inside;
    }
}

widened! {
    /// [`log_odds_block`] in the widest vectors this processor has (see [`widened`]).
    fn log_odds_block_wide, log_odds_block_at = log_odds_block(
        t: &LogOddsTerms,
        block: &RowBlock,
        n: usize,
        cells: &mut [f64],
        done: &mut [bool; ROW_BLOCK],
    )
}

/// What [`matthies_front`] needs of one reading: where its front ends (`x = d - r` at most
/// `front`), `min_range`, the front's table (`None`: the front is `logit(p_min)` throughout)
/// from `clamp_u` on, and `logit(p_min)`.
struct MatthiesFront<'a> {
    front: f64,
    r: f64,
    min_range: f64,
    table: Option<&'a tables::Hermite>,
    clamp_u: f64,
    lo: f64,
}

impl<'a> MatthiesFront<'a> {
    #[inline(always)]
    fn new(
        t: &'a tables::MatthiesTables,
        p: &Params,
        r: f64,
        echo: bool,
        lo: f64,
    ) -> MatthiesFront<'a> {
        MatthiesFront {
            front: if echo { t.front_echo } else { t.front_none },
            r,
            min_range: p.min_range,
            table: t.front.as_ref(),
            clamp_u: t.clamp_u,
            lo,
        }
    }
}

/// For the cells of a classified block decided inside the cone (class 1) at or beyond
/// `min_range` and in the model's front (`d - r <= front`), the increment
/// [`tables::MatthiesTables::increment`] gives there: `table(a^2)` beyond `clamp_u`, else
/// `logit(p_min)`; `front[k] = 1` and `inc[k]` then, `front[k] = 0` for the other cells (they
/// take the scalar path). The same expressions as that function's and [`tables::Hermite::at`]'s,
/// without branches (the table evaluated at every cell, its value kept where it applies): the
/// same numbers to the bit in any vector width.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index over four arrays, which LLVM vectorises
fn matthies_front(
    f: &MatthiesFront,
    block: &RowBlock,
    n: usize,
    inc: &mut [f64; ROW_BLOCK],
    front: &mut [u8; ROW_BLOCK],
) {
    let Some(table) = f.table else {
        for k in 0..n {
            let (d, x) = (block.dist[k], block.dist[k] - f.r);
            inc[k] = f.lo;
            front[k] = ((block.class[k] == 1) & (d >= f.min_range) & (x <= f.front)) as u8;
        }
        return;
    };
    for k in 0..n {
        let (d, a) = (block.dist[k], block.angle[k]);
        let x = d - f.r;
        let u = a * a;
        let on = (block.class[k] == 1) & (d >= f.min_range) & (x <= f.front);
        let value = table.at_gathered(u);
        inc[k] = if u > f.clamp_u { value } else { f.lo };
        front[k] = on as u8;
    }
}

widened! {
    /// [`matthies_front`] in the widest vectors this processor has (see [`widened`]).
    fn matthies_front_wide, matthies_front_at = matthies_front(
        f: &MatthiesFront,
        block: &RowBlock,
        n: usize,
        inc: &mut [f64; ROW_BLOCK],
        front: &mut [u8; ROW_BLOCK],
    )
}

/// One reading of Konolige's paradigm (see the module documentation): the specular weight
/// from the map, then two passes over the cone, the first-return terms and hazards of every
/// cell under the map before the reading, then the updates.
#[allow(clippy::too_many_arguments)]
fn konolige_reading<const FAST: bool>(
    l: &mut [f64],
    buckets: &mut [f32],
    cone: &mut Vec<ArcCell>,
    (rows, cols): (usize, usize),
    pose: (f64, f64, f64),
    r: f64,
    echo: bool,
    c: f64,
    p: &Params,
) {
    let w = 1.0 - (1.0 - specular_weight(l, rows, cols, pose, r, p)) * c;
    if w >= 1.0 {
        return; // a reading that is surely specular: every cell keeps its evidence
    }
    let extent = if echo {
        (r + 3.0 * models::konolige_delta(r, p)).min(p.max_range)
    } else {
        p.max_range
    };
    // Beyond 1 / alpha1 a cell never returns an echo when alpha_min = 0 (alpha = 0), so the
    // reading gives it no evidence: those cells would be skipped anyway.
    let extent = if p.alpha1 > 0.0 && p.alpha_min == 0.0 {
        extent.min(1.0 / p.alpha1)
    } else {
        extent
    };
    let (bearings, bands) = (p.pose_buckets as usize, p.range_bands as usize);
    let half = p.beam_width / 2.0;
    cone.clear();
    let n = l.len();
    let mut sink = KonoligeCone::<FAST> {
        l,
        buckets,
        cone,
        total: 0.0,
        p,
        r,
        echo,
        w,
        sectors: BearingBins::new(bearings, pose.2, half),
        bins: bearings * bands,
        bands,
        band_scale: bands as f64 / p.max_range,
        terms: KonoligeTerms::new(p, r, echo, 1.0 / (half * half)),
        arc: echo && p.hit_credit == 1.0,
        occ: (logistic(-p.l_max), logistic(p.l_max)),
        n,
        alpha: [0.0; ROW_BLOCK],
        saturated: [0; ROW_BLOCK],
    };
    if p.angle_falloff > 0.0 {
        cone_cells::<true, FAST>(rows, cols, pose, half, extent, &mut sink);
    } else {
        cone_cells::<false, FAST>(rows, cols, pose, half, extent, &mut sink);
    }
    let KonoligeCone {
        cone,
        total,
        arc,
        w,
        bins,
        ..
    } = sink;
    for cell in cone.iter() {
        // The other cells' hazards: the sum less this cell's own (>= 0 whatever the rounding).
        let others = if arc {
            (total - cell.hazard).max(0.0)
        } else {
            0.0
        };
        let lambda = models::konolige_ratio(cell.f, cell.dens, others, echo, p.hazard);
        konolige_update(
            sink.l,
            sink.buckets,
            n,
            w,
            p,
            cell.index,
            cell.bin,
            lambda,
            bins,
        );
    }
}

/// The update of cell `i` (its bucket `bin`, of `bins`; `n` cells) by the ratio `lambda` of
/// a reading with specular weight `w` ([`models::konolige_mixture`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn konolige_update(
    l: &mut [f64],
    buckets: &mut [f32],
    n: usize,
    w: f64,
    p: &Params,
    i: usize,
    bin: usize,
    lambda: f64,
    bins: usize,
) {
    if lambda == 1.0 {
        return; // no evidence: the cell (and its bucket) stays as it is
    }
    if bins == 0 {
        let inc = models::konolige_mixture(lambda, w, 0.0);
        l[i] = (l[i] + inc).clamp(-p.l_max, p.l_max);
    } else {
        // Bin-major: a reading's cells mostly share a bin, so its slots lie along the rows as
        // its cells do (cell-major put every cell's 64 bytes on its own line).
        let slot = &mut buckets[bin * n + i];
        let old = *slot as f64;
        let new = models::konolige_mixture(lambda, w, old) as f32;
        l[i] += new as f64 - old;
        *slot = new;
    }
}

/// The first pass of [`konolige_reading`] over a reading's cone, as [`cone_cells`] hands its
/// cells over: every cell's first-return terms; a cell without a range density (hazard 0) is
/// updated at once (the fast kernel), the others are kept in `cone` with their hazards for the
/// second pass. In the fast kernel, the cells of each block the row pass classified are first
/// tested in vector instructions ([`konolige_saturated_wide`]) for the usual case of a cell
/// well before the reading, whose terms are `(alpha, 0)`: those are updated without the
/// scalar [`models::konolige_first_return_fast`], by the same numbers.
struct KonoligeCone<'a, const FAST: bool> {
    l: &'a mut [f64],
    buckets: &'a mut [f32],
    cone: &'a mut Vec<ArcCell>,
    /// The summed hazards of the cells in `cone`.
    total: f64,
    p: &'a Params,
    r: f64,
    echo: bool,
    w: f64,
    sectors: BearingBins,
    bins: usize,
    bands: usize,
    band_scale: f64,
    /// The reading's constants of the fast terms (`1 / (w/2)^2` among them).
    terms: KonoligeTerms,
    arc: bool,
    /// The occupancies at the clamps `-l_max` and `l_max`.
    occ: (f64, f64),
    n: usize,
    /// Of the last block: `alpha` where `saturated` is 1 (see [`konolige_saturated`]).
    alpha: [f64; ROW_BLOCK],
    saturated: [u8; ROW_BLOCK],
}

impl<const FAST: bool> KonoligeCone<'_, FAST> {
    /// The cell's pose bucket (0 without buckets).
    #[inline(always)]
    fn bin(&self, d: f64, dx: f64, dy: f64) -> usize {
        if self.bins == 0 {
            return 0;
        }
        let b = self.sectors.bin(dx, dy, d);
        // The fast kernel multiplies by `bands / max_range` (a band changes only for a cell
        // within a unit in the last place of a band's edge).
        let x = if FAST {
            d * self.band_scale
        } else {
            d / self.p.max_range * self.bands as f64
        };
        let band = (x as usize).min(self.bands - 1);
        b * self.bands + band
    }

    #[inline(always)]
    fn update(&mut self, i: usize, bin: usize, lambda: f64) {
        konolige_update(
            self.l,
            self.buckets,
            self.n,
            self.w,
            self.p,
            i,
            bin,
            lambda,
            self.bins,
        );
    }
}

impl<const FAST: bool> ConeSink for KonoligeCone<'_, FAST> {
    #[inline(always)]
    fn cell(&mut self, index: usize, d: f64, a: f64, dx: f64, dy: f64) {
        let (r, echo, p) = (self.r, self.echo, self.p);
        let (f, dens) = if FAST {
            models::konolige_first_return_fast(d, a, r, echo, p, self.terms.inv_half2)
        } else {
            models::konolige_first_return(d, a, r, echo, p)
        };
        if f == 0.0 && dens == 0.0 {
            return; // Lambda = 1: no evidence
        }
        let bin = self.bin(d, dx, dy);
        if FAST && dens == 0.0 {
            // Without a density the cell's hazard is 0 and its ratio `(1 - F) + 0 / (h +
            // others)` is `1 - F` whatever the others: the fast kernel updates it now (each
            // cell's update touches only its own values, so the order is free).
            self.update(index, bin, 1.0 - f);
            return;
        }
        let hazard = if self.arc {
            let x = self.l[index];
            // The map's occupancy: at the clamps (well-seen cells) and at 0 (unseen ones) the
            // values worked out once, the same numbers `logistic` gives there.
            let occ = if x >= p.l_max {
                self.occ.1
            } else if x <= -p.l_max {
                self.occ.0
            } else if x == 0.0 {
                0.5
            } else {
                logistic(x)
            };
            occ * dens / (1.0 - occ * f)
        } else {
            0.0
        };
        self.total += hazard;
        self.cone.push(ArcCell {
            index,
            bin,
            f,
            dens,
            hazard,
        });
    }

    #[inline(always)]
    fn block(&mut self, _first: usize, block: &RowBlock, n: usize) {
        if FAST {
            let t = &self.terms;
            konolige_saturated_wide(t, block, n, &mut self.alpha, &mut self.saturated);
        }
    }

    #[inline(always)]
    fn block_cell(&mut self, k: usize, index: usize, d: f64, a: f64, dx: f64, dy: f64) {
        if FAST && self.saturated[k] != 0 {
            // konolige_first_return_fast gives (alpha, 0) here (see konolige_saturated).
            let f = self.alpha[k];
            if f == 0.0 {
                return; // Lambda = 1: no evidence
            }
            let bin = self.bin(d, dx, dy);
            self.update(index, bin, 1.0 - f);
        } else {
            self.cell(index, d, a, dx, dy);
        }
    }
}

/// The constants of [`models::konolige_first_return_fast`] for one reading.
struct KonoligeTerms {
    min_range: f64,
    half: f64,
    angle_falloff: f64,
    inv_half2: f64,
    delta0: f64,
    delta1: f64,
    alpha0: f64,
    alpha1: f64,
    alpha_min: f64,
    until: f64,
    big_d: f64,
    echo: bool,
}

impl KonoligeTerms {
    #[inline(always)]
    fn new(p: &Params, r: f64, echo: bool, inv_half2: f64) -> KonoligeTerms {
        KonoligeTerms {
            min_range: p.min_range,
            half: p.beam_width / 2.0,
            angle_falloff: p.angle_falloff,
            inv_half2,
            delta0: p.delta0,
            delta1: p.delta1,
            alpha0: p.alpha0,
            alpha1: p.alpha1,
            alpha_min: p.alpha_min,
            until: if echo { r } else { p.max_range },
            big_d: r,
            echo,
        }
    }
}

/// For the cells of a classified block decided inside the cone (class 1), whether
/// [`models::konolige_first_return_fast`] takes its early return `(alpha, 0)` (the cell in the
/// cone and beyond `min_range`, its `Phi` terms saturated and no density), and that `alpha`:
/// `saturated[k] = 1` and `alpha[k]` then, `saturated[k] = 0` otherwise (the cell takes the
/// scalar path). The same expressions as that function's, in the same order, without
/// branches: the same numbers to the bit, in any vector width.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index over four arrays, which LLVM vectorises
fn konolige_saturated(
    t: &KonoligeTerms,
    block: &RowBlock,
    n: usize,
    alpha: &mut [f64; ROW_BLOCK],
    saturated: &mut [u8; ROW_BLOCK],
) {
    for k in 0..n {
        let (z, a) = (block.dist[k], block.angle[k]);
        let inside = (z >= t.min_range) & (a.abs() <= t.half);
        let g = 1.0 - t.angle_falloff * (a * a * t.inv_half2);
        let delta = t.delta0 + t.delta1 * z;
        let alpha_z = (t.alpha0 * (1.0 - (t.alpha1 * z).min(1.0))).max(t.alpha_min);
        let cut = models::KONOLIGE_DENSITY_NEGLIGIBLE * delta;
        let near = t.echo & ((t.big_d - z).abs() <= cut);
        let flat = (t.until - z >= models::CDF_SATURATES * delta)
            & (z >= models::CDF_SATURATES * delta)
            & !near;
        alpha[k] = alpha_z * g;
        saturated[k] = ((block.class[k] == 1) & inside & flat) as u8;
    }
}

widened! {
    /// [`konolige_saturated`] in the widest vectors this processor has (see [`widened`]).
    fn konolige_saturated_wide, konolige_saturated_at = konolige_saturated(
        t: &KonoligeTerms,
        block: &RowBlock,
        n: usize,
        alpha: &mut [f64; ROW_BLOCK],
        saturated: &mut [u8; ROW_BLOCK],
    )
}

/// The pose bucket's bearing bin of a cell of a reading's cone, `floor((atan2(v_s - v_c, u_s -
/// u_c) + pi) n / (2 pi))` (at most `n - 1`), mostly without `atan2`.
///
/// Seen from the sensor, the cell at `(dx, dy)` lies at `phi = atan2(dy, dx)` (mod 2 pi), which
/// is the bearing of the sensor from the cell plus pi, and its bin is the number of bin
/// boundaries `theta_k = 2 pi k / n` below `phi`. The cells of a cone lie within `half` of the
/// heading, so only the boundaries within that range (and a margin of 0.01 rad) can fall
/// between two of its cells: a cell is on the counter-clockwise side of such a boundary when
/// its cross product with the boundary's direction exceeds `1e-9 d`, on the other side below
/// `-1e-9 d`; a cell within that margin of a boundary (about 1e-9 rad, far above the
/// formula's rounding), at the sensor itself, or in a cone too wide for the test (`half +
/// 0.01 >= pi / 2 - 0.01`, or a heading beyond 1e4 rad) takes the formula, so the bins are exactly the formula's.
struct BearingBins {
    n: usize,
    /// The bin below the first boundary in the cone's range (`k_lo - 1` mod `n` for the
    /// boundary index `k_lo`).
    first: usize,
    /// The directions `(cos theta_k, sin theta_k)` of the boundaries in the cone's range.
    dirs: [(f64, f64); BearingBins::MOST],
    len: usize,
    /// Whether the fast test applies.
    fast: bool,
}

impl BearingBins {
    /// The most boundaries a cone narrower than pi holds for `n <= 64` (32 + 2 margins).
    const MOST: usize = 40;

    fn new(n: usize, heading: f64, half: f64) -> BearingBins {
        let mut me = BearingBins {
            n,
            first: 0,
            dirs: [(0.0, 0.0); BearingBins::MOST],
            len: 0,
            fast: false,
        };
        const MARGIN: f64 = 0.01;
        // Far from 0 the boundaries' angles `k 2 pi / n` lose the precision the margin needs.
        if n == 0 || half + MARGIN >= FRAC_PI_2 - MARGIN || heading.abs() > 1e4 {
            return me;
        }
        let step = TAU / n as f64;
        let k_lo = ((heading - half - MARGIN) / step).ceil();
        let k_hi = ((heading + half + MARGIN) / step).floor();
        if !(k_lo.is_finite() && k_hi.is_finite()) || k_hi - k_lo + 1.0 > Self::MOST as f64 {
            return me;
        }
        me.first = (k_lo as i64 - 1).rem_euclid(n as i64) as usize;
        let mut k = k_lo;
        while k <= k_hi {
            let (s, c) = (k * step).sin_cos();
            me.dirs[me.len] = (c, s);
            me.len += 1;
            k += 1.0;
        }
        me.fast = true;
        me
    }

    /// The formula, with `atan2`.
    fn formula(&self, dx: f64, dy: f64) -> usize {
        let bearing = (-dy).atan2(-dx);
        (((bearing + PI) / TAU * self.n as f64) as usize).min(self.n - 1)
    }

    /// The bin of the cell at `(dx, dy)` from the sensor, `d` its distance.
    #[inline(always)]
    fn bin(&self, dx: f64, dy: f64, d: f64) -> usize {
        if !self.fast || d == 0.0 {
            return self.formula(dx, dy); // at the sensor there is no direction
        }
        let margin = 1e-9 * d;
        let mut passed = 0i64;
        for &(c, s) in &self.dirs[..self.len] {
            let side = c * dy - s * dx;
            if side > margin {
                passed += 1;
            } else if side >= -margin {
                return self.formula(dx, dy);
            }
        }
        // `(k_lo - 1 + passed) mod n` from the first bin's `(k_lo - 1) mod n`: the count is
        // at most `len`, below `n` boundaries, so one or two subtractions instead of a division.
        let mut bin = self.first + passed as usize;
        while bin >= self.n {
            bin -= self.n;
        }
        bin
    }
}

/// Konolige's mixture weight `w` of the specular model for a reading of range `r` from `pose`,
/// from the current log-odds `l`; see the module documentation.
fn specular_weight(
    l: &[f64],
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    r: f64,
    p: &Params,
) -> f64 {
    if p.mixture == 0.0 {
        return 0.0;
    }
    let threshold = logit(p.mixture_occupied);
    let (s, c) = pose.2.sin_cos();
    let end = r.min(p.max_range);
    let mut t = p.min_range;
    while t <= end {
        let (u, v) = (pose.0 + t * c, pose.1 + t * s);
        t += 0.5;
        if !(u >= 0.0 && v >= 0.0 && u < cols as f64 && v < rows as f64) {
            continue;
        }
        let (row, col) = (v as usize, u as usize);
        if l[row * cols + col] <= threshold {
            continue;
        }
        let at = |dr: isize, dc: isize| {
            let rr = (row as isize + dr).clamp(0, rows as isize - 1) as usize;
            let cc = (col as isize + dc).clamp(0, cols as isize - 1) as usize;
            logistic(l[rr * cols + cc])
        };
        let gx = at(-1, 1) + 2.0 * at(0, 1) + at(1, 1) - at(-1, -1) - 2.0 * at(0, -1) - at(1, -1);
        let gy = at(1, -1) + 2.0 * at(1, 0) + at(1, 1) - at(-1, -1) - 2.0 * at(-1, 0) - at(-1, 1);
        let norm = gx.hypot(gy);
        if norm < 1e-9 {
            return 0.0;
        }
        let phi = ((c * gx + s * gy).abs() / norm).min(1.0).acos();
        return smoothstep(p.incidence_lo, p.incidence_hi, phi);
    }
    0.0
}

#[cfg(test)]
mod tests;
