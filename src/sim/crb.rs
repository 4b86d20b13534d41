//! Cramér–Rao bounds for the tag's range and azimuth, from the simulator's ground truth.
//!
//! Model: on receiver m the upper and lower first harmonics are tones of amplitude A_m over
//! N fast-time samples in each of L chirps, with white noise of variance σ² (plus q²/12 for
//! quantisation). A tone's phase is free in every chirp, which leaves the frequency's Fisher
//! information at A²N(N²−1)/(24σ²) per chirp (real samples; Kay, Fundamentals I, §3.7).

use super::radar::RadarTruth;
use crate::radar::config::{RadarConfig, Sampling};
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Standard deviation bounds: range (m), azimuth (rad), one harmonic's frequency (Hz).
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub frequency_hz: f64,
}

pub fn tag_bounds(config: &RadarConfig, truth: &RadarTruth) -> Option<Bounds> {
    let az = truth.azimuth_rad?;
    let n = config.samples_per_chirp as f64;
    let l = config.chirps_per_frame as f64;
    let fs = config.sample_rate_hz;
    let var = truth.noise_std.powi(2) + truth.quantisation_step.powi(2) / 12.0;
    if var <= 0.0 {
        return None;
    }
    // Fisher information factor per unit amplitude²: real samples carry half a complex one.
    let k = match config.sampling {
        Sampling::Real => 1.0 / (2.0 * var),
        Sampling::Complex => 2.0 / var,
    };
    let freq_info = |amps: &[f64]| {
        let e: f64 = amps.iter().map(|a| a * a).sum();
        k * e * l * n * (n * n - 1.0) / 12.0 * (2.0 * PI / fs).powi(2)
    };
    let (iu, il) = (
        freq_info(&truth.upper_amplitude),
        freq_info(&truth.lower_amplitude),
    );
    let var_f_up = 1.0 / iu;
    let var_f_low = 1.0 / il;
    let mph = config.metres_per_hz();
    let range_var = mph * mph * (var_f_up + var_f_low) / 4.0;
    let slope_info = |amps: &[f64]| {
        let w: Vec<f64> = amps.iter().map(|a| k * a * a * l * n).collect();
        let sw: f64 = w.iter().sum();
        let mean = w
            .iter()
            .enumerate()
            .map(|(m, wi)| m as f64 * wi)
            .sum::<f64>()
            / sw;
        w.iter()
            .enumerate()
            .map(|(m, wi)| wi * (m as f64 - mean).powi(2))
            .sum::<f64>()
    };
    let u_var = 1.0 / (slope_info(&truth.upper_amplitude) + slope_info(&truth.lower_amplitude));
    let du_dtheta = 2.0 * PI * config.steering_spacing_wavelengths() * az.cos();
    Some(Bounds {
        range_m: range_var.sqrt(),
        azimuth_rad: u_var.sqrt() / du_dtheta,
        frequency_hz: var_f_up.sqrt(),
    })
}
