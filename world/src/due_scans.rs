//! One physics tick's due range scans, on one thread or two.
//!
//! Why two: between control ticks the agents sleep while the world steps physics and scans,
//! so one of the machine's CPUs would be idle (docs/performance.md, "Where a large lockstep
//! run spends its CPU"). The team is split once into a lower and an upper half of robot
//! indices, each owning its robots' noise streams, range buffers and scan scratch; with a
//! helper thread, the lower half moves to it for the tick (with a copy of the moving
//! obstacles) and comes back when its scans are done. Each robot's noise is its own stream,
//! drawn in the same order whichever thread scans it, so the ranges are the same bit for bit
//! with one thread or two.

use std::panic::{self, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use scenario::spec::{RangeSensorSpec, SensorKind};

use crate::scan::{self, BeamTable, Disc, DynamicScene, ScanScratch, StaticIndex, Viewpoint};
use crate::walls::Rect;

/// Below this many scans in a tick the helper is not woken: a wake-up costs about a scan.
const PARALLEL_SCANS_MIN: usize = 4;

/// A sensor's specification and beam table.
pub type Sensor = (RangeSensorSpec, BeamTable);

/// What a range scan reads: the static walls, the moving obstacles, the two sensor models.
pub struct Sensors<'a> {
    pub index: &'a StaticIndex,
    pub scene: DynamicScene<'a>,
    pub laser: &'a Sensor,
    pub depth: &'a Sensor,
}

impl<'a> Sensors<'a> {
    fn sensor(&self, kind: SensorKind) -> &'a Sensor {
        match kind {
            SensorKind::Laser => self.laser,
            SensorKind::Depth => self.depth,
        }
    }

    /// The noiseless scan of a `kind` sensor from `from` into `out`.
    pub fn exact(&self, kind: SensorKind, from: Viewpoint, scratch: &mut ScanScratch, out: &mut [f32]) {
        scan::scan(self.index, &self.scene, from, &self.sensor(kind).1, scratch, out);
    }

    /// [`Sensors::exact`] with gaussian noise from `rng` on every beam that hits something
    /// (clamped to [0, range]).
    pub fn noisy(
        &self,
        kind: SensorKind,
        from: Viewpoint,
        rng: &mut ChaCha8Rng,
        scratch: &mut ScanScratch,
        out: &mut [f32],
    ) {
        self.exact(kind, from, scratch, out);
        let spec = self.sensor(kind).0;
        let n = (spec.beams as usize).min(out.len());
        if spec.noise_std > 0.0 {
            let range = spec.range as f32;
            for o in &mut out[..n] {
                if *o < range {
                    let z: f64 = StandardNormal.sample(rng);
                    *o = (*o + (z * spec.noise_std) as f32).clamp(0.0, range);
                }
            }
        }
    }
}

/// One scan to take: whose, with which sensor, from where.
#[derive(Clone, Copy, Debug)]
pub struct ScanOf {
    pub robot: usize,
    pub kind: SensorKind,
    pub from: Viewpoint,
}

/// The robots `first..first + noise.len()` and what scanning them needs.
#[derive(Default)]
struct Half {
    first: usize,
    noise: Vec<ChaCha8Rng>,
    ranges: Vec<Vec<f32>>,
    scratch: ScanScratch,
    /// This tick's due scans of the half.
    due: Vec<ScanOf>,
    /// The moving obstacles, copied for the helper thread.
    rects: Vec<Rect>,
    discs: Vec<Disc>,
}

impl Half {
    fn contains(&self, robot: usize) -> bool {
        robot >= self.first && robot - self.first < self.noise.len()
    }

    fn take(&mut self, sensors: &Sensors<'_>) {
        let Half { first, noise, ranges, scratch, due, .. } = self;
        for &ScanOf { robot, kind, from } in due.iter() {
            sensors.noisy(kind, from, &mut noise[robot - *first], scratch, &mut ranges[robot - *first]);
        }
    }
}

/// The helper thread: takes a lower half, scans it, gives it back.
struct Helper {
    shared: Arc<Handoff>,
    thread: Option<JoinHandle<()>>,
}

/// The half in hand-over between the two threads (a mutex and a condition variable: nothing
/// allocates per tick, and the helper sleeps between ticks).
#[derive(Default)]
struct Handoff {
    slot: Mutex<Slot>,
    changed: Condvar,
}

#[derive(Default)]
struct Slot {
    job: Option<Half>,
    done: Option<Half>,
    /// The helper panicked (its message is on stderr) or is told to stop.
    failed: bool,
    quit: bool,
}

impl Handoff {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn wait<'a>(&self, slot: MutexGuard<'a, Slot>) -> MutexGuard<'a, Slot> {
        self.changed.wait(slot).unwrap_or_else(PoisonError::into_inner)
    }
}

impl Helper {
    fn start(index: Arc<StaticIndex>, laser: Arc<Sensor>, depth: Arc<Sensor>) -> std::io::Result<Helper> {
        let shared = Arc::new(Handoff::default());
        let theirs = Arc::clone(&shared);
        let serve = move || {
            let mut slot = theirs.lock();
            loop {
                if slot.quit {
                    return;
                }
                let Some(mut half) = slot.job.take() else {
                    slot = theirs.wait(slot);
                    continue;
                };
                drop(slot);
                let scanned = panic::catch_unwind(AssertUnwindSafe(|| {
                    // The scene copies move out while the half scans, and back.
                    let (rects, discs) = (std::mem::take(&mut half.rects), std::mem::take(&mut half.discs));
                    let scene = DynamicScene { rects: &rects, discs: &discs };
                    half.take(&Sensors { index: &index, scene, laser: &laser, depth: &depth });
                    (half.rects, half.discs) = (rects, discs);
                }));
                slot = theirs.lock();
                match scanned {
                    Ok(()) => slot.done = Some(half),
                    Err(_) => slot.failed = true,
                }
                theirs.changed.notify_all();
            }
        };
        let thread = std::thread::Builder::new().name("world-scans".into()).spawn(serve)?;
        Ok(Helper { shared, thread: Some(thread) })
    }

    /// Hand `half` over, run `here`, and take `half` back scanned.
    fn scan(&self, half: Half, here: impl FnOnce()) -> Half {
        self.shared.lock().job = Some(half);
        self.shared.changed.notify_all();
        here();
        let mut slot = self.shared.lock();
        loop {
            if let Some(half) = slot.done.take() {
                return half;
            }
            assert!(!slot.failed, "the world's scan thread panicked");
            slot = self.shared.wait(slot);
        }
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.shared.lock().quit = true;
        self.shared.changed.notify_all();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The team's scan state (noise streams, range buffers) and, optionally, the helper.
pub struct DueScans {
    halves: [Half; 2],
    helper: Option<Helper>,
}

impl DueScans {
    /// For a team whose robot `k` draws its noise from `noise[k]`, ranges up to `max_beams`.
    pub fn new(noise: Vec<ChaCha8Rng>, max_beams: usize) -> DueScans {
        let team = noise.len();
        let mut upper_noise = noise;
        let lower_noise: Vec<ChaCha8Rng> = upper_noise.drain(..team / 2).collect();
        let half = |first: usize, noise: Vec<ChaCha8Rng>| Half {
            first,
            ranges: vec![vec![0.0; max_beams]; noise.len()],
            noise,
            due: Vec::with_capacity(team),
            ..Half::default()
        };
        DueScans { halves: [half(0, lower_noise), half(team / 2, upper_noise)], helper: None }
    }

    /// Robot `robot`'s noise stream (odometry draws from it too).
    pub fn noise(&mut self, robot: usize) -> &mut ChaCha8Rng {
        let half = self.half_of(robot);
        &mut half.noise[robot - half.first]
    }

    /// Scan with a helper thread from now on (reading these walls and sensors), or without.
    pub fn use_helper(
        &mut self,
        statics: Option<(Arc<StaticIndex>, Arc<Sensor>, Arc<Sensor>)>,
    ) -> std::io::Result<()> {
        self.helper = match statics {
            Some((index, laser, depth)) => Some(Helper::start(index, laser, depth)?),
            None => None,
        };
        Ok(())
    }

    fn half_of(&mut self, robot: usize) -> &mut Half {
        let lower = self.halves[0].contains(robot);
        &mut self.halves[usize::from(!lower)]
    }

    /// One noisy scan into `out`, on this thread.
    pub fn one(&mut self, sensors: &Sensors<'_>, scan: ScanOf, out: &mut [f32]) {
        let half = self.half_of(scan.robot);
        let rng = &mut half.noise[scan.robot - half.first];
        sensors.noisy(scan.kind, scan.from, rng, &mut half.scratch, out);
    }

    /// One noiseless scan into `out`, on this thread.
    pub fn one_exact(&mut self, sensors: &Sensors<'_>, scan: ScanOf, out: &mut [f32]) {
        sensors.exact(scan.kind, scan.from, &mut self.half_of(scan.robot).scratch, out);
    }

    /// Forget the last tick's due scans.
    pub fn clear(&mut self) {
        for half in &mut self.halves {
            half.due.clear();
        }
    }

    /// `scan` is due (added in robot order).
    pub fn add(&mut self, scan: ScanOf) {
        self.half_of(scan.robot).due.push(scan);
    }

    /// Take the scans added since [`DueScans::clear`], on both threads when there is a helper
    /// and enough of them.
    pub fn take(&mut self, sensors: &Sensors<'_>) {
        let [lower, upper] = &mut self.halves;
        match &self.helper {
            Some(helper)
                if lower.due.len() + upper.due.len() >= PARALLEL_SCANS_MIN && !lower.due.is_empty() =>
            {
                let mut job = std::mem::take(lower);
                job.rects.clear();
                job.rects.extend_from_slice(sensors.scene.rects);
                job.discs.clear();
                job.discs.extend_from_slice(sensors.scene.discs);
                *lower = helper.scan(job, || upper.take(sensors));
            }
            _ => {
                lower.take(sensors);
                upper.take(sensors);
            }
        }
    }

    /// The robots scanned by the last [`DueScans::take`], in index order.
    pub fn robots(&self) -> impl Iterator<Item = usize> + '_ {
        self.halves.iter().flat_map(|half| half.due.iter().map(|scan| scan.robot))
    }

    /// The ranges buffer of `robot` (its last scan's first beams).
    pub fn ranges(&self, robot: usize) -> &[f32] {
        let half = if self.halves[0].contains(robot) { &self.halves[0] } else { &self.halves[1] };
        &half.ranges[robot - half.first]
    }
}
