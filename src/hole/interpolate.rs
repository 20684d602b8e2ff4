//! The direction of a surveyed hole at a depth between two stations, on the minimum-curvature
//! arc that joins them (spherical interpolation of the two unit tangents), with its error
//! budget: what an in-run is compared at an out-run's depths with. The random errors of the
//! stations enter with their interpolation weights, the shared calibration terms with the
//! same weights, and the arc's own error (the hole is no circle where its curvature changes)
//! is corrected and bounded from the curvature at the neighbouring stations.

use super::angles::{ned_direction, wrap_180, wrap_360};
use super::qc::Survey;

/// A station of a computed run as interpolation needs it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Node {
    /// Measured depth, m.
    pub(crate) md_m: f64,
    /// Hole inclination, degrees.
    pub(crate) inclination_deg: f64,
    /// Azimuth as used by the trajectory (carried where undefined), degrees.
    pub(crate) azimuth_deg: f64,
    /// Whether the station had its own azimuth.
    pub(crate) azimuth_defined: bool,
    /// Random covariance of (inclination, azimuth), deg².
    pub(crate) random_deg2: [[f64; 2]; 2],
    /// 1-sigma effect of each shared systematic term, degrees.
    pub(crate) systematic_deg: Vec<[f64; 2]>,
}

/// The survey interpolated at a depth, with what the comparisons need besides.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Interpolated {
    /// Angles and error budget (`extra_deg2`: the interpolation's own error, squared).
    pub(crate) survey: Survey,
    /// Rate of change of (inclination, azimuth) with depth there, degrees per metre (what a
    /// depth error turns into an angle error).
    pub(crate) rate_deg_per_m: [f64; 2],
    /// The nodes whose errors the interpolated angles carry, with their weights.
    pub(crate) weights: Vec<(usize, f64)>,
}

/// The survey at `md_m` interpolated between the nodes (sorted by depth) that bracket it;
/// `None` outside their depth range. The azimuth is defined when both ends' are, or when
/// the interpolated direction is not vertical and one end's is.
///
/// The arc is linear interpolation in angle (exact on a circle), and linear interpolation of
/// a smooth θ(s) errs by g·θ'' with g = f(1 − f)·L²/2 at fraction f of a span L. So the
/// arc's angles are corrected by −g·θ'', θ'' estimated by the second differences at the nodes
/// on either side (the change of the build and turn rates from one interval to the next,
/// averaged), and what is left is the change of that curvature across the span: its 1-sigma
/// is g·|θ''_after − θ''_before|, less the part the stations' noise explains (the squared
/// difference's noise variance is subtracted), and with one side known, g·|θ''| likewise.
/// Every node's random error and shared terms enter with their weights in the result.
pub(crate) fn at_depth(nodes: &[Node], md_m: f64) -> Option<Interpolated> {
    let first = nodes.first()?;
    let last = nodes.last()?;
    if !(first.md_m..=last.md_m).contains(&md_m) {
        return None;
    }
    let upper = nodes.partition_point(|n| n.md_m <= md_m).max(1) - 1;
    let a = &nodes[upper];
    let Some(b) = nodes.get(upper + 1).filter(|b| b.md_m > a.md_m) else {
        return Some(at_node(nodes, upper));
    };
    let f = (md_m - a.md_m) / (b.md_m - a.md_m);
    let ta = ned_direction(a.inclination_deg.to_radians(), a.azimuth_deg.to_radians());
    let tb = ned_direction(b.inclination_deg.to_radians(), b.azimuth_deg.to_radians());
    let dot = (ta[0] * tb[0] + ta[1] * tb[1] + ta[2] * tb[2]).clamp(-1.0, 1.0);
    let angle = dot.acos();
    let (wa, wb) = if angle < 1e-9 {
        (1.0 - f, f)
    } else {
        (((1.0 - f) * angle).sin() / angle.sin(), (f * angle).sin() / angle.sin())
    };
    let t = [0, 1, 2].map(|k| wa * ta[k] + wb * tb[k]);
    let horizontal = t[0].hypot(t[1]);
    let mut inclination_deg = horizontal.atan2(t[2]).to_degrees();
    let mut azimuth_deg = t[1].atan2(t[0]).to_degrees();
    let defined = (a.azimuth_defined && b.azimuth_defined)
        || ((a.azimuth_defined || b.azimuth_defined) && horizontal > 1e-9);

    // Linear weights of the nodes in the interpolated angles, then the curvature correction.
    let mut weights: Vec<(usize, f64)> = vec![(upper, 1.0 - f), (upper + 1, f)];
    let before = nodes[..upper].iter().rposition(|n| n.md_m < a.md_m);
    let after = nodes[upper + 2..].iter().position(|n| n.md_m > b.md_m).map(|k| k + upper + 2);
    let span = b.md_m - a.md_m;
    let g = f * (1.0 - f) * span * span / 2.0;
    // Second-difference weights: θ''(p, a, b) = (r_ab − r_pa)/((L_pa + L_ab)/2).
    let second = |p: usize, q: usize, r: usize| -> [(usize, f64); 3] {
        let (l0, l1) = (nodes[q].md_m - nodes[p].md_m, nodes[r].md_m - nodes[q].md_m);
        let h = 0.5 * (l0 + l1);
        [(p, 1.0 / (l0 * h)), (q, -(1.0 / l0 + 1.0 / l1) / h), (r, 1.0 / (l1 * h))]
    };
    let sides: Vec<[(usize, f64); 3]> =
        [before.map(|p| second(p, upper, upper + 1)), after.map(|n| second(upper, upper + 1, n))]
            .into_iter()
            .flatten()
            .collect();
    // Angles relative to node a (azimuth unwrapped), for the second differences.
    let angle_of = |k: usize, which: usize| {
        let n = &nodes[k];
        if which == 0 { n.inclination_deg } else { wrap_180(n.azimuth_deg - a.azimuth_deg) }
    };
    let apply = |w: &[(usize, f64)], which: usize| {
        w.iter().map(|&(k, c)| c * angle_of(k, which)).sum::<f64>()
    };
    let noise = |w: &[(usize, f64)], which: usize| {
        merged(w.to_vec())
            .iter()
            .map(|&(k, c)| c * c * nodes[k].random_deg2[which][which])
            .sum::<f64>()
    };
    let mut arc_var = [0.0; 2];
    if !sides.is_empty() {
        let share = 1.0 / sides.len() as f64;
        let mean: Vec<(usize, f64)> =
            sides.iter().flatten().map(|&(k, c)| (k, c * share)).collect();
        inclination_deg -= g * apply(&mean, 0);
        azimuth_deg -= g * apply(&mean, 1);
        weights.extend(mean.iter().map(|&(k, c)| (k, -g * c)));
        let change: Vec<(usize, f64)> = if sides.len() == 2 {
            sides[1].iter().copied().chain(sides[0].iter().map(|&(k, c)| (k, -c))).collect()
        } else {
            sides[0].to_vec()
        };
        arc_var = [0, 1].map(|which| {
            let d = apply(&change, which);
            (g * g * (d * d - noise(&change, which))).max(0.0)
        });
    }
    let weights = merged(weights);
    let mut random_deg2 = [[0.0; 2]; 2];
    let terms = weights.iter().map(|&(k, _)| nodes[k].systematic_deg.len()).max().unwrap_or(0);
    let mut systematic_deg = vec![[0.0; 2]; terms];
    for &(k, c) in &weights {
        let n = &nodes[k];
        for (row, own) in random_deg2.iter_mut().zip(&n.random_deg2) {
            for (x, y) in row.iter_mut().zip(own) {
                *x += c * c * y;
            }
        }
        for (s, t) in systematic_deg.iter_mut().zip(&n.systematic_deg) {
            s[0] += c * t[0];
            s[1] += c * t[1];
        }
    }
    Some(Interpolated {
        survey: Survey {
            inclination_deg,
            azimuth_deg: defined.then_some(wrap_360(azimuth_deg)),
            random_deg2,
            systematic_deg,
            extra_deg2: arc_var,
        },
        rate_deg_per_m: rate(a, b),
        weights,
    })
}

/// Weights of the same node summed (node order), zeros dropped.
fn merged(mut weights: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    weights.sort_by_key(|w| w.0);
    let mut out: Vec<(usize, f64)> = Vec::with_capacity(weights.len());
    for (k, c) in weights {
        match out.last_mut() {
            Some(last) if last.0 == k => last.1 += c,
            _ => out.push((k, c)),
        }
    }
    out.retain(|w| w.1 != 0.0);
    out
}

/// (inclination, azimuth) rate between two nodes, degrees per metre.
fn rate(a: &Node, b: &Node) -> [f64; 2] {
    let l = b.md_m - a.md_m;
    [(b.inclination_deg - a.inclination_deg) / l, wrap_180(b.azimuth_deg - a.azimuth_deg) / l]
}

/// The survey at node `k` itself, its rate from the neighbouring intervals.
fn at_node(nodes: &[Node], k: usize) -> Interpolated {
    let n = &nodes[k];
    let before = nodes[..k].iter().rev().find(|p| p.md_m < n.md_m);
    let after = nodes[k + 1..].iter().find(|p| p.md_m > n.md_m);
    let rate_deg_per_m = match (before, after) {
        (Some(p), Some(q)) => rate(p, q),
        (Some(p), None) => rate(p, n),
        (None, Some(q)) => rate(n, q),
        (None, None) => [0.0; 2],
    };
    Interpolated {
        survey: Survey {
            inclination_deg: n.inclination_deg,
            azimuth_deg: n.azimuth_defined.then_some(n.azimuth_deg),
            random_deg2: n.random_deg2,
            systematic_deg: n.systematic_deg.clone(),
            extra_deg2: [0.0; 2],
        },
        rate_deg_per_m,
        weights: vec![(k, 1.0)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(md_m: f64, inclination_deg: f64, azimuth_deg: f64) -> Node {
        Node {
            md_m,
            inclination_deg,
            azimuth_deg,
            azimuth_defined: true,
            random_deg2: [[0.01, 0.0], [0.0, 1.0]],
            systematic_deg: vec![[0.1, 0.5]],
        }
    }

    /// On an arc of constant azimuth the inclination changes linearly with depth (constant
    /// curvature in a vertical plane), and across North the azimuth interpolates the short
    /// way round; the random errors enter with the squared weights, the shared terms with
    /// the weights.
    #[test]
    fn interpolates_along_the_arc() {
        let nodes = [node(0.0, 10.0, 40.0), node(30.0, 16.0, 40.0)];
        let s = at_depth(&nodes, 10.0).unwrap().survey;
        assert!(
            (s.inclination_deg - 12.0).abs() < 1e-9 && (s.azimuth_deg.unwrap() - 40.0).abs() < 1e-9
        );
        let across = [node(0.0, 90.0, 358.0), node(30.0, 90.0, 4.0)];
        let s = at_depth(&across, 15.0).unwrap();
        assert!((s.survey.azimuth_deg.unwrap() - 1.0).abs() < 1e-9, "{s:?}");
        assert!(at_depth(&across, 31.0).is_none() && at_depth(&across, -1.0).is_none());
        assert_eq!(at_depth(&across, 30.0).unwrap().survey.azimuth_deg, Some(4.0));
        assert!((s.survey.random_deg2[1][1] - 0.5).abs() < 1e-12, "¼ + ¼ of 1 deg²");
        assert!((s.survey.systematic_deg[0][1] - 0.5).abs() < 1e-12);
        assert!((s.rate_deg_per_m[1] - 0.2).abs() < 1e-12);
        assert_eq!(s.survey.extra_deg2, [0.0; 2], "no neighbours: no curvature known");
    }

    /// A quadratic inclination profile I = 10 + 0.01·s² (I'' = 0.02 °/m², a constant change
    /// of curvature) sampled every 10 m is off the chord by ¼·10²/2·0.02 = 0.25° at mid-span:
    /// the correction by the neighbours' second differences removes it exactly, and with
    /// curvature the same on both sides the arc's own sigma is 0. A cubic (the curvature
    /// itself changing) leaves a residual inside that sigma.
    #[test]
    fn the_arc_is_corrected_by_the_change_of_curvature() {
        let noiseless = |s: f64, i: f64| Node { random_deg2: [[0.0; 2]; 2], ..node(s, i, 40.0) };
        let quadratic = |s: f64| 10.0 + 0.01 * s * s;
        let nodes: Vec<Node> =
            [0.0, 10.0, 20.0, 30.0].iter().map(|&s| noiseless(s, quadratic(s))).collect();
        let s = at_depth(&nodes, 15.0).unwrap();
        assert!((s.survey.inclination_deg - quadratic(15.0)).abs() < 1e-6, "{s:?}");
        assert!(s.survey.extra_deg2[0] < 1e-12);
        // Weights of the cubic-like correction sum to 1 (a constant passes unchanged).
        let sum: f64 = s.weights.iter().map(|w| w.1).sum();
        assert!((sum - 1.0).abs() < 1e-12, "{sum}");
        let cubic = |s: f64| 10.0 + 1e-4 * s * s * s;
        let nodes: Vec<Node> =
            [0.0, 10.0, 20.0, 30.0].iter().map(|&s| noiseless(s, cubic(s))).collect();
        let s = at_depth(&nodes, 15.0).unwrap();
        let error = (s.survey.inclination_deg - cubic(15.0)).abs();
        let linear_error = (0.5 * (cubic(10.0) + cubic(20.0)) - cubic(15.0)).abs();
        assert!(error < 0.1 * linear_error, "{error} vs {linear_error}");
        assert!(error <= s.survey.extra_deg2[0].sqrt(), "{error} within {s:?}");
    }
}
