//! LiDAR payloads into clouds, the same for both doors: the formats told apart by media type
//! or by their first bytes, every size bounded before it is allocated, decoding done on the
//! DSP pool (never on the async reactor).

use crate::formats::{cdr, npy, pcd};
use crate::lidar::PointCloud;
use crate::session::manager::SessionError;
use crate::store::model::FrameMeta;

/// A LiDAR scan's encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanFormat {
    /// N×3 or N×4 float32/float64 `.npy`.
    Npy,
    /// PCD v0.7: ascii, binary or binary_compressed.
    Pcd,
    /// A ROS 2 `sensor_msgs/msg/PointCloud2` in CDR (as rmw_zenoh publishes it).
    PointCloud2Cdr,
}

impl ScanFormat {
    pub const MEDIA_TYPES: [&'static str; 3] = [
        "application/x-npy",
        "application/x-pcd",
        "application/x-ros2-pointcloud2-cdr",
    ];

    pub fn from_media_type(media_type: &str) -> Option<ScanFormat> {
        match media_type {
            "application/x-npy" => Some(ScanFormat::Npy),
            "application/x-pcd" => Some(ScanFormat::Pcd),
            "application/x-ros2-pointcloud2-cdr" => Some(ScanFormat::PointCloud2Cdr),
            _ => None,
        }
    }

    /// By the first bytes: the `.npy` magic, a CDR encapsulation header (`00 00`/`00 01`), else
    /// PCD (whose header is text).
    pub fn sniff(bytes: &[u8]) -> ScanFormat {
        if bytes.starts_with(b"\x93NUMPY") {
            ScanFormat::Npy
        } else if bytes.starts_with(&[0, 0]) || bytes.starts_with(&[0, 1]) {
            ScanFormat::PointCloud2Cdr
        } else {
            ScanFormat::Pcd
        }
    }

    pub fn media_type(self) -> &'static str {
        match self {
            ScanFormat::Npy => Self::MEDIA_TYPES[0],
            ScanFormat::Pcd => Self::MEDIA_TYPES[1],
            ScanFormat::PointCloud2Cdr => Self::MEDIA_TYPES[2],
        }
    }
}

/// What one scan may cost in memory, derived from the body limit so that no encoding
/// amplifies a payload past a known factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanLimits {
    /// Most points a scan may declare: a point of three float32 is 12 bytes, so a body of
    /// `max_body_bytes` holds at most this many without compression or 1-byte fields.
    pub max_points: usize,
    /// Most bytes a compressed payload (binary_compressed PCD) may expand to.
    pub max_decompressed_bytes: usize,
}

impl ScanLimits {
    pub fn for_body_limit(max_body_bytes: usize) -> ScanLimits {
        ScanLimits {
            max_points: (max_body_bytes / 12).max(1),
            max_decompressed_bytes: max_body_bytes,
        }
    }
}

fn invalid(e: impl std::fmt::Display) -> SessionError {
    SessionError::unprocessable(crate::session::error::ErrorCode::InvalidScan, e.to_string())
}

/// Decodes one scan and describes it for the record. Bounded: at most `limits.max_points`
/// points and `limits.max_decompressed_bytes` of decompressed data, checked from the headers
/// before the payload is decoded.
pub fn decode_scan(
    bytes: &[u8],
    format: ScanFormat,
    limits: ScanLimits,
) -> Result<(PointCloud, FrameMeta), SessionError> {
    let too_many = |points: u64| {
        invalid(format!(
            "the scan declares {points} points, more than the {} a body of this size may hold",
            limits.max_points
        ))
    };
    let cloud = match format {
        ScanFormat::Npy => {
            let read = npy::ReadLimits {
                max_elements: limits.max_points.saturating_mul(4),
            };
            let a = npy::read_with_limits(bytes, read).map_err(invalid)?;
            if let Some(&rows) = a.shape.first()
                && rows > limits.max_points
            {
                return Err(too_many(rows as u64));
            }
            PointCloud::from_npy(a).map_err(invalid)?
        }
        ScanFormat::Pcd => {
            let read = pcd::ReadLimits {
                max_points: limits.max_points,
                max_decompressed_bytes: limits.max_decompressed_bytes,
            };
            let c = pcd::read_with_limits(bytes, read).map_err(invalid)?;
            PointCloud::new(c.xyz, c.intensity).map_err(invalid)?
        }
        ScanFormat::PointCloud2Cdr => {
            let msg = cdr::decode_pointcloud2(bytes).map_err(invalid)?;
            let declared = u64::from(msg.width) * u64::from(msg.height);
            if declared > limits.max_points as u64 {
                return Err(too_many(declared));
            }
            let p = msg.points().map_err(invalid)?;
            PointCloud::new(p.xyz, p.intensity).map_err(invalid)?
        }
    };
    let frame = FrameMeta {
        bytes: bytes.len() as u64,
        media_type: format.media_type().into(),
        dtype: None,
        shape: vec![cloud.points.len(), 3],
    };
    Ok((cloud, frame))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_by_media_type_and_by_first_bytes() {
        for m in ScanFormat::MEDIA_TYPES {
            assert_eq!(ScanFormat::from_media_type(m).unwrap().media_type(), m);
        }
        assert_eq!(ScanFormat::from_media_type("image/png"), None);
        assert_eq!(ScanFormat::sniff(b"\x93NUMPY\x01\x00"), ScanFormat::Npy);
        assert_eq!(ScanFormat::sniff(&[0, 1, 0, 0]), ScanFormat::PointCloud2Cdr);
        assert_eq!(ScanFormat::sniff(b"# .PCD v0.7"), ScanFormat::Pcd);
    }

    #[test]
    fn every_format_is_held_to_the_point_limit() {
        let xyz: Vec<[f64; 3]> = (0..100).map(|k| [k as f64, 1.0, 0.5]).collect();
        let npy = npy::write(&PointCloud::new(xyz.clone(), None).unwrap().to_npy());
        let pcd = pcd::write(&xyz, None, pcd::Encoding::BinaryCompressed);
        let cdr = cdr::encode_pointcloud2(&cdr::cloud_message(&xyz, None, 16, false), false);
        let roomy = ScanLimits::for_body_limit(1 << 20);
        let tight = ScanLimits {
            max_points: 99,
            max_decompressed_bytes: 1 << 20,
        };
        for (bytes, format) in [
            (&npy, ScanFormat::Npy),
            (&pcd, ScanFormat::Pcd),
            (&cdr, ScanFormat::PointCloud2Cdr),
        ] {
            assert_eq!(ScanFormat::sniff(bytes), format);
            let (cloud, frame) = decode_scan(bytes, format, roomy).unwrap();
            assert_eq!(
                (cloud.points.len(), frame.media_type.as_str()),
                (100, format.media_type())
            );
            let e = decode_scan(bytes, format, tight).unwrap_err().to_string();
            assert!(
                e.contains("99") || e.contains("more than"),
                "{format:?}: {e}"
            );
        }
    }

    #[test]
    fn a_body_admits_as_many_points_as_three_float32_each_fill_it() {
        // 12 bytes a point: what an uncompressed xyz float32 scan needs at the least.
        assert_eq!(ScanLimits::for_body_limit(1_200).max_points, 100);
        assert_eq!(ScanLimits::for_body_limit(1_211).max_points, 100);
        assert_eq!(
            ScanLimits::for_body_limit(1_200).max_decompressed_bytes,
            1_200
        );
        // Even a body limit under one point's size admits a point, not none.
        assert_eq!(ScanLimits::for_body_limit(5).max_points, 1);
    }

    #[test]
    fn a_scan_at_the_point_limit_is_decoded_whole() {
        let xyz: Vec<[f64; 3]> = (0..100).map(|k| [k as f64, -1.0, 0.25]).collect();
        let intensity: Vec<f64> = (0..100).map(|k| k as f64).collect();
        let cloud = PointCloud::new(xyz.clone(), Some(intensity.clone())).unwrap();
        // xyz and intensity: four values a point, so 400 elements for 100 points.
        let npy = npy::write(&cloud.to_npy());
        let pcd = pcd::write(&xyz, Some(&intensity), pcd::Encoding::Binary);
        // An organised scan (two rings of 50), as a spinning LiDAR's driver publishes it.
        let mut organised = cdr::cloud_message(&xyz, Some(&intensity), 16, false);
        (organised.height, organised.width, organised.row_step) = (2, 50, 50 * 16);
        let cdr = cdr::encode_pointcloud2(&organised, true);
        let exact = ScanLimits {
            max_points: 100,
            max_decompressed_bytes: 1 << 20,
        };
        let tight = ScanLimits {
            max_points: 99,
            ..exact
        };
        // The `.npy` reader counts elements, four a point.
        for (bytes, format, declared, limit) in [
            (&npy, ScanFormat::Npy, "400", "396"),
            (&pcd, ScanFormat::Pcd, "100", "99"),
            (&cdr, ScanFormat::PointCloud2Cdr, "100", "99"),
        ] {
            assert_eq!(ScanFormat::sniff(bytes), format);
            let (got, frame) = decode_scan(bytes, format, exact).unwrap();
            assert_eq!(got.points.len(), 100, "{format:?}");
            assert_eq!(got.points[99], [99.0, -1.0, 0.25], "{format:?}");
            assert_eq!(
                frame,
                FrameMeta {
                    bytes: bytes.len() as u64,
                    media_type: format.media_type().into(),
                    dtype: None,
                    shape: vec![100, 3],
                }
            );
            let e = decode_scan(bytes, format, tight).unwrap_err().to_string();
            assert!(e.contains(declared) && e.contains(limit), "{format:?}: {e}");
        }
    }
}
