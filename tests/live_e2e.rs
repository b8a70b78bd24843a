//! The live view (`run --live`): a real run serves its channels over the Foxglove WebSocket
//! protocol while it goes. A plain WebSocket client (tungstenite, no SDK) speaks the protocol:
//! it reads the `advertise` message, subscribes to `/tf` and `/map`, and decodes the binary
//! message-data frames with prost; the robots' poses advance in sim time and move, the map
//! written before the client subscribed still reaches it, and the run ends ok, marked live.
//! A port already taken is bad input: one message, exit 2, no run folder.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::{TcpListener, TcpStream};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use integration_tests::{Run, read_json, scratch};
use prost::Message as _;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The subprotocol the SDK's server negotiates.
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// The server's line on stderr: `patrolbench: live view on ws://HOST:PORT (...`.
fn wait_for_url(lines: &mpsc::Receiver<String>, seen: &mut Vec<String>) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        let Ok(line) = lines.recv_timeout(Duration::from_millis(200)) else { continue };
        seen.push(line.clone());
        if let Some(rest) = line.split("live view on ").nth(1) {
            return rest.split_whitespace().next().expect("a URL").to_string();
        }
    }
    panic!("no live view line on stderr: {seen:?}");
}

fn connect(url: &str) -> WebSocket<TcpStream> {
    let addr = url.trim_start_matches("ws://");
    let stream = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connect {addr}: {e}"));
    stream.set_read_timeout(Some(Duration::from_secs(30))).expect("read timeout");
    let mut request = url.into_client_request().expect("a request");
    request.headers_mut().insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().expect("a header value"));
    let (socket, response) = tungstenite::client(request, stream).expect("the WebSocket handshake");
    let protocol = response.headers().get("sec-websocket-protocol").and_then(|v| v.to_str().ok());
    assert_eq!(protocol, Some(SUBPROTOCOL));
    socket
}

/// What the client heard on its two subscriptions.
#[derive(Default)]
struct Heard {
    /// (log time ns, transforms) of every `/tf` message.
    tf: Vec<(u64, foxglove::messages::FrameTransforms)>,
    maps: usize,
    advertised: BTreeMap<String, String>,
}

/// Read until the server closes the connection (the run is over): advertise -> subscribe once,
/// then message data. Subscription ids: 1 for `/tf`, 2 for `/map`.
fn listen(socket: &mut WebSocket<TcpStream>) -> Heard {
    let mut heard = Heard::default();
    // Channel ids by topic, over every advertise message (one on connecting, then one per new
    // channel).
    let mut ids = BTreeMap::new();
    let mut subscribed = false;
    loop {
        let msg = match socket.read() {
            Ok(m) => m,
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(tungstenite::Error::Protocol(_)) if !heard.tf.is_empty() => break,
            Err(tungstenite::Error::Io(e)) if !heard.tf.is_empty() => {
                eprintln!("the connection ended: {e}");
                break;
            }
            Err(e) => panic!("reading the WebSocket: {e}"),
        };
        match msg {
            Message::Text(text) => {
                let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
                if v["op"] != "advertise" {
                    continue;
                }
                for c in v["channels"].as_array().expect("channels") {
                    let topic = c["topic"].as_str().unwrap().to_string();
                    heard.advertised.insert(topic.clone(), c["schemaName"].as_str().unwrap().to_string());
                    ids.insert(topic, c["id"].as_u64().unwrap());
                }
                if !subscribed && ids.contains_key("/tf") && ids.contains_key("/map") {
                    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": [
                        {"id": 1, "channelId": ids["/tf"]},
                        {"id": 2, "channelId": ids["/map"]},
                    ]});
                    socket.send(Message::text(subscribe.to_string())).expect("send subscribe");
                    subscribed = true;
                }
            }
            Message::Binary(data) if data.first() == Some(&0x01) && data.len() >= 13 => {
                let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(data[5..13].try_into().unwrap());
                match subscription {
                    1 => {
                        let tf = foxglove::messages::FrameTransforms::decode(&data[13..])
                            .expect("FrameTransforms");
                        heard.tf.push((log_time, tf));
                    }
                    2 => {
                        foxglove::messages::Grid::decode(&data[13..]).expect("a Grid");
                        heard.maps += 1;
                    }
                    other => panic!("message data for subscription {other}"),
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    heard
}

fn wait_with_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("wait for patrolbench") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("patrolbench did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn nanos(t: &foxglove::messages::Timestamp) -> u64 {
    t.sec() as u64 * 1_000_000_000 + t.nsec() as u64
}

#[test]
fn a_live_run_serves_robot_poses_that_advance_in_sim_time() {
    let out = scratch("live").join("run");
    // 40 s of sim time at realtime:4 is 10 s of wall time: a client that a loaded machine
    // connects seconds late still hears most of it.
    let run = Run::default_scenario().methods("saude").agents(2).duration("40s").args([
        "--clock",
        "realtime:4",
        "--live",
        "127.0.0.1:0",
    ]);
    let mut child = run.command(&out).stderr(Stdio::piped()).stdout(Stdio::null()).spawn().expect("spawn");
    let (tx, lines) = mpsc::channel();
    let stderr = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut seen = Vec::new();
    let url = wait_for_url(&lines, &mut seen);
    let mut socket = connect(&url);
    let heard = listen(&mut socket);
    let status = wait_with_timeout(&mut child, Duration::from_secs(120));
    let _ = reader.join();
    seen.extend(lines.try_iter());
    assert!(status.success(), "{status:?}\n{}", seen.join("\n"));
    assert!(seen.iter().any(|l| l.contains("live: trial 1/1 saude-2r-t1")), "{seen:?}");

    assert_eq!(heard.advertised.get("/tf").map(String::as_str), Some("foxglove.FrameTransforms"));
    assert_eq!(heard.advertised.get("/map").map(String::as_str), Some("foxglove.Grid"));
    assert!(heard.maps >= 1, "the map, logged once at the start, reaches a client that subscribed after");
    // 40 s of sim time at 10 control ticks a second: the client hears at least an eighth.
    assert!(heard.tf.len() >= 50, "{} pose messages", heard.tf.len());
    let mut moved = false;
    for pair in heard.tf.windows(2) {
        let ((t0, a), (t1, b)) = (&pair[0], &pair[1]);
        assert!(t1 > t0, "log times advance: {t0} then {t1}");
        assert_eq!(a.transforms.len(), 2, "the whole team in every message");
        for (x, y) in a.transforms.iter().zip(&b.transforms) {
            assert_eq!(x.child_frame_id, y.child_frame_id);
            let (ta, tb) = (nanos(x.timestamp.as_ref().unwrap()), nanos(y.timestamp.as_ref().unwrap()));
            assert!(tb > ta, "{}: pose times advance: {ta} then {tb}", x.child_frame_id);
            assert_eq!(tb, *t1, "the log time is the pose's sim time");
            let (p, q) = (x.translation.as_ref().unwrap(), y.translation.as_ref().unwrap());
            moved |= (p.x - q.x).hypot(p.y - q.y) > 1e-6;
        }
    }
    assert!(moved, "the robots move");
    let span = heard.tf.last().unwrap().0 - heard.tf[0].0;
    assert!(span >= 5_000_000_000, "poses over at least 5 s of sim time: {span} ns");

    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["live"]["url"], url.as_str(), "{}", summary["live"]);
    assert_eq!(summary["live"]["throttled"], false, "an explicit --clock wins");
    assert_eq!(summary["scenario"]["clock"], "realtime:4");
    assert_eq!(summary["trials"][0]["status"], "ok");
}

#[test]
fn a_port_already_taken_is_bad_input_and_leaves_nothing() {
    let taken = TcpListener::bind("127.0.0.1:0").expect("a free port");
    let addr = taken.local_addr().expect("its address");
    let out = scratch("live-taken").join("run");
    let run =
        Run::default_scenario().methods("saude").agents(2).duration("5s").args(["--live", &addr.to_string()]);
    let output = run.output(&out);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    let expected = format!("patrolbench run: --live {addr}: the port is in use");
    assert!(stderr.starts_with(&expected), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one message: {stderr}");
    assert!(!out.exists(), "no run folder");
    drop(taken);
}
