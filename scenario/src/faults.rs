//! The fault model: which messages are lost, delayed, duplicated or reordered, decided per
//! message and per receiver by the sender from a seeded generator.
//!
//! It is pure (no transport, no clock of its own): the bus calls it on every send, and the
//! allocation core's in-process simulation calls the very same code, so both see the same faults
//! for the same seed. Use it in three steps:
//!
//! 1. describe the faults as a [`FaultConfig`] (deserialised from a scenario's `[faults]` table,
//!    or built from CLI options with [`FaultConfig::from_options`]);
//! 2. [`FaultConfig::validate`] it into a [`FaultModel`] (typed errors name the offending field);
//! 3. each sending process makes one [`FaultInjector`] from the model, the run seed and its own
//!    id, and asks [`FaultInjector::plan`] for the fate of each message to each receiver.
//!
//! Choices (see docs/scenario-format.md, "Faults"):
//! - Rules combine: every rule that matches a message applies in order; any rule's loss drops
//!   it, latencies add up, a duplicate or reorder from any rule counts.
//! - Gilbert-Elliott state advances once per message on that (rule, receiver) link, not with
//!   time: the loss of a message depends on the state, then the state transitions.
//! - Jitter is symmetric around the fixed latency (uniform in `[-max, +max]` or normal with the
//!   given standard deviation) and the total is clamped at zero.
//! - Reordering holds a message back by `reorder_delay` (default 100 ms of sim time) so that
//!   later messages on the link overtake it.
//! - A partition cuts the messages between an agent inside the set and any participant outside
//!   it, both directions, during `[from, until)`. Partitioned messages count as dropped too.
//! - `--loss` and `--latency` apply to the agent-to-agent (coordination) kinds only: losing clock
//!   ticks, poses or scans would model a broken simulator rather than a lossy radio.

use std::fmt;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize, Serializer};

use crate::error::ScenarioError;
use crate::time::{SimDuration, SimTime, parse_duration};

/// Every kind of message that crosses a process boundary. The names are what users type in
/// fault filters; the discriminant is the wire `kind` field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u16)]
pub enum MessageKind {
    Clock = 0,
    TickDone = 1,
    Pose = 2,
    Scan = 3,
    Command = 4,
    Heartbeat = 5,
    /// The paper's task request (announce, with the announcer's own offer).
    TaskRequest = 6,
    Offer = 7,
    /// Acknowledgement / award to the winner.
    Ack = 8,
    /// "Not you": inform the losers who won.
    NotYou = 9,
    TaskComplete = 10,
    /// Idleness broadcast of the baselines.
    Idleness = 11,
    /// Bid of the auction baselines.
    Bid = 12,
    TargetReached = 13,
    Interference = 14,
}

impl MessageKind {
    /// How many kinds exist (the length of per-kind counter arrays).
    pub const COUNT: usize = 15;

    /// All kinds in discriminant order.
    pub const ALL: [MessageKind; MessageKind::COUNT] = [
        MessageKind::Clock,
        MessageKind::TickDone,
        MessageKind::Pose,
        MessageKind::Scan,
        MessageKind::Command,
        MessageKind::Heartbeat,
        MessageKind::TaskRequest,
        MessageKind::Offer,
        MessageKind::Ack,
        MessageKind::NotYou,
        MessageKind::TaskComplete,
        MessageKind::Idleness,
        MessageKind::Bid,
        MessageKind::TargetReached,
        MessageKind::Interference,
    ];

    /// The name users type in filters.
    pub const fn name(self) -> &'static str {
        match self {
            MessageKind::Clock => "clock",
            MessageKind::TickDone => "tick-done",
            MessageKind::Pose => "pose",
            MessageKind::Scan => "scan",
            MessageKind::Command => "command",
            MessageKind::Heartbeat => "heartbeat",
            MessageKind::TaskRequest => "announce",
            MessageKind::Offer => "offer",
            MessageKind::Ack => "ack",
            MessageKind::NotYou => "not-you",
            MessageKind::TaskComplete => "complete",
            MessageKind::Idleness => "idleness",
            MessageKind::Bid => "bid",
            MessageKind::TargetReached => "reached",
            MessageKind::Interference => "interference",
        }
    }

    /// The kind with this filter name, if any (group names such as `coordination` are not kinds:
    /// see [`KindSet::from_name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        MessageKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The kind with this wire discriminant, if any.
    pub fn from_u16(value: u16) -> Option<Self> {
        MessageKind::ALL.get(value as usize).copied()
    }

    /// Index into per-kind arrays.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Agent-to-agent messages (the "coordination" group).
    pub const fn is_coordination(self) -> bool {
        matches!(
            self,
            MessageKind::TaskRequest
                | MessageKind::Offer
                | MessageKind::Ack
                | MessageKind::NotYou
                | MessageKind::TaskComplete
                | MessageKind::Idleness
                | MessageKind::Bid
                | MessageKind::TargetReached
                | MessageKind::Interference
                | MessageKind::Heartbeat
        )
    }
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of message kinds as a bit mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct KindSet(u32);

impl KindSet {
    pub const EMPTY: KindSet = KindSet(0);
    pub const ALL: KindSet = KindSet((1 << MessageKind::COUNT) - 1);

    /// Every agent-to-agent kind (see [`MessageKind::is_coordination`]).
    pub fn coordination() -> KindSet {
        MessageKind::ALL.into_iter().filter(|k| k.is_coordination()).fold(KindSet::EMPTY, KindSet::with)
    }

    pub const fn with(self, kind: MessageKind) -> KindSet {
        KindSet(self.0 | 1 << kind as u32)
    }

    pub const fn contains(self, kind: MessageKind) -> bool {
        self.0 & (1 << kind as u32) != 0
    }

    /// A kind name or a group name (`coordination`, `all`).
    pub fn from_name(name: &str) -> Option<KindSet> {
        match name {
            "coordination" => Some(KindSet::coordination()),
            "all" => Some(KindSet::ALL),
            _ => MessageKind::from_name(name).map(|k| KindSet::EMPTY.with(k)),
        }
    }

    fn union(self, other: KindSet) -> KindSet {
        KindSet(self.0 | other.0)
    }
}

/// A duration as users write it: a string with a unit (`"50ms"`, `"1.5s"`, `"2m"`) or a bare
/// number of seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DurationSpec {
    Text(String),
    Seconds(f64),
}

impl DurationSpec {
    fn resolve(&self, field: &str) -> Result<SimDuration, ScenarioError> {
        match self {
            DurationSpec::Text(text) => {
                parse_duration(text).map_err(|problem| ScenarioError::value(field, problem))
            }
            DurationSpec::Seconds(s) if s.is_finite() && *s >= 0.0 => Ok(SimDuration::from_secs_f64(*s)),
            DurationSpec::Seconds(s) => Err(ScenarioError::value(
                field,
                format!("{s} is not a non-negative, finite number of seconds"),
            )),
        }
    }
}

impl From<SimDuration> for DurationSpec {
    fn from(d: SimDuration) -> Self {
        DurationSpec::Seconds(d.as_secs_f64())
    }
}

/// All the faults of a run: a list of rules (the `[faults]` table of a scenario file).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    #[serde(default)]
    pub rules: Vec<FaultRule>,
}

/// One rule: which messages it applies to, and what happens to them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultRule {
    /// Kind or group names (`ack`, `coordination`...); `None` means every kind.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kinds: Option<Vec<String>>,
    /// Sender ids the rule applies to; `None` means every sender.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub senders: Option<Vec<u32>>,
    /// Receiver ids the rule applies to; `None` means every receiver.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub receivers: Option<Vec<u32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<LossModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency: Option<Latency>,
    /// Probability that a delivered message arrives twice.
    #[serde(default)]
    pub duplicate: f64,
    /// Probability that a delivered message is held back by `reorder_delay`.
    #[serde(default)]
    pub reorder: f64,
    /// How long a reordered message is held back (default 100 ms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reorder_delay: Option<DurationSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub partitions: Vec<Partition>,
}

/// How messages are lost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LossModel {
    /// Each message is lost independently with probability `p`.
    Bernoulli { p: f64 },
    /// Bursty loss: a two-state (good/bad) Markov chain per link.
    GilbertElliott {
        p_good_to_bad: f64,
        p_bad_to_good: f64,
        #[serde(default)]
        loss_good: f64,
        #[serde(default = "one")]
        loss_bad: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// Latency added to a message: `fixed` plus optional jitter, never below zero.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Latency {
    pub fixed: DurationSpec,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<Jitter>,
}

/// Jitter around the fixed latency.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Jitter {
    /// Uniform in `[-max, +max]`.
    Uniform { max: DurationSpec },
    /// Normal with mean zero and standard deviation `std`.
    Normal { std: DurationSpec },
}

/// A set of agents cut off from everyone else during `[from, until)` (sim time).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    pub agents: Vec<u32>,
    pub from: DurationSpec,
    pub until: DurationSpec,
}

fn check_probability(field: &str, p: f64) -> Result<f64, ScenarioError> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(ScenarioError::value(field, format!("{p} is outside [0, 1]")))
    }
}

const DEFAULT_REORDER_DELAY: SimDuration = SimDuration::from_millis(100);

impl FaultConfig {
    /// No faults at all.
    pub fn none() -> Self {
        FaultConfig::default()
    }

    /// The harness's options: `--loss P` (every coordination message), `--ack-loss P`
    /// (acknowledgements only) and `--latency DUR[:JITTER]` (coordination messages, uniform
    /// jitter in `[-JITTER, +JITTER]`). Errors name the option.
    pub fn from_options(
        loss: Option<f64>,
        ack_loss: Option<f64>,
        latency: Option<&str>,
    ) -> Result<FaultConfig, ScenarioError> {
        let mut rules = Vec::new();
        if let Some(p) = loss {
            check_probability("--loss", p)?;
            rules.push(FaultRule {
                kinds: Some(vec!["coordination".into()]),
                loss: Some(LossModel::Bernoulli { p }),
                ..FaultRule::default()
            });
        }
        if let Some(p) = ack_loss {
            check_probability("--ack-loss", p)?;
            rules.push(FaultRule {
                kinds: Some(vec!["ack".into()]),
                loss: Some(LossModel::Bernoulli { p }),
                ..FaultRule::default()
            });
        }
        if let Some(text) = latency {
            let (fixed, jitter) = match text.split_once(':') {
                Some((f, j)) => (f, Some(j)),
                None => (text, None),
            };
            let fixed =
                parse_duration(fixed).map_err(|problem| ScenarioError::value("--latency", problem))?;
            let jitter = jitter
                .map(|j| parse_duration(j).map_err(|p| ScenarioError::value("--latency", p)))
                .transpose()?;
            rules.push(FaultRule {
                kinds: Some(vec!["coordination".into()]),
                latency: Some(Latency {
                    fixed: fixed.into(),
                    jitter: jitter.map(|max| Jitter::Uniform { max: max.into() }),
                }),
                ..FaultRule::default()
            });
        }
        Ok(FaultConfig { rules })
    }

    /// Check every value and compile the rules into a [`FaultModel`]. `prefix` is not needed:
    /// fields are named as in a scenario file, under `faults.`.
    pub fn validate(&self) -> Result<FaultModel, ScenarioError> {
        let rules = self
            .rules
            .iter()
            .enumerate()
            .map(|(i, rule)| rule.compile(&format!("faults.rules[{i}]")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(FaultModel { rules })
    }
}

impl FaultRule {
    fn compile(&self, at: &str) -> Result<CompiledRule, ScenarioError> {
        let kinds = match &self.kinds {
            None => KindSet::ALL,
            Some(names) if names.is_empty() => {
                return Err(ScenarioError::value(
                    &format!("{at}.kinds"),
                    "an empty list matches nothing (leave it out to match every kind)",
                ));
            }
            Some(names) => {
                let mut set = KindSet::EMPTY;
                for (j, name) in names.iter().enumerate() {
                    let kind = KindSet::from_name(name).ok_or_else(|| {
                        let known: Vec<&str> = MessageKind::ALL.iter().map(|k| k.name()).collect();
                        ScenarioError::value(
                            &format!("{at}.kinds[{j}]"),
                            format!(
                                "unknown message kind '{name}' (known: {}, coordination, all)",
                                known.join(", ")
                            ),
                        )
                    })?;
                    set = set.union(kind);
                }
                set
            }
        };
        let ids = |list: &Option<Vec<u32>>, field: &str| -> Result<Option<Vec<u32>>, _> {
            match list {
                None => Ok(None),
                Some(v) if v.is_empty() => Err(ScenarioError::value(
                    &format!("{at}.{field}"),
                    "an empty list matches nothing (leave it out to match everyone)",
                )),
                Some(v) => {
                    let mut v = v.clone();
                    v.sort_unstable();
                    v.dedup();
                    Ok(Some(v))
                }
            }
        };
        let senders = ids(&self.senders, "senders")?;
        let receivers = ids(&self.receivers, "receivers")?;
        let loss = match &self.loss {
            None => None,
            Some(LossModel::Bernoulli { p }) => {
                Some(CompiledLoss::Bernoulli(check_probability(&format!("{at}.loss.p"), *p)?))
            }
            Some(LossModel::GilbertElliott { p_good_to_bad, p_bad_to_good, loss_good, loss_bad }) => {
                let f = |name: &str, p: f64| check_probability(&format!("{at}.loss.{name}"), p);
                Some(CompiledLoss::GilbertElliott {
                    p_good_to_bad: f("p_good_to_bad", *p_good_to_bad)?,
                    p_bad_to_good: f("p_bad_to_good", *p_bad_to_good)?,
                    loss_good: f("loss_good", *loss_good)?,
                    loss_bad: f("loss_bad", *loss_bad)?,
                })
            }
        };
        let latency = match &self.latency {
            None => None,
            Some(l) => {
                let fixed = l.fixed.resolve(&format!("{at}.latency.fixed"))?;
                let jitter = match &l.jitter {
                    None => CompiledJitter::None,
                    Some(Jitter::Uniform { max }) => CompiledJitter::Uniform(
                        max.resolve(&format!("{at}.latency.jitter.max"))?.micros() as f64,
                    ),
                    Some(Jitter::Normal { std }) => CompiledJitter::Normal(
                        std.resolve(&format!("{at}.latency.jitter.std"))?.micros() as f64,
                    ),
                };
                Some((fixed, jitter))
            }
        };
        let duplicate = check_probability(&format!("{at}.duplicate"), self.duplicate)?;
        let reorder = check_probability(&format!("{at}.reorder"), self.reorder)?;
        let reorder_delay = match &self.reorder_delay {
            None => DEFAULT_REORDER_DELAY,
            Some(d) => d.resolve(&format!("{at}.reorder_delay"))?,
        };
        let mut partitions = Vec::with_capacity(self.partitions.len());
        for (j, p) in self.partitions.iter().enumerate() {
            let here = format!("{at}.partitions[{j}]");
            if p.agents.is_empty() {
                return Err(ScenarioError::value(
                    &format!("{here}.agents"),
                    "a partition needs at least one agent",
                ));
            }
            let from = p.from.resolve(&format!("{here}.from"))?;
            let until = p.until.resolve(&format!("{here}.until"))?;
            if until <= from {
                return Err(ScenarioError::value(
                    &format!("{here}.until"),
                    format!("the window [{from}, {until}) is empty: until must be after from"),
                ));
            }
            let mut agents = p.agents.clone();
            agents.sort_unstable();
            agents.dedup();
            partitions.push(CompiledPartition {
                agents,
                from: SimTime(from.micros()),
                until: SimTime(until.micros()),
            });
        }
        Ok(CompiledRule {
            kinds,
            senders,
            receivers,
            loss,
            latency,
            duplicate,
            reorder,
            reorder_delay,
            partitions,
        })
    }
}

/// A validated fault configuration, ready to make injectors from. Cheap to clone.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultModel {
    rules: Vec<CompiledRule>,
}

impl FaultModel {
    /// No faults at all.
    pub fn none() -> Self {
        FaultModel::default()
    }

    /// True when no rule exists, so every message is delivered untouched.
    pub fn is_empty(&self) -> bool {
        self.rules.is_empty()
    }
}

#[derive(Clone, Debug, PartialEq)]
struct CompiledRule {
    kinds: KindSet,
    senders: Option<Vec<u32>>,
    receivers: Option<Vec<u32>>,
    loss: Option<CompiledLoss>,
    latency: Option<(SimDuration, CompiledJitter)>,
    duplicate: f64,
    reorder: f64,
    reorder_delay: SimDuration,
    partitions: Vec<CompiledPartition>,
}

impl CompiledRule {
    fn matches(&self, kind: MessageKind, sender: u32, receiver: u32) -> bool {
        self.kinds.contains(kind)
            && self.senders.as_ref().is_none_or(|s| s.binary_search(&sender).is_ok())
            && self.receivers.as_ref().is_none_or(|r| r.binary_search(&receiver).is_ok())
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum CompiledLoss {
    Bernoulli(f64),
    GilbertElliott { p_good_to_bad: f64, p_bad_to_good: f64, loss_good: f64, loss_bad: f64 },
}

/// Jitter amplitude in microseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
enum CompiledJitter {
    None,
    Uniform(f64),
    Normal(f64),
}

#[derive(Clone, Debug, PartialEq)]
struct CompiledPartition {
    agents: Vec<u32>,
    from: SimTime,
    until: SimTime,
}

impl CompiledPartition {
    fn cuts(&self, sender: u32, receiver: u32, now: SimTime) -> bool {
        now >= self.from
            && now < self.until
            && self.agents.binary_search(&sender).is_ok() != self.agents.binary_search(&receiver).is_ok()
    }
}

/// What happens to one message on its way to one receiver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Delivery {
    Drop,
    /// Deliver `copies` (1, or 2 when duplicated) after `extra_delay` of sim time on top of the
    /// normal delivery time.
    Deliver {
        extra_delay: SimDuration,
        copies: u8,
    },
}

/// Counts of what the injector decided, for one kind or in total. `sent` counts planned
/// (message, receiver) deliveries, `dropped` includes `partitioned`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KindCounts {
    pub sent: u64,
    pub dropped: u64,
    pub delayed: u64,
    pub duplicated: u64,
    pub reordered: u64,
    pub partitioned: u64,
}

impl KindCounts {
    fn add(&mut self, other: &KindCounts) {
        self.sent += other.sent;
        self.dropped += other.dropped;
        self.delayed += other.delayed;
        self.duplicated += other.duplicated;
        self.reordered += other.reordered;
        self.partitioned += other.partitioned;
    }
}

/// Every injected fault, in total and per kind. Serialises as the total's fields plus a
/// `per_kind` object keyed by kind name (kinds with nothing sent are left out).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FaultCounters {
    pub total: KindCounts,
    pub per_kind: [KindCounts; MessageKind::COUNT],
}

impl FaultCounters {
    pub fn kind(&self, kind: MessageKind) -> &KindCounts {
        &self.per_kind[kind.index()]
    }

    /// Add another process's counters (the harness sums them over a run).
    pub fn merge(&mut self, other: &FaultCounters) {
        self.total.add(&other.total);
        for (mine, theirs) in self.per_kind.iter_mut().zip(other.per_kind.iter()) {
            mine.add(theirs);
        }
    }
}

impl Serialize for FaultCounters {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        struct PerKind<'a>(&'a [KindCounts; MessageKind::COUNT]);
        impl Serialize for PerKind<'_> {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                let mut map = serializer.serialize_map(None)?;
                for kind in MessageKind::ALL {
                    let c = &self.0[kind.index()];
                    if c.sent > 0 {
                        map.serialize_entry(kind.name(), c)?;
                    }
                }
                map.end()
            }
        }
        let t = &self.total;
        let mut map = serializer.serialize_map(Some(7))?;
        map.serialize_entry("sent", &t.sent)?;
        map.serialize_entry("dropped", &t.dropped)?;
        map.serialize_entry("delayed", &t.delayed)?;
        map.serialize_entry("duplicated", &t.duplicated)?;
        map.serialize_entry("reordered", &t.reordered)?;
        map.serialize_entry("partitioned", &t.partitioned)?;
        map.serialize_entry("per_kind", &PerKind(&self.per_kind))?;
        map.end()
    }
}

/// Decides the fate of each message a sender sends. One per sending process (or per simulated
/// agent in-process). Deterministic given the model, the seed, the sender id and the sequence of
/// `plan` calls: a sender should plan its receivers in ascending id order.
#[derive(Clone, Debug)]
pub struct FaultInjector {
    model: FaultModel,
    sender: u32,
    rng: ChaCha8Rng,
    /// Gilbert-Elliott state per rule, indexed by receiver id: true = bad.
    bad_state: Vec<Vec<bool>>,
    counters: FaultCounters,
}

impl FaultInjector {
    /// An injector for `sender`, drawing from a stream derived from `run_seed` and the sender id
    /// (each sender has its own ChaCha8 stream, so adding a sender changes no one else's faults).
    pub fn new(model: &FaultModel, run_seed: u64, sender: u32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(run_seed);
        rng.set_stream(u64::from(sender));
        FaultInjector {
            model: model.clone(),
            sender,
            rng,
            bad_state: vec![Vec::new(); model.rules.len()],
            counters: FaultCounters::default(),
        }
    }

    /// The sender id this injector decides for.
    pub fn sender(&self) -> u32 {
        self.sender
    }

    /// Decide the fate of one message of `kind` to `receiver`, sent at sim time `now`.
    pub fn plan(&mut self, kind: MessageKind, receiver: u32, now: SimTime) -> Delivery {
        let mut dropped = false;
        let mut partitioned = false;
        let mut delay_us: u64 = 0;
        let mut copies = 1u8;
        let mut reordered = false;
        for (r, rule) in self.model.rules.iter().enumerate() {
            if !rule.matches(kind, self.sender, receiver) {
                continue;
            }
            if rule.partitions.iter().any(|p| p.cuts(self.sender, receiver, now)) {
                partitioned = true;
                dropped = true;
            }
            match rule.loss {
                None => {}
                Some(CompiledLoss::Bernoulli(p)) => dropped |= draw(&mut self.rng, p),
                Some(CompiledLoss::GilbertElliott { p_good_to_bad, p_bad_to_good, loss_good, loss_bad }) => {
                    let states = &mut self.bad_state[r];
                    let link = receiver as usize;
                    if states.len() <= link {
                        states.resize(link + 1, false);
                    }
                    let bad = states[link];
                    dropped |= draw(&mut self.rng, if bad { loss_bad } else { loss_good });
                    states[link] = if bad {
                        !draw(&mut self.rng, p_bad_to_good)
                    } else {
                        draw(&mut self.rng, p_good_to_bad)
                    };
                }
            }
            if let Some((fixed, jitter)) = rule.latency {
                let offset = match jitter {
                    CompiledJitter::None => 0.0,
                    CompiledJitter::Uniform(max) => (self.rng.random::<f64>() * 2.0 - 1.0) * max,
                    CompiledJitter::Normal(std) => {
                        let z: f64 = StandardNormal.sample(&mut self.rng);
                        z * std
                    }
                };
                let total = (fixed.micros() as f64 + offset).round().max(0.0);
                delay_us = delay_us.saturating_add(total as u64);
            }
            if draw(&mut self.rng, rule.duplicate) {
                copies = 2;
            }
            if draw(&mut self.rng, rule.reorder) {
                reordered = true;
                delay_us = delay_us.saturating_add(rule.reorder_delay.micros());
            }
        }

        let c = &mut self.counters;
        let per_kind = &mut c.per_kind[kind.index()];
        c.total.sent += 1;
        per_kind.sent += 1;
        if dropped {
            c.total.dropped += 1;
            per_kind.dropped += 1;
            if partitioned {
                c.total.partitioned += 1;
                per_kind.partitioned += 1;
            }
            return Delivery::Drop;
        }
        if delay_us > 0 {
            c.total.delayed += 1;
            per_kind.delayed += 1;
        }
        if copies > 1 {
            c.total.duplicated += 1;
            per_kind.duplicated += 1;
        }
        if reordered {
            c.total.reordered += 1;
            per_kind.reordered += 1;
        }
        Delivery::Deliver { extra_delay: SimDuration(delay_us), copies }
    }

    /// Everything decided so far.
    pub fn counters(&self) -> &FaultCounters {
        &self.counters
    }
}

/// True with probability `p`; draws nothing when the outcome is certain, so rules with a zero
/// probability do not shift the stream.
fn draw(rng: &mut ChaCha8Rng, p: f64) -> bool {
    if p <= 0.0 {
        false
    } else if p >= 1.0 {
        true
    } else {
        rng.random::<f64>() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(toml_text: &str) -> FaultModel {
        let config: FaultConfig = toml::from_str(toml_text).expect("toml");
        config.validate().expect("valid")
    }

    fn error(toml_text: &str) -> String {
        let config: FaultConfig = toml::from_str(toml_text).expect("toml");
        config.validate().expect_err("must be rejected").to_string()
    }

    const T0: SimTime = SimTime(0);

    #[test]
    fn kind_names_round_trip() {
        for kind in MessageKind::ALL {
            assert_eq!(MessageKind::from_name(kind.name()), Some(kind));
            assert_eq!(MessageKind::from_u16(kind as u16), Some(kind));
        }
        assert_eq!(MessageKind::from_name("acks"), None);
        assert!(KindSet::from_name("coordination").unwrap().contains(MessageKind::Ack));
        assert!(!KindSet::from_name("coordination").unwrap().contains(MessageKind::Clock));
    }

    #[test]
    fn no_rules_deliver_everything_untouched() {
        let mut inj = FaultInjector::new(&FaultModel::none(), 1, 0);
        for r in 0..100 {
            assert_eq!(
                inj.plan(MessageKind::Offer, r, T0),
                Delivery::Deliver { extra_delay: SimDuration::ZERO, copies: 1 }
            );
        }
        assert_eq!(inj.counters().total.sent, 100);
        assert_eq!(inj.counters().total.dropped, 0);
    }

    #[test]
    fn bernoulli_loss_rate_within_tolerance() {
        let m = model("[[rules]]\nloss = { model = \"bernoulli\", p = 0.3 }\n");
        let mut inj = FaultInjector::new(&m, 42, 3);
        let n = 100_000;
        let dropped = (0..n).filter(|_| inj.plan(MessageKind::Offer, 1, T0) == Delivery::Drop).count();
        let rate = dropped as f64 / n as f64;
        // Standard deviation of the rate is sqrt(0.3*0.7/1e5) ~ 0.0014: 5 sigma.
        assert!((rate - 0.3).abs() < 0.0075, "rate {rate}");
        assert_eq!(inj.counters().total.dropped, dropped as u64);
        assert_eq!(inj.counters().kind(MessageKind::Offer).dropped, dropped as u64);
    }

    #[test]
    fn gilbert_elliott_loss_comes_in_bursts() {
        let m = model(
            "[[rules]]\nloss = { model = \"gilbert-elliott\", p_good_to_bad = 0.02, p_bad_to_good = 0.25 }\n",
        );
        let mut inj = FaultInjector::new(&m, 7, 0);
        let (mut bursts, mut lost, mut run) = (0u64, 0u64, 0u64);
        for _ in 0..100_000 {
            if inj.plan(MessageKind::Ack, 5, T0) == Delivery::Drop {
                run += 1;
                lost += 1;
            } else if run > 0 {
                bursts += 1;
                run = 0;
            }
        }
        let mean_burst = lost as f64 / bursts as f64;
        // With loss_bad = 1 and loss_good = 0 a burst is a stay in the bad state: mean 1/0.25.
        assert!((mean_burst - 4.0).abs() < 0.4, "mean burst {mean_burst}");
        // Stationary loss rate p_gb / (p_gb + p_bg) = 0.02 / 0.27.
        let rate = lost as f64 / 100_000.0;
        assert!((rate - 0.02 / 0.27).abs() < 0.01, "rate {rate}");
    }

    #[test]
    fn gilbert_elliott_state_is_per_link() {
        let m = model(
            "[[rules]]\nloss = { model = \"gilbert-elliott\", p_good_to_bad = 1.0, p_bad_to_good = 0.0 }\n",
        );
        let mut inj = FaultInjector::new(&m, 7, 0);
        // First message on each link is in the good state, every later one in the bad state.
        assert_ne!(inj.plan(MessageKind::Ack, 1, T0), Delivery::Drop);
        assert_ne!(inj.plan(MessageKind::Ack, 2, T0), Delivery::Drop);
        assert_eq!(inj.plan(MessageKind::Ack, 1, T0), Delivery::Drop);
        assert_eq!(inj.plan(MessageKind::Ack, 2, T0), Delivery::Drop);
    }

    #[test]
    fn same_seed_same_faults_other_seed_or_sender_other_faults() {
        let m = model(
            "[[rules]]\nloss = { model = \"bernoulli\", p = 0.5 }\nduplicate = 0.1\n\
             latency = { fixed = \"10ms\", jitter = { model = \"normal\", std = \"5ms\" } }\n",
        );
        let run = |seed, sender| {
            let mut inj = FaultInjector::new(&m, seed, sender);
            (0..1000).map(|i| inj.plan(MessageKind::Offer, i % 7, T0)).collect::<Vec<_>>()
        };
        assert_eq!(run(1, 2), run(1, 2));
        assert_ne!(run(1, 2), run(2, 2));
        assert_ne!(run(1, 2), run(1, 3));
    }

    #[test]
    fn latency_is_never_negative_and_has_the_right_mean() {
        let m = model(
            "[[rules]]\nlatency = { fixed = \"1ms\", jitter = { model = \"normal\", std = \"5ms\" } }\n",
        );
        let mut inj = FaultInjector::new(&m, 9, 0);
        let mut zero = 0;
        for _ in 0..10_000 {
            match inj.plan(MessageKind::Offer, 1, T0) {
                Delivery::Deliver { extra_delay, .. } => {
                    // u64 cannot be negative: clamping shows as many exact zeros.
                    if extra_delay == SimDuration::ZERO {
                        zero += 1;
                    }
                    assert!(extra_delay.micros() < 40_000);
                }
                Delivery::Drop => panic!("no loss configured"),
            }
        }
        // P(N(1ms, 5ms) < 0) ~ 0.42.
        assert!((3_800..4_600).contains(&zero), "{zero} clamped");

        let m = model(
            "[[rules]]\nlatency = { fixed = 0.05, jitter = { model = \"uniform\", max = \"10ms\" } }\n",
        );
        let mut inj = FaultInjector::new(&m, 9, 0);
        let mut sum = 0u64;
        for _ in 0..10_000 {
            let Delivery::Deliver { extra_delay, .. } = inj.plan(MessageKind::Offer, 1, T0) else {
                panic!("no loss configured")
            };
            assert!((40_000..=60_000).contains(&extra_delay.micros()), "{extra_delay}");
            sum += extra_delay.micros();
        }
        assert!((sum as f64 / 10_000.0 - 50_000.0).abs() < 300.0);
    }

    #[test]
    fn ack_only_filter_touches_acks_only() {
        let config = FaultConfig::from_options(None, Some(1.0), None).unwrap();
        let mut inj = FaultInjector::new(&config.validate().unwrap(), 1, 0);
        for kind in MessageKind::ALL {
            let d = inj.plan(kind, 1, T0);
            if kind == MessageKind::Ack {
                assert_eq!(d, Delivery::Drop);
            } else {
                assert_eq!(d, Delivery::Deliver { extra_delay: SimDuration::ZERO, copies: 1 });
            }
        }
        assert_eq!(inj.counters().total.dropped, 1);
    }

    #[test]
    fn link_filters_select_sender_and_receiver() {
        let m = model(
            "[[rules]]\nsenders = [1]\nreceivers = [2, 3]\nloss = { model = \"bernoulli\", p = 1.0 }\n",
        );
        let mut from1 = FaultInjector::new(&m, 1, 1);
        let mut from0 = FaultInjector::new(&m, 1, 0);
        assert_eq!(from1.plan(MessageKind::Offer, 2, T0), Delivery::Drop);
        assert_eq!(from1.plan(MessageKind::Offer, 3, T0), Delivery::Drop);
        assert_ne!(from1.plan(MessageKind::Offer, 4, T0), Delivery::Drop);
        assert_ne!(from0.plan(MessageKind::Offer, 2, T0), Delivery::Drop);
    }

    #[test]
    fn partitions_cut_both_directions_inside_the_window_only() {
        let m = model("[[rules]]\n[[rules.partitions]]\nagents = [0, 1]\nfrom = \"10s\"\nuntil = \"20s\"\n");
        let inside = SimTime::from_secs_f64(15.0);
        let mut a0 = FaultInjector::new(&m, 1, 0);
        let mut a2 = FaultInjector::new(&m, 1, 2);
        assert_eq!(a0.plan(MessageKind::Offer, 2, inside), Delivery::Drop);
        assert_eq!(a2.plan(MessageKind::Offer, 0, inside), Delivery::Drop);
        assert_ne!(a0.plan(MessageKind::Offer, 1, inside), Delivery::Drop);
        assert_ne!(a2.plan(MessageKind::Offer, 3, inside), Delivery::Drop);
        assert_ne!(a0.plan(MessageKind::Offer, 2, SimTime::from_secs_f64(20.0)), Delivery::Drop);
        assert_ne!(a0.plan(MessageKind::Offer, 2, SimTime::from_secs_f64(9.9)), Delivery::Drop);
        assert_eq!(a0.counters().total.partitioned, 1);
        assert_eq!(a0.counters().total.dropped, 1);
    }

    #[test]
    fn duplicate_and_reorder_are_counted() {
        let m = model("[[rules]]\nduplicate = 1.0\nreorder = 1.0\nreorder_delay = \"250ms\"\n");
        let mut inj = FaultInjector::new(&m, 1, 0);
        assert_eq!(
            inj.plan(MessageKind::Bid, 1, T0),
            Delivery::Deliver { extra_delay: SimDuration::from_millis(250), copies: 2 }
        );
        let c = inj.counters().total;
        assert_eq!((c.duplicated, c.reordered, c.delayed), (1, 1, 1));
    }

    #[test]
    fn invalid_values_are_rejected_naming_the_field() {
        let cases = [
            (
                "[[rules]]\n[[rules]]\n[[rules]]\nloss = { model = \"bernoulli\", p = 1.5 }\n",
                "faults.rules[2].loss.p: 1.5 is outside [0, 1]",
            ),
            (
                "[[rules]]\nloss = { model = \"gilbert-elliott\", p_good_to_bad = -0.1, p_bad_to_good = 0.5 }\n",
                "faults.rules[0].loss.p_good_to_bad: -0.1 is outside [0, 1]",
            ),
            ("[[rules]]\nduplicate = 2.0\n", "faults.rules[0].duplicate: 2 is outside [0, 1]"),
            ("[[rules]]\nreorder = nan\n", "faults.rules[0].reorder: NaN is outside [0, 1]"),
            (
                "[[rules]]\nkinds = [\"ack\", \"acks\"]\n",
                "faults.rules[0].kinds[1]: unknown message kind 'acks'",
            ),
            ("[[rules]]\nkinds = []\n", "faults.rules[0].kinds: an empty list"),
            ("[[rules]]\nlatency = { fixed = \"-5ms\" }\n", "faults.rules[0].latency.fixed: '-5ms'"),
            ("[[rules]]\nlatency = { fixed = -0.5 }\n", "faults.rules[0].latency.fixed: -0.5 is not"),
            ("[[rules]]\nlatency = { fixed = inf }\n", "faults.rules[0].latency.fixed: inf is not"),
            (
                "[[rules]]\nlatency = { fixed = \"1s\", jitter = { model = \"normal\", std = \"-1s\" } }\n",
                "faults.rules[0].latency.jitter.std:",
            ),
            (
                "[[rules]]\n[[rules.partitions]]\nagents = [1]\nfrom = \"20s\"\nuntil = \"10s\"\n",
                "faults.rules[0].partitions[0].until: the window",
            ),
            (
                "[[rules]]\n[[rules.partitions]]\nagents = []\nfrom = \"1s\"\nuntil = \"10s\"\n",
                "faults.rules[0].partitions[0].agents:",
            ),
        ];
        for (text, expected) in cases {
            let message = error(text);
            assert!(message.starts_with(expected), "{message:?} should start with {expected:?}");
        }
    }

    #[test]
    fn unknown_fields_are_rejected_by_the_parser() {
        assert!(toml::from_str::<FaultConfig>("[[rules]]\nlos = 0.3\n").is_err());
        assert!(toml::from_str::<FaultConfig>("[[rules]]\nloss = { model = \"pareto\" }\n").is_err());
    }

    #[test]
    fn cli_options_are_checked_and_named() {
        let e = FaultConfig::from_options(Some(1.2), None, None).unwrap_err();
        assert_eq!(e.to_string(), "--loss: 1.2 is outside [0, 1]");
        let e = FaultConfig::from_options(None, Some(-0.2), None).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("--ack-loss"));
        let e = FaultConfig::from_options(None, None, Some("-5ms")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("--latency"));
        let e = FaultConfig::from_options(None, None, Some("5ms:x")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("--latency"));
        let c = FaultConfig::from_options(Some(0.1), Some(0.5), Some("50ms:10ms")).unwrap();
        assert_eq!(c.rules.len(), 3);
        let m = c.validate().unwrap();
        let mut inj = FaultInjector::new(&m, 3, 0);
        // Clock ticks are never touched by the CLI options.
        for _ in 0..1000 {
            assert_eq!(
                inj.plan(MessageKind::Clock, 1, T0),
                Delivery::Deliver { extra_delay: SimDuration::ZERO, copies: 1 }
            );
        }
    }

    #[test]
    fn config_round_trips_through_json_and_counters_serialise() {
        let c = FaultConfig::from_options(Some(0.1), Some(0.5), Some("50ms:10ms")).unwrap();
        let text = serde_json::to_string(&c).unwrap();
        let back: FaultConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back.validate().unwrap(), c.validate().unwrap());

        let mut inj = FaultInjector::new(&back.validate().unwrap(), 3, 0);
        inj.plan(MessageKind::Ack, 1, T0);
        let mut total = FaultCounters::default();
        total.merge(inj.counters());
        total.merge(inj.counters());
        let json = serde_json::to_value(&total).unwrap();
        assert_eq!(json["sent"], 2);
        assert_eq!(json["per_kind"]["ack"]["sent"], 2);
        assert!(json["per_kind"].get("offer").is_none());
    }
}
