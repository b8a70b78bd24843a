//! The world process library: scenario loading into a rapier2d world, sensors, moving walls,
//! walking people, the patrol monitor and the simulation clock. The `world` binary drives a
//! [`World`] from its process loop; tests and benchmarks drive it in-process.

#![forbid(unsafe_code)]

pub mod cli;
pub mod clock;
pub mod due_scans;
pub mod monitor;
pub mod observer;
pub mod people;
pub mod physics;
pub mod process;
pub mod scan;
pub mod scripted;
pub mod sightlines;
pub mod timing;
pub mod validate;
pub mod walls;
pub mod world;

pub use world::{Odometry, Pose2, ScanInfo, VelocityCommand, World, WorldError};
