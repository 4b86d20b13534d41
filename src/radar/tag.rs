//! CalTag detection: range–Doppler search in the tag's region, then MUSIC along range at the
//! tag's Doppler and MUSIC across the antennas.
//!
//! Sign conventions, shared with the simulator: a receiver's IF signal is Re(c_m · s · e^{jψ_m})
//! with ψ_m = 2π d m sin θ, so the upper harmonic's positive-frequency component carries the
//! steering vector a_m(θ) = e^{+j2πdm sinθ} and θ > 0 (counter-clockwise, towards +y) for a tag
//! on the left. `doppler_hz` is the slow-time frequency of that same component: a static tag
//! shows wrap(f_m · T_r) / T_r, +200 Hz for the paper's 500.2 kHz and 520 µs.

use super::array::ArrayResponse;
use super::config::{DopplerSide, RadarConfig, Sampling, TagConfig, fold_tone};
use super::cube::{Cube, CubeError};
use super::kernels;
use super::music::{self, NoiseSubspace, ToneFit};
use super::spectrum::{
    BinSet, Decimator, MixedTaps, RangeFft, RangeScratch, SlowTime, bin_frequency,
};
use rustfft::num_complex::{Complex32, Complex64};
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

mod map;
pub use map::{MapMark, RegionMap, SearchOutline};
use std::f64::consts::PI;
use std::sync::Arc;

/// One cell of the range–Doppler map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Cell {
    pub range_bin: usize,
    pub doppler_bin: usize,
    /// Beat frequency of the range bin (Hz; negative bins for complex sampling).
    pub beat_hz: f64,
    pub doppler_hz: f64,
    /// Power summed over antennas (dB, arbitrary reference shared by all cells of a frame).
    pub power_db: f64,
}

/// Named `TagVerdict` in the OpenAPI document, apart from a solve's verdict object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema), schema(as = TagVerdict))]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Both harmonics found with SNR to spare.
    Good,
    /// Usable, with a reason in `notes` (lower harmonic missing, SNR near threshold).
    Degraded,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Quality {
    pub verdict: Verdict,
    pub notes: Vec<String>,
}

/// A tag found in a frame, in the radar frame (x along boresight, y left).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
pub struct Detection {
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub doppler_hz: f64,
    /// Its speed away from the radar (m/s), from the harmonics' Doppler split, when
    /// `processing.max_radial_speed_mps` allows motion and the lower harmonic was found; the
    /// range is taken with that Doppler out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radial_speed_mps: Option<f64>,
    /// The tag's modulation frequency as measured (midpoint of the two harmonics).
    pub modulation_hz: f64,
    /// Refined frequencies of the upper and lower harmonic (Hz).
    pub upper_hz: f64,
    pub lower_hz: Option<f64>,
    /// Peak cell over the median of the search region (dB).
    pub snr_db: f64,
    /// Peak cell over the strongest zero-Doppler (static clutter) cell of the frame (dB).
    pub peak_to_clutter_db: f64,
    pub upper_cell: Cell,
    pub lower_cell: Option<Cell>,
    pub quality: Quality,
    /// What each receiver saw of the tag relative to receiver 0, for array self-calibration
    /// (boxed: a not-found outcome need not carry its room).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub array_response: Option<Box<ArrayResponse>>,
}

/// Why no tag was reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum NotFound {
    #[error(
        "nothing above threshold: peak {peak_db:.1} dB over the region's median, {threshold_db:.1} dB needed"
    )]
    NothingAboveThreshold { peak_db: f64, threshold_db: f64 },
    #[error(
        "the strongest cell lies on the search region's {edge} edge (beat {beat_hz:.0} Hz, Doppler {doppler_hz:.1} Hz): the tag may be outside the region"
    )]
    PeakOnRegionEdge {
        edge: String,
        beat_hz: f64,
        doppler_hz: f64,
    },
    #[error(
        "lower harmonic missing near {expected_hz:.0} Hz: required by processing.require_lower_harmonic, or it may lie within the upper harmonic's main lobe (a near tag under real sampling), where neither the range from upper − f_m nor the angle holds"
    )]
    LowerHarmonicMissing { expected_hz: f64 },
    #[error(
        "upper harmonic missing: the lower harmonic (beat {beat_hz:.0} Hz, Doppler {doppler_hz:.1} Hz, {lower_db:.1} dB over the region's median) has no upper within the Doppler split processing.max_radial_speed_mps allows, and the upper's region peaks at {peak_db:.1} dB, too weak to be its upper: a tag moving towards the radar faster than allowed puts its upper harmonic in the clutter notch or past zero Doppler"
    )]
    UpperHarmonicMissing {
        beat_hz: f64,
        doppler_hz: f64,
        lower_db: f64,
        peak_db: f64,
    },
    #[error("super-resolution failed: {detail}")]
    MusicFailed { detail: String },
    #[error(
        "the region's strongest cell was harmonic {harmonic:+} of the {of_modulation_hz:.0} Hz tag, folded to beat {beat_hz:.0} Hz; without its cells nothing is above threshold (peak {peak_db:.1} dB over the region's median, {threshold_db:.1} dB needed): a tag here lies under that harmonic or is too weak: move it, or give it another modulation frequency"
    )]
    HiddenByHarmonic {
        harmonic: i32,
        of_modulation_hz: f64,
        beat_hz: f64,
        peak_db: f64,
        threshold_db: f64,
    },
}

impl NotFound {
    /// The `reason` this is stored and sent under.
    pub fn reason(&self) -> &'static str {
        match self {
            NotFound::NothingAboveThreshold { .. } => "nothing_above_threshold",
            NotFound::PeakOnRegionEdge { .. } => "peak_on_region_edge",
            NotFound::LowerHarmonicMissing { .. } => "lower_harmonic_missing",
            NotFound::UpperHarmonicMissing { .. } => "upper_harmonic_missing",
            NotFound::MusicFailed { .. } => "music_failed",
            NotFound::HiddenByHarmonic { .. } => "hidden_by_harmonic",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "service", derive(utoipa::ToSchema))]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum TagOutcome {
    Found(Detection),
    NotFound(NotFound),
}

/// Which harmonic [`TagDetector::lower_harmonic`] looks for from the other's cell.
#[derive(Clone, Copy)]
enum Mirror {
    Lower,
    Upper,
}

/// Longest decimation filter, as a fraction of a chirp's samples. The decimated sequence
/// spans the chirp less the filter, and a frequency's variance grows as the span's inverse
/// cube: at 5 % the range RMSE stays within 1.3× the Cramér–Rao bound at −10 dB per-sample SNR
/// (8 %: 1.42×, 25 %: 1.67×); shorter filters mean a lower decimation factor and a larger
/// covariance for little further gain.
const MAX_FILTER_FRACTION: f64 = 0.05;

/// Default MUSIC subarray, as a fraction of the decimated length: measured on the paper's
/// radar, 25 % gives the lowest range RMSE at −10 dB and matches 40 % at −30 dB, for a
/// covariance (and eigenproblem) less than half the size.
const SUBARRAY_FRACTION: f64 = 0.25;

/// Chirps whose region bins are staged chirp-major before they are written bin-major into the
/// workspace's map: 8 complex f32 fill a cache line, so each bin's row is written a line at a
/// time. Written one chirp at a time, every value missed L1 (62 rows of 1 KiB, ≈ 0.18 ms per
/// frame on the paper's radar).
const STAGED_CHIRPS: usize = 8;

/// (fine Doppler bin, Doppler FFT size, chirps) of a cached twiddle row.
type TwiddleKey = (usize, usize, usize);

/// Fine Doppler bins whose twiddles a workspace keeps: the peak's refinement reads up to
/// 2(q − 1) bins around a coarse one, q = 8 for the paper's radar.
const TWIDDLE_CACHE: usize = 16;

/// Highest odd harmonic of a found tag whose folded cells are taken out of other tags' searches.
const GHOST_HARMONICS: u32 = 15;

/// How much stronger than a tag's peak another tag must be for the peak to be taken for that
/// tag's folded harmonic (dB): a square wave's 3rd harmonic is 9.5 dB below its first.
const GHOST_MARGIN_DB: f64 = 6.0;

/// Range and coarse Doppler bins either side of a folded harmonic left out: a Hann window's
/// main lobe is ±2 bins, and the harmonic's predicted cell is within a bin.
const GHOST_REACH: usize = 3;

/// The edge a Doppler lane has towards the zero-Doppler clutter notch, as
/// [`NotFound::PeakOnRegionEdge`] names it.
const MINIMUM_DOPPLER_EDGE: &str = "minimum-Doppler";

/// One tag's search region: its bins among the detector's kept bins, and its Doppler lane.
#[derive(Debug, Clone)]
struct Region {
    /// Indices into the detector's kept bins searched for the upper harmonic.
    upper: Vec<usize>,
    /// Fine Doppler bins searched (of `doppler_fft_size`), as a mask.
    doppler: Vec<bool>,
    /// Coarse Doppler bins searched: those whose fine bin is searched.
    coarse_doppler: Vec<usize>,
    /// First row of this region's upper bins in the workspace's coarse map.
    coarse_row: usize,
    /// Every kept bin of this tag (both harmonics and guards), ascending by beat frequency:
    /// the rows of its [`RegionMap`].
    own: Vec<usize>,
}

/// Plans, windows and the regions, built once per radar configuration.
///
/// Every tag's region is cut from one range FFT per chirp (the kept bins are the union of the
/// regions). The Doppler stage is two-level: the map over the upper harmonic's bins is computed
/// at the coarse size (the smallest divisor of `doppler_fft_size` that holds every chirp, 128 for
/// the paper's 1024), whose bins are every q-th bin of the fine map; the fine map is then
/// evaluated only around the coarse peaks and wherever the search looks (edges, the lower
/// harmonic), by direct DFT. Same cells, same values, an eighth of the FFT work.
pub struct TagDetector {
    config: RadarConfig,
    range_fft: RangeFft,
    /// The kept bins, as the range FFT computes them.
    region_bins: BinSet,
    coarse_fft: Arc<dyn Fft<f32>>,
    /// Fine bins per coarse bin.
    q: usize,
    /// Power ratio below the coarse maximum that a coarse cell may sit and still hide the fine
    /// maximum (the Doppler window's worst scalloping loss).
    scallop: f32,
    /// e^{−j2πk/nd}, k < nd.
    fine_twiddles: Vec<Complex32>,
    doppler_window: Vec<f32>,
    slow_window: Vec<f64>,
    /// FFT bins kept for the Doppler stage (every region plus guard bins), ascending.
    bins: Vec<usize>,
    /// Index into `bins` for every FFT bin, or usize::MAX when not kept.
    index_of: Vec<usize>,
    /// One per tag, in the config's order.
    regions: Vec<Region>,
    calibration: Vec<Complex64>,
}

/// Every tag's kept range bins, once each, ascending.
fn union_of_bins(per_tag: &[(Vec<usize>, Vec<usize>)]) -> Vec<usize> {
    per_tag
        .iter()
        .flat_map(|(b, _)| b.iter().copied())
        .collect::<std::collections::BTreeSet<usize>>()
        .into_iter()
        .collect()
}

/// The coarse Doppler FFT's length and its stride in fine bins: the shortest divisor of the
/// fine size that holds every chirp, so each coarse bin is a fine one.
fn coarse_doppler_size(chirps: usize, fine: usize) -> (usize, usize) {
    let nc = (chirps..=fine)
        .find(|&c| fine.is_multiple_of(c))
        .unwrap_or(fine);
    (nc, fine / nc)
}

/// Worst power gain of a tone between two coarse Doppler bins, relative to one on a bin.
fn scallop_gain(window: &[f64], nc: usize) -> f32 {
    let gain = |frac: f64| -> f64 {
        window
            .iter()
            .enumerate()
            .map(|(l, &w)| Complex64::from_polar(w, 2.0 * PI * frac * l as f64 / nc as f64))
            .sum::<Complex64>()
            .norm_sqr()
    };
    (0..=16)
        .map(|i| gain(i as f64 / 32.0) / gain(0.0))
        .fold(1.0, f64::min) as f32
}

/// The fine Doppler bins (of `nd`) the search for `tag` looks in: its lane, outside the
/// clutter notch.
fn lane_mask(config: &RadarConfig, tag: &TagConfig, nd: usize) -> Vec<bool> {
    let p = &config.processing;
    let (centre, half) = config.tag_lane_hz(tag);
    // A walked tag's upper harmonic can sit in the zero-Doppler notch; the strongest cell of the
    // whole lane is then the tag's own 3rd harmonic folded about the sample rate (f_m ≈ f_s/4 on
    // the paper's radar puts it in the region at Doppler −3ν), which the notch fallback in
    // `search` would take for the tag. That image lies across zero from ν, so with motion
    // allowed `expected` keeps to ν's side.
    let one_side = p.max_radial_speed_mps > 0.0 && p.doppler_side == DopplerSide::Expected;
    (0..nd)
        .map(|j| {
            let f = bin_frequency(j, nd, 1.0 / config.chirp_interval_s);
            config.doppler_gap_hz(f, centre) <= half
                && f.abs() >= tag.min_doppler_hz
                && (!one_side || f * centre > 0.0)
        })
        .collect()
}

/// Each tag's search region over the kept bins `bins` (`index_of` maps an FFT bin to its index
/// there), its coarse rows stacked in tag order.
fn regions(
    config: &RadarConfig,
    per_tag: &[(Vec<usize>, Vec<usize>)],
    bins: &[usize],
    index_of: &[usize],
    nc: usize,
    q: usize,
) -> Result<Vec<Region>, super::config::ConfigError> {
    let nfft = index_of.len();
    let nd = nc * q;
    let mut regions = Vec::with_capacity(config.tags.len());
    let mut coarse_row = 0;
    for (i, (tag, (own, upper))) in config.tags.iter().zip(per_tag).enumerate() {
        let doppler = lane_mask(config, tag, nd);
        let coarse_doppler: Vec<usize> = (0..nc).filter(|&jc| doppler[jc * q]).collect();
        if coarse_doppler.is_empty() || upper.is_empty() {
            return Err(super::config::ConfigError {
                field: config.tag_field(i, "modulation_hz"),
                message: "leaves no range–Doppler cell to search (the tag's whole Doppler lane \
                          falls in the clutter band excluded around zero)"
                    .into(),
            });
        }
        let upper: Vec<usize> = upper.iter().map(|&k| index_of[k]).collect();
        let rows = upper.len();
        let mut own: Vec<usize> = own.iter().map(|&k| index_of[k]).collect();
        own.sort_by(|&a, &b| {
            bin_frequency(bins[a], nfft, 1.0).total_cmp(&bin_frequency(bins[b], nfft, 1.0))
        });
        own.dedup();
        regions.push(Region {
            coarse_row,
            upper,
            doppler,
            coarse_doppler,
            own,
        });
        coarse_row += rows;
    }
    Ok(regions)
}

/// FFT bins of tag `tag`'s region (both harmonics and guard bins), and which of them the upper
/// harmonic is searched in.
fn region_bins(
    config: &RadarConfig,
    tag: &TagConfig,
    nfft: usize,
    n_bins: usize,
) -> (Vec<usize>, Vec<usize>) {
    let df = config.sample_rate_hz / nfft as f64;
    let f_m = tag.modulation_hz;
    let band = config.tag_band_hz(tag);
    let drift = config.tag_drift_hz(tag);
    let guard = 2;
    let bin_lo = |f: f64| (f / df).floor() as i64;
    let bin_hi = |f: f64| (f / df).ceil() as i64;
    let wrap = |k: i64| k.rem_euclid(nfft as i64) as usize;
    // The upper harmonic f_m′ + f_b reaches past either end of f_m … f_m + band by the
    // oscillator's drift: below f_m for a near tag whose oscillator runs slow.
    let (upper_lo, upper_hi) = (bin_lo(f_m - drift), bin_hi(f_m + band + drift));
    let (proc_lo, proc_hi) = match config.sampling {
        Sampling::Real => (bin_lo(f_m - band - 2.0 * drift) - guard, upper_hi + guard),
        Sampling::Complex => (upper_lo - guard, upper_hi + guard),
    };
    let mut bins = Vec::new();
    let mut upper = Vec::new();
    for k in proc_lo..=proc_hi {
        if config.sampling == Sampling::Real && (k < 0 || k >= n_bins as i64) {
            continue;
        }
        if (upper_lo..upper_hi).contains(&k) {
            upper.push(wrap(k));
        }
        bins.push(wrap(k));
    }
    if config.sampling == Sampling::Complex {
        // Lower harmonic sits at f_b − f_m: the mirror band below −f_m + band.
        let lo = bin_lo(-f_m - 2.0 * drift) - guard;
        let hi = bin_hi(-f_m + band + 2.0 * drift) + guard;
        bins.extend((lo..=hi).map(wrap));
    }
    (bins, upper)
}

/// Every buffer a frame needs; one per worker, reused across frames.
pub struct TagWorkspace {
    range: RangeScratch,
    /// Region bins of every chirp, Doppler window applied, [antenna][bin][chirp].
    spec: Vec<Complex32>,
    /// [`STAGED_CHIRPS`] chirps' region bins, [chirp][bin].
    stage: Vec<Complex32>,
    /// The last [`TWIDDLE_CACHE`] fine Doppler bins' twiddles for [`kernels::complex_dot_dup`],
    /// (re, re, …) then (im, im, …), keyed by the bin, the Doppler size and the chirps (a
    /// workspace may meet another detector); a cell so the search's read-only borrow of
    /// the workspace can use it. The search reads a few bins over many range bins.
    fine_tw: RefCell<Vec<(TwiddleKey, Vec<f32>)>>,
    clutter_power: f64,
    zero_power: Vec<f64>,
    dop_buf: Vec<Complex32>,
    dop_scratch: Vec<Complex32>,
    /// Coarse map over the upper bins, [upper index][coarse bin], summed over antennas.
    coarse: Vec<f32>,
    /// Each tag's slow-time DFT per chirp group (the angle snapshots) at its upper harmonic's
    /// Doppler and, where it has its own, its lower one's; a sum over the groups.
    slow: Vec<SlowTime>,
    slow_lower: Vec<SlowTime>,
    slow_sum: SlowTime,
    /// The whole frame's decimated samples around each harmonic, [antenna][sample].
    dec: Vec<Vec<Complex64>>,
    dec_lower: Vec<Vec<Complex64>>,
    median_buf: Vec<f32>,
}

impl TagDetector {
    pub fn new(config: &RadarConfig) -> Result<Self, super::config::ConfigError> {
        config.validate()?;
        let p = &config.processing;
        let range_fft = RangeFft::new(config, p.range_window);
        let nfft = range_fft.nfft();
        let per_tag: Vec<(Vec<usize>, Vec<usize>)> = config
            .tags
            .iter()
            .map(|t| region_bins(config, t, nfft, range_fft.bins()))
            .collect();
        let bins = union_of_bins(&per_tag);
        let mut index_of = vec![usize::MAX; nfft];
        for (i, &b) in bins.iter().enumerate() {
            index_of[b] = i;
        }
        let nd = p.doppler_fft_size;
        let nl = config.chirps_per_frame;
        let (nc, q) = coarse_doppler_size(nl, nd);
        let regions = regions(config, &per_tag, &bins, &index_of, nc, q)?;
        let coarse_fft = FftPlanner::<f32>::new().plan_fft_forward(nc);
        let window64 = p.doppler_window.coefficients(nl);
        let scallop = scallop_gain(&window64, nc);
        let fine_twiddles = (0..nd)
            .map(|k| {
                let z = Complex64::from_polar(1.0, -2.0 * PI * k as f64 / nd as f64);
                Complex32::new(z.re as f32, z.im as f32)
            })
            .collect();
        let doppler_window = window64.iter().map(|&w| w as f32).collect();
        let slow_window = p.refine_window.coefficients(nl);
        let calibration = config.rx_gains();
        Ok(TagDetector {
            config: config.clone(),
            region_bins: range_fft.bin_set(bins.clone()),
            range_fft,
            coarse_fft,
            q,
            scallop,
            fine_twiddles,
            doppler_window,
            slow_window,
            bins,
            index_of,
            regions,
            calibration,
        })
    }

    /// The kept bin `delta` FFT bins from kept bin `bi` (wrapping for complex sampling), if kept.
    fn neighbour(&self, bi: usize, delta: i64) -> Option<usize> {
        let nfft = self.range_fft.nfft() as i64;
        let k = self.bins[bi] as i64 + delta;
        if self.config.sampling == Sampling::Real && !(0..nfft).contains(&k) {
            return None;
        }
        let i = self.index_of[k.rem_euclid(nfft) as usize];
        (i != usize::MAX).then_some(i)
    }

    pub fn config(&self) -> &RadarConfig {
        &self.config
    }

    pub fn workspace(&self) -> TagWorkspace {
        let c = &self.config;
        let nc = self.coarse_fft.len();
        let nb = self.bins.len();
        let coarse_rows: usize = self.regions.iter().map(|r| r.upper.len()).sum();
        TagWorkspace {
            range: self.range_fft.scratch(),
            spec: vec![Complex32::default(); c.rx_antennas * nb * c.chirps_per_frame],
            stage: vec![Complex32::default(); STAGED_CHIRPS * nb],
            fine_tw: RefCell::new(Vec::new()),
            clutter_power: 0.0,
            zero_power: vec![0.0; self.range_fft.bins()],
            dop_buf: vec![Complex32::default(); nc],
            dop_scratch: vec![Complex32::default(); self.coarse_fft.get_inplace_scratch_len()],
            coarse: vec![0.0; coarse_rows * nc],
            slow: vec![SlowTime::default(); self.regions.len()],
            slow_lower: vec![SlowTime::default(); self.regions.len()],
            slow_sum: SlowTime::default(),
            dec: Vec::new(),
            dec_lower: Vec::new(),
            median_buf: Vec::new(),
        }
    }

    /// Finds the config's first tag in one frame (the only one of a single-tag config). Bad
    /// input is an `Err`; a frame without a usable tag is `Ok(TagOutcome::NotFound)`.
    pub fn detect(&self, cube: &Cube, ws: &mut TagWorkspace) -> Result<TagOutcome, CubeError> {
        cube.check(&self.config)?;
        self.range_doppler(cube, ws);
        Ok(self.outcome(cube, ws, 0))
    }

    /// Finds every tag of the config in one frame, one outcome per tag in the config's order,
    /// from one range FFT per chirp.
    pub fn detect_all(
        &self,
        cube: &Cube,
        ws: &mut TagWorkspace,
    ) -> Result<Vec<TagOutcome>, CubeError> {
        cube.check(&self.config)?;
        self.range_doppler(cube, ws);
        let searches: Vec<Result<Search, NotFound>> = (0..self.regions.len())
            .map(|t| self.search(ws, t))
            .collect();
        let found: Vec<(usize, &Search)> = searches
            .iter()
            .enumerate()
            .filter_map(|(t, s)| s.as_ref().ok().map(|s| (t, s)))
            .collect();
        self.slow_times(cube, ws, &found);
        let mut outcomes: Vec<TagOutcome> = searches
            .into_iter()
            .enumerate()
            .map(|(t, s)| match s.and_then(|s| self.finish(ws, t, s)) {
                Ok(d) => TagOutcome::Found(d),
                Err(nf) => TagOutcome::NotFound(nf),
            })
            .collect();
        if outcomes.len() > 1 {
            self.drop_folded_harmonics(cube, ws, &mut outcomes);
        }
        Ok(outcomes)
    }

    /// A tag's odd harmonics fold, after sampling, onto other tags' regions (the config's
    /// warnings name where). A tag found on such a ghost of another, stronger tag (by more than
    /// [`GHOST_MARGIN_DB`]: the 3rd harmonic is already 9.5 dB down) is searched again with the
    /// ghosts' cells taken out of its map.
    fn drop_folded_harmonics(&self, cube: &Cube, ws: &mut TagWorkspace, out: &mut [TagOutcome]) {
        let found: Vec<Option<Detection>> = out
            .iter()
            .map(|o| match o {
                TagOutcome::Found(d) => Some(d.clone()),
                TagOutcome::NotFound(_) => None,
            })
            .collect();
        for (i, di) in found.iter().enumerate() {
            let Some(di) = di else { continue };
            let mut ghosts = Vec::new();
            for (j, dj) in found.iter().enumerate() {
                let Some(dj) = dj else { continue };
                if j != i && dj.upper_cell.power_db > di.upper_cell.power_db + GHOST_MARGIN_DB {
                    ghosts.extend(self.ghosts_of(dj).into_iter().map(|g| (j, g)));
                }
            }
            let hit = ghosts
                .iter()
                .find(|(_, g)| self.near_ghost(&di.upper_cell, g));
            let Some(&(j, (beat, _, k))) = hit else {
                continue;
            };
            let masked = self.mask_ghosts(ws, i, ghosts.iter().map(|(_, g)| *g));
            let mut redo = self.outcome(cube, ws, i);
            match &mut redo {
                TagOutcome::Found(d) => {
                    d.quality.verdict = Verdict::Degraded;
                    d.quality.notes.push(format!(
                        "the strongest cell was harmonic {k:+} of {} folded to {:.1} kHz; \
                         {masked} cells of other tags' folded harmonics left out of the search",
                        self.config.tag_field(j, "modulation_hz"),
                        beat / 1e3
                    ));
                }
                TagOutcome::NotFound(NotFound::NothingAboveThreshold {
                    peak_db,
                    threshold_db,
                }) => {
                    redo = TagOutcome::NotFound(NotFound::HiddenByHarmonic {
                        harmonic: k,
                        of_modulation_hz: self.config.tags[j].modulation_hz,
                        beat_hz: beat,
                        peak_db: *peak_db,
                        threshold_db: *threshold_db,
                    });
                }
                TagOutcome::NotFound(_) => {}
            }
            out[i] = redo;
        }
    }

    /// Where found tag `d`'s odd harmonics 3 … [`GHOST_HARMONICS`] land after sampling: (beat,
    /// Doppler, harmonic), both Hz, from its measured beat and modulation.
    fn ghosts_of(&self, d: &Detection) -> Vec<(f64, f64, i32)> {
        let c = &self.config;
        let beat = (d.range_m + c.range_bias_m) / c.metres_per_hz();
        self.folded_harmonics(beat, d.modulation_hz, d.doppler_hz, 0.0)
            .map(|(k, f, nu)| (f, c.wrap_doppler_hz(nu), k))
            .collect()
    }

    /// Odd harmonics ±3 … ±[`GHOST_HARMONICS`] of a tag whose first harmonic beats at `beat`
    /// with modulation `f_mod`, after sampling: (k, beat, Doppler, unwrapped), both Hz. The
    /// modulation's Doppler `nu_mod` scales with k, the motion's `f_d` does not; a tone folded
    /// from the negative side carries the conjugate, so its Doppler flips.
    fn folded_harmonics(
        &self,
        beat: f64,
        f_mod: f64,
        nu_mod: f64,
        f_d: f64,
    ) -> impl Iterator<Item = (i32, f64, f64)> + '_ {
        let c = &self.config;
        (3..=GHOST_HARMONICS as i32)
            .step_by(2)
            .flat_map(|k| [k, -k])
            .map(move |k| {
                let (f, conj) = fold_tone(beat + k as f64 * f_mod, c.sample_rate_hz, c.sampling);
                let nu = k as f64 * nu_mod + f_d;
                (k, f, if conj { -nu } else { nu })
            })
    }

    /// A cell within the main lobes (±[`GHOST_REACH`] range and coarse Doppler bins) of a ghost.
    fn near_ghost(&self, cell: &Cell, g: &(f64, f64, i32)) -> bool {
        let c = &self.config;
        let df = c.sample_rate_hz / self.range_fft.nfft() as f64;
        let dd = 1.0 / (c.chirp_interval_s * self.coarse_fft.len() as f64);
        let d_nu = c.doppler_gap_hz(cell.doppler_hz, g.1);
        (cell.beat_hz - g.0).abs() <= GHOST_REACH as f64 * df && d_nu <= GHOST_REACH as f64 * dd
    }

    /// Zeroes region `t`'s coarse cells near each ghost; returns how many.
    fn mask_ghosts(
        &self,
        ws: &mut TagWorkspace,
        t: usize,
        ghosts: impl Iterator<Item = (f64, f64, i32)>,
    ) -> usize {
        let c = &self.config;
        let region = &self.regions[t];
        let nc = self.coarse_fft.len();
        let nfft = self.range_fft.nfft() as i64;
        let df = c.sample_rate_hz / nfft as f64;
        let reach = GHOST_REACH as i64;
        let mut masked = 0;
        for (beat, nu, _) in ghosts {
            let k0 = (beat / df).round() as i64;
            let j0 = (nu * c.chirp_interval_s * nc as f64).round() as i64;
            for k in k0 - reach..=k0 + reach {
                let bi = self.index_of[k.rem_euclid(nfft) as usize];
                let Ok(ui) = region.upper.binary_search(&bi) else {
                    continue;
                };
                for jc in j0 - reach..=j0 + reach {
                    let jc = jc.rem_euclid(nc as i64) as usize;
                    ws.coarse[(region.coarse_row + ui) * nc + jc] = 0.0;
                    masked += 1;
                }
            }
        }
        masked
    }

    fn outcome(&self, cube: &Cube, ws: &mut TagWorkspace, t: usize) -> TagOutcome {
        match self.search_and_refine(cube, ws, t) {
            Ok(d) => TagOutcome::Found(d),
            Err(nf) => TagOutcome::NotFound(nf),
        }
    }

    /// Stage 1, public for benchmarks: range FFT of every chirp (every region's bins kept), the
    /// static clutter level from the FFT of the chirps' windowed sum, and the coarse Doppler
    /// map over every region's upper-harmonic bins. The cube must already fit the config.
    pub fn range_doppler(&self, cube: &Cube, ws: &mut TagWorkspace) {
        let c = &self.config;
        let (na, nl) = (c.rx_antennas, c.chirps_per_frame);
        let nb = self.bins.len();
        ws.zero_power.fill(0.0);
        for m in 0..na {
            let rows = &mut ws.spec[m * nb * nl..(m + 1) * nb * nl];
            for l0 in (0..nl).step_by(STAGED_CHIRPS) {
                let staged = STAGED_CHIRPS.min(nl - l0);
                for c in 0..staged {
                    self.range_fft.transform_bins_summing(
                        cube,
                        (m, l0 + c),
                        self.doppler_window[l0 + c],
                        &self.region_bins,
                        &mut ws.range,
                        (&mut ws.stage[c * nb..(c + 1) * nb], 1),
                    );
                }
                for (bi, row) in rows.chunks_exact_mut(nl).enumerate() {
                    for (c, d) in row[l0..l0 + staged].iter_mut().enumerate() {
                        *d = ws.stage[c * nb + bi];
                    }
                }
            }
            let zero = self.range_fft.sum_spectrum(&mut ws.range);
            for (p, z) in ws.zero_power.iter_mut().zip(zero) {
                *p += z.norm_sqr() as f64;
            }
        }
        ws.clutter_power = ws.zero_power[1..].iter().copied().fold(0.0, f64::max);
        let nc = self.coarse_fft.len();
        ws.coarse.fill(0.0);
        let upper = self
            .regions
            .iter()
            .flat_map(|r| r.upper.iter().copied())
            .enumerate();
        for (ui, bi) in upper {
            let row = &mut ws.coarse[ui * nc..(ui + 1) * nc];
            self.add_coarse_row(&ws.spec, &mut ws.dop_buf, &mut ws.dop_scratch, bi, row);
        }
    }

    /// Adds kept bin `bi`'s coarse Doppler power, summed over antennas, into `row`.
    fn add_coarse_row(
        &self,
        spec: &[Complex32],
        buf: &mut [Complex32],
        scratch: &mut [Complex32],
        bi: usize,
        row: &mut [f32],
    ) {
        let c = &self.config;
        let (na, nl) = (c.rx_antennas, c.chirps_per_frame);
        let nb = self.bins.len();
        for m in 0..na {
            let src = &spec[(m * nb + bi) * nl..(m * nb + bi + 1) * nl];
            buf[..nl].copy_from_slice(src);
            buf[nl..].fill(Complex32::default());
            self.coarse_fft.process_with_scratch(buf, scratch);
            for (p, z) in row.iter_mut().zip(buf.iter()) {
                *p += z.norm_sqr();
            }
        }
    }

    /// Fine-map power of region bin `bi` at Doppler bin `j` (of `doppler_fft_size`), summed
    /// over antennas: the zero-padded Doppler FFT's value, by direct DFT.
    fn fine_power(&self, ws: &TagWorkspace, bi: usize, j: usize) -> f32 {
        let c = &self.config;
        let (na, nl) = (c.rx_antennas, c.chirps_per_frame);
        let nb = self.bins.len();
        let nd = self.fine_twiddles.len();
        let mut cache = ws.fine_tw.borrow_mut();
        let key = (j, nd, nl);
        let slot = match cache.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                if cache.len() < TWIDDLE_CACHE {
                    cache.push((key, vec![0.0; 4 * nl]));
                } else {
                    cache.rotate_left(1);
                    cache[TWIDDLE_CACHE - 1].0 = key;
                }
                let tw = &mut cache.last_mut().expect("just filled").1;
                tw.resize(4 * nl, 0.0);
                let (t_re, t_im) = tw.split_at_mut(2 * nl);
                let mut k = 0usize;
                for l in 0..nl {
                    let t = self.fine_twiddles[k];
                    (t_re[2 * l], t_re[2 * l + 1]) = (t.re, t.re);
                    (t_im[2 * l], t_im[2 * l + 1]) = (t.im, t.im);
                    k += j;
                    if k >= nd {
                        k -= nd;
                    }
                }
                cache.len() - 1
            }
        };
        let (t_re, t_im) = cache[slot].1.split_at(2 * nl);
        let mut total = 0.0;
        for m in 0..na {
            let row = &ws.spec[(m * nb + bi) * nl..(m * nb + bi + 1) * nl];
            let (re, im) = kernels::complex_dot_dup(kernels::complex_floats(row), t_re, t_im);
            total += re * re + im * im;
        }
        total
    }

    fn cell(&self, bi: usize, j: usize, power: f32) -> Cell {
        let c = &self.config;
        let nd = c.processing.doppler_fft_size;
        let k = self.bins[bi];
        Cell {
            range_bin: k,
            doppler_bin: j,
            beat_hz: bin_frequency(k, self.range_fft.nfft(), c.sample_rate_hz),
            doppler_hz: bin_frequency(j, nd, 1.0 / c.chirp_interval_s),
            power_db: 10.0 * (power as f64).max(1e-30).log10(),
        }
    }

    /// The strongest searched fine cell: the coarse maximum and every coarse cell within the
    /// window's scalloping loss of it are refined over the fine bins around them (at most
    /// `MAX_CANDIDATES`, strongest first). Returns (bin index, fine Doppler bin, power).
    fn fine_peak(&self, ws: &TagWorkspace, t: usize, best_coarse: f32) -> (usize, usize, f32) {
        const MAX_CANDIDATES: usize = 4;
        let nc = self.coarse_fft.len();
        let q = self.q;
        let region = &self.regions[t];
        let mut candidates: Vec<(f32, usize, usize)> = Vec::new();
        for (ui, &bi) in region.upper.iter().enumerate() {
            for &jc in &region.coarse_doppler {
                let v = ws.coarse[(region.coarse_row + ui) * nc + jc];
                if v >= best_coarse * self.scallop {
                    candidates.push((v, bi, jc));
                }
            }
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        candidates.truncate(MAX_CANDIDATES);
        let mut best = (candidates[0].1, candidates[0].2 * q, candidates[0].0);
        for &(_, bi, jc) in &candidates {
            best = self.refine_fine(ws, bi, jc * q, |j| region.doppler[j], best);
        }
        best
    }

    /// `best`, or a stronger fine cell of kept bin `bi` within q − 1 fine Doppler bins either
    /// side of fine bin `j0` where `searched` holds. Returns (bin index, fine bin, power).
    fn refine_fine(
        &self,
        ws: &TagWorkspace,
        bi: usize,
        j0: usize,
        searched: impl Fn(usize) -> bool,
        mut best: (usize, usize, f32),
    ) -> (usize, usize, f32) {
        let nd = self.fine_twiddles.len();
        for off in 1..self.q {
            for j in [(j0 + off) % nd, (j0 + nd - off) % nd] {
                if !searched(j) {
                    continue;
                }
                let v = self.fine_power(ws, bi, j);
                if v > best.2 {
                    best = (bi, j, v);
                }
            }
        }
        best
    }

    /// Stage 2, public for benchmarks: tag `t`'s peak search in the map
    /// [`range_doppler`](Self::range_doppler) left in `ws`, then MUSIC in range and angle.
    pub fn search_and_refine(
        &self,
        cube: &Cube,
        ws: &mut TagWorkspace,
        t: usize,
    ) -> Result<Detection, NotFound> {
        let found = self.search(ws, t)?;
        self.slow_times(cube, ws, &[(t, &found)]);
        self.finish(ws, t, found)
    }

    /// Tag `t`'s cells in the map: the upper harmonic's peak, the lower one, their Doppler and
    /// the motion between them.
    fn search(&self, ws: &mut TagWorkspace, t: usize) -> Result<Search, NotFound> {
        let c = &self.config;
        let p = &c.processing;
        let tag = &c.tags[t];
        let (median, best_coarse) = self.region_median(ws, t);
        let (bi, j, best_p) = self.fine_peak(ws, t, best_coarse);
        let db_over_median = |v: f32| 10.0 * ((v as f64) / (median as f64).max(1e-30)).log10();
        let below = |db: f64| db.is_nan() || db < p.detection_threshold_db;
        let moving = p.max_radial_speed_mps > 0.0;
        // Walked towards the radar at f_D ≈ −ν, the upper harmonic sits in the zero-Doppler
        // notch the region leaves out, and in noise nothing is left above threshold there; the
        // lower harmonic, at ν − f_D (real) or −ν + f_D (complex), is clear of it.
        let upper_missing = |lower: &Cell, peak_p: f32| NotFound::UpperHarmonicMissing {
            beat_hz: lower.beat_hz,
            doppler_hz: lower.doppler_hz,
            lower_db: lower.power_db - 10.0 * (median as f64).max(1e-30).log10(),
            peak_db: db_over_median(peak_p),
        };
        let from_lower = if moving && below(db_over_median(best_p)) {
            match self.upper_from_lower(ws, t, median) {
                Some(Err(lower)) => return Err(upper_missing(&lower, best_p)),
                Some(Ok(upper)) => Some(upper),
                None => None,
            }
        } else {
            None
        };
        let (bi, j, best_p) = from_lower.unwrap_or((bi, j, best_p));
        let snr_db = db_over_median(best_p);
        if below(snr_db) {
            return Err(NotFound::NothingAboveThreshold {
                peak_db: if snr_db.is_finite() { snr_db } else { 0.0 },
                threshold_db: p.detection_threshold_db,
            });
        }
        let mut upper_cell = self.cell(bi, j, best_p);
        // A moving tag's upper harmonic can sit in the zero-Doppler notch (f_D ≈ −ν) where the
        // search does not look. Within a bin or two of the notch's edge on ν's side its main
        // lobe makes the edge cell the peak, with a stronger neighbour inside the notch: that
        // verdict waits for the search from the lower harmonic below.
        let mut on_notch_edge = None;
        if from_lower.is_none()
            && let Err(e) = self.check_edges(ws, t, (bi, j), best_p, &upper_cell)
        {
            match &e {
                NotFound::PeakOnRegionEdge { edge, .. }
                    if moving && edge == MINIMUM_DOPPLER_EDGE =>
                {
                    on_notch_edge = Some(e)
                }
                _ => return Err(e),
            }
        }
        let (mut lower, mut expected_lower) = self.lower_harmonic(
            ws,
            tag,
            (bi, j),
            (best_p, median),
            &upper_cell,
            Mirror::Lower,
        );
        let (mut bi, mut j, mut upper_p) = (bi, j, best_p);
        // Further inside the notch the peak found is some weaker cell, weaker than the lower
        // harmonic it led to by more than the harmonics can differ. Either way the upper is
        // searched again from the lower. Walked faster than allowed, the upper lies beyond the
        // split searched, and the weaker cell is the tag's own harmonic folded by sampling
        // (±(4 f_m − f_s) in beat and ±4ν in Doppler from the upper, f_m near f_s / 4): paired
        // with the lower it would give a range off by the wrong split, so it is refused.
        if moving
            && let Some((li, jj, lv)) = lower
            && (on_notch_edge.is_some()
                || 10.0 * ((lv / best_p.max(1e-30)) as f64).log10() > p.lower_harmonic_max_drop_db)
        {
            let lower_cell = self.cell(li, jj, lv);
            let (from_lower, _) =
                self.lower_harmonic(ws, tag, (li, jj), (lv, median), &lower_cell, Mirror::Upper);
            if from_lower.is_none() && on_notch_edge.is_none() {
                return Err(upper_missing(&lower_cell, best_p));
            }
            if let Some((ui, uj, uv)) = from_lower {
                on_notch_edge = None;
                (bi, j, upper_p) = (ui, uj, uv);
                upper_cell = self.cell(ui, uj, uv);
                (lower, expected_lower) = self.lower_harmonic(
                    ws,
                    tag,
                    (ui, uj),
                    (uv, median),
                    &upper_cell,
                    Mirror::Lower,
                );
            }
        }
        if let Some(e) = on_notch_edge {
            return Err(e);
        }
        // Real sampling: a near tag's lower harmonic f_m′ − f_b can lie in the upper's band too
        // (f_b under twice the drift), and be the peak found. The upper is the higher beat.
        if c.sampling == Sampling::Real
            && let Some((li, jj, lv)) = lower
            && bin_frequency(self.bins[li], self.range_fft.nfft(), c.sample_rate_hz)
                > upper_cell.beat_hz
        {
            lower = Some((bi, j, upper_p));
            (bi, j) = (li, jj);
            upper_cell = self.cell(li, jj, lv);
        }
        let doppler_hz = self.refine_doppler(ws, bi, j, &upper_cell);
        let mut notes = Vec::new();
        if lower.is_none() {
            // With motion allowed, f_D is measured from the split and nothing else takes it out
            // of the range (48 mm at 1 m/s): a walked tag's range needs both harmonics.
            if p.require_lower_harmonic
                || moving
                || self.lower_may_hide_in_the_upper(tag, &upper_cell)
            {
                return Err(NotFound::LowerHarmonicMissing {
                    expected_hz: expected_lower,
                });
            }
            notes.push(format!(
                "lower harmonic not found near {expected_lower:.0} Hz: range from upper − f_m, \
                 sensitive to the tag oscillator's offset"
            ));
        }
        let lower_cell = lower.map(|(li, jj, v)| self.cell(li, jj, v));
        // A moving tag's harmonics sit f_D either side of where a still one's would: the upper
        // at ν + f_D, the lower's (real: image's) Doppler at ν − f_D (real) or −ν + f_D
        // (complex). Half their difference (sum) is f_D, which also shifts both beats.
        let motion_hz = match (lower, &lower_cell) {
            (Some((li, jj, _)), Some(lc)) if p.max_radial_speed_mps > 0.0 => {
                let nu_l = self.refine_doppler(ws, li, jj, lc);
                let twice = match c.sampling {
                    Sampling::Real => c.wrap_doppler_hz(doppler_hz - nu_l),
                    Sampling::Complex => c.wrap_doppler_hz(doppler_hz + nu_l),
                };
                Some((twice / 2.0, nu_l))
            }
            _ => None,
        };
        // Apart by more than a quarter of the slow-time DFT's main lobe, the two are taken each
        // at its own Doppler (the lower one's DFT at the upper's would lose it to the sinc).
        let lobe = 1.0 / (c.chirps_per_frame as f64 * c.chirp_interval_s);
        let split =
            motion_hz.and_then(|(f_d, nu_l)| (2.0 * f_d.abs() > 0.25 * lobe).then_some(nu_l));
        Ok(Search {
            snr_db,
            best_p,
            upper_cell,
            lower_cell,
            doppler_hz,
            motion_hz,
            split,
            notes,
        })
    }

    /// Under real sampling the harmonics f_m′ ± f_b lie 2 f_b apart: with the upper found at
    /// f_m + x and the oscillator up to a drift D off, as little as 2(x − D). Closer than the
    /// range window's main-lobe half-width the lower shows no maximum of its own, and the
    /// upper's cell holds both (their spatial phases conjugate): no fallback holds there.
    fn lower_may_hide_in_the_upper(&self, tag: &TagConfig, upper: &Cell) -> bool {
        let c = &self.config;
        let lobe_hz = c.processing.range_window.main_lobe_bins() * c.sample_rate_hz
            / c.samples_per_chirp as f64;
        c.sampling == Sampling::Real
            && 2.0 * (upper.beat_hz - tag.modulation_hz - c.tag_drift_hz(tag)) < lobe_hz
    }

    /// The Dopplers at which tag `t`'s refinement needs the slow-time DFT: its upper harmonic's,
    /// and the lower one's where it has a band of its own (complex sampling's mirror, or a
    /// moving tag's split).
    fn slow_dopplers(&self, s: &Search) -> (f64, Option<f64>) {
        let lower = match (self.config.sampling, &s.lower_cell) {
            (Sampling::Complex, Some(_)) => Some(s.split.unwrap_or(-s.doppler_hz)),
            (Sampling::Real, Some(_)) => s.split,
            (_, None) => None,
        };
        (s.doppler_hz, lower)
    }

    /// The slow-time DFTs every search in `found` needs, into each tag's rows of the workspace,
    /// in one pass over the cube: each four chirps are read once for all of them.
    fn slow_times(&self, cube: &Cube, ws: &mut TagWorkspace, found: &[(usize, &Search)]) {
        let c = &self.config;
        let mut wanted = vec![(None, None); self.regions.len()];
        for &(t, s) in found {
            let (upper, lower) = self.slow_dopplers(s);
            wanted[t] = (Some(upper), lower);
        }
        let mut targets: Vec<(f64, &mut SlowTime)> = Vec::new();
        for (slow, (upper, _)) in ws.slow.iter_mut().zip(&wanted) {
            if let Some(nu) = upper {
                targets.push((*nu, slow));
            }
        }
        for (slow, (_, lower)) in ws.slow_lower.iter_mut().zip(&wanted) {
            if let Some(nu) = lower {
                targets.push((*nu, slow));
            }
        }
        SlowTime::compute_many(
            cube,
            &self.slow_window,
            &mut targets,
            c.chirp_interval_s,
            c.processing.angle_snapshot_groups,
        );
    }

    /// Tag `t`'s refinement from its search, the slow-time rows [`slow_times`](Self::slow_times)
    /// left in `ws`: MUSIC in range and angle, and the detection.
    fn finish(
        &self,
        ws: &mut TagWorkspace,
        t: usize,
        found: Search,
    ) -> Result<Detection, NotFound> {
        let c = &self.config;
        let p = &c.processing;
        let f_m = c.tags[t].modulation_hz;
        let (upper_doppler, lower_doppler) = self.slow_dopplers(&found);
        let own_lower = lower_doppler.is_some();
        let dopplers = Dopplers {
            upper_hz: upper_doppler,
            lower_hz: lower_doppler,
            motion_hz: found.motion_hz.map_or(0.0, |m| m.0),
        };
        let Search {
            snr_db,
            best_p,
            upper_cell,
            lower_cell,
            doppler_hz,
            motion_hz,
            split,
            mut notes,
        } = found;
        let refined = self.refine(
            ws,
            t,
            f_m,
            (split.is_some(), own_lower),
            dopplers,
            (&upper_cell, lower_cell.as_ref()),
        )?;
        let f_d = motion_hz.map_or(0.0, |m| m.0);
        let range_m = (match (c.sampling, refined.lower_hz) {
            (Sampling::Real, Some(lo)) => (refined.upper_hz - lo) / 2.0 - f_d,
            (Sampling::Complex, Some(lo)) => (refined.upper_hz + lo) / 2.0 - f_d,
            (_, None) => refined.upper_hz - f_m,
        }) * c.metres_per_hz()
            - c.range_bias_m;
        let modulation_hz = match (c.sampling, refined.lower_hz) {
            (Sampling::Real, Some(lo)) => (refined.upper_hz + lo) / 2.0,
            (Sampling::Complex, Some(lo)) => (refined.upper_hz - lo) / 2.0,
            (_, None) => f_m,
        };
        if snr_db < p.detection_threshold_db + 6.0 {
            notes.push(format!(
                "SNR {snr_db:.1} dB is within 6 dB of the threshold"
            ));
        }
        let peak_to_clutter_db = 10.0 * (best_p as f64 / ws.clutter_power.max(1e-30)).log10();
        let az = refined.azimuth_rad;
        Ok(Detection {
            range_m,
            azimuth_rad: az,
            x_m: range_m * az.cos(),
            y_m: range_m * az.sin(),
            doppler_hz,
            radial_speed_mps: motion_hz.map(|(f_d, _)| f_d * c.wavelength_m() / 2.0),
            modulation_hz,
            upper_hz: refined.upper_hz,
            lower_hz: refined.lower_hz,
            snr_db,
            peak_to_clutter_db,
            upper_cell,
            lower_cell,
            quality: Quality {
                verdict: if notes.is_empty() {
                    Verdict::Good
                } else {
                    Verdict::Degraded
                },
                notes,
            },
            array_response: refined.array_response,
        })
    }

    /// A moving tag's upper harmonic found from its lower one, when the upper's region holds
    /// nothing above threshold: the strongest coarse cell of the lower harmonic's bins (the
    /// tag's own bins outside the upper's) in the lane, mirrored under complex sampling,
    /// refined over the fine bins beside it; above threshold over `median` (the upper region's,
    /// the same noise), the upper is searched from it as from a found lower: `Some(Ok(upper))`,
    /// or `Some(Err(lower))` when none lies within the allowed split. The lower bins' coarse
    /// rows are computed here, so only walked searches that found nothing pay for them.
    fn upper_from_lower(
        &self,
        ws: &mut TagWorkspace,
        t: usize,
        median: f32,
    ) -> Option<Result<(usize, usize, f32), Cell>> {
        let c = &self.config;
        let p = &c.processing;
        let region = &self.regions[t];
        let nc = self.coarse_fft.len();
        let nd = self.fine_twiddles.len();
        let q = self.q;
        let mirrored = |j: usize, n: usize| match c.sampling {
            Sampling::Real => j,
            Sampling::Complex => (n - j) % n,
        };
        let mut row = vec![0.0f32; nc];
        let mut best: Option<(usize, usize, f32)> = None;
        for &li in region.own.iter().filter(|bi| !region.upper.contains(bi)) {
            row.fill(0.0);
            self.add_coarse_row(&ws.spec, &mut ws.dop_buf, &mut ws.dop_scratch, li, &mut row);
            for &jc in &region.coarse_doppler {
                let jl = mirrored(jc, nc);
                if best.is_none_or(|(_, _, bv)| row[jl] > bv) {
                    best = Some((li, jl * q, row[jl]));
                }
            }
        }
        let best = best?;
        let (li, jl, lv) = self.refine_fine(
            ws,
            best.0,
            best.1,
            |j| region.doppler[mirrored(j, nd)],
            best,
        );
        if 10.0 * ((lv / median.max(1e-30)) as f64).log10() < p.detection_threshold_db {
            return None;
        }
        let lower_cell = self.cell(li, jl, lv);
        let (upper, _) = self.lower_harmonic(
            ws,
            &c.tags[t],
            (li, jl),
            (lv, median),
            &lower_cell,
            Mirror::Upper,
        );
        Some(upper.ok_or(lower_cell))
    }

    /// The median power of the search region's coarse map (the SNR's reference) and its
    /// strongest cell.
    fn region_median(&self, ws: &mut TagWorkspace, t: usize) -> (f32, f32) {
        let nc = self.coarse_fft.len();
        let region = &self.regions[t];
        let mut best_coarse = f32::MIN;
        ws.median_buf.clear();
        for ui in 0..region.upper.len() {
            for &jc in &region.coarse_doppler {
                let v = ws.coarse[(region.coarse_row + ui) * nc + jc];
                ws.median_buf.push(v);
                best_coarse = best_coarse.max(v);
            }
        }
        let mid = ws.median_buf.len() / 2;
        let median = *ws
            .median_buf
            .select_nth_unstable_by(mid, |a, b| a.total_cmp(b))
            .1;
        (median, best_coarse)
    }

    /// A maximum on the region's boundary whose outside neighbour is stronger lies outside it.
    fn check_edges(
        &self,
        ws: &TagWorkspace,
        t: usize,
        (bi, j): (usize, usize),
        best_p: f32,
        upper_cell: &Cell,
    ) -> Result<(), NotFound> {
        let nd = self.config.processing.doppler_fft_size;
        let region = &self.regions[t];
        let power = |bi: usize, j: usize| self.fine_power(ws, bi, j);
        let far_edge = *region.upper.last().expect("non-empty region");
        let beyond = self.neighbour(bi, 1);
        if bi == far_edge && beyond.is_some_and(|n| power(n, j) > best_p) {
            return Err(NotFound::PeakOnRegionEdge {
                edge: "far-range".into(),
                beat_hz: upper_cell.beat_hz,
                doppler_hz: upper_cell.doppler_hz,
            });
        }
        let inward = if upper_cell.doppler_hz > 0.0 {
            (j + nd - 1) % nd
        } else {
            (j + 1) % nd
        };
        let outward = if upper_cell.doppler_hz > 0.0 {
            (j + 1) % nd
        } else {
            (j + nd - 1) % nd
        };
        for (n, edge) in [(inward, MINIMUM_DOPPLER_EDGE), (outward, "Doppler-lane")] {
            if !region.doppler[n] && power(bi, n) > best_p {
                return Err(NotFound::PeakOnRegionEdge {
                    edge: edge.into(),
                    beat_hz: upper_cell.beat_hz,
                    doppler_hz: upper_cell.doppler_hz,
                });
            }
        }
        Ok(())
    }

    /// The peak's Doppler refined by a parabola through it and its neighbours (log power).
    fn refine_doppler(&self, ws: &TagWorkspace, bi: usize, j: usize, upper_cell: &Cell) -> f64 {
        let nd = self.config.processing.doppler_fft_size;
        let lp = |jj: usize| (self.fine_power(ws, bi, jj) as f64).max(1e-30).ln();
        let (a, b0, cc) = (lp((j + nd - 1) % nd), lp(j), lp((j + 1) % nd));
        let denom = a - 2.0 * b0 + cc;
        let delta = if denom < 0.0 {
            (0.5 * (a - cc) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        upper_cell.doppler_hz + delta / (nd as f64 * self.config.chirp_interval_s)
    }

    /// The lower harmonic's cell near 2 f_m − f_upper (real) or f_upper − 2 f_m (complex),
    /// within the oscillator's drift: a local maximum above threshold and within the allowed
    /// drop of the upper one, or `None`; with the frequency where it was expected.
    /// With [`Mirror::Upper`], the other way round: the upper harmonic's cell from the lower's
    /// (`upper_cell` is then the lower's).
    fn lower_harmonic(
        &self,
        ws: &TagWorkspace,
        tag: &TagConfig,
        (bi, j): (usize, usize),
        (best_p, median): (f32, f32),
        upper_cell: &Cell,
        mirror: Mirror,
    ) -> (Option<(usize, usize, f32)>, f64) {
        let c = &self.config;
        let p = &c.processing;
        let nd = p.doppler_fft_size;
        let nfft = self.range_fft.nfft();
        let df = c.sample_rate_hz / nfft as f64;
        let power = |bi: usize, j: usize| self.fine_power(ws, bi, j);
        let f_m = tag.modulation_hz;
        let drift = c.tag_drift_hz(tag);
        let sign = match mirror {
            Mirror::Lower => -1.0,
            Mirror::Upper => 1.0,
        };
        let (expected_lower, lower_doppler_bin) = match c.sampling {
            Sampling::Real => (2.0 * f_m - upper_cell.beat_hz, j),
            Sampling::Complex => (upper_cell.beat_hz + sign * 2.0 * f_m, (nd - j) % nd),
        };
        let tol_bins = 2 + (2.0 * drift / df).ceil() as i64;
        let centre_bin = (expected_lower / df).round() as i64;
        // Motion moves the lower harmonic 2 f_D off the upper's mirror in Doppler: every fine bin
        // within that reach, or, when it is wide, every q-th first and then the fine bins beside
        // the best.
        let reach =
            1 + (2.0 * c.max_motion_doppler_hz() * nd as f64 * c.chirp_interval_s).ceil() as usize;
        let reach = reach.min(nd / 2);
        let stride = if reach > 2 * self.q { self.q } else { 1 };
        let offsets = |reach: usize, stride: usize| {
            (0..=reach / stride).flat_map(move |i| {
                let d = i * stride;
                [d, nd - d % nd]
                    .into_iter()
                    .take(if d == 0 { 1 } else { 2 })
            })
        };
        let mut lower: Option<(usize, usize, f32)> = None;
        let bins: Vec<usize> = (centre_bin - tol_bins..=centre_bin + tol_bins)
            .map(|kb| self.index_of[kb.rem_euclid(nfft as i64) as usize])
            .filter(|&li| li != usize::MAX && li != bi)
            .collect();
        for &li in &bins {
            for dj in offsets(reach, stride) {
                let jj = (lower_doppler_bin + dj) % nd;
                let v = power(li, jj);
                if lower.is_none_or(|(_, _, bv)| v > bv) {
                    lower = Some((li, jj, v));
                }
            }
        }
        if stride > 1
            && let Some((_, j0, _)) = lower
        {
            for &li in &bins {
                for dj in offsets(stride, 1) {
                    let jj = (j0 + dj) % nd;
                    let v = power(li, jj);
                    if lower.is_none_or(|(_, _, bv)| v > bv) {
                        lower = Some((li, jj, v));
                    }
                }
            }
        }
        let lower = lower.filter(|&(li, jj, v)| {
            let local_max = [-1, 1]
                .into_iter()
                .filter_map(|d| self.neighbour(li, d))
                .all(|n| power(n, jj) <= v);
            let strong =
                10.0 * ((best_p / v.max(1e-30)) as f64).log10() <= p.lower_harmonic_max_drop_db;
            let above = 10.0 * ((v / median.max(1e-30)) as f64).log10() >= p.detection_threshold_db;
            local_max && strong && above
        });
        (lower, expected_lower)
    }

    /// `split`: whether a moving tag put the lower harmonic too far from the upper's mirror to
    /// share its slow-time DFT; `own_lower`: whether the lower harmonic has slow-time rows of
    /// its own (split, or complex sampling's mirror band).
    fn refine(
        &self,
        ws: &mut TagWorkspace,
        t: usize,
        f_m: f64,
        (split, own_lower): (bool, bool),
        dopplers: Dopplers,
        (upper, lower): (&Cell, Option<&Cell>),
    ) -> Result<Refined, NotFound> {
        let bands = self.decimate_harmonics(ws, t, f_m, (upper, lower), own_lower);
        let music =
            |images: &Images| self.range_music(ws, &bands.dec, f_m, (upper, lower), split, images);
        let first = music(&Images::default())?;
        let images = self.own_images(&bands, f_m, first, dopplers);
        let (upper_hz, lower_hz) = if images.is_empty() {
            first
        } else {
            music(&images)?
        };
        let snapshots = self.angle_snapshots(ws, t, &bands, f_m, (upper_hz, lower_hz), split)?;
        let dec = &bands.dec;
        let c = &self.config;
        let p = &c.processing;
        // The amplitudes are the tone's phase at the middle of the decimated samples, where the
        // sweep has reached f_c + S·t̄ (see RadarConfig::steering_spacing_wavelengths).
        let t_mid = dec.output_centre(ws.dec[0].len()) / c.sample_rate_hz;
        let spacing = c.spacing_at_wavelengths(t_mid);
        let azimuth_rad = angle_music(
            &snapshots,
            spacing,
            p.music_angle_grid_rad,
            p.off_grid_refinement,
        )
        .ok_or_else(|| music_failed("angle MUSIC"))?;
        Ok(Refined {
            upper_hz,
            lower_hz,
            azimuth_rad,
            array_response: ArrayResponse::from_snapshots(&snapshots, spacing).map(Box::new),
        })
    }

    /// Half-width of the refinement's search window around a harmonic's cell: 1.5 coarse range
    /// bins (Hz).
    fn search_half_hz(&self) -> f64 {
        1.5 * self.config.sample_rate_hz / self.range_fft.nfft() as f64
    }

    /// The decimator around f_m (and −f_m) whose pass band holds both harmonics' search
    /// windows (±1.5 bins around each cell) with a bin to spare: fewer decimated samples, same
    /// tones. Returns it with the pass band's half-width (Hz).
    fn band_decimator(&self, f_m: f64, (upper, lower): (&Cell, Option<&Cell>)) -> (Decimator, f64) {
        let c = &self.config;
        let fs = c.sample_rate_hz;
        let df = fs / self.range_fft.nfft() as f64;
        let half = self.search_half_hz();
        let reach = |cell: &Cell, centre: f64| (cell.beat_hz - centre).abs() + half + df;
        let need = match (c.sampling, lower) {
            (Sampling::Real, Some(lo)) => reach(upper, f_m).max(reach(lo, f_m)),
            (Sampling::Complex, Some(lo)) => reach(upper, f_m).max(reach(lo, -f_m)),
            (_, None) => reach(upper, f_m),
        };
        let n = c.samples_per_chirp;
        let max_taps = (n as f64 * MAX_FILTER_FRACTION).round() as usize;
        (Decimator::design_within(fs, need, 80.0, n, max_taps), need)
    }

    /// Tag `t`'s slow-time rows (`ws.slow[t]`; with `own_lower`, `ws.slow_lower[t]`: complex
    /// sampling's lower harmonic, or a moving tag's at its own Doppler) summed over the groups,
    /// mixed down and decimated around each harmonic into `ws.dec` (`ws.dec_lower`).
    fn decimate_harmonics(
        &self,
        ws: &mut TagWorkspace,
        t: usize,
        f_m: f64,
        (upper, lower): (&Cell, Option<&Cell>),
        own_lower: bool,
    ) -> Bands {
        let c = &self.config;
        let n = c.samples_per_chirp;
        let (dec, need) = self.band_decimator(f_m, (upper, lower));
        let upper_taps = dec.mixed(f_m, n);
        ws.slow[t].sum_groups_into(&mut ws.slow_sum);
        decimate_all(&dec, &upper_taps, &ws.slow_sum, &mut ws.dec);
        let lower_taps = own_lower.then(|| {
            ws.slow_lower[t].sum_groups_into(&mut ws.slow_sum);
            let taps = match c.sampling {
                Sampling::Real => upper_taps.clone(),
                Sampling::Complex => dec.mixed(-f_m, n),
            };
            decimate_all(&dec, &taps, &ws.slow_sum, &mut ws.dec_lower);
            taps
        });
        Bands {
            dec,
            pass_hz: need,
            upper_taps,
            lower_taps,
        }
    }

    /// Both harmonics sampled in one band: real sampling puts the lower one at −f_m's mirror,
    /// in the upper's slow-time DFT unless motion split them (`split`).
    fn two_in_one_band(&self, lower: bool, split: bool) -> bool {
        self.config.sampling == Sampling::Real && lower && !split
    }

    /// Where the tag's own odd harmonics 3 … [`GHOST_HARMONICS`], folded by sampling, fall in
    /// each band's decimated data near that band's Doppler: tones beside the first harmonics
    /// that would pull the range MUSIC's estimates, so it projects them out. Near f_s/4,
    /// harmonic ±7 lands 8(f_m′ − f_s/4) ± f_b from f_m, and wherever 8ν is near a multiple of
    /// the chirp rate it shares the first harmonic's Doppler too (0.34 mm off at 0.7 m,
    /// +2000 ppm, real sampling, unprojected). Placed from the first pass's frequencies
    /// (`first`); one within a search window of a first harmonic is left in (inseparable).
    fn own_images(
        &self,
        bands: &Bands,
        f_m: f64,
        (upper_hz, lower_hz): (f64, Option<f64>),
        dopplers: Dopplers,
    ) -> Images {
        let c = &self.config;
        let (beat, f_mod) = match (c.sampling, lower_hz) {
            (Sampling::Real, Some(lo)) => ((upper_hz - lo) / 2.0, (upper_hz + lo) / 2.0),
            (Sampling::Complex, Some(lo)) => ((upper_hz + lo) / 2.0, (upper_hz - lo) / 2.0),
            (_, None) => (upper_hz - f_m, f_m),
        };
        // Everything within the stop band's edge is in the decimated data, aliased or not.
        let reach_hz = bands.dec.output_rate_hz() - bands.pass_hz;
        let half = self.search_half_hz();
        let frame_bin = 1.0 / (c.chirps_per_frame as f64 * c.chirp_interval_s);
        // The slow-time window's main lobe and its first sidelobe.
        let lobe_hz = (c.processing.refine_window.main_lobe_bins() + 1.0) * frame_bin;
        let nu_mod = dopplers.upper_hz - dopplers.motion_hz;
        let firsts: Vec<f64> = [Some(upper_hz), lower_hz].into_iter().flatten().collect();
        let find = |centre: f64, band_doppler: f64| -> Vec<f64> {
            self.folded_harmonics(beat, f_mod, nu_mod, dopplers.motion_hz)
                .filter(|&(_, f, nu)| {
                    (f - centre).abs() < reach_hz
                        && c.doppler_gap_hz(nu, band_doppler) <= lobe_hz
                        && firsts.iter().all(|&h| (f - h).abs() > half)
                })
                .map(|(_, f, _)| f)
                .collect()
        };
        Images {
            upper: find(f_m, dopplers.upper_hz),
            lower: match (c.sampling, dopplers.lower_hz) {
                (Sampling::Complex, Some(d)) => find(-f_m, d),
                (Sampling::Real, Some(d)) => find(f_m, d),
                (_, None) => Vec::new(),
            },
        }
    }

    /// 1D MUSIC along range: each harmonic's frequency within ±1.5 coarse bins of its cell
    /// (split at their midpoint when both share a band).
    fn range_music(
        &self,
        ws: &TagWorkspace,
        dec: &Decimator,
        f_m: f64,
        (upper, lower): (&Cell, Option<&Cell>),
        split: bool,
        images: &Images,
    ) -> Result<(f64, Option<f64>), NotFound> {
        let c = &self.config;
        let p = &c.processing;
        let half = self.search_half_hz();
        let grid_hz = p.music_range_grid_m / c.metres_per_hz();
        let step = dec.omega(f_m + grid_hz, f_m);
        let refine = p.off_grid_refinement;
        let subspace = |summed: &[Vec<Complex64>],
                        dim: usize,
                        images: &[f64],
                        centre: f64|
         -> Result<NoiseSubspace, NotFound> {
            let k = summed.first().map_or(0, |s| s.len());
            let l = p
                .subarray_len
                .unwrap_or(((k as f64) * SUBARRAY_FRACTION).round() as usize)
                .clamp(dim + 2, k.max(dim + 2));
            if l > k {
                return Err(music_failed(
                    "decimated sequence shorter than the MUSIC subarray",
                ));
            }
            let refs: Vec<&[Complex64]> = summed.iter().map(|s| s.as_slice()).collect();
            let r = music::smoothed_covariance(&refs, l);
            let omegas: Vec<f64> = images.iter().map(|&f| dec.omega(f, centre)).collect();
            let ns = if omegas.is_empty() {
                NoiseSubspace::new(r, dim)
            } else {
                // Too many to project out of this subarray: the first harmonics alone.
                NoiseSubspace::with_interferers(r.clone(), dim, &omegas)
                    .or_else(|| NoiseSubspace::new(r, dim))
            };
            ns.ok_or_else(|| music_failed("covariance eigen-decomposition"))
        };
        let peak = |ns: &NoiseSubspace, from_hz: f64, to_hz: f64, centre: f64, what: &str| {
            ns.peak(
                dec.omega(from_hz, centre),
                dec.omega(to_hz, centre),
                step,
                refine,
            )
            .map(|(w, _)| dec.frequency(w, centre))
            .ok_or_else(|| music_failed(what))
        };
        if c.sampling == Sampling::Real
            && let Some(lo_cell) = lower
        {
            // Both harmonics in one band of mixing centre f_m: in one slow-time DFT, or, split
            // by motion, each stronger in its own Doppler's.
            let midpoint = (upper.beat_hz + lo_cell.beat_hz) / 2.0;
            let ns = subspace(&ws.dec, 2, &images.upper, f_m)?;
            let upper_hz = peak(
                &ns,
                (upper.beat_hz - half).max(midpoint),
                upper.beat_hz + half,
                f_m,
                "upper window",
            )?;
            let ns_lower = if split {
                subspace(&ws.dec_lower, 2, &images.lower, f_m)?
            } else {
                ns
            };
            let lower_hz = peak(
                &ns_lower,
                lo_cell.beat_hz - half,
                (lo_cell.beat_hz + half).min(midpoint),
                f_m,
                "lower window",
            )?;
            return Ok((upper_hz, Some(lower_hz)));
        }
        let ns = subspace(&ws.dec, 1, &images.upper, f_m)?;
        let upper_hz = peak(
            &ns,
            upper.beat_hz - half,
            upper.beat_hz + half,
            f_m,
            "upper window",
        )?;
        let lower_hz = match lower {
            Some(lo_cell) => Some(peak(
                &subspace(&ws.dec_lower, 1, &images.lower, -f_m)?,
                lo_cell.beat_hz - half,
                lo_cell.beat_hz + half,
                -f_m,
                "lower window",
            )?),
            None => None,
        };
        Ok((upper_hz, lower_hz))
    }

    /// Angle snapshots: each chirp group's amplitude of the upper harmonic and, where found,
    /// the lower one (conjugated for real sampling: it carries the conjugate steering), each
    /// antenna's calibration divided out. The least-squares fit of the decimated samples is
    /// folded into weights on the group's slow-time row (see [`Decimator::fold`]).
    fn angle_snapshots(
        &self,
        ws: &TagWorkspace,
        t: usize,
        bands: &Bands,
        f_m: f64,
        (upper_hz, lower_hz): (f64, Option<f64>),
        split: bool,
    ) -> Result<Vec<Vec<Complex64>>, NotFound> {
        let c = &self.config;
        let two_in_one_band = self.two_in_one_band(lower_hz.is_some(), split);
        // Real sampling split by motion: both tones fitted in each band, the upper taken from
        // its own Doppler's and the lower from its.
        let real_split = c.sampling == Sampling::Real && split && lower_hz.is_some();
        let fail = || music_failed("amplitudes");
        let dec = &bands.dec;
        let wu = dec.omega(upper_hz, f_m);
        let k = ws.dec[0].len();
        let fit_upper = if two_in_one_band || real_split {
            let wl = dec.omega(lower_hz.expect("checked"), f_m);
            ToneFit::new(&[wu, wl], k)
        } else {
            ToneFit::new(&[wu], k)
        }
        .ok_or_else(fail)?;
        let upper = dec.fold(&bands.upper_taps, fit_upper.row(0));
        // The lower harmonic's weights and the rows they read: the upper band's second tone
        // (in its own Doppler's rows when split), or complex sampling's own band.
        let lower = match (lower_hz, &bands.lower_taps) {
            (Some(_), _) if two_in_one_band => Some((
                dec.fold(&bands.upper_taps, fit_upper.row(1)),
                &ws.slow[t],
                true,
            )),
            (Some(_), Some(taps)) if real_split => {
                Some((dec.fold(taps, fit_upper.row(1)), &ws.slow_lower[t], true))
            }
            (Some(lhz), Some(taps)) => {
                let fit = ToneFit::new(&[dec.omega(lhz, -f_m)], ws.dec_lower[0].len())
                    .ok_or_else(fail)?;
                Some((dec.fold(taps, fit.row(0)), &ws.slow_lower[t], false))
            }
            _ => None,
        };
        let finite = |z: Complex64| (z.re.is_finite() && z.im.is_finite()).then_some(z);
        let mut snapshots: Vec<Vec<Complex64>> = Vec::new();
        for g in 0..c.processing.angle_snapshot_groups {
            let mut up = Vec::with_capacity(c.rx_antennas);
            let mut lo = Vec::with_capacity(c.rx_antennas);
            for m in 0..c.rx_antennas {
                let cal = self.calibration[m];
                up.push(finite(upper.apply(ws.slow[t].row(g, m))).ok_or_else(fail)? / cal);
                if let Some((weights, rows, conjugate)) = &lower {
                    let b = finite(weights.apply(rows.row(g, m))).ok_or_else(fail)?;
                    lo.push(if *conjugate { b.conj() } else { b } / cal);
                }
            }
            snapshots.push(up);
            if !lo.is_empty() {
                snapshots.push(lo);
            }
        }
        Ok(snapshots)
    }
}

fn music_failed(detail: &str) -> NotFound {
    NotFound::MusicFailed {
        detail: detail.to_string(),
    }
}

/// What a tag's search in the map found, for its refinement.
struct Search {
    snr_db: f64,
    best_p: f32,
    upper_cell: Cell,
    lower_cell: Option<Cell>,
    doppler_hz: f64,
    /// (f_D, the lower harmonic's Doppler) of a moving tag.
    motion_hz: Option<(f64, f64)>,
    /// The lower harmonic's own Doppler, when motion split the two.
    split: Option<f64>,
    notes: Vec<String>,
}

/// The tag's own folded harmonics in each band (Hz), for the range MUSIC to project out.
#[derive(Debug, Default)]
struct Images {
    upper: Vec<f64>,
    lower: Vec<f64>,
}

impl Images {
    fn is_empty(&self) -> bool {
        self.upper.is_empty() && self.lower.is_empty()
    }
}

/// The Dopplers a detection's bands were taken at (Hz): the upper harmonic's, the lower one's
/// where it has a band of its own, and the motion's share f_D of them.
#[derive(Debug, Clone, Copy)]
struct Dopplers {
    upper_hz: f64,
    lower_hz: Option<f64>,
    motion_hz: f64,
}

/// The decimator of one detection's harmonics and the mixed taps of each band.
struct Bands {
    dec: Decimator,
    /// Half-width of the pass band the decimator was designed for (Hz).
    pass_hz: f64,
    upper_taps: MixedTaps,
    lower_taps: Option<MixedTaps>,
}

struct Refined {
    upper_hz: f64,
    lower_hz: Option<f64>,
    azimuth_rad: f64,
    array_response: Option<Box<ArrayResponse>>,
}

/// Decimates every antenna's row of a one-group `input`.
fn decimate_all(
    dec: &Decimator,
    taps: &MixedTaps,
    input: &SlowTime,
    out: &mut Vec<Vec<Complex64>>,
) {
    out.resize_with(input.antennas, Vec::new);
    for (m, o) in out.iter_mut().enumerate() {
        dec.run_mixed(taps, input.row(0, m), input.samples, o);
    }
}

/// Azimuth by MUSIC across the array (one source), grid uniform in angle over ±90°.
pub fn angle_music(
    snapshots: &[Vec<Complex64>],
    spacing: f64,
    grid_rad: f64,
    refine: bool,
) -> Option<f64> {
    angle_music_within(snapshots, spacing, grid_rad, refine, -PI / 2.0, PI / 2.0)
}

/// As [`angle_music`], searching only azimuths in [lo, hi].
pub fn angle_music_within(
    snapshots: &[Vec<Complex64>],
    spacing: f64,
    grid_rad: f64,
    refine: bool,
    lo: f64,
    hi: f64,
) -> Option<f64> {
    let m = snapshots.first()?.len();
    let mut r = nalgebra::DMatrix::<Complex64>::zeros(m, m);
    for s in snapshots {
        for i in 0..m {
            for j in 0..m {
                r[(i, j)] += s[i] * s[j].conj();
            }
        }
    }
    music::forward_backward(&mut r);
    let ns = NoiseSubspace::new(r, 1)?;
    let omega = |t: f64| 2.0 * PI * spacing * t.sin();
    // The one-source null spectrum is 1 − |uᴴa(θ)|²/m: its main lobe spans ±1/(m·d) in sin θ
    // and its sidelobes stay near 1, so a grid at an eighth of that (in θ, never coarser in
    // sin θ) has points deep in the main lobe; the asked-for grid is then searched around the
    // best of them only.
    let coarse = (1.0 / (m as f64 * spacing.abs().max(1e-9)) / 8.0).max(grid_rad);
    let (rough, _) = ns.peak_mapped(lo, hi, coarse, false, omega)?;
    let (theta, _) = ns.peak_mapped(
        (rough - coarse).max(lo),
        (rough + coarse).min(hi),
        grid_rad,
        refine,
        omega,
    )?;
    Some(theta)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Under real sampling a missing lower harmonic is refused when the pair may be closer than
    /// the range window's main-lobe half-width: 2(f_upper − f_m − D) < 2·f_s/N for Hann (4032 Hz
    /// for 992 samples at 2 MHz), D the allowed drift. Complex sampling puts the lower harmonic
    /// in a band of its own: never.
    #[test]
    fn a_missing_lower_harmonic_may_hide_in_the_upper_only_within_the_main_lobe() {
        let mut config = RadarConfig::paper();
        for sampling in [Sampling::Real, Sampling::Complex] {
            config.sampling = sampling;
            let det = TagDetector::new(&config).unwrap();
            let tag = config.tag().clone();
            let lobe = 2.0 * config.sample_rate_hz / config.samples_per_chirp as f64;
            assert!((lobe - 4032.3).abs() < 0.1, "{lobe}");
            let drift = config.tag_drift_hz(&tag);
            for (y, hides) in [(0.0, true), (0.49 * lobe, true), (0.51 * lobe, false)] {
                let cell = Cell {
                    range_bin: 0,
                    doppler_bin: 0,
                    beat_hz: tag.modulation_hz + drift + y,
                    doppler_hz: 200.0,
                    power_db: 0.0,
                };
                let want = hides && sampling == Sampling::Real;
                assert_eq!(
                    det.lower_may_hide_in_the_upper(&tag, &cell),
                    want,
                    "{sampling:?}, {y} Hz"
                );
            }
        }
    }

    /// A tag 2000 ppm fast (f_m′ = 501 200.4 Hz) on the paper's radar (f_s 2 MHz, chirp rate
    /// 1/520 µs = 1923.08 Hz: ν = f_m′ − 261/T_c = −722.68 Hz), beating at f_b = 2.5 kHz with a
    /// Doppler f_D from motion. Sampling moves harmonic k to g = f_b + k·f_m′ − M·f_s (M the
    /// nearest whole number) at Doppler kν + f_D; real sampling mirrors a negative g to −g,
    /// conjugated, so its Doppler flips. 8ν = −5781.4 Hz is 12.21 Hz short of −3/T_c, so −7ν and
    /// 9ν wrap to ν ± 12.21 Hz, and −15ν to ν + 24.42 Hz: all within the Hann slow-time window's
    /// main lobe and first sidelobe (3 frame bins, 45.07 Hz); ±3, ±5, ±11, ±13 land ≥ 943 Hz off.
    /// −7, +9, −15 give g = f_b + {491 597.2, 510 803.6, 481 994} Hz; +7, −9, +15 give
    /// g = f_b − the same. The decimated band (250 kHz out) reaches 241.6 kHz from f_m (more
    /// than 200 kHz in every case), past every one of them, and not to complex sampling's other
    /// band, 1 MHz away.
    #[test]
    fn a_tag_s_own_folded_harmonics_are_placed_where_sampling_folds_them() {
        let f_mod: f64 = 500.2e3 * (1.0 + 2000e-6);
        let f_b = 2500.0;
        let nu = f_mod - 261.0 / 520e-6;
        assert!((nu + 722.68).abs() < 0.01, "{nu}");
        let images_at = [
            2.0 * 2e6 - 7.0 * f_mod,
            9.0 * f_mod - 2.0 * 2e6,
            4.0 * 2e6 - 15.0 * f_mod,
        ];
        for (g, want) in images_at.iter().zip([491_597.2, 510_803.6, 481_994.0]) {
            assert!((g - want).abs() < 1e-6, "{g}");
        }
        let above: Vec<f64> = images_at.iter().map(|g| f_b + g).collect();
        let below: Vec<f64> = images_at.iter().map(|g| f_b - g).collect();
        let mirrored: Vec<f64> = below.iter().map(|g| -g).collect();
        let cell = |beat_hz: f64, doppler_hz: f64| Cell {
            range_bin: 0,
            doppler_bin: 0,
            beat_hz,
            doppler_hz,
            power_db: 0.0,
        };
        let sorted = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v
        };
        let mut config = RadarConfig::paper();
        // (sampling, the configured f_m, f_b, f_D, the lower harmonic's frequency and Doppler,
        // the images each band holds: the upper's; the lower's, None where it shares the
        // upper's band).
        type Case = (
            Sampling,
            f64,
            f64,
            f64,
            Option<(f64, f64)>,
            Vec<f64>,
            Option<Vec<f64>>,
        );
        let both = [above.clone(), mirrored.clone()].concat();
        // At f_b = 3.55 kHz image −7 (495 147.2 Hz) lies 2503.2 Hz below the lower harmonic
        // (497 650.4 Hz) and −9's mirror (507 253.6 Hz) as far above the upper: within 1.5
        // range bins (2930 Hz; a bin is 1953 Hz) of a first harmonic, inseparable, so left in.
        let near = [514_353.6, 485_544.0, 488_047.2, 478_444.0].to_vec();
        let cases: [Case; 6] = [
            // Static, real: both first harmonics at Doppler ν in one band around f_m.
            (
                Sampling::Real,
                500.2e3,
                f_b,
                0.0,
                Some((f_mod - f_b, nu)),
                both.clone(),
                None,
            ),
            (
                Sampling::Real,
                500.2e3,
                3.55e3,
                0.0,
                Some((f_mod - 3.55e3, nu)),
                near,
                None,
            ),
            // No lower harmonic: placed from the configured f_m, here the tag's own.
            (Sampling::Real, f_mod, f_b, 0.0, None, both.clone(), None),
            // The configured f_m off the tag's: then the beat and f_m′ come from the pair.
            (
                Sampling::Real,
                500.3e3,
                f_b,
                0.0,
                Some((f_mod - f_b, nu)),
                both,
                None,
            ),
            // Moving, real: the upper band at ν + f_D holds the unmirrored images (Doppler
            // kν + f_D), the lower at ν − f_D the mirrored ones (−(kν + f_D)).
            (
                Sampling::Real,
                500.2e3,
                f_b,
                100.0,
                Some((f_mod - f_b, nu - 100.0)),
                above.clone(),
                Some(mirrored),
            ),
            // Static, complex: the lower harmonic at −f_m′ + f_b, Doppler −ν, in a band of its
            // own around −f_m, holding the negative images unmirrored (Doppler kν).
            (
                Sampling::Complex,
                500.2e3,
                f_b,
                0.0,
                Some((-f_mod + f_b, -nu)),
                above,
                Some(below),
            ),
        ];
        for (sampling, f_m, f_b, f_d, lower, want_upper, want_lower) in cases {
            config.sampling = sampling;
            config.tags[0].modulation_hz = f_m;
            let det = TagDetector::new(&config).unwrap();
            let upper_hz = f_mod + f_b;
            let upper = cell(upper_hz, nu + f_d);
            let lower_cell = lower.map(|(hz, d)| cell(hz, d));
            let (dec, pass_hz) = det.band_decimator(f_m, (&upper, lower_cell.as_ref()));
            let reach = dec.output_rate_hz() - pass_hz;
            assert!(reach > 200e3, "{reach}");
            let bands = Bands {
                upper_taps: dec.mixed(f_m, config.samples_per_chirp),
                lower_taps: None,
                dec,
                pass_hz,
            };
            let dopplers = Dopplers {
                upper_hz: nu + f_d,
                lower_hz: want_lower.as_ref().and(lower).map(|(_, d)| d),
                motion_hz: f_d,
            };
            let images = det.own_images(&bands, f_m, (upper_hz, lower.map(|l| l.0)), dopplers);
            let want_lower = want_lower.unwrap_or_default();
            let close = |a: &[f64], b: &[f64]| {
                let (a, b) = (sorted(a), sorted(b));
                a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6)
            };
            assert!(
                close(&images.upper, &want_upper) && close(&images.lower, &want_lower),
                "{sampling:?}, f_m {f_m}, f_b {f_b}, f_D {f_d} Hz: {images:?}, want {want_upper:?} / {want_lower:?}"
            );
        }
    }

    /// The worst loss between coarse bins is the window's scalloping loss: 3.92 dB
    /// rectangular, 1.42 dB Hann (Harris 1978, Table 1). A coarse FFT twice the chirps long
    /// puts the worst tone a quarter of a resolution cell from a bin: Hann's |sinc f / (1 − f²)|
    /// at f = ¼ is 0.35 dB down.
    #[test]
    fn the_scallop_gain_is_the_window_s_scalloping_loss() {
        use crate::radar::config::Window;
        let loss_db = |w: Window, n: usize, nc: usize| {
            -10.0 * f64::from(scallop_gain(&w.coefficients(n), nc)).log10()
        };
        for (w, harris) in [(Window::Rectangular, 3.92), (Window::Hann, 1.42)] {
            let loss = loss_db(w, 128, 128);
            assert!((loss - harris).abs() < 0.01, "{w:?}: {loss} dB");
        }
        let padded = loss_db(Window::Hann, 128, 256);
        assert!((padded - 0.35).abs() < 0.01, "{padded} dB");
    }

    /// The coarse FFT is the shortest divisor of the fine size that holds every chirp.
    #[test]
    fn the_coarse_doppler_size_divides_the_fine_size_and_holds_every_chirp() {
        assert_eq!(coarse_doppler_size(128, 1024), (128, 8));
        assert_eq!(coarse_doppler_size(100, 1024), (128, 8));
        assert_eq!(coarse_doppler_size(100, 1000), (100, 10));
        assert_eq!(coarse_doppler_size(129, 1024), (256, 4));
        assert_eq!(coarse_doppler_size(97, 97), (97, 1));
    }

    #[test]
    fn each_reason_is_the_one_it_is_sent_under() {
        for n in [
            NotFound::NothingAboveThreshold {
                peak_db: 1.0,
                threshold_db: 2.0,
            },
            NotFound::PeakOnRegionEdge {
                edge: "near".into(),
                beat_hz: 1.0,
                doppler_hz: 2.0,
            },
            NotFound::LowerHarmonicMissing { expected_hz: 1.0 },
            NotFound::UpperHarmonicMissing {
                beat_hz: 1.0,
                doppler_hz: 2.0,
                lower_db: 3.0,
                peak_db: 4.0,
            },
            NotFound::MusicFailed { detail: "x".into() },
            NotFound::HiddenByHarmonic {
                harmonic: 7,
                of_modulation_hz: 1.0,
                beat_hz: 2.0,
                peak_db: 3.0,
                threshold_db: 4.0,
            },
        ] {
            assert_eq!(serde_json::to_value(&n).unwrap()["reason"], n.reason());
        }
    }
}
