//! One physics step, and one round of scans (every robot once, 360-beam laser; with the noise
//! draws, without them, and by the rapier oracle), for 6, 24 and 48 robots on Cumberland.
//! Real-time factor = 1 s / (50 steps + 10 scan rounds).
//!
//! `cargo bench -p world --bench world -- --warm-up-time 1 --measurement-time 3`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use world::World;
use world::scripted::ScriptedDriver;

fn setup(n: usize) -> (World, ScriptedDriver) {
    let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
    let mut w = World::new(&s, n, 1).unwrap();
    let mut d = ScriptedDriver::new(&w, &s.graph, 1);
    let mut cmds = Vec::new();
    // get the team moving (and spread out) before measuring
    for _ in 0..500 {
        d.commands(&w, &mut cmds);
        w.step_physics(&cmds);
    }
    (w, d)
}

fn bench(c: &mut Criterion) {
    for n in [6usize, 24, 48] {
        let (mut w, mut d) = setup(n);
        let mut cmds = Vec::new();
        d.commands(&w, &mut cmds);
        c.bench_with_input(BenchmarkId::new("physics_step", n), &n, |b, _| {
            let mut k = 0u32;
            b.iter(|| {
                k += 1;
                if k.is_multiple_of(5) {
                    d.commands(&w, &mut cmds);
                }
                w.step_physics(&cmds);
            })
        });
        let mut buf = vec![0.0f32; 360];
        c.bench_with_input(BenchmarkId::new("scan_round", n), &n, |b, _| {
            b.iter(|| {
                for r in 0..n {
                    w.scan(r, &mut buf);
                }
                std::hint::black_box(&buf);
            })
        });
        c.bench_with_input(BenchmarkId::new("scan_exact_round", n), &n, |b, _| {
            b.iter(|| {
                for r in 0..n {
                    w.scan_exact(r, &mut buf);
                }
                std::hint::black_box(&buf);
            })
        });
        c.bench_with_input(BenchmarkId::new("scan_round_oracle", n), &n, |b, _| {
            b.iter(|| {
                for r in 0..n {
                    w.scan_oracle(r, &mut buf);
                }
                std::hint::black_box(&buf);
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
