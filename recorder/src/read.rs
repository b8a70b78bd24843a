//! A finished `run.mcap` read back into plain data, for the report's map figure and replay
//! page: every control tick's robot poses (`/tf`), the wall scenes (`/walls`), the people
//! (`/people`), every log line of `/events`, `/visits`, `/goals` and `/coordination`, and the
//! vertex idleness (`/idleness`). Read with the `mcap` crate and prost, independently of the
//! SDK that wrote the file; topics it does not know (scans) are skipped.

use std::path::Path;

use foxglove::messages::{FrameTransforms, Log, SceneUpdate};
use prost::Message as _;

/// A moving wall in one wall scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall {
    pub name: String,
    pub centre: [f64; 2],
    pub size: [f64; 2],
    pub closed: bool,
}

/// One person in one people scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Person {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    pub walking: bool,
}

/// One log line of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub time_s: f64,
    /// `/events`, `/visits`, `/goals` or `/coordination`.
    pub topic: String,
    /// Who it is about (`agent-2`, `robot-1`, `world`, `harness`, `recorder`).
    pub name: String,
    /// Foxglove's log level (2 info, 3 warning, 4 error).
    pub level: i32,
    pub text: String,
}

/// What a recording holds, in sim time (seconds).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunRecord {
    pub team: usize,
    /// The time of every control tick (one `/tf` message each).
    pub tick_s: Vec<f64>,
    /// `poses[k][i]`: robot `k`'s (x, y, theta) at `tick_s[i]`.
    pub poses: Vec<Vec<[f64; 3]>>,
    /// Every wall scene: its time and the state of every moving wall from then on.
    pub walls: Vec<(f64, Vec<Wall>)>,
    /// Every people scene (one per control tick in a scenario with people).
    pub people: Vec<(f64, Vec<Person>)>,
    /// Every log line, by time (file order within a time).
    pub events: Vec<Event>,
    /// The vertex ids of the idleness scenes, in their order.
    pub idleness_vertices: Vec<u32>,
    /// Every idleness scene: its time and each vertex's idleness (s).
    pub idleness: Vec<(f64, Vec<f64>)>,
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Reads `path` (a trial's `run.mcap`). Errors name the file.
pub fn read(path: &Path) -> Result<RunRecord, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let bad = |what: String| format!("{}: {what}", path.display());
    let mut r = RunRecord::default();
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| bad(format!("not an MCAP file: {e}")))?;
    for m in stream {
        let m = m.map_err(|e| bad(format!("unreadable message: {e}")))?;
        let t = seconds(m.log_time);
        let topic = m.channel.topic.as_str();
        let decode_error = |e: prost::DecodeError| bad(format!("{topic} at {t:.3} s: {e}"));
        match topic {
            "/tf" => add_poses(&mut r, t, &FrameTransforms::decode(&m.data[..]).map_err(decode_error)?),
            "/walls" => r.walls.push((t, walls(&SceneUpdate::decode(&m.data[..]).map_err(decode_error)?))),
            "/people" => r.people.push((t, people(&SceneUpdate::decode(&m.data[..]).map_err(decode_error)?))),
            "/idleness" => add_idleness(&mut r, t, &SceneUpdate::decode(&m.data[..]).map_err(decode_error)?),
            "/events" | "/visits" | "/goals" | "/coordination" => {
                let log = Log::decode(&m.data[..]).map_err(decode_error)?;
                r.events.push(Event {
                    time_s: t,
                    topic: topic.into(),
                    name: log.name,
                    level: log.level,
                    text: log.message,
                });
            }
            _ => {}
        }
    }
    // Each topic is in time order in the file; the after-the-trial topics follow the live ones.
    r.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    Ok(r)
}

fn add_poses(r: &mut RunRecord, t: f64, tf: &FrameTransforms) {
    if r.poses.len() < tf.transforms.len() {
        // A robot first seen now stands where it is first seen for the ticks before.
        let ticks = r.tick_s.len();
        for f in &tf.transforms[r.poses.len()..] {
            r.poses.push(vec![pose_of(f); ticks]);
        }
        r.team = r.poses.len();
    }
    r.tick_s.push(t);
    for (k, track) in r.poses.iter_mut().enumerate() {
        let p = tf.transforms.get(k).map(pose_of).or_else(|| track.last().copied()).unwrap_or_default();
        track.push(p);
    }
}

fn pose_of(f: &foxglove::messages::FrameTransform) -> [f64; 3] {
    let tr = f.translation.unwrap_or_default();
    let q = f.rotation.unwrap_or_default();
    [tr.x, tr.y, 2.0 * q.z.atan2(q.w)]
}

fn meta<'a>(e: &'a foxglove::messages::SceneEntity, key: &str) -> Option<&'a str> {
    e.metadata.iter().find(|kv| kv.key == key).map(|kv| kv.value.as_str())
}

fn walls(u: &SceneUpdate) -> Vec<Wall> {
    u.entities
        .iter()
        .filter_map(|e| {
            let c = e.cubes.first()?;
            let p = c.pose.and_then(|p| p.position).unwrap_or_default();
            let s = c.size.unwrap_or_default();
            Some(Wall {
                name: e.id.strip_prefix("wall-").unwrap_or(&e.id).to_string(),
                centre: [p.x, p.y],
                size: [s.x, s.y],
                closed: meta(e, "closed") == Some("true"),
            })
        })
        .collect()
}

fn people(u: &SceneUpdate) -> Vec<Person> {
    u.entities
        .iter()
        .filter_map(|e| {
            let c = e.cylinders.first()?;
            let p = c.pose.and_then(|p| p.position).unwrap_or_default();
            let radius = c.size.map_or(0.0, |s| s.x / 2.0);
            Some(Person { x: p.x, y: p.y, radius, walking: meta(e, "walking") == Some("true") })
        })
        .collect()
}

fn add_idleness(r: &mut RunRecord, t: f64, u: &SceneUpdate) {
    if r.idleness_vertices.is_empty() {
        r.idleness_vertices = u
            .entities
            .iter()
            .filter_map(|e| e.id.strip_prefix("idleness-").and_then(|v| v.parse().ok()))
            .collect();
    }
    let values = u.entities.iter().map(|e| meta(e, "idleness_s").and_then(|v| v.parse().ok()).unwrap_or(0.0));
    r.idleness.push((t, values.collect()));
}

/// Robot `k`'s pose at `t` (s): the newest control tick at or before `t` (the first before
/// the recording's first tick).
pub fn pose_at(r: &RunRecord, k: usize, t: f64) -> Option<[f64; 3]> {
    let track = r.poses.get(k)?;
    let i = r.tick_s.partition_point(|&s| s <= t).saturating_sub(1);
    track.get(i).copied()
}
