//! Simulation: scenes, the FMCW radar model, and the Cramér–Rao bounds tests measure against.

pub mod crb;
pub mod geometry;
pub mod lidar;
pub mod radar;
pub mod scenes;

pub use radar::{Noise, OutputDtype, RadarSim, RadarTruth, SimFrame, TagTruth};
pub use scenes::{Pose2, Scene, SceneKind, SceneTag, Target};
