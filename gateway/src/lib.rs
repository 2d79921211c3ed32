//! The haptic gateway: maps gesture commands of every robot onto goals in the
//! shared workspace and serves the HTTP API.
//!
//! # Layout
//! - [`workspace`]: territories and approach levels, the paper's mapping of
//!   gestures onto goals, and arbitration. Pure.
//! - [`robots`]: every robot's state machine (presence, place, goal) and the
//!   actions each event calls for. Pure.
//!
//! - [`config`]: the typed `config/gateway.toml`.
//! - [`runtime`]: the Zenoh side: presence, commands to goals, events.
//!
//! - [`history`]: the event history in SQLite.
//! - [`http`]: the HTTP API (axum) and its one error type.
//! - [`sse`]: Server-Sent Events for many clients: frames formatted once,
//!   a burst in one write, one keep-alive for all.
//! - [`store`]: the shared configuration, versioned and written atomically.
//! - [`live`]: a robot's live view (force, contacts, commands, pose),
//!   decimated for browsers. Pure.
//! - [`dashboard`]: the workstation page, embedded, served at `/`.

pub mod config;
pub mod dashboard;
pub mod history;
pub mod http;
pub mod live;
pub mod robots;
pub mod runtime;
pub mod sse;
pub mod store;
pub mod workspace;
