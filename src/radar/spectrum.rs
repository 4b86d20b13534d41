//! Spectral building blocks: the windowed, zero-padded range FFT (real or complex input), the
//! Doppler FFT over a few range bins, the slow-time DFT at one Doppler, and the band-pass
//! decimator that hands MUSIC a short sequence holding only the band of interest.
//!
//! FFT plans are built once per configuration and held by the detectors; every buffer a frame
//! needs lives in a caller-owned workspace so a worker reuses it frame after frame.

use super::config::{RadarConfig, Sampling, Window};
use super::cube::{Cube, RealSample, Samples};
use super::kernels::{self, LANES};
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
    Real(Arc<dyn RealToComplex<f32>>, Option<Pruned>),
    Complex(Arc<dyn Fft<f32>>),
}

/// The real FFT split by hand, for spectra needed at a few bins only: the N/2-point complex
/// FFT of the samples packed in pairs, then the even/odd separation realfft runs over every
/// bin done for the wanted bins alone (for the tag's 62 of 513, most of a real FFT's
/// post-processing is skipped).
#[derive(Clone)]
struct Pruned {
    half: Arc<dyn Fft<f32>>,
    /// Per bin k ≤ N/2: t = −j/2 · e^{−j2πk/N}, so the split is
    /// X[k] = (Z[k] + Z*[h−k])/2 + t·(Z[k] − Z*[h−k]), indices mod h = N/2.
    twiddles: Vec<Complex32>,
}

/// Range bins for [`RangeFft::transform_bins_summing`], with the runs of consecutive bins inside
/// the half spectrum that the vectorised split can take (several tags' regions are several
/// runs), decided once instead of per chirp; `None` when some bin falls outside them.
#[derive(Debug, Clone)]
pub struct BinSet {
    bins: Vec<usize>,
    /// (index of the run's first bin in `bins`, its bin, length).
    bands: Option<Vec<(usize, usize, usize)>>,
}

impl BinSet {
    pub fn bins(&self) -> &[usize] {
        &self.bins
    }
}

/// Scratch for [`RangeFft::transform`], with the running slow-time sum that
/// [`RangeFft::transform_summing`] adds each windowed chirp to.
#[derive(Default)]
pub struct RangeScratch {
    real_in: Vec<f32>,
    complex_buf: Vec<Complex32>,
    scratch: Vec<Complex32>,
    sum_real: Vec<f32>,
    sum_complex: Vec<Complex32>,
    packed: Vec<Complex32>,
    half_scratch: Vec<Complex32>,
}

/// The f32 pairs of a complex slice, for writing real samples two to a complex value.
fn as_floats(z: &mut [Complex32]) -> &mut [f32] {
    // SAFETY: Complex<f32> is #[repr(C)] { re: f32, im: f32 }, so n of them are 2n
    // contiguous, aligned f32; the borrow is carried over to the result.
    unsafe { std::slice::from_raw_parts_mut(z.as_mut_ptr().cast::<f32>(), z.len() * 2) }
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
            Sampling::Real => {
                let h = nfft / 2;
                let pruned = nfft.is_multiple_of(2).then(|| Pruned {
                    half: FftPlanner::<f32>::new().plan_fft_forward(h),
                    twiddles: (0..=h)
                        .map(|k| {
                            let z = Complex64::from_polar(0.5, -2.0 * PI * k as f64 / nfft as f64)
                                * Complex64::new(0.0, -1.0);
                            Complex32::new(z.re as f32, z.im as f32)
                        })
                        .collect(),
                });
                RangeKind::Real(RealFftPlanner::<f32>::new().plan_fft_forward(nfft), pruned)
            }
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
            RangeKind::Real(..) => self.nfft / 2 + 1,
            RangeKind::Complex(_) => self.nfft,
        }
    }

    pub fn nfft(&self) -> usize {
        self.nfft
    }

    /// `bins` (each below [`bins`](Self::bins)) prepared for
    /// [`transform_bins_summing`](Self::transform_bins_summing).
    pub fn bin_set(&self, bins: Vec<usize>) -> BinSet {
        let h = self.nfft / 2;
        let mut runs: Vec<(usize, usize, usize)> = Vec::new();
        for (i, &k) in bins.iter().enumerate() {
            match runs.last_mut() {
                Some((_, k0, len)) if *k0 + *len == k => *len += 1,
                _ => runs.push((i, k, 1)),
            }
        }
        let pruned = matches!(self.kind, RangeKind::Real(_, Some(_)));
        let inside = runs.iter().all(|&(_, k0, len)| k0 >= 1 && k0 + len <= h);
        let bands = (pruned && inside && !runs.is_empty()).then_some(runs);
        BinSet { bins, bands }
    }

    pub fn scratch(&self) -> RangeScratch {
        let mut s = RangeScratch::default();
        match &self.kind {
            RangeKind::Real(p, pruned) => {
                s.real_in = p.make_input_vec();
                s.complex_buf = p.make_output_vec();
                s.scratch = p.make_scratch_vec();
                s.sum_real = vec![0.0; self.n];
                if let Some(h) = pruned {
                    s.packed = vec![Complex32::default(); self.nfft / 2];
                    s.half_scratch = vec![Complex32::default(); h.half.get_inplace_scratch_len()];
                }
            }
            RangeKind::Complex(p) => {
                s.complex_buf = vec![Complex32::default(); self.nfft];
                s.scratch = vec![Complex32::default(); p.get_inplace_scratch_len()];
                s.sum_complex = vec![Complex32::default(); self.n];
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
        self.load(cube, antenna, chirp, None, s);
        self.run(s)
    }

    /// As [`transform`](Self::transform), also adding `weight` × the windowed chirp to the
    /// scratch's slow-time sum: by linearity the FFT of that sum
    /// ([`sum_spectrum`](Self::sum_spectrum)) is the weighted sum of the chirps' spectra, for
    /// one extra FFT instead of a multiply-add per bin and chirp.
    pub fn transform_summing<'a>(
        &self,
        cube: &Cube,
        antenna: usize,
        chirp: usize,
        weight: f32,
        s: &'a mut RangeScratch,
    ) -> &'a [Complex32] {
        self.load(cube, antenna, chirp, Some(weight), s);
        self.run(s)
    }

    /// As [`transform_summing`](Self::transform_summing), but only the spectrum's values at
    /// `bins` are computed, scaled by `weight` (the spectrum of the weighted chirp, which is
    /// what the sum receives) and written to `out[i · stride]` for `bins[i]`: a pruned real
    /// FFT for real sampling (vectorised where the bins are contiguous, as the tag's region
    /// is), the full complex FFT for complex.
    pub fn transform_bins_summing(
        &self,
        cube: &Cube,
        (antenna, chirp): (usize, usize),
        weight: f32,
        bins: &BinSet,
        s: &mut RangeScratch,
        (out, stride): (&mut [Complex32], usize),
    ) {
        let (bands, bins) = (&bins.bands, &bins.bins[..]);
        let RangeKind::Real(_, Some(p)) = &self.kind else {
            let spectrum = self.transform_summing(cube, antenna, chirp, weight, s);
            for (i, &k) in bins.iter().enumerate() {
                out[i * stride] = spectrum[k] * weight;
            }
            return;
        };
        let off = cube.offset(antenna, chirp);
        let n = self.n;
        let packed = as_floats(&mut s.packed);
        let sum = Some((&mut s.sum_real[..], weight));
        match &cube.data {
            Samples::Int16(v) => kernels::window_into(&v[off..off + n], &self.window, packed, sum),
            Samples::Real(v) => kernels::window_into(&v[off..off + n], &self.window, packed, sum),
            Samples::Complex(_) => {
                unreachable!("cube sampling is checked against the config before processing")
            }
        }
        packed[n..].fill(0.0);
        p.half
            .process_with_scratch(&mut s.packed, &mut s.half_scratch);
        let z = &s.packed[..];
        let h = z.len();
        if let Some(bands) = bands {
            for &(i0, k0, len) in bands {
                let t = &p.twiddles[k0..k0 + len];
                kernels::split_band(z, k0, t, weight, &mut out[i0 * stride..], stride);
            }
            return;
        }
        for (i, &k) in bins.iter().enumerate() {
            // Z is h-periodic: bin h reads Z[0], and so does the mirror of bins 0 and h.
            let (a, b) = if k == 0 || k == h { (0, 0) } else { (k, h - k) };
            let (za, zb) = (z[a], z[b].conj());
            out[i * stride] = ((za + zb) * 0.5 + p.twiddles[k] * (za - zb)) * weight;
        }
    }

    /// The spectrum of the slow-time sum, which is then reset to zero.
    pub fn sum_spectrum<'a>(&self, s: &'a mut RangeScratch) -> &'a [Complex32] {
        match self.kind {
            RangeKind::Real(..) => {
                s.real_in[..self.n].copy_from_slice(&s.sum_real);
                s.real_in[self.n..].fill(0.0);
                s.sum_real.fill(0.0);
            }
            RangeKind::Complex(_) => {
                s.complex_buf[..self.n].copy_from_slice(&s.sum_complex);
                s.complex_buf[self.n..].fill(Complex32::default());
                s.sum_complex.fill(Complex32::default());
            }
        }
        self.run(s)
    }

    /// Converts, windows and zero-pads one chirp into the FFT input, in one pass.
    fn load(
        &self,
        cube: &Cube,
        antenna: usize,
        chirp: usize,
        weight: Option<f32>,
        s: &mut RangeScratch,
    ) {
        let off = cube.offset(antenna, chirp);
        let n = self.n;
        match (&self.kind, &cube.data) {
            (RangeKind::Real(..), Samples::Int16(v)) => {
                load_real(&v[off..off + n], &self.window, weight, s)
            }
            (RangeKind::Real(..), Samples::Real(v)) => {
                load_real(&v[off..off + n], &self.window, weight, s)
            }
            (RangeKind::Complex(_), Samples::Complex(v)) => {
                let src = &v[off..off + n];
                for ((d, x), w) in s.complex_buf.iter_mut().zip(src).zip(&self.window) {
                    *d = x * *w;
                }
                if let Some(wt) = weight {
                    for (a, d) in s.sum_complex.iter_mut().zip(&s.complex_buf) {
                        *a += d * wt;
                    }
                }
                s.complex_buf[n..].fill(Complex32::default());
            }
            _ => unreachable!("cube sampling is checked against the config before processing"),
        }
    }

    fn run<'a>(&self, s: &'a mut RangeScratch) -> &'a [Complex32] {
        match &self.kind {
            RangeKind::Real(plan, _) => {
                plan.process_with_scratch(&mut s.real_in, &mut s.complex_buf, &mut s.scratch)
                    .expect("buffer sizes come from the plan");
            }
            RangeKind::Complex(plan) => {
                plan.process_with_scratch(&mut s.complex_buf, &mut s.scratch)
            }
        }
        &s.complex_buf
    }
}

fn load_real<T: RealSample>(src: &[T], window: &[f32], weight: Option<f32>, s: &mut RangeScratch) {
    let n = src.len();
    let sum = weight.map(|w| (&mut s.sum_real[..], w));
    kernels::window_into(src, window, &mut s.real_in, sum);
    s.real_in[n..].fill(0.0);
}

/// The hardware floor the tag pipeline is measured against: every sample read once and one
/// FFT of every chirp of every antenna at the range FFT size (real-to-complex for real
/// sampling), with no window, no bookkeeping and nothing kept.
pub struct FloorFft {
    fft: RangeFft,
    scratch: RangeScratch,
}

impl FloorFft {
    pub fn new(config: &RadarConfig) -> FloorFft {
        let fft = RangeFft::new(config, Window::Rectangular);
        let scratch = fft.scratch();
        FloorFft { fft, scratch }
    }

    /// Transforms every chirp of `cube` (which must fit the config); returns the last
    /// spectrum's first bin so the work cannot be optimised away.
    pub fn run(&mut self, cube: &Cube) -> Complex32 {
        let mut last = Complex32::default();
        for m in 0..cube.antennas {
            for l in 0..cube.chirps {
                let off = cube.offset(m, l);
                let n = cube.samples;
                let s = &mut self.scratch;
                match &cube.data {
                    Samples::Int16(v) => {
                        for (d, &x) in s.real_in.iter_mut().zip(&v[off..off + n]) {
                            *d = f32::from(x);
                        }
                        s.real_in[n..].fill(0.0);
                    }
                    Samples::Real(v) => {
                        s.real_in[..n].copy_from_slice(&v[off..off + n]);
                        s.real_in[n..].fill(0.0);
                    }
                    Samples::Complex(v) => {
                        s.complex_buf[..n].copy_from_slice(&v[off..off + n]);
                        s.complex_buf[n..].fill(Complex32::default());
                    }
                }
                last = self.fft.run(s)[0];
            }
        }
        last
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

/// The slow-time DFT of a frame at one Doppler frequency, for every antenna and fast-time
/// sample, per contiguous chirp group: y[g][m][n] = Σ_{l ∈ g} w_l x[m,l,n] e^{−j2π f_D l T_r}.
/// Real and imaginary parts are stored apart, f32, each row zero-padded to a multiple of
/// [`LANES`] beyond the samples, so the filters that read it vectorise.
#[derive(Debug, Clone, Default)]
pub struct SlowTime {
    pub groups: usize,
    pub antennas: usize,
    pub samples: usize,
    stride: usize,
    re: Vec<f32>,
    im: Vec<f32>,
}

impl SlowTime {
    pub fn compute(
        &mut self,
        cube: &Cube,
        window: &[f64],
        doppler_hz: f64,
        chirp_interval_s: f64,
        groups: usize,
    ) {
        Self::compute_many(
            cube,
            window,
            &mut [(doppler_hz, self)],
            chirp_interval_s,
            groups,
        );
    }

    /// As [`compute`](Self::compute) at several Dopplers, each into its own `SlowTime`, in one
    /// pass over the cube: each four chirps are read from memory once for all of them and stay
    /// in L1 between them.
    pub fn compute_many(
        cube: &Cube,
        window: &[f64],
        targets: &mut [(f64, &mut SlowTime)],
        chirp_interval_s: f64,
        groups: usize,
    ) {
        let (na, nl, nn) = (cube.antennas, cube.chirps, cube.samples);
        let mut rots = Vec::with_capacity(targets.len());
        for (doppler_hz, st) in targets.iter_mut() {
            st.groups = groups;
            st.antennas = na;
            st.samples = nn;
            // Room for the longest padded filter read past the last sample.
            st.stride = nn.div_ceil(LANES) * LANES + 2 * LANES;
            // Only the padding is zeroed here: every row's samples are overwritten by its
            // group's first chirp (zeroing all of it cost a quarter of this pass).
            let len = groups * na * st.stride;
            st.re.resize(len, 0.0);
            st.im.resize(len, 0.0);
            for row in 0..groups * na {
                let pad = row * st.stride + nn..(row + 1) * st.stride;
                st.re[pad.clone()].fill(0.0);
                st.im[pad].fill(0.0);
            }
            let rot: Vec<(f32, f32)> = (0..nl)
                .map(|l| {
                    let ph = -2.0 * PI * *doppler_hz * l as f64 * chirp_interval_s;
                    let z = Complex64::from_polar(window[l], ph);
                    (z.re as f32, z.im as f32)
                })
                .collect();
            rots.push(rot);
        }
        // Group by group and antenna, so the accumulated rows stay in cache while the chirps
        // stream past.
        for g in 0..groups {
            let chirps = (g * nl).div_ceil(groups)..((g + 1) * nl).div_ceil(groups);
            for m in 0..na {
                let mut outs: Vec<Accumulator> = targets
                    .iter_mut()
                    .zip(&rots)
                    .map(|((_, st), rot)| {
                        let row = (g * na + m) * st.stride;
                        let SlowTime { re, im, .. } = &mut **st;
                        (
                            rot.as_slice(),
                            &mut re[row..row + nn],
                            &mut im[row..row + nn],
                        )
                    })
                    .collect();
                let at = |l: usize| cube.offset(m, l);
                match &cube.data {
                    Samples::Int16(v) => accumulate_real(v, chirps.clone(), at, &mut outs),
                    Samples::Real(v) => accumulate_real(v, chirps.clone(), at, &mut outs),
                    Samples::Complex(v) => {
                        for (rot, re, im) in outs.iter_mut() {
                            re.fill(0.0);
                            im.fill(0.0);
                            for l in chirps.clone() {
                                let x = &v[at(l)..at(l) + nn];
                                let (cr, ci) = rot[l];
                                for i in 0..nn {
                                    re[i] += cr * x[i].re - ci * x[i].im;
                                    im[i] += cr * x[i].im + ci * x[i].re;
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// The whole frame's slow-time DFT (one group) as the sum of this one's groups.
    pub fn sum_groups_into(&self, out: &mut SlowTime) {
        out.groups = 1;
        out.antennas = self.antennas;
        out.samples = self.samples;
        out.stride = self.stride;
        let row = self.antennas * self.stride;
        out.re.clear();
        out.im.clear();
        out.re.extend_from_slice(&self.re[..row]);
        out.im.extend_from_slice(&self.im[..row]);
        for g in 1..self.groups {
            kernels::add_into(&mut out.re, &self.re[g * row..(g + 1) * row]);
            kernels::add_into(&mut out.im, &self.im[g * row..(g + 1) * row]);
        }
    }

    /// (re, im) of one group's antenna, padding included.
    pub fn row(&self, group: usize, antenna: usize) -> (&[f32], &[f32]) {
        let row = (group * self.antennas + antenna) * self.stride;
        (
            &self.re[row..row + self.stride],
            &self.im[row..row + self.stride],
        )
    }
}

/// One Doppler's rotations per chirp and the (re, im) row it accumulates into.
type Accumulator<'a> = (&'a [(f32, f32)], &'a mut [f32], &'a mut [f32]);

/// re + j·im += Σ_{l ∈ chirps} rot[l]·x_l for real chirps starting at `at(l)` in `v`, four
/// chirps per pass, for every accumulator (two at a time) before the next four.
fn accumulate_real<T: RealSample>(
    v: &[T],
    chirps: std::ops::Range<usize>,
    at: impl Fn(usize) -> usize,
    outs: &mut [Accumulator],
) {
    let Some(nn) = outs.first().map(|o| o.1.len()) else {
        return;
    };
    let chirp = |l: usize| &v[at(l)..at(l) + nn];
    if chirps.is_empty() {
        for (_, re, im) in outs.iter_mut() {
            re.fill(0.0);
            im.fill(0.0);
        }
    }
    let mut l = chirps.start;
    let quad = |rot: &[(f32, f32)], l: usize| [rot[l], rot[l + 1], rot[l + 2], rot[l + 3]];
    while l + 4 <= chirps.end {
        let src = [0, 1, 2, 3].map(|k| chirp(l + k));
        let first = l == chirps.start;
        let mut pairs = outs.chunks_exact_mut(2);
        for pair in &mut pairs {
            let [(r0, re0, im0), (r1, re1, im1)] = pair else {
                unreachable!("chunks of two")
            };
            kernels::rotate_accumulate4_pair(
                src,
                [quad(r0, l), quad(r1, l)],
                [&mut **re0, &mut **re1],
                [&mut **im0, &mut **im1],
                first,
            );
        }
        for (rot, re, im) in pairs.into_remainder() {
            kernels::rotate_accumulate4(src, quad(rot, l), re, im, first);
        }
        l += 4;
    }
    for l in l..chirps.end {
        for (rot, re, im) in outs.iter_mut() {
            kernels::rotate_accumulate(chirp(l), rot[l], re, im, l == chirps.start);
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

/// A decimator's taps with the mix to DC folded in, for one centre frequency:
/// y[k] = e^{−jω₀kF} Σ_t (h_t e^{−jω₀t}) x[kF + t], so no per-sample phasor is computed.
#[derive(Debug, Clone)]
pub struct MixedTaps {
    /// Complex taps, zero-padded to a multiple of [`LANES`].
    re: Vec<f32>,
    im: Vec<f32>,
    /// e^{−jω₀kF} for every output the design's input length gives.
    phase: Vec<Complex64>,
}

impl Decimator {
    /// Designs for a pass band of ±`half_band_hz` with `stop_db` of rejection of everything
    /// that would alias into it.
    pub fn design(rate_hz: f64, half_band_hz: f64, stop_db: f64, input_len: usize) -> Decimator {
        Self::design_within(rate_hz, half_band_hz, stop_db, input_len, input_len / 4)
    }

    /// As [`design`](Self::design) with a filter of at most `max_taps`: the valid outputs
    /// span the input less the filter's length, so a long filter costs aperture (and a
    /// frequency estimate's variance grows as the span's cube); the factor is lowered until
    /// the transition band is wide enough for the filter to fit.
    pub fn design_within(
        rate_hz: f64,
        half_band_hz: f64,
        stop_db: f64,
        input_len: usize,
        max_taps: usize,
    ) -> Decimator {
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
            if ntaps <= max_taps && valid >= 24 {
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
    /// Where `outputs` decimated samples are centred, in input samples from the first: output
    /// k weighs inputs kF … kF + taps − 1.
    pub fn output_centre(&self, outputs: usize) -> f64 {
        (outputs.saturating_sub(1) * self.factor + self.taps.len().saturating_sub(1)) as f64 / 2.0
    }

    pub fn omega(&self, freq_hz: f64, centre_hz: f64) -> f64 {
        2.0 * PI * (freq_hz - centre_hz) * self.factor as f64 / self.rate_hz
    }

    pub fn frequency(&self, omega: f64, centre_hz: f64) -> f64 {
        centre_hz + omega * self.rate_hz / (2.0 * PI * self.factor as f64)
    }

    /// The taps mixed to `centre_hz`, for inputs of up to `input_len` samples.
    pub fn mixed(&self, centre_hz: f64, input_len: usize) -> MixedTaps {
        let w = -2.0 * PI * centre_hz / self.rate_hz;
        let padded = self.taps.len().div_ceil(LANES) * LANES;
        let mut re = vec![0.0; padded];
        let mut im = vec![0.0; padded];
        for (t, h) in self.taps.iter().enumerate() {
            let g = Complex64::from_polar(*h, w * t as f64);
            re[t] = g.re as f32;
            im[t] = g.im as f32;
        }
        let phase = (0..self.output_len(input_len))
            .map(|k| Complex64::from_polar(1.0, w * (k * self.factor) as f64))
            .collect();
        MixedTaps { re, im, phase }
    }

    /// Filters and decimates one [`SlowTime`] row (re, im with its padding) of `samples`
    /// valid samples.
    pub fn run_mixed(
        &self,
        taps: &MixedTaps,
        (re, im): (&[f32], &[f32]),
        samples: usize,
        out: &mut Vec<Complex64>,
    ) {
        let count = self.output_len(samples).min(taps.phase.len());
        let mut dots = vec![(0.0f32, 0.0f32); count];
        kernels::strided_dots((&taps.re, &taps.im), (re, im), self.factor, &mut dots);
        out.clear();
        out.extend(
            dots.iter()
                .zip(&taps.phase)
                .map(|(&(r, i), ph)| Complex64::new(r as f64, i as f64) * ph),
        );
    }

    /// Σ_k c_k·y[k] over the outputs y that [`run_mixed`](Self::run_mixed) gives with `taps`,
    /// folded into one set of weights on its input row: h[n] = Σ_k c_k e^{−jω₀kF} g[n − kF].
    /// A least-squares tone fit of the decimated samples is such a sum, so each row's fit costs
    /// one pass over the row instead of a filter run and a fit.
    pub fn fold(&self, taps: &MixedTaps, weights: &[Complex64]) -> Folded {
        let ntaps = self.taps.len();
        let count = weights.len().min(taps.phase.len());
        let len = count.checked_sub(1).map_or(0, |k| k * self.factor + ntaps);
        // The taps are padded with zeros to a multiple of LANES, so every k adds the padded
        // length; the last window needs that much room.
        let padded = taps.re.len();
        let room = count.checked_sub(1).map_or(0, |k| k * self.factor + padded);
        let (mut re, mut im) = (vec![0.0f32; room], vec![0.0f32; room]);
        for (k, (c, ph)) in weights.iter().zip(&taps.phase).enumerate() {
            let c = c * ph;
            let at = k * self.factor;
            kernels::complex_axpy(
                &mut re[at..at + padded],
                &mut im[at..at + padded],
                (c.re as f32, c.im as f32),
                &taps.re,
                &taps.im,
            );
        }
        re.resize(len.div_ceil(LANES) * LANES, 0.0);
        im.resize(len.div_ceil(LANES) * LANES, 0.0);
        Folded { re, im }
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

/// Weights on a [`SlowTime`] row, from [`Decimator::fold`].
#[derive(Debug, Clone)]
pub struct Folded {
    /// Zero-padded to a multiple of [`LANES`].
    re: Vec<f32>,
    im: Vec<f32>,
}

impl Folded {
    /// Σ_n h[n]·x[n] over one [`SlowTime::row`] (padding included).
    pub fn apply(&self, row: (&[f32], &[f32])) -> Complex64 {
        let mut out = [(0.0f32, 0.0f32)];
        kernels::strided_dots((&self.re, &self.im), row, 1, &mut out);
        Complex64::new(out[0].0 as f64, out[0].1 as f64)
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
    fn pruned_bins_match_the_full_real_fft() {
        let mut c = RadarConfig::paper();
        c.rx_antennas = 1;
        c.chirps_per_frame = 2;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let data: Vec<i16> = (0..2 * 992)
            .map(|_| rng.random_range(-2000..2000))
            .collect();
        let cube = Cube::new([1, 2, 992], Samples::Int16(data)).unwrap();
        let fft = RangeFft::new(&c, Window::Hann);
        let mut s = fft.scratch();
        let want = fft.transform(&cube, 0, 1, &mut s).to_vec();
        let scale = want.iter().map(|z| z.norm()).fold(0.0, f32::max);
        // Every bin (the table path, through both ends), a contiguous band inside (the
        // vectorised path, with a tail), three bands (several tags), and a scattered set.
        let sets: [Vec<usize>; 4] = [
            (0..=512).collect(),
            (201..264).collect(),
            (150..203).chain(210..271).chain(300..341).collect(),
            vec![7, 3, 500, 0, 256],
        ];
        for (bins, runs) in sets.into_iter().zip([None, Some(1), Some(3), None]) {
            let got_runs = fft.bin_set(bins.clone()).bands.map(|b| b.len());
            assert_eq!(got_runs, runs, "{bins:?}");
            let stride = 3;
            let mut got = vec![Complex32::default(); bins.len() * stride];
            let set = fft.bin_set(bins.clone());
            fft.transform_bins_summing(&cube, (0, 1), 0.5, &set, &mut s, (&mut got, stride));
            for (i, &k) in bins.iter().enumerate() {
                let (g, w) = (got[i * stride], want[k] * 0.5);
                assert!((g - w).norm() <= 1e-5 * scale, "bin {k}: {g} vs {w}");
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

    /// One pass at three Dopplers (a pair and a single per four chirps, then the chirps left
    /// over) gives each Doppler's own pass, to the bit; and the rows are the definition's sum.
    #[test]
    fn slow_time_at_several_dopplers_matches_one_at_a_time() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(23);
        let (na, nl, nn) = (2, 10, 37);
        let data: Vec<i16> = (0..na * nl * nn)
            .map(|_| rng.random_range(-2000..2000))
            .collect();
        let cube = Cube::new([na, nl, nn], Samples::Int16(data.clone())).unwrap();
        let window = Window::Hann.coefficients(nl);
        let (tr, groups) = (60e-6, 2);
        let dopplers = [3.1e3, -1.7e3, 450.0];
        let mut many = vec![SlowTime::default(); 3];
        let mut targets: Vec<(f64, &mut SlowTime)> =
            dopplers.iter().copied().zip(many.iter_mut()).collect();
        SlowTime::compute_many(&cube, &window, &mut targets, tr, groups);
        for (nu, got) in dopplers.iter().zip(&many) {
            let mut one = SlowTime::default();
            one.compute(&cube, &window, *nu, tr, groups);
            for g in 0..groups {
                for m in 0..na {
                    assert_eq!(got.row(g, m), one.row(g, m));
                    let chirps = (g * nl).div_ceil(groups)..((g + 1) * nl).div_ceil(groups);
                    for n in [0, 17, nn - 1] {
                        let want: Complex64 = chirps
                            .clone()
                            .map(|l| {
                                let x = data[(m * nl + l) * nn + n] as f64;
                                Complex64::from_polar(window[l] * x, -2.0 * PI * nu * l as f64 * tr)
                            })
                            .sum();
                        let (re, im) = got.row(g, m);
                        let z = Complex64::new(re[n] as f64, im[n] as f64);
                        assert!(
                            (z - want).norm() < 1e-3 * (1.0 + want.norm()),
                            "{z} vs {want}"
                        );
                    }
                }
            }
        }
    }

    /// The folded weights give what filtering, decimating and weighting each row gives, and the
    /// summed groups decimate to the sum of the groups' decimations (both are linear maps).
    #[test]
    fn folded_weights_and_summed_groups_match_the_decimated_rows() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(21);
        let data: Vec<i16> = (0..2 * 8 * 992)
            .map(|_| rng.random_range(-2000..2000))
            .collect();
        let cube = Cube::new([2, 8, 992], Samples::Int16(data)).unwrap();
        let window = Window::Hann.coefficients(8);
        let mut slow = SlowTime::default();
        slow.compute(&cube, &window, 3.1e3, 60e-6, 2);
        let d = Decimator::design_within(2e6, 60e3, 80.0, 992, 50);
        assert!(d.factor > 1);
        let taps = d.mixed(510e3, 992);
        let mut sum = SlowTime::default();
        slow.sum_groups_into(&mut sum);
        assert_eq!((sum.groups, sum.antennas, sum.samples), (1, 2, 992));
        let (mut y, mut y1, mut total) = (Vec::new(), Vec::new(), Vec::new());
        for m in 0..2 {
            d.run_mixed(&taps, slow.row(0, m), 992, &mut y);
            d.run_mixed(&taps, slow.row(1, m), 992, &mut y1);
            d.run_mixed(&taps, sum.row(0, m), 992, &mut total);
            let scale = y.iter().map(|z| z.norm()).fold(0.0, f64::max);
            for ((a, b), t) in y.iter().zip(&y1).zip(&total) {
                assert!((a + b - t).norm() < 1e-5 * scale);
            }
            let weights: Vec<Complex64> = (0..y.len())
                .map(|_| Complex64::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
                .collect();
            let want: Complex64 = weights.iter().zip(&y).map(|(c, v)| c * v).sum();
            let bound: f64 = weights
                .iter()
                .zip(&y)
                .map(|(c, v)| c.norm() * v.norm())
                .sum();
            let got = d.fold(&taps, &weights).apply(slow.row(0, m));
            assert!((got - want).norm() < 1e-5 * bound, "{got} vs {want}");
        }
    }

    #[test]
    fn bins_and_frequencies_round_trip() {
        assert_eq!(bin_frequency(3, 8, 8.0), 3.0);
        assert_eq!(bin_frequency(5, 8, 8.0), -3.0);
        assert_eq!(frequency_bin(-3.0, 8, 8.0), 5);
    }
}
