//! A robot's capability model and the semantic negotiation matrix (paper Eq. 4-7).
//!
//! The agent process reads the robot's URDF and scenario and passes plain numbers in
//! ([`CapabilityModel`]); the task description (from the OWL file, see `ontology`) says which
//! capabilities are positive and which negative for the task and gives each a reference range.
//!
//! Interpretations (see docs/fidelity.md):
//! - Percent scale: a value x with reference range [min, max] scores 100 (x - min) / (max - min),
//!   clamped to [0, 100]; ranges are declared in the task description so robots with different
//!   units of measure compare on one scale.
//! - A capability the task lists but the robot does not declare is left out of both the sum and
//!   the count of Eq. 5/6 (the paper's virtual robots declare no acceleration).
//! - Empty positive set: sigma_p = 100 (no evidence the robot is poor). Empty negative set:
//!   sigma_n = 0 (the capability term vanishes). sigma_p = 0 (e.g. velocity 0): the robot cannot do
//!   the task, the offer is +infinity.
//! - Eq. 7, W_m = done / assigned: W_m = 1 while nothing is assigned; W_m is clamped to
//!   [w_min, 1] (w_min = 0.1 by default) so an agent with assigned but no finished tasks gets a
//!   large but finite capability term instead of a division by zero.
//! - Eq. 4 is read as c_mn' = sigma_n / (sigma_p * W_m) + [psi_n'^-1 + psi_n^-1], the bracket being
//!   the uncertain cost of finishing the current commitment (psi_n) plus going on to the new task
//!   (psi_n'). `saude` passes the bracket as seconds of travel at the robot's own velocity; the
//!   capability term is dimensionless (the paper gives no unit) and is added as seconds: it is
//!   multiplied by the seconds SAUDE's `capability_weight_m` metres take the robot, and a weight
//!   of 0 switches it off ([`weighted_capability_term`]).

use std::collections::BTreeMap;

/// Whether increasing a capability helps (positive) or hurts (negative) the task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Polarity {
    Positive,
    Negative,
}

/// One capability as the task description declares it.
#[derive(Clone, Debug, PartialEq)]
pub struct CapabilitySpec {
    /// Name the robot model uses (e.g. "velocity", "acceleration", "mass").
    pub name: String,
    pub polarity: Polarity,
    /// Reference range for the percent scale (in the capability's unit).
    pub min: f64,
    pub max: f64,
    /// Unit, informational (e.g. "m/s").
    pub unit: String,
}

/// What a task needs: its positive and negative capabilities.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskDescription {
    pub task: String,
    pub capabilities: Vec<CapabilitySpec>,
}

/// A robot's own capability values, by name (from its URDF and declared limits).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CapabilityModel {
    pub values: BTreeMap<String, f64>,
}

impl CapabilityModel {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn with(mut self, name: &str, value: f64) -> Self {
        self.values.insert(name.to_string(), value);
        self
    }
    /// The paper's Table 2 virtual robots: velocity (m/s) and mass.
    pub fn virtual_robot(velocity: f64, mass: f64) -> Self {
        Self::new().with("velocity", velocity).with("mass", mass)
    }
}

/// The weighted sums of Eq. 5 and 6, in percent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CapabilityScore {
    /// sigma_p,m: mean percent score of the positive capabilities.
    pub sigma_p: f64,
    /// sigma_n,m: mean percent score of the negative capabilities.
    pub sigma_n: f64,
}

/// Percent score of `x` on the reference range [min, max] (clamped to [0, 100]).
pub fn percent(x: f64, min: f64, max: f64) -> f64 {
    if max <= min {
        return if x >= max { 100.0 } else { 0.0 };
    }
    (100.0 * (x - min) / (max - min)).clamp(0.0, 100.0)
}

/// Eq. 5 and 6 for one robot and one task.
pub fn score(task: &TaskDescription, model: &CapabilityModel) -> CapabilityScore {
    let mean = |polarity: Polarity| {
        let scores: Vec<f64> = task
            .capabilities
            .iter()
            .filter(|c| c.polarity == polarity)
            .filter_map(|c| model.values.get(&c.name).map(|&x| percent(x, c.min, c.max)))
            .collect();
        (!scores.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64)
    };
    CapabilityScore {
        sigma_p: mean(Polarity::Positive).unwrap_or(100.0),
        sigma_n: mean(Polarity::Negative).unwrap_or(0.0),
    }
}

/// Eq. 7 with the clamp described in the module doc.
pub fn workload(done: u32, assigned: u32, w_min: f64) -> f64 {
    if assigned == 0 {
        return 1.0;
    }
    (done as f64 / assigned as f64).clamp(w_min, 1.0)
}

/// The capability term of Eq. 4: sigma_n / (sigma_p * W_m); +infinity when sigma_p = 0.
pub fn capability_term(s: CapabilityScore, w: f64) -> f64 {
    if s.sigma_p <= 0.0 {
        return f64::INFINITY;
    }
    s.sigma_n / (s.sigma_p * w)
}

/// The capability term of Eq. 4 in seconds: `weight_s` seconds per unit of
/// sigma_n / (sigma_p * W_m). A weight of 0 switches the term off, even for a robot that cannot
/// do the task (its travel time is infinite anyway), so the product never becomes 0 * inf = NaN.
pub fn weighted_capability_term(s: CapabilityScore, w: f64, weight_s: f64) -> f64 {
    if weight_s == 0.0 { 0.0 } else { weight_s * capability_term(s, w) }
}

/// Eq. 4: c_mn' = sigma_n / (sigma_p W_m) + [psi_n'^-1 + psi_n^-1].
pub fn negotiation_cost(s: CapabilityScore, w: f64, psi_new: f64, psi_current: f64) -> f64 {
    capability_term(s, w) + (psi_new + psi_current)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn patrolling() -> TaskDescription {
        let spec = |name: &str, polarity, min, max| CapabilitySpec {
            name: name.into(),
            polarity,
            min,
            max,
            unit: String::new(),
        };
        TaskDescription {
            task: "Patrolling".into(),
            capabilities: vec![
                spec("velocity", Polarity::Positive, 0.0, 1.0),
                spec("acceleration", Polarity::Positive, 0.0, 4.0),
                spec("mass", Polarity::Negative, 0.0, 0.5),
            ],
        }
    }

    #[test]
    fn eq5_eq6_by_hand() {
        // Robot_0 of Table 2: velocity 0.4 -> 40 %, mass 0.10 -> 20 %, no acceleration declared.
        let s = score(&patrolling(), &CapabilityModel::virtual_robot(0.4, 0.10));
        assert!((s.sigma_p - 40.0).abs() < 1e-9 && (s.sigma_n - 20.0).abs() < 1e-9, "{s:?}");
        // Real Robot_2: velocity 0.25 -> 25 %, acceleration 2 -> 50 %: sigma_p = 37.5; mass 2.4 clamps to 100 %.
        let m = CapabilityModel::new().with("velocity", 0.25).with("acceleration", 2.0).with("mass", 2.4);
        let s = score(&patrolling(), &m);
        assert!((s.sigma_p - 37.5).abs() < 1e-9 && s.sigma_n == 100.0, "{s:?}");
    }

    #[test]
    fn empty_sets_and_zero_capability() {
        let s = score(&patrolling(), &CapabilityModel::new());
        assert_eq!(s, CapabilityScore { sigma_p: 100.0, sigma_n: 0.0 });
        assert_eq!(capability_term(s, 1.0), 0.0);
        let s = score(&patrolling(), &CapabilityModel::virtual_robot(0.0, 0.1));
        assert_eq!(capability_term(s, 1.0), f64::INFINITY);
    }

    #[test]
    fn the_weighted_term_scales_and_a_zero_weight_switches_it_off() {
        let s = CapabilityScore { sigma_p: 40.0, sigma_n: 20.0 };
        // 20 / (40 * 0.5) = 1, times 30 s.
        assert_eq!(weighted_capability_term(s, 0.5, 30.0), 30.0);
        assert_eq!(weighted_capability_term(s, 0.5, 0.0), 0.0);
        let cannot = CapabilityScore { sigma_p: 0.0, sigma_n: 20.0 };
        assert_eq!(weighted_capability_term(cannot, 1.0, 0.0), 0.0);
        assert_eq!(weighted_capability_term(cannot, 1.0, 1.0), f64::INFINITY);
    }

    #[test]
    fn eq7_workload_by_hand() {
        assert_eq!(workload(0, 0, 0.1), 1.0);
        assert_eq!(workload(3, 4, 0.1), 0.75);
        assert_eq!(workload(0, 2, 0.1), 0.1);
        assert_eq!(workload(5, 5, 0.1), 1.0);
    }

    #[test]
    fn eq4_by_hand() {
        // sigma_n 20, sigma_p 40, W = 0.5 -> 1.0; plus 12 + 30 -> 43.
        let s = CapabilityScore { sigma_p: 40.0, sigma_n: 20.0 };
        assert_eq!(negotiation_cost(s, 0.5, 12.0, 30.0), 43.0);
        // A more capable robot (faster, lighter) has the lower cost for the same distances.
        let better = score(&patrolling(), &CapabilityModel::virtual_robot(0.4, 0.01));
        let worse = score(&patrolling(), &CapabilityModel::virtual_robot(0.1, 0.20));
        assert!(negotiation_cost(better, 1.0, 10.0, 0.0) < negotiation_cost(worse, 1.0, 10.0, 0.0));
    }
}
