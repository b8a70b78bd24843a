//! Property tests of the input parsers (issue 8, in place of cargo-fuzz, which needs nightly):
//! arbitrary bytes and mutated valid files given to the patrol-graph, scenario, map YAML, PGM and
//! URDF parsers never panic; they return a value or a typed error whose message names the file.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use scenario::source::FsSource;
use scenario::{graph, map, robot, spec};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap()
}

/// A mutation of a text file, line by line: drop a line, duplicate one, replace one with junk,
/// or change one byte of one line.
#[derive(Clone, Debug)]
enum Mutation {
    Drop(usize),
    Duplicate(usize),
    Replace(usize, String),
    Byte(usize, usize, u8),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Drop),
        any::<usize>().prop_map(Mutation::Duplicate),
        (any::<usize>(), "[ -~]{0,12}").prop_map(|(i, s)| Mutation::Replace(i, s)),
        (any::<usize>(), any::<usize>(), any::<u8>()).prop_map(|(i, j, b)| Mutation::Byte(i, j, b)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn mutate(text: &str, muts: &[Mutation]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for m in muts {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match m {
            Mutation::Drop(i) => {
                lines.remove(i % n);
            }
            Mutation::Duplicate(i) => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            Mutation::Replace(i, s) => lines[i % n] = s.clone(),
            Mutation::Byte(i, j, b) => {
                let mut bytes = lines[i % n].clone().into_bytes();
                if !bytes.is_empty() {
                    let k = j % bytes.len();
                    bytes[k] = *b;
                }
                lines[i % n] = String::from_utf8_lossy(&bytes).into_owned();
            }
            Mutation::Truncate(i) => lines.truncate(i % n),
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn graph_parser_never_panics_on_arbitrary_text(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = graph::parse(&text, Path::new("fuzz.graph")) {
            prop_assert!(e.to_string().contains("fuzz.graph"), "{}", e);
        }
    }

    #[test]
    fn graph_parser_never_panics_on_mutated_graphs(muts in proptest::collection::vec(mutation(), 1..4)) {
        let text = mutate(&read("maps/grid/grid.graph"), &muts);
        if let Err(e) = graph::parse(&text, Path::new("grid.graph")) {
            prop_assert!(e.to_string().contains("grid.graph"), "{}", e);
        }
    }

    #[test]
    fn map_yaml_and_pgm_parsers_never_panic(
        muts in proptest::collection::vec(mutation(), 1..3),
        bytes in proptest::collection::vec(any::<u8>(), 0..200),
    ) {
        let yaml = mutate(&read("maps/grid/grid.yaml"), &muts);
        let _ = map::parse_yaml(&yaml, Path::new("grid.yaml"));
        let mut pgm = b"P5\n4 4\n255\n".to_vec();
        pgm.extend_from_slice(&bytes);
        let _ = map::parse_pgm(&pgm, Path::new("x.pgm"));
        let _ = map::parse_pgm(&bytes, Path::new("y.pgm"));
    }

    #[test]
    fn urdf_parser_never_panics_on_mutated_robots(muts in proptest::collection::vec(mutation(), 1..3)) {
        let text = mutate(&read("robots/robot_0.urdf"), &muts);
        let _ = robot::parse(&text, Path::new("robot_0.urdf"));
    }
}

proptest! {
    // Each case loads the grid map and graph, so fewer cases.
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn scenario_parser_never_panics_on_mutated_scenarios(muts in proptest::collection::vec(mutation(), 1..4)) {
        let path = root().join("scenarios/grid-test.toml");
        let text = mutate(&read("scenarios/grid-test.toml"), &muts);
        if let Err(e) = spec::parse(&FsSource, &text, &path) {
            prop_assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn scenario_parser_never_panics_on_arbitrary_text(text in "[ -~\n]{0,300}") {
        let path = root().join("scenarios/grid-test.toml");
        let _ = spec::parse(&FsSource, &text, &path);
    }
}
