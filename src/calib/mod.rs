//! Extrinsic calibration from radar/LiDAR fiducial pairs: Kabsch, RANSAC, the weighted polar
//! refinement, the paper's evaluation protocol, and one `solve` that runs them as asked.

pub mod array;
pub mod associate;
pub mod evaluate;
pub mod kabsch;
pub mod robust;
pub mod walk;

pub use kabsch::{CalibError, Extrinsic, Pair, kabsch, rmse};

use serde::{Deserialize, Serialize};

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a - t * (a / t).round();
    if r <= -std::f64::consts::PI { r + t } else { r }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Kabsch on every pair (the paper).
    Kabsch,
    /// RANSAC, then Kabsch on the inliers.
    #[default]
    Robust,
    /// RANSAC, then the weighted polar refinement on the inliers.
    Weighted,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct SolveOptions {
    pub method: Method,
    /// RANSAC inlier threshold (m).
    pub inlier_threshold_m: f64,
    pub noise: robust::NoiseModel,
    pub estimate_range_bias: bool,
    /// The paper's protocol: train size and repeats (skipped when there are too few pairs).
    pub protocol_train: usize,
    pub protocol_repeats: usize,
    pub seed: u64,
    /// Farthest fiducial range, for the field-of-view guidance (m).
    pub max_range_m: f64,
    /// Estimate the radar's receiver gains and phases with the extrinsic, from the positions'
    /// array responses (see [`array`]); the azimuths are re-derived with the result.
    pub calibrate_array: bool,
    /// The prior on the correction to the radar's factory calibration, when it has one.
    pub array_prior: array::ArrayPrior,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            method: Method::Robust,
            inlier_threshold_m: 0.1,
            noise: robust::NoiseModel::default(),
            estimate_range_bias: false,
            protocol_train: 6,
            protocol_repeats: 50,
            seed: 0,
            max_range_m: 15.0,
            calibrate_array: false,
            array_prior: array::ArrayPrior::default(),
        }
    }
}

/// Most protocol repeats: the paper's protocol uses 50 and the spread of the test RMSE
/// settles long before this, while each repeat costs a Kabsch solve.
pub const MAX_PROTOCOL_REPEATS: usize = 10_000;

impl SolveOptions {
    /// Each option within a physically meaningful range, named with that range when not, so
    /// that no option makes a solve's cost unbounded.
    pub fn validate(&self) -> Result<(), String> {
        let within = |name: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if v.is_finite() && v > lo && v <= hi {
                Ok(())
            } else {
                Err(format!("{name} must be in ({lo}, {hi}] {unit}, not {v}"))
            }
        };
        within(
            "inlier_threshold_m",
            self.inlier_threshold_m,
            0.0,
            10.0,
            "m",
        )?;
        within("max_range_m", self.max_range_m, 0.0, 1000.0, "m")?;
        within(
            "noise.sigma_range_m",
            self.noise.sigma_range_m,
            0.0,
            10.0,
            "m",
        )?;
        within(
            "noise.sigma_azimuth_rad",
            self.noise.sigma_azimuth_rad,
            0.0,
            std::f64::consts::PI,
            "rad",
        )?;
        within(
            "noise.sigma_lidar_m",
            self.noise.sigma_lidar_m,
            0.0,
            10.0,
            "m",
        )?;
        within(
            "array_prior.phase_rad",
            self.array_prior.phase_rad,
            0.0,
            std::f64::consts::PI,
            "rad",
        )?;
        within(
            "array_prior.gain_db",
            self.array_prior.gain_db,
            0.0,
            20.0,
            "dB",
        )?;
        if self.calibrate_array && self.estimate_range_bias {
            return Err(
                "calibrate_array and estimate_range_bias cannot be combined: the array \
                 self-calibration takes the ranges as measured"
                    .into(),
            );
        }
        if self.protocol_train > 1000 {
            return Err(format!(
                "protocol_train must be at most 1000 (below 3 skips the protocol), not {}",
                self.protocol_train
            ));
        }
        if !(1..=MAX_PROTOCOL_REPEATS).contains(&self.protocol_repeats) {
            return Err(format!(
                "protocol_repeats must be 1–{MAX_PROTOCOL_REPEATS}, not {}",
                self.protocol_repeats
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Solution {
    pub method: Method,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub matrix: [[f64; 3]; 3],
    /// RMSE over the inliers (m).
    pub rmse_m: f64,
    /// Residual of every pair under the solution (m), outliers included.
    pub residuals_m: Vec<f64>,
    pub inliers: Vec<usize>,
    /// Covariance of (x, y, yaw[, range bias]) under the noise model, from the weighted
    /// refinement of the inliers (computed for every method).
    pub covariance: Vec<Vec<f64>>,
    pub range_bias_m: Option<f64>,
    pub protocol: Option<evaluate::Protocol>,
    pub leave_one_out_m: Option<Vec<f64>>,
    pub geometry: evaluate::Geometry,
    /// The array self-calibration, when asked for: both fits, the one chosen and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub array: Option<array::ArrayCalibration>,
}

/// Solves for the extrinsic with the chosen method and reports everything a station needs to
/// judge it.
pub fn solve(pairs: &[Pair], opt: &SolveOptions) -> Result<Solution, CalibError> {
    kabsch::check_pairs(pairs)?;
    let geometry = check_spread(pairs, opt)?;
    let (start, inliers) = match opt.method {
        Method::Kabsch => (kabsch(pairs)?, (0..pairs.len()).collect::<Vec<_>>()),
        Method::Robust | Method::Weighted => {
            let c = robust::ransac(pairs, opt.inlier_threshold_m, opt.seed)?;
            (c.extrinsic, c.inliers)
        }
    };
    let inlier_pairs: Vec<Pair> = inliers.iter().map(|&i| pairs[i]).collect();
    let refined =
        robust::refine_weighted(&inlier_pairs, &start, &opt.noise, opt.estimate_range_bias)?;
    let (ext, bias) = if opt.method == Method::Weighted {
        (refined.extrinsic, refined.range_bias_m)
    } else {
        (start, None)
    };
    // None when there are too few inliers for the train size, or the size is below 3.
    let protocol = evaluate::protocol(
        &inlier_pairs,
        opt.protocol_train,
        opt.protocol_repeats,
        opt.seed,
    )
    .ok();
    let leave_one_out_m = (inlier_pairs.len() >= 4)
        .then(|| evaluate::leave_one_out(&inlier_pairs).ok())
        .flatten();
    let corrected: Vec<Pair> = match bias {
        Some(b) => pairs
            .iter()
            .map(|p| {
                let r = p.radar[0].hypot(p.radar[1]);
                let s = (r - b) / r.max(1e-9);
                Pair {
                    radar: [p.radar[0] * s, p.radar[1] * s],
                    lidar: p.lidar,
                }
            })
            .collect(),
        None => pairs.to_vec(),
    };
    let inlier_corrected: Vec<Pair> = inliers.iter().map(|&i| corrected[i]).collect();
    Ok(Solution {
        method: opt.method,
        x_m: ext.x_m,
        y_m: ext.y_m,
        yaw_rad: ext.yaw_rad,
        matrix: ext.matrix(),
        rmse_m: rmse(&ext, &inlier_corrected),
        residuals_m: kabsch::residuals(&ext, &corrected),
        inliers,
        covariance: refined.covariance,
        range_bias_m: bias,
        protocol,
        leave_one_out_m,
        geometry,
        array: None,
    })
}

/// The positions' geometry, refused when they lie on a line.
fn check_spread(pairs: &[Pair], opt: &SolveOptions) -> Result<evaluate::Geometry, CalibError> {
    let geometry = evaluate::geometry(pairs, opt.max_range_m);
    if geometry.spread_ratio < evaluate::COLLINEAR_ERROR {
        return Err(CalibError::Degenerate {
            detail: format!(
                "positions are collinear (spread ratio {:.4}); place the fiducial off the line",
                geometry.spread_ratio
            ),
        });
    }
    Ok(geometry)
}

/// [`solve`] with array self-calibration: the joint fit over the positions whose ranges agree
/// with one radar place (a correction to `factory`, the calibration the responses already had
/// divided out, when given); every azimuth is re-derived with the chosen fit's calibration
/// and the solve reruns on the re-derived pairs for its inliers, protocol and residuals, its
/// extrinsic and covariance the chosen fit's (refitted once over those inliers when they
/// differ).
pub fn solve_with_array(
    pairs: &[array::ArrayPair],
    factory: Option<&[crate::radar::config::RxCalibration]>,
    opt: &SolveOptions,
) -> Result<Solution, CalibError> {
    let plain: Vec<Pair> = pairs.iter().map(|p| p.pair).collect();
    kabsch::check_pairs(&plain)?;
    check_spread(&plain, opt)?;
    // Inliers by range alone at first: an uncalibrated array's azimuths can be off by tens of
    // degrees, which the fit corrects, its ranges not; then those of the solve on the
    // re-derived azimuths, refitted when they differ.
    let mut members: Vec<usize> = match opt.method {
        Method::Kabsch => (0..pairs.len()).collect(),
        Method::Robust | Method::Weighted => {
            array::range_consensus(pairs, opt.inlier_threshold_m, opt.seed)?
        }
    };
    let noise = array::GeometryNoise {
        sigma_lidar_m: opt.noise.sigma_lidar_m,
        sigma_range_m: opt.noise.sigma_range_m,
    };
    let mut rounds = 0;
    let (mut cal, azimuths, corrected, mut sol) = loop {
        rounds += 1;
        let inliers: Vec<array::ArrayPair> = members.iter().map(|&i| pairs[i].clone()).collect();
        let subset: Vec<Pair> = inliers.iter().map(|p| p.pair).collect();
        let start = kabsch(&subset)?;
        let cal = array::self_calibrate(&inliers, &start, noise, factory, &opt.array_prior)?;
        let correction = cal.correction();
        let mut azimuths = Vec::with_capacity(pairs.len());
        for (i, p) in pairs.iter().enumerate() {
            azimuths.push(
                p.response
                    .azimuth(&correction)
                    .ok_or(CalibError::NonFinite { index: i })?,
            );
        }
        let corrected = array::rederived(pairs, &azimuths);
        let sol = solve(&corrected, opt)?;
        if sol.inliers == members || rounds == 2 {
            break (cal, azimuths, corrected, sol);
        }
        members = sol.inliers.clone();
    };
    cal.azimuths_rad = azimuths;
    let fit = cal.chosen_fit();
    let ext = Extrinsic {
        x_m: fit.x_m,
        y_m: fit.y_m,
        yaw_rad: fit.yaw_rad,
    };
    let inlier_pairs: Vec<Pair> = sol.inliers.iter().map(|&i| corrected[i]).collect();
    sol.x_m = ext.x_m;
    sol.y_m = ext.y_m;
    sol.yaw_rad = ext.yaw_rad;
    sol.matrix = ext.matrix();
    sol.rmse_m = rmse(&ext, &inlier_pairs);
    sol.residuals_m = kabsch::residuals(&ext, &corrected);
    sol.covariance = fit.covariance.clone();
    sol.array = Some(cal);
    Ok(sol)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pairs(radar: &[[f64; 2]], ext: &Extrinsic) -> Vec<Pair> {
        kabsch::tests::pairs_for(ext, radar)
    }

    const EXT: Extrinsic = Extrinsic {
        x_m: 1.5,
        y_m: -0.3,
        yaw_rad: 0.2,
    };

    #[test]
    fn too_few_and_non_finite_pairs_are_named() {
        let p = pairs(&[[3.0, 0.0], [5.0, 1.0]], &EXT);
        assert!(matches!(
            solve(&p, &SolveOptions::default()),
            Err(CalibError::TooFewPairs { got: 2 })
        ));
        let mut p = pairs(&[[3.0, 0.0], [5.0, 1.0], [4.0, -2.0]], &EXT);
        p[2].lidar[1] = f64::NAN;
        assert!(matches!(
            solve(&p, &SolveOptions::default()),
            Err(CalibError::NonFinite { index: 2 })
        ));
    }

    #[test]
    fn collinear_positions_are_degenerate() {
        let line: Vec<[f64; 2]> = (0..6).map(|k| [2.0 + k as f64, 0.5 * k as f64]).collect();
        for method in [Method::Kabsch, Method::Robust, Method::Weighted] {
            let opt = SolveOptions {
                method,
                ..SolveOptions::default()
            };
            match solve(&pairs(&line, &EXT), &opt) {
                Err(CalibError::Degenerate { detail }) => {
                    assert!(detail.contains("collinear"), "{detail}")
                }
                other => panic!("{method:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn pairs_no_rigid_motion_explains_have_no_consensus() {
        // LiDAR points scattered with no relation to the radar's: no two-pair hypothesis
        // gathers a third pair within 5 cm.
        let radar = [[3.0, 0.0], [5.0, 2.0], [7.0, -1.5], [4.0, -3.0], [9.0, 3.0]];
        let lidar = [
            [0.0, 9.0],
            [-4.0, 1.0],
            [2.0, 2.0],
            [8.0, -6.0],
            [-1.0, -7.0],
        ];
        let p: Vec<Pair> = radar
            .iter()
            .zip(lidar)
            .map(|(&radar, lidar)| Pair { radar, lidar })
            .collect();
        let opt = SolveOptions {
            inlier_threshold_m: 0.05,
            ..SolveOptions::default()
        };
        assert!(
            matches!(
                solve(&p, &opt),
                Err(CalibError::NoConsensus { needed: 3, threshold_m }) if threshold_m == 0.05
            ),
            "{:?}",
            solve(&p, &opt)
        );
        // The paper's plain Kabsch has no consensus to find: it fits, badly, and says so.
        let sol = solve(
            &p,
            &SolveOptions {
                method: Method::Kabsch,
                ..opt
            },
        )
        .unwrap();
        assert!(sol.rmse_m > 1.0, "{}", sol.rmse_m);
    }

    #[test]
    fn bad_weights_and_noise_models_are_refused() {
        let p = pairs(&[[3.0, 0.0], [5.0, 2.0], [7.0, -1.5], [4.0, -3.0]], &EXT);
        for w in [
            vec![1.0, -1.0, 1.0, 1.0],
            vec![1.0, f64::NAN, 1.0, 1.0],
            vec![0.0; 4],
            vec![1.0; 3],
        ] {
            assert!(
                matches!(kabsch::kabsch_weighted(&p, &w), Err(CalibError::BadWeights)),
                "{w:?}"
            );
        }
        for noise in [
            robust::NoiseModel {
                sigma_range_m: 0.0,
                ..Default::default()
            },
            robust::NoiseModel {
                sigma_azimuth_rad: f64::INFINITY,
                ..Default::default()
            },
            robust::NoiseModel {
                sigma_lidar_m: -0.01,
                ..Default::default()
            },
        ] {
            assert!(
                matches!(
                    robust::refine_weighted(&p, &EXT, &noise, false),
                    Err(CalibError::BadWeights)
                ),
                "{noise:?}"
            );
        }
    }

    #[test]
    fn a_refinement_that_cannot_constrain_every_parameter_is_degenerate() {
        // Three pairs at one place: translation and yaw cannot both be fitted.
        let p = pairs(&[[4.0, 1.0], [4.0, 1.0], [4.0, 1.0]], &EXT);
        match robust::refine_weighted(&p, &EXT, &robust::NoiseModel::default(), true) {
            Err(CalibError::Degenerate { detail }) => {
                assert!(detail.contains("singular"), "{detail}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn wrap_pi_maps_every_angle_into_the_half_open_interval() {
        use std::f64::consts::PI;
        for (a, want) in [
            (0.0, 0.0),
            (0.5, 0.5),
            (-0.5, -0.5),
            (PI, PI),
            (-PI, PI),
            (3.0 * PI, PI),
            (2.0 * PI + 0.25, 0.25),
            (-2.0 * PI - 0.25, -0.25),
            (7.0, 7.0 - 2.0 * PI),
            (-7.0, -7.0 + 2.0 * PI),
        ] {
            let w = wrap_pi(a);
            assert!((w - want).abs() < 1e-12, "wrap_pi({a}) = {w}, not {want}");
            assert!(w > -PI && w <= PI, "{a} → {w}");
        }
    }

    #[test]
    fn solve_options_are_held_to_their_ranges() {
        assert_eq!(SolveOptions::default().validate(), Ok(()));
        let bad: Vec<(&str, SolveOptions)> = vec![
            (
                "inlier_threshold_m",
                SolveOptions {
                    inlier_threshold_m: 0.0,
                    ..Default::default()
                },
            ),
            (
                "inlier_threshold_m",
                SolveOptions {
                    inlier_threshold_m: 10.5,
                    ..Default::default()
                },
            ),
            (
                "inlier_threshold_m",
                SolveOptions {
                    inlier_threshold_m: f64::NAN,
                    ..Default::default()
                },
            ),
            (
                "max_range_m",
                SolveOptions {
                    max_range_m: -1.0,
                    ..Default::default()
                },
            ),
            (
                "max_range_m",
                SolveOptions {
                    max_range_m: 1e4,
                    ..Default::default()
                },
            ),
            (
                "noise.sigma_range_m",
                SolveOptions {
                    noise: robust::NoiseModel {
                        sigma_range_m: 0.0,
                        ..Default::default()
                    },
                    ..Default::default()
                },
            ),
            (
                "noise.sigma_azimuth_rad",
                SolveOptions {
                    noise: robust::NoiseModel {
                        sigma_azimuth_rad: 4.0,
                        ..Default::default()
                    },
                    ..Default::default()
                },
            ),
            (
                "noise.sigma_lidar_m",
                SolveOptions {
                    noise: robust::NoiseModel {
                        sigma_lidar_m: f64::INFINITY,
                        ..Default::default()
                    },
                    ..Default::default()
                },
            ),
            (
                "protocol_train",
                SolveOptions {
                    protocol_train: 1001,
                    ..Default::default()
                },
            ),
            (
                "protocol_repeats",
                SolveOptions {
                    protocol_repeats: 0,
                    ..Default::default()
                },
            ),
            (
                "protocol_repeats",
                SolveOptions {
                    protocol_repeats: MAX_PROTOCOL_REPEATS + 1,
                    ..Default::default()
                },
            ),
        ];
        for (field, opt) in bad {
            let e = opt.validate().expect_err(field);
            assert!(e.starts_with(field), "{field}: {e}");
        }
        // The ends of each range that are in it.
        for opt in [
            SolveOptions {
                inlier_threshold_m: 10.0,
                ..Default::default()
            },
            SolveOptions {
                max_range_m: 1000.0,
                ..Default::default()
            },
            SolveOptions {
                protocol_train: 1000,
                ..Default::default()
            },
            SolveOptions {
                protocol_repeats: 1,
                ..Default::default()
            },
            SolveOptions {
                protocol_repeats: MAX_PROTOCOL_REPEATS,
                ..Default::default()
            },
        ] {
            assert_eq!(opt.validate(), Ok(()), "{opt:?}");
        }
    }

    /// The protocol runs when there are more inliers than its train size and that size is 3 or
    /// more; leave-one-out from 4 inliers.
    #[test]
    fn protocol_and_leave_one_out_run_when_there_are_enough_pairs() {
        let radar = [[3.0, 0.0], [5.0, 2.0], [7.0, -1.5], [4.0, -3.0], [9.0, 3.0]];
        let p = pairs(&radar, &EXT);
        let with = |train: usize| {
            solve(
                &p,
                &SolveOptions {
                    protocol_train: train,
                    ..SolveOptions::default()
                },
            )
            .unwrap()
        };
        assert_eq!(with(3).protocol.map(|pr| pr.train_size), Some(3));
        assert_eq!(with(4).protocol.map(|pr| pr.train_size), Some(4));
        assert!(with(5).protocol.is_none(), "train = all pairs");
        assert!(with(2).protocol.is_none(), "train below 3");
        assert_eq!(with(3).leave_one_out_m.map(|v| v.len()), Some(5));
        let four = solve(&p[..4], &SolveOptions::default()).unwrap();
        assert_eq!(four.leave_one_out_m.map(|v| v.len()), Some(4));
        let three = solve(&p[..3], &SolveOptions::default()).unwrap();
        assert!(three.leave_one_out_m.is_none());
    }

    /// A radar that reads every range 5 cm long: the weighted method estimates the bias and
    /// reports residuals of the corrected pairs; the others report no bias.
    #[test]
    fn the_weighted_method_estimates_a_range_bias_and_corrects_the_residuals() {
        let radar = [
            [3.0, 0.0],
            [5.0, 2.0],
            [7.0, -1.5],
            [4.0, -3.0],
            [9.0, 3.0],
            [11.0, -4.0],
        ];
        let bias = 0.05;
        let radar: [[f64; 2]; 6] = radar;
        let p: Vec<Pair> = radar
            .iter()
            .map(|&q| {
                let r = q[0].hypot(q[1]);
                let s = (r + bias) / r;
                Pair {
                    radar: [q[0] * s, q[1] * s],
                    lidar: EXT.apply(q),
                }
            })
            .collect();
        let opt = |method| SolveOptions {
            method,
            estimate_range_bias: true,
            ..SolveOptions::default()
        };
        let w = solve(&p, &opt(Method::Weighted)).unwrap();
        let b = w.range_bias_m.expect("bias estimated");
        assert!((b - bias).abs() < 1e-6, "bias {b}");
        assert!(
            (w.x_m - EXT.x_m).abs() < 1e-6 && wrap_pi(w.yaw_rad - EXT.yaw_rad).abs() < 1e-7,
            "{w:?}"
        );
        assert!(
            w.rmse_m < 1e-6 && w.residuals_m.iter().all(|r| *r < 1e-6),
            "{w:?}"
        );
        let k = solve(&p, &opt(Method::Robust)).unwrap();
        assert_eq!(k.range_bias_m, None);
        assert!(k.rmse_m > 1e-3, "uncorrected pairs fit exactly: {k:?}");
    }

    #[test]
    fn exact_pairs_solve_exactly_with_every_method() {
        let radar = [
            [3.0, 0.0],
            [5.0, 2.0],
            [7.0, -1.5],
            [4.0, -3.0],
            [9.0, 3.0],
            [11.0, -4.0],
        ];
        for method in [Method::Kabsch, Method::Robust, Method::Weighted] {
            let opt = SolveOptions {
                method,
                ..SolveOptions::default()
            };
            let s = solve(&pairs(&radar, &EXT), &opt).unwrap();
            assert!(
                (s.x_m - EXT.x_m).abs() < 1e-9
                    && (s.y_m - EXT.y_m).abs() < 1e-9
                    && wrap_pi(s.yaw_rad - EXT.yaw_rad).abs() < 1e-12,
                "{method:?}: {s:?}"
            );
            assert_eq!(s.inliers, (0..radar.len()).collect::<Vec<_>>());
            assert!(s.rmse_m < 1e-9 && s.residuals_m.iter().all(|r| *r < 1e-9));
        }
    }
}
