//! The baselines' global instantaneous idleness estimate `GII[v]` (seconds since v was last
//! visited, as far as this robot knows), advanced with sim time and merged with broadcasts.

use scenario::stats::Summary;
use scenario::time::SimTime;

use crate::message::Idleness;

#[derive(Clone, Debug)]
pub struct Gii {
    values: Vec<f64>,
    updated: SimTime,
}

impl Gii {
    pub fn new(n: usize, initial_s: f64, now: SimTime) -> Self {
        Gii { values: vec![initial_s; n], updated: now }
    }

    /// Add the time elapsed since the last update to every vertex.
    pub fn advance(&mut self, now: SimTime) {
        let dt = now.saturating_since(self.updated).as_secs_f64();
        if dt > 0.0 {
            self.values.iter_mut().for_each(|v| *v += dt);
            self.updated = now;
        }
    }

    pub fn get(&self, v: u32) -> f64 {
        self.values[v as usize]
    }
    pub fn set(&mut self, v: u32, s: f64) {
        self.values[v as usize] = s;
    }
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// `GII[v] = min(GII[v] + dt, remote[v])` (advance first).
    pub fn merge(&mut self, now: SimTime, remote: &Idleness) {
        self.advance(now);
        for (v, &ms) in self.values.iter_mut().zip(remote.values()) {
            *v = v.min(ms as f64 * 1e-3);
        }
    }

    /// The broadcast form. `next` is the sender's next vertex (None: no next yet, sent as
    /// `graph::NONE`); with `zero_next`, `GII[next]` goes out as 0 (DTAG's de-conflicting; the SSI
    /// agents send their table as it stands). Every vertex's entry, in one allocation (a
    /// broadcast is an event: a visit or a goal, never a tick).
    pub fn to_message(&self, next: Option<u32>, zero_next: bool) -> Idleness {
        let next = next.unwrap_or(crate::graph::NONE);
        let idleness_ms = self
            .values
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if zero_next && i as u32 == next {
                    0
                } else {
                    (v * 1e3).round().clamp(0.0, u32::MAX as f64) as u32
                }
            })
            .collect();
        Idleness { next, idleness_ms }
    }

    /// Population mean and standard deviation of the table ([`Summary::of`]; NaN for a graph
    /// without vertices, which compares false with everything, so no vertex stands out).
    pub fn mean_std(&self) -> (f64, f64) {
        Summary::of(&self.values).map_or((f64::NAN, f64::NAN), |s| (s.mean, s.std))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advance_merge_and_encode() {
        let mut g = Gii::new(3, 100.0, SimTime::ZERO);
        g.advance(SimTime::from_secs_f64(2.0));
        assert_eq!(g.values(), &[102.0, 102.0, 102.0]);
        let mut remote = Gii::new(3, 50.0, SimTime::ZERO).to_message(Some(1), true);
        assert_eq!(remote.values(), &[50_000, 0, 50_000]);
        remote.idleness_ms = [50_000, 0, 500_000].into();
        g.merge(SimTime::from_secs_f64(3.0), &remote);
        assert_eq!(g.values(), &[50.0, 0.0, 103.0]);
        assert_eq!(g.mean_std().0, 51.0);
        let kept = g.to_message(Some(2), false);
        assert_eq!((kept.next, kept.values()[2]), (2, 103_000));
        assert_eq!(g.to_message(None, true).next, crate::graph::NONE);
    }
}
