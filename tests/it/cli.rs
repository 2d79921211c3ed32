//! The `haptic-node` binary driven exactly as an outside tool would: files
//! in, JSON lines and exit codes out.

use crate::support::scoring::{Decided, score};
use crate::support::{bin, root};
use haptic_core::config::NodeConfig;
use haptic_core::sim::scenario::Truth;
use haptic_proto::Command;
use std::io::Write;
use std::process::{Command as Process, Output, Stdio};

fn node(args: &[&str]) -> Output {
    Process::new(bin("haptic-node"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn simulate_then_replay_recognises_the_corpus_through_files() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("trace.csv");
    let scenario = root().join("tests/corpus/noise-003.toml");
    let o = node(&[
        "simulate",
        scenario.to_str().unwrap(),
        "-o",
        trace.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let truth: Truth = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("trace.truth.json")).unwrap(),
    )
    .unwrap();
    // The default configuration: the node measures the sensors' noise
    // (the scenario's 0.03 N).
    let o = node(&["replay", trace.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8(o.stdout).unwrap();
    // Told another noise (a prior only), replay gives the same lines: the
    // simulator's own sim.noise_n does not stand in its way either.
    let told = node(&[
        "replay",
        trace.to_str().unwrap(),
        "--set",
        "sensors.noise_n=0.01",
    ]);
    assert!(told.status.success(), "{}", stderr(&told));
    let commands = |out: &str| -> Vec<String> {
        out.lines()
            .filter(|l| l.contains(r#""type":"command""#))
            .map(str::to_owned)
            .collect()
    };
    assert_eq!(
        commands(&stdout),
        commands(&String::from_utf8(told.stdout).unwrap())
    );
    let mut decided = Vec::new();
    let mut contacts = 0;
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let t = v["t"].as_f64().expect("every line has t");
        match v["type"].as_str().expect("every line has a type") {
            "contact" => {
                contacts += 1;
                assert_eq!(v["force_n"].as_array().unwrap().len(), 3);
                assert!(v["force_norm_n"].as_f64().unwrap() >= 0.0);
                if let Some(p) = v["position_m"].as_array() {
                    assert_eq!(p.len(), 3);
                    assert_eq!(v["sigma_m"].as_array().unwrap().len(), 3);
                    assert!(v["face"].is_string());
                }
            }
            "command" => {
                let command = Command::from_name(v["command"].as_str().unwrap()).unwrap();
                if command == Command::EmergencyStop {
                    assert!(v["cause"].is_string(), "{line}");
                }
                if command.follow_direction().is_some() {
                    assert!(
                        v["speed_mps"].is_number() && v["direction"].is_array(),
                        "{line}"
                    );
                }
                decided.push(Decided {
                    t,
                    command,
                    force_n: v["force_norm_n"].as_f64().unwrap(),
                });
            }
            "rejected" => assert!(v["reason"].is_string()),
            other => panic!("unknown line type {other}"),
        }
    }
    assert!(contacts > 10_000);
    let verdicts = score(&truth, &decided);
    let exact = verdicts.iter().filter(|v| v.exact()).count();
    assert!(
        exact * 100 >= 99 * verdicts.len(),
        "{exact}/{}",
        verdicts.len()
    );
}

#[test]
fn malformed_traces_fail_with_the_line_and_no_panic() {
    let head = "t,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z\n";
    let ok_row = "0.000,0,0,-1,0,0,-1,0,0,-1\n";
    let cases = [
        ("t,f1x\n0,1\n".to_owned(), "line 1:"),
        (
            format!("{head}{ok_row}0.001,0,0,-1,0,0\n"),
            "line 3: too few columns",
        ),
        (
            format!("{head}{ok_row}0.001,0,0,-1,0,0,-1,0,0,x\n"),
            "line 3: column `reading 9`: `x` is not a number",
        ),
        (
            format!("{head}{ok_row}0.001,0,0,-1,0,0,-1,0,0,nan\n"),
            "line 3: column `reading 9`: nan is not finite",
        ),
        (
            format!("{head}0.002,0,0,-1,0,0,-1,0,0,-1\n{ok_row}"),
            "line 3: time goes backwards",
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (i, (text, want)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.csv"));
        std::fs::write(&path, text).unwrap();
        let o = node(&["replay", path.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "case {i}");
        let err = stderr(&o);
        assert!(err.contains(want), "case {i}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = node(&["replay", dir.path().join("absent.csv").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("absent.csv"));
}

#[test]
fn a_trace_on_stdin_replays_too() {
    let mut text = String::from("t,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z\n");
    for k in 0..1000 {
        // Untouched, then a 5 N press at the centre of the top face after 0.5 s.
        let load = if k > 500 { 5.0 / 3.0 } else { 0.0 };
        // Centre press: sensor 1 takes half, the others a quarter each.
        let (a, b) = (load * 1.5, load * 0.75);
        text.push_str(&format!(
            "{:.3},0,0,{},0,0,{},0,0,{}\n",
            k as f64 * 1e-3,
            -1.0 - a,
            -1.0 - b,
            -1.0 - b
        ));
    }
    let mut child = Process::new(bin("haptic-node"))
        .args(["replay", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    let out = String::from_utf8(o.stdout).unwrap();
    let first: serde_json::Value = serde_json::from_str(out.lines().next().unwrap()).unwrap();
    assert_eq!(first["type"], "contact");
    let p = first["position_m"].as_array().unwrap();
    // Sensor 1 (x = +0.08) carries twice what each of the others
    // (x = -0.08) does: no moment about y, so the press is at x = 0.
    assert!(p[0].as_f64().unwrap().abs() < 0.005, "{first}");
    assert!((p[2].as_f64().unwrap() - 0.107).abs() < 1e-9, "{first}");
}

#[test]
fn bad_configuration_is_named_and_good_configuration_round_trips() {
    let o = node(&["config", "--set", "recognition.release_threshold_n=0.9"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("recognition.release_threshold_n"),
        "{}",
        stderr(&o)
    );
    let o = node(&["config", "--set", "recognition.no_such_key=1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no_such_key"), "{}", stderr(&o));
    let shipped = root().join("config/node.toml");
    let o = node(&["config", "--config", shipped.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = NodeConfig::from_toml(&String::from_utf8(o.stdout).unwrap(), "stdout").unwrap();
    assert_eq!(printed, NodeConfig::default());
    let o = node(&["--help"]);
    assert!(o.status.success());
    let help = String::from_utf8(o.stdout).unwrap();
    for sub in ["replay", "simulate", "config"] {
        assert!(help.contains(sub), "{help}");
    }
}

#[test]
fn calibrate_fits_a_simulated_session_and_refuses_a_wrong_plan() {
    let dir = tempfile::tempdir().unwrap();
    let plan = root().join("config/calibration-plan.toml");
    let session = dir.path().join("session.csv");
    let cal = dir.path().join("cal.toml");
    let o = node(&[
        "calibrate",
        plan.to_str().unwrap(),
        "--simulate",
        session.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = node(&[
        "calibrate",
        plan.to_str().unwrap(),
        session.to_str().unwrap(),
        "-o",
        cal.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = String::from_utf8(o.stdout).unwrap();
    assert_eq!(
        report.lines().filter(|l| l.starts_with("step ")).count(),
        50
    );
    let summary = report
        .lines()
        .find(|l| l.starts_with("expected contact accuracy"))
        .expect("the accuracy is reported");
    let mm: Vec<f64> = summary
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    assert!(mm[..3].iter().all(|&e| e < 0.3), "{summary}");
    assert!(mm[3..6].iter().any(|&e| e > 0.5), "{summary}");
    // The node loads it; a replay of the session runs on it.
    let o = node(&[
        "replay",
        session.to_str().unwrap(),
        "--set",
        &format!("node.calibration_file={}", toml_str(&cal)),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A plan whose weight is not the one used: refused, naming a step,
    // and nothing written.
    let wrong = dir.path().join("wrong.toml");
    let text = std::fs::read_to_string(&plan).unwrap();
    std::fs::write(
        &wrong,
        text.replacen("weight_kg = 0.5", "weight_kg = 0.6", 1),
    )
    .unwrap();
    let refused = dir.path().join("refused.toml");
    let o = node(&[
        "calibrate",
        wrong.to_str().unwrap(),
        session.to_str().unwrap(),
        "-o",
        refused.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("the fit is poor: step "),
        "{}",
        stderr(&o)
    );
    assert!(!refused.exists());
    // A calibration for other sensors is refused by the node.
    let o = node(&[
        "replay",
        session.to_str().unwrap(),
        "--config",
        root().join("config/six-axis.toml").to_str().unwrap(),
        "--set",
        &format!("node.calibration_file={}", toml_str(&cal)),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("these sensors have 6"),
        "{}",
        stderr(&o)
    );
}

/// A path as a TOML string (for `--set`).
fn toml_str(p: &std::path::Path) -> String {
    format!("{:?}", p.display().to_string())
}
