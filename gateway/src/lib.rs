//! The haptic gateway: maps gesture commands of every robot onto goals in the
//! shared workspace and serves the HTTP API (issue 4).
//!
//! # Layout
//! - [`workspace`]: territories and approach levels, the paper's mapping of
//!   gestures onto goals, and arbitration. Pure.
//! - [`robots`]: every robot's state machine (presence, place, goal) and the
//!   actions each event calls for. Pure.
//!
//! The Zenoh runtime, the robots' state machines, the HTTP API and the
//! persistence are still to come (issue 4).

pub mod config;
pub mod robots;
pub mod workspace;
