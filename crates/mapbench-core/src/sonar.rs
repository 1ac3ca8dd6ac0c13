//! The sonar model of the simulator (DESIGN section 6), noiseless: the caller adds the range
//! noise and the cross-talk.
//!
//! Units and frames are those of [`crate::raycast`]: grid-local cells and radians.
//!
//! # Model
//!
//! A transducer at `(u, v)` with heading `h` sends rays across its cone: one at every multiple
//! of `ray_step` from the heading whose offset is within `beam_width / 2` (so `2 floor(w / 2 /
//! ray_step) + 1` rays, symmetric about the axis; the cone's edges are rays when `w / 2` is a
//! multiple of the step, e.g. 31 rays from -15 to +15 degrees for the Pioneer's 30-degree beam).
//! Each ray is traced to the first surface it meets ([`crate::raycast`]), where the surface's
//! normal `n` is estimated from the grid ([`crate::raycast::surface_normal`]: a staircase's face
//! normal is wrong for oblique walls).
//!
//! Surfaces are specular, with the critical angle `c` as the spread of their facets: a surface
//! point hit by sound arriving along `d` sends it on toward direction `u` when `n` lies within
//! `c` of the bisector of `-d` and `u` (the facet that would mirror `d` into `u`). Hence:
//!
//! - First hit, at distance `r`: toward the transducer `u = -d`, so the rule is the incidence
//!   angle `phi = angle(-d, n) <= c`, and the echo is *direct*, at range `r`.
//! - Otherwise the ray is mirrored about `n` (or about the face it entered, when mirroring about
//!   `n` would send it back into the cell it hit, which happens at grazing incidence on a
//!   staircase) and traced on from just off the surface, for up to `max_bounces` reflections.
//!   At each later hit, after a path of length `L` from the transducer:
//!   - the sound goes straight back to the transducer when the line from the hit point to the
//!     transducer is unobstructed, arrives within the cone (the direction from the transducer
//!     to the point is within `w / 2` of the heading: the receiver's lobe is the emitter's),
//!     and the surface there faces that way by the rule above: a *multipath* echo at range
//!     `(L + |point - transducer|) / 2`, half the path out and back;
//!   - failing that, a surface hit within the critical angle (`phi <= c`) sends the sound back
//!     the way it came, mirror by mirror, into the cone along the ray it left on: a multipath
//!     echo at range `L` (the phantom behind a mirror: a wall seen obliquely, via another
//!     surface met at near-normal incidence);
//!   - failing both, the ray is mirrored again.
//!
//!   A ray ends at its first return: after one of the first kind no later one could be nearer
//!   (the path on is longer than the straight way back), after one of the second the sound has
//!   gone back. A concave right-angled corner is the classic case of the first kind: two
//!   mirrorings send a ray back parallel to itself, close to the transducer when the corner is
//!   in the cone.
//!
//! Rough surfaces also scatter: a first hit beyond the critical angle, at incidence `phi`,
//! returns a *diffuse* echo (kind direct) with probability `p0 ^ (1 / cos^2 phi)`, drawn per ray,
//! where `p0` ([`SonarParams::diffuse`], the surface's material) is that probability at normal
//! incidence; otherwise the mirror law above takes the ray on. The law is reconstructed from
//! two standard ingredients of acoustic scattering: the intensity a rough surface scatters back
//! falls as `cos^2 phi` (Lambert's law, H. Medwin and C. S. Clay, "Fundamentals of Acoustical
//! Oceanography", Academic Press 1998, section 10; K. V. Mackenzie, JASA 33 (1961) 1498-1504),
//! and the amplitude of an echo from many random facets is Rayleigh distributed, so that it
//! exceeds a fixed detection threshold (the Polaroid's) with probability `exp(-k / cos^2 phi)`,
//! which is `p0 ^ (1 / cos^2 phi)` with `p0 = exp(-k)`. `p0 = 0` is the perfect mirror of the
//! rules above. Sound scattered at later bounces is not traced.
//!
//! Each surface cell can have its own material ([`Materials`]: a per-cell index into a table of
//! `p0`); the `p0` of a first hit is that of the cell hit, and cells of index 0 (every cell,
//! without a material map) take [`SonarParams::diffuse`], the default. A ray's draw does not
//! depend on the material, so a material map whose cells all have the default's `p0` gives
//! the readings of no map, bit for bit.
//!
//! The reading is the nearest echo of all rays, direct before multipath at equal range; echoes
//! nearer than `min_range` are *discarded* (the receiver is blanked while the transducer rings
//! down, so a real sonar does not hear them; the ray they came from ends there, and the reading
//! is the nearest of the other rays' echoes), and so are echoes beyond `max_range`. No echo gives
//! `max_range` and kind [`NO_ECHO`]. `axis_range` is the true distance to the first surface along
//! the heading (one exact cast, `max_range` when there is none), for the simulated log's ground
//! truth.
//!
//! A transducer inside a surface cell reads `min_range`, a direct echo (`axis_range` 0). The
//! robot's clearance is tested between cell centres, so a body at its radius from a wall may
//! overlap the wall's cell by up to half a cell, and a transducer on its rim may then lie in
//! that cell: the wall is there, as near as the sonar can report. Blanking would discard every
//! ray's echo (each starts in the cell, at distance 0) and make the reading no echo, which a map
//! builder takes as free space through the wall, out of the world.
//!
//! The model follows R. Kuc and M. W. Siegel, "Physically Based Simulation Model for Acoustic
//! Sensor Robot Navigation", IEEE TPAMI 9(6) (1987) 766-778 (specular surfaces, echoes only from
//! surfaces near normal incidence, multiple reflections), traced with rays as in the sonar
//! simulators of mobile-robot packages.

use crate::error::{Error, Result};
use crate::raycast::{
    self, cast_dir, par_map, surface_normal, surface_normal_on_side, unit_toward, viewer_side,
    RayCaster, MAX_NORMAL_RADIUS,
};
use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};

/// A fresh id per [`sonar_scan`] call, for [`NORMALS`].
static SCANS: AtomicU64 = AtomicU64::new(1);

/// Most normals a thread keeps (about 40 bytes each); the cache starts over beyond.
const MAX_CACHED_NORMALS: usize = 1 << 20;

/// A scan's id and its normals by key (see [`NORMALS`]).
type NormalCache = (u64, HashMap<u64, Option<(f64, f64)>>);

thread_local! {
    /// Each thread's surface normals of the current scan, by `cell << 8 | side`
    /// ([`viewer_side`]): the estimate depends on the cell and those 8 bits only (`None`: the
    /// fallback toward the viewer), and the rays of a scan meet the same wall cells from the
    /// same sides again and again. Cleared when another scan's id comes.
    static NORMALS: RefCell<NormalCache> = RefCell::new((0, HashMap::new()));
}

/// Kind of an echo: straight back from the first surface on the ray. Same code as Python's
/// `ReadingKind.DIRECT`.
pub const DIRECT: u8 = 1;
/// Kind of an echo that came back after one or more mirror reflections (`ReadingKind.MULTIPATH`).
pub const MULTIPATH: u8 = 2;
/// Kind of a reading with no echo: the range is `max_range` (`ReadingKind.NONE`).
pub const NO_ECHO: u8 = 4;

/// Most mirror reflections [`SonarParams::check`] accepts.
pub const MAX_BOUNCES: u32 = 16;
/// Most rays per cone [`SonarParams::check`] accepts.
pub const MAX_RAYS: usize = 10_001;

/// Sonar parameters, in cells and radians (the caller converts metres with the grid's
/// resolution).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarParams {
    /// Full opening angle of the cone [rad], in [0, pi]; 0 gives the axis ray only.
    pub beam_width: f64,
    /// Angle between neighbouring rays of the cone [rad], > 0 (1 degree by default).
    pub ray_step: f64,
    /// Largest angle between a surface's normal and the direction that mirrors the sound back,
    /// for the surface to return an echo [rad], in [0, pi/2] (22.5 degrees by default).
    pub critical_angle: f64,
    /// Mirror reflections traced after the first hit (`K`, 2 by default), at most
    /// [`MAX_BOUNCES`].
    pub max_bounces: u32,
    /// Echoes nearer than this are discarded [cells], >= 0.
    pub min_range: f64,
    /// Echoes beyond this are discarded, and it is the reading when there is none [cells],
    /// finite, > `min_range`.
    pub max_range: f64,
    /// Radius (Chebyshev) of the window of [`surface_normal`] [cells], in
    /// `1..=MAX_NORMAL_RADIUS` (3 by default).
    pub normal_radius: i64,
    /// Probability of a diffuse echo from a surface met at normal incidence, in [0, 1] (the
    /// surface's roughness; 0, the default, a perfect mirror): see the module documentation.
    pub diffuse: f64,
}

impl SonarParams {
    /// The Pioneer 3-DX's sonar of DESIGN section 6 on a grid of `resolution_m` cells: a
    /// 30-degree beam sampled every degree (31 rays), critical angle 22.5 degrees, 2
    /// reflections, range 0.1 m to 5 m (2 and 100 cells at 0.05 m), normal window of radius 3.
    pub fn pioneer(resolution_m: f64) -> SonarParams {
        SonarParams {
            beam_width: 30f64.to_radians(),
            ray_step: 1f64.to_radians(),
            critical_angle: 22.5f64.to_radians(),
            max_bounces: 2,
            min_range: 0.1 / resolution_m,
            max_range: 5.0 / resolution_m,
            normal_radius: 3,
            diffuse: 0.0,
        }
    }

    /// Whether every field is in its valid range (see the fields), and the cone has at most
    /// [`MAX_RAYS`] rays.
    pub fn check(&self) -> Result<()> {
        let bad = |what: String| Err(Error::InvalidArgument(what));
        if !(self.beam_width >= 0.0 && self.beam_width <= std::f64::consts::PI) {
            return bad(format!(
                "beam_width must be in [0, pi] rad, got {}",
                self.beam_width
            ));
        }
        if !(self.ray_step > 0.0 && self.ray_step.is_finite()) {
            return bad(format!(
                "ray_step must be finite and > 0 rad, got {}",
                self.ray_step
            ));
        }
        if self.beam_width / 2.0 / self.ray_step > (MAX_RAYS / 2) as f64 {
            return bad(format!(
                "beam_width / ray_step gives more than {MAX_RAYS} rays: {} / {}",
                self.beam_width, self.ray_step
            ));
        }
        if !(self.critical_angle >= 0.0 && self.critical_angle <= std::f64::consts::FRAC_PI_2) {
            return bad(format!(
                "critical_angle must be in [0, pi/2] rad, got {}",
                self.critical_angle
            ));
        }
        if self.max_bounces > MAX_BOUNCES {
            return bad(format!(
                "max_bounces must be at most {MAX_BOUNCES}, got {}",
                self.max_bounces
            ));
        }
        if !(self.min_range >= 0.0 && self.max_range.is_finite() && self.max_range > self.min_range)
        {
            return bad(format!(
                "ranges must satisfy 0 <= min_range < max_range < inf, got {} and {}",
                self.min_range, self.max_range
            ));
        }
        if !(0.0..=1.0).contains(&self.diffuse) {
            return bad(format!("diffuse must be in [0, 1], got {}", self.diffuse));
        }
        if !(1..=MAX_NORMAL_RADIUS).contains(&self.normal_radius) {
            return bad(format!(
                "normal_radius must be in 1..={MAX_NORMAL_RADIUS}, got {}",
                self.normal_radius
            ));
        }
        Ok(())
    }

    /// Offsets of the cone's rays from the heading [rad], ascending: `k * ray_step` for every
    /// integer `k` with `|k * ray_step| <= beam_width / 2` (a relative 1e-9 of slack keeps the
    /// edges when `beam_width / 2` is a multiple of the step up to rounding).
    pub fn ray_offsets(&self) -> Vec<f64> {
        let k = (self.beam_width / 2.0 / self.ray_step * (1.0 + 1e-9)).floor() as i64;
        (-k..=k).map(|i| i as f64 * self.ray_step).collect()
    }
}

/// A reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Echo {
    /// Range of the nearest echo [cells]; `max_range` when there is none.
    pub range: f64,
    /// [`DIRECT`], [`MULTIPATH`] or [`NO_ECHO`].
    pub kind: u8,
    /// True distance to the first surface along the transducer's axis [cells]; `max_range`
    /// when there is none within it.
    pub axis_range: f64,
}

/// The surfaces' materials, cell by cell: cell `i` (flat index `row * cols + col`) has the
/// diffuse-echo probability at normal incidence `p0` ([`SonarParams::diffuse`]) of index
/// `index[i]`: the default `SonarParams::diffuse` for 0, `diffuse[k - 1]` for `k >= 1`. Only
/// surface cells are read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Materials<'a> {
    /// One material index per cell of the grid, each at most `diffuse.len()`.
    pub index: &'a [u8],
    /// The `p0` of indices 1, 2, ..., each in [0, 1].
    pub diffuse: &'a [f64],
}

impl Materials<'_> {
    /// Whether the map fits a grid of `cells` cells: one index per cell, each naming an entry
    /// of the table (or the default), every entry in [0, 1].
    pub fn check(&self, cells: usize) -> Result<()> {
        let bad = |what: String| Err(Error::InvalidArgument(what));
        if self.index.len() != cells {
            return bad(format!(
                "the material map has {} cells, the grid {cells}",
                self.index.len()
            ));
        }
        if let Some(p0) = self.diffuse.iter().find(|p0| !(0.0..=1.0).contains(*p0)) {
            return bad(format!("material diffuse must be in [0, 1], got {p0}"));
        }
        if let Some(&k) = self
            .index
            .iter()
            .find(|&&k| k as usize > self.diffuse.len())
        {
            return bad(format!(
                "material index {k} is beyond the table of {} materials",
                self.diffuse.len()
            ));
        }
        Ok(())
    }
}

/// What the rays of one reading share.
struct Cone<'a> {
    occ: &'a [u8],
    dist: Option<&'a [f64]>,
    /// The mask prepared for many casts (bit-packed, with empty blocks leapt over; the same
    /// hits as the exact traversal), when the caller made one.
    caster: Option<&'a RayCaster>,
    /// The scan's id for the cache of surface normals ([`NORMALS`]); 0: no cache.
    scan: u64,
    rows: usize,
    cols: usize,
    p: &'a SonarParams,
    materials: Option<&'a Materials<'a>>,
    pos: (f64, f64),
    axis: (f64, f64),
    cos_crit: f64,
    cos_half: f64,
}

/// Starting points of reflected rays and of lines of sight are moved this far off the surface
/// [cells], into the free cell the ray came from.
const OFF_SURFACE: f64 = 1e-7;

impl Cone<'_> {
    /// The `p0` of the surface cell `cell` (see [`Materials`]).
    fn diffuse_at(&self, cell: usize) -> f64 {
        match self.materials {
            Some(m) if m.index[cell] > 0 => m.diffuse[m.index[cell] as usize - 1],
            _ => self.p.diffuse,
        }
    }

    /// [`surface_normal`] of `cell` seen from `toward`, through the scan's cache.
    fn normal(&self, cell: usize, toward: (f64, f64)) -> (f64, f64) {
        let radius = self.p.normal_radius;
        if self.scan == 0 {
            return surface_normal(self.occ, self.rows, self.cols, cell, toward, radius);
        }
        let side = viewer_side(toward);
        let got = NORMALS.with(|cache| {
            let mut cache = cache.borrow_mut();
            let (id, map) = &mut *cache;
            if *id != self.scan || map.len() >= MAX_CACHED_NORMALS {
                map.clear();
                *id = self.scan;
            }
            *map.entry((cell as u64) << 8 | side as u64)
                .or_insert_with(|| {
                    surface_normal_on_side(self.occ, self.rows, self.cols, cell, side, radius)
                })
        });
        got.unwrap_or_else(|| unit_toward(toward))
    }

    fn cast(&self, from: (f64, f64), dir: (f64, f64), max_range: f64) -> raycast::Hit {
        match (self.dist, self.caster) {
            (None, Some(caster)) => caster.cast_dir(from, dir, max_range),
            _ => cast_dir(
                self.occ, self.dist, self.rows, self.cols, from, dir, max_range,
            ),
        }
    }

    /// The echo of the ray leaving along `dir` whose first hit is `first`, with a range of at
    /// most `limit` (the caller's best so far), as `(range, kind)`; see the module
    /// documentation.
    fn trace(
        &self,
        dir: (f64, f64),
        first: raycast::Hit,
        limit: f64,
        uniform: f64,
    ) -> Option<(f64, u8)> {
        let accept = |range: f64, kind: u8| (range >= self.p.min_range).then_some((range, kind));
        let (mut d, mut from, mut hit, mut path) = (dir, self.pos, first, 0.0);
        for bounce in 0..=self.p.max_bounces {
            let cell = hit.cell?;
            let at = (from.0 + hit.distance * d.0, from.1 + hit.distance * d.1);
            path += hit.distance;
            let n = self.normal(cell, (-d.0, -d.1));
            let dn = d.0 * n.0 + d.1 * n.1;
            let off = (
                at.0 + OFF_SURFACE * hit.normal.0,
                at.1 + OFF_SURFACE * hit.normal.1,
            );
            if bounce == 0 {
                if -dn >= self.cos_crit || uniform < diffuse_probability(self.diffuse_at(cell), -dn)
                {
                    return accept(path, DIRECT);
                }
            } else {
                // Straight back to the transducer.
                let to = (self.pos.0 - at.0, self.pos.1 - at.1);
                let back = (to.0 * to.0 + to.1 * to.1).sqrt();
                let range = (path + back) / 2.0;
                if range <= limit && back > 0.0 {
                    let u = (to.0 / back, to.1 / back);
                    let in_cone = -(u.0 * self.axis.0 + u.1 * self.axis.1) >= self.cos_half;
                    let h = (u.0 - d.0, u.1 - d.1);
                    let h_len = (h.0 * h.0 + h.1 * h.1).sqrt();
                    let facing = h_len > 1e-12 && (h.0 * n.0 + h.1 * n.1) >= self.cos_crit * h_len;
                    if in_cone && facing && self.cast(off, u, back).cell.is_none() {
                        return accept(range, MULTIPATH);
                    }
                }
                // Back the way it came.
                if -dn >= self.cos_crit {
                    return if path <= limit {
                        accept(path, MULTIPATH)
                    } else {
                        None
                    };
                }
            }
            if bounce == self.p.max_bounces {
                return None;
            }
            let mirror = |m: (f64, f64)| {
                let dm = d.0 * m.0 + d.1 * m.1;
                (d.0 - 2.0 * dm * m.0, d.1 - 2.0 * dm * m.1)
            };
            let mut r = mirror(n);
            let face = hit.normal;
            if dn >= 0.0 || r.0 * face.0 + r.1 * face.1 < -1e-9 {
                r = mirror(face);
            }
            let len = (r.0 * r.0 + r.1 * r.1).sqrt();
            r = (r.0 / len, r.1 / len);
            let budget = 2.0 * limit - path;
            if budget <= 0.0 {
                return None;
            }
            hit = self.cast(off, r, budget);
            (d, from) = (r, off);
        }
        None
    }
}

/// Probability of a diffuse echo at an incidence whose cosine is `cos_phi`, for a surface with
/// probability `p0` at normal incidence: `p0 ^ (1 / cos^2 phi)` (0 at or beyond grazing).
pub fn diffuse_probability(p0: f64, cos_phi: f64) -> f64 {
    if p0 <= 0.0 || cos_phi <= 0.0 {
        0.0
    } else {
        p0.powf(1.0 / (cos_phi * cos_phi))
    }
}

/// A uniform number in [0, 1) for ray `k` of the reading salted `salt` (SplitMix64, S. Vigna):
/// the rays' draws are independent of each other and of the order readings are computed in.
fn ray_uniform(salt: u64, k: usize) -> f64 {
    let mut z = salt ^ (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Whether echo `a` is better than `b`: nearer, or as near and direct.
fn better(a: (f64, u8), b: (f64, u8)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// The noiseless reading of the transducer at `pose = (u, v, heading)` (cells, radians, grid
/// frame) on the grid `occ` (non-zero = surface), by the model of the module documentation.
/// `dist_cells`, the distance field of [`raycast::cast_distance_field`], only changes the speed
/// of the casts (their hits are identical; at sonar ranges in rooms, `None` is the faster).
///
/// The rays are traced on in the order of their first hits, nearest first, and those whose
/// first hit lies beyond the best echo found so far are not (no echo of theirs can be nearer),
/// so the work adapts to the scene; the result does not depend on it.
///
/// # Panics
///
/// When a slice's length differs from `rows * cols`, `p.check()` fails or the pose is not
/// finite.
pub fn sonar_reading(
    occ: &[u8],
    dist_cells: Option<&[f64]>,
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    p: &SonarParams,
) -> Echo {
    check(occ, dist_cells, rows, cols, p, None);
    reading(
        occ,
        dist_cells,
        (None, 0),
        rows,
        cols,
        pose,
        p,
        None,
        &p.ray_offsets(),
        0,
    )
}

fn check(
    occ: &[u8],
    dist_cells: Option<&[f64]>,
    rows: usize,
    cols: usize,
    p: &SonarParams,
    materials: Option<&Materials>,
) {
    assert_eq!(
        occ.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    if let Some(d) = dist_cells {
        assert_eq!(
            d.len(),
            rows * cols,
            "distance field size does not match rows x cols"
        );
    }
    if let Err(e) = p.check() {
        panic!("invalid sonar parameters: {e}");
    }
    if let Some(Err(e)) = materials.map(|m| m.check(rows * cols)) {
        panic!("invalid materials: {e}");
    }
}

#[allow(clippy::too_many_arguments)]
fn reading(
    occ: &[u8],
    dist: Option<&[f64]>,
    (caster, scan): (Option<&RayCaster>, u64),
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    p: &SonarParams,
    materials: Option<&Materials>,
    offsets: &[f64],
    salt: u64,
) -> Echo {
    let (u, v, heading) = pose;
    assert!(
        u.is_finite() && v.is_finite() && heading.is_finite(),
        "pose must be finite, got {pose:?}"
    );
    let inside = u >= 0.0 && v >= 0.0 && (u as usize) < cols && (v as usize) < rows;
    if inside && occ[v as usize * cols + u as usize] != 0 {
        return Echo {
            range: p.min_range,
            kind: DIRECT,
            axis_range: 0.0,
        };
    }
    let (s, c) = raycast::sin_cos(heading);
    let cone = Cone {
        occ,
        dist,
        caster,
        scan,
        rows,
        cols,
        p,
        materials,
        pos: (u, v),
        axis: (c, s),
        cos_crit: p.critical_angle.cos(),
        // The cone's edge rays are inside it, whatever the rounding.
        cos_half: (p.beam_width / 2.0).cos() - 1e-12,
    };
    let mut best = (p.max_range, NO_ECHO);
    // Every ray's first hit, nearest first: no echo of a ray can be nearer than its first hit,
    // so once one is as near as the best echo so far, the others need no tracing (and their
    // surface normals, the costly part, no estimate).
    let mut firsts: Vec<(f64, usize, (f64, f64), raycast::Hit)> = offsets
        .iter()
        .enumerate()
        .map(|(k, &off)| {
            let (s, c) = raycast::sin_cos(heading + off);
            let dir = if off == 0.0 { cone.axis } else { (c, s) };
            let hit = cone.cast(cone.pos, dir, p.max_range);
            (hit.distance, k, dir, hit)
        })
        .collect();
    // The axis ray's first hit (offsets are symmetric, the axis in the middle) is the truth.
    let axis_range = firsts[offsets.len() / 2].0;
    firsts.retain(|f| f.3.cell.is_some());
    firsts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let rough = p.diffuse > 0.0 || materials.is_some_and(|m| m.diffuse.iter().any(|&d| d > 0.0));
    for &(distance, k, dir, first) in &firsts {
        if distance > best.0 || (distance == best.0 && best.1 == DIRECT) {
            break;
        }
        let uniform = if rough { ray_uniform(salt, k) } else { 1.0 };
        if let Some(echo) = cone.trace(dir, first, best.0, uniform) {
            if better(echo, best) {
                best = echo;
            }
        }
    }
    Echo {
        range: best.0,
        kind: best.1,
        axis_range,
    }
}

/// Readings of [`sonar_reading`] for every pose, in order, reading `i` salted `salts[i]` (the
/// draws of rough surfaces' diffuse echoes; 0 for every reading without salts), the surfaces'
/// `p0` cell by cell from `materials` (`None`: `p.diffuse` everywhere). Large batches are
/// spread over [`crate::raycast::default_threads`] threads (`std::thread::scope`, contiguous
/// chunks); the output does not depend on the number of threads.
///
/// # Panics
///
/// As [`sonar_reading`], and when `materials.check(rows * cols)` fails.
#[allow(clippy::too_many_arguments)]
pub fn sonar_scan(
    occ: &[u8],
    dist_cells: Option<&[f64]>,
    rows: usize,
    cols: usize,
    poses: &[(f64, f64, f64)],
    p: &SonarParams,
    materials: Option<&Materials>,
    salts: Option<&[u64]>,
) -> Vec<Echo> {
    check(occ, dist_cells, rows, cols, p, materials);
    if let Some(s) = salts {
        assert_eq!(s.len(), poses.len(), "one salt per pose");
    }
    let offsets = p.ray_offsets();
    // Without a distance field the casts go through a RayCaster made for the batch (the same
    // hits as the exact traversal, bit for bit; tested in crate::raycast): packing the mask
    // costs a pass over it, the casts of a batch far more. Too large a mask to pack keeps the
    // exact traversal.
    let caster = if dist_cells.is_none() {
        RayCaster::new(occ, rows, cols).ok()
    } else {
        None
    };
    let scan = SCANS.fetch_add(1, Ordering::Relaxed);
    par_map(poses.len(), READINGS_PER_THREAD, |i| {
        let salt = salts.map_or(0, |s| s[i]);
        reading(
            occ,
            dist_cells,
            (caster.as_ref(), scan),
            rows,
            cols,
            poses[i],
            p,
            materials,
            &offsets,
            salt,
        )
    })
}

/// Readings per thread at least, so that starting a thread pays.
const READINGS_PER_THREAD: usize = 256;

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::SQRT_2;

    /// Cells of 0.05 m: 20 cells per metre.
    const RES: f64 = 0.05;

    fn params() -> SonarParams {
        SonarParams::pioneer(RES)
    }

    /// A grid with the cells `fill(row, col)` marks occupied.
    fn grid(rows: usize, cols: usize, fill: impl Fn(usize, usize) -> bool) -> Vec<u8> {
        (0..rows * cols)
            .map(|i| fill(i / cols, i % cols) as u8)
            .collect()
    }

    fn deg(x: f64) -> f64 {
        x.to_radians()
    }

    fn read(occ: &[u8], rows: usize, cols: usize, pose: (f64, f64, f64)) -> Echo {
        let e = sonar_reading(occ, None, rows, cols, pose, &params());
        // The distance field changes nothing.
        let d = crate::edt::distance(occ, rows, cols, 1.0).unwrap();
        assert_eq!(sonar_reading(occ, Some(&d), rows, cols, pose, &params()), e);
        e
    }

    #[test]
    fn pioneer_cone_has_31_rays_and_edges() {
        let p = params();
        assert!(p.check().is_ok());
        assert_eq!(p.min_range, 2.0);
        assert_eq!(p.max_range, 100.0);
        let offsets = p.ray_offsets();
        assert_eq!(offsets.len(), 31);
        assert!((offsets[0] + deg(15.0)).abs() < 1e-12 && (offsets[30] - deg(15.0)).abs() < 1e-12);
        assert_eq!(offsets[15], 0.0);
        // Edges off the step grid are not rays: a 10-degree beam every 3 degrees is -3, 0, 3.
        let q = SonarParams {
            beam_width: deg(10.0),
            ray_step: deg(3.0),
            ..p
        };
        assert_eq!(q.ray_offsets().len(), 3);
        // A zero beam is the axis alone.
        let q = SonarParams {
            beam_width: 0.0,
            ..p
        };
        assert_eq!(q.ray_offsets(), vec![0.0]);
    }

    #[test]
    fn bad_parameters_are_refused() {
        let p = params();
        for q in [
            SonarParams { ray_step: 0.0, ..p },
            SonarParams {
                beam_width: -0.1,
                ..p
            },
            SonarParams {
                beam_width: 4.0,
                ..p
            },
            SonarParams {
                critical_angle: 2.0,
                ..p
            },
            SonarParams {
                max_range: f64::INFINITY,
                ..p
            },
            SonarParams {
                min_range: 200.0,
                ..p
            },
            SonarParams {
                normal_radius: 0,
                ..p
            },
            SonarParams {
                max_bounces: MAX_BOUNCES + 1,
                ..p
            },
            SonarParams {
                ray_step: 1e-9,
                ..p
            },
        ] {
            assert!(q.check().is_err(), "{q:?}");
        }
    }

    #[test]
    fn head_on_wall_at_two_metres() {
        // A long wall 4 cells thick whose near face is the line u = 100 (cells [*, 100..104] of
        // a 161 x 110 grid). From (60.0, 80.5) looking along +u, the axis ray enters the wall
        // through that face at exactly 40 cells = 2.000 m; every other ray of the cone meets it
        // at 40 / cos(offset) > 40, and the face's normal is exactly (-1, 0), so all are direct
        // echoes and the nearest is the axis: 40 cells.
        let (rows, cols) = (161, 110);
        let occ = grid(rows, cols, |_, c| (100..104).contains(&c));
        let e = read(&occ, rows, cols, (60.0, 80.5, 0.0));
        assert_eq!(
            e,
            Echo {
                range: 40.0,
                kind: DIRECT,
                axis_range: 40.0
            }
        );
        assert_eq!(e.range * RES, 2.0);
        // The reading is the distance to the face of the first wall cell: from the centre of
        // cell column 60, (60.5, 80.5), it is 39.5 cells = 1.975 m.
        let e = read(&occ, rows, cols, (60.5, 80.5, 0.0));
        assert_eq!((e.range, e.kind), (39.5, DIRECT));
    }

    #[test]
    fn a_wall_nearer_than_min_range_is_not_heard() {
        // The same wall 1.5 cells ahead, under the 2-cell (0.1 m) minimum: its echoes are
        // discarded, and nothing else is in the cone, so no echo; the axis distance is still
        // the truth.
        let (rows, cols) = (161, 110);
        let occ = grid(rows, cols, |_, c| (100..104).contains(&c));
        let e = read(&occ, rows, cols, (98.5, 80.5, 0.0));
        assert_eq!(
            e,
            Echo {
                range: 100.0,
                kind: NO_ECHO,
                axis_range: 1.5
            }
        );
    }

    #[test]
    fn a_transducer_inside_a_wall_cell_hears_the_wall_at_min_range() {
        // The wall of cells [*, 100..104]; a transducer at u = 100.3, inside cell 100, facing
        // away from the wall or into it: the reading is the 2-cell minimum range, direct, not a
        // no-echo reading that would clear space through the wall.
        let (rows, cols) = (161, 110);
        let occ = grid(rows, cols, |_, c| (100..104).contains(&c));
        for heading in [0.0, std::f64::consts::PI, 1.0] {
            let e = read(&occ, rows, cols, (100.3, 80.5, heading));
            assert_eq!(
                e,
                Echo {
                    range: 2.0,
                    kind: DIRECT,
                    axis_range: 0.0
                }
            );
        }
        // Just outside the cell, facing away: the ordinary model (no surface ahead: no echo).
        let e = read(&occ, rows, cols, (99.9, 80.5, std::f64::consts::PI));
        assert_eq!(e.kind, NO_ECHO);
    }

    #[test]
    fn diffuse_echoes_follow_the_model() {
        // The law by hand: p0 = 0.5 at 60 degrees (cos^2 = 1/4) gives 0.5^4 = 0.0625; normal
        // incidence gives p0; grazing 0; a mirror 0 everywhere.
        assert!((diffuse_probability(0.5, 0.5) - 0.0625).abs() < 1e-12);
        assert_eq!(diffuse_probability(0.5, 1.0), 0.5);
        assert_eq!(diffuse_probability(0.5, 0.0), 0.0);
        assert_eq!(diffuse_probability(0.0, 0.9), 0.0);
        // One ray (beam 0) at 60 degrees to a straight wall, beyond the 22.5-degree critical
        // angle, no bounce: a mirror never echoes, a rough wall with the law's probability,
        // within 4.5 binomial standard deviations over 4000 salted readings.
        let (rows, cols) = (201, 160);
        let occ = grid(rows, cols, |_, c| (140..144).contains(&c));
        let p = |diffuse: f64| SonarParams {
            beam_width: 0.0,
            max_bounces: 0,
            diffuse,
            ..params()
        };
        let poses = vec![(100.5, 100.5, deg(60.0)); 4000];
        let salts: Vec<u64> = (0..4000u64).map(|i| i * 7919 + 1).collect();
        let mirror = sonar_scan(&occ, None, rows, cols, &poses, &p(0.0), None, Some(&salts));
        assert!(mirror.iter().all(|e| e.kind == NO_ECHO));
        for p0 in [0.5, 0.9] {
            let scan = sonar_scan(&occ, None, rows, cols, &poses, &p(p0), None, Some(&salts));
            let hits = scan.iter().filter(|e| e.kind == DIRECT).count() as f64;
            let q = diffuse_probability(p0, deg(60.0).cos());
            let sd = (4000.0 * q * (1.0 - q)).sqrt();
            assert!(
                (hits - 4000.0 * q).abs() < 4.5 * sd,
                "p0 {p0}: {hits} hits, q {q}"
            );
            // A diffuse echo is at the wall: 39.5 cells along the axis / cos 60 = 79 cells.
            let e = scan.iter().find(|e| e.kind == DIRECT).unwrap();
            assert!((e.range - 79.0).abs() < 0.5, "{}", e.range);
        }
        // A head-on wall echoes whatever the surface.
        let head_on = vec![(100.5, 100.5, 0.0); 10];
        let scan = sonar_scan(&occ, None, rows, cols, &head_on, &p(0.0), None, None);
        assert!(scan.iter().all(|e| e.kind == DIRECT));
    }

    #[test]
    fn materials_set_each_cells_law() {
        // Two walls at 60 degrees of incidence from one ray (beam 0, no bounce): wall A, the
        // vertical face u = 140 (cells [*, 140..144]), met from (100.5, 100.5) heading 60
        // degrees, and wall W, the vertical face u = 60 (cells [*, 56..60]), met from the same
        // point heading 120 degrees (both 39.5 / cos 60 = 79 cells away, the law's probability
        // p0 ^ 4 at cos^2 60 = 1/4). Material index 1 (a rough box, p0 0.9) on wall A, 0 (the
        // default) on W.
        let (rows, cols) = (201, 160);
        let occ = grid(rows, cols, |_, c| {
            (140..144).contains(&c) || (56..60).contains(&c)
        });
        let index = grid(rows, cols, |_, c| (140..144).contains(&c));
        let p = |diffuse: f64| SonarParams {
            beam_width: 0.0,
            max_bounces: 0,
            diffuse,
            ..params()
        };
        let n = 4000usize;
        let salts: Vec<u64> = (0..n as u64).map(|i| i * 7919 + 1).collect();
        // The n readings (salted) of a transducer at (100.5, 100.5) looking at `heading` [deg].
        let scan = |heading: f64, p0: f64, m: Option<&Materials>| {
            let poses = vec![(100.5, 100.5, deg(heading)); n];
            sonar_scan(&occ, None, rows, cols, &poses, &p(p0), m, Some(&salts))
        };
        let hits = |scan: &[Echo]| scan.iter().filter(|e| e.kind == DIRECT).count() as f64;
        let within_law = |h: f64, p0: f64| {
            let q = diffuse_probability(p0, deg(60.0).cos());
            let sd = (n as f64 * q * (1.0 - q)).sqrt();
            (h - n as f64 * q).abs() < 4.5 * sd
        };
        // A rough box in a mirror world: where the mirror law gives no echo, the box answers
        // with the diffuse law's probability 0.9^4 = 0.656; the mirror walls never do.
        let rough_box = Materials {
            index: &index,
            diffuse: &[0.9],
        };
        let m = Some(&rough_box);
        let a = scan(60.0, 0.0, m);
        assert!(within_law(hits(&a), 0.9), "{}", hits(&a));
        assert!((a.iter().find(|e| e.kind == DIRECT).unwrap().range - 79.0).abs() < 0.5);
        let w = scan(120.0, 0.0, m);
        assert!(w.iter().all(|e| e.kind == NO_ECHO));
        // A mirror wall (index 1, p0 0) in a rough world (default 0.9): the mirror keeps the
        // mirror law, the other wall follows the default's.
        let mirror_wall = Materials {
            index: &index,
            diffuse: &[0.0],
        };
        let m = Some(&mirror_wall);
        let a = scan(60.0, 0.9, m);
        assert!(a.iter().all(|e| e.kind == NO_ECHO));
        let w = scan(120.0, 0.9, m);
        assert!(within_law(hits(&w), 0.9), "{}", hits(&w));
        // The same wall W without a material map: the same draws, the same readings.
        let plain = scan(120.0, 0.9, None);
        assert_eq!(w, plain);
    }

    #[test]
    fn a_default_material_map_changes_nothing() {
        // Every cell of index 0, or every surface of a material with the default's p0, gives
        // the readings without a map, bit for bit, for a mirror and a rough default alike.
        let side = 180;
        let occ = rooms(side);
        let poses = free_poses(&occ, side, 3, 400);
        let salts: Vec<u64> = (0..poses.len() as u64).map(|i| i * 31 + 5).collect();
        let zeros = vec![0u8; side * side];
        let ones = vec![1u8; side * side];
        for default in [0.0, 0.6] {
            let p = SonarParams {
                diffuse: default,
                ..params()
            };
            let plain = sonar_scan(&occ, None, side, side, &poses, &p, None, Some(&salts));
            for (index, table) in [(&zeros, [0.3]), (&ones, [default])] {
                let m = Materials {
                    index,
                    diffuse: &table,
                };
                let with = sonar_scan(&occ, None, side, side, &poses, &p, Some(&m), Some(&salts));
                assert_eq!(plain, with, "default {default}");
            }
        }
    }

    #[test]
    fn bad_material_maps_are_refused() {
        let index = [0u8, 1, 2, 0];
        assert!(Materials {
            index: &index,
            diffuse: &[0.1, 0.2]
        }
        .check(4)
        .is_ok());
        for (idx, table, cells) in [
            (&index[..], &[0.1][..], 4),
            (&index[..], &[0.1, 1.5][..], 4),
            (&index[..], &[0.1, f64::NAN][..], 4),
            (&index[..3], &[0.1, 0.2][..], 4),
        ] {
            let m = Materials {
                index: idx,
                diffuse: table,
            };
            assert!(m.check(cells).is_err(), "{m:?}");
        }
    }

    /// Wall A of the oblique tests: the vertical face u = 140 (cells [*, 140..144]).
    fn wall_a(c: usize) -> bool {
        (140..144).contains(&c)
    }

    #[test]
    fn oblique_wall_in_open_space_gives_no_echo() {
        // From (100, 100) with heading 50 degrees, the cone's rays at 35..65 degrees meet wall A
        // (normal (-1, 0), exact) at incidences of 35..65 degrees, all beyond the critical
        // 22.5: each is mirrored into 115..145 degrees, up and to the left, and leaves the grid
        // (200 rows, 144 columns) without meeting anything: no echo. The axis meets the wall
        // 40 / cos 50 = 62.23 cells away.
        let (rows, cols) = (200, 144);
        let occ = grid(rows, cols, |_, c| wall_a(c));
        let e = read(&occ, rows, cols, (100.0, 100.0, deg(50.0)));
        assert_eq!((e.range, e.kind), (100.0, NO_ECHO));
        assert!((e.axis_range - 40.0 / deg(50.0).cos()).abs() < 1e-9);
    }

    #[test]
    fn mirror_path_back_into_the_cone_is_multipath() {
        // The same, with a second wall B: the half-plane of cells [r, c] with r - c >= 53 (a
        // 45-degree staircase whose outer corners lie on the line v = u + 52; its normal,
        // estimated, is exactly (1, -1) / sqrt 2 by the staircase's symmetry).
        //
        // The ray at 45 degrees (offset -5) meets A at (140, 140) after 40 sqrt 2 cells, is
        // mirrored into 135 degrees, and meets B head-on after 26 sqrt 2 more, at the outer
        // corner (114, 166) of cell [166, 113]. The transducer is not in sight within its cone
        // from there (the direction to that point is 78 degrees), but the incidence is 0, so
        // the sound goes back the way it came: via A into the cone along the 45-degree ray.
        // Multipath echo at the path length out, 66 sqrt 2 = 93.34 cells (4.67 m), where the
        // true wall along the axis is 62.23 cells away.
        //
        // No other ray does better: mirrored in A, B's surface lies beyond the line u + v = 332,
        // at distance 66 sqrt 2 from the transducer, and only the ray perpendicular to it (45
        // degrees) gets there that soon; direct returns from B fail the facet rule (the
        // bisector of the incoming ray and the way back to the transducer is at least 30
        // degrees off B's normal for points of B in the cone).
        let (rows, cols) = (200, 144);
        let occ = grid(rows, cols, |r, c| wall_a(c) || r as i64 - c as i64 >= 53);
        let e = read(&occ, rows, cols, (100.0, 100.0, deg(50.0)));
        assert_eq!(e.kind, MULTIPATH);
        assert!((e.range - 66.0 * SQRT_2).abs() < 1e-6, "{e:?}");
        assert!((e.axis_range - 40.0 / deg(50.0).cos()).abs() < 1e-9);
        // Without reflections it is not heard.
        let p = SonarParams {
            max_bounces: 0,
            ..params()
        };
        let e = sonar_reading(&occ, None, rows, cols, (100.0, 100.0, deg(50.0)), &p);
        assert_eq!(e.kind, NO_ECHO);
    }

    /// A concave right-angled corner at (140, 140): wall A (u >= 140) below row 144 and wall C
    /// (v >= 140) left of column 144, both 4 cells thick, on a 150 x 150 grid.
    fn corner() -> (Vec<u8>, usize, usize) {
        let n = 150;
        let occ = grid(n, n, |r, c| {
            ((140..144).contains(&c) && r < 144) || ((140..144).contains(&r) && c < 144)
        });
        (occ, n, n)
    }

    #[test]
    fn corner_reflector_returns_an_echo_near_the_corner() {
        let (occ, rows, cols) = corner();
        let (u0, v0) = (100.5, 100.25);
        let pose = (u0, v0, deg(45.0));
        // One ray by hand: at 40 degrees it meets A at v1 = v0 + 39.5 tan 40 = 133.39 (6.6
        // cells below the corner, where A's normal is exactly (-1, 0)) after t1 = 39.5 / cos 40
        // cells, at 40 degrees of incidence: mirrored into 140 degrees, it meets C (normal (0,
        // -1)) after t2 = (140 - v1) / sin 40 cells at P2 = (140 - t2 cos 40, 140). The way
        // back from P2 to the transducer is clear, within the cone (51.5 degrees from +u, 6.5
        // off the axis), and C's facet that mirrors the ray there is 5.7 degrees off its
        // normal: a multipath echo at (t1 + t2 + |P2 - O|) / 2 = 56.32 cells, the corner
        // reflector's return, parallel to the ray sent.
        let p = params();
        let cone = Cone {
            occ: &occ,
            dist: None,
            caster: None,
            scan: 0,
            rows,
            cols,
            p: &p,
            materials: None,
            pos: (u0, v0),
            axis: (deg(45.0).cos(), deg(45.0).sin()),
            cos_crit: p.critical_angle.cos(),
            cos_half: (p.beam_width / 2.0).cos() - 1e-12,
        };
        let a = deg(40.0);
        let dir = (a.cos(), a.sin());
        let (t1, v1) = (39.5 / a.cos(), v0 + 39.5 * a.tan());
        let t2 = (140.0 - v1) / a.sin();
        let p2 = (140.0 - t2 * a.cos(), 140.0);
        let back = (p2.0 - u0).hypot(p2.1 - v0);
        let first = cone.cast(cone.pos, dir, 100.0);
        let (range, kind) = cone.trace(dir, first, 100.0, 1.0).expect("an echo");
        assert_eq!(kind, MULTIPATH);
        // (Reflected rays start 1e-7 cells off the surface.)
        assert!((range - (t1 + t2 + back) / 2.0).abs() < 1e-6, "{range}");
        assert!((range - 56.32).abs() < 0.01);
        // The whole cone: the corner is 56.04 cells away. Near it, the cells' normal windows
        // (radius 3) take in both walls, and their estimate turns toward the bisector: the ray
        // at 44 degrees enters A's cell [138, 140], 1.6 cells below the corner, after
        // 39.5 / cos 44 = 54.91 cells, where the estimate (the direction to the centroid of the
        // free cells around, (-2, -1) / sqrt 5) is 17 degrees from the reversed ray: a direct
        // echo, the nearest, 1.1 cells short of the corner.
        let corner_distance = (140.0 - u0).hypot(140.0 - v0);
        let e = read(&occ, rows, cols, pose);
        assert_eq!(e.kind, DIRECT);
        assert!((e.range - corner_distance).abs() < 1.5, "{e:?}");
        assert!((e.range - 39.5 / deg(44.0).cos()).abs() < 1e-9, "{e:?}");
        // The axis enters [139, 140] at 39.5 sqrt 2.
        assert!((e.axis_range - 39.5 * SQRT_2).abs() < 1e-9);
    }

    #[test]
    fn corridor_phantom_is_multipath() {
        // A corridor 1 m (20 cells) wide: free rows 100..120 between walls 4 cells thick,
        // closed by an end wall whose face is u = 130. The transducer, 2.5 cells below the
        // upper wall at (50.5, 117.5), points 20 degrees off the corridor's axis toward that
        // wall: its rays at 5..35 degrees meet it at incidences of 55..85 degrees, and the axis
        // at 2.5 / sin 20 = 7.31 cells. Mirrored, the 5-degree ray runs down the corridor at
        // -5 degrees and meets the end wall at incidence 5, within the critical angle: the
        // sound comes back the same way, a multipath echo at the unfolded length 79.5 / cos 5
        // = 79.80 cells (3.99 m) instead of the 0.37 m to the wall ahead. Rays at larger angles
        // come back from farther (79.5 / cos a), or not at all.
        let (rows, cols) = (130, 140);
        let occ = grid(rows, cols, |r, c| {
            let side = (96..100).contains(&r) || (120..124).contains(&r);
            let end = (130..134).contains(&c) && (96..124).contains(&r);
            side || end
        });
        let e = read(&occ, rows, cols, (50.5, 117.5, deg(20.0)));
        assert_eq!(e.kind, MULTIPATH);
        assert!((e.range - 79.5 / deg(5.0).cos()).abs() < 1e-9, "{e:?}");
        assert!((e.axis_range - 2.5 / deg(20.0).sin()).abs() < 1e-9);
        // Facing the end wall instead (heading 0), the corridor answers directly: 79.5 cells.
        let e = read(&occ, rows, cols, (50.5, 117.5, 0.0));
        assert_eq!((e.range, e.kind), (79.5, DIRECT));
    }

    #[test]
    fn the_nearest_echo_wins() {
        // Heading 10 degrees, rays at -5..25. A near wall with its face at u = 80 spans rows
        // 80..105; a far wall's face is at u = 130. From (50.0, 100.5) the ray at 0 degrees
        // (offset -10) meets the near wall head-on at 30 cells, the nearest point of the near
        // wall; the axis passes above it (at u = 80 it is at v = 105.79) and meets the far wall
        // at 80 / cos 10 = 81.23 cells. The reading is the near wall's 30 cells.
        let (rows, cols) = (200, 140);
        let occ = grid(rows, cols, |r, c| {
            ((80..84).contains(&c) && (80..105).contains(&r)) || (130..134).contains(&c)
        });
        let e = read(&occ, rows, cols, (50.0, 100.5, deg(10.0)));
        assert_eq!((e.range, e.kind), (30.0, DIRECT));
        assert!((e.axis_range - 80.0 / deg(10.0).cos()).abs() < 1e-9);
    }

    /// A map of rooms with walls 4 cells thick, doors and pillars.
    fn rooms(side: usize) -> Vec<u8> {
        grid(side, side, |r, c| {
            let (rr, cc) = (r % 60, c % 60);
            let door = (20..40).contains(&rr) || (20..40).contains(&cc);
            let wall = (rr < 4 || cc < 4) && !door;
            let pillar = (28..32).contains(&rr) && (44..48).contains(&cc);
            let border = r < 4 || c < 4 || r >= side - 4 || c >= side - 4;
            wall || pillar || border
        })
    }

    /// `n` poses (u, v, heading) on free cells of a `side` x `side` grid, drawn by a seeded LCG.
    fn free_poses(occ: &[u8], side: usize, seed: u64, n: usize) -> Vec<(f64, f64, f64)> {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut poses = Vec::new();
        while poses.len() < n {
            let (u, v) = (next() * side as f64, next() * side as f64);
            if occ[v as usize * side + u as usize] == 0 {
                poses.push((u, v, next() * 20.0 - 10.0));
            }
        }
        poses
    }

    #[test]
    fn scans_are_deterministic_and_match_single_readings() {
        let side = 180;
        let occ = rooms(side);
        let snapshot = occ.clone();
        let d = crate::edt::distance(&occ, side, side, 1.0).unwrap();
        let poses = free_poses(&occ, side, 1, 600);
        let p = params();
        let a = sonar_scan(&occ, None, side, side, &poses, &p, None, None);
        let b = sonar_scan(&occ, Some(&d), side, side, &poses, &p, None, None);
        assert_eq!(a, b);
        assert_eq!(
            a,
            sonar_scan(&occ, None, side, side, &poses, &p, None, None)
        );
        // Single readings take the exact traversal and no cache of normals: every reading of
        // the scan (the RayCaster's casts, the cached normals) is theirs, bit for bit.
        for (i, &pose) in poses.iter().enumerate() {
            assert_eq!(a[i], sonar_reading(&occ, None, side, side, pose, &p));
        }
        assert_eq!(occ, snapshot, "input modified");
        // The readings lie between the minimum and maximum ranges, and all three kinds occur.
        let count = |k: u8| a.iter().filter(|e| e.kind == k).count();
        for e in &a {
            assert!(e.range >= p.min_range && e.range <= p.max_range);
            assert!(e.axis_range <= p.max_range);
        }
        assert!(count(DIRECT) > 0 && count(MULTIPATH) > 0 && count(NO_ECHO) > 0);
        println!(
            "{} readings: {} direct, {} multipath, {} none",
            a.len(),
            count(DIRECT),
            count(MULTIPATH),
            count(NO_ECHO)
        );
    }

    /// Timing, not a test of speed: run with
    /// `cargo test --release -p mapbench-core -- --ignored --nocapture sonar_timing`.
    #[test]
    #[ignore]
    fn sonar_timing() {
        // 6000 steps of a 16-sonar Pioneer ring (31 rays each) at random free poses of a
        // 1200 x 1200 floor plan (0.05 m cells).
        let side = 1200;
        let occ = rooms(side);
        let d = crate::edt::distance(&occ, side, side, 1.0).unwrap();
        let p = params();
        let ring: [(f64, f64, f64); 16] = [
            (0.069, 0.136, 90.0),
            (0.114, 0.119, 50.0),
            (0.148, 0.078, 30.0),
            (0.166, 0.027, 10.0),
            (0.166, -0.027, -10.0),
            (0.148, -0.078, -30.0),
            (0.114, -0.119, -50.0),
            (0.069, -0.136, -90.0),
            (-0.157, -0.136, -90.0),
            (-0.203, -0.119, -130.0),
            (-0.237, -0.078, -150.0),
            (-0.255, -0.027, -170.0),
            (-0.255, 0.027, 170.0),
            (-0.237, 0.078, 150.0),
            (-0.203, 0.119, 130.0),
            (-0.157, 0.136, 90.0),
        ];
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut poses = Vec::new();
        while poses.len() < 6000 * 16 {
            let (x, y, th) = (
                next() * side as f64,
                next() * side as f64,
                next() * std::f64::consts::TAU,
            );
            // The robot's disc (0.26 m = 5.2 cells) must be free: check its centre's clearance.
            if d[y as usize * side + x as usize] < 6.0 {
                continue;
            }
            let (s, c) = th.sin_cos();
            for &(dx, dy, yaw) in &ring {
                let (dx, dy) = (dx / RES, dy / RES);
                poses.push((
                    x + c * dx - s * dy,
                    y + s * dx + c * dy,
                    th + yaw.to_radians(),
                ));
            }
        }
        let t = std::time::Instant::now();
        let single: Vec<Echo> = poses
            .iter()
            .map(|&pose| sonar_reading(&occ, None, side, side, pose, &p))
            .collect();
        let single_secs = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let with_field: Vec<Echo> = poses
            .iter()
            .map(|&pose| sonar_reading(&occ, Some(&d), side, side, pose, &p))
            .collect();
        let field_secs = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let scan = sonar_scan(&occ, None, side, side, &poses, &p, None, None);
        let scan_secs = t.elapsed().as_secs_f64();
        assert_eq!(single, scan);
        assert_eq!(single, with_field);
        let count = |k: u8| scan.iter().filter(|e| e.kind == k).count();
        println!(
            "6000 steps x 16 sonars x 31 rays on a {side} x {side} floor plan: {single_secs:.2} s \
             single thread ({field_secs:.2} s with the distance field), sonar_scan {scan_secs:.2} s \
             on {} threads; {} direct, {} multipath, {} none",
            std::thread::available_parallelism().map_or(1, |c| c.get()),
            count(DIRECT),
            count(MULTIPATH),
            count(NO_ECHO)
        );
    }
}
