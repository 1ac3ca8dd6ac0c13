use super::*;

fn builder(kind: Paradigm, rows: usize, cols: usize, params: &[(&str, f64)]) -> GridBuilder {
    GridBuilder::new(kind, rows, cols, params).unwrap()
}

fn one(b: &mut GridBuilder, pose: (f64, f64, f64), r: f64, no_echo: bool) {
    b.integrate(&[pose], &[r], &[no_echo]);
}

fn log_odds(b: &GridBuilder) -> &[f64] {
    match &b.state {
        State::LogOdds { l } | State::Konolige { l, .. } => l,
        State::MoravecElfes { .. } => panic!("not a log-odds builder"),
    }
}

/// A seeded stream of uniforms in [0, 1) (Knuth's MMIX linear congruential generator).
fn uniforms(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn deg(x: f64) -> f64 {
    x.to_radians()
}

#[test]
fn moravec_elfes_one_narrow_reading_by_hand() {
    // An 11 x 12 grid, the sensor at the centre of cell [5, 0] looking along +u, R = 6,
    // eps = 1, Rmin = 1, w = 0.3 rad: only row 5 is in the cone up to R + eps = 7 (the nearest
    // off-axis cell inside +-0.15 rad is [4, 7], 7.07 away). On the axis d = col:
    // pE = 1 - ((d - 1) / 4)^2 = 1, 0.9375, 0.75, 0.4375, 0 at d = 1..5; pO = 1 - (d - 6)^2 is
    // 1 at d = 6 only, so the front is one cell and Occ = 1 there.
    let p = [
        ("beam_width", 0.3),
        ("min_range", 1.0),
        ("range_error", 1.0),
    ];
    let mut b = builder(Paradigm::MoravecElfes, 11, 12, &p);
    one(&mut b, (0.5, 5.5, 0.0), 6.0, false);
    let m = b.occupancy().unwrap();
    #[rustfmt::skip]
    let expected_row5 = [0.5, 0.0, 0.031_25, 0.125, 0.281_25, 0.5, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5];
    for (i, &v) in m.iter().enumerate() {
        let want = if i / 12 == 5 {
            expected_row5[i % 12]
        } else {
            0.5
        };
        assert_eq!(v, want, "cell [{}, {}]", i / 12, i % 12);
    }
    // A second identical reading: Emp <- 0.75 + 0.75 - 0.75^2 = 0.9375 at d = 3; the front
    // still has pO' = 1 (Emp = 0 there), so Occ <- 1 + 1 - 1 = 1.
    one(&mut b, (0.5, 5.5, 0.0), 6.0, false);
    let m = b.occupancy().unwrap();
    assert_eq!(m[5 * 12 + 3], 0.5 - 0.9375 / 2.0);
    assert_eq!(m[5 * 12 + 6], 1.0);
    // A no-echo reading changes no Occ: the cell at d = 6 stays at 1.
    one(&mut b, (0.5, 5.5, 0.0), 0.0, true);
    assert_eq!(b.occupancy().unwrap()[5 * 12 + 6], 1.0);
}

#[test]
fn moravec_elfes_front_is_normalised() {
    // Same reading with w = 1 rad: the front spreads over rows 4..6; off the axis, at [4, 6]:
    // d = sqrt 37, a = atan(1/6), pO = (1 - 0.0827^2)(1 - 0.3303^2) = 0.884801.
    let p = [
        ("beam_width", 1.0),
        ("min_range", 1.0),
        ("range_error", 1.0),
    ];
    let mut b = builder(Paradigm::MoravecElfes, 11, 12, &p);
    one(&mut b, (0.5, 5.5, 0.0), 6.0, false);
    let State::MoravecElfes { occ, emp, .. } = &b.state else {
        unreachable!()
    };
    let sum: f64 = occ.iter().sum();
    assert!((sum - 1.0).abs() < 1e-12, "sum over the front {sum}");
    assert!((occ[4 * 12 + 6] / occ[5 * 12 + 6] - 0.884_801).abs() < 1e-6);
    assert_eq!(occ[4 * 12 + 6], occ[6 * 12 + 6]);
    assert!(occ.iter().filter(|&&o| o > 0.0).count() > 3);
    // Every cell with Occ > 0 lies within eps of R, and empties lie before R - eps.
    for (i, (&o, &e)) in occ.iter().zip(emp).enumerate() {
        let (dx, dy) = ((i % 12) as f64, (i / 12) as f64 - 5.0);
        let d = dx.hypot(dy);
        assert!(o == 0.0 || (d - 6.0).abs() <= 1.0);
        assert!(e == 0.0 || (1.0..=5.0).contains(&d));
    }
}

#[test]
fn matthies_elfes_updates_in_log_odds_and_clamps() {
    let mut b = builder(Paradigm::MatthiesElfes, 40, 60, &[]);
    let pose = (0.5, 20.5, 0.0);
    one(&mut b, pose, 30.0, false);
    let m = b.occupancy().unwrap();
    // On the axis, d = col: at d = R + 1 the model gives 0.762017 (see the model's tests),
    // well before it p_min, far beyond it nothing.
    assert!((m[20 * 60 + 31] - 0.762_017).abs() < 1e-6);
    assert!((m[20 * 60 + 10] - 0.1).abs() < 1e-6);
    assert_eq!(m[20 * 60 + 50], 0.5);
    for _ in 0..100 {
        one(&mut b, pose, 30.0, false);
    }
    let m = b.occupancy().unwrap();
    assert_eq!(m[20 * 60 + 31], logistic(4.6) as f32);
    assert_eq!(m[20 * 60 + 10], logistic(-4.6) as f32);
}

#[test]
fn matthies_elfes_no_echo_from_inside_the_blind_zone() {
    // A well-seen wall (p = 0.99) on columns 10..14 of a 20 x 30 grid; a sensor 1 cell from it
    // (inside the 2-cell blind zone) looking into it gets no echo. The march along the axis
    // meets the wall at t = 1: b = 0.99, so every cell's ratio is mixed as 0.01 Lambda + 0.99
    // and the wall stays nearly as it was; without the rule the reading clears it. Looking away
    // from the wall (nothing seen there), the reading counts.
    let run = |blind: f64, heading: f64| {
        let mut b = builder(Paradigm::MatthiesElfes, 20, 30, &[("blind_zone", blind)]);
        if let State::LogOdds { l } = &mut b.state {
            for r in 0..20 {
                l[r * 30 + 10..r * 30 + 14].fill(4.6);
            }
        }
        one(&mut b, (9.0, 10.5, heading), 0.0, true);
        b.occupancy().unwrap()
    };
    let kept = run(1.0, 0.0);
    let cleared = run(0.0, 0.0);
    // Cell [10, 12] is 3.5 cells down the axis: p_min there, ln(1/9) = -2.197225; mixed:
    // ln(0.01 / 9 + 0.99) = -0.008906, so L = 4.6 - 0.008906.
    assert!((kept[10 * 30 + 12] as f64 - logistic(4.6 - 0.008_906)).abs() < 1e-6);
    assert!((cleared[10 * 30 + 12] as f64 - logistic(4.6 - 2.197_225)).abs() < 1e-6);
    // Looking away: the march meets only unknown cells (the sensor's own cell and the one
    // behind it), which do not count: b = 0, the reading counts in full, ln(1/9).
    let away = run(1.0, PI);
    assert!((away[10 * 30 + 5] as f64 - logistic(-2.197_225)).abs() < 1e-6);
}

#[test]
fn log_odds_laser_one_ray_by_hand() {
    // Sensor at the centre of [2, 0] looking along +u, R = 5, thickness 1: cells [2, 0..5]
    // (s = 0..4) are free, [2, 5] (|s - R| < 0.5) occupied, nothing else changes.
    let mut b = builder(Paradigm::LogOddsLaser, 5, 8, &[]);
    one(&mut b, (0.5, 2.5, 0.0), 5.0, false);
    let (free, occ) = (logistic(-0.4) as f32, logistic(0.85) as f32);
    let m = b.occupancy().unwrap();
    for (i, &v) in m.iter().enumerate() {
        let want = match (i / 8, i % 8) {
            (2, 0..=4) => free,
            (2, 5) => occ,
            _ => 0.5,
        };
        assert_eq!(v, want, "cell [{}, {}]", i / 8, i % 8);
    }
    // A diagonal ray leaves no gaps: it touches a cell in every column it crosses.
    let mut b = builder(Paradigm::LogOddsLaser, 8, 8, &[]);
    one(&mut b, (0.5, 0.5, deg(30.0)), 7.0, false);
    let m = b.occupancy().unwrap();
    for c in 0..6 {
        assert!((0..8).any(|r| m[r * 8 + c] != 0.5), "column {c}");
    }
}

#[test]
fn log_odds_sonar_cone_by_hand() {
    let mut b = builder(Paradigm::LogOddsSonar, 40, 60, &[]);
    one(&mut b, (0.5, 20.5, 0.0), 30.0, false);
    let (free, occ) = (logistic(-0.4) as f32, logistic(0.85) as f32);
    let m = b.occupancy().unwrap();
    let at = |r: usize, c: usize| m[r * 60 + c];
    assert_eq!(at(20, 10), free);
    assert_eq!(at(20, 30), occ);
    assert_eq!(at(20, 31), 0.5); // d = R + 1 = R + thickness / 2: l_0
    assert_eq!(at(20, 1), 0.5); // before min_range
    assert_eq!(at(25, 20), free); // a = atan(5 / 20) = 14.0 deg, inside the 15-deg half-cone
    assert_eq!(at(26, 20), 0.5); // a = 16.7 deg
                                 // No echo: free out to the max range, no occupied cells.
    let mut b = builder(Paradigm::LogOddsSonar, 40, 120, &[]);
    one(&mut b, (0.5, 20.5, 0.0), 17.0, true);
    let m = b.occupancy().unwrap();
    assert_eq!(m[20 * 120 + 100], free);
    assert_eq!(m[20 * 120 + 101], 0.5);
    assert!(m.iter().all(|&v| v == free || v == 0.5));
}

/// A sensor `dist` cells from the centre of cell `[30, 30]` at bearing `bearing` (as seen from
/// the cell), looking at it.
fn looking_at_centre(bearing: f64, dist: f64) -> (f64, f64, f64) {
    let (s, c) = bearing.sin_cos();
    (30.5 + dist * c, 30.5 + dist * s, bearing + PI)
}

#[test]
fn konolige_pose_buckets_cap_one_pose() {
    let target = 30 * 60 + 30;
    let pose = looking_at_centre(deg(22.5), 20.0);
    // Free evidence: no echo, the cell 20 cells down the axis gets ln(1 - alpha(20)) = ln 0.55.
    let inc = 0.55f64.ln();
    let bucketed = |n: usize| {
        let mut b = builder(Paradigm::Konolige, 60, 60, &[("mixture", 0.0)]);
        for _ in 0..n {
            one(&mut b, pose, 0.0, true);
        }
        log_odds(&b)[target]
    };
    assert!((bucketed(1) - inc).abs() < 1e-6);
    assert_eq!(bucketed(100), bucketed(1), "one pose fills one bucket");
    // Without buckets 100 readings reach the clamp.
    let mut b = builder(
        Paradigm::Konolige,
        60,
        60,
        &[("mixture", 0.0), ("pose_buckets", 0.0)],
    );
    for _ in 0..100 {
        one(&mut b, pose, 0.0, true);
    }
    assert_eq!(log_odds(&b)[target], -4.6);
    // Readings from 4 and from 8 bearings (the centres of distinct bins) add up: L = 4 inc and
    // 8 inc (clamped to -l_max on output), whatever their repetitions.
    for n_bearings in [4usize, 8] {
        let mut b = builder(Paradigm::Konolige, 60, 60, &[("mixture", 0.0)]);
        for _ in 0..25 {
            for k in 0..n_bearings {
                let bearing = deg(22.5 + k as f64 * 360.0 / n_bearings as f64);
                one(&mut b, looking_at_centre(bearing, 20.0), 0.0, true);
            }
        }
        let l = log_odds(&b)[target];
        assert!(
            (l - n_bearings as f64 * inc).abs() < 1e-5,
            "{n_bearings}: {l}"
        );
        let p = b.occupancy().unwrap()[target];
        println!("{n_bearings} bearings: L = {l:.4}, p = {p:.4}");
    }
    let mut b = builder(Paradigm::Konolige, 60, 60, &[("mixture", 0.0)]);
    one(&mut b, pose, 0.0, true);
    let p_one = b.occupancy().unwrap()[target];
    assert!((p_one as f64 - logistic(inc)).abs() < 1e-6);
}

/// The parameters of the three-cell arc: a constant alpha = 0.6 (no fall-off with range or
/// angle), delta = 0.01 cells, h = 0.1, no buckets, no mixture, a 1.3 rad (74.5 deg) beam, a
/// clamp (10) that no increment here reaches.
const ARC: [(&str, f64); 13] = [
    ("beam_width", 1.3),
    ("min_range", 1.0),
    ("max_range", 20.0),
    ("delta0", 0.01),
    ("delta1", 0.0),
    ("alpha0", 0.6),
    ("alpha1", 0.0),
    ("alpha_min", 0.0),
    ("angle_falloff", 0.0),
    ("hazard", 0.1),
    ("pose_buckets", 0.0),
    ("mixture", 0.0),
    ("l_max", 10.0),
];

/// The sensor at the centre of cell [5, 1] of an 11 x 8 grid looking along +u, and the three
/// cells 5 cells away inside its +-0.65 rad cone: [5, 6] on the axis and [8, 5], [2, 5] at
/// offsets (4, +-3), 36.9 deg off it.
const ARC_SENSOR: (f64, f64, f64) = (1.5, 5.5, 0.0);
const ARC_CELLS: [usize; 3] = [5 * 8 + 6, 8 * 8 + 5, 2 * 8 + 5];

#[test]
fn konolige_arc_of_three_cells_by_hand() {
    // An echo at D = 5. The extent D + 3 delta = 5.03 holds no other cell at d >= 5 (the next,
    // [4, 6] and [6, 6], are 5.099 away); every cell nearer than 5 lies at d <= 4.472, more
    // than 39 delta before D: F = alpha = 0.6 and p = 0 there, ln(1 - 0.6) = -0.916291 in
    // either hit credit. On the arc, z = D: F = alpha Phi(0) = 0.3 and p = alpha / (sqrt(2
    // pi) delta) = 0.6 / 0.0250663 = 23.936537; a cell's hazard under the map is
    // t = P p / (1 - P F):
    //   P = 0.5: 11.968268 / 0.85 = 14.080316;
    //   P = 0.9: 21.542883 / 0.73 = 29.510799;
    //   P = 0.1:  2.393654 / 0.97 =  2.467684.
    // L_i = (1 - F) + p / (h + sum of the others' t):
    // - "cell" (others taken as empty): 0.7 + 23.936537 / 0.1 = 240.065368, ln = 5.480911;
    // - "arc", all three unknown: 0.7 + 23.936537 / (0.1 + 2 x 14.080316) = 1.546992,
    //   ln = 0.436313 (about a third of the echo's credit each, and the "no earlier return"
    //   factor 0.7 takes back part of it);
    // - "arc", the axis cell a wall (P = 0.9), the two others free (P = 0.1): the wall cell
    //   0.7 + 23.936537 / (0.1 + 2 x 2.467684) = 5.453681, ln = 1.696291; a free cell
    //   0.7 + 23.936537 / (0.1 + 29.510799 + 2.467684) = 1.446187, ln = 0.368930: the wall
    //   explains the echo away.
    let run = |credit: f64, start: [f64; 3]| {
        let mut p = ARC.to_vec();
        p.push(("hit_credit", credit));
        let mut b = builder(Paradigm::Konolige, 11, 8, &p);
        if let State::Konolige { l, .. } = &mut b.state {
            for (&i, &p0) in ARC_CELLS.iter().zip(&start) {
                l[i] = logit(p0);
            }
        }
        let before = log_odds(&b).to_vec();
        one(&mut b, ARC_SENSOR, 5.0, false);
        let after = log_odds(&b).to_vec();
        let inc: Vec<f64> = after.iter().zip(&before).map(|(a, b)| a - b).collect();
        (inc, after)
    };
    let close = |a: f64, b: f64| (a - b).abs() < 2e-6;
    let (cell, _) = run(0.0, [0.5; 3]);
    let (unknown, _) = run(1.0, [0.5; 3]);
    let (seen, after) = run(1.0, [0.9, 0.1, 0.1]);
    for &i in &ARC_CELLS {
        assert!(close(cell[i], 5.480_911), "cell {i}: {}", cell[i]);
        assert!(close(unknown[i], 0.436_313), "unknown {i}: {}", unknown[i]);
    }
    assert!(
        close(seen[ARC_CELLS[0]], 1.696_291),
        "{}",
        seen[ARC_CELLS[0]]
    );
    for &i in &ARC_CELLS[1..] {
        assert!(close(seen[i], 0.368_930), "free {i}: {}", seen[i]);
    }
    // Every other touched cell lies before the arc: the same free evidence in both forms.
    for (i, (&c, &u)) in cell.iter().zip(&unknown).enumerate() {
        if !ARC_CELLS.contains(&i) && c != 0.0 {
            assert!(close(c, 0.4f64.ln()) && c == u, "cell {i}: {c} {u}");
        }
    }
    assert!((after[ARC_CELLS[0]] - (logit(0.9) + 1.696_291)).abs() < 2e-6);
    // No echo: nothing to share, both forms give ln(1 - F(max_range)) = ln 0.4 on the arc.
    let mut b = builder(Paradigm::Konolige, 11, 8, &ARC);
    one(&mut b, ARC_SENSOR, 0.0, true);
    assert!(close(log_odds(&b)[ARC_CELLS[1]], 0.4f64.ln()));
}

/// A well-seen horizontal wall on rows 50..54 of an 80 x 100 grid (log-odds at the clamp,
/// 4.6) with unknown space in front of it, after `readings`; returns the mean occupancy of the
/// wall's first row and of the row in front of it (row 45) over columns 30..55.
fn wall_after(mixture: f64, readings: &[((f64, f64, f64), f64, bool)]) -> (f64, f64) {
    let p = [("mixture", mixture), ("pose_buckets", 0.0)];
    let mut b = builder(Paradigm::Konolige, 80, 100, &p);
    if let State::Konolige { l, .. } = &mut b.state {
        l[50 * 100..54 * 100].fill(4.6);
    }
    for &(pose, r, none) in readings {
        one(&mut b, pose, r, none);
    }
    let m = b.occupancy().unwrap();
    let mean = |row: usize| (30..55).map(|c| m[row * 100 + c] as f64).sum::<f64>() / 25.0;
    (mean(50), mean(45))
}

#[test]
fn konolige_mixture_keeps_a_wall_seen_obliquely() {
    // 32 no-echo readings crossing the wall at 60 degrees of incidence (w = 1): with the
    // mixture they are specular and the wall stays as it was; without it they erase it.
    let oblique: Vec<_> = (0..32)
        .map(|k| ((10.0 + k as f64, 40.0, deg(30.0)), 0.0, true))
        .collect();
    let (with, _) = wall_after(1.0, &oblique);
    let (without, _) = wall_after(0.0, &oblique);
    println!(
        "wall row after oblique no-echo readings: {with:.3} with the mixture, {without:.3} without"
    );
    assert_eq!(with, wall_after(1.0, &[]).0, "the mixture keeps the wall");
    assert!(with > 0.98);
    assert!(without < 0.5, "without it the wall is erased: {without}");
}

#[test]
fn konolige_mixture_clears_free_space_head_on() {
    // Head-on readings (incidence 0, w = 0) from row 30: echoes at the wall, 20 cells away,
    // and no-echo readings. Both clear the unknown row 45 in front of the wall whether or not
    // the mixture is on; the echoes keep the wall, the no-echo readings (nothing there, say
    // the head-on readings) weaken it, the same with and without the mixture.
    let head_on = |r: f64, none: bool| -> Vec<_> {
        (0..40)
            .map(|k| ((10.5 + 2.0 * k as f64, 30.0, FRAC_PI_2), r, none))
            .collect()
    };
    for (r, none) in [(20.0, false), (0.0, true)] {
        let (wall, front) = wall_after(1.0, &head_on(r, none));
        assert_eq!((wall, front), wall_after(0.0, &head_on(r, none)));
        println!("head-on, no echo {none}: wall {wall:.3}, row in front {front:.3}");
        assert!(front < 0.2, "row 45: {front}");
        if none {
            assert!(wall < 0.98);
        } else {
            assert!(wall > 0.98);
        }
    }
}

#[test]
fn konolige_mixture_weight_from_the_map() {
    // A seen wall on rows 50..54 (p = 0.99): incidence 0 on it, w = 0; 60 degrees, w = 1;
    // nothing predicted (looking away), w = 0.
    let mut b = builder(Paradigm::Konolige, 80, 100, &[("pose_buckets", 0.0)]);
    if let State::Konolige { l, .. } = &mut b.state {
        l[50 * 100..54 * 100].fill(4.6);
    }
    let (l, p) = (log_odds(&b).to_vec(), b.params);
    assert_eq!(
        specular_weight(&l, 80, 100, (50.5, 30.0, FRAC_PI_2), 30.0, &p),
        0.0
    );
    assert_eq!(
        specular_weight(&l, 80, 100, (30.0, 40.0, deg(30.0)), 100.0, &p),
        1.0
    );
    assert_eq!(
        specular_weight(&l, 80, 100, (50.5, 40.0, -FRAC_PI_2), 30.0, &p),
        0.0
    );
}

#[test]
fn every_paradigm_stays_in_range() {
    for kind in Paradigm::ALL {
        let mut b = builder(kind, 50, 70, &[]);
        let poses: Vec<_> = (0..200)
            .map(|i| (5.0 + (i % 7) as f64, 25.0 + (i % 5) as f64, 0.1 * i as f64))
            .collect();
        let ranges: Vec<f64> = (0..200).map(|i| 5.0 + (i % 30) as f64).collect();
        let none: Vec<bool> = (0..200).map(|i| i % 9 == 0).collect();
        b.integrate(&poses, &ranges, &none);
        let m = b.occupancy().unwrap();
        assert_eq!(m.len(), 50 * 70);
        assert!(m.iter().all(|v| (0.0..=1.0).contains(v)), "{kind:?}");
        assert!(m.iter().any(|&v| v != 0.5), "{kind:?}");
    }
}

#[test]
fn kinds_and_params_are_checked() {
    let e = "voronoi".parse::<Paradigm>().unwrap_err().to_string();
    assert!(e.contains("voronoi") && e.contains("moravec-elfes"), "{e}");
    for kind in Paradigm::ALL {
        assert_eq!(kind.name().parse::<Paradigm>().unwrap(), kind);
        let b = builder(kind, 3, 3, &[]);
        let named = b.params().named(kind);
        assert_eq!(named.len(), param_table(kind).len());
        assert!(b.occupancy().unwrap().iter().all(|&v| v == 0.5));
    }
    let e = GridBuilder::new(
        Paradigm::MoravecElfes,
        3,
        3,
        &[("sigma_range", 1.0), ("bogus", 2.0)],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("bogus") && e.contains("sigma_range"), "{e}");
    let bad: [(Paradigm, &str, f64); 6] = [
        (Paradigm::MoravecElfes, "range_error", 0.0),
        (Paradigm::MoravecElfes, "max_range", 1.0),
        (Paradigm::MatthiesElfes, "p_min", 0.0),
        (Paradigm::Konolige, "pose_buckets", 2.5),
        (Paradigm::Konolige, "incidence_lo", 1.0),
        (Paradigm::LogOddsSonar, "l_free", 0.5),
    ];
    for (kind, name, v) in bad {
        let e = GridBuilder::new(kind, 3, 3, &[(name, v)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(if name == "incidence_lo" {
                "incidence"
            } else {
                name
            }),
            "{e}"
        );
    }
    let e = GridBuilder::new(Paradigm::LogOddsLaser, 3, 3, &[("l_max", f64::NAN)]).unwrap_err();
    assert!(e.to_string().contains("finite"));
    assert!(matches!(
        GridBuilder::new(Paradigm::LogOddsSonar, usize::MAX, 2, &[]),
        Err(Error::TooLarge(_))
    ));
}

/// The sector's cells by brute force over its bounding box (the kernel before it cut rows to
/// the sector's span), with the same exact test.
fn cone_cells_reference(
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    half: f64,
    extent: f64,
) -> Vec<(usize, f64, f64)> {
    let (u, v, h) = pose;
    let (s, c) = h.sin_cos();
    let cos_half = half.cos();
    let mut out = Vec::new();
    for r in 0..rows {
        let dy = r as f64 + 0.5 - v;
        for col in 0..cols {
            let dx = col as f64 + 0.5 - u;
            let d2 = dx * dx + dy * dy;
            if d2 > extent * extent {
                continue;
            }
            let dot = dx * c + dy * s;
            let d = d2.sqrt();
            if dot < cos_half * d - 1e-9 {
                continue;
            }
            let a = if d2 == 0.0 {
                0.0
            } else {
                (c * dy - s * dx).atan2(dot)
            };
            if a.abs() <= half {
                out.push((r * cols + col, d, a));
            }
        }
    }
    out
}

/// `x` snapped to a multiple of half a cell in one case `k` of three (where boundary cases
/// live), else as it is.
fn snap_half(k: usize, x: f64) -> f64 {
    if k % 3 == 0 {
        (x * 2.0).round() / 2.0
    } else {
        x
    }
}

/// A random sensor pose `(u, v, heading)` on and off a 40 x 50 grid for case `k`: positions
/// snapped by [`snap_half`], and in one case of four a heading on one of `steps` directions
/// evenly spaced around the circle (on the axes and diagonals), else anywhere in (-2 pi, 2 pi).
fn random_sensor(next: &mut impl FnMut() -> f64, k: usize, steps: f64) -> (f64, f64, f64) {
    let u = snap_half(k, -10.0 + 70.0 * next());
    let v = snap_half(k, -10.0 + 60.0 * next());
    let h = if k % 4 == 0 {
        (next() * steps).floor() * (TAU / steps)
    } else {
        (next() - 0.5) * 4.0 * PI
    };
    (u, v, h)
}

#[test]
fn cone_cells_equal_brute_force() {
    // Random sensors on and off a 40 x 50 grid, at cell centres, corners and edges (where
    // boundary cases live), every beam width up to pi, headings on and between the axes.
    let mut next = uniforms(11);
    let (rows, cols) = (40, 50);
    for k in 0..3000 {
        let snap = |x: f64| snap_half(k, x);
        let (u, v, h) = random_sensor(&mut next, k, 8.0);
        let half = match k % 5 {
            0 => FRAC_PI_2,
            1 => std::f64::consts::FRAC_PI_4,
            _ => next() * FRAC_PI_2,
        };
        let extent = snap(next() * 45.0);
        let mut got = Vec::new();
        cone_cells::<true, false>(rows, cols, (u, v, h), half, extent, &mut |i, d, a, _, _| {
            got.push((i, d, a))
        });
        let want = cone_cells_reference(rows, cols, (u, v, h), half, extent);
        assert_eq!(
            got, want,
            "pose ({u}, {v}, {h}), half {half}, extent {extent}"
        );
        // The fast angles: the same cells and distances, the angle within 4 ulp of atan2's.
        let mut fast = Vec::new();
        cone_cells::<true, true>(rows, cols, (u, v, h), half, extent, &mut |i, d, a, _, _| {
            fast.push((i, d, a))
        });
        assert_eq!(
            fast.len(),
            want.len(),
            "fast: pose ({u}, {v}, {h}), half {half}"
        );
        for (&(i, d, a), &(wi, wd, wa)) in fast.iter().zip(&want) {
            assert_eq!((i, d), (wi, wd), "fast: pose ({u}, {v}, {h}), half {half}");
            assert!(
                (a - wa).abs() <= 4.0 * f64::EPSILON * wa.abs(),
                "fast: angle {a} for {wa} at pose ({u}, {v}, {h}), half {half}"
            );
        }
        // Without the angle: the same cells and distances, a = 0.
        let mut cells = Vec::new();
        cone_cells::<false, true>(rows, cols, (u, v, h), half, extent, &mut |i, d, a, _, _| {
            cells.push((i, d, a))
        });
        let want: Vec<_> = want.iter().map(|&(i, d, _)| (i, d, 0.0)).collect();
        assert_eq!(cells, want, "no angle: pose ({u}, {v}, {h}), half {half}");
    }
}

#[test]
fn wide_vector_classification_is_the_baseline_to_the_bit() {
    // The row blocks of `row_fast` as the baseline build classifies them and as its AVX2 and
    // AVX-512 variants do (those this processor has): the same distances, angles, offsets and
    // classes, bit for bit, on random cones and rows (sensor inside and outside the row, on a
    // cell centre, wide and narrow beams, blocks of 1 to 64 cells).
    let mut next = uniforms(97);
    let blank = RowBlock::new;
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    let mut compared = 0;
    let mut seen = [false; 4];
    for case in 0..20_000 {
        let mut h = (next() * 2.0 - 1.0) * std::f64::consts::PI;
        let half = deg(1.0 + 35.0 * next());
        let extent = 1.0 + 120.0 * next();
        let u = if case % 7 == 0 { 20.5 } else { 40.0 * next() };
        let dy = if case % 5 == 0 {
            0.0
        } else {
            (next() * 2.0 - 1.0) * extent
        };
        let first = (next() * 60.0).floor();
        let n = 1 + (next() * ROW_BLOCK as f64) as usize % ROW_BLOCK;
        if case % 3 == 0 {
            // A cell of the block on an edge of the cone: undecided by the tangent test.
            let dx = first + (next() * n as f64).floor() + 0.5 - u;
            let side = if case % 2 == 0 { half } else { -half };
            h = dy.atan2(dx) - side;
        }
        let tan_half = half.tan();
        let g = Geometry {
            u,
            dy,
            c: h.cos(),
            s: h.sin(),
            e2: extent * extent,
            cos_half: half.cos(),
            tan_in: tan_half * (1.0 - 1e-9),
            tan_out: tan_half * (1.0 + 1e-9),
        };
        let mut want = blank();
        classify(&g, first, n, &mut want);
        {
            let mut variants: Vec<RowBlock> = Vec::new();
            for level in [VectorLevel::Avx2, VectorLevel::Avx512] {
                if (level as u8) <= (detected_level() as u8) {
                    let mut got = blank();
                    classify_at(level, &g, first, n, &mut got);
                    variants.push(got);
                }
            }
            for got in &variants {
                for k in 0..n {
                    assert_eq!(got.class[k], want.class[k], "case {case}, cell {k}");
                    assert!(same(got.dist[k], want.dist[k]), "case {case}, cell {k}");
                    assert!(same(got.angle[k], want.angle[k]), "case {case}, cell {k}");
                    assert!(same(got.dxs[k], want.dxs[k]), "case {case}, cell {k}");
                }
                compared += 1;
            }
        }
        for &c in &want.class[..n] {
            seen[c as usize] = true;
        }
    }
    // Every class occurred: outside, inside, the sensor's cell, undecided (at the edges).
    assert_eq!(seen, [true; 4]);
    if detected_level() != VectorLevel::Baseline {
        assert!(compared >= 20_000, "only {compared} blocks compared");
    }
}

#[test]
fn atan_small_is_atan() {
    // Against libm's atan on 2 million points of [-0.66, 0.66] (and its ends and tiny values):
    // within 2 units in the last place, relative to the value.
    let mut worst: f64 = 0.0;
    let n = 2_000_000;
    for k in 0..=n {
        let t = -ATAN_SMALL_MAX + 2.0 * ATAN_SMALL_MAX * k as f64 / n as f64;
        for t in [t, t * 1e-3, t * 1e-9] {
            let (got, want) = (atan_small(t), t.atan());
            if want != 0.0 {
                worst = worst.max((got - want).abs() / (want.abs() * f64::EPSILON));
            } else {
                assert_eq!(got, 0.0);
            }
        }
    }
    assert!(worst <= 2.0, "atan_small is {worst} ulp from atan");
    // The end: atan(0.66) = 0.583373006993856 (Python's math.atan).
    assert!((atan_small(0.66) - 0.583_373_006_993_856).abs() < 2e-16);
}

/// The laser beam's cells by a test of every cell of the ray's bounding box (the kernel
/// before it traversed the beam's strip row by row), with the same exact test.
fn ray_cells_reference(
    rows: usize,
    cols: usize,
    pose: (f64, f64, f64),
    half_width: f64,
    extent: f64,
) -> Vec<(usize, f64)> {
    let (u, v, h) = pose;
    let (s, c) = h.sin_cos();
    let (u1, v1) = (u + extent * c, v + extent * s);
    let mut out = Vec::new();
    let Some((c0, c1)) = span(u.min(u1) - half_width, u.max(u1) + half_width, cols) else {
        return out;
    };
    let Some((r0, r1)) = span(v.min(v1) - half_width, v.max(v1) + half_width, rows) else {
        return out;
    };
    for r in r0..=r1 {
        let dy = r as f64 + 0.5 - v;
        for col in c0..=c1 {
            let dx = col as f64 + 0.5 - u;
            let along = dx * c + dy * s;
            if along >= 0.0 && along <= extent && (c * dy - s * dx).abs() <= half_width {
                out.push((r * cols + col, along));
            }
        }
    }
    out
}

#[test]
fn ray_cells_equal_the_box_test() {
    // Random rays on and off a 40 x 50 grid, from cell centres, corners and edges, headings on
    // the axes, on the diagonals and between them (where a row's span is widest or a bound
    // degenerates), widths from a sliver to several cells, extents from 0 to past the grid.
    let mut next = uniforms(17);
    let (rows, cols) = (40, 50);
    for k in 0..20_000 {
        let snap = |x: f64| snap_half(k, x);
        let (u, v, h) = random_sensor(&mut next, k, 16.0);
        let width = match k % 5 {
            0 => 1.0,
            1 => snap(next() * 6.0),
            _ => 1e-3 + next() * 3.0,
        };
        let extent = snap(next() * 70.0);
        let mut got = Vec::new();
        ray_cells(rows, cols, (u, v, h), width / 2.0, extent, |i, s| {
            got.push((i, s))
        });
        // The cells come by lines along the ray's major axis: compared in index order.
        got.sort_by_key(|&(i, _)| i);
        let want = ray_cells_reference(rows, cols, (u, v, h), width / 2.0, extent);
        assert_eq!(
            got, want,
            "pose ({u}, {v}, {h}), width {width}, extent {extent}"
        );
    }
}

#[test]
fn laser_spans_are_the_cell_by_cell_update() {
    // The laser's update by windows (`laser_ray`, in the baseline build and in every vector
    // width this processor has) against the update before it, cell by cell through `ray_cells`:
    // the same log-odds to the bit, on random rays over a 40 x 50 grid of random log-odds
    // (some at the clamps, some -0.0), widths from a sliver to several cells, echoes and
    // no-echoes, readings short of and past the extent, weights in [0, 1].
    let mut next = uniforms(41);
    let mut changed = 0usize;
    for k in 0..8000 {
        // Mostly a 40 x 50 grid; some grids narrower or lower than a window (8 cells), or
        // just one wide, where the windows meet the grid's edges.
        let (rows, cols) = match k % 8 {
            0 => (9, 5),
            1 => (6, 8),
            2 => (30, 9),
            _ => (40, 50),
        };
        let (u, v, h) = random_sensor(&mut next, k, 16.0);
        let mut p = Params::resolve(Paradigm::LogOddsLaser, &[]).unwrap();
        p.ray_width = match k % 4 {
            0 => 1.0,
            1 => 0.2,
            _ => 1e-3 + next() * 4.0,
        };
        p.thickness = 0.5 + 2.0 * next();
        p.min_range = if k % 3 == 0 { 0.0 } else { 3.0 * next() };
        p.max_range = 10.0 + 60.0 * next();
        // Off the axis (a beam narrower than 0, which the parameters' check refuses): the
        // model gives 0 everywhere, and the cells inside still take `clamp(l + 0)`.
        p.beam_width = if k % 11 == 0 { -1.0 } else { 0.0 };
        let r = if k % 5 == 0 {
            p.max_range
        } else {
            next() * 1.2 * p.max_range
        };
        let echo = r < p.max_range;
        let weight = if k % 2 == 0 { 1.0 } else { next() };
        let extent = (r + p.thickness / 2.0).min(p.max_range);
        let half_width = p.ray_width / 2.0;
        let start: Vec<f64> = (0..rows * cols)
            .map(|i| match (i + k) % 9 {
                0 => p.l_max,
                1 => -p.l_max,
                2 => -0.0,
                _ => (next() * 2.0 - 1.0) * p.l_max,
            })
            .collect();
        let mut want = start.clone();
        ray_cells(rows, cols, (u, v, h), half_width, extent, |i, s| {
            let inc = models::inverse_range_sensor_model(s, 0.0, r, echo, &p);
            want[i] = (want[i] + weight * inc).clamp(-p.l_max, p.l_max);
        });
        let m = LaserTerms::new(&p, r, echo, weight, extent, half_width);
        let mut levels = vec![VectorLevel::Baseline];
        for level in [VectorLevel::Avx2, VectorLevel::Avx512] {
            if (level as u8) <= (detected_level() as u8) {
                levels.push(level);
            }
        }
        for level in levels {
            let mut got = start.clone();
            laser_ray_at(level, &mut got, rows, cols, (u, v, h), &m);
            let same = got
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "{level:?}: pose ({u}, {v}, {h}), width {}, r {r}",
                p.ray_width
            );
        }
        changed += want
            .iter()
            .zip(&start)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
    }
    assert!(changed > 20_000, "the rays updated only {changed} cells"); // 59 383 here
}

#[test]
#[allow(clippy::needless_range_loop)] // one index over the block's arrays and the cells
fn wide_log_odds_block_is_the_cell_by_cell_update() {
    // The plain log-odds model's block pass (`log_odds_block`, the baseline build and every
    // vector width this processor has) on random blocks: the cells decided inside (class 1)
    // take `clamp(l + c inc)` with `inc` = inverse_range_sensor_model, to the bit; the others
    // keep their value (some at the clamps or -0.0) and are left to the scalar path.
    let mut next = uniforms(47);
    let mut updated = 0usize;
    for case in 0..20_000 {
        let mut p = Params::resolve(Paradigm::LogOddsSonar, &[]).unwrap();
        p.thickness = 0.5 + 3.0 * next();
        p.min_range = 3.0 * next();
        let r = if case % 4 == 0 {
            p.max_range
        } else {
            next() * 1.1 * p.max_range
        };
        let echo = r < p.max_range;
        let weight = if case % 2 == 0 { 1.0 } else { next() };
        let n = 1 + (next() * ROW_BLOCK as f64) as usize % ROW_BLOCK;
        let mut block = RowBlock::new();
        for k in 0..n {
            block.dist[k] = next() * 1.2 * p.max_range;
            block.angle[k] = (next() * 2.0 - 1.0) * p.beam_width * 0.6;
            block.class[k] = (next() * 4.0) as u8;
        }
        let start: Vec<f64> = (0..n)
            .map(|k| match (k + case) % 7 {
                0 => p.l_max,
                1 => -p.l_max,
                2 => -0.0,
                _ => (next() * 2.0 - 1.0) * p.l_max,
            })
            .collect();
        let t = LogOddsTerms::new(&p, r, echo, weight);
        let mut want = start.clone();
        for k in 0..n {
            if block.class[k] == 1 {
                let inc =
                    models::inverse_range_sensor_model(block.dist[k], block.angle[k], r, echo, &p);
                want[k] = (want[k] + weight * inc).clamp(-p.l_max, p.l_max);
                updated += 1;
            }
        }
        for level in [
            VectorLevel::Baseline,
            VectorLevel::Avx2,
            VectorLevel::Avx512,
        ] {
            if (level as u8) > (detected_level() as u8) {
                continue;
            }
            let mut got = start.clone();
            let mut done = [false; ROW_BLOCK];
            log_odds_block_at(level, &t, &block, n, &mut got, &mut done);
            let same = got
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{level:?} case {case}");
            for k in 0..n {
                assert_eq!(
                    done[k],
                    block.class[k] == 1,
                    "{level:?} case {case} cell {k}"
                );
            }
        }
    }
    assert!(updated > 100_000, "only {updated} cells inside");
}

#[test]
fn wide_strip_bounds_are_the_baseline_to_the_bit() {
    // `strip_bounds` in the AVX2 and AVX-512 variants this processor has: the same spans and
    // offsets as the baseline build's on random rays' constraints, blocks of 1 to 64 lines.
    let mut next = uniforms(43);
    for k in 0..20_000 {
        let pick = |x: f64, k: usize| if k % 5 == 0 { 0.0 } else { x };
        let t = StripBounds {
            lower: [
                (
                    next() * 40.0 - 20.0,
                    pick(next() * 2.0 - 1.0, k),
                    1.0 / (next() - 1.5),
                ),
                if k % 3 == 0 {
                    (f64::NEG_INFINITY, 0.0, 1.0)
                } else {
                    (next() * 9.0, next(), -2.0)
                },
            ],
            upper: [
                (
                    next() * 40.0 - 20.0,
                    next() * 2.0 - 1.0,
                    1.0 / (next() + 0.5),
                ),
                if k % 4 == 0 {
                    (f64::INFINITY, 0.0, 1.0)
                } else {
                    (next() * 9.0, -next(), 3.0)
                },
            ],
            fixed: [
                if k % 7 == 0 {
                    (next() - 0.5, next() - 0.5)
                } else {
                    (f64::INFINITY, 0.0)
                },
                (f64::INFINITY, 0.0),
            ],
            box0: -20.0 * next(),
            box1: 20.0 * next(),
            u: 30.0 * next(),
            v: 30.0 * next(),
            c0: (10.0 * next()) as i64,
            c1: 20 + (30.0 * next()) as i64,
        };
        let first = (next() * 60.0).floor();
        let n = 1 + (next() * ROW_BLOCK as f64) as usize % ROW_BLOCK;
        let mut want = LineSpans::new();
        strip_bounds(&t, first, n, &mut want);
        for level in [VectorLevel::Avx2, VectorLevel::Avx512] {
            if (level as u8) <= (detected_level() as u8) {
                let mut got = LineSpans::new();
                strip_bounds_at(level, &t, first, n, &mut got);
                assert_eq!(got.a[..n], want.a[..n], "{level:?} case {k}");
                assert_eq!(got.b[..n], want.b[..n], "{level:?} case {k}");
                let dy = |s: &LineSpans| s.dy[..n].iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(dy(&got), dy(&want), "{level:?} case {k}");
            }
        }
    }
}

#[test]
fn bearing_bins_equal_the_formula() {
    // Cells of random cones (sensors at cell centres, corners, edges and anywhere; headings on
    // the bin boundaries, the axes and the diagonals, and anywhere, also far from 0), for every
    // bin count from 1 to 64: the bin without atan2 is the formula's (with atan2).
    let mut next = uniforms(23);
    let (rows, cols) = (60, 60);
    let mut cells = 0usize;
    for k in 0..4000 {
        let n = match k % 6 {
            0 => 8,
            1 => 64,
            _ => 1 + (next() * 64.0) as usize,
        };
        let snap = |x: f64| {
            if k % 3 == 0 {
                (x * 2.0).round() / 2.0
            } else {
                x
            }
        };
        let (u, v) = (snap(next() * 60.0), snap(next() * 60.0));
        let step = TAU / n as f64;
        let h = match k % 5 {
            0 => (next() * 3.0 * n as f64).floor() * step - TAU,
            1 => (next() * 8.0).floor() * std::f64::consts::FRAC_PI_4,
            2 => (next() - 0.5) * 2e4,
            _ => (next() - 0.5) * 4.0 * PI,
        };
        let half = match k % 7 {
            0 => FRAC_PI_2,
            1 => FRAC_PI_2 - 0.015,
            _ => next() * 1.2,
        };
        let bins = BearingBins::new(n, h, half);
        cone_cells::<false, true>(rows, cols, (u, v, h), half, 40.0, &mut |_, d, _, dx, dy| {
            assert_eq!(
                bins.bin(dx, dy, d),
                bins.formula(dx, dy),
                "n {n}, pose ({u}, {v}, {h}), half {half}, cell ({dx}, {dy})"
            );
            cells += 1;
        });
    }
    assert!(cells > 1_000_000, "{cells} cells");
}

/// Timing, not a test of speed: run with
/// `cargo test --release -p mapbench-core -- --ignored --nocapture mapping_timing`.
/// The fast kernel and the reference kernel ([`GridBuilder::reference`]) run in turns, three
/// times each; the best of each and their ratio are printed (steadier than either alone on a
/// shared machine).
#[test]
#[ignore]
fn mapping_timing() {
    // 20 000 readings from random poses on a 1200 x 1200 grid (0.05 m cells), ranges uniform in
    // 10..100 cells (0.5 to 5 m), one in ten without an echo, every paradigm at its defaults.
    let side = 1200usize;
    let mut next = uniforms(3);
    let n = 20_000;
    let mut poses = Vec::with_capacity(n);
    let mut ranges = Vec::with_capacity(n);
    let mut none = Vec::with_capacity(n);
    for _ in 0..n {
        poses.push((
            100.0 + next() * 1000.0,
            100.0 + next() * 1000.0,
            next() * TAU,
        ));
        ranges.push(10.0 + 90.0 * next());
        none.push(next() < 0.1);
    }
    let only = std::env::var("MAPBENCH_TIMING_KIND").ok();
    type Case = (String, Paradigm, Vec<(&'static str, f64)>);
    let mut cases: Vec<Case> = Paradigm::ALL
        .iter()
        .map(|&k| (k.name().to_string(), k, vec![]))
        .collect();
    cases.push((
        "konolige, no extensions".into(),
        Paradigm::Konolige,
        vec![("pose_buckets", 0.0), ("mixture", 0.0)],
    ));
    for (name, kind, params) in cases {
        if only.as_deref().is_some_and(|o| !name.starts_with(o)) {
            continue;
        }
        let mut best = [f64::INFINITY; 2];
        for _ in 0..3 {
            for (j, reference) in [false, true].into_iter().enumerate() {
                // MAPBENCH_TIMING_MODE=fast or reference runs that one only (for `perf stat`).
                let mode = std::env::var("MAPBENCH_TIMING_MODE").ok();
                if mode.is_some_and(|m| (m == "reference") != reference) {
                    continue;
                }
                let mut b = builder(kind, side, side, &params);
                if reference {
                    b = b.reference();
                }
                let t = std::time::Instant::now();
                b.integrate(&poses, &ranges, &none);
                best[j] = best[j].min(t.elapsed().as_secs_f64());
            }
        }
        println!(
            "{name:>24}: fast {:>8.0} readings/s, reference {:>8.0}, fast / reference {:.2}x",
            n as f64 / best[0],
            n as f64 / best[1],
            best[1] / best[0]
        );
    }
}

#[test]
fn matthies_tables_are_the_model() {
    // The fast kernel's tabulated increment against the model's closed form, at 400 000
    // random cells of the cone (and on the axis and at its edge), for echoes at 2..100 cells
    // and no-echo readings, at the defaults and at two other settings: within 1e-10 in
    // log-odds (measured: 2.4e-12 at worst; the Abramowitz-Stegun erf in the model is itself
    // within 1.5e-7 of erf).
    let mut next = uniforms(17);
    let settings: [&[(&str, f64)]; 3] = [
        &[],
        &[
            ("sigma_range", 0.4),
            ("band_offset", -1.0),
            ("sigma_angle", 0.2),
        ],
        &[
            ("sigma_range", 3.0),
            ("thickness", 1.0),
            ("p_min", 0.3),
            ("p_max", 0.6),
        ],
    ];
    for given in settings {
        let p = Params::resolve(Paradigm::MatthiesElfes, given).unwrap();
        let t = tables::MatthiesTables::new(&p);
        let ends = (models::logit(p.p_min), models::logit(p.p_max));
        let half = p.beam_width / 2.0;
        let mut worst: f64 = 0.0;
        for k in 0..400_000 {
            let echo = k % 5 != 0;
            let r = if echo {
                2.0 + 98.0 * next()
            } else {
                p.max_range
            };
            let extent = if echo {
                (r + p.band_offset + p.thickness + 3.0 * p.sigma_range).min(p.max_range)
            } else {
                p.max_range
            };
            let d = p.min_range + (extent - p.min_range) * next();
            let a = match k % 7 {
                0 => 0.0,
                1 => half,
                _ => (2.0 * next() - 1.0) * half,
            };
            let pm = models::matthies_elfes(d, a, r, echo, &p);
            let want = models::logit(pm);
            let got = t.increment(d, a, r, echo, &p, ends);
            worst = worst.max((got - want).abs());
        }
        assert!(
            worst <= 1e-10,
            "{given:?}: tables are {worst} from the model"
        );
    }
}

#[test]
fn hermite_tables_by_hand() {
    // A cubic is reproduced exactly (up to rounding) by cubic Hermite interpolation:
    // f(x) = x^3 - 2x on [0, 3] with 3 intervals, f(1.5) = 0.375, f(2.25) = 6.890625.
    let h = tables::Hermite::new(|x| x * x * x - 2.0 * x, |x| 3.0 * x * x - 2.0, 0.0, 3.0, 3);
    assert!((h.at(1.5) - 0.375).abs() < 1e-12);
    assert!((h.at(2.25) - 6.890_625).abs() < 1e-12);
    assert!((h.at(3.0) - 21.0).abs() < 1e-12);
    assert!((h.at(0.0) - 0.0).abs() < 1e-12);
}

#[test]
fn gathered_hermite_is_the_table() {
    // Hermite::at_gathered (unchecked node reads, for vector gathers) against Hermite::at, bit
    // for bit, inside the table, at its nodes and ends and beyond them (extrapolated from the
    // end intervals).
    let h = tables::Hermite::new(|x| (-x).exp(), |x| -(-x).exp(), 0.5, 2.0, 7);
    let mut next = uniforms(5);
    for k in 0..10_000 {
        let x = match k % 4 {
            0 => 0.5 + 1.5 * (k / 4 % 8) as f64 / 7.0,
            1 => -1.0 + 4.0 * next(),
            _ => 0.5 + 1.5 * next(),
        };
        assert_eq!(h.at_gathered(x).to_bits(), h.at(x).to_bits(), "x = {x}");
    }
}

#[test]
fn wide_vector_model_passes_are_the_baseline_to_the_bit() {
    // Konolige's saturation pass and Matthies-Elfes's front pass on random classified blocks
    // of random readings (echo and none): each vector width's variant (those this processor
    // has) gives the baseline's flags and values, bit for bit, and the flagged cells' values
    // are what the scalar models give there (konolige_first_return_fast, the tables'
    // increment).
    let mut next = uniforms(41);
    let ko = Params::resolve(Paradigm::Konolige, &[("angle_falloff", 0.5)]).unwrap();
    let ma = Params::resolve(Paradigm::MatthiesElfes, &[]).unwrap();
    let tables = tables::MatthiesTables::new(&ma);
    let half = ko.beam_width / 2.0;
    let inv_half2 = 1.0 / (half * half);
    let ends = (logit(ma.p_min), logit(ma.p_max));
    let levels: Vec<VectorLevel> = [VectorLevel::Avx2, VectorLevel::Avx512]
        .into_iter()
        .filter(|&l| (l as u8) <= (detected_level() as u8))
        .collect();
    let (mut saturated, mut fronts) = (0, 0);
    for case in 0..4_000 {
        let echo = case % 4 != 0;
        let r = if echo {
            1.0 + 99.0 * next()
        } else {
            ko.max_range
        };
        let n = 1 + (case % ROW_BLOCK);
        let mut block = RowBlock::new();
        for k in 0..n {
            block.dist[k] = 110.0 * next();
            block.angle[k] = (next() * 2.0 - 1.0) * half * 1.05;
            block.class[k] = (next() * 4.0) as u8;
        }
        let terms = KonoligeTerms::new(&ko, r, echo, inv_half2);
        let mut want = ([0.0; ROW_BLOCK], [0u8; ROW_BLOCK]);
        konolige_saturated(&terms, &block, n, &mut want.0, &mut want.1);
        let front = MatthiesFront::new(&tables, &ma, r, echo, ends.0);
        let mut want_m = ([0.0; ROW_BLOCK], [0u8; ROW_BLOCK]);
        matthies_front(&front, &block, n, &mut want_m.0, &mut want_m.1);
        for k in 0..n {
            let (d, a) = (block.dist[k], block.angle[k]);
            if want.1[k] != 0 {
                let (f, dens) = models::konolige_first_return_fast(d, a, r, echo, &ko, inv_half2);
                assert_eq!(
                    (f.to_bits(), dens),
                    (want.0[k].to_bits(), 0.0),
                    "case {case}"
                );
                saturated += 1;
            }
            if want_m.1[k] != 0 {
                let inc = tables.increment(d, a, r, echo, &ma, ends);
                assert_eq!(inc.to_bits(), want_m.0[k].to_bits(), "case {case}");
                fronts += 1;
            }
        }
        for &level in &levels {
            let mut got = ([0.0; ROW_BLOCK], [0u8; ROW_BLOCK]);
            konolige_saturated_at(level, &terms, &block, n, &mut got.0, &mut got.1);
            let mut got_m = ([0.0; ROW_BLOCK], [0u8; ROW_BLOCK]);
            matthies_front_at(level, &front, &block, n, &mut got_m.0, &mut got_m.1);
            for k in 0..n {
                assert_eq!(got.1[k], want.1[k], "case {case}, {level:?}");
                assert_eq!(
                    got.0[k].to_bits(),
                    want.0[k].to_bits(),
                    "case {case}, {level:?}"
                );
                assert_eq!(got_m.1[k], want_m.1[k], "case {case}, {level:?}");
                assert_eq!(got_m.0[k].to_bits(), want_m.0[k].to_bits(), "case {case}");
            }
        }
    }
    // Both shortcuts were taken often: the test compared values, not only flags.
    assert!(
        saturated > 10_000 && fronts > 10_000,
        "{saturated} {fronts}"
    );
}

#[test]
#[allow(clippy::needless_range_loop)] // parallel arrays, indexed as the kernels do
fn wide_vector_moravec_pass_is_the_cell_by_cell_update() {
    // Moravec-Elfes's block pass on random classified blocks of random readings and random
    // prior evidence: its empty evidence and `pO (1 - emp)` are what the cell-by-cell update
    // gives (moravec_elfes_fast, `emp += pE - emp pE`), bit for bit, for the class-1 cells; the
    // other cells' evidence is left as it was; each vector width's variant equals the baseline.
    let mut next = uniforms(43);
    let me = Params::resolve(Paradigm::MoravecElfes, &[]).unwrap();
    let half = me.beam_width / 2.0;
    let levels: Vec<VectorLevel> = [VectorLevel::Avx2, VectorLevel::Avx512]
        .into_iter()
        .filter(|&l| (l as u8) <= (detected_level() as u8))
        .collect();
    let mut updated = 0;
    for case in 0..4_000 {
        let r = 2.0 + 98.0 * next();
        let c = if case % 3 == 0 { 1.0 } else { next() };
        let inv = (
            1.0 / (r - me.range_error - me.min_range),
            1.0 / me.range_error,
            1.0 / (half * half),
        );
        let terms = MoravecTerms {
            min_range: me.min_range,
            half,
            end: r - me.range_error,
            r,
            range_error: me.range_error,
            inv,
            c,
        };
        let n = 1 + (case % ROW_BLOCK);
        let mut block = RowBlock::new();
        let mut prior = [0.0; ROW_BLOCK];
        for k in 0..n {
            block.dist[k] = 1.2 * r * next();
            block.angle[k] = (next() * 2.0 - 1.0) * half * 1.05;
            block.class[k] = (next() * 4.0) as u8;
            prior[k] = if k % 4 == 0 { 0.0 } else { next() };
        }
        let mut emp = prior;
        let (mut po, mut done) = ([0.0; ROW_BLOCK], [0u8; ROW_BLOCK]);
        moravec_block(&terms, &block, n, &mut emp[..n], &mut po, &mut done);
        for k in 0..n {
            let (d, a) = (block.dist[k], block.angle[k]);
            if block.class[k] != 1 {
                assert_eq!((done[k], emp[k].to_bits()), (0, prior[k].to_bits()));
                continue;
            }
            let (pe, p_o) = models::moravec_elfes_fast(d, a, r, &me, inv);
            let pe = c * pe;
            let mut e = prior[k];
            if pe > 0.0 {
                e += pe - e * pe;
                updated += 1;
            }
            assert_eq!(done[k], 1);
            assert_eq!(emp[k].to_bits(), e.to_bits(), "case {case}, cell {k}");
            assert_eq!(
                po[k].to_bits(),
                (p_o * (1.0 - e)).to_bits(),
                "case {case}, cell {k}"
            );
        }
        for &level in &levels {
            let mut got = prior;
            let (mut got_po, mut got_done) = ([0.0; ROW_BLOCK], [0u8; ROW_BLOCK]);
            moravec_block_at(
                level,
                &terms,
                &block,
                n,
                &mut got[..n],
                &mut got_po,
                &mut got_done,
            );
            for k in 0..n {
                assert_eq!(got[k].to_bits(), emp[k].to_bits(), "case {case}, {level:?}");
                assert_eq!(got_done[k], done[k]);
                if done[k] == 1 {
                    assert_eq!(
                        got_po[k].to_bits(),
                        po[k].to_bits(),
                        "case {case}, {level:?}"
                    );
                }
            }
        }
    }
    assert!(updated > 10_000, "{updated}");
}

#[test]
fn fast_models_are_the_models() {
    // The fast kernel's Moravec-Elfes and Konolige terms (reciprocals instead of divisions,
    // Konolige's density cut at 9 spreads) against the closed forms at 400 000 random cells
    // of the cone: within 1e-14 (a few units in the last place), and Konolige's density, where
    // the fast terms drop it, below the bound of KONOLIGE_DENSITY_NEGLIGIBLE's documentation.
    let mut next = uniforms(23);
    let me = Params::resolve(Paradigm::MoravecElfes, &[]).unwrap();
    let ko = Params::resolve(Paradigm::Konolige, &[]).unwrap();
    let half = me.beam_width / 2.0;
    let inv_half2 = 1.0 / (half * half);
    for k in 0..400_000 {
        let echo = k % 5 != 0;
        let r = if echo {
            2.0 + 98.0 * next()
        } else {
            me.max_range
        };
        let d = 110.0 * next();
        let a = match k % 7 {
            0 => 0.0,
            1 => half,
            2 => half * 1.01,
            _ => (2.0 * next() - 1.0) * half,
        };
        let inv = (
            1.0 / (r - me.range_error - me.min_range),
            1.0 / me.range_error,
            inv_half2,
        );
        let (pe, po) = models::moravec_elfes_fast(d, a, r, &me, inv);
        assert!((pe - models::moravec_elfes_empty(d, a, r, &me)).abs() <= 1e-14);
        assert!((po - models::moravec_elfes_occupied(d, a, r, &me)).abs() <= 1e-14);
        let (f, dens) = models::konolige_first_return_fast(d, a, r, echo, &ko, inv_half2);
        let (wf, wdens) = models::konolige_first_return(d, a, r, echo, &ko);
        assert!(
            (f - wf).abs() <= 1e-14,
            "F {f} for {wf} at d {d}, a {a}, r {r}"
        );
        let delta = models::konolige_delta(d, &ko);
        if (r - d).abs() <= models::KONOLIGE_DENSITY_NEGLIGIBLE * delta {
            assert!(
                (dens - wdens).abs() <= 1e-14 * wdens.max(1.0),
                "p {dens} for {wdens}"
            );
        } else {
            assert_eq!(dens, 0.0);
            assert!(
                wdens <= 6.2e-19 / delta,
                "dropped density {wdens} at delta {delta}"
            );
        }
    }
}
