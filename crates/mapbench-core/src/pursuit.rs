//! Pursuit-evasion on a map a priori (DESIGN section 13): one pursuer, one evader, a grid
//! belief over the evader's position, episodes stepped at a fixed rate.
//!
//! # The game grid
//!
//! The game is played on a coarse grid of `k x k` fine map cells (`k >= 1`, chosen by the
//! caller so that a coarse cell's side `k * resolution` is at most the robot's radius `r`).
//! **Rule**: a coarse cell is traversable when the fine cell at its centre (row
//! `min(i k + k / 2, rows - 1)`, likewise the column) is in the robot's configuration space,
//! that is free and at least `r` from every non-free cell and from the grid's border
//! (`mapbench.kernels.traversable`, given as the `clear` masks). Agents stand on coarse cell
//! centres and step between 4-neighbours. Why no step crosses a wall: a step joins two clear
//! centres `k * resolution <= r` apart; a wall point on the segment would be less than `r` from
//! one of its ends (the ends are at most `r` apart), contradicting that both are clear. A step
//! may graze a wall (pass closer than `r` to it), never pass through one. The rule keeps every
//! corridor whose configuration space is at least one coarse cell wide (an axis-aligned
//! corridor of width `r + 2r = 3r` or more) connected.
//!
//! The pursuer plans on its own map's coarse grid (the built map, or the ideal for the
//! reference); the evader on the ideal's. Truth is the ideal: a pursuer step into a coarse cell
//! the ideal grid does not allow is stopped, counted as a bump, and the pursuer marks that cell
//! blocked in its own map for the rest of the episode (it felt the wall).
//!
//! # Sensing and tags
//!
//! The pursuer sees the evader (and the evader the pursuer) when their centres are within the
//! sensor range and the fine cells under them have line of sight on the ideal map's occluders
//! (`crate::visibility::line_of_sight`). A tag is the pursuer within the tag distance with line
//! of sight on the ideal map; it ends the episode.
//!
//! # Motion and time
//!
//! An agent of speed `v` completes a step to a neighbour at the time steps `t` where
//! `floor((t + 1) a) > floor(t a)`, `a = v dt / cell` (`a <= 1`, one step at most per time
//! step): the coarse-grid version of driving at `v`. It chooses the step's direction then.
//!
//! # Belief
//!
//! The pursuer's belief is a grid over its map's coarse cells, uniform over the map's
//! traversable cells at the start. Prediction, at the time steps where an evader of the given
//! speed moves: the symmetric random walk (each of the 4 neighbours gets 1/4 of a cell's mass
//! when it is traversable in the pursuer's map, the share of a blocked neighbour stays), exactly
//! the motion of [`Evader::Random`] on that map; a doubly stochastic kernel, so a uniform belief
//! stays uniform. Update, every time step: when the evader is seen, all mass on its cell (0
//! bits); when not, the cells the pursuer believes it covers (coarse cells within sensor range
//! whose centres it sees on its own map's occluders) are set to 0 and the rest renormalised
//! (negative information). A belief made empty by a map that is wrong is reset to uniform over
//! the traversable cells not covered. Entropy is Shannon's, `H = -sum p log2 p` [bits]
//! (C. E. Shannon, "A Mathematical Theory of Communication", Bell Syst. Tech. J. 27 (1948)),
//! kept as `log2 T - S / T` over unnormalised masses (`T = sum b`, `S = sum b log2 b`), so that
//! a negative update costs only the covered cells.
//!
//! Planning is by breadth-first distance fields from the target (re-planned only when the
//! target changes or a bump changes the map), stopped as soon as the pursuer's cell is reached.
//! The statistical baseline of random walks is that of L. Mansfield, T. Collins, E. Eaton and
//! B. Haskett, "Developing a Statistical Baseline for Robot Pursuit and Evasion" (2004).

use std::collections::{HashMap, VecDeque};

use crate::alloc::filled;
use crate::error::{Error, Result};
use crate::localise::Stream;
use crate::visibility::line_of_sight;

/// Step directions: 0 stay, 1 row + 1 (north), 2 row - 1 (south), 3 col + 1 (east),
/// 4 col - 1 (west).
pub const DIRECTIONS: usize = 5;

/// The pursuer's policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pursuer {
    /// A uniformly random step among the neighbours its map allows (stay when none).
    Random,
    /// To the evader when seen, else to its last seen cell until reached, else to the mode of
    /// the belief (kept as the target until reached).
    Greedy,
    /// To the evader when seen; else to the candidate cell (within twice the sensor range by
    /// path) whose view cuts the belief's expected entropy most per cell of path, re-chosen when
    /// reached; the belief's mode when no candidate cuts it.
    Information,
}

/// The evader's policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evader {
    /// Never moves.
    Static,
    /// One of the 4 directions uniformly at random; stays when the ideal map blocks it.
    Random,
    /// When it sees the pursuer, the step (or staying) that maximises its shortest-path
    /// distance from the pursuer on the ideal map; else as [`Evader::Random`].
    Flee,
}

/// Settings of a game, in coarse cells and time steps (the caller converts).
#[derive(Debug, Clone)]
pub struct Params {
    /// Time steps per episode.
    pub steps: usize,
    /// Coarse cells a pursuer / evader step per time step (`v dt / cell`, in `[0, 1]`).
    pub pursuer_rate: f64,
    pub evader_rate: f64,
    /// Squared sensor range and squared tag distance, in fine cells squared.
    pub sensor_range2: f64,
    pub tag_distance2: f64,
    /// Least distance between the start cells, fine cells.
    pub min_separation: f64,
    pub pursuer: Pursuer,
    pub evader: Evader,
}

/// The maps of a game: both coarse grids and both fine occluder masks.
#[derive(Debug, Clone)]
pub struct Maps {
    /// Fine grid size and the coarse factor.
    pub rows: usize,
    pub cols: usize,
    pub k: usize,
    /// Coarse grid size.
    pub crows: usize,
    pub ccols: usize,
    /// Coarse traversable cells of the ideal and of the pursuer's map.
    pub ideal_trav: Vec<u8>,
    pub map_trav: Vec<u8>,
    ideal_occ: Vec<u8>,
    map_occ: Vec<u8>,
    /// The cells of the ideal's largest 4-connected traversable component (the starts' space).
    pub reachable: Vec<u32>,
    traversable_count: usize,
}

/// The coarse traversable grid of a fine configuration-space mask `clear` (see the module
/// documentation's rule), and its size.
pub fn coarse_traversable(
    clear: &[u8],
    rows: usize,
    cols: usize,
    k: usize,
) -> Result<(Vec<u8>, usize, usize)> {
    if k == 0 || rows == 0 || cols == 0 || clear.len() != rows * cols {
        return Err(Error::InvalidArgument(format!(
            "coarse_traversable needs k >= 1 and a {rows} x {cols} mask, got k = {k}, {} cells",
            clear.len()
        )));
    }
    let (cr, cc) = (rows.div_ceil(k), cols.div_ceil(k));
    let mut out = filled(cr * cc, 0u8, "the coarse game grid")?;
    for i in 0..cr {
        let r = (i * k + k / 2).min(rows - 1);
        for j in 0..cc {
            let c = (j * k + k / 2).min(cols - 1);
            out[i * cc + j] = (clear[r * cols + c] != 0) as u8;
        }
    }
    Ok((out, cr, cc))
}

impl Maps {
    /// The maps of a game from the fine masks (all `rows x cols`, non-zero = yes).
    pub fn new(
        ideal_clear: &[u8],
        map_clear: &[u8],
        ideal_occ: &[u8],
        map_occ: &[u8],
        rows: usize,
        cols: usize,
        k: usize,
    ) -> Result<Maps> {
        let n = rows * cols;
        if [ideal_occ.len(), map_occ.len(), map_clear.len()]
            .iter()
            .any(|&l| l != n)
        {
            return Err(Error::InvalidArgument(
                "the ideal and the map masks must all be rows x cols".into(),
            ));
        }
        let (ideal_trav, crows, ccols) = coarse_traversable(ideal_clear, rows, cols, k)?;
        let (map_trav, _, _) = coarse_traversable(map_clear, rows, cols, k)?;
        let reachable = largest_component(&ideal_trav, crows, ccols)?;
        if reachable.len() < 2 {
            return Err(Error::InvalidArgument(
                "the ideal map has fewer than 2 traversable game cells: no room for a game".into(),
            ));
        }
        let traversable_count = map_trav.iter().filter(|&&t| t != 0).count();
        let mut io = filled(n, 0u8, "the ideal's occluders")?;
        io.iter_mut()
            .zip(ideal_occ)
            .for_each(|(o, &v)| *o = (v != 0) as u8);
        let mut mo = filled(n, 0u8, "the map's occluders")?;
        mo.iter_mut()
            .zip(map_occ)
            .for_each(|(o, &v)| *o = (v != 0) as u8);
        Ok(Maps {
            rows,
            cols,
            k,
            crows,
            ccols,
            ideal_trav,
            map_trav,
            ideal_occ: io,
            map_occ: mo,
            reachable,
            traversable_count,
        })
    }

    /// The fine cell (flat) under coarse cell `c`.
    #[inline]
    pub fn fine(&self, c: usize) -> usize {
        let (i, j) = (c / self.ccols, c % self.ccols);
        let r = (i * self.k + self.k / 2).min(self.rows - 1);
        let col = (j * self.k + self.k / 2).min(self.cols - 1);
        r * self.cols + col
    }

    /// Squared distance between the centres of coarse cells `a` and `b` [fine cells^2].
    #[inline]
    fn dist2(&self, a: usize, b: usize) -> f64 {
        let (fa, fb) = (self.fine(a), self.fine(b));
        let dr = (fa / self.cols) as f64 - (fb / self.cols) as f64;
        let dc = (fa % self.cols) as f64 - (fb % self.cols) as f64;
        dr * dr + dc * dc
    }

    /// Whether the centres of `a` and `b` see each other on the ideal map.
    #[inline]
    fn ideal_sight(&self, a: usize, b: usize) -> bool {
        line_of_sight(
            &self.ideal_occ,
            self.rows,
            self.cols,
            self.fine(a),
            self.fine(b),
        )
    }

    /// The neighbour of `c` in direction `d` (1..=4), or None off the grid.
    #[inline]
    pub fn neighbour(&self, c: usize, d: usize) -> Option<usize> {
        let (i, j) = (c / self.ccols, c % self.ccols);
        match d {
            1 if i + 1 < self.crows => Some(c + self.ccols),
            2 if i > 0 => Some(c - self.ccols),
            3 if j + 1 < self.ccols => Some(c + 1),
            4 if j > 0 => Some(c - 1),
            _ => None,
        }
    }
}

fn largest_component(trav: &[u8], rows: usize, cols: usize) -> Result<Vec<u32>> {
    let mut label = filled(trav.len(), u32::MAX, "the game grid's components")?;
    let mut best: Vec<u32> = Vec::new();
    let mut queue = VecDeque::new();
    for s in 0..trav.len() {
        if trav[s] == 0 || label[s] != u32::MAX {
            continue;
        }
        let mut comp = vec![s as u32];
        label[s] = s as u32;
        queue.push_back(s);
        while let Some(c) = queue.pop_front() {
            let (i, j) = (c / cols, c % cols);
            let mut visit = |n: usize| {
                if trav[n] != 0 && label[n] == u32::MAX {
                    label[n] = s as u32;
                    comp.push(n as u32);
                    queue.push_back(n);
                }
            };
            if i + 1 < rows {
                visit(c + cols);
            }
            if i > 0 {
                visit(c - cols);
            }
            if j + 1 < cols {
                visit(c + 1);
            }
            if j > 0 {
                visit(c - 1);
            }
        }
        if comp.len() > best.len() {
            best = comp;
        }
    }
    best.sort_unstable();
    Ok(best)
}

/// The coarse cells the pursuer believes it covers from each cell it stood on (within sensor
/// range, centre seen on its own map), computed once per cell and kept across episodes.
#[derive(Debug, Default)]
pub struct Coverage {
    lists: HashMap<u32, Vec<u32>>,
    entries: usize,
}

/// The most covered-cell entries kept (4 bytes each) before the cache starts afresh.
const COVERAGE_CAP: usize = 1 << 26;

impl Coverage {
    fn get(&mut self, maps: &Maps, range2: f64, c: usize) -> &[u32] {
        if !self.lists.contains_key(&(c as u32)) {
            let reach = (range2.sqrt() / maps.k as f64).ceil() as i64 + 1;
            let (ci, cj) = ((c / maps.ccols) as i64, (c % maps.ccols) as i64);
            let fc = maps.fine(c);
            let mut list = Vec::new();
            for i in (ci - reach).max(0)..=(ci + reach).min(maps.crows as i64 - 1) {
                for j in (cj - reach).max(0)..=(cj + reach).min(maps.ccols as i64 - 1) {
                    let t = i as usize * maps.ccols + j as usize;
                    if maps.dist2(c, t) <= range2
                        && line_of_sight(&maps.map_occ, maps.rows, maps.cols, fc, maps.fine(t))
                    {
                        list.push(t as u32);
                    }
                }
            }
            if self.entries + list.len() > COVERAGE_CAP {
                self.lists.clear();
                self.entries = 0;
            }
            self.entries += list.len();
            self.lists.insert(c as u32, list);
        }
        &self.lists[&(c as u32)]
    }
}

/// Breadth-first distances [coarse steps] with epoch stamps, so a search touches only the
/// cells it reaches.
#[derive(Debug)]
struct Bfs {
    dist: Vec<u32>,
    stamp: Vec<u32>,
    epoch: u32,
    queue: VecDeque<usize>,
}

impl Bfs {
    fn new(n: usize) -> Result<Bfs> {
        Ok(Bfs {
            dist: filled(n, 0u32, "a distance field")?,
            stamp: filled(n, 0u32, "a distance field")?,
            epoch: 0,
            queue: VecDeque::new(),
        })
    }

    /// A new search from `source`: fresh stamps, the source queued at distance 0.
    fn start(&mut self, source: usize) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.iter_mut().for_each(|s| *s = u32::MAX);
            self.epoch = 1;
        }
        self.queue.clear();
        self.stamp[source] = self.epoch;
        self.dist[source] = 0;
        self.queue.push_back(source);
    }

    #[inline]
    fn get(&self, c: usize) -> Option<u32> {
        (self.stamp[c] == self.epoch).then_some(self.dist[c])
    }

    /// Searches from `source` over the cells `pass` allows, calling `visit` on each cell in
    /// breadth-first order until it returns true.
    fn search(
        &mut self,
        maps: &Maps,
        source: usize,
        pass: impl Fn(usize) -> bool,
        mut visit: impl FnMut(usize) -> bool,
    ) {
        self.start(source);
        while let Some(c) = self.queue.pop_front() {
            if visit(c) {
                return;
            }
            let d = self.dist[c];
            for dir in 1..DIRECTIONS {
                if let Some(n) = maps.neighbour(c, dir) {
                    if self.stamp[n] != self.epoch && pass(n) {
                        self.stamp[n] = self.epoch;
                        self.dist[n] = d + 1;
                        self.queue.push_back(n);
                    }
                }
            }
        }
    }

    /// Searches from `source` over the cells `pass` allows (and `source`, `also`), until
    /// `stop` is settled or the depth passes `max_depth`; returns whether `stop` was reached.
    fn run(
        &mut self,
        maps: &Maps,
        source: usize,
        also: usize,
        stop: Option<usize>,
        max_depth: u32,
        pass: impl Fn(usize) -> bool,
    ) -> bool {
        self.start(source);
        while let Some(c) = self.queue.pop_front() {
            if Some(c) == stop {
                return true;
            }
            let d = self.dist[c];
            if d >= max_depth {
                continue;
            }
            for dir in 1..DIRECTIONS {
                if let Some(n) = maps.neighbour(c, dir) {
                    if self.stamp[n] != self.epoch && (n == also || pass(n)) {
                        self.stamp[n] = self.epoch;
                        self.dist[n] = d + 1;
                        self.queue.push_back(n);
                    }
                }
            }
        }
        stop.is_none()
    }
}

/// An inclusive box of coarse cells: rows `r0..=r1`, columns `c0..=c1`.
type Box4 = (usize, usize, usize, usize);

/// The grid belief over the evader's coarse cell, stored as a background value `beta` on
/// every cell the belief's walk allows (`T`, the map's traversable cells) plus explicit
/// masses inside a box `B`: `b = beta T` outside `B`, `b = mass` inside (unnormalised; see the
/// module docs). The symmetric walk keeps `beta T` as it is (every traversable cell gets
/// `beta / 4` from each traversable neighbour and keeps `beta / 4` for each blocked one), so a
/// prediction only moves the deviation `b - beta T`, which is 0 outside `B`: it costs the box
/// grown by one cell, not the grid. Sums over the background use a summed-area table of `T`.
#[derive(Debug, Clone)]
pub struct Belief {
    mass: Vec<f64>,
    scratch: Vec<f64>,
    beta: f64,
    total: f64,
    /// `sum b log2 b` over the cells.
    s: f64,
    bbox: Option<Box4>,
    w: usize,
    h: usize,
    trav: Vec<u8>,
    /// Summed-area table of `trav`, `(h + 1) x (w + 1)`.
    sat: Vec<u32>,
    count: usize,
    /// The lowest traversable cell.
    first: usize,
}

#[inline]
fn xlog2x(x: f64) -> f64 {
    if x > 0.0 {
        x * x.log2()
    } else {
        0.0
    }
}

impl Belief {
    fn new(maps: &Maps) -> Result<Belief> {
        let (h, w) = (maps.crows, maps.ccols);
        let n = h * w;
        let mut trav = filled(n, 0u8, "the belief")?;
        trav.iter_mut()
            .zip(&maps.map_trav)
            .for_each(|(t, &v)| *t = (v != 0) as u8);
        if maps.traversable_count == 0 {
            // A map with no traversable cell: the belief spreads over the ideal's start space.
            for &c in &maps.reachable {
                trav[c as usize] = 1;
            }
        }
        let mut sat = filled((h + 1) * (w + 1), 0u32, "the belief")?;
        for r in 0..h {
            let mut row = 0u32;
            for c in 0..w {
                row += trav[r * w + c] as u32;
                sat[(r + 1) * (w + 1) + c + 1] = sat[r * (w + 1) + c + 1] + row;
            }
        }
        let count = trav.iter().filter(|&&t| t != 0).count();
        let first = trav.iter().position(|&t| t != 0).unwrap_or(0);
        let mut b = Belief {
            mass: filled(n, 0.0, "the belief")?,
            scratch: filled(n, 0.0, "the belief")?,
            beta: 0.0,
            total: 0.0,
            s: 0.0,
            bbox: None,
            w,
            h,
            trav,
            sat,
            count,
            first,
        };
        b.uniform(&[]);
        Ok(b)
    }

    /// Traversable cells in `bx`.
    fn trav_in(&self, bx: Option<Box4>) -> usize {
        let Some((r0, r1, c0, c1)) = bx else { return 0 };
        let w1 = self.w + 1;
        let at = |r: usize, c: usize| self.sat[r * w1 + c] as i64;
        (at(r1 + 1, c1 + 1) - at(r0, c1 + 1) - at(r1 + 1, c0) + at(r0, c0)) as usize
    }

    /// The (unnormalised) mass of cell `c`.
    #[inline]
    fn value(&self, c: usize) -> f64 {
        match self.bbox {
            Some((r0, r1, c0, c1)) => {
                let (r, k) = (c / self.w, c % self.w);
                if (r0..=r1).contains(&r) && (c0..=c1).contains(&k) {
                    self.mass[c]
                } else {
                    self.beta * self.trav[c] as f64
                }
            }
            None => self.beta * self.trav[c] as f64,
        }
    }

    /// Grows the box to hold `want`, giving the new cells their background value.
    fn grow(&mut self, want: Box4) {
        let w = self.w;
        let old = self.bbox;
        let new = match old {
            None => want,
            Some((r0, r1, c0, c1)) => (
                r0.min(want.0),
                r1.max(want.1),
                c0.min(want.2),
                c1.max(want.3),
            ),
        };
        if old == Some(new) {
            return;
        }
        let (beta, trav, mass) = (self.beta, &self.trav, &mut self.mass);
        let mut init = |r: usize, a: usize, b: usize| {
            for i in r * w + a..=r * w + b {
                mass[i] = beta * trav[i] as f64;
            }
        };
        for r in new.0..=new.1 {
            match old {
                Some((r0, r1, c0, c1)) if (r0..=r1).contains(&r) => {
                    if new.2 < c0 {
                        init(r, new.2, c0 - 1);
                    }
                    if new.3 > c1 {
                        init(r, c1 + 1, new.3);
                    }
                }
                _ => init(r, new.2, new.3),
            }
        }
        self.bbox = Some(new);
    }

    /// Uniform over the traversable cells except `except` (over all of them when that
    /// leaves none).
    fn uniform(&mut self, except: &[u32]) {
        self.beta = 1.0;
        self.bbox = None;
        self.total = self.count as f64;
        self.s = 0.0;
        if !except.is_empty() {
            self.zero(except);
            if self.total <= 0.5 {
                self.beta = 1.0;
                self.bbox = None;
                self.total = self.count as f64;
                self.s = 0.0;
            }
        }
        self.renormalise();
    }

    /// Divides by the total; recomputes the entropy sums.
    fn renormalise(&mut self) {
        let w = self.w;
        let outside = (self.count - self.trav_in(self.bbox)) as f64;
        let mut total = self.beta * outside;
        if let Some((r0, r1, c0, c1)) = self.bbox {
            for r in r0..=r1 {
                total += self.mass[r * w + c0..=r * w + c1].iter().sum::<f64>();
            }
        }
        if total <= 0.0 {
            return;
        }
        let inv = 1.0 / total;
        let old_beta = self.beta;
        self.beta *= inv;
        // Cells at the background value (bit for bit: both scaled alike) are counted, not
        // given a logarithm each.
        let mut background = outside;
        let mut s = 0.0;
        if let Some((r0, r1, c0, c1)) = self.bbox {
            for r in r0..=r1 {
                for m in &mut self.mass[r * w + c0..=r * w + c1] {
                    if *m == old_beta {
                        background += 1.0;
                        *m = self.beta;
                    } else {
                        *m *= inv;
                        s += xlog2x(*m);
                    }
                }
            }
        }
        self.total = 1.0;
        self.s = s + background * xlog2x(self.beta);
    }

    /// Entropy [bits].
    pub fn entropy(&self) -> f64 {
        if self.total <= 0.0 {
            return 0.0;
        }
        (self.total.log2() - self.s / self.total).max(0.0)
    }

    fn see(&mut self, c: usize) {
        let w = self.w;
        self.beta = 0.0;
        self.mass[c] = 1.0;
        self.bbox = Some((c / w, c / w, c % w, c % w));
        self.total = 1.0;
        self.s = 0.0;
    }

    /// Sets `cells` to 0, keeping the sums (the belief is left unnormalised).
    fn zero(&mut self, cells: &[u32]) {
        let w = self.w;
        let mut want = (usize::MAX, 0, usize::MAX, 0);
        for &c in cells {
            let (r, k) = (c as usize / w, c as usize % w);
            want = (want.0.min(r), want.1.max(r), want.2.min(k), want.3.max(k));
        }
        if want.0 == usize::MAX {
            return;
        }
        self.grow(want);
        let (mut removed, mut ds) = (0.0, 0.0);
        for &c in cells {
            let m = &mut self.mass[c as usize];
            if *m > 0.0 {
                removed += *m;
                ds += xlog2x(*m);
                *m = 0.0;
            }
        }
        self.total -= removed;
        self.s -= ds;
    }

    fn clear(&mut self, cells: &[u32]) {
        let before = self.total;
        self.zero(cells);
        if self.total <= 1e-12 * before {
            self.uniform(cells);
        }
    }

    fn predict(&mut self, maps: &Maps) {
        let Some(old) = self.bbox else { return };
        let (r0, r1, c0, c1) = old;
        let w = self.w;
        let grown = (
            r0.saturating_sub(1),
            (r1 + 1).min(self.h - 1),
            c0.saturating_sub(1),
            (c1 + 1).min(self.w - 1),
        );
        self.grow(grown);
        let (g0, g1, h0, h1) = grown;
        let beta = self.beta;
        // `scratch` is all 0 between predictions (invariant).
        for r in r0..=r1 {
            for c in c0..=c1 {
                let i = r * w + c;
                let d = self.mass[i] - beta * self.trav[i] as f64;
                if d == 0.0 {
                    continue;
                }
                let q = 0.25 * d;
                for dir in 1..DIRECTIONS {
                    match maps.neighbour(i, dir) {
                        Some(n) if self.trav[n] != 0 => self.scratch[n] += q,
                        _ => self.scratch[i] += q,
                    }
                }
            }
        }
        for r in g0..=g1 {
            for i in r * w + h0..=r * w + h1 {
                self.mass[i] = beta * self.trav[i] as f64 + self.scratch[i];
                self.scratch[i] = 0.0;
            }
        }
        self.renormalise();
    }

    /// The cell of most mass (lowest index among ties).
    fn mode(&self) -> usize {
        let w = self.w;
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        if let Some((r0, r1, c0, c1)) = self.bbox {
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let m = self.mass[r * w + c];
                    if m > best.0 {
                        best = (m, r * w + c);
                    }
                }
            }
        }
        if self.beta > 0.0 && self.beta >= best.0 && self.count > self.trav_in(self.bbox) {
            // The lowest traversable cell outside the box holds the background value.
            let inside = |i: usize| match self.bbox {
                Some((r0, r1, c0, c1)) => {
                    (r0..=r1).contains(&(i / w)) && (c0..=c1).contains(&(i % w))
                }
                None => false,
            };
            if let Some(i) =
                (self.first..self.trav.len()).find(|&i| self.trav[i] != 0 && !inside(i))
            {
                if self.beta > best.0 || i < best.1 {
                    best = (self.beta, i);
                }
            }
        }
        best.1
    }

    /// The normalised belief, one value per coarse cell.
    pub fn probabilities(&self) -> Vec<f32> {
        let inv = if self.total > 0.0 {
            1.0 / self.total
        } else {
            0.0
        };
        (0..self.trav.len())
            .map(|i| (self.value(i) * inv) as f32)
            .collect()
    }

    /// `(P, S)`: the mass of `cells` and its `sum b log2 b`, both of the normalised belief.
    fn mass_of(&self, cells: &[u32]) -> (f64, f64) {
        let inv = 1.0 / self.total;
        let mut p = 0.0;
        let mut s = 0.0;
        for &c in cells {
            let m = self.value(c as usize) * inv;
            p += m;
            s += xlog2x(m);
        }
        (p, s)
    }
}

/// Whether an agent of `rate` coarse cells per time step completes a step at time step `t`.
#[inline]
pub fn moves_at(t: usize, rate: f64) -> bool {
    ((t + 1) as f64 * rate).floor() > (t as f64 * rate).floor()
}

/// One episode's outcome.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The time step of the tag, None when the episode ran out (censored).
    pub tag_step: Option<usize>,
    /// Bumps of the pursuer into the ideal's walls.
    pub bumps: u32,
    /// Belief entropy [bits] after each time step's observation, up to the tag or the end.
    pub entropy: Vec<f32>,
    /// Start cells (coarse flat indices) of the pursuer and the evader.
    pub start: (usize, usize),
    /// Time steps the pursuer saw the evader.
    pub seen_steps: usize,
}

/// A game between a pursuer and an evader on [`Maps`], played episode by episode: `reset` an
/// episode, then `step` it until `done`. The coverage cache is kept across episodes.
#[derive(Debug)]
pub struct Game {
    pub maps: Maps,
    pub params: Params,
    coverage: Coverage,
    pub belief: Belief,
    blocked: Vec<u8>,
    learned: Vec<u32>,
    pbfs: Bfs,
    ebfs: Bfs,
    sbfs: Bfs,
    pub pursuer: usize,
    pub evader: usize,
    pub t: usize,
    pub tagged: bool,
    pub seen: bool,
    pub bumps: u32,
    pub seen_steps: usize,
    pub start: (usize, usize),
    last_seen: Option<usize>,
    goal: Option<usize>,
    plan_for: Option<usize>,
    prng: Stream,
    erng: Stream,
    pub entropy: Vec<f32>,
}

impl Game {
    /// A game on `maps`; call [`Game::reset`] before stepping.
    pub fn new(maps: Maps, params: Params) -> Result<Game> {
        let n = maps.crows * maps.ccols;
        for (name, rate) in [
            ("pursuer", params.pursuer_rate),
            ("evader", params.evader_rate),
        ] {
            if !(rate.is_finite() && (0.0..=1.0).contains(&rate)) {
                return Err(Error::InvalidArgument(format!(
                    "the {name}'s speed times the time step must be within one game cell \
                     (rate in [0, 1]), got {rate}"
                )));
            }
        }
        for (name, v) in [
            ("sensor range", params.sensor_range2),
            ("tag distance", params.tag_distance2),
            ("min separation", params.min_separation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidArgument(format!(
                    "the {name} must be finite and >= 0, got {v}"
                )));
            }
        }
        Ok(Game {
            belief: Belief::new(&maps)?,
            blocked: filled(n, 0u8, "the pursuer's bumps")?,
            learned: Vec::new(),
            pbfs: Bfs::new(n)?,
            ebfs: Bfs::new(n)?,
            sbfs: Bfs::new(n)?,
            coverage: Coverage::default(),
            pursuer: 0,
            evader: 0,
            t: 0,
            tagged: false,
            seen: false,
            bumps: 0,
            seen_steps: 0,
            start: (0, 0),
            last_seen: None,
            goal: None,
            plan_for: None,
            prng: Stream::new(0, 0, 1),
            erng: Stream::new(0, 0, 2),
            entropy: Vec::new(),
            maps,
            params,
        })
    }

    /// Whether the episode is over (tagged, or all its time steps played).
    pub fn done(&self) -> bool {
        self.tagged || self.t >= self.params.steps
    }

    /// Starts episode `episode` of a run seeded `seed`: start cells drawn uniformly from the
    /// ideal's largest component, the evader's at least the min separation from the
    /// pursuer's (rejection, at most 10000 draws); the pursuer observes once (time step 0).
    pub fn reset(&mut self, seed: u64, episode: u64) -> Result<()> {
        let reach = &self.maps.reachable;
        let mut rng = Stream::new(seed, episode, 0);
        let pick = |rng: &mut Stream| reach[(rng.uniform() * reach.len() as f64) as usize];
        let p = pick(&mut rng) as usize;
        let sep2 = self.params.min_separation * self.params.min_separation;
        let mut e = None;
        for _ in 0..10_000 {
            let c = pick(&mut rng) as usize;
            if c != p && self.maps.dist2(p, c) >= sep2 {
                e = Some(c);
                break;
            }
        }
        let e = e.ok_or_else(|| {
            Error::InvalidArgument(format!(
                "no evader start {:.1} fine cells from the pursuer's in 10000 draws: the \
                 min separation is too large for this world",
                self.params.min_separation
            ))
        })?;
        self.start_at(p, e, seed, episode);
        Ok(())
    }

    /// Starts an episode from given start cells (coarse flat indices on the ideal's
    /// traversable cells; `reset` draws them).
    pub fn start_at(&mut self, p: usize, e: usize, seed: u64, episode: u64) {
        for &c in &self.learned {
            self.blocked[c as usize] = 0;
        }
        self.learned.clear();
        self.belief.uniform(&[]);
        self.pursuer = p;
        self.evader = e;
        self.start = (p, e);
        self.t = 0;
        self.tagged = false;
        self.seen = false;
        self.bumps = 0;
        self.seen_steps = 0;
        self.last_seen = None;
        self.goal = None;
        self.plan_for = None;
        self.prng = Stream::new(seed, episode, 1);
        self.erng = Stream::new(seed, episode, 2);
        self.entropy.clear();
        self.observe();
    }

    /// Sense, update the belief, record its entropy, check for a tag.
    fn observe(&mut self) {
        let (p, e) = (self.pursuer, self.evader);
        let d2 = self.maps.dist2(p, e);
        let near = d2 <= self.params.sensor_range2 || d2 <= self.params.tag_distance2;
        let sight = near && self.maps.ideal_sight(p, e);
        self.seen = sight && d2 <= self.params.sensor_range2;
        if self.seen {
            self.seen_steps += 1;
            self.belief.see(e);
            self.last_seen = Some(e);
            self.goal = None;
        } else {
            let cells = self.coverage.get(&self.maps, self.params.sensor_range2, p);
            self.belief.clear(cells);
        }
        self.entropy.push(self.belief.entropy() as f32);
        if sight && d2 <= self.params.tag_distance2 {
            self.tagged = true;
        }
    }

    #[inline]
    fn passable(&self, n: usize) -> bool {
        self.maps.map_trav[n] != 0 && self.blocked[n] == 0
    }

    /// Plays one time step: both choose (the overrides, directions 0..=4, replace the
    /// policies), both move, the belief predicts, the pursuer observes. Returns `done`.
    pub fn step(&mut self, p_dir: Option<usize>, e_dir: Option<usize>) -> bool {
        if self.done() {
            return true;
        }
        let pm = moves_at(self.t, self.params.pursuer_rate);
        let em = moves_at(self.t, self.params.evader_rate);
        let pd = if pm {
            p_dir.unwrap_or_else(|| self.pursuer_policy())
        } else {
            0
        };
        let ed = if em {
            e_dir.unwrap_or_else(|| self.evader_policy())
        } else {
            0
        };
        if pd != 0 {
            match self.maps.neighbour(self.pursuer, pd) {
                Some(n) if self.maps.ideal_trav[n] != 0 => self.pursuer = n,
                other => {
                    self.bumps += 1;
                    if let Some(n) = other {
                        if self.blocked[n] == 0 {
                            self.blocked[n] = 1;
                            self.learned.push(n as u32);
                        }
                    }
                    self.plan_for = None;
                }
            }
        }
        if ed != 0 {
            if let Some(n) = self.maps.neighbour(self.evader, ed) {
                if self.maps.ideal_trav[n] != 0 {
                    self.evader = n;
                }
            }
        }
        if em {
            self.belief.predict(&self.maps);
        }
        self.t += 1;
        self.observe();
        self.done()
    }

    fn random_pursuer_step(&mut self) -> usize {
        let mut dirs = [0usize; 4];
        let mut k = 0;
        for d in 1..DIRECTIONS {
            if let Some(n) = self.maps.neighbour(self.pursuer, d) {
                if self.passable(n) {
                    dirs[k] = d;
                    k += 1;
                }
            }
        }
        if k == 0 {
            return 0;
        }
        dirs[((self.prng.uniform() * k as f64) as usize).min(k - 1)]
    }

    /// The first step of a shortest path to `target` on the pursuer's map, None when its map
    /// has no path there.
    fn step_to(&mut self, target: usize) -> Option<usize> {
        let p = self.pursuer;
        if target == p {
            return Some(0);
        }
        if self.plan_for != Some(target) || self.pbfs.get(p).is_none() {
            let maps = &self.maps;
            let (trav, blocked) = (&maps.map_trav, &self.blocked);
            let ok = self.pbfs.run(maps, target, p, Some(p), u32::MAX, |n| {
                trav[n] != 0 && blocked[n] == 0
            });
            if !ok {
                self.plan_for = None;
                return None;
            }
            self.plan_for = Some(target);
        }
        let d = self.pbfs.get(p)?;
        (1..DIRECTIONS).find(|&dir| {
            self.maps
                .neighbour(p, dir)
                .is_some_and(|n| self.pbfs.get(n) == Some(d - 1) && self.passable(n))
        })
    }

    fn pursuer_policy(&mut self) -> usize {
        match self.params.pursuer {
            Pursuer::Random => self.random_pursuer_step(),
            Pursuer::Greedy | Pursuer::Information => {
                let target = if self.seen {
                    self.evader
                } else if let Some(ls) = self.last_seen.filter(|&c| c != self.pursuer) {
                    if self.params.pursuer == Pursuer::Greedy {
                        ls
                    } else {
                        self.last_seen = None;
                        self.goal_cell()
                    }
                } else {
                    self.last_seen = None;
                    self.goal_cell()
                };
                match self.step_to(target) {
                    Some(d) => d,
                    None => {
                        if Some(target) == self.last_seen {
                            self.last_seen = None;
                        }
                        self.goal = None;
                        self.random_pursuer_step()
                    }
                }
            }
        }
    }

    /// The goal when the evader is out of sight: kept until reached.
    fn goal_cell(&mut self) -> usize {
        if let Some(g) = self.goal.filter(|&g| g != self.pursuer) {
            return g;
        }
        let g = match self.params.pursuer {
            Pursuer::Information => self
                .information_goal()
                .unwrap_or_else(|| self.reachable_mode()),
            _ => self.reachable_mode(),
        };
        self.goal = Some(g);
        g
    }

    /// The belief's mode among the cells the pursuer's map lets it reach, the nearest (in
    /// breadth-first order) among ties; the search stops at the first cell holding the
    /// belief's overall maximum.
    fn reachable_mode(&mut self) -> usize {
        let top = self.belief.value(self.belief.mode());
        let p = self.pursuer;
        let maps = &self.maps;
        let (trav, blocked, belief) = (&maps.map_trav, &self.blocked, &self.belief);
        let mut best = (belief.value(p), p);
        self.sbfs.search(
            maps,
            p,
            |n| trav[n] != 0 && blocked[n] == 0,
            |c| {
                let v = belief.value(c);
                if v > best.0 {
                    best = (v, c);
                }
                best.0 >= top
            },
        );
        best.1
    }

    /// The candidate cell whose view cuts the expected entropy most per step of path: the
    /// information of seeing-or-not from cell x is `-sum_V p log2 p - (1 - P) log2 (1 - P)`
    /// over the cells V covered from x (P their mass), the expected entropy drop when seeing
    /// the evader leaves 0 bits and not seeing it renormalises the rest.
    fn information_goal(&mut self) -> Option<usize> {
        let k = self.maps.k as f64;
        let depth = ((2.0 * self.params.sensor_range2.sqrt() / k).ceil() as u32).max(2);
        let p = self.pursuer;
        {
            let maps = &self.maps;
            let (trav, blocked) = (&maps.map_trav, &self.blocked);
            self.sbfs
                .run(maps, p, p, None, depth, |n| trav[n] != 0 && blocked[n] == 0);
        }
        let stride = (depth as usize / 8).max(1);
        let w = self.maps.ccols;
        let (pi, pj) = ((p / w) as i64, (p % w) as i64);
        let dd = depth as i64;
        let mut best: Option<(f64, usize)> = None;
        for i in (pi - dd).max(0)..=(pi + dd).min(self.maps.crows as i64 - 1) {
            if i as usize % stride != 0 {
                continue;
            }
            for j in (pj - dd).max(0)..=(pj + dd).min(w as i64 - 1) {
                if j as usize % stride != 0 {
                    continue;
                }
                let c = i as usize * w + j as usize;
                let Some(d) = self.sbfs.get(c) else { continue };
                if d == 0 {
                    continue;
                }
                let cells = self.coverage.get(&self.maps, self.params.sensor_range2, c);
                let (mass, s) = self.belief.mass_of(cells);
                let rest = (1.0 - mass).max(0.0);
                let info = -s - xlog2x(rest);
                let score = info / (d as f64 + 1.0);
                if best.map_or(true, |(b, _)| score > b) {
                    best = Some((score, c));
                }
            }
        }
        best.filter(|&(s, _)| s > 1e-9).map(|(_, c)| c)
    }

    fn evader_policy(&mut self) -> usize {
        let random = |rng: &mut Stream| 1 + ((rng.uniform() * 4.0) as usize).min(3);
        match self.params.evader {
            Evader::Static => 0,
            Evader::Random => random(&mut self.erng),
            Evader::Flee => {
                if !self.seen {
                    return random(&mut self.erng);
                }
                let (p, e) = (self.pursuer, self.evader);
                let maps = &self.maps;
                let trav = &maps.ideal_trav;
                if !self
                    .ebfs
                    .run(maps, p, p, Some(e), u32::MAX, |n| trav[n] != 0)
                {
                    return random(&mut self.erng);
                }
                let de = self.ebfs.get(e).unwrap_or(0);
                let mut best = (de, 0);
                for dir in 1..DIRECTIONS {
                    if let Some(n) = maps.neighbour(e, dir) {
                        if trav[n] != 0 {
                            let dn = self.ebfs.get(n).unwrap_or(de + 1);
                            if dn > best.0 {
                                best = (dn, dir);
                            }
                        }
                    }
                }
                best.1
            }
        }
    }

    /// The outcome of the episode so far.
    pub fn outcome(&self) -> Outcome {
        Outcome {
            tag_step: self.tagged.then_some(self.t),
            bumps: self.bumps,
            entropy: self.entropy.clone(),
            start: self.start,
            seen_steps: self.seen_steps,
        }
    }

    /// Plays episodes `first..first + count` of a run seeded `seed` with the built-in
    /// policies.
    pub fn play(&mut self, seed: u64, first: u64, count: u64) -> Result<Vec<Outcome>> {
        let mut out = Vec::with_capacity(count as usize);
        for ep in first..first + count {
            self.reset(seed, ep)?;
            while !self.step(None, None) {}
            out.push(self.outcome());
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Masks from text rows (row 0 first): '#' wall (occluder, not clear), '.' free and clear.
    fn masks(rows: &[&str]) -> (Vec<u8>, Vec<u8>, usize, usize) {
        let (r, c) = (rows.len(), rows[0].len());
        let mut clear = vec![0u8; r * c];
        let mut occ = vec![0u8; r * c];
        for (i, line) in rows.iter().enumerate() {
            for (j, ch) in line.chars().enumerate() {
                clear[i * c + j] = (ch == '.') as u8;
                occ[i * c + j] = (ch == '#') as u8;
            }
        }
        (clear, occ, r, c)
    }

    fn params(pursuer: Pursuer, evader: Evader) -> Params {
        Params {
            steps: 100,
            pursuer_rate: 1.0,
            evader_rate: 1.0,
            sensor_range2: 100.0 * 100.0,
            tag_distance2: 0.0,
            min_separation: 0.0,
            pursuer,
            evader,
        }
    }

    fn game(ideal: &[&str], map: &[&str], p: Params) -> Game {
        let (ic, io, r, c) = masks(ideal);
        let (mc, mo, _, _) = masks(map);
        Game::new(Maps::new(&ic, &mc, &io, &mo, r, c, 1).unwrap(), p).unwrap()
    }

    fn play_from(g: &mut Game, p: (usize, usize), e: (usize, usize)) -> Outcome {
        let w = g.maps.ccols;
        g.start_at(p.0 * w + p.1, e.0 * w + e.1, 7, 0);
        while !g.step(None, None) {}
        g.outcome()
    }

    const OPEN: [&str; 3] = [".........", ".........", "........."];

    #[test]
    fn greedy_tags_a_static_evader_down_a_corridor_in_its_distance() {
        // Pursuer at (1, 0), evader at (1, 8), one cell a step: 8 steps to share its cell.
        let mut g = game(&OPEN, &OPEN, params(Pursuer::Greedy, Evader::Static));
        let o = play_from(&mut g, (1, 0), (1, 8));
        assert_eq!((o.tag_step, o.bumps), (Some(8), 0));
        // Half the speed: steps complete at t = 1, 3, ..., 15, observed at t = 16.
        let mut p = params(Pursuer::Greedy, Evader::Static);
        p.pursuer_rate = 0.5;
        let mut g = game(&OPEN, &OPEN, p);
        assert_eq!(play_from(&mut g, (1, 0), (1, 8)).tag_step, Some(16));
    }

    #[test]
    fn greedy_searches_the_nearest_most_likely_cell_when_out_of_sight() {
        // One row, sensor range 2 cells, a static evader at col 8 and a belief that does not
        // spread (evader rate 0). From col 0 it covers 0..=2, so its goal is col 3 (the nearest
        // cell of the most mass); at 3 it covers up to 5 and goes for 6, where it sees the
        // evader (2 cells off) and chases it: tag on its cell at step 8.
        let row = ["........."];
        let mut p = params(Pursuer::Greedy, Evader::Static);
        p.sensor_range2 = 4.0;
        p.evader_rate = 0.0;
        let mut g = game(&row, &row, p);
        g.start_at(0, 8, 0, 0);
        assert!(!g.seen);
        let mut seen_at = None;
        while !g.step(None, None) {
            if g.seen && seen_at.is_none() {
                seen_at = Some((g.t, g.pursuer));
            }
        }
        assert_eq!(seen_at, Some((6, 6)));
        assert_eq!(g.outcome().tag_step, Some(8));
    }

    #[test]
    fn a_wall_blocks_sight() {
        let walled = ["....#....", "....#....", "....#...."];
        let mut g = game(&walled, &walled, params(Pursuer::Greedy, Evader::Static));
        g.start_at(9, 17, 0, 0);
        assert!(!g.seen);
        let mut g = game(&OPEN, &OPEN, params(Pursuer::Greedy, Evader::Static));
        g.start_at(9, 17, 0, 0);
        assert!(g.seen);
        assert_eq!(g.belief.entropy(), 0.0);
    }

    #[test]
    fn a_phantom_wall_takes_the_long_way_a_missing_wall_bumps() {
        // Phantom: the map walls (0, 4) and (1, 4); its path from (1, 0) to (1, 8) goes round
        // by row 2: 8 + 2 = 10 steps, no bump (the ideal is open).
        let phantom = ["....#....", "....#....", "........."];
        let mut g = game(&OPEN, &phantom, params(Pursuer::Greedy, Evader::Static));
        assert_eq!(play_from(&mut g, (1, 0), (1, 8)).tag_step, Some(10));
        // Missing: the ideal has a wall at (2, 0), off the line of sight from (0, 0) to
        // (4, 4). The map without it sends the pursuer north (direction 1 first among equals):
        // (0,0) -> (1,0), bump into (2,0) at step 2, then 7 steps east and north: tag at 9.
        // With the true map: 8 steps, no bump.
        let ideal = [".....", ".....", "#....", ".....", "....."];
        let open = [".....", ".....", ".....", ".....", "....."];
        let mut g = game(&ideal, &open, params(Pursuer::Greedy, Evader::Static));
        let o = play_from(&mut g, (0, 0), (4, 4));
        assert_eq!((o.tag_step, o.bumps), (Some(9), 1));
        let mut g = game(&ideal, &ideal, params(Pursuer::Greedy, Evader::Static));
        let o = play_from(&mut g, (0, 0), (4, 4));
        assert_eq!((o.tag_step, o.bumps), (Some(8), 0));
    }

    #[test]
    fn the_belief_sums_to_one_and_is_certain_when_seen() {
        let rooms = [
            "...........",
            "....#......",
            "....#......",
            "....#####..",
            "...........",
        ];
        let mut p = params(Pursuer::Random, Evader::Random);
        p.sensor_range2 = 9.0;
        p.evader_rate = 0.5;
        let mut g = game(&rooms, &rooms, p);
        for ep in 0..5 {
            g.reset(3, ep).unwrap();
            loop {
                let sum: f64 = g.belief.probabilities().iter().map(|&x| x as f64).sum();
                assert!((sum - 1.0).abs() < 1e-5, "belief sums to {sum}");
                if g.seen {
                    assert_eq!(g.belief.entropy(), 0.0);
                }
                if g.step(None, None) {
                    break;
                }
            }
        }
    }

    #[test]
    fn the_coarse_rule_takes_the_centre_cell() {
        // 4 x 5 fine, k = 2: coarse 2 x 3, centres at rows 1, 3 and columns 1, 3, 4 (clamped).
        #[rustfmt::skip]
        let clear = [
            0, 0, 0, 0, 0,
            0, 1, 0, 0, 1,
            0, 0, 0, 0, 0,
            0, 0, 0, 1, 0,
        ];
        let (t, r, c) = coarse_traversable(&clear, 4, 5, 2).unwrap();
        assert_eq!((r, c), (2, 3));
        assert_eq!(t, vec![1, 0, 1, 0, 1, 0]);
    }

    #[test]
    fn seeds_reproduce() {
        let mut p = params(Pursuer::Information, Evader::Flee);
        p.sensor_range2 = 4.0;
        p.evader_rate = 0.5;
        let rooms = [".........", "...#.....", "...#..#..", "......#.."];
        let mut a = game(&rooms, &rooms, p.clone());
        let mut b = game(&rooms, &rooms, p);
        let (x, y) = (a.play(11, 0, 20).unwrap(), b.play(11, 0, 20).unwrap());
        for (u, v) in x.iter().zip(&y) {
            assert_eq!(
                (u.tag_step, u.bumps, u.start),
                (v.tag_step, v.bumps, v.start)
            );
            assert_eq!(u.entropy, v.entropy);
        }
    }
}
