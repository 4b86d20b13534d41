//! The fiducial in a LiDAR scan: floor removed, height band and region of interest, bird's-eye
//! view, DBSCAN, then the paper's rule (the cluster with the smallest spread in x and y) among
//! clusters whose size and height fit the fiducial, so wall slivers and pole edges never win.

use super::bev::{GroundRemoval, Plane, Roi, fit_floor, project};
use super::cloud::PointCloud;
use super::cluster::dbscan;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    pub ground: GroundRemoval,
    /// Height band above the floor kept for the bird's-eye view (m).
    pub min_height_m: f64,
    pub max_height_m: f64,
    pub roi: Option<Roi>,
    /// DBSCAN neighbourhood radius (m) and core-point count.
    pub eps_m: f64,
    pub min_points: usize,
    /// Expected horizontal size of the fiducial (m): 0.2 for the tag board.
    pub fiducial_size_m: f64,
    /// A candidate's width across the line of sight, at the fiducial's height, must lie within
    /// these multiples of the size.
    pub min_extent_ratio: f64,
    pub max_extent_ratio: f64,
    /// Height of the fiducial's centre in the LiDAR frame (m): 0 when mounted at sensor height.
    pub fiducial_height_m: f64,
    /// A candidate may reach at most this far above the fiducial's centre (m): taller things
    /// (walls, columns, posts) are not the fiducial.
    pub max_top_above_fiducial_m: f64,
    /// The centroid uses the cluster's points within this of the fiducial's height (m), leaving
    /// out the tripod below.
    pub centroid_half_height_m: f64,
    /// Below the fiducial only a thin mount may appear: the points of a candidate beneath its
    /// centroid band must span at most this across the line of sight (m; along it, range noise
    /// smears even a thin mast). Box faces and wall slivers,
    /// which reach down to the floor over their whole width, fail it.
    pub max_mount_extent_m: f64,
    /// The reference point lies this far behind the visible surface's centroid along the line
    /// of sight (m): 0 for the tag board, edge/√3 for a trihedral behind its foam board.
    pub depth_offset_m: f64,
    pub seed: u64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig {
            ground: GroundRemoval::default(),
            min_height_m: 0.15,
            max_height_m: 2.5,
            roi: None,
            eps_m: 0.1,
            min_points: 3,
            fiducial_size_m: 0.2,
            min_extent_ratio: 0.4,
            max_extent_ratio: 1.8,
            fiducial_height_m: 0.0,
            max_top_above_fiducial_m: 0.3,
            centroid_half_height_m: 0.15,
            max_mount_extent_m: 0.08,
            depth_offset_m: 0.0,
            seed: 0,
        }
    }
}

impl LidarConfig {
    /// For a trihedral corner reflector of edge `edge_m` behind a foam board of the tag
    /// board's size (Peršić et al.'s mounting): the apex lies edge/√3 behind the board.
    pub fn corner_reflector(edge_m: f64) -> Self {
        LidarConfig {
            depth_offset_m: edge_m / 3f64.sqrt(),
            ..LidarConfig::default()
        }
    }

    /// For a bare trihedral of edge `edge_m`: the inner faces' centroid lies 2·edge/(3√3) in
    /// front of the apex along the trihedral's axis (pointing at the sensors).
    pub fn bare_corner_reflector(edge_m: f64) -> Self {
        LidarConfig {
            fiducial_size_m: edge_m * 1.4,
            min_extent_ratio: 0.2,
            centroid_half_height_m: edge_m,
            depth_offset_m: 2.0 * edge_m / (3.0 * 3f64.sqrt()),
            ..LidarConfig::default()
        }
    }

    pub fn from_json(text: &str) -> Result<Self, String> {
        let c: LidarConfig =
            serde_json::from_str(text).map_err(|e| format!("lidar config: {e}"))?;
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), String> {
        let pos = |n: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("lidar config: `{n}` must be positive, got {v}"))
            }
        };
        pos("eps_m", self.eps_m)?;
        pos("fiducial_size_m", self.fiducial_size_m)?;
        pos("max_extent_ratio", self.max_extent_ratio)?;
        pos("centroid_half_height_m", self.centroid_half_height_m)?;
        pos("max_mount_extent_m", self.max_mount_extent_m)?;
        if !(self.min_height_m.is_finite()
            && self.max_height_m.is_finite()
            && self.min_height_m < self.max_height_m)
        {
            return Err("lidar config: `min_height_m` must be below `max_height_m`".into());
        }
        if self.min_points == 0 {
            return Err("lidar config: `min_points` must be at least 1".into());
        }
        if !(self.min_extent_ratio >= 0.0 && self.min_extent_ratio < self.max_extent_ratio) {
            return Err("lidar config: `min_extent_ratio` must be in [0, max_extent_ratio)".into());
        }
        for (n, v) in [
            ("fiducial_height_m", self.fiducial_height_m),
            ("max_top_above_fiducial_m", self.max_top_above_fiducial_m),
            ("depth_offset_m", self.depth_offset_m),
        ] {
            if !v.is_finite() {
                return Err(format!("lidar config: `{n}` must be finite"));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum LidarVerdict {
    /// One candidate clearly tighter than any other.
    Good,
    /// Another candidate's spread is within 1.5× of the chosen one's.
    Ambiguous,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct LidarDetection {
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    /// Points of the cluster used for the centroid, and of the whole cluster.
    pub points: usize,
    pub cluster_points: usize,
    /// Standard deviation of those points in x and y (m).
    pub spread_m: [f64; 2],
    /// Width across the line of sight at the fiducial's height (m).
    pub extent_m: f64,
    pub candidates: usize,
    pub verdict: LidarVerdict,
    pub floor: Plane,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum LidarNotFound {
    #[error("no floor plane found (try ground.mode = fixed_height)")]
    NoFloor,
    #[error("no point inside the height band and region of interest")]
    NothingInBand,
    #[error(
        "{clusters} clusters, none fits the fiducial ({too_small} too small, {too_large} too large, {too_tall} too tall, {off_height} with no point at the fiducial's height, {wide_base} wide below it)"
    )]
    NoCandidate {
        clusters: usize,
        too_small: usize,
        too_large: usize,
        too_tall: usize,
        off_height: usize,
        wide_base: usize,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum LidarOutcome {
    Found(LidarDetection),
    NotFound(LidarNotFound),
}

pub fn detect(cloud: &PointCloud, config: &LidarConfig) -> LidarOutcome {
    match run(cloud, config) {
        Ok(d) => LidarOutcome::Found(d),
        Err(e) => LidarOutcome::NotFound(e),
    }
}

fn run(cloud: &PointCloud, c: &LidarConfig) -> Result<LidarDetection, LidarNotFound> {
    let floor = match c.ground {
        GroundRemoval::Auto {
            threshold_m,
            max_tilt_rad,
        } => fit_floor(&cloud.points, threshold_m, max_tilt_rad, c.seed)
            .ok_or(LidarNotFound::NoFloor)?,
        GroundRemoval::FixedHeight { floor_z_m } => Plane {
            normal: [0.0, 0.0, 1.0],
            d: -floor_z_m,
        },
    };
    let bev = project(
        cloud,
        &floor,
        c.min_height_m,
        c.max_height_m,
        c.roi.as_ref(),
    );
    if bev.is_empty() {
        return Err(LidarNotFound::NothingInBand);
    }
    let xy: Vec<[f64; 2]> = bev.iter().map(|p| p.xy).collect();
    let labels = dbscan(&xy, c.eps_m, c.min_points);
    let nclusters = labels.iter().flatten().max().map_or(0, |m| m + 1);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nclusters];
    for (i, l) in labels.iter().enumerate() {
        if let Some(k) = l {
            members[*k].push(i);
        }
    }
    let (mut too_small, mut too_large, mut too_tall, mut off_height, mut wide_base) =
        (0, 0, 0, 0, 0);
    let mut candidates: Vec<(f64, LidarDetection)> = Vec::new();
    let lo = c.min_extent_ratio * c.fiducial_size_m;
    let hi = c.max_extent_ratio * c.fiducial_size_m;
    for m in &members {
        let top = m.iter().map(|&i| bev[i].z).fold(f64::MIN, f64::max);
        if top > c.fiducial_height_m + c.max_top_above_fiducial_m {
            too_tall += 1;
            continue;
        }
        let near: Vec<usize> = m
            .iter()
            .copied()
            .filter(|&i| (bev[i].z - c.fiducial_height_m).abs() <= c.centroid_half_height_m)
            .collect();
        if near.len() < c.min_points {
            off_height += 1;
            continue;
        }
        // Sizes are measured across the line of sight: along it, range noise smears every
        // surface, and a box face or wall seen at a grazing angle looks deep but narrow.
        let extent = lateral_extent(near.iter().map(|&i| xy[i]));
        if extent < lo {
            too_small += 1;
            continue;
        }
        if extent > hi {
            too_large += 1;
            continue;
        }
        let base = lateral_extent(
            m.iter()
                .filter(|&&i| bev[i].z < c.fiducial_height_m - c.centroid_half_height_m)
                .map(|&i| xy[i]),
        );
        if base > c.max_mount_extent_m {
            wide_base += 1;
            continue;
        }
        let n = near.len() as f64;
        let (mx, my, mz) = near.iter().fold((0.0, 0.0, 0.0), |a, &i| {
            (a.0 + xy[i][0] / n, a.1 + xy[i][1] / n, a.2 + bev[i].z / n)
        });
        let sx = (near.iter().map(|&i| (xy[i][0] - mx).powi(2)).sum::<f64>() / n).sqrt();
        let sy = (near.iter().map(|&i| (xy[i][1] - my).powi(2)).sum::<f64>() / n).sqrt();
        let r = mx.hypot(my).max(1e-9);
        let (x, y) = (
            mx + c.depth_offset_m * mx / r,
            my + c.depth_offset_m * my / r,
        );
        candidates.push((
            sx.hypot(sy),
            LidarDetection {
                x_m: x,
                y_m: y,
                z_m: mz,
                points: near.len(),
                cluster_points: m.len(),
                spread_m: [sx, sy],
                extent_m: extent,
                candidates: 0,
                verdict: LidarVerdict::Good,
                floor,
            },
        ));
    }
    if candidates.is_empty() {
        return Err(LidarNotFound::NoCandidate {
            clusters: nclusters,
            too_small,
            too_large,
            too_tall,
            off_height,
            wide_base,
        });
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    let count = candidates.len();
    let ambiguous = count > 1 && candidates[1].0 < 1.5 * candidates[0].0;
    let mut best = candidates.swap_remove(0).1;
    best.candidates = count;
    best.verdict = if ambiguous {
        LidarVerdict::Ambiguous
    } else {
        LidarVerdict::Good
    };
    Ok(best)
}

/// Extent across the line of sight from the sensor, which range noise does not inflate.
fn lateral_extent(points: impl Iterator<Item = [f64; 2]> + Clone) -> f64 {
    let n = points.clone().count() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (mx, my) = points
        .clone()
        .fold((0.0, 0.0), |a, p| (a.0 + p[0] / n, a.1 + p[1] / n));
    let r = mx.hypot(my).max(1e-9);
    let (ux, uy) = (-my / r, mx / r);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        let t = p[0] * ux + p[1] * uy;
        lo = lo.min(t);
        hi = hi.max(t);
    }
    hi - lo
}
