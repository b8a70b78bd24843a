//! Walking people: disc obstacles that walk the patrol graph along clear straight arcs, choosing
//! the next vertex at random (seeded), for `walk` then leave the building for `rest`.
//!
//! Person k starts its first walk at `k * (walk + rest) / count`, so with one person "one person
//! walks in the environment every couple of minutes" (the paper's real-robot experiments).
//! While resting a person is disabled in the physics world and invisible to sensors.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::SimTime;
use scenario::spec::PeopleSpec;
use scenario::time::SimDuration;

/// One person's state.
#[derive(Clone, Debug)]
pub struct Person {
    pub position: [f64; 2],
    pub radius: f64,
    pub walking: bool,
    from: u32,
    to: u32,
}

/// All walking people of a world.
pub struct People {
    spec: PeopleSpec,
    pub persons: Vec<Person>,
    rng: ChaCha8Rng,
    /// Vertices usable as walking nodes (they have at least one clear arc).
    nodes: Vec<u32>,
}

impl People {
    pub fn new(spec: PeopleSpec, seed: u64, arcs: &[Vec<u32>], positions: &[[f64; 2]]) -> People {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0x7065_6f70_6c65); // "people"
        let nodes: Vec<u32> = (0..arcs.len() as u32).filter(|v| !arcs[*v as usize].is_empty()).collect();
        let count = if nodes.is_empty() { 0 } else { spec.count as usize };
        let persons = (0..count)
            .map(|_| {
                let v = nodes[rng.random_range(0..nodes.len())];
                Person {
                    position: positions[v as usize],
                    radius: spec.radius,
                    walking: false,
                    from: v,
                    to: v,
                }
            })
            .collect();
        People { spec, persons, rng, nodes }
    }

    /// Is person `k` walking at time `t`?
    pub fn walking_at(&self, k: usize, t: SimTime) -> bool {
        let cycle = self.spec.walk.micros() + self.spec.rest.micros();
        if cycle == 0 {
            return true;
        }
        let offset = cycle * k as u64 / self.persons.len().max(1) as u64;
        let Some(since) = t.micros().checked_sub(offset) else { return false };
        since % cycle < self.spec.walk.micros()
    }

    /// Advance every person by `dt` to time `t`. Returns, per person, whether it (re)entered
    /// the building this step (so the caller teleports and enables its body) or left it.
    pub fn step(
        &mut self,
        t: SimTime,
        dt: SimDuration,
        arcs: &[Vec<u32>],
        positions: &[[f64; 2]],
        changes: &mut Vec<(usize, bool)>,
    ) {
        changes.clear();
        for k in 0..self.persons.len() {
            let walking = self.walking_at(k, t);
            if walking != self.persons[k].walking {
                if walking {
                    let v = self.nodes[self.rng.random_range(0..self.nodes.len())];
                    let p = &mut self.persons[k];
                    p.from = v;
                    p.to = v;
                    p.position = positions[v as usize];
                }
                self.persons[k].walking = walking;
                changes.push((k, walking));
            }
            if !walking {
                continue;
            }
            let mut budget = self.spec.speed * dt.as_secs_f64();
            while budget > 0.0 {
                let p = &self.persons[k];
                let goal = positions[p.to as usize];
                let d = ((goal[0] - p.position[0]).powi(2) + (goal[1] - p.position[1]).powi(2)).sqrt();
                if d <= budget {
                    budget -= d;
                    let here = p.to;
                    let next = &arcs[here as usize];
                    let choice =
                        if next.is_empty() { here } else { next[self.rng.random_range(0..next.len())] };
                    let p = &mut self.persons[k];
                    p.position = goal;
                    p.from = here;
                    p.to = choice;
                    if choice == here {
                        break;
                    }
                } else {
                    let p = &mut self.persons[k];
                    p.position[0] += (goal[0] - p.position[0]) / d * budget;
                    p.position[1] += (goal[1] - p.position[1]) / d * budget;
                    budget = 0.0;
                }
            }
        }
    }
}
