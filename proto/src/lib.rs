//! Wire vocabulary shared by every haptic component.
//!
//! # Layout
//! - [`Command`]: the paper's nine touch commands and taught gestures, named
//!   exactly as on the wire.
//! - [`EmergencyCause`], [`ContactFlag`], [`ContactPhase`]: the words that
//!   qualify contacts and emergencies in events.
//! - [`SCHEMA_VERSION`]: carried by every payload so that clients in any
//!   language can tell which shape they are reading.
//!
//! - [`ranges`]: the named ranges of the wire, one meaning per name (a leaf).
//! - [`keys`]: every Zenoh key expression, with its payload, publisher and
//!   consumers; [`msg`]: the JSON payloads, declared with
//!   [`payload!`](macro@crate::payload) ([`payload`](mod@crate::payload):
//!   the macro, the one encode/decode entry point); [`touch`]: virtual touches for simulated
//!   armor.
//! - [`config`]: the live sensing configuration a gateway shares with every
//!   robot, and the shared configuration document it serves; [`schema`]:
//!   how such documents are declared, checked against their documented
//!   ranges and described in JSON Schema.
//! - [`events`]: the gateway's history and event stream, one typed event
//!   per kind; [`api`]: the bodies of the gateway's HTTP API.
//! - [`health`]: what a node measures about its sensors and its tare.
//!
//! Everything here is plain serde data (JSON on the wire, snake_case names),
//! with no I/O.

// `haptic_proto::...` paths in macros' serde attributes resolve here too.
extern crate self as haptic_proto;

pub mod api;
pub mod config;
pub mod events;
pub mod health;
pub mod keys;
pub mod msg;
pub mod payload;
pub mod ranges;
pub mod ros2;
pub mod schema;
pub mod touch;

use serde::{Deserialize, Serialize};
use std::fmt;

#[doc(hidden)]
pub use utoipa as __utoipa;

/// Version of every JSON payload defined in this crate. Bumped on any change
/// that a reader written against the previous version could misread.
pub const SCHEMA_VERSION: u32 = 3;

/// A command recognized from touches on the haptic armor, in the paper's
/// priority order (emergency first, then force following, then strokes);
/// the derived ordering is that order.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// Stop now: force or force rate over its threshold.
    EmergencyStop,
    /// Follow a push towards -x (the person's left).
    FollowLeft,
    /// Follow a push towards +x (the person's right).
    FollowRight,
    /// Follow a push towards +z.
    FollowUp,
    /// Follow a push towards -z.
    FollowDown,
    /// Stroke towards -x on the gesture area: territory 1 to territory 2.
    MoveLeft,
    /// Stroke towards +x on the gesture area: territory 2 to territory 1.
    MoveRight,
    /// Stroke towards -y (the person): one approach level closer.
    GoForward,
    /// Stroke towards +y: one approach level further away.
    GoBackward,
    /// A gesture people taught (`POST /api/v1/gestures`): a stroke matching
    /// a taught template, named in the command's `gesture` field
    /// (`gesture:<name>`); the gateway maps it to the action taught with it.
    Gesture,
}

impl Command {
    /// The paper's nine commands, in priority order.
    pub const PAPER: [Command; 9] = [
        Command::EmergencyStop,
        Command::FollowLeft,
        Command::FollowRight,
        Command::FollowUp,
        Command::FollowDown,
        Command::MoveLeft,
        Command::MoveRight,
        Command::GoForward,
        Command::GoBackward,
    ];

    /// Every command: the paper's nine, then taught gestures.
    pub const ALL: [Command; 10] = {
        let mut all = [Command::Gesture; 10];
        let mut i = 0;
        while i < Command::PAPER.len() {
            all[i] = Command::PAPER[i];
            i += 1;
        }
        all
    };

    /// The wire name, e.g. `"follow_left"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Command::EmergencyStop => "emergency_stop",
            Command::FollowLeft => "follow_left",
            Command::FollowRight => "follow_right",
            Command::FollowUp => "follow_up",
            Command::FollowDown => "follow_down",
            Command::MoveLeft => "move_left",
            Command::MoveRight => "move_right",
            Command::GoForward => "go_forward",
            Command::GoBackward => "go_backward",
            Command::Gesture => "gesture",
        }
    }

    /// Parses a wire name; `None` for anything else.
    pub fn from_name(name: &str) -> Option<Command> {
        Command::ALL.into_iter().find(|c| c.as_str() == name)
    }

    /// The command class of the paper's command design algorithm.
    pub fn class(self) -> CommandClass {
        match self {
            Command::EmergencyStop => CommandClass::Emergency,
            Command::FollowLeft
            | Command::FollowRight
            | Command::FollowUp
            | Command::FollowDown => CommandClass::ForceFollowing,
            Command::MoveLeft
            | Command::MoveRight
            | Command::GoForward
            | Command::GoBackward
            | Command::Gesture => CommandClass::Gesture,
        }
    }

    /// For a following command, the unit direction of motion in the armor
    /// frame (REP 103: x right, y away from the person, z up).
    pub fn follow_direction(self) -> Option<[f64; 3]> {
        match self {
            Command::FollowLeft => Some([-1.0, 0.0, 0.0]),
            Command::FollowRight => Some([1.0, 0.0, 0.0]),
            Command::FollowUp => Some([0.0, 0.0, 1.0]),
            Command::FollowDown => Some([0.0, 0.0, -1.0]),
            _ => None,
        }
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The three command classes, highest priority first.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum CommandClass {
    Emergency,
    ForceFollowing,
    Gesture,
}

/// Why an emergency stop was raised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EmergencyCause {
    /// |F| exceeded the force threshold.
    Force,
    /// |F| grew faster than the force-rate threshold (an impact or a slap).
    ForceRate,
    /// A sensor stopped answering, got stuck, saturated or read NaN/inf.
    SensorFault,
}

/// Phase of a contact within one touch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ContactPhase {
    Start,
    Update,
    End,
}

/// Qualifies a contact estimate. An estimate without flags is a clean
/// single-point contact whose line of action crosses a touchable surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ContactFlag {
    /// The line of action just missed the shell (noise, or a grazing push);
    /// the position is the nearest point of the shell to the line.
    OffShell,
    /// The force is too small for the position to mean anything; the
    /// position is the last good one, or absent.
    Weak,
    /// The moment has a large part that no single point force explains:
    /// several contact points, a palm, or a twisting finger.
    MultiContact,
    /// The located point is on a surface configured as not touchable.
    Untouchable,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_names_round_trip_through_json_and_from_name() {
        for c in Command::ALL {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.as_str()));
            let back: Command = serde_json::from_str(&json).unwrap();
            assert_eq!(back, c);
            assert_eq!(Command::from_name(c.as_str()), Some(c));
        }
        assert_eq!(Command::from_name("follow_sideways"), None);
    }

    #[test]
    fn classes_follow_the_paper_priority_order() {
        let classes: Vec<_> = Command::ALL.iter().map(|c| c.class()).collect();
        let mut sorted = classes.clone();
        sorted.sort();
        assert_eq!(classes, sorted, "ALL must be in priority order");
        assert_eq!(Command::EmergencyStop.class(), CommandClass::Emergency);
        assert_eq!(Command::GoBackward.class(), CommandClass::Gesture);
    }

    #[test]
    fn only_following_commands_have_a_direction() {
        for c in Command::ALL {
            assert_eq!(
                c.follow_direction().is_some(),
                c.class() == CommandClass::ForceFollowing
            );
        }
    }
}
