//! The JSON payloads on the keys of [`crate::keys`], each declared once with
//! [`payload!`](macro@crate::payload): a field, its meaning and its documented
//! range (a name of [`crate::ranges`]) together.
//!
//! Events published by a node carry a [`Header`] (schema version, robot id,
//! per-key sequence number, wall-clock stamp); requests sent to a node carry
//! at least the schema version. [`encode`] and [`decode`] are the one entry
//! point for both directions; [`decode`] refuses a payload of another schema
//! version, or with a field out of its range, with a message saying so.

use crate::config::SensingConfig;
pub use crate::payload::{DecodeError, EncodeError, Payload, decode, encode};
use crate::ranges::{
    ANGLE_RAD, ARMOR_M, BY, CRUISE_MPS, DETAIL, EPOCH, FORCE_N, FORCE_RATE, GESTURE_NAME, GOAL_ID,
    ID, LOOP_S, READING, REASON, SPEED_MPS, STAMP_S, WORKSPACE_M,
};
use crate::schema::{FieldProblem, above, any, chars, flat, join, range};
use crate::touch::VirtualTouch;
use crate::{Command, ContactFlag, ContactPhase, EmergencyCause, SCHEMA_VERSION};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

crate::payload! {
    /// Who sends a command to a robot, and with what right: every goal,
    /// reset, virtual touch and configuration push carries the sending
    /// gateway's id and its epoch. A node refuses a command whose epoch is
    /// below the highest it has seen, or equal to it from another gateway
    /// (the fencing that keeps a cell to one active gateway).
    pub struct Fence {
        /// The sending gateway's id.
        pub source: String; ID,
        /// Its epoch: when its tenure as the cell's active gateway began, ms
        /// since 1970; every new holder's is higher.
        pub epoch: u64; EPOCH,
    }
}

crate::payload! {
    /// Common fields of every event a node publishes.
    pub struct Header {
        /// [`SCHEMA_VERSION`] of the payload.
        pub schema: u32; any(),
        /// The publishing robot.
        pub robot: String; ID,
        /// Per key and robot, +1 for every message (gaps mean loss, repeats
        /// duplicates).
        pub seq: u64; any(),
        /// Wall-clock time of the sample the event is about, seconds since the
        /// Unix epoch.
        pub stamp_s: f64; STAMP_S,
        /// The publisher's start, ms since the Unix epoch: a restarted node
        /// counts `seq` from 1 again, and (robot, boot, key, seq) names one
        /// event whichever gateway heard it. 0 (or absent): a publisher
        /// that does not say.
        #[serde(default)]
        pub boot: u64; any(),
    }
}

impl Header {
    pub fn new(robot: &str, seq: u64, stamp_s: f64) -> Header {
        Header {
            schema: SCHEMA_VERSION,
            robot: robot.to_owned(),
            seq,
            stamp_s,
            boot: 0,
        }
    }

    /// The same header from a publisher that started at `boot` (ms).
    pub fn with_boot(self, boot: u64) -> Header {
        Header { boot, ..self }
    }
}

crate::payload! {
    version = header.schema;
    /// A touch on the shell: its start, updates (decimated) and end.
    pub struct ContactEvent {
        #[serde(flatten)]
        pub header: Header; flat(),
        #[serde(flatten)]
        pub contact: ContactInfo; flat(),
    }
}

crate::payload! {
    /// What one sample of a touch tells: where, how hard, on which surface.
    /// The same fields in `haptic-node replay`'s `contact` lines.
    pub struct ContactInfo {
        pub phase: ContactPhase; any(),
        /// Contact point, armor frame, m; absent until the touch could be located.
        pub position_m: Option<[f64; 3]>; ARMOR_M,
        /// 1-sigma of each coordinate of the point, m.
        pub sigma_m: Option<[f64; 3]>; ARMOR_M,
        /// External force, armor frame, N.
        pub force_n: [f64; 3]; FORCE_N,
        /// |F|, N.
        pub force_norm_n: f64; FORCE_N,
        /// The shell surface touched.
        pub face: Option<String>; chars(0, 64),
        pub flags: Vec<ContactFlag>; any().items(0, 16),
        /// While following: the speed commanded to the arm, m/s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub follow_speed_mps: Option<f64>; SPEED_MPS,
    }
}

crate::payload! {
    version = header.schema;
    /// A recognized command.
    pub struct CommandEvent {
        #[serde(flatten)]
        pub header: Header; flat(),
        #[serde(flatten)]
        pub recognized: Recognized; flat(),
    }
}

crate::payload! {
    rules = gesture_rule;
    /// What the recognizer decided, with its own figures. The same fields in
    /// `haptic-node replay`'s `command` lines.
    pub struct Recognized {
        pub command: Command; any(),
        /// For an emergency stop: what tripped it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub cause: Option<EmergencyCause>; any(),
        /// |F| when decided (smoothed), N.
        pub force_norm_n: f64; FORCE_N,
        /// d|F|/dt when decided, N/s.
        pub force_rate_n_per_s: f64; FORCE_RATE,
        /// For following: unit direction of motion, armor frame (rounding
        /// may put a component a hair past 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub direction: Option<[f64; 3]>; range(-1.001, 1.001),
        /// For following: the speed at the start, m/s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub speed_mps: Option<f64>; SPEED_MPS,
        /// Where the touch started, armor frame, m.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub start_m: Option<[f64; 3]>; ARMOR_M,
        /// For a stroke: its length, m.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub stroke_length_m: Option<f64>; range(0.0, 10.0),
        /// For a `gesture` command: the taught gesture's name (1 to 48
        /// letters, digits, `_` or `-`), shown as `gesture:<name>`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub gesture: Option<String>; GESTURE_NAME,
        /// For following and strokes: how far inside the gesture area the
        /// touch was judged to start (negative: outside), m; the decision's
        /// margin.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub area_margin_m: Option<f64>; ARMOR_M,
        /// That start point's 1-sigma, m: a margin within a few of them was
        /// decided on more evidence (did the point slide?).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub area_margin_sigma_m: Option<f64>; ARMOR_M,
    }
}

/// A `gesture` command names its gesture, and only it does.
fn gesture_rule(r: &Recognized, path: &str, problems: &mut Vec<FieldProblem>) {
    let message = match (&r.gesture, r.command) {
        (None, Command::Gesture) => "a `gesture` command names its gesture".to_owned(),
        (Some(_), c) if c != Command::Gesture => {
            format!("only a `gesture` command names a gesture, not `{c}`")
        }
        _ => return,
    };
    problems.push(FieldProblem {
        field: join(path, "gesture"),
        message,
    });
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

crate::payload! {
    version = header.schema;
    /// An emergency stop raised by the node's own reflex, or cleared by a reset.
    pub struct EmergencyEvent {
        #[serde(flatten)]
        pub header: Header; flat(),
        pub state: EmergencyState; any(),
        pub cause: EmergencyCause; any(),
        /// Human-readable: the force, the rate, or which sensor failed how.
        pub detail: String; DETAIL,
        /// For a clear: who reset it and why.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub reset_by: Option<String>; BY,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub reset_reason: Option<String>; REASON,
    }
}

crate::payload! {
    version = header.schema;
    /// The external wrench at the standard point, armor frame.
    pub struct WrenchEvent {
        #[serde(flatten)]
        pub header: Header; flat(),
        pub force_n: [f64; 3]; FORCE_N,
        pub moment_nm: [f64; 3]; FORCE_N,
    }
}

crate::payload! {
    /// A pose of the armor frame in the workspace frame.
    #[derive(Copy)]
    pub struct Pose {
        pub position_m: [f64; 3]; WORKSPACE_M,
        /// Roll, pitch, yaw about the fixed x, y, z axes (REP 103).
        #[serde(default)]
        pub rpy_rad: [f64; 3]; ANGLE_RAD,
    }
}

crate::payload! {
    /// The box the arm's armor frame stays in, workspace frame (a node's
    /// `[arm] bounds_min_m` and `bounds_max_m`): goals outside it are
    /// refused by the node, places outside it by the gateway.
    #[derive(Copy)]
    pub struct Reach {
        pub min_m: [f64; 3]; WORKSPACE_M,
        pub max_m: [f64; 3]; WORKSPACE_M,
    }
}

impl Reach {
    /// Whether `p` is inside (1 µm of rounding allowed).
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.min_m[i] - 1e-6 && p[i] <= self.max_m[i] + 1e-6)
    }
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

crate::payload! {
    version = schema;
    /// A motion goal for a robot.
    pub struct Goal {
        pub schema: u32; any(),
        /// Chosen by the sender; echoed in [`GoalStatus`].
        pub goal_id: String; GOAL_ID,
        /// Who sent it (`source`): the id of a gateway whose liveliness the
        /// node sees (the deadman watches it), one of the node's gateways
        /// when it lists them (`node.gateways`), and its epoch (`epoch`),
        /// not below the highest the node has seen; any other goal is
        /// refused at once.
        #[serde(flatten)]
        pub fence: Fence; flat(),
        pub pose: Pose; any(),
        /// Cruise speed, capped by the arm's own limit.
        #[serde(default)]
        pub max_speed_mps: Option<f64>; CRUISE_MPS,
        /// Past it, the node refuses the goal instead of starting it late (a
        /// goal held up in the network must not move the arm seconds later).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub deadline: Option<Deadline>; any(),
    }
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

crate::payload! {
    version = header.schema;
    /// What became of a goal.
    pub struct GoalStatus {
        #[serde(flatten)]
        pub header: Header; flat(),
        pub goal_id: String; GOAL_ID,
        pub source: String; ID,
        pub state: GoalState; any(),
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub reason: Option<String>; DETAIL,
    }
}

crate::payload! {
    /// A latched emergency stop, as the state reports it.
    pub struct LatchedEmergency {
        pub cause: EmergencyCause; any(),
        pub detail: String; DETAIL,
        pub since_s: f64; STAMP_S,
    }
}

crate::payload! {
    /// The current goal, as the state reports it.
    pub struct CurrentGoal {
        pub goal_id: String; GOAL_ID,
        pub source: String; ID,
        pub pose: Pose; any(),
    }
}

crate::payload! {
    /// Timing of the node's sensing loop.
    #[derive(Copy, Default)]
    pub struct LoopStats {
        pub rate_hz: f64; range(0.0, 1e5),
        pub ticks: u64; any(),
        /// Ticks whose work did not fit in the period.
        pub overruns: u64; any(),
        /// Lateness of the tick's start behind its deadline, over the last
        /// second: median, 99th percentile and maximum.
        pub jitter_p50_s: f64; LOOP_S,
        pub jitter_p99_s: f64; LOOP_S,
        pub jitter_max_s: f64; LOOP_S,
        /// The tick's own work, from waking to sleeping again, over the last
        /// second: median and maximum. At 1 kHz a median of 10 us is 1 % of a
        /// core; the rest of the node's CPU is the cost of waking up. (Absent,
        /// 0, from nodes older than these fields.)
        #[serde(default)]
        pub work_p50_s: f64; LOOP_S,
        #[serde(default)]
        pub work_max_s: f64; LOOP_S,
    }
}

crate::payload! {
    version = header.schema;
    /// A robot's state (published at 50 Hz, and answered by its queryable).
    pub struct RobotState {
        #[serde(flatten)]
        pub header: Header; flat(),
        pub pose: Pose; any(),
        pub velocity_mps: [f64; 3]; range(-100.0, 100.0),
        pub acceleration_mps2: [f64; 3]; range(-1e4, 1e4),
        pub motion: MotionState; any(),
        pub goal: Option<CurrentGoal>; any(),
        pub emergency: Option<LatchedEmergency>; any(),
        /// A touch is in progress.
        pub touched: bool; any(),
        /// The tare has learned the sensors' bias (until then nothing is
        /// recognised and goals are refused).
        pub tared: bool; any(),
        /// Why the tare is not ready ("shell touched during tare ..."), or
        /// that it is provisional; absent once it is ready (0 to 1000
        /// characters).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub tare_note: Option<String>; DETAIL,
        /// The last command recognized, with its stamp.
        pub last_command: Option<Command>; any(),
        pub last_command_s: Option<f64>; STAMP_S,
        /// The sensor source: `sim`, `replay` or `zenoh`.
        pub source: String; chars(1, 16),
        /// The version of the gateway's shared configuration the node runs;
        /// absent while it runs its own file's (before any gateway pushed one).
        #[serde(default)]
        pub config_version: Option<u64>; any(),
        /// The gateway this node takes commands from: the one holding the
        /// highest epoch it has seen (absent before any).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub commanded_by: Option<Fence>; any(),
        #[serde(rename = "loop")]
        pub loop_stats: LoopStats; any().wire_name("loop"),
        /// What the node measures about its sensors and its tare: in a
        /// published state at least once a second and whenever its level
        /// changes, absent from the ones between (the state queryable and the
        /// gateway's robot view always hold the last one).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub health: Option<crate::health::SensorHealth>; any(),
        /// The node's safety envelope (its file's): with the health, at
        /// least once a second. A gateway refuses a configuration outside
        /// it before storing it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub envelope: Option<crate::config::EnvelopeConfig>; any(),
        /// Where its arm reaches: with the envelope. A gateway refuses a
        /// place outside it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub reach: Option<Reach>; any(),
    }
}

crate::payload! {
    version = schema;
    /// A virtual touch for a simulated robot.
    pub struct TouchRequest {
        pub schema: u32; any(),
        /// The sending gateway and its epoch.
        #[serde(flatten)]
        pub fence: Fence; flat(),
        pub touch: VirtualTouch; any(),
    }
}

crate::payload! {
    version = schema;
    /// Clears a latched emergency stop (refused while the shell is pressed).
    pub struct ResetRequest {
        pub schema: u32; any(),
        /// The sending gateway and its epoch.
        #[serde(flatten)]
        pub fence: Fence; flat(),
        /// Who asks, kept in the history (1 to 64 characters).
        pub by: String; BY,
        /// Why (1 to 500 characters).
        pub reason: String; REASON,
        /// When the sender gives up on an answer: past it, the node refuses the
        /// request instead of applying it late.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub deadline: Option<Deadline>; any(),
    }
}

crate::payload! {
    /// When a request is void: `timeout_s` after `sent_s`, on the sender's wall
    /// clock. A node whose clock disagrees with `sent_s` by more than
    /// [`Deadline::MAX_SKEW_S`] counts the timeout from its own receipt
    /// instead (so a badly set clock can delay a request, never void them all).
    #[derive(Copy)]
    pub struct Deadline {
        /// Unix seconds, the sender's clock.
        pub sent_s: f64; STAMP_S,
        /// In (0, 60] s.
        pub timeout_s: f64; above(0.0, Deadline::MAX_TIMEOUT_S),
    }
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

crate::payload! {
    version = schema;
    /// Replaces the node's live sensing configuration (the sections armor,
    /// sensors, tare, contact and recognition of `config/node.toml`, as JSON; a
    /// missing key takes its default). `node`, `arm` and `sim` are each node's
    /// own and never sent. Validated first; refused during a touch.
    pub struct ConfigUpdate {
        pub schema: u32; any(),
        /// The sending gateway and its epoch.
        #[serde(flatten)]
        pub fence: Fence; flat(),
        /// Who changed it (1 to 64 characters).
        pub by: String; BY,
        #[schema(value_type = Object)]
        pub config: SensingConfig; any(),
        /// The version of the gateway's shared configuration this is (absent
        /// when sent by hand); the node reports it in its state.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub version: Option<u64>; any(),
        /// Past it, the node refuses the update instead of applying it late.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub deadline: Option<Deadline>; any(),
    }
}

crate::payload! {
    version = header.schema;
    /// The node's active live sensing configuration.
    pub struct NodeConfigDoc {
        #[serde(flatten)]
        pub header: Header; flat(),
        #[schema(value_type = Object)]
        pub config: SensingConfig; any(),
    }
}

crate::payload! {
    version = schema;
    /// The answer to a request.
    pub struct Reply {
        pub schema: u32; any(),
        pub accepted: bool; any(),
        /// Why it was refused.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub reason: Option<String>; DETAIL,
    }
}

impl Reply {
    pub fn accepted() -> Reply {
        Reply {
            schema: SCHEMA_VERSION,
            accepted: true,
            reason: None,
        }
    }

    /// A refusal; its reason cut to [`DETAIL`] (a long list of problems
    /// still fits the reply).
    pub fn refused(reason: impl Into<String>) -> Reply {
        Reply {
            schema: SCHEMA_VERSION,
            accepted: false,
            reason: Some(crate::schema::clip(reason.into(), DETAIL.chars.1)),
        }
    }
}

crate::payload! {
    version = schema;
    /// A gateway's heartbeat (`gateway/<id>/heartbeat`): it runs. A node whose
    /// goal's gateway has sent heartbeats and then falls silent for the
    /// deadman time stops the goal, hung as well as dead.
    pub struct Heartbeat {
        pub schema: u32; any(),
        /// +1 for every heartbeat.
        pub seq: u64; any(),
        /// The epoch the gateway holds as the cell's active gateway; absent
        /// for a standby. A node learns the highest epoch from these (the
        /// key says which gateway) as well as from the commands it takes.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub epoch: Option<u64>; EPOCH,
    }
}

crate::payload! {
    version = schema;
    /// Raw readings from an external sensor driver, in the node's configured
    /// layout (three values per three-axis sensor, or fx fy fz mx my mz).
    pub struct SensorSample {
        pub schema: u32; any(),
        pub readings: Vec<f64>; READING,
        /// When the driver took the sample, s on its own steady clock (any
        /// origin, 0 to 1e11): the node then runs on the samples' own spacing,
        /// as a replay of them would, whatever the network does to their
        /// arrival. Absent: spaced by their arrival.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub stamp_s: Option<f64>; STAMP_S,
    }
}

crate::any_value!(
    EmergencyState,
    MotionState,
    GoalState,
    EmergencyCause,
    ContactPhase,
    ContactFlag
);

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
        let err = decode::<ResetRequest>(br#"{"schema":3,"source":"gw","epoch":1,"by":"x"}"#)
            .unwrap_err();
        assert!(
            err.0.contains("ResetRequest") && err.0.contains("reason"),
            "{err}"
        );
        let err = decode::<Goal>(b"not json").unwrap_err();
        assert!(err.0.contains("Goal"), "{err}");
        // A command without its sender's epoch, or with an epoch out of its
        // range, is refused naming it.
        let err = decode::<ResetRequest>(br#"{"schema":3,"source":"gw","by":"x","reason":"y"}"#)
            .unwrap_err();
        assert!(err.0.contains("epoch"), "{err}");
        let err = decode::<ResetRequest>(
            br#"{"schema":3,"source":"gw","epoch":0,"by":"x","reason":"y"}"#,
        )
        .unwrap_err();
        assert!(err.0.contains("epoch: must be in [1, 1e14]"), "{err}");
    }

    #[test]
    fn a_touch_request_reads_like_a_scenario_episode() {
        let t: TouchRequest = decode(
            br#"{"schema":3,"source":"gw","epoch":1,"touch":{"kind":"slap","point_m":[0.0,0.0,0.107],"peak_n":12.0}}"#,
        )
        .unwrap();
        assert!(
            matches!(t.touch, VirtualTouch::Slap(crate::touch::Slap { peak_n, .. }) if peak_n == 12.0)
        );
    }
}
