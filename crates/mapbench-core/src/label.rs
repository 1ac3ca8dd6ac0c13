//! Connected-component labelling of a binary mask.
//!
//! The classic two-pass algorithm (A. Rosenfeld and J. L. Pfaltz, "Sequential Operations in
//! Digital Picture Processing", J. ACM 13(4) (1966) 471-494): a raster scan gives every
//! foreground cell a provisional label taken from its already scanned neighbours, records which
//! provisional labels meet in a union-find forest (R. E. Tarjan, "Efficiency of a Good But Not
//! Linear Set Union Algorithm", J. ACM 22(2) (1975) 215-225: path compression), and a second pass
//! replaces every provisional label by the final label of its set. For 8-connectivity the scan
//! consults as few neighbours as possible with the decision tree of K. Wu, E. Otoo and K. Suzuki,
//! "Optimizing two-pass connected-component labeling algorithms", Pattern Anal. Appl. 12 (2009)
//! 117-135: the neighbour above is adjacent to the three others, so when it is set it alone
//! decides.
//!
//! A union always keeps the smaller root, so each set's root is the provisional label of the
//! component's first cell in raster order, and numbering the roots in increasing order numbers the
//! components 1..=n in raster order of their first cells: the numbering of
//! `scipy.ndimage.label` (structure `generate_binary_structure(2, 1)` for 4-connectivity, `(2, 2)`
//! for 8-connectivity).
//!
//! The labels and the forest are asked for through [`crate::alloc`]: a grid whose labels cannot
//! be allocated is [`crate::Error::TooLarge`], not an abort.

use crate::alloc::{filled, push, zeroed};
use crate::error::{Error, Result};

/// Labels the connected components of the non-zero cells of a `rows x cols` row-major mask.
///
/// Returns `(labels, n)`: `labels[row * cols + col]` is 0 on background cells and the component
/// number in `1..=n` on foreground cells; components are numbered in raster order (row by row,
/// columns increasing) of their first cell. Cells are connected through their 4 edge neighbours,
/// or through all 8 neighbours when `eight_connected` is set.
///
/// Time linear in cells (up to the inverse-Ackermann-like factor of path compression); memory
/// one `u32` per cell and one per provisional label.
///
/// # Errors
///
/// [`crate::Error::TooLarge`] when the labels or the forest of provisional labels cannot be
/// allocated, or the grid has `u32::MAX` cells or more.
///
/// # Panics
///
/// When `mask.len() != rows * cols`.
pub fn label(
    mask: &[u8],
    rows: usize,
    cols: usize,
    eight_connected: bool,
) -> Result<(Vec<u32>, u32)> {
    let mut labels = zeroed(rows * cols, LABELS)?;
    let n = label_into(mask, rows, cols, eight_connected, &mut labels)?;
    Ok((labels, n))
}

/// What [`label`] calls its labels in an error.
pub const LABELS: &str = "label's labels";

/// [`label`] into `labels` (`rows * cols` of them, overwritten whatever they hold), for a caller
/// that allocates them first; returns the number of components.
///
/// # Errors
///
/// [`crate::Error::TooLarge`] when the forest of provisional labels cannot be allocated, or
/// the grid has `u32::MAX` cells or more.
///
/// # Panics
///
/// When `mask.len()` or `labels.len()` differs from `rows * cols`.
pub fn label_into(
    mask: &[u8],
    rows: usize,
    cols: usize,
    eight_connected: bool,
    labels: &mut [u32],
) -> Result<u32> {
    assert_eq!(
        mask.len(),
        rows * cols,
        "mask size does not match rows x cols"
    );
    assert_eq!(
        labels.len(),
        rows * cols,
        "labels size does not match rows x cols"
    );
    if rows * cols >= u32::MAX as usize {
        return Err(Error::TooLarge(format!(
            "{rows} x {cols} cells do not fit u32 labels"
        )));
    }
    // parent[l] of provisional label l; parent[0] is the background and stays 0. It grows by
    // push (up to half the cells), each growth fallible.
    let mut parent: Vec<u32> = filled(1, 0u32, "label's provisional labels")?;
    for r in 0..rows {
        let row = r * cols;
        for c in 0..cols {
            let i = row + c;
            if mask[i] == 0 {
                labels[i] = 0;
                continue;
            }
            let left = if c > 0 { labels[i - 1] } else { 0 };
            let (up_left, up, up_right) = if r > 0 {
                let j = i - cols;
                (
                    if c > 0 && eight_connected {
                        labels[j - 1]
                    } else {
                        0
                    },
                    labels[j],
                    if c + 1 < cols && eight_connected {
                        labels[j + 1]
                    } else {
                        0
                    },
                )
            } else {
                (0, 0, 0)
            };
            labels[i] = if up != 0 {
                // Up touches left, up-left and up-right, which were merged with it earlier (left
                // saw up as its up-right neighbour); in 4-connectivity only left remains.
                if !eight_connected && left != 0 {
                    union(&mut parent, up, left)
                } else {
                    up
                }
            } else if up_right != 0 {
                // Up-right and left (or up-left, which left already joined) are not adjacent.
                match (left, up_left) {
                    (0, 0) => up_right,
                    (0, ul) => union(&mut parent, up_right, ul),
                    (l, _) => union(&mut parent, up_right, l),
                }
            } else if left != 0 {
                left
            } else if up_left != 0 {
                up_left
            } else {
                let fresh = parent.len() as u32;
                push(&mut parent, fresh, "label's provisional labels")?;
                fresh
            };
        }
    }
    // Final numbers in increasing order of roots: parent[l] <= l always (unions link the larger
    // root under the smaller), so parent[l] is final by the time l is reached.
    let mut n = 0u32;
    for l in 1..parent.len() {
        let p = parent[l] as usize;
        if p == l {
            n += 1;
            parent[l] = n;
        } else {
            parent[l] = parent[p];
        }
    }
    for x in labels.iter_mut() {
        *x = parent[*x as usize];
    }
    Ok(n)
}

/// Root of `l`, compressing the path to it.
fn find(parent: &mut [u32], l: u32) -> u32 {
    let mut root = l;
    while parent[root as usize] != root {
        root = parent[root as usize];
    }
    let mut x = l;
    while parent[x as usize] != root {
        let next = parent[x as usize];
        parent[x as usize] = root;
        x = next;
    }
    root
}

/// Merges the sets of `a` and `b` under the smaller root and returns it.
fn union(parent: &mut [u32], a: u32, b: u32) -> u32 {
    let ra = find(parent, a);
    let rb = find(parent, b);
    let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
    parent[hi as usize] = lo;
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: flood fill from each unlabelled foreground cell in raster order.
    fn flood(mask: &[u8], rows: usize, cols: usize, eight: bool) -> (Vec<u32>, u32) {
        let mut out = vec![0u32; rows * cols];
        let mut n = 0;
        for start in 0..rows * cols {
            if mask[start] == 0 || out[start] != 0 {
                continue;
            }
            n += 1;
            out[start] = n;
            let mut stack = vec![start];
            while let Some(i) = stack.pop() {
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                for dr in -1i64..=1 {
                    for dc in -1i64..=1 {
                        if (dr, dc) == (0, 0) || (!eight && dr != 0 && dc != 0) {
                            continue;
                        }
                        let (nr, nc) = (r + dr, c + dc);
                        if nr < 0 || nc < 0 || nr >= rows as i64 || nc >= cols as i64 {
                            continue;
                        }
                        let j = nr as usize * cols + nc as usize;
                        if mask[j] != 0 && out[j] == 0 {
                            out[j] = n;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        (out, n)
    }

    #[test]
    fn scipy_documentation_example() {
        // The example of scipy.ndimage.label's documentation, with its published answers: with
        // 4-connectivity the diagonal steps [1, 3] -> [2, 4] -> [3, 3] separate three blobs from
        // the first, with 8-connectivity they join it.
        #[rustfmt::skip]
        let a = [0, 0, 1, 1, 0, 0,
                 0, 0, 0, 1, 0, 0,
                 1, 1, 0, 0, 1, 0,
                 0, 0, 0, 1, 0, 0];
        #[rustfmt::skip]
        let four = [0, 0, 1, 1, 0, 0,
                    0, 0, 0, 1, 0, 0,
                    2, 2, 0, 0, 3, 0,
                    0, 0, 0, 4, 0, 0];
        #[rustfmt::skip]
        let eight = [0, 0, 1, 1, 0, 0,
                     0, 0, 0, 1, 0, 0,
                     2, 2, 0, 0, 1, 0,
                     0, 0, 0, 1, 0, 0];
        assert_eq!(label(&a, 4, 6, false).unwrap(), (four.to_vec(), 4));
        assert_eq!(label(&a, 4, 6, true).unwrap(), (eight.to_vec(), 2));
    }

    #[test]
    fn u_shape_merges_late_and_keeps_first_number() {
        // Row 0 gives provisional labels 1, 2, 3 (the U's left arm, a lone cell, the right arm),
        // [2, 2] gets 4, and the bottom row merges 1, 4 and 3 into one set with root 1. The lone
        // cell [0, 2] comes between the arms' first cells in raster order, so it is number 2 and
        // the U keeps number 1.
        #[rustfmt::skip]
        let a = [1, 0, 1, 0, 1,
                 1, 0, 0, 0, 1,
                 1, 0, 1, 0, 1,
                 1, 1, 1, 1, 1];
        #[rustfmt::skip]
        let want = [1, 0, 2, 0, 1,
                    1, 0, 0, 0, 1,
                    1, 0, 1, 0, 1,
                    1, 1, 1, 1, 1];
        assert_eq!(label(&a, 4, 5, false).unwrap(), (want.to_vec(), 2));
        assert_eq!(label(&a, 4, 5, true).unwrap(), (want.to_vec(), 2));
    }

    #[test]
    fn anti_diagonal_joins_only_with_eight_neighbours() {
        // An anti-diagonal line: 3 components with 4-neighbours, 1 with 8 (the up-right branch of
        // the decision tree).
        let a = [0, 0, 1, 0, 1, 0, 1, 0, 0];
        assert_eq!(
            label(&a, 3, 3, false).unwrap(),
            (vec![0, 0, 1, 0, 2, 0, 3, 0, 0], 3)
        );
        assert_eq!(
            label(&a, 3, 3, true).unwrap(),
            (vec![0, 0, 1, 0, 1, 0, 1, 0, 0], 1)
        );
    }

    #[test]
    fn label_into_overwrites_what_the_labels_held() {
        // 1 0 1    a U: the arms get provisional labels 1 and 2, the bottom row joins them
        // 1 1 1    under 1; into labels full of 7s, the same numbers as label gives.
        let a = [1u8, 0, 1, 1, 1, 1];
        let mut labels = vec![7u32; 6];
        assert_eq!(label_into(&a, 2, 3, false, &mut labels).unwrap(), 1);
        assert_eq!(labels, label(&a, 2, 3, false).unwrap().0);
        assert_eq!(labels, [1, 0, 1, 1, 1, 1]);
    }

    #[test]
    fn empty_and_degenerate_grids() {
        assert_eq!(label(&[], 0, 5, true).unwrap(), (vec![], 0));
        assert_eq!(label(&[0; 4], 2, 2, true).unwrap(), (vec![0; 4], 0));
        assert_eq!(
            label(&[1, 1, 0, 1], 1, 4, false).unwrap(),
            (vec![1, 1, 0, 2], 2)
        );
        assert_eq!(
            label(&[1, 1, 0, 1], 4, 1, true).unwrap(),
            (vec![1, 1, 0, 2], 2)
        );
    }

    #[test]
    fn input_is_not_modified_and_non_one_values_count() {
        // [0, 1] and [1, 0] only touch diagonally.
        let a = vec![0u8, 7, 255, 0];
        let before = a.clone();
        assert_eq!(label(&a, 2, 2, false).unwrap(), (vec![0, 1, 2, 0], 2));
        assert_eq!(label(&a, 2, 2, true).unwrap(), (vec![0, 1, 1, 0], 1));
        assert_eq!(a, before);
    }

    #[test]
    fn matches_flood_fill_on_pseudo_random_masks() {
        // A small linear congruential generator keeps the test free of dependencies.
        let mut state = 2024u64;
        for trial in 0..400 {
            let rows = 1 + trial % 17;
            let cols = 1 + (trial * 5) % 19;
            let density = [10u64, 40, 55, 70, 90][trial % 5];
            let m: Vec<u8> = (0..rows * cols)
                .map(|_| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((state >> 33) % 100 < density) as u8
                })
                .collect();
            for eight in [false, true] {
                assert_eq!(
                    label(&m, rows, cols, eight).unwrap(),
                    flood(&m, rows, cols, eight),
                    "trial {trial}, eight {eight}"
                );
            }
        }
    }
}
