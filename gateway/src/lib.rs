//! The haptic gateway: maps gesture commands of every robot onto goals in the
//! shared workspace, keeps the event history and serves the HTTP API and
//! the dashboard.
//!
//! # Layout
//! Pure (time and data in, actions out):
//! - [`workspace`]: territories and approach levels, the paper's mapping of
//!   gestures onto goals, and arbitration.
//! - [`robots`]: every robot's state machine (presence, place, goal):
//!   [`robots::RobotBook::handle`] takes one decoded message and the time and
//!   returns the actions it calls for.
//! - [`places`]: places taught by guiding a robot there, and what every
//!   configuration write does to them (records kept, reach checked).
//! - [`witness`]: a robot's presence from its own states, when its
//!   liveliness token does not reach this gateway (a gap in Zenoh's
//!   routing after a quick restart).
//! - [`live`]: a robot's live view (force, contacts, commands, pose),
//!   decimated for browsers.
//! - [`foxglove::view`]: what a robot looks like in Foxglove (JSON views with
//!   their schemas, the scene of the shell, the contact and the force).
//!
//! The service core:
//! - [`cell`]: what a goal, a reset, a touch and a configuration push do to
//!   the cell, apart from how they arrive (HTTP, the dispatch) and how they
//!   reach a robot (a [`cell::RobotLink`]).
//!
//! The shell around them:
//! - [`http`]: the HTTP API (axum), its one error type, its OpenAPI document.
//! - [`people`]: people's tokens (hashed) and roles, for the HTTP API.
//! - [`dashboard`]: the workstation page, embedded, served at `/`.
//! - [`foxglove`]: the live Foxglove view (WebSocket), when configured.
//! - [`config`]: `config/gateway.toml`, declared and validated.
//! - [`runtime`]: the I/O and the gateway's lifetime
//!   ([`runtime::Gateway::start`] then [`runtime::Gateway::serve`]):
//!   - [`runtime::inbound`]: every robot's messages decoded once into typed
//!     messages, identity from the key;
//!   - [`runtime::outbound`]: the [`cell::RobotLink`] over Zenoh: goals,
//!     touches, resets and configuration pushes, each request on its own
//!     with its own deadline;
//!   - [`runtime::history`]: the event history in SQLite: one writer
//!     thread, reads off the async workers, failures reported and survived;
//!   - [`runtime::store`]: the shared configuration, versioned and written
//!     atomically;
//!   - [`runtime::sse`]: Server-Sent Events for many clients: frames
//!     formatted once, a burst in one write, one keep-alive for all;
//!   - [`runtime::ros2`]: goals as ROS 2 poses, for robots a ROS motion
//!     stack drives.

pub mod cell;
pub mod config;
pub mod dashboard;
pub mod foxglove;
pub mod http;
pub mod lease;
pub mod live;
pub mod people;
pub mod places;
pub mod robots;
pub mod runtime;
pub mod witness;
pub mod workspace;
