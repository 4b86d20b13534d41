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

use crate::radar::TagOutcome;
use crate::radar::array::ArrayResponse;
use crate::store::model::{DetectionDetail, DetectionRecord, Override, PairingConfig, Sensor};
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
    pub source: PairingSource,
    pub radar: Option<SideAggregate>,
    pub lidar: Option<SideAggregate>,
    /// Left out of solves (kept for the record).
    pub excluded: bool,
    /// The time span the aggregates cover (s; automatic positions only).
    pub t_start_s: Option<f64>,
    pub t_end_s: Option<f64>,
    /// An automatic position's identity, its first detection's id: positions are renumbered
    /// when an earlier stop or an explicit position appears, and an exclusion must stay with
    /// the stop it was made for, not with its number.
    #[serde(skip)]
    pub stop_id: Option<i64>,
}

/// Where automatic positions' overrides are kept, far below any position a client sends.
const STOP_KEYS: i64 = -(1 << 62);

impl Correspondence {
    /// The key its override is stored under: an explicit position's number, an automatic
    /// one's stop.
    pub fn override_key(&self) -> i64 {
        self.stop_id.map_or(self.position, |id| STOP_KEYS - id)
    }

    /// Both sides found and not excluded: usable by a solve.
    pub fn usable(&self) -> Option<([f64; 2], [f64; 2])> {
        match (&self.radar, &self.lidar) {
            (Some(r), Some(l)) if !self.excluded => Some(([r.x_m, r.y_m], [l.x_m, l.y_m])),
            _ => None,
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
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
    let scans = |r: &DetectionRecord| r.detail.scans();
    let found: Vec<&DetectionRecord> = records
        .iter()
        .copied()
        .filter(|r| r.xy_m.is_some())
        .collect();
    let most = found.iter().map(|r| scans(r)).max()?;
    let pts: Vec<[f64; 2]> = found
        .iter()
        .filter(|r| scans(r) == most)
        .filter_map(|r| r.xy_m)
        .collect();
    let responses: Vec<&ArrayResponse> = found
        .iter()
        .filter(|r| scans(r) == most)
        .filter_map(|r| match &r.detail {
            DetectionDetail::Radar(TagOutcome::Found(d)) => d.array_response.as_deref(),
            _ => None,
        })
        .collect();
    let n = pts.len() as f64;
    let std = |k: usize| {
        let m = pts.iter().map(|p| p[k]).sum::<f64>() / n;
        (pts.iter().map(|p| (p[k] - m).powi(2)).sum::<f64>() / n).sqrt()
    };
    Some(SideAggregate {
        x_m: median(pts.iter().map(|p| p[0]).collect()),
        y_m: median(pts.iter().map(|p| p[1]).collect()),
        found: found.len(),
        frames: records.len(),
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

fn stable(s: &Segment, cfg: &PairingConfig) -> bool {
    s.members >= cfg.min_frames && s.t_end_s - s.t_start_s >= cfg.dwell_s
}

fn time_of(d: &DetectionRecord, client_clock: bool) -> f64 {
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
    overrides: &[(i64, Override)],
    cfg: &PairingConfig,
) -> Vec<Correspondence> {
    let overrides: BTreeMap<i64, Override> = overrides.iter().copied().collect();
    type Sides<'a> = (Vec<&'a DetectionRecord>, Vec<&'a DetectionRecord>);
    let mut by_pos: BTreeMap<i64, Sides> = BTreeMap::new();
    let mut unplaced: Vec<&DetectionRecord> = Vec::new();
    for d in detections {
        match d.position {
            Some(p) => {
                let e = by_pos.entry(p).or_default();
                match d.sensor {
                    Sensor::Radar => e.0.push(d),
                    Sensor::Lidar => e.1.push(d),
                }
            }
            None => unplaced.push(d),
        }
    }
    let mut out: Vec<Correspondence> = by_pos
        .into_iter()
        .map(|(p, (r, l))| Correspondence {
            position: p,
            source: PairingSource::Explicit,
            radar: aggregate(&r),
            lidar: aggregate(&l),
            excluded: false,
            t_start_s: None,
            t_end_s: None,
            stop_id: None,
        })
        .collect();
    let next = out.last().map_or(0, |c| c.position + 1);
    out.extend(automatic(&unplaced, cfg, next));
    // An automatic stop's override by its stop; one stored under its number before stops had
    // keys still applies to the number.
    let state = |c: &Correspondence| {
        overrides
            .get(&c.override_key())
            .or_else(|| overrides.get(&c.position))
            .copied()
    };
    out.retain(|c| state(c) != Some(Override::Dropped));
    for c in &mut out {
        c.excluded = state(c) == Some(Override::Excluded);
    }
    out
}

fn automatic(
    unplaced: &[&DetectionRecord],
    cfg: &PairingConfig,
    first_position: i64,
) -> Vec<Correspondence> {
    let client_clock = !unplaced.is_empty() && unplaced.iter().all(|d| d.timestamp_s.is_some());
    let stream = |sensor: Sensor| {
        let mut v: Vec<(f64, &DetectionRecord)> = unplaced
            .iter()
            .filter(|d| d.sensor == sensor)
            .map(|d| (time_of(d, client_clock), *d))
            .filter(|(t, _)| t.is_finite())
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
        v
    };
    let (radar, lidar) = (stream(Sensor::Radar), stream(Sensor::Lidar));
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
    let mut out = Vec::new();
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
                out.push(Correspondence {
                    position: first_position + out.len() as i64,
                    source: PairingSource::Automatic,
                    radar: ra,
                    lidar: la,
                    excluded: false,
                    t_start_s: Some(t0),
                    t_end_s: Some(t1),
                    stop_id: rw.iter().chain(&lw).map(|d| d.id).min(),
                });
            }
        }
        if r.t_end_s <= l.t_end_s {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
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
        }
    }

    /// A LiDAR detection of the board at (x, y) made on `scans` merged scans.
    fn lidar_found(x_m: f64, y_m: f64, scans: usize) -> DetectionDetail {
        DetectionDetail::Lidar(LidarOutcome::Found(crate::lidar::LidarDetection {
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
        }))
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

    #[test]
    fn a_walk_over_nine_places_gives_nine_positions_at_the_places() {
        let places = grid();
        for seed in 0..5 {
            let d = walk(&places, 3.0, 2.0, seed);
            let c = correspondences(&d, &[], &PairingConfig::default());
            assert_eq!(c.len(), 9, "seed {seed}: {c:#?}");
            for (k, (c, p)) in c.iter().zip(&places).enumerate() {
                assert_eq!(c.position, k as i64);
                assert_eq!(c.source, PairingSource::Automatic);
                let (r, l) = c.usable().expect("both sides");
                // Medians of ≥ 20 radar (σ 3 mm) and ≥ 10 LiDAR (σ 1 cm) detections: a few
                // millimetres; 1 cm leaves room for the ≈1.25σ/√n median inefficiency at 5σ.
                assert!(
                    (r[0] - p[0]).hypot(r[1] - p[1]) < 0.004,
                    "seed {seed} radar {k}"
                );
                assert!(
                    (l[0] - p[0]).hypot(l[1] - p[1]) < 0.012,
                    "seed {seed} lidar {k}"
                );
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

    #[test]
    fn a_short_stop_is_not_a_position() {
        let places = grid();
        let d = walk(&places, 0.6, 2.0, 7);
        let c = correspondences(&d, &[], &PairingConfig::default());
        // Only the last place, where the walk ends still for 2.6 s, lasts the dwell.
        assert_eq!(c.len(), 1, "{c:#?}");
        let (r, _) = c[0].usable().unwrap();
        assert!((r[0] - places[8][0]).hypot(r[1] - places[8][1]) < 0.004);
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
        assert!(correspondences(&d, &[], &PairingConfig::default()).is_empty());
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
            &[(8, Override::Excluded), (9, Override::Dropped)],
            &PairingConfig::default(),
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
        let before = correspondences(&d, &[], &PairingConfig::default());
        assert_eq!(before.len(), 3, "{before:?}");
        let second = &before[1];
        let overrides = [(second.override_key(), Override::Excluded)];
        for (i, sensor) in [Sensor::Radar, Sensor::Lidar].into_iter().enumerate() {
            let mut e = det(20_000 + i as i64, sensor, 0.0, Some([4.0, 1.0]));
            e.position = Some(5);
            d.push(e);
        }
        let after = correspondences(&d, &overrides, &PairingConfig::default());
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
    fn timestamps_on_one_stream_only_fall_back_to_receive_time() {
        let mut d = walk(&grid()[..1], 3.0, 0.0, 1);
        for x in d.iter_mut().filter(|x| x.sensor == Sensor::Lidar) {
            x.timestamp_s = None;
        }
        let c = correspondences(&d, &[], &PairingConfig::default());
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
        let c = correspondences(&d, &[], &PairingConfig::default());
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
        let l = correspondences(&d, &[], &PairingConfig::default())[0]
            .lidar
            .clone()
            .unwrap();
        assert_eq!((l.x_m, l.scans), (5.0, 1));
        assert!(l.spread_m[0] > 0.5);
    }
}
