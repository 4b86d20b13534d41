//! The paper's qualitative results on the simulator, at a small number of trials.

use caltag::experiment::{Settings, clutter, window};

#[test]
fn clutter_tag_flat_corner_reflector_fails_in_heavy_clutter() {
    let settings = Settings {
        trials: 2,
        seed: 3,
        ..Settings::default()
    };
    let r = clutter(&settings, &|| {});
    for row in &r.rows {
        println!(
            "{}: test {:.2} cm, translation error {:.2} cm, {} of {} runs failed",
            row.label,
            row.test_rmse_m.mean * 100.0,
            row.translation_error_m.mean * 100.0,
            row.failed_runs,
            row.runs
        );
    }
    let get = |label: &str| {
        r.rows
            .iter()
            .find(|s| s.label == label)
            .unwrap_or_else(|| panic!("no row {label}"))
    };
    for scene in ["Open", "Indoor", "Cluttered"] {
        let tag = get(&format!("{scene} / tag"));
        assert_eq!(tag.failed_runs, 0);
        // Paper: tag below 3 cm train and 5 cm test everywhere.
        assert!(
            tag.train_rmse_m.mean < 0.03 && tag.test_rmse_m.mean < 0.05,
            "{scene}: {tag:?}"
        );
    }
    let cr_open = get("Open / corner reflector 5° × 0.1 m");
    assert!(
        cr_open.failed_runs == 0 && cr_open.test_rmse_m.mean < 0.05,
        "{cr_open:?}"
    );
    // Paper: the corner reflector fails in heavy clutter (RMSE beyond 15 cm): with the small
    // window it cannot collect nine valid pairs, with the wide one it picks up the clutter.
    let small = get("Cluttered / corner reflector 5° × 0.1 m");
    assert_eq!(small.failed_runs, small.runs, "{small:?}");
    let wide = get("Cluttered / corner reflector 60° × 2 m");
    assert!(
        wide.failed_runs == wide.runs || wide.test_rmse_m.mean > 0.15,
        "{wide:?}"
    );
}

#[test]
fn coarse_angle_error_defeats_the_corner_reflector_window() {
    let settings = Settings {
        trials: 1,
        seed: 5,
        ..Settings::default()
    };
    let r = window(&settings, &|| {});
    let at = |series: usize, deg: f64| {
        let k = r.angle_error_deg.iter().position(|e| *e == deg).unwrap();
        r.series[series].1[k].clone()
    };
    // The 10° × 0.2 m window loses the reflector once the error passes half its width.
    let small = at(0, 10.0);
    assert_eq!(small.failed_runs, small.runs, "{small:?}");
    // The 60° × 2 m window still calibrates there, and loses the reflector past 30°.
    let wide = at(1, 10.0);
    assert_eq!(wide.failed_runs, 0, "{wide:?}");
    let wide_far = at(1, 40.0);
    assert_eq!(wide_far.failed_runs, wide_far.runs, "{wide_far:?}");
}
