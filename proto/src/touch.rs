//! Virtual touches for simulated armor.

use serde::{Deserialize, Serialize};

/// A touch on the simulated armor: what a scenario episode scripts and what
/// a workstation sends to a simulated robot (key [`crate::keys::touch`]).
/// Points and directions in the armor frame; `direction` defaults to the
/// inward normal at the point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum VirtualTouch {
    /// A press or push at a point: raised-cosine ramp, hold, release.
    /// `direction` defaults to the inward normal; `palm_radius_m > 0` spreads
    /// it over `palm_points` contacts whose shares wander (a palm).
    Press {
        point_m: [f64; 3],
        #[serde(default)]
        direction: Option<[f64; 3]>,
        #[serde(default = "default_press_force")]
        force_n: f64,
        #[serde(default = "default_ramp")]
        ramp_s: f64,
        #[serde(default = "default_hold")]
        hold_s: f64,
        #[serde(default)]
        palm_radius_m: f64,
        #[serde(default = "default_palm_points")]
        palm_points: usize,
    },
    /// A half-sine impact.
    Slap {
        point_m: [f64; 3],
        #[serde(default)]
        direction: Option<[f64; 3]>,
        #[serde(default = "default_slap_peak")]
        peak_n: f64,
        #[serde(default = "default_slap_duration")]
        duration_s: f64,
    },
    /// A finger drawn over the surface from `from_m` to `to_m`, pressing
    /// with `force_n` normal force, with friction and lateral wobble.
    Stroke {
        from_m: [f64; 3],
        to_m: [f64; 3],
        #[serde(default = "default_stroke_force")]
        force_n: f64,
        #[serde(default = "default_stroke_speed")]
        speed_mps: f64,
        #[serde(default = "default_dwell")]
        dwell_s: f64,
        #[serde(default = "default_stroke_ramp")]
        ramp_s: f64,
        #[serde(default)]
        wobble_m: f64,
        #[serde(default = "default_friction")]
        friction: f64,
        /// Travel over which friction builds up (skin shearing before it
        /// slides), m; 0 is plain Coulomb friction, a step as motion starts.
        #[serde(default = "default_presliding")]
        presliding_m: f64,
    },
    /// A push that grows slowly past the emergency force.
    Overload {
        point_m: [f64; 3],
        #[serde(default)]
        direction: Option<[f64; 3]>,
        #[serde(default = "default_overload_rate")]
        rate_n_per_s: f64,
        #[serde(default = "default_overload_peak")]
        peak_n: f64,
        #[serde(default)]
        palm_radius_m: f64,
    },
}

fn default_press_force() -> f64 {
    3.0
}
fn default_ramp() -> f64 {
    0.1
}
fn default_hold() -> f64 {
    0.5
}
fn default_palm_points() -> usize {
    5
}
fn default_slap_peak() -> f64 {
    10.0
}
fn default_slap_duration() -> f64 {
    0.012
}
fn default_stroke_force() -> f64 {
    2.5
}
fn default_stroke_speed() -> f64 {
    0.12
}
fn default_dwell() -> f64 {
    0.05
}
fn default_stroke_ramp() -> f64 {
    0.04
}
fn default_friction() -> f64 {
    0.3
}
/// Default travel over which a finger's friction builds up, m.
pub const DEFAULT_PRESLIDING_M: f64 = 0.001;

fn default_presliding() -> f64 {
    DEFAULT_PRESLIDING_M
}
fn default_overload_rate() -> f64 {
    40.0
}
fn default_overload_peak() -> f64 {
    40.0
}
