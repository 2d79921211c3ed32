//! Every robot's state machine, as the gateway sees it: presence, the last
//! state, where it is in the workspace, its goal, and what to do about each
//! event. Pure: the runtime passes the time in and carries the actions out.

use crate::workspace::{Conditions, Denied, Place, Workspace, arbitrate_gesture, arbitrate_remote};
use haptic_proto::msg::{
    CommandEvent, ContactEvent, EmergencyEvent, EmergencyState, Goal, GoalState, GoalStatus,
    RobotState,
};
use haptic_proto::{Command, CommandClass, SCHEMA_VERSION};
use serde::Serialize;
use std::collections::BTreeMap;

/// A goal the gateway sent and has not seen end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PendingGoal {
    pub goal_id: String,
    pub territory: String,
    pub level: String,
    /// Who asked: a gesture on the robot, or a workstation user.
    pub requested_by: String,
    pub since_s: f64,
}

/// One robot, as the gateway knows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotView {
    pub id: String,
    pub online: bool,
    /// When presence last changed.
    pub presence_since_s: f64,
    pub state: Option<RobotState>,
    /// The territory and level it is at (or nearest to).
    pub territory: Option<String>,
    pub level: Option<String>,
    pub goal: Option<PendingGoal>,
    pub last_command: Option<Command>,
    pub last_command_s: Option<f64>,
    /// The last contact event (start, decimated update or end).
    pub last_contact: Option<ContactEvent>,
}

/// What kind of history event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    Presence,
    /// The robot's territory or level changed.
    Place,
    Command,
    Emergency,
    Reset,
    Goal,
    Refusal,
    /// The shared configuration changed.
    Config,
}

impl EventKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Presence => "presence",
            EventKind::Place => "place",
            EventKind::Command => "command",
            EventKind::Emergency => "emergency",
            EventKind::Reset => "reset",
            EventKind::Goal => "goal",
            EventKind::Refusal => "refusal",
            EventKind::Config => "config",
        }
    }
}

/// Something that happened, for the history and the event stream.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HistoryEvent {
    pub robot: String,
    pub kind: EventKind,
    pub t_s: f64,
    pub detail: serde_json::Value,
}

/// What the runtime must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    SendGoal { robot: String, goal: Goal },
    Record(HistoryEvent),
}

/// All robots.
#[derive(Debug, Clone)]
pub struct RobotBook {
    gateway_id: String,
    workspace: Workspace,
    robots: BTreeMap<String, RobotView>,
    goal_seq: u64,
    /// Cruise speed of the goals sent, m/s.
    goal_speed_mps: f64,
}

fn record(robot: &str, kind: EventKind, t_s: f64, detail: serde_json::Value) -> Action {
    Action::Record(HistoryEvent {
        robot: robot.to_owned(),
        kind,
        t_s,
        detail,
    })
}

impl RobotBook {
    pub fn new(gateway_id: &str, workspace: Workspace, goal_speed_mps: f64) -> RobotBook {
        RobotBook {
            gateway_id: gateway_id.to_owned(),
            workspace,
            robots: BTreeMap::new(),
            goal_seq: 0,
            goal_speed_mps,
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

    fn entry(&mut self, id: &str, t: f64) -> &mut RobotView {
        self.robots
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
            })
    }

    /// A contact event: kept as the robot's last contact.
    pub fn contact(&mut self, c: ContactEvent, t: f64) {
        let id = c.header.robot.clone();
        let v = self.entry(&id, t);
        v.last_contact = Some(c);
    }

    fn conditions(v: &RobotView) -> Conditions {
        let s = v.state.as_ref();
        Conditions {
            emergency: s.is_some_and(|s| s.emergency.is_some()),
            touched: s.is_some_and(|s| s.touched),
            online: v.online,
        }
    }

    fn place_of(&self, v: &RobotView) -> Option<Place> {
        let pos = v.state.as_ref()?.pose.position_m;
        Some(self.workspace.locate(pos))
    }

    fn names(&self, p: Place) -> (String, String) {
        let t = &self.workspace.territories()[p.territory];
        (t.name.clone(), t.levels[p.level].name.clone())
    }

    /// A robot's liveliness appeared or vanished: the only source of
    /// presence (a state or command that arrives first does not make a
    /// robot online). Going offline cancels its goal.
    pub fn presence(&mut self, id: &str, online: bool, t: f64) -> Vec<Action> {
        let v = self.entry(id, t);
        if v.online == online {
            return Vec::new();
        }
        v.online = online;
        v.presence_since_s = t;
        let mut out = vec![record(
            id,
            EventKind::Presence,
            t,
            serde_json::json!({ "online": online }),
        )];
        if !online {
            if let Some(g) = v.goal.take() {
                out.push(record(
                    id,
                    EventKind::Goal,
                    t,
                    serde_json::json!({ "goal_id": g.goal_id, "state": "cancelled", "reason": "the robot went offline" }),
                ));
            }
        }
        out
    }

    /// A state update: where the robot is now. Says so when its territory
    /// or level changed.
    pub fn state(&mut self, state: RobotState, t: f64) -> Vec<Action> {
        let id = state.header.robot.clone();
        let place = self.workspace.locate(state.pose.position_m);
        let (territory, level) = self.names(place);
        let v = self.entry(&id, t);
        let moved = v.territory.as_deref() != Some(territory.as_str())
            || v.level.as_deref() != Some(level.as_str());
        v.state = Some(state);
        if !moved {
            return Vec::new();
        }
        let detail = serde_json::json!({ "territory": territory, "level": level });
        v.territory = Some(territory);
        v.level = Some(level);
        vec![record(&id, EventKind::Place, t, detail)]
    }

    /// A recognized command: gestures become goals (or refusals).
    pub fn command(&mut self, cmd: &CommandEvent, t: f64) -> Vec<Action> {
        let id = cmd.header.robot.clone();
        let v = self.entry(&id, t);
        v.last_command = Some(cmd.command);
        v.last_command_s = Some(cmd.header.stamp_s);
        let mut out = vec![record(
            &id,
            EventKind::Command,
            t,
            serde_json::json!({ "command": cmd.command, "seq": cmd.header.seq, "stamp_s": cmd.header.stamp_s }),
        )];
        if cmd.command.class() != CommandClass::Gesture {
            return out;
        }
        let v = &self.robots[&id];
        let conditions = Self::conditions(v);
        let Some(at) = self.place_of(v) else {
            out.push(record(&id, EventKind::Refusal, t, serde_json::json!({ "command": cmd.command, "reason": "the robot's position is not known yet" })));
            return out;
        };
        // A gesture given while a goal is under way counts from its target.
        let at = v
            .goal
            .as_ref()
            .and_then(|g| {
                let ti = self.workspace.territory_index(&g.territory)?;
                let li = self.workspace.territories()[ti]
                    .levels
                    .iter()
                    .position(|l| l.name == g.level)?;
                Some(Place {
                    territory: ti,
                    level: li,
                })
            })
            .unwrap_or(at);
        match arbitrate_gesture(&self.workspace, cmd.command, at, conditions) {
            Ok(dest) => {
                out.extend(self.send_goal(&id, dest.place, &format!("gesture {}", cmd.command), t))
            }
            Err(e) => out.push(refusal(&id, Some(cmd.command), &e, t)),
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
        t: f64,
    ) -> Result<Vec<Action>, Denied> {
        let v = self.robots.get(id).ok_or(Denied::Offline)?;
        let to = self
            .place_named(territory, level)
            .ok_or_else(|| Denied::UnknownPlace(format!("{territory}/{level}")))?;
        arbitrate_remote(&self.workspace, to, Self::conditions(v))?;
        Ok(self.send_goal(id, to, by, t))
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

    fn send_goal(&mut self, id: &str, place: Place, by: &str, t: f64) -> Vec<Action> {
        self.goal_seq += 1;
        let goal_id = format!("{}-{}", self.gateway_id, self.goal_seq);
        let (territory, level) = self.names(place);
        let pose = self.workspace.territories()[place.territory].levels[place.level].pose;
        let goal = Goal {
            schema: SCHEMA_VERSION,
            goal_id: goal_id.clone(),
            source: self.gateway_id.clone(),
            pose,
            max_speed_mps: Some(self.goal_speed_mps),
        };
        let v = self.entry(id, t);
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
                EventKind::Goal,
                t,
                serde_json::json!({ "goal_id": goal_id, "state": "sent", "territory": territory, "level": level, "by": by }),
            ),
        ]
    }

    /// What the node did with a goal.
    pub fn goal_status(&mut self, st: &GoalStatus, t: f64) -> Vec<Action> {
        let id = st.header.robot.clone();
        let v = self.entry(&id, t);
        let ours = v.goal.as_ref().is_some_and(|g| g.goal_id == st.goal_id);
        if ours && st.state != GoalState::Active {
            v.goal = None;
        }
        vec![record(
            &id,
            EventKind::Goal,
            t,
            serde_json::json!({ "goal_id": st.goal_id, "state": st.state, "reason": st.reason, "seq": st.header.seq, "stamp_s": st.header.stamp_s }),
        )]
    }

    /// An emergency raised or cleared on a robot.
    pub fn emergency(&mut self, e: &EmergencyEvent, t: f64) -> Vec<Action> {
        let id = e.header.robot.clone();
        let v = self.entry(&id, t);
        if e.state == EmergencyState::Raised {
            v.goal = None;
        }
        let kind = match e.state {
            EmergencyState::Raised => EventKind::Emergency,
            EmergencyState::Cleared => EventKind::Reset,
        };
        vec![record(
            &id,
            kind,
            t,
            serde_json::json!({ "state": e.state, "cause": e.cause, "detail": e.detail, "by": e.reset_by, "reason": e.reset_reason, "seq": e.header.seq, "stamp_s": e.header.stamp_s }),
        )]
    }
}

fn refusal(robot: &str, command: Option<Command>, e: &Denied, t: f64) -> Action {
    record(
        robot,
        EventKind::Refusal,
        t,
        serde_json::json!({ "command": command, "reason": e.to_string() }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::workspace::{Level, Territory};
    use haptic_proto::msg::{Header, LoopStats, MotionState, Pose};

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
        RobotBook::new("gw", ws, 0.2)
    }

    fn state(robot: &str, x: f64, y: f64, touched: bool, emergency: bool) -> RobotState {
        RobotState {
            header: Header::new(robot, 1, 0.0),
            pose: Pose {
                position_m: [x, y, 0.3],
                rpy_rad: [0.0; 3],
            },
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
            last_command: None,
            last_command_s: None,
            source: "sim".into(),
            loop_stats: LoopStats::default(),
        }
    }

    fn command(robot: &str, c: Command) -> CommandEvent {
        CommandEvent {
            header: Header::new(robot, 1, 0.0),
            command: c,
            cause: None,
            force_n: 1.0,
            force_rate_n_per_s: 0.0,
            direction: None,
            speed_mps: None,
            start_m: None,
            stroke_length_m: None,
        }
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

    #[test]
    fn a_stroke_sends_the_robot_to_the_other_territory() {
        let mut b = book();
        b.presence("a", true, 0.0);
        b.state(state("a", 0.3, 0.4, false, false), 0.1);
        assert_eq!(
            b.robot("a").unwrap().territory.as_deref(),
            Some("territory-1")
        );
        let actions = b.command(&command("a", Command::MoveLeft), 0.2);
        let g = goals(&actions);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].pose.position_m, [-0.3, 0.4, 0.3]);
        assert_eq!(g[0].source, "gw");
        // Moving right again from there is allowed, further left is not.
        let pending = b.robot("a").unwrap().goal.clone().unwrap();
        assert_eq!(pending.territory, "territory-2");
        let more = b.command(&command("a", Command::MoveLeft), 0.3);
        assert!(goals(&more).is_empty());
        assert!(
            more.iter()
                .any(|a| matches!(a, Action::Record(e) if e.kind == EventKind::Refusal))
        );
    }

    #[test]
    fn emergencies_and_touches_refuse_what_they_should_and_offline_cancels() {
        let mut b = book();
        b.presence("a", true, 0.0);
        b.state(state("a", 0.3, 0.4, false, true), 0.1);
        let actions = b.command(&command("a", Command::GoForward), 0.2);
        assert!(goals(&actions).is_empty());
        b.state(state("a", 0.3, 0.4, true, false), 0.3);
        assert!(matches!(
            b.request("a", "territory-2", "home", "alice", 0.4),
            Err(Denied::Touched)
        ));
        b.state(state("a", 0.3, 0.4, false, false), 0.5);
        let sent = b.request("a", "territory-2", "near", "alice", 0.6).unwrap();
        assert_eq!(goals(&sent)[0].pose.position_m, [-0.3, 0.25, 0.3]);
        let gone = b.presence("a", false, 0.7);
        assert!(b.robot("a").unwrap().goal.is_none());
        assert!(
            gone.iter()
                .any(|a| matches!(a, Action::Record(e) if e.kind == EventKind::Goal))
        );
        assert!(matches!(
            b.request("a", "territory-1", "home", "alice", 0.8),
            Err(Denied::Offline)
        ));
    }

    #[test]
    fn after_following_the_place_is_rederived_from_the_pose() {
        let mut b = book();
        b.presence("a", true, 0.0);
        b.state(state("a", -0.25, 0.27, false, false), 0.1);
        let v = b.robot("a").unwrap();
        assert_eq!(
            (v.territory.as_deref(), v.level.as_deref()),
            (Some("territory-2"), Some("near"))
        );
        let actions = b.command(&command("a", Command::GoForward), 0.2);
        assert!(goals(&actions).is_empty(), "already nearest");
    }
}
