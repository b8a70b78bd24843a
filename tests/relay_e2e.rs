//! The world's relay of the agents' broadcasts (`run --broadcasts relayed`, the default in a
//! lockstep run on one host) changes nothing but the transport: every method, with message
//! loss, duplicates and reordering, gives the same results byte for byte as `--broadcasts
//! direct`, and every agent reads and counts the same messages.

use integration_tests::{Run, agent_reports, describe, read_json, scratch, trials};

#[test]
fn relayed_broadcasts_give_the_results_of_direct_ones_byte_for_byte() {
    let out = scratch("relay-e2e");
    let faulty = ["--loss", "0.1", "--duplicate", "0.1", "--reorder", "0.1", "--record", "off"];
    let run = |broadcasts: &str| {
        let dir = out.join(broadcasts);
        let o = Run::default_scenario()
            .methods("saude,dtag,dtap,dtas")
            .agents(6)
            .duration("4m")
            .args(faulty)
            .args(["--broadcasts", broadcasts])
            .output(&dir);
        assert!(o.status.success(), "{broadcasts}: {}", describe(&o));
        dir
    };
    let (relayed, direct) = (run("relayed"), run("direct"));
    let (a, b) = (trials(&relayed), trials(&direct));
    assert_eq!(a.len(), 4);
    for (ra, rb) in a.iter().zip(&b) {
        let trial = ra.file_name().unwrap().to_string_lossy().to_string();
        for file in ["visits.csv", "timeseries.csv"] {
            let (fa, fb) = (std::fs::read(ra.join(file)).unwrap(), std::fs::read(rb.join(file)).unwrap());
            assert!(fa == fb, "{trial}: {file} differs between relayed and direct broadcasts");
        }
        let counts = |r: &serde_json::Value| {
            let keys =
                ["messages_sent", "messages_received", "messages_in_flight_at_exit", "samples_overflowed"];
            keys.map(|k| r[k].clone())
        };
        for (x, y) in agent_reports(ra).iter().zip(agent_reports(rb).iter()) {
            assert_eq!(counts(x), counts(y), "{trial}: agent {}", x["agent"]);
            assert_eq!(x["samples_overflowed"], 0, "{trial}");
        }
        // The relayed run really relayed: the world says how much.
        let log = std::fs::read_to_string(ra.join("world.log")).unwrap();
        let relayed_samples: u64 = log
            .split("; ")
            .find_map(|part| part.strip_suffix(" broadcast samples relayed"))
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{trial}: the world did not relay: {log}"));
        assert!(relayed_samples > 50, "{trial}: {relayed_samples} samples relayed");
        let direct_log = std::fs::read_to_string(rb.join("world.log")).unwrap();
        assert!(direct_log.contains("broadcasts direct"), "{trial}: {direct_log}");
        assert_eq!(read_json(&ra.join("world.json"))["robots_inside_walls"], 0);
    }
}
