//! The shared workspace: territories along the left-right axis, each with
//! approach levels towards its person, and the paper's mapping of gesture
//! commands onto goals. Pure: no clock, no I/O.
//!
//! Territories are ordered by their x coordinate (REP 103: +x is to the
//! right of the people facing the robot), so `move_left` goes to the
//! neighbour with the next smaller x and `move_right` to the next larger;
//! with the paper's two territories, territory 1 is on the right and
//! territory 2 on the left. Levels are ordered from the farthest from the
//! person to the nearest: `go_forward` takes the next nearer level of the
//! territory the robot is in, `go_backward` the next farther one. A command
//! that cannot apply is answered with the reason. A taught gesture
//! (`gesture` with its name) goes to the place taught with it.

use haptic_proto::Command;
use haptic_proto::config::WorkspaceConfig;
use haptic_proto::msg::Pose;
use haptic_proto::schema::FieldProblem;

/// One approach level of a territory.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    pub name: String,
    pub pose: Pose,
}

/// A person's territory.
#[derive(Debug, Clone, PartialEq)]
pub struct Territory {
    pub name: String,
    /// From the farthest from the person to the nearest.
    pub levels: Vec<Level>,
    /// The level a robot entering the territory goes to.
    pub entry_level: usize,
}

/// Where a robot is: a territory and one of its levels (indices).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Place {
    pub territory: usize,
    pub level: usize,
}

/// Why a workspace description is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkspaceError {
    #[error("the workspace has no territories")]
    Empty,
    #[error("territory `{0}` has no levels")]
    NoLevels(String),
    #[error("territory `{territory}`: entry level {entry} does not exist")]
    BadEntry { territory: String, entry: usize },
    #[error("territories `{0}` and `{1}` share a name")]
    Duplicate(String, String),
    #[error("territory `{territory}`, level `{level}`: the pose has a non-finite coordinate")]
    NotFinite { territory: String, level: String },
}

/// Why a command does not move the robot.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("already in the leftmost territory")]
    Leftmost,
    #[error("already in the rightmost territory")]
    Rightmost,
    #[error("already at the nearest level")]
    Nearest,
    #[error("already at the farthest level")]
    Farthest,
    #[error("`{0}` is not a gesture command")]
    NotAGesture(Command),
    #[error("no territory {territory} with a level {level}")]
    NoSuchPlace { territory: usize, level: usize },
    #[error("no action for gesture `{0}` in workspace.gestures")]
    UnknownGesture(String),
}

/// A destination chosen by the mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct Destination {
    pub place: Place,
    pub pose: Pose,
}

/// The workspace: territories ordered left to right.
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    territories: Vec<Territory>,
    /// Each taught gesture's place, by name.
    gestures: std::collections::BTreeMap<String, Place>,
}

impl Workspace {
    /// Checks the territories and orders them left to right by the mean x
    /// of their levels.
    pub fn new(mut territories: Vec<Territory>) -> Result<Workspace, WorkspaceError> {
        if territories.is_empty() {
            return Err(WorkspaceError::Empty);
        }
        for t in &territories {
            if t.levels.is_empty() {
                return Err(WorkspaceError::NoLevels(t.name.clone()));
            }
            if t.entry_level >= t.levels.len() {
                return Err(WorkspaceError::BadEntry {
                    territory: t.name.clone(),
                    entry: t.entry_level,
                });
            }
            for l in &t.levels {
                if !l
                    .pose
                    .position_m
                    .iter()
                    .chain(&l.pose.rpy_rad)
                    .all(|c| c.is_finite())
                {
                    return Err(WorkspaceError::NotFinite {
                        territory: t.name.clone(),
                        level: l.name.clone(),
                    });
                }
            }
        }
        for (i, a) in territories.iter().enumerate() {
            if let Some(b) = territories[i + 1..].iter().find(|b| b.name == a.name) {
                return Err(WorkspaceError::Duplicate(a.name.clone(), b.name.clone()));
            }
        }
        let mean_x = |t: &Territory| {
            t.levels.iter().map(|l| l.pose.position_m[0]).sum::<f64>() / t.levels.len() as f64
        };
        territories.sort_by(|a, b| mean_x(a).total_cmp(&mean_x(b)));
        Ok(Workspace {
            territories,
            gestures: Default::default(),
        })
    }

    /// The workspace a configuration describes (its values already within
    /// their documented ranges); a problem names its field.
    pub fn from_config(c: &WorkspaceConfig) -> Result<Workspace, FieldProblem> {
        let mut territories = Vec::new();
        for (i, t) in c.territories.iter().enumerate() {
            let entry = t
                .levels
                .iter()
                .position(|l| l.name == t.entry_level)
                .ok_or_else(|| FieldProblem {
                    field: format!("workspace.territories[{i}].entry_level"),
                    message: format!(
                        "no level named `{}` in territory `{}`",
                        t.entry_level, t.name
                    ),
                })?;
            territories.push(Territory {
                name: t.name.clone(),
                entry_level: entry,
                levels: t
                    .levels
                    .iter()
                    .map(|l| Level {
                        name: l.name.clone(),
                        pose: Pose {
                            position_m: l.position_m,
                            rpy_rad: l.rpy_rad,
                        },
                    })
                    .collect(),
            });
        }
        let mut ws = Workspace::new(territories).map_err(|e| FieldProblem {
            field: "workspace.territories".into(),
            message: e.to_string(),
        })?;
        for (i, g) in c.gestures.iter().enumerate() {
            let at = |k: &str| format!("workspace.gestures[{i}].{k}");
            let ti = ws
                .territory_index(&g.territory)
                .ok_or_else(|| FieldProblem {
                    field: at("territory"),
                    message: format!("no territory named `{}`", g.territory),
                })?;
            let t = &ws.territories[ti];
            let level = match &g.level {
                None => t.entry_level,
                Some(name) => t
                    .levels
                    .iter()
                    .position(|l| &l.name == name)
                    .ok_or_else(|| FieldProblem {
                        field: at("level"),
                        message: format!("no level named `{name}` in territory `{}`", t.name),
                    })?,
            };
            let place = Place {
                territory: ti,
                level,
            };
            if ws.gestures.insert(g.name.clone(), place).is_some() {
                return Err(FieldProblem {
                    field: at("name"),
                    message: format!("gesture `{}` has an action already", g.name),
                });
            }
        }
        Ok(ws)
    }

    /// Where a taught gesture sends a robot.
    pub fn gesture(&self, name: &str) -> Option<Place> {
        self.gestures.get(name).copied()
    }

    /// Territories, left to right.
    pub fn territories(&self) -> &[Territory] {
        &self.territories
    }

    pub fn territory_index(&self, name: &str) -> Option<usize> {
        self.territories.iter().position(|t| t.name == name)
    }

    pub fn pose(&self, place: Place) -> Option<Pose> {
        Some(
            self.territories
                .get(place.territory)?
                .levels
                .get(place.level)?
                .pose,
        )
    }

    /// The place nearest to a position (after force following the robot can
    /// be anywhere): the level pose closest in space.
    pub fn locate(&self, position_m: [f64; 3]) -> Place {
        let d2 = |p: &Pose| {
            (0..3)
                .map(|i| (p.position_m[i] - position_m[i]).powi(2))
                .sum::<f64>()
        };
        let mut best = (
            f64::INFINITY,
            Place {
                territory: 0,
                level: 0,
            },
        );
        for (ti, t) in self.territories.iter().enumerate() {
            for (li, l) in t.levels.iter().enumerate() {
                let d = d2(&l.pose);
                if d < best.0 {
                    best = (
                        d,
                        Place {
                            territory: ti,
                            level: li,
                        },
                    );
                }
            }
        }
        best.1
    }

    /// The paper's mapping of a gesture command at a place.
    pub fn map(&self, command: Command, at: Place) -> Result<Destination, Refusal> {
        let place = match command {
            Command::MoveLeft => {
                if at.territory == 0 {
                    return Err(Refusal::Leftmost);
                }
                let t = at.territory - 1;
                Place {
                    territory: t,
                    level: self.territories[t].entry_level,
                }
            }
            Command::MoveRight => {
                if at.territory + 1 >= self.territories.len() {
                    return Err(Refusal::Rightmost);
                }
                let t = at.territory + 1;
                Place {
                    territory: t,
                    level: self.territories[t].entry_level,
                }
            }
            Command::GoForward => {
                if at.level + 1 >= self.territories[at.territory].levels.len() {
                    return Err(Refusal::Nearest);
                }
                Place {
                    level: at.level + 1,
                    ..at
                }
            }
            Command::GoBackward => {
                if at.level == 0 {
                    return Err(Refusal::Farthest);
                }
                Place {
                    level: at.level - 1,
                    ..at
                }
            }
            other => return Err(Refusal::NotAGesture(other)),
        };
        let pose = self.territories[place.territory].levels[place.level].pose;
        Ok(Destination { place, pose })
    }
}

/// What a robot's state machine needs to know to arbitrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Conditions {
    /// An emergency stop is latched on the robot.
    pub emergency: bool,
    /// A person is touching the robot.
    pub touched: bool,
    /// The robot's node is online.
    pub online: bool,
    /// The robot has not answered the push of the current shared
    /// configuration yet.
    pub config_pending: bool,
}

/// Why a request is refused by arbitration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Denied {
    #[error("the robot is offline")]
    Offline,
    #[error("an emergency stop is latched: reset it first")]
    Emergency,
    #[error("a person is touching the robot")]
    Touched,
    #[error("the robot is being sent the current shared configuration: try again in a moment")]
    ConfigPending,
    #[error("this gateway is a standby: the cell's active gateway sends goals")]
    Standby,
    #[error("no territory and level `{0}` in the workspace")]
    UnknownPlace(String),
    #[error(transparent)]
    Mapping(#[from] Refusal),
}

/// Arbitration in the paper's priority order: emergency over everything, a
/// person touching the robot over remote requests. A gesture comes from the
/// touch itself, so only the emergency refuses it.
pub fn arbitrate_gesture(
    ws: &Workspace,
    command: Command,
    gesture: Option<&str>,
    at: Place,
    c: Conditions,
) -> Result<Destination, Denied> {
    if !c.online {
        return Err(Denied::Offline);
    }
    if c.emergency {
        return Err(Denied::Emergency);
    }
    if c.config_pending {
        return Err(Denied::ConfigPending);
    }
    if command == Command::Gesture {
        let name = gesture.unwrap_or_default();
        let place = ws
            .gesture(name)
            .ok_or_else(|| Refusal::UnknownGesture(name.to_owned()))?;
        let pose = ws.pose(place).ok_or(Refusal::NoSuchPlace {
            territory: place.territory,
            level: place.level,
        })?;
        return Ok(Destination { place, pose });
    }
    Ok(ws.map(command, at)?)
}

/// A remote goal request (from a workstation): refused while the robot is
/// stopped or touched.
pub fn arbitrate_remote(ws: &Workspace, to: Place, c: Conditions) -> Result<Destination, Denied> {
    if !c.online {
        return Err(Denied::Offline);
    }
    if c.emergency {
        return Err(Denied::Emergency);
    }
    if c.touched {
        return Err(Denied::Touched);
    }
    if c.config_pending {
        return Err(Denied::ConfigPending);
    }
    let pose = ws.pose(to).ok_or(Denied::Mapping(Refusal::NoSuchPlace {
        territory: to.territory,
        level: to.level,
    }))?;
    Ok(Destination { place: to, pose })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level(name: &str, x: f64, y: f64) -> Level {
        Level {
            name: name.into(),
            pose: Pose {
                position_m: [x, y, 0.3],
                rpy_rad: [0.0; 3],
            },
        }
    }

    /// The paper's two territories, given out of order on purpose.
    fn paper() -> Workspace {
        let territory = |name: &str, x: f64| Territory {
            name: name.into(),
            levels: vec![
                level("far", x, 0.6),
                level("home", x, 0.4),
                level("near", x, 0.25),
            ],
            entry_level: 1,
        };
        Workspace::new(vec![
            territory("territory-2", -0.3),
            territory("territory-1", 0.3),
        ])
        .unwrap()
    }

    #[test]
    fn move_left_and_right_swap_territories_as_in_the_paper() {
        let ws = paper();
        let t1 = ws.territory_index("territory-1").unwrap();
        let t2 = ws.territory_index("territory-2").unwrap();
        assert!(t2 < t1, "territory 2 is on the left");
        let home1 = Place {
            territory: t1,
            level: 1,
        };
        let d = ws.map(Command::MoveLeft, home1).unwrap();
        assert_eq!(
            d.place,
            Place {
                territory: t2,
                level: 1
            }
        );
        assert_eq!(d.pose.position_m[0], -0.3);
        assert_eq!(ws.map(Command::MoveLeft, d.place), Err(Refusal::Leftmost));
        assert_eq!(ws.map(Command::MoveRight, d.place).unwrap().place, home1);
        assert_eq!(ws.map(Command::MoveRight, home1), Err(Refusal::Rightmost));
    }

    #[test]
    fn forward_and_backward_walk_the_levels_and_stop_at_the_ends() {
        let ws = paper();
        let mut at = Place {
            territory: 0,
            level: 1,
        };
        at = ws.map(Command::GoForward, at).unwrap().place;
        assert_eq!(ws.territories()[0].levels[at.level].name, "near");
        assert_eq!(ws.map(Command::GoForward, at), Err(Refusal::Nearest));
        at = ws.map(Command::GoBackward, at).unwrap().place;
        at = ws.map(Command::GoBackward, at).unwrap().place;
        assert_eq!(ws.territories()[0].levels[at.level].name, "far");
        assert_eq!(ws.map(Command::GoBackward, at), Err(Refusal::Farthest));
        assert_eq!(
            ws.map(Command::FollowLeft, at),
            Err(Refusal::NotAGesture(Command::FollowLeft))
        );
    }

    #[test]
    fn n_territories_chain_left_to_right() {
        let t = |name: &str, x: f64| Territory {
            name: name.into(),
            levels: vec![level("home", x, 0.4)],
            entry_level: 0,
        };
        let ws = Workspace::new(vec![t("c", 0.5), t("a", -0.5), t("b", 0.0)]).unwrap();
        let names: Vec<&str> = ws.territories().iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, ["a", "b", "c"]);
        let mut at = Place {
            territory: 2,
            level: 0,
        };
        at = ws.map(Command::MoveLeft, at).unwrap().place;
        at = ws.map(Command::MoveLeft, at).unwrap().place;
        assert_eq!(at.territory, 0);
        assert_eq!(ws.map(Command::MoveLeft, at), Err(Refusal::Leftmost));
    }

    #[test]
    fn the_place_is_rederived_from_the_pose_after_following() {
        let ws = paper();
        // Pushed to somewhere near territory 2's near level.
        let at = ws.locate([-0.27, 0.28, 0.31]);
        assert_eq!(ws.territories()[at.territory].name, "territory-2");
        assert_eq!(ws.territories()[at.territory].levels[at.level].name, "near");
    }

    #[test]
    fn arbitration_follows_the_paper_priority_order() {
        let ws = paper();
        let at = Place {
            territory: 1,
            level: 1,
        };
        let ok = Conditions {
            online: true,
            ..Conditions::default()
        };
        let stopped = Conditions {
            emergency: true,
            ..ok
        };
        let touched = Conditions {
            touched: true,
            ..ok
        };
        assert_eq!(
            arbitrate_gesture(&ws, Command::MoveLeft, None, at, stopped),
            Err(Denied::Emergency)
        );
        // The gesture is the touch: being touched does not refuse it.
        assert!(arbitrate_gesture(&ws, Command::MoveLeft, None, at, touched).is_ok());
        assert_eq!(
            arbitrate_remote(
                &ws,
                Place {
                    territory: 0,
                    level: 0
                },
                touched
            ),
            Err(Denied::Touched)
        );
        assert_eq!(
            arbitrate_remote(
                &ws,
                Place {
                    territory: 0,
                    level: 0
                },
                stopped
            ),
            Err(Denied::Emergency)
        );
        assert_eq!(
            arbitrate_remote(
                &ws,
                Place {
                    territory: 0,
                    level: 0
                },
                Conditions::default()
            ),
            Err(Denied::Offline)
        );
        assert!(
            arbitrate_remote(
                &ws,
                Place {
                    territory: 0,
                    level: 2
                },
                ok
            )
            .is_ok()
        );
        assert!(matches!(
            arbitrate_remote(
                &ws,
                Place {
                    territory: 5,
                    level: 0
                },
                ok
            ),
            Err(Denied::Mapping(Refusal::NoSuchPlace { .. }))
        ));
    }

    #[test]
    fn bad_workspaces_are_refused_with_the_reason() {
        assert_eq!(Workspace::new(vec![]), Err(WorkspaceError::Empty));
        let empty = Territory {
            name: "x".into(),
            levels: vec![],
            entry_level: 0,
        };
        assert_eq!(
            Workspace::new(vec![empty]),
            Err(WorkspaceError::NoLevels("x".into()))
        );
        let bad_entry = Territory {
            name: "y".into(),
            levels: vec![level("home", 0.0, 0.4)],
            entry_level: 3,
        };
        assert!(matches!(
            Workspace::new(vec![bad_entry]),
            Err(WorkspaceError::BadEntry { .. })
        ));
    }

    #[test]
    fn a_taught_gesture_goes_to_the_place_taught_with_it() {
        use haptic_proto::config::GestureActionConfig;
        let mut c = WorkspaceConfig::default();
        c.gestures.push(GestureActionConfig {
            name: "ell".into(),
            territory: "territory-2".into(),
            level: Some("near".into()),
        });
        c.gestures.push(GestureActionConfig {
            name: "circle".into(),
            territory: "territory-1".into(),
            level: None,
        });
        let ws = Workspace::from_config(&c).unwrap();
        let at = ws.locate([0.3, 0.4, 0.3]);
        let ok = Conditions {
            online: true,
            ..Conditions::default()
        };
        let d = arbitrate_gesture(&ws, Command::Gesture, Some("ell"), at, ok).unwrap();
        assert_eq!(d.pose.position_m, [-0.3, 0.25, 0.3]);
        // No level: the territory's entry level.
        let d = arbitrate_gesture(&ws, Command::Gesture, Some("circle"), at, ok).unwrap();
        assert_eq!(d.pose.position_m, [0.3, 0.4, 0.3]);
        assert_eq!(
            arbitrate_gesture(&ws, Command::Gesture, Some("zig"), at, ok),
            Err(Denied::Mapping(Refusal::UnknownGesture("zig".into())))
        );
        let stopped = Conditions {
            emergency: true,
            ..ok
        };
        assert_eq!(
            arbitrate_gesture(&ws, Command::Gesture, Some("ell"), at, stopped),
            Err(Denied::Emergency)
        );
        c.gestures[0].level = Some("nowhere".into());
        let p = Workspace::from_config(&c).unwrap_err();
        assert_eq!(p.field, "workspace.gestures[0].level");
        assert!(p.message.contains("nowhere"), "{}", p.message);
    }
}
