//! The live view (`patrolbench run --live`): one Foxglove WebSocket server for a whole run. Its
//! [`Context`] is the one every trial's recorder creates its channels on, beside the trial's
//! MCAP sink, so a viewer sees exactly the channels the recording writes, as they are written.
//!
//! Trials take the server one at a time: a trial's channels are advertised when its recorder
//! starts and closed (unadvertised) when its recording is finished, and the session is cleared
//! between trials so a viewer's timeline starts again at the new trial's sim time 0.
//!
//! A viewer that connects mid-trial would never see the topics written once at the start (map,
//! graph, robot bodies) nor the walls until they next move: their newest message is kept and sent
//! to each client that subscribes to them (`Latch`). No TLS and no authentication: the server is
//! meant for the loopback interface.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::{Arc, Mutex, Weak};

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelId, Context, Encode, PartialMetadata, WebSocketServer, WebSocketServerHandle};

/// How long stopping waits for the viewers' connections to close.
pub const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// `--live` without an address.
pub const DEFAULT_ADDR: SocketAddr = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 8765);

/// The WebSocket subprotocols this server speaks (the SDK's; clients offering only the older
/// `foxglove.websocket.v1` are refused at the handshake).
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// `--live`'s address: `PORT`, `IP:PORT` (`[IPv6]:PORT`) or `localhost:PORT`. No other host
/// names: a name is not looked up, since one could resolve to an interface other machines reach.
/// A non-loopback address is accepted when written as an IP literal (it is the only way to ask
/// for one); the caller warns.
pub fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    let text = text.trim();
    let bad = |why: &str| format!("'{text}': {why} (e.g. 127.0.0.1:8765, or a port alone)");
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port));
    }
    if let Ok(addr) = text.parse::<SocketAddr>() {
        return Ok(addr);
    }
    match text.rsplit_once(':') {
        Some(("localhost", port)) => port
            .parse::<u16>()
            .map(|p| SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), p))
            .map_err(|_| bad("the port must be a number from 0 to 65535")),
        Some((host, _)) if host.parse::<IpAddr>().is_err() && !host.starts_with('[') => {
            Err(bad("give an IP address, not a host name"))
        }
        _ => Err(bad("expected IP:PORT")),
    }
}

/// Why the server did not start.
#[derive(Debug)]
pub enum StartError {
    /// Another program listens there (or the address is not this machine's): bad input.
    Bind(SocketAddr, std::io::Error),
    Other(String),
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartError::Bind(addr, e) if e.kind() == std::io::ErrorKind::AddrInUse => write!(
                f,
                "{addr}: the port is in use (another live run or program listens there); choose another port"
            ),
            StartError::Bind(addr, e) => write!(f, "{addr}: cannot listen there: {e}"),
            StartError::Other(e) => write!(f, "cannot start the live server: {e}"),
        }
    }
}

/// The newest message of each topic a late viewer needs, encoded, with its log time.
#[derive(Default)]
pub(crate) struct Latch {
    kept: Mutex<Vec<(ChannelId, Vec<u8>, u64)>>,
}

impl Latch {
    /// Keep `msg` as `channel`'s newest (its buffer is reused: no allocation once sized).
    pub(crate) fn keep<T: Encode>(&self, channel: ChannelId, msg: &T, log_time_ns: u64) {
        let mut kept = self.kept.lock().unwrap_or_else(|p| p.into_inner());
        let at = match kept.iter().position(|(id, _, _)| *id == channel) {
            Some(i) => i,
            None => {
                kept.push((channel, Vec::new(), 0));
                kept.len() - 1
            }
        };
        let (_, bytes, time) = &mut kept[at];
        bytes.clear();
        // A foxglove message encodes into a Vec without error (the Vec grows as needed).
        let _ = msg.encode(bytes);
        *time = log_time_ns;
    }

    fn newest(&self, channel: ChannelId) -> Option<(Vec<u8>, u64)> {
        let kept = self.kept.lock().unwrap_or_else(|p| p.into_inner());
        kept.iter().find(|(id, _, _)| *id == channel).map(|(_, b, t)| (b.clone(), *t))
    }

    fn clear(&self) {
        self.kept.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }
}

/// Sends a subscribing client the kept message of its channel, to that client alone (the
/// recording and the other viewers have it already).
struct LateViewers {
    ctx: Weak<Context>,
    latch: Arc<Latch>,
}

impl ServerListener for LateViewers {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let Some(ctx) = self.ctx.upgrade() else { return };
        let Some((bytes, time)) = self.latch.newest(channel.id()) else { return };
        if let Some(raw) = ctx.get_channel_by_topic(channel.topic()).filter(|c| c.id() == channel.id()) {
            raw.log_with_meta_to_sink(&bytes, PartialMetadata::with_log_time(time), client.sink_id());
        }
    }
}

/// A run's live server.
pub struct LiveServer {
    ctx: Arc<Context>,
    latch: Arc<Latch>,
    addr: SocketAddr,
    handle: Mutex<Option<WebSocketServerHandle>>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer").field("addr", &self.addr).finish()
    }
}

/// Start the server on `addr` (port 0: a free port) with the SDK's own tokio runtime.
pub fn start(addr: SocketAddr) -> Result<LiveServer, StartError> {
    let ctx = Context::new();
    let latch = Arc::new(Latch::default());
    let listener = Arc::new(LateViewers { ctx: Arc::downgrade(&ctx), latch: latch.clone() });
    let host = match addr.ip() {
        IpAddr::V6(ip) => format!("[{ip}]"),
        IpAddr::V4(ip) => ip.to_string(),
    };
    let handle = WebSocketServer::new()
        .context(&ctx)
        .name("patrolbench")
        .bind(host, addr.port())
        .listener(listener)
        .start_blocking()
        .map_err(|e| match e {
            foxglove::FoxgloveError::Bind(io) => StartError::Bind(addr, io),
            other => StartError::Other(other.to_string()),
        })?;
    let addr = SocketAddr::new(addr.ip(), handle.port());
    Ok(LiveServer { ctx, latch, addr, handle: Mutex::new(Some(handle)) })
}

impl LiveServer {
    /// Where it listens (the port chosen when asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The URL a viewer opens.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// A new trial takes the server: viewers reset (new session id, named after the trial).
    pub(crate) fn begin_trial(&self, name: &str) -> LiveTrial {
        if let Some(h) = self.handle.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            h.clear_session(Some(name.to_string()));
        }
        LiveTrial { ctx: self.ctx.clone(), latch: self.latch.clone(), topics: Vec::new() }
    }

    /// Disconnect every viewer and stop listening (also on drop). Waits at most [`STOP_WAIT`]
    /// for the client tasks to end: a viewer that stopped reading must not hang the harness.
    pub fn stop(&self) {
        if let Some(h) = self.handle.lock().unwrap_or_else(|p| p.into_inner()).take() {
            let shutdown = h.stop();
            let (done, finished) = std::sync::mpsc::channel();
            let waiter = std::thread::Builder::new().name("live-stop".into()).spawn(move || {
                shutdown.wait_blocking();
                let _ = done.send(());
            });
            if waiter.is_ok() {
                let _ = finished.recv_timeout(STOP_WAIT);
            }
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// One trial's hold on the server: its topics, closed (unadvertised) and forgotten by the latch
/// when the trial's writer goes, however it ends.
pub(crate) struct LiveTrial {
    ctx: Arc<Context>,
    pub(crate) latch: Arc<Latch>,
    pub(crate) topics: Vec<String>,
}

impl LiveTrial {
    pub(crate) fn context(&self) -> &Arc<Context> {
        &self.ctx
    }
}

impl Drop for LiveTrial {
    fn drop(&mut self) {
        self.latch.clear();
        for topic in &self.topics {
            // One channel per topic while trials run one at a time; the bound only guards
            // against a context that would keep handing back a channel it cannot close.
            for _ in 0..4 {
                let Some(c) = self.ctx.get_channel_by_topic(topic) else { break };
                c.close();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_and_names_are_refused() {
        let v4 = |a: [u8; 4], p| SocketAddr::new(IpAddr::from(a), p);
        assert_eq!(parse_addr("9000"), Ok(v4([127, 0, 0, 1], 9000)));
        assert_eq!(parse_addr("127.0.0.1:8765"), Ok(DEFAULT_ADDR));
        assert_eq!(parse_addr("localhost:8800"), Ok(v4([127, 0, 0, 1], 8800)));
        assert_eq!(parse_addr("0.0.0.0:8765"), Ok(v4([0, 0, 0, 0], 8765)), "explicit: accepted");
        assert_eq!(parse_addr("[::1]:8765").map(|a| a.ip().is_loopback()), Ok(true));
        assert!(parse_addr("robot.lan:8765").unwrap_err().contains("not a host name"));
        assert!(parse_addr("localhost:99999").unwrap_err().contains("0 to 65535"));
        assert!(parse_addr("127.0.0.1").unwrap_err().contains("IP:PORT"));
    }

    #[test]
    fn a_port_in_use_says_so() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
        let addr = taken.local_addr().expect("its address");
        let e = start(addr).expect_err("the port is taken");
        let text = e.to_string();
        assert!(matches!(e, StartError::Bind(..)), "{text}");
        assert!(text.contains(&addr.to_string()) && text.contains("in use"), "{text}");
    }
}
