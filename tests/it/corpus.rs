//! The labelled corpus: every scenario in `tests/corpus/`, simulated and
//! recognised, scored against its ground truth.
//!
//! Targets (docs/recognition.md, "Accuracy"): at least 99.5 % of episodes
//! exactly right; no false emergency stop; no command outside a touch;
//! every slap stopped within 2 samples or 2 ms of its onset, whichever is
//! longer; every slow overload stopped before the force reaches 35 N.
//!
//! `real-sensors.toml` is played at every sample rate from 250 Hz to
//! 8 kHz, with jittered timestamps and lost samples, on three sensor
//! layouts, at four noise levels from 0.01 to 0.05 N with channels whose
//! noise differs threefold; the other files at their own rate on the
//! default layout. Every run uses the default configuration: the node is
//! never told the noise (it measures it).

use crate::support::root;
use crate::support::scoring::{Decided, layouts, score, simulate_and_run};
use haptic_core::config::NodeConfig;
use haptic_core::sim::scenario::{Scenario, Truth};
use haptic_proto::Command;
use std::collections::BTreeSet;

/// The figures of one or more runs.
#[derive(Debug, Default)]
struct Figures {
    total: usize,
    exact: usize,
    false_stops: usize,
    outside: usize,
    /// Slowest slap stop, in units of its allowance (1.0: exactly on it).
    slowest_slap: f64,
    slowest_slap_ms: f64,
    highest_overload_n: f64,
    late_overloads: usize,
    /// Episodes that wanted an emergency stop and got none.
    missed_stops: usize,
    kinds: BTreeSet<Command>,
    palms: usize,
    misses: Vec<String>,
}

impl Figures {
    fn add(&mut self, o: Figures) {
        self.total += o.total;
        self.exact += o.exact;
        self.false_stops += o.false_stops;
        self.outside += o.outside;
        self.slowest_slap = self.slowest_slap.max(o.slowest_slap);
        self.slowest_slap_ms = self.slowest_slap_ms.max(o.slowest_slap_ms);
        self.highest_overload_n = self.highest_overload_n.max(o.highest_overload_n);
        self.late_overloads += o.late_overloads;
        self.missed_stops += o.missed_stops;
        self.kinds.extend(o.kinds);
        self.palms += o.palms;
        self.misses.extend(o.misses);
    }

    fn rate(&self) -> f64 {
        self.exact as f64 / self.total.max(1) as f64
    }

    fn summary(&self) -> String {
        format!(
            "{}/{} exact ({:.2} %), false stops {}, commands outside touches {}, slowest slap {:.1} ms ({:.0} % of its allowance), overloads stopped at <= {:.1} N",
            self.exact,
            self.total,
            self.rate() * 100.0,
            self.false_stops,
            self.outside,
            self.slowest_slap_ms,
            self.slowest_slap * 100.0,
            self.highest_overload_n
        )
    }

    fn assert_targets(&self) {
        for m in &self.misses {
            eprintln!("  miss: {m}");
        }
        assert_eq!(self.false_stops, 0, "false emergency stops");
        assert_eq!(self.outside, 0, "commands outside any touch");
        assert_eq!(self.late_overloads, 0, "overloads stopped past 35 N");
        assert_eq!(self.missed_stops, 0, "emergencies not stopped");
        assert!(
            self.slowest_slap <= 1.0 + 1e-6,
            "a slap took {:.1} ms",
            self.slowest_slap_ms
        );
        assert!(self.rate() >= 0.995, "{}", self.summary());
    }
}

/// Commands recognised outside every episode: before its first force
/// (less 50 ms) or after its end (plus the release hold and 50 ms).
fn outside_touches<'a>(truth: &Truth, decided: &'a [Decided]) -> Vec<&'a Decided> {
    decided
        .iter()
        .filter(|d| {
            !truth
                .episodes
                .iter()
                .any(|e| d.t >= e.t_start - 0.05 && d.t <= e.t_end + 0.1)
        })
        .collect()
}

/// Plays one scenario and scores it; `label` names it in the misses.
fn play(scenario: &Scenario, config: &NodeConfig, label: &str) -> Figures {
    let mut decided = Vec::new();
    let mut times = Vec::new();
    let truth = simulate_and_run(scenario, config, |t, out| {
        times.push(t);
        if let Some(c) = &out.step.command {
            decided.push(Decided {
                t,
                command: c.command,
                force_n: c.force_norm_n,
            });
        }
    });
    // A slap is stopped within 2 samples or 2 ms, whichever is longer,
    // counted from the first sample that sees it (jitter can make two
    // periods longer by up to twice its share).
    let allowance = (2.0 * (1.0 + scenario.jitter) / scenario.rate_hz).max(0.002);
    let first_sample = |t0: f64| times[times.partition_point(|&t| t < t0).min(times.len() - 1)];
    let outside = outside_touches(&truth, &decided);
    let mut f = Figures {
        outside: outside.len(),
        misses: outside
            .iter()
            .map(|d| {
                format!(
                    "{label}: {:?} at {:.3} s, outside any touch",
                    d.command, d.t
                )
            })
            .collect(),
        ..Figures::default()
    };
    for v in score(&truth, &decided) {
        let e = v.episode;
        f.total += 1;
        f.kinds.extend(e.expected.iter().copied());
        f.palms += usize::from(e.palm);
        if v.exact() {
            f.exact += 1;
        } else {
            f.misses.push(format!(
                "{label} episode {} ({}{}, at {:.2} s): expected {:?}, got {:?}",
                e.index,
                e.kind,
                if e.palm { ", palm" } else { "" },
                e.t_start,
                e.expected,
                v.got.iter().map(|d| d.command).collect::<Vec<_>>()
            ));
        }
        let wants_stop = e.expected.contains(&Command::EmergencyStop);
        match (v.emergency(), wants_stop) {
            (Some(_), false) => f.false_stops += 1,
            (None, true) => f.missed_stops += 1,
            (Some(stop), true) if e.kind == "slap" => {
                let delay = stop.t - first_sample(e.t_start);
                f.slowest_slap = f.slowest_slap.max(delay / allowance);
                f.slowest_slap_ms = f.slowest_slap_ms.max(delay * 1e3);
            }
            (Some(stop), true) if e.kind == "overload" => {
                let limit = e.t_over_35_n.expect("overloads pass 35 N");
                f.late_overloads += usize::from(stop.t >= limit);
                f.highest_overload_n = f.highest_overload_n.max(stop.force_n);
            }
            _ => {}
        }
    }
    f
}

fn corpus_file(name: &str) -> Scenario {
    let path = root().join("tests/corpus").join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    Scenario::from_toml(&text, &path.display().to_string()).unwrap()
}

#[test]
fn the_corpus_is_recognised() {
    let mut files: Vec<String> = std::fs::read_dir(root().join("tests/corpus"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml") && n != "real-sensors.toml")
        .collect();
    files.sort();
    let mut all = Figures::default();
    let mut noise_levels = BTreeSet::new();
    for name in &files {
        let scenario = corpus_file(name);
        noise_levels.insert((scenario.sensors.noise_n * 1000.0).round() as i64);
        assert!(
            scenario.sensors.gain_error >= 0.02,
            "{name}: the corpus needs 2 % gain error"
        );
        let f = play(&scenario, &NodeConfig::default(), name);
        eprintln!("{name}: {}", f.summary());
        all.add(f);
    }
    eprintln!("corpus: {}", all.summary());
    assert!(all.total >= 300, "only {} episodes", all.total);
    assert_eq!(all.kinds.len(), 9, "all nine commands: {:?}", all.kinds);
    assert!(
        noise_levels.len() >= 3,
        "three noise levels: {noise_levels:?}"
    );
    assert!(all.palms >= 30, "palm pushes: {}", all.palms);
    all.assert_targets();
}

/// The sample rates recognition must work at alike.
const RATES_HZ: [f64; 5] = [250.0, 500.0, 1000.0, 2000.0, 8000.0];

/// The sensors' noise, 1-sigma per channel (the median channel's), N.
const NOISE_N: [f64; 4] = [0.01, 0.02, 0.03, 0.05];

/// From the quietest channel to the noisiest.
const NOISE_SPREAD: f64 = 3.0;

#[test]
fn real_sensors_are_recognised_at_every_rate_layout_and_noise() {
    let base = corpus_file("real-sensors.toml");
    assert!(base.jitter >= 0.2 && base.missing >= 0.01);
    assert!(base.sensors.drift_n_per_s >= 0.25 / 60.0);
    let runs: Vec<(f64, f64, &'static str, NodeConfig)> = RATES_HZ
        .iter()
        .flat_map(|&rate| {
            NOISE_N.iter().flat_map(move |&noise| {
                layouts()
                    .into_iter()
                    .map(move |(name, config)| (rate, noise, name, config))
            })
        })
        .collect();
    // Two at a time: the runs are independent.
    let results: Vec<(String, Figures)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|k| {
                let (runs, base) = (&runs, &base);
                s.spawn(move || {
                    runs.iter()
                        .skip(k)
                        .step_by(2)
                        .map(|(rate, noise, layout, config)| {
                            let mut scenario = Scenario {
                                rate_hz: *rate,
                                ..base.clone()
                            };
                            scenario.sensors.noise_n = *noise;
                            scenario.sensors.noise_spread = NOISE_SPREAD;
                            let label = format!("{layout} at {rate} Hz, {noise} N");
                            let f = play(&scenario, config, &label);
                            (label, f)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let mut all = Figures::default();
    for (label, f) in results {
        eprintln!("{label}: {}", f.summary());
        all.add(f);
    }
    eprintln!("real sensors: {}", all.summary());
    assert_eq!(all.kinds.len(), 9, "all nine commands: {:?}", all.kinds);
    all.assert_targets();
}

/// The ends of the range the node must work on with the default
/// configuration: sensors of 0.002 N and of 0.1 N a channel, at 250 Hz,
/// 1 kHz and 8 kHz, on every layout. Every stop is made and none is false;
/// at 0.1 N (the force 0.17 N per axis on three sensors) light touches are
/// lost at low rates, so the share exactly right is only printed there,
/// and a slap is stopped within 5 ms (the rate's fit lengthens, see
/// `haptic_core::reflex`).
#[test]
fn the_quietest_and_the_noisiest_sensors_tare_recognise_and_stop() {
    let base = corpus_file("real-sensors.toml");
    for noise in [0.002, 0.1] {
        let mut all = Figures::default();
        for rate in [250.0, 1000.0, 8000.0] {
            for (name, config) in layouts() {
                let mut scenario = Scenario {
                    rate_hz: rate,
                    ..base.clone()
                };
                scenario.sensors.noise_n = noise;
                let label = format!("{name} at {rate} Hz, {noise} N");
                let f = play(&scenario, &config, &label);
                eprintln!("{label}: {}", f.summary());
                all.add(f);
            }
        }
        eprintln!("{noise} N: {}", all.summary());
        assert_eq!(all.false_stops, 0, "{noise} N: false stops");
        assert_eq!(all.outside, 0, "{noise} N: commands outside touches");
        assert_eq!(all.missed_stops, 0, "{noise} N: emergencies not stopped");
        assert_eq!(all.late_overloads, 0, "{noise} N: overloads past 35 N");
        if noise < 0.01 {
            all.assert_targets();
        } else {
            assert!(all.slowest_slap_ms <= 5.0, "{noise} N: {}", all.summary());
            assert!(all.rate() >= 0.8, "{noise} N: {}", all.summary());
        }
    }
}
