//! The four methods by name, and one constructor for any of them behind [`Strategy`].

use std::fmt;
use std::str::FromStr;

use crate::capability::CapabilityScore;
use crate::dtag::Dtag;
use crate::graph::CsrGraph;
use crate::message::AgentId;
use crate::method_params::MethodParams;
use crate::saude::Saude;
use crate::ssi::{BidRule, Ssi};
use crate::strategy::Strategy;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    Saude,
    Dtap,
    Dtas,
    Dtag,
}

impl Method {
    /// In the paper's Table 3 column order.
    pub const ALL: [Method; 4] = [Method::Saude, Method::Dtap, Method::Dtas, Method::Dtag];

    pub fn name(self) -> &'static str {
        match self {
            Method::Saude => "saude",
            Method::Dtap => "dtap",
            Method::Dtas => "dtas",
            Method::Dtag => "dtag",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown method name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownMethod(pub String);

impl fmt::Display for UnknownMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown method '{}' (expected saude, dtag, dtap or dtas)", self.0)
    }
}

impl std::error::Error for UnknownMethod {}

impl FromStr for Method {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s.trim().to_ascii_lowercase())
            .ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

/// Everything needed to build one agent's strategy.
#[derive(Clone, Debug)]
pub struct AgentSetup {
    pub id: AgentId,
    pub n_agents: u32,
    /// The patrol graph with the map's costs.
    pub graph: CsrGraph,
    pub start: u32,
    /// Nominal velocity, m/s (SAUDE converts path costs to travel time with it).
    pub velocity: f64,
    /// Eq. 5/6 capability sums (SAUDE only).
    pub score: CapabilityScore,
    /// Every method's parameters; `build` takes the section of the method it builds.
    pub params: MethodParams,
}

/// Build `method` for one agent.
pub fn build(method: Method, s: AgentSetup) -> Box<dyn Strategy> {
    match method {
        Method::Saude => {
            Box::new(Saude::new(s.id, s.n_agents, s.graph, s.start, s.velocity, s.score, s.params.saude))
        }
        Method::Dtag => Box::new(Dtag::new(s.id, s.graph, s.start, s.params.dtag)),
        Method::Dtap => Box::new(Ssi::new(s.id, s.graph, s.start, BidRule::Partition, s.params.dtap)),
        Method::Dtas => Box::new(Ssi::new(s.id, s.graph, s.start, BidRule::Tour, s.params.dtas)),
    }
}
