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
    cost: impl FnMut(usize, usize) -> Option<f64>,
) -> Vec<Option<usize>> {
    let mut out = Vec::new();
    assign_into(
        &mut Workspace::default(),
        rows,
        cols,
        unassigned,
        cost,
        &mut out,
    );
    out
}

/// [`assign`]'s buffers, kept by a caller that solves many problems.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    own: Vec<Option<(usize, f64)>>,
    taken: Vec<bool>,
}

/// [`assign`] into `out` (cleared first), with the buffers of `ws`.
pub fn assign_into(
    ws: &mut Workspace,
    rows: usize,
    cols: usize,
    unassigned: f64,
    mut cost: impl FnMut(usize, usize) -> Option<f64>,
    out: &mut Vec<Option<usize>>,
) {
    out.clear();
    if rows == 0 {
        return;
    }
    // Rows that compete for no column are independent: each takes its one column when that
    // is cheaper than staying unassigned (the usual case of well-separated tracks).
    let Workspace { own, taken } = ws;
    own.clear();
    taken.clear();
    taken.resize(cols, false);
    let mut independent = true;
    'rows: for r in 0..rows {
        let mut one = None;
        for (c, t) in taken.iter_mut().enumerate() {
            if let Some(x) = cost(r, c).filter(|x| x.is_finite()) {
                if one.is_some() || *t {
                    independent = false;
                    break 'rows;
                }
                *t = true;
                one = Some((c, x));
            }
        }
        own.push(one);
    }
    if independent {
        out.extend(
            own.iter()
                .map(|o| o.and_then(|(c, x)| (x < unassigned).then_some(c))),
        );
        return;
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
    out.extend(
        cols_of
            .into_iter()
            .enumerate()
            .map(|(r, c)| (c < cols && m[(r, c)] < FORBIDDEN).then_some(c)),
    );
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
        // Dense matrices go through Kuhn–Munkres; sparse ones mostly through the
        // independent-rows shortcut (counted: both paths must be exercised).
        let mut shortcut = 0;
        let (mut ws, mut reused) = (Workspace::default(), vec![Some(7); 3]);
        for i in 0..600 {
            let allowed = if i % 2 == 0 { 3.0 } else { 0.9 };
            let rows = (uniform(&mut g, [0.0, 5.0]) as usize).min(4);
            let cols = (uniform(&mut g, [0.0, 5.0]) as usize).min(4);
            let none = uniform(&mut g, [0.5, 3.0]);
            let c: Vec<Vec<Option<f64>>> = (0..rows)
                .map(|_| {
                    (0..cols)
                        .map(|_| {
                            let x = uniform(&mut g, [0.0, 4.0]);
                            (x < allowed).then_some(x)
                        })
                        .collect()
                })
                .collect();
            let a = assign(rows, cols, none, |r, j| c[r][j]);
            // One workspace and output kept across problems of every size: the same answers.
            assign_into(&mut ws, rows, cols, none, |r, j| c[r][j], &mut reused);
            assert_eq!(a, reused, "case {i}: a reused workspace");
            let independent = (0..cols)
                .all(|j| c.iter().filter(|row| row[j].is_some()).count() <= 1)
                && c.iter()
                    .all(|row| row.iter().filter(|x| x.is_some()).count() <= 1);
            shortcut += usize::from(independent && rows > 0);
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
        assert!(
            (50..550).contains(&shortcut),
            "shortcut taken {shortcut} of 600 times"
        );
    }
}
