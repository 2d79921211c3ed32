//! The haptic armor's sensing core and the robot node around it.
//!
//! # Layout
//! Pure core (time and data in, no clock, no socket, no async):
//! - [`shell`]: the convex shell as surfaces `f_k(P) <= 0` (paper eq. 6).
//! - [`sensors`]: readings of N three-axis sensors or one six-axis sensor to
//!   the wrench at the standard point (eqs. 1-2), and its noise.
//! - [`compensation`]: the shell's weight and inertia, and the tare.
//! - [`contact`]: line of action intersected with the shell (eqs. 3-6),
//!   with the point's uncertainty.
//! - [`recognition`]: the command flowchart (Fig. 7) as a state machine.
//! - [`pipeline`]: one sample through all of the above.
//! - [`sim`]: the simulated armor: scripted touches to sensor loads.
//!
//! Configuration and file formats:
//! - [`config`]: `config/node.toml`, typed and validated.
//! - [`trace`]: the replay CSV format; [`replay`]: trace in, JSON lines out.

pub mod arm;
pub mod compensation;
pub mod config;
pub mod contact;
pub mod control;
pub mod faults;
pub mod math;
pub mod pipeline;
pub mod recognition;
pub mod replay;
pub mod rng;
pub mod runtime;
pub mod sensors;
pub mod shell;
pub mod sim;
pub mod trace;
