//! Two lockstep runs of the same scenario and seed with scripted commands give identical
//! result files; another seed gives different ones.

use world::scripted::run_in_process;

#[test]
fn same_scenario_and_seed_give_identical_results() {
    let s = scenario::embedded::find("grid-test").unwrap().load().unwrap();
    let dur = Some(scenario::time::SimDuration::from_secs(240));
    let a = run_in_process(&s, 4, 11, dur).unwrap();
    let b = run_in_process(&s, 4, 11, dur).unwrap();
    let c = run_in_process(&s, 4, 12, dur).unwrap();
    let va = a.monitor().visits_csv();
    assert!(va.lines().count() > 20, "the scripted robots should visit targets:\n{va}");
    assert_eq!(va, b.monitor().visits_csv());
    assert_eq!(a.monitor().timeseries_csv(), b.monitor().timeseries_csv());
    assert_eq!(a.monitor().summary_json(240.0), b.monitor().summary_json(240.0));
    assert_ne!(va, c.monitor().visits_csv(), "a different seed should change the run");
    assert_eq!(a.monitor().robots_inside_walls(), 0);
    assert_eq!(a.monitor().timeseries().len(), 1); // one row at 180 s
}
