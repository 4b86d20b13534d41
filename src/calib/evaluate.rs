//! The paper's evaluation protocol, leave-one-out, and checks of the placement geometry.

use super::kabsch::{CalibError, Pair, check_pairs, kabsch, residuals, rmse};
use rand::SeedableRng;
use rand::seq::index::sample;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    pub fn of(v: &[f64]) -> MeanStd {
        if v.is_empty() {
            return MeanStd::default();
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        MeanStd {
            mean,
            std: var.sqrt(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Protocol {
    pub train_size: usize,
    pub repeats: usize,
    /// RMSE on the pairs each Kabsch fit was solved on, and on the held-out rest (m).
    pub train_rmse: MeanStd,
    pub test_rmse: MeanStd,
}

/// The paper's protocol: `repeats` times, solve on `train_size` pairs drawn at random (seeded)
/// and measure the RMSE on those and on the others. The paper: 9 positions, 6, 50 repeats.
pub fn protocol(
    pairs: &[Pair],
    train_size: usize,
    repeats: usize,
    seed: u64,
) -> Result<Protocol, CalibError> {
    check_pairs(pairs)?;
    if train_size < 3 || train_size >= pairs.len() || repeats == 0 {
        return Err(CalibError::Degenerate {
            detail: format!(
                "protocol needs 3 ≤ train size < {} pairs and at least one repeat (train size {train_size}, repeats {repeats})",
                pairs.len()
            ),
        });
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        let mut chosen = sample(&mut rng, pairs.len(), train_size).into_vec();
        chosen.sort_unstable();
        let (tr, te) = split(pairs, &chosen);
        let Ok(e) = kabsch(&tr) else { continue };
        train.push(rmse(&e, &tr));
        test.push(rmse(&e, &te));
    }
    if train.is_empty() {
        return Err(CalibError::Degenerate {
            detail: "every random training subset was degenerate".into(),
        });
    }
    Ok(Protocol {
        train_size,
        repeats: train.len(),
        train_rmse: MeanStd::of(&train),
        test_rmse: MeanStd::of(&test),
    })
}

/// The protocol over every training subset of `train_size` instead of random draws: exact, and
/// affordable while C(n, k) is small (C(9, 6) = 84).
pub fn protocol_exhaustive(pairs: &[Pair], train_size: usize) -> Result<Protocol, CalibError> {
    check_pairs(pairs)?;
    let n = pairs.len();
    if train_size < 3 || train_size >= n || n > 20 {
        return Err(CalibError::Degenerate {
            detail: format!(
                "exhaustive protocol needs 3 ≤ train size < {n} ≤ 20 (train size {train_size})"
            ),
        });
    }
    let (mut train, mut test) = (Vec::new(), Vec::new());
    let mut chosen: Vec<usize> = (0..train_size).collect();
    loop {
        let (tr, te) = split(pairs, &chosen);
        if let Ok(e) = kabsch(&tr) {
            train.push(rmse(&e, &tr));
            test.push(rmse(&e, &te));
        }
        if !next_combination(&mut chosen, n) {
            break;
        }
    }
    if train.is_empty() {
        return Err(CalibError::Degenerate {
            detail: "every training subset was degenerate".into(),
        });
    }
    Ok(Protocol {
        train_size,
        repeats: train.len(),
        train_rmse: MeanStd::of(&train),
        test_rmse: MeanStd::of(&test),
    })
}

/// Steps `chosen` (ascending indices below `n`) to the next combination of its size in
/// lexicographic order; `false` after the last.
pub(crate) fn next_combination(chosen: &mut [usize], n: usize) -> bool {
    let k = chosen.len();
    let Some(i) = (0..k).rev().find(|&i| chosen[i] < n - k + i) else {
        return false;
    };
    chosen[i] += 1;
    for j in i + 1..k {
        chosen[j] = chosen[j - 1] + 1;
    }
    true
}

fn split(pairs: &[Pair], chosen: &[usize]) -> (Vec<Pair>, Vec<Pair>) {
    let mut tr = Vec::new();
    let mut te = Vec::new();
    for (i, p) in pairs.iter().enumerate() {
        if chosen.binary_search(&i).is_ok() {
            tr.push(*p);
        } else {
            te.push(*p);
        }
    }
    (tr, te)
}

/// Residual of each pair under the Kabsch fit of all the others (m); needs ≥ 4 pairs.
pub fn leave_one_out(pairs: &[Pair]) -> Result<Vec<f64>, CalibError> {
    check_pairs(pairs)?;
    if pairs.len() < 4 {
        return Err(CalibError::TooFewPairs { got: pairs.len() });
    }
    (0..pairs.len())
        .map(|i| {
            let (rest, held) = split(
                pairs,
                &(0..pairs.len()).filter(|&k| k != i).collect::<Vec<_>>(),
            );
            let e = kabsch(&rest)?;
            Ok(residuals(&e, &held)[0])
        })
        .collect()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Geometry {
    /// Smaller over larger singular value of the centred radar positions: 0 for collinear.
    pub spread_ratio: f64,
    pub warnings: Vec<String>,
    /// Sectors of the field of view with no position, e.g. "far left (10–15 m, > 20°)".
    pub empty_sectors: Vec<String>,
}

/// One of the nine parts of the field of view the guidance counts positions in: near, mid and
/// far (thirds of the farthest range) by right, centre and left (beyond ±20°).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Sector {
    /// e.g. "far left (10–15+ m, azimuth > 20°)".
    pub label: String,
    /// `near`, `mid` or `far`.
    pub band: String,
    /// `right`, `centre` or `left`.
    pub side: String,
    /// [nearest, farthest] range (m); the far band's upper end is the farthest range.
    pub range_m: [f64; 2],
    /// [from, to] azimuth (rad), ±π/2 at the open sides.
    pub azimuth_rad: [f64; 2],
    /// Radar positions inside.
    pub count: usize,
    /// Where to stand a tag in it: the middle of its range and azimuth, radar frame (m).
    pub centre_xy_m: [f64; 2],
}

/// Positions per sector, in the order near, mid, far and, within each, right, centre, left.
pub fn sectors(radar: impl Iterator<Item = [f64; 2]> + Clone, max_range_m: f64) -> Vec<Sector> {
    let third = max_range_m / 3.0;
    let bands = [
        ("near", 0.0, third),
        ("mid", third, 2.0 * third),
        ("far", 2.0 * third, f64::INFINITY),
    ];
    let side = 20f64.to_radians();
    let sides = [
        ("right", f64::NEG_INFINITY, -side),
        ("centre", -side, side),
        ("left", side, f64::INFINITY),
    ];
    let mut out = Vec::with_capacity(9);
    for (bn, r0, r1) in bands {
        for (sn, a0, a1) in sides {
            let count = radar
                .clone()
                .filter(|p| {
                    let r = p[0].hypot(p[1]);
                    let a = p[1].atan2(p[0]);
                    r >= r0 && r < r1 && a >= a0 && a < a1
                })
                .count();
            let r1s = if r1.is_finite() {
                format!("{r1:.0}")
            } else {
                format!("{max_range_m:.0}+")
            };
            let az = match sn {
                "right" => "< −20°",
                "centre" => "±20°",
                _ => "> 20°",
            };
            let range_m = [r0, r1.min(max_range_m)];
            let azimuth_rad = [a0.max(-FRAC_PI_2), a1.min(FRAC_PI_2)];
            // Halfway into the open sides (±55°), not at their edge.
            let (r, a) = (
                (range_m[0] + range_m[1]) / 2.0,
                (azimuth_rad[0] + azimuth_rad[1]) / 2.0,
            );
            out.push(Sector {
                label: format!("{bn} {sn} ({r0:.0}–{r1s} m, azimuth {az})"),
                band: bn.into(),
                side: sn.into(),
                range_m,
                azimuth_rad,
                count,
                centre_xy_m: [r * a.cos(), r * a.sin()],
            });
        }
    }
    out
}

/// Ratio below which placements are refused as collinear, and below which a warning is given.
pub const COLLINEAR_ERROR: f64 = 0.02;
pub const COLLINEAR_WARNING: f64 = 0.15;

/// Inspects radar positions: collinearity and which parts of the field of view lack positions.
pub fn geometry(pairs: &[Pair], max_range_m: f64) -> Geometry {
    let n = pairs.len().max(1) as f64;
    let (mx, my) = pairs.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + p.radar[0] / n, a.1 + p.radar[1] / n)
    });
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pairs {
        let (dx, dy) = (p.radar[0] - mx, p.radar[1] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (l1, l2) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(0.0));
    let spread_ratio = if l1 > 0.0 { (l2 / l1).sqrt() } else { 0.0 };
    let mut warnings = Vec::new();
    if pairs.len() >= 3 && spread_ratio < COLLINEAR_WARNING {
        warnings.push(format!(
            "positions are nearly collinear (spread ratio {spread_ratio:.3}): yaw and the translation across the line are poorly constrained; add positions off that line"
        ));
    }
    let empty_sectors = sectors(pairs.iter().map(|p| p.radar), max_range_m)
        .into_iter()
        .filter(|s| s.count == 0)
        .map(|s| s.label)
        .collect();
    Geometry {
        spread_ratio,
        warnings,
        empty_sectors,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every subset exactly once: C(n, k) fits, for pairs in general position (none
    /// degenerate); sizes outside 3 ≤ k < n ≤ 20 refused.
    #[test]
    fn the_exhaustive_protocol_visits_every_subset_once() {
        let pairs: Vec<Pair> = (0..7)
            .map(|i| {
                let a = i as f64 * 0.9;
                let q = [4.0 + 3.0 * a.cos(), 2.0 * a.sin() + 0.1 * i as f64];
                Pair {
                    radar: q,
                    lidar: [q[0] + 0.5 + 0.01 * (i % 3) as f64, q[1] - 0.2],
                }
            })
            .collect();
        let choose = |n: usize, k: usize| (0..k).fold(1usize, |c, i| c * (n - i) / (i + 1));
        for (n, k) in [(4, 3), (6, 3), (7, 4), (7, 6), (5, 3)] {
            let p = protocol_exhaustive(&pairs[..n], k).unwrap();
            assert_eq!(p.repeats, choose(n, k), "n {n} k {k}");
            assert_eq!(p.train_size, k);
        }
        for (n, k) in [(7, 2), (7, 7), (4, 4), (4, 5)] {
            assert!(
                matches!(
                    protocol_exhaustive(&pairs[..n], k),
                    Err(CalibError::Degenerate { .. })
                ),
                "n {n} k {k}"
            );
        }
        let many: Vec<Pair> = (0..21).map(|i| pairs[i % 7]).collect();
        assert_eq!(protocol_exhaustive(&many[..20], 19).unwrap().repeats, 20);
        assert!(matches!(
            protocol_exhaustive(&many, 3),
            Err(CalibError::Degenerate { .. })
        ));
    }

    /// Hand-worked: radar points (0,0), (1,0), (2,0), (3,0); LiDAR = radar + (1, 0), except the
    /// last, which is off by a further h along x. Every fit keeps yaw 0 and translates by the
    /// subset's mean offset, so with 3 of 4 for training:
    /// - {0,1,2}: train RMSE 0, test residual h;
    /// - the three subsets holding point 3: offsets (0, 0, h) − h/3, train RMSE h√2/3, and the
    ///   held-out exact point is off by h/3.
    ///
    /// Train: mean h√2/4, std (h√2/3)·√3/4; test: mean h/2, std h/(2√3).
    #[test]
    fn protocol_hand_worked() {
        let h = 0.3;
        let pairs: Vec<Pair> = (0..4)
            .map(|i| {
                let x = i as f64;
                Pair {
                    radar: [x, 0.0],
                    lidar: [x + 1.0 + if i == 3 { h } else { 0.0 }, 0.0],
                }
            })
            .collect();
        let p = protocol_exhaustive(&pairs, 3).unwrap();
        assert_eq!(p.repeats, 4);
        let a = h * 2f64.sqrt() / 3.0;
        assert!(
            (p.train_rmse.mean - h * 2f64.sqrt() / 4.0).abs() < 1e-12,
            "{:?}",
            p.train_rmse
        );
        assert!((p.train_rmse.std - a * 3f64.sqrt() / 4.0).abs() < 1e-12);
        assert!(
            (p.test_rmse.mean - h / 2.0).abs() < 1e-12,
            "{:?}",
            p.test_rmse
        );
        assert!((p.test_rmse.std - h / (2.0 * 3f64.sqrt())).abs() < 1e-12);
        // The random protocol draws from the same four subsets.
        let r = protocol(&pairs, 3, 2000, 5).unwrap();
        assert!(
            (r.test_rmse.mean - h / 2.0).abs() < 0.01,
            "{:?}",
            r.test_rmse
        );
        // Leave-one-out is the same experiment with one pair held out at a time.
        let loo = leave_one_out(&pairs).unwrap();
        assert!((loo[3] - h).abs() < 1e-12 && (loo[0] - h / 3.0).abs() < 1e-12);
    }

    /// Thirds of 15 m by ±20°: each sector counts the points inside it, edges to the far
    /// and left side, and its centre lies halfway into it (±55° on the open sides).
    #[test]
    fn sectors_are_thirds_of_the_range_by_twenty_degrees_each_side() {
        let polar = |r: f64, deg: f64| {
            let a = deg.to_radians();
            [r * a.cos(), r * a.sin()]
        };
        // (range, azimuth°, the sector's index: near right, centre, left, mid …, far …)
        let cases = [
            (2.0, -40.0, 0),
            (4.9, 0.0, 1),
            (1.0, 19.9, 1),
            (3.0, 20.0, 2),
            (5.0, -20.0, 4),
            (7.0, -20.1, 3),
            (9.9, 45.0, 5),
            (10.0, 0.0, 7),
            (14.0, -30.0, 6),
            (40.0, 60.0, 8),
        ];
        let points: Vec<[f64; 2]> = cases.iter().map(|&(r, a, _)| polar(r, a)).collect();
        let got = sectors(points.iter().copied(), 15.0);
        let mut want = [0; 9];
        for &(_, _, i) in &cases {
            want[i] += 1;
        }
        let counts: Vec<usize> = got.iter().map(|s| s.count).collect();
        assert_eq!(counts, want);
        let bands = [[0.0, 5.0], [5.0, 10.0], [10.0, 15.0]];
        let side = 20f64.to_radians();
        let sides = [[-FRAC_PI_2, -side], [-side, side], [side, FRAC_PI_2]];
        for (i, s) in got.iter().enumerate() {
            assert_eq!(s.range_m, bands[i / 3], "{}", s.label);
            assert_eq!(s.azimuth_rad, sides[i % 3], "{}", s.label);
        }
        assert_eq!(got[8].label, "far left (10–15+ m, azimuth > 20°)");
        assert_eq!(got[0].label, "near right (0–5 m, azimuth < −20°)");
        assert_eq!(got[4].label, "mid centre (5–10 m, azimuth ±20°)");
        let c = polar(12.5, -55.0);
        assert!((got[6].centre_xy_m[0] - c[0]).abs() < 1e-12);
        assert!((got[6].centre_xy_m[1] - c[1]).abs() < 1e-12);
        assert_eq!(got[4].centre_xy_m, [7.5, 0.0]);
    }

    /// The spread ratio is the placements' minor over major standard deviation: a rectangle's
    /// corners, b / a however it is turned or placed; under 0.15 it warns (from 3 positions).
    #[test]
    fn the_spread_ratio_is_the_minor_over_the_major_axis() {
        let rect = |a: f64, b: f64, turn: f64| -> Vec<Pair> {
            let (s, c) = turn.sin_cos();
            [[a, b], [-a, b], [-a, -b], [a, -b]]
                .iter()
                .map(|q| Pair {
                    radar: [8.0 + c * q[0] - s * q[1], 3.0 + s * q[0] + c * q[1]],
                    lidar: [0.0, 0.0],
                })
                .collect()
        };
        for turn in [0.0, 0.5, 2.0] {
            let g = geometry(&rect(2.0, 0.5, turn), 15.0);
            assert!(
                (g.spread_ratio - 0.25).abs() < 1e-12,
                "{turn}: {}",
                g.spread_ratio
            );
            assert!(g.warnings.is_empty());
            let g = geometry(&rect(2.0, 0.2, turn), 15.0);
            assert!(
                (g.spread_ratio - 0.1).abs() < 1e-12,
                "{turn}: {}",
                g.spread_ratio
            );
            assert_eq!(g.warnings.len(), 1);
        }
        let at = Pair {
            radar: [8.0, 3.0],
            lidar: [0.0, 0.0],
        };
        let same = vec![at; 3];
        let g = geometry(&same, 15.0);
        assert_eq!(
            (g.spread_ratio, g.warnings.len()),
            (0.0, 1),
            "one place thrice"
        );
        let two = &rect(2.0, 0.2, 0.3)[..2];
        assert!(
            geometry(two, 15.0).warnings.is_empty(),
            "two positions: no line to judge"
        );
    }

    #[test]
    fn geometry_flags_collinear_and_empty_sectors() {
        let pairs: Vec<Pair> = (1..8)
            .map(|i| Pair {
                radar: [i as f64 * 2.0, 0.01 * i as f64],
                lidar: [0.0, 0.0],
            })
            .collect();
        let g = geometry(&pairs, 15.0);
        assert!(g.spread_ratio < 0.01);
        assert_eq!(g.warnings.len(), 1);
        assert!(g.empty_sectors.iter().any(|s| s.starts_with("far left")));
        assert!(!g.empty_sectors.iter().any(|s| s.starts_with("near centre")));
    }
}
