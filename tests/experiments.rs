//! The paper's claims on the simulator, over enough trials (6 each) that a trend, not one run's
//! luck, decides: the tag is flat across clutter where the corner reflector fails, and the
//! corner reflector's coarse-calibration window loses it beyond its half-width.

use caltag::experiment::{Settings, Summary, array, clutter, window};

const TRIALS: usize = 6;

fn print(rows: &[Summary]) {
    for row in rows {
        println!(
            "{}: test {:.2} cm, translation {:.2} cm, yaw {:.3}°, {} of {} runs failed",
            row.label,
            row.test_rmse_m.mean * 100.0,
            row.translation_error_m.mean * 100.0,
            row.yaw_error_deg.mean,
            row.failed_runs,
            row.runs
        );
    }
}

#[test]
fn clutter_tag_flat_corner_reflector_fails_in_heavy_clutter() {
    let settings = Settings {
        trials: TRIALS,
        seed: 3,
        ..Settings::default()
    };
    let r = clutter(&settings, &|| {});
    print(&r.rows);
    let get = |label: &str| {
        r.rows
            .iter()
            .find(|s| s.label == label)
            .unwrap_or_else(|| panic!("no row {label}"))
    };
    let scenes = ["Open", "Indoor", "Cluttered"];
    let tag: Vec<&Summary> = scenes.iter().map(|s| get(&format!("{s} / tag"))).collect();
    for (scene, t) in scenes.iter().zip(&tag) {
        assert_eq!(t.failed_runs, 0, "{scene}: {t:?}");
        // Paper: the tag below 3 cm train and 5 cm test RMSE in every scene.
        assert!(
            t.train_rmse_m.mean < 0.03 && t.test_rmse_m.mean < 0.05,
            "{scene}: {t:?}"
        );
    }
    // Flat: heavy clutter costs the tag no more than 1.5× its open-field test RMSE (measured
    // 0.66 → 0.70 cm over 10 trials), where it makes the corner reflector fail.
    let (open, cluttered) = (tag[0].test_rmse_m.mean, tag[2].test_rmse_m.mean);
    assert!(
        cluttered <= 1.5 * open,
        "tag open {open} m, cluttered {cluttered} m"
    );
    // Paper: the corner reflector calibrates only in the open (here 5–6 cm test RMSE with the
    // small window, against the tag's 0.7: our corner baseline is coarser than the paper's)…
    let cr_open = get("Open / corner reflector 5° × 0.1 m");
    assert!(
        cr_open.failed_runs == 0 && cr_open.test_rmse_m.mean < 0.15,
        "{cr_open:?}"
    );
    // …and fails in heavy clutter (RMSE beyond 15 cm): the small window cannot collect nine
    // valid pairs, the wide one picks up the clutter.
    let small = get("Cluttered / corner reflector 5° × 0.1 m");
    assert!(
        small.failed_runs == small.runs || small.test_rmse_m.mean > 0.15,
        "{small:?}"
    );
    let wide = get("Cluttered / corner reflector 60° × 2 m");
    assert!(
        wide.failed_runs == wide.runs || wide.test_rmse_m.mean > 0.15,
        "{wide:?}"
    );
}

/// Runs calibrated, not lost: they collected their pairs, and their yaw is nearer the truth
/// than the coarse guess (within half of its error, or 5° — the wide window's clutter costs up
/// to 2.5° on average).
fn correct(s: &Summary, coarse_deg: f64) -> bool {
    s.failed_runs < s.runs && s.yaw_error_deg.mean < (coarse_deg / 2.0).max(5.0)
}

#[test]
fn coarse_angle_error_defeats_the_corner_reflector_window_beyond_its_half_width() {
    let settings = Settings {
        trials: TRIALS,
        seed: 5,
        ..Settings::default()
    };
    let r = window(&settings, &|| {});
    for (label, rows) in &r.series {
        println!("window {label}");
        print(rows);
    }
    for (series, half_width_deg) in [(0usize, 5.0f64), (1, 30.0)] {
        let (label, rows) = &r.series[series];
        for (e, s) in r.angle_error_deg.iter().zip(rows) {
            if *e == 0.0 {
                // Centred on the truth, every window calibrates.
                assert_eq!(s.failed_runs, 0, "{label} at 0°: {s:?}");
                assert!(correct(s, 0.0), "{label} at 0°: {s:?}");
            } else if *e > half_width_deg {
                // Beyond the half-width the reflector lies outside the window: the run fails, or
                // finds something else and follows the coarse guess.
                assert!(!correct(s, *e), "{label} at {e}°: {s:?}");
            }
        }
    }
    // Within its half-width the wide window still calibrates (its clutter makes it coarse).
    let (label, rows) = &r.series[1];
    for (e, s) in r.angle_error_deg.iter().zip(rows) {
        if *e < 30.0 {
            assert!(correct(s, *e), "{label} at {e}°: {s:?}");
        }
    }
}

/// The array experiment over 6 hardware seeds (receivers 3° / 0.3 dB rms): over wide angles the
/// self-calibration removes most of the yaw error the array's linear phase causes (its σ,
/// ≈ 0.035°, is a fifth of the plain error's ≈ 0.18° mean, so the mean falls below half); over
/// narrow angles it keeps the non-linear fit every time and leaves the yaw as it was (within
/// 0.02°: the non-linear fit moves it by σ_N ≈ 0.015° at most); ideal receivers are left as
/// they are.
#[test]
fn self_calibration_removes_the_arrays_bias_over_wide_angles_only() {
    let settings = Settings {
        trials: TRIALS,
        seed: 3,
        ..Settings::default()
    };
    let r = array(&settings, &|| {});
    print(&r.rows);
    let yaw = |k: usize| {
        assert_eq!(r.rows[k].failed_runs, 0, "{}", r.rows[k].label);
        r.rows[k].yaw_error_deg.mean
    };
    assert!(
        yaw(2) > 0.1,
        "the plain solve should carry the bias: {:.3}°",
        yaw(2)
    );
    assert!(
        yaw(3) < yaw(2) / 2.0,
        "wide: {:.3}° → {:.3}°",
        yaw(2),
        yaw(3)
    );
    assert!(
        r.full_chosen_wide >= TRIALS - 1,
        "full chosen {}/{TRIALS}",
        r.full_chosen_wide
    );
    assert_eq!(r.full_chosen_narrow, 0);
    let narrow = (r.rows[5].yaw_error_deg.mean - r.rows[4].yaw_error_deg.mean).abs();
    assert!(narrow < 0.02, "narrow moved the yaw by {narrow:.3}°");
    assert!(
        (yaw(1) - yaw(0)).abs() < 0.01,
        "ideal: {:.3}° vs {:.3}°",
        yaw(0),
        yaw(1)
    );
}
