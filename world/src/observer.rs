//! The observer feed (`world --observer-feed`): every control tick's poses for the trial
//! recorder, which does not take part in the lockstep. The world never gets a whole observer
//! queue ahead of the recorder, so none of its poses is lost while it is descheduled: past that
//! backlog the world sleeps until the recorder reports progress, and gives up on a recorder that
//! stays stuck (its process died) after [`PATIENCE`], publishing without waiting from then on.

use std::time::{Duration, Instant};

use bus::services::OBSERVER_POSES;
use bus::wire::{ALL_AGENTS, ClockTick, RobotPoses};
use bus::{BusError, BusNode, Publisher, Subscriber};
use scenario::SimTime;

/// How long the world waits for a stuck recorder before it gives up on it.
pub const PATIENCE: Duration = Duration::from_secs(2);
/// Control ticks of room kept in the recorder's queue (a republished tick, a final tick).
const SLACK: u64 = 8;

/// The world's end of the observer feed.
pub struct ObserverFeed {
    poses: Publisher<RobotPoses>,
    progress: Subscriber<ClockTick>,
    /// Control ticks published and the last one the recorder reported read.
    published: u64,
    read: u64,
    gave_up: bool,
}

impl ObserverFeed {
    pub fn open(bus: &BusNode) -> Result<ObserverFeed, BusError> {
        Ok(ObserverFeed {
            poses: bus.observer_poses_publisher()?,
            progress: bus.observer_ack_subscriber()?,
            published: 0,
            read: 0,
            gave_up: false,
        })
    }

    /// Publish one control tick's poses, first waiting while the recorder is a whole queue
    /// behind.
    pub fn send(&mut self, poses: &RobotPoses, now: SimTime) -> Result<(), BusError> {
        let room = (OBSERVER_POSES.buffer_size.of(1) as u64).saturating_sub(SLACK);
        let started = Instant::now();
        while !self.gave_up && self.published - self.read.min(self.published) >= room {
            self.catch_up()?;
            if self.published - self.read.min(self.published) < room {
                break;
            }
            if started.elapsed() >= PATIENCE {
                self.gave_up = true;
                eprintln!(
                    "world: warning: the recorder read nothing for {PATIENCE:?}; its recording misses poses from t = {:.1} s",
                    now.as_secs_f64()
                );
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        self.poses.send(poses, ALL_AGENTS, now, now)?;
        self.published += 1;
        Ok(())
    }

    /// The recorder's newest progress report: how many control ticks of poses it has read.
    fn catch_up(&mut self) -> Result<(), BusError> {
        if let Some(s) = self.progress.latest()? {
            self.read = s.payload().payload.tick;
        }
        Ok(())
    }
}
