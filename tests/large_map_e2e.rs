//! Graphs of any size with real processes: a generated 300-vertex map runs every method with 8
//! agents for 10 simulated minutes, every trial `ok`, every robot driving, every message
//! accounted for; on a 600-vertex map DTAG's idleness tables cross the bus as fragments. (A
//! completion's fragments cross iceoryx2 in bus/tests/multiprocess.rs: SAUDE's real robots
//! rarely drive 32 arcs between two goals on a generated map within a short run.)

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use integration_tests::*;

/// A generated map: a hall (cells of 0.05 m, walls one cell thick around it) holding a
/// `cols` x `rows` lattice of vertices `step` cells apart, each joined to its 4 neighbours, 1 m
/// from the walls, and robots spread along its middle.
struct Lattice {
    name: &'static str,
    cols: usize,
    rows: usize,
    /// Vertex spacing, cells.
    step: usize,
    robots: usize,
    duration: &'static str,
}

impl Lattice {
    const MARGIN: usize = 20;

    fn size(&self) -> (usize, usize) {
        (2 * Self::MARGIN + (self.cols - 1) * self.step, 2 * Self::MARGIN + (self.rows - 1) * self.step)
    }

    fn cell(&self, v: usize) -> (usize, usize) {
        (Self::MARGIN + (v % self.cols) * self.step, Self::MARGIN + (v / self.cols) * self.step)
    }

    fn write(&self, dir: &Path) -> PathBuf {
        let (w, h) = self.size();
        let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
        for r in (0..h).rev() {
            let wall_row = r == 0 || r == h - 1;
            pgm.extend((0..w).map(|c| if wall_row || c == 0 || c == w - 1 { 0u8 } else { 254 }));
        }
        let name = self.name;
        std::fs::write(dir.join(format!("{name}.pgm")), pgm).unwrap();
        std::fs::write(
            dir.join(format!("{name}.yaml")),
            format!("image: {name}.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"),
        )
        .unwrap();
        let n = self.cols * self.rows;
        let mut graph = format!("{n} {w} {h} 0.05 0 0\n");
        for v in 0..n {
            let (x, y) = self.cell(v);
            let (c, r) = (v % self.cols, v / self.cols);
            let mut nbs = Vec::new();
            if r + 1 < self.rows {
                nbs.push((v + self.cols, "N"));
            }
            if c + 1 < self.cols {
                nbs.push((v + 1, "E"));
            }
            if r > 0 {
                nbs.push((v - self.cols, "S"));
            }
            if c > 0 {
                nbs.push((v - 1, "W"));
            }
            graph += &format!("{v} {x} {y} {}", nbs.len());
            for (j, dir) in nbs {
                graph += &format!(" {j} {dir} {}", self.step);
            }
            graph += "\n";
        }
        std::fs::write(dir.join(format!("{name}.graph")), graph).unwrap();
        let robots = workspace_root().join("scenario/robots");
        let mut toml = format!(
            "name = \"{name}\"\ndescription = \"generated: a {n}-vertex lattice in a hall\"\nduration = \"{}\"\n\
             seed = 5\nmap = \"{name}.yaml\"\ngraph = \"{name}.graph\"\n",
            self.duration
        );
        // Spread along the middle rows, fast and slower robots alternating.
        for k in 0..self.robots {
            let row = (self.rows / 2 + k % 2).min(self.rows - 1);
            let start = row * self.cols + k * (self.cols - 1) / (self.robots - 1).max(1);
            let v = if k % 2 == 0 { 0.4 } else { 0.3 };
            toml += &format!(
                "\n[[robots]]\nname = \"R{k}\"\nurdf = \"{}\"\nmax_velocity = {v}\nmax_acceleration = 1.0\nmass = 0.1\n\
                 sensor = \"laser\"\nstart_vertex = {start}\n",
                robots.join(format!("robot_{}.urdf", k % 6)).display()
            );
        }
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, toml).unwrap();
        file
    }
}

fn kind_counts(v: &serde_json::Value) -> BTreeMap<String, u64> {
    v.as_object()
        .map(|o| o.iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap_or(0))).collect())
        .unwrap_or_default()
}

/// Run `map` with `methods` and check every trial: `ok`, every process exited cleanly, every
/// robot drove, every planned delivery received whole or in flight at the end, no fragment lost.
/// Returns, per kind, the samples beyond one per message (fragments, faults being off).
fn run_and_check(map: &Lattice, methods: &str) -> BTreeMap<String, u64> {
    let out = scratch(&format!("e2e-{}", map.name));
    let scenario = map.write(&out);
    let run = out.join("run");
    let started = std::time::Instant::now();
    let agents = map.robots.to_string();
    let o = Run::scenario(&scenario).methods(methods).agents(map.robots).output(&run);
    eprintln!(
        "{}: {methods}, {agents} agents, {}: {:.1} s wall",
        map.name,
        map.duration,
        started.elapsed().as_secs_f64()
    );
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    let trials_json = summary["trials"].as_array().unwrap();
    assert_eq!(trials_json.len(), methods.split(',').count());
    for t in trials_json {
        let m = t["method"].as_str().unwrap();
        assert_eq!(t["status"], "ok", "{m}: {}", t["failure"]);
        assert_eq!(t["targets"], map.cols * map.rows, "{m}");
        assert_eq!(t["processes"]["started"], map.robots + 1, "{m}");
        assert_eq!(t["processes"]["exited_ok"], map.robots + 1, "{m}: {}", t["processes"]);
        let robots = t["robots"].as_array().unwrap();
        assert_eq!(robots.len(), map.robots, "{m}");
        for r in robots {
            assert!(r["distance_m"].as_f64().unwrap() > 30.0, "{m}: a robot barely moved: {r}");
        }
    }
    let mut extra: BTreeMap<String, u64> = BTreeMap::new();
    for trial in trials(&run) {
        let name = trial.file_name().unwrap().to_string_lossy().to_string();
        let reports = agent_reports(&trial);
        assert_eq!(reports.len(), map.robots, "{name}");
        let mut delivered: BTreeMap<String, i64> = BTreeMap::new();
        let mut arrived: BTreeMap<String, i64> = BTreeMap::new();
        for r in &reports {
            let who = format!("{name} agent {}", r["agent"]);
            assert_eq!(r["exit_reason"], "final tick", "{who}");
            assert_eq!(r["messages_discarded_incomplete"], 0, "{who}");
            assert_eq!(r["samples_overflowed"], 0, "{who}");
            for (kind, c) in r["faults"]["per_kind"].as_object().unwrap() {
                let n = c["sent"].as_i64().unwrap() - c["dropped"].as_i64().unwrap()
                    + c["duplicated"].as_i64().unwrap();
                *delivered.entry(kind.clone()).or_default() += n;
            }
            for (kind, n) in kind_counts(&r["messages_received"])
                .into_iter()
                .chain(kind_counts(&r["messages_in_flight_at_exit"]))
            {
                *arrived.entry(kind).or_default() += n as i64;
            }
            // Without faults a broadcast is one sample per fragment.
            let sent = kind_counts(&r["messages_sent"]);
            for (kind, samples) in kind_counts(&r["samples_sent"]) {
                *extra.entry(kind.clone()).or_default() +=
                    samples.saturating_sub(sent.get(&kind).copied().unwrap_or(0));
            }
        }
        assert_eq!(delivered, arrived, "{name}: deliveries vs receipts per kind");
    }
    extra
}

/// The acceptance run: 300 vertices, every method, 8 agents, 10 simulated minutes.
#[test]
fn a_300_vertex_map_runs_every_method_with_8_agents() {
    let hall = Lattice { name: "hall300", cols: 50, rows: 6, step: 30, robots: 8, duration: "10m" };
    run_and_check(&hall, "saude,dtap,dtas,dtag");
}

/// Idleness tables bigger than one sample between real processes: a 600-vertex corridor, so
/// DTAG's every table is two samples; every one arrives whole.
#[test]
fn idleness_tables_bigger_than_a_sample_cross_the_bus_whole() {
    let corridor = Lattice { name: "corridor600", cols: 200, rows: 3, step: 5, robots: 2, duration: "4m" };
    let extra = run_and_check(&corridor, "dtag");
    assert!(extra.get("idleness").copied().unwrap_or(0) > 0, "no idleness table was fragmented: {extra:?}");
}
