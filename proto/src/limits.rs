//! The documented range of every field of every Zenoh payload, checked by
//! [`decode`] on the way in and by
//! [`encode`] on the way out: a string too long, a list
//! too long, a number out of range or not finite is refused with the dotted
//! path of the field, at every entry point (a node's subscribers and
//! queryables, the gateway's subscribers), before it reaches a loop, a
//! history or another message. A payload larger than
//! [`MAX_PAYLOAD_BYTES`] is refused before it is parsed.
//!
//! | what | limit |
//! |---|---|
//! | robot, gateway and goal source ids | [`ID`]: 1 to 64 characters (and [`check_id`](crate::keys::check_id)'s alphabet where they become keys) |
//! | goal ids | [`GOAL_ID`]: 1 to 128 characters |
//! | `by` (who asks) | [`BY`]: 1 to 64 characters |
//! | a reset's reason | [`REASON`]: 1 to 500 characters |
//! | details and refusal reasons a node writes | [`DETAIL`]: 0 to 1000 characters |
//! | stamps, Unix seconds | [`STAMP_S`]: 0 to 1e11 |
//! | positions in the workspace, m | [`WORKSPACE_M`]: ±10 |
//! | contact points and their sigma, armor frame, m | [`ARMOR_M`]: ±10 |
//! | forces, N, and moments, N m | [`FORCE_N`]: ±1e9 (rates ±1e12 N/s) |
//! | raw sensor readings | [`READING`]: ±1e5 each, 1 to 192 of them (64 three-axis sensors) |
//! | speeds, m/s | [`SPEED_MPS`]: 0 to 10 (the arm caps them at its own limit) |
//! | a deadline's timeout, s | (0, 60] |

use crate::Command;
use crate::config::{ANGLE_RAD, WORKSPACE_M};
use crate::msg::*;
#[cfg(doc)]
use crate::msg::{decode, encode};
use crate::schema::{Limit, Problem, Value, above, any, chars, range};
use crate::touch::VirtualTouch;

/// The largest payload any key accepts, bytes. A sensing configuration with
/// its defaults is about 4 KiB; the gateway refuses to store one whose push
/// would not fit (64 built-in templates of 256 points could).
pub const MAX_PAYLOAD_BYTES: usize = 256 * 1024;
/// Robot and gateway ids, a goal's source.
pub const ID: Limit = chars(1, 64);
/// A goal id: a gateway's id, its process nonce and a counter.
pub const GOAL_ID: Limit = chars(1, 128);
/// Who asks for something.
pub const BY: Limit = chars(1, 64);
/// Why a reset is asked.
pub const REASON: Limit = chars(1, 500);
/// What a node says: an emergency's detail, a refusal's reason.
pub const DETAIL: Limit = chars(0, 1000);
/// A taught gesture's name: 1 to 48 characters (`gesture:<name>` stays
/// within [`BY`] where a goal records who asked), each an ASCII letter,
/// digit, `_` or `-` ([`gesture_name_problem`] checks the characters).
pub const GESTURE_NAME: Limit = chars(1, 48);

/// What is wrong with the characters of a taught gesture's name, if
/// anything ([`GESTURE_NAME`] bounds its length).
pub fn gesture_name_problem(name: &str) -> Option<String> {
    let bad = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))?;
    Some(format!(
        "may hold only ASCII letters, digits, `_` and `-`, not {bad:?}"
    ))
}

/// A wall-clock stamp, Unix seconds.
pub const STAMP_S: Limit = range(0.0, 1e11);
/// A point of the armor frame, m.
pub const ARMOR_M: Limit = range(-10.0, 10.0);
/// A force (N) or a moment (N m): far beyond what the readings' own limit
/// ([`READING`], 192 of them) can sum to, so that a real stop's figures are
/// never refused; the bound is what keeps them finite.
pub const FORCE_N: Limit = range(-1e9, 1e9);
/// A rate of force, N/s.
pub const FORCE_RATE: Limit = range(-1e12, 1e12);
/// One raw reading of a sensor driver (counts converted to N or N m).
pub const READING: Limit = range(-1e5, 1e5).items(1, 192);
/// A speed, m/s.
pub const SPEED_MPS: Limit = range(0.0, 10.0);
/// A goal's cruise speed, m/s.
pub const CRUISE_MPS: Limit = above(0.0, 10.0);
/// Durations a node reports about its loop, s.
pub const LOOP_S: Limit = range(0.0, 1e6);

/// A payload whose every field is within its documented range.
pub trait Checked {
    /// Adds a problem naming the field for each value out of its range.
    fn check_fields(&self, p: &mut Vec<Problem>);
}

fn at<T: Value>(p: &mut Vec<Problem>, path: &str, v: &T, limit: Limit) {
    v.check(path, &limit, p);
}

fn header(p: &mut Vec<Problem>, h: &Header) {
    at(p, "robot", &h.robot, ID);
    at(p, "stamp_s", &h.stamp_s, STAMP_S);
}

fn pose(p: &mut Vec<Problem>, path: &str, pose: &Pose) {
    at(
        p,
        &format!("{path}.position_m"),
        &pose.position_m,
        WORKSPACE_M,
    );
    at(p, &format!("{path}.rpy_rad"), &pose.rpy_rad, ANGLE_RAD);
}

fn deadline(p: &mut Vec<Problem>, d: &Option<Deadline>) {
    if let Some(d) = d {
        at(p, "deadline.sent_s", &d.sent_s, STAMP_S);
        at(
            p,
            "deadline.timeout_s",
            &d.timeout_s,
            above(0.0, Deadline::MAX_TIMEOUT_S),
        );
    }
}

fn contact(p: &mut Vec<Problem>, c: &ContactInfo) {
    at(p, "position_m", &c.position_m, ARMOR_M);
    at(p, "sigma_m", &c.sigma_m, ARMOR_M);
    at(p, "force_n", &c.force_n, FORCE_N);
    at(p, "force_norm_n", &c.force_norm_n, FORCE_N);
    at(p, "face", &c.face, chars(0, 64));
    if c.flags.len() > 16 {
        p.push(Problem {
            field: "flags".into(),
            message: format!("must have 0 to 16 items, has {}", c.flags.len()),
        });
    }
    at(p, "follow_speed_mps", &c.follow_speed_mps, SPEED_MPS);
}

fn recognized(p: &mut Vec<Problem>, r: &Recognized) {
    at(p, "force_norm_n", &r.force_norm_n, FORCE_N);
    at(p, "force_rate_n_per_s", &r.force_rate_n_per_s, FORCE_RATE);
    // A unit vector; rounding may put a component a hair past 1.
    at(p, "direction", &r.direction, range(-1.001, 1.001));
    at(p, "speed_mps", &r.speed_mps, SPEED_MPS);
    at(p, "start_m", &r.start_m, ARMOR_M);
    at(p, "stroke_length_m", &r.stroke_length_m, range(0.0, 10.0));
    at(p, "area_margin_m", &r.area_margin_m, ARMOR_M);
    at(p, "area_margin_sigma_m", &r.area_margin_sigma_m, ARMOR_M);
    match (&r.gesture, r.command) {
        (Some(name), Command::Gesture) => {
            at(p, "gesture", &r.gesture, GESTURE_NAME);
            if let Some(message) = gesture_name_problem(name) {
                p.push(Problem {
                    field: "gesture".into(),
                    message,
                });
            }
        }
        (None, Command::Gesture) => p.push(Problem {
            field: "gesture".into(),
            message: "a `gesture` command names its gesture".into(),
        }),
        (Some(_), c) => p.push(Problem {
            field: "gesture".into(),
            message: format!("only a `gesture` command names a gesture, not `{c}`"),
        }),
        (None, _) => {}
    }
}

impl Checked for ContactEvent {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        contact(p, &self.contact);
    }
}

impl Checked for CommandEvent {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        recognized(p, &self.recognized);
    }
}

impl Checked for EmergencyEvent {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        at(p, "detail", &self.detail, DETAIL);
        at(p, "reset_by", &self.reset_by, BY);
        at(p, "reset_reason", &self.reset_reason, REASON);
    }
}

impl Checked for WrenchEvent {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        at(p, "force_n", &self.force_n, FORCE_N);
        at(p, "moment_nm", &self.moment_nm, FORCE_N);
    }
}

impl Checked for Goal {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        at(p, "goal_id", &self.goal_id, GOAL_ID);
        at(p, "source", &self.source, ID);
        pose(p, "pose", &self.pose);
        at(p, "max_speed_mps", &self.max_speed_mps, CRUISE_MPS);
        deadline(p, &self.deadline);
    }
}

impl Checked for GoalStatus {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        at(p, "goal_id", &self.goal_id, GOAL_ID);
        at(p, "source", &self.source, ID);
        at(p, "reason", &self.reason, DETAIL);
    }
}

impl Checked for RobotState {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        pose(p, "pose", &self.pose);
        at(p, "velocity_mps", &self.velocity_mps, range(-100.0, 100.0));
        at(
            p,
            "acceleration_mps2",
            &self.acceleration_mps2,
            range(-1e4, 1e4),
        );
        if let Some(g) = &self.goal {
            at(p, "goal.goal_id", &g.goal_id, GOAL_ID);
            at(p, "goal.source", &g.source, ID);
            pose(p, "goal.pose", &g.pose);
        }
        if let Some(e) = &self.emergency {
            at(p, "emergency.detail", &e.detail, DETAIL);
            at(p, "emergency.since_s", &e.since_s, STAMP_S);
        }
        at(p, "tare_note", &self.tare_note, DETAIL);
        if let Some(h) = &self.health {
            crate::schema::check_doc(h, "health", p);
        }
        at(p, "last_command_s", &self.last_command_s, STAMP_S);
        at(p, "source", &self.source, chars(1, 16));
        let l = &self.loop_stats;
        at(p, "loop.rate_hz", &l.rate_hz, range(0.0, 1e5));
        for (name, v) in [
            ("loop.jitter_p50_s", l.jitter_p50_s),
            ("loop.jitter_p99_s", l.jitter_p99_s),
            ("loop.jitter_max_s", l.jitter_max_s),
            ("loop.work_p50_s", l.work_p50_s),
            ("loop.work_max_s", l.work_max_s),
        ] {
            at(p, name, &v, LOOP_S);
        }
    }
}

impl Checked for TouchRequest {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        crate::schema::check_doc::<VirtualTouch>(&self.touch, "touch", p);
    }
}

impl Checked for ResetRequest {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        at(p, "by", &self.by, BY);
        at(p, "reason", &self.reason, REASON);
        deadline(p, &self.deadline);
    }
}

impl Checked for ConfigUpdate {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        at(p, "by", &self.by, BY);
        crate::schema::check_doc(&self.config, "config", p);
        at(p, "version", &self.version, any());
        deadline(p, &self.deadline);
    }
}

impl Checked for NodeConfigDoc {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        header(p, &self.header);
        crate::schema::check_doc(&self.config, "config", p);
    }
}

impl Checked for Reply {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        at(p, "reason", &self.reason, DETAIL);
    }
}

impl Checked for Heartbeat {
    fn check_fields(&self, _: &mut Vec<Problem>) {}
}

impl Checked for SensorSample {
    fn check_fields(&self, p: &mut Vec<Problem>) {
        at(p, "readings", &self.readings, READING);
        at(p, "stamp_s", &self.stamp_s, STAMP_S);
    }
}

#[cfg(test)]
mod tests {
    use super::gesture_name_problem;
    use crate::msg::{self, CommandEvent, Goal, ResetRequest, SensorSample};

    #[test]
    fn an_oversized_string_is_refused_naming_its_field() {
        let goal_id = "g".repeat(5_000_000);
        let json = format!(
            r#"{{"schema":2,"goal_id":"{goal_id}","source":"gw","pose":{{"position_m":[0,0,0]}}}}"#
        );
        let err = msg::decode::<Goal>(json.as_bytes()).unwrap_err();
        assert!(err.0.contains("larger than"), "{err}");
        let json = format!(
            r#"{{"schema":2,"goal_id":"{}","source":"gw","pose":{{"position_m":[0,0,0]}}}}"#,
            "g".repeat(129)
        );
        let err = msg::decode::<Goal>(json.as_bytes()).unwrap_err();
        assert!(
            err.0
                .contains("goal_id: must have 1 to 128 characters, has 129"),
            "{err}"
        );
        let by = "b".repeat(65);
        let json = format!(r#"{{"schema":2,"by":"{by}","reason":"r"}}"#);
        let err = msg::decode::<ResetRequest>(json.as_bytes()).unwrap_err();
        assert!(err.0.contains("by: must have 1 to 64"), "{err}");
    }

    #[test]
    fn numbers_out_of_range_or_not_finite_are_refused() {
        let err = msg::decode::<Goal>(
            br#"{"schema":2,"goal_id":"g","source":"gw","pose":{"position_m":[0,0,1e308]}}"#,
        )
        .unwrap_err();
        assert!(err.0.contains("pose.position_m"), "{err}");
        let err =
            msg::decode::<SensorSample>(br#"{"schema":2,"readings":[1e300,0,0]}"#).unwrap_err();
        assert!(err.0.contains("readings[0]"), "{err}");
        let err = msg::decode::<SensorSample>(br#"{"schema":2,"readings":[]}"#).unwrap_err();
        assert!(err.0.contains("readings: must have 1 to 192"), "{err}");
        // A non-finite value never reaches the wire.
        let e = msg::WrenchEvent {
            header: msg::Header::new("a", 1, 1.0),
            force_n: [f64::NAN, 0.0, 0.0],
            moment_nm: [0.0; 3],
        };
        let err = msg::encode(&e).unwrap_err().to_string();
        assert!(err.contains("force_n"), "{err}");
    }

    #[test]
    fn a_gesture_command_names_its_gesture_and_only_it_does() {
        let command = |c: &str, gesture: &str| {
            format!(
                r#"{{"schema":2,"robot":"a","seq":1,"stamp_s":1.0,"command":"{c}","force_norm_n":2.0,"force_rate_n_per_s":0.0{gesture}}}"#
            )
        };
        let ok = command("gesture", r#","gesture":"ell-2_b""#);
        assert!(msg::decode::<CommandEvent>(ok.as_bytes()).is_ok(), "{ok}");
        for (c, g, why) in [
            ("gesture", "", "names its gesture"),
            ("gesture", r#","gesture":"an ell""#, "not ' '"),
            ("gesture", r#","gesture":"""#, "1 to 48"),
            ("move_left", r#","gesture":"ell""#, "not `move_left`"),
        ] {
            let err = msg::decode::<CommandEvent>(command(c, g).as_bytes()).unwrap_err();
            assert!(
                err.0.contains("gesture") && err.0.contains(why),
                "{c} {g}: {err}"
            );
        }
        assert_eq!(gesture_name_problem("ell"), None);
        let long = command("gesture", &format!(r#","gesture":"{}""#, "x".repeat(49)));
        assert!(msg::decode::<CommandEvent>(long.as_bytes()).is_err());
    }
}

/// Hostile payloads for every decoder of a network input: random bytes,
/// and valid payloads with one value replaced by anything (huge numbers,
/// long strings, wrong types, nested junk). Nothing panics; every refusal
/// names its payload type and what is wrong.
#[cfg(test)]
mod hostile {
    use crate::api::{self, GoalRequest, ResetBody, TouchBody};
    use crate::config::SharedConfig;
    use crate::msg::*;
    use crate::touch::VirtualTouch;
    use proptest::prelude::*;
    use serde_json::{Value, json};

    fn junk() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::from),
            any::<i64>().prop_map(Value::from),
            any::<f64>().prop_map(|x| json!(x)),
            prop_oneof![Just(1e308), Just(-1e308), Just(5e-324), Just(0.0)].prop_map(|x| json!(x)),
            "[ -~]{0,40}".prop_map(Value::from),
            (0usize..200_000).prop_map(|n| Value::from("x".repeat(n))),
        ];
        leaf.prop_recursive(3, 24, 6, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6).prop_map(Value::from),
                prop::collection::btree_map("[a-z_]{1,12}", inner, 0..4)
                    .prop_map(|m| Value::Object(m.into_iter().collect())),
            ]
        })
    }

    /// Every place in a document where a value sits.
    fn slots(v: &Value, at: &mut Vec<Vec<Value>>, path: Vec<Value>) {
        at.push(path.clone());
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    let mut p = path.clone();
                    p.push(Value::from(k.clone()));
                    slots(x, at, p);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    let mut p = path.clone();
                    p.push(Value::from(i));
                    slots(x, at, p);
                }
            }
            _ => {}
        }
    }

    fn replace(v: &mut Value, path: &[Value], with: Value) {
        match path.split_first() {
            None => *v = with,
            Some((k, rest)) => {
                let next = match k {
                    Value::String(k) => v.get_mut(k.as_str()),
                    Value::Number(i) => v.get_mut(i.as_u64().unwrap_or(0) as usize),
                    _ => None,
                };
                if let Some(n) = next {
                    replace(n, rest, with);
                }
            }
        }
    }

    /// A valid payload of each network input, as JSON.
    fn samples() -> Vec<(&'static str, Value)> {
        let touch = json!({ "kind": "press", "point_m": [0.1, 0.0, 0.05], "force_n": 3.0 });
        vec![
            (
                "goal",
                json!({ "schema": 2, "goal_id": "g-1", "source": "gw", "pose": { "position_m": [0.1, 0.4, 0.3], "rpy_rad": [0.0, 0.0, 0.0] }, "max_speed_mps": 0.1 }),
            ),
            ("touch", json!({ "schema": 2, "touch": touch })),
            (
                "reset",
                json!({ "schema": 2, "by": "a", "reason": "r", "deadline": { "sent_s": 1.0e9, "timeout_s": 3.0 } }),
            ),
            (
                "config",
                json!({ "schema": 2, "by": "a", "config": { "recognition": { "emergency_force_n": 20.0 } }, "version": 3 }),
            ),
            (
                "sensors",
                json!({ "schema": 2, "readings": [0.1, 0.2, -1.0] }),
            ),
            ("heartbeat", json!({ "schema": 2, "seq": 1 })),
            (
                "contact",
                json!({ "schema": 2, "robot": "a", "seq": 1, "stamp_s": 1.0e9, "phase": "start", "position_m": [0.0, 0.0, 0.1], "sigma_m": [0.001, 0.001, 0.001], "force_n": [0.0, 0.0, -1.0], "force_norm_n": 1.0, "face": "top", "flags": [] }),
            ),
            (
                "emergency",
                json!({ "schema": 2, "robot": "a", "seq": 1, "stamp_s": 1.0e9, "state": "raised", "cause": "force", "detail": "26 N" }),
            ),
            (
                "goal_status",
                json!({ "schema": 2, "robot": "a", "seq": 1, "stamp_s": 1.0e9, "goal_id": "g", "source": "gw", "state": "active" }),
            ),
            (
                "http_goal",
                json!({ "territory": "t", "level": "home", "by": "a" }),
            ),
            ("http_reset", json!({ "by": "a", "reason": "r" })),
            ("http_touch", json!({ "touch": touch })),
            (
                "http_config",
                serde_json::to_value(SharedConfig::default()).unwrap(),
            ),
        ]
    }

    /// Decodes `bytes` as the input `kind`; a refusal's text.
    fn decode_as(kind: &str, bytes: &[u8]) -> Result<(), String> {
        fn zenoh<T: serde::de::DeserializeOwned + Versioned + Checked>(
            b: &[u8],
        ) -> Result<(), String> {
            decode::<T>(b).map(|_| ()).map_err(|e| e.0)
        }
        fn http<T: serde::de::DeserializeOwned + crate::schema::Value>(
            b: &[u8],
        ) -> Result<(), String> {
            let t: T = serde_json::from_slice(b).map_err(|e| format!("body: {e}"))?;
            api::check(&t).map_err(|p| {
                p.iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; ")
            })
        }
        match kind {
            "goal" => zenoh::<Goal>(bytes),
            "touch" => zenoh::<TouchRequest>(bytes),
            "reset" => zenoh::<ResetRequest>(bytes),
            "config" => zenoh::<ConfigUpdate>(bytes),
            "sensors" => zenoh::<SensorSample>(bytes),
            "heartbeat" => zenoh::<Heartbeat>(bytes),
            "contact" => zenoh::<ContactEvent>(bytes),
            "emergency" => zenoh::<EmergencyEvent>(bytes),
            "goal_status" => zenoh::<GoalStatus>(bytes),
            "http_goal" => http::<GoalRequest>(bytes),
            "http_reset" => http::<ResetBody>(bytes),
            "http_touch" => {
                let t: TouchBody =
                    serde_json::from_slice(bytes).map_err(|e| format!("body: {e}"))?;
                api::check_at::<VirtualTouch>(&t.touch, "touch").map_err(|p| {
                    p.iter()
                        .map(ToString::to_string)
                        .collect::<Vec<_>>()
                        .join("; ")
                })
            }
            "http_config" => http::<SharedConfig>(bytes),
            other => panic!("{other}"),
        }
    }

    /// A refusal says what is wrong: a field and its range, the payload
    /// type and serde's reason, or the size or schema version.
    fn names_the_problem(why: &str) -> bool {
        !why.is_empty()
            && (why.contains(':') || why.contains("larger than") || why.contains("schema version"))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, rng_seed: proptest::test_runner::RngSeed::Fixed(20261217), ..ProptestConfig::default() })]

        #[test]
        fn random_bytes_are_refused_with_a_reason(kind in 0usize..13, bytes in prop::collection::vec(any::<u8>(), 0..600)) {
            let (name, _) = samples()[kind].clone();
            if let Err(why) = decode_as(name, &bytes) {
                prop_assert!(names_the_problem(&why), "{name}: {why}");
            }
        }

        #[test]
        fn a_valid_payload_with_any_value_replaced_never_panics(kind in 0usize..13, pick in any::<prop::sample::Index>(), with in junk()) {
            let (name, mut doc) = samples()[kind].clone();
            prop_assert!(decode_as(name, doc.to_string().as_bytes()).is_ok(), "{name}: the sample itself");
            let mut at = Vec::new();
            slots(&doc, &mut at, Vec::new());
            let path = at[pick.index(at.len())].clone();
            replace(&mut doc, &path, with);
            if let Err(why) = decode_as(name, doc.to_string().as_bytes()) {
                prop_assert!(names_the_problem(&why), "{name}: {why}");
            }
        }
    }
}
