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
//!
//! - this module: the scenario file, and its simulation into a trace;
//! - `touch`: the live touch model (what the simulated armor plays);
//! - `truth`: the ground-truth labels;
//! - `batch`: seeded random batches of touches.

mod batch;
mod touch;
mod truth;

use batch::draw;
use touch::resolve;
use truth::{first_over, intent};

pub use batch::{BatchKind, BatchSpec};
pub use touch::{MAX_HELD, MAX_LOAD_N, PalmPoint, Touch, admit};
pub use truth::{EpisodeTruth, Truth};

use super::{SensorErrors, SimArmor};
use crate::config::NodeSetup;
use crate::pipeline::Motion;
use crate::rng::Rng;
use crate::shell::Shell;
use haptic_proto::Command;
pub use haptic_proto::touch::VirtualTouch;
use serde::Deserialize;

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default = "default_seed")]
    pub seed: u64,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Untouched time at the start, s (at least 0.4: the start-up tare's).
    #[serde(default = "default_lead")]
    pub lead_in_s: f64,
    /// Untouched time between episodes, s.
    #[serde(default = "default_gap")]
    pub gap_s: f64,
    #[serde(default)]
    pub sensors: SensorErrors,
    /// Timestamp jitter: each sample is taken up to this fraction of a
    /// period early or late (uniform), 0 to 0.45.
    #[serde(default)]
    pub jitter: f64,
    /// The share of samples lost on the way (the node never sees them),
    /// 0 to 0.5.
    #[serde(default)]
    pub missing: f64,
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
    jitter: f64,
    missing: f64,
    end_t: f64,
    seed: u64,
}

impl Scenario {
    /// The seed the simulated armor draws its sensors' errors (and noise)
    /// from: another simulation of the same sensors (a calibration
    /// session) uses it to meet the same errors.
    pub fn armor_seed(&self) -> u64 {
        self.seed ^ 0xA5A5_5A5A
    }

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
        if !(self.lead_in_s >= 0.4 && self.lead_in_s.is_finite()) {
            return Err(invalid(
                "lead_in_s",
                "must be at least 0.4 s: the tare needs an untouched start (tare.startup_s)".into(),
            ));
        }
        if !(self.gap_s >= 0.05 && self.gap_s.is_finite()) {
            return Err(invalid("gap_s", "must be at least 0.05 s".into()));
        }
        if !(0.0..=0.45).contains(&self.jitter) {
            return Err(invalid(
                "jitter",
                format!("must be within 0..0.45 of a period, got {}", self.jitter),
            ));
        }
        if !(0.0..=0.5).contains(&self.missing) {
            return Err(invalid(
                "missing",
                format!("must be within 0..0.5, got {}", self.missing),
            ));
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
        if !(e.noise_spread.is_finite() && (1.0..=100.0).contains(&e.noise_spread)) {
            return Err(invalid(
                "sensors.noise_spread",
                format!("must be within 1..100, got {}", e.noise_spread),
            ));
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
            self.armor_seed(),
        );
        Ok(Simulation {
            planned,
            armor,
            shell: shell.clone(),
            rate_hz: self.rate_hz,
            jitter: self.jitter,
            missing: self.missing,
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

    /// Runs the scenario, handing every sample's time and readings to `sink`
    /// (samples lost to `missing` are not handed over; `jitter` moves each
    /// sample's instant, and the touch is sampled at it). Returns the
    /// ground truth.
    pub fn run(mut self, mut sink: impl FnMut(f64, &[f64])) -> Truth {
        let n = self.sample_count();
        let mut readings = vec![0.0; self.armor.channels()];
        let mut contacts = Vec::new();
        let motion = Motion::at_rest();
        let mut next = 0;
        let mut timing = Rng::seed(self.seed ^ 0x7135_C0DE);
        for k in 0..n {
            let shift = if self.jitter > 0.0 {
                timing.uniform(-self.jitter, self.jitter)
            } else {
                0.0
            };
            let lost = self.missing > 0.0 && k > 0 && timing.unit() < self.missing;
            let t = ((k as f64 + shift) / self.rate_hz).max(0.0);
            contacts.clear();
            while next < self.planned.len()
                && t > self.planned[next].t0 + self.planned[next].touch.duration()
            {
                next += 1;
            }
            if let Some(p) = self.planned.get(next)
                && t >= p.t0
            {
                p.touch.contacts(t - p.t0, &self.shell, &mut contacts);
            }
            self.armor.readings(t, &contacts, &motion, &mut readings);
            if !lost {
                sink(t, &readings);
            }
        }
        self.truth(n)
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
        let overload = VirtualTouch::Overload(haptic_proto::touch::Overload {
            point_m: [0.0, 0.0, 0.107],
            direction: None,
            rate_n_per_s: 40.0,
            peak_n: 40.0,
            palm_radius_m: 0.0,
        });
        let touch = Touch::resolve(&overload, &setup.shell, &mut Rng::seed(1)).unwrap();
        for t in [-5.0, -0.001, touch.duration() + 0.001, 100.0] {
            let mut out = Vec::new();
            touch.contacts(t, &setup.shell, &mut out);
            assert!(out.is_empty(), "a force at {t} s: {out:?}");
        }
        let mut out = Vec::new();
        touch.contacts(0.5, &setup.shell, &mut out);
        // 20 N, with the hand's tremor (a few per cent).
        assert!((out[0].force.norm() - 20.0).abs() < 1.0, "{out:?}");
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
