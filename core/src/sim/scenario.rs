//! Scripted touch scenarios: a TOML file of episodes (and seeded batches of
//! random ones) turned into a sensor trace and its ground truth.
//!
//! ```toml
//! seed = 7
//! rate_hz = 1000.0
//! [sensors]            # the simulated sensors' errors (see SensorErrors)
//! noise_n = 0.03
//! gain_error = 0.02
//!
//! [[episode]]          # one touch: press | slap | stroke | overload
//! kind = "press"
//! point_m = [0.1, 0.0, 0.05]
//! direction = [-1.0, 0.0, 0.0]
//! force_n = 4.0
//!
//! [[batch]]            # `count` random touches of one kind (see BatchSpec)
//! kind = "stroke"
//! count = 20
//! ```
//!
//! Episodes follow each other with `gap_s` of untouched time between them,
//! after `lead_in_s` at the start (which the tare needs). The ground truth
//! lists, for each episode, its time span and the commands a person
//! performing it means: labels come from the touch's intent (where it starts,
//! which way it pushes or strokes), never from running the recognizer.

use super::{PointForce, SensorErrors, SimArmor};
use crate::config::NodeSetup;
use crate::math::Vec3;
use crate::pipeline::Motion;
use crate::rng::Rng;
use crate::shell::Shell;
use haptic_proto::Command;
pub use haptic_proto::touch::VirtualTouch;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default = "default_seed")]
    pub seed: u64,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Untouched time at the start, s (at least 0.3).
    #[serde(default = "default_lead")]
    pub lead_in_s: f64,
    /// Untouched time between episodes, s.
    #[serde(default = "default_gap")]
    pub gap_s: f64,
    #[serde(default)]
    pub sensors: SensorErrors,
    #[serde(default, rename = "episode")]
    pub episodes: Vec<EpisodeSpec>,
    #[serde(default, rename = "batch")]
    pub batches: Vec<BatchSpec>,
}

fn default_seed() -> u64 {
    1
}
fn default_rate() -> f64 {
    1000.0
}
fn default_lead() -> f64 {
    0.5
}
fn default_gap() -> f64 {
    0.4
}

/// One scripted touch and, optionally, the commands it means (otherwise
/// derived from its intent). In the file, `expect` sits beside the touch's
/// own keys.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSpec {
    pub touch: VirtualTouch,
    pub expect: Option<Vec<Command>>,
}

impl<'de> Deserialize<'de> for EpisodeSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(d)?;
        let expect = table
            .remove("expect")
            .map(|v| v.try_into::<Vec<Command>>())
            .transpose()
            .map_err(|e| D::Error::custom(format!("expect: {e}")))?;
        let touch = toml::Value::Table(table)
            .try_into::<VirtualTouch>()
            .map_err(D::Error::custom)?;
        Ok(EpisodeSpec { touch, expect })
    }
}

/// What a batch generates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchKind {
    /// Force-following pushes outside the gesture area, finger or palm.
    Follow,
    /// Strokes starting in the gesture area.
    Stroke,
    /// Half-sine slaps anywhere on the shell, 8-20 ms, 5-20 N by default.
    Slap,
    /// Slow pushes outside the area past the emergency force.
    Overload,
    /// Touches below the contact threshold anywhere.
    Light,
    /// Still presses inside the gesture area (no stroke: no command).
    AreaPress,
}

/// `count` random episodes of one kind, drawn from the scenario's seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchSpec {
    pub kind: BatchKind,
    pub count: usize,
    /// For follow, stroke and overload: the commands to cycle through
    /// (default: all four of the class).
    #[serde(default)]
    pub commands: Vec<Command>,
    /// For follow and overload: the share of palm pushes.
    #[serde(default)]
    pub palm_fraction: f64,
    /// Force range, N: the held force (follow, area press, light), the
    /// normal force (stroke) or the peak (slap).
    #[serde(default)]
    pub force_n: Option<[f64; 2]>,
    /// Slap duration range, s.
    #[serde(default)]
    pub duration_s: Option<[f64; 2]>,
    /// Largest angle between a push or stroke and its axis, degrees.
    #[serde(default = "default_jitter")]
    pub angle_jitter_deg: f64,
    /// For strokes: the friction build-up travel (0: a Coulomb step), m.
    #[serde(default = "default_presliding")]
    pub presliding_m: f64,
}

fn default_presliding() -> f64 {
    haptic_proto::touch::DEFAULT_PRESLIDING_M
}

fn default_jitter() -> f64 {
    15.0
}

/// What the scenario says happened in one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTruth {
    pub index: usize,
    pub kind: String,
    /// First and last instant of non-zero force, s.
    pub t_start: f64,
    pub t_end: f64,
    /// The commands this touch means, in order.
    pub expected: Vec<Command>,
    /// Where the touch starts (the centre of a palm).
    pub point_m: [f64; 3],
    pub palm: bool,
    pub peak_n: f64,
    /// When the true |F| is constant at its peak (presses), s.
    pub hold: Option<[f64; 2]>,
    /// First instants the true |F| exceeds 25 N and 35 N.
    pub t_over_25_n: Option<f64>,
    pub t_over_35_n: Option<f64>,
}

/// The ground-truth file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub seed: u64,
    pub rate_hz: f64,
    pub samples: u64,
    pub episodes: Vec<EpisodeTruth>,
}

/// A scenario that cannot be simulated, and why.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    #[error("batch[{batch}]: could not place a {kind:?} touch on this shell")]
    Placement { batch: usize, kind: BatchKind },
}

/// A touch with everything resolved: what the simulated armor plays.
#[derive(Debug, Clone)]
pub enum Touch {
    Press {
        point: Vec3,
        dir: Vec3,
        force: f64,
        ramp: f64,
        hold: f64,
        palm: Vec<PalmPoint>,
    },
    Slap {
        point: Vec3,
        dir: Vec3,
        peak: f64,
        duration: f64,
    },
    Stroke {
        from: Vec3,
        to: Vec3,
        normal_force: f64,
        speed: f64,
        dwell: f64,
        ramp: f64,
        wobble: f64,
        friction: f64,
        presliding: f64,
    },
    Overload {
        point: Vec3,
        dir: Vec3,
        rate: f64,
        peak: f64,
        palm: Vec<PalmPoint>,
    },
}

/// One contact of a palm: where, which way, and how its share wanders.
#[derive(Debug, Clone, Copy)]
pub struct PalmPoint {
    point: Vec3,
    dir: Vec3,
    freq_hz: f64,
    phase: f64,
}

#[derive(Debug, Clone)]
struct Planned {
    touch: Touch,
    t0: f64,
    truth: EpisodeTruth,
}

/// A scenario ready to run against one armor.
#[derive(Debug, Clone)]
pub struct Simulation {
    planned: Vec<Planned>,
    armor: SimArmor,
    shell: Shell,
    rate_hz: f64,
    end_t: f64,
    seed: u64,
}

fn raised_cosine(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    0.5 - 0.5 * (PI * x).cos()
}

impl Scenario {
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })
    }

    /// Resolves every episode and batch against the armor of `setup`.
    pub fn plan(&self, setup: &NodeSetup) -> Result<Simulation, ScenarioError> {
        let invalid = |field: &str, message: String| ScenarioError::Invalid {
            field: field.to_owned(),
            message,
        };
        if !(self.rate_hz.is_finite() && self.rate_hz >= 50.0 && self.rate_hz <= 100_000.0) {
            return Err(invalid(
                "rate_hz",
                format!("must be within 50..100000 Hz, got {}", self.rate_hz),
            ));
        }
        if !(self.lead_in_s >= 0.3 && self.lead_in_s.is_finite()) {
            return Err(invalid(
                "lead_in_s",
                "must be at least 0.3 s: the tare needs an untouched start".into(),
            ));
        }
        if !(self.gap_s >= 0.05 && self.gap_s.is_finite()) {
            return Err(invalid("gap_s", "must be at least 0.05 s".into()));
        }
        let e = &self.sensors;
        for (name, v) in [
            ("sensors.noise_n", e.noise_n),
            ("sensors.bias_n", e.bias_n),
            ("sensors.gain_error", e.gain_error),
            ("sensors.cross_talk", e.cross_talk),
            ("sensors.drift_n_per_s", e.drift_n_per_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(
                    name,
                    format!("must be finite and non-negative, got {v}"),
                ));
            }
        }
        if !(e.shear_stiffness_ratio.is_finite() && e.shear_stiffness_ratio > 0.0) {
            return Err(invalid(
                "sensors.shear_stiffness_ratio",
                "must be positive".into(),
            ));
        }
        let shell = &setup.shell;
        let mut rng = Rng::seed(self.seed);
        let mut touches: Vec<(Touch, Option<Vec<Command>>)> = Vec::new();
        for (i, spec) in self.episodes.iter().enumerate() {
            touches.push(resolve(spec, shell, &mut rng, &format!("episode[{i}]"))?);
        }
        for (b, batch) in self.batches.iter().enumerate() {
            for k in 0..batch.count {
                let touch = draw(batch, k, setup, &mut rng).ok_or(ScenarioError::Placement {
                    batch: b,
                    kind: batch.kind,
                })?;
                touches.push((touch, None));
            }
        }
        // Interleave batches deterministically so that a trace is not all
        // slaps first: shuffle with the scenario seed.
        let explicit = self.episodes.len();
        for i in (explicit + 1..touches.len()).rev() {
            let j = explicit + rng.below(i - explicit + 1);
            touches.swap(i, j);
        }
        let mut t = self.lead_in_s;
        let mut planned = Vec::new();
        for (index, (touch, expect)) in touches.into_iter().enumerate() {
            let duration = touch.duration();
            let dt = 1.0 / self.rate_hz;
            let expected = expect.unwrap_or_else(|| intent(&touch, setup));
            let (first_25, first_35) = first_over(&touch, dt);
            let truth = EpisodeTruth {
                index,
                kind: touch.kind(setup.recognition.contact_threshold_n).to_owned(),
                t_start: t,
                t_end: t + duration,
                expected,
                point_m: touch.start_point().into(),
                palm: touch.is_palm(),
                peak_n: touch.peak(),
                hold: touch.hold().map(|(a, b)| [t + a, t + b]),
                t_over_25_n: first_25.map(|x| t + x),
                t_over_35_n: first_35.map(|x| t + x),
            };
            planned.push(Planned {
                touch,
                t0: t,
                truth,
            });
            t += duration + self.gap_s;
        }
        let armor = SimArmor::new(
            setup.solver.layout().clone(),
            setup.mass,
            self.sensors,
            self.seed ^ 0xA5A5_5A5A,
        );
        Ok(Simulation {
            planned,
            armor,
            shell: shell.clone(),
            rate_hz: self.rate_hz,
            end_t: t,
            seed: self.seed,
        })
    }
}

impl Simulation {
    pub fn channels(&self) -> usize {
        self.armor.channels()
    }

    /// The ground truth of the planned episodes.
    pub fn truth(&self, samples: u64) -> Truth {
        Truth {
            seed: self.seed,
            rate_hz: self.rate_hz,
            samples,
            episodes: self.planned.iter().map(|p| p.truth.clone()).collect(),
        }
    }

    /// Number of samples the run will produce.
    pub fn sample_count(&self) -> u64 {
        (self.end_t * self.rate_hz).ceil() as u64
    }

    /// Runs the scenario, handing every sample's time and readings to `sink`.
    /// Returns the ground truth.
    pub fn run(mut self, mut sink: impl FnMut(f64, &[f64])) -> Truth {
        let n = self.sample_count();
        let mut readings = vec![0.0; self.armor.channels()];
        let mut contacts = Vec::new();
        let motion = Motion::at_rest();
        let mut next = 0;
        for k in 0..n {
            let t = k as f64 / self.rate_hz;
            contacts.clear();
            while next < self.planned.len()
                && t > self.planned[next].t0 + self.planned[next].touch.duration()
            {
                next += 1;
            }
            if let Some(p) = self.planned.get(next) {
                if t >= p.t0 {
                    p.touch.contacts(t - p.t0, &self.shell, &mut contacts);
                }
            }
            self.armor.readings(t, &contacts, &motion, &mut readings);
            sink(t, &readings);
        }
        self.truth(n)
    }
}

impl Touch {
    /// The kind's name; a press below the contact threshold is `light`.
    fn kind(&self, contact_threshold_n: f64) -> &'static str {
        match self {
            Touch::Press { force, .. } if *force < contact_threshold_n => "light",
            Touch::Press { .. } => "press",
            Touch::Slap { .. } => "slap",
            Touch::Stroke { .. } => "stroke",
            Touch::Overload { .. } => "overload",
        }
    }

    /// Resolves a virtual touch on a shell (points checked to lie on it,
    /// directions to push into it); `rng` draws a palm's contacts.
    pub fn resolve(
        touch: &VirtualTouch,
        shell: &Shell,
        rng: &mut Rng,
    ) -> Result<Touch, ScenarioError> {
        let spec = EpisodeSpec {
            touch: touch.clone(),
            expect: None,
        };
        resolve(&spec, shell, rng, "touch").map(|(t, _)| t)
    }

    /// How long the touch lasts, s.
    pub fn duration(&self) -> f64 {
        match self {
            Touch::Press { ramp, hold, .. } => 2.0 * ramp + hold,
            Touch::Slap { duration, .. } => *duration,
            Touch::Stroke {
                from,
                to,
                speed,
                dwell,
                ramp,
                ..
            } => 2.0 * ramp + 2.0 * dwell + (to - from).norm() / speed,
            Touch::Overload { rate, peak, .. } => 2.0 * peak / rate,
        }
    }

    fn start_point(&self) -> Vec3 {
        match self {
            Touch::Press { point, .. }
            | Touch::Slap { point, .. }
            | Touch::Overload { point, .. } => *point,
            Touch::Stroke { from, .. } => *from,
        }
    }

    fn is_palm(&self) -> bool {
        matches!(self, Touch::Press { palm, .. } | Touch::Overload { palm, .. } if !palm.is_empty())
    }

    fn peak(&self) -> f64 {
        match self {
            Touch::Press { force, .. } => *force,
            Touch::Slap { peak, .. } | Touch::Overload { peak, .. } => *peak,
            Touch::Stroke {
                normal_force,
                friction,
                ..
            } => normal_force * (1.0 + friction * friction).sqrt(),
        }
    }

    fn hold(&self) -> Option<(f64, f64)> {
        match self {
            Touch::Press {
                ramp, hold, palm, ..
            } if palm.is_empty() => Some((*ramp, ramp + hold)),
            _ => None,
        }
    }

    /// The magnitude of the total force at `t` (since the episode's start).
    fn magnitude(&self, t: f64) -> f64 {
        match self {
            Touch::Press {
                force, ramp, hold, ..
            } => {
                if t < *ramp {
                    force * raised_cosine(t / ramp)
                } else if t < ramp + hold {
                    *force
                } else {
                    force * raised_cosine((2.0 * ramp + hold - t) / ramp)
                }
            }
            Touch::Slap { peak, duration, .. } => {
                if (0.0..=*duration).contains(&t) {
                    peak * (PI * t / duration).sin()
                } else {
                    0.0
                }
            }
            Touch::Overload { rate, peak, .. } => {
                let up = peak / rate;
                if t < up {
                    rate * t
                } else {
                    (peak - rate * (t - up)).max(0.0)
                }
            }
            Touch::Stroke { .. } => self.peak(),
        }
    }

    /// The point forces at `t` since the touch's start (none before it
    /// starts or after it ends).
    pub fn contacts(&self, t: f64, shell: &Shell, out: &mut Vec<PointForce>) {
        if !(0.0..=self.duration()).contains(&t) {
            return;
        }
        match self {
            Touch::Press {
                point, dir, palm, ..
            }
            | Touch::Overload {
                point, dir, palm, ..
            } => {
                let f = self.magnitude(t);
                spread(*point, *dir, f, palm, t, out);
            }
            Touch::Slap { point, dir, .. } => out.push(PointForce {
                point: *point,
                force: dir * self.magnitude(t),
            }),
            Touch::Stroke {
                from,
                to,
                normal_force,
                speed,
                dwell,
                ramp,
                wobble,
                friction,
                presliding,
            } => {
                let travel = (to - from).norm() / speed;
                let move_start = ramp + dwell;
                let tau = ((t - move_start) / travel).clamp(0.0, 1.0);
                // Smooth start and stop (3 tau^2 - 2 tau^3), with lateral wobble.
                let s = 3.0 * tau * tau - 2.0 * tau.powi(3);
                let chord = to - from;
                let along = chord.normalize();
                let n0 = shell.surfaces()[shell.signed_distance(from).1].outward_normal(from);
                let side = n0.cross(&along);
                let p = from + chord * s + side * (wobble * (2.0 * PI * tau).sin());
                let (p, k) = shell.project_to_surface(p);
                let n = shell.surfaces()[k].outward_normal(&p);
                let level = if t < *ramp {
                    raised_cosine(t / ramp)
                } else if t > 2.0 * dwell + ramp + travel {
                    raised_cosine((2.0 * ramp + 2.0 * dwell + travel - t) / ramp)
                } else {
                    1.0
                };
                let normal = normal_force * level;
                // Friction drags the surface along the finger's motion. Skin
                // shears before it slides, so the tangential force builds
                // over the first millimetre of travel (an exponential
                // pre-sliding law, as in Dahl's model) instead of stepping
                // to mu N, which would be an impact no finger makes.
                let travelled = (to - from).norm() * s;
                let built = if *presliding > 0.0 {
                    1.0 - (-travelled / presliding).exp()
                } else if travelled > 0.0 {
                    1.0
                } else {
                    0.0
                };
                let tangential = along * (friction * normal * built);
                out.push(PointForce {
                    point: p,
                    force: -n * normal + tangential,
                });
            }
        }
    }
}

/// A force of magnitude `f` along `dir` at `point`, or spread over a palm.
fn spread(point: Vec3, dir: Vec3, f: f64, palm: &[PalmPoint], t: f64, out: &mut Vec<PointForce>) {
    if palm.is_empty() {
        out.push(PointForce {
            point,
            force: dir * f,
        });
        return;
    }
    let shares: Vec<f64> = palm
        .iter()
        .map(|p| 1.0 + 0.6 * (2.0 * PI * p.freq_hz * t + p.phase).sin())
        .collect();
    let total: f64 = shares.iter().sum();
    // Scale so that the resultant's magnitude is `f` even though the
    // contacts do not push exactly the same way.
    let resultant: Vec3 = palm
        .iter()
        .zip(&shares)
        .map(|(p, s)| p.dir * (s / total))
        .sum();
    let scale = if resultant.norm() > 1e-9 {
        f / resultant.norm()
    } else {
        0.0
    };
    for (p, s) in palm.iter().zip(&shares) {
        out.push(PointForce {
            point: p.point,
            force: p.dir * (s / total * scale),
        });
    }
}

/// First times the total force magnitude exceeds 25 N and 35 N.
fn first_over(touch: &Touch, dt: f64) -> (Option<f64>, Option<f64>) {
    let mut out = (None, None);
    let n = (touch.duration() / dt).ceil() as usize + 1;
    for k in 0..n {
        let t = k as f64 * dt;
        let m = touch.magnitude(t);
        if m > 25.0 && out.0.is_none() {
            out.0 = Some(t);
        }
        if m > 35.0 && out.1.is_none() {
            out.1 = Some(t);
        }
    }
    out
}

/// The commands a touch means, by the paper's rules: slaps and overloads
/// stop; a touch starting in the gesture area is a stroke (none if it does
/// not move); outside, it is following along the push's dominant x or z axis.
fn intent(touch: &Touch, setup: &NodeSetup) -> Vec<Command> {
    let area = &setup.recognition.area;
    let in_area = area.contains(&touch.start_point());
    let follow = |dir: &Vec3| {
        if dir.x.abs() >= dir.z.abs() {
            if dir.x < 0.0 {
                Command::FollowLeft
            } else {
                Command::FollowRight
            }
        } else if dir.z < 0.0 {
            Command::FollowDown
        } else {
            Command::FollowUp
        }
    };
    match touch {
        Touch::Slap { .. } => vec![Command::EmergencyStop],
        Touch::Overload { dir, .. } => {
            if in_area {
                vec![Command::EmergencyStop]
            } else {
                vec![follow(dir), Command::EmergencyStop]
            }
        }
        Touch::Press { dir, force, .. } => {
            if *force < setup.recognition.contact_threshold_n || in_area {
                vec![]
            } else {
                vec![follow(dir)]
            }
        }
        Touch::Stroke { from, to, .. } => {
            if !in_area {
                return vec![Command::FollowDown];
            }
            let [u, v] = area.uv(to);
            let [u0, v0] = area.uv(from);
            let (du, dv) = (u - u0, v - v0);
            vec![if du.abs() >= dv.abs() {
                if du < 0.0 {
                    Command::MoveLeft
                } else {
                    Command::MoveRight
                }
            } else if dv < 0.0 {
                Command::GoForward
            } else {
                Command::GoBackward
            }]
        }
    }
}

/// Checks a point lies on the shell and returns it.
fn on_shell(shell: &Shell, p: [f64; 3], field: &str) -> Result<Vec3, ScenarioError> {
    let v = Vec3::from(p);
    if !v.iter().all(|c| c.is_finite()) {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: "has a non-finite coordinate".into(),
        });
    }
    let (d, _) = shell.signed_distance(&v);
    if d.abs() > 1e-3 {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: format!("{:?} is {:.1} mm off the shell's surface", p, d * 1e3),
        });
    }
    Ok(shell.project_to_surface(v).0)
}

fn inward(shell: &Shell, p: &Vec3) -> Vec3 {
    let (_, k) = shell.signed_distance(p);
    -shell.surfaces()[k].outward_normal(p)
}

fn direction(
    shell: &Shell,
    point: &Vec3,
    dir: Option<[f64; 3]>,
    field: &str,
) -> Result<Vec3, ScenarioError> {
    let Some(d) = dir else {
        return Ok(inward(shell, point));
    };
    let v = Vec3::from(d);
    let n = v.norm();
    if !(n.is_finite() && n > 1e-9) {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: "must be a finite, non-zero vector".into(),
        });
    }
    let v = v / n;
    if v.dot(&inward(shell, point)) <= 0.05 {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: "must push into the shell at the point".into(),
        });
    }
    Ok(v)
}

fn positive(v: f64, field: &str) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: format!("must be finite and positive, got {v}"),
        })
    }
}

fn resolve(
    spec: &EpisodeSpec,
    shell: &Shell,
    rng: &mut Rng,
    at: &str,
) -> Result<(Touch, Option<Vec<Command>>), ScenarioError> {
    let f = |k: &str| format!("{at}.{k}");
    Ok(match &spec.touch {
        VirtualTouch::Press {
            point_m,
            direction: d,
            force_n,
            ramp_s,
            hold_s,
            palm_radius_m,
            palm_points,
        } => {
            let point = on_shell(shell, *point_m, &f("point_m"))?;
            let dir = direction(shell, &point, *d, &f("direction"))?;
            let palm = if *palm_radius_m > 0.0 {
                make_palm(
                    shell,
                    point,
                    dir,
                    *palm_radius_m,
                    (*palm_points).max(2),
                    rng,
                )
            } else {
                Vec::new()
            };
            (
                Touch::Press {
                    point,
                    dir,
                    force: positive(*force_n, &f("force_n"))?,
                    ramp: positive(*ramp_s, &f("ramp_s"))?,
                    hold: positive(*hold_s, &f("hold_s"))?,
                    palm,
                },
                spec.expect.clone(),
            )
        }
        VirtualTouch::Slap {
            point_m,
            direction: d,
            peak_n,
            duration_s,
        } => {
            let point = on_shell(shell, *point_m, &f("point_m"))?;
            (
                Touch::Slap {
                    point,
                    dir: direction(shell, &point, *d, &f("direction"))?,
                    peak: positive(*peak_n, &f("peak_n"))?,
                    duration: positive(*duration_s, &f("duration_s"))?,
                },
                spec.expect.clone(),
            )
        }
        VirtualTouch::Stroke {
            from_m,
            to_m,
            force_n,
            speed_mps,
            dwell_s,
            ramp_s,
            wobble_m,
            friction,
            presliding_m,
        } => {
            let from = on_shell(shell, *from_m, &f("from_m"))?;
            let to = on_shell(shell, *to_m, &f("to_m"))?;
            if (to - from).norm() < 1e-4 {
                return Err(ScenarioError::Invalid {
                    field: f("to_m"),
                    message: "a stroke needs distinct ends".into(),
                });
            }
            if !(dwell_s.is_finite() && *dwell_s >= 0.0 && wobble_m.is_finite() && *wobble_m >= 0.0)
            {
                return Err(ScenarioError::Invalid {
                    field: f("dwell_s"),
                    message: "dwell_s and wobble_m must be finite and non-negative".into(),
                });
            }
            if !(friction.is_finite() && (0.0..=1.5).contains(friction)) {
                return Err(ScenarioError::Invalid {
                    field: f("friction"),
                    message: "must be within 0..1.5".into(),
                });
            }
            if !(presliding_m.is_finite() && *presliding_m >= 0.0) {
                return Err(ScenarioError::Invalid {
                    field: f("presliding_m"),
                    message: "must be finite and non-negative".into(),
                });
            }
            (
                Touch::Stroke {
                    from,
                    to,
                    normal_force: positive(*force_n, &f("force_n"))?,
                    speed: positive(*speed_mps, &f("speed_mps"))?,
                    dwell: *dwell_s,
                    ramp: positive(*ramp_s, &f("ramp_s"))?,
                    wobble: *wobble_m,
                    friction: *friction,
                    presliding: *presliding_m,
                },
                spec.expect.clone(),
            )
        }
        VirtualTouch::Overload {
            point_m,
            direction: d,
            rate_n_per_s,
            peak_n,
            palm_radius_m,
        } => {
            let point = on_shell(shell, *point_m, &f("point_m"))?;
            let dir = direction(shell, &point, *d, &f("direction"))?;
            let palm = if *palm_radius_m > 0.0 {
                make_palm(shell, point, dir, *palm_radius_m, 5, rng)
            } else {
                Vec::new()
            };
            (
                Touch::Overload {
                    point,
                    dir,
                    rate: positive(*rate_n_per_s, &f("rate_n_per_s"))?,
                    peak: positive(*peak_n, &f("peak_n"))?,
                    palm,
                },
                spec.expect.clone(),
            )
        }
    })
}

/// Contacts of a palm centred at `center`: points within `radius` on the
/// same surface, each pushing within about 10 degrees of `dir`.
fn make_palm(
    shell: &Shell,
    center: Vec3,
    dir: Vec3,
    radius: f64,
    n: usize,
    rng: &mut Rng,
) -> Vec<PalmPoint> {
    let (_, k) = shell.signed_distance(&center);
    let normal = shell.surfaces()[k].outward_normal(&center);
    let e1 = crate::shell::any_perpendicular(&normal);
    let e2 = normal.cross(&e1);
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 200 {
        tries += 1;
        let r = radius * rng.unit().sqrt();
        let a = rng.uniform(0.0, 2.0 * PI);
        let (p, kk) = shell.project_to_surface(center + e1 * (r * a.cos()) + e2 * (r * a.sin()));
        if kk != k || shell.signed_distance(&p).0.abs() > 1e-6 {
            continue;
        }
        let d = (dir + rng.unit_vector() * 0.15).normalize();
        if d.dot(&-normal) < 0.1 {
            continue;
        }
        out.push(PalmPoint {
            point: p,
            dir: d,
            freq_hz: rng.uniform(1.0, 3.0),
            phase: rng.uniform(0.0, 2.0 * PI),
        });
    }
    out
}

/// A random point on the named surface, at least `margin` inside its edges,
/// accepted by `keep`.
fn point_on(
    shell: &Shell,
    surface: &str,
    margin: f64,
    rng: &mut Rng,
    keep: impl Fn(&Vec3) -> bool,
) -> Option<Vec3> {
    let k = shell.surface_index(surface)?;
    for _ in 0..10_000 {
        let dir = rng.unit_vector();
        let hit = shell.clip_line(&shell.interior(), &dir)?;
        if hit.exit_surface != k {
            continue;
        }
        let p = shell.interior() + dir * hit.exit_s;
        let clear = shell
            .surfaces()
            .iter()
            .enumerate()
            .all(|(j, s)| j == k || s.signed_distance(&p) <= -margin);
        if clear && keep(&p) {
            return Some(p);
        }
    }
    None
}

/// A direction within `jitter_deg` of `axis`.
fn jittered(axis: Vec3, jitter_deg: f64, rng: &mut Rng) -> Vec3 {
    let angle = rng.uniform(0.0, jitter_deg.to_radians());
    let perp = crate::shell::any_perpendicular(&axis);
    let spin = rng.uniform(0.0, 2.0 * PI);
    let side = perp * spin.cos() + axis.cross(&perp) * spin.sin();
    (axis * angle.cos() + side * angle.sin()).normalize()
}

/// For a following command: the face pushed and the push's axis.
fn follow_face(c: Command) -> Option<(&'static str, Vec3)> {
    match c {
        Command::FollowLeft => Some(("right", -Vec3::x())),
        Command::FollowRight => Some(("left", Vec3::x())),
        Command::FollowUp => Some(("bottom", Vec3::z())),
        Command::FollowDown => Some(("top", -Vec3::z())),
        _ => None,
    }
}

fn range(r: Option<[f64; 2]>, default: [f64; 2], rng: &mut Rng) -> f64 {
    let [lo, hi] = r.unwrap_or(default);
    rng.uniform(lo.min(hi), lo.max(hi))
}

/// Draws the `k`-th random touch of a batch.
fn draw(batch: &BatchSpec, k: usize, setup: &NodeSetup, rng: &mut Rng) -> Option<Touch> {
    let shell = &setup.shell;
    let area = &setup.recognition.area;
    let outside_area = |p: &Vec3| {
        let r = p - area.center;
        (r - area.normal * r.dot(&area.normal)).norm() > area.radius_m + 0.02
            || r.dot(&area.normal).abs() > 0.02
    };
    let pick = |all: &[Command], rng: &mut Rng| -> Command {
        let list = if batch.commands.is_empty() {
            all
        } else {
            &batch.commands[..]
        };
        let _ = rng;
        list[k % list.len()]
    };
    let follows = [
        Command::FollowLeft,
        Command::FollowRight,
        Command::FollowUp,
        Command::FollowDown,
    ];
    let faces = ["right", "left", "back", "front", "top", "bottom"];
    match batch.kind {
        BatchKind::Follow | BatchKind::Overload => {
            let c = pick(&follows, rng);
            let (face, axis) = follow_face(c)?;
            let palm = rng.unit() < batch.palm_fraction;
            let radius = if palm { rng.uniform(0.02, 0.03) } else { 0.0 };
            let point = point_on(shell, face, 0.01 + radius * 0.7, rng, |p| {
                outside_area(p) && (!palm || p.x.abs() > 0.06 || face != "top")
            })?;
            let dir = jittered(axis, batch.angle_jitter_deg, rng);
            let palm = if palm {
                make_palm(shell, point, dir, radius, 5, rng)
            } else {
                Vec::new()
            };
            Some(if batch.kind == BatchKind::Follow {
                Touch::Press {
                    point,
                    dir,
                    force: range(batch.force_n, [1.5, 12.0], rng),
                    ramp: rng.uniform(0.08, 0.2),
                    hold: rng.uniform(0.3, 0.8),
                    palm,
                }
            } else {
                Touch::Overload {
                    point,
                    dir,
                    rate: rng.uniform(20.0, 60.0),
                    peak: 40.0,
                    palm,
                }
            })
        }
        BatchKind::Stroke => {
            let gestures = [
                Command::MoveLeft,
                Command::MoveRight,
                Command::GoForward,
                Command::GoBackward,
            ];
            let c = pick(&gestures, rng);
            let (axis, len) = match c {
                Command::MoveLeft => (-area.u_axis, rng.uniform(0.03, 0.06)),
                Command::MoveRight => (area.u_axis, rng.uniform(0.03, 0.06)),
                Command::GoForward => (-area.v_axis(), rng.uniform(0.025, 0.035)),
                Command::GoBackward => (area.v_axis(), rng.uniform(0.025, 0.035)),
                _ => return None,
            };
            let r = 0.012 * rng.unit().sqrt();
            let a = rng.uniform(0.0, 2.0 * PI);
            let from = area.center + area.u_axis * (r * a.cos()) + area.v_axis() * (r * a.sin());
            let angle = rng
                .uniform(-batch.angle_jitter_deg, batch.angle_jitter_deg)
                .to_radians();
            let dir = axis * angle.cos() + area.normal.cross(&axis) * angle.sin();
            let (to, _) = shell.project_to_surface(from + dir * len);
            if shell.signed_distance(&(from + dir * len)).0.abs() > 1e-6 {
                return None;
            }
            Some(Touch::Stroke {
                from,
                to,
                normal_force: range(batch.force_n, [1.5, 4.0], rng),
                speed: rng.uniform(0.08, 0.25),
                dwell: rng.uniform(0.02, 0.08),
                ramp: rng.uniform(0.03, 0.06),
                wobble: rng.uniform(0.0, 0.002),
                friction: rng.uniform(0.2, 0.5),
                presliding: batch.presliding_m.max(0.0),
            })
        }
        BatchKind::Slap => {
            let face = faces[rng.below(faces.len())];
            let point = point_on(shell, face, 0.005, rng, |_| true)?;
            let dir = jittered(inward(shell, &point), 20.0, rng);
            Some(Touch::Slap {
                point,
                dir,
                peak: range(batch.force_n, [5.0, 20.0], rng),
                duration: range(batch.duration_s, [0.008, 0.020], rng),
            })
        }
        BatchKind::Light => {
            let face = faces[rng.below(faces.len())];
            let point = point_on(shell, face, 0.005, rng, |_| true)?;
            Some(Touch::Press {
                point,
                dir: jittered(inward(shell, &point), 20.0, rng),
                force: range(batch.force_n, [0.1, 0.3], rng),
                ramp: rng.uniform(0.05, 0.2),
                hold: rng.uniform(0.2, 0.8),
                palm: Vec::new(),
            })
        }
        BatchKind::AreaPress => {
            let r = 0.02 * rng.unit().sqrt();
            let a = rng.uniform(0.0, 2.0 * PI);
            let point = area.center + area.u_axis * (r * a.cos()) + area.v_axis() * (r * a.sin());
            Some(Touch::Press {
                point,
                dir: jittered(-area.normal, 10.0, rng),
                force: range(batch.force_n, [1.0, 6.0], rng),
                ramp: rng.uniform(0.08, 0.2),
                hold: rng.uniform(0.3, 0.6),
                palm: Vec::new(),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NodeConfig;

    #[test]
    fn episodes_are_laid_end_to_end_with_gaps() {
        let setup = NodeConfig::default().validate().unwrap();
        let text = r#"
            seed = 3
            [[episode]]
            kind = "press"
            point_m = [0.1, 0.0, 0.05]
            [[episode]]
            kind = "slap"
            point_m = [0.0, 0.0, 0.107]
        "#;
        let sim = Scenario::from_toml(text, "t")
            .unwrap()
            .plan(&setup)
            .unwrap();
        let truth = sim.run(|_, _| {});
        let e = &truth.episodes;
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].t_start, 0.5);
        assert!((e[1].t_start - (e[0].t_end + 0.4)).abs() < 1e-12);
        assert_eq!(e[0].expected, vec![Command::FollowLeft]);
        assert_eq!(e[1].expected, vec![Command::EmergencyStop]);
    }

    #[test]
    fn a_touch_pushes_only_while_it_lasts() {
        let setup = NodeConfig::default().validate().unwrap();
        let overload = VirtualTouch::Overload {
            point_m: [0.0, 0.0, 0.107],
            direction: None,
            rate_n_per_s: 40.0,
            peak_n: 40.0,
            palm_radius_m: 0.0,
        };
        let touch = Touch::resolve(&overload, &setup.shell, &mut Rng::seed(1)).unwrap();
        for t in [-5.0, -0.001, touch.duration() + 0.001, 100.0] {
            let mut out = Vec::new();
            touch.contacts(t, &setup.shell, &mut out);
            assert!(out.is_empty(), "a force at {t} s: {out:?}");
        }
        let mut out = Vec::new();
        touch.contacts(0.5, &setup.shell, &mut out);
        assert!((out[0].force.norm() - 20.0).abs() < 1e-9);
    }

    #[test]
    fn bad_episodes_are_named() {
        let setup = NodeConfig::default().validate().unwrap();
        let off = "[[episode]]\nkind = \"press\"\npoint_m = [0.0, 0.0, 0.3]\n";
        let err = Scenario::from_toml(off, "t")
            .unwrap()
            .plan(&setup)
            .unwrap_err();
        assert!(err.to_string().starts_with("episode[0].point_m"), "{err}");
        let outward = "[[episode]]\nkind = \"slap\"\npoint_m = [0.0, 0.0, 0.107]\ndirection = [0.0, 0.0, 1.0]\n";
        let err = Scenario::from_toml(outward, "t")
            .unwrap()
            .plan(&setup)
            .unwrap_err();
        assert!(err.to_string().contains("push into the shell"), "{err}");
        let unknown = "[[episode]]\nkind = \"tickle\"\n";
        assert!(Scenario::from_toml(unknown, "t").is_err());
    }

    #[test]
    fn batches_are_reproducible_from_the_seed() {
        let setup = NodeConfig::default().validate().unwrap();
        let text = "seed = 9\n[[batch]]\nkind = \"follow\"\ncount = 8\npalm_fraction = 0.5\n[[batch]]\nkind = \"stroke\"\ncount = 8\n";
        let run = || {
            let mut rows = Vec::new();
            let truth = Scenario::from_toml(text, "t")
                .unwrap()
                .plan(&setup)
                .unwrap()
                .run(|t, r| {
                    if rows.len() < 5000 {
                        rows.push((t, r.to_vec()));
                    }
                });
            (truth, rows)
        };
        let (a, ra) = run();
        let (b, rb) = run();
        assert_eq!(a, b);
        assert_eq!(ra, rb);
        assert_eq!(a.episodes.len(), 16);
        assert!(a.episodes.iter().any(|e| e.palm));
        for e in &a.episodes {
            assert_eq!(e.expected.len(), 1, "{e:?}");
        }
    }
}
