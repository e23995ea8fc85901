//! The generalised optimal sub-pattern assignment metric (GOSPA; Rahmathullah, García-Fernández
//! and Svensson, 2017) between the true obstacle positions and the confirmed tracks, with
//! α = 2: d = (min over assignments γ of Σ_{(i,j)∈γ} d(x_i, y_j)^p + c^p/2·(|X| + |Y| − 2|γ|))^(1/p),
//! d the Euclidean distance (m), pairs no farther than c. Its parts: the localisation error,
//! the missed targets and the false tracks. Stone Soup's `GOSPAMetric` computes the same.

use nalgebra::Vector3;

use crate::sensing::assign::assign;

/// GOSPA of one step and its decomposition.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gospa {
    /// d, m.
    pub distance: f64,
    /// Σ d^p over assigned pairs (m^p).
    pub localisation: f64,
    /// Targets with no track within c.
    pub missed: usize,
    /// Tracks with no target within c.
    pub false_tracks: usize,
    /// The track of each target (None = missed).
    pub assignment: Vec<Option<usize>>,
}

/// GOSPA (α = 2) of `truth` against `tracks` with cut-off `c` (m) and order `p` (≥ 1).
pub fn gospa(truth: &[Vector3<f64>], tracks: &[Vector3<f64>], c: f64, p: f64) -> Gospa {
    // p = 2, the usual order: squared norms, no root and power.
    let square = p == 2.0;
    // d^p of a difference.
    let dist_p = |v: Vector3<f64>| {
        if square {
            v.norm_squared()
        } else {
            v.norm().powf(p)
        }
    };
    // d ≤ c ⇔ d^p ≤ c^p (p ≥ 1).
    let cp = if square { c * c } else { c.powf(p) };
    // Each assigned pair changes the total by d^p − c^p (it removes a missed target and a
    // false track), so the optimal γ minimises Σ_rows (d^p if assigned, c^p if not).
    let a = assign(truth.len(), tracks.len(), cp, |i, j| {
        let x = dist_p(truth[i] - tracks[j]);
        (x <= cp).then_some(x)
    });
    let mut loc = 0.0;
    let mut n = 0;
    for (i, j) in a.iter().enumerate() {
        if let Some(j) = *j {
            loc += dist_p(truth[i] - tracks[j]);
            n += 1;
        }
    }
    let missed = truth.len() - n;
    let false_tracks = tracks.len() - n;
    let total = loc + 0.5 * cp * (missed + false_tracks) as f64;
    Gospa {
        distance: if square {
            total.sqrt()
        } else {
            total.powf(1.0 / p)
        },
        localisation: loc,
        missed,
        false_tracks,
        assignment: a,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        let v = |x: f64| Vector3::new(x, 0.0, 0.0);
        // Perfect tracks: 0.
        assert_eq!(
            gospa(&[v(0.0), v(10.0)], &[v(10.0), v(0.0)], 5.0, 2.0).distance,
            0.0
        );
        // One missed and one false, far apart: (c²/2 · 2)^(1/2) = c.
        let g = gospa(&[v(0.0)], &[v(100.0)], 5.0, 2.0);
        assert!((g.distance - 5.0).abs() < 1e-12);
        assert_eq!((g.missed, g.false_tracks), (1, 1));
        // Localisation only: sqrt(1² + 2²).
        let g = gospa(&[v(0.0), v(10.0)], &[v(1.0), v(12.0)], 5.0, 2.0);
        assert!((g.distance - 5f64.sqrt()).abs() < 1e-9);
        // A pair at 4.5 m with c = 5 is cheaper assigned (20.25) than split (25).
        let g = gospa(&[v(0.0)], &[v(4.5)], 5.0, 2.0);
        assert_eq!(g.assignment, vec![Some(0)]);
        // Empty sets.
        assert_eq!(gospa(&[], &[], 5.0, 2.0).distance, 0.0);
        let g = gospa(&[], &[v(1.0), v(2.0)], 4.0, 2.0);
        assert!((g.distance - (16.0f64).sqrt()).abs() < 1e-12);
    }
}
