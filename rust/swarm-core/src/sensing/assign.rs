//! Optimal rectangular assignment with a per-row "unassigned" cost: the one problem under
//! the tracker's global-nearest-neighbour association and the GOSPA metric, solved by
//! `pathfinding`'s Kuhn–Munkres on integer weights.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// Costs are scaled to integers with this resolution (1e-6 of a cost unit).
const SCALE: f64 = 1e6;
/// The cost of a forbidden pair (never chosen: every row has its own unassigned column).
const FORBIDDEN: i64 = 1 << 50;

/// Minimises Σ cost over a partial matching of `rows` × `cols`: row r either takes a column c
/// with `cost(r, c)` = Some(x) (finite, ≥ 0) or stays unassigned at `unassigned` (≥ 0); each
/// column is taken at most once. Returns the column of each row (None = unassigned).
pub fn assign(
    rows: usize,
    cols: usize,
    unassigned: f64,
    mut cost: impl FnMut(usize, usize) -> Option<f64>,
) -> Vec<Option<usize>> {
    if rows == 0 {
        return Vec::new();
    }
    let width = cols + rows;
    let q = |x: f64| (x.clamp(0.0, 1e9) * SCALE).round() as i64;
    let none = q(unassigned);
    let mut m = Matrix::new(rows, width, FORBIDDEN);
    let work: &mut [i64] = &mut m;
    for r in 0..rows {
        let row = &mut work[r * width..(r + 1) * width];
        for (c, w) in row[..cols].iter_mut().enumerate() {
            if let Some(x) = cost(r, c) {
                if x.is_finite() {
                    *w = q(x);
                }
            }
        }
        row[cols + r] = none;
    }
    let (_, cols_of) = kuhn_munkres_min(&m);
    cols_of
        .into_iter()
        .enumerate()
        .map(|(r, c)| (c < cols && m[(r, c)] < FORBIDDEN).then_some(c))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(rows: usize, cols: usize, none: f64, c: &[Vec<Option<f64>>]) -> f64 {
        // Every partial matching by recursion over rows.
        fn go(r: usize, used: &mut Vec<bool>, none: f64, c: &[Vec<Option<f64>>]) -> f64 {
            if r == c.len() {
                return 0.0;
            }
            let mut best = none + go(r + 1, used, none, c);
            for j in 0..used.len() {
                if let (false, Some(x)) = (used[j], c[r][j]) {
                    used[j] = true;
                    best = best.min(x + go(r + 1, used, none, c));
                    used[j] = false;
                }
            }
            best
        }
        let _ = rows;
        go(0, &mut vec![false; cols], none, c)
    }

    #[test]
    fn matches_brute_force() {
        use crate::rng::{stream_rng, uniform, Stream};
        let mut g = stream_rng(9, Stream::Scenario);
        for _ in 0..300 {
            let rows = (uniform(&mut g, [0.0, 5.0]) as usize).min(4);
            let cols = (uniform(&mut g, [0.0, 5.0]) as usize).min(4);
            let none = uniform(&mut g, [0.5, 3.0]);
            let c: Vec<Vec<Option<f64>>> = (0..rows)
                .map(|_| {
                    (0..cols)
                        .map(|_| {
                            let x = uniform(&mut g, [0.0, 4.0]);
                            (x < 3.0).then_some(x)
                        })
                        .collect()
                })
                .collect();
            let a = assign(rows, cols, none, |r, j| c[r][j]);
            let mut seen = vec![false; cols];
            let mut total = 0.0;
            for (r, x) in a.iter().enumerate() {
                match x {
                    Some(j) => {
                        assert!(!seen[*j], "column taken twice");
                        seen[*j] = true;
                        total += c[r][*j].expect("only allowed pairs");
                    }
                    None => total += none,
                }
            }
            let best = brute(rows, cols, none, &c);
            assert!((total - best).abs() < 1e-5, "{total} vs {best}");
        }
    }
}
