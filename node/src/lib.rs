//! The robot node around the sensing core: the node's brain per tick
//! ([`control`]), the arm ([`arm`]), the live runtime with its 1 kHz
//! sensing loop and its Zenoh session ([`runtime`]), and offline replay of
//! recorded traces ([`replay`]).
//!
//! # Layout
//! - [`control`]: safety reflex, force following, goals and their deadman,
//!   the events to publish. Pure: time and data in, events out.
//! - [`arm`]: the `Arm` trait and the kinematic simulated arm. Pure.
//! - [`replay`]: a trace in, JSON lines out (three threads).
//! - [`runtime`]: the only I/O of the live node: the sensing thread, its
//!   sources, and the Zenoh publishers, subscribers and queryables.

pub mod arm;
pub mod control;
pub mod mcap;
pub mod replay;
pub mod ros2;
pub mod runtime;

use haptic_core::calibration::Calibration;
use haptic_core::config::{NodeConfig, NodeSetup};

/// Validates `config` and applies the calibration its
/// `node.calibration_file` names (read here, with the node's other files;
/// the core parses and checks it).
pub fn load_setup(
    config: &NodeConfig,
) -> Result<(NodeSetup, Option<Calibration>), runtime::NodeError> {
    let mut setup = config.validate()?;
    let Some(path) = &config.node.calibration_file else {
        return Ok((setup, None));
    };
    let text = std::fs::read_to_string(path).map_err(|source| runtime::NodeError::Io {
        what: format!("reading the calibration {path}"),
        source,
    })?;
    let calibration = Calibration::from_toml(&text, path, setup.solver.channels())
        .map_err(|e| runtime::NodeError::Setup(format!("node.calibration_file: {e}")))?;
    calibration
        .apply(&mut setup)
        .map_err(|e| runtime::NodeError::Setup(format!("node.calibration_file {path}: {e}")))?;
    Ok((setup, Some(calibration)))
}
