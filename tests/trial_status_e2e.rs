//! A failed trial through `patrolbench run` with real processes: every DTAG agent exits with
//! status 2 at start-up (the `PATROLBENCH_TEST_AGENT_EXIT` hook, as an agent that gives up
//! does). The harness stops that trial's world at once instead of simulating an empty floor,
//! prints the reason (process, exit status, the last line of its log), shows "failed" for DTAG
//! in the terminal table, `summary.json`, `index.html` and every figure, leaves it out of the
//! ANOVA, and exits 3; `patrolbench report` re-renders the folder with the same rules.

use integration_tests::{
    Run, describe, read_json, run_patrolbench, scratch, shared_memory_entries_containing,
};

const HOOK_LINE: &str = "exiting with status 2 as PATROLBENCH_TEST_AGENT_EXIT asks";

#[test]
fn a_method_whose_agents_exit_2_is_failed_left_out_of_the_anova_and_the_run_exits_3() {
    let run = scratch("status-failed").join("run");
    let o = Run::preset("grid-test")
        .methods("saude,dtap,dtag")
        .agents(2)
        .duration("20m")
        .args(["--jobs", "1"])
        .env("PATROLBENCH_TEST_AGENT_EXIT", "dtag:all:2")
        .output(&run);
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(3), "{}", describe(&o));
    assert!(!stderr.contains("panicked"), "{}", describe(&o));
    // Told at once, on stderr, with the process, its exit and its last error line.
    let told = stderr.lines().find(|l| l.starts_with("FAILED: trial") && l.contains("dtag-2r-t1"));
    let told = told.unwrap_or_else(|| panic!("no FAILED line on stderr: {}", describe(&o)));
    assert!(told.contains("exited with status 2") && told.contains(HOOK_LINE), "{told}");
    // The table: DTAG's column says failed, the others have figures.
    let mean = stdout.lines().find(|l| l.starts_with("Mean")).expect("a Mean row");
    assert_eq!(mean.matches("failed").count(), 1, "{stdout}");
    assert_eq!(mean.split_whitespace().filter(|w| w.parse::<f64>().is_ok()).count(), 3, "{mean}");
    assert!(stdout.contains("DTAG: failed: 1 of 1 trials"), "{stdout}");

    let summary = read_json(&run.join("summary.json"));
    let trials = summary["trials"].as_array().unwrap();
    for t in trials {
        let dir = run.join(t["dir"].as_str().unwrap());
        let prefix = format!("pb{}_", read_json(&dir.join("harness.json"))["run_id"]);
        assert!(shared_memory_entries_containing(&prefix).is_empty(), "{prefix} left in shared memory");
        if t["method"] != "dtag" {
            assert_eq!(t["status"], "ok", "{t}");
            assert!(t["waiting"]["count"].as_u64().unwrap() > 0, "{t}");
            continue;
        }
        assert_eq!(t["status"], "failed", "{t}");
        let f = &t["failure"];
        assert!(f["process"].as_str().unwrap().starts_with("agent-"), "{f}");
        assert_eq!(f["exit"], "exited with status 2", "{f}");
        assert!(f["last_error_line"].as_str().unwrap().contains(HOOK_LINE), "{f}");
        assert_eq!(t["waiting"]["count"], 0, "{t}");
        // The world was stopped as soon as no agent was left, not run to 1200 s without robots.
        assert!(t["sim_seconds"].as_f64().unwrap() < 60.0, "{t}");
        assert_eq!(read_json(&dir.join("harness.json"))["status"], "failed");
    }
    let index = std::fs::read_to_string(run.join("index.html")).unwrap();
    assert!(index.contains("Left out of the ANOVA, the Tukey tables and the ranks"), "index.html");
    assert!(index.contains("<td class=\"bad\">failed</td>"), "index.html");
    let cd = std::fs::read_to_string(run.join("figures/cd-2r.svg")).unwrap();
    assert!(cd.contains("F(1, "), "SAUDE and DTAP still have an ANOVA: cd-2r.svg");
    assert!(!cd.contains("DTAG #") && cd.contains("left out (no figures): DTAG: failed"), "cd-2r.svg");
    for kind in ["bars", "histogram", "scatter"] {
        let svg = std::fs::read_to_string(run.join(format!("figures/{kind}-2r.svg"))).unwrap();
        assert!(svg.contains("DTAG: failed"), "{kind}-2r.svg");
    }

    // The same rules when the folder is rendered again.
    std::fs::remove_file(run.join("index.html")).unwrap();
    let again = run_patrolbench(&["report", run.to_str().unwrap()]);
    assert!(again.status.success(), "{}", describe(&again));
    let out = String::from_utf8_lossy(&again.stdout);
    assert!(out.contains("failed: trial trials/dtag-2r-t1") && out.contains(HOOK_LINE), "{out}");
    assert_eq!(std::fs::read_to_string(run.join("index.html")).unwrap(), index);
}
