//! What the test modules share (they never import each other):
//! - [`scoring`]: simulate a scenario, run it through the pipeline, score it;
//! - [`procs`]: child processes of the built binaries;
//! - [`node`]: a node in-process and a workstation session on it;
//! - [`gateway`]: a gateway in-process, waiting on its events, and the
//!   one-line [`gateway::Cell`] of a gateway with a robot online;
//! - [`api`]: a typed client of the HTTP API;
//! - [`postgres`]: a private PostgreSQL cluster for a test;
//! - [`netft`]: a simulated Net F/T's lossy link;
//! - [`sse`]: a Server-Sent-Events reader;
//! - [`system`]: the deployed topology on loopback: a router, nodes and the
//!   gateway as processes, a Zenoh and an HTTP workstation.

pub mod api;
pub mod gateway;
pub mod netft;
pub mod netns;
pub mod node;
pub mod postgres;
pub mod procs;
pub mod scoring;
pub mod sse;
pub mod system;
pub mod webdriver;

use haptic_core::config::{NodeConfig, NodeSetup};
use std::path::PathBuf;

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn default_setup() -> NodeSetup {
    NodeConfig::default().validate().unwrap()
}

/// The sensor health a default node reports after a second on the
/// simulated armor (0.02 N of noise), with `records_lost` as given.
pub fn simulated_health(records_lost: Option<u64>) -> haptic_proto::health::SensorHealth {
    use haptic_core::pipeline::{Motion, Pipeline};
    let setup = default_setup();
    let mut armor = haptic_core::sim::SimArmor::new(
        setup.solver.layout().clone(),
        setup.mass,
        haptic_core::sim::SensorErrors::default(),
        1,
    );
    let mut p = Pipeline::new(setup);
    let mut r = vec![0.0; 9];
    for k in 0..1000 {
        let t = f64::from(k) * 1e-3;
        armor.readings(t, &[], &Motion::at_rest(), &mut r);
        p.process(t, &r, &Motion::at_rest());
    }
    haptic_core::health::assess(&p, 1.0, 200.0, records_lost, None)
}

/// Path of a workspace binary. The test command builds them first
/// (`cargo build --workspace --bins`, see README.md).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/it-<hash> -> target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).unwrap();
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} is missing: build the binaries first with `cargo build --workspace --bins` (README.md)",
        path.display()
    );
    path
}

/// schemathesis's command line, installed by `tests/setup.sh` in the same
/// Python environment.
pub fn schemathesis() -> PathBuf {
    let path = root().join("target/pyenv/bin/st");
    assert!(
        path.exists(),
        "{} is missing: run tests/setup.sh first (README.md's test command does)",
        path.display()
    );
    path
}

/// The Python with the official Zenoh client, made by
/// `tests/setup.sh` (the test command in README.md runs it).
pub fn python() -> PathBuf {
    let path = root().join("target/pyenv/bin/python");
    assert!(
        path.exists(),
        "{} is missing: run tests/setup.sh first (README.md's test command does)",
        path.display()
    );
    path
}

/// Every event a node published is in `events` once: no (robot, seq) twice
/// among the nodes' goal reports (each node running once in the test), and
/// some there.
pub fn each_node_report_once(events: &[haptic_proto::events::StoredEvent]) {
    let mut seen = std::collections::BTreeSet::new();
    for e in events {
        if let haptic_proto::events::EventDetail::Goal(g) = &e.event
            && let Some(seq) = g.seq
        {
            assert!(
                seen.insert((e.robot.clone(), seq)),
                "the node's goal report {seq} twice: {events:#?}"
            );
        }
    }
    assert!(!seen.is_empty(), "no goal report of the node: {events:#?}");
}
