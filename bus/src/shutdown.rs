//! The process-wide shutdown latch: set once a SIGINT/SIGTERM was seen by any part of the bus
//! (a node's check, a waiter), read by every later check so a signal is answered once and for
//! all, whichever part saw it.

use std::sync::atomic::{AtomicBool, Ordering};

/// Latched once a SIGINT/SIGTERM was seen by any part of the bus in this process.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

pub(crate) fn latch_shutdown() {
    SHUTDOWN.store(true, Ordering::SeqCst);
}

pub(crate) fn shutdown_latched() -> bool {
    SHUTDOWN.load(Ordering::SeqCst)
}
