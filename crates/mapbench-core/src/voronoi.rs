//! Generalised Voronoi diagram of a grid's traversable space, as a pixel skeleton and a graph.
//!
//! The skeleton is computed in three steps, each linear or near-linear in the number of cells:
//!
//! 1. The exact Euclidean feature transform of the obstacles (every non-free cell), from
//!    [`crate::edt`]: each cell's clearance and a nearest obstacle cell.
//! 2. Anchors, the cells where the nearest obstacle point jumps: for 4-neighbours `p`, `q` with
//!    nearest obstacles `fp`, `fq`, the bisector of `fp` and `fq` passes between them; the one of
//!    the two closer to that bisector is marked, as in the integer medial axis of W. H.
//!    Hesselink and J. B. T. M. Roerdink, "Euclidean Skeletons of Digital Image and Volume Data
//!    in Linear Time by the Integer Medial Axis Transform", IEEE TPAMI 30(12) (2008) 2204-2217.
//!    A pair counts only when `|fp - fq|` exceeds both `sqrt(2)` cells and the clearance `d` of
//!    the pair, i.e. when the two obstacle points subtend more than 60 degrees: a cell with two
//!    nearest obstacle points in the sense of the GVD. The second condition keeps the staircase
//!    of a digitised oblique wall, whose nearest cell jumps by a few cells, from seeding branches
//!    in the middle of a room; it also drops the GVD's branches into corners of more than 120
//!    degrees.
//! 3. Distance-ordered homotopic thinning (C. Pudney, "Distance-Ordered Homotopic Thinning: A
//!    Skeletonization Algorithm for 3D Digital Images", CVIU 72(3) (1998) 404-413) of the
//!    traversable cells: cells are peeled in order of increasing clearance while they are simple
//!    (removing them changes neither the 8-connected foreground nor the 4-connected background)
//!    and are not anchors. The skeleton therefore has exactly the topology of the traversable
//!    space (one connected skeleton per component, one loop per hole), lies on its ridge of
//!    clearance, and reaches into every corridor and corner that holds anchors.
//!
//! The graph turns the skeleton into nodes (clusters of skeleton cells with other than two
//! skeleton neighbours: junctions and dead ends) and edges (the chains of cells between them),
//! then prunes spurs shorter than a given length.

use crate::alloc::{filled, push, zeroed};
use crate::edt::{column_pass, RowPass, RowStore};
use crate::error::{Error, Result};

/// Offsets of the 8 neighbours, clockwise from north: N, NE, E, SE, S, SW, W, NW as (drow, dcol).
const N8: [(i64, i64); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// For each of the 256 configurations of the 8 neighbours (bit i set = neighbour `N8[i]` is
/// foreground), whether the centre is a simple point for (8, 4) connectivity.
fn simple_table() -> [bool; 256] {
    let mut table = [false; 256];
    let adjacent8 = |a: usize, b: usize| {
        let (ra, ca) = N8[a];
        let (rb, cb) = N8[b];
        (ra - rb).abs() <= 1 && (ca - cb).abs() <= 1
    };
    let adjacent4 = |a: usize, b: usize| {
        let (ra, ca) = N8[a];
        let (rb, cb) = N8[b];
        (ra - rb).abs() + (ca - cb).abs() == 1
    };
    for (config, entry) in table.iter_mut().enumerate() {
        let fg: Vec<usize> = (0..8).filter(|&i| config >> i & 1 == 1).collect();
        let bg: Vec<usize> = (0..8).filter(|&i| config >> i & 1 == 0).collect();
        let components = |set: &[usize], adj: &dyn Fn(usize, usize) -> bool, need_edge: bool| {
            let mut seen = [false; 8];
            let mut count = 0;
            for &start in set {
                if seen[start] {
                    continue;
                }
                let mut stack = vec![start];
                seen[start] = true;
                let mut touches = false;
                while let Some(a) = stack.pop() {
                    // Edge neighbours (N, E, S, W) are the even indices.
                    touches |= a % 2 == 0;
                    for &b in set {
                        if !seen[b] && adj(a, b) {
                            seen[b] = true;
                            stack.push(b);
                        }
                    }
                }
                if touches || !need_edge {
                    count += 1;
                }
            }
            count
        };
        *entry = components(&fg, &adjacent8, false) == 1 && components(&bg, &adjacent4, true) == 1;
    }
    table
}

/// Bits of the per-cell state of the thinning: foreground, anchor, queued (one byte a cell for
/// the three).
const FG: u8 = 1;
const ANCHOR: u8 = 2;
const QUEUED: u8 = 4;

/// The foreground (bit `FG`) configuration of the 8 neighbours of `(r, c)`.
#[inline]
fn neighbour_config(mask: &[u8], rows: usize, cols: usize, r: usize, c: usize) -> usize {
    let mut config = 0usize;
    for (i, &(dr, dc)) in N8.iter().enumerate() {
        let (rr, cc) = (r as i64 + dr, c as i64 + dc);
        if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
            config |= ((mask[rr as usize * cols + cc as usize] & FG) as usize) << i;
        }
    }
    config
}

/// Marks the anchors of row `r`: of each pair of foreground neighbours `p` (in row `r`) and `q`
/// (right of it, or below it in row `r + 1`, whose nearest obstacles are `below`) whose nearest
/// obstacles are far apart, the one on the far side of their bisector.
#[allow(clippy::too_many_arguments)]
fn mark_anchors(
    free: &[u8],
    sq: &SquaredClearance,
    min_sq: f64,
    cols: usize,
    r: usize,
    here: &[i64],
    below: Option<&[i64]>,
    state: &mut [u8],
) {
    let fg = |i: usize| free[i] != 0 && sq.get(i) >= min_sq;
    let coords = |i: i64| (i / cols as i64, i % cols as i64);
    for c in 0..cols {
        let p = r * cols + c;
        let np = here[c];
        if !fg(p) || np < 0 {
            continue;
        }
        let right = (c + 1 < cols).then(|| (p + 1, here[c + 1]));
        let down = below.map(|b| (p + cols, b[c]));
        for (q, nq) in [right, down].into_iter().flatten() {
            if !fg(q) || nq == np || nq < 0 {
                continue;
            }
            let (fpr, fpc) = coords(np);
            let (fqr, fqc) = coords(nq);
            let (dr, dc) = (fpr - fqr, fpc - fqc);
            let chord_sq = (dr * dr + dc * dc) as f64;
            if chord_sq <= 2.0 || chord_sq <= sq.get(p).min(sq.get(q)) {
                continue;
            }
            let (pr, pc) = coords(p as i64);
            let (qr, qc) = coords(q as i64);
            let crit = (pr + qr - fpr - fqr) * dr + (pc + qc - fpc - fqc) * dc;
            if crit > 0 {
                state[q] |= ANCHOR;
            } else {
                state[p] |= ANCHOR;
            }
        }
    }
}

/// Squared clearances [cells²], whole numbers, one per cell: 4 bytes a cell when every finite
/// one fits a `u32` (grids whose diagonal is under 65536 cells), else 8.
pub enum SquaredClearance {
    /// `u32::MAX` for infinity.
    Small(Vec<u32>),
    /// As `f64`.
    Large(Vec<f64>),
}

impl SquaredClearance {
    /// The squared clearance of cell `i` (`INFINITY` when the grid has no non-free cell).
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match self {
            SquaredClearance::Small(v) => {
                if v[i] == u32::MAX {
                    f64::INFINITY
                } else {
                    f64::from(v[i])
                }
            }
            SquaredClearance::Large(v) => v[i],
        }
    }
}

/// The Voronoi skeleton and the clearance it was computed from.
pub struct Skeleton {
    /// 1 on skeleton cells, row-major.
    pub mask: Vec<u8>,
    /// Squared clearance [cells²] of every cell: the distance to the nearest non-free cell.
    pub clearance_sq: SquaredClearance,
}

/// The Voronoi skeleton of the traversable space: free cells (`free != 0`) whose clearance, the
/// distance to the nearest non-free cell, is at least `min_clearance_cells`.
///
/// # Errors
/// [`Error::TooLarge`] when the clearance (4 or 8 bytes a cell), the state (1) or the thinning's
/// queue cannot be allocated.
pub fn skeleton(
    free: &[u8],
    rows: usize,
    cols: usize,
    min_clearance_cells: f64,
) -> Result<Skeleton> {
    let n = rows * cols;
    assert_eq!(free.len(), n, "mask size does not match rows x cols");
    // The squared clearance, with the anchors found row by row as the distance transform's
    // second pass completes each row: the anchor test of row r needs the nearest obstacles of
    // rows r and r + 1 only, so two rows of them are kept instead of a full-size array. The
    // column pass keeps its rows in the clearance buffer, which each row of the second pass
    // reads (through a copy of the row) before overwriting it.
    let diag_sq = (rows.saturating_sub(1) as u128).pow(2) + (cols.saturating_sub(1) as u128).pow(2);
    let mut sq = if diag_sq < u32::MAX as u128 {
        let mut v = filled(n, u32::MAX, "the Voronoi skeleton's clearance")?;
        column_pass(free, rows, cols, |f| f == 0, v.as_mut_slice());
        SquaredClearance::Small(v)
    } else {
        let mut v = filled(n, f64::INFINITY, "the Voronoi skeleton's clearance")?;
        column_pass(free, rows, cols, |f| f == 0, v.as_mut_slice());
        SquaredClearance::Large(v)
    };
    let min_sq = min_clearance_cells * min_clearance_cells;
    let mut state = zeroed(n, "the Voronoi skeleton's state")?;
    let mut pass = RowPass::new(cols);
    let mut line_u32 = vec![u32::MAX; cols];
    let mut line = vec![f64::INFINITY; cols];
    let mut prev = vec![-1i64; cols];
    let mut cur = vec![-1i64; cols];
    for r in 0..rows {
        let span = r * cols..(r + 1) * cols;
        match &mut sq {
            SquaredClearance::Small(v) => {
                let out = &mut v[span];
                line_u32.copy_from_slice(out);
                pass.run(
                    r,
                    |c| RowStore::get(line_u32.as_slice(), c),
                    &mut line,
                    Some(&mut cur),
                );
                for (o, &d) in out.iter_mut().zip(&line) {
                    // Finite values are whole numbers below diag_sq < u32::MAX.
                    *o = if d.is_finite() { d as u32 } else { u32::MAX };
                }
            }
            SquaredClearance::Large(v) => {
                let out = &mut v[span];
                line.copy_from_slice(out);
                pass.run(
                    r,
                    |c| RowStore::get(line.as_slice(), c),
                    out,
                    Some(&mut cur),
                );
            }
        }
        if r > 0 {
            mark_anchors(
                free,
                &sq,
                min_sq,
                cols,
                r - 1,
                &prev,
                Some(&cur),
                &mut state,
            );
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    if rows > 0 {
        mark_anchors(free, &sq, min_sq, cols, rows - 1, &prev, None, &mut state);
    }
    for (i, s) in state.iter_mut().enumerate() {
        if free[i] != 0 && sq.get(i) >= min_sq {
            *s |= FG;
        }
    }

    // Distance-ordered homotopic thinning with a bucket queue over the squared clearance (whole
    // numbers of cells², so the order is exact); cells within a bucket go in the order they were
    // queued, which keeps the result deterministic. A cell re-queued below the current level
    // (a neighbour of a removed cell that was not simple before) is taken at the current level,
    // as in Pudney's algorithm. Very open maps (clearance over 1024 cells) share buckets
    // between neighbouring clearances, so the bucket table stays small.
    let simple = simple_table();
    let max_sq = (0..n)
        .filter(|&i| state[i] & FG != 0 && sq.get(i).is_finite())
        .map(|i| sq.get(i) as u64)
        .max()
        .unwrap_or(0);
    const MAX_BUCKETS: u64 = 1 << 20;
    let levels = (max_sq + 2).min(MAX_BUCKETS) as usize;
    let key = |i: usize| -> usize {
        let k = if sq.get(i).is_finite() {
            sq.get(i) as u64
        } else {
            max_sq + 1
        };
        if max_sq + 2 <= MAX_BUCKETS {
            k as usize
        } else {
            (k as u128 * (MAX_BUCKETS - 1) as u128 / (max_sq + 1) as u128) as usize
        }
    };
    const QUEUE: &str = "the Voronoi skeleton's thinning queue";
    let mut buckets: Vec<Vec<u32>> = filled(levels, Vec::new(), QUEUE)?;
    for r in 0..rows {
        for c in 0..cols {
            let p = r * cols + c;
            if state[p] & (FG | ANCHOR) == FG && neighbour_config(&state, rows, cols, r, c) != 255 {
                state[p] |= QUEUED;
                push(&mut buckets[key(p)], p as u32, QUEUE)?;
            }
        }
    }
    for level in 0..levels {
        let mut i = 0;
        while i < buckets[level].len() {
            let p = buckets[level][i] as usize;
            i += 1;
            state[p] &= !QUEUED;
            let (r, c) = (p / cols, p % cols);
            if state[p] & FG == 0 || !simple[neighbour_config(&state, rows, cols, r, c)] {
                continue;
            }
            state[p] &= !FG;
            for &(dr, dc) in &N8 {
                let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                if rr < 0 || cc < 0 || rr as usize >= rows || cc as usize >= cols {
                    continue;
                }
                let q = rr as usize * cols + cc as usize;
                if state[q] & (FG | ANCHOR | QUEUED) == FG {
                    state[q] |= QUEUED;
                    push(&mut buckets[key(q).max(level)], q as u32, QUEUE)?;
                }
            }
        }
        buckets[level] = Vec::new();
    }
    for s in state.iter_mut() {
        *s &= FG;
    }
    Ok(Skeleton {
        mask: state,
        clearance_sq: sq,
    })
}

/// What a graph node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// One skeleton neighbour: the end of a branch.
    DeadEnd = 0,
    /// Three or more branches meet.
    Junction = 1,
    /// A node placed on a cycle that has no junction, so that the cycle is represented.
    Loop = 2,
    /// A skeleton of a single cluster with no branches (a round room).
    Isolated = 3,
}

/// A node of the Voronoi graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Flat index of the node's cell (its cluster's cell of largest clearance).
    pub cell: usize,
    /// What the node is, after pruning.
    pub kind: NodeKind,
}

/// An edge of the Voronoi graph: the chain of skeleton cells between two nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// Index of the first node.
    pub a: usize,
    /// Index of the second node (may equal `a` for a loop).
    pub b: usize,
    /// Flat indices of the cells from node `a`'s cell to node `b`'s cell.
    pub cells: Vec<usize>,
    /// Length of the polyline [cells]: 1 per edge step, sqrt(2) per diagonal step.
    pub length_cells: f64,
    /// Smallest clearance along the edge [cells].
    pub min_clearance_cells: f64,
    /// For an edge from a node to itself, the length of the closed chain of skeleton cells it
    /// runs along [cells] (without the steps inside the node's cluster to its cell); for other
    /// edges equal to `length_cells`.
    pub loop_length_cells: f64,
}

/// A Voronoi graph: nodes and edges.
#[derive(Debug, Clone, Default)]
pub struct Graph {
    /// The nodes.
    pub nodes: Vec<Node>,
    /// The edges.
    pub edges: Vec<Edge>,
}

fn step_length(a: usize, b: usize, cols: usize) -> f64 {
    let (ar, ac) = ((a / cols) as i64, (a % cols) as i64);
    let (br, bc) = ((b / cols) as i64, (b % cols) as i64);
    let d = (ar - br).abs() + (ac - bc).abs();
    match d {
        0 => 0.0,
        1 => 1.0,
        2 if (ar - br).abs() == 1 => std::f64::consts::SQRT_2,
        _ => (((ar - br).pow(2) + (ac - bc).pow(2)) as f64).sqrt(),
    }
}

fn polyline_length(cells: &[usize], cols: usize) -> f64 {
    cells
        .windows(2)
        .map(|w| step_length(w[0], w[1], cols))
        .sum()
}

const NONE: u32 = u32::MAX;

/// The node cluster of each cell that is in one (few cells are: a map, not a full-size array).
#[derive(Default)]
struct Clusters(std::collections::HashMap<usize, u32>);

impl Clusters {
    /// The cluster of cell `p`, `NONE` when it is in none.
    #[inline]
    fn get(&self, p: usize) -> u32 {
        self.0.get(&p).copied().unwrap_or(NONE)
    }

    /// Errors: [`Error::TooLarge`] when the map cannot grow.
    fn set(&mut self, p: usize, id: usize) -> Result<()> {
        if self.0.len() == self.0.capacity() {
            // HashMap::try_reserve(1) at full capacity grows geometrically, as insert would.
            self.0.try_reserve(1).map_err(|_| {
                Error::TooLarge(format!(
                    "the Voronoi graph's node clusters cannot grow beyond {} cells",
                    self.0.len()
                ))
            })?;
        }
        self.0.insert(p, id as u32);
        Ok(())
    }
}

struct Walker<'a> {
    mask: &'a [u8],
    rows: usize,
    cols: usize,
    clearance_sq: &'a SquaredClearance,
}

impl Walker<'_> {
    fn neighbours(&self, p: usize) -> impl Iterator<Item = usize> + '_ {
        let (r, c) = ((p / self.cols) as i64, (p % self.cols) as i64);
        N8.iter().filter_map(move |&(dr, dc)| {
            let (rr, cc) = (r + dr, c + dc);
            if rr < 0 || cc < 0 || rr as usize >= self.rows || cc as usize >= self.cols {
                return None;
            }
            let q = rr as usize * self.cols + cc as usize;
            (self.mask[q] != 0).then_some(q)
        })
    }

    /// Walks the chain that leaves node `start_node`'s cluster cell `from` through `first`,
    /// until it enters a cluster.
    fn trace(
        &self,
        start_node: usize,
        first: usize,
        from: usize,
        cluster: &Clusters,
        nodes: &[Node],
        visited: &mut [bool],
    ) -> Result<Edge> {
        const CELLS: &str = "a Voronoi graph edge's cells";
        let mut cells = filled(2, nodes[start_node].cell, CELLS)?;
        cells[1] = from;
        let (mut prev, mut cur) = (from, first);
        let end_node;
        loop {
            push(&mut cells, cur, CELLS)?;
            if cluster.get(cur) != NONE {
                end_node = cluster.get(cur) as usize;
                break;
            }
            visited[cur] = true;
            // A chain cell has exactly two skeleton neighbours: the next one is the one that is
            // neither `prev` nor walked already (nor the start cell).
            match self
                .neighbours(cur)
                .find(|&q| q != prev && q != from && !visited[q])
            {
                Some(q) => {
                    prev = cur;
                    cur = q;
                }
                None => {
                    // The chain ends next to a node cell (possibly the one it started from).
                    match self
                        .neighbours(cur)
                        .find(|&q| cluster.get(q) != NONE && q != prev)
                    {
                        Some(q) => {
                            push(&mut cells, q, CELLS)?;
                            end_node = cluster.get(q) as usize;
                        }
                        None => end_node = start_node,
                    }
                    break;
                }
            }
        }
        // The closed chain from `from` to the last cell walked (a cell of the end cluster) and
        // back in one step, when the edge returns to its own node.
        let loop_length_cells = if end_node == start_node {
            let chain = &cells[1..];
            polyline_length(chain, self.cols)
                + step_length(*chain.last().unwrap(), chain[0], self.cols)
        } else {
            0.0
        };
        push(&mut cells, nodes[end_node].cell, CELLS)?;
        cells.dedup();
        let min_sq = cells
            .iter()
            .map(|&i| self.clearance_sq.get(i))
            .fold(f64::INFINITY, f64::min);
        let length_cells = polyline_length(&cells, self.cols);
        Ok(Edge {
            a: start_node,
            b: end_node,
            length_cells,
            min_clearance_cells: min_sq.sqrt(),
            loop_length_cells: if end_node == start_node {
                loop_length_cells
            } else {
                length_cells
            },
            cells,
        })
    }
}

/// Turns a skeleton into a graph and prunes spurs: an edge from a dead end to a junction shorter
/// than `min_branch_cells` is removed (the longest branches of a junction are kept so that it
/// keeps at least two), then nodes left with two edges are merged away.
///
/// # Errors
/// [`Error::TooLarge`] when the degrees or the visited marks (1 byte a cell each), the node
/// clusters or an edge's cells cannot be allocated.
pub fn graph(skel: &Skeleton, rows: usize, cols: usize, min_branch_cells: f64) -> Result<Graph> {
    let n = rows * cols;
    let mask = &skel.mask;
    let walker0 = Walker {
        mask,
        rows,
        cols,
        clearance_sq: &skel.clearance_sq,
    };
    let mut degree: Vec<u8> = zeroed(n, "the Voronoi graph's degrees")?;
    for (p, d) in degree.iter_mut().enumerate() {
        if mask[p] != 0 {
            *d = walker0.neighbours(p).count() as u8;
        }
    }
    // Node clusters: 8-connected groups of skeleton cells with a degree other than 2.
    let mut cluster = Clusters::default();
    let mut nodes: Vec<Node> = Vec::new();
    for p in 0..n {
        if mask[p] == 0 || degree[p] == 2 || cluster.get(p) != NONE {
            continue;
        }
        let id = nodes.len();
        let mut stack = vec![p];
        cluster.set(p, id)?;
        let mut best = p;
        while let Some(a) = stack.pop() {
            let (ca, cb) = (skel.clearance_sq.get(a), skel.clearance_sq.get(best));
            if ca > cb || (ca == cb && a < best) {
                best = a;
            }
            for b in walker0.neighbours(a) {
                if degree[b] != 2 && cluster.get(b) == NONE {
                    cluster.set(b, id)?;
                    push(&mut stack, b, "the Voronoi graph's cluster search")?;
                }
            }
        }
        let kind = if degree[p] == 0 {
            NodeKind::Isolated
        } else {
            NodeKind::Junction
        };
        nodes.push(Node { cell: best, kind });
    }
    drop(degree);
    let mut visited: Vec<bool> = zeroed(n, "the Voronoi graph's visited cells")?;
    let mut edges: Vec<Edge> = Vec::new();
    let walker = walker0;
    // Edges leaving each cluster, in raster order of the cluster cells.
    let mut cluster_cells = filled(cluster.0.len(), 0usize, "the Voronoi graph's node clusters")?;
    for (o, &k) in cluster_cells.iter_mut().zip(cluster.0.keys()) {
        *o = k;
    }
    cluster_cells.sort_unstable();
    for p in cluster_cells {
        let id = cluster.get(p) as usize;
        for q in walker.neighbours(p) {
            if cluster.get(q) == NONE && !visited[q] {
                let e = walker.trace(id, q, p, &cluster, &nodes, &mut visited)?;
                push(&mut edges, e, "the Voronoi graph's edges")?;
            }
        }
    }
    // Cycles of chain cells with no node: place a loop node on the cycle's first cell.
    for p in 0..n {
        if mask[p] != 0 && cluster.get(p) == NONE && !visited[p] {
            let id = nodes.len();
            nodes.push(Node {
                cell: p,
                kind: NodeKind::Loop,
            });
            cluster.set(p, id)?;
            visited[p] = true;
            let first = walker
                .neighbours(p)
                .next()
                .expect("a chain cell has two neighbours");
            let mut e = walker.trace(id, first, p, &cluster, &nodes, &mut visited)?;
            e.b = id;
            push(&mut edges, e, "the Voronoi graph's edges")?;
        }
    }
    let mut g = Graph { nodes, edges };
    prune(&mut g, cols, min_branch_cells);
    Ok(g)
}

fn node_degrees(g: &Graph) -> Vec<usize> {
    let mut deg = vec![0usize; g.nodes.len()];
    for e in &g.edges {
        deg[e.a] += 1;
        deg[e.b] += 1;
    }
    deg
}

/// The shortest 8-connected cycle of cells that encloses a cell: the four diagonal steps around
/// it. Shorter cycles of the skeleton enclose no hole.
const MIN_HOLE_CYCLE_CELLS: f64 = 4.0 * std::f64::consts::SQRT_2 - 1e-9;

/// Removes short spurs, merges nodes of degree two, drops unused nodes and sets node kinds.
fn prune(g: &mut Graph, cols: usize, min_branch_cells: f64) {
    let deg = node_degrees(g);
    // Spurs per junction, shortest first; keep the junction at degree >= 2.
    let mut remove_edge = vec![false; g.edges.len()];
    let mut remove_node = vec![false; g.nodes.len()];
    let mut spurs: Vec<Vec<(f64, usize, usize)>> = vec![Vec::new(); g.nodes.len()];
    for (i, e) in g.edges.iter().enumerate() {
        if e.a == e.b && e.loop_length_cells < min_branch_cells.max(MIN_HOLE_CYCLE_CELLS) {
            // A cycle shorter than a branch, or too short to enclose even one cell, goes
            // around nothing a robot could pass on both sides: an artefact of a thick cluster
            // of skeleton cells.
            remove_edge[i] = true;
            continue;
        }
        if e.length_cells >= min_branch_cells {
            continue;
        }
        let (end, hub) = if deg[e.a] == 1 && deg[e.b] >= 3 {
            (e.a, e.b)
        } else if deg[e.b] == 1 && deg[e.a] >= 3 {
            (e.b, e.a)
        } else {
            continue;
        };
        spurs[hub].push((e.length_cells, i, end));
    }
    // Two edges between the same two nodes whose cycle is too short to enclose a cell: a
    // bubble in a thick cluster; the longer one goes.
    let mut by_pair: std::collections::HashMap<(usize, usize), usize> = Default::default();
    for (i, e) in g.edges.iter().enumerate() {
        if e.a == e.b || remove_edge[i] {
            continue;
        }
        let key = (e.a.min(e.b), e.a.max(e.b));
        if let Some(&j) = by_pair.get(&key) {
            let other = &g.edges[j];
            if e.length_cells + other.length_cells < MIN_HOLE_CYCLE_CELLS {
                let longer = if e.length_cells > other.length_cells {
                    i
                } else {
                    j
                };
                remove_edge[longer] = true;
                by_pair.insert(key, i + j - longer);
                continue;
            }
        }
        by_pair.insert(key, i);
    }
    for (hub, list) in spurs.iter_mut().enumerate() {
        list.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let mut d = deg[hub];
        for &(_, i, end) in list.iter() {
            if d <= 2 {
                break;
            }
            remove_edge[i] = true;
            remove_node[end] = true;
            d -= 1;
        }
    }
    let kept: Vec<Edge> = g
        .edges
        .drain(..)
        .zip(remove_edge)
        .filter(|(_, r)| !r)
        .map(|(e, _)| e)
        .collect();
    // Merge nodes of degree two (not loop nodes on their own cycle). Merging a node leaves the
    // degree of every other node as it was, so one pass in node order does them all; the
    // incidence lists make each merge cost the degree of the two far ends, not the graph.
    let mut slots: Vec<Option<Edge>> = kept.into_iter().map(Some).collect();
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); g.nodes.len()];
    for (i, e) in slots.iter().enumerate() {
        let e = e.as_ref().expect("all slots are filled here");
        incident[e.a].push(i);
        incident[e.b].push(i);
    }
    for v in 0..g.nodes.len() {
        if remove_node[v] || incident[v].len() != 2 || incident[v][0] == incident[v][1] {
            continue;
        }
        let (i, j) = (incident[v][0], incident[v][1]);
        let mut e1 = slots[i].take().expect("incident edges are alive");
        let mut e2 = slots[j].take().expect("incident edges are alive");
        if e1.b != v {
            e1.cells.reverse();
            std::mem::swap(&mut e1.a, &mut e1.b);
        }
        if e2.a != v {
            e2.cells.reverse();
            std::mem::swap(&mut e2.a, &mut e2.b);
        }
        let mut cells = e1.cells;
        cells.extend_from_slice(&e2.cells[1..]);
        let length_cells = polyline_length(&cells, cols);
        let k = slots.len();
        let (a, b) = (e1.a, e2.b);
        slots.push(Some(Edge {
            a,
            b,
            length_cells,
            loop_length_cells: length_cells,
            min_clearance_cells: e1.min_clearance_cells.min(e2.min_clearance_cells),
            cells,
        }));
        // The far ends now hold the merged edge where they held i and j.
        for end in [a, b] {
            if let Some(slot) = incident[end].iter_mut().find(|x| **x == i || **x == j) {
                *slot = k;
            }
        }
        incident[v].clear();
        remove_node[v] = true;
    }
    let mut edges: Vec<Edge> = slots.into_iter().flatten().collect();
    // Renumber the kept nodes and set their kinds from their degree.
    let mut new_id = vec![usize::MAX; g.nodes.len()];
    let mut nodes = Vec::new();
    for (v, node) in g.nodes.iter().enumerate() {
        if !remove_node[v] {
            new_id[v] = nodes.len();
            nodes.push(node.clone());
        }
    }
    for e in edges.iter_mut() {
        e.a = new_id[e.a];
        e.b = new_id[e.b];
    }
    let mut deg = vec![0usize; nodes.len()];
    for e in &edges {
        deg[e.a] += 1;
        deg[e.b] += 1;
    }
    for (v, node) in nodes.iter_mut().enumerate() {
        node.kind = match deg[v] {
            0 => NodeKind::Isolated,
            1 => NodeKind::DeadEnd,
            2 => NodeKind::Loop,
            _ => NodeKind::Junction,
        };
    }
    // Deterministic order: edges by their endpoints and first cells.
    edges.sort_by(|x, y| {
        (x.a.min(x.b), x.a.max(x.b), &x.cells).cmp(&(y.a.min(y.b), y.a.max(y.b), &y.cells))
    });
    g.nodes = nodes;
    g.edges = edges;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses a hand-drawn grid: '.' free, '#' obstacle; the first text line is the top row.
    fn parse(drawing: &str) -> (Vec<u8>, usize, usize) {
        let lines: Vec<&str> = drawing
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        let (rows, cols) = (lines.len(), lines[0].len());
        let mut free = vec![0u8; rows * cols];
        for (i, line) in lines.iter().enumerate() {
            let r = rows - 1 - i;
            for (c, ch) in line.chars().enumerate() {
                free[r * cols + c] = (ch == '.') as u8;
            }
        }
        (free, rows, cols)
    }

    fn draw(mask: &[u8], free: &[u8], rows: usize, cols: usize) -> String {
        let mut out = String::new();
        for r in (0..rows).rev() {
            for c in 0..cols {
                let i = r * cols + c;
                out.push(if mask[i] != 0 {
                    'o'
                } else if free[i] != 0 {
                    '.'
                } else {
                    '#'
                });
            }
            out.push('\n');
        }
        out
    }

    fn components(mask: &[u8], rows: usize, cols: usize) -> usize {
        let mut seen = vec![false; mask.len()];
        let mut count = 0;
        for s in 0..mask.len() {
            if mask[s] == 0 || seen[s] {
                continue;
            }
            count += 1;
            let mut stack = vec![s];
            seen[s] = true;
            while let Some(p) = stack.pop() {
                let (r, c) = ((p / cols) as i64, (p % cols) as i64);
                for (dr, dc) in N8 {
                    let (rr, cc) = (r + dr, c + dc);
                    if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                        let q = rr as usize * cols + cc as usize;
                        if mask[q] != 0 && !seen[q] {
                            seen[q] = true;
                            stack.push(q);
                        }
                    }
                }
            }
        }
        count
    }

    #[test]
    fn simple_points() {
        let t = simple_table();
        assert!(!t[0], "an isolated cell is not simple");
        assert!(!t[255], "an interior cell is not simple");
        assert!(t[1], "the end of a line (one neighbour, N) is simple");
        assert!(
            !t[1 | 1 << 4],
            "the middle of a vertical line (N and S) is not simple"
        );
        assert!(
            t[1 | 1 << 1 | 1 << 2],
            "N, NE, E: a corner of a blob is simple"
        );
    }

    #[test]
    fn corridor_is_one_edge_between_two_dead_ends() {
        // A corridor 5 cells wide and 20 long: the skeleton is its middle row; both ends reach
        // into the corners as short spurs, which the pruning (6 cells) removes.
        let (free, rows, cols) = parse(
            "
            ######################
            #....................#
            #....................#
            #....................#
            #....................#
            #....................#
            ######################",
        );
        let s = skeleton(&free, rows, cols, 0.0).unwrap();
        let picture = draw(&s.mask, &free, rows, cols);
        assert_eq!(components(&s.mask, rows, cols), 1, "{picture}");
        // The middle row (row 3) is on the skeleton from column 4 to 17 at least.
        for c in 4..18 {
            assert_eq!(s.mask[3 * cols + c], 1, "{picture}");
        }
        let g = graph(&s, rows, cols, 6.0).unwrap();
        assert_eq!(g.edges.len(), 1, "{picture}{g:?}");
        assert_eq!(g.nodes.len(), 2);
        assert!(g.nodes.iter().all(|n| n.kind == NodeKind::DeadEnd));
        assert!(g.edges[0].length_cells >= 14.0);
        assert!(
            (g.edges[0].min_clearance_cells - 1.0).abs() < 1e-9
                || g.edges[0].min_clearance_cells >= 1.0
        );
    }

    #[test]
    fn ring_keeps_its_hole() {
        // A square ring corridor around a solid block: one loop in the skeleton.
        let (free, rows, cols) = parse(
            "
            ##############
            #............#
            #............#
            #............#
            #...######...#
            #...######...#
            #...######...#
            #...######...#
            #............#
            #............#
            #............#
            ##############",
        );
        let s = skeleton(&free, rows, cols, 0.0).unwrap();
        let picture = draw(&s.mask, &free, rows, cols);
        assert_eq!(components(&s.mask, rows, cols), 1, "{picture}");
        let g = graph(&s, rows, cols, 4.0).unwrap();
        let cycles = g.edges.len() as i64 - g.nodes.len() as i64 + 1;
        assert_eq!(cycles, 1, "{picture}{g:?}");
    }

    #[test]
    fn t_junction_has_three_branches() {
        // A T of corridors 3 cells wide: one junction, three dead ends.
        let (free, rows, cols) = parse(
            "
            #######################
            #.....................#
            #.....................#
            #.....................#
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #########...###########
            #######################",
        );
        let s = skeleton(&free, rows, cols, 0.0).unwrap();
        let picture = draw(&s.mask, &free, rows, cols);
        let g = graph(&s, rows, cols, 3.0).unwrap();
        let kinds: Vec<NodeKind> = g.nodes.iter().map(|n| n.kind).collect();
        assert_eq!(
            kinds.iter().filter(|&&k| k == NodeKind::Junction).count(),
            1,
            "{picture}{g:?}"
        );
        assert_eq!(
            kinds.iter().filter(|&&k| k == NodeKind::DeadEnd).count(),
            3,
            "{picture}{g:?}"
        );
        assert_eq!(g.edges.len(), 3);
    }

    #[test]
    fn clearance_threshold_cuts_a_narrow_door() {
        // Two rooms joined by a door one cell wide: with a clearance of 1.5 cells the door is
        // not traversable and the skeleton falls apart into one piece per room.
        let (free, rows, cols) = parse(
            "
            ###############
            #.....#.......#
            #.....#.......#
            #.............#
            #.....#.......#
            #.....#.......#
            ###############",
        );
        let open = skeleton(&free, rows, cols, 0.0).unwrap();
        assert_eq!(components(&open.mask, rows, cols), 1);
        let narrow = skeleton(&free, rows, cols, 1.5).unwrap();
        assert_eq!(
            components(&narrow.mask, rows, cols),
            2,
            "{}",
            draw(&narrow.mask, &free, rows, cols)
        );
    }
}
