//! Every Zenoh key expression of the system, built by one function each.
//!
//! All keys live under [`PREFIX`] (`haptic/v1`); a robot's keys have its id
//! as one chunk: `haptic/v1/robot/<id>/<leaf>`. Payloads are JSON (Zenoh
//! encoding `application/json`) of the types in [`crate::msg`], each carrying
//! [`crate::SCHEMA_VERSION`], so any Zenoh client in any language can use them.
//!
//! | key | kind | payload | publisher | consumers |
//! |---|---|---|---|---|
//! | `robot/<id>/contact` | put | [`ContactEvent`](crate::msg::ContactEvent), start/update/end, updates decimated (100 Hz default) | node | gateway, workstations |
//! | `robot/<id>/command` | put | [`CommandEvent`](crate::msg::CommandEvent), once per recognized command | node | gateway, workstations |
//! | `robot/<id>/emergency` | put, real-time priority, blocking, express | [`EmergencyEvent`](crate::msg::EmergencyEvent) raised / cleared | node | gateway, workstations |
//! | `robot/<id>/state` | put (50 Hz) and queryable (current state) | [`RobotState`](crate::msg::RobotState) | node | gateway, workstations |
//! | `robot/<id>/wrench` | put (100 Hz) | [`WrenchEvent`](crate::msg::WrenchEvent) | node | workstations |
//! | `robot/<id>/goal` | put | [`Goal`](crate::msg::Goal) | gateway | node |
//! | `robot/<id>/goal/status` | put | [`GoalStatus`](crate::msg::GoalStatus) | node | gateway |
//! | `robot/<id>/touch` | put | [`VirtualTouch`](crate::touch::VirtualTouch) (with a [`Header`](crate::msg::Header)-less body) | gateway, workstations | simulated node |
//! | `robot/<id>/reset` | queryable, query payload [`ResetRequest`](crate::msg::ResetRequest) | reply [`Reply`](crate::msg::Reply) | gateway, workstations | node |
//! | `robot/<id>/config` | queryable: no payload answers the active [`NodeConfigDoc`](crate::msg::NodeConfigDoc); a payload [`ConfigUpdate`](crate::msg::ConfigUpdate) applies it | reply [`Reply`](crate::msg::Reply) or the config | gateway | node |
//! | `robot/<id>/sensors` | put | [`SensorSample`](crate::msg::SensorSample), raw readings or a wrench | an external sensor driver | node (source `zenoh`) |
//! | `robot/<id>/alive` | liveliness token | — | node | gateway, workstations |
//! | `gateway/<id>/alive` | liveliness token | — | gateway | nodes (deadman of network goals) |
//! | `gateway/<id>/heartbeat` | put every [`HEARTBEAT_S`], real-time priority, express | [`Heartbeat`](crate::msg::Heartbeat) | gateway | nodes (the deadman of a hung gateway, whose liveliness stays until its lease ends) |

/// The version prefix of every key.
pub const PREFIX: &str = "haptic/v1";

/// Why a robot or gateway id cannot be used in a key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadId(pub String);

impl std::fmt::Display for BadId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}` is not a valid id: use 1 to 64 characters among A-Z a-z 0-9 _ -",
            self.0
        )
    }
}

impl std::error::Error for BadId {}

/// Checks that an id is one safe key chunk (no `/`, `*`, `$`, `#`, `?`).
pub fn check_id(id: &str) -> Result<(), BadId> {
    let ok = !id.is_empty()
        && id.len() <= 64
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BadId(id.to_owned()))
    }
}

/// How a key's messages travel: the Zenoh priority and congestion control
/// of its publisher (`haptic-runtime` maps these onto Zenoh's settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Emergencies: real-time priority, blocking (never dropped), express
    /// (never batched).
    Safety,
    /// Commands, goals and their status: interactive priority, blocking,
    /// express.
    Event,
    /// Telemetry: data priority, dropped under congestion.
    Telemetry,
}

/// The leaves of a robot's keys, `haptic/v1/robot/<id>/<leaf>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Leaf {
    Contact,
    Command,
    Emergency,
    State,
    Wrench,
    Goal,
    GoalStatus,
    Touch,
    Reset,
    Config,
    Sensors,
    Alive,
}

impl Leaf {
    /// The leaf as it appears in a key.
    pub fn as_str(self) -> &'static str {
        match self {
            Leaf::Contact => "contact",
            Leaf::Command => "command",
            Leaf::Emergency => "emergency",
            Leaf::State => "state",
            Leaf::Wrench => "wrench",
            Leaf::Goal => "goal",
            Leaf::GoalStatus => "goal/status",
            Leaf::Touch => "touch",
            Leaf::Reset => "reset",
            Leaf::Config => "config",
            Leaf::Sensors => "sensors",
            Leaf::Alive => "alive",
        }
    }

    /// How its messages travel (see the table above).
    pub fn delivery(self) -> Delivery {
        match self {
            Leaf::Emergency => Delivery::Safety,
            Leaf::Command | Leaf::Goal | Leaf::GoalStatus | Leaf::Reset | Leaf::Config => {
                Delivery::Event
            }
            Leaf::Contact
            | Leaf::State
            | Leaf::Wrench
            | Leaf::Touch
            | Leaf::Sensors
            | Leaf::Alive => Delivery::Telemetry,
        }
    }

    /// This leaf of robot `id`.
    pub fn of(self, id: &str) -> String {
        robot(id, self.as_str())
    }

    /// This leaf of every robot, e.g. `haptic/v1/robot/*/command`.
    pub fn of_all(self) -> String {
        robot("*", self.as_str())
    }

    /// The leaf of a robot key and the robot's id, if `key` is one (the id
    /// checked with [`check_id`]).
    pub fn parse(key: &str) -> Option<(&str, Leaf)> {
        let rest = key.strip_prefix(PREFIX)?.strip_prefix("/robot/")?;
        let (id, leaf) = rest.split_once('/')?;
        check_id(id).ok()?;
        let leaf = LEAVES.into_iter().find(|l| l.as_str() == leaf)?;
        Some((id, leaf))
    }
}

const LEAVES: [Leaf; 12] = [
    Leaf::Contact,
    Leaf::Command,
    Leaf::Emergency,
    Leaf::State,
    Leaf::Wrench,
    Leaf::Goal,
    Leaf::GoalStatus,
    Leaf::Touch,
    Leaf::Reset,
    Leaf::Config,
    Leaf::Sensors,
    Leaf::Alive,
];

fn robot(id: &str, leaf: &str) -> String {
    format!("{PREFIX}/robot/{id}/{leaf}")
}

pub fn contact(robot_id: &str) -> String {
    Leaf::Contact.of(robot_id)
}
pub fn command(robot_id: &str) -> String {
    Leaf::Command.of(robot_id)
}
pub fn emergency(robot_id: &str) -> String {
    Leaf::Emergency.of(robot_id)
}
pub fn state(robot_id: &str) -> String {
    Leaf::State.of(robot_id)
}
pub fn wrench(robot_id: &str) -> String {
    Leaf::Wrench.of(robot_id)
}
pub fn goal(robot_id: &str) -> String {
    Leaf::Goal.of(robot_id)
}
pub fn goal_status(robot_id: &str) -> String {
    Leaf::GoalStatus.of(robot_id)
}
pub fn touch(robot_id: &str) -> String {
    Leaf::Touch.of(robot_id)
}
pub fn reset(robot_id: &str) -> String {
    Leaf::Reset.of(robot_id)
}
pub fn config(robot_id: &str) -> String {
    Leaf::Config.of(robot_id)
}
pub fn sensors(robot_id: &str) -> String {
    Leaf::Sensors.of(robot_id)
}
pub fn robot_alive(robot_id: &str) -> String {
    Leaf::Alive.of(robot_id)
}
pub fn gateway_alive(gateway_id: &str) -> String {
    format!("{PREFIX}/gateway/{gateway_id}/alive")
}

/// `leaf` of every robot, e.g. `haptic/v1/robot/*/command`.
pub fn all_robots(leaf: &str) -> String {
    robot("*", leaf)
}

/// Every gateway's liveliness token.
pub fn all_gateways_alive() -> String {
    format!("{PREFIX}/gateway/*/alive")
}

/// How often a gateway says it is alive and running, s.
pub const HEARTBEAT_S: f64 = 0.05;

pub fn gateway_heartbeat(gateway_id: &str) -> String {
    format!("{PREFIX}/gateway/{gateway_id}/heartbeat")
}

/// Every gateway's heartbeat.
pub fn all_gateway_heartbeats() -> String {
    format!("{PREFIX}/gateway/*/heartbeat")
}

/// The gateway id in a gateway heartbeat key, if it is one.
pub fn gateway_of_heartbeat(key: &str) -> Option<&str> {
    gateway_in(key, "/heartbeat")
}

/// The robot id in a robot key, if it is one.
pub fn robot_of(key: &str) -> Option<&str> {
    let rest = key.strip_prefix(PREFIX)?.strip_prefix("/robot/")?;
    let id = rest.split('/').next()?;
    check_id(id).ok().map(|_| id)
}

/// The gateway id in a gateway liveliness key, if it is one.
pub fn gateway_of(key: &str) -> Option<&str> {
    gateway_in(key, "/alive")
}

/// The gateway id of `haptic/v1/gateway/<id><leaf>`, if `key` is that.
fn gateway_in<'k>(key: &'k str, leaf: &str) -> Option<&'k str> {
    let rest = key.strip_prefix(PREFIX)?.strip_prefix("/gateway/")?;
    let id = rest.strip_suffix(leaf)?;
    check_id(id).ok().map(|_| id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_put_the_robot_in_one_chunk_under_the_prefix() {
        assert_eq!(emergency("arm-1"), "haptic/v1/robot/arm-1/emergency");
        assert_eq!(goal_status("a"), "haptic/v1/robot/a/goal/status");
        assert_eq!(robot_of(&goal_status("arm_2")), Some("arm_2"));
        assert_eq!(robot_of("haptic/v1/gateway/g/alive"), None);
        assert_eq!(gateway_of(&gateway_alive("gw")), Some("gw"));
        assert_eq!(gateway_of_heartbeat(&gateway_heartbeat("gw")), Some("gw"));
        assert_eq!(gateway_of_heartbeat("haptic/v1/gateway/*/heartbeat"), None);
        assert_eq!(all_robots("state"), "haptic/v1/robot/*/state");
    }

    #[test]
    fn a_key_parses_back_into_its_robot_and_leaf() {
        for leaf in LEAVES {
            assert_eq!(Leaf::parse(&leaf.of("arm-1")), Some(("arm-1", leaf)));
        }
        assert_eq!(Leaf::parse("haptic/v1/robot/a*b/state"), None);
        assert_eq!(Leaf::parse("haptic/v1/robot/a/nonsense"), None);
        assert_eq!(Leaf::parse("haptic/v2/robot/a/state"), None);
        assert_eq!(Leaf::Command.of_all(), all_robots("command"));
    }

    #[test]
    fn ids_that_would_break_a_key_are_refused() {
        for bad in ["", "a/b", "*", "a b", "x$", &"x".repeat(65)] {
            assert!(check_id(bad).is_err(), "{bad:?}");
        }
        assert!(check_id("Robot_A-1").is_ok());
    }
}
