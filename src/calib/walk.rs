//! Pairs from a tag walked through the field of view: the radar's detections and the LiDAR's
//! board track, each stamped on its own clock, paired by time.
//!
//! Each radar detection (stamped at its frame's middle) takes the LiDAR track's position
//! interpolated linearly to its time on the LiDAR's clock, `t + offset` (the LiDAR clock reads
//! `offset` ahead). A LiDAR board's time is its scan's stamp plus the sweep's time to its
//! azimuth ([`board_time_s`]). The offset is stated or estimated: a wrong offset slides every
//! pair along the path, which only a path that turns can tell from the extrinsic's translation,
//! so the estimate is the offset whose pairs a rigid motion fits best. Pairs are weighted by
//! their variance: both sensors' position errors and the track's speed times the time error.

use super::{CalibError, Extrinsic, Pair};
use serde::{Deserialize, Serialize};

/// A position at a time (s, m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Timed {
    pub t_s: f64,
    pub xy_m: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct WalkOptions {
    /// The LiDAR clock's lead over the radar's (s); `None`: estimated within
    /// ±`max_offset_s`.
    pub clock_offset_s: Option<f64>,
    pub max_offset_s: f64,
    /// Longest gap between two LiDAR samples a radar time may fall in (s): a longer one is a
    /// lost board, not a straight walk.
    pub max_gap_s: f64,
    /// One radar detection's and one LiDAR board centroid's position error (m, 1σ).
    pub sigma_radar_m: f64,
    pub sigma_lidar_m: f64,
    /// The stamps' error (s, 1σ): jitter, and the sweep's time across the board.
    pub sigma_time_s: f64,
    /// Fastest the tag is carried (m/s): a LiDAR board farther from both its neighbours in the
    /// track than this allows (plus `outlier_m`) is another object the scan took for it.
    pub max_speed_mps: f64,
    /// A pair whose residual exceeds this after a fit is left out of the next (m), and so is a
    /// board this far off any walk through its neighbours.
    pub outlier_m: f64,
}

impl Default for WalkOptions {
    fn default() -> Self {
        WalkOptions {
            clock_offset_s: None,
            max_offset_s: 0.25,
            max_gap_s: 0.25,
            sigma_radar_m: 0.003,
            sigma_lidar_m: 0.01,
            sigma_time_s: 0.002,
            max_speed_mps: 2.0,
            outlier_m: 0.1,
        }
    }
}

impl WalkOptions {
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("max_gap_s", self.max_gap_s),
            ("sigma_radar_m", self.sigma_radar_m),
            ("sigma_lidar_m", self.sigma_lidar_m),
            ("sigma_time_s", self.sigma_time_s),
            ("max_speed_mps", self.max_speed_mps),
            ("outlier_m", self.outlier_m),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("walk.{name} must be a positive number"));
            }
        }
        if !(self.max_offset_s.is_finite() && (0.0..=5.0).contains(&self.max_offset_s)) {
            return Err("walk.max_offset_s must be 0 to 5 s".into());
        }
        if let Some(o) = self.clock_offset_s
            && !(o.is_finite() && o.abs() <= 60.0)
        {
            return Err("walk.clock_offset_s must be within ±60 s".into());
        }
        Ok(())
    }
}

/// When a spinning LiDAR's sweep passed a point at `xy_m` (its frame): the scan's stamp (the
/// sweep at azimuth 0, straight ahead) plus the share of a turn to the point's azimuth, the
/// sweep turning counter-clockwise (+azimuth) once per `period_s`.
pub fn board_time_s(scan_stamp_s: f64, xy_m: [f64; 2], period_s: f64) -> f64 {
    let az = xy_m[1].atan2(xy_m[0]).rem_euclid(std::f64::consts::TAU);
    scan_stamp_s + az / std::f64::consts::TAU * period_s
}

/// The LiDAR's detections in time order, less those no walk could pass through: a board
/// farther from both the detections before and after it than `max_speed_mps` × the time
/// between (plus `outlier_m`) is a distractor a scan took for the board.
pub fn clean_track(lidar: &[Timed], opt: &WalkOptions) -> Vec<Timed> {
    let mut track: Vec<Timed> = lidar
        .iter()
        .copied()
        .filter(|p| p.t_s.is_finite() && p.xy_m.iter().all(|v| v.is_finite()))
        .collect();
    track.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let reachable = |a: &Timed, b: &Timed| {
        let d = (a.xy_m[0] - b.xy_m[0]).hypot(a.xy_m[1] - b.xy_m[1]);
        d <= opt.max_speed_mps * (a.t_s - b.t_s).abs() + opt.outlier_m
    };
    (0..track.len())
        .filter(|&i| {
            let before = i
                .checked_sub(1)
                .is_some_and(|j| reachable(&track[i], &track[j]));
            let after = track.get(i + 1).is_some_and(|n| reachable(&track[i], n));
            before || after
        })
        .map(|i| track[i])
        .collect()
}

/// The pairs of a walk at one clock offset, each with its weight (1 / variance); `lidar` as
/// [`clean_track`] leaves it.
pub fn pairs_at(
    radar: &[Timed],
    lidar: &[Timed],
    offset_s: f64,
    opt: &WalkOptions,
) -> (Vec<Pair>, Vec<f64>) {
    // The offset search calls this once per trial offset on the same track: sorted already.
    let track: std::borrow::Cow<[Timed]> = if lidar.is_sorted_by(|a, b| a.t_s <= b.t_s) {
        std::borrow::Cow::Borrowed(lidar)
    } else {
        let mut t = lidar.to_vec();
        t.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        std::borrow::Cow::Owned(t)
    };
    let (mut pairs, mut weights) = (Vec::new(), Vec::new());
    for r in radar {
        let t = r.t_s + offset_s;
        let k = track.partition_point(|p| p.t_s <= t);
        if k == 0 || k == track.len() {
            continue;
        }
        let (a, b) = (track[k - 1], track[k]);
        let dt = b.t_s - a.t_s;
        if !(dt > 0.0 && dt <= opt.max_gap_s) {
            continue;
        }
        let u = (t - a.t_s) / dt;
        let lidar = [
            a.xy_m[0] + u * (b.xy_m[0] - a.xy_m[0]),
            a.xy_m[1] + u * (b.xy_m[1] - a.xy_m[1]),
        ];
        let speed = (b.xy_m[0] - a.xy_m[0]).hypot(b.xy_m[1] - a.xy_m[1]) / dt;
        // Interpolating between two noisy samples averages them (weights 1−u and u).
        let lidar_var = opt.sigma_lidar_m.powi(2) * ((1.0 - u).powi(2) + u * u);
        let var = opt.sigma_radar_m.powi(2) + lidar_var + (speed * opt.sigma_time_s).powi(2);
        pairs.push(Pair {
            radar: r.xy_m,
            lidar,
        });
        weights.push(1.0 / var);
    }
    (pairs, weights)
}

/// A walk's extrinsic, with the offset it was paired at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct WalkSolution {
    pub extrinsic: Extrinsic,
    /// The LiDAR clock's lead used (s): stated, or estimated.
    pub clock_offset_s: f64,
    pub estimated_offset: bool,
    /// Pairs the fit kept, of those the times gave.
    pub pairs: usize,
    pub paired: usize,
    /// Weighted root-mean-square residual of the pairs kept (m).
    pub rmse_m: f64,
}

/// The weighted Kabsch fit of the pairs at `offset_s`, refitted without the pairs left over
/// `outlier_m` from it: (extrinsic, weighted rms residual, pairs kept, pairs given).
fn fit(
    radar: &[Timed],
    lidar: &[Timed],
    offset_s: f64,
    opt: &WalkOptions,
) -> Result<(Extrinsic, f64, Vec<Pair>, usize), CalibError> {
    let (mut pairs, mut w) = pairs_at(radar, lidar, offset_s, opt);
    let paired = pairs.len();
    let mut e = super::kabsch::kabsch_weighted(&pairs, &w)?;
    for _ in 0..3 {
        let keep: Vec<bool> = super::kabsch::residuals(&e, &pairs)
            .iter()
            .map(|r| *r <= opt.outlier_m)
            .collect();
        if keep.iter().all(|k| *k) {
            break;
        }
        let mut k = keep.iter();
        pairs.retain(|_| *k.next().unwrap_or(&false));
        let mut k = keep.iter();
        w.retain(|_| *k.next().unwrap_or(&false));
        e = super::kabsch::kabsch_weighted(&pairs, &w)?;
    }
    let wsum: f64 = w.iter().sum();
    let ss: f64 = super::kabsch::residuals(&e, &pairs)
        .iter()
        .zip(&w)
        .map(|(r, w)| w * r * r)
        .sum();
    Ok((e, (ss / wsum).sqrt(), pairs, paired))
}

/// Pairs the walk by time (the offset stated, or estimated: [`estimate_offset`]) and fits the
/// weighted Kabsch extrinsic without the pairs a first fit leaves over `outlier_m` off.
pub fn solve_walk(
    radar: &[Timed],
    lidar: &[Timed],
    opt: &WalkOptions,
) -> Result<WalkSolution, CalibError> {
    walk_pairs(radar, lidar, opt).map(|w| w.0)
}

/// [`solve_walk`] with the pairs its fit kept, for a solve of their own (RANSAC, protocol,
/// covariance).
pub fn walk_pairs(
    radar: &[Timed],
    lidar: &[Timed],
    opt: &WalkOptions,
) -> Result<(WalkSolution, Vec<Pair>), CalibError> {
    opt.validate()
        .map_err(|detail| CalibError::Degenerate { detail })?;
    let lidar = clean_track(lidar, opt);
    let offset = match opt.clock_offset_s {
        Some(o) => o,
        None => estimate_offset(radar, &lidar, opt)?,
    };
    let (e, rmse_m, pairs, paired) = fit(radar, &lidar, offset, opt)?;
    Ok((
        WalkSolution {
            extrinsic: e,
            clock_offset_s: offset,
            estimated_offset: opt.clock_offset_s.is_none(),
            pairs: pairs.len(),
            paired,
            rmse_m,
        },
        pairs,
    ))
}

/// The clock offset whose pairs a rigid motion fits best (weighted residual of the pairs kept),
/// over ±`max_offset_s`: a scan in steps of `sigma_time_s` (1–10 ms), then golden-section
/// within a step of the best; `lidar` as [`clean_track`] leaves it. Offsets whose fit keeps
/// fewer than half the most pairs are passed over: the fit improves as pairs fall away.
pub fn estimate_offset(
    radar: &[Timed],
    lidar: &[Timed],
    opt: &WalkOptions,
) -> Result<f64, CalibError> {
    let m = opt.max_offset_s;
    if m == 0.0 {
        return Ok(0.0);
    }
    let step = opt.sigma_time_s.clamp(1e-3, 0.01);
    let n = (2.0 * m / step).ceil() as usize;
    let grid: Vec<(f64, Option<(f64, usize)>)> = (0..=n)
        .map(|i| {
            let o = -m + 2.0 * m * i as f64 / n as f64;
            (o, fit(radar, lidar, o, opt).ok().map(|f| (f.1, f.2.len())))
        })
        .collect();
    let most = grid
        .iter()
        .filter_map(|(_, f)| f.map(|f| f.1))
        .max()
        .ok_or(CalibError::TooFewPairs { got: 0 })?;
    let score = |o: f64| {
        fit(radar, lidar, o, opt)
            .ok()
            .filter(|f| 2 * f.2.len() >= most)
            .map_or(f64::INFINITY, |f| f.1)
    };
    let (best, _) = grid
        .iter()
        .filter_map(|(o, f)| f.filter(|f| 2 * f.1 >= most).map(|f| (*o, f.0)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(CalibError::TooFewPairs { got: 0 })?;
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let h = 2.0 * m / n as f64;
    let (mut a, mut b) = (best - h, best + h);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (score(c), score(d));
    for _ in 0..30 {
        if fc < fd {
            b = d;
            (d, fd) = (c, fc);
            c = b - g * (b - a);
            fc = score(c);
        } else {
            a = c;
            (c, fc) = (d, fd);
            d = a + g * (b - a);
            fd = score(d);
        }
    }
    Ok(if fc < fd { c } else { d })
}

#[cfg(test)]
mod tests {
    use super::*;

    const E: Extrinsic = Extrinsic {
        x_m: 1.9,
        y_m: -0.3,
        yaw_rad: 0.05,
    };

    /// A zigzag at 1 m/s through the radar's view, as (t, radar-frame position).
    fn path(t: f64) -> [f64; 2] {
        let corners: [[f64; 2]; 5] = [
            [4.0, -2.0],
            [9.0, 1.0],
            [5.0, 2.5],
            [10.0, -1.5],
            [4.5, 0.5],
        ];
        let mut left = t;
        for w in corners.windows(2) {
            let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if left <= len {
                let u = left / len;
                return [
                    w[0][0] + u * (w[1][0] - w[0][0]),
                    w[0][1] + u * (w[1][1] - w[0][1]),
                ];
            }
            left -= len;
        }
        corners[corners.len() - 1]
    }

    fn walk(offset: f64) -> (Vec<Timed>, Vec<Timed>) {
        let radar = (0..300)
            .map(|k| {
                let t = 1.0 + k as f64 / 15.0;
                Timed {
                    t_s: t,
                    xy_m: path(t),
                }
            })
            .collect();
        let lidar = (0..220)
            .map(|k| {
                let t = k as f64 * 0.1 + 0.037;
                Timed {
                    t_s: t + offset,
                    xy_m: E.apply(path(t)),
                }
            })
            .collect();
        (radar, lidar)
    }

    #[test]
    fn a_noiseless_walk_is_exact_at_its_offset_and_the_offset_is_found() {
        let (radar, lidar) = walk(0.04);
        let stated = WalkOptions {
            clock_offset_s: Some(0.04),
            ..WalkOptions::default()
        };
        let s = solve_walk(&radar, &lidar, &stated).unwrap();
        // Linear interpolation is exact on straight legs; a corner's chord cuts inside by at
        // most v·Δt/4 = 2.5 mm over a 0.1 s gap, at the 4 corners alone.
        let (dt, moved) = s.extrinsic.error_to(&E, 10.0);
        assert!(dt < 1e-3 && moved < 2e-3, "{dt} {moved}");
        let est = solve_walk(&radar, &lidar, &WalkOptions::default()).unwrap();
        assert!(est.estimated_offset);
        assert!(
            (est.clock_offset_s - 0.04).abs() < 2e-3,
            "{}",
            est.clock_offset_s
        );
        // Paired at no offset, every pair slides 4 cm along the path.
        let wrong = solve_walk(
            &radar,
            &lidar,
            &WalkOptions {
                clock_offset_s: Some(0.0),
                ..WalkOptions::default()
            },
        )
        .unwrap();
        assert!(
            wrong.rmse_m > 10.0 * s.rmse_m.max(1e-4),
            "{} vs {}",
            wrong.rmse_m,
            s.rmse_m
        );
    }

    /// The offset is found wherever it lies in the search range, and one beyond the range is
    /// reported at its edge, not followed out of it.
    #[test]
    fn the_offset_is_searched_over_its_range_only() {
        for truth in [-0.13, 0.0413, 0.2107] {
            let (radar, lidar) = walk(truth);
            let est = solve_walk(&radar, &lidar, &WalkOptions::default()).unwrap();
            // The 2 ms scan alone leaves up to 1 ms; the golden section ends at the fit's
            // minimum, 0.06 ms from the truth here (the corners' chords move it).
            assert!(
                (est.clock_offset_s - truth).abs() < 2e-4,
                "{truth}: {est:?}"
            );
        }
        let (radar, lidar) = walk(0.3);
        let est = solve_walk(&radar, &lidar, &WalkOptions::default()).unwrap();
        // The scan's step (sigma_time_s, 2 ms) is how far the golden section may reach past it.
        assert!(
            (est.clock_offset_s - 0.25).abs() <= 2e-3 + 1e-9,
            "{}",
            est.clock_offset_s
        );
    }

    /// The reported residual is the weighted root-mean-square over the pairs the fit kept.
    #[test]
    fn the_rmse_is_the_weighted_rms_of_the_pairs_kept() {
        let (radar, mut lidar) = walk(0.0);
        let opt = WalkOptions {
            clock_offset_s: Some(0.0),
            ..WalkOptions::default()
        };
        // A 3 cm wobble no rigid motion takes out, and a sample 5 cm off: kept, and weighed in.
        for (k, p) in lidar.iter_mut().enumerate() {
            p.xy_m[1] += 0.03 * (k as f64 * 0.7).sin();
        }
        lidar[30].xy_m[0] += 0.05;
        let (s, kept) = walk_pairs(&radar, &lidar, &opt).unwrap();
        let (pairs, w) = pairs_at(&radar, &clean_track(&lidar, &opt), 0.0, &opt);
        assert_eq!((s.pairs, s.paired), (kept.len(), pairs.len()));
        let r = super::super::kabsch::residuals(&s.extrinsic, &pairs);
        let (mut ss, mut wsum) = (0.0, 0.0);
        for ((p, r), w) in pairs.iter().zip(&r).zip(&w) {
            if kept.contains(p) {
                ss += w * r * r;
                wsum += w;
            }
        }
        let want = (ss / wsum).sqrt();
        assert!(want > 0.01, "{want}");
        assert!(
            (s.rmse_m - want).abs() < 1e-12 * want,
            "{} vs {want}",
            s.rmse_m
        );
    }

    /// A track out of time order (scans delivered late), or in reverse order, pairs as the
    /// sorted one does.
    #[test]
    fn a_track_out_of_order_pairs_as_the_sorted_one() {
        let (radar, lidar) = walk(0.0);
        let opt = WalkOptions::default();
        let sorted = pairs_at(&radar, &lidar, 0.01, &opt);
        assert_eq!(sorted.0.len(), radar.len());
        let mut reversed = lidar.clone();
        reversed.reverse();
        assert_eq!(pairs_at(&radar, &reversed, 0.01, &opt), sorted);
        let mut shuffled = reversed;
        shuffled.swap(3, 40);
        assert_eq!(pairs_at(&radar, &shuffled, 0.01, &opt), sorted);
    }

    /// Radar frames before the track's first sample or after its last have nothing to be
    /// interpolated between.
    #[test]
    fn frames_outside_the_track_pair_nothing() {
        let (radar, lidar) = walk(0.0);
        let opt = WalkOptions::default();
        let (t0, t1) = (lidar[0].t_s, lidar[lidar.len() - 1].t_s);
        let mut wider = vec![
            Timed {
                t_s: t0 - 0.01,
                xy_m: path(0.0),
            },
            Timed {
                t_s: t1 + 0.01,
                xy_m: path(30.0),
            },
        ];
        wider.extend_from_slice(&radar);
        let (pairs, w) = pairs_at(&wider, &lidar, 0.0, &opt);
        assert_eq!((pairs.len(), w.len()), (radar.len(), radar.len()));
        assert_eq!(pairs, pairs_at(&radar, &lidar, 0.0, &opt).0);
    }

    /// A pair's weight is its variance's inverse: both sensors' errors, the interpolation's
    /// average of two LiDAR samples and the speed times the stamps' error.
    #[test]
    fn a_pair_is_weighted_by_its_variance() {
        let opt = WalkOptions::default();
        // 1.5 m/s along x; the radar frame halfway between the samples.
        let lidar = [
            Timed {
                t_s: 2.0,
                xy_m: [5.0, 1.0],
            },
            Timed {
                t_s: 2.1,
                xy_m: [5.15, 1.0],
            },
        ];
        let radar = [Timed {
            t_s: 2.05,
            xy_m: [3.0, 0.5],
        }];
        let (pairs, w) = pairs_at(&radar, &lidar, 0.0, &opt);
        assert_eq!(pairs.len(), 1);
        assert!((pairs[0].lidar[0] - 5.075).abs() < 1e-12 && pairs[0].lidar[1] == 1.0);
        let var = 0.003f64.powi(2) + 0.01f64.powi(2) * 0.5 + (1.5f64 * 0.002).powi(2);
        assert!((w[0] * var - 1.0).abs() < 1e-9, "{} vs {}", w[0], 1.0 / var);
    }

    #[test]
    fn a_gap_in_the_track_pairs_nothing_inside_it() {
        let (radar, mut lidar) = walk(0.0);
        lidar.retain(|p| !(5.0..6.0).contains(&p.t_s));
        let opt = WalkOptions::default();
        let (pairs, w) = pairs_at(&radar, &clean_track(&lidar, &opt), 0.0, &opt);
        assert_eq!(pairs.len(), w.len());
        // The samples either side of the gap are 4.937 and 6.037 s, 1.1 s apart.
        let inside = radar
            .iter()
            .filter(|r| r.t_s > 4.937 && r.t_s < 6.037)
            .count();
        assert_eq!(inside, 16);
        assert_eq!(
            pairs.len(),
            radar.len() - inside,
            "radar frames in the gap are left out"
        );
    }

    /// A distractor the LiDAR took for the board in two scans, and the walk still fits exactly.
    #[test]
    fn boards_no_walk_could_reach_are_left_out() {
        let (radar, mut lidar) = walk(0.0);
        lidar[40].xy_m = [12.0, 5.0];
        lidar[120].xy_m = [-3.0, 8.0];
        let opt = WalkOptions {
            clock_offset_s: Some(0.0),
            ..WalkOptions::default()
        };
        let clean = clean_track(&lidar, &opt);
        assert_eq!(clean.len(), lidar.len() - 2);
        assert!(
            !clean
                .iter()
                .any(|p| p.xy_m == [12.0, 5.0] || p.xy_m == [-3.0, 8.0])
        );
        let s = solve_walk(&radar, &lidar, &opt).unwrap();
        let (dt, moved) = s.extrinsic.error_to(&E, 10.0);
        assert!(dt < 1e-3 && moved < 2e-3, "{dt} {moved}");
    }

    /// Every option's edge: the positive ones refuse 0, negatives, NaN and ∞, each naming
    /// itself; the offset ranges are closed.
    #[test]
    fn walk_options_out_of_range_are_named() {
        let base = WalkOptions::default();
        assert_eq!(base.validate(), Ok(()));
        type Set = fn(&mut WalkOptions, f64);
        let positive: [(&str, Set); 6] = [
            ("max_gap_s", |o, v| o.max_gap_s = v),
            ("sigma_radar_m", |o, v| o.sigma_radar_m = v),
            ("sigma_lidar_m", |o, v| o.sigma_lidar_m = v),
            ("sigma_time_s", |o, v| o.sigma_time_s = v),
            ("max_speed_mps", |o, v| o.max_speed_mps = v),
            ("outlier_m", |o, v| o.outlier_m = v),
        ];
        for (name, set) in positive {
            for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
                let mut o = base.clone();
                set(&mut o, bad);
                let err = o.validate().unwrap_err();
                assert!(err.contains(name), "{name} = {bad}: {err}");
            }
            let mut o = base.clone();
            set(&mut o, 1e-9);
            assert_eq!(o.validate(), Ok(()), "{name} tiny");
        }
        let offset = |v| WalkOptions {
            max_offset_s: v,
            ..base.clone()
        };
        for ok in [0.0, 5.0] {
            assert_eq!(offset(ok).validate(), Ok(()), "max_offset_s {ok}");
        }
        for bad in [-1e-9, 5.0 + 1e-9, f64::NAN, f64::INFINITY] {
            let err = offset(bad).validate().unwrap_err();
            assert!(err.contains("max_offset_s"), "{bad}: {err}");
        }
        let clock = |v| WalkOptions {
            clock_offset_s: Some(v),
            ..base.clone()
        };
        for ok in [-60.0, 0.0, 60.0] {
            assert_eq!(clock(ok).validate(), Ok(()), "clock_offset_s {ok}");
        }
        for bad in [-60.001, 60.001, f64::NAN, f64::NEG_INFINITY] {
            let err = clock(bad).validate().unwrap_err();
            assert!(err.contains("clock_offset_s"), "{bad}: {err}");
        }
    }

    /// A board half a metre off the walk in one scan is more than the walk could have moved in
    /// 0.1 s (0.2 m at 2 m/s, plus 0.1 m); a sample without a position is not a neighbour.
    #[test]
    fn a_board_off_the_walk_by_more_than_a_scan_allows_is_left_out() {
        let (_, mut lidar) = walk(0.0);
        let opt = WalkOptions::default();
        let near = lidar[60].xy_m;
        lidar[60].xy_m = [near[0], near[1] + 0.5];
        let clean = clean_track(&lidar, &opt);
        assert_eq!(clean.len(), lidar.len() - 1);
        assert!(clean.iter().all(|p| p.t_s != lidar[60].t_s));
        lidar[60].xy_m = near;
        lidar[1].xy_m = [f64::NAN, 1.0];
        lidar[100].t_s = f64::NAN;
        let clean = clean_track(&lidar, &opt);
        assert_eq!(clean.len(), lidar.len() - 2);
        assert_eq!(
            clean[0], lidar[0],
            "judged against the next sample with a position"
        );
    }

    #[test]
    fn the_sweep_reaches_a_board_at_its_share_of_a_turn() {
        assert_eq!(board_time_s(10.0, [5.0, 0.0], 0.1), 10.0);
        assert!((board_time_s(10.0, [0.0, 5.0], 0.1) - 10.025).abs() < 1e-12);
        // A board to the right (negative azimuth) is reached near the end of the turn.
        assert!((board_time_s(10.0, [0.0, -5.0], 0.1) - 10.075).abs() < 1e-12);
    }
}
