//! Scoring recognised commands against a scenario's ground truth.

use haptic_core::config::{NodeConfig, NodeSetup, SixAxisConfig};
use haptic_core::pipeline::{Motion, Output, Pipeline};
use haptic_core::sim::scenario::{EpisodeTruth, Scenario, Truth};
use haptic_proto::Command;

/// A recognised command at a time, as the scorer sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decided {
    pub t: f64,
    pub command: Command,
    pub force_n: f64,
}

/// The sensor layouts recognition must work on alike: the paper's three
/// three-axis sensors, the same sensors mounted rotated (each its own
/// roll, pitch and yaw), and one six-axis sensor below the shell
/// (`config/six-axis.toml`).
pub fn layouts() -> Vec<(&'static str, NodeConfig)> {
    let mut rotated = NodeConfig::default();
    let rpy = [[0.35, -0.25, 1.2], [-0.4, 0.3, -2.1], [0.15, 0.5, 2.9]];
    for (s, r) in rotated.sensors.three_axis.iter_mut().zip(rpy) {
        s.rotation_rpy_rad = r;
    }
    let mut six = NodeConfig::default();
    six.sensors.three_axis.clear();
    six.sensors.six_axis = Some(SixAxisConfig::default());
    vec![
        ("default", NodeConfig::default()),
        ("rotated", rotated),
        ("six-axis", six),
    ]
}

/// `config` validated (never told the noise of the scenario's sensors: the
/// node measures it).
pub fn setup_for(config: &NodeConfig) -> NodeSetup {
    config.validate().unwrap()
}

/// Simulates a scenario and runs every sample through a fresh pipeline
/// configured by `config`, handing each output to `each`.
pub fn simulate_and_run(
    scenario: &Scenario,
    config: &NodeConfig,
    each: impl FnMut(f64, &Output),
) -> Truth {
    simulate_and_run_on(scenario, setup_for(config), each)
}

/// The same on a prepared setup (a calibrated one, say).
pub fn simulate_and_run_on(
    scenario: &Scenario,
    setup: NodeSetup,
    mut each: impl FnMut(f64, &Output),
) -> Truth {
    let sim = scenario.plan(&setup).unwrap();
    let mut pipeline = Pipeline::new(setup);
    sim.run(|t, r| {
        let out = pipeline.process(t, r, &Motion::at_rest());
        each(t, &out);
    })
}

/// One episode's verdict.
#[derive(Debug)]
pub struct Verdict<'a> {
    pub episode: &'a EpisodeTruth,
    pub got: Vec<&'a Decided>,
}

impl Verdict<'_> {
    pub fn exact(&self) -> bool {
        self.got
            .iter()
            .map(|d| d.command)
            .eq(self.episode.expected.iter().copied())
    }

    pub fn emergency(&self) -> Option<&Decided> {
        self.got
            .iter()
            .copied()
            .find(|d| d.command == Command::EmergencyStop)
    }
}

/// Assigns each command to the episode whose window holds it: from 50 ms
/// before the episode's first force to 50 ms before the next one's.
pub fn score<'a>(truth: &'a Truth, decided: &'a [Decided]) -> Vec<Verdict<'a>> {
    let eps = &truth.episodes;
    eps.iter()
        .enumerate()
        .map(|(i, e)| {
            let lo = e.t_start - 0.05;
            let hi = eps.get(i + 1).map_or(f64::INFINITY, |n| n.t_start - 0.05);
            Verdict {
                episode: e,
                got: decided.iter().filter(|d| d.t >= lo && d.t < hi).collect(),
            }
        })
        .collect()
}
