//! File and wire formats: `.npy` arrays (radar cubes, point clouds), PCD point clouds, and
//! ROS 2 PointCloud2 messages in CDR.

pub mod cdr;
pub mod npy;
pub mod pcd;
