//! Linear feature prediction (LFP), the sonar reading filter after E. O'Sullivan, "Linear
//! feature prediction for sonar map building", PhD thesis, University of Limerick, 2003, as
//! reconstructed in `mapbench.builders.lfp` (DESIGN section 7.4): reliable endpoints in a
//! sliding window, line features fitted to them by sequential RANSAC ([`lines::fit_segments`])
//! every few steps, each reading's beam axis met with the features ([`lines::nearest_crossings`])
//! and a reading judged specular when it comes back longer than the wall it meets obliquely.
//!
//! [`LfpState`] is the filter's state over a stream of steps; the Python class `LfpFilter`
//! checks the settings and the readings, draws nothing itself, and works out the readings'
//! confidences from what [`LfpState::step`] returns. The steps are those of the Python
//! reference (kept in the tests, `tests/lfp_reference.py`) operation for operation, so the
//! results are the same to the bit, with one exception handled explicitly: the agreement
//! `exp(q)` is compared with `min_confidence` here through the C library's `exp`, where the
//! reference used numpy's (which differs from it in the last place for some inputs), and when
//! the two could fall on different sides (within a relative 1e-12 of the threshold) the
//! decision is left to the caller's `exp` ([`LfpState::step`]'s `tie`).
//!
//! The RANSAC draws come from [`Pcg64`], numpy's default generator, continued from the state
//! of `numpy.random.default_rng(seed)`, so the draws are those the reference made.

use crate::lines::{self, FitParams, Segment};
use std::collections::VecDeque;

/// numpy's `PCG64` bit generator (M. E. O'Neill, "PCG: A family of simple fast space-efficient
/// statistically good algorithms for random number generation", 2014; the 128-bit LCG with the
/// XSL-RR output function, numpy's `pcg64.h`), and its `Generator.random` doubles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pcg64 {
    /// The LCG's state and its (odd) increment, as numpy's `bit_generator.state` gives them.
    pub state: u128,
    pub inc: u128,
}

impl Pcg64 {
    const MULTIPLIER: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;

    /// The next 64-bit output: the state is stepped, then output.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self
            .state
            .wrapping_mul(Self::MULTIPLIER)
            .wrapping_add(self.inc);
        let s = self.state;
        let xored = ((s >> 64) as u64) ^ (s as u64);
        xored.rotate_right((s >> 122) as u32)
    }

    /// A double in `[0, 1)`: the top 53 bits of [`Pcg64::next_u64`] times `2^-53`, as numpy's
    /// `Generator.random`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
}

/// What becomes of a specular reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// It becomes NaN (no reading).
    Discard,
    /// It becomes the predicted range.
    Clip,
    /// It is kept (the builder weighs it by its confidence).
    Weaken,
}

/// The filter's settings, in the units of the Python class (metres, radians) with its
/// durations already counted in steps.
#[derive(Debug, Clone)]
pub struct LfpSettings {
    /// Each transducer's `(x, y, yaw)` on the robot.
    pub mount: Vec<(f64, f64, f64)>,
    /// The rig's maximum range: a reading at or beyond it has no echo.
    pub max_range: f64,
    pub reliable_range: f64,
    /// `consistency_m ** 2`, as Python computes it.
    pub consistency2: f64,
    pub consistency_steps: i64,
    pub window_steps: i64,
    pub refit_steps: i64,
    pub iterations: usize,
    pub max_lines: usize,
    pub fit: FitParams,
    pub extent_margin: f64,
    pub critical_angle: f64,
    pub range_tolerance: f64,
    pub min_confidence: f64,
    pub action: Action,
}

/// One transducer's reading through the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessed {
    /// The reading as the builder gets it (NaN when discarded, the prediction when clipped).
    pub range: f64,
    /// The range the line features predict, and the incidence on the wall (NaN without).
    pub predicted: f64,
    pub incidence: f64,
    /// Whether the reading was judged specular.
    pub specular: bool,
}

/// The candidates of one step: its step, endpoints and which of them are in the window.
#[derive(Debug, Clone)]
struct Candidates {
    step: i64,
    ends: Vec<(f64, f64)>,
    in_window: Vec<bool>,
}

/// The filter over a stream of steps; see the module documentation.
#[derive(Debug, Clone)]
pub struct LfpState {
    settings: LfpSettings,
    rng: Pcg64,
    step: i64,
    candidates: VecDeque<Candidates>,
    window: VecDeque<(i64, Vec<(f64, f64)>)>,
    geometry: Vec<Segment>,
}

impl LfpState {
    /// A filter that has seen no step, drawing from `rng`.
    pub fn new(settings: LfpSettings, rng: Pcg64) -> LfpState {
        LfpState {
            settings,
            rng,
            step: 0,
            candidates: VecDeque::new(),
            window: VecDeque::new(),
            geometry: Vec::new(),
        }
    }

    /// The current line features.
    pub fn segments(&self) -> &[Segment] {
        &self.geometry
    }

    /// The number of steps seen.
    pub fn steps(&self) -> i64 {
        self.step
    }

    /// One step: the robot at `pose = (x, y, theta)` [m, rad] and one reading per transducer,
    /// `ranges` [m]; writes each reading's [`Assessed`] into `out` (as long as `ranges`).
    /// `tie(q)` gives `exp(q)` as the reference computed it, for the agreements within a
    /// relative 1e-12 of `min_confidence` (see the module documentation).
    ///
    /// # Panics
    ///
    /// When `ranges` or `out` is not one per transducer.
    pub fn step(
        &mut self,
        pose: (f64, f64, f64),
        ranges: &[f64],
        out: &mut [Assessed],
        tie: &mut dyn FnMut(f64) -> f64,
    ) {
        let s = &self.settings;
        let n = s.mount.len();
        assert!(
            ranges.len() == n && out.len() == n,
            "one reading per transducer"
        );
        let (x, y, th) = pose;
        let (c, sn) = (th.cos(), th.sin());
        let mut rays = Vec::with_capacity(n);
        for &(mx, my, myaw) in &s.mount {
            let sx = x + c * mx - sn * my;
            let sy = y + sn * mx + c * my;
            let a = th + myaw;
            rays.push((sx, sy, a.cos(), a.sin()));
        }
        let hits = lines::nearest_crossings(&rays, &self.geometry, s.max_range, s.extent_margin);
        let mut ends = Vec::new();
        for (k, (&r, &(predicted, incidence))) in ranges.iter().zip(&hits).enumerate() {
            let mut specular = false;
            if predicted.is_finite() {
                let diff = r - predicted;
                let t = diff / s.range_tolerance;
                let q = -0.5 * (t * t);
                if incidence > s.critical_angle && diff > 0.0 {
                    let a = q.exp();
                    let m = s.min_confidence;
                    let agreement = if (a - m).abs() <= 1e-12 * m {
                        tie(q)
                    } else {
                        a
                    };
                    specular = agreement < m;
                }
            }
            let range = match (specular, s.action) {
                (true, Action::Discard) => f64::NAN,
                (true, Action::Clip) => predicted,
                _ => r,
            };
            out[k] = Assessed {
                range,
                predicted,
                incidence,
                specular,
            };
            let echo = r < s.max_range;
            if echo && !specular && r < s.reliable_range {
                let (sx, sy, dx, dy) = rays[k];
                ends.push((sx + r * dx, sy + r * dy));
            }
        }
        self.add_candidates(ends);
        self.step += 1;
        if self.step % self.settings.refit_steps == 0 {
            self.fit();
        }
    }

    /// The step's reliable candidates against those of the last `consistency_steps` steps:
    /// endpoints within `consistency_m` of one from another step enter the window (each once).
    fn add_candidates(&mut self, ends: Vec<(f64, f64)>) {
        let s = &self.settings;
        let step = self.step;
        while self
            .candidates
            .front()
            .is_some_and(|c| c.step < step - s.consistency_steps)
        {
            self.candidates.pop_front();
        }
        let mut new_flags = vec![false; ends.len()];
        let any_old = self.candidates.iter().any(|c| !c.ends.is_empty());
        if !ends.is_empty() && any_old {
            // `close[i][j]`: new endpoint i and old endpoint j, the old ones step by step.
            let close = |&(ax, ay): &(f64, f64), &(bx, by): &(f64, f64)| {
                let (dx, dy) = (ax - bx, ay - by);
                dx * dx + dy * dy <= s.consistency2
            };
            for old in self.candidates.iter_mut() {
                let mut confirmed = Vec::new();
                for (j, e) in old.ends.iter().enumerate() {
                    let mut matched = false;
                    for (i, new) in ends.iter().enumerate() {
                        if close(new, e) {
                            new_flags[i] = true;
                            matched = true;
                        }
                    }
                    if matched && !old.in_window[j] {
                        confirmed.push(*e);
                        old.in_window[j] = true;
                    }
                }
                if !confirmed.is_empty() {
                    self.window.push_back((step, confirmed));
                }
            }
            if new_flags.iter().any(|&f| f) {
                let kept = ends
                    .iter()
                    .zip(&new_flags)
                    .filter(|&(_, &f)| f)
                    .map(|(&e, _)| e)
                    .collect();
                self.window.push_back((step, kept));
            }
        }
        self.candidates.push_back(Candidates {
            step,
            ends,
            in_window: new_flags,
        });
        while self
            .window
            .front()
            .is_some_and(|w| w.0 <= step - s.window_steps)
        {
            self.window.pop_front();
        }
    }

    /// Refits the line features to the window (none, and no draws, when it is empty).
    fn fit(&mut self) {
        if self.window.is_empty() {
            self.geometry.clear();
            return;
        }
        let pts: Vec<(f64, f64)> = self
            .window
            .iter()
            .flat_map(|w| w.1.iter().copied())
            .collect();
        let s = &self.settings;
        let uniforms: Vec<Vec<(f64, f64)>> = (0..s.max_lines)
            .map(|_| {
                (0..s.iterations)
                    .map(|_| {
                        let u0 = self.rng.next_f64();
                        (u0, self.rng.next_f64())
                    })
                    .collect()
            })
            .collect();
        self.geometry = lines::fit_segments(&pts, &uniforms, &s.fit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pcg64_continues_numpys_stream() {
        // numpy.random.default_rng(0).bit_generator.state, then .random(3):
        // 0.6369616873214543, 0.2697867137638703, 0.04097352393619469.
        let mut g = Pcg64 {
            state: 35_399_562_948_360_463_058_890_781_895_381_311_971,
            inc: 87_136_372_517_582_989_555_478_159_403_783_844_777,
        };
        let got = [g.next_f64(), g.next_f64(), g.next_f64()];
        assert_eq!(
            got,
            [
                0.636_961_687_321_454_3,
                0.269_786_713_763_870_3,
                0.040_973_523_936_194_69
            ]
        );
    }

    fn rig() -> LfpSettings {
        // The Python class's doctest: five sonars in a fan, every 10 degrees, the defaults but
        // 4 inliers, a refit every step and a critical angle of 0.3 rad.
        LfpSettings {
            mount: [-20.0f64, -10.0, 0.0, 10.0, 20.0]
                .iter()
                .map(|a| (0.0, 0.0, a.to_radians()))
                .collect(),
            max_range: 5.0,
            reliable_range: 2.0,
            consistency2: 0.1 * 0.1,
            consistency_steps: 10,
            window_steps: 100,
            refit_steps: 1,
            iterations: 200,
            max_lines: 8,
            fit: FitParams {
                inlier: 0.06,
                min_inliers: 4,
                max_gap: 0.5,
            },
            extent_margin: 0.1,
            critical_angle: 0.3,
            range_tolerance: 0.15,
            min_confidence: 0.5,
            action: Action::Discard,
        }
    }

    #[test]
    fn a_wall_is_learnt_and_a_long_oblique_reading_is_specular() {
        // The fan faces the wall x = 1, driven along it: every sonar at angle a reads 1 / cos a.
        // Once the wall is a feature, a 3 m reading of the -20 degree sonar (incidence 20
        // degrees > 0.3 rad, 2 m longer than the predicted 1.064 m) is specular and
        // discarded; the others agree with the prediction.
        let mut f = LfpState::new(rig(), Pcg64 { state: 1, inc: 3 });
        let angles = [-20.0f64, -10.0, 0.0, 10.0, 20.0];
        let wall: Vec<f64> = angles.iter().map(|a| 1.0 / a.to_radians().cos()).collect();
        let mut out = [Assessed {
            range: 0.0,
            predicted: 0.0,
            incidence: 0.0,
            specular: false,
        }; 5];
        let mut exp = |q: f64| q.exp();
        for k in 0..6 {
            let y = -0.3 + 0.12 * k as f64;
            f.step((0.0, y, 0.0), &wall, &mut out, &mut exp);
        }
        assert!(!f.segments().is_empty());
        let mut readings = wall.clone();
        readings[0] = 3.0;
        f.step((0.0, 0.0, 0.0), &readings, &mut out, &mut exp);
        assert!(out[0].specular && out[0].range.is_nan());
        assert!((out[0].predicted - wall[0]).abs() < 0.02);
        assert!((out[0].incidence - 20f64.to_radians()).abs() < 0.02);
        assert!(out[1..].iter().all(|a| !a.specular));
        assert_eq!(out[2].range, 1.0);
        // Clipping puts the prediction in its place.
        let mut g = LfpState::new(
            LfpSettings {
                action: Action::Clip,
                ..rig()
            },
            Pcg64 { state: 1, inc: 3 },
        );
        for k in 0..6 {
            g.step(
                (0.0, -0.3 + 0.12 * k as f64, 0.0),
                &wall,
                &mut out,
                &mut exp,
            );
        }
        g.step((0.0, 0.0, 0.0), &readings, &mut out, &mut exp);
        assert!(out[0].specular && out[0].range == out[0].predicted);
    }

    #[test]
    fn an_agreement_at_the_threshold_is_left_to_the_callers_exp() {
        // After the wall of the test above, the 3 m reading's agreement is exp(q) with q =
        // -0.5 ((3 - p) / 0.15)^2. With min_confidence set to that value the kernel asks `tie`,
        // and decides by its answer: specular when it says 0, not when it says 1.
        let angles = [-20.0f64, -10.0, 0.0, 10.0, 20.0];
        let wall: Vec<f64> = angles.iter().map(|a| 1.0 / a.to_radians().cos()).collect();
        let blank = Assessed {
            range: 0.0,
            predicted: 0.0,
            incidence: 0.0,
            specular: false,
        };
        let mut out = [blank; 5];
        let mut f = LfpState::new(rig(), Pcg64 { state: 1, inc: 3 });
        for k in 0..6 {
            let y = -0.3 + 0.12 * k as f64;
            f.step((0.0, y, 0.0), &wall, &mut out, &mut |q: f64| q.exp());
        }
        let mut readings = wall.clone();
        readings[0] = 3.0;
        let mut probe = f.clone();
        probe.step((0.0, 0.0, 0.0), &readings, &mut out, &mut |q: f64| q.exp());
        let t = (3.0 - out[0].predicted) / 0.15;
        let at = (-0.5 * (t * t)).exp();
        for (answer, specular) in [(0.0, true), (1.0, false)] {
            let mut g = f.clone();
            g.settings.min_confidence = at;
            let mut asked = 0;
            let mut tie = |_: f64| {
                asked += 1;
                answer
            };
            g.step((0.0, 0.0, 0.0), &readings, &mut out, &mut tie);
            assert_eq!(asked, 1);
            assert_eq!(out[0].specular, specular);
        }
    }
}
