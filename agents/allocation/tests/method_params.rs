//! `[methods.<section>]` tables of a scenario and `--set` overrides reach the methods' configs, and
//! a bad setting names the file, line and field.

use std::path::Path;

use allocation::method_params::MethodParams;
use scenario::embedded;
use scenario::source::FileSource;
use scenario::time::SimDuration;

fn grid_with(extra: &str) -> Result<scenario::spec::Scenario, scenario::spec::ScenarioError> {
    let src = embedded::find("grid-test").unwrap();
    let base = String::from_utf8(src.read(Path::new(src.toml)).unwrap()).unwrap();
    scenario::spec::parse(src, &format!("{base}\n{extra}"), Path::new(src.toml))
}

#[test]
fn scenario_tables_set_parameters_and_overrides_win() {
    let sc = grid_with("[methods.saude]\nwindow = \"2s\"\nrepeats = 5\n[methods.dtas]\ntheta_hop = -3.5\n")
        .unwrap();
    let p = MethodParams::from_scenario(&sc, &[("saude.repeats".into(), "4".into())]).unwrap();
    assert_eq!(p.saude.window, SimDuration::from_secs(2));
    assert_eq!(p.saude.repeats, 4);
    assert_eq!(p.dtas.theta_hop, -3.5);
    assert_eq!(p.dtap.theta_hop, MethodParams::default().dtap.theta_hop);
}

#[test]
fn a_bad_setting_names_the_file_line_and_field() {
    let src = embedded::find("grid-test").unwrap();
    let base_lines = String::from_utf8(src.read(Path::new(src.toml)).unwrap()).unwrap().lines().count();
    let sc = grid_with("[methods.saude]\nwindow = \"2s\"\nwindw = \"3s\"\n").unwrap();
    // The base text, the blank line the test adds, the table header, `window`, then `windw`.
    let line = base_lines + 4;
    let e = MethodParams::from_scenario(&sc, &[]).unwrap_err();
    assert_eq!(e.line, line);
    assert_eq!(e.field.as_deref(), Some("methods.saude.windw"));
    assert!(e.message.contains("unknown parameter 'windw' (valid: "), "{e}");
    let e = MethodParams::from_scenario(&sc, &[]).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:{line}", embedded::find("grid-test").unwrap().toml)), "{e}");
    let e = MethodParams::from_scenario(&grid_with("").unwrap(), &[("dtag.theta_nav".into(), "x".into())])
        .unwrap_err()
        .to_string();
    assert!(e.contains("'x' is not a finite number"), "{e}");
}

/// docs/fidelity.md lists every parameter a user can set (`cargo run -p allocation --example
/// params_table` prints the table).
#[test]
fn every_parameter_is_documented_in_fidelity_md() {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/fidelity.md"))
        .expect("docs/fidelity.md");
    let p = MethodParams::default();
    let mut missing = Vec::new();
    for m in allocation::Method::ALL {
        for (key, _) in p.entries_for(m) {
            if !doc.contains(&format!("`{key}`")) {
                missing.push(key);
            }
        }
    }
    assert!(missing.is_empty(), "not in docs/fidelity.md: {missing:?}");
}
