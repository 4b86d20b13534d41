//! 2D rigid registration: the extrinsic p_L = R(yaw) p_R + t from radar/LiDAR pairs.
//!
//! Kabsch by SVD. With centred points q'_i (radar) and p'_i (LiDAR) and weights w_i, the
//! cross-covariance H = Σ w_i q'_i p'_iᵀ = U S Vᵀ. Σ w_i ‖p'_i − R q'_i‖² is minimised over
//! rotations by maximising tr(R H); for R = V D Uᵀ this is tr(D S), largest for D = I, but
//! V Uᵀ is a reflection when det(V Uᵀ) = −1. The best proper rotation then flips the axis of
//! the smaller singular value: R = V diag(1, det(V Uᵀ)) Uᵀ. The paper's "R = UV" abbreviates
//! this (its W is Hᵀ, which swaps the roles of U and V).

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// One correspondence: the fiducial in the radar frame and in the LiDAR frame (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pair {
    pub radar: [f64; 2],
    pub lidar: [f64; 2],
}

/// Radar → LiDAR transform: p_L = R(yaw) p_R + (x, y).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Extrinsic {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

impl Extrinsic {
    pub fn apply(&self, q: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            c * q[0] - s * q[1] + self.x_m,
            s * q[0] + c * q[1] + self.y_m,
        ]
    }

    /// LiDAR point → radar frame.
    pub fn apply_inverse(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        let (dx, dy) = (p[0] - self.x_m, p[1] - self.y_m);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Homogeneous 3×3 matrix, row-major.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let (s, c) = self.yaw_rad.sin_cos();
        [[c, -s, self.x_m], [s, c, self.y_m], [0.0, 0.0, 1.0]]
    }

    /// Distance moved by a point at `reach` metres from the radar: a single error figure for
    /// comparing two extrinsics.
    pub fn error_to(&self, other: &Extrinsic, reach: f64) -> (f64, f64) {
        let dt = (self.x_m - other.x_m).hypot(self.y_m - other.y_m);
        let dyaw = crate::calib::wrap_pi(self.yaw_rad - other.yaw_rad);
        (dt, dyaw.abs() * reach.max(0.0) + dt)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    #[error("{got} correspondence(s): at least 3 are needed")]
    TooFewPairs { got: usize },
    #[error("correspondence {index} has a non-finite coordinate")]
    NonFinite { index: usize },
    #[error("degenerate correspondences: {detail}")]
    Degenerate { detail: String },
    #[error("weights must be finite and non-negative with a positive sum")]
    BadWeights,
    #[error("RANSAC found no consensus of at least {needed} pairs within {threshold_m} m")]
    NoConsensus { needed: usize, threshold_m: f64 },
}

pub(crate) fn check_pairs(pairs: &[Pair]) -> Result<(), CalibError> {
    if pairs.len() < 3 {
        return Err(CalibError::TooFewPairs { got: pairs.len() });
    }
    if let Some(i) = pairs
        .iter()
        .position(|p| !p.radar.iter().chain(&p.lidar).all(|v| v.is_finite()))
    {
        return Err(CalibError::NonFinite { index: i });
    }
    Ok(())
}

/// Least-squares extrinsic (unweighted Kabsch).
pub fn kabsch(pairs: &[Pair]) -> Result<Extrinsic, CalibError> {
    kabsch_weighted(pairs, &vec![1.0; pairs.len()])
}

pub fn kabsch_weighted(pairs: &[Pair], weights: &[f64]) -> Result<Extrinsic, CalibError> {
    check_pairs(pairs)?;
    if weights.len() != pairs.len() || weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
        return Err(CalibError::BadWeights);
    }
    let wsum: f64 = weights.iter().sum();
    if wsum <= 0.0 {
        return Err(CalibError::BadWeights);
    }
    let mut mq = Vector2::zeros();
    let mut mp = Vector2::zeros();
    for (p, w) in pairs.iter().zip(weights) {
        mq += Vector2::from(p.radar) * *w;
        mp += Vector2::from(p.lidar) * *w;
    }
    mq /= wsum;
    mp /= wsum;
    let mut h = Matrix2::zeros();
    let mut spread = 0.0;
    for (p, w) in pairs.iter().zip(weights) {
        let q = Vector2::from(p.radar) - mq;
        let l = Vector2::from(p.lidar) - mp;
        h += q * l.transpose() * *w;
        spread += w * q.norm_squared();
    }
    if spread / wsum < 1e-6 {
        return Err(CalibError::Degenerate {
            detail: "all radar positions coincide: the rotation is undetermined".into(),
        });
    }
    let svd = h.svd(true, true);
    let u = svd.u.expect("requested");
    let v = svd.v_t.expect("requested").transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix2::new(1.0, 0.0, 0.0, d) * u.transpose();
    let t = mp - r * mq;
    Ok(Extrinsic {
        x_m: t[0],
        y_m: t[1],
        yaw_rad: r[(1, 0)].atan2(r[(0, 0)]),
    })
}

/// Euclidean residual of every pair in the LiDAR frame (m).
pub fn residuals(ext: &Extrinsic, pairs: &[Pair]) -> Vec<f64> {
    pairs
        .iter()
        .map(|p| {
            let q = ext.apply(p.radar);
            (q[0] - p.lidar[0]).hypot(q[1] - p.lidar[1])
        })
        .collect()
}

/// Root-mean-square of the residuals (m); 0 for no pairs.
pub fn rmse(ext: &Extrinsic, pairs: &[Pair]) -> f64 {
    if pairs.is_empty() {
        return 0.0;
    }
    (residuals(ext, pairs).iter().map(|r| r * r).sum::<f64>() / pairs.len() as f64).sqrt()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Exact pairs: each radar point and its image under `ext`.
    pub(crate) fn pairs_for(ext: &Extrinsic, radar: &[[f64; 2]]) -> Vec<Pair> {
        radar
            .iter()
            .map(|&q| Pair {
                radar: q,
                lidar: ext.apply(q),
            })
            .collect()
    }

    #[test]
    fn recovers_random_transforms_exactly() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        for _ in 0..200 {
            let truth = Extrinsic {
                x_m: rng.random_range(-5.0..5.0),
                y_m: rng.random_range(-5.0..5.0),
                yaw_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            };
            let radar: Vec<[f64; 2]> = (0..9)
                .map(|_| [rng.random_range(1.0..15.0), rng.random_range(-8.0..8.0)])
                .collect();
            let est = kabsch(&pairs_for(&truth, &radar)).unwrap();
            assert!((est.x_m - truth.x_m).abs() < 1e-9 && (est.y_m - truth.y_m).abs() < 1e-9);
            assert!(crate::calib::wrap_pi(est.yaw_rad - truth.yaw_rad).abs() < 1e-12);
        }
    }

    /// LiDAR points that are a mirror image of the radar's make the unconstrained orthogonal
    /// fit a reflection; the result must still be the best rotation, checked by brute force.
    #[test]
    fn reflection_case_gives_the_best_proper_rotation() {
        let radar = [[1.0, 0.2], [3.0, -1.0], [5.0, 2.5], [2.0, 4.0], [7.0, -3.0]];
        let pairs: Vec<Pair> = radar
            .iter()
            .map(|&[x, y]| Pair {
                radar: [x, y],
                lidar: [x + 0.5, -y],
            })
            .collect();
        let h_det = {
            let mq = radar
                .iter()
                .fold([0.0, 0.0], |a, q| [a[0] + q[0] / 5.0, a[1] + q[1] / 5.0]);
            let mut h = Matrix2::zeros();
            for p in &pairs {
                let q = Vector2::new(p.radar[0] - mq[0], p.radar[1] - mq[1]);
                let l = Vector2::new(p.lidar[0] - mq[0] - 0.5, p.lidar[1] + mq[1]);
                h += q * l.transpose();
            }
            let svd = h.svd(true, true);
            (svd.v_t.unwrap().transpose() * svd.u.unwrap().transpose()).determinant()
        };
        assert!(h_det < 0.0, "the fixture must trigger the reflection case");
        let est = kabsch(&pairs).unwrap();
        let cost = |yaw: f64| {
            let e = Extrinsic {
                x_m: 0.0,
                y_m: 0.0,
                yaw_rad: yaw,
            };
            // Best translation for this yaw: centroid difference.
            let n = pairs.len() as f64;
            let (mut dx, mut dy) = (0.0, 0.0);
            for p in &pairs {
                let q = e.apply(p.radar);
                dx += (p.lidar[0] - q[0]) / n;
                dy += (p.lidar[1] - q[1]) / n;
            }
            rmse(
                &Extrinsic {
                    x_m: dx,
                    y_m: dy,
                    yaw_rad: yaw,
                },
                &pairs,
            )
        };
        let brute = (0..360_000)
            .map(|i| -std::f64::consts::PI + i as f64 * 2.0 * std::f64::consts::PI / 360_000.0)
            .min_by(|a, b| cost(*a).total_cmp(&cost(*b)))
            .unwrap();
        assert!(
            crate::calib::wrap_pi(est.yaw_rad - brute).abs() < 1e-4,
            "{} vs {brute}",
            est.yaw_rad
        );
        assert!(rmse(&est, &pairs) <= cost(brute) + 1e-9);
    }

    #[test]
    fn matches_the_closed_form_on_a_hand_worked_square() {
        // Square (±1, ±1); two opposite LiDAR corners pushed by ±e along x. By hand:
        // Σ (q × p) = −2e, Σ q·p = 8 + 2e, so yaw = atan2(−2e, 8 + 2e) and t = 0.
        let e = 0.1;
        let q = [[1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0]];
        let d = [[e, 0.0], [-e, 0.0], [0.0, 0.0], [0.0, 0.0]];
        let pairs: Vec<Pair> = q
            .iter()
            .zip(&d)
            .map(|(q, d)| Pair {
                radar: *q,
                lidar: [q[0] + d[0], q[1] + d[1]],
            })
            .collect();
        let est = kabsch(&pairs).unwrap();
        let yaw = (-2.0 * e).atan2(8.0 + 2.0 * e);
        assert!((est.yaw_rad - yaw).abs() < 1e-12);
        assert!(est.x_m.abs() < 1e-12 && est.y_m.abs() < 1e-12);
    }

    /// The homogeneous matrix the exports write moves a point as `apply` does, and `apply_inverse`
    /// undoes it.
    #[test]
    fn the_matrix_and_the_inverse_are_the_same_transform() {
        let e = Extrinsic {
            x_m: 1.25,
            y_m: -0.5,
            yaw_rad: 0.6,
        };
        let m = e.matrix();
        assert_eq!(m[2], [0.0, 0.0, 1.0]);
        for q in [[0.0, 0.0], [3.0, -1.0], [-2.5, 4.0]] {
            let h = [q[0], q[1], 1.0];
            let row = |r: usize| (0..3).map(|k| m[r][k] * h[k]).sum::<f64>();
            let p = e.apply(q);
            assert!((row(0) - p[0]).abs() < 1e-12 && (row(1) - p[1]).abs() < 1e-12);
            let back = e.apply_inverse(p);
            assert!((back[0] - q[0]).abs() < 1e-12 && (back[1] - q[1]).abs() < 1e-12);
        }
        // A quarter turn: x → y, y → −x.
        let r = Extrinsic {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        }
        .matrix();
        assert!((r[0][1] + 1.0).abs() < 1e-12 && (r[1][0] - 1.0).abs() < 1e-12);
    }

    /// The error between two extrinsics: the translation apart, and how far a point `reach`
    /// away moves (translation plus yaw × reach), the yaw wrapped.
    #[test]
    fn error_to_adds_the_yaw_lever_to_the_translation() {
        let a = Extrinsic {
            x_m: 1.0,
            y_m: 2.0,
            yaw_rad: 3.1,
        };
        let b = Extrinsic {
            x_m: 4.0,
            y_m: 6.0,
            yaw_rad: -3.1,
        };
        let (dt, moved) = a.error_to(&b, 10.0);
        assert!((dt - 5.0).abs() < 1e-12);
        // 3.1 − (−3.1) = 6.2 rad wraps to 6.2 − 2π = −0.0832 rad.
        let dyaw = 2.0 * std::f64::consts::PI - 6.2;
        assert!((moved - (5.0 + 10.0 * dyaw)).abs() < 1e-12, "{moved}");
        assert_eq!(a.error_to(&b, -1.0).1, 5.0);
    }

    /// A weight is a multiplicity: weights (3, 1, 2, 1, 1) fit as the pairs repeated that often,
    /// on noisy pairs where the weights move the result.
    #[test]
    fn weights_count_as_repeated_pairs() {
        let e = Extrinsic {
            x_m: 0.4,
            y_m: -1.1,
            yaw_rad: 0.3,
        };
        let radar = [[2.0, 1.0], [5.0, -2.0], [8.0, 3.0], [4.0, 4.0], [9.0, -1.0]];
        let mut pairs = pairs_for(&e, &radar);
        for (k, p) in pairs.iter_mut().enumerate() {
            p.lidar[0] += 0.05 * (k as f64 - 2.0);
            p.lidar[1] -= 0.03 * (k as f64 * k as f64 - 3.0);
        }
        let w = [3.0, 1.0, 2.0, 1.0, 1.0];
        let repeated: Vec<Pair> = pairs
            .iter()
            .zip(w)
            .flat_map(|(p, n)| std::iter::repeat_n(*p, n as usize))
            .collect();
        let (a, b) = (
            kabsch_weighted(&pairs, &w).unwrap(),
            kabsch(&repeated).unwrap(),
        );
        assert!((a.x_m - b.x_m).abs() < 1e-12 && (a.y_m - b.y_m).abs() < 1e-12);
        assert!((a.yaw_rad - b.yaw_rad).abs() < 1e-12);
        let u = kabsch(&pairs).unwrap();
        assert!((u.x_m - a.x_m).abs() > 1e-3, "the weights must matter here");
    }

    /// Radar positions within a millimetre of each other (mean squared spread under 1e-6 m²)
    /// leave the rotation undetermined.
    #[test]
    fn positions_a_millimetre_apart_are_degenerate() {
        let radar = [[3.0, 1.0], [3.0008, 1.0], [3.0, 1.0008]];
        let pairs = pairs_for(&Extrinsic::default(), &radar);
        assert!(matches!(kabsch(&pairs), Err(CalibError::Degenerate { .. })));
        let wider = [[3.0, 1.0], [3.002, 1.0], [3.0, 1.002]];
        assert!(kabsch(&pairs_for(&Extrinsic::default(), &wider)).is_ok());
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = Pair {
            radar: [1.0, 1.0],
            lidar: [2.0, 2.0],
        };
        assert_eq!(kabsch(&[p, p]), Err(CalibError::TooFewPairs { got: 2 }));
        assert!(matches!(
            kabsch(&[p, p, p]),
            Err(CalibError::Degenerate { .. })
        ));
        let mut bad = vec![
            p,
            Pair {
                radar: [2.0, 0.0],
                lidar: [0.0, 1.0],
            },
            Pair {
                radar: [0.0, 5.0],
                lidar: [3.0, 1.0],
            },
        ];
        bad[1].lidar[0] = f64::NAN;
        assert_eq!(kabsch(&bad), Err(CalibError::NonFinite { index: 1 }));
    }
}
