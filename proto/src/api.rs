//! The gateway's HTTP API bodies: what a workstation sends and receives at
//! `/api/v1/...`, with their schemas (the gateway's OpenAPI document is
//! generated from these types and the handlers). Errors are [`Problem`]
//! documents (`application/problem+json`, RFC 9457).
//!
//! Strings and numbers have documented ranges, checked where they enter
//! ([`GoalRequest::check`], ...): a request outside them is answered 422
//! with the field named.

use crate::msg::{ContactEvent, Pose, Reply, RobotState};
use crate::ranges::{ARMOR_M, BY, CRUISE_MPS, GESTURE_NAME, ID, NAME, REASON};
use crate::schema::{FieldProblem, Value, check_doc};
use crate::touch::VirtualTouch;
use crate::{Command, events::StoredEvent};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// An RFC 9457 problem document: every error of the API.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Problem {
    /// Always `about:blank`: `title` and `status` say it all.
    #[serde(rename = "type")]
    pub kind: String,
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What was wrong, in words.
    pub detail: String,
    /// For an invalid request or configuration: the dotted path of the
    /// field (an extension member).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// What a person may do over HTTP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Reads and streams.
    Viewer,
    /// Also goals, resets and virtual touches.
    Operator,
    /// Also the shared configuration.
    Admin,
}

impl std::str::FromStr for Role {
    type Err = String;

    fn from_str(s: &str) -> Result<Role, String> {
        match s {
            "viewer" => Ok(Role::Viewer),
            "operator" => Ok(Role::Operator),
            "admin" => Ok(Role::Admin),
            _ => Err(format!("`{s}` is not a role: viewer, operator or admin")),
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Admin => "admin",
        })
    }
}

/// Who the gateway takes the request's token for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WhoAmI {
    /// The token's holder; `anonymous` without a token.
    pub name: String,
    pub role: Role,
}

/// `{"status": "ok"}` and the like.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Status {
    pub status: String,
}

crate::partial_section! {
    /// A goal request: a territory and one of its levels.
    pub struct GoalRequest {
        /// The territory's name (1 to 64 characters).
        pub territory: String; NAME,
        /// One of its levels (1 to 64 characters).
        pub level: String; NAME,
        /// Who asks (1 to 64 characters), kept in the history.
        pub by: String; BY,
        /// A slower cruise speed than the gateway's `goal_speed_mps`, m/s
        /// (above 0, at most 10; capped by the gateway's speed): to try a
        /// newly taught place. Any touch stops the goal, as any goal.
        #[serde(skip_serializing_if = "Option::is_none")]
        pub max_speed_mps: Option<f64> = None; CRUISE_MPS,
    }
}

crate::partial_section! {
    /// Teach a place: the robot's pose now becomes a territory's level.
    pub struct PlaceRequest {
        /// The robot whose pose is taken (1 to 64 key characters): it must
        /// be following a person's push, or standing where one left it.
        pub robot: String; ID,
        /// The territory (1 to 64 characters); a new name creates it, with
        /// this level as its only one and its entry level.
        pub territory: String; NAME,
        /// The level (1 to 64 characters); an existing one is taught again.
        pub level: String; NAME,
        /// For a new level of an existing territory: the level it is
        /// farther from the person than (it goes just before it in the
        /// list); without it, the new level is the nearest.
        #[serde(skip_serializing_if = "Option::is_none")]
        pub farther_than: Option<String> = None; NAME,
        /// Make it the territory's entry level.
        pub entry: bool = false; crate::schema::any(),
    }
}

/// A place was taught.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlaceTaught {
    pub territory: String,
    pub level: String,
    /// The pose taken from the robot.
    pub pose: Pose,
    /// Who taught it and when (the token's holder).
    pub taught: crate::config::TaughtPlace,
    /// The territory did not exist before.
    pub new_territory: bool,
    /// The level did not exist before (otherwise it was taught again).
    pub new_level: bool,
    /// The configuration write: its version and the robots' answers.
    pub written: ConfigWritten,
}

/// A goal was sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GoalAccepted {
    /// Its id, in the history's goal events.
    pub goal_id: String,
}

crate::section! {
    required;
    /// Who resets a latched emergency stop, and why (kept in the history).
    pub struct ResetBody {
        /// Who (1 to 64 characters).
        pub by: String = String::new(); BY,
        /// Why (1 to 500 characters).
        pub reason: String = String::new(); REASON,
    }
}

crate::section! {
    required;
    /// One sample of a demonstrated stroke, as a contact event gives it.
    pub struct DemoSample {
        /// Its time, s (0 to 60, from any origin, in order: the
        /// dashboard counts from the touch's first sample).
        pub t_s: f64 = 0.0; crate::schema::range(0.0, 60.0),
        /// The contact point, armor frame, m.
        pub position_m: [f64; 3] = [0.0; 3]; ARMOR_M,
        /// Its 1-sigma per coordinate, m (0 to 1).
        pub sigma_m: [f64; 3] = [0.0; 3]; crate::schema::range(0.0, 1.0),
    }
}

crate::section! {
    required;
    /// One demonstrated stroke: the located contact samples of one touch,
    /// in time order (3 to 1000; the body's size limit,
    /// `http.max_body_bytes`, 64 KiB by default, holds about 700 in all
    /// at the dashboard's 5 decimals, 400 at full precision).
    pub struct Demonstration {
        pub samples: Vec<DemoSample> = Vec::new(); crate::schema::any().items(3, 1000),
    }
}

crate::section! {
    required;
    /// Teach a gesture: its name, its action (a goal: a territory and one
    /// of its levels) and 3 to 10 demonstrations of it on the gesture area.
    pub struct TeachRequest {
        /// The gesture's name (1 to 48 letters, digits, `_` or `-`),
        /// recognised as `gesture:<name>`.
        pub name: String = String::new(); GESTURE_NAME,
        /// The territory it sends the robot to (1 to 64 characters).
        pub territory: String = String::new(); NAME,
        /// The level there (1 to 64 characters).
        pub level: String = String::new(); NAME,
        pub demonstrations: Vec<Demonstration> = Vec::new(); crate::schema::any().items(3, 10),
    }
}

/// A taught gesture, as `GET /api/v1/gestures` lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GestureView {
    pub name: String,
    pub territory: String,
    /// Absent: the territory's entry level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<String>,
    /// The template, gesture-area coordinates (u, v), m.
    pub path: Vec<[f64; 2]>,
}

/// Every taught gesture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GestureList {
    pub gestures: Vec<GestureView>,
}

/// A gesture was taught: its template, what teaching measured, and the
/// configuration write that stored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GestureTaught {
    pub gesture: GestureView,
    /// The largest distance of a demonstration from the template (mean
    /// distance in path lengths).
    pub spread: f64,
    /// The nearest other template (`move_left`, `gesture:<name>`) and its
    /// distance.
    pub nearest: Option<String>,
    pub nearest_distance: Option<f64>,
    #[serde(flatten)]
    pub written: ConfigWritten,
}

/// A virtual touch for a simulated robot (kinds: press, slap, stroke,
/// overload), every field within its documented range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TouchBody {
    pub touch: VirtualTouch,
}

/// Checks a request body against its documented ranges; the problems name
/// each bad field.
pub fn check<T: Value>(body: &T) -> Result<(), Vec<FieldProblem>> {
    check_at(body, "")
}

/// The same for a part of a body, named by `path`.
pub fn check_at<T: Value>(part: &T, path: &str) -> Result<(), Vec<FieldProblem>> {
    let mut problems = Vec::new();
    check_doc(part, path, &mut problems);
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems)
    }
}

/// A goal the gateway sent and has not seen end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PendingGoal {
    pub goal_id: String,
    pub territory: String,
    pub level: String,
    /// Who asked: a gesture on the robot, or a workstation user.
    pub requested_by: String,
    /// When it was sent, Unix seconds.
    pub since_s: f64,
}

/// One robot, as the gateway knows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotView {
    pub id: String,
    /// Its node's liveliness is present.
    pub online: bool,
    /// When presence last changed, Unix seconds.
    pub presence_since_s: f64,
    /// Its last state, as its node published it.
    pub state: Option<RobotState>,
    /// The territory and level it is at (or nearest to).
    pub territory: Option<String>,
    pub level: Option<String>,
    pub goal: Option<PendingGoal>,
    pub last_command: Option<Command>,
    /// The last command's stamp, Unix seconds (the node's clock).
    pub last_command_s: Option<f64>,
    /// The last contact event (start, decimated update or end).
    pub last_contact: Option<ContactEvent>,
    /// Whether it runs the gateway's shared configuration.
    pub config: ConfigSync,
}

/// Whether a robot runs the gateway's current shared configuration. A robot
/// coming online is sent it at once, and goals for it wait until it
/// answered: it never moves on a stale configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ConfigSync {
    /// The version it runs, from its state; null: its own file's.
    pub version: Option<u64>,
    /// The gateway's current version.
    pub current: u64,
    /// Sent and not answered yet: goals for the robot are refused (409)
    /// until it answers.
    pub pending: bool,
    /// Why the robot refused the current version (it then runs its own
    /// file's, within its safety envelope, and takes goals).
    pub refused: Option<String>,
}

impl RobotView {
    /// Where the robot is, if its state is known.
    pub fn pose(&self) -> Option<Pose> {
        self.state.as_ref().map(|s| s.pose)
    }
}

/// `GET /api/v1/robots`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotList {
    pub robots: Vec<RobotView>,
}

/// `GET /api/v1/events`: a page of the history, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EventPage {
    pub events: Vec<StoredEvent>,
    /// Pass it as `after_id` for the next page; `null` when this page is
    /// the last.
    pub next_after_id: Option<i64>,
}

/// The answer to a configuration write.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ConfigWritten {
    /// The new version (its ETag is `"<version>"`).
    pub version: u64,
    pub etag: String,
    /// Each online robot's answer to the push.
    pub acknowledged: BTreeMap<String, Reply>,
}

/// `GET /readyz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Readiness {
    /// `ready`.
    pub status: String,
    /// `active` (it takes writes and commands the robots) or `standby`
    /// (it serves reads; writes go to the active gateway).
    pub role: String,
    /// The epoch it holds, when active.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epoch: Option<u64>,
    /// A standby: the cell's active gateway and its URL, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_gateway: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_url: Option<String>,
    /// With a shared store: seconds since this gateway last renewed or
    /// took the lease (absent: never, or no shared store).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lease_age_s: Option<f64>,
    /// Why it is a standby.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}
