//! The robot node's brain, one tick at a time: sensing, the safety reflex,
//! force following, goals and their deadman, and the events to publish.
//!
//! Pure like the rest of the core: the runtime passes the loop time `t`
//! (monotonic seconds), the wall-clock `stamp` for the events, the readings
//! of the tick (or none when the sensor was silent) and every input; it gets
//! back the events to publish. The safety reflex is here, so it runs inside
//! the sensing loop: an emergency halts the arm in the very tick that
//! detects it, before any event leaves, and nothing here waits on anything.

mod arm_pose;
mod cadence;
mod fence;
mod goals;
mod source;

use arm_pose::ArmPose;
pub use arm_pose::PoseSample;
use cadence::Cadence;
pub use cadence::HEALTH_EVERY_S;
use goals::Goals;
use source::Source;

use crate::arm::Arm;
use haptic_core::calibration::Calibration;
use haptic_core::compensation::{TareEvent, TareStatus};
use haptic_core::config::{NodeConfig, NodeSetup, SensingConfig};
use haptic_core::faults::{Fault, FaultDetector, FaultParams};
use haptic_core::math::Vec3;
use haptic_core::pipeline::{Output, Pipeline};
use haptic_proto::msg::{
    CommandEvent, ContactEvent, CurrentGoal, EmergencyEvent, EmergencyState, Goal, GoalState,
    GoalStatus, Header, LatchedEmergency, LoopStats, Reply, ResetRequest, RobotState, WrenchEvent,
};
use haptic_proto::{Command, CommandClass, ContactPhase, EmergencyCause, SCHEMA_VERSION};

/// Something for the runtime to publish.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Safety traffic: real-time priority, never dropped.
    Emergency(EmergencyEvent),
    /// Never dropped.
    Command(CommandEvent),
    GoalStatus(GoalStatus),
    /// Telemetry: may be dropped under congestion.
    Contact(ContactEvent),
    Wrench(WrenchEvent),
    State(Box<RobotState>),
}

impl Event {
    /// Whether the event may be dropped under load.
    pub fn is_telemetry(&self) -> bool {
        matches!(self, Event::Contact(_) | Event::Wrench(_) | Event::State(_))
    }
}

/// The node's state machine.
pub struct Control {
    config: NodeConfig,
    robot: String,
    /// This run's start, ms since the Unix epoch (in every header).
    boot: u64,
    /// The sensor source: its name, its latest sample's time, what it lost
    /// and why samples were refused.
    source: Source,
    pipeline: Pipeline,
    arm: Box<dyn Arm>,
    faults: FaultDetector,
    latched: Option<LatchedEmergency>,
    /// The following command of the touch in progress and its direction
    /// (armor frame).
    following: Option<(Command, Vec3)>,
    /// The goal running, and the gateways it may come from.
    goals: Goals,
    /// What to publish when: sequence numbers, the telemetry's rates, the
    /// sensor health's.
    cadence: Cadence,
    last_output: Option<Output>,
    last_command: Option<(Command, f64)>,
    loop_stats: LoopStats,
    period_s: f64,
    /// The gateway's version of the configuration running (None: the file's).
    config_version: Option<u64>,
    /// This node's sensor calibration (`node.calibration_file`).
    calibration: Option<Calibration>,
    /// A real arm's pose, when its driver publishes one (`ros2.pose_topic`).
    arm_pose: Option<ArmPose>,
    /// The tare's alarm was raised (and said).
    tare_alarmed: bool,
}

impl std::fmt::Debug for Control {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Control")
            .field("robot", &self.robot)
            .field("latched", &self.latched)
            .field("following", &self.following)
            .finish_non_exhaustive()
    }
}

impl Control {
    pub fn new(
        config: NodeConfig,
        setup: NodeSetup,
        arm: Box<dyn Arm>,
        source_name: &str,
    ) -> Control {
        let n = &config.node;
        let faults = FaultDetector::new(
            FaultParams {
                saturation_n: n.saturation_n,
                stuck_s: n.stuck_s,
                no_data_s: n.no_data_s,
            },
            setup.solver.channels(),
        );
        Control {
            robot: n.robot_id.clone(),
            boot: 0,
            source: Source::named(source_name),
            period_s: 1.0 / n.rate_hz,
            pipeline: Pipeline::new(setup),
            arm,
            faults,
            latched: None,
            following: None,
            goals: Goals::default(),
            cadence: Cadence::default(),
            last_output: None,
            last_command: None,
            config_version: None,
            loop_stats: LoopStats::default(),
            calibration: None,
            tare_alarmed: false,
            arm_pose: ArmPose::configured(&config),
            config,
        }
    }

    /// The last bias this node learned (`node.tare_file`): the stops'
    /// provisional bias starts from it.
    pub fn with_prior_bias(mut self, bias: Option<haptic_core::sensors::Wrench>) -> Control {
        if let Some(b) = bias {
            self.pipeline.set_prior_bias(b);
        }
        self
    }

    /// The run's start (ms since the Unix epoch), said in every header so
    /// that a restarted node's events are told from its earlier run's.
    pub fn with_boot(mut self, boot: u64) -> Control {
        self.boot = boot;
        self
    }

    /// The sensors' calibration the setup was made with: applied again to
    /// every configuration pushed.
    pub fn with_calibration(mut self, calibration: Option<Calibration>) -> Control {
        self.calibration = calibration;
        self
    }

    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    pub fn arm(&self) -> &dyn Arm {
        self.arm.as_ref()
    }

    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    pub fn latched(&self) -> Option<&LatchedEmergency> {
        self.latched.as_ref()
    }

    pub fn set_loop_stats(&mut self, stats: LoopStats) {
        self.loop_stats = stats;
    }

    /// How many records the source has lost since start-up, when it can
    /// tell (a Net F/T, from its sequence numbers).
    pub fn set_records_lost(&mut self, lost: Option<u64>) {
        self.source.records_lost = lost;
    }

    /// What is wrong with how the source times its samples (a driver's
    /// stamps that are not seconds): a warning in the sensor health.
    pub fn set_source_note(&mut self, note: Option<&str>) {
        if self.source.note.as_deref() != note {
            if let Some(n) = note {
                tracing::warn!(robot = %self.robot, "{n}");
            }
            self.source.note = note.map(str::to_owned);
        }
    }

    fn header(robot: &str, boot: u64, seq: &mut u64, stamp: f64) -> Header {
        *seq += 1;
        Header::new(robot, *seq, stamp).with_boot(boot)
    }

    /// Halts the arm and latches the stop, once.
    fn emergency(
        &mut self,
        stamp: f64,
        cause: EmergencyCause,
        detail: String,
        out: &mut Vec<Event>,
    ) {
        // Within its documented length, so that the stop is always published.
        let detail = haptic_proto::schema::clip(detail, haptic_proto::ranges::DETAIL.chars.1);
        self.arm.halt();
        self.following = None;
        if let Some(g) = self.goals.active.take() {
            self.goal_status(
                stamp,
                &g.goal,
                GoalState::Aborted,
                Some("emergency stop"),
                out,
            );
        }
        if self.latched.is_some() {
            return;
        }
        self.latched = Some(LatchedEmergency {
            cause,
            detail: detail.clone(),
            since_s: stamp,
        });
        out.push(Event::Emergency(EmergencyEvent {
            header: Self::header(
                &self.robot,
                self.boot,
                &mut self.cadence.seq.emergency,
                stamp,
            ),
            state: EmergencyState::Raised,
            cause,
            detail,
            reset_by: None,
            reset_reason: None,
        }));
        // The state changed: say so now, not at the next 50 Hz tick.
        let state = self.state(stamp);
        out.push(Event::State(Box::new(state)));
    }

    fn goal_status(
        &mut self,
        stamp: f64,
        goal: &Goal,
        state: GoalState,
        reason: Option<&str>,
        out: &mut Vec<Event>,
    ) {
        out.push(Event::GoalStatus(GoalStatus {
            header: Self::header(
                &self.robot,
                self.boot,
                &mut self.cadence.seq.goal_status,
                stamp,
            ),
            goal_id: goal.goal_id.clone(),
            source: goal.fence.source.clone(),
            state,
            reason: reason.map(str::to_owned),
        }));
    }

    /// What the sensor itself reports of its samples (a Net F/T's status
    /// word in words), `None` when healthy: a fault while it lasts.
    pub fn report_sensor(&mut self, problem: Option<&str>) {
        self.faults.report(problem);
    }

    /// One tick of the sensing loop at loop time `t` with at most one
    /// sample, taken at `t`; `readings` is `None` when the sensor gave
    /// nothing this tick.
    pub fn tick(&mut self, t: f64, stamp: f64, readings: Option<&[f64]>, out: &mut Vec<Event>) {
        self.tick_samples(t, stamp, readings.map(|r| (t, r)), out);
    }

    /// One tick of the sensing loop at loop time `t`, with every sample
    /// that came since the last one, in order, each with the time it was
    /// taken (on the loop's clock): the sensing core runs on the samples'
    /// own times, faults and goals on the loop's.
    pub fn tick_samples<'a>(
        &mut self,
        t: f64,
        stamp: f64,
        samples: impl IntoIterator<Item = (f64, &'a [f64])>,
        out: &mut Vec<Event>,
    ) {
        let dt = self.period_s;
        // A real arm's pose that stopped coming is a sensor fault.
        if let Some(detail) = self.arm_pose.as_mut().and_then(|p| p.judge(t)) {
            self.emergency(stamp, EmergencyCause::SensorFault, detail, out);
        }
        // With a real arm's pose configured, the tare waits for the first
        // pose (the node is at fault meanwhile): a bias learned under the
        // simulated arm's orientation would hold the difference. The reflex
        // does not wait.
        let posed = self.arm_pose.as_ref().is_none_or(|p| p.rotation.is_some());
        self.pipeline.set_learning(posed);
        let mut any = false;
        for (ts, r) in samples {
            any = true;
            // The core's time only goes forward (a source's clock that
            // went back gives the next microsecond).
            let ts = self.source.forward(ts);
            // A fault is an emergency; a sample that is not a number, or
            // that the sensor itself calls bad, is not sensed.
            let fault = self.faults.sample(t, r);
            self.fault(t, stamp, fault.as_ref(), out);
            if !matches!(
                fault,
                Some(Fault::NotFinite { .. } | Fault::Reported { .. })
            ) {
                self.sense(ts, t, stamp, r, out);
            }
        }
        if !any {
            let fault = self.faults.missing(t);
            self.fault(t, stamp, fault.as_ref(), out);
        }
        // Goals: reached, or abandoned by the deadman.
        self.watch_goal(t, stamp, out);
        // The arm moves.
        self.arm.step(dt);
        if t >= self.cadence.next_state_t {
            self.cadence.next_state_t = t + 1.0 / self.config.node.state_rate_hz;
            let state = self.state(stamp);
            out.push(Event::State(Box::new(state)));
        }
    }

    /// A sensor fault at loop time `t`: an emergency, saying why.
    fn fault(&mut self, t: f64, stamp: f64, fault: Option<&Fault>, out: &mut Vec<Event>) {
        let Some(f) = fault else {
            return;
        };
        // Silent, but samples came and were refused: say why.
        let refused = match f {
            Fault::NoData { for_s } => self.source.refused_while_silent(t, *for_s),
            _ => None,
        };
        let detail = match refused {
            Some(why) => format!("{f}: the samples that arrived were refused ({why})"),
            None => f.to_string(),
        };
        self.emergency(stamp, EmergencyCause::SensorFault, detail, out);
    }

    /// One sample taken at `ts` through the sensing core, the reflex and
    /// following (in the tick at loop time `t`).
    fn sense(&mut self, ts: f64, t: f64, stamp: f64, r: &[f64], out: &mut Vec<Event>) {
        self.source.last_t = Some(ts);
        let motion = self.armor_motion();
        let o = self.pipeline.process(ts, r, &motion);
        if let Some(e) = o.tare_event {
            log_tare(&self.robot, e);
        }
        let alarmed = self.pipeline.tare_alarm_due(ts);
        if alarmed != self.tare_alarmed {
            self.tare_alarmed = alarmed;
            match self.pipeline.tare_alarm(ts) {
                Some(why) => tracing::error!(robot = %self.robot, "{why}"),
                None => tracing::info!(robot = %self.robot, "the tare's alarm cleared: tared"),
            }
        }
        self.act(stamp, &o, out);
        self.telemetry(t, stamp, &o, out);
        self.last_output = Some(o);
    }

    /// The safety reflex and force following.
    fn act(&mut self, stamp: f64, o: &Output, out: &mut Vec<Event>) {
        if let Some(c) = &o.step.command {
            self.last_command = Some((c.command, stamp));
            let mut command = Some(Event::Command(CommandEvent {
                header: Self::header(&self.robot, self.boot, &mut self.cadence.seq.command, stamp),
                recognized: c.into(),
            }));
            // A stop's emergency event goes out before the emergency_stop
            // command that tripped it, on every path (it is also sent at a
            // higher priority, so Zenoh keeps that order).
            if c.command.class() != CommandClass::Emergency {
                out.extend(command.take());
            }
            match c.command.class() {
                CommandClass::Emergency => {
                    let cause = c.cause.unwrap_or(EmergencyCause::Force);
                    let detail = match cause {
                        EmergencyCause::ForceRate => {
                            format!("|F| grew at {:.0} N/s", c.force_rate_n_per_s)
                        }
                        _ => format!("|F| reached {:.1} N", c.force_norm_n),
                    };
                    self.emergency(stamp, cause, detail, out);
                    out.extend(command.take());
                }
                CommandClass::ForceFollowing if self.latched.is_none() => {
                    if let Some(g) = self.goals.active.take() {
                        self.goal_status(
                            stamp,
                            &g.goal,
                            GoalState::Aborted,
                            Some("a person took the arm"),
                            out,
                        );
                    }
                    let dir = c.direction.unwrap_or_else(Vec3::zeros);
                    self.following = Some((c.command, dir));
                }
                _ => {}
            }
        }
        if let Some((_, dir)) = self.following {
            match (o.step.phase, o.step.follow_speed_mps) {
                (Some(ContactPhase::End) | None, _) => {
                    self.following = None;
                    self.arm.stop();
                }
                (_, Some(speed)) => {
                    let along = if self.config.node.follow_full_3d && o.external.force.norm() > 1e-9
                    {
                        o.external.force.normalize()
                    } else {
                        dir
                    };
                    let state = self.arm.state();
                    self.arm.follow(state.to_workspace(&along) * speed);
                }
                _ => {}
            }
        }
    }

    /// An external sensor sample arrived at `t` and was refused: if the
    /// sensor then counts as silent, the stop says why.
    pub fn sample_refused(&mut self, t: f64, why: String) {
        self.source.refused = Some((t, haptic_proto::schema::clip(why, 200)));
    }

    /// Clears a latched emergency, unless the shell is still pressed or the
    /// sensor is still at fault.
    pub fn reset(
        &mut self,
        stamp: f64,
        req: &ResetRequest,
        expires_s: Option<f64>,
        out: &mut Vec<Event>,
    ) -> Reply {
        if let Some(refused) = expired(stamp, expires_s) {
            return refused;
        }
        if let Err(why) = self.admit(&req.fence, stamp) {
            return Reply::refused(why);
        }
        let Some(latched) = self.latched.clone() else {
            return Reply::refused("no emergency stop is latched");
        };
        if self.pipeline.recognizer().in_touch() {
            return Reply::refused("the shell is still being pressed: release it first");
        }
        if let Some(fault) = self.faults.current() {
            return Reply::refused(format!("the sensor fault persists: {fault}"));
        }
        if let Some(stale) = self.arm_pose.as_ref().and_then(|p| p.stale.as_ref()) {
            return Reply::refused(format!("the sensor fault persists: {stale}"));
        }
        self.latched = None;
        self.arm.release();
        out.push(Event::Emergency(EmergencyEvent {
            header: Self::header(
                &self.robot,
                self.boot,
                &mut self.cadence.seq.emergency,
                stamp,
            ),
            state: EmergencyState::Cleared,
            cause: latched.cause,
            detail: latched.detail,
            reset_by: Some(req.by.clone()),
            reset_reason: Some(req.reason.clone()),
        }));
        let state = self.state(stamp);
        out.push(Event::State(Box::new(state)));
        Reply::accepted()
    }

    /// Applies a new live sensing configuration: validated, and never
    /// during a touch. The old one stays on any refusal. The node's own
    /// sections (`node`, `arm`, `sim`) are not part of it and need a restart
    /// to change, so the same update can be sent to every robot.
    pub fn configure(
        &mut self,
        sensing: SensingConfig,
        version: Option<u64>,
        stamp: f64,
        expires_s: Option<f64>,
    ) -> Reply {
        if let Some(refused) = expired(stamp, expires_s) {
            return refused;
        }
        if !self.config.envelope.armor_and_sensors_from_network
            && (sensing.armor != self.config.armor || sensing.sensors != self.config.sensors)
        {
            return Reply::refused(
                "armor and sensors are set by this node's own file only (envelope.armor_and_sensors_from_network = false)",
            );
        }
        let new = self.config.with_sensing(sensing);
        if self.pipeline.recognizer().in_touch() {
            return Reply::refused("a touch is in progress: try again once the shell is released");
        }
        let mut setup = match new.validate() {
            Ok(s) => s,
            Err(e) => return Reply::refused(e.to_string()),
        };
        if let Some(c) = &self.calibration
            && let Err(e) = c.apply(&mut setup)
        {
            return Reply::refused(format!("this node's calibration does not fit: {e}"));
        }
        if setup.solver.channels() != self.pipeline.channels() {
            return Reply::refused(
                "the number of sensor channels cannot change while the node runs",
            );
        }
        // The learned bias carries over when the sensors and the shell's
        // mass are unchanged; otherwise the new pipeline tares again once
        // the shell is quiet for tare.startup_s (goals are refused meanwhile).
        let keep_tare = new.sensors == self.config.sensors
            && new.armor.mass_kg == self.config.armor.mass_kg
            && new.armor.center_of_mass_m == self.config.armor.center_of_mass_m;
        let mut pipeline = Pipeline::new(setup);
        pipeline.adopt(&self.pipeline, keep_tare);
        self.pipeline = pipeline;
        self.config = new;
        self.config_version = version;
        Reply {
            schema: SCHEMA_VERSION,
            accepted: true,
            reason: None,
        }
    }

    /// The state, as published and queried.
    pub fn state(&mut self, stamp: f64) -> RobotState {
        let a = self.arm.state();
        let health = self.health_due(stamp);
        RobotState {
            header: Self::header(&self.robot, self.boot, &mut self.cadence.seq.state, stamp),
            pose: a.pose(),
            velocity_mps: a.velocity.into(),
            acceleration_mps2: a.acceleration.into(),
            motion: a.motion,
            goal: self.goals.active.as_ref().map(|g| CurrentGoal {
                goal_id: g.goal.goal_id.clone(),
                source: g.goal.fence.source.clone(),
                pose: g.goal.pose,
            }),
            emergency: self.latched.clone(),
            touched: self.pipeline.recognizer().in_touch(),
            tared: self.pipeline.tare().is_ready(),
            tare_note: match self.pipeline.tare().status() {
                TareStatus::Ready => None,
                other => Some(other.to_string()),
            },
            last_command: self.last_command.map(|c| c.0),
            last_command_s: self.last_command.map(|c| c.1),
            source: self.source.name.clone(),
            config_version: self.config_version,
            commanded_by: self.goals.fence.leader(),
            loop_stats: self.loop_stats,
            envelope: health.is_some().then(|| self.config.envelope.clone()),
            reach: health.is_some().then_some(haptic_proto::msg::Reach {
                min_m: self.config.arm.bounds_min_m,
                max_m: self.config.arm.bounds_max_m,
            }),
            health,
        }
    }

    /// What the node measures about its sensors and its tare now.
    pub fn health(&self) -> haptic_proto::health::SensorHealth {
        haptic_core::health::assess(
            &self.pipeline,
            self.source.last_t.unwrap_or(0.0),
            self.config.node.saturation_n,
            self.source.records_lost,
            self.source.note.as_deref(),
        )
    }
}

/// Logs what the tare did: learning it and clearing a phantom are worth
/// an operator's attention, a re-zero is routine.
fn log_tare(robot: &str, e: TareEvent) {
    match e {
        TareEvent::Learned => tracing::info!(robot, "tared: the sensors' bias is learned"),
        TareEvent::Rezeroed { moved_n } => {
            tracing::debug!(robot, moved_n, "re-zeroed after a touch")
        }
        TareEvent::PhantomCleared { moved_n } => tracing::warn!(
            robot,
            moved_n,
            "a load present at start-up was in the tare: it was released, the bias is learned again"
        ),
    }
}

/// The refusal of a request whose sender has given up on it: past its
/// deadline, applying it would contradict the answer the sender already
/// gave (no answer).
fn expired(stamp: f64, expires_s: Option<f64>) -> Option<Reply> {
    let late = stamp - expires_s?;
    (late > 0.0).then(|| {
        Reply::refused(format!(
            "the request expired {late:.3} s before it could be applied: its sender has given up on it"
        ))
    })
}

#[cfg(test)]
mod tests;
