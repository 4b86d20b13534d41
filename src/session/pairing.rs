//! Correspondences from a session's detections: by the client's explicit `position`, or, for
//! uploads without one, by stillness.
//!
//! Operators carry the tag from place to place and do not type position numbers. Each sensor's
//! stream of found detections (in time order) is cut into *still segments*: runs that stay
//! within `still_tolerance_m` of the run's median. A single stray detection does not end a
//! run; `break_frames` consecutive detections away from it do (the tag moved). A segment is
//! *stable* once it has lasted `dwell_s` with at least `min_frames` detections. A position is
//! the time overlap of a stable radar segment and a stable LiDAR segment lasting at least
//! `dwell_s`; its aggregate uses the detections inside that overlap only, so the frames taken
//! while the tag was being carried never enter it.
//!
//! Both sensors' timestamps must share a clock: the client's `timestamp` when both streams
//! carry one, else the server's receive time. Automatic positions are numbered in time order
//! after the largest explicit position, so their numbers stay put while uploads arrive in order.

use crate::radar::array::ArrayResponse;
use crate::store::model::{
    DetectionDetail, DetectionRecord, Override, PairingConfig, Sensor, Sighting,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One sensor's aggregate at a position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SideAggregate {
    /// Per-axis median (robust to a stray frame) of the found detections made on the most
    /// scans, in the sensor's frame.
    pub x_m: f64,
    pub y_m: f64,
    /// Found detections in the position.
    pub found: usize,
    /// Frames uploaded for this position, found or not.
    pub frames: usize,
    /// Standard deviation per axis (m) of the detections the position is taken from.
    pub spread_m: [f64; 2],
    /// Scans merged in each of those detections (LiDAR dwells; 1 for radar frames).
    #[serde(default = "one")]
    pub scans: usize,
    /// Radar: the inverse-variance mean of those detections' array responses, for array
    /// self-calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub array_response: Option<ArrayResponse>,
}

fn one() -> usize {
    1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PairingSource {
    /// From the uploads' `position` parameter.
    Explicit,
    /// Found by stillness in uploads without a position.
    Automatic,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Correspondence {
    pub position: i64,
    /// The tag's index in the radar config (0 with one tag): a position holds one
    /// correspondence per tag seen there.
    #[serde(default)]
    pub tag: usize,
    pub source: PairingSource,
    pub radar: Option<SideAggregate>,
    pub lidar: Option<SideAggregate>,
    /// Samples of each sensor lost at this position (arrived, dropped before detection).
    #[serde(default)]
    pub lost: LostCounts,
    /// Left out of solves (kept for the record).
    pub excluded: bool,
    /// Several tags: how the LiDAR board was told to be this tag's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matched: Option<Matched>,
    /// Several tags: why boards were seen here but none could be told to be this tag's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unmatched: Option<String>,
    /// The time span the aggregates cover (s; automatic positions only).
    pub t_start_s: Option<f64>,
    pub t_end_s: Option<f64>,
    /// An automatic position's identity, its first detection's id: positions are renumbered
    /// when an earlier stop or an explicit position appears, and an exclusion must stay with
    /// the stop it was made for, not with its number.
    #[serde(skip)]
    pub stop_id: Option<i64>,
}

/// How a board was matched with a tag, when several tags stand in view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Matched {
    pub by: MatchedBy,
    /// By distances: the largest |radar − LiDAR| distance mismatch among the position's tags;
    /// by extrinsic: how far the extrinsic puts the tag from its board (m).
    pub worst_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MatchedBy {
    /// The tags' pairwise distances and turning sense, seen by both sensors at once.
    Distances,
    /// The extrinsic solved from the correspondences matched by distances.
    Extrinsic,
}

/// Where automatic positions' overrides are kept, far below any position a client sends.
const STOP_KEYS: i64 = -(1 << 62);

impl Correspondence {
    /// The key its override is stored under: an explicit position's number, an automatic
    /// one's stop.
    pub fn override_key(&self) -> i64 {
        self.stop_id.map_or(self.position, |id| STOP_KEYS - id)
    }

    /// A side with no data where that sensor's samples were lost: the loss cost the position.
    pub fn lost_a_side(&self) -> bool {
        (self.radar.is_none() && self.lost.of(Sensor::Radar) > 0)
            || (self.lidar.is_none() && self.lost.of(Sensor::Lidar) > 0)
    }

    /// Both sides found and not excluded: usable by a solve.
    pub fn usable(&self) -> Option<([f64; 2], [f64; 2])> {
        match (&self.radar, &self.lidar) {
            (Some(r), Some(l)) if !self.excluded => Some(([r.x_m, r.y_m], [l.x_m, l.y_m])),
            _ => None,
        }
    }
}

pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The per-axis median of the found detections made on the most scans: a LiDAR upload is
/// detected on its dwell so far, so a position's later detections see more of the board than
/// its first, and they overlap (a median over all would count one scan many times).
fn aggregate(records: &[&DetectionRecord]) -> Option<SideAggregate> {
    let found: Vec<Sighting> = records
        .iter()
        .filter_map(|r| {
            Some(Sighting {
                tag: None,
                xy_m: r.xy_m?,
                scans: r.detail.scans(),
                array_response: match &r.detail {
                    DetectionDetail::Radar(crate::radar::TagOutcome::Found(d)) => {
                        d.array_response.as_deref()
                    }
                    _ => None,
                },
            })
        })
        .collect();
    aggregate_sightings(records.len(), &found)
}

/// [`aggregate`] of the sightings of one fiducial, found in some of `frames` uploads.
pub(crate) fn aggregate_sightings(frames: usize, found: &[Sighting]) -> Option<SideAggregate> {
    let most = found.iter().map(|s| s.scans).max()?;
    let top: Vec<&Sighting> = found.iter().filter(|s| s.scans == most).collect();
    let pts: Vec<[f64; 2]> = top.iter().map(|s| s.xy_m).collect();
    let responses: Vec<&ArrayResponse> = top.iter().filter_map(|s| s.array_response).collect();
    let n = pts.len() as f64;
    let std = |k: usize| {
        let m = pts.iter().map(|p| p[k]).sum::<f64>() / n;
        (pts.iter().map(|p| (p[k] - m).powi(2)).sum::<f64>() / n).sqrt()
    };
    Some(SideAggregate {
        x_m: median(pts.iter().map(|p| p[0]).collect()),
        y_m: median(pts.iter().map(|p| p[1]).collect()),
        found: found.len(),
        frames,
        spread_m: [std(0), std(1)],
        scans: most,
        array_response: ArrayResponse::mean(&responses),
    })
}

/// A run of found detections of one sensor around one place.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub t_start_s: f64,
    pub t_end_s: f64,
    pub centre_m: [f64; 2],
    pub members: usize,
}

/// Cuts one sensor's time-ordered found detections `(t, xy)` into still segments (all of them,
/// stable or not).
pub fn segments(points: &[(f64, [f64; 2])], cfg: &PairingConfig) -> Vec<Segment> {
    type Run = Vec<(f64, [f64; 2])>;
    let centre = |m: &[(f64, [f64; 2])]| {
        [
            median(m.iter().map(|p| p.1[0]).collect()),
            median(m.iter().map(|p| p.1[1]).collect()),
        ]
    };
    let near = |p: [f64; 2], c: [f64; 2]| (p[0] - c[0]).hypot(p[1] - c[1]) <= cfg.still_tolerance_m;
    let mut runs: Vec<Run> = Vec::new();
    let mut members: Run = Vec::new();
    let mut away: Run = Vec::new();
    for &p in points {
        if members.is_empty() || near(p.1, centre(&members)) {
            members.push(p);
            away.clear();
            continue;
        }
        away.push(p);
        if away.len() >= cfg.break_frames {
            runs.push(std::mem::take(&mut members));
            // The detections that ended the run may start the next one, or be scattered
            // frames of a tag in motion: re-run them through the same rule.
            for q in std::mem::take(&mut away) {
                if !(members.is_empty() || near(q.1, centre(&members))) {
                    runs.push(std::mem::take(&mut members));
                }
                members.push(q);
            }
        }
    }
    runs.push(members);
    // A run's first detections decide its early centre; a noisy first one can split a stop in
    // two. Neighbouring runs around one place are one stop.
    let mut merged: Vec<Run> = Vec::new();
    for run in runs.into_iter().filter(|r| !r.is_empty()) {
        match merged.last_mut() {
            Some(last) if near(centre(last), centre(&run)) => last.extend(run),
            _ => merged.push(run),
        }
    }
    merged
        .iter()
        .map(|m| Segment {
            t_start_s: m[0].0,
            t_end_s: m[m.len() - 1].0,
            centre_m: centre(m),
            members: m.len(),
        })
        .collect()
}

pub(crate) fn stable(s: &Segment, cfg: &PairingConfig) -> bool {
    s.members >= cfg.min_frames && s.t_end_s - s.t_start_s >= cfg.dwell_s
}

pub(crate) fn time_of(d: &DetectionRecord, client_clock: bool) -> f64 {
    if client_clock {
        d.timestamp_s.unwrap_or(d.received_at_s)
    } else {
        d.received_at_s
    }
}

/// Every correspondence of a session, explicit positions first, overrides applied (dropped
/// positions left out).
pub fn correspondences(
    detections: &[DetectionRecord],
    overrides: &[(i64, usize, Override)],
    cfg: &PairingConfig,
    tags: usize,
) -> Vec<Correspondence> {
    pair(detections, overrides, cfg, tags).0
}

/// Samples that arrived but were never detected on (a full Zenoh queue), and where they fell.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Losses {
    /// Lost samples per sensor, less those that arrived again under the same key.
    pub radar: usize,
    pub lidar: usize,
    /// Lost samples that a later arrival under the same idempotency key made up for.
    pub recovered: usize,
    /// Positions that have no data from a sensor whose samples were lost there: a solve
    /// would run without them.
    pub positions: Vec<i64>,
    /// Lost samples in no position: frames taken while the tag was carried, or a whole stop.
    pub outside_positions: LostCounts,
    /// Times where both sensors lost a still stop's worth of samples (`min_frames` over
    /// `dwell_s`) outside every position: a stop may have vanished entirely.
    pub possible_stops: Vec<[f64; 2]>,
}

impl Losses {
    /// Positions a solve cannot use because of lost samples, counting possibly vanished stops.
    pub fn positions_lost(&self) -> usize {
        self.positions.len() + self.possible_stops.len()
    }
}

/// Lost samples per sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct LostCounts {
    pub radar: usize,
    pub lidar: usize,
}

impl LostCounts {
    fn add(&mut self, sensor: Sensor) {
        match sensor {
            Sensor::Radar => self.radar += 1,
            Sensor::Lidar => self.lidar += 1,
        }
    }

    fn of(&self, sensor: Sensor) -> usize {
        match sensor {
            Sensor::Radar => self.radar,
            Sensor::Lidar => self.lidar,
        }
    }
}

/// [`correspondences`] and what the session lost; `tags` is how many tags the radar config
/// holds (overrides are keyed by position, or stop, and tag).
pub fn pair(
    detections: &[DetectionRecord],
    overrides: &[(i64, usize, Override)],
    cfg: &PairingConfig,
    tags: usize,
) -> (Vec<Correspondence>, Losses) {
    let overrides: BTreeMap<(i64, usize), Override> =
        overrides.iter().map(|&(k, t, o)| ((k, t), o)).collect();
    let arrived: std::collections::HashSet<&str> = detections
        .iter()
        .filter(|d| !d.lost())
        .filter_map(|d| d.idempotency_key.as_deref())
        .collect();
    let mut losses = Losses::default();
    let recovered = |d: &DetectionRecord| match &d.detail {
        DetectionDetail::Lost(l) => l.idempotency_key().is_some_and(|k| arrived.contains(k)),
        _ => false,
    };
    let mut by_pos: ByPosition = BTreeMap::new();
    let mut unplaced: Vec<&DetectionRecord> = Vec::new();
    for d in detections {
        if d.lost() && recovered(d) {
            losses.recovered += 1;
            continue;
        }
        if d.lost() {
            match d.sensor {
                Sensor::Radar => losses.radar += 1,
                Sensor::Lidar => losses.lidar += 1,
            }
        }
        match d.position {
            Some(p) => {
                let e = by_pos.entry(p).or_default();
                match (d.lost(), d.sensor) {
                    (true, sensor) => e.2.add(sensor),
                    (false, Sensor::Radar) => e.0.push(d),
                    (false, Sensor::Lidar) => e.1.push(d),
                }
            }
            None => unplaced.push(d),
        }
    }
    if tags > 1 {
        let out = crate::session::several::pair(by_pos, &unplaced, cfg, tags, &mut losses);
        return apply_overrides(out, &overrides, losses);
    }
    let mut out: Vec<Correspondence> = by_pos
        .into_iter()
        .map(|(p, (r, l, lost))| Correspondence {
            position: p,
            tag: 0,
            source: PairingSource::Explicit,
            radar: aggregate(&r),
            lidar: aggregate(&l),
            lost,
            excluded: false,
            matched: None,
            unmatched: None,
            t_start_s: None,
            t_end_s: None,
            stop_id: None,
        })
        .collect();
    let next = out.last().map_or(0, |c| c.position + 1);
    out.extend(automatic(&unplaced, cfg, next, &mut losses));
    apply_overrides(out, &overrides, losses)
}

/// Positions (their samples per sensor, lost ones counted) by the uploads' `position`.
pub(crate) type ByPosition<'a> = BTreeMap<
    i64,
    (
        Vec<&'a DetectionRecord>,
        Vec<&'a DetectionRecord>,
        LostCounts,
    ),
>;

fn apply_overrides(
    mut out: Vec<Correspondence>,
    overrides: &BTreeMap<(i64, usize), Override>,
    mut losses: Losses,
) -> (Vec<Correspondence>, Losses) {
    // An automatic stop's override by its stop; one stored under its number before stops had
    // keys still applies to the number.
    let state = |c: &Correspondence| {
        overrides
            .get(&(c.override_key(), c.tag))
            .or_else(|| overrides.get(&(c.position, c.tag)))
            .copied()
    };
    out.retain(|c| state(c) != Some(Override::Dropped));
    for c in &mut out {
        c.excluded = state(c) == Some(Override::Excluded);
    }
    losses.positions = out
        .iter()
        .filter(|c| !c.excluded && c.lost_a_side())
        .map(|c| c.position)
        .collect();
    losses.positions.dedup();
    (out, losses)
}

/// One sensor's samples in time order.
pub(crate) type Stream<'d> = Vec<(f64, &'d DetectionRecord)>;

/// Every unplaced sample per sensor (radar, LiDAR) in time order, lost ones included (for runs
/// of losses), on the client's clock when every upload carries a timestamp.
pub(crate) fn streams<'d>(unplaced: &[&'d DetectionRecord]) -> (Stream<'d>, Stream<'d>) {
    let client_clock = !unplaced.is_empty() && unplaced.iter().all(|d| d.timestamp_s.is_some());
    let stream = |sensor: Sensor| {
        let mut v: Stream = unplaced
            .iter()
            .filter(|d| d.sensor == sensor)
            .map(|d| (time_of(d, client_clock), *d))
            .filter(|(t, _)| t.is_finite())
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
        v
    };
    (stream(Sensor::Radar), stream(Sensor::Lidar))
}

pub(crate) fn kept<'d>(s: &[(f64, &'d DetectionRecord)]) -> Stream<'d> {
    s.iter().filter(|(_, d)| !d.lost()).copied().collect()
}

fn automatic(
    unplaced: &[&DetectionRecord],
    cfg: &PairingConfig,
    first_position: i64,
    losses: &mut Losses,
) -> Vec<Correspondence> {
    let (all_radar, all_lidar) = streams(unplaced);
    let (radar, lidar) = (kept(&all_radar), kept(&all_lidar));
    let stable_segments = |s: &[(f64, &DetectionRecord)]| {
        let pts: Vec<(f64, [f64; 2])> = s
            .iter()
            .filter_map(|(t, d)| d.xy_m.map(|xy| (*t, xy)))
            .collect();
        segments(&pts, cfg)
            .into_iter()
            .filter(|seg| stable(seg, cfg))
            .collect::<Vec<_>>()
    };
    let (rs, ls) = (stable_segments(&radar), stable_segments(&lidar));
    let (mut r_used, mut l_used) = (vec![false; rs.len()], vec![false; ls.len()]);
    // (correspondence, the span its stop covers in either sensor)
    let mut found: Vec<(Correspondence, [f64; 2])> = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < rs.len() && j < ls.len() {
        let (r, l) = (&rs[i], &ls[j]);
        let (t0, t1) = (r.t_start_s.max(l.t_start_s), r.t_end_s.min(l.t_end_s));
        if t1 - t0 >= cfg.dwell_s {
            fn within<'d>(
                s: &[(f64, &'d DetectionRecord)],
                seg: &Segment,
                (t0, t1): (f64, f64),
                tolerance: f64,
            ) -> Vec<&'d DetectionRecord> {
                s.iter()
                    .filter(|(t, d)| {
                        // Both ends of the overlap are some sensor's frame times: keep the
                        // frame at an end despite rounding in the client's timestamps.
                        *t >= t0 - 1e-6
                            && *t <= t1 + 1e-6
                            && d.xy_m.is_none_or(|xy| {
                                (xy[0] - seg.centre_m[0]).hypot(xy[1] - seg.centre_m[1])
                                    <= tolerance
                            })
                    })
                    .map(|(_, d)| *d)
                    .collect()
            }
            let tol = cfg.still_tolerance_m;
            let (rw, lw) = (
                within(&radar, r, (t0, t1), tol),
                within(&lidar, l, (t0, t1), tol),
            );
            let (ra, la) = (aggregate(&rw), aggregate(&lw));
            if ra.as_ref().is_some_and(|a| a.found >= cfg.min_frames)
                && la.as_ref().is_some_and(|a| a.found >= cfg.min_frames)
            {
                (r_used[i], l_used[j]) = (true, true);
                let span = [r.t_start_s.min(l.t_start_s), r.t_end_s.max(l.t_end_s)];
                found.push((
                    Correspondence {
                        position: 0,
                        tag: 0,
                        source: PairingSource::Automatic,
                        radar: ra,
                        lidar: la,
                        lost: LostCounts::default(),
                        excluded: false,
                        matched: None,
                        unmatched: None,
                        t_start_s: Some(t0),
                        t_end_s: Some(t1),
                        stop_id: rw.iter().chain(&lw).map(|d| d.id).min(),
                    },
                    span,
                ));
            }
        }
        if r.t_end_s <= l.t_end_s {
            i += 1;
        } else {
            j += 1;
        }
    }
    // A still stop that one sensor saw while the other's samples there were lost: the
    // position exists, without the lost side.
    let lost_in = |s: &[(f64, &DetectionRecord)], [t0, t1]: [f64; 2]| {
        s.iter()
            .filter(|(t, d)| d.lost() && *t >= t0 - 1e-6 && *t <= t1 + 1e-6)
            .count()
    };
    for (segs, used, seen, other) in [
        (&rs, &r_used, Sensor::Radar, &all_lidar),
        (&ls, &l_used, Sensor::Lidar, &all_radar),
    ] {
        for (seg, _) in segs.iter().zip(used.iter()).filter(|(_, u)| !**u) {
            let span = [seg.t_start_s, seg.t_end_s];
            if lost_in(other, span) == 0 {
                continue;
            }
            let own = if seen == Sensor::Radar {
                &radar
            } else {
                &lidar
            };
            let members: Vec<&DetectionRecord> = own
                .iter()
                .filter(|(t, d)| {
                    *t >= span[0] - 1e-6
                        && *t <= span[1] + 1e-6
                        && d.xy_m.is_some_and(|xy| {
                            (xy[0] - seg.centre_m[0]).hypot(xy[1] - seg.centre_m[1])
                                <= cfg.still_tolerance_m
                        })
                })
                .map(|(_, d)| *d)
                .collect();
            // The other side's surviving samples there did not make a still stop: no side.
            let mine = aggregate(&members);
            let (radar_side, lidar_side) = if seen == Sensor::Radar {
                (mine, None)
            } else {
                (None, mine)
            };
            found.push((
                Correspondence {
                    position: 0,
                    tag: 0,
                    source: PairingSource::Automatic,
                    radar: radar_side,
                    lidar: lidar_side,
                    lost: LostCounts::default(),
                    excluded: false,
                    matched: None,
                    unmatched: None,
                    t_start_s: Some(span[0]),
                    t_end_s: Some(span[1]),
                    stop_id: members.iter().map(|d| d.id).min(),
                },
                span,
            ));
        }
    }
    attribute_losses(&mut found, &all_radar, &all_lidar, cfg, losses);
    found
        .into_iter()
        .enumerate()
        .map(|(k, (mut c, _))| {
            c.position = first_position + k as i64;
            c
        })
        .collect()
}

/// Sorts automatic correspondences by the start of the span their stop covers, counts each
/// lost sample in the spans it falls in, and the rest outside positions, with runs of them
/// long enough to be a vanished stop.
pub(crate) fn attribute_losses(
    found: &mut [(Correspondence, [f64; 2])],
    all_radar: &[(f64, &DetectionRecord)],
    all_lidar: &[(f64, &DetectionRecord)],
    cfg: &PairingConfig,
    losses: &mut Losses,
) {
    found.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]));
    let mut attributed = std::collections::HashSet::new();
    for (c, span) in found.iter_mut() {
        for (sensor, s) in [(Sensor::Radar, &all_radar), (Sensor::Lidar, &all_lidar)] {
            for (t, d) in s.iter() {
                if d.lost() && *t >= span[0] - 1e-6 && *t <= span[1] + 1e-6 {
                    c.lost.add(sensor);
                    attributed.insert(d.id);
                }
            }
        }
    }
    // Runs of consecutive lost samples outside every position, enough to be a stop (that
    // they last a dwell is the overlap's test below: an overlap is no longer than its runs).
    let runs = |s: &[(f64, &DetectionRecord)]| {
        let mut out: Vec<[f64; 2]> = Vec::new();
        let mut run: Vec<f64> = Vec::new();
        let mut close = |run: &mut Vec<f64>| {
            if run.len() >= cfg.min_frames {
                out.push([run[0], run[run.len() - 1]]);
            }
            run.clear();
        };
        for (t, d) in s {
            if d.lost() && !attributed.contains(&d.id) {
                run.push(*t);
            } else {
                close(&mut run);
            }
        }
        close(&mut run);
        out
    };
    for (sensor, s) in [(Sensor::Radar, &all_radar), (Sensor::Lidar, &all_lidar)] {
        for (_, d) in s.iter() {
            if d.lost() && !attributed.contains(&d.id) {
                losses.outside_positions.add(sensor);
            }
        }
    }
    let (lr, ll) = (runs(all_radar), runs(all_lidar));
    for a in &lr {
        for b in &ll {
            let (t0, t1) = (a[0].max(b[0]), a[1].min(b[1]));
            if t1 - t0 >= cfg.dwell_s {
                losses.possible_stops.push([t0, t1]);
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::lidar::LidarOutcome;
    use crate::radar::TagOutcome;
    use crate::store::model::{DetectionDetail, FrameMeta};
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    fn det(id: i64, sensor: Sensor, t: f64, xy: Option<[f64; 2]>) -> DetectionRecord {
        DetectionRecord {
            id,
            session_id: "s".into(),
            sensor,
            position: None,
            timestamp_s: Some(t),
            received_at_s: 1e9 + id as f64,
            xy_m: xy,
            detail: match (sensor, xy) {
                (Sensor::Lidar, Some([x, y])) => lidar_found(x, y, 1),
                (Sensor::Lidar, None) => DetectionDetail::Lidar(LidarOutcome::NotFound(
                    crate::lidar::fiducial::LidarNotFound::NothingInBand,
                )),
                (Sensor::Radar, _) => DetectionDetail::Radar(TagOutcome::NotFound(
                    crate::radar::tag::NotFound::MusicFailed {
                        detail: "not a real frame".into(),
                    },
                )),
            },
            frame: FrameMeta::default(),
            idempotency_key: None,
        }
    }

    /// A tag found at (x, y) on a 500 kHz modulation, as the radar detector reports one.
    pub(crate) fn tag_found(xy: [f64; 2]) -> crate::radar::TagOutcome {
        serde_json::from_value(tag_found_json(xy)).unwrap()
    }

    fn tag_found_json(xy: [f64; 2]) -> serde_json::Value {
        serde_json::json!({
            "status": "found", "range_m": xy[0].hypot(xy[1]), "azimuth_rad": xy[1].atan2(xy[0]),
            "x_m": xy[0], "y_m": xy[1], "doppler_hz": 0.0, "modulation_hz": 5e5,
            "upper_hz": 0.0, "lower_hz": null, "snr_db": 30.0, "peak_to_clutter_db": 0.0,
            "upper_cell": {"range_bin": 0, "doppler_bin": 0, "beat_hz": 0.0, "doppler_hz": 0.0, "power_db": 0.0},
            "lower_cell": null, "quality": {"verdict": "good", "notes": []}
        })
    }

    /// A LiDAR detection of the board at (x, y) made on `scans` merged scans.
    fn lidar_found(x_m: f64, y_m: f64, scans: usize) -> DetectionDetail {
        DetectionDetail::Lidar(LidarOutcome::Found(board_at(x_m, y_m, scans)))
    }

    /// A board found at (x, y) on `scans` merged scans, as the LiDAR detector reports one.
    pub(crate) fn board_at(x_m: f64, y_m: f64, scans: usize) -> crate::lidar::LidarDetection {
        crate::lidar::LidarDetection {
            x_m,
            y_m,
            z_m: 0.0,
            z_determined: true,
            height_above_floor_m: 1.0,
            points: 40 * scans,
            points_per_scan: 40.0,
            scans,
            rings: 3,
            cluster_points: 60,
            spread_m: [0.01, 0.05],
            extent_m: 0.2,
            curvature_per_m: None,
            candidates: 1,
            verdict: crate::lidar::fiducial::LidarVerdict::Good,
            floor: crate::lidar::bev::Plane {
                normal: [0.0, 0.0, 1.0],
                d: 1.5,
            },
        }
    }

    /// A walk over `places`: `still_s` at each, `move_s` carrying the tag to the next, radar at
    /// 20 Hz with 3 mm noise, LiDAR at 10 Hz with 1 cm noise, 5 % missed frames, 2 % strays.
    fn walk(places: &[[f64; 2]], still_s: f64, move_s: f64, seed: u64) -> Vec<DetectionRecord> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut out = Vec::new();
        let leg = still_s + move_s;
        let end = leg * places.len() as f64;
        let truth = |t: f64| {
            let k = ((t / leg) as usize).min(places.len() - 1);
            let u = t - k as f64 * leg;
            if u <= still_s || k + 1 == places.len() {
                places[k]
            } else {
                let a = (u - still_s) / move_s;
                let (p, q) = (places[k], places[k + 1]);
                [p[0] + a * (q[0] - p[0]), p[1] + a * (q[1] - p[1])]
            }
        };
        for (sensor, rate, sigma) in [(Sensor::Radar, 20.0, 0.003), (Sensor::Lidar, 10.0, 0.01)] {
            let noise = Normal::new(0.0, sigma).unwrap();
            let n = (end * rate) as usize;
            for i in 0..n {
                let t = i as f64 / rate + rng.random::<f64>() * 0.01;
                let p = truth(t);
                let xy = if rng.random::<f64>() < 0.05 {
                    None
                } else if rng.random::<f64>() < 0.02 {
                    Some([p[0] + 1.5, p[1] - 2.0])
                } else {
                    Some([p[0] + noise.sample(&mut rng), p[1] + noise.sample(&mut rng)])
                };
                out.push(det(out.len() as i64, sensor, t, xy));
            }
        }
        out.sort_by(|a, b| a.timestamp_s.unwrap().total_cmp(&b.timestamp_s.unwrap()));
        for (i, d) in out.iter_mut().enumerate() {
            d.id = i as i64;
            d.received_at_s = 1e9 + d.timestamp_s.unwrap();
        }
        out
    }

    fn grid() -> Vec<[f64; 2]> {
        let mut v = Vec::new();
        for r in [3.0, 6.0, 9.0] {
            for az in [-0.4f64, 0.0, 0.4] {
                v.push([r * az.cos(), r * az.sin()]);
            }
        }
        v
    }

    /// A stop's run cut by a brief excursion (someone stepping past: `break_frames` detections
    /// 1.4 tolerances off) restarts there; once the place's own detections pull the new run's
    /// centre back, the two are one segment.
    #[test]
    fn runs_cut_by_a_brief_excursion_around_one_place_are_one_segment() {
        let cfg = PairingConfig::default();
        let tol = cfg.still_tolerance_m;
        let xs: Vec<f64> = std::iter::repeat_n(0.0, 10)
            .chain(std::iter::repeat_n(1.4 * tol, cfg.break_frames))
            .chain(std::iter::repeat_n(0.5 * tol, 20))
            .collect();
        let pts: Vec<(f64, [f64; 2])> = xs
            .iter()
            .enumerate()
            .map(|(k, x)| (0.1 * k as f64, [5.0 + x, 1.0]))
            .collect();
        let s = segments(&pts, &cfg);
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!(s[0].members, pts.len());
        assert_eq!((s[0].t_start_s, s[0].t_end_s), (0.0, pts[pts.len() - 1].0));
    }

    /// Both sides of `c` at the walk's place `p`. Medians of ≥ 20 radar (σ 3 mm) and ≥ 10
    /// LiDAR (σ 1 cm) detections: a few millimetres; 1.2 cm leaves room for the ≈1.25σ/√n
    /// median inefficiency at 5σ.
    fn assert_at_place(c: &Correspondence, p: [f64; 2], what: &str) {
        let (r, l) = c.usable().expect("both sides");
        assert!((r[0] - p[0]).hypot(r[1] - p[1]) < 0.004, "{what}: radar");
        assert!((l[0] - p[0]).hypot(l[1] - p[1]) < 0.012, "{what}: lidar");
    }

    #[test]
    fn a_walk_over_nine_places_gives_nine_positions_at_the_places() {
        let places = grid();
        for seed in 0..5 {
            let d = walk(&places, 3.0, 2.0, seed);
            let c = correspondences(&d, &[], &PairingConfig::default(), 1);
            assert_eq!(c.len(), 9, "seed {seed}: {c:#?}");
            for (k, (c, p)) in c.iter().zip(&places).enumerate() {
                assert_eq!(c.position, k as i64);
                assert_eq!(c.source, PairingSource::Automatic);
                assert_at_place(c, *p, &format!("seed {seed} position {k}"));
                let (t0, t1) = (c.t_start_s.unwrap(), c.t_end_s.unwrap());
                // Within the stop (the walk ends at the last place, still to the end).
                let leg_start = k as f64 * 5.0;
                let still = if k == 8 { 5.0 } else { 3.0 };
                assert!(
                    t0 >= leg_start - 0.1 && t1 <= leg_start + still + 0.1,
                    "{t0}..{t1}"
                );
            }
        }
    }

    /// `d` turned into a sample lost before detection under `key`.
    fn lose(mut d: DetectionRecord, key: Option<&str>) -> DetectionRecord {
        d.xy_m = None;
        d.detail =
            DetectionDetail::Lost(crate::store::model::Lost::queue_full(key.map(String::from)));
        d.idempotency_key = key.map(|k| format!("lost:{k}"));
        d
    }

    /// The uploads with those that `lost` picks lost in the queue.
    fn lost_where(
        d: Vec<DetectionRecord>,
        lost: impl Fn(&DetectionRecord) -> bool,
    ) -> Vec<DetectionRecord> {
        d.into_iter()
            .map(|d| if lost(&d) { lose(d, None) } else { d })
            .collect()
    }

    #[test]
    fn a_stop_whose_scans_were_all_lost_is_a_position_without_its_lidar() {
        let places = grid();
        let walked = walk(&places, 3.0, 2.0, 11);
        // Every LiDAR scan of the third stop (10–13 s) lost in the queue, each with its key.
        let lost_here = |d: &DetectionRecord| {
            d.sensor == Sensor::Lidar && (10.0..=13.01).contains(&d.timestamp_s.unwrap())
        };
        let d: Vec<DetectionRecord> = walked
            .iter()
            .cloned()
            .map(|d| {
                if lost_here(&d) {
                    let key = format!("scan-{}", d.id);
                    lose(d, Some(&key))
                } else {
                    d
                }
            })
            .collect();
        let n_lost = d.iter().filter(|d| d.lost()).count();
        assert!(n_lost >= 30, "{n_lost}");
        let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 9, "{c:#?}");
        assert!(c[2].radar.is_some() && c[2].lidar.is_none(), "{:?}", c[2]);
        // The radar side is the stop's own frames: all of them, from its first, and no other.
        let r = c[2].radar.as_ref().unwrap();
        let still_there = d
            .iter()
            .filter(|d| {
                d.sensor == Sensor::Radar
                    && d.xy_m.is_some_and(|xy| {
                        (xy[0] - places[2][0]).hypot(xy[1] - places[2][1]) <= 0.05
                    })
            })
            .count();
        assert_eq!(r.found, still_there);
        assert!(
            (r.x_m - places[2][0]).hypot(r.y_m - places[2][1]) < 0.004,
            "{r:?}"
        );
        assert_eq!(
            c[2].lost,
            LostCounts {
                radar: 0,
                lidar: n_lost
            }
        );
        assert!(c[2].lost_a_side() && c[2].usable().is_none());
        // A side missing where nothing of its sensor was lost is not a lost side.
        let mut only_lidar = c[0].clone();
        only_lidar.radar = None;
        assert!(!only_lidar.lost_a_side());
        only_lidar.lost.radar = 1;
        assert!(only_lidar.lost_a_side());
        let mut only_radar = c[0].clone();
        only_radar.lidar = None;
        assert!(!only_radar.lost_a_side());
        only_radar.lost.lidar = 1;
        assert!(only_radar.lost_a_side());
        assert!(
            c.iter()
                .enumerate()
                .all(|(k, c)| k == 2 || c.usable().is_some())
        );
        assert_eq!(losses.positions, vec![2]);
        assert_eq!(
            (losses.lidar, losses.radar, losses.recovered),
            (n_lost, 0, 0)
        );
        assert_eq!(losses.outside_positions, LostCounts::default());
        assert_eq!(losses.positions_lost(), 1);
        let stop = c[2].override_key();
        // The same scans arriving later under their keys make the loss good.
        let mut again = d.clone();
        again.extend(
            walked
                .iter()
                .filter(|d| lost_here(d))
                .cloned()
                .map(|mut d| {
                    d.idempotency_key = Some(format!("scan-{}", d.id));
                    d.id += 100_000;
                    d
                }),
        );
        let (c, losses) = pair(&again, &[], &PairingConfig::default(), 1);
        assert!(c.iter().all(|c| c.usable().is_some()), "{c:#?}");
        assert_eq!((losses.lidar, losses.recovered), (0, n_lost));
        assert_eq!(losses.positions_lost(), 0);
        // An exclusion is the operator's choice: an excluded position costs nothing.
        let (_, losses) = pair(
            &d,
            &[(stop, 0, Override::Excluded)],
            &PairingConfig::default(),
            1,
        );
        assert!(losses.positions.is_empty(), "{losses:?}");
    }

    #[test]
    fn a_pause_shorter_than_a_dwell_is_no_position_even_where_the_lidar_lost_its_scans() {
        // The tag held at 2 m from 0 to 3 s, carried to 4 m with a 0.5 s pause half-way
        // (at 3 m, 3.0–3.5 s), then held at 4 m from 4.5 s: the LiDAR's scans of the pause lost.
        let (a, m, b) = ([2.0, 0.0], [3.0, 0.0], [4.0, 0.0]);
        let d = lost_where(walk(&[a, a, m, b, b], 0.5, 1.0, 17), |d| {
            d.sensor == Sensor::Lidar && (2.95..3.55).contains(&d.timestamp_s.unwrap())
        });
        let paused = d
            .iter()
            .filter(|d| {
                d.sensor == Sensor::Radar
                    && d.xy_m
                        .is_some_and(|xy| (xy[0] - m[0]).hypot(xy[1] - m[1]) < 0.02)
            })
            .count();
        assert!(paused >= 8, "the radar saw the pause {paused} times");
        let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
        let at: Vec<[f64; 2]> = c.iter().map(|c| c.usable().unwrap().0).collect();
        assert_eq!(c.len(), 2, "{c:#?}");
        assert!(
            (at[0][0] - a[0]).abs() < 0.01 && (at[1][0] - b[0]).abs() < 0.01,
            "{at:?}"
        );
        assert_eq!(losses.positions_lost(), 0, "{losses:?}");
    }

    #[test]
    fn a_stop_s_sides_count_every_frame_of_the_shared_span_both_ends_included() {
        // Radar frames every 0.05 s from 0 to 2 s, LiDAR scans every 0.1 s from 0.3 to 2.3 s,
        // timestamps as each client computes them (k·period, off by an ulp from each other):
        // the shared span 0.3–2.0 s holds radar frames 6..=40 and LiDAR scans 3..=20.
        let mut d: Vec<DetectionRecord> = (0..=40)
            .map(|k| det(k, Sensor::Radar, k as f64 * 0.05, Some([3.0, 0.5])))
            .collect();
        d.extend((3..=23).map(|k| det(100 + k, Sensor::Lidar, k as f64 * 0.1, Some([3.1, 0.4]))));
        let c = correspondences(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 1, "{c:#?}");
        let (r, l) = (c[0].radar.as_ref().unwrap(), c[0].lidar.as_ref().unwrap());
        assert_eq!((r.found, l.found), (35, 18));
    }

    #[test]
    fn a_stop_whose_lidar_scans_were_lost_keeps_every_radar_frame_from_its_first() {
        // The tag set down at 3 m before the radar started (20 Hz, 0–2 s); every LiDAR scan
        // of those 2 s lost in the queue.
        let mut d: Vec<DetectionRecord> = (0..=40)
            .map(|k| det(k, Sensor::Radar, k as f64 * 0.05, Some([3.0, 0.5])))
            .collect();
        d.extend((0..=20).map(|k| lose(det(100 + k, Sensor::Lidar, k as f64 * 0.1, None), None)));
        let c = correspondences(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 1, "{c:#?}");
        assert!(c[0].lidar.is_none());
        assert_eq!(c[0].radar.as_ref().map(|r| r.found), Some(41));
    }

    #[test]
    fn a_lidar_whose_one_scan_in_a_stop_was_lost_at_its_edge_leaves_a_position_without_it() {
        // Radar and LiDAR triggered by one clock (20 Hz and 10 Hz, timestamps k·period as
        // each client computes them); the tag held at 3 m while the radar ran, 0–2 s. The
        // LiDAR's scans around the stop lost in the queue, and it published nothing else:
        // either its last scan came at the radar's first frame (then its driver died), or its
        // first at the radar's last (it came up late). Either way that one scan lies in the
        // stop, so the stop is a position that lost its LiDAR.
        let radar = || (0..=40).map(|k| det(k, Sensor::Radar, k as f64 * 0.05, Some([3.0, 0.5])));
        for (what, scans) in [("died", -10..=0), ("came up late", 20..=30)] {
            let mut d: Vec<DetectionRecord> = radar().collect();
            d.extend(scans.map(|k| lose(det(100 + k, Sensor::Lidar, k as f64 * 0.1, None), None)));
            let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
            assert_eq!(c.len(), 1, "LiDAR {what}: {c:#?}");
            assert!(c[0].lidar.is_none() && c[0].radar.is_some(), "LiDAR {what}");
            assert_eq!(c[0].lost, LostCounts { radar: 0, lidar: 1 }, "LiDAR {what}");
            assert_eq!(losses.outside_positions.lidar, 10, "LiDAR {what}");
        }
    }

    #[test]
    fn a_stop_lost_on_both_sensors_is_a_possible_stop() {
        let places = grid();
        let d = lost_where(walk(&places, 3.0, 2.0, 12), |d| {
            (20.0..=23.01).contains(&d.timestamp_s.unwrap())
        });
        let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 8, "the fifth stop vanished: {c:#?}");
        assert!(losses.positions.is_empty());
        assert_eq!(losses.possible_stops.len(), 1, "{losses:?}");
        let [t0, t1] = losses.possible_stops[0];
        assert!(t0 >= 19.9 && t1 <= 23.1 && t1 - t0 >= 2.5, "{t0}..{t1}");
        assert_eq!(losses.positions_lost(), 1);
        assert!(losses.outside_positions.radar >= 55 && losses.outside_positions.lidar >= 28);
    }

    /// A Wi-Fi dropout while the tag is carried from the fifth stop to the sixth: the radar's
    /// frames lost over 23.2–23.9 s, the LiDAR's scans over 23.6–24.8 s. Both sensors were
    /// blind together for 0.3 s, under a dwell: no stop can have hidden there.
    #[test]
    fn a_dropout_shared_for_less_than_a_dwell_is_no_possible_stop() {
        let places = grid();
        let d = lost_where(walk(&places, 3.0, 2.0, 14), |d| {
            let t = d.timestamp_s.unwrap();
            match d.sensor {
                Sensor::Radar => (23.2..23.9).contains(&t),
                Sensor::Lidar => (23.6..24.8).contains(&t),
            }
        });
        let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 9, "{c:#?}");
        // 14 radar frames and 12 LiDAR scans, each run longer than pairing.min_frames.
        assert_eq!(
            (
                losses.outside_positions.radar,
                losses.outside_positions.lidar
            ),
            (14, 12)
        );
        assert!(losses.possible_stops.is_empty(), "{losses:?}");
        assert_eq!(losses.positions_lost(), 0);
    }

    #[test]
    fn a_few_frames_lost_in_transit_or_at_a_stop_cost_no_position() {
        let places = grid();
        // Every tenth sample lost, wherever it fell.
        let d = lost_where(walk(&places, 3.0, 2.0, 13), |d| d.id % 10 == 0);
        let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 9);
        assert!(c.iter().all(|c| c.usable().is_some()));
        assert_eq!(losses.positions_lost(), 0, "{losses:?}");
        let at_stops: usize = c.iter().map(|c| c.lost.radar + c.lost.lidar).sum();
        assert!(
            at_stops > 0 && losses.outside_positions.radar + losses.outside_positions.lidar > 0
        );
        assert_eq!(
            at_stops + losses.outside_positions.radar + losses.outside_positions.lidar,
            losses.radar + losses.lidar,
            "each loss counted once: {losses:?}"
        );
    }

    #[test]
    fn an_explicit_position_that_lost_a_sensor_says_so() {
        let mut d = Vec::new();
        for i in 0..3 {
            let mut r = det(i, Sensor::Radar, i as f64, Some([4.0, 1.0]));
            r.position = Some(0);
            let mut l = lose(det(10 + i, Sensor::Lidar, i as f64, None), None);
            l.position = Some(0);
            d.extend([r, l]);
        }
        let (c, losses) = pair(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].lost, LostCounts { radar: 0, lidar: 3 });
        assert!(c[0].lidar.is_none() && c[0].radar.as_ref().unwrap().frames == 3);
        assert_eq!(losses.positions, vec![0]);
    }

    #[test]
    fn a_short_stop_is_not_a_position() {
        let places = grid();
        let d = walk(&places, 0.6, 2.0, 7);
        let c = correspondences(&d, &[], &PairingConfig::default(), 1);
        // Only the last place, where the walk ends still for 2.6 s, lasts the dwell.
        assert_eq!(c.len(), 1, "{c:#?}");
        let (r, _) = c[0].usable().unwrap();
        assert!((r[0] - places[8][0]).hypot(r[1] - places[8][1]) < 0.004);
    }

    /// Each sensor still for 3 s at each of three places, 2 s walks between, the last stop
    /// lasting to the end; the LiDAR's clock runs `offset` behind. At 2.5 s each stop's two
    /// sensors share 0.5 s, less than a dwell (1 s), and the LiDAR's stop at one place shares
    /// 0.5 s with the radar's at the next: only the last stop (2.5 s shared) is a position. At
    /// 1.5 s every stop shares 1.5 s and no two places overlap: three positions.
    #[test]
    fn a_position_needs_both_sensors_still_together_for_a_dwell() {
        let places = grid();
        for (offset, want) in [(2.5, vec![2]), (1.5, vec![0, 1, 2])] {
            let mut d = walk(&places[..3], 3.0, 2.0, 21);
            for r in d.iter_mut().filter(|r| r.sensor == Sensor::Lidar) {
                r.timestamp_s = r.timestamp_s.map(|t| t + offset);
            }
            let c = correspondences(&d, &[], &PairingConfig::default(), 1);
            assert_eq!(c.len(), want.len(), "offset {offset} s: {c:#?}");
            for (c, &k) in c.iter().zip(&want) {
                assert_at_place(c, places[k], &format!("offset {offset} s"));
            }
        }
    }

    /// One sensor sees the stop only at its ends (three detections at each, none between:
    /// the board or tag hidden meanwhile), the other only between 0.5 and 2.5 s (its frames of
    /// the ends lost): both are still for over a dwell at the same place, but within their
    /// shared span one of them has found nothing. No position, whichever sensor it is.
    #[test]
    fn a_position_needs_enough_of_each_sensor_within_the_shared_span() {
        for (ends, middle) in [
            (Sensor::Lidar, Sensor::Radar),
            (Sensor::Radar, Sensor::Lidar),
        ] {
            let mut d = Vec::new();
            for i in 0..=30 {
                let t = i as f64 * 0.1;
                let seen = !(3..=27).contains(&i);
                d.push(det(i, ends, t, seen.then_some([5.0, 0.0])));
            }
            for i in 5..=25 {
                d.push(det(100 + i, middle, i as f64 * 0.1, Some([5.0, 0.0])));
            }
            let c = correspondences(&d, &[], &PairingConfig::default(), 1);
            assert!(c.is_empty(), "{ends:?} at the ends: {c:#?}");
        }
    }

    #[test]
    fn a_position_needs_both_sensors_still_at_once() {
        // The radar sees the tag still at one place while the LiDAR is down; then only the
        // LiDAR reports.
        let mut d = Vec::new();
        for i in 0..40 {
            d.push(det(i, Sensor::Radar, i as f64 * 0.05, Some([5.0, 0.0])));
        }
        for i in 0..40 {
            d.push(det(
                100 + i,
                Sensor::Lidar,
                3.0 + i as f64 * 0.1,
                Some([5.0, 0.0]),
            ));
        }
        assert!(correspondences(&d, &[], &PairingConfig::default(), 1).is_empty());
    }

    #[test]
    fn explicit_positions_come_first_and_automatic_ones_follow() {
        let mut d = walk(&grid()[..2], 3.0, 2.0, 3);
        for (i, sensor) in [Sensor::Radar, Sensor::Lidar].into_iter().enumerate() {
            let mut e = det(10_000 + i as i64, sensor, 0.0, Some([4.0, 1.0]));
            e.position = Some(7);
            d.push(e);
        }
        let c = correspondences(
            &d,
            &[(8, 0, Override::Excluded), (9, 0, Override::Dropped)],
            &PairingConfig::default(),
            1,
        );
        let pos: Vec<(i64, PairingSource, bool)> = c
            .iter()
            .map(|c| (c.position, c.source, c.excluded))
            .collect();
        assert_eq!(
            pos,
            vec![
                (7, PairingSource::Explicit, false),
                (8, PairingSource::Automatic, true)
            ]
        );
    }

    /// An exclusion made for an automatic stop stays with that stop when an explicit position
    /// appears and the automatic ones are renumbered after it.
    #[test]
    fn an_exclusion_follows_its_stop_when_positions_are_renumbered() {
        let places = grid();
        let mut d = walk(&places[..3], 3.0, 2.0, 5);
        let before = correspondences(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(before.len(), 3, "{before:?}");
        let second = &before[1];
        let overrides = [(second.override_key(), 0, Override::Excluded)];
        for (i, sensor) in [Sensor::Radar, Sensor::Lidar].into_iter().enumerate() {
            let mut e = det(20_000 + i as i64, sensor, 0.0, Some([4.0, 1.0]));
            e.position = Some(5);
            d.push(e);
        }
        let after = correspondences(&d, &overrides, &PairingConfig::default(), 1);
        let auto: Vec<&Correspondence> = after
            .iter()
            .filter(|c| c.source == PairingSource::Automatic)
            .collect();
        assert_eq!(auto.len(), 3);
        assert_ne!(auto[1].position, second.position, "not renumbered: no test");
        assert_eq!(auto[1].t_start_s, second.t_start_s);
        let excluded: Vec<bool> = auto.iter().map(|c| c.excluded).collect();
        assert_eq!(excluded, [false, true, false], "{after:?}");
        // The number it had now names another stop, which the exclusion does not follow.
        assert!(
            after
                .iter()
                .filter(|c| c.position == second.position)
                .all(|c| !c.excluded)
        );
    }

    #[test]
    fn an_explicit_position_s_exclusion_stays_with_it_whatever_its_number() {
        // A station numbers its spare position −k; an automatic stop's first detection may
        // have id k: the exclusion of one must not reach the other.
        let mut d = walk(&grid()[..3], 3.0, 2.0, 5);
        let auto = correspondences(&d, &[], &PairingConfig::default(), 1);
        let id = auto[1].stop_id.expect("an automatic stop");
        assert!(id > 0, "a stop after the first detection");
        for (i, sensor) in [Sensor::Radar, Sensor::Lidar].into_iter().enumerate() {
            let mut e = det(20_000 + i as i64, sensor, 0.0, Some([4.0, 1.0]));
            e.position = Some(-id);
            d.push(e);
        }
        let out = correspondences(
            &d,
            &[(-id, 0, Override::Excluded)],
            &PairingConfig::default(),
            1,
        );
        let excluded: Vec<(PairingSource, bool)> =
            out.iter().map(|c| (c.source, c.excluded)).collect();
        use PairingSource::{Automatic, Explicit};
        assert_eq!(
            excluded,
            [
                (Explicit, true),
                (Automatic, false),
                (Automatic, false),
                (Automatic, false)
            ],
            "{out:?}"
        );
    }

    #[test]
    fn a_side_stored_before_scans_were_merged_reads_as_one_scan_a_detection() {
        let stored =
            r#"{"x_m": 4.0, "y_m": 1.0, "found": 9, "frames": 10, "spread_m": [0.002, 0.003]}"#;
        let side: SideAggregate = serde_json::from_str(stored).unwrap();
        assert_eq!((side.scans, side.array_response), (1, None));
    }

    #[test]
    fn an_automatic_stop_s_stored_exclusion_is_found_under_its_key() {
        // Overrides persist: a key stored by an earlier release, −2⁶² − (the stop's first
        // detection id), must still name the stop.
        let d = walk(&grid()[..3], 3.0, 2.0, 5);
        let before = correspondences(&d, &[], &PairingConfig::default(), 1);
        let id = before[1].stop_id.expect("an automatic stop");
        let stored = [(-4_611_686_018_427_387_904 - id, 0, Override::Excluded)];
        let after = correspondences(&d, &stored, &PairingConfig::default(), 1);
        let excluded: Vec<bool> = after.iter().map(|c| c.excluded).collect();
        assert_eq!(excluded, [false, true, false]);
    }

    #[test]
    fn a_position_s_array_response_weighs_its_radar_frames_by_their_noise() {
        // Four frames of a tag at 4 m: two at high SNR (σ 0.02), two at half of it (σ 0.04),
        // each with receiver 1 at another phase; the position keeps the inverse-variance mean.
        let frame = |id: i64, h1: [f64; 2], sigma: f64| {
            let mut d = det(id, Sensor::Radar, 0.1 * id as f64, Some([4.0, 0.0]));
            d.position = Some(0);
            let mut json = tag_found_json([4.0, 0.0]);
            json["array_response"] = serde_json::json!({
                "re": [1.0, h1[0]], "im": [0.0, h1[1]], "sigma": sigma, "spacing_wavelengths": 0.5
            });
            d.detail = DetectionDetail::Radar(serde_json::from_value(json).unwrap());
            d
        };
        let mut d = vec![
            frame(0, [0.6, 0.8], 0.02),
            frame(1, [0.6, 0.8], 0.02),
            frame(2, [0.0, 1.0], 0.04),
            frame(3, [0.0, 1.0], 0.04),
        ];
        for id in 4..7 {
            let mut l = det(id, Sensor::Lidar, 0.1 * id as f64, Some([4.1, 0.0]));
            l.position = Some(0);
            d.push(l);
        }
        let c = correspondences(&d, &[], &PairingConfig::default(), 1);
        let h = c[0]
            .radar
            .as_ref()
            .unwrap()
            .array_response
            .as_ref()
            .expect("a response");
        // Weights 1/σ²: 2500 twice and 625 twice, so 0.8 and 0.2; σ of the mean 1/√6250.
        let want = [1.0, 0.8 * 0.6, 0.0, 0.8 * 0.8 + 0.2];
        let got = [h.re[0], h.re[1], h.im[0], h.im[1]];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
        assert!(
            (h.sigma - 6250f64.sqrt().recip()).abs() < 1e-12,
            "{}",
            h.sigma
        );
    }

    #[test]
    fn timestamps_on_one_stream_only_fall_back_to_receive_time() {
        let mut d = walk(&grid()[..1], 3.0, 0.0, 1);
        for x in d.iter_mut().filter(|x| x.sensor == Sensor::Lidar) {
            x.timestamp_s = None;
        }
        let c = correspondences(&d, &[], &PairingConfig::default(), 1);
        assert_eq!(c.len(), 1);
        assert!(c[0].t_start_s.unwrap() > 1e9);
    }

    #[test]
    fn a_position_is_taken_from_its_detections_on_the_most_scans() {
        // A dwell detected scan by scan: the first two, on one and two scans, picked a
        // look-alike 1.5 m off; the three on three to five scans found the board.
        let mut d = Vec::new();
        for k in 0..5 {
            let mut r = det(k, Sensor::Lidar, k as f64, None);
            r.position = Some(0);
            r.xy_m = Some(if k < 2 {
                [6.5, 1.0]
            } else {
                [5.0, 1.0 + 1e-3 * k as f64]
            });
            let [x, y] = r.xy_m.unwrap();
            r.detail = lidar_found(x, y, k as usize + 1);
            d.push(r);
        }
        let mut r = det(9, Sensor::Radar, 0.0, Some([4.0, 0.0]));
        r.position = Some(0);
        d.push(r);
        let c = correspondences(&d, &[], &PairingConfig::default(), 1);
        let l = c[0].lidar.as_ref().unwrap();
        assert_eq!((l.x_m, l.scans, l.found, l.frames), (5.0, 5, 5, 5));
        assert!((l.y_m - 1.004).abs() < 1e-12, "{}", l.y_m);
        assert_eq!(l.spread_m, [0.0, 0.0]);
        assert_eq!(c[0].radar.as_ref().unwrap().scans, 1);
        // Without merging every detection has one scan: the median over all of them.
        for r in d.iter_mut().filter(|r| r.sensor == Sensor::Lidar) {
            let [x, y] = r.xy_m.unwrap();
            r.detail = lidar_found(x, y, 1);
        }
        let l = correspondences(&d, &[], &PairingConfig::default(), 1)[0]
            .lidar
            .clone()
            .unwrap();
        assert_eq!((l.x_m, l.scans), (5.0, 1));
        assert!(l.spread_m[0] > 0.5);
    }

    /// A position's side: median and population standard deviation of the sightings on the
    /// most scans; the others count as found but do not move it.
    #[test]
    fn an_aggregate_is_the_median_and_spread_of_the_sightings_on_the_most_scans() {
        let at = |x: f64, y: f64, scans: usize| crate::store::model::Sighting {
            tag: None,
            xy_m: [x, y],
            scans,
            array_response: None,
        };
        let found = [
            at(1.0, 0.0, 2),
            at(2.0, 0.5, 2),
            at(100.0, 9.0, 1),
            at(3.0, 0.0, 2),
            at(4.0, 0.5, 2),
        ];
        let a = aggregate_sightings(7, &found).unwrap();
        assert_eq!((a.x_m, a.y_m), (2.5, 0.25));
        assert_eq!((a.found, a.frames, a.scans), (5, 7, 2));
        // x: 1..4 about 2.5, variance 1.25; y: ±0.25 about 0.25.
        assert!(
            (a.spread_m[0] - 1.25f64.sqrt()).abs() < 1e-12,
            "{:?}",
            a.spread_m
        );
        assert!((a.spread_m[1] - 0.25).abs() < 1e-12, "{:?}", a.spread_m);
        assert!(a.array_response.is_none());
        assert!(aggregate_sightings(3, &[]).is_none());
    }

    /// A solve takes a position's two sides unless the operator excluded it; one side alone
    /// is nothing to solve with.
    #[test]
    fn only_a_two_sided_position_not_excluded_is_usable() {
        let side = |x_m: f64, y_m: f64| SideAggregate {
            x_m,
            y_m,
            found: 3,
            frames: 3,
            spread_m: [0.001, 0.001],
            scans: 1,
            array_response: None,
        };
        let c = Correspondence {
            position: 0,
            tag: 0,
            source: PairingSource::Explicit,
            radar: Some(side(2.0, 0.5)),
            lidar: Some(side(2.1, 0.4)),
            lost: LostCounts::default(),
            excluded: false,
            matched: None,
            unmatched: None,
            t_start_s: None,
            t_end_s: None,
            stop_id: None,
        };
        assert_eq!(c.usable(), Some(([2.0, 0.5], [2.1, 0.4])));
        let excluded = Correspondence {
            excluded: true,
            ..c.clone()
        };
        assert_eq!(excluded.usable(), None);
        let radar_only = Correspondence {
            lidar: None,
            ..c.clone()
        };
        assert_eq!(radar_only.usable(), None);
        let lidar_only = Correspondence { radar: None, ..c };
        assert_eq!(lidar_only.usable(), None);
    }
}
