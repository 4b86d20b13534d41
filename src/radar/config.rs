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
    /// Half-width of the main lobe, to its first null, in bins of the unpadded transform.
    pub fn main_lobe_bins(self) -> f64 {
        match self {
            Window::Rectangular => 1.0,
            Window::Hann => 2.0,
            Window::Blackman => 3.0,
        }
    }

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
    /// The tag's lane: every Doppler the allowed oscillator offset and motion can move the first
    /// harmonic to from ν = wrap(f_m · T_r) / T_r, across zero and the wrap included; with
    /// motion allowed, only ν's side of zero (a walked tag's own folded 3rd harmonic lies
    /// across it).
    #[default]
    Expected,
    /// The whole Doppler axis outside the clutter notch, for an oscillator whose offset is not
    /// known; several tags with it must keep their regions apart.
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
    /// Make a missing lower harmonic a not-found instead of falling back to upper − f_m. With `max_radial_speed_mps` above 0 it always is: only the harmonics' split takes the Doppler out of the range.
    pub require_lower_harmonic: bool,
    /// Searches the tag's lane (`expected`) or the whole Doppler axis (`both`). Default `expected`.
    pub doppler_side: DopplerSide,
    /// Chirp groups that give the angle MUSIC its snapshots. Default 4.
    pub angle_snapshot_groups: usize,
    /// Largest oscillator offset the search tolerates (ppm). Default 2000.
    pub max_oscillator_offset_ppm: f64,
    /// Fastest the tag may move towards or away from the radar (m/s), for a tag walked through
    /// the view. Motion shifts both harmonics by its Doppler f_D = 2 v_r / λ: the upper to
    /// ν + f_D and the lower's image to ν − f_D, so the lower is searched that far off the
    /// upper's mirror, and f_D (half their Doppler difference) is taken out of the range. At
    /// most λ / (8 T_r), where that difference would wrap (3 m/s on the paper's radar). A tag
    /// moving faster is refused: walked away, `lower_harmonic_missing`; towards,
    /// `upper_harmonic_missing`. Default 0: a tag standing still.
    pub max_radial_speed_mps: f64,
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
            max_radial_speed_mps: 0.0,
        }
    }
}

/// A radar and the tags it looks for. In JSON the tags are `tag` (one object) or `tags` (an array
/// of the same objects, in the order detections report them as `tag` 0, 1, …), not both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RadarConfigJson", into = "RadarConfigJson")]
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
    /// At least one; several must be separable (see [`RadarConfig::validate`]).
    pub tags: Vec<TagConfig>,
    pub processing: Processing,
    /// Factory calibration of the receivers, one per antenna; absent means ideal receivers.
    pub rx_calibration: Option<Vec<RxCalibration>>,
    /// Known constant range offset of this radar (m), subtracted from every measured range.
    pub range_bias_m: f64,
}

/// A radar and the tags it looks for: exactly one of `tag` (one tag) and `tags` (several, at
/// most 16, separable in range or Doppler).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema), schema(as = RadarConfig))]
#[serde(deny_unknown_fields)]
struct RadarConfigJson {
    /// RF frequency at the chirp's first sample (the sweep's start; TI's `startFreq`) (Hz).
    carrier_hz: f64,
    /// Sweep over the sampled part of the chirp (Hz).
    bandwidth_hz: f64,
    sample_rate_hz: f64,
    samples_per_chirp: usize,
    chirps_per_frame: usize,
    /// Start-to-start time of consecutive chirps T_r (s).
    chirp_interval_s: f64,
    rx_antennas: usize,
    /// Element spacing d in wavelengths at `carrier_hz`.
    antenna_spacing_wavelengths: f64,
    sampling: Sampling,
    /// The tag, when there is one; give `tags` instead for several.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tag: Option<TagConfig>,
    /// Several tags, told apart by their modulation frequencies; detections carry the index.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tags: Option<Vec<TagConfig>>,
    #[serde(default)]
    processing: Processing,
    /// Factory calibration of the receivers, one per antenna; absent means ideal receivers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rx_calibration: Option<Vec<RxCalibration>>,
    /// Known constant range offset of this radar (m), subtracted from every measured range.
    #[serde(default, skip_serializing_if = "is_zero")]
    range_bias_m: f64,
}

impl TryFrom<RadarConfigJson> for RadarConfig {
    type Error = String;

    fn try_from(j: RadarConfigJson) -> Result<Self, String> {
        let tags = match (j.tag, j.tags) {
            (Some(t), None) => vec![t],
            (None, Some(ts)) if !ts.is_empty() => ts,
            (None, Some(_)) => return Err("invalid field `tags`: the list is empty".into()),
            (None, None) => {
                return Err("missing field `tag` (or `tags`, a list, for several tags)".into());
            }
            (Some(_), Some(_)) => {
                return Err("invalid field `tags`: give either `tag` or `tags`, not both".into());
            }
        };
        Ok(RadarConfig {
            carrier_hz: j.carrier_hz,
            bandwidth_hz: j.bandwidth_hz,
            sample_rate_hz: j.sample_rate_hz,
            samples_per_chirp: j.samples_per_chirp,
            chirps_per_frame: j.chirps_per_frame,
            chirp_interval_s: j.chirp_interval_s,
            rx_antennas: j.rx_antennas,
            antenna_spacing_wavelengths: j.antenna_spacing_wavelengths,
            sampling: j.sampling,
            tags,
            processing: j.processing,
            rx_calibration: j.rx_calibration,
            range_bias_m: j.range_bias_m,
        })
    }
}

impl From<RadarConfig> for RadarConfigJson {
    fn from(c: RadarConfig) -> Self {
        let (tag, tags) = if c.tags.len() == 1 {
            (c.tags.into_iter().next(), None)
        } else {
            (None, Some(c.tags))
        };
        RadarConfigJson {
            carrier_hz: c.carrier_hz,
            bandwidth_hz: c.bandwidth_hz,
            sample_rate_hz: c.sample_rate_hz,
            samples_per_chirp: c.samples_per_chirp,
            chirps_per_frame: c.chirps_per_frame,
            chirp_interval_s: c.chirp_interval_s,
            rx_antennas: c.rx_antennas,
            antenna_spacing_wavelengths: c.antenna_spacing_wavelengths,
            sampling: c.sampling,
            tag,
            tags,
            processing: c.processing,
            rx_calibration: c.rx_calibration,
            range_bias_m: c.range_bias_m,
        }
    }
}

#[cfg(feature = "service")]
impl utoipa::PartialSchema for RadarConfig {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        <RadarConfigJson as utoipa::PartialSchema>::schema()
    }
}

#[cfg(feature = "service")]
impl utoipa::ToSchema for RadarConfig {
    fn name() -> std::borrow::Cow<'static, str> {
        "RadarConfig".into()
    }

    fn schemas(
        schemas: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        <RadarConfigJson as utoipa::ToSchema>::schemas(schemas)
    }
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

/// Most tags one radar config may hold: each costs a search region and a refinement per frame.
pub const MAX_TAGS: usize = 16;

/// Highest odd harmonic whose fold [`RadarConfig::validate`] warns about.
pub const WARN_HARMONICS: u32 = 9;

/// A block of range–Doppler cells one tag's search looks in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchCells {
    /// Beat-frequency interval (Hz).
    pub beat_hz: (f64, f64),
    /// Doppler lane: centre and half-width (Hz); a half-width of 1/(2 T_r) or more is the axis.
    pub doppler_hz: (f64, f64),
}

/// Where one tone at `f` (Hz) lands after sampling at fs, and whether it arrives conjugated (real
/// sampling mirrors the upper half of [0, fs) into [0, fs/2]; complex wraps into [−fs/2, fs/2)).
pub(crate) fn fold_tone(f: f64, fs: f64, sampling: Sampling) -> (f64, bool) {
    match sampling {
        Sampling::Complex => ((f + fs / 2.0).rem_euclid(fs) - fs / 2.0, false),
        Sampling::Real => {
            let f = f.rem_euclid(fs);
            if f > fs / 2.0 {
                (fs - f, true)
            } else {
                (f, false)
            }
        }
    }
}

/// The pieces an interval of tone frequencies [a, b] lands in after sampling at fs: real sampling
/// folds into [0, fs/2] (a piece mirrored from the negative side carries the conjugate, so its
/// Doppler flips), complex sampling wraps into [−fs/2, fs/2).
fn fold(a: f64, b: f64, fs: f64, sampling: Sampling) -> Vec<(f64, f64, bool)> {
    let mut out = Vec::new();
    match sampling {
        Sampling::Complex => {
            let a0 = (a + fs / 2.0).rem_euclid(fs) - fs / 2.0;
            let b0 = a0 + (b - a);
            out.push((a0, b0.min(fs / 2.0), false));
            if b0 > fs / 2.0 {
                out.push((-fs / 2.0, b0 - fs, false));
            }
        }
        Sampling::Real => {
            let a0 = a.rem_euclid(fs);
            let b0 = a0 + (b - a);
            let h = fs / 2.0;
            if a0 < h {
                out.push((a0, b0.min(h), false));
            }
            if b0 > h && a0 < fs {
                out.push((fs - b0.min(fs), fs - a0.max(h), true));
            }
            if b0 > fs {
                out.push((0.0, b0 - fs, false));
            }
        }
    }
    out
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
            tags: vec![TagConfig {
                modulation_hz: 500.2e3,
                max_range_m: 15.0,
                range_margin_m: 1.0,
                min_doppler_hz: 60.0,
            }],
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
        self.wrap_doppler_hz(modulation_hz)
    }

    /// A slow-time frequency wrapped to the Doppler span (−1/(2T_r), 1/(2T_r)] (Hz).
    pub fn wrap_doppler_hz(&self, hz: f64) -> f64 {
        wrap_half(hz * self.chirp_interval_s) / self.chirp_interval_s
    }

    /// How far apart two Doppler frequencies are on the circle of 1/T_r (Hz).
    pub fn doppler_gap_hz(&self, a: f64, b: f64) -> f64 {
        self.wrap_doppler_hz(a - b).abs()
    }

    /// The first tag: the only one of a single-tag config. Panics on a config with no tags, which
    /// neither JSON nor validation lets through.
    pub fn tag(&self) -> &TagConfig {
        self.tags
            .first()
            .expect("a radar config has at least one tag")
    }

    /// Beat-frequency extent of a tag's region beyond its f_m: Δf_max + α (Hz).
    pub fn tag_band_hz(&self, tag: &TagConfig) -> f64 {
        self.beat_hz(tag.max_range_m + tag.range_margin_m)
    }

    /// How far a tag's modulation may be off its nominal value (Hz), from
    /// `processing.max_oscillator_offset_ppm`.
    pub fn tag_drift_hz(&self, tag: &TagConfig) -> f64 {
        tag.modulation_hz * self.processing.max_oscillator_offset_ppm * 1e-6
    }

    /// The tag's Doppler lane: centre (its first harmonic's Doppler) and half-width (Hz). The
    /// oscillator's offset δ moves the harmonic by δ in Doppler (wrapped), and motion by up to
    /// the largest f_D, so the lane is the allowed drift and motion plus two Doppler resolution
    /// cells of the window's main lobe; a half-width of half the Doppler span or more means the
    /// whole axis, which `processing.doppler_side: both` asks for.
    pub fn tag_lane_hz(&self, tag: &TagConfig) -> (f64, f64) {
        let resolution = 1.0 / (self.chirps_per_frame as f64 * self.chirp_interval_s);
        let half = match self.processing.doppler_side {
            DopplerSide::Expected => {
                self.tag_drift_hz(tag) + self.max_motion_doppler_hz() + 2.0 * resolution
            }
            DopplerSide::Both => 0.5 / self.chirp_interval_s,
        };
        (self.expected_tag_doppler_hz(tag.modulation_hz), half)
    }

    /// The largest motion Doppler the search allows: 2 × `max_radial_speed_mps` / λ (Hz).
    pub fn max_motion_doppler_hz(&self) -> f64 {
        2.0 * self.processing.max_radial_speed_mps / self.wavelength_m()
    }

    /// λ / (8 T_r): the speed whose harmonics' Doppler difference 4 v / λ reaches half the
    /// Doppler span (m/s).
    pub fn max_unambiguous_speed_mps(&self) -> f64 {
        self.wavelength_m() / (8.0 * self.chirp_interval_s)
    }

    /// JSON path of tag `i`'s field: `tag.x` for a single tag, `tags[i].x` for several.
    pub fn tag_field(&self, i: usize, name: &str) -> String {
        if self.tags.len() == 1 {
            format!("tag.{name}")
        } else {
            format!("tags[{i}].{name}")
        }
    }

    /// Estimated cost of one detection. The rates are measured on the paper's radar (a 1024-point
    /// real FFT 1.2 µs, a complex one 2.5 µs, 0.5 µs a range-MUSIC point, 0.12 µs an 8-antenna
    /// angle point); only the ratio to [`RadarConfig::reference_cost`] is used.
    pub fn cost(&self) -> CostEstimate {
        let p = &self.processing;
        let n_log_n = |n: usize| n as f64 * (n.max(2) as f64).log2();
        let (a, c) = (self.rx_antennas as f64, self.chirps_per_frame as f64);
        let df = self.sample_rate_hz / p.range_fft_size as f64;
        let region_bins: f64 = self
            .tags
            .iter()
            .map(|t| (2.0 * self.tag_band_hz(t) + 4.0 * self.tag_drift_hz(t)) / df + 8.0)
            .sum();
        let grid_hz = p.music_range_grid_m / self.metres_per_hz();
        let tags = self.tags.len() as f64;
        CostEstimate {
            range_fft_s: a * c * n_log_n(p.range_fft_size) * 0.12e-9,
            doppler_fft_s: region_bins * a * n_log_n(p.doppler_fft_size) * 0.25e-9,
            range_music_s: tags * 2.0 * 3.0 * df / grid_hz * 0.5e-6,
            angle_music_s: tags * std::f64::consts::PI / p.music_angle_grid_rad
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

    /// Checks every field; returns warnings for conditions that do not stop processing (one
    /// tag's folded harmonics inside another's search cells).
    pub fn validate(&self) -> Result<Vec<String>, ConfigError> {
        if self.tags.is_empty() {
            return Err(err("tags", "must hold at least one tag"));
        }
        if self.tags.len() > MAX_TAGS {
            return Err(err(
                "tags",
                format!("holds {} tags; at most {MAX_TAGS}", self.tags.len()),
            ));
        }
        self.validate_waveform()?;
        for i in 0..self.tags.len() {
            self.validate_tag(i)?;
            self.validate_tag_band(i)?;
        }
        self.validate_processing()?;
        self.validate_cost()?;
        self.validate_calibration()?;
        for i in 0..self.tags.len() {
            self.validate_off_clutter(i)?;
        }
        let cells: Vec<Vec<SearchCells>> =
            (0..self.tags.len()).map(|i| self.search_cells(i)).collect();
        self.validate_separation(&cells)?;
        Ok(self.harmonic_warnings(&cells))
    }

    /// The range–Doppler rectangles (beat interval, Doppler interval, both Hz) the search for tag
    /// `i` looks in, with a guard of two range bins around the beat interval: real sampling one,
    /// both harmonics at the same Doppler; complex sampling the upper band at +ν and the mirrored
    /// lower band at −ν.
    pub fn search_cells(&self, i: usize) -> Vec<SearchCells> {
        let t = &self.tags[i];
        let (f_m, band, drift) = (t.modulation_hz, self.tag_band_hz(t), self.tag_drift_hz(t));
        let guard = 2.0 * self.sample_rate_hz / self.processing.range_fft_size as f64;
        let (nu, w) = self.tag_lane_hz(t);
        match self.sampling {
            Sampling::Real => vec![SearchCells {
                beat_hz: (f_m - band - 2.0 * drift - guard, f_m + band + drift + guard),
                doppler_hz: (nu, w),
            }],
            Sampling::Complex => vec![
                SearchCells {
                    beat_hz: (f_m - drift - guard, f_m + band + drift + guard),
                    doppler_hz: (nu, w),
                },
                SearchCells {
                    beat_hz: (
                        -f_m - 2.0 * drift - guard,
                        -f_m + band + 2.0 * drift + guard,
                    ),
                    doppler_hz: (-nu, w),
                },
            ],
        }
    }

    /// Two lanes (centre, half-width) share a Doppler, on the circle of 1/T_r.
    fn lanes_overlap(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        self.doppler_gap_hz(a.0, b.0) < a.1 + b.1
    }

    /// Several tags must not share a search cell: their beat intervals or their Doppler lanes
    /// must be apart, or one tag's harmonic would be taken for the other.
    fn validate_separation(&self, cells: &[Vec<SearchCells>]) -> Result<(), ConfigError> {
        for i in 0..self.tags.len() {
            for j in i + 1..self.tags.len() {
                for a in &cells[i] {
                    for b in &cells[j] {
                        let beats = a.beat_hz.0 < b.beat_hz.1 && b.beat_hz.0 < a.beat_hz.1;
                        if beats && self.lanes_overlap(a.doppler_hz, b.doppler_hz) {
                            return Err(err(
                                &self.tag_field(j, "modulation_hz"),
                                format!(
                                    "shares search cells with tags[{i}]: beats {:.1}–{:.1} kHz \
                                     against {:.1}–{:.1} kHz and Doppler lanes {:.0} ± {:.0} Hz \
                                     against {:.0} ± {:.0} Hz overlap; move f_m so the regions \
                                     are apart (by more than 2 × the beat of max_range_m + \
                                     range_margin_m) or the lanes are (a narrower \
                                     processing.max_oscillator_offset_ppm narrows them)",
                                    b.beat_hz.0 / 1e3,
                                    b.beat_hz.1 / 1e3,
                                    a.beat_hz.0 / 1e3,
                                    a.beat_hz.1 / 1e3,
                                    b.doppler_hz.0,
                                    b.doppler_hz.1,
                                    a.doppler_hz.0,
                                    a.doppler_hz.1,
                                ),
                            ));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Where a tag's odd harmonics k·f_m (3 to [`WARN_HARMONICS`]) fold, after the ADC's
    /// sampling, into another tag's search cells. A square wave's k-th harmonic is 1/k of the
    /// first (−9.5 dB at 3, −17 dB at 7) before the anti-alias filter: a tag near the radar
    /// can still out-shout a far one there.
    fn harmonic_warnings(&self, cells: &[Vec<SearchCells>]) -> Vec<String> {
        let mut out = Vec::new();
        let fs = self.sample_rate_hz;
        for (i, t) in self.tags.iter().enumerate() {
            let (nu, w) = self.tag_lane_hz(t);
            let band = self.tag_band_hz(t);
            for k in (3..=WARN_HARMONICS).step_by(2) {
                for sign in [1.0, -1.0] {
                    let k = sign * k as f64;
                    let lo = k * t.modulation_hz;
                    for (a, b, conj) in fold(lo, lo + band, fs, self.sampling) {
                        let d = self.wrap_doppler_hz(if conj { -k * nu } else { k * nu });
                        let lane = (d, k.abs() * w);
                        for j in (0..self.tags.len()).filter(|&j| j != i) {
                            let hit = cells[j].iter().any(|c| {
                                a < c.beat_hz.1
                                    && c.beat_hz.0 < b
                                    && self.lanes_overlap(lane, c.doppler_hz)
                            });
                            if hit {
                                out.push(format!(
                                    "{}: harmonic {k:+} of {:.1} kHz folds to {:.1}–{:.1} kHz at \
                                     {d:.0} Hz Doppler, inside tags[{j}]'s search cells: a strong \
                                     tags[{i}] may be taken for tags[{j}]",
                                    self.tag_field(i, "modulation_hz"),
                                    t.modulation_hz / 1e3,
                                    a / 1e3,
                                    b / 1e3,
                                ));
                            }
                        }
                    }
                }
            }
        }
        out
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

    /// Tag `i`'s own fields: positive and finite.
    fn validate_tag(&self, i: usize) -> Result<(), ConfigError> {
        let t = &self.tags[i];
        let f = |name: &str| self.tag_field(i, name);
        positive(&f("modulation_hz"), t.modulation_hz)?;
        positive(&f("max_range_m"), t.max_range_m)?;
        positive(&f("min_doppler_hz"), t.min_doppler_hz)?;
        if !(t.range_margin_m.is_finite() && t.range_margin_m >= 0.0) {
            return Err(err(&f("range_margin_m"), "must be ≥ 0"));
        }
        Ok(())
    }

    /// Tag `i`'s search region: both harmonics below Nyquist (above 0 Hz when real sampled),
    /// the Doppler floor below the Doppler limit.
    fn validate_tag_band(&self, i: usize) -> Result<(), ConfigError> {
        let t = &self.tags[i];
        let f = |name: &str| self.tag_field(i, name);
        let nyquist = self.sample_rate_hz / 2.0;
        let f_m = t.modulation_hz;
        if f_m >= nyquist {
            return Err(err(
                &f("modulation_hz"),
                format!("{f_m} Hz is not below Nyquist ({nyquist} Hz)"),
            ));
        }
        let band = self.tag_band_hz(t);
        if f_m + band >= nyquist {
            return Err(err(
                &f("max_range_m"),
                format!(
                    "search region [f_m, f_m + {band:.0} Hz) reaches beyond Nyquist ({nyquist} Hz)"
                ),
            ));
        }
        if self.sampling == Sampling::Real && f_m - band <= 0.0 {
            return Err(err(
                &f("max_range_m"),
                format!(
                    "the lower harmonic region (f_m − {band:.0} Hz) reaches below 0 Hz: f_m is too low for this range"
                ),
            ));
        }
        let max_doppler = 0.5 / self.chirp_interval_s;
        if t.min_doppler_hz >= max_doppler {
            return Err(err(
                &f("min_doppler_hz"),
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
        let fastest = self.max_unambiguous_speed_mps();
        if !(p.max_radial_speed_mps.is_finite()
            && (0.0..=fastest).contains(&p.max_radial_speed_mps))
        {
            return Err(err(
                "processing.max_radial_speed_mps",
                format!(
                    "must be 0 to {fastest:.2} m/s (λ / (8 T_r): beyond it the harmonics' Doppler \
                     difference wraps)"
                ),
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

    /// Tag `i` off the zero-Doppler clutter line.
    fn validate_off_clutter(&self, i: usize) -> Result<(), ConfigError> {
        let t = &self.tags[i];
        // The tag's Doppler is f_m·T_r's distance from an integer: within the clutter band
        // excluded around zero Doppler (or one Doppler bin of it) the search region holds no
        // cell where the tag can be, so such a config can never find it.
        let f_m = t.modulation_hz;
        let cycles = f_m * self.chirp_interval_s;
        let frac = wrap_half(cycles).abs();
        let min_frac = (1.5 * t.min_doppler_hz * self.chirp_interval_s)
            .max(1.0 / self.chirps_per_frame as f64);
        if frac <= min_frac {
            let n = cycles.round();
            let good = |k: f64| (n + k * (2.0 * min_frac).min(0.25)) / self.chirp_interval_s;
            return Err(err(
                &self.tag_field(i, "modulation_hz"),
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
    for marker in [
        "missing field `",
        "unknown field `",
        "duplicate field `",
        "invalid field `",
    ] {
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
        c.tags[0].modulation_hz = 500e3;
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
            c.tags[0].modulation_hz = f;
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
                Box::new(|c| c.tags[0].modulation_hz = 1.2e6),
            ),
            (
                "tag.max_range_m",
                Box::new(|c| c.tags[0].max_range_m = 2000.0),
            ),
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

    fn three_tags() -> RadarConfig {
        let mut c = RadarConfig::paper();
        let t = c.tag().clone();
        c.tags = [500.2e3, 620.3e3, 380.1e3]
            .map(|f| TagConfig {
                modulation_hz: f,
                ..t.clone()
            })
            .to_vec();
        c
    }

    #[test]
    fn several_tags_read_write_and_validate() {
        let c = three_tags();
        let json = serde_json::to_value(&c).unwrap();
        assert!(json.get("tag").is_none() && json["tags"].as_array().unwrap().len() == 3);
        let back = RadarConfig::from_json(&json.to_string()).unwrap();
        assert_eq!(back, c);
        // One tag is written as `tag`, as before.
        let one = serde_json::to_value(RadarConfig::paper()).unwrap();
        assert!(one.get("tags").is_none() && one["tag"]["modulation_hz"] == 500.2e3);
        // Both, neither, or an empty list: the error names the field.
        let mut both = json.clone();
        both["tag"] = one["tag"].clone();
        let e = RadarConfig::from_json(&both.to_string()).unwrap_err();
        assert_eq!(e.field, "tags", "{e}");
        let mut neither = json.clone();
        neither.as_object_mut().unwrap().remove("tags");
        assert_eq!(
            RadarConfig::from_json(&neither.to_string())
                .unwrap_err()
                .field,
            "tag"
        );
        let mut empty = json;
        empty["tags"] = serde_json::json!([]);
        assert_eq!(
            RadarConfig::from_json(&empty.to_string())
                .unwrap_err()
                .field,
            "tags"
        );
        // A bad field of the second tag is named by its index.
        let mut bad = c.clone();
        bad.tags[1].max_range_m = -1.0;
        assert_eq!(bad.validate().unwrap_err().field, "tags[1].max_range_m");
    }

    /// Tags whose ranges overlap are told apart by Doppler only where their lanes cannot
    /// share a cell: each lane is the oscillator's allowed offset (100 ppm of 500 kHz: 50 Hz),
    /// the allowed motion's Doppler, and the Hann window's main lobe, 2 Doppler resolution
    /// cells (2/(128 × 520 µs) = 30 Hz). Lanes 150 Hz apart overlap (2 × 80 Hz), 170 Hz apart
    /// do not, until a walk of 0.1 m/s (16 Hz of Doppler each) is allowed.
    #[test]
    fn doppler_lanes_hold_the_offset_the_main_lobe_and_the_motion() {
        let pair = |gap_hz: f64, speed: f64| {
            let mut c = RadarConfig::paper();
            c.processing.max_oscillator_offset_ppm = 100.0;
            c.processing.max_radial_speed_mps = speed;
            let second = TagConfig {
                modulation_hz: c.tags[0].modulation_hz + gap_hz,
                ..c.tags[0].clone()
            };
            c.tags.push(second);
            c.validate().map(|_| ())
        };
        let e = pair(150.0, 0.0).unwrap_err();
        assert_eq!(e.field, "tags[1].modulation_hz", "{e}");
        assert!(e.message.contains("Doppler lanes"), "{e}");
        pair(170.0, 0.0).unwrap();
        assert!(pair(170.0, 0.1).is_err());
    }

    /// Fold arithmetic on the paper's radar (fs 2 MHz, T_r 520 µs): 380.1 kHz × 7 = 2660.7 kHz
    /// lands at 660.7 kHz, inside 620.3 kHz's region (565–674 kHz), and 620.3 kHz × 7 =
    /// 4342.1 kHz at 342.1 kHz, inside 380.1 kHz's (325–434 kHz); 380.1 kHz × −7 mirrors to
    /// 2000 − (2660.7 − 2000) − f_b = 629.7 kHz at 5 m, inside it too.
    #[test]
    fn folded_harmonics_inside_another_region_are_warned_about() {
        let w = three_tags().validate().unwrap();
        let has = |from: &str, k: &str, into: &str| {
            w.iter().any(|m| {
                m.starts_with(&format!("{from}.modulation_hz: harmonic {k} "))
                    && m.contains(&format!("inside {into}'s"))
            })
        };
        assert!(has("tags[2]", "+7", "tags[1]"), "{w:#?}");
        assert!(has("tags[2]", "-7", "tags[1]"), "{w:#?}");
        assert!(has("tags[1]", "+7", "tags[2]"), "{w:#?}");
        assert!(!has("tags[0]", "+3", "tags[1]"), "{w:#?}");
        // A single tag's own harmonics are not warned about.
        assert!(RadarConfig::paper().validate().unwrap().is_empty());
    }

    #[test]
    fn fold_maps_tones_as_an_adc_does() {
        let fs = 2e6;
        // Real: 1.5 MHz shows at 0.5 MHz conjugated; −0.3 MHz at 0.3 MHz conjugated;
        // 2.2 MHz at 0.2 MHz as it is; an interval across Nyquist splits.
        assert_eq!(
            fold(1.5e6, 1.6e6, fs, Sampling::Real),
            vec![(0.4e6, 0.5e6, true)]
        );
        assert_eq!(
            fold(-0.3e6, -0.2e6, fs, Sampling::Real),
            vec![(0.2e6, 0.3e6, true)]
        );
        assert_eq!(fold(2.2e6, 2.3e6, fs, Sampling::Real).len(), 1);
        assert_eq!(
            fold(0.95e6, 1.05e6, fs, Sampling::Real),
            vec![(0.95e6, 1e6, false), (0.95e6, 1e6, true)]
        );
        // Complex: wraps into [−fs/2, fs/2) without conjugation.
        assert_eq!(
            fold(1.5e6, 1.6e6, fs, Sampling::Complex),
            vec![(-0.5e6, -0.4e6, false)]
        );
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
