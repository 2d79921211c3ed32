//! The JSON payloads on the keys of [`crate::keys`].
//!
//! Events published by a node carry a [`Header`] (schema version, robot id,
//! per-key sequence number, wall-clock stamp); requests sent to a node carry
//! at least the schema version. [`encode`] and [`decode`] are the one entry
//! point for both directions; [`decode`] refuses a payload of another schema
//! version with a message saying so.

use crate::config::SensingConfig;
pub use crate::limits::{Checked, MAX_PAYLOAD_BYTES};
use crate::touch::VirtualTouch;
use crate::{Command, ContactFlag, ContactPhase, EmergencyCause, SCHEMA_VERSION};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Common fields of every event a node publishes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Header {
    /// [`SCHEMA_VERSION`] of the payload.
    pub schema: u32,
    /// The publishing robot.
    pub robot: String,
    /// Per key and robot, +1 for every message (gaps mean loss, repeats
    /// duplicates).
    pub seq: u64,
    /// Wall-clock time of the sample the event is about, seconds since the
    /// Unix epoch.
    pub stamp_s: f64,
}

impl Header {
    pub fn new(robot: &str, seq: u64, stamp_s: f64) -> Header {
        Header {
            schema: SCHEMA_VERSION,
            robot: robot.to_owned(),
            seq,
            stamp_s,
        }
    }
}

/// A payload that says which schema it follows.
pub trait Versioned {
    fn schema(&self) -> u32;
}

macro_rules! versioned_by_header {
    ($($t:ty),*) => {$(
        impl Versioned for $t {
            fn schema(&self) -> u32 {
                self.header.schema
            }
        }
    )*};
}

macro_rules! versioned_by_field {
    ($($t:ty),*) => {$(
        impl Versioned for $t {
            fn schema(&self) -> u32 {
                self.schema
            }
        }
    )*};
}

/// A touch on the shell: its start, updates (decimated) and end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ContactEvent {
    #[serde(flatten)]
    pub header: Header,
    #[serde(flatten)]
    pub contact: ContactInfo,
}

/// What one sample of a touch tells: where, how hard, on which surface.
/// The same fields in `haptic-node replay`'s `contact` lines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ContactInfo {
    pub phase: ContactPhase,
    /// Contact point, armor frame, m; absent until the touch could be located.
    pub position_m: Option<[f64; 3]>,
    /// 1-sigma of each coordinate of the point, m.
    pub sigma_m: Option<[f64; 3]>,
    /// External force, armor frame, N.
    pub force_n: [f64; 3],
    /// |F|, N.
    pub force_norm_n: f64,
    /// The shell surface touched.
    pub face: Option<String>,
    pub flags: Vec<ContactFlag>,
    /// While following: the speed commanded to the arm, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub follow_speed_mps: Option<f64>,
}

/// A recognized command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CommandEvent {
    #[serde(flatten)]
    pub header: Header,
    #[serde(flatten)]
    pub recognized: Recognized,
}

/// What the recognizer decided, with its own figures. The same fields in
/// `haptic-node replay`'s `command` lines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Recognized {
    pub command: Command,
    /// For an emergency stop: what tripped it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause: Option<EmergencyCause>,
    /// |F| when decided (smoothed), N.
    pub force_norm_n: f64,
    /// d|F|/dt when decided, N/s.
    pub force_rate_n_per_s: f64,
    /// For following: unit direction of motion, armor frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<[f64; 3]>,
    /// For following: the speed at the start, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Where the touch started, armor frame, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_m: Option<[f64; 3]>,
    /// For a stroke: its length, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stroke_length_m: Option<f64>,
    /// For a `gesture` command: the taught gesture's name (1 to 48
    /// letters, digits, `_` or `-`), shown as `gesture:<name>`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gesture: Option<String>,
    /// For following and strokes: how far inside the gesture area the
    /// touch was judged to start (negative: outside), m; the decision's
    /// margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area_margin_m: Option<f64>,
    /// That start point's 1-sigma, m: a margin within a few of them was
    /// decided on more evidence (did the point slide?).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area_margin_sigma_m: Option<f64>,
}

impl Recognized {
    /// What people read: the wire name (`move_left`), or `gesture:<name>`
    /// for a taught gesture.
    pub fn label(&self) -> String {
        match &self.gesture {
            Some(g) => format!("{}:{g}", self.command),
            None => self.command.as_str().to_owned(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EmergencyState {
    /// The arm was halted; the stop is latched until a reset.
    Raised,
    /// A reset cleared it.
    Cleared,
}

/// An emergency stop raised by the node's own reflex, or cleared by a reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EmergencyEvent {
    #[serde(flatten)]
    pub header: Header,
    pub state: EmergencyState,
    pub cause: EmergencyCause,
    /// Human-readable: the force, the rate, or which sensor failed how.
    pub detail: String,
    /// For a clear: who reset it and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_by: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_reason: Option<String>,
}

/// The external wrench at the standard point, armor frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WrenchEvent {
    #[serde(flatten)]
    pub header: Header,
    pub force_n: [f64; 3],
    pub moment_nm: [f64; 3],
}

/// A pose of the armor frame in the workspace frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Pose {
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw about the fixed x, y, z axes (REP 103).
    #[serde(default)]
    pub rpy_rad: [f64; 3],
}

/// What the arm is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MotionState {
    Idle,
    /// Moving to a goal.
    ToGoal,
    /// Following a person's push.
    Following,
    /// Decelerating to a stop.
    Stopping,
    /// Halted by an emergency stop.
    Halted,
}

/// A motion goal for a robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Goal {
    pub schema: u32,
    /// Chosen by the sender; echoed in [`GoalStatus`].
    pub goal_id: String,
    /// Who sent it: the id of a gateway whose liveliness the node sees
    /// (the deadman watches it) and, when the node lists its gateways
    /// (`node.gateways`), the first of them online; any other goal is
    /// refused at once.
    pub source: String,
    pub pose: Pose,
    /// Cruise speed, capped by the arm's own limit.
    #[serde(default)]
    pub max_speed_mps: Option<f64>,
    /// Past it, the node refuses the goal instead of starting it late (a
    /// goal held up in the network must not move the arm seconds later).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline: Option<Deadline>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum GoalState {
    Active,
    Reached,
    /// Given up: an emergency, a touch, a newer goal, or the loss of its source.
    Aborted,
    /// Never started (emergency latched, touched, invalid pose).
    Refused,
}

/// What became of a goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GoalStatus {
    #[serde(flatten)]
    pub header: Header,
    pub goal_id: String,
    pub source: String,
    pub state: GoalState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// A latched emergency stop, as the state reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LatchedEmergency {
    pub cause: EmergencyCause,
    pub detail: String,
    pub since_s: f64,
}

/// The current goal, as the state reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CurrentGoal {
    pub goal_id: String,
    pub source: String,
    pub pose: Pose,
}

/// Timing of the node's sensing loop.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct LoopStats {
    pub rate_hz: f64,
    pub ticks: u64,
    /// Ticks whose work did not fit in the period.
    pub overruns: u64,
    /// Lateness of the tick's start behind its deadline, over the last
    /// second: median, 99th percentile and maximum.
    pub jitter_p50_s: f64,
    pub jitter_p99_s: f64,
    pub jitter_max_s: f64,
    /// The tick's own work, from waking to sleeping again, over the last
    /// second: median and maximum. At 1 kHz a median of 10 us is 1 % of a
    /// core; the rest of the node's CPU is the cost of waking up. (Absent,
    /// 0, from nodes older than these fields.)
    #[serde(default)]
    pub work_p50_s: f64,
    #[serde(default)]
    pub work_max_s: f64,
}

/// A robot's state (published at 50 Hz, and answered by its queryable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotState {
    #[serde(flatten)]
    pub header: Header,
    pub pose: Pose,
    pub velocity_mps: [f64; 3],
    pub acceleration_mps2: [f64; 3],
    pub motion: MotionState,
    pub goal: Option<CurrentGoal>,
    pub emergency: Option<LatchedEmergency>,
    /// A touch is in progress.
    pub touched: bool,
    /// The tare has learned the sensors' bias (until then nothing is
    /// recognised and goals are refused).
    pub tared: bool,
    /// Why the tare is not ready ("shell touched during tare ..."), or
    /// that it is provisional; absent once it is ready (0 to 1000
    /// characters).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tare_note: Option<String>,
    /// The last command recognized, with its stamp.
    pub last_command: Option<Command>,
    pub last_command_s: Option<f64>,
    /// The sensor source: `sim`, `replay` or `zenoh`.
    pub source: String,
    /// The version of the gateway's shared configuration the node runs;
    /// absent while it runs its own file's (before any gateway pushed one).
    #[serde(default)]
    pub config_version: Option<u64>,
    #[serde(rename = "loop")]
    pub loop_stats: LoopStats,
    /// What the node measures about its sensors and its tare: in a
    /// published state at least once a second and whenever its level
    /// changes, absent from the ones between (the state queryable and the
    /// gateway's robot view always hold the last one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub health: Option<crate::health::SensorHealth>,
}

/// A virtual touch for a simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TouchRequest {
    pub schema: u32,
    pub touch: VirtualTouch,
}

/// Clears a latched emergency stop (refused while the shell is pressed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ResetRequest {
    pub schema: u32,
    /// Who asks, kept in the history (1 to 64 characters).
    pub by: String,
    /// Why (1 to 500 characters).
    pub reason: String,
    /// When the sender gives up on an answer: past it, the node refuses the
    /// request instead of applying it late.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline: Option<Deadline>,
}

/// When a request is void: `timeout_s` after `sent_s`, on the sender's wall
/// clock. A node whose clock disagrees with `sent_s` by more than
/// [`Deadline::MAX_SKEW_S`] counts the timeout from its own receipt
/// instead (so a badly set clock can delay a request, never void them all).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Deadline {
    /// Unix seconds, the sender's clock.
    pub sent_s: f64,
    /// In (0, 60] s.
    pub timeout_s: f64,
}

impl Deadline {
    /// Clocks further apart than this are not trusted with the deadline.
    pub const MAX_SKEW_S: f64 = 30.0;
    /// The longest timeout a request may carry.
    pub const MAX_TIMEOUT_S: f64 = 60.0;

    /// When the request expires, on the receiver's clock: `now_s` is the
    /// receiver's wall clock when the request arrived.
    pub fn expires_s(&self, now_s: f64) -> f64 {
        let timeout = self.timeout_s.clamp(0.0, Deadline::MAX_TIMEOUT_S);
        if (now_s - self.sent_s).abs() <= Deadline::MAX_SKEW_S {
            self.sent_s + timeout
        } else {
            now_s + timeout
        }
    }
}

/// Replaces the node's live sensing configuration (the sections armor,
/// sensors, tare, contact and recognition of `config/node.toml`, as JSON; a
/// missing key takes its default). `node`, `arm` and `sim` are each node's
/// own and never sent. Validated first; refused during a touch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ConfigUpdate {
    pub schema: u32,
    /// Who changed it (1 to 64 characters).
    pub by: String,
    #[schema(value_type = Object)]
    pub config: SensingConfig,
    /// The version of the gateway's shared configuration this is (absent
    /// when sent by hand); the node reports it in its state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<u64>,
    /// Past it, the node refuses the update instead of applying it late.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline: Option<Deadline>,
}

/// The node's active live sensing configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NodeConfigDoc {
    #[serde(flatten)]
    pub header: Header,
    #[schema(value_type = Object)]
    pub config: SensingConfig,
}

/// The answer to a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Reply {
    pub schema: u32,
    pub accepted: bool,
    /// Why it was refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl Reply {
    pub fn accepted() -> Reply {
        Reply {
            schema: SCHEMA_VERSION,
            accepted: true,
            reason: None,
        }
    }

    /// A refusal; its reason cut to [`limits::DETAIL`](crate::limits::DETAIL)
    /// (a long list of problems still fits the reply).
    pub fn refused(reason: impl Into<String>) -> Reply {
        Reply {
            schema: SCHEMA_VERSION,
            accepted: false,
            reason: Some(crate::schema::clip(
                reason.into(),
                crate::limits::DETAIL.chars.1,
            )),
        }
    }
}

/// A gateway's heartbeat (`gateway/<id>/heartbeat`): it runs. A node whose
/// goal's gateway has sent heartbeats and then falls silent for the
/// deadman time stops the goal, hung as well as dead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Heartbeat {
    pub schema: u32,
    /// +1 for every heartbeat.
    pub seq: u64,
}

/// Raw readings from an external sensor driver, in the node's configured
/// layout (three values per three-axis sensor, or fx fy fz mx my mz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SensorSample {
    pub schema: u32,
    pub readings: Vec<f64>,
    /// When the driver took the sample, s on its own steady clock (any
    /// origin, 0 to 1e11): the node then runs on the samples' own spacing,
    /// as a replay of them would, whatever the network does to their
    /// arrival. Absent: spaced by their arrival.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp_s: Option<f64>,
}

versioned_by_header!(
    ContactEvent,
    CommandEvent,
    EmergencyEvent,
    WrenchEvent,
    GoalStatus,
    RobotState,
    NodeConfigDoc
);
versioned_by_field!(
    Goal,
    TouchRequest,
    ResetRequest,
    ConfigUpdate,
    Reply,
    SensorSample,
    Heartbeat
);

/// Why a payload could not be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodeError(pub String);

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DecodeError {}

/// Why a payload could not be written.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("encoding a {what} payload")]
    Json {
        what: &'static str,
        source: serde_json::Error,
    },
    /// A field out of its documented range (a non-finite number, say):
    /// never put on the wire.
    #[error("a {what} payload with {problems}")]
    OutOfRange {
        what: &'static str,
        problems: String,
    },
}

/// The JSON bytes of a payload, every field checked against its
/// documented range first ([`crate::limits`]).
pub fn encode<T: Serialize + Checked>(msg: &T) -> Result<Vec<u8>, EncodeError> {
    if let Some(problems) = problems_of(msg) {
        return Err(EncodeError::OutOfRange {
            what: short_name::<T>(),
            problems,
        });
    }
    serde_json::to_vec(msg).map_err(|source| EncodeError::Json {
        what: short_name::<T>(),
        source,
    })
}

/// The problems of a payload, joined, if it has any.
fn problems_of<T: Checked>(msg: &T) -> Option<String> {
    let mut problems = Vec::new();
    msg.check_fields(&mut problems);
    (!problems.is_empty()).then(|| crate::schema::joined(&problems))
}

fn short_name<T>() -> &'static str {
    std::any::type_name::<T>().rsplit("::").next().unwrap_or("")
}

/// Reads a payload: its size, its shape, its schema version, then every
/// field against its documented range ([`crate::limits`]).
pub fn decode<T: DeserializeOwned + Versioned + Checked>(bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(DecodeError(format!(
            "a {} payload of {} bytes is larger than the {MAX_PAYLOAD_BYTES} bytes allowed",
            short_name::<T>(),
            bytes.len()
        )));
    }
    let msg: T = serde_json::from_slice(bytes)
        .map_err(|e| DecodeError(format!("not a valid {} payload: {e}", short_name::<T>())))?;
    if msg.schema() != SCHEMA_VERSION {
        return Err(DecodeError(format!(
            "schema version {} is not supported (this side speaks {SCHEMA_VERSION})",
            msg.schema()
        )));
    }
    if let Some(problems) = problems_of(&msg) {
        return Err(DecodeError(format!(
            "a {} payload with {problems}",
            short_name::<T>()
        )));
    }
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_round_trip_with_a_flat_header() {
        let e = EmergencyEvent {
            header: Header::new("a", 7, 1.5),
            state: EmergencyState::Raised,
            cause: EmergencyCause::ForceRate,
            detail: "d|F|/dt 812 N/s".into(),
            reset_by: None,
            reset_reason: None,
        };
        let bytes = encode(&e).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(v["schema"], SCHEMA_VERSION);
        assert_eq!(v["robot"], "a");
        assert_eq!(v["seq"], 7);
        assert_eq!(v["cause"], "force_rate");
        assert_eq!(decode::<EmergencyEvent>(&bytes).unwrap(), e);
    }

    #[test]
    fn requests_of_another_schema_or_shape_are_refused_with_a_reason() {
        let err = decode::<ResetRequest>(br#"{"schema":1,"by":"x","reason":"y"}"#).unwrap_err();
        assert!(err.0.contains("schema version 1"), "{err}");
        let err = decode::<ResetRequest>(br#"{"schema":2,"by":"x"}"#).unwrap_err();
        assert!(
            err.0.contains("ResetRequest") && err.0.contains("reason"),
            "{err}"
        );
        let err = decode::<Goal>(b"not json").unwrap_err();
        assert!(err.0.contains("Goal"), "{err}");
    }

    #[test]
    fn a_touch_request_reads_like_a_scenario_episode() {
        let t: TouchRequest = decode(
            br#"{"schema":2,"touch":{"kind":"slap","point_m":[0.0,0.0,0.107],"peak_n":12.0}}"#,
        )
        .unwrap();
        assert!(matches!(t.touch, VirtualTouch::Slap { peak_n, .. } if peak_n == 12.0));
    }
}
