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
//! - [`inbound`]: every robot's messages decoded once into typed messages,
//!   identity from the key.
//! - [`outbound`]: the [`cell::RobotLink`] over Zenoh: goals, touches,
//!   resets and configuration pushes, each request on its own with its own
//!   deadline.
//! - [`history`]: the event history in SQLite: one writer thread, reads off
//!   the async workers, failures reported and survived.
//! - [`store`]: the shared configuration, versioned and written atomically.
//! - [`people`]: people's tokens (hashed) and roles, for the HTTP API.
//! - [`http`]: the HTTP API (axum), its one error type, its OpenAPI document.
//! - [`sse`]: Server-Sent Events for many clients: frames formatted once,
//!   a burst in one write, one keep-alive for all.
//! - [`dashboard`]: the workstation page, embedded, served at `/`.
//! - [`foxglove`]: the live Foxglove view (WebSocket), when configured.
//! - [`ros2`]: goals as ROS 2 poses, for robots a ROS motion stack drives.
//! - [`config`]: `config/gateway.toml`, declared and validated.
//! - [`runtime`]: the wiring and the gateway's lifetime.

pub mod cell;
pub mod config;
pub mod dashboard;
pub mod foxglove;
pub mod history;
pub mod http;
pub mod inbound;
pub mod live;
pub mod outbound;
pub mod people;
pub mod robots;
pub mod ros2;
pub mod runtime;
pub mod sse;
pub mod store;
pub mod workspace;
