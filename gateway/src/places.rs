//! Places taught by guiding a robot there: the robot's pose becomes a
//! territory's level in the shared configuration (a new territory, a new
//! level, or one taught again), with who taught it and when. And what every
//! configuration write does to the places it touches: a place moved loses
//! its old teaching record, and a place new or moved must be inside every
//! online robot's reach. Pure: the caller passes the pose, the person, the
//! time and the robots' reach.

use haptic_proto::api::PlaceRequest;
use haptic_proto::config::{LevelConfig, TaughtPlace, TerritoryConfig, WorkspaceConfig};
use haptic_proto::msg::{Pose, Reach};
use haptic_proto::schema::FieldProblem;

/// What teaching changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Taught {
    pub new_territory: bool,
    pub new_level: bool,
}

fn problem(field: &str, message: String) -> FieldProblem {
    FieldProblem {
        field: field.to_owned(),
        message,
    }
}

/// Saves `pose` as `req`'s territory and level in `ws`: a new territory
/// (its only level, its entry), a new level (the nearest, or just farther
/// than `farther_than`), or an existing level taught again (its pose and
/// record replaced, its place in the list kept). A problem names the
/// request's field.
pub fn teach(
    ws: &mut WorkspaceConfig,
    req: &PlaceRequest,
    pose: Pose,
    taught: TaughtPlace,
) -> Result<Taught, FieldProblem> {
    let level = LevelConfig {
        name: req.level.clone(),
        position_m: pose.position_m,
        rpy_rad: pose.rpy_rad,
        taught: Some(taught),
    };
    let Some(t) = ws.territories.iter_mut().find(|t| t.name == req.territory) else {
        if let Some(other) = &req.farther_than {
            return Err(problem(
                "farther_than",
                format!(
                    "territory `{}` is new: it has no level `{other}` yet",
                    req.territory
                ),
            ));
        }
        if ws.territories.len() >= 32 {
            return Err(problem(
                "territory",
                "the workspace has 32 territories, the most it may have".into(),
            ));
        }
        ws.territories.push(TerritoryConfig {
            name: req.territory.clone(),
            entry_level: req.level.clone(),
            levels: vec![level],
        });
        return Ok(Taught {
            new_territory: true,
            new_level: true,
        });
    };
    let new_level = match t.levels.iter_mut().find(|l| l.name == req.level) {
        Some(existing) => {
            if req.farther_than.is_some() {
                return Err(problem(
                    "farther_than",
                    format!(
                        "level `{}` exists: teaching it again keeps its place in the list",
                        req.level
                    ),
                ));
            }
            *existing = level;
            false
        }
        None => {
            if t.levels.len() >= 16 {
                return Err(problem(
                    "level",
                    format!("territory `{}` has 16 levels, the most it may have", t.name),
                ));
            }
            let at = match &req.farther_than {
                None => t.levels.len(),
                Some(other) => t
                    .levels
                    .iter()
                    .position(|l| &l.name == other)
                    .ok_or_else(|| {
                        problem(
                            "farther_than",
                            format!("territory `{}` has no level `{other}`", t.name),
                        )
                    })?,
            };
            t.levels.insert(at, level);
            true
        }
    };
    if req.entry {
        t.entry_level = req.level.clone();
    }
    Ok(Taught {
        new_territory: false,
        new_level,
    })
}

/// The same place in `ws`: a territory's level by name.
fn find<'a>(ws: &'a WorkspaceConfig, territory: &str, level: &str) -> Option<&'a LevelConfig> {
    ws.territories
        .iter()
        .find(|t| t.name == territory)?
        .levels
        .iter()
        .find(|l| l.name == level)
}

fn same_pose(a: &LevelConfig, b: &LevelConfig) -> bool {
    a.position_m == b.position_m && a.rpy_rad == b.rpy_rad
}

/// What a write does to the teaching records: a level whose pose it leaves
/// alone keeps its record (a document written without them keeps them), a
/// level it moves keeps only a record of its own (an imported place's),
/// not the one of the pose it replaces.
pub fn carry_records(current: &WorkspaceConfig, new: &mut WorkspaceConfig) {
    for t in &mut new.territories {
        for l in &mut t.levels {
            let Some(old) = find(current, &t.name, &l.name) else {
                continue;
            };
            if same_pose(old, l) {
                if l.taught.is_none() {
                    l.taught = old.taught.clone();
                }
            } else if l.taught == old.taught {
                l.taught = None;
            }
        }
    }
}

/// The places of `new` that are new or moved since `current` and outside a
/// robot's reach (`reach`: each online robot's, by id): one problem per
/// place and robot, naming the field, the robot and its bounds.
pub fn outside_reach(
    current: &WorkspaceConfig,
    new: &WorkspaceConfig,
    reach: &[(String, Reach)],
) -> Vec<FieldProblem> {
    let mut out = Vec::new();
    for (ti, t) in new.territories.iter().enumerate() {
        for (li, l) in t.levels.iter().enumerate() {
            if find(current, &t.name, &l.name).is_some_and(|old| same_pose(old, l)) {
                continue;
            }
            for (robot, r) in reach {
                if !r.contains(&l.position_m) {
                    let axis = |i: usize| format!("{:.3} to {:.3}", r.min_m[i], r.max_m[i]);
                    out.push(problem(
                        &format!("workspace.territories[{ti}].levels[{li}].position_m"),
                        format!(
                            "{}/{} at {:?} is outside robot `{robot}`'s reach (x {}, y {}, z {} m)",
                            t.name,
                            l.name,
                            l.position_m,
                            axis(0),
                            axis(1),
                            axis(2)
                        ),
                    ));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(territory: &str, level: &str) -> PlaceRequest {
        PlaceRequest {
            robot: "robot-1".into(),
            territory: territory.into(),
            level: level.into(),
            farther_than: None,
            entry: false,
        }
    }

    fn pose(x: f64, y: f64) -> Pose {
        Pose {
            position_m: [x, y, 0.3],
            rpy_rad: [0.0, 0.0, 0.1],
        }
    }

    fn by(who: &str, at_s: f64) -> TaughtPlace {
        TaughtPlace {
            by: who.into(),
            at_s,
            robot: "robot-1".into(),
        }
    }

    fn names(t: &TerritoryConfig) -> Vec<&str> {
        t.levels.iter().map(|l| l.name.as_str()).collect()
    }

    #[test]
    fn a_new_territory_then_its_levels_one_by_one_and_a_level_taught_again() {
        let mut ws = WorkspaceConfig::default();
        let t = teach(
            &mut ws,
            &req("bench", "home"),
            pose(0.1, 0.4),
            by("ann", 1.0),
        )
        .unwrap();
        assert_eq!((t.new_territory, t.new_level), (true, true));
        let bench = ws.territories.last().unwrap();
        assert_eq!(
            (bench.entry_level.as_str(), names(bench)),
            ("home", vec!["home"])
        );
        // The nearest by default; farther than a named one on request.
        teach(
            &mut ws,
            &req("bench", "near"),
            pose(0.1, 0.3),
            by("ann", 2.0),
        )
        .unwrap();
        let far = PlaceRequest {
            farther_than: Some("home".into()),
            entry: true,
            ..req("bench", "far")
        };
        teach(&mut ws, &far, pose(0.1, 0.6), by("ann", 3.0)).unwrap();
        let bench = ws.territories.last().unwrap();
        assert_eq!(names(bench), ["far", "home", "near"]);
        assert_eq!(bench.entry_level, "far");
        // Taught again: the pose and the record replaced, the order kept.
        let t = teach(
            &mut ws,
            &req("bench", "home"),
            pose(0.12, 0.41),
            by("bob", 4.0),
        )
        .unwrap();
        assert_eq!((t.new_territory, t.new_level), (false, false));
        let bench = ws.territories.last().unwrap();
        assert_eq!(names(bench), ["far", "home", "near"]);
        assert_eq!(bench.levels[1].position_m, [0.12, 0.41, 0.3]);
        assert_eq!(bench.levels[1].taught, Some(by("bob", 4.0)));
        // The result is a workspace the gateway takes.
        crate::workspace::Workspace::from_config(&ws).unwrap();
    }

    #[test]
    fn a_request_that_cannot_apply_names_its_field() {
        let mut ws = WorkspaceConfig::default();
        let bad = PlaceRequest {
            farther_than: Some("nowhere".into()),
            ..req("territory-1", "middle")
        };
        let e = teach(&mut ws, &bad, pose(0.3, 0.5), by("ann", 1.0)).unwrap_err();
        assert_eq!(e.field, "farther_than");
        assert!(e.message.contains("no level `nowhere`"), "{e:?}");
        let bad = PlaceRequest {
            farther_than: Some("home".into()),
            ..req("territory-1", "near")
        };
        assert_eq!(
            teach(&mut ws, &bad, pose(0.3, 0.5), by("ann", 1.0))
                .unwrap_err()
                .field,
            "farther_than"
        );
        assert_eq!(
            ws,
            WorkspaceConfig::default(),
            "a refused request changes nothing"
        );
    }

    #[test]
    fn a_write_keeps_the_records_of_the_places_it_leaves_alone_and_checks_the_moved_ones() {
        let mut current = WorkspaceConfig::default();
        teach(
            &mut current,
            &req("territory-1", "home"),
            pose(0.3, 0.4),
            by("ann", 1.0),
        )
        .unwrap();
        teach(
            &mut current,
            &req("territory-1", "near"),
            pose(0.3, 0.25),
            by("ann", 2.0),
        )
        .unwrap();
        // A document without the records (an old client's PUT), with near
        // moved far out of reach.
        let mut new = current.clone();
        for l in &mut new.territories[0].levels {
            l.taught = None;
        }
        new.territories[0].levels[2].position_m = [0.3, 0.95, 0.3];
        carry_records(&current, &mut new);
        assert_eq!(new.territories[0].levels[1].taught, Some(by("ann", 1.0)));
        assert_eq!(
            new.territories[0].levels[2].taught, None,
            "moved: not ann's pose"
        );
        let reach = Reach {
            min_m: [-0.6, 0.1, 0.05],
            max_m: [0.6, 0.8, 0.8],
        };
        let out = outside_reach(&current, &new, &[("robot-1".into(), reach)]);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!(
            out[0].field,
            "workspace.territories[0].levels[2].position_m"
        );
        assert!(
            out[0]
                .message
                .contains("robot `robot-1`'s reach (x -0.600 to 0.600, y 0.100 to 0.800"),
            "{out:?}"
        );
        // Unmoved places are not checked again (a robot with a smaller
        // reach does not block every write).
        let small = Reach {
            min_m: [0.0; 3],
            max_m: [0.01; 3],
        };
        assert!(outside_reach(&current, &current, &[("tiny".into(), small)]).is_empty());
    }
}
