//! The live sensing configuration: the sections of `config/node.toml` that
//! the gateway shares with every robot (`armor`, `sensors`, `tare`,
//! `contact`, `recognition`), as one document, [`SensingConfig`].
//!
//! It travels in [`ConfigUpdate`](crate::msg::ConfigUpdate) and
//! [`NodeConfigDoc`](crate::msg::NodeConfigDoc), in the gateway's shared
//! configuration (`/api/v1/config`), and is what the sensing core runs on:
//! the core deserializes straight into these types and validates them
//! (`haptic_core::config`). Each key is declared once below, with its
//! default (the paper's armor), its documented range and its meaning;
//! `config/node.toml` repeats them for people and a test keeps the two
//! equal.

use crate::Command;
use crate::ranges::{ANGLE_RAD, BY, GESTURE_NAME, ID, NAME, SHELL_M, STAMP_S, WORKSPACE_M};
use crate::schema::{FieldProblem, Limit, Value, above, any, chars, direction, range};
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

crate::section! {
    /// The live sensing configuration a gateway shares with every robot.
    pub struct SensingConfig {
        pub armor: ArmorConfig = ArmorConfig::default(); any(),
        pub sensors: SensorsConfig = SensorsConfig::default(); any(),
        pub tare: TareConfig = TareConfig::default(); any(),
        pub contact: ContactConfig = ContactConfig::default(); any(),
        pub recognition: RecognitionConfig = RecognitionConfig::default(); any(),
    }
}

crate::section! {
    /// The shell: its surfaces and mass.
    pub struct ArmorConfig {
        /// Mass of the shell, kg.
        pub mass_kg: f64 = 0.313; range(0.0, 50.0),
        /// Centre of mass, armor frame, m; also the shell's interior point.
        pub center_of_mass_m: [f64; 3] = [0.0, 0.0, 0.0535]; SHELL_M,
        /// The convex regions whose intersection is the shell (paper eq. 6).
        pub surfaces: Vec<SurfaceConfig> = vec![SurfaceConfig::Box(BoxSurface::default())]; any().items(1, 64),
    }
}

/// One bounding region of the shell, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SurfaceConfig {
    /// An axis-aligned box: faces `right` (+x), `left`, `back` (+y),
    /// `front`, `top` (+z), `bottom`.
    Box(BoxSurface),
    /// The half-space `normal . P <= offset_m`, normal pointing out.
    Plane(PlaneSurface),
    /// A ball: a dome.
    Sphere(SphereSurface),
    /// An infinite cylinder; close it with planes.
    Cylinder(CylinderSurface),
}

impl Value for SurfaceConfig {
    fn check(&self, path: &str, limit: &Limit, problems: &mut Vec<FieldProblem>) {
        match self {
            SurfaceConfig::Box(s) => s.check(path, limit, problems),
            SurfaceConfig::Plane(s) => s.check(path, limit, problems),
            SurfaceConfig::Sphere(s) => s.check(path, limit, problems),
            SurfaceConfig::Cylinder(s) => s.check(path, limit, problems),
        }
    }

    fn schema(limit: &Limit) -> Json {
        let tagged = |kind: &str, mut s: Json| {
            s["properties"]["kind"] = json!({
                "type": "string",
                "enum": [kind],
                "description": "The kind of region: box, plane, sphere or cylinder.",
            });
            s["required"] = json!(["kind"]);
            s
        };
        json!({
            "description": "One bounding region of the shell, tagged by `kind`.",
            "oneOf": [
                tagged("box", BoxSurface::schema(limit)),
                tagged("plane", PlaneSurface::schema(limit)),
                tagged("sphere", SphereSurface::schema(limit)),
                tagged("cylinder", CylinderSurface::schema(limit)),
            ],
        })
    }
}

crate::section! {
    /// An axis-aligned box.
    pub struct BoxSurface {
        /// Lowest corner, armor frame, m.
        pub min_m: [f64; 3] = [-0.100, -0.0505, 0.0]; SHELL_M,
        /// Highest corner, armor frame, m.
        pub max_m: [f64; 3] = [0.100, 0.0505, 0.107]; SHELL_M,
        /// Names of faces that cannot be touched.
        pub untouchable: Vec<String> = Vec::new(); chars(1, 16).items(0, 6),
    }
}

crate::section! {
    /// The half-space `normal . P <= offset_m`.
    pub struct PlaneSurface {
        /// The surface's name (1 to 64 characters), as contacts report it.
        pub name: String = String::new(); chars(1, 64),
        /// Outward normal (normalized when read).
        pub normal: [f64; 3] = [0.0, 0.0, 0.0]; direction(),
        /// Distance of the plane from the origin along the normal, m.
        pub offset_m: f64 = 0.0; SHELL_M,
        /// Whether a person may touch it (false: a contact located on it is
        /// flagged untouchable).
        pub touchable: bool = true; any(),
    }
}

crate::section! {
    /// A ball.
    pub struct SphereSurface {
        /// The surface's name (1 to 64 characters), as contacts report it.
        pub name: String = String::new(); chars(1, 64),
        /// Centre, armor frame, m.
        pub center_m: [f64; 3] = [0.0, 0.0, 0.0]; SHELL_M,
        /// Radius, m.
        pub radius_m: f64 = 0.0; above(0.0, 5.0),
        /// Whether a person may touch it (false: a contact located on it is
        /// flagged untouchable).
        pub touchable: bool = true; any(),
    }
}

crate::section! {
    /// An infinite cylinder.
    pub struct CylinderSurface {
        /// The surface's name (1 to 64 characters), as contacts report it.
        pub name: String = String::new(); chars(1, 64),
        /// A point of its axis, armor frame, m.
        pub point_m: [f64; 3] = [0.0, 0.0, 0.0]; SHELL_M,
        /// Direction of its axis.
        pub axis: [f64; 3] = [0.0, 0.0, 0.0]; direction(),
        /// Radius, m.
        pub radius_m: f64 = 0.0; above(0.0, 5.0),
        /// Whether a person may touch it (false: a contact located on it is
        /// flagged untouchable).
        pub touchable: bool = true; any(),
    }
}

crate::section! {
    /// The sensors: three-axis ones, or one six-axis force/torque sensor.
    pub struct SensorsConfig {
        /// The sensors' 1-sigma noise per force axis expected from their
        /// data sheet, N, at the sample rate (white). Only a prior and an
        /// alarm bound: the node measures each channel's noise from its
        /// own samples within 0.1 s and runs on that (the tare, the
        /// contact's uncertainty); a channel measured above 5 times this is
        /// a warning in the sensor health.
        pub noise_n: f64 = 0.02; above(0.0, 10.0),
        /// Three-axis sensors (at least three, not on one line); readings in
        /// each sensor's frame.
        pub three_axis: Vec<ThreeAxisConfig> = vec![
            ThreeAxisConfig::at([0.080, 0.0, 0.0]),
            ThreeAxisConfig::at([-0.080, 0.040, 0.0]),
            ThreeAxisConfig::at([-0.080, -0.040, 0.0]),
        ]; any().items(0, 64),
        /// A six-axis sensor instead (then `three_axis` must be empty).
        pub six_axis: Option<SixAxisConfig> = None; any(),
    }
}

crate::section! {
    /// A three-axis force sensor under the shell.
    pub struct ThreeAxisConfig {
        /// Position, armor frame, m.
        pub position_m: [f64; 3] = [0.0, 0.0, 0.0]; SHELL_M,
        /// Sensor frame to armor frame, roll-pitch-yaw, rad.
        pub rotation_rpy_rad: [f64; 3] = [0.0, 0.0, 0.0]; ANGLE_RAD,
    }
}

impl ThreeAxisConfig {
    /// A sensor at `position_m`, axes along the armor frame's.
    pub fn at(position_m: [f64; 3]) -> ThreeAxisConfig {
        ThreeAxisConfig {
            position_m,
            ..ThreeAxisConfig::default()
        }
    }
}

crate::section! {
    /// A six-axis force/torque sensor: readings fx fy fz mx my mz in its
    /// frame, the moment about its origin.
    pub struct SixAxisConfig {
        /// Position, armor frame, m.
        pub position_m: [f64; 3] = [0.0, 0.0, -0.03]; SHELL_M,
        /// Sensor frame to armor frame, roll-pitch-yaw, rad.
        pub rotation_rpy_rad: [f64; 3] = [0.0, 0.0, 0.0]; ANGLE_RAD,
        /// The expected 1-sigma torque noise per axis, N m: like
        /// `sensors.noise_n`, a prior and an alarm bound (the node measures
        /// it).
        pub torque_noise_nm: f64 = 0.002; above(0.0, 10.0),
    }
}

crate::section! {
    /// The tare: the sensors' bias, learned while the shell is untouched.
    ///
    /// "Quiet" below means still at the sensors' own noise level: every
    /// force and moment component's spread within `quiet_noise_ratio` times
    /// the noise measured for it (each channel's white noise, measured by
    /// the node from its samples), and within the stillness bounds. A hand
    /// on the shell is never that quiet (physiological tremor, 8-12 Hz,
    /// adds 1-3 % of its force), so a quiet shell is an untouched one, or a
    /// load nobody holds. The force and force-rate stops never wait for the
    /// tare: before it, they run on a provisional bias.
    pub struct TareConfig {
        /// The unit of every stillness test, s: spreads are judged on
        /// windows this long.
        pub window_s: f64 = 0.1; above(0.0, 10.0),
        /// Still: every force component's standard deviation below this (or
        /// twice its measured noise, when that is more), N.
        pub stillness_std_n: f64 = 0.15; above(0.0, 10.0),
        /// Still: every moment component's standard deviation below this
        /// (or twice its measured noise), N m.
        pub stillness_std_nm: f64 = 0.015; above(0.0, 1.0),
        /// Slow drift tracking, only while untouched: time constant, s.
        pub drift_time_constant_s: f64 = 5.0; above(0.0, 3600.0),
        /// Quiet: spreads within this multiple of the sensors' measured
        /// noise.
        pub quiet_noise_ratio: f64 = 1.3; range(1.05, 10.0),
        /// The start-up tare needs the shell quiet this long; until then
        /// recognition does not start (and a touch is reported as "shell
        /// touched during tare"), s.
        pub startup_s: f64 = 0.3; range(0.05, 10.0),
        /// Quiet: the tremor band (6-25 Hz) within this multiple of what
        /// white sensor noise puts in it. Its RMS is measured to about 30 %
        /// on 0.1 s (few independent samples), so the default is about
        /// three of those errors above the noise; sensors whose own filter
        /// colours their noise into the band need it higher.
        pub tremor_ratio: f64 = 1.8; range(1.2, 20.0),
        /// After each touch, the first quiet window re-zeroes the bias
        /// (drift), unless that moves its force by more than this: a load
        /// left resting on the shell is not drift, N.
        pub rezero_max_n: f64 = 0.1; range(0.0, 10.0),
        /// ... or its moment by more than this, N m.
        pub rezero_max_nm: f64 = 0.02; range(0.0, 1.0),
        /// Until a touch has come and gone, the start-up tare may hold a
        /// touch present at start-up: a "touch" quiet this long is then
        /// that tare's error (the shell released), and is tared away, s.
        pub phantom_s: f64 = 0.4; range(0.05, 10.0),
        /// Until the tare has learned the bias, the stops run on a
        /// provisional one: the first sample's level, at most this far from
        /// the last bias this node learned (`node.tare_file`), or from zero
        /// without one. It bounds how far a hand on the shell at start-up
        /// can move the effective force threshold meanwhile, N.
        pub provisional_max_n: f64 = 5.0; range(0.0, 10.0)
            .because("the untared force stop may move by at most this much"),
        /// Not tared this long after start-up (or after new sensors were
        /// configured): an alarm in the sensor health, with why and the
        /// noise measured (it clears once tared), s.
        pub alarm_after_s: f64 = 10.0; above(0.0, 3600.0),
    }
}

crate::section! {
    /// Locating the contact point.
    pub struct ContactConfig {
        /// Below this |F| no point is located, N.
        pub min_locate_force_n: f64 = 0.3; above(0.0, 100.0),
        /// A line of action missing the shell by more is not located, m.
        pub max_miss_m: f64 = 0.02; range(0.0, 0.5),
        /// A moment along F beyond this many sigmas (plus the floor) is a
        /// multi-contact (a palm, several fingers).
        pub multi_contact_sigmas: f64 = 5.0; above(0.0, 100.0),
        /// The floor of the multi-contact test, N m.
        pub multi_contact_floor_nm: f64 = 0.002; range(0.0, 1.0),
    }
}

crate::section! {
    /// Touch-command recognition (the paper's Fig. 7).
    pub struct RecognitionConfig {
        /// F_contact: a touch starts above it, N.
        pub contact_threshold_n: f64 = 0.5; above(0.0, 20.0),
        /// A touch ends below this, N (hysteresis: below contact_threshold_n).
        pub release_threshold_n: f64 = 0.3; above(0.0, 20.0),
        /// |F| must stay above the contact threshold this long to start a
        /// touch, s.
        pub contact_debounce_s: f64 = 0.002; range(0.0, 1.0),
        /// |F| must stay below the release threshold this long to end a touch, s.
        pub release_hold_s: f64 = 0.015; range(0.0, 1.0),
        /// Low-pass time constant for contact and following speed, s.
        pub force_filter_s: f64 = 0.004; above(0.0, 1.0),
        /// F_th: emergency stop when |F| exceeds this, N.
        pub emergency_force_n: f64 = 25.0; above(0.0, 150.0),
        /// dF_th: emergency stop when |F| grows faster than this, N/s (an
        /// impact makes the force grow; friction turning it sideways as a
        /// stroke starts does not).
        pub emergency_force_rate_n_per_s: f64 = 400.0; above(0.0, 10_000.0),
        /// Line fit giving |F| and its rate for the emergency test, s.
        pub force_rate_window_s: f64 = 0.003; above(0.0, 0.05)
            .because("longer than 50 ms would blur the slap an emergency must catch"),
        /// Following and strokes need the filtered |F| to reach this, N.
        pub command_force_n: f64 = 0.8; above(0.0, 50.0),
        /// How long the start of a touch is watched at least to place it, s.
        pub onset_s: f64 = 0.03; above(0.0, 1.0),
        /// How long the start of a touch is watched at most, while the start
        /// point's 1-sigma is above onset_sigma_m, s.
        pub onset_max_s: f64 = 0.08; above(0.0, 2.0),
        /// The start point's 1-sigma good enough to stop watching, m.
        pub onset_sigma_m: f64 = 0.003; above(0.0, 0.1),
        /// A start within this many of its sigmas of the gesture area's edge
        /// is not decided on its position alone: the touch is watched until
        /// its point slides (a stroke) or boundary_wait_s passes (then the
        /// side its averaged point lies on decides).
        pub boundary_sigmas: f64 = 2.0; range(0.0, 10.0),
        /// ... and always within this distance of the edge, m (calibration
        /// errors are not in the sigma).
        pub boundary_floor_m: f64 = 0.004; range(0.0, 0.05),
        /// The longest wait for that evidence after the touch starts, s.
        pub boundary_wait_s: f64 = 0.35; range(0.0, 2.0),
        /// A point that moved this far from the start has slid, m (and
        /// at least three times its own smoothed noise).
        pub slide_m: f64 = 0.005; above(0.0, 0.1),
        /// The gesture area: a touch starting inside is a stroke, outside it
        /// is force following.
        pub definite_area: DefiniteAreaConfig = DefiniteAreaConfig::default(); any(),
        pub following: FollowingConfig = FollowingConfig::default(); any(),
        pub stroke: StrokeConfig = StrokeConfig::default(); any(),
    }
}

crate::section! {
    /// The gesture ("definite") area: a disc on a face of the shell.
    pub struct DefiniteAreaConfig {
        /// Centre of the disc, armor frame, m (on the shell's surface).
        pub center_m: [f64; 3] = [0.0, 0.0, 0.107]; SHELL_M,
        /// Outward normal of the face it lies on.
        pub normal: [f64; 3] = [0.0, 0.0, 1.0]; direction(),
        /// The area's u axis, in the face (v = normal x u).
        pub u_axis: [f64; 3] = [1.0, 0.0, 0.0]; direction(),
        /// Radius of the disc, m.
        pub radius_m: f64 = 0.035; above(0.0, 1.0),
        /// A start point further than this from the area's plane is not in it, m.
        pub plane_tolerance_m: f64 = 0.01; above(0.0, 0.1),
    }
}

crate::section! {
    /// Force following: speed grows with force.
    pub struct FollowingConfig {
        /// Speed per newton above contact_threshold_n, (m/s)/N.
        pub gain_mps_per_n: f64 = 0.02; range(0.0, 1.0),
        /// Speed cap, m/s.
        pub max_speed_mps: f64 = 0.25; above(0.0, 0.25)
            .because("0.25 m/s is the hand-guiding limit of ISO 10218-1"),
        /// The x or z component must carry this share of |F|.
        pub min_dominance: f64 = 0.6; above(0.0, 1.0),
    }
}

crate::section! {
    /// Strokes in the gesture area, matched against templates.
    pub struct StrokeConfig {
        /// Width of a trajectory smoothing bin, s.
        pub smoothing_s: f64 = 0.02; above(0.0, 1.0),
        /// Shortest stroke, m.
        pub min_length_m: f64 = 0.02; above(0.0, 1.0),
        /// Straightness: RMS distance from the chord over chord length.
        pub max_lateral_ratio: f64 = 0.2; above(0.0, 10.0),
        /// Mean distance to the best template, in chord lengths.
        pub max_template_distance: f64 = 0.3; above(0.0, 10.0),
        /// The runner-up template must be this much further.
        pub min_template_margin: f64 = 0.05; range(0.0, 10.0),
        /// Templates: polylines in area coordinates (u, v); only the shape
        /// matters.
        pub templates: Vec<TemplateConfig> = vec![
            TemplateConfig::line(Command::MoveLeft, [-1.0, 0.0]),
            TemplateConfig::line(Command::MoveRight, [1.0, 0.0]),
            TemplateConfig::line(Command::GoForward, [0.0, -1.0]),
            TemplateConfig::line(Command::GoBackward, [0.0, 1.0]),
        ]; any().items(0, 64),
        /// Gestures people taught (`POST /api/v1/gestures` writes them
        /// here and the action in `workspace.gestures`), recognised as
        /// `gesture` commands carrying the name.
        pub taught: Vec<TaughtConfig> = Vec::new(); any().items(0, 16),
        /// A taught template must be at least this far from every other
        /// template (mean distance between the shapes resampled by arc
        /// length, in path lengths; an L is 0.2 from its first leg).
        pub min_taught_separation: f64 = 0.15; range(0.05, 1.0),
    }
}

crate::section! {
    /// A taught gesture's template.
    pub struct TaughtConfig {
        /// Its name (1 to 48 letters, digits, `_` or `-`).
        pub name: String = String::new(); GESTURE_NAME,
        /// Polyline in definite-area coordinates (u, v), m; only its shape
        /// matters, and it may be closed.
        pub path: Vec<[f64; 2]> = Vec::new(); range(-1000.0, 1000.0).items(2, 64),
    }
}

crate::section! {
    /// A stroke template.
    pub struct TemplateConfig {
        /// The gesture command it stands for.
        pub command: Command = Command::MoveLeft; any(),
        /// Polyline in definite-area coordinates (u, v).
        pub path: Vec<[f64; 2]> = Vec::new(); range(-1000.0, 1000.0).items(2, 256),
    }
}

impl TemplateConfig {
    /// A straight template from the origin to `end`.
    pub fn line(command: Command, end: [f64; 2]) -> TemplateConfig {
        TemplateConfig {
            command,
            path: vec![[0.0, 0.0], end],
        }
    }
}

crate::section! {
    /// The node's safety envelope. A configuration pushed over the network
    /// outside it is refused with the bound it breaks; the file's own
    /// sensing sections must be inside it too. Upper bounds keep the
    /// overload stop armed and following slow; lower bounds keep the robot
    /// usable (an emergency threshold near zero stops on every touch, a
    /// contact threshold near zero takes noise for a touch that never ends).
    pub struct EnvelopeConfig {
        /// Highest recognition.emergency_force_n allowed, N.
        pub max_emergency_force_n: f64 = 50.0; above(0.0, 150.0),
        /// Lowest recognition.emergency_force_n allowed, N.
        pub min_emergency_force_n: f64 = 10.0; above(0.0, 150.0),
        /// Highest recognition.emergency_force_rate_n_per_s allowed, N/s.
        pub max_emergency_force_rate_n_per_s: f64 = 1000.0; above(0.0, 10_000.0),
        /// Lowest recognition.emergency_force_rate_n_per_s allowed, N/s.
        pub min_emergency_force_rate_n_per_s: f64 = 100.0; above(0.0, 10_000.0),
        /// Longest recognition.force_rate_window_s allowed, s.
        pub max_force_rate_window_s: f64 = 0.01; above(0.0, 0.05),
        /// Highest recognition.following.max_speed_mps allowed, m/s.
        pub max_follow_speed_mps: f64 = 0.25; above(0.0, 0.25),
        /// Highest recognition.following.gain_mps_per_n allowed, (m/s)/N.
        pub max_follow_gain_mps_per_n: f64 = 0.05; above(0.0, 1.0),
        /// Lowest recognition.contact_threshold_n allowed, N.
        pub min_contact_threshold_n: f64 = 0.2; above(0.0, 20.0),
        /// Highest recognition.contact_threshold_n allowed, N.
        pub max_contact_threshold_n: f64 = 5.0; above(0.0, 20.0),
        /// A pushed configuration may change the armor and sensors sections.
        /// Off by default: their geometry and calibration scale every force
        /// the node measures (a sensor turned round would halve the
        /// overload stop's reach), so only this file sets them.
        pub armor_and_sensors_from_network: bool = false; any(),
    }
}

impl EnvelopeConfig {
    /// Where `r` (a live recognition configuration) is outside the
    /// envelope: each problem names the field under `path`, its value and
    /// the bound it breaks, with the bound's name in the envelope.
    pub fn breaches(&self, r: &RecognitionConfig, path: &str, problems: &mut Vec<FieldProblem>) {
        for (field, value, lo, (hi_name, hi)) in self.bounds(r) {
            let field = crate::schema::join(path, field);
            if value > hi {
                problems.push(FieldProblem {
                    field,
                    message: format!(
                        "{value} is above this node's safety envelope (envelope.{hi_name} = {hi})"
                    ),
                });
            } else if let Some((lo_name, lo)) = lo
                && value < lo
            {
                problems.push(FieldProblem {
                    field,
                    message: format!(
                        "{value} is below this node's safety envelope (envelope.{lo_name} = {lo})"
                    ),
                });
            }
        }
    }

    /// Where the envelope's own bounds are out of order (a lower bound
    /// above its upper one), each named under `path`.
    pub fn disorder(&self, path: &str, problems: &mut Vec<FieldProblem>) {
        for (_, _, lo, (hi_name, hi)) in self.bounds(&RecognitionConfig::default()) {
            if let Some((lo_name, lo)) = lo
                && lo > hi
            {
                problems.push(FieldProblem {
                    field: crate::schema::join(path, lo_name),
                    message: format!("must not be above envelope.{hi_name} ({hi})"),
                });
            }
        }
    }

    /// (field of the recognition section, its value, its lower bound if it
    /// has one, its upper bound), each bound with its name here.
    #[allow(clippy::type_complexity)]
    fn bounds(
        &self,
        r: &RecognitionConfig,
    ) -> [(
        &'static str,
        f64,
        Option<(&'static str, f64)>,
        (&'static str, f64),
    ); 6] {
        [
            (
                "recognition.emergency_force_n",
                r.emergency_force_n,
                Some(("min_emergency_force_n", self.min_emergency_force_n)),
                ("max_emergency_force_n", self.max_emergency_force_n),
            ),
            (
                "recognition.emergency_force_rate_n_per_s",
                r.emergency_force_rate_n_per_s,
                Some((
                    "min_emergency_force_rate_n_per_s",
                    self.min_emergency_force_rate_n_per_s,
                )),
                (
                    "max_emergency_force_rate_n_per_s",
                    self.max_emergency_force_rate_n_per_s,
                ),
            ),
            (
                "recognition.contact_threshold_n",
                r.contact_threshold_n,
                Some(("min_contact_threshold_n", self.min_contact_threshold_n)),
                ("max_contact_threshold_n", self.max_contact_threshold_n),
            ),
            (
                "recognition.force_rate_window_s",
                r.force_rate_window_s,
                None,
                ("max_force_rate_window_s", self.max_force_rate_window_s),
            ),
            (
                "recognition.following.max_speed_mps",
                r.following.max_speed_mps,
                None,
                ("max_follow_speed_mps", self.max_follow_speed_mps),
            ),
            (
                "recognition.following.gain_mps_per_n",
                r.following.gain_mps_per_n,
                None,
                ("max_follow_gain_mps_per_n", self.max_follow_gain_mps_per_n),
            ),
        ]
    }
}

crate::section! {
    /// The shared configuration a gateway serves (`/api/v1/config`) and
    /// keeps: the workspace and the live sensing configuration it pushes to
    /// every robot.
    pub struct SharedConfig {
        pub workspace: WorkspaceConfig = WorkspaceConfig::default(); any(),
        /// The live sensing configuration, sent to every robot.
        pub node: SensingConfig = SensingConfig::default(); any(),
    }
}

crate::section! {
    /// The territories along the left-right axis, in any order (they are
    /// sorted by x): move_left goes to the next one on the left,
    /// move_right to the next on the right.
    pub struct WorkspaceConfig {
        /// The territories (1 to 32), each with its approach levels.
        pub territories: Vec<TerritoryConfig> = vec![
            TerritoryConfig::paper("territory-1", 0.3),
            TerritoryConfig::paper("territory-2", -0.3),
        ]; any().items(1, 32),
        /// What each taught gesture does (one per template in
        /// `node.recognition.stroke.taught`, by name).
        pub gestures: Vec<GestureActionConfig> = Vec::new(); any().items(0, 16),
    }
}

crate::section! {
    /// A taught gesture's action: a goal, the named level of a territory.
    pub struct GestureActionConfig {
        /// The taught gesture's name.
        pub name: String = String::new(); GESTURE_NAME,
        /// The territory it sends the robot to.
        pub territory: String = String::new(); NAME,
        /// The level there (default: the territory's entry level).
        pub level: Option<String> = None; NAME,
    }
}

crate::section! {
    /// A person's territory.
    pub struct TerritoryConfig {
        /// The territory's name (1 to 64 characters), as in goal requests.
        pub name: String = String::new(); NAME,
        /// The level a robot entering the territory goes to.
        pub entry_level: String = String::new(); NAME,
        /// From the farthest from the person to the nearest: go_forward
        /// takes the next nearer one, go_backward the next farther one.
        pub levels: Vec<LevelConfig> = Vec::new(); any().items(1, 16),
    }
}

impl TerritoryConfig {
    /// One of the paper's territories at `x`: levels far, home (the entry)
    /// and near.
    pub fn paper(name: &str, x: f64) -> TerritoryConfig {
        TerritoryConfig {
            name: name.into(),
            entry_level: "home".into(),
            levels: [("far", 0.6), ("home", 0.4), ("near", 0.25)]
                .into_iter()
                .map(|(n, y)| LevelConfig {
                    name: n.into(),
                    position_m: [x, y, 0.3],
                    rpy_rad: [0.0; 3],
                    taught: None,
                })
                .collect(),
        }
    }
}

crate::section! {
    /// An approach level of a territory.
    pub struct LevelConfig {
        /// The level's name (1 to 64 characters), as in goal requests.
        pub name: String = String::new(); NAME,
        /// The armor frame's position there, workspace frame, m.
        pub position_m: [f64; 3] = [0.0, 0.0, 0.0]; WORKSPACE_M,
        /// The armor frame's orientation there, roll-pitch-yaw, rad.
        pub rpy_rad: [f64; 3] = [0.0, 0.0, 0.0]; ANGLE_RAD,
        /// Who taught it by guiding a robot there, and when: written by the
        /// gateway when a place is taught (`POST /api/v1/workspace/places`),
        /// kept by later writes that leave the pose alone, dropped by one
        /// that moves it.
        pub taught: Option<TaughtPlace> = None; any(),
    }
}

crate::section! {
    /// Who taught a place, and when.
    pub struct TaughtPlace {
        /// The token's holder who saved it (1 to 64 characters).
        pub by: String = String::new(); BY,
        /// When, Unix seconds.
        pub at_s: f64 = 0.0; STAMP_S,
        /// The robot it was taken from (1 to 64 key characters).
        pub robot: String = String::new(); ID,
    }
}

crate::any_value!(
    Command = Command::ALL,
    "One of the nine touch commands, or `gesture` (a taught one)."
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{check_doc, doc_schema};

    #[test]
    fn the_defaults_are_within_their_ranges() {
        let mut p = Vec::new();
        check_doc(&SensingConfig::default(), "", &mut p);
        assert!(p.is_empty(), "{p:?}");
    }

    #[test]
    fn every_number_in_the_schema_is_bounded() {
        fn walk(path: &str, s: &Json, out: &mut Vec<String>) {
            if s["type"] == "number" || s["type"] == "integer" {
                let lo = s.get("minimum").or(s.get("exclusiveMinimum"));
                let hi = s.get("maximum").or(s.get("exclusiveMaximum"));
                if lo.is_none() || hi.is_none() {
                    out.push(path.to_owned());
                }
            }
            if let Some(o) = s.as_object() {
                for (k, v) in o {
                    walk(&format!("{path}/{k}"), v, out);
                }
            }
            if let Some(a) = s.as_array() {
                for (i, v) in a.iter().enumerate() {
                    walk(&format!("{path}/{i}"), v, out);
                }
            }
        }
        let mut unbounded = Vec::new();
        walk("", &doc_schema::<SensingConfig>(), &mut unbounded);
        assert!(unbounded.is_empty(), "unbounded numbers: {unbounded:?}");
    }

    #[test]
    fn every_field_of_the_schema_says_what_it_is() {
        fn walk(path: &str, s: &Json, out: &mut Vec<String>) {
            if let Some(props) = s["properties"].as_object() {
                for (k, p) in props {
                    let documented = p["description"].as_str().is_some_and(|d| !d.is_empty());
                    if !documented {
                        out.push(format!("{path}.{k}"));
                    }
                    walk(&format!("{path}.{k}"), p, out);
                }
            }
            for key in ["items", "anyOf", "oneOf"] {
                match &s[key] {
                    Json::Array(a) => a.iter().for_each(|v| walk(path, v, out)),
                    v @ Json::Object(_) => walk(path, v, out),
                    _ => {}
                }
            }
        }
        let mut missing = Vec::new();
        walk("", &doc_schema::<SharedConfig>(), &mut missing);
        assert!(missing.is_empty(), "no description: {missing:?}");
    }

    #[test]
    fn every_schema_converts_to_an_openapi_schema_and_back() {
        let json = doc_schema::<SharedConfig>();
        let schema = crate::schema::openapi(&json);
        let back = serde_json::to_value(&schema).unwrap();
        assert_eq!(
            back["properties"]["node"]["properties"]["recognition"]["properties"]["emergency_force_n"]
                ["maximum"],
            150.0
        );
        let surfaces = &back["properties"]["node"]["properties"]["armor"]["properties"]["surfaces"];
        assert_eq!(
            surfaces["items"]["oneOf"][1]["properties"]["kind"]["enum"][0],
            "plane"
        );
        assert_eq!(
            back["properties"]["workspace"]["additionalProperties"],
            false
        );
    }

    #[test]
    fn a_surface_reads_with_its_kind_and_refuses_unknown_keys() {
        let s: SurfaceConfig =
            serde_json::from_str(r#"{"kind":"sphere","name":"dome","radius_m":0.1}"#).unwrap();
        assert!(matches!(&s, SurfaceConfig::Sphere(d) if d.radius_m == 0.1 && d.touchable));
        let err = serde_json::from_str::<SurfaceConfig>(
            r#"{"kind":"sphere","name":"dome","radius_m":0.1,"colour":1}"#,
        )
        .unwrap_err();
        assert!(err.to_string().contains("colour"), "{err}");
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["kind"], "sphere");
    }
}
