//! The integration tests, as one binary (see ARCHITECTURE.md).
//!
//! - `corpus`: the labelled corpus in `tests/corpus/` scored end to end.
//! - `accuracy`: contact accuracy on presses, as in the paper's Table I.
//! - `roundtrip`: random contacts to sensor loads and back.
//! - `cli`: the `haptic-node` binary, exactly as an outside tool drives it.
//! - `browser`: the dashboard in headless chromium over WebDriver.
//! - `node`, `gateway`, `http`: the node and the gateway in-process on real
//!   Zenoh sessions and real HTTP.
//! - `system`: the deployed topology, processes and all.
//! - `foxglove`: the gateway's Foxglove view, by a plain WebSocket client.
//! - `ros2`: the ROS 2 message hashes and CDR against Python's rosbags.
//! - `schemathesis`: the HTTP API against its OpenAPI document, by
//!   schemathesis.
//!
//! What they share is in `support` (the test modules never import each
//! other).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod accuracy;
mod browser;
mod cli;
mod client;
mod corpus;
mod foxglove;
mod gateway;
mod gestures;
mod http;
mod netft;
mod node;
mod ros2;
mod roundtrip;
mod safety;
mod schemathesis;
mod sources;
mod support;
mod system;
