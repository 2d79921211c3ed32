//! The robot node's brain, one tick at a time: sensing, the safety reflex,
//! force following, goals and their deadman, and the events to publish.
//!
//! Pure like the rest of the core: the runtime passes the loop time `t`
//! (monotonic seconds), the wall-clock `stamp` for the events, the readings
//! of the tick (or none when the sensor was silent) and every input; it gets
//! back the events to publish. The safety reflex is here, so it runs inside
//! the sensing loop: an emergency halts the arm in the very tick that
//! detects it, before any event leaves, and nothing here waits on anything.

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
use std::collections::HashMap;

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

/// A goal being executed.
#[derive(Debug, Clone)]
struct ActiveGoal {
    goal: Goal,
    /// When the source was last seen missing (the deadman runs from then).
    missing_since: Option<f64>,
}

/// Per-key sequence counters.
#[derive(Debug, Clone, Default)]
struct Seqs {
    contact: u64,
    command: u64,
    emergency: u64,
    wrench: u64,
    state: u64,
    goal_status: u64,
}

/// A refused sample this recent (beyond the silence itself) names the
/// cause of a no-data stop, s.
const REFUSED_RECENT_S: f64 = 0.1;

/// The sensor health rides in a state this often (and on a change), s.
pub const HEALTH_EVERY_S: f64 = 1.0;

/// A real arm's acceleration from its poses is smoothed over this, s.
const POSE_SMOOTHING_S: f64 = 0.02;

/// The node's state machine.
pub struct Control {
    config: NodeConfig,
    robot: String,
    source_name: String,
    pipeline: Pipeline,
    arm: Box<dyn Arm>,
    faults: FaultDetector,
    latched: Option<LatchedEmergency>,
    /// The following command of the touch in progress and its direction
    /// (armor frame).
    following: Option<(Command, Vec3)>,
    goal: Option<ActiveGoal>,
    /// Gateways whose liveliness token is present.
    gateways_alive: HashMap<String, bool>,
    /// Each gateway's last heartbeat, loop time.
    heartbeats: HashMap<String, f64>,
    seq: Seqs,
    next_contact_t: f64,
    next_wrench_t: f64,
    next_state_t: f64,
    last_output: Option<Output>,
    last_command: Option<(Command, f64)>,
    loop_stats: LoopStats,
    period_s: f64,
    /// The gateway's version of the configuration running (None: the file's).
    config_version: Option<u64>,
    /// The last external sensor sample refused, and why (loop time).
    refused_sample: Option<(f64, String)>,
    /// This node's sensor calibration (`node.calibration_file`).
    calibration: Option<Calibration>,
    /// A real arm's pose, when its driver publishes one (`ros2.pose_topic`).
    arm_pose: Option<ArmPose>,
    /// The latest tick's loop time, and the latest sample's time (once a
    /// sample was sensed).
    now_t: f64,
    sample_t: f64,
    sensed: bool,
    /// Records the source lost, when it can tell (a Net F/T).
    records_lost: Option<u64>,
    /// What is wrong with how the source times its samples.
    source_note: Option<String>,
    /// The tare's alarm was raised (and said).
    tare_alarmed: bool,
    /// The sensor health last put in a state: when (the stamp) and its
    /// level.
    health_said: Option<(f64, haptic_proto::health::HealthLevel)>,
}

/// One pose of the armor from a real arm's driver (a PoseStamped), base
/// frame: its stamp (the driver's clock), position and orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    pub stamp_s: f64,
    pub position_m: [f64; 3],
    /// x, y, z, w.
    pub orientation: [f64; 4],
}

/// The armor's pose from a real arm's driver: its orientation replaces the
/// simulated arm's in the gravity compensation and its positions' second
/// difference the simulated arm's acceleration in the inertia
/// compensation; a pose that stops coming is a sensor fault.
#[derive(Debug, Clone)]
struct ArmPose {
    topic: String,
    timeout_s: f64,
    /// The armor's acceleration, base frame, from the poses' positions.
    acceleration: haptic_core::compensation::PoseAcceleration,
    /// When the last pose arrived (loop time), and the first tick.
    last_t: Option<f64>,
    first_t: Option<f64>,
    /// The armor frame in the base frame.
    rotation: Option<nalgebra::Rotation3<f64>>,
    /// Why it is stale, as of the last tick.
    stale: Option<String>,
}

impl ArmPose {
    /// Whether the pose is stale at `t`: the reason when it just became so
    /// (said once; `stale` keeps it for resets), `None` otherwise.
    fn judge(&mut self, t: f64) -> Option<String> {
        let since = self.last_t.unwrap_or(*self.first_t.get_or_insert(t));
        let age = t - since;
        if age <= self.timeout_s {
            self.stale = None;
            return None;
        }
        if self.stale.is_some() {
            return None;
        }
        let why = match self.last_t {
            Some(_) => format!(
                "the arm's pose on {} is {:.0} ms old",
                self.topic,
                age * 1e3
            ),
            None => format!("no arm pose on {} for {:.0} ms", self.topic, age * 1e3),
        };
        self.stale = Some(why.clone());
        Some(why)
    }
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
            source_name: source_name.to_owned(),
            period_s: 1.0 / n.rate_hz,
            pipeline: Pipeline::new(setup),
            arm,
            faults,
            latched: None,
            following: None,
            goal: None,
            gateways_alive: HashMap::new(),
            heartbeats: HashMap::new(),
            seq: Seqs::default(),
            next_contact_t: 0.0,
            next_wrench_t: 0.0,
            next_state_t: 0.0,
            last_output: None,
            last_command: None,
            config_version: None,
            refused_sample: None,
            loop_stats: LoopStats::default(),
            calibration: None,
            now_t: 0.0,
            sample_t: 0.0,
            sensed: false,
            records_lost: None,
            source_note: None,
            tare_alarmed: false,
            health_said: None,
            arm_pose: config
                .ros2
                .pose_topic
                .as_ref()
                .filter(|_| config.ros2.enabled)
                .map(|topic| ArmPose {
                    topic: topic.clone(),
                    timeout_s: config.ros2.pose_timeout_s,
                    // Smoothed over two poses at 100 Hz; a pose after more
                    // than the timeout starts it over.
                    acceleration: haptic_core::compensation::PoseAcceleration::new(
                        POSE_SMOOTHING_S,
                        config.ros2.pose_timeout_s,
                        config.arm.max_accel_mps2,
                    ),
                    last_t: None,
                    first_t: None,
                    rotation: None,
                    stale: None,
                }),
            config,
        }
    }

    /// The armor's pose from a real arm's driver arrived at loop time `t`:
    /// its orientation is used from now on, its position for the
    /// acceleration. Refused, with the reason, when its orientation is not
    /// a rotation, a number is not finite, or no pose topic is configured.
    pub fn arm_pose(&mut self, t: f64, pose: PoseSample) -> Result<(), String> {
        let Some(p) = self.arm_pose.as_mut() else {
            return Err("no ros2.pose_topic is configured".into());
        };
        if !pose.stamp_s.is_finite() || !pose.position_m.iter().all(|x| x.is_finite()) {
            return Err(format!(
                "the stamp {} or position {:?} is not finite",
                pose.stamp_s, pose.position_m
            ));
        }
        let orientation = pose.orientation;
        let [x, y, z, w] = orientation;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !n.is_finite() || (n - 1.0).abs() > 0.01 {
            return Err(format!(
                "the orientation {orientation:?} is not a unit quaternion (norm {n:.3})"
            ));
        }
        p.rotation = Some(nalgebra::UnitQuaternion::from_quaternion(q).to_rotation_matrix());
        p.acceleration
            .push(pose.stamp_s, Vec3::from(pose.position_m));
        p.last_t = Some(t);
        Ok(())
    }

    /// Gravity and acceleration in the armor frame: the real arm's, from
    /// its poses, when it gives them; else the simulated arm's.
    fn armor_motion(&self) -> haptic_core::pipeline::Motion {
        match self.arm_pose.as_ref() {
            Some(ArmPose {
                rotation: Some(r),
                acceleration,
                ..
            }) => haptic_core::pipeline::Motion {
                gravity: r.transpose() * Vec3::new(0.0, 0.0, -haptic_core::math::STANDARD_GRAVITY),
                acceleration: r.transpose() * acceleration.get(),
            },
            _ => self.arm.state().armor_motion(),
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
        self.records_lost = lost;
    }

    /// What is wrong with how the source times its samples (a driver's
    /// stamps that are not seconds): a warning in the sensor health.
    pub fn set_source_note(&mut self, note: Option<&str>) {
        if self.source_note.as_deref() != note {
            if let Some(n) = note {
                tracing::warn!(robot = %self.robot, "{n}");
            }
            self.source_note = note.map(str::to_owned);
        }
    }

    fn header(robot: &str, seq: &mut u64, stamp: f64) -> Header {
        *seq += 1;
        Header::new(robot, *seq, stamp)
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
        if let Some(g) = self.goal.take() {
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
            header: Self::header(&self.robot, &mut self.seq.emergency, stamp),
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
            header: Self::header(&self.robot, &mut self.seq.goal_status, stamp),
            goal_id: goal.goal_id.clone(),
            source: goal.source.clone(),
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
        self.now_t = t;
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
            let ts = if self.sensed {
                ts.max(self.sample_t + 1e-6)
            } else {
                ts
            };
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
        if t >= self.next_state_t {
            self.next_state_t = t + 1.0 / self.config.node.state_rate_hz;
            let state = self.state(stamp);
            out.push(Event::State(Box::new(state)));
        }
    }

    /// A sensor fault at loop time `t`: an emergency, saying why.
    fn fault(&mut self, t: f64, stamp: f64, fault: Option<&Fault>, out: &mut Vec<Event>) {
        let Some(f) = fault else {
            return;
        };
        let detail = match (f, &self.refused_sample) {
            // Silent, but samples came and were refused: say why.
            (Fault::NoData { for_s }, Some((at, why))) if t - at <= *for_s + REFUSED_RECENT_S => {
                format!("{f}: the samples that arrived were refused ({why})")
            }
            _ => f.to_string(),
        };
        self.emergency(stamp, EmergencyCause::SensorFault, detail, out);
    }

    /// One sample taken at `ts` through the sensing core, the reflex and
    /// following (in the tick at loop time `t`).
    fn sense(&mut self, ts: f64, t: f64, stamp: f64, r: &[f64], out: &mut Vec<Event>) {
        self.sample_t = ts;
        self.sensed = true;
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
                header: Self::header(&self.robot, &mut self.seq.command, stamp),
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
                    if let Some(g) = self.goal.take() {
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

    fn telemetry(&mut self, t: f64, stamp: f64, o: &Output, out: &mut Vec<Event>) {
        if let Some(sample) = o.contact_sample() {
            let due = t >= self.next_contact_t;
            if sample.phase != ContactPhase::Update || due {
                self.next_contact_t = t + 1.0 / self.config.node.contact_rate_hz;
                let shell = self.pipeline.estimator().shell();
                out.push(Event::Contact(ContactEvent {
                    header: Self::header(&self.robot, &mut self.seq.contact, stamp),
                    contact: sample.info(shell),
                }));
            }
        }
        if o.tared && t >= self.next_wrench_t {
            self.next_wrench_t = t + 1.0 / self.config.node.wrench_rate_hz;
            out.push(Event::Wrench(WrenchEvent {
                header: Self::header(&self.robot, &mut self.seq.wrench, stamp),
                force_n: o.external.force.into(),
                moment_nm: o.external.moment.into(),
            }));
        }
    }

    fn watch_goal(&mut self, t: f64, stamp: f64, out: &mut Vec<Event>) {
        let Some(active) = &mut self.goal else {
            return;
        };
        if self.arm.goal_reached() {
            let g = active.goal.clone();
            self.goal = None;
            self.goal_status(stamp, &g, GoalState::Reached, None, out);
            return;
        }
        let deadman = self.config.node.deadman_timeout_s;
        let source = &active.goal.source;
        let alive = self.gateways_alive.get(source).copied().unwrap_or(false);
        // Gone: its liveliness missing for the deadman time. Hung: its
        // heartbeats (once it sent some) silent for that long.
        let lost = if alive {
            active.missing_since = None;
            self.heartbeats
                .get(source)
                .map(|last| stamp - last)
                .filter(|silent| *silent >= deadman)
                .map(|silent| format!("lost the goal's source: no heartbeat for {silent:.2} s"))
        } else {
            let since = *active.missing_since.get_or_insert(t);
            (t - since >= deadman).then(|| "lost the goal's source".to_owned())
        };
        if let Some(reason) = lost {
            let g = active.goal.clone();
            self.goal = None;
            self.arm.stop();
            self.goal_status(stamp, &g, GoalState::Aborted, Some(&reason), out);
        }
    }

    /// Why a goal from `source` is not to be obeyed: not a gateway this
    /// node trusts, not online (its liveliness unseen, so no deadman could
    /// watch it), or not the leader among the trusted ones.
    fn untrusted(&self, source: &str, stamp: f64) -> Option<String> {
        let alive = |g: &str| self.gateway_there(g, stamp);
        let trusted = &self.config.node.gateways;
        if !trusted.is_empty() && !trusted.iter().any(|g| g == source) {
            return Some(format!(
                "`{source}` is not one of this node's gateways ({})",
                trusted.join(", ")
            ));
        }
        if !alive(source) {
            return Some(format!(
                "gateway `{source}` is not online here (its liveliness is not seen)"
            ));
        }
        match trusted.iter().find(|g| alive(g)) {
            Some(leader) if leader != source => {
                Some(format!("gateway `{source}` is a standby: `{leader}` leads"))
            }
            _ => None,
        }
    }

    /// A goal from the network.
    pub fn goal(&mut self, stamp: f64, goal: Goal, expires_s: Option<f64>, out: &mut Vec<Event>) {
        let refuse = if let Some(late) = expired(stamp, expires_s) {
            late.reason
        } else if let Some(why) = self.untrusted(&goal.source, stamp) {
            Some(why)
        } else if self.latched.is_some() {
            Some("an emergency stop is latched".to_owned())
        } else if !self.pipeline.tare().is_ready() {
            // Without the tare nothing is recognised: no safety reflex.
            Some(format!("not tared yet: {}", self.pipeline.tare().status()))
        } else if self.pipeline.recognizer().in_touch() {
            Some("the robot is being touched".to_owned())
        } else {
            self.arm.goal(goal.pose, goal.max_speed_mps).err()
        };
        if let Some(reason) = refuse {
            self.goal_status(stamp, &goal, GoalState::Refused, Some(&reason), out);
            return;
        }
        if let Some(old) = self.goal.take() {
            self.goal_status(
                stamp,
                &old.goal,
                GoalState::Aborted,
                Some("replaced by a newer goal"),
                out,
            );
        }
        self.goal_status(stamp, &goal, GoalState::Active, None, out);
        self.goal = Some(ActiveGoal {
            goal,
            missing_since: None,
        });
    }

    /// An external sensor sample arrived at `t` and was refused: if the
    /// sensor then counts as silent, the stop says why.
    pub fn sample_refused(&mut self, t: f64, why: String) {
        self.refused_sample = Some((t, haptic_proto::schema::clip(why, 200)));
    }

    /// A gateway's liveliness appeared or vanished.
    pub fn gateway(&mut self, id: &str, alive: bool) {
        self.gateways_alive.insert(id.to_owned(), alive);
        if !alive {
            self.heartbeats.remove(id);
        }
    }

    /// A gateway's heartbeat, received at wall-clock `stamp` (not loop
    /// time: a simulated source catching up after an overrun runs its loop
    /// time ahead of the heartbeats).
    pub fn heartbeat(&mut self, id: &str, stamp: f64) {
        self.heartbeats.insert(id.to_owned(), stamp);
    }

    /// A gateway counts as there while its liveliness is present and, once
    /// it has sent heartbeats, while they keep coming (a hung gateway keeps
    /// its liveliness until its link's lease ends).
    fn gateway_there(&self, id: &str, stamp: f64) -> bool {
        let alive = self.gateways_alive.get(id).copied().unwrap_or(false);
        let beating = self
            .heartbeats
            .get(id)
            .is_none_or(|last| stamp - last < self.config.node.deadman_timeout_s);
        alive && beating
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
            header: Self::header(&self.robot, &mut self.seq.emergency, stamp),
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
        RobotState {
            header: Self::header(&self.robot, &mut self.seq.state, stamp),
            pose: a.pose(),
            velocity_mps: a.velocity.into(),
            acceleration_mps2: a.acceleration.into(),
            motion: a.motion,
            goal: self.goal.as_ref().map(|g| CurrentGoal {
                goal_id: g.goal.goal_id.clone(),
                source: g.goal.source.clone(),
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
            source: self.source_name.clone(),
            config_version: self.config_version,
            loop_stats: self.loop_stats,
            health: self.health_due(stamp),
        }
    }

    /// The sensor health for a state stamped `stamp`: in the first, then at
    /// most every [`HEALTH_EVERY_S`] and whenever its level changes (the
    /// states between carry none; the queryable and the gateway keep the
    /// last).
    fn health_due(&mut self, stamp: f64) -> Option<haptic_proto::health::SensorHealth> {
        let h = self.health();
        let due = self
            .health_said
            .is_none_or(|(at, level)| stamp - at >= HEALTH_EVERY_S || level != h.level);
        due.then(|| {
            self.health_said = Some((stamp, h.level));
            h
        })
    }

    /// What the node measures about its sensors and its tare now.
    pub fn health(&self) -> haptic_proto::health::SensorHealth {
        haptic_core::health::assess(
            &self.pipeline,
            self.sample_t,
            self.config.node.saturation_n,
            self.records_lost,
            self.source_note.as_deref(),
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
mod tests {
    use super::*;
    use crate::arm::SimArm;
    use haptic_core::rng::Rng;
    use haptic_core::sim::scenario::Touch;
    use haptic_core::sim::{SensorErrors, SimArmor};
    use haptic_proto::msg::MotionState;
    use haptic_proto::touch::VirtualTouch;

    #[test]
    fn a_real_arms_poses_give_the_gravity_and_the_acceleration_in_the_armor_frame() {
        let mut config = NodeConfig::default();
        config.ros2.enabled = true;
        config.ros2.pose_topic = Some("/arm/pose".into());
        let setup = config.validate().unwrap();
        let arm = SimArm::from_config(&config.arm);
        let mut c = Control::new(config, setup, Box::new(arm), "sim");
        // Turned 90 degrees about z, accelerating at 0.5 m/s^2 along the
        // base's x, poses at 100 Hz.
        let half = std::f64::consts::FRAC_1_SQRT_2;
        for k in 0..50 {
            let t = k as f64 * 0.01;
            let pose = PoseSample {
                stamp_s: 1000.0 + t,
                position_m: [0.3 + 0.25 * t * t, 0.4, 0.3],
                orientation: [0.0, 0.0, half, half],
            };
            c.arm_pose(t, pose).unwrap();
        }
        let m = c.armor_motion();
        // The base's x is the armor's -y.
        assert!(
            (m.acceleration - Vec3::new(0.0, -0.5, 0.0)).norm() < 1e-6,
            "{}",
            m.acceleration
        );
        assert!(
            (m.gravity - Vec3::new(0.0, 0.0, -haptic_core::math::STANDARD_GRAVITY)).norm() < 1e-9
        );
        // Bad numbers are refused, naming them; the last good pose stays.
        let bad = PoseSample {
            stamp_s: f64::NAN,
            position_m: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        assert!(c.arm_pose(1.0, bad).unwrap_err().contains("NaN"));
        let bad = PoseSample {
            stamp_s: 1001.0,
            position_m: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 2.0],
        };
        assert!(
            c.arm_pose(1.0, bad)
                .unwrap_err()
                .contains("unit quaternion")
        );
        assert_eq!(c.armor_motion(), m);
    }

    struct Rig {
        control: Control,
        armor: SimArmor,
        shell: haptic_core::shell::Shell,
        playing: Vec<(f64, Touch)>,
        k: u64,
    }

    impl Rig {
        fn new() -> Rig {
            let config = NodeConfig::default();
            let setup = config.validate().unwrap();
            let arm = SimArm::from_config(&config.arm);
            let armor = SimArmor::new(
                setup.solver.layout().clone(),
                setup.mass,
                SensorErrors::default(),
                3,
            );
            let shell = setup.shell.clone();
            Rig {
                control: Control::new(config, setup, Box::new(arm), "sim"),
                armor,
                shell,
                playing: Vec::new(),
                k: 0,
            }
        }

        fn t(&self) -> f64 {
            self.k as f64 * 1e-3
        }

        fn play(&mut self, touch: VirtualTouch) {
            let t = Touch::resolve(&touch, &self.shell, &mut Rng::seed(1)).unwrap();
            self.playing.push((self.t(), t));
        }

        /// One tick; returns its events.
        fn tick(&mut self) -> Vec<Event> {
            let t = self.t();
            let mut contacts = Vec::new();
            for (t0, touch) in &self.playing {
                if t - t0 <= touch.duration() {
                    touch.contacts(t - t0, &self.shell, &mut contacts);
                }
            }
            let mut r = vec![0.0; 9];
            let motion = self.control.arm().state().armor_motion();
            self.armor.readings(t, &contacts, &motion, &mut r);
            let mut out = Vec::new();
            self.control.tick(t, t, Some(&r), &mut out);
            self.k += 1;
            out
        }

        fn run(&mut self, ticks: usize) -> Vec<Event> {
            (0..ticks).flat_map(|_| self.tick()).collect()
        }

        /// Runs until the start-up tare is learned (bounded).
        fn tared(&mut self) {
            for _ in 0..2000 {
                if self.control.pipeline.tare().is_ready() {
                    return;
                }
                self.tick();
            }
            panic!("not tared: {}", self.control.pipeline.tare().status());
        }
    }

    #[test]
    fn the_sensor_health_rides_in_a_state_a_second_and_on_a_change() {
        let mut rig = Rig::new();
        let mut with = Vec::new();
        for k in 0..3000 {
            let events = rig.tick();
            if events
                .iter()
                .any(|e| matches!(e, Event::State(s) if s.health.is_some()))
            {
                with.push(k);
            }
        }
        // The first state, the change from `not tared yet` (warn) to ok at
        // the tare, then a second apart.
        assert_eq!(with[0], 0, "{with:?}");
        let tared = with[1];
        assert!((250..450).contains(&tared), "{with:?}");
        for w in with[1..].windows(2) {
            assert!((990..=1020).contains(&(w[1] - w[0])), "{with:?}");
        }
    }

    /// A hard slap on the top of the shell (20 N, 10 ms).
    fn hard_slap() -> VirtualTouch {
        VirtualTouch::Slap(haptic_proto::touch::Slap {
            point_m: [0.0, 0.0, 0.107],
            direction: None,
            peak_n: 20.0,
            duration_s: 0.010,
        })
    }

    /// The node in every state it can be in when a slap comes: the arm is
    /// halted and the stop latched within 2 ticks of the slap's first
    /// non-zero sample, whatever the node was doing. The arm's pose not
    /// known yet, the tare not learned (a hand on the shell), a
    /// configuration just pushed (the bias kept, or new sensors), following
    /// a push, driving a goal, just reset, or a sensor fault (then the
    /// fault has stopped it already, and it stays stopped).
    #[test]
    fn the_node_stops_within_2_ticks_in_every_state() {
        type Setup = fn(&mut Rig);
        let cases: [(&str, Setup); 9] = [
            ("untared, a hand on the shell", |rig| {
                rig.play(VirtualTouch::Press(haptic_proto::touch::Press {
                    point_m: [0.06, 0.02, 0.107],
                    direction: None,
                    force_n: 5.0,
                    ramp_s: 0.02,
                    hold_s: 10.0,
                    palm_radius_m: 0.0,
                    palm_points: haptic_proto::schema::Count(5),
                }));
                rig.run(300);
                assert!(!rig.control.pipeline.tare().is_ready());
            }),
            ("the arm's pose not known yet", |rig| {
                let mut config = NodeConfig::default();
                config.ros2.enabled = true;
                config.ros2.pose_topic = Some("/arm/pose".into());
                config.ros2.pose_timeout_s = 10.0;
                let setup = config.validate().unwrap();
                let arm = SimArm::from_config(&config.arm);
                rig.control = Control::new(config, setup, Box::new(arm), "sim");
                rig.run(100);
            }),
            ("tared, idle", |rig| rig.tared()),
            ("following a push", |rig| {
                rig.tared();
                rig.play(push(3.0));
                rig.run(400);
                assert!(rig.control.following.is_some());
            }),
            ("driving a goal", |rig| {
                rig.tared();
                rig.control.gateway("gw", true);
                let mut out = Vec::new();
                let goal = Goal {
                    schema: SCHEMA_VERSION,
                    goal_id: "g".into(),
                    source: "gw".into(),
                    pose: haptic_proto::msg::Pose {
                        position_m: [0.1, 0.4, 0.3],
                        rpy_rad: [0.0; 3],
                    },
                    max_speed_mps: None,
                    deadline: None,
                };
                let stamp = rig.t();
                rig.control.goal(stamp, goal, None, &mut out);
                rig.run(100);
                assert!(rig.control.goal.is_some());
            }),
            ("a configuration just pushed, the bias kept", |rig| {
                rig.tared();
                let mut sensing = rig.control.config().sensing();
                sensing.recognition.contact_threshold_n = 0.6;
                let stamp = rig.t();
                assert!(
                    rig.control
                        .configure(sensing, Some(2), stamp, None)
                        .accepted
                );
            }),
            ("new sensors just pushed", |rig| {
                rig.tared();
                rig.control.config.envelope.armor_and_sensors_from_network = true;
                let mut sensing = rig.control.config().sensing();
                sensing.sensors.noise_n = 0.03;
                let stamp = rig.t();
                assert!(
                    rig.control
                        .configure(sensing, Some(2), stamp, None)
                        .accepted
                );
                assert!(!rig.control.pipeline.tare().is_ready());
            }),
            ("just reset", |rig| {
                rig.tared();
                rig.play(hard_slap());
                rig.run(100);
                let mut out = Vec::new();
                let req = ResetRequest {
                    schema: SCHEMA_VERSION,
                    by: "t".into(),
                    reason: "r".into(),
                    deadline: None,
                };
                let stamp = rig.t();
                assert!(rig.control.reset(stamp, &req, None, &mut out).accepted);
            }),
            ("the sensor reports a fault", |rig| {
                rig.tared();
                rig.control.report_sensor(Some("0x80020000: error"));
                rig.run(5);
                assert!(rig.control.latched().is_some());
            }),
        ];
        for (name, setup) in cases {
            let mut rig = Rig::new();
            setup(&mut rig);
            rig.play(hard_slap());
            // The slap's first tick is its onset (zero force).
            rig.tick();
            let mut stopped_at = None;
            for k in 1..=2 {
                rig.tick();
                let latched = rig.control.latched().is_some();
                let s = rig.control.arm().state();
                if latched && s.motion == MotionState::Halted && s.velocity == Vec3::zeros() {
                    stopped_at = Some(k);
                    break;
                }
            }
            let k = stopped_at.unwrap_or_else(|| panic!("{name}: not stopped within 2 ticks"));
            eprintln!("{name}: stopped {k} tick(s) into the slap");
        }
    }

    fn push(hold_s: f64) -> VirtualTouch {
        VirtualTouch::Press(haptic_proto::touch::Press {
            point_m: [0.1, 0.0, 0.05],
            direction: Some([-1.0, 0.0, 0.0]),
            force_n: 6.0,
            ramp_s: 0.1,
            hold_s,
            palm_radius_m: 0.0,
            palm_points: haptic_proto::schema::Count(5),
        })
    }

    #[test]
    fn an_emergency_halts_the_arm_in_the_tick_that_detects_it() {
        let mut rig = Rig::new();
        rig.tared();
        rig.play(push(2.0));
        rig.run(400);
        assert!(rig.control.arm().state().velocity.x < -0.05, "following");
        rig.play(VirtualTouch::Slap(haptic_proto::touch::Slap {
            point_m: [0.0, 0.0, 0.107],
            direction: None,
            peak_n: 8.0,
            duration_s: 0.012,
        }));
        let mut ticks = 0;
        loop {
            let events = rig.tick();
            ticks += 1;
            if events.iter().any(|e| matches!(e, Event::Emergency(_))) {
                let s = rig.control.arm().state();
                assert_eq!(s.motion, MotionState::Halted);
                assert_eq!(s.velocity, Vec3::zeros());
                break;
            }
            assert!(ticks < 10, "no emergency within 10 ticks");
        }
        // The slap's first tick is its onset (zero force): detected at most
        // 3 ms after it.
        assert!(
            ticks - 1 <= 3,
            "detected {} ms after the slap's onset",
            ticks - 1
        );
        // A goal is refused while latched.
        let mut out = Vec::new();
        rig.control.gateway("x", true);
        rig.control.goal(
            0.0,
            Goal {
                schema: SCHEMA_VERSION,
                goal_id: "g".into(),
                source: "x".into(),
                pose: rig.control.arm().state().pose(),
                max_speed_mps: None,
                deadline: None,
            },
            None,
            &mut out,
        );
        assert!(matches!(&out[0], Event::GoalStatus(g) if g.state == GoalState::Refused));
    }

    #[test]
    fn goals_are_obeyed_only_from_the_leading_trusted_gateway() {
        let mut rig = Rig::new();
        rig.tared();
        let goal = |source: &str| Goal {
            schema: SCHEMA_VERSION,
            goal_id: format!("{source}-1"),
            source: source.into(),
            pose: haptic_proto::msg::Pose {
                position_m: [0.2, 0.4, 0.3],
                rpy_rad: [0.0; 3],
            },
            max_speed_mps: None,
            deadline: None,
        };
        let answer = |rig: &mut Rig, source: &str, expires_s: Option<f64>| {
            let mut out = Vec::new();
            rig.control.goal(100.0, goal(source), expires_s, &mut out);
            out.iter()
                .find_map(|e| match e {
                    Event::GoalStatus(g) if g.source == source => {
                        Some((g.state, g.reason.clone().unwrap_or_default()))
                    }
                    _ => None,
                })
                .unwrap_or_else(|| panic!("{out:?}"))
        };
        // Any gateway, but only one whose liveliness is seen.
        let (state, why) = answer(&mut rig, "gw-a", None);
        assert_eq!(state, GoalState::Refused);
        assert!(why.contains("not online"), "{why}");
        rig.control.gateway("gw-a", true);
        assert_eq!(answer(&mut rig, "gw-a", None).0, GoalState::Active);
        // With a list: the first one online leads, the others wait.
        rig.control.config.node.gateways = vec!["gw-a".into(), "gw-b".into()];
        rig.control.gateway("gw-b", true);
        let (state, why) = answer(&mut rig, "gw-b", None);
        assert_eq!(state, GoalState::Refused);
        assert!(why.contains("standby: `gw-a` leads"), "{why}");
        let (state, why) = answer(&mut rig, "intruder", None);
        assert_eq!(state, GoalState::Refused);
        assert!(why.contains("not one of this node's gateways"), "{why}");
        rig.control.gateway("gw-a", false);
        assert_eq!(answer(&mut rig, "gw-b", None).0, GoalState::Active);
        // A goal arriving past its deadline is refused, not started late.
        let (state, why) = answer(&mut rig, "gw-b", Some(99.0));
        assert_eq!(state, GoalState::Refused);
        assert!(why.contains("expired"), "{why}");
    }

    #[test]
    fn the_armor_and_sensors_are_the_files_own_unless_the_envelope_says_otherwise() {
        let mut rig = Rig::new();
        rig.run(50);
        let mut sensing = rig.control.config().sensing();
        sensing.sensors.three_axis[0].rotation_rpy_rad = [0.0, 0.0, std::f64::consts::PI];
        let r = rig.control.configure(sensing.clone(), None, 0.0, None);
        let why = r.reason.unwrap_or_default();
        assert!(
            !r.accepted && why.contains("armor_and_sensors_from_network"),
            "{why}"
        );
        rig.control.config.envelope.armor_and_sensors_from_network = true;
        let r = rig.control.configure(sensing, None, 0.0, None);
        assert!(r.accepted, "{r:?}");
    }

    #[test]
    fn a_pushed_configuration_keeps_the_nodes_calibration_and_its_tare_keys() {
        let mut rig = Rig::new();
        let gains = vec![haptic_core::math::Mat3::identity() * 1.1; 3];
        rig.control.calibration = Some(Calibration { gains });
        rig.tared();
        let readings = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0];
        let mut sensing = rig.control.config().sensing();
        sensing.recognition.emergency_force_n = 30.0;
        sensing.tare.rezero_max_n = 0.05;
        let r = rig.control.configure(sensing, None, 0.0, None);
        assert!(r.accepted, "{r:?}");
        // Calibrated: three loads of 1 N read as 3.3 N.
        let f = rig.control.pipeline().solver().wrench(&readings).force.z;
        assert!((f + 3.3).abs() < 1e-9, "{f}");
        // The bias carried over, the new tare keys with it.
        assert!(rig.control.pipeline().tare().is_ready());
        assert_eq!(rig.control.pipeline().tare().params().rezero_max_n, 0.05);
    }

    #[test]
    fn a_silent_sensor_whose_samples_were_refused_says_why_it_stops() {
        let mut rig = Rig::new();
        rig.run(200);
        let t = rig.t();
        rig.control
            .sample_refused(t, "a sample of 3 readings, the layout has 9".into());
        let mut out = Vec::new();
        for k in 0..100 {
            rig.control.tick(t + k as f64 * 1e-3, 0.0, None, &mut out);
        }
        let detail = out
            .iter()
            .find_map(|e| match e {
                Event::Emergency(e) => Some(e.detail.clone()),
                _ => None,
            })
            .expect("a stop");
        assert!(
            detail.contains("no sensor data") && detail.contains("were refused (a sample of 3"),
            "{detail}"
        );
    }

    #[test]
    fn a_sensor_fault_is_an_emergency_with_its_cause() {
        let mut rig = Rig::new();
        rig.run(200);
        let mut out = Vec::new();
        let bad = [0.0, 0.0, -1.0, 0.0, f64::NAN, -1.0, 0.0, 0.0, -1.0];
        rig.control.tick(rig.t(), 0.0, Some(&bad), &mut out);
        let e = out
            .iter()
            .find_map(|e| match e {
                Event::Emergency(e) => Some(e.clone()),
                _ => None,
            })
            .expect("an emergency");
        assert_eq!(e.cause, EmergencyCause::SensorFault);
        assert!(e.detail.contains("channel 5"), "{}", e.detail);
        assert_eq!(rig.control.arm().state().motion, MotionState::Halted);
        // Silence is a fault too, and blocks the reset while it lasts.
        let mut out = Vec::new();
        for k in 0..100 {
            rig.control
                .tick(rig.t() + k as f64 * 1e-3, 0.0, None, &mut out);
        }
        let req = ResetRequest {
            schema: SCHEMA_VERSION,
            by: "t".into(),
            reason: "r".into(),
            deadline: None,
        };
        let r = rig.control.reset(0.0, &req, None, &mut out);
        let why = r.reason.unwrap();
        assert!(
            !r.accepted && why.contains("fault persists: no sensor data"),
            "{why}"
        );
        // So is a frozen sensor, whose samples keep coming.
        let t0 = rig.t() + 0.2;
        let mut frozen = vec![0.0; 9];
        let motion = rig.control.arm().state().armor_motion();
        rig.armor.readings(t0, &[], &motion, &mut frozen);
        for k in 0..300 {
            rig.control
                .tick(t0 + k as f64 * 1e-3, 0.0, Some(&frozen), &mut out);
        }
        let r = rig.control.reset(0.0, &req, None, &mut out);
        let why = r.reason.unwrap();
        assert!(!r.accepted && why.contains("frozen"), "{why}");
    }

    #[test]
    fn a_reset_past_its_deadline_is_refused_and_the_stop_stays_latched() {
        let mut rig = Rig::new();
        rig.tared();
        rig.play(VirtualTouch::Slap(haptic_proto::touch::Slap {
            point_m: [0.0, 0.0, 0.107],
            direction: None,
            peak_n: 10.0,
            duration_s: 0.012,
        }));
        rig.run(200);
        assert!(rig.control.latched().is_some());
        let req = ResetRequest {
            schema: SCHEMA_VERSION,
            by: "t".into(),
            reason: "r".into(),
            deadline: None,
        };
        let mut out = Vec::new();
        // The tick's wall clock is past the request's expiry: refused.
        let r = rig.control.reset(100.5, &req, Some(100.0), &mut out);
        assert!(!r.accepted);
        assert!(r.reason.unwrap().contains("expired"), "refused as expired");
        assert!(rig.control.latched().is_some() && out.is_empty());
        // In time, it clears.
        let r = rig.control.reset(99.5, &req, Some(100.0), &mut out);
        assert!(r.accepted, "{r:?}");
        assert!(rig.control.latched().is_none());
        // A configuration past its deadline changes nothing either.
        let mut sensing = rig.control.config().sensing();
        sensing.recognition.emergency_force_n = 30.0;
        let r = rig.control.configure(sensing, None, 100.5, Some(100.0));
        assert!(!r.accepted);
        assert_eq!(rig.control.config().recognition.emergency_force_n, 25.0);
    }

    #[test]
    fn following_stops_promptly_on_release() {
        let mut rig = Rig::new();
        rig.tared();
        rig.play(push(0.5));
        let events = rig.run(2000);
        // The arm follows, then the touch ends; within 0.3 s of the end
        // (deceleration at 1 m/s^2 from at most 0.1 m/s) it is still.
        let ended = events
            .iter()
            .rposition(|e| matches!(e, Event::Contact(c) if c.contact.phase == ContactPhase::End))
            .expect("the touch ended");
        let followed = events[..ended]
            .iter()
            .any(|e| matches!(e, Event::State(s) if s.motion == MotionState::Following));
        assert!(followed);
        let idle_after = events[ended..]
            .iter()
            .filter_map(|e| match e {
                Event::State(s) => Some(s),
                _ => None,
            })
            .take(15)
            .any(|s| s.motion == MotionState::Idle);
        assert!(
            idle_after,
            "not stopped within 15 state periods of the release"
        );
        assert_eq!(rig.control.arm().state().motion, MotionState::Idle);
        assert_eq!(rig.control.arm().state().velocity, Vec3::zeros());
    }
}
