//! FMCW radar frame simulator.
//!
//! IF model per receiver m, chirp l, sample n (t = l·T_r + n/f_s absolute time):
//! x = Re( Σ_k c_m a_k g_k(t) e^{j(2π f_b,k n/f_s + 2π d m sin θ_k + φ_k)} ) + noise, with
//! f_b = 2 S r / c, a_k ∝ √RCS / r² (radar equation) and g = 1 for passive scatterers. The
//! tag's g is a 50 % ON-OFF square wave, expanded in its Fourier series so that every harmonic
//! k·f_m is a tone that passes the IF anti-alias filter with gain H(f) and then folds about
//! the sampling rate exactly as a real ADC folds it.

use super::scenes::{Pose2, Scene, Target};
use crate::formats::npy::{NpyArray, NpyData};
use crate::radar::config::{RadarConfig, RxCalibration, Sampling};
use crate::radar::cube::{Cube, Samples};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rustfft::num_complex::{Complex32, Complex64};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    None,
    /// Standard deviation of the AWGN per real sample (per I/Q pair for complex), ADC counts.
    Std(f64),
    /// Per-sample SNR of the target's first (upper) harmonic on receiver 0, in dB:
    /// (A²/2)/σ² for real sampling, |A|²/σ² for complex.
    SnrDb(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputDtype {
    /// Quantised, clipped to the int16 range, as an ADC delivers.
    Int16,
    Float32,
    Float64,
}

/// Analog Butterworth anti-alias low-pass in front of the ADC.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AntiAlias {
    pub order: u32,
    pub cutoff_hz: f64,
}

impl AntiAlias {
    /// Complex response H(j2πf); H(−f) = H(f)* as for any real filter.
    pub fn response(&self, f: f64) -> Complex64 {
        let n = self.order as f64;
        let s = Complex64::new(0.0, f / self.cutoff_hz);
        let mut h = Complex64::new(1.0, 0.0);
        for k in 1..=self.order {
            let pole = Complex64::from_polar(1.0, PI * (2.0 * k as f64 + n - 1.0) / (2.0 * n));
            h /= s - pole;
        }
        h
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TagModel {
    /// Highest odd harmonic of the square wave synthesised.
    pub max_harmonic: u32,
    /// Amplitude reflected in the OFF state relative to ON.
    pub off_reflection: f64,
    /// Oscillator frequency error (ppm): the tag runs at f_m (1 + ppm·10⁻⁶).
    pub oscillator_ppm: f64,
    /// Static reflection of the tripod and board frame (m²).
    pub mount_rcs_m2: f64,
}

impl Default for TagModel {
    fn default() -> Self {
        TagModel {
            max_harmonic: 9,
            off_reflection: 0.05,
            oscillator_ppm: 0.0,
            mount_rcs_m2: 0.05,
        }
    }
}

/// Everything about the simulated radar besides its waveform config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadarSim {
    pub config: RadarConfig,
    /// Radar pose in the scene frame.
    pub pose: Pose2,
    pub noise: Noise,
    pub output: OutputDtype,
    /// Amplitude (ADC counts) of a 1 m² scatterer at 1 m on boresight.
    pub amplitude_ref: f64,
    pub anti_alias: Option<AntiAlias>,
    pub tag: TagModel,
    /// Receiver gain (dB) and phase (rad) errors, drawn once per `hardware_seed`.
    pub rx_gain_std_db: f64,
    pub rx_phase_std_rad: f64,
    pub hardware_seed: u64,
    /// Range offset every target shows (m), e.g. from cable and IF group delay.
    pub range_bias_m: f64,
    /// Spacing of the point scatterers a wall is made of (m).
    pub wall_spacing_m: f64,
}

/// A tone that rotates from chirp to chirp: IF frequency, slow-time frequency, and per
/// receiver its coefficient and beat-frequency offset.
type Tone = (f64, f64, Vec<Complex64>, Vec<f64>);

impl RadarSim {
    /// The paper's radar at the scene origin, int16 output, a gentle 2nd-order anti-alias filter
    /// at Nyquist (so folded third harmonics survive at about −17 dB), thermal noise of 2 counts.
    pub fn paper() -> Self {
        let config = RadarConfig::paper();
        RadarSim {
            anti_alias: Some(AntiAlias {
                order: 2,
                cutoff_hz: config.sample_rate_hz / 2.0,
            }),
            config,
            pose: Pose2::default(),
            noise: Noise::Std(2.0),
            output: OutputDtype::Int16,
            amplitude_ref: 2000.0,
            tag: TagModel::default(),
            rx_gain_std_db: 0.0,
            rx_phase_std_rad: 0.0,
            hardware_seed: 0,
            range_bias_m: 0.0,
            wall_spacing_m: 0.1,
        }
    }

    /// Per-receiver complex gains c_m of this simulated hardware.
    pub fn rx_gains(&self) -> Vec<Complex64> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(self.hardware_seed ^ 0x005e_ed0f_a11a_u64);
        (0..self.config.rx_antennas)
            .map(|_| {
                let g: f64 = rng.sample(StandardNormal);
                let p: f64 = rng.sample(StandardNormal);
                Complex64::from_polar(
                    10f64.powf(g * self.rx_gain_std_db / 20.0),
                    p * self.rx_phase_std_rad,
                )
            })
            .collect()
    }

    /// The radar config a calibrated radar reports: the waveform plus the factory calibration
    /// of these receivers (absent when they are ideal).
    pub fn config_out(&self) -> RadarConfig {
        let mut c = self.config.clone();
        if self.rx_gain_std_db > 0.0 || self.rx_phase_std_rad > 0.0 {
            c.rx_calibration = Some(
                self.rx_gains()
                    .iter()
                    .map(|z| RxCalibration {
                        gain: z.norm(),
                        phase_rad: z.arg(),
                    })
                    .collect(),
            );
        }
        c
    }
}

/// Ground truth of one simulated frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadarTruth {
    /// Target in the radar frame: range, azimuth and Cartesian position.
    pub range_m: Option<f64>,
    pub azimuth_rad: Option<f64>,
    pub xy_m: Option<[f64; 2]>,
    /// Real-cosine amplitude of the tag's upper and lower first harmonics on each receiver
    /// (ADC counts), or of the corner reflector's tone.
    pub upper_amplitude: Vec<f64>,
    pub lower_amplitude: Vec<f64>,
    /// AWGN standard deviation used (counts).
    pub noise_std: f64,
    /// Quantisation step of the output (1 for int16, 0 for float).
    pub quantisation_step: f64,
    /// The tag's actual modulation frequency (Hz).
    pub modulation_hz: Option<f64>,
    /// Samples clipped by int16 saturation.
    pub clipped: usize,
    /// The scene's further tags, in its order: where each is, `None` when out of view.
    #[serde(default)]
    pub more_tags: Vec<Option<TagTruth>>,
    /// The tag's motion Doppler f_D = 2 v_r / λ (Hz; positive moving away), 0 standing still.
    #[serde(default)]
    pub doppler_hz: f64,
}

/// Where one of the scene's further tags is, in the radar frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TagTruth {
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub xy_m: [f64; 2],
    /// The frequency it actually runs at (its oscillator's error included).
    pub modulation_hz: f64,
    /// Its motion's Doppler f_D = 2 v_r / λ (Hz; positive moving away), 0 standing still.
    pub doppler_hz: f64,
}

pub struct SimFrame {
    pub shape: [usize; 3],
    pub data: NpyData,
    pub truth: RadarTruth,
}

impl SimFrame {
    pub fn to_npy(&self) -> NpyArray {
        NpyArray {
            shape: self.shape.to_vec(),
            data: self.data.clone(),
        }
    }

    pub fn cube(&self, config: &RadarConfig) -> Cube {
        Cube::from_npy(self.to_npy(), config)
            .expect("the simulator writes cubes that fit its config")
    }
}

/// One scatterer as the radar sees it.
/// A tag the radar sees, with its first harmonics' amplitudes per receiver.
struct LitTag {
    truth: TagTruth,
    upper_amplitude: Vec<f64>,
    lower_amplitude: Vec<f64>,
}

struct Echo {
    range_m: f64,
    azimuth_rad: f64,
    amplitude: f64,
    phase: f64,
}

impl RadarSim {
    fn echo(&self, p: [f64; 2], rcs: f64, rng: &mut impl Rng) -> Option<Echo> {
        let q = self.pose.to_local(p);
        let r = (q[0] * q[0] + q[1] * q[1]).sqrt();
        let az = q[1].atan2(q[0]);
        if r < 0.05 || az.abs() >= PI / 2.0 {
            return None;
        }
        let pattern = az.cos();
        let two_way = 4.0 * PI * r / self.config.wavelength_m();
        Some(Echo {
            range_m: r + self.range_bias_m,
            azimuth_rad: az,
            amplitude: self.amplitude_ref * rcs.sqrt() / (r * r) * pattern,
            phase: -two_way + rng.random_range(0.0..2.0 * PI),
        })
    }

    /// Point scatterers that stand for the scene's passive geometry.
    fn passive_echoes(&self, scene: &Scene, rng: &mut impl Rng) -> Vec<Echo> {
        let mut out = Vec::new();
        for w in &scene.walls {
            let len = ((w.b[0] - w.a[0]).powi(2) + (w.b[1] - w.a[1]).powi(2)).sqrt();
            let n = (len / self.wall_spacing_m).ceil().max(1.0) as usize;
            let rcs = w.rcs_per_m * len / n as f64;
            for i in 0..n {
                let t = (i as f64 + 0.5) / n as f64;
                let p = [
                    w.a[0] + t * (w.b[0] - w.a[0]),
                    w.a[1] + t * (w.b[1] - w.a[1]),
                ];
                let rcs_i = rcs * rng.random_range(0.3..1.7);
                out.extend(self.echo(p, rcs_i, rng));
            }
        }
        let radar = [self.pose.x, self.pose.y];
        for c in &scene.columns {
            let (dx, dy) = (radar[0] - c.centre[0], radar[1] - c.centre[1]);
            let d = (dx * dx + dy * dy).sqrt().max(1e-9);
            let p = [
                c.centre[0] + c.radius_m * dx / d,
                c.centre[1] + c.radius_m * dy / d,
            ];
            out.extend(self.echo(p, c.rcs_m2, rng));
        }
        for b in &scene.crates {
            let (hx, hy) = (b.size_m[0] / 2.0, b.size_m[1] / 2.0);
            for (ox, oy) in [(-hx, -hy), (-hx, hy), (hx, -hy), (hx, hy), (-hx, 0.0)] {
                out.extend(self.echo([b.centre[0] + ox, b.centre[1] + oy], b.rcs_m2 / 5.0, rng));
            }
        }
        for p in &scene.points {
            out.extend(self.echo(p.position, p.rcs_m2, rng));
        }
        out
    }

    fn h(&self, f: f64) -> Complex64 {
        self.anti_alias
            .map_or(Complex64::new(1.0, 0.0), |a| a.response(f))
    }

    /// Simulates one frame of `scene`; `seed` fixes phases and noise.
    pub fn simulate(&self, scene: &Scene, seed: u64) -> SimFrame {
        let c = &self.config;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let gains = self.rx_gains();
        // Static part: identical in every chirp (no motion), so synthesised once per receiver.
        let mut stat = vec![Complex64::default(); c.rx_antennas * c.samples_per_chirp];
        for e in &self.passive_echoes(scene, &mut rng) {
            let fb = c.beat_hz(e.range_m);
            let coeff: Vec<Complex64> = (0..c.rx_antennas)
                .map(|m| {
                    gains[m]
                        * self.steer(e.azimuth_rad, m)
                        * Complex64::from_polar(e.amplitude, e.phase)
                        * self.h(fb)
                })
                .collect();
            self.add_tone(&mut stat, fb, &coeff, &self.beat_offsets(e.azimuth_rad));
        }
        let mut truth = RadarTruth {
            range_m: None,
            azimuth_rad: None,
            xy_m: None,
            upper_amplitude: vec![0.0; c.rx_antennas],
            lower_amplitude: vec![0.0; c.rx_antennas],
            noise_std: 0.0,
            quantisation_step: if self.output == OutputDtype::Int16 {
                1.0
            } else {
                0.0
            },
            modulation_hz: None,
            clipped: 0,
            more_tags: Vec::new(),
            doppler_hz: 0.0,
        };
        let mut dynamic = match scene.target {
            Target::Tag { position, rcs_m2 } => {
                let f_m = c.tag().modulation_hz * (1.0 + self.tag.oscillator_ppm * 1e-6);
                let (tones, lit) = self.tag_tones(
                    (position, scene.target_velocity_mps),
                    rcs_m2,
                    f_m,
                    &gains,
                    &mut rng,
                    &mut stat,
                );
                if let Some(lit) = lit {
                    truth.upper_amplitude = lit.upper_amplitude;
                    truth.lower_amplitude = lit.lower_amplitude;
                    truth.range_m = Some(lit.truth.range_m);
                    truth.azimuth_rad = Some(lit.truth.azimuth_rad);
                    truth.modulation_hz = Some(f_m);
                    truth.doppler_hz = lit.truth.doppler_hz;
                }
                tones
            }
            Target::CornerReflector { position, rcs_m2 } => {
                self.reflector_tone(position, rcs_m2, &gains, &mut rng, &mut stat, &mut truth);
                Vec::new()
            }
            Target::None => Vec::new(),
        };
        for t in &scene.more_tags {
            let f_m = t.modulation_hz * (1.0 + t.oscillator_ppm * 1e-6);
            let (tones, lit) = self.tag_tones(
                (t.position, t.velocity_mps),
                t.rcs_m2,
                f_m,
                &gains,
                &mut rng,
                &mut stat,
            );
            dynamic.extend(tones);
            truth.more_tags.push(lit.map(|l| l.truth));
        }
        if let (Some(r), Some(a)) = (truth.range_m, truth.azimuth_rad) {
            truth.xy_m = Some([r * a.cos(), r * a.sin()]);
        }
        truth.noise_std = self.noise_std(truth.upper_amplitude[0]);
        let clean = self.chirps(&stat, &dynamic);
        let data = self.sampled(&clean, truth.noise_std, &mut rng, &mut truth);
        SimFrame {
            shape: [c.rx_antennas, c.chirps_per_frame, c.samples_per_chirp],
            data,
            truth,
        }
    }

    /// Adds a tone at `f` Hz to every receiver's fast-time row of `buf`, with that receiver's
    /// coefficient.
    fn add_tone(&self, buf: &mut [Complex64], f: f64, coeff: &[Complex64], offsets: &[f64]) {
        let nn = self.config.samples_per_chirp;
        for (m, (cm, df)) in coeff.iter().zip(offsets).enumerate() {
            let w = 2.0 * PI * (f + df) / self.config.sample_rate_hz;
            for n in 0..nn {
                buf[m * nn + n] += cm * Complex64::from_polar(1.0, w * n as f64);
            }
        }
    }

    /// Receiver `m`'s place along the array in element spacings from the array's centre, the
    /// radar frame's origin (ranges are to it, half the round trip).
    fn element(&self, m: usize) -> f64 {
        m as f64 - (self.config.rx_antennas as f64 - 1.0) / 2.0
    }

    /// Receiver `m`'s phase for a plane wave from azimuth `az` at the chirp's first sample,
    /// where the RF frequency is the carrier.
    fn steer(&self, az: f64, m: usize) -> Complex64 {
        let d = self.config.antenna_spacing_wavelengths;
        Complex64::from_polar(1.0, 2.0 * PI * d * self.element(m) * az.sin())
    }

    /// Every receiver's beat-frequency offset for a plane wave from `az` (Hz): its extra delay
    /// Δτ_m = x_m·sin θ / c (x_m its place from the array's centre) times the chirp slope, so
    /// that its phase follows the instantaneous RF frequency f_c + S·t across the chirp, not
    /// the carrier's alone.
    fn beat_offsets(&self, az: f64) -> Vec<f64> {
        let c = &self.config;
        let per_m = c.slope_hz_per_s() * c.antenna_spacing_wavelengths * az.sin() / c.carrier_hz;
        (0..c.rx_antennas)
            .map(|m| per_m * self.element(m))
            .collect()
    }

    /// A tag running at `f_m` (Hz) at `position` (the frame's middle) moving at `velocity`
    /// (scene frame, m/s): its square wave's mean, the OFF leakage and the mount (static part,
    /// added to `stat`, when it stands still) and each odd harmonic k·f_m (up to `max_harmonic`)
    /// returned as tones that rotate from chirp to chirp; with where it is when the radar sees it.
    ///
    /// Motion: the round trip τ grows at 2 v_r / c, so the carrier's phase 2π f_c τ turns at the
    /// Doppler f_D = 2 v_r / λ, in fast time (the beat) and slow time (chirp to chirp) alike;
    /// every tone of the tag, its mean and mount included, shifts by f_D in both. Over a frame
    /// (67 ms on the paper's radar, 6.7 cm at 1 m/s against 0.6 m range bins) the range's own
    /// drift is left out.
    fn tag_tones(
        &self,
        (position, velocity): ([f64; 2], [f64; 2]),
        rcs_m2: f64,
        f_m: f64,
        gains: &[Complex64],
        rng: &mut rand_pcg::Pcg64,
        stat: &mut [Complex64],
    ) -> (Vec<Tone>, Option<LitTag>) {
        let c = &self.config;
        let na = c.rx_antennas;
        let mut dynamic = Vec::new();
        let Some(e) = self.echo(position, rcs_m2, rng) else {
            return (dynamic, None);
        };
        let mut upper_amplitude = vec![0.0; na];
        let mut lower_amplitude = vec![0.0; na];
        let eps = self.tag.off_reflection;
        let psi: f64 = rng.random_range(0.0..1.0);
        let f_d = self.doppler_of(position, velocity);
        let fb = c.beat_hz(e.range_m) + f_d;
        let base = Complex64::from_polar(e.amplitude, e.phase);
        let dc = base * (eps + (1.0 - eps) * 0.5);
        let mount = self.echo(position, self.tag.mount_rcs_m2, rng);
        let coeff: Vec<Complex64> = (0..na)
            .map(|m| gains[m] * self.steer(e.azimuth_rad, m) * dc * self.h(fb))
            .collect();
        let offsets = self.beat_offsets(e.azimuth_rad);
        let mut still =
            |f: f64, coeff: Vec<Complex64>, offsets: Vec<f64>, dynamic: &mut Vec<Tone>| {
                if f_d == 0.0 {
                    self.add_tone(stat, f, &coeff, &offsets);
                } else {
                    dynamic.push((f, f_d, coeff, offsets));
                }
            };
        still(fb, coeff, offsets.clone(), &mut dynamic);
        if let Some(me) = mount {
            let coeff: Vec<Complex64> = (0..na)
                .map(|m| {
                    gains[m]
                        * self.steer(me.azimuth_rad, m)
                        * Complex64::from_polar(me.amplitude, me.phase)
                        * self.h(fb)
                })
                .collect();
            still(fb, coeff, self.beat_offsets(me.azimuth_rad), &mut dynamic);
        }
        let kmax = self.tag.max_harmonic as i64;
        for k in (-kmax..=kmax).filter(|k| k % 2 != 0) {
            let ck = Complex64::new(0.0, -1.0 / (PI * k as f64))
                * Complex64::from_polar(1.0 - eps, 2.0 * PI * k as f64 * psi);
            let f = fb + k as f64 * f_m;
            let amp = base * ck * self.h(f);
            let per_m: Vec<Complex64> = (0..na)
                .map(|m| gains[m] * self.steer(e.azimuth_rad, m) * amp)
                .collect();
            dynamic.push((f, k as f64 * f_m + f_d, per_m, offsets.clone()));
            if k == 1 || k == -1 {
                let dst = if k == 1 {
                    &mut upper_amplitude
                } else {
                    &mut lower_amplitude
                };
                for m in 0..na {
                    dst[m] = amp.norm() * gains[m].norm();
                }
            }
        }
        let (range_m, azimuth_rad) = (e.range_m - self.range_bias_m, e.azimuth_rad);
        let lit = LitTag {
            truth: TagTruth {
                range_m,
                azimuth_rad,
                xy_m: [range_m * azimuth_rad.cos(), range_m * azimuth_rad.sin()],
                modulation_hz: f_m,
                doppler_hz: f_d,
            },
            upper_amplitude,
            lower_amplitude,
        };
        (dynamic, Some(lit))
    }

    /// The Doppler f_D = 2 v_r / λ (Hz) of a point at `position` moving at `velocity` (scene
    /// frame): v_r its speed away from the radar.
    fn doppler_of(&self, position: [f64; 2], velocity: [f64; 2]) -> f64 {
        if velocity == [0.0, 0.0] {
            return 0.0;
        }
        let (dx, dy) = (position[0] - self.pose.x, position[1] - self.pose.y);
        let r = dx.hypot(dy);
        if r == 0.0 {
            return 0.0;
        }
        let v_r = (velocity[0] * dx + velocity[1] * dy) / r;
        2.0 * v_r / self.config.wavelength_m()
    }

    /// A corner reflector's echo: one static tone.
    fn reflector_tone(
        &self,
        position: [f64; 2],
        rcs_m2: f64,
        gains: &[Complex64],
        rng: &mut rand_pcg::Pcg64,
        stat: &mut [Complex64],
        truth: &mut RadarTruth,
    ) {
        let c = &self.config;
        let Some(e) = self.echo(position, rcs_m2, rng) else {
            return;
        };
        let fb = c.beat_hz(e.range_m);
        let amp = Complex64::from_polar(e.amplitude, e.phase) * self.h(fb);
        let coeff: Vec<Complex64> = (0..c.rx_antennas)
            .map(|m| gains[m] * self.steer(e.azimuth_rad, m) * amp)
            .collect();
        self.add_tone(stat, fb, &coeff, &self.beat_offsets(e.azimuth_rad));
        for m in 0..c.rx_antennas {
            truth.upper_amplitude[m] = amp.norm() * gains[m].norm();
        }
        truth.range_m = Some(e.range_m - self.range_bias_m);
        truth.azimuth_rad = Some(e.azimuth_rad);
    }

    /// The noise's standard deviation per sample: per-sample SNR counts the target's first
    /// harmonic on the first receiver against the noise of the real (or complex) samples.
    fn noise_std(&self, target_amp: f64) -> f64 {
        match self.noise {
            Noise::None => 0.0,
            Noise::Std(s) => s,
            Noise::SnrDb(db) => {
                let snr = 10f64.powf(db / 10.0);
                if self.config.sampling == Sampling::Real {
                    target_amp / (2.0 * snr).sqrt()
                } else {
                    target_amp / snr.sqrt()
                }
            }
        }
    }

    /// Every chirp of every receiver, noise-free: the static rows copied, each rotating tone
    /// added at its chirp's slow-time phase (its real part only for real sampling).
    fn chirps(&self, stat: &[Complex64], dynamic: &[Tone]) -> Vec<Complex64> {
        let c = &self.config;
        let (na, nl, nn) = (c.rx_antennas, c.chirps_per_frame, c.samples_per_chirp);
        let real = c.sampling == Sampling::Real;
        let mut out = vec![Complex64::default(); na * nl * nn];
        for m in 0..na {
            for l in 0..nl {
                let off = (m * nl + l) * nn;
                out[off..off + nn].copy_from_slice(&stat[m * nn..(m + 1) * nn]);
            }
        }
        for (f, slow_hz, per_m, offsets) in dynamic {
            let rows: Vec<Vec<Complex64>> = offsets
                .iter()
                .map(|df| {
                    let w = 2.0 * PI * (f + df) / c.sample_rate_hz;
                    (0..nn)
                        .map(|n| Complex64::from_polar(1.0, w * n as f64))
                        .collect()
                })
                .collect();
            for l in 0..nl {
                let slow =
                    Complex64::from_polar(1.0, 2.0 * PI * slow_hz * l as f64 * c.chirp_interval_s);
                for (m, cm) in per_m.iter().enumerate() {
                    let row = &rows[m];
                    let a = cm * slow;
                    let off = (m * nl + l) * nn;
                    if real {
                        for (o, z) in out[off..off + nn].iter_mut().zip(row) {
                            o.re += a.re * z.re - a.im * z.im;
                        }
                    } else {
                        for (o, z) in out[off..off + nn].iter_mut().zip(row) {
                            *o += a * z;
                        }
                    }
                }
            }
        }
        out
    }

    /// The samples as the ADC delivers them: white Gaussian noise added, then rounded to int16
    /// (clipped samples counted in `truth`) or kept as floats.
    fn sampled(
        &self,
        clean: &[Complex64],
        sigma: f64,
        rng: &mut rand_pcg::Pcg64,
        truth: &mut RadarTruth,
    ) -> NpyData {
        if self.config.sampling == Sampling::Real {
            let mut v: Vec<f64> = clean
                .iter()
                .map(|z| {
                    let e: f64 = if sigma > 0.0 {
                        rng.sample(StandardNormal)
                    } else {
                        0.0
                    };
                    z.re + sigma * e
                })
                .collect();
            match self.output {
                OutputDtype::Int16 => {
                    let mut clipped = 0;
                    let q = v
                        .iter_mut()
                        .map(|x| {
                            let r = x.round();
                            if !(-32768.0..=32767.0).contains(&r) {
                                clipped += 1;
                            }
                            r.clamp(-32768.0, 32767.0) as i16
                        })
                        .collect();
                    truth.clipped = clipped;
                    NpyData::I16(q)
                }
                OutputDtype::Float32 => NpyData::F32(v.into_iter().map(|x| x as f32).collect()),
                OutputDtype::Float64 => NpyData::F64(v),
            }
        } else {
            let noise_scale = sigma / 2f64.sqrt();
            let v: Vec<Complex64> = clean
                .iter()
                .map(|z| {
                    if sigma > 0.0 {
                        let (a, b): (f64, f64) =
                            (rng.sample(StandardNormal), rng.sample(StandardNormal));
                        z + Complex64::new(a, b) * noise_scale
                    } else {
                        *z
                    }
                })
                .collect();
            match self.output {
                OutputDtype::Float64 => NpyData::C128(v),
                _ => NpyData::C64(
                    v.iter()
                        .map(|z| Complex32::new(z.re as f32, z.im as f32))
                        .collect(),
                ),
            }
        }
    }
}

/// Wraps simulated samples as a cube without a round trip through `.npy`.
pub fn cube_from_frame(frame: &SimFrame) -> Cube {
    let data = match &frame.data {
        NpyData::I16(v) => Samples::Int16(v.clone()),
        NpyData::F32(v) => Samples::Real(v.clone()),
        NpyData::F64(v) => Samples::Real(v.iter().map(|&x| x as f32).collect()),
        NpyData::C64(v) => Samples::Complex(v.clone()),
        NpyData::C128(v) => Samples::Complex(
            v.iter()
                .map(|z| Complex32::new(z.re as f32, z.im as f32))
                .collect(),
        ),
        NpyData::I32(v) => Samples::Real(v.iter().map(|&x| x as f32).collect()),
    };
    Cube::new(frame.shape, data).expect("simulated frames are finite and fit their shape")
}
