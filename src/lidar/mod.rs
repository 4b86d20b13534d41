//! LiDAR processing: point clouds, floor removal and bird's-eye view, DBSCAN, the fiducial.

pub mod bev;
pub mod cloud;
pub mod cluster;
pub mod fiducial;

pub use cloud::PointCloud;
pub use fiducial::{LidarConfig, LidarDetection, LidarOutcome, detect};
