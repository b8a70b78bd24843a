//! A failed trial is never a result: written into a run folder it keeps its status and reason
//! but none of its rows or statistics, its method shows "failed" in the terminal table, the
//! report and every figure, and it is left out of the ANOVA, the Tukey tables and the ranks,
//! which say so. `patrolbench report` re-renders a run folder with the same rules, also when the
//! CSVs still hold the failed trial's rows (a folder edited by hand or written before).

mod common;

use common::*;
use patrolbench::report::{build, table3_text};
use patrolbench::results::{TrialFailure, TrialStatus, read_run, read_summary, write_run};

const THREE: [&str; 3] = ["saude", "dtap", "dtag"];

fn failure() -> TrialFailure {
    TrialFailure {
        process: "agent-1".into(),
        exit: "exited with status 2".into(),
        reason: "agent-1 exited with status 2".into(),
        last_error_line: Some("agent 1: robot 1 stuck for 120 s".into()),
        log: Some("agent-1.err.log".into()),
    }
}

/// SAUDE, DTAP and DTAG with 2 and 3 robots, 2 trials each; DTAG's trial 1 with 2 robots failed.
fn run_with_a_failed_trial(tag: &str) -> std::path::PathBuf {
    let run = fresh_dir(tag);
    let mut records = Vec::new();
    for agents in TEAMS {
        for method in THREE {
            for trial in 1..=TRIALS {
                write_trial(&run, method, agents, trial);
                let mut r = record(method, agents, trial, 5.0);
                if (method, agents, trial) == ("dtag", 2, 1) {
                    r.status = TrialStatus::Failed;
                    r.failure = Some(failure());
                    r.sim_seconds_seen = 0.1;
                }
                records.push(r);
            }
        }
    }
    let graph = square_graph();
    write_run(&run, &run_info(&graph, "square test"), &records).unwrap();
    run
}

#[test]
fn a_failed_trial_keeps_its_reason_and_none_of_its_figures() {
    let run = run_with_a_failed_trial("failed-summary");
    let summary = read_summary(&run.join("summary.json")).unwrap();
    let t = summary.trials.iter().find(|t| (t.method.as_str(), t.agents, t.trial) == ("dtag", 2, 1)).unwrap();
    assert_eq!(t.status, TrialStatus::Failed);
    assert_eq!(t.failure.as_ref(), Some(&failure()));
    assert_eq!(t.waiting.count, 0);
    assert!(t.waiting.mean.is_nan() && t.worst_idleness.is_nan(), "{:?}", t.waiting);
    // The world of the synthetic trial wrote its world.json: its own sim time wins.
    assert_eq!(t.sim_seconds, SIM_SECONDS);
    assert!(
        summary.trials.iter().filter(|t| t.method != "dtag" || t.agents != 2 || t.trial != 1).all(|t| t
            .status
            == TrialStatus::Ok
            && t.failure.is_none()
            && t.waiting.count > 0)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let failed = json["trials"].as_array().unwrap().iter().find(|t| t["dir"] == "trials/dtag-2r-t1").unwrap();
    assert_eq!(failed["status"], "failed");
    assert_eq!(failed["failure"]["last_error_line"], "agent 1: robot 1 stuck for 120 s");
    assert_eq!(json["trials"][0]["status"], "ok");
    assert_eq!(json["interrupted"], false);

    // None of its rows reach the run's CSVs.
    let data = read_run(&run).unwrap();
    let is_failed =
        |k: &patrolbench::results::TrialKey| (k.method.as_str(), k.agents, k.trial) == ("dtag", 2, 1);
    assert!(!data.visits.iter().any(|(k, _)| is_failed(k)));
    assert!(!data.windows.iter().any(|(k, _)| is_failed(k)));
    assert!(data.visits.iter().any(|(k, _)| (k.method.as_str(), k.agents, k.trial) == ("dtag", 2, 2)));
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn its_method_shows_failed_everywhere_and_is_left_out_of_the_anova() {
    let run = run_with_a_failed_trial("failed-report");
    let summary = read_summary(&run.join("summary.json")).unwrap();

    let text = table3_text(&summary);
    let two = text.split("3 robots").next().unwrap();
    let mean_row = two.lines().find(|l| l.starts_with("Mean")).unwrap();
    assert!(mean_row.trim_end().ends_with("failed") || mean_row.contains("failed"), "{two}");
    assert_eq!(mean_row.matches("failed").count(), 1, "{two}");
    assert!(two.contains("DTAG: failed: 1 of 2 trials"), "{two}");
    assert!(two.contains("agent 1: robot 1 stuck for 120 s"), "{two}");
    let three = text.split("3 robots").nth(1).unwrap();
    assert!(!three.contains("failed"), "the 3-robot DTAG trials ended ok: {three}");

    let report = build(&run, &summary).unwrap();
    let team2 = &report.teams[0];
    assert_eq!(team2.agents, 2);
    let tukey = team2.tukey.as_ref().expect("SAUDE and DTAP still have an ANOVA");
    assert_eq!(tukey.anova.groups, 2);
    assert!(tukey.ranked.iter().all(|r| r.name != "dtag"), "{:?}", tukey.ranked);
    assert!(tukey.pairs.iter().all(|p| p.a != "dtag" && p.b != "dtag"));
    assert_eq!(team2.left_out, ["DTAG: failed: 1 of 2 trials"]);
    let dtag = team2.methods.iter().find(|m| m.method == "dtag").unwrap();
    assert!(dtag.samples.is_empty() && dtag.window_means.is_empty() && dtag.table.mean.is_nan());
    assert_eq!(report.teams[1].tukey.as_ref().unwrap().anova.groups, 3, "every 3-robot method is in");

    let index = std::fs::read_to_string(&report.index).unwrap();
    assert!(index.contains("Left out of the ANOVA, the Tukey tables and the ranks"), "index.html");
    assert!(index.contains("<td class=\"bad\">failed</td>"), "index.html");
    assert!(index.contains("agent-1 exited with status 2"), "index.html");
    let cd = std::fs::read_to_string(run.join("figures/cd-2r.svg")).unwrap();
    assert!(cd.contains("left out (no figures): DTAG: failed"), "cd-2r.svg");
    assert!(!cd.contains("DTAG #"), "DTAG has no rank in cd-2r.svg");
    assert!(std::fs::read_to_string(run.join("figures/cd-3r.svg")).unwrap().contains("DTAG #"));
    for kind in ["bars", "histogram", "scatter"] {
        let svg = std::fs::read_to_string(run.join(format!("figures/{kind}-2r.svg"))).unwrap();
        assert!(svg.contains("DTAG: failed"), "{kind}-2r.svg");
    }
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn a_re_render_applies_the_same_rules_to_rows_still_in_the_csvs() {
    // A folder whose CSVs still hold every trial's rows (e.g. a summary edited by hand).
    let run = synthetic_run("failed-rerender");
    let mut summary = read_summary(&run.join("summary.json")).unwrap();
    for t in summary.trials.iter_mut().filter(|t| t.method == "dtag" && t.agents == 3) {
        t.status = TrialStatus::NoResults;
    }
    let report = build(&run, &summary).unwrap();
    let team3 = &report.teams[1];
    let dtag = team3.methods.iter().find(|m| m.method == "dtag").unwrap();
    assert!(dtag.samples.is_empty() && dtag.window_means.is_empty(), "rows of a trial without results");
    assert!(team3.tukey.as_ref().unwrap_err().contains("at least 2 groups"), "{:?}", team3.tukey);
    assert_eq!(team3.left_out, ["DTAG: no results: the world was killed on purpose"]);
    assert!(report.teams[0].tukey.is_ok());
    assert!(table3_text(&summary).contains("no results"));
    std::fs::remove_dir_all(&run).unwrap();
}
