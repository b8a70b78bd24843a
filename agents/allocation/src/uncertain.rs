//! Incremental uncertain arc cost (paper Sect. 4.2: Eq. 2, 3, 8, 9 and Fig. 5).
//!
//! Each arc's cost is a linear uncertain variable L(a, b) built from its last and its newest
//! distance observation; only its inverse distribution at one confidence level,
//! Phi^-1(alpha) = (1 - alpha) a + alpha b (Eq. 3), enters the shortest-path search, and the path
//! cost psi^-1(alpha) is the Dijkstra distance over the arcs' Phi^-1(alpha) (Eq. 9 with f = sum).
//!
//! Interpretations (see docs/fidelity.md):
//! - Unit: metres of path (fixed-point micrometres). An observed distance does not depend on the
//!   robot that drove it, so every agent can use every other agent's observations; conversion to
//!   travel time happens per agent (see `saude`).
//! - Eq. 3 is read as written by default ([`Eq3Reading::AsWritten`]): xi ~ L(d_{t-1}, d_t), so
//!   Phi^-1(alpha) = (1 - alpha) d_{t-1} + alpha d_t leans toward the newest observation whether
//!   the arc got longer or shorter (an arc that reopens falls back toward its open length). Eq. 2's
//!   L(a, b) asks for a <= b, which a fall breaks; Eq. 3's formula is still defined and is what
//!   the paper writes. [`Eq3Reading::Sorted`] (SAUDE's `eq3_sorted`) takes a = min, b = max
//!   instead: the pessimistic 90 % quantile of the last two observations, whichever came first.
//! - Before any observation, a = b = the map's arc length (Fig. 6 "Initialize_Global_Cost").
//! - alpha is held as parts per million so Phi^-1 is an exact integer computation.

use crate::graph::{ArcId, Cost, CsrGraph};

/// Confidence level alpha in parts per million (900_000 = the paper's 0.9).
pub const DEFAULT_ALPHA_PPM: u32 = 900_000;

/// Eq. 2: the linear uncertainty distribution Phi(x) = M{xi <= x} of L(a, b), a <= b.
pub fn linear_distribution(a: f64, b: f64, x: f64) -> f64 {
    if x <= a {
        0.0
    } else if x >= b {
        1.0
    } else {
        (x - a) / (b - a)
    }
}

/// Eq. 3: the inverse distribution Phi^-1(alpha) = (1 - alpha) a + alpha b, exact in fixed point
/// (rounded to the nearest micrometre).
pub fn inverse_linear(a: Cost, b: Cost, alpha_ppm: u32) -> Cost {
    let alpha = alpha_ppm.min(1_000_000) as u128;
    let v = (1_000_000 - alpha) * a as u128 + alpha * b as u128;
    ((v + 500_000) / 1_000_000) as Cost
}

/// Eq. 9 with f = sum: psi^-1(alpha) of a path = sum of its arcs' Phi^-1(alpha).
pub fn path_inverse(arc_phis: impl IntoIterator<Item = Cost>) -> Cost {
    arc_phis.into_iter().fold(0, Cost::saturating_add)
}

/// How Fig. 5 step 1 forms L(a, b) from the last and the new observation (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Eq3Reading {
    /// a = d_{t-1}, b = d_t, as the paper writes it.
    #[default]
    AsWritten,
    /// a = min(d_{t-1}, d_t), b = max(d_{t-1}, d_t).
    Sorted,
}

/// The belief about one arc: the linear uncertain variable and its Phi^-1(alpha).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArcBelief {
    /// First parameter of L(a, b), micrometres: d_{t-1} (as written) or the smaller observation
    /// (sorted).
    pub a: Cost,
    /// Second parameter of L(a, b), micrometres: d_t (as written) or the larger observation
    /// (sorted).
    pub b: Cost,
    /// The last observation d_{t-1} (after an update: the newest one), micrometres.
    pub last: Cost,
    /// Phi^-1(alpha), micrometres: the cost the shortest-path search uses.
    pub phi: Cost,
}

/// Per-arc uncertain costs of one agent, mirrored into a [`CsrGraph`]'s arc costs.
#[derive(Clone, Debug)]
pub struct UncertainCosts {
    alpha_ppm: u32,
    reading: Eq3Reading,
    arcs: Vec<ArcBelief>,
}

impl UncertainCosts {
    /// Initial beliefs from the graph's current (map) costs: a = b = last = phi = map length.
    pub fn from_graph(g: &CsrGraph, alpha_ppm: u32, reading: Eq3Reading) -> Self {
        let arcs = g.costs().iter().map(|&c| ArcBelief { a: c, b: c, last: c, phi: c }).collect();
        UncertainCosts { alpha_ppm, reading, arcs }
    }

    pub fn alpha_ppm(&self) -> u32 {
        self.alpha_ppm
    }

    pub fn reading(&self) -> Eq3Reading {
        self.reading
    }

    pub fn belief(&self, arc: ArcId) -> ArcBelief {
        self.arcs[arc as usize]
    }

    /// Fig. 5 steps 1-2: form L(d_{t-1}, d_t) from the last and the new observation, update
    /// Phi^-1(alpha), then remember the new observation as the last. Returns the new belief.
    pub fn observe(&mut self, arc: ArcId, observed: Cost) -> ArcBelief {
        let observed = observed.max(1);
        let last = self.arcs[arc as usize].last;
        let (a, b) = match self.reading {
            Eq3Reading::AsWritten => (last, observed),
            Eq3Reading::Sorted => (last.min(observed), last.max(observed)),
        };
        let belief = ArcBelief { a, b, last: observed, phi: inverse_linear(a, b, self.alpha_ppm).max(1) };
        self.arcs[arc as usize] = belief;
        belief
    }

    /// Adopt a belief communicated by another agent (its state replaces ours, so agents that
    /// hear the same completions converge on the same costs).
    pub fn adopt(&mut self, arc: ArcId, belief: ArcBelief) {
        self.arcs[arc as usize] = ArcBelief { phi: belief.phi.max(1), ..belief };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq2_linear_distribution_by_hand() {
        // L(10, 20): Phi(15) = 0.5, Phi(12) = 0.2, clamps outside.
        assert_eq!(linear_distribution(10.0, 20.0, 15.0), 0.5);
        assert!((linear_distribution(10.0, 20.0, 12.0) - 0.2).abs() < 1e-12);
        assert_eq!(linear_distribution(10.0, 20.0, 9.0), 0.0);
        assert_eq!(linear_distribution(10.0, 20.0, 25.0), 1.0);
    }

    #[test]
    fn eq3_inverse_by_hand() {
        // (1 - 0.9) * 10 m + 0.9 * 20 m = 19 m.
        assert_eq!(inverse_linear(10_000_000, 20_000_000, DEFAULT_ALPHA_PPM), 19_000_000);
        // alpha = 0.5 -> midpoint; alpha = 0 -> a; alpha = 1 -> b.
        assert_eq!(inverse_linear(10, 20, 500_000), 15);
        assert_eq!(inverse_linear(10, 20, 0), 10);
        assert_eq!(inverse_linear(10, 20, 1_000_000), 20);
        // Eq. 3 inverts Eq. 2.
        let x = inverse_linear(4_000_000, 9_000_000, 300_000) as f64;
        assert!((linear_distribution(4e6, 9e6, x) - 0.3).abs() < 1e-9);
    }

    #[test]
    fn eq9_path_cost_is_sum_of_arc_inverses() {
        assert_eq!(path_inverse([19, 5, 11]), 35);
    }

    fn one_edge() -> crate::graph::CsrGraph {
        crate::graph::CsrGraph::from_edges(
            vec![[0.0; 2]; 2],
            &[crate::graph::EdgeSpec { a: 0, b: 1, cost_ab: 10_000_000, cost_ba: 10_000_000 }],
        )
        .unwrap()
    }

    #[test]
    fn fig5_update_as_written_uses_only_the_last_observation_in_order() {
        let mut u = UncertainCosts::from_graph(&one_edge(), DEFAULT_ALPHA_PPM, Eq3Reading::AsWritten);
        // New observation 20 m: L(10, 20) -> 0.1 * 10 + 0.9 * 20 = 19 m.
        assert_eq!(u.observe(0, 20_000_000).phi, 19_000_000);
        // Next observation 12 m: L(20, 12) (the 10 m one is forgotten) -> 2 + 10.8 = 12.8 m.
        let b = u.observe(0, 12_000_000);
        assert_eq!((b.a, b.b, b.last, b.phi), (20_000_000, 12_000_000, 12_000_000, 12_800_000));
        // Same again: L(12, 12) -> 12 m.
        assert_eq!(u.observe(0, 12_000_000).phi, 12_000_000);
    }

    #[test]
    fn fig5_update_sorted_uses_only_the_last_observation() {
        let mut u = UncertainCosts::from_graph(&one_edge(), DEFAULT_ALPHA_PPM, Eq3Reading::Sorted);
        assert_eq!(
            u.belief(0),
            ArcBelief { a: 10_000_000, b: 10_000_000, last: 10_000_000, phi: 10_000_000 }
        );
        // New observation 20 m: L(10, 20) -> 19 m.
        assert_eq!(u.observe(0, 20_000_000).phi, 19_000_000);
        // Next observation 12 m: L(12, 20) (the 10 m one is forgotten) -> 1.2 + 18 = 19.2 m.
        let b = u.observe(0, 12_000_000);
        assert_eq!((b.a, b.b, b.last, b.phi), (12_000_000, 20_000_000, 12_000_000, 19_200_000));
        // Same again: L(12, 12) -> 12 m.
        assert_eq!(u.observe(0, 12_000_000).phi, 12_000_000);
    }
}
