//! LiDAR processing: point clouds, floor removal, the fiducial found by rings and surface
//! segments.

pub mod bev;
pub mod cloud;
pub mod fiducial;
pub mod scenery;

pub use cloud::PointCloud;
pub use fiducial::{
    LidarConfig, LidarDetection, LidarOutcome, detect, detect_boards, detect_with_scenery,
};
pub use scenery::Scenery;
