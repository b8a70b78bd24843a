//! Supervision of the world and agent child processes of one trial.
//!
//! Every child gets a waiter thread that blocks in `wait()` and reports the exit over a channel,
//! so the harness learns of a death as it happens without polling. A child that exits with a
//! non-zero status or dies of a signal is recorded, never ignored. Ctrl-C (SIGINT) and SIGTERM
//! reaching the harness are turned into a flag the trial loop reads, so it can stop every child
//! cleanly (SIGTERM, then SIGKILL after a grace period) and clean up shared memory; a second one
//! ends the harness at once. A child dies with the harness ([`die_with_parent`]), so a harness
//! killed outright (SIGKILL) leaves no process behind, and [`clean_stale_runs`] removes the
//! shared memory such a run left at the next start.

use std::collections::BTreeMap;
use std::io;
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

/// How a child process ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Exit {
    /// Exit status 0.
    Ok,
    /// A non-zero exit status.
    Failed(i32),
    /// Killed by a signal (e.g. 9 for SIGKILL, 11 for SIGSEGV).
    Signalled(i32),
}

impl Exit {
    pub fn is_ok(&self) -> bool {
        matches!(self, Exit::Ok)
    }

    pub fn describe(&self) -> String {
        match self {
            Exit::Ok => "exited with status 0".into(),
            Exit::Failed(code) => format!("exited with status {code}"),
            Exit::Signalled(sig) => format!("was killed by signal {sig} ({})", signal_name(*sig)),
        }
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        _ => "signal",
    }
}

/// What a child used, from the kernel's accounting at its exit (`wait4`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Usage {
    /// Peak resident set size, KiB.
    pub max_rss_kib: u64,
    /// User plus system CPU time, seconds.
    pub cpu_seconds: f64,
}

/// One exit, as reported by a waiter thread.
#[derive(Clone, Debug)]
pub struct ExitEvent {
    pub name: String,
    pub pid: u32,
    pub exit: Exit,
    /// When the harness learned of the exit, relative to the supervisor's start.
    pub after: Duration,
    pub usage: Usage,
}

/// What the supervisor knows of one child.
#[derive(Clone, Debug)]
pub struct ChildRecord {
    pub name: String,
    pub pid: u32,
    /// `None` while running.
    pub exit: Option<Exit>,
    /// True when the harness itself killed it on purpose (fault injection or shutdown):
    /// such a death is reported as injected, not as a failure.
    pub killed_by_harness: bool,
    /// Resources used, once it has exited.
    pub usage: Option<Usage>,
}

/// Counts for `summary.json`'s `processes` object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ProcessCounts {
    pub started: u32,
    pub exited_ok: u32,
    pub died: u32,
}

/// Starts children and reports their exits.
pub struct Supervisor {
    start: Instant,
    events_tx: mpsc::Sender<ExitEvent>,
    events_rx: mpsc::Receiver<ExitEvent>,
    children: BTreeMap<String, ChildRecord>,
}

impl Default for Supervisor {
    fn default() -> Self {
        Self::new()
    }
}

impl Supervisor {
    pub fn new() -> Self {
        let (events_tx, events_rx) = mpsc::channel();
        Supervisor { start: Instant::now(), events_tx, events_rx, children: BTreeMap::new() }
    }

    /// Start `command` as the child called `name` (unique within this supervisor).
    pub fn spawn(&mut self, name: &str, command: &mut Command) -> io::Result<u32> {
        if self.children.get(name).is_some_and(|c| c.exit.is_none()) {
            return Err(io::Error::new(io::ErrorKind::AlreadyExists, format!("{name} is already running")));
        }
        die_with_parent(command);
        let child: Child = command.spawn().map_err(|e| {
            io::Error::new(e.kind(), format!("cannot start {name} ({:?}): {e}", command.get_program()))
        })?;
        let pid = child.id();
        self.children.insert(
            name.to_string(),
            ChildRecord { name: name.into(), pid, exit: None, killed_by_harness: false, usage: None },
        );
        let tx = self.events_tx.clone();
        let start = self.start;
        let owned_name = name.to_string();
        thread::Builder::new().name(format!("wait-{name}")).spawn(move || {
            let (exit, usage) = wait_with_usage(child);
            let _ = tx.send(ExitEvent { name: owned_name, pid, exit, after: start.elapsed(), usage });
        })?;
        Ok(pid)
    }

    pub fn pid(&self, name: &str) -> Option<u32> {
        self.children.get(name).filter(|c| c.exit.is_none()).map(|c| c.pid)
    }

    pub fn is_running(&self, name: &str) -> bool {
        self.pid(name).is_some()
    }

    pub fn running(&self) -> impl Iterator<Item = &ChildRecord> {
        self.children.values().filter(|c| c.exit.is_none())
    }

    pub fn records(&self) -> impl Iterator<Item = &ChildRecord> {
        self.children.values()
    }

    /// Send `signal` to a running child; `on_purpose` marks the death as the harness's doing.
    pub fn signal(&mut self, name: &str, signal: i32, on_purpose: bool) -> bool {
        let Some(record) = self.children.get_mut(name).filter(|c| c.exit.is_none()) else {
            return false;
        };
        record.killed_by_harness |= on_purpose;
        // SAFETY: kill(2) with a pid we started and have not reaped yet (the waiter thread
        // reaps it only after it exits, and the record is still marked running).
        unsafe { libc::kill(record.pid as libc::pid_t, signal) == 0 }
    }

    /// Wait up to `timeout` for the next exit; records it and returns it.
    pub fn next_exit(&mut self, timeout: Duration) -> Option<ExitEvent> {
        let event = self.events_rx.recv_timeout(timeout).ok()?;
        if let Some(record) = self.children.get_mut(&event.name)
            && record.pid == event.pid
        {
            record.exit = Some(event.exit.clone());
            record.usage = Some(event.usage);
        }
        Some(event)
    }

    /// Stop every running child: SIGTERM, wait up to `grace`, then SIGKILL the rest and reap them.
    /// Returns the exits observed meanwhile.
    pub fn shutdown(&mut self, grace: Duration) -> Vec<ExitEvent> {
        let names: Vec<String> = self.running().map(|c| c.name.clone()).collect();
        for name in &names {
            self.signal(name, libc::SIGTERM, false);
        }
        let mut events = Vec::new();
        let deadline = Instant::now() + grace;
        while self.running().next().is_some() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Some(e) = self.next_exit(left) {
                events.push(e);
            }
        }
        let stubborn: Vec<String> = self.running().map(|c| c.name.clone()).collect();
        for name in &stubborn {
            self.signal(name, libc::SIGKILL, false);
        }
        while self.running().next().is_some() {
            match self.next_exit(Duration::from_secs(5)) {
                Some(e) => events.push(e),
                None => break,
            }
        }
        events
    }

    pub fn counts(&self) -> ProcessCounts {
        let mut c = ProcessCounts { started: self.children.len() as u32, ..Default::default() };
        for r in self.children.values() {
            match &r.exit {
                Some(Exit::Ok) => c.exited_ok += 1,
                Some(_) => c.died += 1,
                None => {}
            }
        }
        c
    }
}

/// Reap `child` with wait4(2), which also reports the resources it used.
fn wait_with_usage(child: Child) -> (Exit, Usage) {
    let pid = child.id() as libc::pid_t;
    // The Child handle is only dropped (never waited on), so this thread is its only reaper.
    drop(child);
    let mut status: libc::c_int = 0;
    // SAFETY: an all-zero rusage is a valid value to be overwritten by the kernel.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: wait4 writes one c_int and one rusage through valid, exclusive pointers; the pid
        // is our child and this thread its only reaper.
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
        if r == pid {
            break;
        }
        if r == -1 && io::Error::last_os_error().kind() == io::ErrorKind::Interrupted {
            continue;
        }
        return (Exit::Failed(-1), Usage::default());
    }
    let exit = if libc::WIFEXITED(status) {
        match libc::WEXITSTATUS(status) {
            0 => Exit::Ok,
            code => Exit::Failed(code),
        }
    } else if libc::WIFSIGNALED(status) {
        Exit::Signalled(libc::WTERMSIG(status))
    } else {
        Exit::Failed(-1)
    };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let usage =
        Usage { max_rss_kib: ru.ru_maxrss.max(0) as u64, cpu_seconds: secs(ru.ru_utime) + secs(ru.ru_stime) };
    (exit, usage)
}

/// Make `command`'s process receive SIGKILL when the harness thread that spawns it ends (the
/// whole harness dying, SIGKILL included), so no world or agent outlives a killed harness.
///
/// The kernel ties PR_SET_PDEATHSIG to the spawning thread: every child is spawned from a thread
/// that outlives it (a trial's thread reaps its children before it moves on). A harness that
/// died between the fork and the prctl would never send the signal: the child then has another
/// parent already and exits at once instead of running orphaned.
pub fn die_with_parent(command: &mut Command) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: `pre_exec` requires the closure to be safe in a forked child of a possibly
    // multi-threaded parent: it only calls prctl(2) and getppid(2), both async-signal-safe,
    // and allocates nothing (its error is a plain errno).
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                // The harness died while starting this process, so no one reads the error: a
                // plain errno, since building a message would allocate in the forked child.
                return Err(io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

/// Clean what dead runs left in shared memory (a harness killed outright, its children with it)
/// and say what was removed on stderr, prefixed with `tool` (e.g. "patrolbench run"). Live runs,
/// this machine's other harnesses' included, are left alone.
pub fn clean_stale_runs(tool: &str) {
    match bus::cleanup::cleanup_stale_runs() {
        Ok(report) => {
            for r in &report.removed_runs {
                let host = if r.host == bus::hosts::MAIN_HOST {
                    String::new()
                } else {
                    format!(" (host {})", r.host)
                };
                eprintln!(
                    "{tool}: removed the shared memory of dead run {}{host}: {} dead node(s), {} of its {} entries in /dev/shm",
                    r.run_id,
                    r.dead_nodes,
                    r.entries_before - r.entries_after.min(r.entries_before),
                    r.entries_before
                );
                if r.entries_after > 0 {
                    eprintln!(
                        "{tool}: dead run {}: {} entries could not be removed",
                        r.run_id, r.entries_after
                    );
                }
            }
            for f in &report.failures {
                eprintln!("{tool}: cleaning a dead run's shared memory: {f}");
            }
        }
        Err(e) => eprintln!("{tool}: cleaning dead runs' shared memory: {e}"),
    }
}

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);
static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    // Only async-signal-safe work here: set flags, or end the process.
    if STOP_REQUESTED.swap(true, Ordering::SeqCst) {
        // A second Ctrl-C: the user does not want to wait for the orderly stop. The children die
        // with the harness (`die_with_parent`); the next run cleans their shared memory.
        // SAFETY: _exit(2) is async-signal-safe and runs no destructors or atexit handlers that
        // could observe state this signal interrupted.
        unsafe { libc::_exit(130) };
    }
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
}

/// Route SIGINT and SIGTERM to a flag instead of killing the harness, so it can shut its
/// children down and clean shared memory first. iceoryx2 would otherwise replace the handler at
/// the first node the harness opens (see [`bus::waiter::take_termination_signals`]).
pub fn install_stop_handler() {
    bus::waiter::take_termination_signals(on_stop_signal);
}

/// True once Ctrl-C or SIGTERM reached the harness.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::SeqCst)
}

/// The signal that asked the harness to stop (0 if none).
pub fn stop_signal() -> i32 {
    STOP_SIGNAL.load(Ordering::SeqCst)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(script: &str) -> Command {
        let mut c = Command::new("sh");
        // no inherited pipes: a grandchild must not keep the test runner's output open
        c.arg("-c").arg(script).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null());
        c
    }

    #[test]
    fn reports_ok_failed_and_signalled_children() {
        let mut s = Supervisor::new();
        s.spawn("ok", &mut sh("exit 0")).unwrap();
        s.spawn("bad", &mut sh("exit 3")).unwrap();
        s.spawn("sleeper", &mut sh("exec sleep 30")).unwrap();
        let mut seen = BTreeMap::new();
        while seen.len() < 2 {
            let e = s.next_exit(Duration::from_secs(10)).expect("exit event");
            seen.insert(e.name.clone(), e.exit);
        }
        assert_eq!(seen["ok"], Exit::Ok);
        assert_eq!(seen["bad"], Exit::Failed(3));
        assert!(s.signal("sleeper", libc::SIGKILL, true));
        let e = s.next_exit(Duration::from_secs(10)).unwrap();
        assert_eq!(e.exit, Exit::Signalled(libc::SIGKILL));
        assert!(s.records().find(|r| r.name == "sleeper").unwrap().killed_by_harness);
        assert_eq!(s.counts(), ProcessCounts { started: 3, exited_ok: 1, died: 2 });
        assert!(
            s.records().all(|r| r.usage.is_some_and(|u| u.max_rss_kib > 0)),
            "wait4 reports each child's peak RSS"
        );
    }

    #[test]
    fn shutdown_terminates_then_kills() {
        let mut s = Supervisor::new();
        s.spawn("polite", &mut sh("exec sleep 30")).unwrap();
        // ignores SIGTERM: must be SIGKILLed after the grace period
        s.spawn("stubborn", &mut sh("trap '' TERM; exec sleep 30")).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        let t = Instant::now();
        s.shutdown(Duration::from_millis(500));
        assert!(t.elapsed() < Duration::from_secs(8));
        assert_eq!(s.running().count(), 0);
        assert_eq!(s.counts().died, 2);
    }

    #[test]
    fn a_missing_program_is_a_clear_error() {
        let mut s = Supervisor::new();
        let err = s.spawn("ghost", &mut Command::new("/nonexistent/agent")).unwrap_err();
        assert!(err.to_string().contains("cannot start ghost"), "{err}");
    }
}
