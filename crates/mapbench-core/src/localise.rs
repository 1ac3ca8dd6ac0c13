//! Monte Carlo localisation (MCL) of a range-sensing robot on an occupancy grid: the odometry
//! motion model, the likelihood-field and beam measurement models, low-variance resampling,
//! KLD-sampling of the particle count, and a filter that runs them over a whole log.
//!
//! Units. Poses are `(x_m, y_m, theta_rad)` in the world frame of the map's [`GridSpec`];
//! ranges in metres; angles in radians. The map is given as a mask of its occupied cells (for
//! ray casting) and the distance in metres from each cell centre to the nearest occupied
//! cell centre (for the likelihood field, as `crate::edt::distance` gives).
//!
//! Randomness. Every random number is drawn from a [`Stream`] keyed by `(seed, step, index)`
//! (particle `i` at step `t` draws from its own stream), so a run depends on its seed only,
//! never on the number of threads or the order in which particles are processed.
//!
//! References: S. Thrun, W. Burgard and D. Fox, "Probabilistic Robotics", MIT Press 2005
//! (PR below): table 4.4 (low-variance sampler), table 5.6 (sample_motion_model_odometry),
//! section 6.3 and tables 6.1-6.2 (beam model), section 6.4 and table 6.3 (likelihood field),
//! table 8.2 (MCL); D. Fox, "Adapting the Sample Size in Particle Filters Through
//! KLD-Sampling", IJRR 22(12) 2003 985-1003 (table 1, equation 12).

use crate::error::{Error, Result};
use crate::grid::GridSpec;
use crate::raycast::{cast_dir_exact, par_map_on, sin_cos};
use std::f64::consts::{PI, TAU};

/// A robot or particle pose `(x_m, y_m, theta_rad)`.
pub type Pose = (f64, f64, f64);

/// `a` wrapped into `[-pi, pi)`.
#[inline]
pub fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// The SplitMix64 output function (G. Steele, D. Lea and C. Flood, "Fast Splittable
/// Pseudorandom Number Generators", OOPSLA 2014): a bijective mix of 64 bits.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

const GOLDEN: u64 = 0x9e3779b97f4a7c15;

/// A SplitMix64 random stream keyed by `(seed, step, index)`: independent streams for every
/// particle at every step, whatever thread draws them.
#[derive(Debug, Clone)]
pub struct Stream {
    state: u64,
}

impl Stream {
    /// The stream of `index` at `step` of a run seeded with `seed`.
    pub fn new(seed: u64, step: u64, index: u64) -> Stream {
        let key = mix(seed ^ mix(step.wrapping_mul(GOLDEN) ^ mix(index.wrapping_add(GOLDEN))));
        Stream { state: key }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix(self.state)
    }

    /// Uniform in `[0, 1)`, 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box-Muller; one of the pair is used, so a draw costs two uniforms).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let (s, _) = sin_cos(TAU * u2 - PI);
        (-2.0 * u1.ln()).sqrt() * s
    }
}

/// The four noise parameters of the odometry motion model (PR section 5.4, table 5.6), all
/// `>= 0`: `a1` rotation from rotation [rad²/rad²], `a2` rotation from translation [rad²/m²],
/// `a3` translation from translation [m²/m²], `a4` translation from rotation [m²/rad²]; the
/// same four, in the same convention, as the simulator's `OdometryNoise`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryNoise {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
}

/// One odometry step decomposed as PR table 5.6 does: turn `rot1`, drive `trans`, turn `rot2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub rot1: f64,
    pub trans: f64,
    pub rot2: f64,
}

/// The motion between two odometry poses (PR table 5.6, lines 2-4). Below `min_translation_m`
/// of translation `rot1` is taken as 0 (a turn on the spot: the direction of a tiny
/// translation is noise), as ROS amcl does.
pub fn odometry_motion(prev: Pose, cur: Pose, min_translation_m: f64) -> Motion {
    let (dx, dy) = (cur.0 - prev.0, cur.1 - prev.1);
    let trans = dx.hypot(dy);
    let rot1 = if trans < min_translation_m {
        0.0
    } else {
        wrap(dy.atan2(dx) - prev.2)
    };
    Motion {
        rot1,
        trans,
        rot2: wrap(cur.2 - prev.2 - rot1),
    }
}

/// Standard deviations of the noise on `(rot1, trans, rot2)` (PR table 5.6, lines 5-7: the
/// variances `a1 rot1² + a2 trans²`, `a3 trans² + a4 (rot1² + rot2²)`, `a1 rot2² + a2 trans²`).
/// A rotation enters the variances as its distance from the nearer of 0 and pi, so a step
/// driven backwards (`rot1` near pi) is as noisy as the same step forwards (ROS amcl's
/// reading of the table); for forward motion, `|rot| <= pi/2`, this is the table exactly.
pub fn motion_std(m: &Motion, n: &OdometryNoise) -> (f64, f64, f64) {
    let fold = |r: f64| {
        let a = wrap(r).abs();
        a.min(PI - a)
    };
    let (r1, r2, t) = (fold(m.rot1), fold(m.rot2), m.trans);
    (
        (n.a1 * r1 * r1 + n.a2 * t * t).sqrt(),
        (n.a3 * t * t + n.a4 * (r1 * r1 + r2 * r2)).sqrt(),
        (n.a1 * r2 * r2 + n.a2 * t * t).sqrt(),
    )
}

/// A pose moved by `m` corrupted with the standard normal draws `z` scaled by `std` (PR table
/// 5.6, lines 5-10; `x' = x + trans_hat cos(theta + rot1_hat)`, etc.).
#[inline]
pub fn apply_motion(p: Pose, m: &Motion, std: (f64, f64, f64), z: (f64, f64, f64)) -> Pose {
    let rot1 = m.rot1 - z.0 * std.0;
    let trans = m.trans - z.1 * std.1;
    let rot2 = m.rot2 - z.2 * std.2;
    let (s, c) = sin_cos(p.2 + rot1);
    (p.0 + trans * c, p.1 + trans * s, wrap(p.2 + rot1 + rot2))
}

/// `sample_motion_model_odometry` (PR table 5.6) for one particle, drawing its three normals
/// from `rng`.
#[inline]
pub fn sample_motion(p: Pose, m: &Motion, std: (f64, f64, f64), rng: &mut Stream) -> Pose {
    let z = (rng.normal(), rng.normal(), rng.normal());
    apply_motion(p, m, std, z)
}

/// The complementary error function, with fractional error below 1.2e-7 everywhere (the
/// Chebyshev fit `erfcc` of W. H. Press et al., "Numerical Recipes in C", 2nd ed., section
/// 6.2).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.26551223
        + t * (1.00002368
            + t * (0.37409196
                + t * (0.09678418
                    + t * (-0.18628806
                        + t * (0.27886807
                            + t * (-1.13520398
                                + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// The standard normal cumulative distribution function.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// Parameters of the beam model (PR section 6.3): the mixture weights (summing to 1, with a
/// positive `z_rand` so that no reading is impossible), the spread of a correct reading [m]
/// and the rate of unexpected short readings [1/m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamParams {
    pub z_hit: f64,
    pub z_short: f64,
    pub z_max: f64,
    pub z_rand: f64,
    pub sigma_hit_m: f64,
    pub lambda_short_per_m: f64,
}

/// The beam model's probability of a reading given the expected range `z_star_m` (PR equations
/// 6.4-6.12, table 6.1), as a density on `[0, max_range_m)` for an echo and as a probability
/// mass for a no-echo reading (`no_echo`, the sensor's max-range value):
///
/// - echo: `z_hit p_hit + z_short p_short + z_rand / max_range`, where `p_hit` is the normal
///   `N(z; z_star, sigma_hit²)` renormalised on `[0, max_range]` (eta of equation 6.6) and
///   `p_short = lambda exp(-lambda z) / (1 - exp(-lambda z_star))` on `[0, z_star]`;
/// - no echo: `z_max`, plus `z_hit` when the beam is expected to return nothing within range
///   (`z_star_m >= max_range_m`): then the correct reading *is* the max-range one, so the hit
///   component is a mass there instead of a normal centred on the range limit.
///
/// With the sensor inside an obstacle (`z_star_m` 0) `p_short` has no support and its weight
/// joins `z_hit`. The density over `[0, max_range)` plus the no-echo mass is 1 for every
/// `z_star_m >= 0` (tested
/// by quadrature).
pub fn beam_probability(
    z_m: f64,
    no_echo: bool,
    z_star_m: f64,
    p: &BeamParams,
    max_range_m: f64,
) -> f64 {
    let expect_none = z_star_m >= max_range_m;
    if no_echo {
        return p.z_max + if expect_none { p.z_hit } else { 0.0 };
    }
    let z = z_m.clamp(0.0, max_range_m);
    let mut q = p.z_rand / max_range_m;
    // With the sensor inside an obstacle (z_star 0) no reading is short of it: the short weight
    // joins the hit.
    let z_hit = if z_star_m > 0.0 {
        p.z_hit
    } else {
        p.z_hit + p.z_short
    };
    if !expect_none {
        let s = p.sigma_hit_m;
        let mass = normal_cdf((max_range_m - z_star_m) / s) - normal_cdf(-z_star_m / s);
        let d = (z - z_star_m) / s;
        let gauss = (-0.5 * d * d).exp() / (s * (2.0 * PI).sqrt());
        if mass > 0.0 {
            q += z_hit * gauss / mass;
        }
    }
    let zs = z_star_m.min(max_range_m);
    if z <= zs && zs > 0.0 {
        let l = p.lambda_short_per_m;
        q += p.z_short * l * (-l * z).exp() / (1.0 - (-l * zs).exp());
    }
    q
}

/// Parameters of the likelihood field (PR section 6.4, table 6.3): the weights of a correct
/// reading and of a random one (`z_hit + z_rand <= 1`, `z_rand > 0`) and the spread [m] of the
/// distance between a reading's end point and the nearest obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldParams {
    pub z_hit: f64,
    pub z_rand: f64,
    pub sigma_hit_m: f64,
}

/// Which measurement model a filter weighs its particles with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Model {
    /// The likelihood field (PR table 6.3) on the distance field; no-echo readings carry no
    /// information and are skipped, as in the table.
    LikelihoodField(FieldParams),
    /// The beam model (PR table 6.1) with the expected range found by ray casting.
    Beam(BeamParams),
}

/// The range sensors on the robot: transducer poses in the robot frame, the full beam width,
/// how many rays sample each beam across its width (1 for a laser ray), and the valid ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensors {
    pub transducers: Vec<Pose>,
    pub beam_width_rad: f64,
    pub rays_per_beam: usize,
    pub max_range_m: f64,
}

impl Sensors {
    /// Ray directions in the robot frame, `rays_per_beam` per transducer evenly across its beam
    /// (edge to edge; the axis alone for one ray), as unit vectors.
    fn ray_directions(&self) -> Vec<(f64, f64)> {
        let k = self.rays_per_beam;
        let mut out = Vec::with_capacity(self.transducers.len() * k);
        for t in &self.transducers {
            for j in 0..k {
                let off = if k == 1 {
                    0.0
                } else {
                    self.beam_width_rad * (j as f64 / (k - 1) as f64 - 0.5)
                };
                let (s, c) = (t.2 + off).sin_cos();
                out.push((c, s));
            }
        }
        out
    }
}

/// A map prepared for localisation: its occupied mask, the likelihood field's per-cell log
/// probabilities, and the sensors.
#[derive(Debug, Clone)]
pub struct MapModel {
    spec: GridSpec,
    cos_yaw: f64,
    sin_yaw: f64,
    occ: Vec<u8>,
    /// `ln(z_hit N(d; 0, sigma²) + z_rand / max_range)` at each cell, `d` its distance to the
    /// nearest occupied cell (PR table 6.3, line 8, precomputed as the book suggests).
    field_log: Vec<f32>,
    /// The same for an end point off the grid (no obstacle known: `d` infinite).
    field_log_outside: f32,
    model: Model,
    sensors: Sensors,
    rays: Vec<(f64, f64)>,
}

fn invalid(msg: String) -> Error {
    Error::InvalidArgument(msg)
}

fn check_weights(names: &[(&str, f64)], total_le_one: bool) -> Result<()> {
    for &(n, v) in names {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(invalid(format!("{n} must lie in [0, 1], got {v}")));
        }
    }
    let sum: f64 = names.iter().map(|&(_, v)| v).sum();
    if total_le_one && sum > 1.0 + 1e-9 {
        return Err(invalid(format!(
            "the mixture weights sum to {sum}, above 1"
        )));
    }
    if !total_le_one && (sum - 1.0).abs() > 1e-6 {
        return Err(invalid(format!("the mixture weights sum to {sum}, not 1")));
    }
    Ok(())
}

impl MapModel {
    /// Prepares a map. `occ` and `dist_m` are `spec.rows * spec.cols` long; `dist_m` is the
    /// distance [m] from each cell centre to the nearest occupied cell centre (infinite when
    /// there is none).
    pub fn new(
        spec: GridSpec,
        occ: &[u8],
        dist_m: &[f64],
        model: Model,
        sensors: Sensors,
    ) -> Result<MapModel> {
        let cells = spec.cells();
        if occ.len() != cells || dist_m.len() != cells {
            return Err(invalid(format!(
                "the mask and distance field must have {cells} cells, got {} and {}",
                occ.len(),
                dist_m.len()
            )));
        }
        if sensors.transducers.is_empty() || sensors.rays_per_beam == 0 {
            return Err(invalid(
                "at least one transducer and one ray per beam".into(),
            ));
        }
        if !(sensors.max_range_m.is_finite() && sensors.max_range_m > 0.0) {
            return Err(invalid(format!(
                "max_range_m must be finite and > 0, got {}",
                sensors.max_range_m
            )));
        }
        if !(sensors.beam_width_rad.is_finite() && (0.0..=PI).contains(&sensors.beam_width_rad)) {
            return Err(invalid("beam_width_rad must lie in [0, pi]".into()));
        }
        let sigma = match model {
            Model::LikelihoodField(f) => {
                check_weights(&[("z_hit", f.z_hit), ("z_rand", f.z_rand)], true)?;
                if f.z_rand <= 0.0 {
                    return Err(invalid("z_rand must be > 0".into()));
                }
                f.sigma_hit_m
            }
            Model::Beam(b) => {
                check_weights(
                    &[
                        ("z_hit", b.z_hit),
                        ("z_short", b.z_short),
                        ("z_max", b.z_max),
                        ("z_rand", b.z_rand),
                    ],
                    false,
                )?;
                if b.z_rand <= 0.0 {
                    return Err(invalid("z_rand must be > 0".into()));
                }
                if !(b.lambda_short_per_m.is_finite() && b.lambda_short_per_m > 0.0) {
                    return Err(invalid("lambda_short_per_m must be finite and > 0".into()));
                }
                b.sigma_hit_m
            }
        };
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(invalid(format!(
                "sigma_hit_m must be finite and > 0, got {sigma}"
            )));
        }
        let (field_log, field_log_outside) = match model {
            Model::LikelihoodField(f) => {
                let rand = f.z_rand / sensors.max_range_m;
                let norm = f.z_hit / (f.sigma_hit_m * (2.0 * PI).sqrt());
                let table = crate::alloc::mapped(dist_m, "the likelihood field", |&d| {
                    let e = d / f.sigma_hit_m;
                    (norm * (-0.5 * e * e).exp() + rand).ln() as f32
                })?;
                (table, rand.ln() as f32)
            }
            Model::Beam(_) => (Vec::new(), 0.0),
        };
        let (sin_yaw, cos_yaw) = spec.origin_yaw_rad.sin_cos();
        let rays = sensors.ray_directions();
        Ok(MapModel {
            spec,
            cos_yaw,
            sin_yaw,
            occ: crate::alloc::mapped(occ, "the localisation map's occupancy", |&o| o)?,
            field_log,
            field_log_outside,
            model,
            sensors,
            rays,
        })
    }

    /// World point -> grid-local cells `(u, v)`.
    #[inline]
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.spec.origin_x_m, y - self.spec.origin_y_m);
        let r = self.spec.resolution_m;
        (
            (self.cos_yaw * dx + self.sin_yaw * dy) / r,
            (-self.sin_yaw * dx + self.cos_yaw * dy) / r,
        )
    }

    #[inline]
    fn field_at(&self, x: f64, y: f64) -> f32 {
        let (u, v) = self.local(x, y);
        let (c, r) = (u.floor(), v.floor());
        if c >= 0.0 && r >= 0.0 && (c as usize) < self.spec.cols && (r as usize) < self.spec.rows {
            self.field_log[r as usize * self.spec.cols + c as usize]
        } else {
            self.field_log_outside
        }
    }

    /// The expected range [m] of the ray from world point `(x, y)` along the world unit vector
    /// `dir`: the distance to the first occupied cell, `max_range_m` when none is within range.
    #[inline]
    fn expected_range(&self, x: f64, y: f64, dir: (f64, f64)) -> f64 {
        let r = self.spec.resolution_m;
        let origin = self.local(x, y);
        let d = (
            self.cos_yaw * dir.0 + self.sin_yaw * dir.1,
            -self.sin_yaw * dir.0 + self.cos_yaw * dir.1,
        );
        let max_cells = self.sensors.max_range_m / r;
        let hit = cast_dir_exact(
            &self.occ,
            self.spec.rows,
            self.spec.cols,
            origin,
            d,
            max_cells,
        );
        if hit.cell.is_none() {
            self.sensors.max_range_m
        } else {
            (hit.distance * r).min(self.sensors.max_range_m)
        }
    }

    /// Number of transducers.
    pub fn n_sensors(&self) -> usize {
        self.sensors.transducers.len()
    }

    /// The log likelihood `ln p(z | x, m)` of one scan at particle pose `p`, the readings
    /// independent given the pose (PR equation 6.2). A beam sampled by several rays is read as
    /// its nearest surface: the expected range is the least over its rays (beam model), and
    /// the end point of the reading is taken along the ray whose end point is best explained
    /// (likelihood field: the highest field value among the points at the measured range
    /// across the beam).
    pub fn log_likelihood(&self, p: Pose, ranges_m: &[f64], no_echo: &[bool]) -> f64 {
        let (s, c) = sin_cos(p.2);
        let k = self.sensors.rays_per_beam;
        let mut total = 0.0f64;
        for (i, t) in self.sensors.transducers.iter().enumerate() {
            let sx = p.0 + c * t.0 - s * t.1;
            let sy = p.1 + s * t.0 + c * t.1;
            let z = ranges_m[i];
            let silent = no_echo[i] || z >= self.sensors.max_range_m;
            let dirs = &self.rays[i * k..(i + 1) * k];
            let world = |d: &(f64, f64)| (c * d.0 - s * d.1, s * d.0 + c * d.1);
            match self.model {
                Model::LikelihoodField(_) => {
                    if silent {
                        continue;
                    }
                    let best = dirs
                        .iter()
                        .map(|d| {
                            let (wx, wy) = world(d);
                            self.field_at(sx + z * wx, sy + z * wy)
                        })
                        .fold(f32::NEG_INFINITY, f32::max);
                    total += best as f64;
                }
                Model::Beam(b) => {
                    let z_star = dirs
                        .iter()
                        .map(|d| self.expected_range(sx, sy, world(d)))
                        .fold(f64::INFINITY, f64::min);
                    total += beam_probability(z, silent, z_star, &b, self.sensors.max_range_m).ln();
                }
            }
        }
        total
    }
}

/// Indices drawn by the low-variance (systematic) sampler (PR table 4.4): `n` equally spaced
/// pointers `(u0 + m) / n`, `u0` in `[0, 1)`, into the cumulative normalised `weights`.
pub fn low_variance_indices(weights: &[f64], n: usize, u0: f64) -> Vec<usize> {
    let total: f64 = weights.iter().sum();
    let mut out = Vec::with_capacity(n);
    if weights.is_empty() || n == 0 {
        return out;
    }
    let mut i = 0;
    let mut c = weights[0] / total;
    for m in 0..n {
        let u = (u0 + m as f64) / n as f64;
        while u > c && i + 1 < weights.len() {
            i += 1;
            c += weights[i] / total;
        }
        out.push(i);
    }
    out
}

/// The number of particles KLD-sampling asks for when the samples fall into `k` bins (Fox
/// 2003, equation 12: the Wilson-Hilferty approximation of the chi-square quantile),
/// `(k - 1) / (2 eps) (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z)³` with `z` the upper
/// `1 - delta` quantile of the standard normal; 0 for `k <= 1`.
pub fn kld_bound(k: usize, epsilon: f64, z_quantile: f64) -> f64 {
    if k <= 1 {
        return 0.0;
    }
    let km1 = (k - 1) as f64;
    let a = 2.0 / (9.0 * km1);
    km1 / (2.0 * epsilon) * (1.0 - a + a.sqrt() * z_quantile).powi(3)
}

/// KLD-sampling settings: the error bound `epsilon`, the normal quantile `z_quantile`, the
/// bin sizes of the histogram over poses, and the bounds of the particle count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kld {
    pub epsilon: f64,
    pub z_quantile: f64,
    pub bin_xy_m: f64,
    pub bin_theta_rad: f64,
    pub min_particles: usize,
    pub max_particles: usize,
}

/// The histogram bin of a pose.
#[inline]
fn bin_of(p: Pose, xy: f64, th: f64) -> (i64, i64, i64) {
    (
        (p.0 / xy).floor() as i64,
        (p.1 / xy).floor() as i64,
        ((wrap(p.2) + PI) / th).floor() as i64,
    )
}

/// The settings of a filter run.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterParams {
    pub noise: OdometryNoise,
    /// See [`odometry_motion`].
    pub min_translation_m: f64,
    /// Resample when the effective sample size `1 / sum w²` falls below this share of the
    /// particle count (1 resamples after every update).
    pub resample_threshold: f64,
    /// KLD-sampling of the particle count at each resampling; `None` keeps the count.
    pub kld: Option<Kld>,
    /// The measurement update waits until the odometry has moved this far or turned this much
    /// since the last one (0 and 0: every step).
    pub update_min_m: f64,
    pub update_min_rad: f64,
    /// Bins of the pose estimate's cluster search, see [`estimate`].
    pub cluster_xy_m: f64,
    pub cluster_theta_rad: f64,
    pub seed: u64,
    /// Worker threads (0: [`crate::raycast::default_threads`]). Results do not depend on it.
    pub threads: usize,
}

/// What a filter run produced, per step of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// The pose estimate after each step, see [`estimate`].
    pub estimates: Vec<Pose>,
    /// Particles after each step.
    pub counts: Vec<usize>,
    /// Whether the step had a measurement update.
    pub updated: Vec<bool>,
    /// Effective sample size after each step.
    pub neff: Vec<f64>,
    /// `(step, particles, weights)` at each requested step (after its update, before any
    /// resampling).
    pub snapshots: Vec<(usize, Vec<Pose>, Vec<f64>)>,
}

/// The pose estimate of a weighted particle set: the weighted mean (circular for the heading)
/// of the particles in the heaviest bin of a histogram with cells `xy_m` x `xy_m` x `theta_rad`
/// and its 26 neighbours, so that in a multimodal belief (global localisation) the estimate is
/// the best hypothesis, not the mean of all of them (as ROS amcl reports its heaviest cluster).
/// Ties go to the smallest bin.
pub fn estimate(particles: &[Pose], weights: &[f64], xy_m: f64, theta_rad: f64) -> Pose {
    let mut keyed: Vec<((i64, i64, i64), f64)> = particles
        .iter()
        .zip(weights)
        .map(|(&p, &w)| (bin_of(p, xy_m, theta_rad), w))
        .collect();
    keyed.sort_by_key(|a| a.0);
    let mut best = (keyed[0].0, f64::NEG_INFINITY);
    let mut i = 0;
    while i < keyed.len() {
        let key = keyed[i].0;
        let mut sum = 0.0;
        while i < keyed.len() && keyed[i].0 == key {
            sum += keyed[i].1;
            i += 1;
        }
        if sum > best.1 {
            best = (key, sum);
        }
    }
    let nth = (TAU / theta_rad).ceil() as i64;
    let near = |k: (i64, i64, i64)| {
        let dt = (k.2 - best.0 .2).rem_euclid(nth);
        (k.0 - best.0 .0).abs() <= 1 && (k.1 - best.0 .1).abs() <= 1 && (dt <= 1 || dt >= nth - 1)
    };
    let (mut sw, mut sx, mut sy, mut sc, mut ss) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (&p, &w) in particles.iter().zip(weights) {
        if near(bin_of(p, xy_m, theta_rad)) {
            sw += w;
            sx += w * p.0;
            sy += w * p.1;
            sc += w * p.2.cos();
            ss += w * p.2.sin();
        }
    }
    if sw <= 0.0 {
        // Every weight in the cluster is zero: fall back to its plain mean.
        return estimate(particles, &vec![1.0; particles.len()], xy_m, theta_rad);
    }
    (sx / sw, sy / sw, ss.atan2(sc))
}

/// Particles per thread at least: below a few hundred a thread costs more than it saves.
const PARTICLES_PER_THREAD: usize = 256;

/// Stream indices reserved for the filter's own draws (particle streams use `0..n`).
const RESAMPLE_STREAM: u64 = u64::MAX;
const KLD_STREAM: u64 = u64::MAX - 1;

/// Normalised weights from log weights, and the effective sample size `1 / sum w²`.
fn normalise(log_w: &[f64]) -> (Vec<f64>, f64) {
    let top = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = log_w.iter().map(|&l| (l - top).exp()).collect();
    let sum: f64 = w.iter().sum();
    let w: Vec<f64> = w.iter().map(|&v| v / sum).collect();
    let neff = 1.0 / w.iter().map(|&v| v * v).sum::<f64>();
    (w, neff)
}

/// The particle count of KLD-sampling (Fox 2003, table 1) at one resampling: samples are drawn
/// from the weighted set (independently, by weight) and binned until their number reaches the
/// bound of [`kld_bound`] for the bins they fill, within `[min_particles, max_particles]`. The
/// particles themselves are then drawn by the low-variance sampler for that count.
fn kld_count(particles: &[Pose], weights: &[f64], kld: &Kld, rng: &mut Stream) -> usize {
    let mut cdf = Vec::with_capacity(weights.len());
    let mut acc = 0.0;
    for &w in weights {
        acc += w;
        cdf.push(acc);
    }
    let mut bins = std::collections::HashSet::new();
    let mut n = 0;
    while n < kld.max_particles {
        let u = rng.uniform() * acc;
        let i = cdf.partition_point(|&c| c <= u).min(particles.len() - 1);
        bins.insert(bin_of(particles[i], kld.bin_xy_m, kld.bin_theta_rad));
        n += 1;
        if n >= kld.min_particles && n as f64 >= kld_bound(bins.len(), kld.epsilon, kld.z_quantile)
        {
            break;
        }
    }
    n
}

/// Monte Carlo localisation over a log (PR table 8.2, with the resampling made adaptive): at
/// every step after the first each particle is moved by the odometry motion model (table 5.6)
/// from `odom[t - 1]` to `odom[t]`; when the odometry has moved far enough since the last
/// update (and at step 0) the particles are weighted by the measurement model, and resampled by
/// the low-variance sampler when the effective sample size falls below the threshold, to a
/// count set by KLD-sampling when it is on. `ranges_m` and `no_echo` hold `steps x n_sensors`
/// readings, row by row.
pub fn run(
    map: &MapModel,
    params: &FilterParams,
    odom: &[Pose],
    ranges_m: &[f64],
    no_echo: &[bool],
    initial: Vec<Pose>,
    snapshot_steps: &[usize],
) -> Result<RunOutput> {
    let ns = map.n_sensors();
    let steps = odom.len();
    if ranges_m.len() != steps * ns || no_echo.len() != steps * ns {
        return Err(invalid(format!(
            "{steps} steps of {ns} readings need {} ranges and flags, got {} and {}",
            steps * ns,
            ranges_m.len(),
            no_echo.len()
        )));
    }
    if initial.is_empty() {
        return Err(invalid("at least one initial particle".into()));
    }
    let n = &params.noise;
    for (name, v) in [("a1", n.a1), ("a2", n.a2), ("a3", n.a3), ("a4", n.a4)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(format!(
                "odometry noise {name} must be finite and >= 0"
            )));
        }
    }
    if !(params.resample_threshold.is_finite() && (0.0..=1.0).contains(&params.resample_threshold))
    {
        return Err(invalid("resample_threshold must lie in [0, 1]".into()));
    }
    let positive = [
        ("cluster_xy_m", params.cluster_xy_m),
        ("cluster_theta_rad", params.cluster_theta_rad),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(format!("{name} must be finite and > 0, got {v}")));
        }
    }
    if let Some(k) = &params.kld {
        let ok = k.epsilon > 0.0
            && k.epsilon.is_finite()
            && k.z_quantile.is_finite()
            && k.bin_xy_m > 0.0
            && k.bin_xy_m.is_finite()
            && k.bin_theta_rad > 0.0
            && k.bin_theta_rad.is_finite()
            && k.min_particles >= 1
            && k.min_particles <= k.max_particles;
        if !ok {
            return Err(invalid(
                "KLD settings: epsilon and bins > 0, 1 <= min_particles <= max_particles".into(),
            ));
        }
    }
    let mut particles = initial;
    let mut log_w = vec![0.0f64; particles.len()];
    let mut out = RunOutput {
        estimates: Vec::with_capacity(steps),
        counts: Vec::with_capacity(steps),
        updated: Vec::with_capacity(steps),
        neff: Vec::with_capacity(steps),
        snapshots: Vec::new(),
    };
    let (mut moved_m, mut turned_rad) = (0.0f64, 0.0f64);
    for t in 0..steps {
        let scan = &ranges_m[t * ns..(t + 1) * ns];
        let flags = &no_echo[t * ns..(t + 1) * ns];
        let motion = if t > 0 {
            let m = odometry_motion(odom[t - 1], odom[t], params.min_translation_m);
            moved_m += m.trans;
            turned_rad += wrap(odom[t].2 - odom[t - 1].2).abs();
            Some((m, motion_std(&m, &params.noise)))
        } else {
            None
        };
        let update =
            t == 0 || moved_m >= params.update_min_m || turned_rad >= params.update_min_rad;
        let seed = params.seed;
        let moved: Vec<(Pose, f64)> =
            par_map_on(particles.len(), PARTICLES_PER_THREAD, params.threads, |i| {
                let mut p = particles[i];
                if let Some((m, sd)) = &motion {
                    let mut rng = Stream::new(seed, t as u64, i as u64);
                    p = sample_motion(p, m, *sd, &mut rng);
                }
                let ll = if update {
                    map.log_likelihood(p, scan, flags)
                } else {
                    0.0
                };
                (p, ll)
            });
        for (i, (p, ll)) in moved.into_iter().enumerate() {
            particles[i] = p;
            log_w[i] += ll;
        }
        if update {
            moved_m = 0.0;
            turned_rad = 0.0;
        }
        let (w, neff) = normalise(&log_w);
        out.estimates.push(estimate(
            &particles,
            &w,
            params.cluster_xy_m,
            params.cluster_theta_rad,
        ));
        out.counts.push(particles.len());
        out.updated.push(update);
        out.neff.push(neff);
        if snapshot_steps.contains(&t) {
            out.snapshots.push((t, particles.clone(), w.clone()));
        }
        if update && neff < params.resample_threshold * particles.len() as f64 {
            let count = match &params.kld {
                Some(k) => {
                    let mut rng = Stream::new(seed, t as u64, KLD_STREAM);
                    kld_count(&particles, &w, k, &mut rng)
                }
                None => particles.len(),
            };
            let u0 = Stream::new(seed, t as u64, RESAMPLE_STREAM).uniform();
            let idx = low_variance_indices(&w, count, u0);
            particles = idx.iter().map(|&i| particles[i]).collect();
            log_w = vec![0.0; particles.len()];
        } else {
            log_w = w.iter().map(|&v| v.ln()).collect();
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moments(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        (mean, var)
    }

    #[test]
    fn streams_are_standard_normal_and_keyed() {
        let mut s = Stream::new(7, 3, 11);
        let xs: Vec<f64> = (0..200_000).map(|_| s.normal()).collect();
        let (m, v) = moments(&xs);
        // Standard errors: 1/sqrt(n) = 0.0022 on the mean, sqrt(2/n) = 0.0032 on the variance.
        assert!(
            m.abs() < 0.01 && (v - 1.0).abs() < 0.015,
            "mean {m}, var {v}"
        );
        let a = Stream::new(7, 3, 11).next_u64();
        assert_eq!(a, Stream::new(7, 3, 11).next_u64());
        assert_ne!(a, Stream::new(7, 3, 12).next_u64());
        assert_ne!(a, Stream::new(7, 4, 11).next_u64());
        assert_ne!(a, Stream::new(8, 3, 11).next_u64());
    }

    #[test]
    fn odometry_motion_decomposes_as_the_table() {
        // From (0, 0, 0) to (1, 1, pi/2): turn 45 degrees, drive sqrt 2, turn 45 degrees.
        let m = odometry_motion((0.0, 0.0, 0.0), (1.0, 1.0, PI / 2.0), 0.0);
        assert!((m.rot1 - PI / 4.0).abs() < 1e-12);
        assert!((m.trans - 2f64.sqrt()).abs() < 1e-12);
        assert!((m.rot2 - PI / 4.0).abs() < 1e-12);
        // The noiseless motion takes any start pose to the composed pose.
        let p = apply_motion((2.0, 3.0, PI / 2.0), &m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
        assert!((p.0 - 1.0).abs() < 1e-12 && (p.1 - 4.0).abs() < 1e-12);
        assert!((wrap(p.2 - PI)).abs() < 1e-12);
        // A turn on the spot below the translation threshold has no rot1.
        let m = odometry_motion((0.0, 0.0, 0.0), (1e-4, 0.0, 0.5), 1e-3);
        assert_eq!(m.rot1, 0.0);
        assert!((m.rot2 - 0.5).abs() < 1e-12);
    }

    #[test]
    fn motion_samples_have_the_variances_of_the_table() {
        let noise = OdometryNoise {
            a1: 0.05,
            a2: 0.02,
            a3: 0.03,
            a4: 0.01,
        };
        let m = Motion {
            rot1: 0.4,
            trans: 0.5,
            rot2: -0.3,
        };
        let sd = motion_std(&m, &noise);
        // Table 5.6 by hand: 0.05 * 0.16 + 0.02 * 0.25 = 0.013; 0.03 * 0.25 + 0.01 * 0.25 =
        // 0.01; 0.05 * 0.09 + 0.02 * 0.25 = 0.0095.
        assert!((sd.0 * sd.0 - 0.013).abs() < 1e-15);
        assert!((sd.1 * sd.1 - 0.01).abs() < 1e-15);
        assert!((sd.2 * sd.2 - 0.0095).abs() < 1e-15);
    }

    #[test]
    fn erfc_matches_known_values() {
        // erfc(0) = 1, erfc(1) = 0.157299207050285, erfc(-1) = 1.842700792949715,
        // erfc(2.5) = 4.06952017444959e-4.
        for (x, want) in [
            (0.0, 1.0),
            (1.0, 0.157299207050285),
            (-1.0, 1.842700792949715),
            (2.5, 4.06952017444959e-4),
        ] {
            assert!((erfc(x) - want).abs() <= 1.2e-7 * want, "erfc({x})");
        }
    }

    fn beam() -> BeamParams {
        BeamParams {
            z_hit: 0.6,
            z_short: 0.15,
            z_max: 0.1,
            z_rand: 0.15,
            sigma_hit_m: 0.2,
            lambda_short_per_m: 0.8,
        }
    }

    #[test]
    fn beam_probability_integrates_to_one() {
        let max = 5.0;
        for &z_star in &[0.0, 0.05, 0.3, 1.7, 4.9, 5.0, 7.0] {
            // Midpoint rule on [0, max) with 200000 cells; the short part has a kink at z_star
            // that the rule handles within a cell width.
            let n = 200_000;
            let h = max / n as f64;
            let area: f64 = (0..n)
                .map(|i| beam_probability((i as f64 + 0.5) * h, false, z_star, &beam(), max) * h)
                .sum();
            let mass = beam_probability(max, true, z_star, &beam(), max);
            assert!(
                (area + mass - 1.0).abs() < 1e-5,
                "z* {z_star}: {area} + {mass}"
            );
        }
    }

    #[test]
    fn low_variance_sampler_by_hand() {
        // Weights 0.1 0.4 0.5, 4 samples from u0 = 0.5: pointers 0.125 0.375 0.625 0.875;
        // cumulative 0.1 0.5 1.0, so indices 1 1 2 2.
        assert_eq!(
            low_variance_indices(&[0.1, 0.4, 0.5], 4, 0.5),
            vec![1, 1, 2, 2]
        );
        // Unnormalised weights give the same draw.
        assert_eq!(
            low_variance_indices(&[1.0, 4.0, 5.0], 4, 0.5),
            vec![1, 1, 2, 2]
        );
        // Equal weights and as many samples keep every particle once.
        assert_eq!(
            low_variance_indices(&[1.0; 5], 5, 0.999),
            vec![0, 1, 2, 3, 4]
        );
    }

    #[test]
    fn kld_bound_by_hand() {
        // k = 10, eps = 0.05, z = 2.326: (9 / 0.1) (1 - 2/81 + sqrt(2/81) 2.326)^3
        //  = 90 * (0.975309 + 0.365493)^3 = 90 * 1.340802^3 = 90 * 2.410427 = 216.94.
        assert!((kld_bound(10, 0.05, 2.326) - 216.94).abs() < 0.05);
        assert_eq!(kld_bound(1, 0.05, 2.326), 0.0);
        // More bins, more particles.
        assert!(kld_bound(100, 0.05, 2.326) > kld_bound(50, 0.05, 2.326));
    }

    #[test]
    fn estimate_picks_the_heavier_cluster() {
        // Two clusters: 3 particles near (0, 0, 0) with total weight 0.3, 2 near (5, 5, 1)
        // with 0.7: the estimate is the second one's weighted mean.
        let ps = [
            (0.0, 0.0, 0.0),
            (0.1, 0.0, 0.0),
            (0.0, 0.1, 0.0),
            (5.0, 5.0, 1.0),
            (5.2, 5.0, 1.0),
        ];
        let w = [0.1, 0.1, 0.1, 0.35, 0.35];
        let e = estimate(&ps, &w, 0.5, 0.5);
        assert!((e.0 - 5.1).abs() < 1e-12 && (e.1 - 5.0).abs() < 1e-12);
        assert!((e.2 - 1.0).abs() < 1e-12);
    }

    fn room() -> (GridSpec, Vec<u8>, Vec<f64>) {
        // A 40 x 40 grid of 0.1 m cells with a one-cell wall around it.
        let spec = GridSpec::new(0.1, 0.0, 0.0, 0.0, 40, 40).unwrap();
        let occ: Vec<u8> = (0..1600)
            .map(|i| {
                let (r, c) = (i / 40, i % 40);
                (r == 0 || c == 0 || r == 39 || c == 39) as u8
            })
            .collect();
        let dist = crate::edt::distance(&occ, 40, 40, 0.1).unwrap();
        (spec, occ, dist)
    }

    fn ring() -> Sensors {
        Sensors {
            transducers: (0..8).map(|i| (0.0, 0.0, i as f64 * PI / 4.0)).collect(),
            beam_width_rad: 0.0,
            rays_per_beam: 1,
            max_range_m: 5.0,
        }
    }

    #[test]
    fn the_true_pose_explains_its_scan_best() {
        let (spec, occ, dist) = room();
        let truth: Pose = (1.55, 2.05, 0.3);
        for model in [
            Model::LikelihoodField(FieldParams {
                z_hit: 0.9,
                z_rand: 0.1,
                sigma_hit_m: 0.1,
            }),
            Model::Beam(beam()),
        ] {
            let map = MapModel::new(spec, &occ, &dist, model, ring()).unwrap();
            let (s, c) = truth.2.sin_cos();
            let scan: Vec<f64> = (0..8)
                .map(|i| {
                    let a = i as f64 * PI / 4.0;
                    map.expected_range(
                        truth.0,
                        truth.1,
                        (c * a.cos() - s * a.sin(), s * a.cos() + c * a.sin()),
                    )
                })
                .collect();
            let flags = vec![false; 8];
            let best = map.log_likelihood(truth, &scan, &flags);
            for off in [(0.3, 0.0, 0.0), (0.0, -0.3, 0.0), (0.0, 0.0, 0.3)] {
                let p = (truth.0 + off.0, truth.1 + off.1, truth.2 + off.2);
                assert!(
                    map.log_likelihood(p, &scan, &flags) < best,
                    "{model:?} {off:?}"
                );
            }
        }
    }

    fn params(threads: usize) -> FilterParams {
        FilterParams {
            noise: OdometryNoise {
                a1: 0.01,
                a2: 0.01,
                a3: 0.01,
                a4: 0.001,
            },
            min_translation_m: 0.01,
            resample_threshold: 0.5,
            kld: Some(Kld {
                epsilon: 0.05,
                z_quantile: 2.326,
                bin_xy_m: 0.2,
                bin_theta_rad: 0.2,
                min_particles: 50,
                max_particles: 1000,
            }),
            update_min_m: 0.0,
            update_min_rad: 0.0,
            cluster_xy_m: 0.5,
            cluster_theta_rad: 0.5,
            seed: 5,
            threads,
        }
    }

    #[test]
    fn runs_do_not_depend_on_threads() {
        let (spec, occ, dist) = room();
        let model = Model::LikelihoodField(FieldParams {
            z_hit: 0.9,
            z_rand: 0.1,
            sigma_hit_m: 0.1,
        });
        let map = MapModel::new(spec, &occ, &dist, model, ring()).unwrap();
        let odom: Vec<Pose> = (0..20).map(|t| (1.0 + 0.05 * t as f64, 2.0, 0.0)).collect();
        let ranges: Vec<f64> = odom
            .iter()
            .flat_map(|&p| {
                (0..8).map(move |i| {
                    let a = i as f64 * PI / 4.0;
                    (p, a)
                })
            })
            .map(|(p, a)| map.expected_range(p.0, p.1, (a.cos(), a.sin())))
            .collect();
        let flags = vec![false; ranges.len()];
        let mut rng = Stream::new(1, 0, 0);
        let initial: Vec<Pose> = (0..600)
            .map(|_| {
                (
                    1.0 + 0.1 * rng.normal(),
                    2.0 + 0.1 * rng.normal(),
                    0.05 * rng.normal(),
                )
            })
            .collect();
        let one = run(
            &map,
            &params(1),
            &odom,
            &ranges,
            &flags,
            initial.clone(),
            &[3],
        )
        .unwrap();
        let two = run(&map, &params(2), &odom, &ranges, &flags, initial, &[3]).unwrap();
        assert_eq!(one, two);
        let last = *one.estimates.last().unwrap();
        assert!(
            (last.0 - 1.95).abs() < 0.1 && (last.1 - 2.0).abs() < 0.1,
            "{last:?}"
        );
    }
}
