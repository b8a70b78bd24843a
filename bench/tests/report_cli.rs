//! `patrolbench report DIR` end to end: it rebuilds the report of a run folder and prints the
//! table, and bad input (a missing folder, a malformed CSV or JSON file) gets one clear message
//! naming the file (and line) with a non-zero exit, never a panic.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn report(dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_patrolbench")).arg("report").arg(dir).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_clean_failure(o: &Output, needle: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "should fail: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    assert!(err.contains(needle), "message {err:?} does not contain {needle:?}");
    assert_eq!(err.trim().lines().count(), 1, "one clear message: {err}");
}

#[test]
fn report_rebuilds_figures_and_prints_the_table() {
    let run = common::synthetic_run("cli-ok");
    let o = report(&run);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("Mean") && out.contains("SAUDE") && out.contains("cyclic bound"), "{out}");
    assert!(run.join("index.html").is_file());
    assert!(run.join("figures/cd-3r.svg").is_file());
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn missing_folder_is_named() {
    let dir = std::env::temp_dir().join(format!("patrolbench-no-such-run-{}", std::process::id()));
    assert_clean_failure(&report(&dir), &format!("{}: no such folder", dir.display()));
}

#[test]
fn malformed_csv_names_file_and_line() {
    let run = common::synthetic_run("cli-csv");
    let path = run.join("visits.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[2] = lines[2].replacen(",1001,", ",1001,abc", 1);
    std::fs::write(&path, lines.join("\n")).unwrap();
    assert_clean_failure(&report(&run), &format!("{}:3: column time_s", path.display()));

    lines[2] = "saude,2,1".into();
    std::fs::write(&path, lines.join("\n")).unwrap();
    assert_clean_failure(&report(&run), "visits.csv:3: expected 10 fields, found 3");
    std::fs::remove_dir_all(&run).unwrap();
}

#[test]
fn wrong_header_and_bad_json_are_named() {
    let run = common::synthetic_run("cli-json");
    std::fs::write(run.join("timeseries.csv"), "time,whatever\n1,2\n").unwrap();
    assert_clean_failure(&report(&run), "timeseries.csv:1: expected the header");

    std::fs::write(run.join("summary.json"), "{\"schema_version\": 1,\n \"trials\": [}\n").unwrap();
    assert_clean_failure(&report(&run), "summary.json: ");
    assert_clean_failure(&report(&run), "line 2");
    std::fs::remove_dir_all(&run).unwrap();
}
