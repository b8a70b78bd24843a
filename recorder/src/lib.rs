//! The trial recorder: a participant of a trial's bus that subscribes like any other and writes
//! what it hears, with the scenario and the world's own result files, to `run.mcap` (MCAP, LZ4
//! chunks) through the Foxglove SDK, in Foxglove's well-known message types, on sim-time
//! timestamps.
//!
//! - [`convert`]: pure conversions (scenario, wire types -> `foxglove::messages`).
//! - [`live`]: the bus side, run on its own thread by [`start`]: poses at every control tick
//!   (from the world's observer queue, [`bus::services::OBSERVER_POSES`]), every coordination
//!   and idleness sample (shared services and every agent's direct lane), scans in `full` mode;
//!   robots the world drops or takes back become events; people at every control tick (from
//!   [`bus::services::OBSERVER_PEOPLE`]) when the scenario has any. It never holds the lockstep clock: it
//!   drains its queues every [`live::POLL`] and counts every sample a full queue lost.
//! - [`read`]: a finished `run.mcap` read back into plain data (trajectories, walls, people,
//!   events, idleness) for the report's map figure and replay page.
//! - [`after`]: what the world and agents write at the end (visits, goal logs, fault counters)
//!   and what the harness knows (kills, deaths), added when the trial is over; then the file is
//!   closed and `recording.json` written (per-topic message counts, samples missed).
//! - [`serve`]: the live view (`run --live`), a Foxglove WebSocket server whose context the
//!   trial's channels are created on, so the server is a second sink beside the file.
//!
//! The channel list (topic, schema, rate) is in docs/results-format.md.

pub mod after;
pub mod convert;
pub mod live;
pub mod read;
pub mod serve;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use foxglove::messages::{FrameTransforms, Grid, LaserScan, Log, SceneUpdate};
use foxglove::{Channel, Context, Encode, McapCompression, McapWriteOptions, McapWriter, McapWriterHandle};

pub use after::TrialEnd;

/// What a trial records (`--record`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RecordMode {
    Off,
    /// Everything but the range scans.
    #[default]
    Light,
    /// With every robot's range scans at [`RecordSetup::scan_hz`].
    Full,
}

impl RecordMode {
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "off" => Ok(RecordMode::Off),
            "light" => Ok(RecordMode::Light),
            "full" => Ok(RecordMode::Full),
            other => Err(format!("'{other}' is not a recording mode: off, light or full")),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            RecordMode::Off => "off",
            RecordMode::Light => "light",
            RecordMode::Full => "full",
        }
    }
}

/// Scans recorded per robot and second of sim time in `full` mode unless a scenario says
/// otherwise: enough to see what a robot saw, a small share of the sensor's 10 Hz.
pub const DEFAULT_SCAN_HZ: f64 = 2.0;

/// The recording's file name in the trial folder.
pub const FILE: &str = "run.mcap";

/// Everything the recorder of one trial needs.
#[derive(Clone, Debug)]
pub struct RecordSetup {
    pub run_id: u64,
    pub team: usize,
    pub mode: RecordMode,
    pub scenario: Arc<scenario::spec::Scenario>,
    /// The trial folder (`run.mcap` and `recording.json` go there; the world's and agents'
    /// result files are read from there at the end).
    pub dir: PathBuf,
    pub scan_hz: f64,
    /// The run's live server (`run --live`), or none; the trial is named to viewers by `name`.
    pub live: Option<(Arc<serve::LiveServer>, String)>,
}

/// One topic: its channel and how many messages went on it (the MCAP statistics say the same;
/// `recording.json` and the harness read this).
pub(crate) struct Topic<T: Encode> {
    channel: Channel<T>,
    pub(crate) messages: u64,
    /// Live runs, topics written once or rarely: where its newest message is kept for viewers
    /// that subscribe later.
    latch: Option<Arc<serve::Latch>>,
}

impl<T: Encode> Topic<T> {
    fn new(ctx: &Arc<Context>, topic: &str) -> Self {
        Topic { channel: ctx.channel_builder(topic).build::<T>(), messages: 0, latch: None }
    }

    /// A topic whose newest message a late viewer gets on subscribing (live runs only).
    fn latched(ctx: &Arc<Context>, topic: &str, live: Option<&serve::LiveTrial>) -> Self {
        Topic { latch: live.map(|l| l.latch.clone()), ..Topic::new(ctx, topic) }
    }

    pub(crate) fn log(&mut self, msg: &T, log_time_ns: u64) {
        // Kept before it is sent: a viewer subscribing in between gets it twice, never not at all.
        if let Some(latch) = &self.latch {
            latch.keep(self.channel.id(), msg, log_time_ns);
        }
        self.channel.log_with_time(msg, log_time_ns);
        self.messages += 1;
    }

    fn topic(&self) -> &str {
        self.channel.topic()
    }
}

/// The open file and its topics (the part of a recorder that outlives the bus thread).
pub(crate) struct Writer {
    _ctx: Arc<Context>,
    handle: McapWriterHandle<BufWriter<File>>,
    pub(crate) map: Topic<Grid>,
    pub(crate) graph: Topic<SceneUpdate>,
    pub(crate) robots: Topic<SceneUpdate>,
    pub(crate) walls: Topic<SceneUpdate>,
    pub(crate) people: Topic<SceneUpdate>,
    pub(crate) tf: Topic<FrameTransforms>,
    pub(crate) coordination: Topic<Log>,
    pub(crate) events: Topic<Log>,
    pub(crate) goals: Topic<Log>,
    pub(crate) visits: Topic<Log>,
    pub(crate) idleness: Topic<SceneUpdate>,
    /// One per robot in `full` mode, none otherwise.
    pub(crate) scans: Vec<Topic<LaserScan>>,
    /// Live runs: the trial's hold on the server, dropped after `handle` (its channels are
    /// unadvertised once the file is complete).
    _live: Option<serve::LiveTrial>,
}

impl Writer {
    fn create(setup: &RecordSetup) -> Result<Writer, String> {
        let path = setup.dir.join(FILE);
        let _ = std::fs::remove_file(&path);
        // Live: the channels go on the server's context, so the server sinks them as the file does.
        let mut live = setup.live.as_ref().map(|(server, name)| server.begin_trial(name));
        let ctx = live.as_ref().map_or_else(Context::new, |l| l.context().clone());
        let options = McapWriteOptions::new().compression(Some(McapCompression::Lz4));
        let handle = McapWriter::with_options(options)
            .context(&ctx)
            .create_new_buffered_file(&path)
            .map_err(|e| format!("{}: cannot create the recording: {e}", path.display()))?;
        let scans = match setup.mode {
            RecordMode::Full => {
                (0..setup.team).map(|k| Topic::new(&ctx, &format!("/robot_{k}/scan"))).collect()
            }
            _ => Vec::new(),
        };
        let l = live.as_ref();
        let mut writer = Writer {
            map: Topic::latched(&ctx, "/map", l),
            graph: Topic::latched(&ctx, "/graph", l),
            robots: Topic::latched(&ctx, "/robots", l),
            walls: Topic::latched(&ctx, "/walls", l),
            people: Topic::new(&ctx, "/people"),
            tf: Topic::new(&ctx, "/tf"),
            coordination: Topic::new(&ctx, "/coordination"),
            events: Topic::new(&ctx, "/events"),
            goals: Topic::new(&ctx, "/goals"),
            visits: Topic::new(&ctx, "/visits"),
            idleness: Topic::new(&ctx, "/idleness"),
            scans,
            _ctx: ctx,
            handle,
            _live: None,
        };
        if let Some(l) = &mut live {
            l.topics = writer.counts().into_keys().collect();
        }
        writer._live = live;
        Ok(writer)
    }

    /// Per-topic message counts.
    pub(crate) fn counts(&self) -> BTreeMap<String, u64> {
        let mut counts = BTreeMap::new();
        let mut put = |topic: &str, n: u64| {
            counts.insert(topic.to_string(), n);
        };
        put(self.map.topic(), self.map.messages);
        put(self.graph.topic(), self.graph.messages);
        put(self.robots.topic(), self.robots.messages);
        put(self.walls.topic(), self.walls.messages);
        put(self.people.topic(), self.people.messages);
        put(self.tf.topic(), self.tf.messages);
        put(self.coordination.topic(), self.coordination.messages);
        put(self.events.topic(), self.events.messages);
        put(self.goals.topic(), self.goals.messages);
        put(self.visits.topic(), self.visits.messages);
        put(self.idleness.topic(), self.idleness.messages);
        for s in &self.scans {
            put(s.topic(), s.messages);
        }
        counts
    }

    fn close(self) -> Result<(), String> {
        self.handle.close().map(|_| ()).map_err(|e| format!("cannot finish the recording: {e}"))
    }
}

/// Samples the recorder's queues lost before it read them (all zero in a complete recording).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Missed {
    /// Control ticks whose poses it never saw.
    pub poses: u64,
    pub coordination: u64,
    pub idleness: u64,
    /// Control ticks whose people it never saw (scenarios with people).
    pub people: u64,
    /// Scan periods of a robot with no scan recorded (`full` only).
    pub scans: u64,
}

impl Missed {
    pub fn total(&self) -> u64 {
        self.poses + self.coordination + self.idleness + self.people + self.scans
    }
}

/// What a finished recording holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RecordReport {
    pub file: String,
    pub mode: &'static str,
    pub bytes: u64,
    /// Messages per topic.
    pub channels: BTreeMap<String, u64>,
    pub missed: Missed,
    /// Whether the agents' direct lanes (unicasts) were recorded ([`live::reads_direct_lanes`]).
    pub direct_lanes: bool,
}

/// A recorder running on its own thread for one trial.
pub struct Recording {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<(Writer, Missed), String>>>,
    setup: RecordSetup,
}

/// Start recording a trial: opens the bus node and every subscription, writes the static
/// topics, and returns once it is subscribed (start the world after this, so nothing it
/// publishes is missed). `None` for [`RecordMode::Off`].
pub fn start(setup: RecordSetup) -> Result<Option<Recording>, String> {
    if setup.mode == RecordMode::Off {
        return Ok(None);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let thread = {
        let (setup, stop) = (setup.clone(), stop.clone());
        std::thread::Builder::new()
            .name(format!("recorder-{}", setup.run_id))
            .spawn(move || live::run(&setup, &stop, ready_tx))
            .map_err(|e| format!("cannot start the recorder thread: {e}"))?
    };
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(Some(Recording { stop, thread: Some(thread), setup })),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(e)
        }
        Err(_) => Err(match thread.join() {
            Ok(Err(e)) => e,
            _ => "the recorder thread ended before it was subscribed".into(),
        }),
    }
}

impl Recording {
    /// Stop listening (after the trial's processes are gone), add what the trial's files and the
    /// harness say, close the file and write `recording.json`.
    pub fn finish(mut self, end: &TrialEnd) -> Result<RecordReport, String> {
        self.stop.store(true, Ordering::SeqCst);
        let thread = self.thread.take().ok_or("the recorder was finished twice")?;
        let (mut writer, missed) =
            thread.join().map_err(|_| "the recorder thread panicked".to_string())??;
        after::add(&mut writer, &self.setup, end);
        let channels = writer.counts();
        writer.close()?;
        let path = self.setup.dir.join(FILE);
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        let report = RecordReport {
            file: FILE.into(),
            mode: self.setup.mode.name(),
            bytes,
            channels,
            missed,
            direct_lanes: live::reads_direct_lanes(self.setup.team),
        };
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())? + "\n";
        let json = self.setup.dir.join("recording.json");
        std::fs::write(&json, text).map_err(|e| format!("{}: {e}", json.display()))?;
        Ok(report)
    }
}

impl Drop for Recording {
    /// A trial that failed to start: stop the thread (its file is closed as it is).
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_default_to_light() {
        assert_eq!(RecordMode::default(), RecordMode::Light);
        for m in [RecordMode::Off, RecordMode::Light, RecordMode::Full] {
            assert_eq!(RecordMode::parse(m.name()), Ok(m));
        }
        assert!(RecordMode::parse("heavy").unwrap_err().contains("off, light or full"));
    }
}
