//! Writing experiment results: JSON, a Markdown table and a plot (PNG and SVG) each.

use crate::experiment::{self, Settings, Summary, markdown_table};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("writing {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("plotting {path}: {detail}")]
    Plot { path: String, detail: String },
    #[error("unknown experiment '{0}' (clutter, rotation, window, resolution, all)")]
    Unknown(String),
}

/// One line of a chart: (x, y, ± error) points; `None` breaks the line (a configuration where
/// no run succeeded).
pub struct Series {
    pub name: String,
    pub points: Vec<Option<(f64, f64, f64)>>,
}

pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Category names for integer x positions, instead of numbers.
    pub categories: Option<Vec<String>>,
    pub log_x: bool,
    pub series: Vec<Series>,
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let all: Vec<(f64, f64, f64)> = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().flatten().copied())
        .collect();
    let (mut x0, mut x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.0), a.1.max(p.0))
    });
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if c.categories.is_some() {
        x0 -= 0.5;
        x1 += 0.5;
    }
    let y1 = all
        .iter()
        .map(|p| p.1 + p.2)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-6)
        * 1.15;
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
    ];
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            let cats = c.categories.clone();
            let mut mesh = chart.configure_mesh();
            mesh.x_desc(c.x_label.as_str()).y_desc(c.y_label.as_str());
            let fmt = move |x: &f64| match &cats {
                Some(cs) => {
                    let i = x.round();
                    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < cs.len() {
                        cs[i as usize].clone()
                    } else {
                        String::new()
                    }
                }
                None => format!("{x}"),
            };
            if let Some(cs) = &c.categories {
                mesh.x_labels(cs.len() * 2 + 1);
            }
            mesh.x_label_formatter(&fmt)
                .draw()
                .map_err(|e| e.to_string())?;
            for (k, s) in c.series.iter().enumerate() {
                let col = palette[k % palette.len()];
                let pts: Vec<(f64, f64, f64)> = s.points.iter().flatten().copied().collect();
                for (n, seg) in s
                    .points
                    .split(|p| p.is_none())
                    .filter(|g| !g.is_empty())
                    .enumerate()
                {
                    let line = chart
                        .draw_series(LineSeries::new(
                            seg.iter().flatten().map(|p| (p.0, p.1)),
                            col.stroke_width(2),
                        ))
                        .map_err(|e| e.to_string())?;
                    if n == 0 {
                        line.label(s.name.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                        });
                    }
                }
                chart
                    .draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 4, col.filled())))
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(pts.iter().map(|p| {
                        PathElement::new(vec![(p.0, (p.1 - p.2).max(0.0)), (p.0, p.1 + p.2)], col)
                    }))
                    .map_err(|e| e.to_string())?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }};
    }
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(c.title.as_str(), ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70);
    if c.log_x {
        body!(
            builder
                .build_cartesian_2d((x0.max(1e-9)..x1).log_scale(), 0.0..y1)
                .map_err(|e| e.to_string())?
        );
    } else {
        body!(
            builder
                .build_cartesian_2d(x0..x1, 0.0..y1)
                .map_err(|e| e.to_string())?
        );
    }
    root.present().map_err(|e| e.to_string())
}

/// Renders `chart` to `stem.png` and `stem.svg`.
pub fn plot(chart: &Chart, stem: &Path) -> Result<(), ReportError> {
    REGISTER.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(
        BitMapBackend::new(&png, (900, 560)).into_drawing_area(),
        chart,
    )
    .map_err(|detail| ReportError::Plot {
        path: png.display().to_string(),
        detail,
    })?;
    draw(SVGBackend::new(&svg, (900, 560)).into_drawing_area(), chart).map_err(|detail| {
        ReportError::Plot {
            path: svg.display().to_string(),
            detail,
        }
    })?;
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|source| ReportError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn series(name: &str, xs: &[f64], rows: &[Summary], pick: fn(&Summary) -> (f64, f64)) -> Series {
    Series {
        name: name.to_string(),
        points: xs
            .iter()
            .zip(rows)
            .map(|(&x, r)| {
                (r.failed_runs < r.runs).then(|| {
                    let (m, s) = pick(r);
                    (x, m * 100.0, s * 100.0)
                })
            })
            .collect(),
    }
}

/// Displacement the extrinsic's error causes at 10 m: translation error + yaw error × 10 m.
fn error_at_10m(s: &Summary) -> (f64, f64) {
    let yaw = |d: f64| d.to_radians() * 10.0;
    (
        s.translation_error_m.mean + yaw(s.yaw_error_deg.mean),
        s.translation_error_m.std + yaw(s.yaw_error_deg.std),
    )
}

fn test_rmse(s: &Summary) -> (f64, f64) {
    (s.test_rmse_m.mean, s.test_rmse_m.std)
}

fn train_rmse(s: &Summary) -> (f64, f64) {
    (s.train_rmse_m.mean, s.train_rmse_m.std)
}

/// Runs experiment `name` and writes `<name>.json`, `<name>.md`, `<name>.png`, `<name>.svg`
/// under `out`; returns the Markdown.
pub fn run_and_write(
    name: &str,
    settings: &Settings,
    out: &Path,
    tick: &(dyn Fn() + Sync),
) -> Result<String, ReportError> {
    let run = match name {
        "clutter" => clutter,
        "rotation" => rotation,
        "window" => window,
        "resolution" => resolution,
        "array" => array,
        "procedures" => procedures,
        other => return Err(ReportError::Unknown(other.to_string())),
    };
    std::fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.display().to_string(),
        source,
    })?;
    let stem = out.join(name);
    let (json, md, chart) = run(settings, tick);
    write(
        &stem.with_extension("json"),
        &json.expect("results serialise"),
    )?;
    write(&stem.with_extension("md"), &md)?;
    plot(&chart, &stem)?;
    Ok(md)
}

/// An experiment's results as JSON, its Markdown tables and its chart.
type Report = (serde_json::Result<String>, String, Chart);

/// The clutter experiment: tag against the corner reflector's two windows in three scenes.
fn clutter(settings: &Settings, tick: &(dyn Fn() + Sync)) -> Report {
    let r = experiment::clutter(settings, tick);
    let md = markdown_table(
        "Clutter: tag vs corner reflector (coarse calibration 1° off)",
        "scene / fiducial",
        &r.rows,
    );
    let xs = [0.0, 1.0, 2.0];
    let pick = |k: usize| -> Vec<Summary> { r.rows.iter().skip(k).step_by(3).cloned().collect() };
    let failed = r.rows.iter().any(|s| s.failed_runs == s.runs);
    let chart = Chart {
        title: format!(
            "Test RMSE by clutter level{}",
            if failed {
                " (missing: no run found 9 valid pairs)"
            } else {
                ""
            }
        ),
        x_label: "scene".into(),
        y_label: "test RMSE (cm)".into(),
        categories: Some(vec!["open".into(), "indoor".into(), "cluttered".into()]),
        log_x: false,
        series: vec![
            series("tag", &xs, &pick(0), test_rmse),
            series(
                "corner reflector, 5° × 0.1 m window",
                &xs,
                &pick(1),
                test_rmse,
            ),
            series(
                "corner reflector, 60° × 2 m window",
                &xs,
                &pick(2),
                test_rmse,
            ),
            series("tag: extrinsic error at 10 m", &xs, &pick(0), error_at_10m),
        ],
    };
    (serde_json::to_string_pretty(&r), md, chart)
}

/// The rotation experiment: the tag's RMSE as the radar yaws against the LiDAR.
fn rotation(settings: &Settings, tick: &(dyn Fn() + Sync)) -> Report {
    let r = experiment::rotation(settings, tick);
    let md = markdown_table(
        "Rotation: tag, radar yawed relative to the LiDAR (indoor)",
        "radar yaw",
        &r.tag,
    );
    let chart = Chart {
        title: "Tag calibration RMSE vs radar rotation".into(),
        x_label: "radar yaw relative to LiDAR (°)".into(),
        y_label: "RMSE (cm)".into(),
        categories: None,
        log_x: false,
        series: vec![
            series("train", &r.yaw_deg, &r.tag, train_rmse),
            series("test", &r.yaw_deg, &r.tag, test_rmse),
        ],
    };
    (serde_json::to_string_pretty(&r), md, chart)
}

/// The window experiment: the corner reflector against the coarse calibration's angle error.
fn window(settings: &Settings, tick: &(dyn Fn() + Sync)) -> Report {
    let r = experiment::window(settings, tick);
    let md: String = r
        .series
        .iter()
        .map(|(label, rows)| {
            markdown_table(
                &format!("Window {label}: corner reflector vs coarse angle error (indoor)"),
                "angle error",
                rows,
            ) + "\n"
        })
        .collect();
    let chart = Chart {
        title: "Corner reflector vs coarse-calibration angle error (gaps: no valid run)".into(),
        x_label: "coarse calibration angle error (°)".into(),
        y_label: "cm".into(),
        categories: None,
        log_x: false,
        series: r
            .series
            .iter()
            .flat_map(|(label, rows)| {
                [
                    series(
                        &format!("{label}: test RMSE"),
                        &r.angle_error_deg,
                        rows,
                        test_rmse,
                    ),
                    series(
                        &format!("{label}: extrinsic error at 10 m"),
                        &r.angle_error_deg,
                        rows,
                        error_at_10m,
                    ),
                ]
            })
            .collect(),
    };
    (serde_json::to_string_pretty(&r), md, chart)
}

/// The procedures: one tag at nine places, three tags at three, a 30 s walk; accuracy and the
/// time at the station.
fn procedures(settings: &Settings, tick: &(dyn Fn() + Sync)) -> Report {
    let r = experiment::procedures(settings, tick);
    let md = markdown_table(
        "Procedures at the cluttered station: accuracy and time",
        "procedure",
        &r.rows,
    ) + &format!(
        "\nTime at the station ({} s to carry a tripod or pick the pole up, {} s to hold a placement \
         still, a {} s walk): {}.\n",
        experiment::CARRY_S,
        experiment::HOLD_S,
        experiment::WALK_S,
        r.rows
            .iter()
            .zip(&r.station_time_s)
            .map(|(row, t)| format!("{} {t:.0} s", row.label))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let xs: Vec<f64> = (0..r.rows.len()).map(|k| k as f64).collect();
    let chart = Chart {
        title: "Extrinsic error at 10 m by procedure".into(),
        x_label: "procedure".into(),
        y_label: "error at 10 m (cm)".into(),
        categories: Some(r.rows.iter().map(|row| row.label.clone()).collect()),
        log_x: false,
        series: vec![series("error at 10 m", &xs, &r.rows, error_at_10m)],
    };
    (serde_json::to_string_pretty(&r), md, chart)
}

/// The resolution experiment: the tag's RMSE against the MUSIC grid steps.
/// The array experiment: an uncalibrated radar with and without self-calibration.
fn array(settings: &Settings, tick: &(dyn Fn() + Sync)) -> Report {
    let r = experiment::array(settings, tick);
    let md = markdown_table(
        "Uncalibrated array (receivers 3° / 0.3 dB rms), with and without self-calibration",
        "receivers, places / solve",
        &r.rows,
    ) + &format!(
        "\nThe full fit was chosen in {}/{} wide and {}/{} narrow runs.\n",
        r.full_chosen_wide, settings.trials, r.full_chosen_narrow, settings.trials
    );
    let xs: Vec<f64> = (0..r.rows.len()).map(|k| k as f64).collect();
    let chart = Chart {
        title: "Yaw error: uncalibrated array, with and without self-calibration".into(),
        x_label: "receivers, places / solve".into(),
        y_label: "yaw error (centidegrees)".into(),
        categories: Some(
            [
                "ideal/plain",
                "ideal/self-cal",
                "3°/plain",
                "3°/self-cal",
                "narrow/plain",
                "narrow/self-cal",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        ),
        log_x: false,
        series: vec![series("yaw error", &xs, &r.rows, |s| {
            (s.yaw_error_deg.mean, s.yaw_error_deg.std)
        })],
    };
    (serde_json::to_string_pretty(&r), md, chart)
}

fn resolution(settings: &Settings, tick: &(dyn Fn() + Sync)) -> Report {
    let r = experiment::resolution(settings, tick);
    let md = markdown_table(
        "Range grid (angle grid 0.001°), off-grid refinement on",
        "range grid",
        &r.range_refined,
    ) + "\n"
        + &markdown_table(
            "Range grid (angle grid 0.001°), on the grid only",
            "range grid",
            &r.range_on_grid,
        )
        + "\n"
        + &markdown_table(
            "Angle grid (range grid 0.005 m), off-grid refinement on",
            "angle grid",
            &r.angle_refined,
        )
        + "\n"
        + &markdown_table(
            "Angle grid (range grid 0.005 m), on the grid only",
            "angle grid",
            &r.angle_on_grid,
        );
    let chart = Chart {
        title: "Tag test RMSE vs MUSIC grid step".into(),
        x_label: "grid step (range: m, angle: degrees; log scale)".into(),
        y_label: "test RMSE (cm)".into(),
        categories: None,
        log_x: true,
        series: vec![
            series(
                "range grid, refined",
                &r.range_grid_m,
                &r.range_refined,
                test_rmse,
            ),
            series(
                "range grid, on grid",
                &r.range_grid_m,
                &r.range_on_grid,
                test_rmse,
            ),
            series(
                "angle grid, refined",
                &r.angle_grid_deg,
                &r.angle_refined,
                test_rmse,
            ),
            series(
                "angle grid, on grid",
                &r.angle_grid_deg,
                &r.angle_on_grid,
                test_rmse,
            ),
        ],
    };
    (serde_json::to_string_pretty(&r), md, chart)
}
