//! The tag's measured array response: what each receiver saw of it, relative to receiver 0.
//!
//! The detector's angle snapshots (per chirp group, the upper harmonic's amplitude and the
//! conjugated lower one's, each receiver's configured calibration divided out) all carry one
//! steering vector times the receivers' remaining gain errors, h = c ⊙ a(θ), with
//! a_m = e^{j2πd·m·sin θ}. Its maximum-likelihood estimate is the principal eigenvector of the
//! snapshots' covariance, scaled so that receiver 0 reads 1. An uncalibrated array shows in h
//! whatever the azimuth; array self-calibration (`calib::array`) fits c from the
//! responses of many positions.

use super::config::RxCalibration;
use nalgebra::DMatrix;
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The array response of one detection (or a position's frames, averaged).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct ArrayResponse {
    /// Real and imaginary parts, per receiver, of its complex amplitude over receiver 0's
    /// (receiver 0 reads 1 + 0j), the configured `rx_calibration` divided out.
    pub re: Vec<f64>,
    pub im: Vec<f64>,
    /// Standard deviation of each real component of every receiver's amplitude, receiver 0's
    /// included: its noise there shows as a common complex scale of the whole response.
    pub sigma: f64,
    /// Element spacing in wavelengths at the RF frequency the amplitudes were measured at (the
    /// fitted samples' middle): the steering vector the phases follow.
    pub spacing_wavelengths: f64,
}

impl ArrayResponse {
    /// The response from the angle snapshots (each one value per receiver), or `None` with
    /// fewer than two receivers, no snapshot, or no signal.
    ///
    /// Noise: with K snapshots s_k = α_k h + n_k, n ~ CN(0, σ²I), the covariance R = Σ s sᴴ
    /// has noise eigenvalues K σ² and a principal one λ ≈ Σ|α_k|² ‖h‖²; the unit eigenvector's
    /// error is ≈ CN(0, σ²/λ) per receiver, scaled by 1/|v_0| when it is normalised to
    /// receiver 0.
    pub fn from_snapshots(snapshots: &[Vec<Complex64>], spacing_wavelengths: f64) -> Option<Self> {
        let m = snapshots.first()?.len();
        let k = snapshots.len();
        if m < 2 || snapshots.iter().any(|s| s.len() != m) {
            return None;
        }
        let mut r = DMatrix::<Complex64>::zeros(m, m);
        for s in snapshots {
            for i in 0..m {
                for j in 0..m {
                    r[(i, j)] += s[i] * s[j].conj();
                }
            }
        }
        let trace: f64 = (0..m).map(|i| r[(i, i)].re).sum();
        let eig = nalgebra::SymmetricEigen::new(r);
        let (top, lambda) = eig
            .eigenvalues
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, &l)| (i, l))?;
        let v = eig.eigenvectors.column(top);
        let v0 = v[0];
        if lambda.is_nan() || lambda <= 0.0 || v0.norm() < 1e-12 || !lambda.is_finite() {
            return None;
        }
        let h: Vec<Complex64> = v.iter().map(|x| x / v0).collect();
        let noise = ((trace - lambda).max(0.0) / ((m - 1) as f64 * k as f64)).max(0.0);
        let sigma = (noise / (2.0 * lambda)).sqrt() / v0.norm();
        if !h.iter().all(|x| x.re.is_finite() && x.im.is_finite()) || !sigma.is_finite() {
            return None;
        }
        Some(ArrayResponse {
            re: h.iter().map(|x| x.re).collect(),
            im: h.iter().map(|x| x.im).collect(),
            sigma,
            spacing_wavelengths,
        })
    }

    pub fn values(&self) -> Vec<Complex64> {
        self.re
            .iter()
            .zip(&self.im)
            .map(|(&re, &im)| Complex64::new(re, im))
            .collect()
    }

    /// Shape checks for a response read from a client: one value per receiver, finite, a
    /// positive noise and a physical spacing.
    pub fn check(&self) -> Result<(), String> {
        if self.re.len() < 2 || self.re.len() != self.im.len() {
            return Err(format!(
                "array_response needs re and im of one length ≥ 2, not {} and {}",
                self.re.len(),
                self.im.len()
            ));
        }
        if !self.re.iter().chain(&self.im).all(|v| v.is_finite()) {
            return Err("array_response has a non-finite amplitude".into());
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(format!(
                "array_response.sigma must be finite and positive, not {}",
                self.sigma
            ));
        }
        if !(self.spacing_wavelengths.is_finite()
            && self.spacing_wavelengths > 0.0
            && self.spacing_wavelengths <= 10.0)
        {
            return Err(format!(
                "array_response.spacing_wavelengths must be in (0, 10], not {}",
                self.spacing_wavelengths
            ));
        }
        Ok(())
    }

    /// The inverse-variance mean of responses of one array (a position's frames), or `None`
    /// when they are empty or disagree in receivers or spacing.
    pub fn mean(responses: &[&ArrayResponse]) -> Option<ArrayResponse> {
        let first = responses.first()?;
        let m = first.re.len();
        if responses.iter().any(|r| {
            r.re.len() != m
                || (r.spacing_wavelengths - first.spacing_wavelengths).abs()
                    > 1e-9 * first.spacing_wavelengths
        }) {
            return None;
        }
        let mut sum = vec![Complex64::default(); m];
        let mut weight = 0.0;
        for r in responses {
            let w = 1.0 / (r.sigma * r.sigma);
            for (s, v) in sum.iter_mut().zip(r.values()) {
                *s += v * w;
            }
            weight += w;
        }
        if !(weight.is_finite() && weight > 0.0) {
            return None;
        }
        let h: Vec<Complex64> = sum.iter().map(|s| s / weight).collect();
        Some(ArrayResponse {
            re: h.iter().map(|x| x.re).collect(),
            im: h.iter().map(|x| x.im).collect(),
            sigma: weight.sqrt().recip(),
            spacing_wavelengths: first.spacing_wavelengths,
        })
    }

    /// The azimuth this response gives once `correction` (per receiver, its complex gain in
    /// the `rx_calibration` convention, on top of what was divided out already) is divided
    /// out: the single-source maximum-likelihood direction, argmax |a(θ)ᴴ h|², by a 0.25°
    /// grid over ±90° and golden-section refinement.
    pub fn azimuth(&self, correction: &[Complex64]) -> Option<f64> {
        let h: Vec<Complex64> = self
            .values()
            .iter()
            .zip(correction)
            .map(|(v, c)| v / c)
            .collect();
        if h.len() != self.re.len() {
            return None;
        }
        let d = self.spacing_wavelengths;
        let misfit = |theta: f64| {
            let w = 2.0 * PI * d * theta.sin();
            let s: Complex64 = h
                .iter()
                .enumerate()
                .map(|(m, x)| x * Complex64::from_polar(1.0, -w * m as f64))
                .sum();
            -s.norm_sqr()
        };
        let step = 0.25f64.to_radians();
        let n = (PI / step).floor() as usize;
        let (mut best, mut best_v) = (0.0, f64::INFINITY);
        for i in 0..=n {
            let t = -PI / 2.0 + i as f64 * step;
            let v = misfit(t);
            if v < best_v {
                (best, best_v) = (t, v);
            }
        }
        let lo = (best - step).max(-PI / 2.0);
        let hi = (best + step).min(PI / 2.0);
        let (t, _) = super::music::golden_min(misfit, lo, hi, 1e-12);
        Some(t)
    }
}

/// A receiver calibration as complex gains, receiver 0 first.
pub fn gains_of(cal: &[RxCalibration]) -> Vec<Complex64> {
    cal.iter()
        .map(|r| Complex64::from_polar(r.gain, r.phase_rad))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    fn steering(theta: f64, d: f64, m: usize) -> Vec<Complex64> {
        (0..m)
            .map(|k| Complex64::from_polar(1.0, 2.0 * PI * d * k as f64 * theta.sin()))
            .collect()
    }

    /// The response recovers c ⊙ a(θ) / (c_0 a_0), and its stated noise matches the scatter
    /// over seeds (within 15 % over 400 trials: the sample standard deviation's own relative
    /// spread is 1/√(2·400·14) ≈ 0.7 %, the first-order noise model's error at 20 dB a few %).
    #[test]
    fn response_is_the_steering_times_the_gains_with_its_noise() {
        let (m, k, d, theta) = (8, 8, 0.5, 0.4);
        let c: Vec<Complex64> = (0..m)
            .map(|i| Complex64::from_polar(1.0 + 0.03 * i as f64, 0.05 * (i as f64).sin()))
            .collect();
        let truth: Vec<Complex64> = steering(theta, d, m)
            .iter()
            .zip(&c)
            .map(|(a, g)| a * g / (c[0]))
            .collect();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let noise = 0.1;
        let (mut sq, mut stated, trials) = (0.0, 0.0, 400);
        for _ in 0..trials {
            let snaps: Vec<Vec<Complex64>> = (0..k)
                .map(|s| {
                    let alpha = Complex64::from_polar(1.0, s as f64 * 0.7);
                    (0..m)
                        .map(|i| {
                            let n = Complex64::new(
                                rng.sample::<f64, _>(StandardNormal),
                                rng.sample::<f64, _>(StandardNormal),
                            ) * (noise / 2f64.sqrt());
                            alpha * c[i] * steering(theta, d, m)[i] + n
                        })
                        .collect()
                })
                .collect();
            let r = ArrayResponse::from_snapshots(&snaps, d).unwrap();
            // The common scale receiver 0's noise puts on the response is fitted out, as the
            // self-calibration's per-position amplitude does.
            let h = r.values();
            let beta = h
                .iter()
                .zip(&truth)
                .map(|(a, b)| a * b.conj())
                .sum::<Complex64>()
                / truth.iter().map(|b| b.norm_sqr()).sum::<f64>();
            for (a, b) in h.iter().zip(&truth) {
                let e = a - beta * b;
                sq += e.norm_sqr() / 2.0;
            }
            stated += r.sigma * r.sigma;
        }
        // m − 1 components of the 2m are free once the common scale (2 real) is fitted.
        let measured = sq / (trials as f64 * (m as f64 - 1.0));
        let ratio = (measured / (stated / trials as f64)).sqrt();
        assert!((0.85..1.15).contains(&ratio), "measured/stated σ = {ratio}");
    }

    #[test]
    fn azimuth_of_a_clean_response_and_with_a_correction() {
        let (m, d, theta) = (8, 0.5, -0.6);
        let c: Vec<Complex64> = (0..m)
            .map(|i| Complex64::from_polar(1.0, 0.1 * i as f64 * i as f64 / 8.0))
            .collect();
        let h: Vec<Complex64> = steering(theta, d, m)
            .iter()
            .zip(&c)
            .map(|(a, g)| a * g)
            .collect();
        let r = ArrayResponse {
            re: h.iter().map(|x| x.re).collect(),
            im: h.iter().map(|x| x.im).collect(),
            sigma: 1e-3,
            spacing_wavelengths: d,
        };
        let ideal = vec![Complex64::new(1.0, 0.0); m];
        // A smooth maximum is located to about √ε of its width by value comparisons alone.
        assert!((r.azimuth(&c).unwrap() - theta).abs() < 1e-7);
        // Uncorrected, the quadratic phase error moves the azimuth.
        assert!((r.azimuth(&ideal).unwrap() - theta).abs() > 1e-3);
    }

    #[test]
    fn mean_weights_by_inverse_variance_and_refuses_mixed_arrays() {
        let a = ArrayResponse {
            re: vec![1.0, 0.0],
            im: vec![0.0, 1.0],
            sigma: 0.1,
            spacing_wavelengths: 0.5,
        };
        let b = ArrayResponse {
            re: vec![1.0, 0.0],
            im: vec![0.0, -1.0],
            sigma: 0.2,
            spacing_wavelengths: 0.5,
        };
        let m = ArrayResponse::mean(&[&a, &b]).unwrap();
        // Weights 100 and 25: (100 − 25) / 125.
        assert!((m.im[1] - 0.6).abs() < 1e-12);
        assert!((m.sigma - (1.0f64 / 125.0).sqrt()).abs() < 1e-12);
        let other = ArrayResponse {
            spacing_wavelengths: 0.6,
            ..b.clone()
        };
        assert!(ArrayResponse::mean(&[&a, &other]).is_none());
        assert!(ArrayResponse::mean(&[]).is_none());
    }
}
