//! Cost of the statistics and the report: the studentized range CDF and quantile, a Tukey HSD of
//! the paper's size (4 methods x 3 trials x 10 windows), the reference tour on Cumberland, and a
//! whole report rebuild of a small synthetic run.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use patrolbench::stats::{Group, ptukey, qtukey, tukey_hsd};
use std::hint::black_box;

fn distribution(c: &mut Criterion) {
    c.bench_function("ptukey(3.5; k=4, df=116)", |b| {
        b.iter(|| ptukey(black_box(3.5), black_box(4.0), black_box(116.0)))
    });
    c.bench_function("qtukey(0.95; k=4, df=116)", |b| {
        b.iter(|| qtukey(black_box(0.95), black_box(4.0), black_box(116.0)))
    });
}

fn tukey(c: &mut Criterion) {
    let groups: Vec<Group> = ["saude", "dtap", "dtas", "dtag"]
        .iter()
        .enumerate()
        .map(|(i, m)| Group {
            name: m.to_string(),
            values: (0..30).map(|j| 100.0 + 10.0 * i as f64 + ((j * 7919) % 23) as f64).collect(),
        })
        .collect();
    c.bench_function("tukey_hsd 4 methods x 30 windows", |b| b.iter(|| tukey_hsd(black_box(&groups), 0.05)));
}

fn tour(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenario/maps/cumberland/cumberland.graph");
    let graph = scenario::graph::load(std::path::Path::new(path)).unwrap();
    c.bench_function("short_tour cumberland (40 targets)", |b| {
        b.iter(|| patrolbench::bound::short_tour(black_box(&graph)))
    });
}

fn report(c: &mut Criterion) {
    let run = common::synthetic_run("bench");
    let mut g = c.benchmark_group("report");
    g.sample_size(10);
    g.bench_function("build_report synthetic (2 teams, 2 methods, 2 trials)", |b| {
        b.iter(|| patrolbench::report::build_report(black_box(&run)).unwrap())
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&run);
}

criterion_group!(benches, distribution, tukey, tour, report);
criterion_main!(benches);
