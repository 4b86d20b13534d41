//! Outlier rejection (RANSAC over correspondences) and the weighted refinement in the radar's
//! polar error terms, with the covariance of the result.

use super::kabsch::{CalibError, Extrinsic, Pair, check_pairs, kabsch, residuals};
use super::wrap_pi;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Consensus {
    pub extrinsic: Extrinsic,
    /// Indices of the pairs within the threshold of the final fit, ascending.
    pub inliers: Vec<usize>,
}

/// The SE(2) that maps two radar points onto two LiDAR points (least squares over both).
fn from_two(a: &Pair, b: &Pair) -> Option<Extrinsic> {
    let (qx, qy) = (b.radar[0] - a.radar[0], b.radar[1] - a.radar[1]);
    let (px, py) = (b.lidar[0] - a.lidar[0], b.lidar[1] - a.lidar[1]);
    if qx.hypot(qy) < 0.2 {
        return None;
    }
    let yaw = (qx * py - qy * px).atan2(qx * px + qy * py);
    let (s, c) = yaw.sin_cos();
    let mq = [
        (a.radar[0] + b.radar[0]) / 2.0,
        (a.radar[1] + b.radar[1]) / 2.0,
    ];
    let mp = [
        (a.lidar[0] + b.lidar[0]) / 2.0,
        (a.lidar[1] + b.lidar[1]) / 2.0,
    ];
    Some(Extrinsic {
        x_m: mp[0] - (c * mq[0] - s * mq[1]),
        y_m: mp[1] - (s * mq[0] + c * mq[1]),
        yaw_rad: yaw,
    })
}

/// RANSAC with two-pair hypotheses: exhaustive up to 60 pairs, else 3000 seeded draws. The
/// largest consensus (ties: smaller inlier error) is refitted by Kabsch until it is stable.
pub fn ransac(pairs: &[Pair], threshold_m: f64, seed: u64) -> Result<Consensus, CalibError> {
    check_pairs(pairs)?;
    let inliers = consensus::<2, _>(
        pairs.len(),
        Hypotheses {
            enumerate_up_to: 60,
            seed,
        },
        (threshold_m, 3),
        |[i, j]| from_two(&pairs[i], &pairs[j]),
        |inl| kabsch(&subset(pairs, inl)).map(Some),
        |e| residuals(e, pairs),
    )?;
    Ok(Consensus {
        extrinsic: kabsch(&subset(pairs, &inliers))?,
        inliers,
    })
}

fn subset(pairs: &[Pair], idx: &[usize]) -> Vec<Pair> {
    idx.iter().map(|&k| pairs[k]).collect()
}

/// How [`consensus`] draws its minimal samples of `K` items out of n: every one of them up to
/// `enumerate_up_to` items, else 3000 seeded draws (those that repeat an item dropped).
pub(crate) struct Hypotheses {
    pub enumerate_up_to: usize,
    pub seed: u64,
}

impl Hypotheses {
    fn draw<const K: usize>(&self, n: usize) -> Vec<[usize; K]> {
        let mut out = Vec::new();
        if n <= self.enumerate_up_to {
            if n < K {
                return out;
            }
            let mut c: [usize; K] = std::array::from_fn(|i| i);
            loop {
                out.push(c);
                if !super::evaluate::next_combination(&mut c, n) {
                    return out;
                }
            }
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(self.seed);
        for _ in 0..3000 {
            let c: [usize; K] = std::array::from_fn(|_| rng.random_range(0..n));
            if (0..K).all(|a| (a + 1..K).all(|b| c[a] != c[b])) {
                out.push(c);
            }
        }
        out
    }
}

/// Hypothesise and verify, shared by RANSAC over pairs and the array calibration's consensus
/// by range: each sample's model (`hypothesis`; `None`: degenerate) keeps the items whose
/// `residuals` are within `threshold`; the largest set wins (ties: the smaller sum of squared
/// residuals); it is refitted (`refit`; `Ok(None)`: cannot be, the set is kept) and re-derived
/// until it is stable, for at most 10 rounds. Fewer than `needed` items is `NoConsensus`.
pub(crate) fn consensus<const K: usize, M>(
    n: usize,
    draw: Hypotheses,
    (threshold, needed): (f64, usize),
    hypothesis: impl Fn([usize; K]) -> Option<M>,
    refit: impl Fn(&[usize]) -> Result<Option<M>, CalibError>,
    residuals: impl Fn(&M) -> Vec<f64>,
) -> Result<Vec<usize>, CalibError> {
    let score = |m: &M| {
        let r = residuals(m);
        let inl: Vec<usize> = (0..n).filter(|&k| r[k] <= threshold).collect();
        let err: f64 = inl.iter().map(|&k| r[k] * r[k]).sum();
        (inl, err)
    };
    let mut best: Option<(Vec<usize>, f64)> = None;
    for sample in draw.draw::<K>(n) {
        let Some(m) = hypothesis(sample) else {
            continue;
        };
        let (inl, err) = score(&m);
        let better = match &best {
            None => true,
            Some((b, be)) => inl.len() > b.len() || (inl.len() == b.len() && err < *be),
        };
        if better {
            best = Some((inl, err));
        }
    }
    let no_consensus = CalibError::NoConsensus {
        needed,
        threshold_m: threshold,
    };
    let mut inliers = best.map(|b| b.0).unwrap_or_default();
    for _ in 0..10 {
        if inliers.len() < needed {
            return Err(no_consensus);
        }
        let Some(m) = refit(&inliers)? else {
            return Ok(inliers);
        };
        let (next, _) = score(&m);
        if next == inliers {
            return Ok(inliers);
        }
        inliers = next;
    }
    if inliers.len() < needed {
        return Err(no_consensus);
    }
    Ok(inliers)
}

/// Measurement noise for the weighted refinement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default)]
pub struct NoiseModel {
    pub sigma_range_m: f64,
    pub sigma_azimuth_rad: f64,
    /// Isotropic noise of the LiDAR centroid (m), folded into the radar's polar terms.
    pub sigma_lidar_m: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            sigma_range_m: 0.01,
            sigma_azimuth_rad: 0.25f64.to_radians(),
            sigma_lidar_m: 0.01,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refined {
    pub extrinsic: Extrinsic,
    /// Estimated radar range bias (m), when requested.
    pub range_bias_m: Option<f64>,
    /// Covariance of (x, y, yaw[, bias]) under the noise model, row-major.
    pub covariance: Vec<Vec<f64>>,
    /// Σ whitened residual² / degrees of freedom: ≈ 1 when the noise model is right.
    pub chi2_per_dof: f64,
    pub iterations: usize,
}

/// Levenberg–Marquardt on whitened polar residuals (Δrange/σ_r, Δazimuth/σ_θ) from `start`.
pub fn refine_weighted(
    pairs: &[Pair],
    start: &Extrinsic,
    noise: &NoiseModel,
    estimate_range_bias: bool,
) -> Result<Refined, CalibError> {
    check_pairs(pairs)?;
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(noise.sigma_range_m)
        && ok(noise.sigma_azimuth_rad)
        && noise.sigma_lidar_m.is_finite()
        && noise.sigma_lidar_m >= 0.0)
    {
        return Err(CalibError::BadWeights);
    }
    let np = if estimate_range_bias { 4 } else { 3 };
    let measured: Vec<(f64, f64)> = pairs
        .iter()
        .map(|p| (p.radar[0].hypot(p.radar[1]), p.radar[1].atan2(p.radar[0])))
        .collect();
    let sig: Vec<(f64, f64)> = measured
        .iter()
        .map(|&(r, _)| {
            let sl2 = noise.sigma_lidar_m.powi(2);
            (
                (noise.sigma_range_m.powi(2) + sl2).sqrt(),
                (noise.sigma_azimuth_rad.powi(2) + sl2 / r.max(0.1).powi(2)).sqrt(),
            )
        })
        .collect();
    let resid = |x: &[f64]| -> DVector<f64> {
        let e = Extrinsic {
            x_m: x[0],
            y_m: x[1],
            yaw_rad: x[2],
        };
        let b = if estimate_range_bias { x[3] } else { 0.0 };
        let mut out = DVector::zeros(2 * pairs.len());
        for (i, p) in pairs.iter().enumerate() {
            let q = e.apply_inverse(p.lidar);
            let (r_hat, th_hat) = (q[0].hypot(q[1]), q[1].atan2(q[0]));
            out[2 * i] = (measured[i].0 - b - r_hat) / sig[i].0;
            out[2 * i + 1] = wrap_pi(measured[i].1 - th_hat) / sig[i].1;
        }
        out
    };
    let jac = |x: &[f64]| -> DMatrix<f64> {
        let mut j = DMatrix::zeros(2 * pairs.len(), np);
        for k in 0..np {
            let h = if k == 2 { 1e-7 } else { 1e-6 };
            let mut a = x.to_vec();
            let mut b = x.to_vec();
            a[k] += h;
            b[k] -= h;
            let d = (resid(&a) - resid(&b)) / (2.0 * h);
            j.set_column(k, &d);
        }
        j
    };
    let mut x = vec![start.x_m, start.y_m, start.yaw_rad];
    if estimate_range_bias {
        x.push(0.0);
    }
    let mut cost = resid(&x).norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < 100 && !converged {
        iterations += 1;
        let j = jac(&x);
        let e = resid(&x);
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &e;
        let mut accepted = None;
        while lambda < 1e10 {
            let mut a = jtj.clone();
            for k in 0..np {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(delta) = a.lu().solve(&(-&g)) else {
                break;
            };
            let cand: Vec<f64> = x.iter().zip(delta.iter()).map(|(a, d)| a + d).collect();
            let c = resid(&cand).norm_squared();
            if c < cost {
                accepted = Some((cand, c, delta.norm()));
                lambda = (lambda / 3.0).max(1e-12);
                break;
            }
            lambda *= 4.0;
        }
        match accepted {
            Some((cand, c, step)) => {
                converged = step < 1e-12 || (cost - c) < 1e-15 * cost.max(1e-300);
                x = cand;
                cost = c;
            }
            None => converged = true,
        }
    }
    let j = jac(&x);
    let jtj = j.transpose() * &j;
    let singular = || CalibError::Degenerate {
        detail:
            "the refinement's normal matrix is singular: positions do not constrain every parameter"
                .into(),
    };
    // Rank by the eigenvalues, not by whether an inverse comes out: a numerically singular
    // matrix still inverts, into a covariance of noise (negative variances).
    let eig = jtj.clone().symmetric_eigenvalues();
    let (lo, hi) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
        (lo.min(e), hi.max(e.abs()))
    });
    if lo.is_nan() || lo <= 1e-12 * hi {
        return Err(singular());
    }
    let cov = jtj.try_inverse().ok_or_else(singular)?;
    let dof = (2 * pairs.len()).saturating_sub(np).max(1);
    Ok(Refined {
        extrinsic: Extrinsic {
            x_m: x[0],
            y_m: x[1],
            yaw_rad: wrap_pi(x[2]),
        },
        range_bias_m: estimate_range_bias.then(|| x[3]),
        covariance: (0..np)
            .map(|r| (0..np).map(|c| cov[(r, c)]).collect())
            .collect(),
        chi2_per_dof: cost / dof as f64,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::StandardNormal;

    #[test]
    fn hypotheses_are_every_sample_once_or_seeded_draws_of_distinct_items() {
        let all = |n| {
            Hypotheses {
                enumerate_up_to: 20,
                seed: 1,
            }
            .draw::<3>(n)
        };
        let six = all(6);
        let mut want = Vec::new();
        for i in 0..6 {
            for j in i + 1..6 {
                for k in j + 1..6 {
                    want.push([i, j, k]);
                }
            }
        }
        assert_eq!(six, want);
        assert_eq!(all(3), [[0, 1, 2]]);
        assert!(all(2).is_empty());
        assert_eq!(all(20).len(), 1140);
        let drawn = all(21);
        assert!(drawn.len() > 2500 && drawn.len() < 3000, "{}", drawn.len());
        assert!(
            drawn
                .iter()
                .all(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        );
        assert!(drawn.iter().flatten().all(|&i| i < 21));
        assert!((0..21).all(|i| drawn.iter().flatten().any(|&k| k == i)));
        assert_eq!(drawn, all(21), "seeded");
        let other = Hypotheses {
            enumerate_up_to: 20,
            seed: 2,
        }
        .draw::<3>(21);
        assert_ne!(drawn, other);
    }

    fn positions() -> Vec<[f64; 2]> {
        let mut v = Vec::new();
        for r in [3.0, 7.0, 12.0] {
            for a in [-35f64, 0.0, 35.0] {
                let a = a.to_radians();
                v.push([r * a.cos(), r * a.sin()]);
            }
        }
        v
    }

    /// RANSAC's minimal sample: two pairs give the exact SE(2) (any yaw, any quadrant), and
    /// two radar points under 0.2 m apart give none (their bearing is too uncertain).
    #[test]
    fn two_pairs_give_the_exact_transform_unless_too_close() {
        for yaw in [-2.8, -1.2, 0.0, 0.7, 2.2] {
            let e = Extrinsic {
                x_m: 1.5,
                y_m: -0.7,
                yaw_rad: yaw,
            };
            let (qa, qb) = ([2.0, -1.0], [6.5, 2.5]);
            let a = Pair {
                radar: qa,
                lidar: e.apply(qa),
            };
            let b = Pair {
                radar: qb,
                lidar: e.apply(qb),
            };
            let got = from_two(&a, &b).unwrap();
            assert!((got.x_m - e.x_m).abs() < 1e-12 && (got.y_m - e.y_m).abs() < 1e-12);
            assert!(wrap_pi(got.yaw_rad - yaw).abs() < 1e-12, "{yaw}: {got:?}");
        }
        let near = |d: f64| {
            let e = Extrinsic::default();
            let (qa, qb) = ([3.0, 1.0], [3.0, 1.0 + d]);
            from_two(
                &Pair {
                    radar: qa,
                    lidar: e.apply(qa),
                },
                &Pair {
                    radar: qb,
                    lidar: e.apply(qb),
                },
            )
        };
        assert!(near(0.19).is_none());
        assert!(near(0.21).is_some());
    }

    #[test]
    fn ransac_rejects_two_of_nine_corrupted_pairs() {
        let truth = Extrinsic {
            x_m: 0.3,
            y_m: -0.2,
            yaw_rad: 0.4,
        };
        let mut pairs: Vec<Pair> = positions()
            .iter()
            .map(|&q| Pair {
                radar: q,
                lidar: truth.apply(q),
            })
            .collect();
        pairs[2].lidar[0] += 1.0;
        pairs[6].lidar[1] -= 1.0;
        let c = ransac(&pairs, 0.1, 1).unwrap();
        assert_eq!(c.inliers, vec![0, 1, 3, 4, 5, 7, 8]);
        assert!((c.extrinsic.x_m - 0.3).abs() < 1e-9 && (c.extrinsic.yaw_rad - 0.4).abs() < 1e-9);
        // The first hypotheses tried are the corrupted ones: a larger consensus must replace
        // them.
        let mut first_bad: Vec<Pair> = positions()
            .iter()
            .map(|&q| Pair {
                radar: q,
                lidar: truth.apply(q),
            })
            .collect();
        first_bad[0].lidar[0] += 1.0;
        first_bad[1].lidar[1] -= 1.0;
        let c = ransac(&first_bad, 0.1, 1).unwrap();
        assert_eq!(c.inliers, vec![2, 3, 4, 5, 6, 7, 8]);
        assert!((c.extrinsic.y_m + 0.2).abs() < 1e-9 && (c.extrinsic.yaw_rad - 0.4).abs() < 1e-9);
    }

    /// Two consensuses of four pairs each, one exact and one 1 mm noisy under another
    /// transform, the noisy one listed first: the one with the smaller inlier error is kept.
    #[test]
    fn a_tie_between_consensuses_goes_to_the_smaller_error() {
        let a = Extrinsic {
            x_m: 0.2,
            y_m: -0.1,
            yaw_rad: 0.3,
        };
        let b = Extrinsic {
            x_m: -2.0,
            y_m: 3.0,
            yaw_rad: -1.0,
        };
        let spots = [[3.0, -2.0], [6.0, 2.5], [9.0, -1.0], [4.5, 4.0]];
        let noisy = [
            [0.001, -0.0007],
            [-0.0008, 0.001],
            [0.0007, 0.0008],
            [-0.001, -0.0007],
        ];
        let mut pairs: Vec<Pair> = spots
            .iter()
            .zip(noisy)
            .map(|(&q, d)| {
                let l = b.apply(q);
                Pair {
                    radar: q,
                    lidar: [l[0] + d[0], l[1] + d[1]],
                }
            })
            .collect();
        pairs.extend(spots.iter().map(|&q| {
            let q = [q[0] + 1.5, -q[1]];
            Pair {
                radar: q,
                lidar: a.apply(q),
            }
        }));
        let c = ransac(&pairs, 0.1, 1).unwrap();
        assert_eq!(c.inliers, vec![4, 5, 6, 7]);
        assert!(
            (c.extrinsic.x_m - a.x_m).abs() < 1e-9
                && (c.extrinsic.yaw_rad - a.yaw_rad).abs() < 1e-9
        );
    }

    /// Over 60 pairs (a walk's hundreds) the hypotheses are seeded draws, not every pair of
    /// pairs: 80 pairs with 8 corrupted by a metre, the 72 good ones found exactly.
    #[test]
    fn ransac_over_many_pairs_draws_its_hypotheses() {
        let truth = Extrinsic {
            x_m: -0.6,
            y_m: 0.9,
            yaw_rad: -1.1,
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let mut pairs: Vec<Pair> = (0..80)
            .map(|_| {
                let q = [rng.random_range(2.0..12.0), rng.random_range(-5.0..5.0)];
                Pair {
                    radar: q,
                    lidar: truth.apply(q),
                }
            })
            .collect();
        let bad: Vec<usize> = (0..8).map(|k| 3 + 9 * k).collect();
        for &k in &bad {
            pairs[k].lidar[k % 2] += 1.0;
        }
        let c = ransac(&pairs, 0.1, 3).unwrap();
        let good: Vec<usize> = (0..80).filter(|k| !bad.contains(k)).collect();
        assert_eq!(c.inliers, good);
        assert!((c.extrinsic.x_m - truth.x_m).abs() < 1e-9);
        assert!(wrap_pi(c.extrinsic.yaw_rad - truth.yaw_rad).abs() < 1e-9);
    }

    /// Refines 400 seeded noisy sets of `positions()` (radar noise in range and azimuth, LiDAR
    /// noise isotropic where `noise` has any) and asserts each parameter's spread is within
    /// 30 % of the predicted standard deviation.
    /// The nine positions seen by the radar with `noise`'s range and azimuth errors (polar) and
    /// by a LiDAR at `truth` with its isotropic error, drawn from `rng` in that order.
    fn noisy_pairs(truth: &Extrinsic, noise: &NoiseModel, rng: &mut rand_pcg::Pcg64) -> Vec<Pair> {
        positions()
            .iter()
            .map(|&q| {
                let (r, a) = (q[0].hypot(q[1]), q[1].atan2(q[0]));
                let rn = r + noise.sigma_range_m * rng.sample::<f64, _>(StandardNormal);
                let an = a + noise.sigma_azimuth_rad * rng.sample::<f64, _>(StandardNormal);
                let mut lidar = truth.apply(q);
                if noise.sigma_lidar_m > 0.0 {
                    for v in &mut lidar {
                        *v += noise.sigma_lidar_m * rng.sample::<f64, _>(StandardNormal);
                    }
                }
                Pair {
                    radar: [rn * an.cos(), rn * an.sin()],
                    lidar,
                }
            })
            .collect()
    }

    fn assert_covariance_matches_spread(noise: &NoiseModel, seed: u64) {
        let truth = Extrinsic {
            x_m: 0.5,
            y_m: 0.1,
            yaw_rad: -0.2,
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let trials = 400;
        let mut sols = Vec::new();
        let mut predicted = None;
        let mut chi2 = 0.0;
        for _ in 0..trials {
            let pairs = noisy_pairs(&truth, noise, &mut rng);
            let start = kabsch(&pairs).unwrap();
            let r = refine_weighted(&pairs, &start, noise, false).unwrap();
            predicted = Some(r.covariance.clone());
            chi2 += r.chi2_per_dof / trials as f64;
            sols.push([r.extrinsic.x_m, r.extrinsic.y_m, r.extrinsic.yaw_rad]);
        }
        // With the noise model the data were drawn from, χ²/dof averages 1: 18 residuals, 3
        // parameters, so its mean over 400 solutions has σ = √(2/15)/20 ≈ 0.018; ±0.1 is 5σ.
        assert!((chi2 - 1.0).abs() < 0.1, "mean χ²/dof {chi2}");
        let cov = predicted.unwrap();
        for k in 0..3 {
            let mean = sols.iter().map(|s| s[k]).sum::<f64>() / trials as f64;
            let var = sols.iter().map(|s| (s[k] - mean).powi(2)).sum::<f64>() / (trials - 1) as f64;
            let ratio = (var / cov[k][k]).sqrt();
            assert!(
                (0.7..1.3).contains(&ratio),
                "parameter {k}: empirical/predicted std {ratio}"
            );
        }
    }

    #[test]
    fn refinement_covariance_matches_the_spread_of_solutions() {
        assert_covariance_matches_spread(
            &NoiseModel {
                sigma_range_m: 0.01,
                sigma_azimuth_rad: 0.5f64.to_radians(),
                sigma_lidar_m: 0.0,
            },
            3,
        );
    }

    /// With the LiDAR's error dominant (3 cm isotropic against a 0.1° radar azimuth), the
    /// polar weights carry it as σ_r² + σ_l² in range and σ_a² + σ_l²/r² in azimuth: the
    /// predicted standard deviations still match the spread of 400 seeded solutions within 30 %.
    #[test]
    fn refinement_covariance_carries_the_lidar_error() {
        assert_covariance_matches_spread(
            &NoiseModel {
                sigma_range_m: 0.002,
                sigma_azimuth_rad: 0.1f64.to_radians(),
                sigma_lidar_m: 0.03,
            },
            4,
        );
    }

    /// Levenberg–Marquardt from a start 1.8 m and 0.6 rad off (where an undamped step
    /// overshoots) reaches the minimum it reaches from the Kabsch start, in a counted number of
    /// iterations under its cap of 100.
    #[test]
    fn refinement_converges_from_a_poor_start() {
        let truth = Extrinsic {
            x_m: 0.5,
            y_m: 0.1,
            yaw_rad: -0.2,
        };
        let noise = NoiseModel {
            sigma_range_m: 0.01,
            sigma_azimuth_rad: 0.5f64.to_radians(),
            sigma_lidar_m: 0.0,
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
        let pairs = noisy_pairs(&truth, &noise, &mut rng);
        let near = refine_weighted(&pairs, &kabsch(&pairs).unwrap(), &noise, false).unwrap();
        let poor = Extrinsic {
            x_m: truth.x_m + 1.5,
            y_m: truth.y_m - 1.0,
            yaw_rad: truth.yaw_rad + 0.6,
        };
        let far = refine_weighted(&pairs, &poor, &noise, false).unwrap();
        for (a, b) in [
            (far.extrinsic.x_m, near.extrinsic.x_m),
            (far.extrinsic.y_m, near.extrinsic.y_m),
            (far.extrinsic.yaw_rad, near.extrinsic.yaw_rad),
        ] {
            assert!(
                (a - b).abs() < 1e-7,
                "{:?} vs {:?}",
                far.extrinsic,
                near.extrinsic
            );
        }
        for r in [&near, &far] {
            assert!(
                (1..100).contains(&r.iterations),
                "{} iterations",
                r.iterations
            );
        }
        assert!(far.iterations > near.iterations);
    }

    #[test]
    fn range_bias_is_estimated() {
        let truth = Extrinsic {
            x_m: -0.4,
            y_m: 0.25,
            yaw_rad: 0.15,
        };
        let pairs: Vec<Pair> = positions()
            .iter()
            .map(|&q| {
                let (r, a) = (q[0].hypot(q[1]), q[1].atan2(q[0]));
                let rb = r + 0.07;
                Pair {
                    radar: [rb * a.cos(), rb * a.sin()],
                    lidar: truth.apply(q),
                }
            })
            .collect();
        let start = kabsch(&pairs).unwrap();
        let r = refine_weighted(&pairs, &start, &NoiseModel::default(), true).unwrap();
        assert!(
            (r.range_bias_m.unwrap() - 0.07).abs() < 1e-6,
            "{:?}",
            r.range_bias_m
        );
        assert!((r.extrinsic.x_m + 0.4).abs() < 1e-6 && (r.extrinsic.yaw_rad - 0.15).abs() < 1e-7);
    }
}
