//! The safety reflex on sensors as they come, tried from outside: a live
//! node (the `haptic-node` process, a client of a router on loopback) fed
//! over Zenoh by an independent driver (`tests/python/armor_driver.py`:
//! numpy's rigid shell on the default three sensors, the official Python
//! client) with the default configuration, for
//! sensors of 0.005, 0.03 and 0.06 N of noise a channel and for a hand
//! leaning 5 N on the shell (with its tremor) from before start-up. In
//! every case a 10 N/s overload is stopped on force as it passes 25 N
//! (the node's own |F| at the stop within 1 N of it: 0.1 s), and a slap
//! on its rate; the node tares on every sensor, and with the hand on the
//! shell it says why it does not, raises its alarm after 10 s, stops all
//! the same, and tares once the hand is gone. The four run side by side (about 15 s).

use crate::support::procs::Proc;
use crate::support::system::{Router, node};
use serde_json::Value;
use std::time::Duration;

/// (noise per channel, N; a hand leaning on the shell, N).
const CELLS: [(f64, f64); 4] = [(0.005, 0.0), (0.03, 0.0), (0.06, 0.0), (0.02, 5.0)];

async fn cell(router: &str, index: usize, noise_n: f64, lean_n: f64) -> (String, Value) {
    let robot = format!("safety-{index}");
    let _node = node(&robot, router, &["--source", "zenoh"]);
    let root = crate::support::root();
    let mut driver = Proc::spawn_path(
        "armor driver",
        &crate::support::python(),
        &[
            root.join("tests/python/armor_driver.py")
                .display()
                .to_string(),
            router.to_owned(),
            robot.clone(),
            noise_n.to_string(),
            lean_n.to_string(),
            (index as u64 + 17).to_string(),
        ],
    );
    let line = driver
        .wait_line(Duration::from_secs(60), |l| l.starts_with('{'))
        .await;
    (
        format!("{noise_n} N noise, {lean_n} N lean"),
        serde_json::from_str(&line).unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_sensor_tares_and_every_stop_holds_untared_too() {
    let mut router = Router::start().await;
    let endpoint = router.endpoint.clone();
    let runs: Vec<_> = CELLS
        .iter()
        .enumerate()
        .map(|(i, &(noise, lean))| {
            let endpoint = endpoint.clone();
            tokio::spawn(async move { cell(&endpoint, i, noise, lean).await })
        })
        .collect();
    let mut results = Vec::new();
    for r in runs {
        results.push(r.await.unwrap());
    }
    router.stop().await;
    for ((label, v), (_, lean)) in results.iter().zip(CELLS) {
        let before = &v["states"]["before"];
        let after = &v["states"]["after"];
        let commands = v["commands"].as_array().unwrap();
        eprintln!(
            "{label}: before {before}, after {after}, {} late s",
            v["late_s"]
        );
        let stops: Vec<&Value> = commands
            .iter()
            .filter(|c| c["command"] == "emergency_stop")
            .collect();
        let overload = stops
            .iter()
            .find(|c| c["cause"] == "force")
            .unwrap_or_else(|| panic!("{label}: no force stop: {commands:?}"));
        let slap_s = v["slap_s"].as_f64().unwrap();
        let slap = stops
            .iter()
            .find(|c| c["cause"] == "force_rate" && c["at"].as_f64().unwrap() > slap_s)
            .unwrap_or_else(|| panic!("{label}: no rate stop for the slap: {commands:?}"));
        let crossed = v["crossed_s"].as_f64().unwrap();
        eprintln!(
            "{label}: the overload stopped at {:.2} N, {:.3} s after |F| passed 25 N (arrival); the slap {:.3} s after it began",
            overload["force_norm_n"].as_f64().unwrap(),
            overload["at"].as_f64().unwrap() - crossed,
            slap["at"].as_f64().unwrap() - slap_s
        );
        let f = overload["force_norm_n"].as_f64().unwrap();
        assert!(
            (25.0..=26.0).contains(&f),
            "{label}: stopped at {f} N, not within 0.1 s of passing 25 N at 10 N/s"
        );
        assert!(
            overload["at"].as_f64().unwrap() > crossed - 0.2,
            "{label}: stopped before the force came: {overload}"
        );
        if lean > 0.0 {
            assert_eq!(before["tared"], false, "{label}: tared under a hand");
            let note = before["tare_note"].as_str().unwrap_or_default();
            assert!(
                note.contains("shell touched during tare"),
                "{label}: {note}"
            );
            assert_ne!(before["health"], "ok", "{label}: {before}");
            // Still leaning past tare.alarm_after_s (10 s): the alarm, why,
            // and the noise measured.
            let alarmed = &v["states"]["alarmed"];
            assert_eq!(alarmed["health"], "error", "{label}: {alarmed}");
            let alarm = alarmed["alarm"].as_str().unwrap_or_default();
            assert!(
                alarm.contains("shell touched during tare") && alarm.contains("N per force axis"),
                "{label}: {alarm}"
            );
        } else {
            assert_eq!(before["tared"], true, "{label}: not tared: {before}");
        }
        assert_eq!(
            after["tared"], true,
            "{label}: not tared at the end: {after}"
        );
    }
}
