//! Spectral building blocks: the windowed, zero-padded range FFT (real or complex input), the
//! Doppler FFT over a few range bins, the slow-time DFT at one Doppler, and the band-pass
//! decimator that hands MUSIC a short sequence holding only the band of interest.
//!
//! FFT plans are built once per configuration and held by the detectors; every buffer a frame
//! needs lives in a caller-owned workspace so a worker reuses it frame after frame.

use super::config::{RadarConfig, Sampling, Window};
use super::cube::{Cube, Samples};
use realfft::{RealFftPlanner, RealToComplex};
use rustfft::num_complex::{Complex32, Complex64};
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::sync::Arc;

/// Per-chirp range FFT, real-to-complex for real sampling.
#[derive(Clone)]
pub struct RangeFft {
    n: usize,
    nfft: usize,
    window: Vec<f32>,
    kind: RangeKind,
}

#[derive(Clone)]
enum RangeKind {
    Real(Arc<dyn RealToComplex<f32>>),
    Complex(Arc<dyn Fft<f32>>),
}

/// Scratch for [`RangeFft::transform`].
#[derive(Default)]
pub struct RangeScratch {
    real_in: Vec<f32>,
    complex_buf: Vec<Complex32>,
    scratch: Vec<Complex32>,
}

impl RangeFft {
    pub fn new(config: &RadarConfig, window: Window) -> Self {
        let n = config.samples_per_chirp;
        let nfft = config.processing.range_fft_size;
        let window = window
            .coefficients(n)
            .into_iter()
            .map(|w| w as f32)
            .collect();
        let kind = match config.sampling {
            Sampling::Real => RangeKind::Real(RealFftPlanner::<f32>::new().plan_fft_forward(nfft)),
            Sampling::Complex => {
                RangeKind::Complex(FftPlanner::<f32>::new().plan_fft_forward(nfft))
            }
        };
        RangeFft {
            n,
            nfft,
            window,
            kind,
        }
    }

    /// Number of output bins: nfft/2 + 1 for real input, nfft for complex.
    pub fn bins(&self) -> usize {
        match self.kind {
            RangeKind::Real(_) => self.nfft / 2 + 1,
            RangeKind::Complex(_) => self.nfft,
        }
    }

    pub fn nfft(&self) -> usize {
        self.nfft
    }

    pub fn scratch(&self) -> RangeScratch {
        let mut s = RangeScratch::default();
        match &self.kind {
            RangeKind::Real(p) => {
                s.real_in = p.make_input_vec();
                s.complex_buf = p.make_output_vec();
                s.scratch = p.make_scratch_vec();
            }
            RangeKind::Complex(p) => {
                s.complex_buf = vec![Complex32::default(); self.nfft];
                s.scratch = vec![Complex32::default(); p.get_inplace_scratch_len()];
            }
        }
        s
    }

    /// Transforms chirp (antenna, chirp) of `cube`; the spectrum is left in the scratch's
    /// output buffer and returned.
    pub fn transform<'a>(
        &self,
        cube: &Cube,
        antenna: usize,
        chirp: usize,
        s: &'a mut RangeScratch,
    ) -> &'a [Complex32] {
        let off = cube.offset(antenna, chirp);
        match (&self.kind, &cube.data) {
            (RangeKind::Real(plan), Samples::Real(v)) => {
                let src = &v[off..off + self.n];
                for ((d, x), w) in s.real_in.iter_mut().zip(src).zip(&self.window) {
                    *d = x * w;
                }
                s.real_in[self.n..].iter_mut().for_each(|d| *d = 0.0);
                plan.process_with_scratch(&mut s.real_in, &mut s.complex_buf, &mut s.scratch)
                    .expect("buffer sizes come from the plan");
            }
            (RangeKind::Complex(plan), Samples::Complex(v)) => {
                let src = &v[off..off + self.n];
                for ((d, x), w) in s.complex_buf.iter_mut().zip(src).zip(&self.window) {
                    *d = x * *w;
                }
                s.complex_buf[self.n..]
                    .iter_mut()
                    .for_each(|d| *d = Complex32::default());
                plan.process_with_scratch(&mut s.complex_buf, &mut s.scratch);
            }
            _ => unreachable!("cube sampling is checked against the config before processing"),
        }
        &s.complex_buf
    }
}

/// Signed frequency of FFT bin `k` of an `n`-point transform at rate `rate`.
pub fn bin_frequency(k: usize, n: usize, rate: f64) -> f64 {
    let k = k as f64;
    let n_f = n as f64;
    if k < n_f / 2.0 {
        k * rate / n_f
    } else {
        (k - n_f) * rate / n_f
    }
}

/// Maps a signed frequency to the nearest bin of an `n`-point transform.
pub fn frequency_bin(f: f64, n: usize, rate: f64) -> usize {
    let k = (f / rate * n as f64).round() as i64;
    k.rem_euclid(n as i64) as usize
}

/// Slow-time DFT at one Doppler frequency for every antenna and fast-time sample, split over
/// contiguous chirp groups: out[g][m][n] = Σ_{l ∈ g} w_l x[m,l,n] e^{−j2π f_D l T_r}.
pub fn slow_time_dft(
    cube: &Cube,
    window: &[f64],
    doppler_hz: f64,
    chirp_interval_s: f64,
    groups: usize,
    out: &mut Vec<Vec<Vec<Complex64>>>,
) {
    let (m_count, l_count, n_count) = (cube.antennas, cube.chirps, cube.samples);
    out.resize_with(groups, Vec::new);
    for g in out.iter_mut() {
        g.resize_with(m_count, Vec::new);
        for a in g.iter_mut() {
            a.clear();
            a.resize(n_count, Complex64::default());
        }
    }
    for l in 0..l_count {
        let g = l * groups / l_count;
        let ph = -2.0 * PI * doppler_hz * l as f64 * chirp_interval_s;
        let rot = Complex64::from_polar(window[l], ph);
        for m in 0..m_count {
            let off = cube.offset(m, l);
            let acc = &mut out[g][m];
            match &cube.data {
                Samples::Real(v) => {
                    for (a, &x) in acc.iter_mut().zip(&v[off..off + n_count]) {
                        *a += rot * x as f64;
                    }
                }
                Samples::Complex(v) => {
                    for (a, x) in acc.iter_mut().zip(&v[off..off + n_count]) {
                        *a += rot * Complex64::new(x.re as f64, x.im as f64);
                    }
                }
            }
        }
    }
}

/// Mixes a band centred on `centre_hz` down to DC, low-passes it with a Kaiser-windowed sinc
/// and keeps every `factor`-th valid output (no edge transients). Tones keep their
/// frequencies relative to the centre, so MUSIC on the output measures them directly.
#[derive(Debug, Clone)]
pub struct Decimator {
    pub factor: usize,
    taps: Vec<f64>,
    rate_hz: f64,
}

impl Decimator {
    /// Designs for a pass band of ±`half_band_hz` with `stop_db` of rejection of everything
    /// that would alias into it.
    pub fn design(rate_hz: f64, half_band_hz: f64, stop_db: f64, input_len: usize) -> Decimator {
        let mut factor = ((rate_hz / (4.0 * half_band_hz)).floor() as usize).max(1);
        loop {
            let out_rate = rate_hz / factor as f64;
            let transition = (out_rate - 2.0 * half_band_hz).max(rate_hz * 1e-3);
            let dw = 2.0 * PI * transition / rate_hz;
            let mut ntaps = ((stop_db - 8.0) / (2.285 * dw)).ceil() as usize + 1;
            ntaps |= 1;
            if factor == 1 {
                return Decimator {
                    factor,
                    taps: vec![1.0],
                    rate_hz,
                };
            }
            let valid = input_len.saturating_sub(ntaps) / factor + 1;
            if ntaps * 4 <= input_len && valid >= 24 {
                let beta = if stop_db > 50.0 {
                    0.1102 * (stop_db - 8.7)
                } else if stop_db >= 21.0 {
                    0.5842 * (stop_db - 21.0).powf(0.4) + 0.07886 * (stop_db - 21.0)
                } else {
                    0.0
                };
                let cutoff = 0.5 / factor as f64;
                let mid = (ntaps - 1) as f64 / 2.0;
                let i0b = bessel_i0(beta);
                let mut taps: Vec<f64> = (0..ntaps)
                    .map(|i| {
                        let t = i as f64 - mid;
                        let sinc = if t == 0.0 {
                            2.0 * cutoff
                        } else {
                            (2.0 * PI * cutoff * t).sin() / (PI * t)
                        };
                        let r = t / mid;
                        sinc * bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0b
                    })
                    .collect();
                let sum: f64 = taps.iter().sum();
                taps.iter_mut().for_each(|t| *t /= sum);
                return Decimator {
                    factor,
                    taps,
                    rate_hz,
                };
            }
            factor -= 1;
        }
    }

    pub fn output_rate_hz(&self) -> f64 {
        self.rate_hz / self.factor as f64
    }

    pub fn output_len(&self, input_len: usize) -> usize {
        if input_len < self.taps.len() {
            0
        } else {
            (input_len - self.taps.len()) / self.factor + 1
        }
    }

    /// ω (radians per output sample) of a tone at `freq_hz` after mixing by `centre_hz`.
    pub fn omega(&self, freq_hz: f64, centre_hz: f64) -> f64 {
        2.0 * PI * (freq_hz - centre_hz) * self.factor as f64 / self.rate_hz
    }

    pub fn frequency(&self, omega: f64, centre_hz: f64) -> f64 {
        centre_hz + omega * self.rate_hz / (2.0 * PI * self.factor as f64)
    }

    pub fn run(&self, input: &[Complex64], centre_hz: f64, out: &mut Vec<Complex64>) {
        out.clear();
        let count = self.output_len(input.len());
        let w = -2.0 * PI * centre_hz / self.rate_hz;
        let mixed: Vec<Complex64> = input
            .iter()
            .enumerate()
            .map(|(n, x)| x * Complex64::from_polar(1.0, w * n as f64))
            .collect();
        for k in 0..count {
            let seg = &mixed[k * self.factor..k * self.factor + self.taps.len()];
            out.push(seg.iter().zip(&self.taps).map(|(x, h)| x * *h).sum());
        }
    }
}

fn bessel_i0(x: f64) -> f64 {
    let mut sum = 1.0;
    let mut term = 1.0;
    let q = x * x / 4.0;
    for k in 1..200 {
        term *= q / (k as f64 * k as f64);
        sum += term;
        if term < sum * 1e-17 {
            break;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn naive_dft(x: &[f64], nfft: usize) -> Vec<Complex64> {
        (0..nfft)
            .map(|k| {
                x.iter()
                    .enumerate()
                    .map(|(n, &v)| {
                        Complex64::from_polar(v, -2.0 * PI * (k * n) as f64 / nfft as f64)
                    })
                    .sum()
            })
            .collect()
    }

    #[test]
    fn range_fft_matches_naive_dft() {
        let mut c = RadarConfig::paper();
        c.rx_antennas = 2;
        c.chirps_per_frame = 4;
        c.samples_per_chirp = 100;
        c.processing.range_fft_size = 128;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let data: Vec<f32> = (0..800)
            .map(|_| rng.random_range(-1000.0..1000.0))
            .collect();
        let cube = Cube::new([2, 4, 100], Samples::Real(data.clone())).unwrap();
        let fft = RangeFft::new(&c, Window::Hann);
        let mut s = fft.scratch();
        let w = Window::Hann.coefficients(100);
        for (m, l) in [(0, 0), (1, 3)] {
            let off = cube.offset(m, l);
            let x: Vec<f64> = (0..100).map(|n| data[off + n] as f64 * w[n]).collect();
            let want = naive_dft(&x, 128);
            let got = fft.transform(&cube, m, l, &mut s).to_vec();
            assert_eq!(got.len(), 65);
            for k in 0..65 {
                let g = Complex64::new(got[k].re as f64, got[k].im as f64);
                assert!(
                    (g - want[k]).norm() < 1e-3 * (1.0 + want[k].norm()),
                    "bin {k}"
                );
            }
        }
    }

    #[test]
    fn decimator_passes_band_and_rejects_alias() {
        let fs = 2e6;
        let d = Decimator::design(fs, 57e3, 80.0, 992);
        assert!(d.factor >= 4, "factor {}", d.factor);
        let tone = |f: f64| -> Vec<Complex64> {
            (0..992)
                .map(|n| Complex64::from_polar(1.0, 2.0 * PI * f * n as f64 / fs))
                .collect()
        };
        let mut out = Vec::new();
        d.run(&tone(540e3), 500e3, &mut out);
        let pass = out.iter().map(|z| z.norm()).sum::<f64>() / out.len() as f64;
        assert!((pass - 1.0).abs() < 1e-3, "passband gain {pass}");
        // Check that the decimated tone has the right frequency.
        let w = d.omega(540e3, 500e3);
        let r = out[1] / out[0];
        assert!((r.arg() - w).abs() < 1e-9);
        // A tone that would alias onto the pass band after decimation is rejected.
        let alias = 500e3 + d.output_rate_hz() - 20e3;
        d.run(&tone(alias), 500e3, &mut out);
        let stop = out.iter().map(|z| z.norm()).fold(0.0, f64::max);
        assert!(stop < 1e-3, "alias leaks {stop}");
    }

    #[test]
    fn bins_and_frequencies_round_trip() {
        assert_eq!(bin_frequency(3, 8, 8.0), 3.0);
        assert_eq!(bin_frequency(5, 8, 8.0), -3.0);
        assert_eq!(frequency_bin(-3.0, 8, 8.0), 5);
    }
}
