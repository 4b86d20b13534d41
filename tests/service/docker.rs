//! The containerized deployment, checked without a container engine (none runs on the CI
//! machine): hadolint on the Dockerfile, and the compose file's structure (services, images,
//! volumes, dependencies, every `CALTAG_*` variable a real config key).
#![cfg(feature = "service")]

use crate::common;

use std::path::Path;
use std::process::Command;

#[test]
fn dockerfile_passes_hadolint() {
    let hadolint = common::external_tool("CALTAG_HADOLINT", "hadolint");
    let out = Command::new(hadolint)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("docker/Dockerfile"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "hadolint:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docker/Dockerfile"))
            .unwrap();
    for needed in [
        "AS build",
        "\nUSER 10001:10001",
        "\nHEALTHCHECK",
        "/readyz",
        "FROM debian:bookworm-slim",
        // The service's loopback default would make EXPOSE 7447 unreachable (docker/smoke.sh).
        "CALTAG_ZENOH_LISTEN=tcp/0.0.0.0:7447",
    ] {
        assert!(text.contains(needed), "Dockerfile lacks {needed:?}");
    }
}

#[test]
fn compose_file_has_the_fleet_structure() {
    let python = common::external_tool("CALTAG_INTEROP_PYTHON", "python3");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let keys = caltag::config::ENV_KEYS.iter().map(|(k, _)| *k);
    let out = Command::new(python)
        .arg(root.join("tests/docker/check_compose.py"))
        .arg(root.join("docker/compose.yaml"))
        .args(keys.chain(["CALTAG_LOG_FORMAT"]))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "compose check:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
