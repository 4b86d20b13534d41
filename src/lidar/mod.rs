//! LiDAR processing: point clouds, floor removal, the fiducial found by rings and surface
//! segments; the paper's bird's-eye view and DBSCAN are kept beside it.

pub mod bev;
pub mod cloud;
pub mod cluster;
pub mod fiducial;

pub use cloud::PointCloud;
pub use fiducial::{LidarConfig, LidarDetection, LidarOutcome, detect};
