//! Point clouds in the LiDAR frame (x forward, y left, z up, metres).

use crate::formats::npy::{self, NpyArray, NpyData, NpyError};
use crate::formats::pcd::{self, PcdError};

#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    pub points: Vec<[f64; 3]>,
    pub intensity: Option<Vec<f64>>,
    /// Points dropped on load because a coordinate was NaN or infinite (no-return markers).
    pub dropped_non_finite: usize,
    /// Scans merged into this cloud (a dwell); 1 for one scan.
    pub scans: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    #[error(transparent)]
    Npy(#[from] NpyError),
    #[error(transparent)]
    Pcd(#[from] PcdError),
    #[error(transparent)]
    Cdr(#[from] crate::formats::cdr::CdrError),
    #[error("point cloud array has shape {0:?}; expected N×3 or N×4 (x, y, z[, intensity])")]
    Shape(Vec<usize>),
    #[error("point cloud dtype {0} is not supported (float32 or float64)")]
    Dtype(String),
    #[error("point cloud holds no finite point")]
    Empty,
}

impl PointCloud {
    /// Keeps finite points only; a cloud of nothing but NaNs is an error.
    pub fn new(xyz: Vec<[f64; 3]>, intensity: Option<Vec<f64>>) -> Result<PointCloud, CloudError> {
        let mut points = Vec::with_capacity(xyz.len());
        let mut kept_i = intensity.as_ref().map(|_| Vec::with_capacity(xyz.len()));
        let mut dropped = 0;
        for (k, p) in xyz.into_iter().enumerate() {
            if p.iter().all(|v| v.is_finite()) {
                points.push(p);
                if let (Some(out), Some(i)) = (kept_i.as_mut(), intensity.as_ref()) {
                    out.push(i[k]);
                }
            } else {
                dropped += 1;
            }
        }
        if points.is_empty() {
            return Err(CloudError::Empty);
        }
        Ok(PointCloud {
            points,
            intensity: kept_i,
            dropped_non_finite: dropped,
            scans: 1,
        })
    }

    /// A ROS 2 `sensor_msgs/msg/PointCloud2` in CDR; NaN points (no return) are dropped.
    pub fn from_pointcloud2(bytes: &[u8]) -> Result<PointCloud, CloudError> {
        let p = crate::formats::cdr::decode_pointcloud2(bytes)?.points()?;
        PointCloud::new(p.xyz, p.intensity)
    }

    pub fn from_npy(array: NpyArray) -> Result<PointCloud, CloudError> {
        let cols = match array.shape.as_slice() {
            [_, c @ (3 | 4)] => *c,
            _ => return Err(CloudError::Shape(array.shape)),
        };
        let values: Vec<f64> = match array.data {
            NpyData::F32(v) => v.into_iter().map(f64::from).collect(),
            NpyData::F64(v) => v,
            other => return Err(CloudError::Dtype(other.dtype_name().into())),
        };
        let xyz = values
            .chunks_exact(cols)
            .map(|r| [r[0], r[1], r[2]])
            .collect();
        let intensity = (cols == 4).then(|| values.chunks_exact(4).map(|r| r[3]).collect());
        PointCloud::new(xyz, intensity)
    }

    pub fn from_pcd(bytes: &[u8]) -> Result<PointCloud, CloudError> {
        let c = pcd::read(bytes)?;
        PointCloud::new(c.xyz, c.intensity)
    }

    /// `.npy` or PCD, told apart by the `.npy` magic.
    pub fn from_bytes(bytes: &[u8]) -> Result<PointCloud, CloudError> {
        if bytes.starts_with(b"\x93NUMPY") {
            PointCloud::from_npy(npy::read(bytes)?)
        } else {
            PointCloud::from_pcd(bytes)
        }
    }

    /// Concatenates scans of one dwell (a fiducial that did not move).
    pub fn merge(clouds: &[PointCloud]) -> PointCloud {
        let mut out = PointCloud::default();
        let all_i = clouds.iter().all(|c| c.intensity.is_some());
        let mut inten = Vec::new();
        for c in clouds {
            out.points.extend_from_slice(&c.points);
            out.dropped_non_finite += c.dropped_non_finite;
            out.scans += c.scans.max(1);
            if let Some(i) = &c.intensity {
                inten.extend_from_slice(i);
            }
        }
        out.intensity = (all_i && !clouds.is_empty()).then_some(inten);
        out
    }

    pub fn to_npy(&self) -> NpyArray {
        let cols = if self.intensity.is_some() { 4 } else { 3 };
        let mut v = Vec::with_capacity(self.points.len() * cols);
        for (k, p) in self.points.iter().enumerate() {
            v.extend(p.iter().map(|x| *x as f32));
            if let Some(i) = &self.intensity {
                v.push(i[k] as f32);
            }
        }
        NpyArray {
            shape: vec![self.points.len(), cols],
            data: NpyData::F32(v),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_shapes_dtypes_and_nan_rows() {
        let a = NpyArray {
            shape: vec![3, 4],
            data: NpyData::F64(vec![
                1.0,
                2.0,
                3.0,
                9.0,
                f64::NAN,
                0.0,
                0.0,
                1.0,
                4.0,
                5.0,
                6.0,
                7.0,
            ]),
        };
        let c = PointCloud::from_npy(a).unwrap();
        assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(c.intensity, Some(vec![9.0, 7.0]));
        assert_eq!(c.dropped_non_finite, 1);
        let bad = NpyArray {
            shape: vec![4, 2],
            data: NpyData::F32(vec![0.0; 8]),
        };
        assert!(matches!(
            PointCloud::from_npy(bad),
            Err(CloudError::Shape(_))
        ));
        let bad = NpyArray {
            shape: vec![2, 3],
            data: NpyData::I16(vec![0; 6]),
        };
        assert!(matches!(
            PointCloud::from_npy(bad),
            Err(CloudError::Dtype(_))
        ));
        let nan = NpyArray {
            shape: vec![1, 3],
            data: NpyData::F32(vec![f32::NAN; 3]),
        };
        assert_eq!(PointCloud::from_npy(nan), Err(CloudError::Empty));
        let round = PointCloud::from_bytes(&npy::write(&c.to_npy())).unwrap();
        assert_eq!(round.points, c.points);
    }
}
