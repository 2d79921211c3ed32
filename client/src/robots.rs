//! `haptic robots`, `goal`, `reset` and `touch`: the robots and what a
//! person asks of them.

use crate::api::{Api, urlencode};
use crate::{Failure, TouchKind, say};
use haptic_proto::api::{GoalRequest, ResetBody, RobotList, TouchBody};
use haptic_proto::config::SharedConfig;
use haptic_proto::touch::VirtualTouch;
use serde_json::Value;

/// `haptic robots`: every robot, its place, goal and sensors.
pub(crate) async fn robots(api: &Api, json: bool) -> Result<(), Failure> {
    let (list, _) = api.get::<RobotList>("/api/v1/robots").await?;
    if json {
        say!(
            "{}",
            serde_json::to_string_pretty(&list).map_err(anyhow::Error::from)?
        );
        return Ok(());
    }
    say!(
        "{:<16} {:<8} {:<14} {:<8} {:<24} {:<8} why",
        "robot",
        "presence",
        "territory",
        "level",
        "goal",
        "sensors"
    );
    for r in &list.robots {
        let goal = r
            .goal
            .as_ref()
            .map_or("-".to_owned(), |g| format!("{}/{}", g.territory, g.level));
        let (sensors, why) = sensors_and_why(r.state.as_ref());
        say!(
            "{:<16} {:<8} {:<14} {:<8} {:<24} {sensors:<8} {why}",
            r.id,
            if r.online { "online" } else { "offline" },
            r.territory.as_deref().unwrap_or("-"),
            r.level.as_deref().unwrap_or("-"),
            goal
        );
    }
    Ok(())
}

/// `haptic goal`: a territory's level (its entry level by default).
pub(crate) async fn goal(
    api: &Api,
    robot: &str,
    territory: &str,
    level: &Option<String>,
    max_speed_mps: Option<f64>,
    json: bool,
) -> Result<(), Failure> {
    let level = match level {
        Some(l) => l.clone(),
        None => {
            let (config, _) = api.get::<SharedConfig>("/api/v1/config").await?;
            config
                .workspace
                .territories
                .iter()
                .find(|t| t.name == territory)
                .map(|t| t.entry_level.clone())
                .ok_or_else(|| {
                    Failure::Refused(format!("no territory `{territory}` in the workspace"))
                })?
        }
    };
    let body = GoalRequest {
        territory: territory.to_owned(),
        level: level.clone(),
        by: "haptic".into(),
        max_speed_mps,
    };
    let answer = api
        .post(&format!("/api/v1/robots/{}/goal", urlencode(robot)), &body)
        .await?;
    if json {
        say!("{answer}");
    } else {
        say!(
            "goal sent to {robot}: {territory}/{level} ({})",
            answer["goal_id"].as_str().unwrap_or("?")
        );
    }
    Ok(())
}

/// `haptic reset`: clears a latched emergency stop (refused by the robot
/// while it must not be).
pub(crate) async fn reset(api: &Api, robot: &str, reason: &str) -> Result<(), Failure> {
    let body = ResetBody {
        by: "haptic".into(),
        reason: reason.to_owned(),
    };
    let answer = api
        .post(&format!("/api/v1/robots/{}/reset", urlencode(robot)), &body)
        .await?;
    if answer["accepted"] == Value::Bool(false) {
        return Err(Failure::Refused(format!(
            "{robot} refused the reset: {}",
            answer["reason"].as_str().unwrap_or("no reason given")
        )));
    }
    say!("{robot}: reset");
    Ok(())
}

/// `haptic touch`: a virtual stroke on a simulated robot, in the gesture
/// area's coordinates.
pub(crate) async fn touch(api: &Api, robot: &str, kind: &TouchKind) -> Result<(), Failure> {
    let TouchKind::Stroke { from, to, force } = kind;
    // Area coordinates to the armor frame, on the area's face.
    let (config, _) = api.get::<SharedConfig>("/api/v1/config").await?;
    let a = &config.node.recognition.definite_area;
    let v = cross(a.normal, a.u_axis);
    let at = |p: &[f64; 2]| [0, 1, 2].map(|i| a.center_m[i] + p[0] * a.u_axis[i] + p[1] * v[i]);
    let body = TouchBody {
        touch: VirtualTouch::stroke(at(from), at(to), *force),
    };
    api.post(&format!("/api/v1/robots/{}/touch", urlencode(robot)), &body)
        .await?;
    say!("{robot}: stroke sent");
    Ok(())
}

/// A robot's sensor health level (`ok`, `warn`, `error`; `-` when its
/// node does not say) and why it is stopped or not ok: the latched
/// emergency's detail, then what the sensor health says (an untared node's
/// reason and measured noise, a noisy channel, ...).
pub(crate) fn sensors_and_why(state: Option<&haptic_proto::msg::RobotState>) -> (String, String) {
    let Some(s) = state else {
        return ("-".into(), "-".into());
    };
    let mut why = Vec::new();
    if let Some(e) = &s.emergency {
        why.push(format!("stopped: {}", e.detail));
    }
    let level = match &s.health {
        Some(h) => {
            if !h.message.is_empty() {
                why.push(h.message.clone());
            }
            h.level.to_string()
        }
        None => {
            if let Some(note) = s.tare_note.as_ref().filter(|_| !s.tared) {
                why.push(note.clone());
            }
            "-".into()
        }
    };
    let why = if why.is_empty() {
        "-".into()
    } else {
        why.join("; ")
    };
    (level, why)
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
