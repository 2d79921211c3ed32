//! Every robot's state machine, as the gateway sees it: presence, the last
//! state, where it is in the workspace, its goal, and what to do about each
//! message. Pure: the runtime passes each decoded message and the time in
//! ([`RobotBook::handle`]) and carries the actions out.
//!
//! A robot exists for the gateway once its node's liveliness has been seen
//! (or, when its token does not reach this gateway, a second of its states:
//! [`crate::witness`] gives the presence): messages about any other id
//! create nothing (they are counted and dropped), so a forged or stray
//! sample cannot make a phantom robot.

use crate::runtime::inbound::Inbound;
use crate::workspace::{Conditions, Denied, Place, Workspace, arbitrate_gesture, arbitrate_remote};
use haptic_proto::api::{ConfigSync, PendingGoal, RobotView};
use haptic_proto::config::SensingConfig;
use haptic_proto::events::{
    CommandRecord, EmergencyRecord, EventDetail, GoalPhase, GoalRecord, NodeStamp, PlaceChanged,
    Presence, RefusalRecord, ResetRecord,
};
use haptic_proto::keys::Leaf;
use haptic_proto::msg::{
    self, CommandEvent, ContactEvent, Deadline, EmergencyEvent, EmergencyState, Goal, GoalState,
    GoalStatus, Header, Reply, RobotState,
};
use haptic_proto::schema::FieldProblem;
use haptic_proto::{Command, CommandClass, SCHEMA_VERSION};
use std::collections::BTreeMap;

/// Something that happened, for the history and the event stream.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// The robot it is about; empty for the whole workspace.
    pub robot: String,
    /// When the gateway saw it, Unix seconds.
    pub t_s: f64,
    pub event: EventDetail,
    /// For an event a node published: `robot/boot/key/seq`, the same
    /// whichever gateway heard it (a shared history keeps it once). None
    /// for what the gateway itself saw or did, or a node that does not say
    /// its boot.
    pub origin: Option<String>,
}

/// What the runtime must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    SendGoal {
        robot: String,
        goal: Goal,
    },
    Record(Record),
    /// Send the robot the current shared configuration, and tell the book
    /// its answer ([`RobotBook::config_answer`]).
    PushConfig {
        robot: String,
    },
}

/// A goal not started within this long of being sent is refused by the
/// node, s.
pub const GOAL_TIMEOUT_S: f64 = 2.0;

/// A push not answered, or refused, is sent again this long after its
/// answer (longer than a robot is waited for, so pushes never overlap), s.
const CONFIG_RETRY_S: f64 = 5.0;

/// All robots.
#[derive(Debug, Clone)]
pub struct RobotBook {
    gateway_id: String,
    /// The epoch this gateway commands with (see [`msg::Fence`]): the one
    /// it holds, or last held.
    epoch: u64,
    /// Whether it is the cell's active gateway: a standby keeps its view
    /// of every robot current and sends nothing (no goal, no push).
    active: bool,
    /// Starts every goal id: the gateway id and its epoch, so that ids
    /// never repeat across restarts and tenures.
    goal_prefix: String,
    workspace: Workspace,
    robots: BTreeMap<String, RobotView>,
    goal_seq: u64,
    /// Cruise speed of the goals sent, m/s.
    goal_speed_mps: f64,
    /// Messages about robots whose liveliness was never seen.
    strays: u64,
    /// The shared configuration's current version.
    config_version: u64,
    /// When each robot was last sent it.
    config_pushed_s: BTreeMap<String, f64>,
    /// When each robot's last state came (this gateway's clock).
    heard_s: BTreeMap<String, f64>,
    /// The robots whose last motion was a person's push (following, and
    /// standing where it left them since): a place may be taught there.
    guided: std::collections::BTreeSet<String>,
}

fn record(robot: &str, t_s: f64, event: EventDetail) -> Action {
    Action::Record(Record {
        robot: robot.to_owned(),
        t_s,
        event,
        origin: None,
    })
}

/// The record of what a node published on `leaf`, under its origin.
fn published(h: &Header, leaf: Leaf, t_s: f64, event: EventDetail) -> Action {
    Action::Record(Record {
        robot: h.robot.clone(),
        t_s,
        event,
        origin: (h.boot != 0)
            .then(|| format!("{}/{}/{}/{}", h.robot, h.boot, leaf.as_str(), h.seq)),
    })
}

fn stamp(h: &Header) -> NodeStamp {
    NodeStamp {
        seq: h.seq,
        stamp_s: h.stamp_s,
    }
}

impl RobotBook {
    /// `epoch` is the gateway's, as the cell's active gateway (it grows
    /// with every tenure and tells a restarted gateway from its earlier
    /// runs): goal ids are `<gateway>-<epoch>-<n>`.
    pub fn new(
        gateway_id: &str,
        epoch: u64,
        workspace: Workspace,
        goal_speed_mps: f64,
    ) -> RobotBook {
        RobotBook {
            gateway_id: gateway_id.to_owned(),
            epoch,
            active: true,
            goal_prefix: format!("{gateway_id}-{epoch:x}"),
            workspace,
            robots: BTreeMap::new(),
            goal_seq: 0,
            goal_speed_mps,
            strays: 0,
            config_version: 1,
            config_pushed_s: BTreeMap::new(),
            heard_s: BTreeMap::new(),
            guided: Default::default(),
        }
    }

    /// How many robots this gateway reaches at `now`: online, and a state
    /// from each within `within_s` (a link that is cut keeps a robot's
    /// liveliness until the transport's lease ends; its states stop at
    /// once).
    pub fn reached(&self, now: f64, within_s: f64) -> u64 {
        self.robots
            .values()
            .filter(|v| v.online)
            .filter(|v| self.heard_s.get(&v.id).is_some_and(|t| now - t <= within_s))
            .count() as u64
    }

    /// The shared configuration changed to `version` (or, at start, is at
    /// it), and is being pushed to every online robot: goals wait for
    /// their answers.
    pub fn set_config_version(&mut self, version: u64) {
        self.config_version = version;
        for v in self.robots.values_mut() {
            v.config.current = version;
            v.config.pending = v.online;
            v.config.refused = None;
        }
    }

    /// The online robots, for a push to all.
    pub fn online(&self) -> Vec<String> {
        self.robots
            .values()
            .filter(|v| v.online)
            .map(|v| v.id.clone())
            .collect()
    }

    /// Where `node` (a live sensing configuration to push) is outside the
    /// safety envelope an online robot published: each problem names the
    /// field (under `node.`), the robot, its value and the bound.
    pub fn envelope_breaches(&self, node: &SensingConfig) -> Vec<FieldProblem> {
        let mut out = Vec::new();
        for v in self.robots.values().filter(|v| v.online) {
            let Some(envelope) = v.state.as_ref().and_then(|s| s.envelope.as_ref()) else {
                continue;
            };
            let mut problems = Vec::new();
            envelope.breaches(&node.recognition, "node", &mut problems);
            out.extend(problems.into_iter().map(|p| FieldProblem {
                field: p.field,
                message: format!("robot `{}`: {}", v.id, p.message),
            }));
        }
        out
    }

    /// Each online robot's reach (as its last state said), by id.
    pub fn reaches(&self) -> Vec<(String, msg::Reach)> {
        self.robots
            .values()
            .filter(|v| v.online)
            .filter_map(|v| Some((v.id.clone(), v.state.as_ref()?.reach?)))
            .collect()
    }

    /// The pose of robot `id` to teach a place with, at `now`: it must be
    /// online, its state fresh, no emergency latched, and following a
    /// person's push or standing where one left it. Why not, otherwise.
    pub fn teach_pose(&self, id: &str, now: f64) -> Result<msg::Pose, String> {
        let v = self
            .robots
            .get(id)
            .ok_or_else(|| format!("no robot `{id}`"))?;
        if !v.online {
            return Err(format!("robot `{id}` is offline"));
        }
        let Some(s) = v.state.as_ref() else {
            return Err(format!("robot `{id}` has not said where it is yet"));
        };
        let age = self.heard_s.get(id).map_or(f64::INFINITY, |t| now - t);
        if age > 1.0 {
            return Err(format!(
                "robot `{id}`'s last state is {age:.1} s old: its pose is not known now"
            ));
        }
        if s.emergency.is_some() {
            return Err(format!(
                "robot `{id}` is stopped (emergency latched): reset it, guide it to the place, then save"
            ));
        }
        match s.motion {
            msg::MotionState::Following => Ok(s.pose),
            msg::MotionState::Idle if self.guided.contains(id) => Ok(s.pose),
            msg::MotionState::Stopping => Err(format!(
                "robot `{id}` is still stopping: save once it stands still"
            )),
            msg::MotionState::ToGoal => Err(format!(
                "robot `{id}` is moving to a goal, not following: guide it to the place first"
            )),
            _ => Err(format!(
                "robot `{id}` is not following: push it to the place (it follows), then save"
            )),
        }
    }

    /// A robot's answer to a push of `version`: `None` when it did not
    /// answer (sent again 5 s later).
    pub fn config_answer(&mut self, robot: &str, version: u64, reply: Option<&Reply>, t: f64) {
        let current = self.config_version;
        let Some(v) = self.robots.get_mut(robot) else {
            return;
        };
        if version != current || !v.online {
            return;
        }
        // The next try (if it is still needed) counts from this answer.
        self.config_pushed_s.insert(robot.to_owned(), t);
        match reply {
            Some(r) if r.accepted => {
                v.config.pending = false;
                v.config.refused = None;
                v.config.version = Some(version);
            }
            // Refused (outside its envelope, or busy: "try again"): it runs
            // its own file's configuration, within its envelope, and takes
            // goals; it is asked again later.
            Some(r) => {
                v.config.pending = false;
                v.config.refused = Some(r.reason.clone().unwrap_or_default());
            }
            None => {}
        }
    }

    fn push_config(&mut self, robot: &str, t: f64) -> Action {
        self.config_pushed_s.insert(robot.to_owned(), t);
        if let Some(v) = self.robots.get_mut(robot) {
            v.config.pending = v.config.refused.is_none();
        }
        Action::PushConfig {
            robot: robot.to_owned(),
        }
    }

    /// The cell's lease says this gateway is active with `epoch`, or (with
    /// `None`) a standby.
    pub fn set_role(&mut self, epoch: Option<u64>) {
        self.active = epoch.is_some();
        if let Some(e) = epoch
            && e != self.epoch
        {
            self.epoch = e;
            self.goal_prefix = format!("{}-{e:x}", self.gateway_id);
            self.goal_seq = 0;
        }
    }

    pub fn is_active(&self) -> bool {
        self.active
    }

    /// This gateway's id and epoch, on every command it sends.
    pub fn fence(&self) -> msg::Fence {
        msg::Fence {
            source: self.gateway_id.clone(),
            epoch: self.epoch,
        }
    }

    pub fn workspace(&self) -> &Workspace {
        &self.workspace
    }

    /// A new workspace (from a configuration change); places are re-derived
    /// at each robot's next state.
    pub fn set_workspace(&mut self, workspace: Workspace) {
        self.workspace = workspace;
    }

    pub fn robots(&self) -> impl Iterator<Item = &RobotView> {
        self.robots.values()
    }

    pub fn robot(&self, id: &str) -> Option<&RobotView> {
        self.robots.get(id)
    }

    /// How many messages named a robot the gateway has never seen online.
    pub fn strays(&self) -> u64 {
        self.strays
    }

    /// One decoded message from the network: what to do about it.
    pub fn handle(&mut self, msg: Inbound, now: f64) -> Vec<Action> {
        match msg {
            Inbound::Presence { robot, online } => self.presence(&robot, online, now),
            Inbound::State(s) => self.state(*s, now),
            Inbound::Contact(c) => {
                self.contact(c);
                Vec::new()
            }
            // Wrenches only feed the live view.
            Inbound::Wrench(_) => Vec::new(),
            Inbound::Command(c) => self.command(&c, now),
            Inbound::Emergency(e) => self.emergency(&e, now),
            Inbound::GoalStatus(g) => self.goal_status(&g, now),
        }
    }

    /// The robot a message is about, if its liveliness was ever seen.
    fn known(&mut self, id: &str) -> Option<&mut RobotView> {
        match self.robots.get_mut(id) {
            Some(v) => Some(v),
            None => {
                self.strays += 1;
                None
            }
        }
    }

    fn contact(&mut self, c: ContactEvent) {
        let id = c.header.robot.clone();
        if let Some(v) = self.known(&id) {
            v.last_contact = Some(c);
        }
    }

    fn conditions(v: &RobotView) -> Conditions {
        let s = v.state.as_ref();
        Conditions {
            emergency: s.is_some_and(|s| s.emergency.is_some()),
            touched: s.is_some_and(|s| s.touched),
            online: v.online,
            config_pending: v.config.pending,
        }
    }

    fn names(&self, p: Place) -> (String, String) {
        let t = &self.workspace.territories()[p.territory];
        (t.name.clone(), t.levels[p.level].name.clone())
    }

    /// A robot's liveliness appeared or vanished: the only source of
    /// presence, and the only way a robot comes to exist here. Going
    /// offline cancels its goal.
    fn presence(&mut self, id: &str, online: bool, t: f64) -> Vec<Action> {
        let current = self.config_version;
        let v = self
            .robots
            .entry(id.to_owned())
            .or_insert_with(|| RobotView {
                id: id.to_owned(),
                online: false,
                presence_since_s: t,
                state: None,
                territory: None,
                level: None,
                goal: None,
                last_command: None,
                last_command_s: None,
                last_contact: None,
                config: ConfigSync {
                    version: None,
                    current,
                    pending: false,
                    refused: None,
                },
            });
        if v.online == online {
            return Vec::new();
        }
        v.online = online;
        v.presence_since_s = t;
        // A node coming online may run anything (its file's configuration
        // after a restart): it is sent the current one before any goal.
        v.config = ConfigSync {
            version: None,
            current,
            pending: online,
            refused: None,
        };
        // What the gateway itself saw goes into the (shared) history from
        // the active gateway only: once, not once per gateway.
        let mut out = Vec::new();
        if self.active {
            out.push(record(id, t, EventDetail::Presence(Presence { online })));
        }
        if online && self.active {
            out.push(self.push_config(id, t));
        } else {
            if let Some(g) = v.goal.take() {
                out.push(record(
                    id,
                    t,
                    EventDetail::Goal(GoalRecord {
                        goal_id: g.goal_id,
                        state: GoalPhase::Cancelled,
                        territory: None,
                        level: None,
                        by: None,
                        reason: Some("the robot went offline".into()),
                        seq: None,
                        stamp_s: None,
                    }),
                ));
            }
        }
        out
    }

    /// A state update: where the robot is now. Says so when its territory
    /// or level changed.
    fn state(&mut self, state: RobotState, t: f64) -> Vec<Action> {
        let id = state.header.robot.clone();
        if self.robots.contains_key(&id) {
            self.heard_s.insert(id.clone(), t);
            match state.motion {
                msg::MotionState::Following => {
                    self.guided.insert(id.clone());
                }
                msg::MotionState::ToGoal | msg::MotionState::Halted => {
                    self.guided.remove(&id);
                }
                msg::MotionState::Idle | msg::MotionState::Stopping => {}
            }
        }
        let place = self.workspace.locate(state.pose.position_m);
        let (territory, level) = self.names(place);
        let current = self.config_version;
        let Some(v) = self.known(&id) else {
            return Vec::new();
        };
        let moved = v.territory.as_deref() != Some(territory.as_str())
            || v.level.as_deref() != Some(level.as_str());
        v.config.version = state.config_version;
        // On the current version: nothing pending, whatever became of the
        // answers. Otherwise send it again, some time after the last try.
        let stale = state.config_version != Some(current);
        if !stale {
            v.config.pending = false;
            v.config.refused = None;
        }
        // The sensor health comes in a state a second (and on a change):
        // the states between keep the last one.
        let mut state = state;
        if state.health.is_none()
            && let Some(last) = v.state.take()
        {
            state.health = last.health;
            state.envelope = last.envelope;
            state.reach = last.reach;
        }
        v.state = Some(state);
        let mut out = Vec::new();
        if moved {
            v.territory = Some(territory.clone());
            v.level = Some(level.clone());
        }
        if moved && self.active {
            out.push(record(
                &id,
                t,
                EventDetail::Place(PlaceChanged { territory, level }),
            ));
        }
        if stale && self.active {
            let last = self.config_pushed_s.get(&id).copied();
            if last.is_none_or(|last| t - last >= CONFIG_RETRY_S) {
                out.push(self.push_config(&id, t));
            }
        }
        out
    }

    /// A recognized command: gestures become goals (or refusals).
    fn command(&mut self, cmd: &CommandEvent, t: f64) -> Vec<Action> {
        let id = cmd.header.robot.clone();
        let command = cmd.recognized.command;
        let Some(v) = self.known(&id) else {
            return Vec::new();
        };
        v.last_command = Some(command);
        v.last_command_s = Some(cmd.header.stamp_s);
        let mut out = vec![published(
            &cmd.header,
            Leaf::Command,
            t,
            EventDetail::Command(CommandRecord {
                command,
                cause: cmd.recognized.cause,
                gesture: cmd.recognized.gesture.clone(),
                node: stamp(&cmd.header),
            }),
        )];
        if command.class() != CommandClass::Gesture {
            return out;
        }
        let v = &self.robots[&id];
        let conditions = Self::conditions(v);
        let Some(pos) = v.state.as_ref().map(|s| s.pose.position_m) else {
            out.push(refusal(
                &id,
                Some(command),
                "the robot's position is not known yet".into(),
                t,
            ));
            return out;
        };
        // A gesture given while a goal is under way counts from its target.
        let at = v
            .goal
            .as_ref()
            .and_then(|g| self.place_named(&g.territory, &g.level))
            .unwrap_or_else(|| self.workspace.locate(pos));
        let gesture = cmd.recognized.gesture.as_deref();
        // Who asked, in the goal's record: `gesture move_left`, `gesture:ell`.
        let by = match gesture {
            Some(name) => format!("gesture:{name}"),
            None => format!("gesture {command}"),
        };
        if !self.active {
            // The active gateway answers it.
            return out;
        }
        match arbitrate_gesture(&self.workspace, command, gesture, at, conditions) {
            Ok(dest) => out.extend(self.send_goal(&id, dest.place, &by, self.goal_speed_mps, t)),
            Err(e) => out.push(refusal(&id, Some(command), e.to_string(), t)),
        }
        out
    }

    /// A goal request from a workstation.
    pub fn request(
        &mut self,
        id: &str,
        territory: &str,
        level: &str,
        by: &str,
        max_speed_mps: Option<f64>,
        t: f64,
    ) -> Result<Vec<Action>, Denied> {
        if !self.active {
            return Err(Denied::Standby);
        }
        let v = self.robots.get(id).ok_or(Denied::Offline)?;
        let to = self
            .place_named(territory, level)
            .ok_or_else(|| Denied::UnknownPlace(format!("{territory}/{level}")))?;
        arbitrate_remote(&self.workspace, to, Self::conditions(v))?;
        let speed = max_speed_mps.map_or(self.goal_speed_mps, |s| s.min(self.goal_speed_mps));
        Ok(self.send_goal(id, to, by, speed, t))
    }

    /// Indices of a territory and level given by name.
    pub fn place_named(&self, territory: &str, level: &str) -> Option<Place> {
        let ti = self.workspace.territory_index(territory)?;
        let li = self.workspace.territories()[ti]
            .levels
            .iter()
            .position(|l| l.name == level)?;
        Some(Place {
            territory: ti,
            level: li,
        })
    }

    fn send_goal(
        &mut self,
        id: &str,
        place: Place,
        by: &str,
        speed_mps: f64,
        t: f64,
    ) -> Vec<Action> {
        self.goal_seq += 1;
        let goal_id = format!("{}-{}", self.goal_prefix, self.goal_seq);
        let (territory, level) = self.names(place);
        let pose = self.workspace.territories()[place.territory].levels[place.level].pose;
        let goal = Goal {
            schema: SCHEMA_VERSION,
            goal_id: goal_id.clone(),
            fence: self.fence(),
            pose,
            max_speed_mps: Some(speed_mps),
            deadline: Some(Deadline {
                sent_s: t,
                timeout_s: GOAL_TIMEOUT_S,
            }),
        };
        let Some(v) = self.robots.get_mut(id) else {
            return Vec::new();
        };
        v.goal = Some(PendingGoal {
            goal_id: goal_id.clone(),
            territory: territory.clone(),
            level: level.clone(),
            requested_by: by.to_owned(),
            since_s: t,
        });
        vec![
            Action::SendGoal {
                robot: id.to_owned(),
                goal,
            },
            record(
                id,
                t,
                EventDetail::Goal(GoalRecord {
                    goal_id,
                    state: GoalPhase::Sent,
                    territory: Some(territory),
                    level: Some(level),
                    by: Some(by.to_owned()),
                    reason: None,
                    seq: None,
                    stamp_s: None,
                }),
            ),
        ]
    }

    /// What the node did with a goal.
    fn goal_status(&mut self, st: &GoalStatus, t: f64) -> Vec<Action> {
        let id = st.header.robot.clone();
        let Some(v) = self.known(&id) else {
            return Vec::new();
        };
        let ours = v.goal.as_ref().is_some_and(|g| g.goal_id == st.goal_id);
        if ours && st.state != GoalState::Active {
            v.goal = None;
        }
        vec![published(
            &st.header,
            Leaf::GoalStatus,
            t,
            EventDetail::Goal(GoalRecord {
                goal_id: st.goal_id.clone(),
                state: st.state.into(),
                territory: None,
                level: None,
                by: None,
                reason: st.reason.clone(),
                seq: Some(st.header.seq),
                stamp_s: Some(st.header.stamp_s),
            }),
        )]
    }

    /// An emergency raised or cleared on a robot.
    fn emergency(&mut self, e: &EmergencyEvent, t: f64) -> Vec<Action> {
        let id = e.header.robot.clone();
        let Some(v) = self.known(&id) else {
            return Vec::new();
        };
        let event = match e.state {
            EmergencyState::Raised => {
                v.goal = None;
                EventDetail::Emergency(EmergencyRecord {
                    cause: e.cause,
                    detail: e.detail.clone(),
                    node: stamp(&e.header),
                })
            }
            EmergencyState::Cleared => EventDetail::Reset(ResetRecord {
                cause: e.cause,
                detail: e.detail.clone(),
                by: e.reset_by.clone(),
                reason: e.reset_reason.clone(),
                node: stamp(&e.header),
            }),
        };
        vec![published(&e.header, Leaf::Emergency, t, event)]
    }
}

fn refusal(robot: &str, command: Option<Command>, reason: String, t: f64) -> Action {
    record(
        robot,
        t,
        EventDetail::Refusal(RefusalRecord { command, reason }),
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::workspace::{Level, Territory};
    use haptic_proto::events::EventKind;
    use haptic_proto::msg::{LoopStats, MotionState, Pose, Recognized};

    fn book() -> RobotBook {
        let territory = |name: &str, x: f64| Territory {
            name: name.into(),
            levels: ["far", "home", "near"]
                .iter()
                .zip([0.6, 0.4, 0.25])
                .map(|(n, y)| Level {
                    name: (*n).into(),
                    pose: Pose {
                        position_m: [x, y, 0.3],
                        rpy_rad: [0.0; 3],
                    },
                })
                .collect(),
            entry_level: 1,
        };
        let ws = Workspace::new(vec![
            territory("territory-1", 0.3),
            territory("territory-2", -0.3),
        ])
        .unwrap();
        RobotBook::new("gw", 1, ws, 0.2)
    }

    /// The same book, with another epoch.
    fn book_of(epoch: u64) -> RobotBook {
        let b = book();
        RobotBook::new("gw", epoch, b.workspace().clone(), 0.2)
    }

    fn state(robot: &str, x: f64, y: f64, touched: bool, emergency: bool) -> Inbound {
        let pose = Pose {
            position_m: [x, y, 0.3],
            rpy_rad: [0.0; 3],
        };
        Inbound::State(Box::new(robot_state(robot, pose, touched, emergency)))
    }

    /// A tared robot's state at rest at `pose` (touched, or with a latched
    /// emergency, if asked), on configuration version 1.
    pub(crate) fn robot_state(
        robot: &str,
        pose: Pose,
        touched: bool,
        emergency: bool,
    ) -> RobotState {
        RobotState {
            header: Header::new(robot, 1, 0.0),
            pose,
            velocity_mps: [0.0; 3],
            acceleration_mps2: [0.0; 3],
            motion: MotionState::Idle,
            goal: None,
            emergency: emergency.then(|| haptic_proto::msg::LatchedEmergency {
                cause: haptic_proto::EmergencyCause::ForceRate,
                detail: "slap".into(),
                since_s: 0.0,
            }),
            touched,
            tared: true,
            tare_note: None,
            last_command: None,
            last_command_s: None,
            source: "sim".into(),
            config_version: Some(1),
            commanded_by: None,
            loop_stats: LoopStats::default(),
            health: None,
            envelope: None,
            reach: None,
        }
    }

    fn command(robot: &str, c: Command) -> Inbound {
        Inbound::Command(CommandEvent {
            header: Header::new(robot, 1, 0.0),
            recognized: Recognized {
                command: c,
                cause: None,
                force_norm_n: 1.0,
                force_rate_n_per_s: 0.0,
                direction: None,
                speed_mps: None,
                start_m: None,
                stroke_length_m: None,
                gesture: None,
                area_margin_m: None,
                area_margin_sigma_m: None,
            },
        })
    }

    fn online(robot: &str) -> Inbound {
        Inbound::Presence {
            robot: robot.into(),
            online: true,
        }
    }

    /// Online, and running the current configuration.
    fn join(b: &mut RobotBook, robot: &str, t: f64) {
        b.handle(online(robot), t);
        b.config_answer(robot, 1, Some(&Reply::accepted()), t);
    }

    fn goals(actions: &[Action]) -> Vec<&Goal> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::SendGoal { goal, .. } => Some(goal),
                _ => None,
            })
            .collect()
    }

    fn kinds(actions: &[Action]) -> Vec<EventKind> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Record(r) => Some(r.event.kind()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_robot_is_reached_while_it_is_online_and_its_states_come() {
        let mut b = book();
        join(&mut b, "a", 0.0);
        join(&mut b, "b", 0.0);
        assert_eq!(b.reached(0.0, 1.0), 0, "no state yet");
        b.handle(state("a", 0.3, 0.4, false, false), 0.1);
        b.handle(state("b", 0.3, 0.4, false, false), 0.1);
        assert_eq!(b.reached(0.5, 1.0), 2);
        // a's states stop (its link cut: its liveliness stays a while).
        b.handle(state("b", 0.3, 0.4, false, false), 1.0);
        assert_eq!(b.reached(1.5, 1.0), 1);
        b.handle(
            Inbound::Presence {
                robot: "b".into(),
                online: false,
            },
            1.6,
        );
        assert_eq!(b.reached(1.7, 1.0), 0, "offline");
    }

    #[test]
    fn a_standby_records_no_presence_nor_place_only_what_nodes_said() {
        let mut b = book();
        b.set_role(None);
        let actions = b.handle(online("a"), 0.0);
        assert!(kinds(&actions).is_empty(), "{actions:?}");
        let actions = b.handle(state("a", 0.3, 0.4, false, false), 0.1);
        assert!(kinds(&actions).is_empty(), "{actions:?}");
        let actions = b.handle(command("a", Command::MoveLeft), 0.2);
        assert_eq!(kinds(&actions), [EventKind::Command], "{actions:?}");
        assert!(goals(&actions).is_empty(), "a standby sends no goal");
    }

    #[test]
    fn a_stroke_sends_the_robot_to_the_other_territory() {
        let mut b = book();
        join(&mut b, "a", 0.0);
        b.handle(state("a", 0.3, 0.4, false, false), 0.1);
        assert_eq!(
            b.robot("a").unwrap().territory.as_deref(),
            Some("territory-1")
        );
        let actions = b.handle(command("a", Command::MoveLeft), 0.2);
        let g = goals(&actions);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].pose.position_m, [-0.3, 0.4, 0.3]);
        assert_eq!(g[0].fence.source, "gw");
        assert_eq!(kinds(&actions), [EventKind::Command, EventKind::Goal]);
        // Moving right again from there is allowed, further left is not.
        let pending = b.robot("a").unwrap().goal.clone().unwrap();
        assert_eq!(pending.territory, "territory-2");
        let more = b.handle(command("a", Command::MoveLeft), 0.3);
        assert!(goals(&more).is_empty());
        assert_eq!(kinds(&more), [EventKind::Command, EventKind::Refusal]);
    }

    #[test]
    fn emergencies_and_touches_refuse_what_they_should_and_offline_cancels() {
        let mut b = book();
        join(&mut b, "a", 0.0);
        b.handle(state("a", 0.3, 0.4, false, true), 0.1);
        let actions = b.handle(command("a", Command::GoForward), 0.2);
        assert!(goals(&actions).is_empty());
        b.handle(state("a", 0.3, 0.4, true, false), 0.3);
        assert!(matches!(
            b.request("a", "territory-2", "home", "alice", None, 0.4),
            Err(Denied::Touched)
        ));
        b.handle(state("a", 0.3, 0.4, false, false), 0.5);
        let sent = b
            .request("a", "territory-2", "near", "alice", None, 0.6)
            .unwrap();
        assert_eq!(goals(&sent)[0].pose.position_m, [-0.3, 0.25, 0.3]);
        let gone = b.handle(
            Inbound::Presence {
                robot: "a".into(),
                online: false,
            },
            0.7,
        );
        assert!(b.robot("a").unwrap().goal.is_none());
        assert_eq!(kinds(&gone), [EventKind::Presence, EventKind::Goal]);
        assert!(matches!(
            b.request("a", "territory-1", "home", "alice", None, 0.8),
            Err(Denied::Offline)
        ));
    }

    #[test]
    fn after_following_the_place_is_rederived_from_the_pose() {
        let mut b = book();
        join(&mut b, "a", 0.0);
        b.handle(state("a", -0.25, 0.27, false, false), 0.1);
        let v = b.robot("a").unwrap();
        assert_eq!(
            (v.territory.as_deref(), v.level.as_deref()),
            (Some("territory-2"), Some("near"))
        );
        let actions = b.handle(command("a", Command::GoForward), 0.2);
        assert!(goals(&actions).is_empty(), "already nearest");
    }

    #[test]
    fn a_place_is_taught_only_from_a_robot_a_person_guided_there() {
        let mut b = book();
        join(&mut b, "a", 0.0);
        let moving = |motion: MotionState, emergency: bool| {
            let mut s = robot_state(
                "a",
                Pose {
                    position_m: [0.1, 0.5, 0.3],
                    rpy_rad: [0.0; 3],
                },
                false,
                emergency,
            );
            s.motion = motion;
            Inbound::State(Box::new(s))
        };
        let why = |b: &RobotBook, now: f64| b.teach_pose("a", now).unwrap_err();
        // Standing where it started: nobody guided it.
        b.handle(moving(MotionState::Idle, false), 0.1);
        assert!(
            why(&b, 0.1).contains("not following: push it"),
            "{}",
            why(&b, 0.1)
        );
        // Following: its pose now; still once it stands where it was left.
        b.handle(moving(MotionState::Following, false), 0.2);
        assert_eq!(b.teach_pose("a", 0.2).unwrap().position_m, [0.1, 0.5, 0.3]);
        b.handle(moving(MotionState::Stopping, false), 0.3);
        assert!(why(&b, 0.3).contains("still stopping"));
        b.handle(moving(MotionState::Idle, false), 0.4);
        assert!(b.teach_pose("a", 0.4).is_ok());
        // An old state says nothing of where it is now.
        assert!(why(&b, 2.0).contains("s old"), "{}", why(&b, 2.0));
        // A goal moved it since: not where a person left it.
        b.handle(moving(MotionState::ToGoal, false), 0.5);
        assert!(why(&b, 0.5).contains("moving to a goal"));
        b.handle(moving(MotionState::Idle, false), 0.6);
        assert!(why(&b, 0.6).contains("not following"));
        // Stopped by an emergency, or offline: said so.
        b.handle(moving(MotionState::Following, false), 0.7);
        b.handle(moving(MotionState::Halted, true), 0.8);
        assert!(
            why(&b, 0.8).contains("emergency latched"),
            "{}",
            why(&b, 0.8)
        );
        b.handle(
            Inbound::Presence {
                robot: "a".into(),
                online: false,
            },
            0.9,
        );
        assert!(why(&b, 0.9).contains("offline"));
    }

    #[test]
    fn a_slower_goal_is_asked_for_and_the_gateways_speed_caps_it() {
        let mut b = book();
        join(&mut b, "a", 0.0);
        b.handle(state("a", 0.3, 0.4, false, false), 0.1);
        let sent = b
            .request("a", "territory-2", "home", "alice", Some(0.05), 0.2)
            .unwrap();
        assert_eq!(goals(&sent)[0].max_speed_mps, Some(0.05));
        b.handle(state("a", 0.3, 0.4, false, false), 0.3);
        let sent = b
            .request("a", "territory-2", "near", "alice", Some(5.0), 0.4)
            .unwrap();
        assert_eq!(goals(&sent)[0].max_speed_mps, Some(0.2), "capped");
    }

    #[test]
    fn messages_about_a_robot_never_seen_online_create_nothing() {
        let mut b = book();
        assert!(
            b.handle(state("ghost-1", 0.3, 0.4, false, false), 0.0)
                .is_empty()
        );
        assert!(
            b.handle(command("ghost-1", Command::MoveLeft), 0.1)
                .is_empty()
        );
        assert!(b.robot("ghost-1").is_none());
        assert_eq!(b.robots().count(), 0);
        assert_eq!(b.strays(), 2);
    }

    #[test]
    fn a_robot_coming_online_is_sent_the_configuration_before_any_goal() {
        let mut b = book();
        b.set_config_version(3);
        let actions = b.handle(online("a"), 0.0);
        assert!(actions.contains(&Action::PushConfig { robot: "a".into() }));
        b.handle(state_on("a", None), 0.1);
        assert!(b.robot("a").unwrap().config.pending);
        assert!(matches!(
            b.request("a", "territory-2", "home", "alice", None, 0.2),
            Err(Denied::ConfigPending)
        ));
        let gesture = b.handle(command("a", Command::MoveLeft), 0.2);
        assert!(goals(&gesture).is_empty());
        assert_eq!(kinds(&gesture), [EventKind::Command, EventKind::Refusal]);
        // No answer: sent again, not before the retry time after it.
        b.config_answer("a", 3, None, 0.5);
        assert!(b.handle(state_on("a", None), 5.0).is_empty());
        let again = b.handle(state_on("a", None), 5.6);
        assert_eq!(again, [Action::PushConfig { robot: "a".into() }]);
        // An answer about an older version changes nothing.
        b.config_answer("a", 2, Some(&Reply::accepted()), 5.7);
        assert!(b.robot("a").unwrap().config.pending);
        b.config_answer("a", 3, Some(&Reply::accepted()), 5.8);
        let v = b.robot("a").unwrap();
        assert!(!v.config.pending);
        assert_eq!((v.config.version, v.config.current), (Some(3), 3));
        assert!(
            b.request("a", "territory-2", "home", "alice", None, 5.9)
                .is_ok()
        );
        // A new version: pending again until answered; a refusal is shown
        // and does not hold the robot (it runs its own file's).
        b.set_config_version(4);
        assert!(b.robot("a").unwrap().config.pending);
        b.config_answer("a", 4, Some(&Reply::refused("outside the envelope")), 3.0);
        let v = b.robot("a").unwrap();
        assert!(!v.config.pending);
        assert_eq!(v.config.refused.as_deref(), Some("outside the envelope"));
        assert!(
            b.handle(state_on("a", Some(3)), 5.0).is_empty(),
            "no push loop"
        );
    }

    fn state_on(robot: &str, version: Option<u64>) -> Inbound {
        let Inbound::State(mut s) = state(robot, 0.3, 0.4, false, false) else {
            unreachable!()
        };
        s.config_version = version;
        Inbound::State(s)
    }

    #[test]
    fn goal_ids_never_repeat_across_gateway_restarts() {
        let first = |epoch: u64| {
            let mut b = book_of(epoch);
            join(&mut b, "a", 0.0);
            b.handle(state("a", 0.3, 0.4, false, false), 0.1);
            let sent = b
                .request("a", "territory-2", "home", "alice", None, 0.2)
                .unwrap();
            goals(&sent)[0].goal_id.clone()
        };
        // Each process has its own epoch (at least its start time): the
        // first goal of a restarted gateway is not the first goal of the
        // old one, and carries its epoch.
        assert_ne!(first(1), first(2));
        assert!(first(0x1a).starts_with("gw-1a-"), "{}", first(0x1a));
        let mut b = book_of(0x1a);
        join(&mut b, "a", 0.0);
        b.handle(state("a", 0.3, 0.4, false, false), 0.1);
        let sent = b
            .request("a", "territory-2", "home", "alice", None, 0.2)
            .unwrap();
        assert_eq!(
            goals(&sent)[0].fence,
            msg::Fence {
                source: "gw".into(),
                epoch: 0x1a
            }
        );
    }
}
