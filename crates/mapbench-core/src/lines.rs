//! Line fitting support: the consensus count of RANSAC (Fischler and Bolles, "Random sample
//! consensus", Communications of the ACM 24(6), 1981) for many candidate lines at once.

/// For every candidate line `k` (through `origins[k]` with unit normal `normals[k]`), the number
/// of `points` within `tol` of it: `|(x - ox) nx + (y - oy) ny| <= tol`.
///
/// The arithmetic is exactly that expression in that order (two subtractions, two products and
/// a sum, each rounded once; no fused multiply-add), so the counts equal those of the same
/// expression written with numpy arrays.
///
/// # Panics
///
/// When `origins` and `normals` differ in length.
pub fn line_support(
    points: &[(f64, f64)],
    origins: &[(f64, f64)],
    normals: &[(f64, f64)],
    tol: f64,
) -> Vec<u32> {
    assert_eq!(
        origins.len(),
        normals.len(),
        "origins and normals differ in length"
    );
    origins
        .iter()
        .zip(normals)
        .map(|(&(ox, oy), &(nx, ny))| {
            points
                .iter()
                .map(|&(x, y)| u32::from(((x - ox) * nx + (y - oy) * ny).abs() <= tol))
                .sum()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_points_near_each_line_by_hand() {
        // Points on y = 0 (three), y = 1 (one) and x = 2 (two, one shared with y = 0).
        let pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (2.0, 3.0)];
        // y = 0: normal (0, 1); the line x = 2: normal (1, 0); y = 1 with a 0.5 tolerance.
        let origins = [(5.0, 0.0), (2.0, -7.0), (0.0, 1.0)];
        let normals = [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0)];
        assert_eq!(line_support(&pts, &origins, &normals, 0.5), vec![3, 3, 1]);
        // The tolerance is inclusive.
        assert_eq!(
            line_support(&pts, &origins[2..], &normals[2..], 1.0),
            vec![4]
        );
        assert!(line_support(&pts, &[], &[], 1.0).is_empty());
        assert_eq!(line_support(&[], &origins, &normals, 1.0), vec![0, 0, 0]);
    }
}

/// A point `(x, y)`.
type Point = (f64, f64);

/// A line segment fitted to points: through `centre` along the unit vector `direction`, from
/// `lo` to `hi` along it (`lo <= hi`); `normal` is `direction` turned by +90 degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// The mean of the points of the line the segment belongs to.
    pub centre: (f64, f64),
    /// Unit vector along the line.
    pub direction: (f64, f64),
    /// Unit normal, `(-direction.1, direction.0)`.
    pub normal: (f64, f64),
    /// Extent along `direction` from `centre`.
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
}

/// Settings of [`fit_segments`].
#[derive(Debug, Clone, Copy)]
pub struct FitParams {
    /// Distance from a line within which a point supports it.
    pub inlier: f64,
    /// Fewest points of a line and of each of its segments (at least 2).
    pub min_inliers: usize,
    /// A line is split into segments at gaps longer than this along it.
    pub max_gap: f64,
}

/// Sequential RANSAC line extraction (Fischler and Bolles 1981) with total-least-squares
/// refits, split into segments at gaps.
///
/// For each line `k < uniforms.len()`, while at least `min_inliers` points are left: candidate
/// `m` joins points `floor(u0 n)` and `floor(u1 n)` for `(u0, u1) = uniforms[k][m]` in `[0,
/// 1)` (`n` the points left); candidates shorter than `inlier` are skipped; the candidate with
/// most points within `inlier` of its line (the first among equals) wins if it has at least
/// `min_inliers`, else extraction stops. Its inliers are refitted by total least squares (the
/// line through their mean along the principal axis of their scatter, angle `atan2(2 Sxy, Sxx -
/// Syy) / 2`), cut into runs along the line at gaps longer than `max_gap`, each run of at least
/// `min_inliers` points kept as a [`Segment`], and removed from the points.
pub fn fit_segments(
    points: &[(f64, f64)],
    uniforms: &[Vec<(f64, f64)>],
    p: &FitParams,
) -> Vec<Segment> {
    let mut pts = points.to_vec();
    let mut out = Vec::new();
    let min_inliers = p.min_inliers.max(2);
    // The points' coordinates apart, for the support counts (see `Support`).
    let mut support = Support::default();
    for draws in uniforms {
        let n = pts.len();
        if n < min_inliers {
            break;
        }
        support.load(&pts);
        // The first candidate with the most support, as `line_support` counts it; the counts
        // of the others are only taken as far as they could still beat it.
        let mut best: Option<(Point, Point, u32)> = None;
        for &(u0, u1) in draws {
            let i = ((u0 * n as f64) as usize).min(n - 1);
            let j = ((u1 * n as f64) as usize).min(n - 1);
            let (dx, dy) = (pts[j].0 - pts[i].0, pts[j].1 - pts[i].1);
            let length = dx.hypot(dy);
            if length > p.inlier {
                let normal = (-dy / length, dx / length);
                let beat = best.map_or(0, |b| b.2 + 1);
                if let Some(c) = support.at_least(pts[i], normal, p.inlier, beat) {
                    if best.is_none() || c >= beat {
                        best = Some((pts[i], normal, c));
                    }
                }
            }
        }
        let Some(((ox, oy), (nx, ny), count)) = best else {
            break;
        };
        if (count as usize) < min_inliers {
            break;
        }
        let (inliers, rest): (Vec<Point>, Vec<Point>) = pts
            .iter()
            .partition(|&&(x, y)| ((x - ox) * nx + (y - oy) * ny).abs() <= p.inlier);
        out.extend(segments_of(&inliers, p.max_gap, min_inliers));
        pts = rest;
    }
    out
}

/// The RANSAC support counts of [`fit_segments`]: the points' coordinates in two arrays, so
/// that the test of [`line_support`] (the same expression) runs over them in vector registers,
/// and the count of a candidate that can no longer reach a given number stopped early.
#[derive(Debug, Default)]
struct Support {
    xs: Vec<f64>,
    ys: Vec<f64>,
}

impl Support {
    /// Points counted in a stretch between two checks of the bound.
    const STRETCH: usize = 128;

    fn load(&mut self, pts: &[Point]) {
        self.xs.clear();
        self.ys.clear();
        self.xs.extend(pts.iter().map(|p| p.0));
        self.ys.extend(pts.iter().map(|p| p.1));
    }

    /// The number of points within `tol` of the line through `(ox, oy)` with unit normal `(nx,
    /// ny)` (as [`line_support`] counts them), or `None` once it is sure to be below `beat`.
    fn at_least(&self, (ox, oy): Point, (nx, ny): Point, tol: f64, beat: u32) -> Option<u32> {
        let n = self.xs.len();
        let mut count = 0u32;
        let mut start = 0;
        while start < n {
            let end = (start + Self::STRETCH).min(n);
            let mut c = 0u32;
            for (&x, &y) in self.xs[start..end].iter().zip(&self.ys[start..end]) {
                c += u32::from(((x - ox) * nx + (y - oy) * ny).abs() <= tol);
            }
            count += c;
            start = end;
            if (count as usize) + (n - start) < beat as usize {
                return None;
            }
        }
        Some(count)
    }
}

/// The total-least-squares line of `pts`, cut at gaps; see [`fit_segments`].
fn segments_of(pts: &[(f64, f64)], max_gap: f64, min_inliers: usize) -> Vec<Segment> {
    let k = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, &(x, y)| (a.0 + x, a.1 + y));
    let centre = (sx / k, sy / k);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in pts {
        let (dx, dy) = (x - centre.0, y - centre.1);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let direction = (angle.cos(), angle.sin());
    let normal = (-direction.1, direction.0);
    let mut along: Vec<f64> = pts
        .iter()
        .map(|&(x, y)| (x - centre.0) * direction.0 + (y - centre.1) * direction.1)
        .collect();
    along.sort_by(f64::total_cmp);
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=along.len() {
        if i == along.len() || along[i] - along[i - 1] > max_gap {
            if i - start >= min_inliers {
                out.push(Segment {
                    centre,
                    direction,
                    normal,
                    lo: along[start],
                    hi: along[i - 1],
                });
            }
            start = i;
        }
    }
    out
}

#[cfg(test)]
mod fit_tests {
    use super::*;

    fn grid_uniforms(lines: usize, side: usize) -> Vec<Vec<(f64, f64)>> {
        // Every pair (a, b) of a side x side lattice of [0, 1)^2: a deterministic "random" draw.
        let pairs: Vec<(f64, f64)> = (0..side * side)
            .map(|k| {
                (
                    (k / side) as f64 / side as f64,
                    (k % side) as f64 / side as f64,
                )
            })
            .collect();
        vec![pairs; lines]
    }

    #[test]
    fn two_walls_with_a_door_by_hand() {
        // y = 0 from x = 0 to 2 (21 points) and x = 3 from y = 0.5 to 1.5 (11 points), and y = 0
        // again from x = 3.5 to 4.5 after a 1.5 m gap (11 points).
        let mut pts = Vec::new();
        pts.extend((0..=20).map(|k| (k as f64 * 0.1, 0.0)));
        pts.extend((0..=10).map(|k| (3.0, 0.5 + k as f64 * 0.1)));
        pts.extend((0..=10).map(|k| (3.5 + k as f64 * 0.1, 0.0)));
        let p = FitParams {
            inlier: 0.02,
            min_inliers: 5,
            max_gap: 0.5,
        };
        let segs = fit_segments(&pts, &grid_uniforms(4, 43), &p);
        assert_eq!(segs.len(), 3, "{segs:?}");
        // The y = 0 line first (most support: 32 points), cut at the gap into two segments.
        let ends = |s: &Segment| {
            let a = (
                s.centre.0 + s.lo * s.direction.0,
                s.centre.1 + s.lo * s.direction.1,
            );
            let b = (
                s.centre.0 + s.hi * s.direction.0,
                s.centre.1 + s.hi * s.direction.1,
            );
            let (mut a, mut b) = (a, b);
            if (a.0, a.1) > (b.0, b.1) {
                std::mem::swap(&mut a, &mut b);
            }
            (a, b)
        };
        let close =
            |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9;
        let e: Vec<_> = segs.iter().map(ends).collect();
        assert!(
            close(e[0].0, (0.0, 0.0)) && close(e[0].1, (2.0, 0.0)),
            "{e:?}"
        );
        assert!(
            close(e[1].0, (3.5, 0.0)) && close(e[1].1, (4.5, 0.0)),
            "{e:?}"
        );
        assert!(
            close(e[2].0, (3.0, 0.5)) && close(e[2].1, (3.0, 1.5)),
            "{e:?}"
        );
        for s in &segs {
            let (dx, dy) = s.direction;
            assert!(((dx * dx + dy * dy) - 1.0).abs() < 1e-12);
            assert_eq!(s.normal, (-dy, dx));
            assert!(s.lo <= s.hi);
        }
    }

    #[test]
    fn too_few_points_give_no_segment() {
        let pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)];
        let p = FitParams {
            inlier: 0.1,
            min_inliers: 4,
            max_gap: 5.0,
        };
        assert!(fit_segments(&pts, &grid_uniforms(3, 5), &p).is_empty());
        assert!(fit_segments(&[], &grid_uniforms(3, 5), &p).is_empty());
        // Coincident points: every candidate is shorter than the inlier distance.
        let same = [(1.0, 1.0); 10];
        assert!(fit_segments(&same, &grid_uniforms(3, 5), &p).is_empty());
    }
}

/// For each ray `(sx, sy, dx, dy)` (origin and unit direction), the nearest crossing with the
/// segments `(normal, centre, direction, lo, hi)` of [`fit_segments`], each extended by
/// `margin` at both ends: `(t, incidence)` with `t` in `(0, max_range]` the distance along the
/// ray and `incidence = acos(|n . d|)` the angle between the ray and the segment's normal, or
/// `(NaN, NaN)` when the ray meets no segment. A ray meets segment `k`'s line at `t = n . (c -
/// s) / (n . d)` (parallel when `|n . d| <= 1e-9`); the first of equally near segments wins.
pub fn nearest_crossings(
    rays: &[(f64, f64, f64, f64)],
    segments: &[Segment],
    max_range: f64,
    margin: f64,
) -> Vec<(f64, f64)> {
    rays.iter()
        .map(|&(sx, sy, dx, dy)| {
            let mut best = (f64::NAN, f64::NAN);
            for s in segments {
                let (nx, ny) = s.normal;
                let (px, py) = s.centre;
                let denom = nx * dx + ny * dy;
                if denom.abs() <= 1e-9 {
                    continue;
                }
                let t = (nx * (px - sx) + ny * (py - sy)) / denom;
                if !(t > 0.0 && t <= max_range) {
                    continue;
                }
                let (hx, hy) = (sx + t * dx, sy + t * dy);
                let along = (hx - px) * s.direction.0 + (hy - py) * s.direction.1;
                if along >= s.lo - margin
                    && along <= s.hi + margin
                    && (best.0.is_nan() || t < best.0)
                {
                    best = (t, denom.abs().clamp(0.0, 1.0).acos());
                }
            }
            best
        })
        .collect()
}

#[cfg(test)]
mod crossing_tests {
    use super::*;

    #[test]
    fn rays_against_two_walls_by_hand() {
        // A wall x = 2 from y = -1 to 1, and x = 4 from y = -5 to 5.
        let wall = |x: f64, half: f64| Segment {
            centre: (x, 0.0),
            direction: (0.0, 1.0),
            normal: (-1.0, 0.0),
            lo: -half,
            hi: half,
        };
        let segs = [wall(4.0, 5.0), wall(2.0, 1.0)];
        let s45 = std::f64::consts::FRAC_1_SQRT_2;
        let rays = [
            (0.0, 0.0, 1.0, 0.0),  // straight on: the near wall at 2, incidence 0
            (0.0, 0.0, s45, s45), // 45 degrees: misses the near wall (y = 2 > 1), far wall at 4 sqrt 2
            (0.0, 0.0, -1.0, 0.0), // away from both
            (0.0, 0.0, 0.0, 1.0), // parallel
            (0.0, 1.05, 1.0, 0.0), // just past the near wall's end: within a 0.1 margin
        ];
        let got = nearest_crossings(&rays, &segs, 10.0, 0.1);
        assert_eq!(got[0], (2.0, 0.0));
        assert!((got[1].0 - 4.0 * 2f64.sqrt()).abs() < 1e-12);
        assert!((got[1].1 - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert!(got[2].0.is_nan() && got[2].1.is_nan());
        assert!(got[3].0.is_nan());
        assert_eq!(got[4].0, 2.0);
        // Beyond the maximum range: no crossing.
        assert!(nearest_crossings(&rays[..1], &segs, 1.5, 0.1)[0].0.is_nan());
    }
}
