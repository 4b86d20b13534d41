//! Array self-calibration: the extrinsic and the receivers' gain and phase errors, estimated
//! jointly from the positions' array responses and LiDAR centroids.
//!
//! # Model
//! Position i: LiDAR centroid p_i = P_i + noise (P_i its true place, a nuisance parameter),
//! radar range r_i = |q_i| + noise and array response h_{i,m} = β_i c_m e^{j2πd·m·sin θ_i} +
//! noise, where q_i = R(ψ)ᵀ(P_i − t) is P_i in the radar frame, θ_i its azimuth, β_i a complex
//! scale (eliminated: it enters linearly), and c_m = e^{ℓ_m + jφ_m} receiver m's remaining error
//! (c_0 = 1, the reference). Weighted least squares over all of them is maximum likelihood for
//! Gaussian noise; the noise of the geometric terms (LiDAR, range) and of the responses are
//! each rescaled by variance-component estimation, so the covariance reflects the data, not
//! the configured noise model.
//!
//! # Identifiability
//! A phase error linear across the array, φ_m = b·m, moves sin θ by b/2πd at every azimuth;
//! a yaw moves θ itself. They differ only through 1/cos θ, so the linear part is separable
//! only over wide angles, with a precision set by the LiDAR centroids. The rest of the phases
//! shows in every response's shape. Two fits are therefore made: *full* (every phase free)
//! and *non-linear* (the phases' least-squares slope across the array held at 0, the yaw
//! absorbing the rest). The full fit is chosen when its yaw's mean square error, its variance
//! σ_F², is below the non-linear fit's, σ_N² + τ²: τ is the yaw bias a linear phase of the
//! size the measured non-linear phase scatter implies would leave (receiver errors taken as
//! independent from receiver to receiver, so the linear part of M of them has a slope of
//! variance s²/Σ(m − m̄)²). The fits' difference is not used: over narrow angles it is mostly
//! the full fit's own noise.
//!
//! # Starts
//! Large receiver errors (an array never calibrated) make the radar's own azimuths, and so the
//! ordinary solve's yaw, meaningless, and leave the non-linear model far from the data. The
//! full fit therefore also starts from what needs no azimuth: the radar's place trilaterated
//! from the ranges, and the yaw at which the responses, steering removed, are closest to one
//! receiver pattern shared by all positions.

use super::kabsch::{CalibError, Extrinsic, Pair};
use super::robust;
use crate::radar::array::ArrayResponse;
use crate::radar::config::RxCalibration;
use nalgebra::{DMatrix, DVector};
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One position: the radar and LiDAR points of the ordinary solve, and the radar's array
/// response there.
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayPair {
    pub pair: Pair,
    pub response: ArrayResponse,
}

/// A Gaussian prior on the correction to a factory calibration (used when one is given).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct ArrayPrior {
    /// Standard deviation of each receiver's phase correction (rad).
    pub phase_rad: f64,
    /// Standard deviation of each receiver's gain correction (dB).
    pub gain_db: f64,
}

impl Default for ArrayPrior {
    /// A factory calibration that drifted: a few degrees of phase, a fraction of a dB.
    fn default() -> Self {
        ArrayPrior {
            phase_rad: 5f64.to_radians(),
            gain_db: 1.0,
        }
    }
}

/// One of the two fits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct ArrayFit {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Standard deviations of x, y and yaw (m, m, rad).
    pub sigma_x_m: f64,
    pub sigma_y_m: f64,
    pub sigma_yaw_rad: f64,
    /// Covariance of (x, y, yaw), row-major.
    pub covariance: Vec<Vec<f64>>,
    /// Each receiver's estimated remaining error (receiver 0 the reference, 1∠0), and their
    /// standard deviations (gain as a factor, phase in rad).
    pub receivers: Vec<RxCalibration>,
    pub receivers_sigma: Vec<RxCalibration>,
    /// Σ whitened residual² over the degrees of freedom, after the noise rescaling.
    pub chi2_per_dof: f64,
    /// The yaw's standard deviation by the jackknife over positions (each left out once).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jackknife_sigma_yaw_rad: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ArrayModel {
    /// Every receiver phase estimated: the yaw is free of the array's linear phase.
    Full,
    /// The phases' linear part held at 0: the array's linear phase stays in the yaw.
    Nonlinear,
}

/// What array self-calibration found and chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct ArrayCalibration {
    /// The fit whose calibration re-derived the azimuths of the solution.
    pub chosen: ArrayModel,
    /// The calibration to put in the radar config's `rx_calibration` (the factory calibration,
    /// when given, times the chosen fit's correction), and its standard deviations.
    pub rx_calibration: Vec<RxCalibration>,
    pub rx_calibration_sigma: Vec<RxCalibration>,
    pub full: Option<ArrayFit>,
    pub nonlinear: ArrayFit,
    /// Root of each fit's estimated mean square yaw error (rad).
    pub rms_yaw_error_full_rad: Option<f64>,
    pub rms_yaw_error_nonlinear_rad: f64,
    /// Standard deviation of the yaw bias a linear phase would leave in the non-linear fit,
    /// from the receivers' non-linear phase scatter (rad).
    pub expected_linear_bias_rad: f64,
    /// Azimuths (LiDAR through the chosen extrinsic) the positions span (rad).
    pub azimuth_min_rad: f64,
    pub azimuth_max_rad: f64,
    /// Azimuth of every position re-derived with the chosen calibration (rad).
    pub azimuths_rad: Vec<f64>,
    pub warnings: Vec<String>,
}

/// Noise of the geometric terms before rescaling.
#[derive(Debug, Clone, Copy)]
pub struct GeometryNoise {
    pub sigma_lidar_m: f64,
    pub sigma_range_m: f64,
}

/// Fewest positions: 2 per position in the full fit's non-geometric unknowns would otherwise
/// leave the receivers' phases undetermined by the geometry.
pub const MIN_POSITIONS: usize = 4;
/// Most positions one solve fits jointly: the normal matrix grows as their square.
pub const MAX_POSITIONS: usize = 400;
/// Most receivers.
pub const MAX_RECEIVERS: usize = 64;

/// Estimates both fits, chooses by mean square yaw error, and re-derives every position's
/// azimuth with the chosen calibration. `start` is an extrinsic from the radar's own azimuths
/// (one start of several); `factory` the calibration the responses already had divided out.
pub fn self_calibrate(
    pairs: &[ArrayPair],
    start: &Extrinsic,
    noise: GeometryNoise,
    factory: Option<&[RxCalibration]>,
    prior: &ArrayPrior,
) -> Result<ArrayCalibration, CalibError> {
    let obs = observations(pairs)?;
    let m = obs[0].h.len();
    if let Some(f) = factory
        && f.len() != m
    {
        return Err(CalibError::Degenerate {
            detail: format!(
                "the factory calibration has {} receivers, the responses {m}",
                f.len()
            ),
        });
    }
    let prior = factory.map(|_| {
        (
            prior.gain_db * std::f64::consts::LN_10 / 20.0,
            prior.phase_rad,
        )
    });
    // The non-linear fit first, from the ordinary solve: identifiable whatever the geometry,
    // it rescales the noise when the full fit cannot (too narrow to separate the yaw).
    let nonlinear_basis = nonlinear_basis(m);
    let full_basis = DMatrix::identity(m - 1, m - 1);
    let mut problem = Problem {
        obs: obs.clone(),
        m,
        basis: nonlinear_basis.clone(),
        lidar_sigma: noise.sigma_lidar_m,
        lidar_prior: noise.sigma_lidar_m,
        range_sigma: noise.sigma_range_m,
        response_factor: 1.0,
        prior,
    };
    let init = problem.initial(start);
    let mut p_n = problem.reduce(&init, &full_basis);
    let first_n = problem.fit_with_variance_components(&mut p_n);
    // The full fit from the non-linear one and from a start that needs no azimuth: the
    // ordinary solve's azimuths are the uncorrected array's, meaningless when its errors are
    // large, and a linear phase the non-linear fit's yaw cannot absorb leaves it far off.
    let full_problem = Problem {
        basis: full_basis,
        lidar_sigma: noise.sigma_lidar_m,
        range_sigma: noise.sigma_range_m,
        response_factor: 1.0,
        ..problem.clone()
    };
    let mut starts = Vec::new();
    if first_n.is_some() {
        starts.push(full_problem.expand(&p_n, &nonlinear_basis));
    }
    starts.extend(full_problem.azimuth_free_start());
    let full = full_problem.best_of(starts, true);
    let (full_problem, p_f, full) = match full {
        Some(s) => (s.problem, s.p, Some((s.fitted, s.cov))),
        None => (full_problem, Vec::new(), None),
    };
    // Both fits under the same noise: the full fit's, when it has one; the non-linear one
    // also from the full one's receivers, their linear phase left to the yaw.
    let (fit_n, cov_n, p_n) = match (&full, first_n) {
        (Some(_), first) => {
            problem.lidar_sigma = full_problem.lidar_sigma;
            problem.range_sigma = full_problem.range_sigma;
            problem.response_factor = full_problem.response_factor;
            let mut starts = Vec::new();
            if first.is_some() {
                starts.push(p_n.clone());
            }
            starts.push(problem.nonlinear_start(&full_problem, &p_f));
            match (problem.best_of(starts, false), first) {
                (Some(s), _) => (s.fitted, s.cov, s.p),
                (None, Some((f, c))) => (f, c, p_n),
                (None, None) => {
                    return Err(CalibError::Degenerate {
                        detail: "array self-calibration: the non-linear fit does not converge \
                                 from the full fit's receivers"
                            .into(),
                    });
                }
            }
        }
        (None, Some((f, c))) => (f, c, p_n),
        (None, None) => {
            return Err(CalibError::Degenerate {
                detail: "array self-calibration: the responses do not determine the receivers (too few positions or receivers)".into(),
            });
        }
    };
    let report_n = problem.report(&p_n, &fit_n, &cov_n);

    // The yaw bias a linear phase b would leave in the non-linear fit: ∂ψ_N/∂b by refitting
    // on responses given that phase, times b's expected size.
    let k = {
        let b = 1e-3;
        let mut tilted = problem.clone();
        for o in &mut tilted.obs {
            for (mm, v) in o.h.iter_mut().enumerate() {
                *v *= Complex64::from_polar(1.0, b * mm as f64);
            }
        }
        let mut p = p_n.clone();
        tilted
            .fit(&mut p)
            .map(|_| (p[2] - p_n[2]) / b)
            .unwrap_or(0.0)
    };
    let phases_n: Vec<f64> = std::iter::once(0.0)
        .chain(report_n.receivers[1..].iter().map(|r| r.phase_rad))
        .collect();
    let phase_var_n: Vec<f64> = std::iter::once(0.0)
        .chain(
            report_n.receivers_sigma[1..]
                .iter()
                .map(|r| r.phase_rad.powi(2)),
        )
        .collect();
    let sigma_b = linear_phase_sigma(&phases_n, &phase_var_n);
    let tau = (k * sigma_b).abs();

    let sigma_n = report_n.sigma_yaw_rad;
    let mut report_f = full.as_ref().map(|(f, c)| full_problem.report(&p_f, f, c));
    if let Some(f) = report_f.as_mut() {
        f.jackknife_sigma_yaw_rad = full_problem.jackknife_yaw_sigma(&p_f);
    }
    let rms_n;
    let mut rms_f = None;
    let mut warnings = Vec::new();
    let span = problem.azimuth_span(&p_n);
    let chosen = match &report_f {
        Some(f) => {
            rms_n = (tau * tau + sigma_n * sigma_n).sqrt();
            rms_f = Some(f.sigma_yaw_rad);
            if f.sigma_yaw_rad < rms_n {
                ArrayModel::Full
            } else {
                if tau > sigma_n.max(1e-5) {
                    warnings.push(format!(
                        "the positions cannot separate the array's linear phase from the yaw: the \
                         yaw may be off by about {:.3}° (self-calibrated it would be ±{:.3}°); \
                         place the tag at wider azimuths (the positions span {:.0}° to {:.0}°; \
                         ±45° and beyond separate them) or at more positions",
                        tau.to_degrees(),
                        f.sigma_yaw_rad.to_degrees(),
                        span.0.to_degrees(),
                        span.1.to_degrees(),
                    ));
                }
                ArrayModel::Nonlinear
            }
        }
        None => {
            rms_n = (tau * tau + sigma_n * sigma_n).sqrt();
            warnings.push(format!(
                "the positions' azimuths ({:.0}° to {:.0}°) do not determine the array's linear \
                 phase: only its non-linear part was estimated; the yaw may be off by about {:.3}°",
                span.0.to_degrees(),
                span.1.to_degrees(),
                tau.to_degrees()
            ));
            ArrayModel::Nonlinear
        }
    };
    let (chosen_report, chosen_problem, chosen_p) = match (chosen, &report_f) {
        (ArrayModel::Full, Some(f)) => (f.clone(), &full_problem, &p_f),
        _ => (report_n.clone(), &problem, &p_n),
    };
    let correction: Vec<Complex64> = chosen_report
        .receivers
        .iter()
        .map(|r| Complex64::from_polar(r.gain, r.phase_rad))
        .collect();
    let mut azimuths = Vec::with_capacity(obs.len());
    for (i, pr) in pairs.iter().enumerate() {
        let a = pr
            .response
            .azimuth(&correction)
            .ok_or(CalibError::NonFinite { index: i })?;
        azimuths.push(a);
    }
    let factory_gains: Vec<Complex64> = match factory {
        Some(f) => crate::radar::array::gains_of(f),
        None => vec![Complex64::new(1.0, 0.0); m],
    };
    let rx_calibration = factory_gains
        .iter()
        .zip(&correction)
        .map(|(f, c)| {
            let z = f * c;
            RxCalibration {
                gain: z.norm(),
                phase_rad: z.arg(),
            }
        })
        .collect();
    let rx_calibration_sigma = chosen_report
        .receivers_sigma
        .iter()
        .zip(&factory_gains)
        .map(|(s, f)| RxCalibration {
            gain: s.gain * f.norm(),
            phase_rad: s.phase_rad,
        })
        .collect();
    let (azimuth_min_rad, azimuth_max_rad) = chosen_problem.azimuth_span(chosen_p);
    Ok(ArrayCalibration {
        chosen,
        rx_calibration,
        rx_calibration_sigma,
        full: report_f,
        nonlinear: report_n,
        rms_yaw_error_full_rad: rms_f,
        rms_yaw_error_nonlinear_rad: rms_n,
        expected_linear_bias_rad: tau,
        azimuth_min_rad,
        azimuth_max_rad,
        azimuths_rad: azimuths,
        warnings,
    })
}

impl ArrayCalibration {
    /// The chosen fit.
    pub fn chosen_fit(&self) -> &ArrayFit {
        match (self.chosen, &self.full) {
            (ArrayModel::Full, Some(f)) => f,
            _ => &self.nonlinear,
        }
    }

    /// The chosen fit's correction per receiver as complex gains (on top of the factory
    /// calibration the responses had divided out).
    pub fn correction(&self) -> Vec<Complex64> {
        self.chosen_fit()
            .receivers
            .iter()
            .map(|r| Complex64::from_polar(r.gain, r.phase_rad))
            .collect()
    }
}

/// The pairs with their radar azimuths re-derived: range kept, azimuth from `azimuths`.
pub fn rederived(pairs: &[ArrayPair], azimuths: &[f64]) -> Vec<Pair> {
    pairs
        .iter()
        .zip(azimuths)
        .map(|(p, &a)| {
            let r = p.pair.radar[0].hypot(p.pair.radar[1]);
            Pair {
                radar: [r * a.cos(), r * a.sin()],
                lidar: p.pair.lidar,
            }
        })
        .collect()
}

/// Standard deviation of the least-squares slope of i.i.d. phases whose scatter about their
/// own line is that of `phases` (less their estimation variance): var(b) = s² / Σ(m − m̄)².
fn linear_phase_sigma(phases: &[f64], variances: &[f64]) -> f64 {
    let n = phases.len() as f64;
    if phases.len() < 3 {
        return 0.0;
    }
    let mean_m = (n - 1.0) / 2.0;
    let sxx: f64 = (0..phases.len()).map(|m| (m as f64 - mean_m).powi(2)).sum();
    let ss: f64 = off_line(phases).iter().map(|v| v * v).sum();
    let noise: f64 = variances.iter().sum::<f64>() * (n - 2.0) / n;
    let s2 = ((ss - noise) / (n - 2.0)).max(0.0);
    (s2 / sxx).sqrt()
}

/// The phases less their least-squares line across the array.
fn off_line(phases: &[f64]) -> Vec<f64> {
    let n = phases.len() as f64;
    let mean_m = (n - 1.0) / 2.0;
    let sxx: f64 = (0..phases.len()).map(|m| (m as f64 - mean_m).powi(2)).sum();
    let mean_p = phases.iter().sum::<f64>() / n;
    let slope = phases
        .iter()
        .enumerate()
        .map(|(m, p)| (m as f64 - mean_m) * (p - mean_p))
        .sum::<f64>()
        / sxx;
    phases
        .iter()
        .enumerate()
        .map(|(m, p)| p - mean_p - slope * (m as f64 - mean_m))
        .collect()
}

/// The positions whose radar range agrees within `threshold_m` with their LiDAR centroid's
/// distance from one radar place: the place trilaterated from every triple of positions (3000
/// seeded random ones beyond 20 positions), the largest agreeing set kept, then refitted on
/// it until it is stable. No azimuth is used.
pub fn range_consensus(
    pairs: &[ArrayPair],
    threshold_m: f64,
    seed: u64,
) -> Result<Vec<usize>, CalibError> {
    let points: Vec<[f64; 2]> = pairs.iter().map(|p| p.pair.lidar).collect();
    let ranges: Vec<f64> = pairs
        .iter()
        .map(|p| p.pair.radar[0].hypot(p.pair.radar[1]))
        .collect();
    let place = |idx: &[usize]| {
        let p: Vec<[f64; 2]> = idx.iter().map(|&i| points[i]).collect();
        let r: Vec<f64> = idx.iter().map(|&i| ranges[i]).collect();
        trilaterate(&p, &r)
    };
    robust::consensus::<3, _>(
        pairs.len(),
        robust::Hypotheses {
            enumerate_up_to: 20,
            seed,
        },
        (threshold_m, MIN_POSITIONS),
        |triple| place(&triple),
        |inl| Ok(place(inl)),
        |t| {
            points
                .iter()
                .zip(&ranges)
                .map(|(p, r)| ((p[0] - t[0]).hypot(p[1] - t[1]) - r).abs())
                .collect()
        },
    )
}

/// The point whose distances to `points` are `ranges`, by least squares: the linear solution
/// of their squares' differences, then Gauss–Newton. `None` when the points are collinear.
fn trilaterate(points: &[[f64; 2]], ranges: &[f64]) -> Option<[f64; 2]> {
    let n = points.len();
    let mean = [
        points.iter().map(|p| p[0]).sum::<f64>() / n as f64,
        points.iter().map(|p| p[1]).sum::<f64>() / n as f64,
    ];
    let rel: Vec<[f64; 2]> = points
        .iter()
        .map(|p| [p[0] - mean[0], p[1] - mean[1]])
        .collect();
    // r² = |P|² − 2P·t + |t|²: linear in (t, |t|²).
    let a = DMatrix::from_fn(n, 3, |i, j| match j {
        0 => -2.0 * rel[i][0],
        1 => -2.0 * rel[i][1],
        _ => 1.0,
    });
    let b = DVector::from_fn(n, |i, _| {
        ranges[i].powi(2) - rel[i][0].powi(2) - rel[i][1].powi(2)
    });
    let svd = a.svd(true, true);
    if svd.singular_values.min() <= 1e-9 * svd.singular_values.max() {
        return None;
    }
    let x = svd.solve(&b, 1e-12).ok()?;
    let mut t = [x[0], x[1]];
    for _ in 0..50 {
        let (mut a11, mut a12, mut a22, mut g1, mut g2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (p, r) in rel.iter().zip(ranges) {
            let d = [t[0] - p[0], t[1] - p[1]];
            let len = d[0].hypot(d[1]).max(1e-12);
            let (j1, j2) = (d[0] / len, d[1] / len);
            let e = len - r;
            a11 += j1 * j1;
            a12 += j1 * j2;
            a22 += j2 * j2;
            g1 += j1 * e;
            g2 += j2 * e;
        }
        let det = a11 * a22 - a12 * a12;
        if det.abs() <= 1e-12 * (a11 * a22).max(1e-300) {
            return None;
        }
        let step = [(a22 * g1 - a12 * g2) / det, (a11 * g2 - a12 * g1) / det];
        t = [t[0] - step[0], t[1] - step[1]];
        if step[0].hypot(step[1]) < 1e-12 {
            break;
        }
    }
    (t[0].is_finite() && t[1].is_finite()).then_some([t[0] + mean[0], t[1] + mean[1]])
}

/// Phases (φ_0 = 0) moved by whole turns onto the line they lie closest to: its slope the
/// peak of Σ_m e^{j(φ_m − b·m)} over b, so a non-linear part of any size keeps its branch.
fn unwrap_along(phases: &mut [f64]) {
    let fit = |b: f64| -> f64 {
        phases
            .iter()
            .enumerate()
            .map(|(m, p)| Complex64::from_polar(1.0, p - b * m as f64))
            .sum::<Complex64>()
            .norm()
    };
    let steps = 64 * phases.len().max(1);
    let slope = (0..steps)
        .map(|s| -PI + 2.0 * PI * s as f64 / steps as f64)
        .fold((f64::NEG_INFINITY, 0.0), |(bv, bb), b| {
            let v = fit(b);
            if v > bv { (v, b) } else { (bv, bb) }
        })
        .1;
    for (m, p) in phases.iter_mut().enumerate() {
        let line = slope * m as f64;
        *p = line + (*p - line + PI).rem_euclid(2.0 * PI) - PI;
    }
}

/// An orthonormal basis (columns) of the phases φ_1..φ_{M−1} (φ_0 = 0) whose least-squares
/// slope across the array is 0: Σ_m (m − m̄) φ_m = 0.
fn nonlinear_basis(m: usize) -> DMatrix<f64> {
    let mean = (m as f64 - 1.0) / 2.0;
    let w = DVector::from_iterator(m - 1, (1..m).map(|k| k as f64 - mean));
    let w = w.normalize();
    // Gram–Schmidt of the unit vectors against w and each other.
    let mut cols: Vec<DVector<f64>> = Vec::new();
    for k in 0..m - 1 {
        let mut v = DVector::from_fn(m - 1, |i, _| if i == k { 1.0 } else { 0.0 });
        v -= &w * w.dot(&v);
        for c in &cols {
            v -= c * c.dot(&v);
        }
        let n = v.norm();
        if n > 1e-8 && cols.len() < m - 2 {
            cols.push(v / n);
        }
    }
    DMatrix::from_columns(&cols)
}

/// How a LiDAR centroid's noise grows with range, relative to its value at 5 m: a board's
/// centroid averages its points, whose count falls as 1/r², so its error grows as r, above a
/// floor (a fifth of the 5 m value) from the board's edges and the beams' spacing.
fn lidar_scale(range_m: f64) -> f64 {
    0.2f64.hypot(range_m / 5.0)
}

#[derive(Debug, Clone)]
struct Obs {
    lidar: [f64; 2],
    range: f64,
    h: Vec<Complex64>,
    sigma: f64,
    spacing: f64,
}

fn observations(pairs: &[ArrayPair]) -> Result<Vec<Obs>, CalibError> {
    if pairs.len() < MIN_POSITIONS {
        return Err(CalibError::TooFewPairs { got: pairs.len() });
    }
    if pairs.len() > MAX_POSITIONS {
        return Err(CalibError::Degenerate {
            detail: format!(
                "array self-calibration takes at most {MAX_POSITIONS} positions, not {}",
                pairs.len()
            ),
        });
    }
    let m = pairs[0].response.re.len();
    let mut out = Vec::with_capacity(pairs.len());
    for (i, p) in pairs.iter().enumerate() {
        let r = &p.response;
        if r.check().is_err()
            || !p
                .pair
                .radar
                .iter()
                .chain(&p.pair.lidar)
                .all(|v| v.is_finite())
        {
            return Err(CalibError::NonFinite { index: i });
        }
        if r.re.len() != m || !(2..=MAX_RECEIVERS).contains(&m) {
            return Err(CalibError::Degenerate {
                detail: format!(
                    "position {i}'s array response has {} receivers, position 0's {m}",
                    r.re.len()
                ),
            });
        }
        out.push(Obs {
            lidar: p.pair.lidar,
            range: p.pair.radar[0].hypot(p.pair.radar[1]),
            h: r.values(),
            sigma: r.sigma,
            spacing: r.spacing_wavelengths,
        });
    }
    Ok(out)
}

/// Parameters: x, y, yaw; ℓ_1..ℓ_{M−1} (log gains); u (phases φ = B u); P_i (2 per position).
#[derive(Debug, Clone)]
struct Problem {
    obs: Vec<Obs>,
    m: usize,
    basis: DMatrix<f64>,
    /// LiDAR centroid noise at 5 m (see [`lidar_scale`]), and the configured value it started
    /// from (its prior).
    lidar_sigma: f64,
    lidar_prior: f64,
    range_sigma: f64,
    response_factor: f64,
    /// (σ_ℓ, σ_φ) of the correction to a factory calibration.
    prior: Option<(f64, f64)>,
}

/// Rows of each kind, for the variance components.
#[derive(Clone, Copy, PartialEq)]
enum Group {
    Lidar,
    Range,
    Response,
    Prior,
}

impl Problem {
    fn q(&self) -> usize {
        self.basis.ncols()
    }

    fn gains(&self, p: &[f64]) -> Vec<Complex64> {
        let m = self.m;
        let u = DVector::from_column_slice(&p[3 + m - 1..3 + m - 1 + self.q()]);
        let phi = &self.basis * u;
        std::iter::once(Complex64::new(1.0, 0.0))
            .chain((1..m).map(|k| Complex64::from_polar(p[3 + k - 1].exp(), phi[k - 1])))
            .collect()
    }

    fn position(&self, p: &[f64], i: usize) -> [f64; 2] {
        let o = 3 + (self.m - 1) + self.q() + 2 * i;
        [p[o], p[o + 1]]
    }

    fn radar_frame(&self, p: &[f64], i: usize) -> [f64; 2] {
        Extrinsic {
            x_m: p[0],
            y_m: p[1],
            yaw_rad: p[2],
        }
        .apply_inverse(self.position(p, i))
    }

    fn azimuth_span(&self, p: &[f64]) -> (f64, f64) {
        (0..self.obs.len())
            .map(|i| {
                let q = self.radar_frame(p, i);
                q[1].atan2(q[0])
            })
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), a| {
                (lo.min(a), hi.max(a))
            })
    }

    /// Start: the given extrinsic, P at the LiDAR centroids, each receiver's error as the
    /// inverse-variance mean of h / a(θ) over the positions (the phases unwrapped onto their
    /// line), with the full basis.
    fn initial(&self, start: &Extrinsic) -> Vec<f64> {
        let m = self.m;
        let mut sums = vec![Complex64::default(); m];
        for o in &self.obs {
            let q = start.apply_inverse(o.lidar);
            let s = q[1].atan2(q[0]).sin();
            let w = 1.0 / (o.sigma * o.sigma);
            let scale = o.h[0];
            for (k, sum) in sums.iter_mut().enumerate() {
                let a = Complex64::from_polar(1.0, 2.0 * PI * o.spacing * k as f64 * s);
                *sum += o.h[k] / (a * scale) * w;
            }
        }
        self.full_start(start, &sums)
    }

    /// Full-basis parameters: extrinsic `ext`, receivers `c` relative to `c[0]` (phases
    /// unwrapped onto their line), P at the LiDAR centroids.
    fn full_start(&self, ext: &Extrinsic, c: &[Complex64]) -> Vec<f64> {
        let m = self.m;
        let mut p = vec![0.0; 3 + 2 * (m - 1) + 2 * self.obs.len()];
        p[0] = ext.x_m;
        p[1] = ext.y_m;
        p[2] = ext.yaw_rad;
        let mut phases: Vec<f64> = c.iter().map(|z| (z / c[0]).arg()).collect();
        unwrap_along(&mut phases);
        for k in 1..m {
            p[3 + k - 1] = (c[k] / c[0]).norm().max(1e-6).ln();
            p[3 + (m - 1) + k - 1] = phases[k];
        }
        for (i, o) in self.obs.iter().enumerate() {
            let at = 3 + 2 * (m - 1) + 2 * i;
            p[at] = o.lidar[0];
            p[at + 1] = o.lidar[1];
        }
        p
    }

    /// A start that needs no azimuth (full basis): the radar's place trilaterated from the
    /// ranges to the LiDAR centroids; the yaw, over a grid of the whole turn, at which the
    /// responses with their steering removed come closest to one receiver pattern common to
    /// every position (β_i c, a rank-1 fit); the receivers that pattern. `None` when the
    /// ranges do not fix the place.
    fn azimuth_free_start(&self) -> Option<Vec<f64>> {
        let m = self.m;
        let points: Vec<[f64; 2]> = self.obs.iter().map(|o| o.lidar).collect();
        let ranges: Vec<f64> = self.obs.iter().map(|o| o.range).collect();
        let t = trilaterate(&points, &ranges)?;
        // The grid on the first few receivers: cheaper, and a wider basin for the step.
        let k = m.min(8);
        let best_yaw = self.yaw_grid(k, |yaw| self.rank_one(t, yaw, k, 30).0);
        let (_, c) = self.rank_one(t, best_yaw, m, 200);
        let ext = Extrinsic {
            x_m: t[0],
            y_m: t[1],
            yaw_rad: best_yaw,
        };
        Some(self.full_start(&ext, &c))
    }

    /// Over receivers `0..k`, with the steering at yaw `yaw` from place `t` removed from every
    /// response: the whitened energy the best rank-1 pattern β_i c leaves, and c (the leading
    /// eigenvector of Σ_i g_i g_iᴴ / σ_i², by `iters` power iterations).
    fn rank_one(&self, t: [f64; 2], yaw: f64, k: usize, iters: usize) -> (f64, Vec<Complex64>) {
        let ext = Extrinsic {
            x_m: t[0],
            y_m: t[1],
            yaw_rad: yaw,
        };
        let mut c = DMatrix::<Complex64>::zeros(k, k);
        let mut g = vec![Complex64::default(); k];
        for o in &self.obs {
            let q = ext.apply_inverse(o.lidar);
            let s = q[1] / q[0].hypot(q[1]).max(1e-12);
            let w = 1.0 / o.sigma;
            for (kk, v) in g.iter_mut().enumerate() {
                *v = o.h[kk] * Complex64::from_polar(w, -2.0 * PI * o.spacing * kk as f64 * s);
            }
            for r in 0..k {
                for col in 0..k {
                    c[(r, col)] += g[r] * g[col].conj();
                }
            }
        }
        let trace: f64 = (0..k).map(|i| c[(i, i)].re).sum();
        let mut v = DVector::from_element(k, Complex64::new(1.0, 0.0));
        for _ in 0..iters {
            let next = &c * &v;
            let n = next.norm();
            if n == 0.0 || !n.is_finite() {
                break;
            }
            v = next / Complex64::new(n, 0.0);
        }
        let lambda = (v.adjoint() * &c * &v)[(0, 0)].re;
        (trace - lambda, v.iter().copied().collect())
    }

    /// Non-linear-basis parameters from a full fit's (`other`, `p`): the full fit's gains, its
    /// phases' non-linear part, and the yaw, over a grid of the whole turn, at which those
    /// receivers fit the responses best (each position's scale eliminated).
    fn nonlinear_start(&self, other: &Problem, p: &[f64]) -> Vec<f64> {
        let m = self.m;
        let mut full = p.to_vec();
        let mut phases: Vec<f64> = std::iter::once(0.0)
            .chain(full[3 + m - 1..3 + 2 * (m - 1)].iter().copied())
            .collect();
        unwrap_along(&mut phases);
        full[3 + m - 1..3 + 2 * (m - 1)].copy_from_slice(&phases[1..]);
        let mut out = self.reduce(&full, &other.basis);
        let c = self.gains(&out);
        let t = [out[0], out[1]];
        out[2] = self.yaw_grid(m, |yaw| {
            let ext = Extrinsic {
                x_m: t[0],
                y_m: t[1],
                yaw_rad: yaw,
            };
            let mut misfit = 0.0;
            for o in &self.obs {
                let q = ext.apply_inverse(o.lidar);
                let sn = q[1] / q[0].hypot(q[1]).max(1e-12);
                let mut dot = Complex64::default();
                let (mut hh, mut aa) = (0.0, 0.0);
                for (kk, ck) in c.iter().enumerate() {
                    let a = ck * Complex64::from_polar(1.0, 2.0 * PI * o.spacing * kk as f64 * sn);
                    dot += a.conj() * o.h[kk];
                    hh += o.h[kk].norm_sqr();
                    aa += a.norm_sqr();
                }
                misfit += (hh - dot.norm_sqr() / aa) / (o.sigma * o.sigma);
            }
            misfit
        });
        out
    }

    /// The yaw of the lowest `misfit` over a grid of the whole turn, its step within the
    /// basin of the misfit of `k` receivers (a yaw error δ moves receiver k's phase by about
    /// 2πd·k·cos θ·δ), at most 0.25°.
    fn yaw_grid(&self, k: usize, misfit: impl Fn(f64) -> f64) -> f64 {
        let d = self.obs.iter().map(|o| o.spacing).fold(0.0, f64::max);
        let step = (0.2 / (2.0 * PI * d * (k - 1) as f64)).min(0.25f64.to_radians());
        let steps = (2.0 * PI / step).ceil() as usize;
        let (mut best, mut best_yaw) = (f64::INFINITY, 0.0);
        for s in 0..steps {
            let yaw = -PI + 2.0 * PI * s as f64 / steps as f64;
            let v = misfit(yaw);
            if v < best {
                best = v;
                best_yaw = yaw;
            }
        }
        best_yaw
    }

    /// The fit from each start (its noise rescaled by variance components when `components`)
    /// with the lowest cost under this problem's noise.
    fn best_of(&self, starts: Vec<Vec<f64>>, components: bool) -> Option<Solved> {
        let mut best: Option<(f64, Solved)> = None;
        for mut p in starts {
            let mut problem = self.clone();
            let fitted = if components {
                problem.fit_with_variance_components(&mut p)
            } else {
                problem.fit(&mut p)
            };
            let Some((fitted, cov)) = fitted else {
                continue;
            };
            let cost = self.cost(&p);
            if best.as_ref().is_none_or(|b| cost < b.0) {
                best = Some((
                    cost,
                    Solved {
                        problem,
                        p,
                        fitted,
                        cov,
                    },
                ));
            }
        }
        best.map(|b| b.1)
    }

    fn cost(&self, p: &[f64]) -> f64 {
        let mut r = Vec::new();
        self.residuals(p, &mut r, None);
        r.iter().map(|v| v * v).sum()
    }

    /// Full-basis parameters (phases φ) into this problem's basis: u = Bᵀ (φ − its linear
    /// part) for the non-linear basis (orthonormal columns).
    fn reduce(&self, full: &[f64], from: &DMatrix<f64>) -> Vec<f64> {
        let m = self.m;
        let phi = from * DVector::from_column_slice(&full[3 + m - 1..3 + m - 1 + from.ncols()]);
        let u = self.basis.transpose() * phi;
        let mut p = full[..3 + m - 1].to_vec();
        p.extend(u.iter());
        p.extend_from_slice(&full[3 + m - 1 + from.ncols()..]);
        p
    }

    /// Parameters of a problem in basis `from` into this one (the full basis here).
    fn expand(&self, other: &[f64], from: &DMatrix<f64>) -> Vec<f64> {
        self.reduce(other, from)
    }

    fn residuals(&self, p: &[f64], out: &mut Vec<f64>, groups: Option<&mut Vec<Group>>) {
        out.clear();
        let mut g = groups;
        let mut push = |v: f64, kind: Group, out: &mut Vec<f64>| {
            out.push(v);
            if let Some(g) = g.as_deref_mut() {
                g.push(kind);
            }
        };
        let c = self.gains(p);
        let rf = self.response_factor.sqrt();
        for (i, o) in self.obs.iter().enumerate() {
            let pos = self.position(p, i);
            let ls = self.lidar_sigma * lidar_scale(o.range);
            push((pos[0] - o.lidar[0]) / ls, Group::Lidar, out);
            push((pos[1] - o.lidar[1]) / ls, Group::Lidar, out);
            let q = self.radar_frame(p, i);
            push(
                (q[0].hypot(q[1]) - o.range) / self.range_sigma,
                Group::Range,
                out,
            );
            let s = q[1].atan2(q[0]).sin();
            let model: Vec<Complex64> = (0..self.m)
                .map(|k| c[k] * Complex64::from_polar(1.0, 2.0 * PI * o.spacing * k as f64 * s))
                .collect();
            // β eliminated: the least-squares complex scale of the model onto the response.
            let num: Complex64 = model.iter().zip(&o.h).map(|(a, h)| a.conj() * h).sum();
            let den: f64 = model.iter().map(|a| a.norm_sqr()).sum();
            let beta = num / den;
            let sigma = o.sigma * rf;
            for (a, h) in model.iter().zip(&o.h) {
                let e = beta * a - h;
                push(e.re / sigma, Group::Response, out);
                push(e.im / sigma, Group::Response, out);
            }
        }
        if let Some((sl, sp)) = self.prior {
            let m = self.m;
            for k in 0..m - 1 {
                push(p[3 + k] / sl, Group::Prior, out);
            }
            let u = DVector::from_column_slice(&p[3 + m - 1..3 + m - 1 + self.q()]);
            for v in (&self.basis * u).iter() {
                push(v / sp, Group::Prior, out);
            }
        }
    }

    /// Central-difference Jacobian of the whitened residuals.
    fn jacobian(&self, p: &[f64], n: usize) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(n, p.len());
        let (mut plus, mut minus) = (Vec::new(), Vec::new());
        let mut q = p.to_vec();
        for k in 0..p.len() {
            let h = 1e-6 * p[k].abs().max(1.0);
            q[k] = p[k] + h;
            self.residuals(&q, &mut plus, None);
            q[k] = p[k] - h;
            self.residuals(&q, &mut minus, None);
            q[k] = p[k];
            for r in 0..n {
                j[(r, k)] = (plus[r] - minus[r]) / (2.0 * h);
            }
        }
        j
    }

    /// Levenberg–Marquardt from `p`; the covariance (JᵀJ)⁻¹ at the optimum, or `None` when
    /// the normal matrix is singular (the parameters are not determined).
    fn fit(&self, p: &mut [f64]) -> Option<(Fitted, DMatrix<f64>)> {
        let mut r = Vec::new();
        self.residuals(p, &mut r, None);
        let mut cost: f64 = r.iter().map(|v| v * v).sum();
        let mut lambda = 1e-3;
        let mut trial = Vec::new();
        for _ in 0..100 {
            let j = self.jacobian(p, r.len());
            let a = j.transpose() * &j;
            let g = j.transpose() * DVector::from_column_slice(&r);
            let mut improved = false;
            while lambda < 1e12 {
                let mut damped = a.clone();
                for d in 0..damped.nrows() {
                    damped[(d, d)] += lambda * a[(d, d)].max(1e-12);
                }
                let Some(ch) = damped.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let step = ch.solve(&(-&g));
                let cand: Vec<f64> = p.iter().zip(step.iter()).map(|(x, d)| x + d).collect();
                self.residuals(&cand, &mut trial, None);
                let c: f64 = trial.iter().map(|v| v * v).sum();
                if c.is_finite() && c <= cost {
                    let done = cost - c <= 1e-12 * cost.max(1e-300)
                        || step.norm()
                            <= 1e-12 * (1.0 + p.iter().map(|v| v * v).sum::<f64>().sqrt());
                    p.copy_from_slice(&cand);
                    std::mem::swap(&mut r, &mut trial);
                    cost = c;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = !done;
                    break;
                }
                lambda *= 4.0;
            }
            if !improved {
                break;
            }
        }
        let j = self.jacobian(p, r.len());
        let normal = j.transpose() * &j;
        let cov = invert_spd(&normal)?;
        let dof = (r.len() as f64 - p.len() as f64).max(1.0);
        Some((
            Fitted {
                chi2_per_dof: cost / dof,
                jacobian: j,
            },
            cov,
        ))
    }

    /// Fits, rescales the geometric and response noise by their variance components
    /// (Förstner: σ² ← σ² · vᵀv / redundancy, per group), and refits, a few rounds.
    fn fit_with_variance_components(&mut self, p: &mut [f64]) -> Option<(Fitted, DMatrix<f64>)> {
        let mut out = None;
        for _ in 0..12 {
            let (fitted, cov) = self.fit(p)?;
            let mut groups = Vec::new();
            let mut r = Vec::new();
            self.residuals(p, &mut r, Some(&mut groups));
            let jc = &fitted.jacobian * &cov;
            let mut sums = [0.0f64; 3];
            let mut redundancy = [0.0f64; 3];
            for (row, g) in groups.iter().enumerate() {
                let idx = match g {
                    Group::Lidar => 0,
                    Group::Range => 1,
                    Group::Response => 2,
                    Group::Prior => continue,
                };
                let h = jc.row(row).dot(&fitted.jacobian.row(row));
                sums[idx] += r[row] * r[row];
                redundancy[idx] += 1.0 - h;
            }
            let mut moved = 0.0f64;
            let factor =
                |k: usize| (redundancy[k] >= 2.0).then(|| (sums[k] / redundancy[k]).max(1e-6));
            if redundancy[0] >= 2.0 {
                // Scaled-inverse-χ² posterior: the configured noise counts as one observation
                // per position, so a few positions' residuals (whose pattern the yaw and the
                // array's linear phase partly absorb) cannot shrink it at will.
                let nu0 = self.obs.len() as f64;
                let data = sums[0] * self.lidar_sigma.powi(2);
                let var = (nu0 * self.lidar_prior.powi(2) + data) / (nu0 + redundancy[0]);
                let f = var / self.lidar_sigma.powi(2);
                self.lidar_sigma = var.sqrt();
                moved = moved.max((f - 1.0).abs());
            }
            if let Some(f) = factor(1) {
                self.range_sigma *= f.sqrt();
                moved = moved.max((f - 1.0).abs());
            }
            if let Some(f) = factor(2) {
                self.response_factor *= f;
                moved = moved.max((f - 1.0).abs());
            }
            out = Some((fitted, cov));
            if moved < 0.01 {
                break;
            }
        }
        let (_, _) = out.as_ref()?;
        self.fit(p)
    }

    fn report(&self, p: &[f64], fitted: &Fitted, cov: &DMatrix<f64>) -> ArrayFit {
        let m = self.m;
        let c = self.gains(p);
        let q = self.q();
        let b = &self.basis;
        let cu = cov.view((3 + m - 1, 3 + m - 1), (q, q));
        let cphi = b * cu * b.transpose();
        let receivers: Vec<RxCalibration> = c
            .iter()
            .map(|z| RxCalibration {
                gain: z.norm(),
                phase_rad: z.arg(),
            })
            .collect();
        let receivers_sigma = (0..m)
            .map(|k| {
                if k == 0 {
                    RxCalibration {
                        gain: 0.0,
                        phase_rad: 0.0,
                    }
                } else {
                    RxCalibration {
                        gain: c[k].norm() * cov[(3 + k - 1, 3 + k - 1)].max(0.0).sqrt(),
                        phase_rad: cphi[(k - 1, k - 1)].max(0.0).sqrt(),
                    }
                }
            })
            .collect();
        ArrayFit {
            x_m: p[0],
            y_m: p[1],
            yaw_rad: p[2],
            sigma_x_m: cov[(0, 0)].max(0.0).sqrt(),
            sigma_y_m: cov[(1, 1)].max(0.0).sqrt(),
            sigma_yaw_rad: cov[(2, 2)].max(0.0).sqrt(),
            covariance: (0..3)
                .map(|r| (0..3).map(|c| cov[(r, c)]).collect())
                .collect(),
            receivers,
            receivers_sigma,
            chi2_per_dof: fitted.chi2_per_dof,
            jackknife_sigma_yaw_rad: None,
        }
    }

    /// Without position `i`: its observation and its two parameters removed.
    fn without(&self, p: &[f64], i: usize) -> (Problem, Vec<f64>) {
        let mut q = self.clone();
        q.obs.remove(i);
        let at = 3 + (self.m - 1) + self.q() + 2 * i;
        let mut pp = p.to_vec();
        pp.drain(at..at + 2);
        (q, pp)
    }

    /// √((n−1)/n Σ (ψ_(i) − ψ̄)²) over the fits leaving each position out, from `p`.
    fn jackknife_yaw_sigma(&self, p: &[f64]) -> Option<f64> {
        let n = self.obs.len();
        let mut yaws = Vec::with_capacity(n);
        for i in 0..n {
            let (q, mut pp) = self.without(p, i);
            q.fit(&mut pp)?;
            yaws.push(pp[2]);
        }
        let mean = yaws.iter().sum::<f64>() / n as f64;
        let ss: f64 = yaws.iter().map(|y| (y - mean).powi(2)).sum();
        Some((ss * (n as f64 - 1.0) / n as f64).sqrt())
    }
}

struct Fitted {
    chi2_per_dof: f64,
    jacobian: DMatrix<f64>,
}

/// A converged fit: its problem (with the noise it ended under), parameters and covariance.
struct Solved {
    problem: Problem,
    p: Vec<f64>,
    fitted: Fitted,
    cov: DMatrix<f64>,
}

/// The inverse of a symmetric positive-definite matrix, or `None` when it is (numerically)
/// singular: its smallest pivot under 1e-12 of the largest diagonal entry.
fn invert_spd(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let scale: DVector<f64> = a
        .diagonal()
        .map(|d| if d > 0.0 { d.sqrt().recip() } else { 0.0 });
    if scale.iter().any(|s| *s == 0.0 || !s.is_finite()) {
        return None;
    }
    let d = DMatrix::from_diagonal(&scale);
    let scaled = &d * a * &d;
    let eig = nalgebra::SymmetricEigen::new(scaled.clone());
    let min = eig.eigenvalues.min();
    if min.is_nan() || min <= 1e-12 {
        return None;
    }
    let inv = scaled.cholesky()?.inverse();
    Some(&d * inv * &d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    const M: usize = 6;
    const SPACING: f64 = 0.5;
    const SIGMA_LIDAR: f64 = 0.002;
    const SIGMA_RANGE: f64 = 0.0003;

    fn truth() -> Extrinsic {
        Extrinsic {
            x_m: 0.8,
            y_m: -0.3,
            yaw_rad: 0.04,
        }
    }

    /// Receiver errors: phases up to ±25°, gains within ±1.5 dB, receiver 0 the reference.
    fn receivers(rng: &mut rand_pcg::Pcg64) -> Vec<Complex64> {
        receivers_within(rng, 25.0, 1.5)
    }

    fn receivers_within(rng: &mut rand_pcg::Pcg64, phase_deg: f64, gain_db: f64) -> Vec<Complex64> {
        (0..M)
            .map(|k| {
                if k == 0 {
                    Complex64::new(1.0, 0.0)
                } else {
                    let db: f64 = rng.random_range(-gain_db..gain_db);
                    let ph: f64 = rng.random_range(-phase_deg..phase_deg).to_radians();
                    Complex64::from_polar(10f64.powf(db / 20.0), ph)
                }
            })
            .collect()
    }

    /// Positions at 3–12 m over ±`span` of azimuth, observed by the measurement model written
    /// out here: LiDAR centroids with noise growing as [`lidar_scale`], ranges with
    /// `SIGMA_RANGE`, responses β c_m e^{j2πd m sin θ} with complex noise of `sigma` per real
    /// component, normalised to receiver 0's true value (β = 1 / c_0).
    fn observe(
        rx: &[Complex64],
        n: usize,
        span: f64,
        sigma: f64,
        rng: &mut rand_pcg::Pcg64,
    ) -> (Vec<ArrayPair>, Vec<[f64; 2]>) {
        observe_with(rx, n, span, sigma, SIGMA_RANGE, rng)
    }

    fn observe_with(
        rx: &[Complex64],
        n: usize,
        span: f64,
        sigma: f64,
        sigma_range: f64,
        rng: &mut rand_pcg::Pcg64,
    ) -> (Vec<ArrayPair>, Vec<[f64; 2]>) {
        let t = truth();
        let mut out = Vec::new();
        let mut places = Vec::new();
        for i in 0..n {
            let theta = -span + 2.0 * span * i as f64 / (n - 1) as f64;
            let r = 3.0 + 9.0 * ((i * 7) % n) as f64 / (n - 1) as f64;
            let q = [r * theta.cos(), r * theta.sin()];
            let mut lidar = t.apply(q);
            for v in &mut lidar {
                // A fifth of the 5 m value as a floor, growing as r beyond.
                let scale = (0.04 + (r / 5.0).powi(2)).sqrt();
                *v += SIGMA_LIDAR * scale * rng.sample::<f64, _>(StandardNormal);
            }
            let h: Vec<Complex64> = rx
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let a = Complex64::from_polar(1.0, 2.0 * PI * SPACING * k as f64 * theta.sin());
                    let e = Complex64::new(
                        rng.sample::<f64, _>(StandardNormal),
                        rng.sample::<f64, _>(StandardNormal),
                    );
                    c * a + e * sigma
                })
                .collect();
            let response = ArrayResponse {
                re: h.iter().map(|z| z.re).collect(),
                im: h.iter().map(|z| z.im).collect(),
                sigma,
                spacing_wavelengths: SPACING,
            };
            // The radar's own point: its range, and the azimuth of the uncorrected response.
            let rr = r + sigma_range * rng.sample::<f64, _>(StandardNormal);
            let a = response.azimuth(&[Complex64::new(1.0, 0.0); M]).unwrap();
            out.push(ArrayPair {
                pair: Pair {
                    radar: [rr * a.cos(), rr * a.sin()],
                    lidar,
                },
                response,
            });
            places.push(q);
        }
        (out, places)
    }

    /// The full-basis problem of `pairs` under the tests' noise.
    fn full_problem(pairs: &[ArrayPair]) -> Problem {
        Problem {
            obs: observations(pairs).unwrap(),
            m: M,
            basis: DMatrix::identity(M - 1, M - 1),
            lidar_sigma: SIGMA_LIDAR,
            lidar_prior: SIGMA_LIDAR,
            range_sigma: SIGMA_RANGE,
            response_factor: 1.0,
            prior: None,
        }
    }

    /// `pairs` with the LiDAR frame turned by `alpha` about its origin.
    fn turned(pairs: &[ArrayPair], alpha: f64) -> Vec<ArrayPair> {
        let (s, c) = alpha.sin_cos();
        pairs
            .iter()
            .map(|p| {
                let [x, y] = p.pair.lidar;
                let mut q = p.clone();
                q.pair.lidar = [c * x - s * y, s * x + c * y];
                q
            })
            .collect()
    }

    fn noise() -> GeometryNoise {
        GeometryNoise {
            sigma_lidar_m: SIGMA_LIDAR,
            sigma_range_m: SIGMA_RANGE,
        }
    }

    fn calibrate(pairs: &[ArrayPair], factory: Option<&[RxCalibration]>) -> ArrayCalibration {
        let plain: Vec<Pair> = pairs.iter().map(|p| p.pair).collect();
        let start = super::super::kabsch::kabsch(&plain).unwrap();
        self_calibrate(pairs, &start, noise(), factory, &ArrayPrior::default()).unwrap()
    }

    fn wrap(a: f64) -> f64 {
        (a + PI).rem_euclid(2.0 * PI) - PI
    }

    /// Over wide azimuths the full fit is chosen, and its errors are as large as it says:
    /// the yaw's, the receivers' and the re-derived azimuths' normalised errors have an RMS
    /// near 1 over 12 seeds (the RMS of 12 unit normals lies in [0.55, 1.45] with probability
    /// 0.97; of 60, the receivers', in [0.75, 1.25] with 0.99), the variance components bring
    /// χ²/dof to 1, and the jackknife agrees with the covariance. Measured here: yaw 1.04,
    /// x 0.86, phases 1.01, gains 1.17, azimuths 0.98, jackknife/σ 1.14.
    #[test]
    fn wide_azimuths_recover_the_receivers_and_the_yaw_as_precisely_as_predicted() {
        let (mut zy, mut zx, mut zp, mut zg, mut za) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut jack = Vec::new();
        for seed in 0..12 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let rx = receivers(&mut rng);
            let (pairs, places) = observe(&rx, 12, 60f64.to_radians(), 0.02, &mut rng);
            let theta: Vec<f64> = places.iter().map(|q| q[1].atan2(q[0])).collect();
            let cal = calibrate(&pairs, None);
            assert_eq!(
                cal.chosen,
                ArrayModel::Full,
                "seed {seed}: {:?}",
                cal.warnings
            );
            assert!(cal.warnings.is_empty(), "seed {seed}: {:?}", cal.warnings);
            let f = cal.chosen_fit();
            let t = truth();
            zy.push((f.yaw_rad - t.yaw_rad) / f.sigma_yaw_rad);
            zx.push((f.x_m - t.x_m) / f.sigma_x_m);
            assert!(
                (f.covariance[2][2] - f.sigma_yaw_rad.powi(2)).abs() < 1e-12 * f.covariance[2][2]
            );
            assert!(
                (f.chi2_per_dof - 1.0).abs() < 0.05,
                "seed {seed}: {}",
                f.chi2_per_dof
            );
            jack.push(f.jackknife_sigma_yaw_rad.unwrap() / f.sigma_yaw_rad);
            for k in 1..M {
                let got = Complex64::from_polar(
                    cal.rx_calibration[k].gain,
                    cal.rx_calibration[k].phase_rad,
                );
                assert!((got - cal.correction()[k]).norm() < 1e-12);
                zp.push(wrap((got / rx[k]).arg()) / cal.rx_calibration_sigma[k].phase_rad);
                zg.push((got.norm() - rx[k].norm()) / cal.rx_calibration_sigma[k].gain);
            }
            assert_eq!(cal.rx_calibration_sigma[0].phase_rad, 0.0);
            // The re-derived azimuths against their CRB: the phase slope w = 2πd sin θ of
            // responses g_k e^{jwk} with noise σ per real component has var σ² / Σ g_k² (k − k̄)²
            // (k̄ the g²-weighted mean), so var θ = var w / (2πd cos θ)².
            let g2: Vec<f64> = rx.iter().map(|c| c.norm_sqr()).collect();
            let kbar = g2
                .iter()
                .enumerate()
                .map(|(k, g)| g * k as f64)
                .sum::<f64>()
                / g2.iter().sum::<f64>();
            let info: f64 = g2
                .iter()
                .enumerate()
                .map(|(k, g)| g * (k as f64 - kbar).powi(2))
                .sum();
            // A linear phase left in the correction turns every azimuth as the fitted yaw
            // does, so each is compared with the true place seen through the fitted extrinsic.
            let fitted = Extrinsic {
                x_m: f.x_m,
                y_m: f.y_m,
                yaw_rad: f.yaw_rad,
            };
            for (a, q) in cal.azimuths_rad.iter().zip(&places) {
                let seen = fitted.apply_inverse(t.apply(*q));
                let model = seen[1].atan2(seen[0]);
                let crb = 0.02 / info.sqrt() / (2.0 * PI * SPACING * model.cos());
                za.push((a - model) / crb);
            }
            // The span is the positions' true one: ±60° to within the LiDAR's noise.
            assert!(
                (cal.azimuth_min_rad - theta[0]).abs() < 0.005,
                "seed {seed}: {}",
                cal.azimuth_min_rad
            );
            assert!(
                (cal.azimuth_max_rad - theta[11]).abs() < 0.005,
                "seed {seed}: {}",
                cal.azimuth_max_rad
            );
        }
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        for (what, v, lo, hi) in [
            ("yaw", &zy, 0.55, 1.45),
            ("x", &zx, 0.55, 1.45),
            ("phases", &zp, 0.75, 1.25),
            ("gains", &zg, 0.75, 1.25),
        ] {
            let r = rms(v);
            assert!(
                (lo..=hi).contains(&r),
                "{what}: normalised RMS {r:.3} ({v:.2?})"
            );
        }
        let mean_jack = jack.iter().sum::<f64>() / jack.len() as f64;
        assert!(
            (0.7..1.4).contains(&mean_jack),
            "jackknife/σ {mean_jack:.3}"
        );
        // The correction's own error, common to all positions, adds about 1/12 of their
        // variance each (it is fitted from 12): the RMS sits slightly above 1.
        let r = rms(&za);
        assert!((0.85..1.25).contains(&r), "azimuths: normalised RMS {r:.3}");
    }

    /// Over ±4° a linear phase and the yaw are one: the non-linear fit is chosen, with the
    /// warning, and the bias it expects is the yaw a linear phase of the non-linear scatter's
    /// size would leave (k·σ_b ≈ σ_b / (2πd cos θ) rad of yaw per rad/element, about 1° for
    /// ±25° phases over 6 receivers; within 10 %: 0.98–1.00 measured). The receivers' non-linear phases are
    /// still recovered: the residual about their line is within 4σ of the truth's.
    #[test]
    fn narrow_azimuths_keep_the_linear_phase_in_the_yaw_and_say_so() {
        for seed in 0..4 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(100 + seed);
            let rx = receivers(&mut rng);
            let (pairs, _) = observe(&rx, 12, 4f64.to_radians(), 0.02, &mut rng);
            let cal = calibrate(&pairs, None);
            assert_eq!(cal.chosen, ArrayModel::Nonlinear, "seed {seed}");
            assert!(
                cal.warnings
                    .iter()
                    .any(|w| w.contains("cannot separate") || w.contains("do not determine")),
                "seed {seed}: {:?}",
                cal.warnings
            );
            let phases: Vec<f64> = rx.iter().map(|c| c.arg()).collect();
            let sigma_b = linear_phase_sigma(&phases, &[0.0; M]);
            let expected = sigma_b / (2.0 * PI * SPACING);
            let tau = cal.expected_linear_bias_rad;
            assert!(
                (0.9 * expected..1.1 * expected).contains(&tau),
                "seed {seed}: τ {:.4}° against {:.4}°",
                tau.to_degrees(),
                expected.to_degrees()
            );
            assert!(cal.rms_yaw_error_nonlinear_rad >= tau);
            assert!(cal.rms_yaw_error_nonlinear_rad >= cal.nonlinear.sigma_yaw_rad);
            let got: Vec<f64> = cal.rx_calibration.iter().map(|r| r.phase_rad).collect();
            for (k, (g, t)) in off_line(&got)
                .iter()
                .zip(off_line(&phases))
                .enumerate()
                .skip(1)
            {
                let s = cal.rx_calibration_sigma[k].phase_rad;
                assert!(
                    (g - t).abs() < 4.0 * s + 1e-3,
                    "seed {seed}, receiver {k}: {g} vs {t} (σ {s})"
                );
            }
        }
    }

    /// A factory calibration the responses already had divided out, drifted by up to ±10° and
    /// ±0.5 dB per receiver: the result is the factory one times the correction, so it names
    /// the receivers' whole error, and its σ scales with the factory gain. A prior far tighter
    /// than the drift holds the correction at 1.
    #[test]
    fn a_factory_calibration_is_composed_with_the_correction_under_its_prior() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let rx = receivers(&mut rng);
        let drift = receivers_within(&mut rng, 10.0, 0.5);
        let factory: Vec<RxCalibration> = rx
            .iter()
            .zip(&drift)
            .map(|(c, d)| {
                let f = c / d;
                RxCalibration {
                    gain: f.norm(),
                    phase_rad: f.arg(),
                }
            })
            .collect();
        let (pairs, _) = observe(&drift, 12, 60f64.to_radians(), 0.02, &mut rng);
        let plain: Vec<Pair> = pairs.iter().map(|p| p.pair).collect();
        let start = super::super::kabsch::kabsch(&plain).unwrap();
        let with = |prior: ArrayPrior, factory: &[RxCalibration]| {
            self_calibrate(&pairs, &start, noise(), Some(factory), &prior)
        };
        let loose = ArrayPrior {
            phase_rad: 15f64.to_radians(),
            gain_db: 1.0,
        };
        let cal = with(loose, &factory).unwrap();
        assert_eq!(cal.chosen, ArrayModel::Full, "{:?}", cal.warnings);
        let fg = crate::radar::array::gains_of(&factory);
        for k in 1..M {
            let got =
                Complex64::from_polar(cal.rx_calibration[k].gain, cal.rx_calibration[k].phase_rad);
            assert!((got - fg[k] * cal.correction()[k]).norm() < 1e-12);
            let s = cal.rx_calibration_sigma[k];
            assert!(
                wrap((got / rx[k]).arg()).abs() < 4.0 * s.phase_rad,
                "receiver {k}: {got} vs {}",
                rx[k]
            );
            assert!(
                (got.norm() - rx[k].norm()).abs() < 4.0 * s.gain,
                "receiver {k}: {got} vs {}",
                rx[k]
            );
            let own = cal.chosen_fit().receivers_sigma[k];
            assert!((s.gain - own.gain * factory[k].gain).abs() < 1e-12 * s.gain);
            assert_eq!(s.phase_rad, own.phase_rad);
        }
        let tight = ArrayPrior {
            phase_rad: 1e-5,
            gain_db: 1e-4,
        };
        let held = with(tight, &factory).unwrap();
        for (k, c) in held.correction().iter().enumerate() {
            assert!((c - 1.0).norm() < 1e-4, "receiver {k}: {c}");
        }
        let e = with(loose, &factory[..M - 1]).unwrap_err();
        assert!(
            e.to_string()
                .contains("factory calibration has 5 receivers, the responses 6"),
            "{e}"
        );
    }

    /// Too few or too many positions, a non-finite value and responses of different arrays
    /// are each refused by name.
    #[test]
    fn inputs_that_cannot_be_fitted_are_refused() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let rx = receivers(&mut rng);
        let (pairs, _) = observe(&rx, 12, 60f64.to_radians(), 0.02, &mut rng);
        let start = truth();
        let run =
            |p: &[ArrayPair]| self_calibrate(p, &start, noise(), None, &ArrayPrior::default());
        assert!(matches!(
            run(&pairs[..3]),
            Err(CalibError::TooFewPairs { got: 3 })
        ));
        assert!(run(&pairs[..4]).is_ok());
        let many: Vec<ArrayPair> = pairs
            .iter()
            .cycle()
            .take(MAX_POSITIONS + 1)
            .cloned()
            .collect();
        let e = run(&many).unwrap_err();
        assert!(
            e.to_string().contains("at most 400 positions, not 401"),
            "{e}"
        );
        let mut bad = pairs.clone();
        bad[5].pair.lidar[1] = f64::NAN;
        assert!(matches!(run(&bad), Err(CalibError::NonFinite { index: 5 })));
        let mut bad = pairs.clone();
        bad[2].pair.radar[0] = f64::INFINITY;
        assert!(matches!(run(&bad), Err(CalibError::NonFinite { index: 2 })));
        let mut bad = pairs.clone();
        bad[3].response.sigma = 0.0;
        assert!(matches!(run(&bad), Err(CalibError::NonFinite { index: 3 })));
        let mut bad = pairs.clone();
        bad[4].response.re.pop();
        bad[4].response.im.pop();
        let e = run(&bad).unwrap_err();
        assert!(
            e.to_string()
                .contains("position 4's array response has 5 receivers, position 0's 6"),
            "{e}"
        );
    }

    /// Over wide azimuths the full fit recovers receivers `rx` and the yaw within 4σ.
    fn assert_recovered(seed: u64, rx: &[Complex64], rng: &mut rand_pcg::Pcg64) {
        let (pairs, _) = observe(rx, 12, 60f64.to_radians(), 0.02, rng);
        let cal = calibrate(&pairs, None);
        assert_eq!(
            cal.chosen,
            ArrayModel::Full,
            "seed {seed}: {:?}",
            cal.warnings
        );
        let f = cal.chosen_fit();
        // Variance components bring χ²/dof to 1: a fit left under another fit's noise would
        // state σ from that noise.
        assert!(
            (f.chi2_per_dof - 1.0).abs() < 0.1,
            "seed {seed}: χ²/dof {}",
            f.chi2_per_dof
        );
        assert!(
            (f.yaw_rad - truth().yaw_rad).abs() < 4.0 * f.sigma_yaw_rad,
            "seed {seed}: yaw {} against {} (σ {})",
            f.yaw_rad,
            truth().yaw_rad,
            f.sigma_yaw_rad
        );
        for k in 1..M {
            let got = cal.correction()[k];
            let s = cal.rx_calibration_sigma[k].phase_rad;
            assert!(
                wrap((got / rx[k]).arg()).abs() < 4.0 * s,
                "seed {seed}, receiver {k}: {got} against {} (σ {s})",
                rx[k]
            );
        }
    }

    /// An array never calibrated: every receiver's phase anywhere on the circle, its gain
    /// within ±3 dB. The ordinary solve's azimuths are then off by up to 170° here (its start
    /// yaw), and the non-linear fit's yaw cannot absorb the phases' line: only the start that
    /// needs no azimuth finds the full fit.
    #[test]
    fn an_array_never_calibrated_is_recovered() {
        for seed in 0..12 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(200 + seed);
            let rx = receivers_within(&mut rng, 180.0, 3.0);
            assert_recovered(seed, &rx, &mut rng);
        }
    }

    /// Phases along a steep line (a feed-length gradient: 0.6 rad more per receiver, 3 rad at
    /// the last) with ±10° on top: wrapped to ±π they jump by 2π, and the line the yaw and
    /// the fit see must still be the unwrapped one.
    #[test]
    fn a_steep_linear_phase_across_the_array_is_recovered() {
        for seed in 0..4 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(300 + seed);
            let rx: Vec<Complex64> = receivers_within(&mut rng, 10.0, 1.0)
                .iter()
                .enumerate()
                .map(|(k, c)| c * Complex64::from_polar(1.0, 0.6 * k as f64))
                .collect();
            assert_recovered(seed, &rx, &mut rng);
        }
    }

    /// Ranges three times noisier than configured (6 mm against 2 mm, as noisy as the LiDAR's
    /// centroids, so their residuals carry redundancy) and responses twice as noisy as their
    /// stated σ: the variance components find both, within what 24 positions allow (a
    /// variance from ≈ 12 degrees of freedom is within ×/÷ 1.6 of its value at 2σ).
    #[test]
    fn variance_components_find_noise_that_was_stated_wrong() {
        for seed in 0..3 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(400 + seed);
            let rx = receivers(&mut rng);
            let (mut pairs, _) = observe_with(&rx, 24, 60f64.to_radians(), 0.02, 0.006, &mut rng);
            for p in &mut pairs {
                p.response.sigma = 0.01;
            }
            let mut problem = Problem {
                obs: observations(&pairs).unwrap(),
                m: M,
                basis: DMatrix::identity(M - 1, M - 1),
                lidar_sigma: SIGMA_LIDAR,
                lidar_prior: SIGMA_LIDAR,
                range_sigma: 0.002,
                response_factor: 1.0,
                prior: None,
            };
            let mut p = problem.initial(&truth());
            problem.fit_with_variance_components(&mut p).unwrap();
            let r = problem.range_sigma / 0.006;
            assert!(
                (0.6..1.6).contains(&r),
                "seed {seed}: range σ {:.4} m",
                problem.range_sigma
            );
            // The responses' variance: 2n(M − 1) rows against ~5 M parameters, far tighter.
            let f = problem.response_factor / 4.0;
            assert!(
                (0.85..1.15).contains(&f),
                "seed {seed}: response factor {}",
                problem.response_factor
            );
            let l = problem.lidar_sigma / SIGMA_LIDAR;
            assert!(
                (0.6..1.6).contains(&l),
                "seed {seed}: LiDAR σ {}",
                problem.lidar_sigma
            );
        }
    }

    /// The LiDAR centroid's noise relative to 5 m: a fifth of it as the floor, then ∝ r.
    #[test]
    fn lidar_noise_grows_with_range_above_a_floor() {
        assert!((lidar_scale(0.0) - 0.2).abs() < 1e-15);
        assert!((lidar_scale(5.0) - 1.04f64.sqrt()).abs() < 1e-15);
        assert!((lidar_scale(50.0) - 100.04f64.sqrt()).abs() < 1e-12);
    }

    /// `rederived` keeps each pair's range and LiDAR point and turns the radar point to the
    /// given azimuth.
    #[test]
    fn rederived_pairs_keep_the_range_at_the_new_azimuth() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let rx = receivers(&mut rng);
        let (pairs, places) = observe(&rx, 5, 0.5, 0.02, &mut rng);
        let theta: Vec<f64> = places.iter().map(|q| q[1].atan2(q[0])).collect();
        let out = rederived(&pairs, &theta);
        assert_eq!(out.len(), 5);
        for ((o, p), t) in out.iter().zip(&pairs).zip(&theta) {
            let r = p.pair.radar[0].hypot(p.pair.radar[1]);
            assert!(
                (o.radar[0] - r * t.cos()).abs() < 1e-12
                    && (o.radar[1] - r * t.sin()).abs() < 1e-12
            );
            assert_eq!(o.lidar, p.pair.lidar);
        }
    }

    /// A start's parameters hold what it was given: the extrinsic, the receivers relative to
    /// receiver 0 (read back through the model's own `gains`), P at the LiDAR centroids.
    #[test]
    fn a_start_holds_the_receivers_and_the_extrinsic_it_was_given() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let rx: Vec<Complex64> = receivers_within(&mut rng, 180.0, 3.0)
            .iter()
            .map(|c| c * Complex64::from_polar(1.7, 0.4))
            .collect();
        let (pairs, _) = observe(&rx, 6, 0.5, 0.02, &mut rng);
        let problem = full_problem(&pairs);
        let p = problem.full_start(&truth(), &rx);
        assert_eq!(p.len(), 3 + 2 * (M - 1) + 2 * 6);
        assert_eq!(&p[..3], &[truth().x_m, truth().y_m, truth().yaw_rad]);
        for (k, g) in problem.gains(&p).iter().enumerate() {
            assert!((g - rx[k] / rx[0]).norm() < 1e-12, "receiver {k}: {g}");
        }
        for (i, pr) in pairs.iter().enumerate() {
            assert_eq!(problem.position(&p, i), pr.pair.lidar);
        }
    }

    /// The start that needs no azimuth finds the yaw over the whole turn: the LiDAR frame
    /// turned by α about its origin turns the extrinsic by α, and the start follows it to
    /// within 1° (inside the fit's basin: a yaw error δ moves receiver k's phase by about
    /// 2πd·k·cos θ·δ, 0.27 rad at the last receiver for 1°), the place to millimetres.
    #[test]
    fn the_azimuth_free_start_finds_the_yaw_anywhere_on_the_turn() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let rx = receivers_within(&mut rng, 180.0, 3.0);
        let (pairs, _) = observe(&rx, 12, 60f64.to_radians(), 0.02, &mut rng);
        for alpha in [2.0f64, -2.6, 0.9] {
            let (s, c) = alpha.sin_cos();
            let turned = turned(&pairs, alpha);
            let problem = full_problem(&turned);
            let p = problem.azimuth_free_start().unwrap();
            let t = truth();
            let want = [c * t.x_m - s * t.y_m, s * t.x_m + c * t.y_m];
            let yaw_err = wrap(p[2] - (t.yaw_rad + alpha));
            assert!(
                yaw_err.abs() < 1f64.to_radians(),
                "α {alpha}: yaw {yaw_err} off"
            );
            assert!(
                (p[0] - want[0]).hypot(p[1] - want[1]) < 0.005,
                "α {alpha}: place {:?} against {want:?}",
                &p[..2]
            );
        }
    }

    /// The non-linear start from a full fit's receivers whose phases (within ±40°, so that
    /// their line is unambiguous) have no line: the non-linear model is then exact, and its
    /// yaw grid over the whole turn finds the yaw of a LiDAR frame turned by α to within 1°
    /// (the azimuth-free start's bound). Phases spread over the whole circle have no one line:
    /// each branch gives another, and the non-linear fit is then only the comparison.
    #[test]
    fn the_nonlinear_start_finds_the_yaw_of_receivers_without_a_line() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
        let raw: Vec<f64> = receivers_within(&mut rng, 40.0, 1e-9)
            .iter()
            .map(|c| c.arg())
            .collect();
        let off = off_line(&raw);
        let rx: Vec<Complex64> = off
            .iter()
            .map(|p| Complex64::from_polar(1.0, p - off[0]))
            .collect();
        let (pairs, _) = observe(&rx, 12, 60f64.to_radians(), 0.02, &mut rng);
        for alpha in [0.0f64, 2.0, -2.6] {
            let (s, c) = alpha.sin_cos();
            let turned = turned(&pairs, alpha);
            let full = full_problem(&turned);
            let nonlinear = Problem {
                basis: nonlinear_basis(M),
                ..full.clone()
            };
            let t = truth();
            let place = Extrinsic {
                x_m: c * t.x_m - s * t.y_m,
                y_m: s * t.x_m + c * t.y_m,
                yaw_rad: 0.0,
            };
            let p = nonlinear.nonlinear_start(&full, &full.full_start(&place, &rx));
            let yaw_err = wrap(p[2] - (t.yaw_rad + alpha));
            assert!(
                yaw_err.abs() < 1f64.to_radians(),
                "α {alpha}: yaw {yaw_err} off"
            );
            for (k, g) in nonlinear.gains(&p).iter().enumerate() {
                assert!(wrap((g / rx[k]).arg()).abs() < 1e-9, "receiver {k}: {g}");
            }
        }
    }

    /// Of several starts, the fit with the lowest cost wins whichever comes first: a start
    /// 3 rad off in yaw (the array seen from nearly behind) ends in another minimum of the
    /// full model, the true one in the right one. (From 1 rad off and 0.5 it finds the truth.)
    #[test]
    fn the_lowest_cost_of_the_starts_wins() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
        let rx = receivers_within(&mut rng, 180.0, 3.0);
        let (pairs, _) = observe(&rx, 12, 60f64.to_radians(), 0.02, &mut rng);
        let problem = full_problem(&pairs);
        let good = problem.full_start(&truth(), &rx);
        let mut bad = good.clone();
        bad[2] += 3.0;
        let alone = problem.best_of(vec![bad.clone()], true).unwrap();
        assert!(
            wrap(alone.p[2] - truth().yaw_rad).abs() > 0.1,
            "the bad start found the truth: {}",
            alone.p[2]
        );
        for starts in [
            vec![bad.clone(), good.clone()],
            vec![good.clone(), bad.clone()],
        ] {
            let won = problem.best_of(starts, true).unwrap();
            assert!(
                wrap(won.p[2] - truth().yaw_rad).abs() < 0.01,
                "yaw {}",
                won.p[2]
            );
        }
    }

    #[test]
    fn the_nonlinear_basis_has_no_slope_and_is_orthonormal() {
        for m in [3, 4, 8, 12] {
            let b = nonlinear_basis(m);
            assert_eq!(b.ncols(), m - 2);
            let btb = b.transpose() * &b;
            assert!((btb - DMatrix::identity(m - 2, m - 2)).norm() < 1e-12);
            let mean = (m as f64 - 1.0) / 2.0;
            for col in b.column_iter() {
                let slope: f64 = col
                    .iter()
                    .enumerate()
                    .map(|(i, v)| (i as f64 + 1.0 - mean) * v)
                    .sum();
                assert!(slope.abs() < 1e-12, "m = {m}: {slope}");
            }
        }
    }

    /// For i.i.d. phases the slope's standard deviation is s/√Σ(m − m̄)²; a pure line has
    /// no non-linear scatter and implies no linear part.
    /// The phases' estimation variance is taken out of their scatter: var(b) = (s² − v̄)/Σ(m−m̄)²
    /// for a per-receiver variance v (receiver 0's, the reference, 0), never below 0.
    #[test]
    fn linear_phase_sigma_discounts_the_phases_own_noise() {
        let s = 0.05;
        let zig: Vec<f64> = (0..8).map(|m| if m % 2 == 0 { s } else { -s }).collect();
        let s0 = linear_phase_sigma(&zig, &[0.0; 8]);
        let v = 1e-4;
        let mut var = [v; 8];
        var[0] = 0.0;
        let got = linear_phase_sigma(&zig, &var);
        // Σ variances · (n − 2)/n over n − 2 degrees of freedom: 7v/8 off s².
        let want = (s0 * s0 - 7.0 * v / 8.0 / 42.0).sqrt();
        assert!((got - want).abs() < 1e-12, "{got} against {want}");
        assert_eq!(linear_phase_sigma(&zig, &[1.0; 8]), 0.0);
        assert_eq!(linear_phase_sigma(&zig[..2], &[0.0; 2]), 0.0);
    }

    #[test]
    fn linear_phase_sigma_follows_the_scatter() {
        let line: Vec<f64> = (0..8).map(|m| 0.01 * m as f64).collect();
        assert!(linear_phase_sigma(&line, &[0.0; 8]) < 1e-12);
        // Residuals ±s alternating about a line: ss = 8 s² (orthogonal to the line here up
        // to a small slope term), so s² ≈ 8 s² / 6.
        let s = 0.05;
        let zig: Vec<f64> = (0..8).map(|m| if m % 2 == 0 { s } else { -s }).collect();
        let got = linear_phase_sigma(&zig, &[0.0; 8]);
        let sxx = 42.0;
        assert!(
            (got - (8.0 * s * s / 6.0 / sxx).sqrt()).abs() < 0.1 * got,
            "{got}"
        );
    }
    #[test]
    fn trilateration_finds_the_place_the_ranges_agree_on() {
        let t = [0.7f64, -1.9];
        let distances = |points: &[[f64; 2]]| -> Vec<f64> {
            points
                .iter()
                .map(|p| (p[0] - t[0]).hypot(p[1] - t[1]))
                .collect()
        };
        let near = |got: [f64; 2]| (got[0] - t[0]).abs() < 1e-9 && (got[1] - t[1]).abs() < 1e-9;
        let points = [[4.0, 1.0], [6.5, -3.0], [9.0, 2.5], [3.0, -4.0], [7.0, 0.2]];
        let got = trilaterate(&points, &distances(&points)).unwrap();
        assert!(near(got), "{got:?}");
        let line = [[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [5.0, 5.0]];
        assert_eq!(trilaterate(&line, &[1.0, 2.0, 3.0, 4.0]), None);
        // A radar sees its positions over a narrow arc, nearly on one side of a line: the
        // ranges' misfit has a second minimum on the line's other side, so the start matters.
        let arc: Vec<[f64; 2]> = (0..5)
            .map(|i| {
                let (a, r) = (-0.06 + 0.03 * i as f64, 6.0 + 0.5 * (i % 2) as f64);
                [t[0] + r * a.cos(), t[1] + r * a.sin()]
            })
            .collect();
        let got = trilaterate(&arc, &distances(&arc)).unwrap();
        assert!(near(got), "{got:?}");
        // With noisy ranges the squares' linear solution is not the least-squares place: the
        // result must be where the ranges' misfit Σ(|P − t| − r)² is stationary, a minimum.
        let noisy: Vec<f64> = distances(&points)
            .iter()
            .zip([0.05, -0.04, 0.03, 0.06, -0.05])
            .map(|(r, e)| r + e)
            .collect();
        let got = trilaterate(&points, &noisy).unwrap();
        let misfit = |q: [f64; 2]| -> f64 {
            points
                .iter()
                .zip(&noisy)
                .map(|(p, r)| ((p[0] - q[0]).hypot(p[1] - q[1]) - r).powi(2))
                .sum()
        };
        let h = 1e-5;
        let grad = [
            (misfit([got[0] + h, got[1]]) - misfit([got[0] - h, got[1]])) / (2.0 * h),
            (misfit([got[0], got[1] + h]) - misfit([got[0], got[1] - h])) / (2.0 * h),
        ];
        assert!(grad[0].hypot(grad[1]) < 1e-7, "{got:?}: gradient {grad:?}");
        for d in [[1e-3, 0.0], [-1e-3, 0.0], [0.0, 1e-3], [0.0, -1e-3]] {
            assert!(misfit([got[0] + d[0], got[1] + d[1]]) > misfit(got));
        }
    }

    /// A line of 2.5 rad per receiver with ±0.4 rad off it: neighbours differ by up to 3.3
    /// rad, beyond π, so unwrapping neighbour by neighbour would take the wrong branch.
    #[test]
    fn phases_are_unwrapped_onto_their_line_whatever_its_slope() {
        let off = [0.0, 0.4, -0.3, 0.35, -0.4, 0.1, 0.25, -0.2];
        for slope in [2.5, -2.9, 0.3] {
            let truth: Vec<f64> = off
                .iter()
                .enumerate()
                .map(|(m, e)| slope * m as f64 + e - off[0])
                .collect();
            let mut phases: Vec<f64> = truth.iter().map(|&p| wrap(p)).collect();
            unwrap_along(&mut phases);
            for (got, want) in phases.iter().zip(&truth) {
                assert!(
                    (got - want).abs() < 1e-9,
                    "slope {slope}: {phases:?} vs {truth:?}"
                );
            }
        }
    }

    /// A LiDAR centroid paired with the wrong radar detection (another place's range) is left
    /// out by range alone, whatever the azimuths say; too few agreeing is no consensus.
    #[test]
    fn positions_are_picked_by_range_alone() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let rx = receivers_within(&mut rng, 180.0, 3.0);
        let (mut pairs, _) = observe(&rx, 12, 60f64.to_radians(), 0.02, &mut rng);
        let far = pairs[9].pair.radar;
        pairs[4].pair.radar = far;
        let got = range_consensus(&pairs, 0.05, 1).unwrap();
        assert_eq!(got, [0, 1, 2, 3, 5, 6, 7, 8, 9, 10, 11]);
        // The wrong pairing in the first triples tried: a later, larger set must replace it.
        let mut first = pairs.clone();
        first.swap(0, 4);
        let got = range_consensus(&first, 0.05, 1).unwrap();
        assert_eq!(got, (1..12).collect::<Vec<_>>());
        for p in &mut pairs[3..] {
            p.pair.radar = [p.pair.radar[0] * 1.3, p.pair.radar[1] * 1.3];
        }
        assert!(matches!(
            range_consensus(&pairs[..6], 0.05, 1),
            Err(CalibError::NoConsensus { needed: 4, .. })
        ));
        // Exactly as many agreeing as are needed: position 3's range restored.
        let mut four = pairs[..7].to_vec();
        four[3].pair.radar = pairs[3].pair.radar.map(|v| v / 1.3);
        assert_eq!(range_consensus(&four, 0.05, 1).unwrap(), [0, 1, 2, 3]);
        // Beyond 20 positions the triples are drawn at random.
        let (mut many, _) = observe(&rx, 30, 60f64.to_radians(), 0.02, &mut rng);
        let (a, b) = (many[7].pair.radar, many[21].pair.radar);
        many[7].pair.radar = b;
        many[21].pair.radar = a;
        let got = range_consensus(&many, 0.05, 1).unwrap();
        let want: Vec<usize> = (0..30).filter(|&i| i != 7 && i != 21).collect();
        assert_eq!(got, want);
    }
}
