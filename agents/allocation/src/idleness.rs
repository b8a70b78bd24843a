//! The baselines' global instantaneous idleness estimate GII[v] (seconds since v was last
//! visited, as far as this robot knows), advanced with sim time and merged with broadcasts.

use scenario::time::SimTime;

use crate::message::{Idleness, MAX_VERTICES};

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

    /// GII[v] = min(GII[v] + dt, remote[v]) (advance first).
    pub fn merge(&mut self, now: SimTime, remote: &Idleness) {
        self.advance(now);
        for (v, &ms) in self.values.iter_mut().zip(remote.values()) {
            *v = v.min(ms as f64 * 1e-3);
        }
    }

    /// The broadcast form, with `next` reported as 0 idleness.
    pub fn to_message(&self, next: u32) -> Idleness {
        let mut m = Idleness {
            next,
            vertex_count: self.values.len().min(MAX_VERTICES) as u16,
            idleness_ms: [0; MAX_VERTICES],
        };
        for (i, v) in self.values.iter().take(MAX_VERTICES).enumerate() {
            m.idleness_ms[i] =
                if i as u32 == next { 0 } else { (v * 1e3).round().clamp(0.0, u32::MAX as f64) as u32 };
        }
        m
    }

    /// Population mean and standard deviation.
    pub fn mean_std(&self) -> (f64, f64) {
        let n = self.values.len() as f64;
        let mean = self.values.iter().sum::<f64>() / n;
        let var = self.values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt())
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
        let mut remote = Gii::new(3, 50.0, SimTime::ZERO).to_message(1);
        remote.idleness_ms[2] = 500_000;
        g.merge(SimTime::from_secs_f64(3.0), &remote);
        assert_eq!(g.values(), &[50.0, 0.0, 103.0]);
        assert_eq!(g.mean_std().0, 51.0);
    }
}
