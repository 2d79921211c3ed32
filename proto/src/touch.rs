//! Virtual touches for simulated armor: one struct per kind, each key
//! declared once with its default and documented range
//! ([`partial_section!`](crate::partial_section): the range check and the
//! JSON Schema both come from it), checked where a touch enters from the
//! network: a touch that could hold a robot touched for ever, or load its
//! shell beyond any real hand, is refused.

use crate::ranges::{HAND_FORCE_N, SHELL_M};
use crate::schema::{Count, FieldProblem, Limit, Value, above, direction, range};
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

/// A touch on the simulated armor: what a scenario episode scripts and what
/// a workstation sends to a simulated robot (key [`crate::keys::touch`]).
/// Points and directions in the armor frame; `direction` defaults to the
/// inward normal at the point. On the wire, the kind's fields with
/// `"kind": "press"` (or `slap`, `stroke`, `overload`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum VirtualTouch {
    Press(Press),
    Slap(Slap),
    Stroke(Stroke),
    Overload(Overload),
}

crate::partial_section! {
    /// A press or push at a point: raised-cosine ramp, hold, release.
    /// `direction` defaults to the inward normal; `palm_radius_m > 0` spreads
    /// it over `palm_points` contacts whose shares wander (a palm).
    pub struct Press {
        /// Where, armor frame, m (on the shell).
        pub point_m: [f64; 3]; SHELL_M,
        /// Which way the force pushes (default: the inward normal).
        pub direction: Option<[f64; 3]> = None; direction(),
        /// The force held, N.
        pub force_n: f64 = 3.0; HAND_FORCE_N,
        /// Rise and fall time, s.
        pub ramp_s: f64 = 0.1; range(0.0, 5.0),
        /// How long the force is held, s.
        pub hold_s: f64 = 0.5; range(0.0, 30.0),
        /// Above 0, a palm of this radius, m.
        pub palm_radius_m: f64 = 0.0; range(0.0, 0.2),
        /// The palm's contact points.
        pub palm_points: Count = Count(5); range(1.0, 16.0),
    }
}

crate::partial_section! {
    /// A half-sine impact.
    pub struct Slap {
        /// Where, armor frame, m (on the shell).
        pub point_m: [f64; 3]; SHELL_M,
        /// Which way the impact pushes (default: the inward normal).
        pub direction: Option<[f64; 3]> = None; direction(),
        /// The impact's peak force, N.
        pub peak_n: f64 = 10.0; HAND_FORCE_N,
        /// The impact's duration, s.
        pub duration_s: f64 = 0.012; above(0.0, 1.0),
    }
}

/// Default travel over which a finger's friction builds up, m.
pub const DEFAULT_PRESLIDING_M: f64 = 0.001;

crate::partial_section! {
    /// A finger drawn over the surface from `from_m` to `to_m` (through
    /// `via_m`, in order, when given: an L, a circle), pressing with
    /// `force_n` normal force, with friction and lateral wobble.
    pub struct Stroke {
        /// Where the finger lands, armor frame, m.
        pub from_m: [f64; 3]; SHELL_M,
        /// Where it lifts, armor frame, m.
        pub to_m: [f64; 3]; SHELL_M,
        /// Points it passes through on the way, in order, armor frame, m (0 to 32).
        #[serde(skip_serializing_if = "Vec::is_empty")]
        pub via_m: Vec<[f64; 3]> = Vec::new(); SHELL_M.items(0, 32),
        /// The normal force, N.
        pub force_n: f64 = 2.5; above(0.0, 50.0),
        /// The finger's speed, m/s.
        pub speed_mps: f64 = 0.12; range(0.005, 2.0),
        /// Rest before and after sliding, s.
        pub dwell_s: f64 = 0.05; range(0.0, 5.0),
        /// Rise and fall time, s.
        pub ramp_s: f64 = 0.04; range(0.0, 5.0),
        /// Lateral wobble, m.
        pub wobble_m: f64 = 0.0; range(0.0, 0.05),
        /// Coulomb friction coefficient.
        pub friction: f64 = 0.3; range(0.0, 2.0),
        /// Travel over which friction builds up (skin shearing before it
        /// slides), m; 0 is plain Coulomb friction, a step as motion starts.
        pub presliding_m: f64 = DEFAULT_PRESLIDING_M; range(0.0, 0.05),
    }
}

crate::partial_section! {
    /// A push that grows slowly past the emergency force.
    pub struct Overload {
        /// Where, armor frame, m (on the shell).
        pub point_m: [f64; 3]; SHELL_M,
        /// Which way the push goes (default: the inward normal).
        pub direction: Option<[f64; 3]> = None; direction(),
        /// How fast the force grows, N/s.
        pub rate_n_per_s: f64 = 40.0; above(0.0, 1000.0),
        /// Where it stops growing, N.
        pub peak_n: f64 = 40.0; HAND_FORCE_N,
        /// Above 0, a palm of this radius, m.
        pub palm_radius_m: f64 = 0.0; range(0.0, 0.2),
    }
}

impl VirtualTouch {
    /// A straight stroke from `from_m` to `to_m` pressing with `force_n`,
    /// every other field at its default (as a JSON touch without them).
    pub fn stroke(from_m: [f64; 3], to_m: [f64; 3], force_n: f64) -> VirtualTouch {
        VirtualTouch::Stroke(Stroke {
            from_m,
            to_m,
            force_n,
            ..Stroke::default()
        })
    }

    /// The kind, as in `kind`.
    pub fn kind(&self) -> &'static str {
        match self {
            VirtualTouch::Press(_) => "press",
            VirtualTouch::Slap(_) => "slap",
            VirtualTouch::Stroke(_) => "stroke",
            VirtualTouch::Overload(_) => "overload",
        }
    }

    /// One touch of each kind, with the defaults (and the origin for the
    /// required points): what the schema describes.
    fn kinds() -> [VirtualTouch; 4] {
        [
            VirtualTouch::Press(Press::default()),
            VirtualTouch::Slap(Slap::default()),
            VirtualTouch::Stroke(Stroke::default()),
            VirtualTouch::Overload(Overload::default()),
        ]
    }

    /// The kind's own JSON Schema.
    fn kind_schema(&self) -> Json {
        match self {
            VirtualTouch::Press(_) => crate::schema::doc_schema::<Press>(),
            VirtualTouch::Slap(_) => crate::schema::doc_schema::<Slap>(),
            VirtualTouch::Stroke(_) => crate::schema::doc_schema::<Stroke>(),
            VirtualTouch::Overload(_) => crate::schema::doc_schema::<Overload>(),
        }
    }
}

impl Value for VirtualTouch {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        match self {
            VirtualTouch::Press(t) => t.check(path, limit, problems),
            VirtualTouch::Slap(t) => t.check(path, limit, problems),
            VirtualTouch::Stroke(t) => t.check(path, limit, problems),
            VirtualTouch::Overload(t) => t.check(path, limit, problems),
        }
    }

    fn schema(_: &Limit) -> Json {
        let variants: Vec<Json> = VirtualTouch::kinds()
            .iter()
            .map(|t| {
                // The kind's own schema, with its tag as the first key.
                let mut s = t.kind_schema();
                let mut properties = serde_json::Map::new();
                properties.insert(
                    "kind".into(),
                    json!({ "type": "string", "enum": [t.kind()] }),
                );
                if let Some(own) = s["properties"].as_object() {
                    properties.extend(own.clone());
                }
                s["properties"] = Json::Object(properties);
                let mut required = vec![json!("kind")];
                if let Some(own) = s["required"].as_array() {
                    required.extend(own.iter().cloned());
                }
                s["required"] = json!(required);
                s
            })
            .collect();
        json!({
            "description": "A virtual touch for a simulated robot, by `kind`; points and directions in the armor frame.",
            "oneOf": variants,
        })
    }
}

impl utoipa::PartialSchema for VirtualTouch {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        crate::schema::openapi(&crate::schema::doc_schema::<VirtualTouch>())
    }
}

impl utoipa::ToSchema for VirtualTouch {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::check_doc;

    #[test]
    fn a_stroke_made_in_code_is_the_json_one_with_its_defaults() {
        let json: VirtualTouch = serde_json::from_str(
            r#"{"kind":"stroke","from_m":[0.01,0,0.107],"to_m":[-0.04,0,0.107]}"#,
        )
        .unwrap();
        let made = VirtualTouch::stroke(
            [0.01, 0.0, 0.107],
            [-0.04, 0.0, 0.107],
            Stroke::default().force_n,
        );
        assert_eq!(made, json);
    }

    #[test]
    fn a_touch_out_of_its_ranges_is_named_field_by_field() {
        let t: VirtualTouch = serde_json::from_str(
            r#"{"kind":"press","point_m":[0.1,0,0.05],"hold_s":1e308,"force_n":-3}"#,
        )
        .unwrap();
        let mut p = Vec::new();
        check_doc(&t, "touch", &mut p);
        let fields: Vec<&str> = p.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(fields, ["touch.force_n", "touch.hold_s"], "{p:?}");
        for t in VirtualTouch::kinds() {
            let mut p = Vec::new();
            check_doc(&t, "", &mut p);
            assert!(
                p.is_empty(),
                "the defaults of {} are valid: {p:?}",
                t.kind()
            );
        }
    }

    #[test]
    fn a_required_key_is_required_and_an_unknown_one_refused() {
        let err = serde_json::from_str::<VirtualTouch>(r#"{"kind":"press","force_n":3}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing field `point_m`"), "{err}");
        let err =
            serde_json::from_str::<VirtualTouch>(r#"{"kind":"slap","point_m":[0,0,0],"hold_s":1}"#)
                .unwrap_err()
                .to_string();
        assert!(err.contains("unknown field `hold_s`"), "{err}");
        let t: VirtualTouch =
            serde_json::from_str(r#"{"kind":"overload","point_m":[0,0,0.1],"peak_n":30}"#).unwrap();
        assert_eq!(
            t,
            VirtualTouch::Overload(Overload {
                point_m: [0.0, 0.0, 0.1],
                peak_n: 30.0,
                ..Overload::default()
            })
        );
        let back: VirtualTouch = serde_json::from_value(serde_json::to_value(&t).unwrap()).unwrap();
        assert_eq!(back, t);
        // `null` is not a number: only an absent key takes the default.
        let err = serde_json::from_str::<VirtualTouch>(
            r#"{"kind":"overload","point_m":[0,0,0.1],"palm_radius_m":null}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("invalid type: null"), "{err}");
        let t: VirtualTouch =
            serde_json::from_str(r#"{"kind":"press","point_m":[0,0,0],"direction":null}"#).unwrap();
        assert!(matches!(
            t,
            VirtualTouch::Press(Press {
                direction: None,
                ..
            })
        ));
    }

    #[test]
    fn a_count_may_be_written_as_a_whole_float() {
        let t: VirtualTouch =
            serde_json::from_str(r#"{"kind":"press","point_m":[0,0,0],"palm_points":12.0}"#)
                .unwrap();
        assert!(matches!(
            t,
            VirtualTouch::Press(Press {
                palm_points: Count(12),
                ..
            })
        ));
        assert!(
            serde_json::from_str::<VirtualTouch>(
                r#"{"kind":"press","point_m":[0,0,0],"palm_points":1.5}"#
            )
            .is_err()
        );
    }

    #[test]
    fn the_schema_lists_each_kind_with_its_bounds_and_refuses_other_keys() {
        let s = crate::schema::doc_schema::<VirtualTouch>();
        let press = &s["oneOf"][0];
        assert_eq!(press["properties"]["kind"]["enum"][0], "press");
        assert_eq!(press["properties"]["hold_s"]["maximum"], 30.0);
        assert_eq!(press["additionalProperties"], false);
        assert_eq!(press["required"], json!(["kind", "point_m"]));
        assert_eq!(s["oneOf"][2]["required"], json!(["kind", "from_m", "to_m"]));
    }
}

/// Virtual touches a robot takes per second at most, at the gateway (429)
/// and at the node (refused): a flood of touches cannot fill the loop.
pub const MAX_TOUCHES_PER_S: usize = 20;

/// Counts touches over the last second, per robot.
#[derive(Debug, Clone, Default)]
pub struct TouchRate {
    times_s: std::collections::VecDeque<f64>,
}

impl TouchRate {
    /// Whether one more touch at `now_s` is within [`MAX_TOUCHES_PER_S`]
    /// (counted when it is).
    pub fn admit(&mut self, now_s: f64) -> bool {
        while self.times_s.front().is_some_and(|&t| now_s - t >= 1.0) {
            self.times_s.pop_front();
        }
        if self.times_s.len() >= MAX_TOUCHES_PER_S {
            return false;
        }
        self.times_s.push_back(now_s);
        true
    }
}

#[cfg(test)]
mod rate_tests {
    use super::*;

    #[test]
    fn touches_beyond_the_rate_are_refused_for_a_second() {
        let mut r = TouchRate::default();
        let admitted = (0..100).filter(|k| r.admit(*k as f64 * 1e-3)).count();
        assert_eq!(admitted, MAX_TOUCHES_PER_S);
        assert!(!r.admit(0.5));
        assert!(r.admit(1.0));
    }
}
