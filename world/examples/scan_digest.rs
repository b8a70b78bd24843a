//! A digest of every range scan of a scripted run: the world alone (as `world --scripted`
//! runs it) with every due scan's ranges, noise included, hashed in the order they are taken.
//! Two builds that print the same digest produced the same scans bit for bit; the result
//! files of `world --scripted` cannot show this, since the scripted driver ignores the scans.
//!
//! `cargo run --release -p world --example scan_digest -- [SCENARIO] [AGENTS] [DURATION] [SEED]`
//! (defaults: cumberland, 48, 5m, 42; SCENARIO is an embedded name or a .toml path).

use std::process::ExitCode;

use world::World;
use world::scripted::ScriptedDriver;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or_else(|| default.to_string());
    let name = arg(0, "cumberland");
    let scenario = match scenario::embedded::find(&name) {
        Some(e) => e.load().map_err(|e| e.to_string()),
        None => scenario::spec::load(std::path::Path::new(&name)).map_err(|e| e.to_string()),
    };
    let parsed = scenario.and_then(|s| {
        let agents: usize = arg(1, "48").parse().map_err(|e| format!("AGENTS: {e}"))?;
        let duration = scenario::time::parse_duration(&arg(2, "5m")).map_err(|e| format!("DURATION: {e}"))?;
        let seed: u64 = arg(3, "42").parse().map_err(|e| format!("SEED: {e}"))?;
        Ok((s, agents, duration, seed))
    });
    let (s, agents, duration, seed) = match parsed {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut w = match World::new(&s, agents, seed) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut driver = ScriptedDriver::new(&w, &s.graph, seed);
    let control_every = (s.rates.control_period().micros() / s.rates.physics_dt().micros()).max(1);
    let end = scenario::SimTime::ZERO + duration;
    let mut buf = vec![0.0f32; s.laser.beams.max(s.depth.beams) as usize];
    let mut commands = Vec::new();
    let (mut hash, mut scans) = (FNV_OFFSET, 0u64);
    let started = std::time::Instant::now();
    while w.time() < end {
        if w.tick() % control_every == 0 {
            driver.commands(&w, &mut commands);
        }
        w.step_physics(&commands);
        for r in 0..agents {
            if w.scan_due(r) {
                let n = w.sensor_spec(r).beams as usize;
                w.scan(r, &mut buf[..n]);
                for v in &buf[..n] {
                    hash = fnv1a(hash, &v.to_bits().to_le_bytes());
                }
                scans += 1;
            }
        }
    }
    println!(
        "{name}: {agents} robots, seed {seed}, {:.0} s simulated: {scans} scans, digest {hash:016x} ({:.2} s)",
        w.time().as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}
