//! The corner-reflector baseline (Peršić et al.): the reflector is static, so it is sought on
//! the zero-Doppler range–angle map, among the clutter, inside a window centred on where a
//! coarse calibration predicts it. The strongest cell in the window wins, then range and angle
//! are refined by MUSIC as for the tag.

use super::config::RadarConfig;
use super::cube::{Cube, CubeError, Samples};
use super::music::{self, NoiseSubspace};
use super::spectrum::Decimator;
use super::tag::angle_music_within;
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Where the coarse calibration predicts the reflector, and how far to trust it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CornerWindow {
    pub range_m: f64,
    pub azimuth_rad: f64,
    /// Full width of the window in range (m), e.g. 0.1, 0.2 or 2.0.
    pub range_width_m: f64,
    /// Full width of the window in azimuth (rad), e.g. 5°, 10° or 60°.
    pub azimuth_width_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CornerDetection {
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// Power of the strongest cell of the window (dB, same reference as the map).
    pub power_db: f64,
    /// Local maxima in the window within 6 dB of the strongest: more than one means the
    /// window holds competing reflectors and the pick is a guess (Peršić's uniqueness test).
    pub competing_peaks: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum CornerNotFound {
    #[error("window is invalid: {detail}")]
    BadWindow { detail: String },
    #[error("window lies outside the radar's field of view or range")]
    OutsideCoverage,
    #[error(
        "no reflector inside the window: its strongest cell is on the window's edge, the slope of something outside"
    )]
    NoPeakInWindow,
    #[error("super-resolution failed: {detail}")]
    MusicFailed { detail: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum CornerOutcome {
    Found(CornerDetection),
    NotFound(CornerNotFound),
}

pub struct CornerDetector {
    config: RadarConfig,
    fast_window: Vec<f64>,
    calibration: Vec<Complex64>,
    /// Band of ±4 range resolutions around the peak, fixed by the config: designed once.
    decimator: Decimator,
}

impl CornerDetector {
    pub fn new(config: &RadarConfig) -> Result<Self, super::config::ConfigError> {
        config.validate()?;
        let calibration = config.rx_gains();
        Ok(CornerDetector {
            fast_window: config
                .processing
                .range_window
                .coefficients(config.samples_per_chirp),
            decimator: Decimator::design(
                config.sample_rate_hz,
                4.0 * config.sample_rate_hz / config.samples_per_chirp as f64,
                80.0,
                config.samples_per_chirp,
            ),
            config: config.clone(),
            calibration,
        })
    }

    pub fn detect(&self, cube: &Cube, window: &CornerWindow) -> Result<CornerOutcome, CubeError> {
        cube.check(&self.config)?;
        Ok(match self.run(cube, window) {
            Ok(d) => CornerOutcome::Found(d),
            Err(e) => CornerOutcome::NotFound(e),
        })
    }

    /// Zero-Doppler signal per chirp group and antenna: the mean over the group's chirps.
    fn zero_doppler(&self, cube: &Cube, groups: usize) -> Vec<Vec<Vec<Complex64>>> {
        let (na, nl, nn) = (cube.antennas, cube.chirps, cube.samples);
        let mut out = vec![vec![vec![Complex64::default(); nn]; na]; groups];
        for m in 0..na {
            for l in 0..nl {
                let g = l * groups / nl;
                let off = cube.offset(m, l);
                let acc = &mut out[g][m];
                match &cube.data {
                    Samples::Int16(v) => {
                        for (a, &x) in acc.iter_mut().zip(&v[off..off + nn]) {
                            a.re += f64::from(x);
                        }
                    }
                    Samples::Real(v) => {
                        for (a, &x) in acc.iter_mut().zip(&v[off..off + nn]) {
                            a.re += x as f64;
                        }
                    }
                    Samples::Complex(v) => {
                        for (a, x) in acc.iter_mut().zip(&v[off..off + nn]) {
                            *a += Complex64::new(x.re as f64, x.im as f64);
                        }
                    }
                }
            }
        }
        let scale = groups as f64 / nl as f64;
        out.iter_mut().flatten().flatten().for_each(|z| *z *= scale);
        out
    }

    /// Windowed DTFT of every antenna's sequence at one frequency, calibration divided out.
    fn dtft(&self, seqs: &[Vec<Complex64>], f_hz: f64) -> Vec<Complex64> {
        let w = -2.0 * PI * f_hz / self.config.sample_rate_hz;
        let rot = Complex64::from_polar(1.0, w);
        seqs.iter()
            .zip(&self.calibration)
            .map(|(s, cal)| {
                let mut z = Complex64::new(1.0, 0.0);
                let mut acc = Complex64::default();
                for (n, (x, win)) in s.iter().zip(&self.fast_window).enumerate() {
                    if n % 64 == 0 {
                        z = Complex64::from_polar(1.0, w * n as f64);
                    }
                    acc += x * z * *win;
                    z *= rot;
                }
                acc / cal
            })
            .collect()
    }

    fn run(&self, cube: &Cube, win: &CornerWindow) -> Result<CornerDetection, CornerNotFound> {
        let p = &self.config.processing;
        let bounds = Bounds::of(&self.config, win)?;
        let zd_groups = self.zero_doppler(cube, p.angle_snapshot_groups);
        let mut zd = zd_groups[0].clone();
        for g in &zd_groups[1..] {
            for (t, s) in zd.iter_mut().zip(g) {
                t.iter_mut().zip(s).for_each(|(a, b)| *a += b);
            }
        }
        let peak = self.beamformed_peak(&zd, &bounds)?;
        let fit = self.range_music(&zd, &peak, &bounds)?;
        let snapshots = self.tone_snapshots(&zd_groups, &fit)?;
        let lo = (peak.azimuth_rad - 2.0 * p.music_angle_grid_rad).max(bounds.a_lo);
        let hi = (peak.azimuth_rad + 2.0 * p.music_angle_grid_rad).min(bounds.a_hi);
        let azimuth_rad = angle_music_within(
            &snapshots,
            self.config.steering_spacing_wavelengths(),
            p.music_angle_grid_rad / 4.0,
            p.off_grid_refinement,
            lo,
            hi,
        )
        .ok_or_else(|| music_failed("angle MUSIC"))?;
        let range_m = fit.range_m;
        Ok(CornerDetection {
            range_m,
            azimuth_rad,
            x_m: range_m * azimuth_rad.cos(),
            y_m: range_m * azimuth_rad.sin(),
            power_db: 10.0 * peak.power.max(1e-300).log10(),
            competing_peaks: peak.competing_peaks,
        })
    }

    /// The strongest cell of the zero-Doppler map beamformed over the window's range–azimuth
    /// grid, refused on the window's edge (the reflector lies outside), with the count of
    /// local maxima within 6 dB of it.
    fn beamformed_peak(
        &self,
        zd: &[Vec<Complex64>],
        b: &Bounds,
    ) -> Result<CoarsePeak, CornerNotFound> {
        let c = &self.config;
        let p = &c.processing;
        let d = c.steering_spacing_wavelengths();
        let na = c.rx_antennas;
        let nr = ((b.r_hi - b.r_lo) / p.music_range_grid_m).floor() as usize + 1;
        let nth = ((b.a_hi - b.a_lo) / p.music_angle_grid_rad).floor() as usize + 1;
        if nr.saturating_mul(nth) > 4_000_000 {
            return Err(CornerNotFound::BadWindow {
                detail: format!("{nr} × {nth} cells: widen the grid steps or narrow the window"),
            });
        }
        let steer: Vec<Vec<Complex64>> = (0..nth)
            .map(|j| {
                let th = b.a_lo + j as f64 * p.music_angle_grid_rad;
                (0..na)
                    .map(|m| Complex64::from_polar(1.0, -2.0 * PI * d * m as f64 * th.sin()))
                    .collect()
            })
            .collect();
        let mut map = vec![0f64; nr * nth];
        for i in 0..nr {
            let r = b.r_lo + i as f64 * p.music_range_grid_m;
            let z = self.dtft(zd, c.beat_hz(r + c.range_bias_m));
            for (j, a) in steer.iter().enumerate() {
                let s: Complex64 = z.iter().zip(a).map(|(x, w)| x * w).sum();
                map[i * nth + j] = s.norm_sqr();
            }
        }
        let (best, &best_p) = map
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("non-empty map");
        let (bi, bj) = (best / nth, best % nth);
        let on_range_edge = nr > 1 && (bi == 0 || bi == nr - 1);
        let on_angle_edge = nth > 1 && (bj == 0 || bj == nth - 1);
        if on_range_edge || on_angle_edge {
            return Err(CornerNotFound::NoPeakInWindow);
        }
        let competing_peaks = (0..nr * nth)
            .filter(|&k| {
                let (i, j) = (k / nth, k % nth);
                let v = map[k];
                v >= best_p / 4.0
                    && [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                        .iter()
                        .all(|(di, dj)| {
                            let (ii, jj) = (i as i64 + di, j as i64 + dj);
                            ii < 0
                                || jj < 0
                                || ii >= nr as i64
                                || jj >= nth as i64
                                || map[ii as usize * nth + jj as usize] <= v
                        })
            })
            .count();
        Ok(CoarsePeak {
            power: best_p,
            range_m: b.r_lo + bi as f64 * p.music_range_grid_m,
            azimuth_rad: b.a_lo + bj as f64 * p.music_angle_grid_rad,
            competing_peaks,
        })
    }

    /// Range: MUSIC on the zero-Doppler band around the peak, model order by MDL, on one
    /// Hann-tapered beam towards the peak's azimuth (scatterers at the same range but another
    /// angle stay out of the estimate); the every-antenna subspace is kept for the amplitude
    /// fit, which needs all the tones there are.
    fn range_music(
        &self,
        zd: &[Vec<Complex64>],
        peak: &CoarsePeak,
        b: &Bounds,
    ) -> Result<RangeFit, CornerNotFound> {
        let c = &self.config;
        let p = &c.processing;
        let d = c.steering_spacing_wavelengths();
        let na = c.rx_antennas;
        let f0 = c.beat_hz(peak.range_m + c.range_bias_m);
        let resolution_hz = c.sample_rate_hz / c.samples_per_chirp as f64;
        let dec = &self.decimator;
        let centre = f0;
        let mut decimated = Vec::with_capacity(na);
        for s in zd {
            let mut o = Vec::new();
            dec.run(s, centre, &mut o);
            decimated.push(o);
        }
        let k = decimated[0].len();
        let l = p
            .subarray_len
            .unwrap_or(((k as f64) * 0.4).round() as usize)
            .clamp(4, k.max(4));
        if l > k {
            return Err(music_failed("decimated sequence shorter than the subarray"));
        }
        let refs: Vec<&[Complex64]> = decimated.iter().map(|s| s.as_slice()).collect();
        let r = music::smoothed_covariance(&refs, l);
        let (all_antennas, order) = NoiseSubspace::with_mdl_order(r, na * (k - l + 1), 6)
            .ok_or_else(|| music_failed("eigen-decomposition"))?;
        let taper = crate::radar::config::Window::Hann.coefficients(na);
        let beam: Vec<Complex64> = (0..k)
            .map(|n| {
                (0..na)
                    .map(|m| {
                        let steer = Complex64::from_polar(
                            taper[m],
                            -2.0 * PI * d * m as f64 * peak.azimuth_rad.sin(),
                        );
                        decimated[m][n] * steer / self.calibration[m]
                    })
                    .sum()
            })
            .collect();
        let rb = music::smoothed_covariance(&[&beam], l);
        let (ns, _) = NoiseSubspace::with_mdl_order(rb, k - l + 1, 4)
            .ok_or_else(|| music_failed("eigen-decomposition"))?;
        let grid_hz = p.music_range_grid_m / c.metres_per_hz();
        let span = resolution_hz / 2.0;
        let step = dec.omega(centre + grid_hz, centre);
        let (omega, _) = ns
            .peak(
                dec.omega(f0 - span, centre),
                dec.omega(f0 + span, centre),
                step,
                p.off_grid_refinement,
            )
            .ok_or_else(|| music_failed("range window"))?;
        let f_hat = dec.frequency(omega, centre);
        Ok(RangeFit {
            range_m: (f_hat * c.metres_per_hz() - c.range_bias_m).clamp(b.r_lo, b.r_hi),
            centre_hz: centre,
            omega,
            step,
            all_antennas,
            order,
        })
    }

    /// Angle snapshots, one per chirp group: every tone MUSIC finds in the band is fitted at
    /// once, so the reflector's amplitude on each antenna is separated from neighbours within
    /// a range cell (which a plain DTFT at its frequency would mix in). The whole decimated
    /// spectrum is searched: tones in the filter's transition band are attenuated, not gone,
    /// and MUSIC's model order counts them.
    fn tone_snapshots(
        &self,
        zd_groups: &[Vec<Vec<Complex64>>],
        fit: &RangeFit,
    ) -> Result<Vec<Vec<Complex64>>, CornerNotFound> {
        let dec = &self.decimator;
        let (w, step) = (fit.omega, fit.step);
        let n_grid = (2.0 * PI / step).floor() as usize;
        let at = |i: usize| -PI + i as f64 * step;
        let spectrum: Vec<f64> = (0..n_grid)
            .map(|i| fit.all_antennas.spectrum_db(at(i)))
            .collect();
        let mut others: Vec<(f64, f64)> = (0..n_grid)
            .filter(|&i| {
                let (prev, next) = ((i + n_grid - 1) % n_grid, (i + 1) % n_grid);
                spectrum[i] >= spectrum[prev] && spectrum[i] >= spectrum[next]
            })
            .map(|i| (spectrum[i], at(i)))
            .filter(|&(_, wi)| (wi - w).abs() > 2.0 * step)
            .collect();
        others.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut omegas = vec![w];
        omegas.extend(others.iter().take(fit.order.saturating_sub(1)).map(|o| o.1));
        let mut snapshots: Vec<Vec<Complex64>> = Vec::with_capacity(zd_groups.len());
        let mut buf = Vec::new();
        for g in zd_groups {
            let mut snap = Vec::with_capacity(g.len());
            for (m, seq) in g.iter().enumerate() {
                dec.run(seq, fit.centre_hz, &mut buf);
                let a = music::tone_amplitudes(&buf, &omegas)
                    .ok_or_else(|| music_failed("amplitudes"))?;
                snap.push(a[0] / self.calibration[m]);
            }
            snapshots.push(snap);
        }
        Ok(snapshots)
    }
}

fn music_failed(detail: &str) -> CornerNotFound {
    CornerNotFound::MusicFailed {
        detail: detail.into(),
    }
}

/// The window clipped to what the radar covers (0.2 m to 95 % of its unambiguous range,
/// within ±90° less a milliradian).
struct Bounds {
    r_lo: f64,
    r_hi: f64,
    a_lo: f64,
    a_hi: f64,
}

impl Bounds {
    fn of(c: &RadarConfig, win: &CornerWindow) -> Result<Bounds, CornerNotFound> {
        let finite = [
            win.range_m,
            win.azimuth_rad,
            win.range_width_m,
            win.azimuth_width_rad,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite || win.range_width_m <= 0.0 || win.azimuth_width_rad <= 0.0 {
            return Err(CornerNotFound::BadWindow {
                detail: "every field must be finite and the widths positive".into(),
            });
        }
        let max_range = c.metres_per_hz() * c.sample_rate_hz / 2.0;
        let b = Bounds {
            r_lo: (win.range_m - win.range_width_m / 2.0).max(0.2),
            r_hi: (win.range_m + win.range_width_m / 2.0).min(max_range * 0.95),
            a_lo: (win.azimuth_rad - win.azimuth_width_rad / 2.0).max(-PI / 2.0 + 1e-3),
            a_hi: (win.azimuth_rad + win.azimuth_width_rad / 2.0).min(PI / 2.0 - 1e-3),
        };
        if b.r_hi <= b.r_lo || b.a_hi <= b.a_lo {
            return Err(CornerNotFound::OutsideCoverage);
        }
        Ok(b)
    }
}

/// The beamformed map's peak: its power and cell.
struct CoarsePeak {
    power: f64,
    range_m: f64,
    azimuth_rad: f64,
    competing_peaks: usize,
}

/// The range MUSIC's answer and what the amplitude fit reuses of it.
struct RangeFit {
    range_m: f64,
    /// The decimator's centre and the reflector's normalised frequency in its output.
    centre_hz: f64,
    omega: f64,
    /// The range grid step in normalised frequency.
    step: f64,
    all_antennas: NoiseSubspace,
    order: usize,
}
