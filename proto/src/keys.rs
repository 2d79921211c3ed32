//! Every Zenoh key expression of the system, declared once as data: each
//! robot key's leaf with how it is used (put, queryable, liveliness token),
//! its payload, how its messages travel, who puts or serves it and who
//! receives it, by [`Party`]. The node's publishers, the gateway's
//! subscriptions and the router's access control rules are derived from
//! it ([`Party::puts`], [`Party::receives`], ...), and so is the key table
//! of `docs/deployment.md` ([`markdown_table`], kept equal by the tidy
//! test).
//!
//! All keys live under [`PREFIX`] (`haptic/v1`); a robot's keys have its id
//! as one chunk: `haptic/v1/robot/<id>/<leaf>`. Payloads are JSON (Zenoh
//! encoding `application/json`) of the types in [`crate::msg`], each carrying
//! [`crate::SCHEMA_VERSION`], so any Zenoh client in any language can use them.
//!
//! In a cell without access control (the demo) any session may put a
//! robot's `touch` or query its `reset` (a workstation's `haptic touch`,
//! say); a provisioned cell's router lets only the parties of the table.

/// The version prefix of every key.
pub const PREFIX: &str = "haptic/v1";

/// Who takes part in a cell: the router's ACL subjects, and who each key
/// is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Party {
    /// A robot's node (`haptic-node run`): logs in as its robot's id.
    Node,
    /// A gateway (`haptic-gateway run`): logs in as its id.
    Gateway,
    /// A workstation: a viewer, `haptic` over Zenoh, any Zenoh client.
    Workstation,
    /// An external sensor driver for one robot (`sensor-<robot>`).
    SensorDriver,
}

impl Party {
    pub fn as_str(self) -> &'static str {
        match self {
            Party::Node => "node",
            Party::Gateway => "gateway",
            Party::Workstation => "workstation",
            Party::SensorDriver => "sensor driver",
        }
    }

    /// The robot leaves this party puts.
    pub fn puts(self) -> Vec<Leaf> {
        Leaf::matching(|s| s.uses.contains(&Use::Put) && s.from.contains(&self))
    }

    /// The robot leaves this party serves queries on.
    pub fn serves(self) -> Vec<Leaf> {
        Leaf::matching(|s| s.uses.contains(&Use::Queryable) && s.from.contains(&self))
    }

    /// The robot leaves whose puts this party subscribes to, highest
    /// priority first (the order to declare them in).
    pub fn receives(self) -> Vec<Leaf> {
        let mut leaves = Leaf::matching(|s| s.uses.contains(&Use::Put) && s.to.contains(&self));
        leaves.sort_by_key(|l| l.delivery());
        leaves
    }

    /// The robot leaves whose liveliness token this party holds.
    pub fn holds(self) -> Vec<Leaf> {
        Leaf::matching(|s| s.uses.contains(&Use::Token) && s.from.contains(&self))
    }

    /// The robot leaves whose liveliness tokens this party watches.
    pub fn watches(self) -> Vec<Leaf> {
        Leaf::matching(|s| s.uses.contains(&Use::Token) && s.to.contains(&self))
    }

    /// The robot leaves this party queries.
    pub fn queries(self) -> Vec<Leaf> {
        Leaf::matching(|s| s.uses.contains(&Use::Queryable) && s.to.contains(&self))
    }
}

/// How a key is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Use {
    /// Published (`put`), received by subscribers.
    Put,
    /// Served by a queryable, asked by queriers.
    Queryable,
    /// A liveliness token, watched by liveliness subscribers.
    Token,
}

impl Use {
    pub fn as_str(self) -> &'static str {
        match self {
            Use::Put => "put",
            Use::Queryable => "queryable",
            Use::Token => "liveliness token",
        }
    }
}

/// One key of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spec {
    /// The key under [`PREFIX`], with `<id>` for the robot or gateway.
    pub key: &'static str,
    pub uses: &'static [Use],
    /// The payload and what it says.
    pub payload: &'static str,
    pub delivery: Delivery,
    /// Who puts, serves or holds it.
    pub from: &'static [Party],
    /// Who receives, queries or watches it.
    pub to: &'static [Party],
}

/// Why a robot or gateway id cannot be used in a key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadId(pub String);

impl std::fmt::Display for BadId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}` is not a valid id: use {} to {} characters among {}",
            self.0,
            crate::ranges::ID.chars.0,
            crate::ranges::ID.chars.1,
            crate::schema::KEY_CHARS
        )
    }
}

impl std::error::Error for BadId {}

/// Checks that an id is one safe key chunk (no `/`, `*`, `$`, `#`, `?`):
/// within [`ID`](crate::ranges::ID).
pub fn check_id(id: &str) -> Result<(), BadId> {
    let mut problems = Vec::new();
    crate::schema::Value::check(&id.to_owned(), "id", &crate::ranges::ID, &mut problems);
    if problems.is_empty() {
        Ok(())
    } else {
        Err(BadId(id.to_owned()))
    }
}

/// How a key's messages travel: the Zenoh priority and congestion control
/// of its publisher (`haptic-runtime` maps these onto Zenoh's settings).
/// Ordered by priority, highest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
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

impl Delivery {
    /// In words, for the key table.
    pub fn describe(self) -> &'static str {
        match self {
            Delivery::Safety => "real-time priority, blocking, express",
            Delivery::Event => "interactive priority, blocking, express",
            Delivery::Telemetry => "data priority, dropped under congestion",
        }
    }
}

/// Declares the robot keys: each leaf with its row of the table, from which
/// the enum, [`Leaf::ALL`] (so no leaf can be left out of a list) and
/// [`Leaf::spec`] follow.
macro_rules! robot_keys {
    ($(
        $(#[doc = $doc:literal])*
        $leaf:ident = $path:literal: [$($use:ident),+], $payload:literal, $delivery:ident,
            from [$($from:ident),*], to [$($to:ident),*];
    )*) => {
        /// The leaves of a robot's keys, `haptic/v1/robot/<id>/<leaf>`.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum Leaf {
            $( $(#[doc = $doc])* $leaf, )*
        }

        impl Leaf {
            /// Every leaf, in the table's order.
            pub const ALL: &'static [Leaf] = &[$(Leaf::$leaf),*];

            /// The leaf as it appears in a key.
            pub fn as_str(self) -> &'static str {
                match self {
                    $( Leaf::$leaf => $path, )*
                }
            }

            /// Its row of the key table.
            pub fn spec(self) -> Spec {
                match self {
                    $( Leaf::$leaf => Spec {
                        key: concat!("robot/<id>/", $path),
                        uses: &[$(Use::$use),+],
                        payload: $payload,
                        delivery: Delivery::$delivery,
                        from: &[$(Party::$from),*],
                        to: &[$(Party::$to),*],
                    }, )*
                }
            }
        }
    };
}

robot_keys! {
    /// A touch's start, updates and end.
    Contact = "contact": [Put], "[`ContactEvent`](crate::msg::ContactEvent): start, update (decimated, 100 Hz by default), end", Telemetry,
        from [Node], to [Gateway, Workstation];
    /// Each recognized command.
    Command = "command": [Put], "[`CommandEvent`](crate::msg::CommandEvent), once per recognized command", Event,
        from [Node], to [Gateway, Workstation];
    /// Emergencies raised and cleared.
    Emergency = "emergency": [Put], "[`EmergencyEvent`](crate::msg::EmergencyEvent): raised / cleared", Safety,
        from [Node], to [Gateway, Workstation];
    /// The robot's state.
    State = "state": [Put, Queryable], "[`RobotState`](crate::msg::RobotState): put at 50 Hz, and the queryable answers the current one", Telemetry,
        from [Node], to [Gateway, Workstation];
    /// The external wrench.
    Wrench = "wrench": [Put], "[`WrenchEvent`](crate::msg::WrenchEvent) at 100 Hz", Telemetry,
        from [Node], to [Gateway, Workstation];
    /// A motion goal.
    Goal = "goal": [Put], "[`Goal`](crate::msg::Goal)", Event,
        from [Gateway], to [Node];
    /// What became of a goal.
    GoalStatus = "goal/status": [Put], "[`GoalStatus`](crate::msg::GoalStatus)", Event,
        from [Node], to [Gateway, Workstation];
    /// A virtual touch for a simulated robot.
    Touch = "touch": [Put], "[`TouchRequest`](crate::msg::TouchRequest): a virtual touch for a simulated node", Telemetry,
        from [Gateway], to [Node];
    /// Clears a latched emergency.
    Reset = "reset": [Queryable], "query [`ResetRequest`](crate::msg::ResetRequest), reply [`Reply`](crate::msg::Reply)", Event,
        from [Node], to [Gateway];
    /// The live sensing configuration.
    Config = "config": [Queryable], "no query payload: the active [`NodeConfigDoc`](crate::msg::NodeConfigDoc); a [`ConfigUpdate`](crate::msg::ConfigUpdate) applies it, reply [`Reply`](crate::msg::Reply)", Event,
        from [Node], to [Gateway];
    /// Raw readings from an external driver (source `zenoh`).
    Sensors = "sensors": [Put], "[`SensorSample`](crate::msg::SensorSample): raw readings or a wrench", Telemetry,
        from [SensorDriver], to [Node];
    /// The node's liveliness.
    Alive = "alive": [Token], "none: the node runs", Telemetry,
        from [Node], to [Gateway, Workstation];
}

/// A gateway's keys, `haptic/v1/gateway/<id>/...`: its liveliness (the
/// deadman of a node's network goals) and its heartbeat (the deadman of a
/// hung gateway, whose liveliness stays until its lease ends).
pub const GATEWAY_KEYS: [Spec; 2] = [GATEWAY_ALIVE, GATEWAY_HEARTBEAT];

/// A gateway's liveliness token.
pub const GATEWAY_ALIVE: Spec = Spec {
    key: "gateway/<id>/alive",
    uses: &[Use::Token],
    payload: "none: the gateway runs",
    delivery: Delivery::Telemetry,
    from: &[Party::Gateway],
    to: &[Party::Node, Party::Workstation],
};

/// A gateway's heartbeat.
pub const GATEWAY_HEARTBEAT: Spec = Spec {
    key: "gateway/<id>/heartbeat",
    uses: &[Use::Put],
    payload: "[`Heartbeat`](crate::msg::Heartbeat) every `HEARTBEAT_S` (0.05 s)",
    delivery: Delivery::Safety,
    from: &[Party::Gateway],
    to: &[Party::Node],
};

/// The key table as Markdown (rendered into `docs/deployment.md`, checked
/// by the tidy test): every robot key, then the gateway's.
pub fn markdown_table() -> String {
    let names = |parties: &[Party]| {
        parties
            .iter()
            .map(|p| format!("{}s", p.as_str()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = String::from(
        "| key | kind | payload | publisher | receivers | delivery |\n|---|---|---|---|---|---|\n",
    );
    let rows = Leaf::ALL.iter().map(|l| l.spec()).chain(GATEWAY_KEYS);
    for s in rows {
        let kind = s
            .uses
            .iter()
            .map(|u| u.as_str())
            .collect::<Vec<_>>()
            .join(" and ");
        out.push_str(&format!(
            "| `{}` | {kind} | {} | {} | {} | {} |\n",
            s.key,
            plain(s.payload),
            names(s.from),
            names(s.to),
            s.delivery.describe()
        ));
    }
    out
}

/// Rustdoc's links as plain code: `` [`Goal`](crate::msg::Goal) `` is
/// `` `Goal` ``.
fn plain(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find("](") {
        out.push_str(&rest[..at].replace('[', ""));
        rest = rest[at..].find(')').map_or("", |end| &rest[at + end + 1..]);
    }
    out.push_str(&rest.replace('[', ""));
    out
}

impl Leaf {
    /// The leaves whose row passes `keep`, in the table's order.
    fn matching(keep: impl Fn(&Spec) -> bool) -> Vec<Leaf> {
        Leaf::ALL
            .iter()
            .copied()
            .filter(|l| keep(&l.spec()))
            .collect()
    }

    /// How its messages travel (see the table).
    pub fn delivery(self) -> Delivery {
        self.spec().delivery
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
        let leaf = Leaf::ALL.iter().copied().find(|l| l.as_str() == leaf)?;
        Some((id, leaf))
    }
}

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
        assert_eq!(Leaf::State.of_all(), "haptic/v1/robot/*/state");
    }

    #[test]
    fn who_does_what_follows_from_the_table() {
        use Leaf::*;
        assert_eq!(
            Party::Node.puts(),
            [Contact, Command, Emergency, State, Wrench, GoalStatus]
        );
        assert_eq!(Party::Node.serves(), [State, Reset, Config]);
        assert_eq!(Party::Node.receives(), [Goal, Touch, Sensors]);
        assert_eq!(Party::Gateway.puts(), [Goal, Touch]);
        assert_eq!(Party::Gateway.queries(), [State, Reset, Config]);
        // Highest priority first: the order a gateway subscribes in.
        assert_eq!(
            Party::Gateway.receives(),
            [Emergency, Command, GoalStatus, Contact, State, Wrench]
        );
        assert_eq!(Party::Workstation.queries(), [State]);
        assert_eq!(Party::Workstation.puts(), []);
        assert_eq!(Party::SensorDriver.puts(), [Sensors]);
        assert_eq!(Party::Node.holds(), [Alive]);
        assert_eq!(Party::Gateway.watches(), [Alive]);
        assert_eq!(Leaf::Emergency.delivery(), Delivery::Safety);
        assert_eq!(Leaf::Reset.delivery(), Delivery::Event);
        assert_eq!(Leaf::Alive.delivery(), Delivery::Telemetry);
    }

    #[test]
    fn the_table_has_a_row_per_key_with_plain_names() {
        let table = markdown_table();
        assert_eq!(
            table.lines().count(),
            2 + Leaf::ALL.len() + GATEWAY_KEYS.len()
        );
        assert!(
            table.contains(
                "| `robot/<id>/goal/status` | put | `GoalStatus` | nodes | gateways, workstations |"
            ),
            "{table}"
        );
        assert!(!table.contains("crate::"), "{table}");
    }

    #[test]
    fn a_key_parses_back_into_its_robot_and_leaf() {
        for &leaf in Leaf::ALL {
            assert_eq!(Leaf::parse(&leaf.of("arm-1")), Some(("arm-1", leaf)));
        }
        assert_eq!(Leaf::parse("haptic/v1/robot/a*b/state"), None);
        assert_eq!(Leaf::parse("haptic/v1/robot/a/nonsense"), None);
        assert_eq!(Leaf::parse("haptic/v2/robot/a/state"), None);
        assert_eq!(Leaf::Command.of_all(), "haptic/v1/robot/*/command");
    }

    #[test]
    fn ids_that_would_break_a_key_are_refused() {
        for bad in ["", "a/b", "*", "a b", "x$", &"x".repeat(65)] {
            assert!(check_id(bad).is_err(), "{bad:?}");
        }
        assert!(check_id("Robot_A-1").is_ok());
    }
}
