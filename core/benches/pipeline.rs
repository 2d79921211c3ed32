//! Per-sample cost of the sensing core.
//!
//! `cargo bench -p haptic-core --bench pipeline`. Each benchmark counts
//! samples, so divan reports the time per sample and samples per second.
//! Figures and the machine they were measured on are in docs/performance.md.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use divan::Bencher;
use divan::counter::ItemsCount;
use haptic_core::config::{NodeConfig, NodeSetup};
use haptic_core::pipeline::{Motion, Pipeline};
use haptic_core::sim::scenario::Scenario;

fn main() {
    divan::main();
}

/// A scenario where the shell is touched most of the time.
const TOUCHED: &str = include_str!("../../scenarios/bench-touched.toml");

/// An untouched shell: the sensing loop's common case.
const UNTOUCHED: &str = "lead_in_s = 5.0\n";

/// The curved shell shipped as an example configuration.
const CURVED: &str = include_str!("../../config/curved-shell.toml");

const SIX_AXIS: &str = r#"
[sensors]
three_axis = []
[sensors.six_axis]
position_m = [0.0, 0.0, -0.03]
torque_noise_nm = 0.002
"#;

fn setup(config: &str) -> NodeSetup {
    NodeConfig::from_toml(config, "bench")
        .unwrap()
        .validate()
        .unwrap()
}

/// Simulated samples: (t, readings) flattened.
fn samples(setup: &NodeSetup, scenario: &str) -> (Vec<f64>, Vec<f64>, usize) {
    let sim = Scenario::from_toml(scenario, "bench")
        .unwrap()
        .plan(setup)
        .unwrap();
    let channels = sim.channels();
    let (mut ts, mut rs) = (Vec::new(), Vec::new());
    sim.run(|t, r| {
        ts.push(t);
        rs.extend_from_slice(r);
    });
    (ts, rs, channels)
}

fn bench_pipeline(bencher: Bencher<'_, '_>, config: &str, scenario: &str) {
    let setup = setup(config);
    let (ts, rs, channels) = samples(&setup, scenario);
    let pipeline = Pipeline::new(setup);
    let motion = Motion::at_rest();
    bencher
        .counter(ItemsCount::new(ts.len()))
        .with_inputs(|| pipeline.clone())
        .bench_local_values(|mut p| {
            let mut commands = 0usize;
            for (t, r) in ts.iter().zip(rs.chunks_exact(channels)) {
                let out = p.process(*t, r, &motion);
                commands += usize::from(out.step.command.is_some());
            }
            divan::black_box(commands)
        });
}

/// The default armor (box, three 3-axis sensors), shell touched.
#[divan::bench]
fn sample_touched(bencher: Bencher<'_, '_>) {
    bench_pipeline(bencher, "", TOUCHED);
}

/// The default armor, shell untouched.
#[divan::bench]
fn sample_untouched(bencher: Bencher<'_, '_>) {
    bench_pipeline(bencher, "", UNTOUCHED);
}

/// The noise estimator alone, on the same touched samples: what measuring
/// the sensors' noise adds to every sample (the monitor runs inside the
/// pipeline above; this is its share, side by side in the same run).
#[divan::bench]
fn noise_estimator_touched(bencher: Bencher<'_, '_>) {
    let setup = setup("");
    let (ts, rs, channels) = samples(&setup, TOUCHED);
    let monitor = haptic_core::monitor::SensorMonitor::new(
        setup.solver.block_maps(),
        &vec![0.02; channels],
        setup.tare.window_s,
    );
    let gravity = Motion::at_rest().gravity;
    bencher
        .counter(ItemsCount::new(ts.len()))
        .with_inputs(|| monitor.clone())
        .bench_local_values(|mut m| {
            let mut windows = 0usize;
            for (t, r) in ts.iter().zip(rs.chunks_exact(channels)) {
                windows += usize::from(m.push(*t, r, true, &gravity));
            }
            divan::black_box(windows)
        });
}

/// One six-axis force/torque sensor instead of three 3-axis ones.
#[divan::bench]
fn sample_touched_six_axis(bencher: Bencher<'_, '_>) {
    bench_pipeline(bencher, SIX_AXIS, TOUCHED);
}

/// Touches on the curved shell: presses on the dome and the barrel, a
/// stroke on the flat top.
const CURVED_TOUCHED: &str = r#"
seed = 6
lead_in_s = 0.4
gap_s = 0.05
[[episode]]
kind = "press"
point_m = [0.08, 0.0, 0.09]
force_n = 4.0
[[episode]]
kind = "press"
point_m = [-0.09, 0.01, 0.08321]
force_n = 6.0
palm_radius_m = 0.02
[[episode]]
kind = "stroke"
from_m = [0.0, 0.0, 0.10]
to_m = [0.04, 0.0, 0.10]
[[episode]]
kind = "press"
point_m = [0.0, 0.06, 0.05]
force_n = 3.0
"#;

/// A curved shell: box, dome and barrel.
#[divan::bench]
fn sample_touched_curved_shell(bencher: Bencher<'_, '_>) {
    bench_pipeline(bencher, CURVED, CURVED_TOUCHED);
}

/// Cost against the number of three-axis sensors (in a ring under the shell).
#[divan::bench(args = [3, 6, 12, 24])]
fn sample_touched_sensors(bencher: Bencher<'_, '_>, n: usize) {
    let mut config = String::new();
    for k in 0..n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        config.push_str(&format!(
            "[[sensors.three_axis]]\nposition_m = [{}, {}, 0.0]\n",
            0.08 * a.cos(),
            0.045 * a.sin()
        ));
    }
    bench_pipeline(bencher, &config, TOUCHED);
}

/// Cost against the number of shell surfaces: the box with its vertical
/// edges bevelled by extra planes.
#[divan::bench(args = [6, 10, 18, 34])]
fn sample_touched_surfaces(bencher: Bencher<'_, '_>, n: usize) {
    let mut config = String::from(
        "[[armor.surfaces]]\nkind = \"box\"\nmin_m = [-0.1, -0.0505, 0.0]\nmax_m = [0.1, 0.0505, 0.107]\n",
    );
    // Each extra plane cuts a sliver off one of the four vertical edges.
    for k in 0..(n - 6) {
        let corner = k % 4;
        let (sx, sy) = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)][corner];
        let tilt = 0.35 + 0.3 * (k / 4) as f64 / ((n - 6) / 4).max(1) as f64;
        let (nx, ny) = (sx * tilt, sy * (1.0 - tilt));
        let norm = f64::hypot(nx, ny);
        let offset = (0.0999 * nx.abs() + 0.0504 * ny.abs()) / norm;
        config.push_str(&format!(
            "[[armor.surfaces]]\nkind = \"plane\"\nname = \"bevel{k}\"\nnormal = [{}, {}, 0.0]\noffset_m = {offset}\n",
            nx / norm,
            ny / norm
        ));
    }
    // Finger pushes only: palms need more room than the bevels leave.
    bench_pipeline(
        bencher,
        &config,
        &TOUCHED.replace("palm_fraction = 0.5", "palm_fraction = 0.0"),
    );
}
