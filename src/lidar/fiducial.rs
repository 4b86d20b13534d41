//! The fiducial in a LiDAR scan, found as what it is: a small, roughly flat patch of about the
//! board's size standing free at some height, held up by whatever is below it.
//!
//! The floor is fitted and removed; the remaining points are split into rings (the beams of a
//! spinning head share one elevation angle as seen from its origin) and every ring into
//! segments of surface (points linked along the ring). A segment as wide as the board and
//! solid (a sample at nearly every column of every scan across it) seeds a candidate; the
//! candidate grows up and down through the crossings of the neighbouring rings at its range
//! that are as wide as it (all crossings of one board are, whatever its tilt or turn). It is
//! the board when the stack is no taller than the board and holds as many rings as the board's
//! height does at that range, nothing solid continues above its top edge (a cone, a bag), what
//! holds it up directly below is thin or sparse (a mast, a column, a tripod's legs) rather than
//! a solid body wider than it (a torso under a head, a seat under a bag), it is no floor-like
//! surface, nothing else stands within a clearance at its height, and it does not bulge towards
//! the sensor (heads, cones, poles are convex). No height, mount or region need be configured;
//! given, they narrow the search.

use super::bev::{GroundRemoval, Plane, Roi, fit_floor};
use super::cloud::PointCloud;
use super::scenery::Scenery;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    pub ground: GroundRemoval,
    /// Height band above the floor searched (m).
    pub min_height_m: f64,
    pub max_height_m: f64,
    pub roi: Option<Roi>,
    /// Points nearer than this (horizontal range, m) are ignored: the sensor's own vehicle
    /// (a roof rack's edge, the body under a roof mount) or stand.
    pub min_range_m: f64,
    /// Edge of the square fiducial board (m): 0.2 for the tag board.
    pub fiducial_size_m: f64,
    /// A ring's crossing of the board is this many sizes wide at least and at most (turned
    /// boards look narrower, sampling trims the edges).
    pub min_extent_ratio: f64,
    pub max_extent_ratio: f64,
    /// Prior: the fiducial's centre height in the LiDAR frame (m), e.g. 0 for a board at the
    /// sensor's height.
    pub fiducial_height_m: Option<f64>,
    /// Prior: the fiducial's centre height above the floor (m).
    pub fiducial_height_above_floor_m: Option<f64>,
    /// Prior: the radar's mounting height above the floor (m); the tag stands at about it.
    pub radar_height_above_floor_m: Option<f64>,
    /// How far the fiducial's centre may lie from a height prior (m).
    pub height_tolerance_m: f64,
    /// Nothing else may stand within this distance of the board at its height (m).
    pub clearance_m: f64,
    /// Largest curvature towards the sensor across the line of sight (1/m): a flat board is 0,
    /// a 22 cm head 9. `null` turns the check off.
    pub max_curvature_per_m: Option<f64>,
    /// The reference point lies this far behind the visible surface's centroid along the line
    /// of sight (m): 0 for the tag board, edge/√3 for a trihedral behind its foam board.
    pub depth_offset_m: f64,
    pub seed: u64,
    /// Settings of the former cluster-based detector, still read from stored configs; unused.
    #[serde(skip_serializing)]
    #[cfg_attr(feature = "service", schema(ignore))]
    pub eps_m: Option<f64>,
    #[serde(skip_serializing)]
    #[cfg_attr(feature = "service", schema(ignore))]
    pub min_points: Option<usize>,
    #[serde(skip_serializing)]
    #[cfg_attr(feature = "service", schema(ignore))]
    pub max_top_above_fiducial_m: Option<f64>,
    #[serde(skip_serializing)]
    #[cfg_attr(feature = "service", schema(ignore))]
    pub centroid_half_height_m: Option<f64>,
    #[serde(skip_serializing)]
    #[cfg_attr(feature = "service", schema(ignore))]
    pub max_mount_extent_m: Option<f64>,
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig {
            ground: GroundRemoval::default(),
            min_height_m: 0.1,
            max_height_m: 2.5,
            roi: None,
            min_range_m: 0.8,
            fiducial_size_m: 0.2,
            min_extent_ratio: 0.5,
            max_extent_ratio: 1.4,
            fiducial_height_m: None,
            fiducial_height_above_floor_m: None,
            radar_height_above_floor_m: None,
            height_tolerance_m: 0.15,
            clearance_m: 0.25,
            max_curvature_per_m: Some(2.0),
            depth_offset_m: 0.0,
            seed: 0,
            eps_m: None,
            min_points: None,
            max_top_above_fiducial_m: None,
            centroid_half_height_m: None,
            max_mount_extent_m: None,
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

    /// For a bare trihedral of edge `edge_m`: its opening (a triangle of side edge·√2) is the
    /// patch; the inner faces' centroid lies 2·edge/(3√3) in front of the apex along the
    /// trihedral's axis (pointing at the sensors). The faces are concave, never convex, so the
    /// curvature check stays on.
    pub fn bare_corner_reflector(edge_m: f64) -> Self {
        LidarConfig {
            fiducial_size_m: edge_m * 2f64.sqrt(),
            min_extent_ratio: 0.35,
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
        pos("fiducial_size_m", self.fiducial_size_m)?;
        pos("max_extent_ratio", self.max_extent_ratio)?;
        pos("height_tolerance_m", self.height_tolerance_m)?;
        pos("clearance_m", self.clearance_m)?;
        if self.fiducial_size_m > 2.0 {
            return Err(format!(
                "lidar config: `fiducial_size_m` {} m is no fiducial board (at most 2 m)",
                self.fiducial_size_m
            ));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err("lidar config: `min_range_m` must be a non-negative number".into());
        }
        if self.clearance_m > 5.0 {
            return Err("lidar config: `clearance_m` must be at most 5 m".into());
        }
        if !(self.min_height_m.is_finite()
            && self.max_height_m.is_finite()
            && self.min_height_m < self.max_height_m)
        {
            return Err("lidar config: `min_height_m` must be below `max_height_m`".into());
        }
        if !(self.min_extent_ratio >= 0.0 && self.min_extent_ratio < self.max_extent_ratio) {
            return Err("lidar config: `min_extent_ratio` must be in [0, max_extent_ratio)".into());
        }
        if let Some(c) = self.max_curvature_per_m {
            pos("max_curvature_per_m", c)?;
        }
        for (n, v) in [
            ("fiducial_height_m", self.fiducial_height_m),
            (
                "fiducial_height_above_floor_m",
                self.fiducial_height_above_floor_m,
            ),
            (
                "radar_height_above_floor_m",
                self.radar_height_above_floor_m,
            ),
            ("depth_offset_m", Some(self.depth_offset_m)),
        ] {
            if v.is_some_and(|v| !v.is_finite()) {
                return Err(format!("lidar config: `{n}` must be finite"));
            }
        }
        if let Some(r) = &self.roi
            && !(r.min_range_m.is_finite()
                && r.max_range_m.is_finite()
                && r.min_range_m < r.max_range_m
                && r.min_azimuth_rad.is_finite()
                && r.max_azimuth_rad.is_finite()
                && r.min_azimuth_rad < r.max_azimuth_rad)
        {
            return Err("lidar config: `roi` needs min below max for range and azimuth".into());
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum LidarVerdict {
    /// One candidate passed every check.
    Good,
    /// Two or more distinct candidates passed; the most board-like is reported.
    Ambiguous,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct LidarDetection {
    pub x_m: f64,
    pub y_m: f64,
    /// Mean height of the board's points in the LiDAR frame; the board's centre only when
    /// `z_determined` (two rings or more crossed it).
    pub z_m: f64,
    pub z_determined: bool,
    /// Height of the board's points above the fitted floor (m).
    pub height_above_floor_m: f64,
    /// Points on the board, in the whole (merged) cloud and per scan.
    pub points: usize,
    pub points_per_scan: f64,
    pub scans: usize,
    /// Rings (beams) that crossed the board.
    pub rings: usize,
    /// Points of the board and of its mount seen directly below it.
    pub cluster_points: usize,
    /// Standard deviation of the board's points in x and y (m).
    pub spread_m: [f64; 2],
    /// Widest ring crossing across the line of sight (m).
    pub extent_m: f64,
    /// Curvature towards the sensor across the line of sight (1/m) and its standard error;
    /// `null` with too few points to fit it.
    pub curvature_per_m: Option<[f64; 2]>,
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
        "{segments} surface segments, {board_wide} as wide as the board; none is the board ({scenery} standing where the scenery shows something, {too_tall} taller than it, {too_short} shorter, {flat} on a floor-like surface, {crowded} with something within the clearance, {curved} curved towards the sensor, {on_solid_base} on a solid body wider than it, {part_of_larger} part of a larger body, {off_mount} held at one end by a pole beside it)"
    )]
    NoCandidate {
        segments: usize,
        board_wide: usize,
        /// Board-wide segments where the scans with the board elsewhere show something.
        #[serde(default)]
        scenery: usize,
        too_tall: usize,
        /// Crossed by fewer rings than the board's height holds at that range.
        #[serde(default)]
        too_short: usize,
        flat: usize,
        crowded: usize,
        curved: usize,
        on_solid_base: usize,
        part_of_larger: usize,
        /// Held at one end by an upright pole that stands beside it, not under its middle (a
        /// hand on a held pole's top, with the arm reaching from it).
        #[serde(default)]
        off_mount: usize,
    },
    #[error(
        "{candidates} board-like candidates, none where the height prior puts the fiducial (their centres at {heights_above_floor_m:?} m above the floor)"
    )]
    PriorExcludes {
        candidates: usize,
        heights_above_floor_m: Vec<f64>,
    },
}

impl LidarNotFound {
    /// The `reason` this is stored and sent under.
    pub fn reason(&self) -> &'static str {
        match self {
            LidarNotFound::NoFloor => "no_floor",
            LidarNotFound::NothingInBand => "nothing_in_band",
            LidarNotFound::NoCandidate { .. } => "no_candidate",
            LidarNotFound::PriorExcludes { .. } => "prior_excludes",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum LidarOutcome {
    Found(LidarDetection),
    NotFound(LidarNotFound),
}

pub fn detect(cloud: &PointCloud, config: &LidarConfig) -> LidarOutcome {
    detect_with_scenery(cloud, config, None)
}

/// As [`detect`], taking no seed from a surface that `scenery` (the station's scans with the
/// board elsewhere) shows standing where it is, and looking past such surfaces beside, above
/// and below a candidate: what stood still at every position is not the board.
pub fn detect_with_scenery(
    cloud: &PointCloud,
    config: &LidarConfig,
    scenery: Option<&Scenery>,
) -> LidarOutcome {
    match run(cloud, config, scenery, &mut None, None) {
        Ok(d) => LidarOutcome::Found(d),
        Err(e) => LidarOutcome::NotFound(e),
    }
}

/// Every board in a scan (several tags stand in view at once): each candidate that passes the
/// checks and the height priors, most board-like first, each `good` with `candidates` the
/// number found. The outcome's errors are [`detect`]'s when there is none.
pub fn detect_boards(
    cloud: &PointCloud,
    config: &LidarConfig,
    scenery: Option<&Scenery>,
) -> Result<Vec<LidarDetection>, LidarNotFound> {
    let candidates = within_priors(
        candidates_of(cloud, config, scenery, &mut None, None)?,
        config,
    )?;
    // Two candidates closer than the board's edge are one board found from two seeds (its
    // crossings on rings the first walk did not reach): the more board-like stays.
    let mut kept: Vec<Candidate> = Vec::new();
    for k in candidates {
        let near = |o: &Candidate| {
            (o.det.x_m - k.det.x_m).hypot(o.det.y_m - k.det.y_m) < config.fiducial_size_m
        };
        if !kept.iter().any(near) {
            kept.push(k);
        }
    }
    let count = kept.len();
    Ok(kept
        .into_iter()
        .map(|k| LidarDetection {
            candidates: count,
            verdict: LidarVerdict::Good,
            ..k.det
        })
        .collect())
}

/// As [`detect`], also returning one line per board-wide segment examined (where it is and
/// what became of it) and per segment within 0.5 m of `near`, for finding out why a board was
/// missed.
pub fn detect_explained(
    cloud: &PointCloud,
    config: &LidarConfig,
    scenery: Option<&Scenery>,
    near: Option<[f64; 2]>,
) -> (LidarOutcome, Vec<String>) {
    let mut trace = Some(Vec::new());
    let out = match run(cloud, config, scenery, &mut trace, near) {
        Ok(d) => LidarOutcome::Found(d),
        Err(e) => LidarOutcome::NotFound(e),
    };
    (out, trace.unwrap_or_default())
}

/// A point kept for the search.
#[derive(Debug, Clone, Copy)]
struct Pt {
    p: [f64; 3],
    h: f64,
    range: f64,
    az: f64,
}

/// A run of points along one ring, linked where neighbours lie within a few sample spacings.
#[derive(Debug, Clone)]
struct Segment {
    ring: usize,
    points: Vec<u32>,
    /// Azimuth interval (unwrapped around `az_min`), ranges and mean range.
    az_min: f64,
    az_max: f64,
    r_min: f64,
    r_max: f64,
    r_mean: f64,
    z_mean: f64,
    /// Width across the line of sight (m) and the fraction of its column steps holding a
    /// sample.
    span: f64,
    coverage: f64,
    /// Samples held over samples a solid surface this wide returns in the dwell's scans: about
    /// 1 for a board (less its dropouts), well under for legs or a lattice.
    fill: f64,
    /// Something nearer hides one of its ends: its width is only a lower bound.
    occluded: bool,
    /// Range change per metre across the line of sight (least squares, less two standard
    /// errors: range noise on a narrow crossing makes the fitted slope uncertain by tens of
    /// percent): 0 facing the sensor, tan 30° for a board turned 30°, large for a wall seen at a
    /// grazing angle.
    depth_slope: f64,
    /// One scan's azimuth step between samples of the ring (rad).
    step: f64,
}

impl Segment {
    /// Where the segment lies: its mean range at its middle azimuth.
    fn centre_xy(&self) -> [f64; 2] {
        let a = (self.az_min + self.az_max) / 2.0;
        [self.r_mean * a.cos(), self.r_mean * a.sin()]
    }
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Rings found by gaps in elevation: points of one beam share its elevation as seen from the
/// origin, whatever their range.
const RING_GAP_RAD: f64 = 0.0007;
/// A ring group spanning more elevation than this is no single beam (a non-spinning head, or
/// beams with offsets); it is cut into slices this tall.
const RING_MAX_SPAN_RAD: f64 = 0.003;

fn rings(pts: &[Pt]) -> Vec<Vec<u32>> {
    let mut order: Vec<(f64, u32)> = pts
        .iter()
        .enumerate()
        .map(|(i, q)| (q.p[2].atan2(q.range), i as u32))
        .collect();
    order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<Vec<u32>> = Vec::new();
    let mut start = 0;
    for k in 1..=order.len() {
        let split = k == order.len()
            || order[k].0 - order[k - 1].0 > RING_GAP_RAD
            || order[k].0 - order[start].0 > RING_MAX_SPAN_RAD;
        if split {
            out.push(order[start..k].iter().map(|e| e.1).collect());
            start = k;
        }
    }
    out
}

struct UnionFind(Vec<u32>);

impl UnionFind {
    fn find(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let p = self.0[i as usize];
            self.0[i as usize] = self.0[p as usize];
            i = p;
        }
        i
    }
    fn union(&mut self, a: u32, b: u32) {
        let (a, b) = (self.find(a), self.find(b));
        if a != b {
            self.0[a.max(b) as usize] = a.min(b);
        }
    }
}

/// Sorts a ring's members by azimuth and returns the gaps from each sample to the `scans`-th
/// next: one scan's column step where a solid surface holds them (it gets exactly one sample
/// per step from each of the dwell's scans, whatever their phases), more between objects.
fn column_gaps(pts: &[Pt], members: &mut [u32], scans: usize) -> Vec<f64> {
    members.sort_unstable_by(|a, b| pts[*a as usize].az.total_cmp(&pts[*b as usize].az));
    let k_next = scans.max(1);
    (k_next..members.len())
        .map(|k| pts[members[k] as usize].az - pts[members[k - k_next] as usize].az)
        .filter(|g| *g > 0.0)
        .collect()
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let m = v.len() / 2;
    Some(*v.select_nth_unstable_by(m, f64::total_cmp).1)
}

/// `head_step`: the column step over all rings, which a spinning head shares; a ring whose
/// in-band samples are mostly sparse things (legs, poles, a grazed rim) would make its own
/// median gap many steps wide.
fn segments_of_ring(
    pts: &[Pt],
    ring: usize,
    scans: usize,
    head_step: f64,
    members: &mut [u32],
    out: &mut Vec<Segment>,
) {
    let n = members.len();
    if n == 0 {
        return;
    }
    let k_next = scans.max(1);
    let mut steps = column_gaps(pts, members, scans);
    let step = median(&mut steps).map_or(head_step, |s| s.min(head_step));
    let window = (2 * k_next + 6).min(64);
    let mut uf = UnionFind((0..n as u32).collect());
    let dist2 = |a: &Pt, b: &Pt| {
        (a.p[0] - b.p[0]).powi(2) + (a.p[1] - b.p[1]).powi(2) + (a.p[2] - b.p[2]).powi(2)
    };
    for k in 0..n {
        let a = &pts[members[k] as usize];
        let link = (1.5 * a.range * step + 0.06).clamp(0.1, 0.3);
        // A merged dwell interleaves its scans, and an object's edge interleaves with what lies
        // behind it: compare with the previous samples within the link distance.
        for j in 1..=window.min(n - 1) {
            let (kk, wrapped) = if k >= j {
                (k - j, false)
            } else {
                (n + k - j, true)
            };
            let b = &pts[members[kk] as usize];
            let daz = if wrapped {
                a.az - b.az + TAU
            } else {
                a.az - b.az
            };
            if daz * a.range > link {
                break;
            }
            if dist2(a, b) <= link * link {
                uf.union(k as u32, kk as u32);
            }
        }
    }
    let mut by_root: std::collections::HashMap<u32, Vec<u32>> = std::collections::HashMap::new();
    for k in 0..n {
        let r = uf.find(k as u32);
        by_root.entry(r).or_default().push(k as u32);
    }
    let r_min_of = |g: &[u32]| {
        g.iter()
            .map(|&k| pts[members[k as usize] as usize].range)
            .fold(f64::INFINITY, f64::min)
    };
    let mut groups: Vec<Vec<u32>> = by_root.into_values().collect();
    groups.sort_unstable_by_key(|g| g[0]);
    for g in groups {
        let first = pts[members[g[0] as usize] as usize].az;
        let mut azs: Vec<f64> = g
            .iter()
            .map(|&k| {
                let a = pts[members[k as usize] as usize].az;
                first + wrap(a - first)
            })
            .collect();
        azs.sort_unstable_by(f64::total_cmp);
        let (az_min, az_max) = (azs[0], azs[azs.len() - 1]);
        let idx: Vec<u32> = g.iter().map(|&k| members[k as usize]).collect();
        let m = idx.len() as f64;
        let (mut r_min, mut r_max, mut r_sum, mut z_sum) =
            (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0);
        for &i in &idx {
            let q = &pts[i as usize];
            r_min = r_min.min(q.range);
            r_max = r_max.max(q.range);
            r_sum += q.range;
            z_sum += q.p[2];
        }
        let r_mean = r_sum / m;
        let depth_slope = {
            let ac = (az_min + az_max) / 2.0;
            let (mut su, mut sw, mut suu, mut suw) = (0.0, 0.0, 0.0, 0.0);
            for &i in &idx {
                let q = &pts[i as usize];
                let u = wrap(q.az - ac) * r_mean;
                su += u;
                sw += q.range;
                suu += u * u;
                suw += u * q.range;
            }
            let den = m * suu - su * su;
            if den <= 1e-12 {
                0.0
            } else if m < 10.0 {
                // Too few samples to know the fit's own scatter: a few returns off a wall at a
                // grazing angle keep their steep slope.
                ((m * suw - su * sw) / den).abs()
            } else {
                let b = (m * suw - su * sw) / den;
                let a = (sw - b * su) / m;
                let resid: f64 = idx
                    .iter()
                    .map(|&i| {
                        let q = &pts[i as usize];
                        (q.range - a - b * wrap(q.az - ac) * r_mean).powi(2)
                    })
                    .sum();
                let se = (resid / (m - 2.0) * m / den).sqrt();
                (b.abs() - 2.0 * se).max(0.0)
            }
        };
        let width = az_max - az_min;
        let bins = ((width / step).round() as usize).max(1);
        let mut hit = vec![false; bins];
        for a in &azs {
            hit[(((a - az_min) / width.max(1e-12)) * bins as f64).min(bins as f64 - 1.0)
                as usize] = true;
        }
        let coverage = hit.iter().filter(|h| **h).count() as f64 / bins as f64;
        let span = width * r_mean;
        let fill = m / (scans.max(1) as f64 * width / step + 1.0);
        // Samples just beyond either end (within two steps) that lie nearer: an occluder.
        let (k0, k1) = (g[0] as usize, g[g.len() - 1] as usize);
        let nearer = |k: usize| pts[members[k] as usize].range < r_min_of(&g) - 0.1;
        let mut occluded = false;
        for k in (k0.saturating_sub(window)..k0).chain(k1 + 1..(k1 + 1 + window).min(n)) {
            let daz = (pts[members[k] as usize].az
                - pts[members[if k < k0 { k0 } else { k1 }] as usize].az)
                .abs();
            if daz <= 2.0 * step && nearer(k) {
                occluded = true;
            }
        }
        out.push(Segment {
            ring,
            points: idx,
            az_min,
            az_max,
            r_min,
            r_max,
            r_mean,
            z_mean: z_sum / m,
            span,
            coverage,
            fill,
            occluded,
            depth_slope,
            step,
        });
    }
}

/// `b`'s azimuth interval moved into `a`'s unwrapped frame.
fn interval_near(a: &Segment, b: &Segment) -> (f64, f64) {
    let (ac, bc) = ((a.az_min + a.az_max) / 2.0, (b.az_min + b.az_max) / 2.0);
    let shift = ac + wrap(bc - ac) - bc;
    (b.az_min + shift, b.az_max + shift)
}

/// Lateral overlap of two segments' azimuth intervals (each widened by `margin`), as a
/// fraction of the narrower.
fn overlap(a: &Segment, b: &Segment, margin: f64) -> f64 {
    let (b0, b1) = interval_near(a, b);
    let lo = a.az_min.max(b0) - margin;
    let hi = a.az_max.min(b1) + margin;
    let narrower = (a.az_max - a.az_min).min(b1 - b0) + 2.0 * margin;
    ((hi - lo) / narrower).max(0.0)
}

/// Range interval of `b`'s samples within `a`'s azimuth interval widened by `margin` (rad):
/// a long wall behind a board spans every range, but only one behind it.
fn local_ranges(pts: &[Pt], a: &Segment, b: &Segment, margin: f64) -> Option<(f64, f64)> {
    local(pts, a, b, margin).map(|l| (l.0, l.1))
}

/// `b`'s samples within `a`'s azimuth interval widened by `margin` (rad): their least and
/// greatest range, mean range and mean height.
fn local(pts: &[Pt], a: &Segment, b: &Segment, margin: f64) -> Option<(f64, f64, f64, f64)> {
    let ac = (a.az_min + a.az_max) / 2.0;
    let (mut lo, mut hi, mut r, mut z, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0, 0.0);
    for &i in &b.points {
        let q = &pts[i as usize];
        let az = ac + wrap(q.az - ac);
        if az >= a.az_min - margin && az <= a.az_max + margin {
            lo = lo.min(q.range);
            hi = hi.max(q.range);
            r += q.range;
            z += q.p[2];
            n += 1.0;
        }
    }
    (n > 0.0).then(|| (lo, hi, r / n, z / n))
}

/// Gap between two segments in the floor plane (m), from their azimuth and range intervals.
fn gap(a: &Segment, b: &Segment) -> f64 {
    let (b0, b1) = interval_near(a, b);
    let daz = (b0 - a.az_max).max(a.az_min - b1).max(0.0);
    let lateral = daz * a.r_mean.min(b.r_mean);
    let radial = (a.r_min - b.r_max).max(b.r_min - a.r_max).max(0.0);
    lateral.hypot(radial)
}

/// tan 55°: the steepest a board's face may be turned from the line of sight (it shows 57% of
/// its width there; a radar-facing board seen by a LiDAR 2 m behind the radar is turned that
/// far near the car).
const MAX_DEPTH_SLOPE: f64 = 1.43;

/// What stands directly above or below a board overlaps its ranges within this (m): a board
/// tilted 20° spans 7 cm in range, noise adds a few more; a person 0.6 m behind is not under
/// it.
const RANGE_MARGIN_M: f64 = 0.08;

/// A solid surface returns a sample at nearly every column of every scan across it (less its
/// dropouts and the samples its edges trim); a tripod's legs and column, a lattice, the grazed
/// rim of something below the band return far fewer.
const MIN_FILL: f64 = 0.6;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reject {
    TooTall,
    TooShort,
    Flat,
    Crowded,
    Curved,
    OnSolidBase,
    PartOfLarger,
    OffMount,
}

struct Candidate {
    det: LidarDetection,
    score: f64,
}

/// What one candidate's walk up and down the rings found.
struct Walk {
    /// The crossings of the board, seed first.
    run: Vec<usize>,
    /// Crossings of its top edge: rings that leave it partway across.
    edges: Vec<usize>,
    /// Segments within its footprint in the ring below it, and their returns.
    below: Vec<usize>,
    mount_points: usize,
    reject: Option<Reject>,
}

/// The trace lines of [`detect_explained`], or nothing when nobody asked.
struct Trace<'a>(&'a mut Option<Vec<String>>);

impl Trace<'_> {
    fn note(&mut self, line: impl FnOnce() -> String) {
        if let Some(t) = self.0.as_mut() {
            t.push(line());
        }
    }
}

fn run(
    cloud: &PointCloud,
    c: &LidarConfig,
    scenery: Option<&Scenery>,
    trace: &mut Option<Vec<String>>,
    near: Option<[f64; 2]>,
) -> Result<LidarDetection, LidarNotFound> {
    choose(candidates_of(cloud, c, scenery, trace, near)?, c)
}

/// Every board-like candidate of the scan, before the height priors.
fn candidates_of(
    cloud: &PointCloud,
    c: &LidarConfig,
    scenery: Option<&Scenery>,
    trace: &mut Option<Vec<String>>,
    near: Option<[f64; 2]>,
) -> Result<Vec<Candidate>, LidarNotFound> {
    let mut trace = Trace(trace);
    let floor = floor_of(cloud, c)?;
    let pts = band(cloud, c, &floor);
    if pts.is_empty() {
        return Err(LidarNotFound::NothingInBand);
    }
    let search = Search::new(cloud, c, pts, scenery, &mut trace);
    if let Some(q) = near {
        search.note_near(q, &mut trace);
    }
    let (seeds, board_wide) = search.seeds(&mut trace);
    let mut used = vec![false; search.segs.len()];
    let mut rejects: Vec<Reject> = Vec::new();
    let mut candidates: Vec<Candidate> = Vec::new();
    for &seed in &seeds {
        if used[seed] {
            continue;
        }
        match search.examine(seed, &mut used, &floor, &mut trace) {
            Ok(k) => candidates.push(k),
            Err(r) => rejects.push(r),
        }
    }
    if candidates.is_empty() {
        let count = |r: Reject| rejects.iter().filter(|x| **x == r).count();
        return Err(LidarNotFound::NoCandidate {
            segments: search.segs.len(),
            board_wide,
            scenery: board_wide - seeds.len(),
            too_tall: count(Reject::TooTall),
            too_short: count(Reject::TooShort),
            flat: count(Reject::Flat),
            crowded: count(Reject::Crowded),
            curved: count(Reject::Curved),
            on_solid_base: count(Reject::OnSolidBase),
            part_of_larger: count(Reject::PartOfLarger),
            off_mount: count(Reject::OffMount),
        });
    }
    Ok(candidates)
}

fn floor_of(cloud: &PointCloud, c: &LidarConfig) -> Result<Plane, LidarNotFound> {
    match c.ground {
        GroundRemoval::Auto {
            threshold_m,
            max_tilt_rad,
        } => fit_floor(&cloud.points, threshold_m, max_tilt_rad, c.seed)
            .ok_or(LidarNotFound::NoFloor),
        GroundRemoval::FixedHeight { floor_z_m } => Ok(Plane {
            normal: [0.0, 0.0, 1.0],
            d: -floor_z_m,
        }),
    }
}

/// The points within the height band above the floor, the minimum range and the region.
fn band(cloud: &PointCloud, c: &LidarConfig, floor: &Plane) -> Vec<Pt> {
    cloud
        .points
        .iter()
        .filter_map(|p| {
            let h = floor.height(p);
            if h < c.min_height_m || h > c.max_height_m {
                return None;
            }
            let range = p[0].hypot(p[1]);
            if range < c.min_range_m.max(1e-6) {
                return None;
            }
            let az = p[1].atan2(p[0]);
            if let Some(r) = &c.roi
                && (range < r.min_range_m
                    || range > r.max_range_m
                    || az < r.min_azimuth_rad
                    || az > r.max_azimuth_rad)
            {
                return None;
            }
            Some(Pt {
                p: *p,
                h,
                range,
                az,
            })
        })
        .collect()
}

/// The best-scored candidate that fits the height priors; ambiguous when others remain.
fn choose(candidates: Vec<Candidate>, c: &LidarConfig) -> Result<LidarDetection, LidarNotFound> {
    let mut candidates = within_priors(candidates, c)?;
    let count = candidates.len();
    let mut best = candidates.swap_remove(0).det;
    best.candidates = count;
    best.verdict = if count > 1 {
        LidarVerdict::Ambiguous
    } else {
        LidarVerdict::Good
    };
    Ok(best)
}

/// The candidates that fit the height priors, most board-like first; none is an error listing
/// the heights of those there were.
fn within_priors(
    mut candidates: Vec<Candidate>,
    c: &LidarConfig,
) -> Result<Vec<Candidate>, LidarNotFound> {
    let all = candidates.len();
    let mut heights: Vec<f64> = candidates
        .iter()
        .map(|k| k.det.height_above_floor_m)
        .collect();
    candidates.retain(|k| fits_priors(&k.det, c));
    if candidates.is_empty() {
        heights.sort_by(f64::total_cmp);
        return Err(LidarNotFound::PriorExcludes {
            candidates: all,
            heights_above_floor_m: heights,
        });
    }
    candidates.sort_by(|a, b| a.score.total_cmp(&b.score));
    Ok(candidates)
}

/// One scan's in-band points cut into ring segments, with what every step of the search
/// shares.
struct Search<'a> {
    cloud: &'a PointCloud,
    c: &'a LidarConfig,
    pts: Vec<Pt>,
    segs: Vec<Segment>,
    /// Segment indices per ring, less those the scenery covers.
    by_ring: Vec<Vec<usize>>,
    nrings: usize,
    /// Every ring's mean elevation (rad).
    ring_el: Vec<f64>,
    /// Per segment, whether the scenery leaves it (empty without scenery).
    live: Vec<bool>,
    size: f64,
    /// The board-wide width interval (m).
    lo: f64,
    hi: f64,
    /// The dwell's scans, at least 1.
    scans: f64,
}

impl<'a> Search<'a> {
    fn new(
        cloud: &'a PointCloud,
        c: &'a LidarConfig,
        pts: Vec<Pt>,
        scenery: Option<&Scenery>,
        trace: &mut Trace,
    ) -> Self {
        let mut ring_members = rings(&pts);
        let ring_el: Vec<f64> = ring_members
            .iter()
            .map(|m| {
                m.iter()
                    .map(|&i| pts[i as usize].p[2].atan2(pts[i as usize].range))
                    .sum::<f64>()
                    / m.len() as f64
            })
            .collect();
        let mut all_gaps: Vec<f64> = ring_members
            .iter_mut()
            .flat_map(|m| column_gaps(&pts, m, cloud.scans))
            .collect();
        let head_step = median(&mut all_gaps).unwrap_or(1e-3);
        let mut segs: Vec<Segment> = Vec::new();
        for (k, mut m) in ring_members.into_iter().enumerate() {
            segments_of_ring(&pts, k, cloud.scans, head_step, &mut m, &mut segs);
        }
        let nrings = segs.iter().map(|s| s.ring + 1).max().unwrap_or(0);
        let mut by_ring: Vec<Vec<usize>> = vec![Vec::new(); nrings];
        for (i, s) in segs.iter().enumerate() {
            by_ring[s.ring].push(i);
        }
        // Segments the scenery covers (half their returns or more) stood there with the board
        // elsewhere; they are dropped from the rings, so neither seed nor neighbour.
        let mut live = Vec::new();
        if let Some(sc) = scenery.filter(|s| !s.is_empty()) {
            let still: Vec<bool> = segs
                .iter()
                .map(|s| {
                    let covered = s
                        .points
                        .iter()
                        .filter(|&&i| sc.covers(&pts[i as usize].p))
                        .count();
                    2 * covered >= s.points.len()
                })
                .collect();
            for ring in &mut by_ring {
                ring.retain(|&j| !still[j]);
            }
            trace.note(|| {
                format!(
                    "scenery covers {} of {} segments",
                    still.iter().filter(|&&x| x).count(),
                    still.len()
                )
            });
            live = still.iter().map(|x| !x).collect();
        }
        let size = c.fiducial_size_m;
        Search {
            cloud,
            c,
            pts,
            segs,
            by_ring,
            nrings,
            ring_el,
            live,
            size,
            lo: c.min_extent_ratio * size,
            hi: c.max_extent_ratio * size,
            scans: cloud.scans.max(1) as f64,
        }
    }

    fn note_near(&self, q: [f64; 2], trace: &mut Trace) {
        for s in &self.segs {
            let [x, y] = s.centre_xy();
            if (x - q[0]).hypot(y - q[1]) < 0.5 {
                trace.note(|| format!(
                    "near: ring {} step {:.5} ({:.2}, {:.2}, z {:.2}) span {:.3} cover {:.2} fill {:.2} n {} r {:.2}..{:.2} slope {:.2}{}",
                    s.ring,
                    s.step,
                    x,
                    y,
                    s.z_mean,
                    s.span,
                    s.coverage,
                    s.fill,
                    s.points.len(),
                    s.r_min,
                    s.r_max,
                    s.depth_slope,
                    if s.occluded { " occluded" } else { "" }
                ));
            }
        }
    }

    /// Solid: most column steps across it hold a sample, and it spans at least one step (two
    /// columns; one return is all a scan has of anything narrower).
    fn solid(s: &Segment) -> bool {
        s.coverage >= 0.6
            && s.fill >= MIN_FILL
            && s.points.len() >= 2
            && s.span >= 0.9 * s.r_mean * s.step
    }

    /// A board faces the sensor within about ±55° (turned farther it shows less than 57% of
    /// its width); a wall seen at a grazing angle does not. Samples a step apart fall short of
    /// a surface's edges by up to a step: the width is the span plus the dwell's mean sample
    /// spacing. Beyond where the board spans two columns of one scan its width cannot be
    /// measured, and any blob of two samples would pass for it.
    fn board_wide(&self, s: &Segment) -> bool {
        self.size >= 2.0 * s.r_mean * s.step
            && Self::solid(s)
            && !s.occluded
            && s.depth_slope <= MAX_DEPTH_SLOPE
            && s.span + s.r_mean * s.step / self.scans >= self.lo
            && s.span <= self.hi
    }

    /// Every ring crossing one board is as wide as the others, whatever its tilt or turn, to
    /// within what a sample spacing trims from either edge.
    fn width_tol(&self, s: &Segment) -> f64 {
        0.15 * self.size + 2.0 * s.r_mean * s.step / self.scans
    }

    /// The board-wide segments the scenery leaves, most returns first, and how many were
    /// board-wide before the scenery.
    fn seeds(&self, trace: &mut Trace) -> (Vec<usize>, usize) {
        let mut seeds: Vec<usize> = (0..self.segs.len())
            .filter(|&i| self.board_wide(&self.segs[i]))
            .collect();
        let board_wide = seeds.len();
        if !self.live.is_empty() {
            seeds.retain(|&i| {
                if !self.live[i] {
                    let s = &self.segs[i];
                    let [x, y] = s.centre_xy();
                    trace.note(|| {
                        format!(
                            "seed at ({x:.2}, {y:.2}, z {:.2}) span {:.3} n {}: the scenery covers it",
                            s.z_mean,
                            s.span,
                            s.points.len()
                        )
                    });
                }
                self.live[i]
            });
        }
        seeds.sort_unstable_by(|a, b| self.segs[*b].points.len().cmp(&self.segs[*a].points.len()));
        (seeds, board_wide)
    }

    /// The candidate grown from `seed`, or why it is none. Its crossings are marked used
    /// whatever the outcome.
    fn examine(
        &self,
        seed: usize,
        used: &mut [bool],
        floor: &Plane,
        trace: &mut Trace,
    ) -> Result<Candidate, Reject> {
        let s0 = &self.segs[seed];
        let mut w = self.walk(seed, trace);
        for &r in w.run.iter().chain(&w.edges) {
            used[r] = true;
        }
        if w.reject.is_none() && held_beside(&self.segs, &self.by_ring, &w.run, &w.below, self.size)
        {
            trace.note(|| "  held at one end by a pole beside it".into());
            w.reject = Some(Reject::OffMount);
        }
        if w.reject.is_none() && self.too_short(s0, &w, trace) {
            w.reject = Some(Reject::TooShort);
        }
        trace.note(|| {
            let [x, y] = s0.centre_xy();
            format!(
                "seed at ({x:.2}, {y:.2}, z {:.2}) span {:.3} cover {:.2} n {}: run of {} rings, {:?}",
                s0.z_mean,
                s0.span,
                s0.coverage,
                s0.points.len(),
                w.run.len(),
                w.reject
            )
        });
        if let Some(r) = w.reject {
            return Err(r);
        }
        if self.flat(&w.run, s0, trace) {
            trace.note(|| "  flat".into());
            return Err(Reject::Flat);
        }
        if self.crowded(&w.run) {
            trace.note(|| "  crowded".into());
            return Err(Reject::Crowded);
        }
        self.candidate(&w, *floor, trace)
    }

    /// Segments of a neighbouring ring in front of, behind or beside the stack, within reach
    /// of the board's footprint, each with whether it lies at the stack's range (level).
    /// `nearer`: how much nearer than the stack a segment may come and still count (below a
    /// board seen from above, a box's front face comes nearer than its top).
    fn in_footprint(
        &self,
        ring: usize,
        run: &[usize],
        nearer: f64,
        margin: f64,
    ) -> Vec<(usize, bool)> {
        self.by_ring[ring]
            .iter()
            .filter_map(|&j| {
                let t = &self.segs[j];
                let mut level = false;
                let hit = run.iter().any(|&r| {
                    let a = &self.segs[r];
                    overlap(a, t, margin) > 0.0
                        && local_ranges(&self.pts, a, t, margin).is_some_and(|(lo, hi)| {
                            let within = lo < a.r_max + RANGE_MARGIN_M
                                && hi > a.r_min - RANGE_MARGIN_M - nearer;
                            level |= within && hi > a.r_min - RANGE_MARGIN_M;
                            within
                        })
                });
                hit.then_some((j, level))
            })
            .collect()
    }

    /// The stack of crossings grown from `seed` up, then down, through the neighbouring
    /// rings, ending at the first ring whose crossing is no part of the same body; what that
    /// crossing is decides whether the stack is a board.
    fn walk(&self, seed: usize, trace: &mut Trace) -> Walk {
        let s0 = &self.segs[seed];
        let margin = 0.05 / s0.r_mean;
        let mut w = Walk {
            run: vec![seed],
            edges: Vec::new(),
            below: Vec::new(),
            mount_points: 0,
            reject: None,
        };
        for dir in [1i64, -1] {
            let mut ring = s0.ring as i64;
            loop {
                ring += dir;
                if ring < 0 || ring >= self.nrings as i64 {
                    break;
                }
                let nearer = if dir < 0 { 0.4 } else { 0.0 };
                let found = self.in_footprint(ring as usize, &w.run, nearer, margin);
                let Some(&(next, level)) =
                    found.iter().max_by_key(|(j, _)| self.segs[*j].points.len())
                else {
                    trace
                        .note(|| format!("  walk {dir}: ring {ring} has nothing in the footprint"));
                    break;
                };
                if !self.beyond(s0, &mut w, dir, next, level, &found, margin) {
                    break;
                }
            }
            if w.reject.is_some() {
                break;
            }
        }
        w
    }

    /// Takes the crossing `next` of the following ring in direction `dir` into the walk;
    /// true when the walk goes on past it.
    #[allow(clippy::too_many_arguments)]
    fn beyond(
        &self,
        s0: &Segment,
        w: &mut Walk,
        dir: i64,
        next: usize,
        level: bool,
        found: &[(usize, bool)],
        margin: f64,
    ) -> bool {
        let (size, lo, hi) = (self.size, self.lo, self.hi);
        let max_span_z = size + 0.02;
        let t = &self.segs[next];
        // The same body going on: as wide as this crossing (every crossing of one board is),
        // as densely sampled and as compact in range. A board's rings are all about as densely
        // sampled (a solid face, fill near 1); a tripod's splayed legs under it, merged into
        // one run, are not.
        let same_body = level
            && Self::solid(t)
            && t.fill.min(s0.fill) >= 0.75 * t.fill.max(s0.fill).min(1.0)
            && overlap(&self.segs[w.run[0]], t, margin) >= 0.8
            && (t.span - s0.span).abs() <= self.width_tol(s0)
            && local_ranges(&self.pts, s0, t, margin)
                .is_some_and(|(lo, hi)| hi - lo <= 0.1 + (s0.r_max - s0.r_min));
        let (zmin, zmax) = w
            .run
            .iter()
            .map(|&r| self.segs[r].z_mean)
            .fold((t.z_mean, t.z_mean), |a, z| (a.0.min(z), a.1.max(z)));
        if same_body {
            // Two crossings of one board lie at most its height apart.
            if zmax - zmin > max_span_z {
                w.reject = Some(Reject::TooTall);
                return false;
            }
            w.run.push(next);
            return true;
        }
        // Wider and solid at the board's range above or below: the board is part of a larger
        // body (a box, a cone's flank, a torso under a head); nearer below and as wide as a
        // board: a body in front of it.
        let wider = Self::solid(t)
            && ((level && t.span > s0.span + self.width_tol(s0))
                || t.span > hi
                || (!level && t.span >= lo));
        if wider {
            w.reject = Some(if dir > 0 {
                Reject::PartOfLarger
            } else {
                Reject::OnSolidBase
            });
        } else if dir > 0 && level {
            // Where the rings lie farther apart than the board is tall, what the next ring
            // finds above is no continuation of this crossing (a holder's arm, a hand), and
            // tells nothing of its shape.
            let gap = t.z_mean
                - w.run
                    .iter()
                    .map(|&r| self.segs[r].z_mean)
                    .fold(f64::NEG_INFINITY, f64::max);
            if Self::solid(t) && t.span >= 0.25 * size && zmax - zmin > max_span_z && gap <= size {
                // Solid above where the board cannot reach: a taller body narrowing upwards (a
                // cone, a bag's top), not a board.
                w.reject = Some(Reject::TooTall);
            } else if t.span < s0.span && overlap(s0, t, margin) >= 0.8 {
                // The board's top edge, which a ring leaves partway across (its height changes
                // with range across the board): neither a candidate of its own nor part of this
                // one's centroid. Above it nothing solid may follow but through a thin neck (a
                // held pole, then the hand).
                w.edges.push(next);
                if t.span >= 0.25 * size {
                    return true;
                }
            } else if Self::solid(t)
                && t.span + t.r_mean * t.step / self.scans >= lo
                && gap <= size
                && overlap(s0, t, margin) < 0.8
            {
                // Solid, half the board wide or more, just above and at its range but beside it
                // rather than over it: something reaches to it (an arm to the hand on a held
                // pole's top), where a board stands free.
                w.reject = Some(Reject::Crowded);
            }
        } else if dir < 0 {
            w.mount_points += found
                .iter()
                .map(|(j, _)| self.segs[*j].points.len())
                .sum::<usize>();
            w.below = found.iter().map(|(j, _)| *j).collect();
        }
        false
    }

    /// Where the rings lie closer than a board is tall, a board is crossed by every ring its
    /// height spans at its range: a crossing with fewer is something smaller (an arm, a bag's
    /// strap, a rail) whatever holds it. The board may reach up or down from the crossings
    /// seen, and the head's field of view may end inside it: count the fewest rings any
    /// placement of its (tilted, trimmed) height would hold.
    fn too_short(&self, s0: &Segment, w: &Walk, trace: &mut Trace) -> bool {
        let h = 0.7 * self.size;
        let (zmin, zmax) = w
            .run
            .iter()
            .map(|&r| self.segs[r].z_mean)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, z| {
                (a.0.min(z), a.1.max(z))
            });
        let crossed = |heights: &[f64]| {
            (0..=40)
                .map(|i| {
                    let b = zmax - h + (zmin - zmax + h) * i as f64 / 40.0;
                    heights.iter().filter(|&&z| z >= b && z <= b + h).count()
                })
                .min()
                .unwrap_or(0)
        };
        let heights: Vec<f64> = self.ring_el.iter().map(|e| s0.r_mean * e.tan()).collect();
        let seen = w.run.len() + w.edges.len();
        let mut expected = crossed(&heights);
        if seen < expected {
            // Rings that something nearer hides across the board's azimuths (a car's bonnet
            // below a roof LiDAR's view of a low board) cannot cross it.
            let nearer: Vec<f64> = self
                .cloud
                .points
                .iter()
                .filter_map(|p| {
                    let r = p[0].hypot(p[1]);
                    let a = s0.az_min + wrap(p[1].atan2(p[0]) - s0.az_min);
                    (r < s0.r_min - RANGE_MARGIN_M && a >= s0.az_min && a <= s0.az_max)
                        .then(|| p[2].atan2(r))
                })
                .collect();
            let open: Vec<f64> = self
                .ring_el
                .iter()
                .filter(|e| {
                    !nearer
                        .iter()
                        .any(|n| (n - *e).abs() < RING_MAX_SPAN_RAD / 2.0)
                })
                .map(|e| s0.r_mean * e.tan())
                .collect();
            expected = crossed(&open);
        }
        if seen < expected {
            trace.note(|| {
                format!(
                    "  short: {} rings and {} edges where a board gets {expected}",
                    w.run.len(),
                    w.edges.len()
                )
            });
            return true;
        }
        false
    }

    /// A ring crossing a floor-like surface (a pavement, a ramp, a roof, a box's top) has the
    /// same surface in the neighbouring rings where their elevation puts it (nearer or farther
    /// by r²·Δel/|z|) at about the same height, where a board has them one ring spacing (r·Δel)
    /// higher or lower. Seen at less than 3° such a surface is no target.
    fn flat(&self, run: &[usize], s0: &Segment, trace: &mut Trace) -> bool {
        let margin = 0.05 / s0.r_mean;
        run.iter().any(|&r| {
            let a = &self.segs[r];
            a.z_mean.abs() >= 0.05 * a.r_mean
                && [a.ring.wrapping_sub(1), a.ring + 1]
                    .into_iter()
                    .filter(|&k| k < self.nrings)
                    .flat_map(|k| self.by_ring[k].iter())
                    .any(|&j| {
                        let t = &self.segs[j];
                        let Some((_, _, tr_mean, tz_mean)) = local(&self.pts, a, t, margin) else {
                            return false;
                        };
                        let dr = (tr_mean - a.r_mean).abs();
                        let del = (tz_mean.atan2(tr_mean) - a.z_mean.atan2(a.r_mean)).abs();
                        let expected = a.r_mean * a.r_mean * del / a.z_mean.abs();
                        // The same surface farther on is about as wide; a sliver of the mount
                        // seen over a tilted board's top edge is not.
                        let hit = t.span >= 0.5 * a.span
                            && (dr - expected).abs() <= 0.25 * expected + 0.05
                            && (tz_mean - a.z_mean).abs()
                                <= 0.3 * a.r_mean * del + 0.05 * dr + 0.001
                            && !self.upright(t, a);
                        if hit {
                            trace.note(|| format!(
                                "  flat against ring {} r {:.2} z {:.3} span {:.3} (seed ring {} r {:.2} z {:.3})",
                                t.ring, tr_mean, tz_mean, t.span, a.ring, a.r_mean, a.z_mean
                            ));
                        }
                        hit
                    })
        })
    }

    /// Whether `t`, a neighbour of `from` matching a floor-like surface, is upright instead:
    /// crossed by the ring beyond it at its own range (a person or a wall behind the board,
    /// whose height there matches by chance).
    fn upright(&self, t: &Segment, from: &Segment) -> bool {
        let beyond = if t.ring > from.ring {
            t.ring + 1
        } else {
            t.ring.wrapping_sub(1)
        };
        beyond < self.nrings
            && self.by_ring[beyond].iter().any(|&j| {
                local(&self.pts, t, &self.segs[j], 0.05 / t.r_mean).is_some_and(|(lo, hi, _, _)| {
                    lo < t.r_max + RANGE_MARGIN_M && hi > t.r_min - RANGE_MARGIN_M
                })
            })
    }

    /// Something else of some size stands within the clearance beside one of the crossings,
    /// at its range.
    fn crowded(&self, run: &[usize]) -> bool {
        let clearance = self.c.clearance_m;
        run.iter().any(|&r| {
            let a = &self.segs[r];
            self.by_ring[a.ring].iter().any(|&j| {
                j != r
                    && !run.contains(&j)
                    && self.segs[j].points.len() >= 2.max(a.points.len() / 10)
                    && gap(a, &self.segs[j]) < clearance
                    && local_ranges(&self.pts, a, &self.segs[j], clearance / a.r_mean).is_some_and(
                        |(lo, hi)| lo < a.r_max + clearance && hi > a.r_min - clearance,
                    )
            })
        })
    }

    /// The detection of a stack that passed every shape check, unless it bulges towards the
    /// sensor.
    fn candidate(&self, w: &Walk, floor: Plane, trace: &mut Trace) -> Result<Candidate, Reject> {
        let (c, run) = (self.c, &w.run);
        let board: Vec<&Pt> = run
            .iter()
            .flat_map(|&r| self.segs[r].points.iter().map(|&i| &self.pts[i as usize]))
            .collect();
        let ringed: Vec<(&Pt, f64)> = run
            .iter()
            .flat_map(|&r| {
                let (z, pts) = (self.segs[r].z_mean, &self.pts);
                self.segs[r]
                    .points
                    .iter()
                    .map(move |&i| (&pts[i as usize], z))
            })
            .collect();
        let curvature = curvature(&ringed);
        trace.note(|| format!("  curvature {curvature:?}"));
        // Curved when significantly more so than the limit, not merely than a flat face: two
        // rings of range noise on a turned board fit a few per metre at 3σ from zero, and one
        // board crossing in 9 000 fits its noise 3σ beyond the limit (3.5σ: 1 in 70 000),
        // while the bodies this is for bend far more (a 22 cm head 9 m⁻¹, a post 30).
        if let (Some(max), Some([k, sk])) = (c.max_curvature_per_m, curvature)
            && k - 3.5 * sk > max
        {
            trace.note(|| format!("  curved {k:.2} ± {sk:.2}"));
            return Err(Reject::Curved);
        }
        let n = board.len() as f64;
        let mean = |f: &dyn Fn(&Pt) -> f64| board.iter().map(|q| f(q)).sum::<f64>() / n;
        let (mx, my, mz, mh) = (
            mean(&|q| q.p[0]),
            mean(&|q| q.p[1]),
            mean(&|q| q.p[2]),
            mean(&|q| q.h),
        );
        let sx = mean(&|q| (q.p[0] - mx).powi(2)).sqrt();
        let sy = mean(&|q| (q.p[1] - my).powi(2)).sqrt();
        let r = mx.hypot(my).max(1e-9);
        let extent = run.iter().map(|&k| self.segs[k].span).fold(0.0, f64::max);
        let mean_span = run.iter().map(|&k| self.segs[k].span).sum::<f64>() / run.len() as f64;
        let scans = self.cloud.scans.max(1);
        let size = self.size;
        Ok(Candidate {
            // Two rings or more are more evidence than one; then the width nearest the board's
            // and the flattest.
            score: if run.len() >= 2 { 0.0 } else { 1.0 }
                + (mean_span - size).abs() / size
                + curvature.map_or(0.0, |[k, _]| k.max(0.0) * size),
            det: LidarDetection {
                x_m: mx + c.depth_offset_m * mx / r,
                y_m: my + c.depth_offset_m * my / r,
                z_m: mz,
                z_determined: run.len() >= 2,
                height_above_floor_m: mh,
                points: board.len(),
                points_per_scan: n / scans as f64,
                scans,
                rings: run.len(),
                cluster_points: board.len() + w.mount_points,
                spread_m: [sx, sy],
                extent_m: extent,
                curvature_per_m: curvature,
                candidates: 0,
                verdict: LidarVerdict::Good,
                floor,
            },
        })
    }
}

/// Whether a candidate is held at one end by an upright pole rather than standing on its
/// mount. Every mount stands behind its board's middle (a mast, column, tube or held pole a few
/// cm behind the board's centre): within half the board's size plus 5 cm of the crossings'
/// centre, and no nearer the sensor than they are. A pole (thin crossings stacked within 4 cm
/// over 0.15 m of height or more, just below the candidate) that rises beside it or in front of
/// it, with no thin crossing below standing where a mount would, is a hand's grip on a held
/// pole's top, with the arm reaching back from it to the holder.
fn held_beside(
    segs: &[Segment],
    by_ring: &[Vec<usize>],
    run: &[usize],
    below: &[usize],
    size: f64,
) -> bool {
    let thin = |s: &Segment| s.span <= 0.3 * size;
    let (mut cx, mut cy, mut cr, mut n) = (0.0, 0.0, 0.0, 0.0);
    for &r in run {
        let [x, y] = segs[r].centre_xy();
        let w = segs[r].points.len() as f64;
        (cx, cy, cr, n) = (cx + x * w, cy + y * w, cr + segs[r].r_mean * w, n + w);
    }
    if n == 0.0 {
        return false;
    }
    let (centre, range) = ([cx / n, cy / n], cr / n);
    let apart = |s: &Segment, c: [f64; 2]| {
        let [x, y] = s.centre_xy();
        (x - c[0]).hypot(y - c[1])
    };
    let mount_like =
        |s: &Segment| apart(s, centre) <= 0.5 * size + 0.05 && s.r_mean >= range - 0.03;
    let thin_below: Vec<&Segment> = below
        .iter()
        .map(|&j| &segs[j])
        .filter(|s| thin(s))
        .collect();
    if thin_below.iter().any(|s| mount_like(s)) {
        return false;
    }
    thin_below.iter().any(|top| {
        let at = top.centre_xy();
        (0..top.ring).rev().any(|ring| {
            by_ring[ring].iter().any(|&j| {
                let s = &segs[j];
                thin(s) && apart(s, at) <= 0.04 && top.z_mean - s.z_mean >= 0.15
            })
        })
    })
}

/// Whether a candidate sits where the height priors put the fiducial. A board crossed by one
/// ring is known in height only to within half its size.
fn fits_priors(d: &LidarDetection, c: &LidarConfig) -> bool {
    let slack = c.height_tolerance_m
        + if d.z_determined {
            0.0
        } else {
            c.fiducial_size_m / 2.0
        };
    let near = |v: f64, prior: Option<f64>| prior.is_none_or(|p| (v - p).abs() <= slack);
    near(d.z_m, c.fiducial_height_m)
        && near(d.height_above_floor_m, c.fiducial_height_above_floor_m)
        && near(d.height_above_floor_m, c.radar_height_above_floor_m)
}

/// Curvature of the surface towards the sensor across the line of sight, with its standard
/// error: depth = a + b·u + e·v + κ/2·u² fitted by least squares (u across, v the height of
/// the point's ring). Positive when the middle is nearer than the edges (a head, a cone, a
/// pole), about 0 for a board, turned or tilted, negative for a concave corner.
///
/// `v` is the ring's mean height, never the point's own: range noise moves a point along its
/// beam, so within one ring its height follows its range exactly, and a fit on it explains any
/// depth profile (leaving the -1/range of a ring's own circle as the curvature of everything).
fn curvature(points: &[(&Pt, f64)]) -> Option<[f64; 2]> {
    let n = points.len();
    if n < 8 {
        return None;
    }
    let (mx, my, mz) = points.iter().fold((0.0, 0.0, 0.0), |a, (q, v)| {
        (
            a.0 + q.p[0] / n as f64,
            a.1 + q.p[1] / n as f64,
            a.2 + v / n as f64,
        )
    });
    let r = mx.hypot(my).max(1e-9);
    let (los, side) = ([mx / r, my / r], [-my / r, mx / r]);
    let rows: Vec<([f64; 4], f64)> = points
        .iter()
        .map(|(q, v)| {
            let (dx, dy) = (q.p[0] - mx, q.p[1] - my);
            let u = dx * side[0] + dy * side[1];
            let w = dx * los[0] + dy * los[1];
            ([1.0, u, v - mz, u * u / 2.0], w)
        })
        .collect();
    let vert = rows.iter().map(|(x, _)| x[2] * x[2]).sum::<f64>() / n as f64;
    let cols: &[usize] = if vert.sqrt() < 0.01 {
        &[0, 1, 3]
    } else {
        &[0, 1, 2, 3]
    };
    let m = cols.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
    let mut b = nalgebra::DVector::<f64>::zeros(m);
    for (x, w) in &rows {
        for (i, &ci) in cols.iter().enumerate() {
            b[i] += x[ci] * w;
            for (j, &cj) in cols.iter().enumerate() {
                a[(i, j)] += x[ci] * x[cj];
            }
        }
    }
    let inv = a.clone().try_inverse()?;
    let sol = &inv * &b;
    let resid: f64 = rows
        .iter()
        .map(|(x, w)| {
            let fit: f64 = cols.iter().enumerate().map(|(i, &ci)| sol[i] * x[ci]).sum();
            (w - fit).powi(2)
        })
        .sum();
    let dof = (n - m).max(1) as f64;
    let var = resid / dof;
    let k = sol[m - 1];
    let sk = (var * inv[(m - 1, m - 1)]).max(0.0).sqrt();
    (k.is_finite() && sk.is_finite()).then_some([k, sk])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_reason_is_the_one_it_is_sent_under() {
        for n in [
            LidarNotFound::NoFloor,
            LidarNotFound::NothingInBand,
            LidarNotFound::NoCandidate {
                segments: 1,
                board_wide: 1,
                scenery: 0,
                too_tall: 0,
                too_short: 0,
                flat: 0,
                crowded: 0,
                curved: 0,
                on_solid_base: 0,
                part_of_larger: 0,
                off_mount: 1,
            },
            LidarNotFound::PriorExcludes {
                candidates: 1,
                heights_above_floor_m: vec![0.5],
            },
        ] {
            assert_eq!(serde_json::to_value(&n).unwrap()["reason"], n.reason());
        }
    }

    fn pt(x: f64, y: f64, z: f64) -> Pt {
        Pt {
            p: [x, y, z],
            h: z + 1.0,
            range: x.hypot(y),
            az: y.atan2(x),
        }
    }

    #[test]
    fn curvature_tells_a_board_from_a_head() {
        let mut board = Vec::new();
        let mut head = Vec::new();
        for i in 0..21 {
            for j in 0..3 {
                let u = -0.1 + 0.01 * i as f64;
                let z = -0.05 + 0.05 * j as f64;
                board.push(pt(6.0 + 0.3 * u, u, z));
                let rr: f64 = 0.11f64 * 0.11 - u * u - z * z;
                if rr > 0.0 {
                    head.push(pt(6.0 - rr.sqrt(), u, z));
                }
            }
        }
        let b: Vec<(&Pt, f64)> = board.iter().map(|q| (q, q.p[2])).collect();
        let h: Vec<(&Pt, f64)> = head.iter().map(|q| (q, q.p[2])).collect();
        let [kb, _] = curvature(&b).unwrap();
        let [kh, sh] = curvature(&h).unwrap();
        assert!(kb.abs() < 1e-6, "board {kb}");
        assert!(kh > 5.0 && kh > 10.0 * sh, "head {kh} ± {sh}");
    }

    /// One ring 15° down crossing a flat board 4 m away and a 14 cm cone flank at the same
    /// range, each point's range off by 2.5 cm along its beam: the board comes out flat, the
    /// cone convex. Fitting on the points' own heights would give both -1/4 m⁻¹.
    #[test]
    fn curvature_of_one_ring_with_range_noise_along_the_beams() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.025).unwrap();
        let el = -15f64.to_radians();
        let ring = |depth: &dyn Fn(f64) -> Option<f64>, rng: &mut rand_pcg::Pcg64| {
            let mut out = Vec::new();
            for k in 0..400 {
                let az = -0.035 + 0.07 * k as f64 / 399.0;
                // Horizontal range along this azimuth to the surface, then noise along the beam.
                let Some(r) = depth(az) else { continue };
                let slant = r / el.cos() + noise.sample(rng);
                let h = slant * el.cos();
                out.push(pt(h * az.cos(), h * az.sin(), slant * el.sin()));
            }
            out
        };
        let board = ring(&|az: f64| Some(4.0 / az.cos()), &mut rng);
        let cone = ring(
            &|az: f64| {
                let (rc, c) = (0.14f64, 4.0 + 0.14);
                let b = c * az.sin();
                (b.abs() < rc).then(|| c * az.cos() - (rc * rc - b * b).sqrt())
            },
            &mut rng,
        );
        let at = |v: &[Pt]| {
            let z = v.iter().map(|q| q.p[2]).sum::<f64>() / v.len() as f64;
            curvature(&v.iter().map(|q| (q, z)).collect::<Vec<_>>()).unwrap()
        };
        let [kb, sb] = at(&board);
        let [kc, sc] = at(&cone);
        assert!(kb.abs() < 3.0 * sb + 0.5, "board {kb} ± {sb}");
        assert!(kc > 4.0 && kc > 3.0 * sc, "cone {kc} ± {sc}");
        let own = board.iter().map(|q| (q, q.p[2])).collect::<Vec<_>>();
        let [ko, _] = curvature(&own).unwrap();
        assert!((ko + 0.25).abs() < 0.05, "fitted on own heights: {ko}");
    }

    #[test]
    fn rings_split_at_elevation_gaps_and_slice_wide_ones() {
        let mut pts = Vec::new();
        for el in [-0.1f64, -0.09, 0.02] {
            for k in 0..50 {
                let r = 2.0 + k as f64 * 0.2;
                pts.push(pt(r, 0.01 * k as f64, r * el.tan()));
            }
        }
        assert_eq!(rings(&pts).len(), 3);
        let smooth: Vec<Pt> = (0..100)
            .map(|k| pt(5.0, 0.0, 5.0 * (k as f64 * 1e-4).tan()))
            .collect();
        assert_eq!(rings(&smooth).len(), 4);
    }
}
