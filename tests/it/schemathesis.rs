//! The gateway's OpenAPI document checked against the gateway itself by an
//! independent tool: schemathesis (PyPI, installed by `tests/setup.sh`),
//! every check on, generating requests from the served document — valid
//! ones, invalid ones, missing headers and credentials, other methods — and
//! checking every answer (status documented, media type documented, body
//! matching its schema, invalid data refused, valid data accepted, no
//! server error). On the demo: the gateway with two simulated robots, so
//! that goals, resets, touches and configuration pushes reach real nodes.
//!
//! `tests/python/schemathesis.toml` says what is configured and why.

use crate::support::procs::Proc;
use crate::support::{root, schemathesis};
use std::time::Duration;

const WAIT: Duration = Duration::from_secs(30);
/// The whole run, generation and requests (about a minute on the project's
/// machine).
const RUN: Duration = Duration::from_secs(600);
const TOKEN: &str = "schemathesis-token";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_keeps_every_promise_of_its_openapi_document() {
    let dir = tempfile::tempdir().unwrap();
    let args: Vec<String> = [
        "--http-listen",
        "127.0.0.1:0",
        "--zenoh-listen",
        "tcp/127.0.0.1:0",
        "--token",
        TOKEN,
        "--data-dir",
        dir.path().to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut demo = Proc::spawn("haptic-demo", "haptic-demo", &args);
    let line = demo.wait_line(WAIT, |l| l.contains("HTTP API")).await;
    let base = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap()
        .trim_end_matches("/api/v1/robots")
        .to_owned();
    let st = schemathesis();
    let run = tokio::task::spawn_blocking(move || {
        std::process::Command::new(st)
            .arg("--config-file")
            .arg(root().join("tests/python/schemathesis.toml"))
            .arg("run")
            .arg(format!("{base}/api/v1/openapi.json"))
            .args(["--checks", "all"])
            .args(["--header", &format!("Authorization: Bearer {TOKEN}")])
            .args(["--max-examples", "25"])
            .args(["--seed", "20261215"])
            .args(["--workers", "1"])
            .args(["--request-timeout", "10"])
            .env("NO_COLOR", "1")
            .env("SCHEMATHESIS_TELEMETRY", "false")
            .output()
            .unwrap()
    });
    let out = tokio::time::timeout(RUN + WAIT, run)
        .await
        .expect("schemathesis did not finish")
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}\n{stderr}");
    // Its summary: every operation of the document tested, no failure.
    let operations: usize = haptic_gateway::http::openapi()["paths"]
        .as_object()
        .unwrap()
        .values()
        .map(|item| {
            ["get", "put", "post", "patch", "delete"]
                .iter()
                .filter(|m| item.get(**m).is_some())
                .count()
        })
        .sum();
    let total = format!("Selected: {operations}/{operations}");
    let tested = format!("Tested: {operations}");
    assert!(
        stdout.contains(&total) && stdout.contains(&tested),
        "not every operation was tested ({operations} in the document)"
    );
    assert!(
        out.status.success(),
        "schemathesis found failures (exit {:?}): see above",
        out.status.code()
    );
}
