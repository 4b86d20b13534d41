//! schemathesis (a real OpenAPI client, from PyPI) fuzzes the real `caltag serve` from
//! `api/openapi.yaml`: every answer must match the document and none may be a 5xx.
//! `.ci/run` installs schemathesis in a venv; elsewhere the test is skipped with a loud line.
#![cfg(all(feature = "service", feature = "cli", unix))]

use crate::common;

use std::process::Command;

#[test]
fn schemathesis_finds_no_answer_outside_the_document() {
    let tool = common::external_tool("CALTAG_SCHEMATHESIS", "schemathesis");
    let dir = std::env::temp_dir().join(format!("caltag-schemathesis-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let server = common::start(&dir.join("data"), &dir.join("server.log"));
    let root = env!("CARGO_MANIFEST_DIR");
    let seconds = std::env::var("CALTAG_SCHEMATHESIS_SECONDS").unwrap_or_else(|_| "60".into());
    let bin_dir = tool.parent().unwrap().to_path_buf();
    let path = std::env::join_paths(std::iter::once(bin_dir).chain(std::env::split_paths(
        &std::env::var_os("PATH").unwrap_or_default(),
    )))
    .unwrap();
    let out = Command::new("bash")
        .arg(format!("{root}/tests/schemathesis/run.sh"))
        .arg(format!("http://{}", server.1))
        .arg(&seconds)
        .env("PATH", path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: String = text
        .lines()
        .skip_while(|l| !l.contains("SUMMARY"))
        .collect::<Vec<_>>()
        .join("\n");
    eprintln!("{summary}");
    assert!(
        out.status.success(),
        "schemathesis failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}
