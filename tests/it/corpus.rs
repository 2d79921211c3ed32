//! The labelled corpus: every scenario in `tests/corpus/`, simulated and
//! recognised, scored against its ground truth.
//!
//! Targets: at least 300 episodes covering all nine commands,
//! finger and palm pushes and three noise levels; at least 99 % recognised
//! exactly; no false emergency stop; every slap stopped within 3 ms of its
//! onset; every slow overload stopped before the force reaches 35 N.

use crate::support::scoring::{Decided, before_first, score, simulate_and_run};
use crate::support::{default_setup, root};
use haptic_core::sim::scenario::Scenario;
use haptic_proto::Command;
use std::collections::BTreeSet;

#[test]
fn the_corpus_is_recognised() {
    let setup = default_setup();
    let mut files: Vec<_> = std::fs::read_dir(root().join("tests/corpus"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let (mut total, mut exact, mut false_stops) = (0usize, 0usize, 0usize);
    let mut slowest_slap_ms: f64 = 0.0;
    let mut highest_overload_n: f64 = 0.0;
    let mut kinds = BTreeSet::new();
    let mut noise_levels = BTreeSet::new();
    let mut palms = 0;
    let mut failures = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let scenario = Scenario::from_toml(&text, &file.display().to_string()).unwrap();
        noise_levels.insert((scenario.sensors.noise_n * 1000.0).round() as i64);
        assert!(
            scenario.sensors.gain_error >= 0.02,
            "{}: the corpus needs 2 % gain error",
            file.display()
        );
        let mut decided = Vec::new();
        let truth = simulate_and_run(&scenario, &setup, |t, out| {
            if let Some(c) = out.step.command {
                decided.push(Decided {
                    t,
                    command: c.command,
                    force_n: c.force_norm_n,
                });
            }
        });
        assert_eq!(
            before_first(&truth, &decided),
            0,
            "{}: commands before any touch",
            file.display()
        );
        let verdicts = score(&truth, &decided);
        let mut file_exact = 0;
        for v in &verdicts {
            let e = v.episode;
            total += 1;
            kinds.extend(e.expected.iter().copied());
            palms += usize::from(e.palm);
            if v.exact() {
                exact += 1;
                file_exact += 1;
            } else {
                failures.push(format!(
                    "{} episode {} ({}{}): expected {:?}, got {:?}",
                    file.file_name().unwrap().to_string_lossy(),
                    e.index,
                    e.kind,
                    if e.palm { ", palm" } else { "" },
                    e.expected,
                    v.got.iter().map(|d| d.command).collect::<Vec<_>>()
                ));
            }
            let wants_stop = e.expected.contains(&Command::EmergencyStop);
            match (v.emergency(), wants_stop) {
                (Some(_), false) => false_stops += 1,
                (Some(stop), true) => {
                    if e.kind == "slap" {
                        slowest_slap_ms = slowest_slap_ms.max((stop.t - e.t_start) * 1e3);
                    }
                    if e.kind == "overload" {
                        let limit = e.t_over_35_n.expect("overloads pass 35 N");
                        assert!(
                            stop.t < limit,
                            "episode {}: stopped at {} s, 35 N at {limit} s",
                            e.index,
                            stop.t
                        );
                        highest_overload_n = highest_overload_n.max(stop.force_n);
                    }
                }
                (None, true) => {}
                (None, false) => {}
            }
        }
        eprintln!(
            "{}: {file_exact}/{} exact",
            file.file_name().unwrap().to_string_lossy(),
            verdicts.len()
        );
    }
    let rate = exact as f64 / total as f64;
    eprintln!(
        "corpus: {exact}/{total} exact ({:.2} %), false stops {false_stops}, slowest slap {slowest_slap_ms:.1} ms, overloads stopped at <= {highest_overload_n:.1} N",
        rate * 100.0
    );
    for f in &failures {
        eprintln!("  miss: {f}");
    }
    assert!(total >= 300, "only {total} episodes");
    assert_eq!(
        kinds.len(),
        9,
        "all nine commands must be exercised: {kinds:?}"
    );
    assert!(
        noise_levels.len() >= 3,
        "three noise levels: {noise_levels:?}"
    );
    assert!(palms >= 30, "palm pushes: {palms}");
    assert_eq!(false_stops, 0);
    assert!(
        slowest_slap_ms <= 3.0 + 1e-6,
        "a slap took {slowest_slap_ms} ms"
    );
    assert!(rate >= 0.99, "{:.2} % exact", rate * 100.0);
}
