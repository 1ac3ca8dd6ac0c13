//! Shortest path lengths over the traversable cells of a grid.
//!
//! Dijkstra's algorithm (E. W. Dijkstra, "A note on two problems in connexion with graphs",
//! Numer. Math. 1 (1959) 269-271) with a binary heap and lazy deletion, on the 8-connected grid
//! graph: a step to an edge neighbour costs one cell, a step to a diagonal neighbour sqrt(2)
//! cells. A diagonal step is allowed only when both edge neighbours it passes between are
//! traversable: the straight segment between the two centres runs through the corner those four
//! cells share, and a robot on it would touch a blocked cell there (the rule of the grid
//! path-finding benchmarks of N. Sturtevant, "Benchmarks for Grid-Based Pathfinding", IEEE Trans.
//! Comput. Intell. AI Games 4(2) (2012) 144-148). It forbids both squeezing between two blocked
//! cells and cutting past the corner of one.
//!
//! Consequence: a diagonal step is only allowed where the two edge steps around it are, so the
//! cells a search reaches are exactly the 4-connected components of its sources
//! (`crate::label::label(traversable, rows, cols, false)`), not the 8-connected ones.

use std::f64::consts::SQRT_2;

use crate::alloc::{filled, push, zeroed};
use crate::error::{Error, Result};

/// The legal steps out of cell `i` as `(neighbour, cost)`, edge steps first, then diagonal ones;
/// `traversable[i]` itself is not checked.
#[inline]
fn steps(
    traversable: &[u8],
    rows: usize,
    cols: usize,
    i: usize,
    edge: f64,
    diagonal: f64,
) -> impl Iterator<Item = (usize, f64)> + '_ {
    let (r, c) = (i / cols, i % cols);
    let up = r + 1 < rows && traversable[i + cols] != 0;
    let down = r > 0 && traversable[i - cols] != 0;
    let right = c + 1 < cols && traversable[i + 1] != 0;
    let left = c > 0 && traversable[i - 1] != 0;
    let w = cols as isize;
    let candidates = [
        (up, w, edge),
        (down, -w, edge),
        (right, 1, edge),
        (left, -1, edge),
        (up && right, w + 1, diagonal),
        (up && left, w - 1, diagonal),
        (down && right, 1 - w, diagonal),
        (down && left, -w - 1, diagonal),
    ];
    candidates
        .into_iter()
        .enumerate()
        .filter(|&(_, (ok, _, _))| ok)
        // The offset only leaves the grid where its guard is false.
        .map(move |(k, (_, offset, cost))| (k, i.wrapping_add_signed(offset), cost))
        .filter(move |&(k, j, _)| k < 4 || traversable[j] != 0)
        .map(|(_, j, cost)| (j, cost))
}

fn check_resolution(resolution_m: f64) -> Result<()> {
    if resolution_m.is_finite() && resolution_m > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidArgument(format!(
            "resolution_m must be finite and > 0, got {resolution_m}"
        )))
    }
}

/// Shortest path length [m] from the nearest of `sources` to every cell, moving between
/// 8-connected cells where `traversable` is non-zero (see the module documentation for the step
/// costs and the diagonal rule).
///
/// `sources` are flat indices `row * cols + col`, all at distance 0; duplicates are allowed.
/// Non-traversable cells and cells no source reaches are `f64::INFINITY`. A distance is the sum
/// of `resolution_m` and `resolution_m * sqrt(2)` step costs added along the path in order, so
/// [`path_to`] can retrace it exactly.
///
/// Errors: `Error::InvalidArgument` when `resolution_m` is not finite and > 0, or a source index
/// is out of the grid or on a non-traversable cell (the message names the index).
///
/// Time O(settled cells log cells) plus the output, memory eight bytes a cell plus the heap (the
/// distances of the cells a search never reaches are never written: see `Distances`).
///
/// # Panics
///
/// When `traversable.len() != rows * cols`.
pub fn grid_distances(
    traversable: &[u8],
    rows: usize,
    cols: usize,
    sources: &[usize],
    resolution_m: f64,
) -> Result<Vec<f64>> {
    search(traversable, rows, cols, sources, resolution_m, None).map(Distances::into_vec)
}

/// [`grid_distances`] at `targets` only (flat indices, in their order): the search stops once
/// every target is settled, so a target's distance is the one the full search gives (a settled
/// distance never changes: every later step adds a positive cost to a distance at least as
/// large).
///
/// Errors: as [`grid_distances`], and when a target index is out of the grid.
///
/// # Panics
///
/// When `traversable.len() != rows * cols`.
pub fn grid_distances_to(
    traversable: &[u8],
    rows: usize,
    cols: usize,
    sources: &[usize],
    targets: &[usize],
    resolution_m: f64,
) -> Result<Vec<f64>> {
    let n = rows * cols;
    if let Some(&t) = targets.iter().find(|&&t| t >= n) {
        return Err(Error::InvalidArgument(format!(
            "target index {t} is out of the {rows} x {cols} grid"
        )));
    }
    let dist = search(
        traversable,
        rows,
        cols,
        sources,
        resolution_m,
        Some(targets),
    )?;
    Ok(targets.iter().map(|&t| dist.get(t)).collect())
}

fn search(
    traversable: &[u8],
    rows: usize,
    cols: usize,
    sources: &[usize],
    resolution_m: f64,
    targets: Option<&[usize]>,
) -> Result<Distances> {
    assert_eq!(
        traversable.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    check_resolution(resolution_m)?;
    let n = rows * cols;
    let mut dist = Distances::new(n, targets.is_some())?;
    let mut queue = Buckets::new(resolution_m);
    for &s in sources {
        if s >= n {
            return Err(Error::InvalidArgument(format!(
                "source index {s} is out of the {rows} x {cols} grid"
            )));
        }
        if traversable[s] == 0 {
            return Err(Error::InvalidArgument(format!(
                "source index {s} (row {}, col {}) is not traversable",
                s / cols,
                s % cols
            )));
        }
        if dist.get(s) != 0.0 {
            dist.set(s, 0.0);
            queue.push(0.0, s)?;
        }
    }
    let (edge, diagonal) = (resolution_m, resolution_m * SQRT_2);
    // With targets: the distinct ones, sorted, and whether each is settled yet.
    let mut wanted: Vec<usize> = targets.map(<[usize]>::to_vec).unwrap_or_default();
    wanted.sort_unstable();
    wanted.dedup();
    let mut settled = vec![false; wanted.len()];
    let mut left = wanted.len();
    if targets.is_some() && left == 0 {
        return Ok(dist);
    }
    // Zeroed, so untouched pages are never written (as the distances).
    let mut done: Vec<bool> = zeroed(n, "the path search's settled cells")?;
    let mut bucket = Vec::new();
    'search: while queue.next_bucket(&mut bucket) {
        for &i in &bucket {
            if done[i] {
                continue; // a stale entry: i was settled from a cheaper one
            }
            done[i] = true;
            if targets.is_some() {
                if let Ok(k) = wanted.binary_search(&i) {
                    if !settled[k] {
                        settled[k] = true;
                        left -= 1;
                        if left == 0 {
                            break 'search;
                        }
                    }
                }
            }
            let d = dist.get(i);
            for (j, cost) in steps(traversable, rows, cols, i, edge, diagonal) {
                let nd = d + cost;
                if nd < dist.get(j) {
                    dist.set(j, nd);
                    queue.push(nd, j)?;
                }
            }
        }
    }
    Ok(dist)
}

/// Dijkstra's priority queue as buckets of distances (Dial's, "Algorithm 360: shortest-path
/// forest with topological ordering", CACM 12(11) (1969) 632-633), each bucket narrower than
/// the cheapest step. A cell settled from bucket `k` reaches its neighbours in bucket `k + 1`
/// or later, never in `k`; so when bucket `k` is taken, no cell in it can get cheaper, every
/// one of them is final, and they may be settled in any order. Each cell's distance is then the
/// least of `d + cost` over its neighbours of smaller distance, the numbers the binary-heap
/// search took its minimum over: the same distances, bit for bit (a test checks it against
/// that search). A step costs at most sqrt(2) bucket widths and a little, so a ring of four
/// buckets holds every pending entry.
struct Buckets {
    ring: [Vec<usize>; 4],
    width: f64,
    current: u64,
    pending: usize,
}

impl Buckets {
    fn new(resolution_m: f64) -> Self {
        Buckets {
            ring: Default::default(),
            // 1/64 below the cheapest step: far more than the rounding of d / width.
            width: resolution_m * (1.0 - 1.0 / 64.0),
            current: 0,
            pending: 0,
        }
    }

    /// Errors: [`Error::TooLarge`] when the bucket cannot grow.
    #[inline]
    fn push(&mut self, d: f64, cell: usize) -> Result<()> {
        let k = (d / self.width) as u64;
        debug_assert!(k >= self.current && k < self.current + 4);
        push(
            &mut self.ring[(k % 4) as usize],
            cell,
            "the path search's queue",
        )?;
        self.pending += 1;
        Ok(())
    }

    /// Moves the entries of the next non-empty bucket into `out` (emptied first); false when
    /// no entry is left.
    fn next_bucket(&mut self, out: &mut Vec<usize>) -> bool {
        out.clear();
        if self.pending == 0 {
            return false;
        }
        // An entry is pending in one of the four buckets from `current` on.
        while self.ring[(self.current % 4) as usize].is_empty() {
            self.current += 1;
        }
        let slot = (self.current % 4) as usize;
        std::mem::swap(out, &mut self.ring[slot]);
        self.pending -= out.len();
        self.current += 1;
        true
    }
}

/// The distance of every cell, as its `f64` bits XOR those of infinity, so that 0 means "not
/// reached". A search to targets takes the zeroed allocation (the allocator maps zero pages it
/// never writes), so it touches only the memory of the part of the grid it settles, instead of
/// writing eight bytes a cell before it starts; a full search, which writes every cell's
/// distance out, fills it at once (touching a zero page first and writing it later would
/// fault on it twice).
struct Distances(Vec<u64>);

const INF_BITS: u64 = 0x7ff0_0000_0000_0000;

impl Distances {
    /// Errors: [`Error::TooLarge`] when the `n` distances cannot be allocated.
    fn new(n: usize, sparse: bool) -> Result<Self> {
        const WHAT: &str = "the path search's distances";
        Ok(Distances(if sparse {
            zeroed(n, WHAT)?
        } else {
            // Written at once (`filled` writes the pages), where `zeroed` would map zero pages.
            filled(n, 0, WHAT)?
        }))
    }

    #[inline]
    fn get(&self, i: usize) -> f64 {
        f64::from_bits(self.0[i] ^ INF_BITS)
    }

    #[inline]
    fn set(&mut self, i: usize, d: f64) {
        self.0[i] = d.to_bits() ^ INF_BITS;
    }

    /// The distances as `f64`, in place.
    fn into_vec(self) -> Vec<f64> {
        self.0
            .into_iter()
            .map(|b| f64::from_bits(b ^ INF_BITS))
            .collect()
    }
}

/// A shortest path from a source to `target`, as flat cell indices from the source to `target`
/// inclusive, retraced on `distances` computed by [`grid_distances`] with the same
/// `traversable`, `rows`, `cols` and `resolution_m`.
///
/// From `target` the descent steps, by a legal step, to a neighbour whose distance plus the
/// step's cost equals the current distance exactly (the search added these very numbers, so the
/// cell it came from always qualifies) and is strictly smaller, until a cell at distance 0;
/// ties go to the first of: up, down, right, left, then the diagonals. `[target]` when it is a
/// source, empty when it is unreachable or not traversable.
///
/// Errors: `Error::InvalidArgument` when `resolution_m` is not finite and > 0, `target` is out of
/// the grid, or the descent finds no predecessor (the distances do not come from this mask and
/// resolution).
///
/// # Panics
///
/// When `traversable.len()` or `distances.len()` differs from `rows * cols`.
pub fn path_to(
    traversable: &[u8],
    distances: &[f64],
    rows: usize,
    cols: usize,
    target: usize,
    resolution_m: f64,
) -> Result<Vec<usize>> {
    assert_eq!(
        traversable.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    assert_eq!(
        distances.len(),
        rows * cols,
        "distances size does not match rows x cols"
    );
    check_resolution(resolution_m)?;
    if target >= rows * cols {
        return Err(Error::InvalidArgument(format!(
            "target index {target} is out of the {rows} x {cols} grid"
        )));
    }
    if !distances[target].is_finite() || traversable[target] == 0 {
        return Ok(Vec::new());
    }
    let (edge, diagonal) = (resolution_m, resolution_m * SQRT_2);
    let mut path = filled(1, target, "the shortest path")?;
    let mut cur = target;
    while distances[cur] != 0.0 {
        let d = distances[cur];
        let prev = steps(traversable, rows, cols, cur, edge, diagonal)
            .find(|&(j, cost)| distances[j] < d && distances[j] + cost == d)
            .map(|(j, _)| j)
            .ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "no predecessor of cell {cur} at distance {d}: the distances do not come \
                     from grid_distances on this mask and resolution"
                ))
            })?;
        push(&mut path, prev, "the shortest path")?;
        cur = prev;
    }
    path.reverse();
    Ok(path)
}

#[cfg(test)]
mod tests {
    use std::cmp::Ordering;
    use std::collections::BinaryHeap;

    /// A heap entry ordered so that `BinaryHeap` (a max-heap) pops the smallest distance first; the
    /// cell index breaks ties so the order is total and the search deterministic.
    struct Entry {
        dist: f64,
        cell: usize,
    }

    impl Ord for Entry {
        fn cmp(&self, other: &Self) -> Ordering {
            other
                .dist
                .total_cmp(&self.dist)
                .then_with(|| other.cell.cmp(&self.cell))
        }
    }

    impl PartialOrd for Entry {
        fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
            Some(self.cmp(other))
        }
    }

    impl PartialEq for Entry {
        fn eq(&self, other: &Self) -> bool {
            self.cmp(other) == Ordering::Equal
        }
    }

    impl Eq for Entry {}

    /// The search as it was before the bucket queue: a binary heap with lazy deletion, all
    /// distances in a `Vec<f64>` set to infinity first.
    fn heap_search(mask: &[u8], rows: usize, cols: usize, src: &[usize], res: f64) -> Vec<f64> {
        let mut dist = vec![f64::INFINITY; rows * cols];
        let mut heap = BinaryHeap::new();
        for &s in src {
            dist[s] = 0.0;
            heap.push(Entry { dist: 0.0, cell: s });
        }
        while let Some(Entry { dist: d, cell: i }) = heap.pop() {
            if d > dist[i] {
                continue;
            }
            for (j, cost) in super::steps(mask, rows, cols, i, res, res * super::SQRT_2) {
                if d + cost < dist[j] {
                    dist[j] = d + cost;
                    heap.push(Entry {
                        dist: d + cost,
                        cell: j,
                    });
                }
            }
        }
        dist
    }

    #[test]
    fn buckets_give_the_binary_heap_distances_bit_for_bit() {
        let mut state = 99u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            state >> 33
        };
        for (trial, &res) in [1.0, 0.05, 0.0247, 0.1, 3.7, 1e-4, 1e4].iter().enumerate() {
            let (rows, cols) = (17 + trial * 13, 29 + trial * 7);
            let density = 5 + (trial as u64 % 4);
            let mask: Vec<u8> = (0..rows * cols)
                .map(|_| (next() % 10 < density) as u8)
                .collect();
            let free: Vec<usize> = (0..rows * cols).filter(|&i| mask[i] != 0).collect();
            for k in 0..4 {
                let src: Vec<usize> = (0..=k)
                    .map(|j| free[(j * 97 + k * 31) % free.len()])
                    .collect();
                let want = heap_search(&mask, rows, cols, &src, res);
                let got = super::grid_distances(&mask, rows, cols, &src, res).unwrap();
                let same = want
                    .iter()
                    .zip(&got)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "resolution {res}, sources {src:?}");
            }
        }
    }
    #[test]
    fn distances_to_targets_equal_the_full_search() {
        let (rows, cols) = (23, 31);
        let mut state = 12345u64;
        let mask: Vec<u8> = (0..rows * cols)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 33) % 10 < 7) as u8
            })
            .collect();
        let free: Vec<usize> = (0..rows * cols).filter(|&i| mask[i] != 0).collect();
        for k in 0..6 {
            let src = [free[k * 37 % free.len()]];
            let full = super::grid_distances(&mask, rows, cols, &src, 0.05).unwrap();
            let targets: Vec<usize> = (0..9).map(|j| (k * 101 + j * 67) % (rows * cols)).collect();
            let near = super::grid_distances_to(&mask, rows, cols, &src, &targets, 0.05).unwrap();
            let want: Vec<f64> = targets.iter().map(|&t| full[t]).collect();
            assert_eq!(near, want);
        }
        assert!(
            super::grid_distances_to(&mask, rows, cols, &[free[0]], &[rows * cols], 1.0).is_err()
        );
        assert_eq!(
            super::grid_distances_to(&mask, rows, cols, &[free[0]], &[], 1.0).unwrap(),
            Vec::<f64>::new()
        );
    }

    use super::*;
    use crate::label::label;

    const RES: f64 = 0.5;

    fn close(a: f64, b: f64) -> bool {
        (a.is_infinite() && b.is_infinite() && a == b) || (a - b).abs() <= 1e-9 * (1.0 + b.abs())
    }

    /// Bellman-Ford: relax every legal step of every cell until nothing changes.
    fn bellman_ford(t: &[u8], rows: usize, cols: usize, sources: &[usize], res: f64) -> Vec<f64> {
        let mut dist = vec![f64::INFINITY; rows * cols];
        for &s in sources {
            dist[s] = 0.0;
        }
        let mut changed = true;
        while changed {
            changed = false;
            for i in 0..rows * cols {
                if t[i] == 0 || dist[i].is_infinite() {
                    continue;
                }
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                let open = |rr: i64, cc: i64| {
                    rr >= 0
                        && cc >= 0
                        && rr < rows as i64
                        && cc < cols as i64
                        && t[rr as usize * cols + cc as usize] != 0
                };
                for dr in -1i64..=1 {
                    for dc in -1i64..=1 {
                        if (dr, dc) == (0, 0) || !open(r + dr, c + dc) {
                            continue;
                        }
                        let diagonal = dr != 0 && dc != 0;
                        if diagonal && !(open(r + dr, c) && open(r, c + dc)) {
                            continue;
                        }
                        let j = (r + dr) as usize * cols + (c + dc) as usize;
                        let nd = dist[i] + if diagonal { res * SQRT_2 } else { res };
                        if nd < dist[j] - 1e-12 {
                            dist[j] = nd;
                            changed = true;
                        }
                    }
                }
            }
        }
        dist
    }

    /// Checks that `path` runs from a source to `target` by legal steps whose costs add up to
    /// the target's distance.
    fn check_path(t: &[u8], d: &[f64], cols: usize, target: usize, path: &[usize]) {
        assert_eq!(d[path[0]], 0.0);
        assert_eq!(*path.last().unwrap(), target);
        let mut length = 0.0;
        for w in path.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (ar, ac, br, bc) = (a / cols, a % cols, b / cols, b % cols);
            assert!(ar.abs_diff(br) <= 1 && ac.abs_diff(bc) <= 1 && a != b);
            assert!(t[a] != 0 && t[b] != 0);
            if ar != br && ac != bc {
                assert!(
                    t[ar * cols + bc] != 0 && t[br * cols + ac] != 0,
                    "corner cut"
                );
                length += RES * SQRT_2;
            } else {
                length += RES;
            }
            assert!(d[a] < d[b]);
        }
        assert!(close(length, d[target]), "{length} vs {}", d[target]);
    }

    #[test]
    fn empty_three_by_three_by_hand() {
        // From corner [0, 0]: edge cells 1 or 2 steps along, the centre one diagonal, [1, 2] and
        // [2, 1] one diagonal plus one edge step, the far corner [2, 2] two diagonals.
        let d = grid_distances(&[1; 9], 3, 3, &[0], RES).unwrap();
        let s = SQRT_2;
        #[rustfmt::skip]
        let want = [0.0, 1.0, 2.0,
                    1.0, s, 1.0 + s,
                    2.0, 1.0 + s, 2.0 * s];
        for (got, w) in d.iter().zip(want) {
            assert!(close(*got, w * RES), "{got} vs {}", w * RES);
        }
        assert!(close(d[8], 2.0 * SQRT_2 * RES));
    }

    #[test]
    fn wall_with_a_gap() {
        // Row 0 at the bottom. A wall in column 2, rows 0..=3, open at [4, 2]:
        //   row 4: . . . . .
        //   row 3: . . # . .
        //   row 2: . . # . .
        //   row 1: . . # . .
        //   row 0: S . # . T
        // S = [0, 0] to T = [0, 4] goes round through the gap. The diagonal [3, 1] -> [4, 2]
        // would pass the corner of the wall cell [3, 2], so the gap is entered from [4, 1]:
        // S -> [4, 1] is one diagonal and three edge steps (3 + sqrt 2), then [4, 1] -> [4, 2]
        // -> [4, 3] two edge steps, and [4, 3] -> T again 3 + sqrt 2: 8 + 2 sqrt 2 cells
        // (corner cutting would give 4 + 4 sqrt 2).
        #[rustfmt::skip]
        let t = [1, 1, 0, 1, 1,
                 1, 1, 0, 1, 1,
                 1, 1, 0, 1, 1,
                 1, 1, 0, 1, 1,
                 1, 1, 1, 1, 1];
        let d = grid_distances(&t, 5, 5, &[0], RES).unwrap();
        assert!(close(d[4], (8.0 + 2.0 * SQRT_2) * RES), "{}", d[4]);
        assert!(close(d[22], (4.0 + SQRT_2) * RES));
        assert!(d[2].is_infinite() && d[17].is_infinite());
        let path = path_to(&t, &d, 5, 5, 4, RES).unwrap();
        check_path(&t, &d, 5, 4, &path);
        assert!(path.contains(&21) && path.contains(&22) && path.contains(&23));
    }

    #[test]
    fn no_corner_cutting() {
        // 2 x 2, [0, 1] blocked: the diagonal [0, 0] -> [1, 1] would pass its corner, so the
        // path goes [0, 0] -> [1, 0] -> [1, 1], 2 cells.
        let d = grid_distances(&[1, 0, 1, 1], 2, 2, &[0], RES).unwrap();
        assert!(close(d[3], 2.0 * RES));
        assert!(d[1].is_infinite());
        // Both side cells blocked: [1, 1] is unreachable although 8-adjacent to the source.
        let d = grid_distances(&[1, 0, 0, 1], 2, 2, &[0], RES).unwrap();
        assert!(d[3].is_infinite());
        // All open: the diagonal is taken.
        let d = grid_distances(&[1; 4], 2, 2, &[0], RES).unwrap();
        assert!(close(d[3], SQRT_2 * RES));
    }

    #[test]
    fn unreachable_room_and_multiple_sources() {
        // A closed 3 x 3 box of walls around [2, 2] on a 5 x 5 grid, source outside at [0, 0].
        let mut t = vec![1u8; 25];
        for i in [6, 7, 8, 11, 13, 16, 17, 18] {
            t[i] = 0;
        }
        let d = grid_distances(&t, 5, 5, &[0], RES).unwrap();
        assert!(d[12].is_infinite());
        assert!(path_to(&t, &d, 5, 5, 12, RES).unwrap().is_empty());
        assert!(d[24].is_finite());
        // A corridor of 7 cells with a source at each end: the nearer one counts.
        let d = grid_distances(&[1; 7], 1, 7, &[0, 6, 6], 1.0).unwrap();
        assert_eq!(d, [0.0, 1.0, 2.0, 3.0, 2.0, 1.0, 0.0]);
        assert_eq!(path_to(&[1; 7], &d, 1, 7, 4, 1.0).unwrap(), [6, 5, 4]);
        assert_eq!(path_to(&[1; 7], &d, 1, 7, 0, 1.0).unwrap(), [0]);
        // No source: everything unreachable.
        let d = grid_distances(&[1; 4], 2, 2, &[], RES).unwrap();
        assert!(d.iter().all(|x| x.is_infinite()));
    }

    #[test]
    fn bad_arguments_are_errors() {
        let t = [1, 0, 1, 1];
        let e = grid_distances(&t, 2, 2, &[1], RES).unwrap_err();
        assert!(
            matches!(&e, Error::InvalidArgument(m) if m.contains("index 1 ")),
            "{e}"
        );
        let e = grid_distances(&t, 2, 2, &[0, 4], RES).unwrap_err();
        assert!(
            matches!(&e, Error::InvalidArgument(m) if m.contains("index 4 ")),
            "{e}"
        );
        assert!(grid_distances(&t, 2, 2, &[0], 0.0).is_err());
        assert!(grid_distances(&t, 2, 2, &[0], f64::NAN).is_err());
        let d = grid_distances(&t, 2, 2, &[0], RES).unwrap();
        assert!(path_to(&t, &d, 2, 2, 4, RES).is_err());
        // Distances from another resolution have no consistent predecessor.
        assert!(path_to(&t, &d, 2, 2, 3, 2.0 * RES).is_err());
    }

    #[test]
    fn matches_bellman_ford_on_pseudo_random_grids() {
        // A small linear congruential generator keeps the test free of dependencies.
        let mut state = 777u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            state >> 33
        };
        for trial in 0..300 {
            let rows = 1 + trial % 11;
            let cols = 1 + (trial * 3) % 13;
            let blocked = [0u64, 15, 30, 45][trial % 4];
            let t: Vec<u8> = (0..rows * cols)
                .map(|_| (next() % 100 >= blocked) as u8)
                .collect();
            let open: Vec<usize> = (0..rows * cols).filter(|&i| t[i] != 0).collect();
            if open.is_empty() {
                continue;
            }
            let k = 1 + (next() % 3) as usize;
            let sources: Vec<usize> = (0..k)
                .map(|_| open[(next() % open.len() as u64) as usize])
                .collect();
            let before = t.clone();
            let d = grid_distances(&t, rows, cols, &sources, RES).unwrap();
            assert_eq!(t, before, "input modified");
            let want = bellman_ford(&t, rows, cols, &sources, RES);
            for i in 0..rows * cols {
                assert!(
                    close(d[i], want[i]),
                    "trial {trial} cell {i}: {} vs {}",
                    d[i],
                    want[i]
                );
            }
            // Reachable cells are the 4-connected components of the sources.
            let (labels, _) = label(&t, rows, cols, false).unwrap();
            for i in 0..rows * cols {
                let reached = sources.iter().any(|&s| labels[s] == labels[i]) && t[i] != 0;
                assert_eq!(d[i].is_finite(), reached, "trial {trial} cell {i}");
            }
            for target in 0..rows * cols {
                let path = path_to(&t, &d, rows, cols, target, RES).unwrap();
                if d[target].is_finite() {
                    check_path(&t, &d, cols, target, &path);
                } else {
                    assert!(path.is_empty());
                }
            }
        }
    }
}
