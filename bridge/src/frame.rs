//! What one forwarded sample looks like on Zenoh: a two-byte route (which service, and for laser
//! scans which agent's), then the sample's envelope bytes with trailing zeros cut off (scans,
//! pose tables and idleness vectors are mostly unused capacity).
//!
//! Both ends run the same build, so an envelope's bytes mean the same on both sides; a frame
//! that is too long for its service, or names an unknown one, is refused, never written.

use bus::wire::{Header, ParticipantId};

/// The services a bridge forwards, by their route tag.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Route {
    Clock = 1,
    TickDone = 2,
    Poses = 3,
    Commands = 4,
    Coordination = 5,
    Idleness = 6,
    /// `scan/<agent>`
    Scan = 7,
    /// Not a service: the wake-ups local senders gave participants of other hosts, as
    /// (participant, event id) byte pairs (the event id carries the sender's
    /// [`bus::WakeHint`]), sent after the samples they announce.
    Wake = 8,
    /// `coordination-to/<agent>`: an agent's direct lane (single-receiver coordination).
    CoordinationTo = 9,
    /// `coordination-lane/<lane>`: agents' broadcast lanes.
    CoordinationLane = 10,
}

impl Route {
    /// The forwarded services: every route but [`Route::Wake`].
    pub fn services() -> impl Iterator<Item = Route> {
        Route::ALL.into_iter().filter(|r| *r != Route::Wake)
    }

    pub fn from_tag(tag: u8) -> Option<Route> {
        Route::ALL.into_iter().find(|r| *r as u8 == tag)
    }

    /// Streams that order the others: a clock tick is only published after the samples of its
    /// tick, and a tick-done after its agent's commands and messages. A bridge forwards these
    /// after everything it drained with them, so causality survives the trip.
    pub fn is_barrier(self) -> bool {
        matches!(self, Route::Clock | Route::TickDone)
    }

    /// Every route, for per-route counters indexed by [`Route::index`].
    pub const ALL: [Route; 10] = [
        Route::Clock,
        Route::TickDone,
        Route::Poses,
        Route::Commands,
        Route::Coordination,
        Route::Idleness,
        Route::Scan,
        Route::Wake,
        Route::CoordinationTo,
        Route::CoordinationLane,
    ];

    /// Routes with one service per agent or lane (`scan/<agent>`, `coordination-to/<agent>`,
    /// `coordination-lane/<lane>`): the frame's second byte says which.
    pub fn is_per_agent(self) -> bool {
        matches!(self, Route::Scan | Route::CoordinationTo | Route::CoordinationLane)
    }

    /// 0-based index of the route (tag - 1).
    pub fn index(self) -> usize {
        self as usize - 1
    }

    pub fn name(self) -> &'static str {
        match self {
            Route::Clock => "clock",
            Route::TickDone => "tick-done",
            Route::Poses => "poses",
            Route::Commands => "commands",
            Route::Coordination => "coordination",
            Route::Idleness => "idleness",
            Route::Scan => "scan",
            Route::Wake => "wake",
            Route::CoordinationTo => "coordination-to",
            Route::CoordinationLane => "coordination-lane",
        }
    }
}

/// Counts per route, without allocating in the forwarding loops.
#[derive(Clone, Copy, Debug, Default)]
pub struct RouteCounts([u64; Route::ALL.len()]);

impl RouteCounts {
    pub fn add(&mut self, route: Route) {
        self.0[route.index()] += 1;
    }

    /// The non-zero counts by route name (for the report).
    pub fn to_map(self) -> std::collections::BTreeMap<String, u64> {
        Route::ALL
            .into_iter()
            .filter(|r| self.0[r.index()] > 0)
            .map(|r| (r.name().to_string(), self.0[r.index()]))
            .collect()
    }
}

/// Length of the route prefix of a frame.
pub const PREFIX: usize = 2;

/// Encode `envelope` (the bytes of one `Envelope<P>`) for `route` into `out` (cleared first).
pub fn encode(route: Route, scan_agent: u8, envelope: &[u8], out: &mut Vec<u8>) {
    let used = envelope.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1).max(size_of::<Header>());
    out.clear();
    out.reserve(PREFIX + used);
    out.push(route as u8);
    out.push(scan_agent);
    out.extend_from_slice(&envelope[..used.min(envelope.len())]);
}

/// Encode a wake-up frame: (participant, event id) for every participant woken.
pub fn encode_wake(woken: impl Iterator<Item = (u8, u8)>, out: &mut Vec<u8>) {
    out.clear();
    out.push(Route::Wake as u8);
    out.push(0);
    for (who, event) in woken {
        out.extend_from_slice(&[who, event]);
    }
}

/// The (participant, event id) pairs of a wake-up frame's bytes.
pub fn wake_pairs(bytes: &[u8]) -> impl Iterator<Item = (u8, u8)> + '_ {
    bytes.chunks_exact(2).map(|p| (p[0], p[1]))
}

/// A decoded frame: its route, the scan agent, and the envelope bytes (zeros cut off).
#[derive(Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    pub route: Route,
    pub scan_agent: u8,
    pub bytes: &'a [u8],
}

impl Frame<'_> {
    /// The envelope's header (always present in a valid frame).
    pub fn header(&self) -> Header {
        // SAFETY: `decode` checked that at least `size_of::<Header>()` bytes are present; the
        // header is plain integers (`#[repr(C)]`, no padding), so any bytes are a valid value.
        unsafe { core::ptr::read_unaligned(self.bytes.as_ptr().cast::<Header>()) }
    }

    pub fn sender(&self) -> ParticipantId {
        self.header().sender
    }
}

/// Why a frame was refused.
#[derive(Debug, PartialEq, Eq)]
pub enum FrameError {
    TooShort(usize),
    UnknownRoute(u8),
}

/// Split a frame into route and envelope bytes; the caller checks the length against the
/// service's envelope size.
pub fn decode(frame: &[u8]) -> Result<Frame<'_>, FrameError> {
    if frame.len() < PREFIX {
        return Err(FrameError::TooShort(frame.len()));
    }
    let route = Route::from_tag(frame[0]).ok_or(FrameError::UnknownRoute(frame[0]))?;
    let least = if route == Route::Wake { 2 } else { size_of::<Header>() };
    if frame.len() < PREFIX + least || (route == Route::Wake && !frame.len().is_multiple_of(2)) {
        return Err(FrameError::TooShort(frame.len()));
    }
    Ok(Frame { route, scan_agent: frame[1], bytes: &frame[PREFIX..] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_without_their_trailing_zeros() {
        let mut envelope = vec![0u8; 4096];
        envelope[0] = 7; // run id
        envelope[100] = 9;
        let mut out = Vec::new();
        encode(Route::Scan, 3, &envelope, &mut out);
        assert_eq!(out.len(), PREFIX + 101);
        let f = decode(&out).unwrap();
        assert_eq!((f.route, f.scan_agent), (Route::Scan, 3));
        assert_eq!(f.bytes, &envelope[..101]);
        assert_eq!(f.header().run_id, 7);
        // an all-zero payload still carries its whole header
        encode(Route::Clock, 0, &[0u8; 80], &mut out);
        assert_eq!(out.len(), PREFIX + size_of::<Header>());
    }

    #[test]
    fn bad_frames_are_refused() {
        assert_eq!(decode(&[1, 0, 0]), Err(FrameError::TooShort(3)));
        assert_eq!(decode(&[1]), Err(FrameError::TooShort(1)));
        let mut f = vec![99u8, 0];
        f.extend([0u8; 48]);
        assert_eq!(decode(&f), Err(FrameError::UnknownRoute(99)));
        for r in Route::ALL {
            assert_eq!(Route::from_tag(r as u8), Some(r));
        }
        let mut w = Vec::new();
        encode_wake([(65u8, 0u8), (4, 2)].into_iter(), &mut w);
        let f = decode(&w).unwrap();
        assert_eq!(f.route, Route::Wake);
        assert_eq!(wake_pairs(f.bytes).collect::<Vec<_>>(), vec![(65, 0), (4, 2)]);
        assert_eq!(decode(&w[..5]), Err(FrameError::TooShort(5)));
        assert_eq!(decode(&w[..2]), Err(FrameError::TooShort(2)));
    }
}
