//! Sensor calibration: each sensor's 3x3 gain and cross-talk matrix, from
//! a session of known loads, by least squares.
//!
//! A *plan* (TOML) lists the session's steps, each held still for
//! `hold_s` after `move_s` to get there: the arm's orientation, and
//! optionally a reference weight standing on a marked point of the shell.
//! Its known load is the wrench of the weight (`mass g` at the point) and of
//! the shell's own weight at that orientation.
//!
//! The model, per block of three channels `j` (a three-axis sensor, or the
//! force or the torque half of a six-axis one), with `A_j` the map from the
//! block's readings to the wrench and `G_j` its unknown correction:
//!
//! ```text
//! sum_j A_j G_j r_jk + b = W_k        for every step k
//! ```
//!
//! is linear in the `G_j` and the bias wrench `b`. Readings of a rigid shell
//! on its sensors span only six of the nine dimensions of three sensors
//! (the rest are internal preloads no load changes), so a light ridge pulls
//! the unexcited directions of each `G_j` to the identity. The bias is
//! reported, not kept: the tare learns it at every start.
//!
//! The fit is refused when a step was not still (the weight moved), or its
//! residual is beyond the plan's bounds: the error names the worst step.
//! The report gives each step's residual and the contact accuracy the
//! calibrated sensors reach on the weighted steps.

use crate::config::NodeSetup;
use crate::contact::ContactEstimator;
use crate::math::{Mat3, STANDARD_GRAVITY, Vec3, rotation_from_rpy};
use crate::pipeline::Motion;
use crate::sensors::{Wrench, WrenchSolver};
use crate::sim::{SensorErrors, SimArmor};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A calibration session's plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Untouched time before the first step, s.
    #[serde(default = "default_lead")]
    pub lead_in_s: f64,
    /// The reference weight, kg.
    pub weight_kg: f64,
    /// Time to reach each step (ignored), s.
    #[serde(default = "default_move")]
    pub move_s: f64,
    /// How long each step is held, s; its first and last fifth are
    /// skipped.
    #[serde(default = "default_hold")]
    pub hold_s: f64,
    /// A step's force residual beyond this refuses the fit, N.
    #[serde(default = "default_residual_n")]
    pub max_residual_n: f64,
    /// ... its moment residual beyond this, N m.
    #[serde(default = "default_residual_nm")]
    pub max_residual_nm: f64,
    /// A step whose force wanders more than this (standard deviation) was
    /// not still, N.
    #[serde(default = "default_still_n")]
    pub max_spread_n: f64,
    #[serde(rename = "step")]
    pub steps: Vec<Step>,
    /// For `haptic-node calibrate --simulate`: the simulated sensors' errors
    /// (unknown to the fit) and the seed that draws them.
    #[serde(default)]
    pub simulate: Option<Simulated>,
}

/// One step of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// The armor's orientation, roll-pitch-yaw from its home, rad.
    #[serde(default)]
    pub rpy_rad: [f64; 3],
    /// Where the reference weight stands, armor frame, m; none: the shell's
    /// own weight only.
    #[serde(default)]
    pub weight_at_m: Option<[f64; 3]>,
}

/// The simulated sensors of a simulated session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Simulated {
    pub seed: u64,
    #[serde(default)]
    pub sensors: SensorErrors,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

fn default_lead() -> f64 {
    0.5
}
fn default_move() -> f64 {
    1.0
}
fn default_hold() -> f64 {
    1.0
}
fn default_residual_n() -> f64 {
    0.1
}
fn default_residual_nm() -> f64 {
    0.006
}
fn default_still_n() -> f64 {
    0.2
}
fn default_rate() -> f64 {
    1000.0
}

/// Why a plan, a session or a fit is refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrationError {
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    #[error("step {step} ({what}): {message}")]
    Step {
        step: usize,
        what: String,
        message: String,
    },
    #[error(
        "the fit is poor: step {step} ({what}) is off by {force_n:.3} N and {moment_nm:.4} N m (at most {max_n} N and {max_nm} N m)"
    )]
    Poor {
        step: usize,
        what: String,
        force_n: f64,
        moment_nm: f64,
        max_n: f64,
        max_nm: f64,
    },
}

impl Plan {
    pub fn from_toml(text: &str, origin: &str) -> Result<Plan, CalibrationError> {
        let plan: Plan = toml::from_str(text).map_err(|e| CalibrationError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        plan.check()?;
        Ok(plan)
    }

    fn check(&self) -> Result<(), CalibrationError> {
        let invalid = |field: &str, message: String| {
            Err(CalibrationError::Invalid {
                field: field.to_owned(),
                message,
            })
        };
        for (field, v, lo, hi) in [
            ("lead_in_s", self.lead_in_s, 0.4, 60.0),
            ("weight_kg", self.weight_kg, 0.01, 20.0),
            ("move_s", self.move_s, 0.0, 60.0),
            ("hold_s", self.hold_s, 0.2, 60.0),
            ("max_residual_n", self.max_residual_n, 1e-6, 10.0),
            ("max_residual_nm", self.max_residual_nm, 1e-6, 1.0),
            ("max_spread_n", self.max_spread_n, 1e-6, 10.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return invalid(field, format!("must be within {lo}..{hi}, got {v}"));
            }
        }
        if !(6..=1000).contains(&self.steps.len()) {
            return invalid(
                "step",
                format!(
                    "a plan needs 6 to 1000 steps (six equations each, over 30 unknowns), has {}",
                    self.steps.len()
                ),
            );
        }
        // Gains are told apart only by loads in several directions: the
        // weight at three points or more, and two orientations or more.
        let weighted = self
            .steps
            .iter()
            .filter(|s| s.weight_at_m.is_some())
            .count();
        let mut orientations: Vec<[f64; 3]> = self.steps.iter().map(|s| s.rpy_rad).collect();
        orientations.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        orientations.dedup();
        if weighted < 3 || orientations.len() < 2 {
            return invalid(
                "step",
                format!(
                    "a plan needs the weight at 3 points or more and 2 orientations or more; it has {weighted} and {}",
                    orientations.len()
                ),
            );
        }
        for (i, s) in self.steps.iter().enumerate() {
            let finite = s.rpy_rad.iter().chain(s.weight_at_m.iter().flatten());
            if finite.clone().any(|v| !v.is_finite() || v.abs() > 7.0) {
                return invalid(
                    &format!("step[{i}]"),
                    "angles and positions must be finite and within 7".into(),
                );
            }
        }
        if let Some(sim) = &self.simulate
            && !(sim.rate_hz.is_finite() && (50.0..=10_000.0).contains(&sim.rate_hz))
        {
            return invalid(
                "simulate.rate_hz",
                format!("must be within 50..10000, got {}", sim.rate_hz),
            );
        }
        Ok(())
    }

    /// Each step's held window `(from, to)`, s from the session's start.
    pub fn schedule(&self) -> Vec<(f64, f64)> {
        let mut t = self.lead_in_s;
        self.steps
            .iter()
            .map(|_| {
                let from = t + self.move_s;
                t = from + self.hold_s;
                (from, t)
            })
            .collect()
    }

    /// The session's length, s.
    pub fn duration(&self) -> f64 {
        self.schedule().last().map_or(self.lead_in_s, |w| w.1) + 0.5
    }

    /// The gravity of step `i` in the armor frame.
    fn gravity(&self, i: usize) -> Vec3 {
        rotation_from_rpy(self.steps[i].rpy_rad).transpose()
            * Vec3::new(0.0, 0.0, -STANDARD_GRAVITY)
    }

    /// The reference weight's wrench at step `i` (none without it).
    fn weight(&self, i: usize) -> Wrench {
        match self.steps[i].weight_at_m {
            Some(p) => Wrench::of_force_at(self.gravity(i) * self.weight_kg, Vec3::from(p)),
            None => Wrench::default(),
        }
    }

    /// What step `i` is, for people.
    pub fn describe(&self, i: usize) -> String {
        let s = &self.steps[i];
        let at = match s.weight_at_m {
            Some(p) => format!("{} kg at {p:?}", self.weight_kg),
            None => "no weight".into(),
        };
        format!("{at}, rpy {:?}", s.rpy_rad)
    }
}

/// A calibration: one correction matrix per block of three channels, in
/// channel order. Readings `r` of a block become `G r`.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub gains: Vec<Mat3>,
}

/// The file `haptic-node calibrate` writes and the node loads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationFile {
    /// Reading channels of the layout it was made for.
    channels: usize,
    /// Row-major 3x3 per block of three channels.
    #[serde(rename = "block")]
    blocks: Vec<BlockFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BlockFile {
    gain: [[f64; 3]; 3],
}

/// The largest departure from the identity a calibration may make (30 %):
/// beyond it the sensor is broken or the file is for another one.
const MAX_CORRECTION: f64 = 0.3;

impl Calibration {
    /// Parses and checks a calibration file for a layout of `channels`.
    pub fn from_toml(
        text: &str,
        origin: &str,
        channels: usize,
    ) -> Result<Calibration, CalibrationError> {
        let parse = |message: String| CalibrationError::Parse {
            origin: origin.to_owned(),
            message,
        };
        let file: CalibrationFile = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        if file.channels != channels || file.blocks.len() * 3 != channels {
            return Err(parse(format!(
                "made for {} channels in {} blocks; these sensors have {channels}",
                file.channels,
                file.blocks.len()
            )));
        }
        let gains: Vec<Mat3> = file
            .blocks
            .iter()
            .map(|b| Mat3::from_fn(|r, c| b.gain[r][c]))
            .collect();
        let cal = Calibration { gains };
        cal.check().map_err(parse)?;
        Ok(cal)
    }

    /// Every entry finite and within 0.3 (30 %) of the identity.
    pub fn check(&self) -> Result<(), String> {
        for (j, g) in self.gains.iter().enumerate() {
            let off = (g - Mat3::identity()).abs().max();
            if !g.iter().all(|v| v.is_finite()) || off > MAX_CORRECTION {
                return Err(format!(
                    "block[{j}]: a correction of {off:.3} is beyond {MAX_CORRECTION} (a broken sensor, or a file for other sensors)"
                ));
            }
        }
        Ok(())
    }

    /// The file's text, with `comment` lines on top.
    pub fn to_toml(&self, comment: &str) -> String {
        let file = CalibrationFile {
            channels: self.gains.len() * 3,
            blocks: self
                .gains
                .iter()
                .map(|g| BlockFile {
                    gain: std::array::from_fn(|r| std::array::from_fn(|c| g[(r, c)])),
                })
                .collect(),
        };
        let mut out: String = comment.lines().map(|l| format!("# {l}\n")).collect();
        out.push_str(&toml::to_string(&file).unwrap_or_default());
        out
    }

    /// `setup` with its sensors corrected.
    pub fn apply(&self, setup: &mut NodeSetup) -> Result<(), String> {
        setup.solver = setup.solver.calibrated(&self.gains)?;
        Ok(())
    }
}

/// One step's figures after the fit.
#[derive(Debug, Clone, PartialEq)]
pub struct StepFit {
    pub what: String,
    /// |predicted - known| force and moment, N and N m.
    pub force_n: f64,
    pub moment_nm: f64,
    /// For a weighted step: the located contact point's error, m.
    pub contact_error_m: Option<Vec3>,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    pub calibration: Calibration,
    /// The sensors' bias during the session (the tare learns it anew).
    pub bias: Wrench,
    pub steps: Vec<StepFit>,
    /// Mean absolute contact error per axis over the weighted steps,
    /// before and after the calibration, m.
    pub accuracy_before_m: Vec3,
    pub accuracy_after_m: Vec3,
}

/// Simulates a session of `plan` on the armor of `setup` (its sensors
/// erring as the plan's `simulate` says), handing each sample to `sink`.
pub fn simulate(
    plan: &Plan,
    setup: &NodeSetup,
    mut sink: impl FnMut(f64, &[f64]),
) -> Result<(), CalibrationError> {
    let sim = plan.simulate.ok_or_else(|| CalibrationError::Invalid {
        field: "simulate".into(),
        message: "the plan has no [simulate] section".into(),
    })?;
    let mut armor = SimArmor::new(
        setup.solver.layout().clone(),
        setup.mass,
        sim.sensors,
        sim.seed,
    );
    let schedule = plan.schedule();
    let mut readings = vec![0.0; armor.channels()];
    let n = (plan.duration() * sim.rate_hz).ceil() as u64;
    let mut contacts = Vec::new();
    for k in 0..n {
        let t = k as f64 / sim.rate_hz;
        // The step being held, or moved to (its orientation from the
        // start of its move; the weight only while held).
        let i = schedule
            .iter()
            .position(|w| t < w.1)
            .unwrap_or(schedule.len() - 1);
        let motion = Motion {
            gravity: if t >= plan.lead_in_s {
                plan.gravity(i)
            } else {
                Motion::at_rest().gravity
            },
            acceleration: Vec3::zeros(),
        };
        contacts.clear();
        if t >= schedule[i].0
            && t < schedule[i].1
            && let Some(p) = plan.steps[i].weight_at_m
        {
            contacts.push(crate::sim::PointForce {
                point: Vec3::from(p),
                force: motion.gravity * plan.weight_kg,
            });
        }
        armor.readings(t, &contacts, &motion, &mut readings);
        sink(t, &readings);
    }
    Ok(())
}

/// Running mean and spread of a step's readings.
#[derive(Debug, Clone)]
struct Held {
    n: f64,
    sum: Vec<f64>,
    force_sum: Vec3,
    force_sq: Vec3,
}

/// Fits a calibration from a recorded session of `plan` on the armor of
/// `setup` (its configuration's sensors, uncalibrated).
pub fn fit<'a>(
    plan: &Plan,
    setup: &NodeSetup,
    samples: impl IntoIterator<Item = (f64, &'a [f64])>,
) -> Result<Fit, CalibrationError> {
    let solver = &setup.solver;
    let channels = solver.channels();
    let schedule = plan.schedule();
    let mut held: Vec<Held> = vec![
        Held {
            n: 0.0,
            sum: vec![0.0; channels],
            force_sum: Vec3::zeros(),
            force_sq: Vec3::zeros(),
        };
        schedule.len()
    ];
    let mut t0 = None;
    for (k, (t, r)) in samples.into_iter().enumerate() {
        if r.len() != channels || !t.is_finite() || r.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::Invalid {
                field: format!("session sample {}", k + 1),
                message: format!(
                    "{} readings (these sensors have {channels}), all finite, at a finite time",
                    r.len()
                ),
            });
        }
        // The schedule's t = 0 is the session's first sample.
        let t = t - *t0.get_or_insert(t);
        let Some(i) = schedule
            .iter()
            .position(|w| t >= w.0 + 0.2 * plan.hold_s && t <= w.1 - 0.2 * plan.hold_s)
        else {
            continue;
        };
        let h = &mut held[i];
        h.n += 1.0;
        for (s, v) in h.sum.iter_mut().zip(r) {
            *s += v;
        }
        let f = solver.wrench(r).force;
        h.force_sum += f;
        h.force_sq += f.component_mul(&f);
    }
    let mut means = Vec::with_capacity(held.len());
    for (i, h) in held.iter().enumerate() {
        let step_error = |message: String| CalibrationError::Step {
            step: i,
            what: plan.describe(i),
            message,
        };
        if h.n < 3.0 {
            return Err(step_error(format!(
                "the session has {} samples in its held window {:.1}..{:.1} s: is it shorter than the plan?",
                h.n, schedule[i].0, schedule[i].1
            )));
        }
        let mean_f = h.force_sum / h.n;
        let spread = (h.force_sq / h.n - mean_f.component_mul(&mean_f))
            .map(|v| v.max(0.0).sqrt())
            .max();
        if spread.is_nan() || spread > plan.max_spread_n {
            return Err(step_error(format!(
                "was not still: its force wandered by {spread:.3} N (at most {} N); did the weight move?",
                plan.max_spread_n
            )));
        }
        means.push(h.sum.iter().map(|s| s / h.n).collect::<Vec<f64>>());
    }
    // Known wrenches: the weight and the shell's own weight.
    let known: Vec<Wrench> = (0..schedule.len())
        .map(|i| plan.weight(i) + setup.mass.load(&plan.gravity(i), &Vec3::zeros()))
        .collect();
    let blocks = solver.block_maps();
    let nb = blocks.len();
    let unknowns = 9 * nb + 6;
    // Moments weighted by 1 / (5 cm) so that both equations are in N.
    const LEVER_M: f64 = 0.05;
    let ridge = 0.1;
    let rows = 6 * means.len() + 9 * nb;
    let mut a = DMatrix::<f64>::zeros(rows, unknowns);
    let mut y = DVector::<f64>::zeros(rows);
    for (k, (r, w)) in means.iter().zip(&known).enumerate() {
        let target = [
            w.force.x, w.force.y, w.force.z, w.moment.x, w.moment.y, w.moment.z,
        ];
        for e in 0..6 {
            let scale = if e < 3 { 1.0 } else { 1.0 / LEVER_M };
            let row = 6 * k + e;
            y[row] = target[e] * scale;
            for (j, map) in blocks.iter().enumerate() {
                for c in 0..3 {
                    let rc = r[3 * j + c];
                    for g in 0..3 {
                        // d(A_j G_j r)_e / dG_j[g][c] = A_j[e][g] r_c
                        a[(row, 9 * j + 3 * c + g)] = map[(e, g)] * rc * scale;
                    }
                }
            }
            a[(row, 9 * nb + e)] = scale;
        }
    }
    for j in 0..nb {
        for c in 0..3 {
            for g in 0..3 {
                let row = 6 * means.len() + 9 * j + 3 * c + g;
                a[(row, 9 * j + 3 * c + g)] = ridge;
                y[row] = if c == g { ridge } else { 0.0 };
            }
        }
    }
    let theta = a
        .svd(true, true)
        .solve(&y, 1e-12)
        .map_err(|e| CalibrationError::Invalid {
            field: "step".into(),
            message: format!(
                "the least-squares problem cannot be solved ({e}): too few distinct steps"
            ),
        })?;
    let gains: Vec<Mat3> = (0..nb)
        .map(|j| Mat3::from_fn(|g, c| theta[9 * j + 3 * c + g]))
        .collect();
    let bias = Wrench::new(
        Vec3::new(theta[9 * nb], theta[9 * nb + 1], theta[9 * nb + 2]),
        Vec3::new(theta[9 * nb + 3], theta[9 * nb + 4], theta[9 * nb + 5]),
    );
    let calibration = Calibration { gains };
    let calibrated =
        solver
            .calibrated(&calibration.gains)
            .map_err(|message| CalibrationError::Invalid {
                field: "calibration".into(),
                message,
            })?;
    // Residuals, and the contact accuracy before and after.
    let estimator = |s: &WrenchSolver| {
        ContactEstimator::new(
            setup.shell.clone(),
            setup.contact.clone(),
            *s.noise_covariance(),
        )
    };
    let (before, after) = (estimator(solver), estimator(&calibrated));
    let mut steps = Vec::new();
    let (mut err_before, mut err_after, mut weighted) = (Vec3::zeros(), Vec3::zeros(), 0.0f64);
    let mut worst: Option<(usize, f64)> = None;
    for (i, (r, w)) in means.iter().zip(&known).enumerate() {
        let predicted = calibrated.wrench(r) + bias;
        let force_n = (predicted.force - w.force).norm();
        let moment_nm = (predicted.moment - w.moment).norm();
        let badness = (force_n / plan.max_residual_n).max(moment_nm / plan.max_residual_nm);
        let badness = if badness.is_finite() {
            badness
        } else {
            f64::INFINITY
        };
        if worst.is_none_or(|(_, b)| badness > b) {
            worst = Some((i, badness));
        }
        let shell_load = setup.mass.load(&plan.gravity(i), &Vec3::zeros());
        let contact_error_m = plan.steps[i].weight_at_m.map(|p| {
            let p = Vec3::from(p);
            let locate = |est: &ContactEstimator, ext: Wrench| {
                est.estimate(&ext)
                    .located
                    .map_or(Vec3::repeat(f64::NAN), |l| (l.position - p).abs())
            };
            // The tare's view: each solver's own reading of the unweighted
            // pose (the shell's weight and the bias) is taken away.
            let b = locate(
                &before,
                solver.wrench(r) - (shell_load + bias_of(solver, &means, &known, plan, i)),
            );
            let a = locate(&after, predicted - shell_load);
            // (A step whose weight is not located counts in neither.)
            if a.iter().chain(b.iter()).all(|v| v.is_finite()) {
                err_before += b;
                err_after += a;
                weighted += 1.0;
            }
            a
        });
        steps.push(StepFit {
            what: plan.describe(i),
            force_n,
            moment_nm,
            contact_error_m,
        });
    }
    if let Some((i, badness)) = worst
        && badness > 1.0
    {
        return Err(CalibrationError::Poor {
            step: i,
            what: steps[i].what.clone(),
            force_n: steps[i].force_n,
            moment_nm: steps[i].moment_nm,
            max_n: plan.max_residual_n,
            max_nm: plan.max_residual_nm,
        });
    }
    calibration
        .check()
        .map_err(|message| CalibrationError::Invalid {
            field: "calibration".into(),
            message: format!("the fitted gains are not plausible: {message}"),
        })?;
    let n = weighted.max(1.0);
    Ok(Fit {
        calibration,
        bias,
        steps,
        accuracy_before_m: err_before / n,
        accuracy_after_m: err_after / n,
    })
}

/// The bias an uncalibrated tare would learn at step `i`'s orientation:
/// the mean of the unweighted steps at the same orientation less their
/// known load (the shell's weight), or of all unweighted steps.
fn bias_of(
    solver: &WrenchSolver,
    means: &[Vec<f64>],
    known: &[Wrench],
    plan: &Plan,
    i: usize,
) -> Wrench {
    let same = |k: usize| {
        plan.steps[k].weight_at_m.is_none() && plan.steps[k].rpy_rad == plan.steps[i].rpy_rad
    };
    let any = |k: usize| plan.steps[k].weight_at_m.is_none();
    for pick in [&same as &dyn Fn(usize) -> bool, &any] {
        let ks: Vec<usize> = (0..means.len()).filter(|&k| pick(k)).collect();
        if !ks.is_empty() {
            let sum = ks.iter().fold(Wrench::default(), |acc, &k| {
                acc + (solver.wrench(&means[k]) - known[k])
            });
            return Wrench::new(sum.force / ks.len() as f64, sum.moment / ks.len() as f64);
        }
    }
    Wrench::default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NodeConfig;

    /// The shipped default plan: the reference weight on a 3x3 grid of the
    /// top face and the shell alone, at home and tilted 30 degrees four ways.
    fn plan(gain: f64, cross: f64, seed: u64) -> Plan {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/calibration-plan.toml"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let mut p = Plan::from_toml(&text, path).unwrap();
        p.simulate = Some(Simulated {
            seed,
            sensors: SensorErrors {
                noise_n: 0.02,
                bias_n: 0.3,
                gain_error: gain,
                cross_talk: cross,
                ..SensorErrors::default()
            },
            rate_hz: 1000.0,
        });
        p
    }

    fn session(plan: &Plan, setup: &NodeSetup) -> Vec<(f64, Vec<f64>)> {
        let mut rows = Vec::new();
        simulate(plan, setup, |t, r| rows.push((t, r.to_vec()))).unwrap();
        rows
    }

    #[test]
    fn the_default_plan_recovers_the_sensors_errors() {
        let setup = NodeConfig::default().validate().unwrap();
        let plan = plan(0.03, 0.01, 7);
        let rows = session(&plan, &setup);
        let fit = fit(&plan, &setup, rows.iter().map(|(t, r)| (*t, r.as_slice()))).unwrap();
        let worst = fit.steps.iter().map(|s| s.force_n).fold(0.0, f64::max);
        eprintln!(
            "worst residual {worst:.4} N, contact error before {:.2?} mm, after {:.2?} mm",
            fit.accuracy_before_m * 1e3,
            fit.accuracy_after_m * 1e3
        );
        assert!(worst < 0.05, "worst force residual {worst} N");
        assert!(
            fit.accuracy_after_m.max() < 0.3 * fit.accuracy_before_m.max(),
            "before {:?}, after {:?}",
            fit.accuracy_before_m,
            fit.accuracy_after_m
        );
    }

    #[test]
    fn a_moved_weight_and_a_short_session_are_named() {
        let setup = NodeConfig::default().validate().unwrap();
        let plan = plan(0.03, 0.01, 8);
        let rows = session(&plan, &setup);
        let short = &rows[..rows.len() / 2];
        let err = fit(&plan, &setup, short.iter().map(|(t, r)| (*t, r.as_slice()))).unwrap_err();
        assert!(err.to_string().contains("shorter than the plan"), "{err}");
        let mut rows = rows;
        // Step 4's weight slides: its readings wander.
        let (from, to) = plan.schedule()[4];
        for (t, r) in rows.iter_mut() {
            if *t > from && *t < to {
                let wobble = (*t * 40.0).sin();
                for v in r.iter_mut() {
                    *v += 0.5 * wobble;
                }
            }
        }
        let err = fit(&plan, &setup, rows.iter().map(|(t, r)| (*t, r.as_slice()))).unwrap_err();
        assert!(err.to_string().starts_with("step 4 ("), "{err}");
        assert!(err.to_string().contains("not still"), "{err}");
    }

    #[test]
    fn a_wrong_weight_makes_a_poor_fit_naming_its_worst_step() {
        let setup = NodeConfig::default().validate().unwrap();
        let plan = plan(0.03, 0.01, 9);
        let rows = session(&plan, &setup);
        // The operator used 0.6 kg but the plan says 0.5 kg.
        let mut wrong = plan.clone();
        wrong.weight_kg = 0.6;
        let err = fit(&wrong, &setup, rows.iter().map(|(t, r)| (*t, r.as_slice()))).unwrap_err();
        assert!(matches!(err, CalibrationError::Poor { .. }), "{err}");
        assert!(
            err.to_string().starts_with("the fit is poor: step "),
            "{err}"
        );
    }

    #[test]
    fn a_calibration_file_round_trips_and_bad_ones_are_refused() {
        let cal = Calibration {
            gains: vec![Mat3::identity() * 1.02; 3],
        };
        let text = cal.to_toml("made by a test");
        assert!(text.starts_with("# made by a test\n"));
        assert_eq!(Calibration::from_toml(&text, "c", 9).unwrap(), cal);
        let err = Calibration::from_toml(&text, "c", 6).unwrap_err();
        assert!(err.to_string().contains("these sensors have 6"), "{err}");
        let broken = Calibration {
            gains: vec![Mat3::identity() * 1.5; 3],
        };
        let err = Calibration::from_toml(&broken.to_toml(""), "c", 9).unwrap_err();
        assert!(err.to_string().contains("block[0]"), "{err}");
    }
}
