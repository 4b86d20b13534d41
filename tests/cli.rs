//! The `caltag` binary end to end: simulate, detect, and its errors.

use std::process::Command;

fn caltag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_caltag"))
        .args(args)
        .output()
        .expect("run caltag")
}

#[test]
fn simulate_then_detect_recovers_the_tag() {
    let dir = tempdir();
    let (frame, config, truth) = (dir.join("f.npy"), dir.join("r.json"), dir.join("t.json"));
    let out = caltag(&[
        "simulate",
        "radar",
        "--scene",
        "cluttered",
        "--target",
        "tag",
        "--at",
        "7,-2",
        "--pose",
        "0.5,0.2,10",
        "--seed",
        "4",
        "-o",
        frame.to_str().unwrap(),
        "--config-out",
        config.to_str().unwrap(),
        "--truth-out",
        truth.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = caltag(&[
        "detect",
        "radar",
        frame.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&truth).unwrap()).unwrap();
    assert_eq!(d["status"], "found");
    let err = (d["x_m"].as_f64().unwrap() - t["xy_m"][0].as_f64().unwrap())
        .hypot(d["y_m"].as_f64().unwrap() - t["xy_m"][1].as_f64().unwrap());
    assert!(err < 0.02, "{err}");
}

#[test]
fn bad_input_fails_with_one_line() {
    let dir = tempdir();
    let junk = dir.join("junk.npy");
    std::fs::write(&junk, b"definitely not numpy").unwrap();
    let out = caltag(&["detect", "radar", junk.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("magic"), "{err}");
    let cfg = dir.join("bad.json");
    std::fs::write(&cfg, r#"{"carrier_hz": 24e9}"#).unwrap();
    let out = caltag(&[
        "detect",
        "radar",
        junk.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bandwidth_hz"));
    let out = caltag(&["simulate", "radar", "--at", "nan,1", "-o", "x.npy"]);
    assert!(!out.status.success());
}

#[test]
fn no_tag_exits_with_not_found() {
    let dir = tempdir();
    let frame = dir.join("empty.npy");
    let out = caltag(&[
        "simulate",
        "radar",
        "--target",
        "none",
        "-o",
        frame.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let out = caltag(&["detect", "radar", frame.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(3));
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(d["status"], "not_found");
    assert_eq!(d["reason"], "nothing_above_threshold");
}

fn tempdir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!(
        "caltag-cli-{}-{}",
        std::process::id(),
        rand_suffix()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rand_suffix() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}
