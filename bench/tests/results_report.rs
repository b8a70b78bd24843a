//! Results files and reports from a synthetic run folder: the run-level files are built from the
//! trial folders and read back unchanged, the deterministic summary ignores wall-clock fields,
//! the report holds index.html and every figure as well-formed, reproducible SVG, and the
//! reference bound and Table-3 text show what users read.

mod common;

use common::*;
use patrolbench::bound;
use patrolbench::report::{build_report, table3_text};
use patrolbench::results::{self, read_run, read_summary, write_run};
use quick_xml::Reader;
use quick_xml::events::Event;

#[test]
fn write_run_then_read_back() {
    let graph = square_graph();
    let (run, records) = synthetic_trials("roundtrip", 10.0);
    let summary = write_run(&run, &run_info(&graph, "square test"), &records).unwrap();
    assert_eq!(read_summary(&run.join("summary.json")).unwrap(), summary);

    // Ordered by team, paper method order (SAUDE before DTAG), trial.
    let order: Vec<(u32, &str, u32)> =
        summary.trials.iter().map(|t| (t.agents, t.method.as_str(), t.trial)).collect();
    assert_eq!(
        order,
        [
            (2, "saude", 1),
            (2, "saude", 2),
            (2, "dtag", 1),
            (2, "dtag", 2),
            (3, "saude", 1),
            (3, "saude", 2),
            (3, "dtag", 1),
            (3, "dtag", 2)
        ]
    );

    // Run-level CSVs are the trial rows behind method,agents,trial,seed, byte for byte.
    let data = read_run(&run).unwrap();
    let t = &summary.trials[0];
    let trial_rows = std::fs::read_to_string(run.join(&t.dir).join("visits.csv")).unwrap();
    let run_rows = std::fs::read_to_string(run.join("visits.csv")).unwrap();
    for line in trial_rows.lines().skip(1) {
        assert!(run_rows.contains(&format!("saude,2,1,1001,{line}\n")), "missing {line}");
    }
    let intervals = data.visits.iter().filter(|(_, v)| v.interval.is_some()).count() as u64;
    assert_eq!(intervals, summary.trials.iter().map(|t| t.waiting.count).sum::<u64>());
    assert_eq!(data.visits.len() as u64, summary.trials.iter().map(|t| t.total_visits).sum::<u64>());
    assert_eq!(data.windows.len(), summary.trials.len() * 10);

    // A dead agent process is reported.
    let dead = summary.trials.iter().find(|t| t.method == "dtag" && t.trial == 2).unwrap();
    assert_eq!(dead.processes.died, 1);
    assert_eq!(dead.processes.deaths[0].name, "agent-1");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    for key in [
        "method",
        "agents",
        "trial",
        "seed",
        "sim_seconds",
        "wall_seconds",
        "targets",
        "targets_never_visited",
        "waiting",
        "faults",
        "processes",
    ] {
        assert!(json["trials"][0].get(key).is_some(), "summary trial lacks {key}");
    }
    for key in ["mean", "std", "max", "count"] {
        assert!(json["trials"][0]["waiting"].get(key).is_some());
    }
    assert_eq!(json["trials"][7]["processes"]["died"], 1);
    assert_eq!(json["schema_version"], 1);
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn deterministic_part_ignores_wall_clock() {
    let graph = square_graph();
    let (a, ra) = synthetic_trials("det-a", 10.0);
    let (b, rb) = synthetic_trials("det-b", 99.0);
    // Each run names its own folder (a copied scenario, the --out option).
    let mut info_a = run_info(&graph, "square test");
    info_a.scenario.file = a.join("scenario/square.toml").display().to_string();
    info_a.created_by = format!("patrolbench run --out {}", a.display());
    let mut info_b = run_info(&graph, "square test");
    info_b.scenario.file = b.join("scenario/square.toml").display().to_string();
    info_b.created_by = format!("patrolbench run --out {}", b.display());
    let sa = write_run(&a, &info_a, &ra).unwrap();
    let sb = write_run(&b, &info_b, &rb).unwrap();
    assert_eq!(sa.scenario.file, "scenario/square.toml");
    assert_ne!(sa.full_json(), sb.full_json());
    assert_eq!(sa.deterministic_json(), sb.deterministic_json());
    assert!(!sa.deterministic_json().contains("wall_"));
    for f in ["visits.csv", "timeseries.csv"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
    }
    std::fs::remove_dir_all(&a).unwrap();
    std::fs::remove_dir_all(&b).unwrap();
}

#[test]
fn duplicate_trial_records_are_rejected() {
    let graph = square_graph();
    let (run, mut records) = synthetic_trials("dup", 1.0);
    records.push(records[0].clone());
    let err = write_run(&run, &run_info(&graph, "x"), &records).unwrap_err();
    assert!(err.to_string().contains("appears twice"), "{err}");
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn missing_trial_file_names_it() {
    let graph = square_graph();
    let (run, records) = synthetic_trials("missing", 1.0);
    let world = run.join(results::trial_dir("saude", 3, 2)).join("world.json");
    std::fs::remove_file(&world).unwrap();
    let err = write_run(&run, &run_info(&graph, "x"), &records).unwrap_err();
    assert!(err.to_string().contains(&world.display().to_string()), "{err}");
    std::fs::remove_dir_all(&run).unwrap();
}

/// Checks XML well-formedness: every tag closed in order, one root element.
fn assert_well_formed(svg: &str, name: &str) {
    let mut reader = Reader::from_str(svg);
    reader.config_mut().check_end_names = true;
    let (mut depth, mut roots) = (0i64, 0);
    loop {
        match reader.read_event() {
            Ok(Event::Start(e)) => {
                if depth == 0 {
                    roots += 1;
                    assert_eq!(e.name().as_ref(), b"svg", "{name}: root is not <svg>");
                }
                depth += 1;
            }
            Ok(Event::Empty(_)) if depth == 0 => roots += 1,
            Ok(Event::End(_)) => depth -= 1,
            Ok(Event::Eof) => break,
            Ok(_) => {}
            Err(e) => panic!("{name}: malformed XML at {}: {e}", reader.buffer_position()),
        }
        assert!(depth >= 0, "{name}: unbalanced closing tag");
    }
    assert_eq!((depth, roots), (0, 1), "{name}: unclosed elements or several roots");
}

#[test]
fn report_has_index_and_every_figure_well_formed_and_reproducible() {
    let run = synthetic_run("report");
    let report = build_report(&run).unwrap();
    let index = std::fs::read_to_string(&report.index).unwrap();
    assert_eq!(report.figures.len(), 8, "4 figures per team size, 2 team sizes");
    let mut first = Vec::new();
    for agents in TEAMS {
        for kind in ["bars", "histogram", "scatter", "cd"] {
            let rel = format!("figures/{kind}-{agents}r.svg");
            assert!(index.contains(&format!("src=\"{rel}\"")), "index.html does not show {rel}");
            let svg = std::fs::read_to_string(run.join(&rel)).unwrap();
            assert_well_formed(&svg, &rel);
            assert!(svg.contains("SAUDE") && svg.contains("DTAG"), "{rel} lacks the method names");
            first.push(svg);
        }
    }
    // The bound is drawn, the CD diagram reports the ANOVA.
    assert!(first[0].contains("cyclic bound"));
    assert!(first[3].contains("ANOVA with Tukey, 2 robots: F(1, 38)"), "cd diagram caption");
    // No external resources.
    assert!(!index.contains("http://") && !index.contains("https://") && !index.contains("<script"));
    for needle in [
        "Mean",
        "std dev",
        "Max",
        "cyclic bound",
        "LS mean %",
        "agent-1: signal 9 at 600.0 s",
        "p adj",
        "announce_to_decision_sim",
    ] {
        assert!(index.contains(needle), "index.html lacks {needle:?}");
    }

    // Same input, same bytes.
    build_report(&run).unwrap();
    let mut i = 0;
    for agents in TEAMS {
        for kind in ["bars", "histogram", "scatter", "cd"] {
            let svg = std::fs::read_to_string(run.join(format!("figures/{kind}-{agents}r.svg"))).unwrap();
            assert_eq!(svg, first[i], "{kind}-{agents}r.svg differs between two builds");
            i += 1;
        }
    }
    assert_eq!(std::fs::read_to_string(&report.index).unwrap(), index);
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn tukey_separates_the_synthetic_methods() {
    let run = synthetic_run("tukey");
    let report = build_report(&run).unwrap();
    for team in &report.teams {
        let t = team.tukey.as_ref().unwrap();
        assert_eq!(t.ranked[0].name, "saude", "SAUDE waits less in the synthetic data");
        assert!(t.pairs[0].significant, "{:?}", t.pairs[0]);
        assert_eq!(t.ranked[0].letters, "A");
        assert_eq!(t.ranked[1].letters, "B");
        // 10 windows per trial, 2 trials per method.
        assert_eq!(t.ranked[0].n, 20);
    }
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn table3_text_shows_methods_bound_and_pooled_stats() {
    let run = synthetic_run("table");
    let summary = read_summary(&run.join("summary.json")).unwrap();
    let text = table3_text(&summary);
    assert!(text.contains("2 robots (2 trials per method"), "{text}");
    assert!(text.contains("SAUDE") && text.contains("DTAG") && text.contains("cyclic bound"));
    // Square of 40 m perimeter, speeds 0.4 + 0.2 m/s: 40 / 0.6 = 66.7 s; 3 robots 40 / 1.0 = 40.0 s.
    assert!(text.contains("66.7"), "{text}");
    assert!(text.contains("40.0"), "{text}");
    // The SAUDE mean pooled over trials equals the mean of all its intervals in visits.csv.
    let data = read_run(&run).unwrap();
    let w: Vec<f64> = data
        .visits
        .iter()
        .filter(|(k, _)| k.agents == 2 && k.method == "saude")
        .filter_map(|(_, v)| v.interval.map(|w| w.as_secs_f64()))
        .collect();
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    let saude_mean_row = text.lines().nth(2).unwrap();
    assert!(saude_mean_row.contains(&format!("{mean:.1}")), "{saude_mean_row} vs {mean}");
    assert!(!text.contains("paper"), "not a Cumberland run");

    let mut cumberland = summary.clone();
    cumberland.scenario.name = "cumberland".into();
    cumberland.scenario.duration_seconds = 1800.0;
    for t in &mut cumberland.trials {
        t.faults = Default::default();
    }
    // The paper's columns only for the paper's experiment: not with a fault in any trial.
    let mut faulty = cumberland.clone();
    faulty.trials[0].faults.dropped = 1;
    assert!(!table3_text(&faulty).contains("paper"), "a run with faults is not the paper's experiment");
    let mut shorter = cumberland.clone();
    shorter.scenario.duration_seconds = 600.0;
    assert!(!table3_text(&shorter).contains("paper"), "10 minutes is not the paper's experiment");
    let text = table3_text(&cumberland);
    assert!(text.contains("paper, Table 3 (2 virtual robots, Cumberland)"), "{text}");
    assert!(text.contains("270.5") && text.contains("565.9"), "{text}");
    // Only SAUDE and DTAG are shared; the paper has SAUDE 270.5 < DTAG 351.4 for the mean.
    assert!(text.contains("Mean: ours SAUDE < DTAG; paper SAUDE < DTAG (same order)"), "{text}");
    assert!(text.contains("Max: ours SAUDE < DTAG; paper DTAG < SAUDE (different order)"), "{text}");
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn bound_of_a_square_is_its_perimeter_over_team_speed() {
    let graph = square_graph();
    let d = bound::all_pairs_metres(&graph);
    assert!((d[0][2] - 20.0).abs() < 1e-9);
    let tour = bound::short_tour(&graph).unwrap();
    assert!((tour.length_m - 40.0).abs() < 1e-9, "{tour:?}");
    let mut sorted = tour.order.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, [0, 1, 2, 3]);
    let b = bound::cyclic_bound(&tour, &[0.5, 0.5]).unwrap();
    assert!((b.worst_idleness_s - 40.0).abs() < 1e-9);
    assert!(bound::cyclic_bound(&tour, &[]).is_err());
    assert!(bound::cyclic_bound(&tour, &[0.4, -1.0]).is_err());
}

#[test]
fn bound_tour_on_cumberland_is_deterministic_and_plausible() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenario/maps/cumberland/cumberland.graph");
    let graph = scenario::graph::load(std::path::Path::new(path)).unwrap();
    let a = bound::short_tour(&graph).unwrap();
    assert_eq!(a, bound::short_tour(&graph).unwrap());
    let mut sorted = a.order.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..40).collect::<Vec<u32>>());
    // A closed tour is at least the sum over targets of the distance to the nearest other
    // target, and at most twice the total edge length (walking around a spanning tree).
    let d = bound::all_pairs_metres(&graph);
    let nearest: f64 =
        (0..40).map(|i| (0..40).filter(|&j| j != i).map(|j| d[i][j]).fold(f64::INFINITY, f64::min)).sum();
    let edges: f64 = graph.undirected_edges().iter().map(|e| e.cost_ab_px as f64 * graph.resolution).sum();
    assert!(a.length_m >= nearest - 1e-9 && a.length_m <= 2.0 * edges, "{}", a.length_m);
}

#[test]
fn report_of_a_single_method_says_why_there_is_no_anova() {
    let run = synthetic_run("single");
    let mut summary = read_summary(&run.join("summary.json")).unwrap();
    summary.trials.retain(|t| t.method == "saude");
    let report = patrolbench::report::build(&run, &summary).unwrap();
    assert!(report.teams.iter().all(|t| t.tukey.is_err()));
    let index = std::fs::read_to_string(&report.index).unwrap();
    assert!(index.contains("ANOVA / Tukey not computed: ANOVA needs at least 2 groups, got 1"), "{index}");
    let cd = std::fs::read_to_string(run.join("figures/cd-2r.svg")).unwrap();
    assert_well_formed(&cd, "cd-2r.svg");
    assert!(cd.contains("not computed"));
    std::fs::remove_dir_all(&run).unwrap();
}
