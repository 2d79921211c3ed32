//! What the gateway hears from the robots, decoded once into typed
//! messages. The robot a message is about is the one its key names: a
//! payload that says it is another robot is refused, never believed.

use haptic_proto::keys::{self, Leaf};
use haptic_proto::msg::{
    self, CommandEvent, ContactEvent, EmergencyEvent, GoalStatus, Header, RobotState, WrenchEvent,
};

/// The leaves the gateway subscribes to on every robot, highest priority
/// first: what the key table says a gateway receives ([`decode`] reads
/// each of them, a test checks).
pub fn subscribed() -> Vec<Leaf> {
    keys::Party::Gateway.receives()
}

/// One decoded message from a robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Inbound {
    /// Its node's liveliness token appeared (`online`) or vanished.
    Presence {
        robot: String,
        online: bool,
    },
    State(Box<RobotState>),
    Contact(ContactEvent),
    Wrench(WrenchEvent),
    Command(CommandEvent),
    Emergency(EmergencyEvent),
    GoalStatus(GoalStatus),
}

impl Inbound {
    /// Whether the message is telemetry, which may be dropped under load
    /// (states, contacts, wrenches), rather than an event that must not be.
    pub fn is_telemetry(&self) -> bool {
        matches!(
            self,
            Inbound::State(_) | Inbound::Contact(_) | Inbound::Wrench(_)
        )
    }
}

/// Why a sample was not taken.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InboundError {
    #[error("`{0}` is not a robot key the gateway reads")]
    Key(String),
    #[error("{0}")]
    Payload(String),
    #[error("the payload on {key} says it is from robot `{claimed}`: refused")]
    Spoofed { key: String, claimed: String },
}

/// Reads a `T` from `payload`, refused unless its header names the robot
/// of its key.
fn read<T: msg::Payload>(
    key: &str,
    id: &str,
    payload: &[u8],
    header: fn(&T) -> &Header,
) -> Result<T, InboundError> {
    let m: T = msg::decode(payload).map_err(|e| InboundError::Payload(e.to_string()))?;
    let claimed = &header(&m).robot;
    if claimed != id {
        return Err(InboundError::Spoofed {
            key: key.to_owned(),
            claimed: claimed.clone(),
        });
    }
    Ok(m)
}

/// Decodes a sample put on `key`.
pub fn decode(key: &str, payload: &[u8]) -> Result<Inbound, InboundError> {
    let (id, leaf) = Leaf::parse(key).ok_or_else(|| InboundError::Key(key.to_owned()))?;
    Ok(match leaf {
        Leaf::State => Inbound::State(Box::new(read(key, id, payload, |m: &RobotState| {
            &m.header
        })?)),
        Leaf::Contact => Inbound::Contact(read(key, id, payload, |m: &ContactEvent| &m.header)?),
        Leaf::Wrench => Inbound::Wrench(read(key, id, payload, |m: &WrenchEvent| &m.header)?),
        Leaf::Command => Inbound::Command(read(key, id, payload, |m: &CommandEvent| &m.header)?),
        Leaf::Emergency => {
            Inbound::Emergency(read(key, id, payload, |m: &EmergencyEvent| &m.header)?)
        }
        Leaf::GoalStatus => {
            Inbound::GoalStatus(read(key, id, payload, |m: &GoalStatus| &m.header)?)
        }
        _ => return Err(InboundError::Key(key.to_owned())),
    })
}

/// A liveliness token appeared or vanished on `key`.
pub fn presence(key: &str, online: bool) -> Result<Inbound, InboundError> {
    match Leaf::parse(key) {
        Some((id, Leaf::Alive)) => Ok(Inbound::Presence {
            robot: id.to_owned(),
            online,
        }),
        _ => Err(InboundError::Key(key.to_owned())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_proto::msg::{GoalState, Recognized};
    use haptic_proto::{Command, SCHEMA_VERSION};

    /// A command's bytes as any publisher could put them (not checked on
    /// the way out: the decoder under test does the checking).
    fn command(robot: &str) -> Vec<u8> {
        serde_json::to_vec(&CommandEvent {
            header: Header::new(robot, 1, 0.0),
            recognized: Recognized {
                command: Command::MoveLeft,
                cause: None,
                force_norm_n: 1.0,
                force_rate_n_per_s: 0.0,
                direction: None,
                speed_mps: None,
                start_m: None,
                stroke_length_m: None,
                gesture: None,
                area_margin_m: None,
                area_margin_sigma_m: None,
            },
        })
        .unwrap()
    }

    #[test]
    fn every_leaf_a_gateway_receives_is_decoded() {
        for leaf in subscribed() {
            // Not a key it does not read: a payload it could not parse.
            let err = decode(&leaf.of("arm-1"), b"{}").unwrap_err();
            assert!(!matches!(err, InboundError::Key(_)), "{leaf:?}: {err}");
        }
        let err = decode(&Leaf::Goal.of("arm-1"), b"{}").unwrap_err();
        assert!(matches!(err, InboundError::Key(_)), "{err}");
    }

    #[test]
    fn the_key_says_who_and_a_payload_naming_another_robot_is_refused() {
        let key = keys::command("robot-1");
        assert!(
            matches!(decode(&key, &command("robot-1")), Ok(Inbound::Command(c)) if c.header.robot == "robot-1")
        );
        let err = decode(&key, &command("robot-2")).unwrap_err();
        assert_eq!(
            err,
            InboundError::Spoofed {
                key: key.clone(),
                claimed: "robot-2".into()
            }
        );
        // An id that is not a key chunk is not a robot at all.
        assert!(matches!(
            decode("haptic/v1/robot/a*b/command", &command("a*b")),
            Err(InboundError::Key(_))
        ));
        assert!(matches!(
            presence(&keys::robot_alive("arm-2"), true),
            Ok(Inbound::Presence { robot, online: true }) if robot == "arm-2"
        ));
    }

    #[test]
    fn a_payload_of_another_shape_or_version_is_refused_with_the_reason() {
        let err = decode(&keys::goal_status("a"), b"{\"schema\":1}").unwrap_err();
        assert!(err.to_string().contains("GoalStatus"), "{err}");
        let status = GoalStatus {
            header: Header::new("a", 1, 0.0),
            goal_id: "g".into(),
            source: "gw".into(),
            state: GoalState::Reached,
            reason: None,
        };
        let ok = decode(&keys::goal_status("a"), &msg::encode(&status).unwrap());
        assert!(matches!(ok, Ok(Inbound::GoalStatus(_))));
        assert_eq!(status.header.schema, SCHEMA_VERSION);
        assert!(matches!(
            decode(&keys::goal("a"), b"{}"),
            Err(InboundError::Key(_))
        ));
    }
}
