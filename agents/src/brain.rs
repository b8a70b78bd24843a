//! What an agent decides with: its strategy and everything it was built from. Its own module
//! because both the per-tick core ([`crate::core`]) and the route it follows ([`crate::route`])
//! act on it.

use allocation::Strategy;
use allocation::graph::CsrGraph;

use crate::gridpath::GridPlanner;
use crate::nav::Limits;
use crate::router::Router;

/// The strategy and everything it was built from.
pub struct Brain {
    pub strategy: Box<dyn Strategy>,
    pub graph: CsrGraph,
    pub limits: Limits,
    /// Plans each leg on the static occupancy map (graph edges are not straight lines).
    pub planner: GridPlanner,
    /// The baselines' routing memory of blocked edges (None for SAUDE, which routes itself).
    pub router: Option<Router>,
}
