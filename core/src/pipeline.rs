//! One sample through the whole sensing core: readings to wrench, the
//! sensors' measured noise, compensation and tare, the safety reflex,
//! contact, recognition. Pure: the caller passes the time and the arm's
//! motion; nothing here reads a clock.
//!
//! The reflex runs on every sample from the first one. Until the tare has
//! learned the bias, the external force is measured against a provisional
//! one: the first sample's level, at most `tare.provisional_max_n` from a
//! prior (the last bias this node learned, when the caller kept it, else
//! zero). A hand on the shell at start-up is in that level: so the force
//! stop also trips, meanwhile, when the force against the prior alone
//! passes `F_th` (a backstop, armed again once it falls 1 N below). The
//! untared force stop thus comes at the first of the two: never later than
//! the tared one by more than the smaller of their errors (a hand's force
//! is the first's, a sensor bias the second's, without a kept one). The
//! force rate is the first's (a constant offset changes it only through
//! the direction of `|F|`). Touches are tracked meanwhile but give no
//! command (they are "silent") and are not published.

use crate::compensation::{ShellMass, Tare, TareEvent};
use crate::config::NodeSetup;
use crate::contact::{ContactEstimate, ContactEstimator, Flags, Located};
use crate::math::{STANDARD_GRAVITY, Vec3};
use crate::monitor::SensorMonitor;
use crate::recognition::{Recognizer, Step};
use crate::reflex::{Reflex, Verdict};
use crate::sensors::{SensorLayout, Wrench, WrenchSolver};
use crate::shell::Shell;
use haptic_proto::msg::ContactInfo;
use haptic_proto::{Command, ContactPhase};

/// What the arm tells the pipeline about the armor's motion, armor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Gravity, m/s^2 (at home orientation `(0, 0, -g)`).
    pub gravity: Vec3,
    /// Linear acceleration of the shell, m/s^2 (zero when unknown).
    pub acceleration: Vec3,
}

impl Motion {
    /// The armor frame at home orientation and at rest.
    pub fn at_rest() -> Motion {
        Motion {
            gravity: Vec3::new(0.0, 0.0, -STANDARD_GRAVITY),
            acceleration: Vec3::zeros(),
        }
    }
}

impl Default for Motion {
    fn default() -> Self {
        Motion::at_rest()
    }
}

/// The pipeline's answer for one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// The tare has learned the bias. Until then `external` is measured
    /// against the provisional bias and only an emergency is recognised.
    pub tared: bool,
    /// The external wrench (bias, weight and inertia removed).
    pub external: Wrench,
    /// The reflex's verdict on this sample.
    pub reflex: Verdict,
    pub contact: ContactEstimate,
    pub step: Step,
    /// The tare changed the bias on this sample.
    pub tare_event: Option<TareEvent>,
}

/// One sample of a touch as published (`ContactEvent`) and replayed
/// (`contact` lines): [`ContactSample::info`] is the wire form. The surface
/// is held by index so that making one allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSample {
    pub phase: ContactPhase,
    /// Contact point, armor frame, m.
    pub position_m: Option<[f64; 3]>,
    /// Its 1-sigma per axis, m.
    pub sigma_m: Option<[f64; 3]>,
    /// External force, armor frame, N.
    pub force_n: [f64; 3],
    pub force_norm_n: f64,
    /// Index of the shell surface touched.
    pub surface: Option<usize>,
    pub flags: Flags,
    pub follow_speed_mps: Option<f64>,
}

impl Output {
    /// The touch sample of this output, if the shell is touched by a touch
    /// that is recognised (not a silent one, measured before the tare).
    pub fn contact_sample(&self) -> Option<ContactSample> {
        let phase = self.step.phase.filter(|_| !self.step.silent)?;
        let located = self.contact.located;
        Some(ContactSample {
            phase,
            position_m: located.map(|l| l.position.into()),
            sigma_m: located.map(|l| l.sigma.into()),
            force_n: self.contact.force.into(),
            force_norm_n: self.contact.force.norm(),
            surface: located.map(|l| l.surface),
            flags: self.contact.flags,
            follow_speed_mps: self.step.follow_speed_mps,
        })
    }
}

impl ContactSample {
    /// The wire form, with the surface's name from `shell`.
    pub fn info(&self, shell: &Shell) -> ContactInfo {
        ContactInfo {
            phase: self.phase,
            position_m: self.position_m,
            sigma_m: self.sigma_m,
            force_n: self.force_n,
            force_norm_n: self.force_norm_n,
            face: self
                .surface
                .and_then(|i| shell.surfaces().get(i))
                .map(|s| s.name.clone()),
            flags: self.flags.iter().collect(),
            follow_speed_mps: self.follow_speed_mps,
        }
    }
}

/// The bias the reflex runs on until the tare has learned one.
#[derive(Debug, Clone)]
struct Provisional {
    /// The last bias learned, or zero.
    prior: Wrench,
    /// How far from the prior the first level may set it, N (`None`: the
    /// first level as it is).
    max_n: Option<f64>,
    bias: Option<Wrench>,
}

impl Provisional {
    fn bias(&mut self, unbiased: &Wrench) -> Wrench {
        let Provisional { prior, max_n, bias } = self;
        *bias.get_or_insert_with(|| {
            let d = unbiased.force - prior.force;
            let force = match *max_n {
                Some(max) if d.norm() > max => prior.force + d * (max / d.norm()),
                _ => unbiased.force,
            };
            Wrench::new(force, unbiased.moment)
        })
    }
}

/// The sensing core for one armor.
#[derive(Debug, Clone)]
pub struct Pipeline {
    solver: WrenchSolver,
    mass: ShellMass,
    monitor: SensorMonitor,
    tare: Tare,
    provisional: Provisional,
    reflex: Reflex,
    estimator: ContactEstimator,
    recognizer: Recognizer,
    /// The last located point of the touch in progress.
    last_located: Option<Located>,
    /// When the tare started waiting (the first sample, or the first after
    /// new sensors were configured).
    first_t: Option<f64>,
    /// The tare may learn (the armor's orientation is known).
    learning: bool,
    /// The shell's load changed its model (the first real pose): the
    /// provisional bias follows it on the next sample.
    reanchor: bool,
    last_load: Wrench,
    /// The untared backstop may trip (see the module's doc); none after
    /// new sensors were pushed (their first level is the exact bias then).
    backstop_armed: bool,
    backstop: bool,
}

/// The backstop is armed again this far below `F_th`, N.
const BACKSTOP_REARM_N: f64 = 1.0;

impl Pipeline {
    pub fn new(setup: NodeSetup) -> Pipeline {
        let cov = *setup.solver.noise_covariance();
        let prior = channel_priors(setup.solver.layout());
        Pipeline {
            mass: setup.mass,
            monitor: SensorMonitor::new(setup.solver.block_maps(), &prior, setup.tare.window_s),
            provisional: Provisional {
                prior: Wrench::default(),
                max_n: Some(setup.tare.provisional_max_n),
                bias: None,
            },
            tare: Tare::new(setup.tare, std::array::from_fn(|i| cov[(i, i)].sqrt())),
            reflex: Reflex::new(&setup.recognition),
            estimator: ContactEstimator::new(setup.shell, setup.contact, cov),
            recognizer: Recognizer::new(setup.recognition),
            solver: setup.solver,
            last_located: None,
            first_t: None,
            learning: true,
            reanchor: false,
            last_load: Wrench::default(),
            backstop_armed: true,
            backstop: true,
        }
    }

    /// The last bias this armor's tare learned (kept across restarts by
    /// the caller): the provisional bias starts from it, before the first
    /// sample.
    pub fn set_prior_bias(&mut self, bias: Wrench) {
        self.provisional.prior = bias;
        self.provisional.bias = None;
        self.tare.set_prior(bias);
    }

    /// Takes over what another pipeline of the same sensors measured and
    /// is doing: the sensors' noise, the reflex's recent samples (its rate
    /// is known on the next sample) and, with `keep_tare`, the learned bias
    /// (same sensors and shell mass: the caller checks). Without it, the
    /// tare starts over on a provisional bias taken, as it is, from the
    /// first sample (the caller makes sure the shell is not touched then).
    pub fn adopt(&mut self, other: &Pipeline, keep_tare: bool) {
        self.monitor.adopt(&other.monitor);
        let mut reflex = other.reflex.clone();
        reflex.retune(self.recognizer.params());
        self.reflex = reflex;
        if self.monitor.windows() > 0 {
            self.measured();
        }
        self.learning = other.learning;
        self.last_load = other.last_load;
        if keep_tare {
            self.tare.adopt(&other.tare);
            self.provisional = other.provisional.clone();
            self.first_t = other.first_t;
        } else {
            self.provisional.max_n = None;
            self.backstop = false;
        }
    }

    /// The monitor measured a window: everything that runs on the
    /// sensors' noise takes the new measure.
    fn measured(&mut self) {
        let sd = self.monitor.wrench_sd();
        self.tare.set_noise(sd, self.monitor.noise_relative_error());
        self.estimator
            .set_wrench_covariance(*self.monitor.wrench_covariance());
        if let Some(rate) = self.monitor.rate_hz() {
            let force = sd[..3].iter().copied().fold(0.0, f64::max);
            self.reflex.set_noise(force, rate);
            self.recognizer.set_noise(force, rate);
        }
    }

    /// Whether the tare may learn: false while the armor's orientation is
    /// not known (a real arm's first pose has not come), when a bias would
    /// hold the difference. The reflex runs regardless; when learning
    /// starts, the provisional bias follows the change of the shell's load
    /// model (the orientation now known) so that the external force does
    /// not jump.
    pub fn set_learning(&mut self, on: bool) {
        if on && !self.learning {
            self.reanchor = true;
        }
        self.learning = on;
    }

    /// Number of reading channels each sample must have.
    pub fn channels(&self) -> usize {
        self.solver.channels()
    }

    pub fn estimator(&self) -> &ContactEstimator {
        &self.estimator
    }

    pub fn recognizer(&self) -> &Recognizer {
        &self.recognizer
    }

    /// The readings-to-wrench solver (calibrated, if the setup was).
    pub fn solver(&self) -> &WrenchSolver {
        &self.solver
    }

    pub fn tare(&self) -> &Tare {
        &self.tare
    }

    /// Whether the tare's alarm is due at `t` (see [`Pipeline::tare_alarm`]).
    pub fn tare_alarm_due(&self, t: f64) -> bool {
        !self.tare.is_ready()
            && self
                .first_t
                .is_some_and(|f| t - f >= self.tare.params().alarm_after_s)
    }

    /// What is measured of the sensors.
    pub fn monitor(&self) -> &SensorMonitor {
        &self.monitor
    }

    pub fn reflex(&self) -> &Reflex {
        &self.reflex
    }

    /// The bias the reflex runs on while the tare has none.
    pub fn provisional_bias(&self) -> Option<Wrench> {
        self.provisional.bias.filter(|_| !self.tare.is_ready())
    }

    /// Why the node is still not tared `tare.alarm_after_s` after it
    /// started waiting, with the noise measured; `None` once tared or
    /// before then.
    pub fn tare_alarm(&self, t: f64) -> Option<String> {
        self.tare_alarm_due(t).then(|| {
            let waited = t - self.first_t.unwrap_or(t);
            let noise = self.tare.noise()[..3].iter().copied().fold(0.0, f64::max);
            format!(
                "not tared {waited:.0} s after start-up: {} (the sensors' noise measures {noise:.3} N per force axis)",
                self.tare.status()
            )
        })
    }

    /// The untared backstop: |F| against the prior alone past `F_th` trips
    /// the stop too (once, armed again 1 N below).
    fn backstop(&mut self, unbiased: &Wrench, reflex: &mut Verdict) {
        let against_prior = (unbiased.force - self.provisional.prior.force).norm();
        let (f_th, _) = self.reflex.thresholds();
        if against_prior > f_th && self.backstop_armed {
            self.backstop_armed = false;
            if reflex.trip.is_none() {
                reflex.trip = Some(haptic_proto::EmergencyCause::Force);
                reflex.fit.magnitude = reflex.fit.magnitude.max(against_prior);
            }
        } else if against_prior < f_th - BACKSTOP_REARM_N {
            self.backstop_armed = true;
        }
    }

    /// Processes one sample of `readings` (length [`Self::channels`]) taken
    /// at time `t`, seconds.
    pub fn process(&mut self, t: f64, readings: &[f64], motion: &Motion) -> Output {
        self.first_t.get_or_insert(t);
        let measured = self.solver.wrench(readings);
        let load = self.mass.load(&motion.gravity, &motion.acceleration);
        if std::mem::take(&mut self.reanchor)
            && let Some(b) = &mut self.provisional.bias
        {
            *b += self.last_load - load;
        }
        self.last_load = load;
        let unbiased = measured - load;
        let tared = self.tare.is_ready();
        let untouched = tared && self.recognizer.is_untouched();
        if self.monitor.push(t, readings, untouched, &motion.gravity) {
            self.measured();
        }
        let bias = match self.tare.bias() {
            Some(b) => b,
            None => self.provisional.bias(&unbiased),
        };
        let external = unbiased - bias;
        let mut reflex = self.reflex.check(t, external.force);
        if !tared && self.backstop {
            self.backstop(&unbiased, &mut reflex);
        }
        let mut contact = self.estimator.estimate(&external);
        self.recognizer.recognize(tared);
        self.recognizer
            .hold_following(tared && self.tare.phantom_suspected(t));
        let step = self.recognizer.step(t, &contact, &reflex);
        // Within a touch, a sample too weak to locate (a finger lifting)
        // keeps the touch's last point, flagged weak.
        match (step.phase, contact.located) {
            (None, _) => self.last_located = None,
            (Some(ContactPhase::Start), None) => self.last_located = None,
            (Some(_), Some(l)) => self.last_located = Some(l),
            (Some(_), None) => contact.located = self.last_located,
        }
        if tared
            && step
                .command
                .as_ref()
                .is_some_and(|c| c.command == Command::EmergencyStop)
        {
            self.tare.touch_stopped();
        }
        let tare_event = if tared {
            self.tare.update(
                t,
                &unbiased,
                self.recognizer.is_untouched(),
                step.phase == Some(ContactPhase::End) && !step.silent,
            )
        } else if self.learning {
            // Before the bias, the tare judges the shell itself.
            self.tare.update(t, &unbiased, true, false)
        } else {
            None
        };
        Output {
            tared,
            external,
            reflex,
            contact,
            step,
            tare_event,
        }
    }
}

/// Each channel's prior 1-sigma noise, from the configuration.
fn channel_priors(layout: &SensorLayout) -> Vec<f64> {
    match layout {
        SensorLayout::ThreeAxis { sensors, noise_n } => vec![*noise_n; 3 * sensors.len()],
        SensorLayout::SixAxis {
            force_noise_n,
            torque_noise_nm,
            ..
        } => [[*force_noise_n; 3], [*torque_noise_nm; 3]].concat(),
    }
}
