//! Radar configuration: the FMCW waveform, the array, the tag's modulation, processing knobs.
//!
//! Field names are part of the public contract (clients and fixtures depend on them).

use serde::{Deserialize, Serialize};

/// Speed of light in vacuum (m/s).
pub const C: f64 = 299_792_458.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// Real IF samples (one ADC per receiver), as the paper's radar.
    Real,
    /// Complex (I/Q) IF samples.
    Complex,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct TagConfig {
    /// Nominal ON-OFF modulation frequency f_m of the tag (Hz).
    pub modulation_hz: f64,
    /// Farthest range at which the tag is placed (m); sets Δf_max of the search region.
    pub max_range_m: f64,
    /// Tolerance α added beyond `max_range_m` (m).
    pub range_margin_m: f64,
    /// β: the search region excludes |Doppler| below this (Hz), keeping static clutter out.
    pub min_doppler_hz: f64,
}

/// Per-receiver complex gain from the radar's factory calibration; the detector divides it out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct RxCalibration {
    pub gain: f64,
    pub phase_rad: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Window {
    Rectangular,
    #[default]
    Hann,
    Blackman,
}

impl Window {
    pub fn coefficients(self, n: usize) -> Vec<f64> {
        let denom = n.max(2) as f64;
        (0..n)
            .map(|i| {
                let x = 2.0 * std::f64::consts::PI * (i as f64 + 0.5) / denom;
                match self {
                    Window::Rectangular => 1.0,
                    Window::Hann => 0.5 - 0.5 * x.cos(),
                    Window::Blackman => 0.42 - 0.5 * x.cos() + 0.08 * (2.0 * x).cos(),
                }
            })
            .collect()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum DopplerSide {
    /// Only the side of zero Doppler where f_m · T_r puts the first harmonic.
    #[default]
    Expected,
    /// Both sides: tolerates an oscillator far enough off to move the harmonic across zero.
    Both,
}

/// Processing knobs; every field has a documented default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct Processing {
    /// Range FFT length (zero-padded; ≥ samples_per_chirp). Default 1024.
    pub range_fft_size: usize,
    /// Doppler FFT length (zero-padded; ≥ chirps_per_frame). Default 1024.
    pub doppler_fft_size: usize,
    /// Fast-time window of the coarse range FFT. Default Hann.
    pub range_window: Window,
    /// Slow-time window of the coarse Doppler FFT. Default Hann.
    pub doppler_window: Window,
    /// Slow-time window of the refinement's DFT at the tag's Doppler. Default rectangular: the
    /// tag's band holds no static clutter, so the window only costs SNR there.
    pub refine_window: Window,
    /// MUSIC range grid step (m). Default 0.02.
    pub music_range_grid_m: f64,
    /// MUSIC angle grid step (rad). Default 0.25° = 0.004363 rad.
    pub music_angle_grid_rad: f64,
    /// Refine MUSIC peaks off the grid (golden-section on the pseudo-spectrum). Default true.
    pub off_grid_refinement: bool,
    /// MUSIC subarray length in decimated samples; `null` picks 25 % of the decimated length
    /// (the corner-reflector baseline: 40 %).
    pub subarray_len: Option<usize>,
    /// Peak power over the region's median power needed to declare a detection (dB). Default 10.
    pub detection_threshold_db: f64,
    /// The lower harmonic is accepted when no more than this below the upper one (dB). Default 12.
    pub lower_harmonic_max_drop_db: f64,
    /// Make a missing lower harmonic a not-found instead of falling back to upper − f_m.
    pub require_lower_harmonic: bool,
    /// Which Doppler side(s) to search. Default `expected`.
    pub doppler_side: DopplerSide,
    /// Chirp groups that give the angle MUSIC its snapshots. Default 4.
    pub angle_snapshot_groups: usize,
    /// Largest oscillator offset the search tolerates (ppm). Default 2000.
    pub max_oscillator_offset_ppm: f64,
}

impl Default for Processing {
    fn default() -> Self {
        Processing {
            range_fft_size: 1024,
            doppler_fft_size: 1024,
            range_window: Window::Hann,
            doppler_window: Window::Hann,
            refine_window: Window::Rectangular,
            music_range_grid_m: 0.02,
            music_angle_grid_rad: 0.25f64.to_radians(),
            off_grid_refinement: true,
            subarray_len: None,
            detection_threshold_db: 10.0,
            lower_harmonic_max_drop_db: 12.0,
            require_lower_harmonic: false,
            doppler_side: DopplerSide::Expected,
            angle_snapshot_groups: 4,
            max_oscillator_offset_ppm: 2000.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct RadarConfig {
    /// RF frequency at the chirp's first sample (the sweep's start; TI's `startFreq`) (Hz).
    pub carrier_hz: f64,
    /// Sweep over the sampled part of the chirp (Hz).
    pub bandwidth_hz: f64,
    pub sample_rate_hz: f64,
    pub samples_per_chirp: usize,
    pub chirps_per_frame: usize,
    /// Start-to-start time of consecutive chirps T_r (s).
    pub chirp_interval_s: f64,
    pub rx_antennas: usize,
    /// Element spacing d in wavelengths at `carrier_hz`.
    pub antenna_spacing_wavelengths: f64,
    pub sampling: Sampling,
    pub tag: TagConfig,
    #[serde(default)]
    pub processing: Processing,
    /// Factory calibration of the receivers, one per antenna; absent means ideal receivers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rx_calibration: Option<Vec<RxCalibration>>,
    /// Known constant range offset of this radar (m), subtracted from every measured range.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub range_bias_m: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// A configuration field that failed validation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("radar config: `{field}` {message}")]
pub struct ConfigError {
    pub field: String,
    pub message: String,
}

fn err(field: &str, message: impl Into<String>) -> ConfigError {
    ConfigError {
        field: field.to_string(),
        message: message.into(),
    }
}

/// Largest cube the detector accepts, in samples (antennas × chirps × samples).
pub const MAX_CUBE_SAMPLES: usize = 1 << 26;

/// Largest oscillator offset a search may allow for (ppm): a tag's crystal is within ±100 ppm, a
/// free-running RC oscillator within ±1 %.
pub const MAX_OSCILLATOR_OFFSET_PPM: f64 = 10_000.0;

/// Finest MUSIC grids: 0.1 mm and 1e-5 rad, a hundredth of the Cramér–Rao bound of a strong tag
/// on the paper's radar (≈ 1 cm and 1e-3 rad at 20 dB); the off-grid refinement goes finer.
pub const MIN_RANGE_GRID_M: f64 = 1e-4;
pub const MIN_ANGLE_GRID_RAD: f64 = 1e-5;

/// How many times the default processing's estimated cost for the same radar a session's
/// processing settings may make one detection cost.
pub const MAX_COST_RATIO: f64 = 20.0;

/// One detection's estimated cost (s, on one core of the reference machine), term by term, so
/// a refusal can name the setting that drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostEstimate {
    /// Range FFT of every chirp of every antenna (`processing.range_fft_size`).
    pub range_fft_s: f64,
    /// Doppler FFTs over the search region's bins (`processing.doppler_fft_size`, the region's
    /// width with `processing.max_oscillator_offset_ppm`).
    pub doppler_fft_s: f64,
    /// Range MUSIC pseudo-spectrum over ±1.5 bins around both harmonics
    /// (`processing.music_range_grid_m`).
    pub range_music_s: f64,
    /// Angle MUSIC over ±90° (`processing.music_angle_grid_rad`).
    pub angle_music_s: f64,
}

impl CostEstimate {
    pub fn total_s(&self) -> f64 {
        self.range_fft_s + self.doppler_fft_s + self.range_music_s + self.angle_music_s
    }

    fn terms(&self) -> [(&'static str, f64); 4] {
        [
            ("processing.range_fft_size", self.range_fft_s),
            ("processing.doppler_fft_size", self.doppler_fft_s),
            ("processing.music_range_grid_m", self.range_music_s),
            ("processing.music_angle_grid_rad", self.angle_music_s),
        ]
    }
}

impl RadarConfig {
    /// The paper's radar (INRAS 24 GHz, 250 MHz, 2 MHz real sampling) with the default tag.
    pub fn paper() -> Self {
        RadarConfig {
            carrier_hz: 24.0e9,
            bandwidth_hz: 250e6,
            sample_rate_hz: 2e6,
            samples_per_chirp: 992,
            chirps_per_frame: 128,
            chirp_interval_s: 520e-6,
            rx_antennas: 8,
            antenna_spacing_wavelengths: 0.5,
            sampling: Sampling::Real,
            tag: TagConfig {
                modulation_hz: 500.2e3,
                max_range_m: 15.0,
                range_margin_m: 1.0,
                min_doppler_hz: 60.0,
            },
            processing: Processing::default(),
            rx_calibration: None,
            range_bias_m: 0.0,
        }
    }

    /// Parses and validates; the error names the offending field.
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let cfg: RadarConfig = serde_json::from_str(text).map_err(|e| ConfigError {
            field: json_error_field(&e),
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Complex gain c_m of every receiver from the factory calibration (1 when absent).
    pub fn rx_gains(&self) -> Vec<rustfft::num_complex::Complex64> {
        use rustfft::num_complex::Complex64;
        match &self.rx_calibration {
            Some(c) => c
                .iter()
                .map(|r| Complex64::from_polar(r.gain, r.phase_rad))
                .collect(),
            None => vec![Complex64::new(1.0, 0.0); self.rx_antennas],
        }
    }

    /// A frame's (antennas, chirps, samples).
    pub fn cube_shape(&self) -> [usize; 3] {
        [
            self.rx_antennas,
            self.chirps_per_frame,
            self.samples_per_chirp,
        ]
    }

    /// Duration of the sampled part of a chirp, N / f_s (s).
    pub fn chirp_duration_s(&self) -> f64 {
        self.samples_per_chirp as f64 / self.sample_rate_hz
    }

    /// Chirp slope S = B / T_chirp (Hz/s).
    pub fn slope_hz_per_s(&self) -> f64 {
        self.bandwidth_hz / self.chirp_duration_s()
    }

    /// Metres per hertz of beat frequency: c / (2 S).
    pub fn metres_per_hz(&self) -> f64 {
        C / (2.0 * self.slope_hz_per_s())
    }

    pub fn beat_hz(&self, range_m: f64) -> f64 {
        range_m / self.metres_per_hz()
    }

    pub fn wavelength_m(&self) -> f64 {
        C / self.carrier_hz
    }

    /// The element spacing in wavelengths of the sampled sweep's centre frequency,
    /// `carrier_hz + bandwidth_hz / 2`: the IF phase across the array follows the instantaneous
    /// RF frequency, f_c + S·t at fast time t, so over a chirp the steering vector is the one
    /// at the sweep's middle. Using the carrier (the sweep's start) instead biases every
    /// azimuth by tan θ · B / 2f_c: 0.07° at 17° for the paper's 24 GHz / 250 MHz radar, ten
    /// times that for a 77 GHz radar sweeping 4 GHz.
    pub fn steering_spacing_wavelengths(&self) -> f64 {
        self.spacing_at_wavelengths(self.chirp_duration_s() / 2.0)
    }

    /// The element spacing in wavelengths of the RF frequency at fast time `t_s` into the
    /// chirp, f_c + S·t.
    pub fn spacing_at_wavelengths(&self, t_s: f64) -> f64 {
        self.antenna_spacing_wavelengths * (1.0 + self.slope_hz_per_s() * t_s / self.carrier_hz)
    }

    /// Doppler of the tag's first harmonic: f_m · T_r wrapped to (−½, ½] cycles per chirp.
    pub fn expected_tag_doppler_hz(&self, modulation_hz: f64) -> f64 {
        wrap_half(modulation_hz * self.chirp_interval_s) / self.chirp_interval_s
    }

    /// Beat-frequency extent of the tag region beyond f_m: Δf_max + α (Hz).
    pub fn tag_band_hz(&self) -> f64 {
        self.beat_hz(self.tag.max_range_m + self.tag.range_margin_m)
    }

    /// Estimated cost of one detection. The rates are measured on the paper's radar (a 1024-point
    /// real FFT 1.2 µs, a complex one 2.5 µs, 0.5 µs a range-MUSIC point, 0.12 µs an 8-antenna
    /// angle point); only the ratio to [`RadarConfig::reference_cost`] is used.
    pub fn cost(&self) -> CostEstimate {
        let p = &self.processing;
        let n_log_n = |n: usize| n as f64 * (n.max(2) as f64).log2();
        let (a, c) = (self.rx_antennas as f64, self.chirps_per_frame as f64);
        let df = self.sample_rate_hz / p.range_fft_size as f64;
        let drift = self.tag.modulation_hz * p.max_oscillator_offset_ppm * 1e-6;
        let region_bins = (2.0 * self.tag_band_hz() + 4.0 * drift) / df + 8.0;
        let grid_hz = p.music_range_grid_m / self.metres_per_hz();
        CostEstimate {
            range_fft_s: a * c * n_log_n(p.range_fft_size) * 0.12e-9,
            doppler_fft_s: region_bins * a * n_log_n(p.doppler_fft_size) * 0.25e-9,
            range_music_s: 2.0 * 3.0 * df / grid_hz * 0.5e-6,
            angle_music_s: std::f64::consts::PI / p.music_angle_grid_rad
                * 0.12e-6
                * (a / 8.0).powi(2),
        }
    }

    /// The cost of the same radar and tag under the default processing (FFT sizes raised to the
    /// next power of two that holds the cube where the defaults are too short).
    pub fn reference_cost(&self) -> CostEstimate {
        let mut r = self.clone();
        r.processing = Processing {
            range_fft_size: self.samples_per_chirp.next_power_of_two().max(1024),
            doppler_fft_size: self.chirps_per_frame.next_power_of_two().max(1024),
            ..Processing::default()
        };
        r.cost()
    }

    /// Checks every field; returns warnings for conditions that do not stop processing.
    pub fn validate(&self) -> Result<Vec<String>, ConfigError> {
        self.validate_waveform()?;
        self.validate_tag_band()?;
        self.validate_processing()?;
        self.validate_cost()?;
        self.validate_calibration()?;
        self.validate_off_clutter()?;
        Ok(Vec::new())
    }

    /// The chirp and the array: positive, sized within the cube limit, sampled within the chirp
    /// interval.
    fn validate_waveform(&self) -> Result<(), ConfigError> {
        positive("carrier_hz", self.carrier_hz)?;
        positive("bandwidth_hz", self.bandwidth_hz)?;
        positive("sample_rate_hz", self.sample_rate_hz)?;
        positive("chirp_interval_s", self.chirp_interval_s)?;
        positive(
            "antenna_spacing_wavelengths",
            self.antenna_spacing_wavelengths,
        )?;
        positive("tag.modulation_hz", self.tag.modulation_hz)?;
        positive("tag.max_range_m", self.tag.max_range_m)?;
        positive("tag.min_doppler_hz", self.tag.min_doppler_hz)?;
        if !(self.tag.range_margin_m.is_finite() && self.tag.range_margin_m >= 0.0) {
            return Err(err("tag.range_margin_m", "must be ≥ 0"));
        }
        if !self.range_bias_m.is_finite() {
            return Err(err("range_bias_m", "must be finite"));
        }
        if self.samples_per_chirp < 16 {
            return Err(err("samples_per_chirp", "must be at least 16"));
        }
        if self.chirps_per_frame < 4 {
            return Err(err("chirps_per_frame", "must be at least 4"));
        }
        if self.rx_antennas < 2 {
            return Err(err("rx_antennas", "must be at least 2 to measure an angle"));
        }
        let total = self
            .rx_antennas
            .checked_mul(self.chirps_per_frame)
            .and_then(|v| v.checked_mul(self.samples_per_chirp));
        if total.is_none_or(|t| t > MAX_CUBE_SAMPLES) {
            return Err(err(
                "samples_per_chirp",
                format!("antennas × chirps × samples exceeds {MAX_CUBE_SAMPLES}"),
            ));
        }
        if self.antenna_spacing_wavelengths > 0.5 + 1e-9 {
            return Err(err(
                "antenna_spacing_wavelengths",
                "must be ≤ 0.5: wider spacing makes the azimuth ambiguous",
            ));
        }
        if self.chirp_interval_s + 1e-12 < self.chirp_duration_s() {
            return Err(err(
                "chirp_interval_s",
                format!(
                    "is shorter than the sampled chirp, samples_per_chirp / sample_rate_hz = {} s",
                    self.chirp_duration_s()
                ),
            ));
        }
        Ok(())
    }

    /// The tag's search region: both harmonics below Nyquist (above 0 Hz when real sampled), the
    /// Doppler floor below the Doppler limit.
    fn validate_tag_band(&self) -> Result<(), ConfigError> {
        let nyquist = self.sample_rate_hz / 2.0;
        let f_m = self.tag.modulation_hz;
        if f_m >= nyquist {
            return Err(err(
                "tag.modulation_hz",
                format!("{f_m} Hz is not below Nyquist ({nyquist} Hz)"),
            ));
        }
        let band = self.tag_band_hz();
        if f_m + band >= nyquist {
            return Err(err(
                "tag.max_range_m",
                format!(
                    "search region [f_m, f_m + {band:.0} Hz) reaches beyond Nyquist ({nyquist} Hz)"
                ),
            ));
        }
        if self.sampling == Sampling::Real && f_m - band <= 0.0 {
            return Err(err(
                "tag.max_range_m",
                format!(
                    "the lower harmonic region (f_m − {band:.0} Hz) reaches below 0 Hz: f_m is too low for this range"
                ),
            ));
        }
        let max_doppler = 0.5 / self.chirp_interval_s;
        if self.tag.min_doppler_hz >= max_doppler {
            return Err(err(
                "tag.min_doppler_hz",
                format!("must be below the maximum Doppler {max_doppler:.1} Hz"),
            ));
        }
        Ok(())
    }

    /// The processing settings within their ranges (FFT sizes, MUSIC grids, thresholds, oscillator
    /// offset, subarray).
    fn validate_processing(&self) -> Result<(), ConfigError> {
        let p = &self.processing;
        if p.range_fft_size < self.samples_per_chirp || p.range_fft_size > 1 << 20 {
            return Err(err(
                "processing.range_fft_size",
                "must be at least samples_per_chirp and at most 2^20",
            ));
        }
        if p.doppler_fft_size < self.chirps_per_frame || p.doppler_fft_size > 1 << 20 {
            return Err(err(
                "processing.doppler_fft_size",
                "must be at least chirps_per_frame and at most 2^20",
            ));
        }
        positive("processing.music_range_grid_m", p.music_range_grid_m)?;
        positive("processing.music_angle_grid_rad", p.music_angle_grid_rad)?;
        if !(MIN_RANGE_GRID_M..=1.0).contains(&p.music_range_grid_m) {
            return Err(err(
                "processing.music_range_grid_m",
                format!("must be {MIN_RANGE_GRID_M} to 1 m"),
            ));
        }
        if !(MIN_ANGLE_GRID_RAD..=0.2).contains(&p.music_angle_grid_rad) {
            return Err(err(
                "processing.music_angle_grid_rad",
                format!("must be {MIN_ANGLE_GRID_RAD} to 0.2 rad"),
            ));
        }
        if !p.detection_threshold_db.is_finite() {
            return Err(err("processing.detection_threshold_db", "must be finite"));
        }
        if !(p.lower_harmonic_max_drop_db.is_finite() && p.lower_harmonic_max_drop_db >= 0.0) {
            return Err(err("processing.lower_harmonic_max_drop_db", "must be ≥ 0"));
        }
        if p.angle_snapshot_groups == 0 || p.angle_snapshot_groups > self.chirps_per_frame {
            return Err(err(
                "processing.angle_snapshot_groups",
                "must be between 1 and chirps_per_frame",
            ));
        }
        if !(0.0..=MAX_OSCILLATOR_OFFSET_PPM).contains(&p.max_oscillator_offset_ppm) {
            return Err(err(
                "processing.max_oscillator_offset_ppm",
                format!("must be 0 to {MAX_OSCILLATOR_OFFSET_PPM} ppm"),
            ));
        }
        if let Some(l) = p.subarray_len
            && !(3..=self.samples_per_chirp).contains(&l)
        {
            return Err(err(
                "processing.subarray_len",
                "must be 3 to samples_per_chirp",
            ));
        }
        Ok(())
    }

    /// One detection's estimated cost at most [`MAX_COST_RATIO`] times the default processing's,
    /// naming the setting that adds most.
    fn validate_cost(&self) -> Result<(), ConfigError> {
        let (cost, reference) = (self.cost(), self.reference_cost());
        let ratio = cost.total_s() / reference.total_s();
        if ratio.is_nan() || ratio > MAX_COST_RATIO {
            let (field, _) = cost
                .terms()
                .into_iter()
                .zip(reference.terms())
                .map(|((f, v), (_, r))| (f, v - r))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or(("processing", 0.0));
            return Err(err(
                field,
                format!(
                    "makes one detection cost about {ratio:.0}× the default processing's for this radar (≈ {:.1} ms against {:.1} ms); at most {MAX_COST_RATIO}×",
                    cost.total_s() * 1e3,
                    reference.total_s() * 1e3
                ),
            ));
        }
        Ok(())
    }

    /// Per-antenna gain and phase, one each, positive and finite.
    fn validate_calibration(&self) -> Result<(), ConfigError> {
        if let Some(cal) = &self.rx_calibration {
            if cal.len() != self.rx_antennas {
                return Err(err(
                    "rx_calibration",
                    format!(
                        "has {} entries for {} antennas",
                        cal.len(),
                        self.rx_antennas
                    ),
                ));
            }
            for (i, c) in cal.iter().enumerate() {
                if !(c.gain.is_finite() && c.gain > 0.0 && c.phase_rad.is_finite()) {
                    return Err(err(
                        &format!("rx_calibration[{i}]"),
                        "needs a positive finite gain and a finite phase",
                    ));
                }
            }
        }
        Ok(())
    }

    /// The tag off the zero-Doppler clutter line.
    fn validate_off_clutter(&self) -> Result<(), ConfigError> {
        // The tag's Doppler is f_m·T_r's distance from an integer: within the clutter band
        // excluded around zero Doppler (or one Doppler bin of it) the search region holds no
        // cell where the tag can be, so such a config can never find it.
        let f_m = self.tag.modulation_hz;
        let cycles = f_m * self.chirp_interval_s;
        let frac = wrap_half(cycles).abs();
        let min_frac = (1.5 * self.tag.min_doppler_hz * self.chirp_interval_s)
            .max(1.0 / self.chirps_per_frame as f64);
        if frac <= min_frac {
            let n = cycles.round();
            let good = |k: f64| (n + k * (2.0 * min_frac).min(0.25)) / self.chirp_interval_s;
            return Err(err(
                "tag.modulation_hz",
                format!(
                    "× chirp_interval_s = {cycles:.4} is within {min_frac:.4} of an integer: the \
                     tag's harmonics sit at {:.1} Hz Doppler, on the zero-Doppler clutter line \
                     where it cannot be told from static clutter; the nearest usable values are \
                     about {:.0} Hz and {:.0} Hz",
                    wrap_half(cycles) / self.chirp_interval_s,
                    good(-1.0),
                    good(1.0)
                ),
            ));
        }
        Ok(())
    }
}

fn positive(name: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(
            name,
            format!("must be a positive finite number, got {v}"),
        ))
    }
}

/// Wraps x to (−½, ½].
pub fn wrap_half(x: f64) -> f64 {
    let r = x - x.round();
    if r <= -0.5 { r + 1.0 } else { r }
}

fn json_error_field(e: &serde_json::Error) -> String {
    let msg = e.to_string();
    for marker in ["missing field `", "unknown field `", "duplicate field `"] {
        if let Some(i) = msg.find(marker) {
            let rest = &msg[i + marker.len()..];
            if let Some(j) = rest.find('`') {
                return rest[..j].to_string();
            }
        }
    }
    "(json)".to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    const ISSUE_JSON: &str = r#"{ "carrier_hz": 24.0e9, "bandwidth_hz": 250e6, "sample_rate_hz": 2e6,
      "samples_per_chirp": 992, "chirps_per_frame": 128, "chirp_interval_s": 520e-6,
      "rx_antennas": 8, "antenna_spacing_wavelengths": 0.5, "sampling": "real",
      "tag": { "modulation_hz": 500.2e3, "max_range_m": 15.0, "range_margin_m": 1.0,
               "min_doppler_hz": 60.0 } }"#;

    #[test]
    fn issue_example_parses_to_the_paper_radar() {
        let c = RadarConfig::from_json(ISSUE_JSON).unwrap();
        assert_eq!(c, RadarConfig::paper());
        assert!(c.validate().unwrap().is_empty());
        assert!((c.expected_tag_doppler_hz(500.2e3) - 200.0).abs() < 1e-6);
        assert!((c.metres_per_hz() * 1000.0 - 0.2976).abs() < 1e-3);
    }

    #[test]
    fn integer_modulation_cycles_are_refused_with_the_nearest_usable_values() {
        let mut c = RadarConfig::paper();
        c.tag.modulation_hz = 500e3;
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("tag.modulation_hz") && e.contains("260.0000"),
            "{e}"
        );
        // The values it offers validate and a detector builds on them.
        let nums: Vec<f64> = e
            .split("about ")
            .nth(1)
            .unwrap()
            .split(|ch: char| !ch.is_ascii_digit() && ch != '.')
            .filter_map(|v| v.parse().ok())
            .collect();
        assert_eq!(nums.len(), 2, "{e}");
        for f in nums {
            c.tag.modulation_hz = f;
            assert!(c.validate().is_ok(), "{f} Hz");
            assert!(crate::radar::TagDetector::new(&c).is_ok(), "{f} Hz");
        }
        // The paper's 500.2 kHz (200 Hz Doppler) is fine.
        assert!(RadarConfig::paper().validate().unwrap().is_empty());
    }

    #[test]
    fn validation_names_the_field() {
        type Edit = Box<dyn Fn(&mut RadarConfig)>;
        let cases: Vec<(&str, Edit)> = vec![
            ("bandwidth_hz", Box::new(|c| c.bandwidth_hz = -1.0)),
            ("carrier_hz", Box::new(|c| c.carrier_hz = f64::NAN)),
            (
                "tag.modulation_hz",
                Box::new(|c| c.tag.modulation_hz = 1.2e6),
            ),
            ("tag.max_range_m", Box::new(|c| c.tag.max_range_m = 2000.0)),
            ("rx_antennas", Box::new(|c| c.rx_antennas = 1)),
            (
                "chirp_interval_s",
                Box::new(|c| c.chirp_interval_s = 100e-6),
            ),
            (
                "processing.range_fft_size",
                Box::new(|c| c.processing.range_fft_size = 512),
            ),
            (
                "samples_per_chirp",
                Box::new(|c| c.samples_per_chirp = usize::MAX / 2),
            ),
            (
                "rx_calibration",
                Box::new(|c| c.rx_calibration = Some(vec![])),
            ),
        ];
        for (field, f) in cases {
            let mut c = RadarConfig::paper();
            f(&mut c);
            let e = c.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
    }

    #[test]
    fn json_errors_name_missing_and_unknown_fields() {
        let e = RadarConfig::from_json(&ISSUE_JSON.replace("\"rx_antennas\": 8,", "")).unwrap_err();
        assert_eq!(e.field, "rx_antennas");
        let e =
            RadarConfig::from_json(&ISSUE_JSON.replace("\"sampling\"", "\"samplng\"")).unwrap_err();
        assert_eq!(e.field, "samplng");
        assert!(RadarConfig::from_json("{").is_err());
    }
}
