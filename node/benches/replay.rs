//! Throughput of `haptic-node replay` end to end: CSV parsed, pipeline
//! run, JSON lines written.
//!
//! `cargo bench -p haptic-node --bench replay`. Each benchmark counts
//! samples, so divan reports samples per second. Figures and the machine
//! they were measured on are in docs/performance.md.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use divan::Bencher;
use divan::counter::ItemsCount;
use haptic_core::config::NodeConfig;
use haptic_core::sim::scenario::Scenario;
use haptic_core::trace::TraceWriter;

fn main() {
    divan::main();
}

/// A scenario where the shell is touched most of the time.
const TOUCHED: &str = include_str!("../../scenarios/bench-touched.toml");

/// An untouched shell: the sensing loop's common case.
const UNTOUCHED: &str = "lead_in_s = 5.0\n";

/// `replay` end to end: CSV parsed, pipeline run, JSON lines written.
#[divan::bench(args = ["touched", "untouched"])]
fn replay_end_to_end(bencher: Bencher<'_, '_>, which: &str) {
    let setup = NodeConfig::default().validate().unwrap();
    let scenario = if which == "touched" {
        TOUCHED
    } else {
        UNTOUCHED
    };
    let sim = Scenario::from_toml(scenario, "bench")
        .unwrap()
        .plan(&setup)
        .unwrap();
    let channels = sim.channels();
    let (mut ts, mut rs) = (Vec::new(), Vec::new());
    sim.run(|t, r| {
        ts.push(t);
        rs.extend_from_slice(r);
    });
    // The scenario ten times over (a 50 s trace), so that setting up the
    // pipeline is not part of the figure.
    const REPEATS: usize = 10;
    let span = ts.last().copied().unwrap_or(0.0) + 0.001;
    let mut writer = TraceWriter::new(Vec::new(), channels, false).unwrap();
    for k in 0..REPEATS {
        for (t, r) in ts.iter().zip(rs.chunks_exact(channels)) {
            writer.row(*t + k as f64 * span, r).unwrap();
        }
    }
    let csv = writer.finish().unwrap();
    bencher
        .counter(ItemsCount::new(ts.len() * REPEATS))
        .with_inputs(|| setup.clone())
        .bench_local_values(|s| {
            haptic_node::replay::replay(s, csv.as_slice(), std::io::sink()).unwrap()
        });
}
