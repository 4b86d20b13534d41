//! File and wire formats: `.npy` arrays (radar cubes, point clouds) and PCD point clouds.

pub mod npy;
pub mod pcd;
