//! The gateway's history: what happened to every robot, as stored in its
//! database and streamed to workstations (`GET /api/v1/events`,
//! `GET /api/v1/events/stream`). One JSON object per event:
//!
//! ```json
//! {"id":42,"robot":"robot-1","t_s":1765843200.5,"kind":"goal",
//!  "detail":{"goal_id":"gateway-1-3","state":"sent","territory":"territory-2","level":"home","by":"gesture move_left"}}
//! ```
//!
//! `kind` names the event and `detail` holds the fields of that kind,
//! [`EventDetail`]: every kind and field is documented there and in the
//! gateway's OpenAPI document. A client reads the fields of the kinds it
//! knows and skips the others.

use crate::msg::{GoalState, Reply};
use crate::{Command, EmergencyCause};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// An event of the history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StoredEvent {
    /// The event's id in the history, increasing in the order events
    /// happened (the event stream's `id:`); `null` when the event could not
    /// be stored (the history is failing, see `/readyz`): it was streamed
    /// live only, and a `gap` event counts it once the history works again.
    pub id: Option<i64>,
    /// The robot it is about; empty for events of the whole workspace
    /// (`config`, `gap`).
    pub robot: String,
    /// When the gateway recorded it, Unix seconds.
    pub t_s: f64,
    #[serde(flatten)]
    pub event: EventDetail,
}

impl StoredEvent {
    /// The event's kind, as in `kind`.
    pub fn kind(&self) -> EventKind {
        self.event.kind()
    }
}

/// Each kind of event and its fields (`kind` and `detail`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", content = "detail", rename_all = "snake_case")]
pub enum EventDetail {
    /// The robot's node came online or went offline (its liveliness).
    Presence(Presence),
    /// The robot's territory or level changed.
    Place(PlaceChanged),
    /// The node recognized a command.
    Command(CommandRecord),
    /// The node raised an emergency stop.
    Emergency(EmergencyRecord),
    /// A reset cleared the robot's emergency stop.
    Reset(ResetRecord),
    /// A goal was sent, or the node reported on it.
    Goal(GoalRecord),
    /// A gesture or request was refused, and why.
    Refusal(RefusalRecord),
    /// The shared configuration changed.
    Config(ConfigRecord),
    /// Events that could not be stored while the history was failing.
    Gap(GapRecord),
}

/// The `kind` of an event, e.g. for filtering the history.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    Presence,
    Place,
    Command,
    Emergency,
    Reset,
    Goal,
    Refusal,
    Config,
    Gap,
}

impl EventKind {
    /// Every kind.
    pub const ALL: [EventKind; 9] = [
        EventKind::Presence,
        EventKind::Place,
        EventKind::Command,
        EventKind::Emergency,
        EventKind::Reset,
        EventKind::Goal,
        EventKind::Refusal,
        EventKind::Config,
        EventKind::Gap,
    ];

    /// The wire name, e.g. `"goal"`.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Presence => "presence",
            EventKind::Place => "place",
            EventKind::Command => "command",
            EventKind::Emergency => "emergency",
            EventKind::Reset => "reset",
            EventKind::Goal => "goal",
            EventKind::Refusal => "refusal",
            EventKind::Config => "config",
            EventKind::Gap => "gap",
        }
    }

    /// Parses a wire name.
    pub fn from_name(name: &str) -> Option<EventKind> {
        EventKind::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// Safety events reach the live streams even when they cannot be
    /// stored: an emergency, its reset, and the commands around them.
    pub fn is_safety(self) -> bool {
        matches!(
            self,
            EventKind::Emergency | EventKind::Reset | EventKind::Command
        )
    }
}

impl EventDetail {
    pub fn kind(&self) -> EventKind {
        match self {
            EventDetail::Presence(_) => EventKind::Presence,
            EventDetail::Place(_) => EventKind::Place,
            EventDetail::Command(_) => EventKind::Command,
            EventDetail::Emergency(_) => EventKind::Emergency,
            EventDetail::Reset(_) => EventKind::Reset,
            EventDetail::Goal(_) => EventKind::Goal,
            EventDetail::Refusal(_) => EventKind::Refusal,
            EventDetail::Config(_) => EventKind::Config,
            EventDetail::Gap(_) => EventKind::Gap,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Presence {
    pub online: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlaceChanged {
    pub territory: String,
    pub level: String,
}

/// Where an event published by a node sits in the node's own stream: its
/// per-key sequence number and its stamp (see the message header).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NodeStamp {
    pub seq: u64,
    /// Unix seconds, the node's clock.
    pub stamp_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CommandRecord {
    pub command: Command,
    /// For an emergency stop: what tripped it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause: Option<EmergencyCause>,
    /// For a `gesture` command: the taught gesture's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gesture: Option<String>,
    #[serde(flatten)]
    pub node: NodeStamp,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EmergencyRecord {
    pub cause: EmergencyCause,
    /// Human-readable: the force, the rate, or which sensor failed how.
    pub detail: String,
    #[serde(flatten)]
    pub node: NodeStamp,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ResetRecord {
    /// The cause of the emergency that was cleared.
    pub cause: EmergencyCause,
    pub detail: String,
    /// Who reset it, and why.
    pub by: Option<String>,
    pub reason: Option<String>,
    #[serde(flatten)]
    pub node: NodeStamp,
}

/// What became of a goal, as the gateway saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum GoalPhase {
    /// The gateway sent it to the node.
    Sent,
    /// The node started it.
    Active,
    Reached,
    /// The node gave it up (an emergency, a touch, a newer goal, the loss of
    /// its gateway).
    Aborted,
    /// The node never started it.
    Refused,
    /// The robot went offline before it ended.
    Cancelled,
}

impl From<GoalState> for GoalPhase {
    fn from(s: GoalState) -> GoalPhase {
        match s {
            GoalState::Active => GoalPhase::Active,
            GoalState::Reached => GoalPhase::Reached,
            GoalState::Aborted => GoalPhase::Aborted,
            GoalState::Refused => GoalPhase::Refused,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GoalRecord {
    pub goal_id: String,
    pub state: GoalPhase,
    /// Where it goes (when sent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub territory: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<String>,
    /// Who asked: a gesture on the robot, or a workstation user (when sent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub by: Option<String>,
    /// Why it ended, when the node or the gateway said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// For the node's reports: their place in its stream (see
    /// [`NodeStamp`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp_s: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RefusalRecord {
    /// The gesture refused, if it was one.
    pub command: Option<Command>,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ConfigRecord {
    /// The new version of the shared configuration.
    pub version: u64,
    /// Each online robot's answer to the push.
    pub acknowledged: BTreeMap<String, Reply>,
    /// Who wrote this version (the token's holder); absent when the
    /// gateway brought a robot up to date by itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub by: Option<String>,
    /// What the write did, when it says (`place bench/home taught from
    /// robot-1 at ...`, `gesture ell taught`, `workspace imported`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub change: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GapRecord {
    /// How many events were streamed but not stored.
    pub missed: u64,
    /// The first and the last of them, Unix seconds.
    pub since_s: f64,
    pub until_s: f64,
    /// Why the history could not store them.
    pub cause: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_event_reads_as_kind_and_detail() {
        let e = StoredEvent {
            id: Some(7),
            robot: "a".into(),
            t_s: 1.5,
            event: EventDetail::Goal(GoalRecord {
                goal_id: "g-1".into(),
                state: GoalPhase::Reached,
                territory: None,
                level: None,
                by: None,
                reason: None,
                seq: Some(3),
                stamp_s: Some(1.4),
            }),
        };
        let v = serde_json::to_value(&e).unwrap();
        assert_eq!(v["kind"], "goal");
        assert_eq!(v["detail"]["state"], "reached");
        assert_eq!(v["detail"]["seq"], 3);
        assert!(v["detail"].get("territory").is_none());
        let back: StoredEvent = serde_json::from_value(v).unwrap();
        assert_eq!(back, e);
        assert_eq!(back.kind(), EventKind::Goal);
    }

    #[test]
    fn kinds_have_one_wire_name_each() {
        for k in EventKind::ALL {
            assert_eq!(
                serde_json::to_value(k).unwrap(),
                serde_json::json!(k.as_str())
            );
            assert_eq!(EventKind::from_name(k.as_str()), Some(k));
        }
    }
}
