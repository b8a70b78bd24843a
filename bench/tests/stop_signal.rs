//! The harness's SIGINT/SIGTERM handler survives iceoryx2 (in a test binary of its own: the
//! signals go to this whole process). iceoryx2 installs its own catcher the first time a node
//! waits, which replaced a handler installed before (the harness then ignored Ctrl-C); with
//! `install_stop_handler` the harness's flag is set and iceoryx2's catcher, chained behind it,
//! still tells a node in the default mode.

use patrolbench::supervise;

#[test]
fn the_stop_handler_survives_iceoryx2_and_chains_to_it() {
    supervise::install_stop_handler();
    let run_id = patrolbench::trial::fresh_run_id();
    // The default mode touches iceoryx2's signal handling at once (see `BusNode::open`).
    let node = bus::BusNode::open(run_id, bus::wire::HARNESS).expect("open a node");
    assert!(!supervise::stop_requested() && !node.shutdown_requested());

    // SAFETY: raise(3) touches no memory of ours, and SIGINT has a handler here (installed
    // above), so the process is not ended.
    assert_eq!(unsafe { libc::raise(libc::SIGINT) }, 0);
    assert!(supervise::stop_requested(), "the harness's handler was replaced");
    assert_eq!(supervise::stop_signal(), libc::SIGINT);
    assert!(node.shutdown_requested(), "iceoryx2's catcher was not chained");

    drop(node);
    let left = bus::cleanup::remove_run(run_id).expect("clean up");
    assert!(left.is_empty(), "{left:?}");
}
