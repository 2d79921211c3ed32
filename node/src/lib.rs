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
pub mod replay;
pub mod runtime;
