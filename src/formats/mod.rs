//! File and wire formats: `.npy` arrays (radar cubes, point clouds).

pub mod npy;
