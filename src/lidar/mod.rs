//! LiDAR processing: point clouds, floor removal, the fiducial found by rings and surface
//! segments.

pub mod bev;
pub mod cloud;
pub mod fiducial;

pub use cloud::PointCloud;
pub use fiducial::{LidarConfig, LidarDetection, LidarOutcome, detect};
