//! The integration tests, as one binary. What each module tests is listed
//! once, in ARCHITECTURE.md's codemap (`tests/`), which the `tidy` test
//! keeps complete; what they share is in `support` (the test modules never
//! import each other).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod accuracy;
mod browser;
mod cli;
mod client;
mod corpus;
mod failover;
mod foxglove;
mod gateway;
mod gestures;
mod hosts;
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
mod tidy;
mod tls;
