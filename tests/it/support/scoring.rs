//! Scoring recognised commands against a scenario's ground truth.

use haptic_core::config::NodeSetup;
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

/// Simulates a scenario and runs every sample through a fresh pipeline,
/// handing each output to `each`.
pub fn simulate_and_run(
    scenario: &Scenario,
    setup: &NodeSetup,
    mut each: impl FnMut(f64, &Output),
) -> Truth {
    let sim = scenario.plan(setup).unwrap();
    let mut pipeline = Pipeline::new(setup.clone());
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

/// Commands recognised before the first episode's window.
pub fn before_first(truth: &Truth, decided: &[Decided]) -> usize {
    let first = truth
        .episodes
        .first()
        .map_or(f64::INFINITY, |e| e.t_start - 0.05);
    decided.iter().filter(|d| d.t < first).count()
}
