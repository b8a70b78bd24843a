//! The trial recording (`run --record`): a real run writes `trials/<trial>/run.mcap`, which an
//! independent reader (the `mcap` crate, messages decoded with prost) opens, with the listed
//! channels and schemas, sim-time timestamps in order, and per-channel counts equal to what the
//! run's own files say; `--record off` writes none.

use std::collections::BTreeMap;
use std::path::Path;

use integration_tests::{describe, read_json, run_patrolbench, scratch};
use prost::Message as _;

/// (topic, schema) of every channel of a light recording.
/// (`/people` too in a scenario with people: a channel appears with its first message, and
/// Cumberland has none; tests/replay_page.rs reads it on grid-test.)
const LIGHT: [(&str, &str); 10] = [
    ("/coordination", "foxglove.Log"),
    ("/events", "foxglove.Log"),
    ("/goals", "foxglove.Log"),
    ("/graph", "foxglove.SceneUpdate"),
    ("/idleness", "foxglove.SceneUpdate"),
    ("/map", "foxglove.Grid"),
    ("/robots", "foxglove.SceneUpdate"),
    ("/tf", "foxglove.FrameTransforms"),
    ("/visits", "foxglove.Log"),
    ("/walls", "foxglove.SceneUpdate"),
];

/// Rows of a CSV file after its header.
fn csv_rows(path: &Path) -> u64 {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().skip(1).filter(|l| !l.is_empty()).count() as u64
}

/// Goal changes and coordination messages the trial's agents report.
fn agent_totals(dir: &Path, agents: usize) -> (u64, u64) {
    let (mut goals, mut sent) = (0, 0);
    for k in 0..agents {
        let report = read_json(&dir.join(format!("agent-{k}.json")));
        goals += report["goals"].as_array().map_or(0, |g| g.len() as u64);
        sent +=
            report["messages_sent"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum::<u64>();
    }
    (goals, sent)
}

/// Check one trial's recording against its files; returns per-topic counts.
fn check_trial(dir: &Path, trial: &serde_json::Value, agents: usize) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let summary = mcap::Summary::read(&bytes).expect("read the summary").expect("a summary section");
    let stats = summary.stats.as_ref().expect("statistics");
    let mut counts = BTreeMap::new();
    for (id, channel) in &summary.channels {
        let schema = channel.schema.as_ref().expect("a schema");
        assert_eq!(channel.message_encoding, "protobuf", "{}", channel.topic);
        assert_eq!(schema.encoding, "protobuf", "{}", channel.topic);
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        counts.insert(channel.topic.clone(), (schema.name.clone(), n));
    }
    let topics: Vec<(&str, &str)> = counts.iter().map(|(t, (s, _))| (t.as_str(), s.as_str())).collect();
    assert_eq!(topics, LIGHT.to_vec(), "{}", dir.display());
    let n = |topic: &str| counts[topic].1;

    let sim = trial["sim_seconds"].as_f64().unwrap();
    let control_ticks = (sim * 10.0).round() as u64;
    assert_eq!(n("/tf"), control_ticks, "one transform message per control tick");
    assert_eq!(n("/visits"), csv_rows(&dir.join("visits.csv")), "one message per visits.csv row");
    assert_eq!(n("/visits"), trial["total_visits"].as_u64().unwrap());
    let (goals, sent) = agent_totals(dir, agents);
    assert_eq!(n("/goals"), goals, "one message per goal change");
    assert_eq!(n("/coordination"), sent, "every coordination message the agents sent (no faults)");
    assert_eq!(n("/idleness"), sim.floor() as u64 + 1, "vertex idleness every second, 0 included");
    assert_eq!((n("/map"), n("/graph"), n("/robots")), (1, 1, 1));
    assert!(n("/walls") >= 2, "the walls move at 10 min: {}", n("/walls"));
    assert_eq!(n("/events"), 1, "the recording's own line only: no death, no kill, no fault");

    // Every message in file order: per channel in sim-time order, within the trial; every
    // transform message holds the whole team, at consecutive control ticks.
    let mut last: BTreeMap<u16, u64> = BTreeMap::new();
    let mut tf_index = 0u64;
    for m in mcap::MessageStream::new(&bytes).expect("messages") {
        let m = m.expect("a message");
        let prev = last.insert(m.channel.id, m.log_time).unwrap_or(0);
        assert!(m.log_time >= prev, "{}: {} after {prev}", m.channel.topic, m.log_time);
        assert!(m.log_time <= (sim * 1e9) as u64, "{}: {} past the end", m.channel.topic, m.log_time);
        if m.channel.topic == "/tf" {
            let tf = foxglove::messages::FrameTransforms::decode(&m.data[..]).expect("decode /tf");
            assert_eq!(tf.transforms.len(), agents);
            assert_eq!(m.log_time, tf_index * 100_000_000, "control tick {tf_index}");
            let ts = tf.transforms[0].timestamp.unwrap();
            assert_eq!(u64::from(ts.sec()) * 1_000_000_000 + u64::from(ts.nsec()), m.log_time);
            tf_index += 1;
        }
    }
    let recording = read_json(&dir.join("recording.json"));
    for missed in ["poses", "coordination", "idleness", "people", "scans"] {
        assert_eq!(recording["missed"][missed], 0, "{}: missed {missed}", dir.display());
    }
    counts.into_iter().map(|(t, (_, n))| (t, n)).collect()
}

#[test]
fn a_run_records_every_trial_and_the_recording_matches_the_results() {
    let out = scratch("recording");
    let o = run_patrolbench(&[
        "run",
        "--methods",
        "saude,dtap",
        "--agents",
        "4",
        "--duration",
        "11m",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&out.join("summary.json"));
    let trials = summary["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    for trial in trials {
        let name = format!("{}-4r-t1", trial["method"].as_str().unwrap());
        let counts = check_trial(&out.join("trials").join(&name), trial, 4);
        assert!(counts["/coordination"] > 0, "{name}: the agents negotiate");
    }
}

#[test]
fn record_off_writes_no_recording() {
    let out = scratch("recording-off");
    let o = run_patrolbench(&[
        "run",
        "--methods",
        "saude",
        "--agents",
        "2",
        "--duration",
        "20s",
        "--record",
        "off",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    let dir = out.join("trials").join("saude-2r-t1");
    assert!(dir.join("visits.csv").is_file());
    assert!(!dir.join("run.mcap").exists() && !dir.join("recording.json").exists());
}

#[test]
fn a_bad_record_mode_is_bad_input() {
    let o = run_patrolbench(&["run", "--record", "heavy"]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--record") && err.contains("off, light or full"), "{err}");
}
