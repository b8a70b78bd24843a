//! A trial's replay page: `trials/<trial>/replay.html` with its data in the sibling
//! `replay-data.js` (a `<script src>`: browsers refuse `fetch` on `file://`), the drawing code
//! and style embedded (`replay.js`, `replay.css`). No network, no external resource.
//!
//! The data, from the trial's recording ([`recorder::read`]) and scenario:
//! - the floor plan as runs of occupied cells (at the map's resolution), the graph;
//! - every robot's pose at [`REPLAY_HZ`] (1 cm, 0.01 rad, delta-coded per robot; the page
//!   interpolates between frames), and the intervals a robot was off the floor;
//! - people at the same rate, every wall scene, vertex idleness at the recording's 1 s;
//! - the ticker: visits, negotiations (announces and awards), retransmitted announces, deaths
//!   and kills, the summed fault counters (lost acknowledgements included).
//!
//! The page reads `#t=SECONDS` (paused there) and exposes its world-to-pixel transform in the
//! canvas's `data-*` attributes, so a test can check where it drew a robot.

use std::fmt::Write;

use recorder::read::{Event, RunRecord};
use scenario::spec::Scenario;

/// Frames per second of sim time the page holds: robots at most 0.4 m/s move 8 cm a frame (about
/// 1.5 px at the page's scale on Cumberland) and a 30-minute trial of 4 robots is 36,000 poses.
pub const REPLAY_HZ: f64 = 5.0;
/// The page's file name in the trial folder, and its data's.
pub const PAGE: &str = "replay.html";
pub const DATA: &str = "replay-data.js";

const JS: &str = include_str!("replay.js");
const CSS: &str = include_str!("replay.css");

/// The page (constant but for its title).
pub fn page_html(title: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>replay: {t}</title><style>{CSS}</style></head><body>\n\
<h1>replay: {t}</h1>\n<div id=\"controls\"><button id=\"play\">play</button> speed <select id=\"speed\"></select> \
<input id=\"slider\" type=\"range\" min=\"0\" max=\"1\" step=\"0.1\" value=\"0\"> <span id=\"clock\"></span></div>\n\
<div id=\"main\"><canvas id=\"floor\"></canvas><div id=\"side\"><div id=\"legend\"></div><h2>events</h2><ol id=\"ticker\"></ol></div></div>\n\
<p><a href=\"../../index.html\">back to the run</a></p>\n\
<script src=\"{DATA}\"></script>\n<script>{JS}</script>\n</body></html>\n",
        t = super::html::esc(title)
    )
}

fn cm(v: f64) -> i64 {
    (v * 100.0).round() as i64
}

/// Pushes `name:[a,b,c]` from integers.
fn int_list(out: &mut String, name: &str, values: impl Iterator<Item = i64>) {
    let _ = write!(out, "\"{name}\":[");
    for (i, v) in values.enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{v}");
    }
    out.push_str("],");
}

fn json(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

/// Indices of the control ticks kept at [`REPLAY_HZ`]: the first tick at or after each frame time.
fn frame_ticks(tick_s: &[f64], end_s: f64) -> Vec<usize> {
    let n = (end_s * REPLAY_HZ).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    for f in 0..n {
        let t = f as f64 / REPLAY_HZ;
        while i + 1 < tick_s.len() && tick_s[i] < t - 1e-9 {
            i += 1;
        }
        out.push(i);
    }
    out
}

/// One ticker line's kind and text, or `None` for what the ticker leaves out (heartbeats,
/// offers, bids, idleness tables, goals).
pub fn ticker_kind(e: &Event) -> Option<&'static str> {
    match e.topic.as_str() {
        "/visits" => Some("visit"),
        "/coordination" => {
            let t = &e.text;
            if t.contains(" announces target ") {
                let attempt = t.split("(attempt ").nth(1).and_then(|r| r.split([',', ')']).next());
                match attempt.and_then(|a| a.trim().parse::<u32>().ok()) {
                    Some(a) if a > 1 => Some("retransmission"),
                    _ => Some("negotiation"),
                }
            } else if t.contains(" awards target ") || t.contains(" requests bids ") {
                Some("negotiation")
            } else {
                None
            }
        }
        "/events" if e.text.starts_with("injected faults") => Some("fault"),
        "/events" if e.level >= 3 => Some("death"),
        "/events" => Some("info"),
        _ => None,
    }
}

/// The data file: `window.REPLAY = {...};`.
pub fn data_js(title: &str, sc: &Scenario, rec: &RunRecord, end_s: f64) -> String {
    let mut o = String::with_capacity(1 << 20);
    o.push_str("window.REPLAY={");
    let _ = write!(o, "\"title\":{},\"duration\":{:.1},\"hz\":{REPLAY_HZ},", json(title), end_s);
    floor(&mut o, sc);
    robots(&mut o, sc, rec, end_s);
    walls_and_people(&mut o, rec, end_s);
    idleness(&mut o, rec);
    events(&mut o, rec);
    o.push_str("};\n");
    o
}

fn floor(o: &mut String, sc: &Scenario) {
    let m = &sc.map;
    let _ = write!(
        o,
        "\"map\":{{\"x0\":{},\"y0\":{},\"res\":{},\"cols\":{},\"rows\":{},",
        m.origin[0], m.origin[1], m.resolution, m.width, m.height
    );
    let runs = super::map::occupied_runs(m, 1);
    int_list(o, "runs", runs.iter().flat_map(|&(r, a, b)| [r as i64, a as i64, b as i64]));
    o.pop();
    o.push_str("},");
    let g = &sc.graph;
    int_list(o, "vertices", g.vertices.iter().flat_map(|v| [cm(v.position_m[0]), cm(v.position_m[1])]));
    int_list(o, "ids", g.vertices.iter().map(|v| i64::from(v.id)));
    let edges = g.vertices.iter().flat_map(|v| {
        v.arcs.iter().filter(move |a| a.to > v.id).flat_map(move |a| [i64::from(v.id), i64::from(a.to)])
    });
    int_list(o, "edges", edges);
}

fn robots(o: &mut String, sc: &Scenario, rec: &RunRecord, end_s: f64) {
    o.push_str("\"robots\":[");
    for k in 0..rec.team {
        let r = sc.robot_for(k);
        let c = super::map::robot_colour(k);
        let _ = write!(
            o,
            "{}{{\"name\":{},\"radius\":{},\"colour\":\"#{:02x}{:02x}{:02x}\"}}",
            if k > 0 { "," } else { "" },
            json(&r.name),
            r.description.radius_m,
            c.0,
            c.1,
            c.2
        );
    }
    o.push_str("],\"poses\":[");
    let frames = frame_ticks(&rec.tick_s, end_s);
    for (k, track) in rec.poses.iter().enumerate() {
        if k > 0 {
            o.push(',');
        }
        o.push('[');
        let mut last = [0i64; 3];
        for (f, &i) in frames.iter().enumerate() {
            let p = track.get(i).copied().unwrap_or_default();
            let q = [cm(p[0]), cm(p[1]), cm(p[2])];
            let _ = write!(
                o,
                "{}{},{},{}",
                if f > 0 { "," } else { "" },
                q[0] - last[0],
                q[1] - last[1],
                q[2] - last[2]
            );
            last = q;
        }
        o.push(']');
    }
    o.push_str("],\"down\":[");
    // Intervals a robot was off the floor, from the world's drop / back lines.
    let mut open: Vec<Option<f64>> = vec![None; rec.team];
    let mut first = true;
    let mut put = |o: &mut String, k: usize, a: f64, b: f64| {
        let _ = write!(o, "{}[{k},{a:.1},{b:.1}]", if first { "" } else { "," });
        first = false;
    };
    for e in rec.events.iter().filter(|e| e.topic == "/events") {
        if let Some((k, alive)) = recorder::convert::parse_liveness(&e.text)
            && let Some(slot) = open.get_mut(k)
        {
            match (alive, *slot) {
                (false, None) => *slot = Some(e.time_s),
                (true, Some(a)) => {
                    put(o, k, a, e.time_s);
                    *slot = None;
                }
                _ => {}
            }
        }
    }
    for (k, a) in open.iter().enumerate() {
        if let Some(a) = a {
            put(o, k, *a, end_s);
        }
    }
    o.push_str("],");
}

fn walls_and_people(o: &mut String, rec: &RunRecord, end_s: f64) {
    o.push_str("\"walls\":[");
    for (i, (t, walls)) in rec.walls.iter().enumerate() {
        let _ = write!(o, "{}[{t:.2}", if i > 0 { "," } else { "" });
        for w in walls {
            let _ = write!(
                o,
                ",{},{},{},{},{}",
                cm(w.centre[0]),
                cm(w.centre[1]),
                cm(w.size[0]),
                cm(w.size[1]),
                u8::from(w.closed)
            );
        }
        o.push(']');
    }
    o.push_str("],");
    let count = rec.people.first().map_or(0, |(_, p)| p.len());
    let radius = rec.people.first().and_then(|(_, p)| p.first()).map_or(0.25, |p| p.radius);
    let _ = write!(o, "\"people\":{{\"count\":{count},\"radius\":{radius},");
    let times: Vec<f64> = rec.people.iter().map(|(t, _)| *t).collect();
    let frames = if count > 0 { frame_ticks(&times, end_s) } else { Vec::new() };
    let values = frames.iter().flat_map(|&i| {
        let ps = &rec.people[i].1;
        (0..count).flat_map(move |k| {
            let p = ps.get(k).copied().unwrap_or(recorder::read::Person {
                x: 0.0,
                y: 0.0,
                radius,
                walking: false,
            });
            [cm(p.x), cm(p.y), i64::from(p.walking)]
        })
    });
    int_list(o, "frames", values);
    o.pop();
    o.push_str("},");
}

fn idleness(o: &mut String, rec: &RunRecord) {
    let period = match rec.idleness.as_slice() {
        [(a, _), (b, _), ..] => b - a,
        _ => 1.0,
    };
    let max = rec.idleness.iter().flat_map(|(_, v)| v.iter().copied()).fold(1.0, f64::max);
    let _ = write!(o, "\"idleness\":{{\"period\":{period},\"max\":{max:.0},");
    int_list(o, "values", rec.idleness.iter().flat_map(|(_, v)| v.iter().map(|x| x.round() as i64)));
    o.pop();
    o.push_str("},");
}

fn events(o: &mut String, rec: &RunRecord) {
    o.push_str("\"events\":[");
    let mut first = true;
    for e in &rec.events {
        let Some(kind) = ticker_kind(e) else { continue };
        let _ = write!(o, "{}[{:.1},\"{kind}\",{}]", if first { "" } else { "," }, e.time_s, json(&e.text));
        first = false;
    }
    o.push(']');
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(topic: &str, level: i32, text: &str) -> Event {
        Event { time_s: 1.0, topic: topic.into(), name: String::new(), level, text: text.into() }
    }

    #[test]
    fn the_ticker_keeps_visits_negotiations_retransmissions_deaths_and_faults() {
        let k = |topic, level, text| ticker_kind(&event(topic, level, text));
        assert_eq!(k("/visits", 2, "robot 1 visits target 3"), Some("visit"));
        let announce = "agent 1 -> everyone: announces target 7 (attempt 1, own offer 3.00)";
        assert_eq!(k("/coordination", 2, announce), Some("negotiation"));
        let again = "agent 1 -> everyone: announces target 7 (attempt 2, own offer 3.00)";
        assert_eq!(k("/coordination", 2, again), Some("retransmission"));
        assert_eq!(
            k("/coordination", 2, "agent 0 -> agent 1: awards target 7 (round 1)"),
            Some("negotiation")
        );
        assert_eq!(k("/coordination", 2, "agent 0 -> everyone: heartbeat (tick 3)"), None);
        assert_eq!(k("/events", 4, "death: killed"), Some("death"));
        assert_eq!(k("/events", 2, "injected faults over the trial: dropped 3"), Some("fault"));
        assert_eq!(k("/goals", 2, "agent 0 drives to vertex 3"), None);
    }

    #[test]
    fn frames_take_the_first_tick_at_or_after_their_time() {
        let ticks: Vec<f64> = (0..=10).map(|i| i as f64 * 0.1).collect();
        assert_eq!(frame_ticks(&ticks, 1.0), vec![0, 2, 4, 6, 8, 10]);
        assert_eq!(frame_ticks(&ticks[..3], 0.4), vec![0, 2, 2], "past the last tick: the last");
    }
}
