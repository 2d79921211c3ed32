//! Zenoh payloads declared once: [`payload!`](macro@crate::payload) takes a
//! struct whose every field carries its documented range on its own line
//! (a [`Limit`], usually a name of
//! [`crate::ranges`]), and generates the serde struct, its OpenAPI schema,
//! its range check naming the dotted path of each bad value, and, with
//! `version = ...;`, its [`Payload`] implementation: the schema version it
//! carries, which [`encode`] and [`decode`] need.
//!
//! [`decode`] is the one way in (every subscriber and queryable of a node
//! and a gateway): the size, the shape, the schema version, then every
//! field against its range, before a value reaches a loop, a history or
//! another message. [`encode`] is the one way out: a value out of its range
//! (a non-finite number, say) is never put on the wire.
//!
//! ```
//! use haptic_proto::{payload, ranges::{ID, STAMP_S}, schema::any};
//! payload! {
//!     version = schema;
//!     /// A ping.
//!     pub struct Ping {
//!         pub schema: u32; any(),
//!         /// Who pings.
//!         pub from: String; ID,
//!         pub sent_s: f64; STAMP_S,
//!     }
//! }
//! let err = haptic_proto::payload::decode::<Ping>(br#"{"schema":3,"from":"a/b","sent_s":1}"#)
//!     .unwrap_err();
//! assert!(err.to_string().contains("from: may hold only"), "{err}");
//! ```

use crate::SCHEMA_VERSION;
use crate::ranges::MAX_PAYLOAD_BYTES;
use crate::schema::{FieldProblem, Limit, Value, join};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A Zenoh payload: a [`payload!`](macro@crate::payload) struct that carries
/// its schema version.
pub trait Payload: Serialize + DeserializeOwned + Value {
    /// The [`SCHEMA_VERSION`] it says it follows.
    fn schema_version(&self) -> u32;
}

/// Where a field's problems are named: under its wire name, or at its
/// holder's level for a `#[serde(flatten)]` one.
pub fn field_path(path: &str, field: &str, limit: &Limit) -> String {
    if limit.flat {
        path.to_owned()
    } else {
        join(path, limit.wire_name.unwrap_or(field))
    }
}

/// The JSON Schema of a type from its OpenAPI schema (what utoipa derives).
pub fn openapi_json<T: utoipa::PartialSchema>() -> serde_json::Value {
    serde_json::to_value(T::schema()).unwrap_or(serde_json::Value::Null)
}

/// Declares a payload (or a part of one): every field with its attributes,
/// its doc comment and its [`Limit`] after a `;`. Generates the struct
/// (serde, utoipa's `ToSchema`, and whatever the attributes add), its
/// [`Value`] implementation (every field's range check, recursively; then
/// `rules = path;`, a function `fn(&T, &str, &mut Vec<FieldProblem>)` for the
/// rules between fields), and with `version = field;` (or
/// `version = header.schema;`) its [`Payload`] implementation.
///
/// A `#[serde(flatten)]` field takes [`flat()`](crate::schema::flat), a
/// `#[serde(rename = "x")]` one `limit.wire_name("x")`, so that problems
/// name the field as it is on the wire.
#[macro_export]
macro_rules! payload {
    (version = $($version:ident).+ ; rules = $rules:path ; $($rest:tt)*) => {
        $crate::payload!(@declare [$($version).+] [$rules] $($rest)*);
    };
    (version = $($version:ident).+ ; $($rest:tt)*) => {
        $crate::payload!(@declare [$($version).+] [] $($rest)*);
    };
    (rules = $rules:path ; $($rest:tt)*) => {
        $crate::payload!(@declare [] [$rules] $($rest)*);
    };
    (
        @declare [$($version:ident).*] [$($rules:path)?]
        $(#[$sattr:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[$fattr:meta])*
                $fvis:vis $field:ident : $ty:ty ; $limit:expr
            ),* $(,)?
        }
    ) => {
        $(#[$sattr])*
        #[derive(Debug, Clone, PartialEq, ::serde::Serialize, ::serde::Deserialize, $crate::__utoipa::ToSchema)]
        $vis struct $name {
            $( $(#[$fattr])* $fvis $field: $ty, )*
        }

        impl $crate::schema::Value for $name {
            fn check(
                &self,
                path: &str,
                _limit: &$crate::schema::Limit,
                problems: &mut ::std::vec::Vec<$crate::schema::FieldProblem>,
            ) {
                $({
                    let limit: $crate::schema::Limit = $limit;
                    $crate::schema::Value::check(
                        &self.$field,
                        &$crate::payload::field_path(path, stringify!($field), &limit),
                        &limit,
                        problems,
                    );
                })*
                $( $rules(self, path, problems); )?
            }

            fn schema(_limit: &$crate::schema::Limit) -> ::serde_json::Value {
                $crate::payload::openapi_json::<$name>()
            }
        }

        $crate::payload!(@version $name [$($version).*]);
    };
    (@version $name:ident []) => {};
    (@version $name:ident [$($version:ident).+]) => {
        impl $crate::payload::Payload for $name {
            fn schema_version(&self) -> u32 {
                self.$($version).+
            }
        }
    };
    ($($rest:tt)*) => {
        $crate::payload!(@declare [] [] $($rest)*);
    };
}

/// Why a payload could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DecodeError(pub String);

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
/// documented range first.
pub fn encode<T: Serialize + Value>(msg: &T) -> Result<Vec<u8>, EncodeError> {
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
fn problems_of<T: Value>(msg: &T) -> Option<String> {
    let mut problems: Vec<FieldProblem> = Vec::new();
    crate::schema::check_doc(msg, "", &mut problems);
    (!problems.is_empty()).then(|| crate::schema::joined(&problems))
}

fn short_name<T>() -> &'static str {
    std::any::type_name::<T>().rsplit("::").next().unwrap_or("")
}

/// Reads a payload: its size, its shape, its schema version, then every
/// field against its documented range.
pub fn decode<T: Payload>(bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(DecodeError(format!(
            "a {} payload of {} bytes is larger than the {MAX_PAYLOAD_BYTES} bytes allowed",
            short_name::<T>(),
            bytes.len()
        )));
    }
    let unsupported = |version: u32| {
        DecodeError(format!(
            "a {} payload of schema version {version} is not supported (this side speaks {SCHEMA_VERSION})",
            short_name::<T>()
        ))
    };
    let msg: T = serde_json::from_slice(bytes).map_err(|e| {
        // Another version's shape: said as its version, not as the field
        // that version lacks.
        #[derive(serde::Deserialize)]
        struct Versioned {
            schema: Option<u32>,
        }
        match serde_json::from_slice::<Versioned>(bytes) {
            Ok(Versioned {
                schema: Some(v), ..
            }) if v != SCHEMA_VERSION => unsupported(v),
            _ => DecodeError(format!("not a valid {} payload: {e}", short_name::<T>())),
        }
    })?;
    if msg.schema_version() != SCHEMA_VERSION {
        return Err(unsupported(msg.schema_version()));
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
    use crate::msg::{self, CommandEvent, Goal, ResetRequest, SensorSample};

    #[test]
    fn an_oversized_string_is_refused_naming_its_field() {
        let goal_id = "g".repeat(5_000_000);
        let json = format!(
            r#"{{"schema":3,"goal_id":"{goal_id}","source":"gw","epoch":1,"pose":{{"position_m":[0,0,0]}}}}"#
        );
        let err = msg::decode::<Goal>(json.as_bytes()).unwrap_err();
        assert!(err.0.contains("larger than"), "{err}");
        let json = format!(
            r#"{{"schema":3,"goal_id":"{}","source":"gw","epoch":1,"pose":{{"position_m":[0,0,0]}}}}"#,
            "g".repeat(129)
        );
        let err = msg::decode::<Goal>(json.as_bytes()).unwrap_err();
        assert!(
            err.0
                .contains("goal_id: must have 1 to 128 characters, has 129"),
            "{err}"
        );
        let by = "b".repeat(65);
        let json = format!(r#"{{"schema":3,"source":"gw","epoch":1,"by":"{by}","reason":"r"}}"#);
        let err = msg::decode::<ResetRequest>(json.as_bytes()).unwrap_err();
        assert!(err.0.contains("by: must have 1 to 64"), "{err}");
    }

    #[test]
    fn numbers_out_of_range_or_not_finite_are_refused() {
        let err = msg::decode::<Goal>(
            br#"{"schema":3,"goal_id":"g","source":"gw","epoch":1,"pose":{"position_m":[0,0,1e308]}}"#,
        )
        .unwrap_err();
        assert!(err.0.contains("pose.position_m"), "{err}");
        let err =
            msg::decode::<SensorSample>(br#"{"schema":3,"readings":[1e300,0,0]}"#).unwrap_err();
        assert!(err.0.contains("readings[0]"), "{err}");
        let err = msg::decode::<SensorSample>(br#"{"schema":3,"readings":[]}"#).unwrap_err();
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
                r#"{{"schema":3,"robot":"a","seq":1,"stamp_s":1.0,"command":"{c}","force_norm_n":2.0,"force_rate_n_per_s":0.0{gesture}}}"#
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
                json!({ "schema": 3, "goal_id": "g-1", "source": "gw", "epoch": 1797874822455_u64, "pose": { "position_m": [0.1, 0.4, 0.3], "rpy_rad": [0.0, 0.0, 0.0] }, "max_speed_mps": 0.1 }),
            ),
            (
                "touch",
                json!({ "schema": 3, "source": "gw", "epoch": 1, "touch": touch }),
            ),
            (
                "reset",
                json!({ "schema": 3, "source": "gw", "epoch": 1, "by": "a", "reason": "r", "deadline": { "sent_s": 1.0e9, "timeout_s": 3.0 } }),
            ),
            (
                "config",
                json!({ "schema": 3, "source": "gw", "epoch": 1, "by": "a", "config": { "recognition": { "emergency_force_n": 20.0 } }, "version": 3 }),
            ),
            (
                "sensors",
                json!({ "schema": 3, "readings": [0.1, 0.2, -1.0] }),
            ),
            ("heartbeat", json!({ "schema": 3, "seq": 1, "epoch": 2 })),
            (
                "contact",
                json!({ "schema": 3, "robot": "a", "seq": 1, "stamp_s": 1.0e9, "phase": "start", "position_m": [0.0, 0.0, 0.1], "sigma_m": [0.001, 0.001, 0.001], "force_n": [0.0, 0.0, -1.0], "force_norm_n": 1.0, "face": "top", "flags": [] }),
            ),
            (
                "emergency",
                json!({ "schema": 3, "robot": "a", "seq": 1, "stamp_s": 1.0e9, "state": "raised", "cause": "force", "detail": "26 N" }),
            ),
            (
                "goal_status",
                json!({ "schema": 3, "robot": "a", "seq": 1, "stamp_s": 1.0e9, "goal_id": "g", "source": "gw", "state": "active" }),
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
        fn zenoh<T: Payload>(b: &[u8]) -> Result<(), String> {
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
