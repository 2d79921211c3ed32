//! The haptic armor's sensing and recognition core: pure functions of time
//! and data, with no clock, no socket, no async runtime and no logging
//! (Cargo enforces it: this crate depends on none of them).
//!
//! # Layout
//! - [`shell`]: the convex shell as surfaces `f_k(P) <= 0` (paper eq. 6).
//! - [`sensors`]: readings of N three-axis sensors or one six-axis sensor to
//!   the wrench at the standard point (eqs. 1-2), and its noise.
//! - [`compensation`]: the shell's weight and inertia, and the tare.
//! - [`calibration`]: each sensor's gain and cross-talk from a session of
//!   known loads.
//! - [`contact`]: line of action intersected with the shell (eqs. 3-6),
//!   with the point's uncertainty.
//! - [`recognition`]: the command flowchart (Fig. 7) as a state machine.
//! - [`pipeline`]: one sample through all of the above.
//! - [`faults`]: sensor faults (silence, frozen, NaN/inf, saturation).
//! - [`sim`]: the simulated armor (scripted touches to sensor loads) and
//!   scenarios with their ground truth.
//! - [`config`]: `config/node.toml`, typed and validated into the objects
//!   above.
//! - [`trace`]: the replay CSV format.
//! - [`math`], [`rng`]: small shared pieces (nalgebra aliases, a seeded
//!   generator).

pub mod calibration;
pub mod compensation;
pub mod config;
pub mod contact;
pub mod faults;
pub mod health;
pub mod math;
pub mod monitor;
pub mod netft;
pub mod pipeline;
pub mod recognition;
pub mod reflex;
pub mod rng;
pub mod sensors;
pub mod shell;
pub mod sim;
pub mod trace;
