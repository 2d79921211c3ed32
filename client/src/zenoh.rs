//! `haptic --zenoh ENDPOINT`: the same client over Zenoh directly, as a
//! workstation of the cell (no gateway needed). It only reads what the
//! robots publish: presence (liveliness), states (each node's queryable),
//! commands, emergencies and goal statuses. Goals, resets, touches and the
//! shared configuration go through the gateway, which arbitrates, records
//! the history and is the only one a provisioned cell lets command robots;
//! the history is the gateway's too.

use crate::{Cmd, Failure, say};
use haptic_proto::keys::{self, Leaf};
use haptic_proto::msg::{self, CommandEvent, EmergencyEvent, GoalStatus, RobotState};
use haptic_runtime::zenoh::{Doing, ZenohArgs, ZenohArgsError};
use serde_json::{Value, json};
use std::time::Duration;
use zenoh::sample::SampleKind;

/// Opening the session, and each query, wait at most this.
const WAIT: Duration = Duration::from_secs(5);

/// The event kinds a robot publishes (the rest are the gateway's history).
const KINDS: [&str; 4] = ["command", "emergency", "goal", "presence"];

/// What a subcommand needs that only the gateway has.
fn gateway_only(cmd: &Cmd) -> Option<&'static str> {
    match cmd {
        Cmd::Robots | Cmd::Watch { .. } => None,
        Cmd::History { .. } => Some("the history is the gateway's"),
        Cmd::Goal { .. } | Cmd::Reset { .. } | Cmd::Touch { .. } => Some(
            "only the gateway commands robots (it arbitrates and records; a provisioned cell's router refuses workstations)",
        ),
        Cmd::Config { .. } | Cmd::Teach { .. } | Cmd::Workspace { .. } => {
            Some("the shared configuration is the gateway's")
        }
        Cmd::Foxglove { .. } => Some("the Foxglove view is the gateway's"),
    }
}

pub async fn run(
    cmd: &Cmd,
    endpoint: &str,
    config_file: Option<&std::path::Path>,
    json_out: bool,
) -> Result<(), Failure> {
    if let Some(why) = gateway_only(cmd) {
        return Err(Failure::Usage(format!(
            "over Zenoh, haptic reads only (robots, watch): {why}; use --url with the gateway's HTTP API"
        )));
    }
    let kinds: Vec<String> = match cmd {
        Cmd::Watch { kind, .. } => {
            for k in kind {
                if !KINDS.contains(&k.as_str()) {
                    return Err(Failure::Usage(format!(
                        "`{k}`: over Zenoh the kinds are {} (the others are the gateway's history: use --url)",
                        KINDS.join(", ")
                    )));
                }
            }
            kind.clone()
        }
        _ => Vec::new(),
    };
    let args = ZenohArgs {
        mode: Some("client".into()),
        connect: vec![endpoint.to_owned()],
        listen: Vec::new(),
        config_file: config_file.map(std::path::Path::to_path_buf),
        multicast_scouting: false,
    };
    let mut config = args.to_config("tcp/127.0.0.1:0").map_err(|e| {
        Failure::Usage(match e {
            ZenohArgsError::Option {
                option: "connect",
                value,
                why,
            } => format!("--zenoh `{value}`: {why}"),
            e => e.to_string(),
        })
    })?;
    // A workstation listens nowhere.
    config
        .insert_json5("listen/endpoints", "[]")
        .doing("listening nowhere")
        .map_err(|e| Failure::Usage(e.to_string()))?;
    let session = tokio::time::timeout(WAIT, zenoh::open(config))
        .await
        .map_err(|_| Failure::Unreachable(format!("no Zenoh router answered at {endpoint}")))?
        .map_err(|e| {
            // A provisioned router closes the link of a client without
            // credentials: it looks the same as no router at all.
            let hint = if config_file.is_none() {
                " (a provisioned cell's router admits only its users: give the workstation's client file with --zenoh-config)"
            } else {
                ""
            };
            Failure::Unreachable(format!(
                "the Zenoh router at {endpoint}: {}{hint}",
                haptic_runtime::zenoh::tidy(&e)
            ))
        })?;
    let result = match cmd {
        Cmd::Robots => robots(&session, json_out).await,
        Cmd::Watch { robot, count, .. } => {
            watch(&session, robot.as_deref(), &kinds, *count, json_out).await
        }
        _ => Ok(()),
    };
    let _ = session.close().await;
    result
}

/// Every robot whose liveliness is seen, with its state.
async fn robots(session: &zenoh::Session, json_out: bool) -> Result<(), Failure> {
    let tokens = session
        .liveliness()
        .get(Leaf::Alive.of_all())
        .timeout(WAIT)
        .await
        .doing("asking for the robots' liveliness tokens")?;
    let mut ids = Vec::new();
    while let Ok(reply) = tokens.recv_async().await {
        if let Ok(s) = reply.result()
            && let Some(id) = keys::robot_of(s.key_expr().as_str())
        {
            ids.push(id.to_owned());
        }
    }
    ids.sort();
    ids.dedup();
    // Asked all at once: a robot that does not answer delays the table by
    // one timeout, not one each.
    let asks: Vec<_> = ids
        .into_iter()
        .map(|id| {
            let session = session.clone();
            tokio::spawn(async move {
                let s = state(&session, &id).await;
                (id, s)
            })
        })
        .collect();
    let mut rows = Vec::new();
    for ask in asks {
        if let Ok(row) = ask.await {
            rows.push(row);
        }
    }
    if json_out {
        let list: Vec<Value> = rows
            .iter()
            .map(|(id, s)| match s {
                Ok(s) => json!({"id": id, "online": true, "state": s}),
                Err(e) => json!({"id": id, "online": true, "state": null, "error": e}),
            })
            .collect();
        say!(
            "{}",
            serde_json::to_string_pretty(&json!({"robots": list})).map_err(anyhow::Error::from)?
        );
        return Ok(());
    }
    say!(
        "{:<16} {:<8} {:<10} {:<22} {:<8} {:<8} why",
        "robot",
        "presence",
        "motion",
        "position (m)",
        "goal",
        "sensors"
    );
    for (id, s) in rows {
        match s {
            Ok(s) => {
                let [x, y, z] = s.pose.position_m;
                let motion = serde_json::to_value(s.motion)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_owned))
                    .unwrap_or_default();
                let (sensors, why) = crate::robots::sensors_and_why(Some(&s));
                say!(
                    "{:<16} {:<8} {:<10} {:<22} {:<8} {sensors:<8} {why}",
                    id,
                    "online",
                    motion,
                    format!("{x:.3} {y:.3} {z:.3}"),
                    if s.goal.is_some() { "active" } else { "-" },
                );
            }
            Err(e) => say!("{id:<16} {:<8} ({e})", "online"),
        }
    }
    Ok(())
}

/// A robot's state, from its node's queryable.
async fn state(session: &zenoh::Session, id: &str) -> Result<RobotState, String> {
    let replies = session
        .get(keys::state(id))
        .timeout(WAIT)
        .await
        .doing_with(|| format!("querying {}", keys::state(id)))
        .map_err(|e| e.to_string())?;
    let reply = replies
        .recv_async()
        .await
        .map_err(|_| "no answer to the state query".to_owned())?;
    let sample = reply.result().map_err(|e| {
        format!(
            "the state query failed: {}",
            String::from_utf8_lossy(&e.payload().to_bytes())
        )
    })?;
    let s: RobotState = msg::decode(&sample.payload().to_bytes()).map_err(|e| e.to_string())?;
    if s.header.robot != id {
        return Err(format!(
            "its state says it is `{}`: refused",
            s.header.robot
        ));
    }
    Ok(s)
}

/// One event a robot published, in words and as JSON.
struct Event {
    t_s: f64,
    robot: String,
    kind: &'static str,
    words: String,
    message: Value,
}

/// Decodes a sample on `key`, refused unless its header names the robot of
/// the key (identity comes from the key).
fn decode(key: &str, payload: &[u8]) -> Result<Option<Event>, String> {
    let Some((id, leaf)) = Leaf::parse(key) else {
        return Ok(None);
    };
    let check = |robot: &str| {
        if robot == id {
            Ok(())
        } else {
            Err(format!(
                "a message on {key} says it is from `{robot}`: ignored"
            ))
        }
    };
    let ev = match leaf {
        Leaf::Command => {
            let c: CommandEvent = msg::decode(payload).map_err(|e| e.to_string())?;
            check(&c.header.robot)?;
            let r = &c.recognized;
            let name = r.label();
            Event {
                t_s: c.header.stamp_s,
                robot: id.to_owned(),
                kind: "command",
                words: format!(
                    "command={name} force_norm_n={:.2} force_rate_n_per_s={:.1}",
                    r.force_norm_n, r.force_rate_n_per_s
                ),
                message: serde_json::to_value(&c).map_err(|e| e.to_string())?,
            }
        }
        Leaf::Emergency => {
            let e: EmergencyEvent = msg::decode(payload).map_err(|e| e.to_string())?;
            check(&e.header.robot)?;
            let v = serde_json::to_value(&e).map_err(|e| e.to_string())?;
            Event {
                t_s: e.header.stamp_s,
                robot: id.to_owned(),
                kind: "emergency",
                words: format!(
                    "state={} cause={} detail={}",
                    v["state"].as_str().unwrap_or("?"),
                    v["cause"].as_str().unwrap_or("?"),
                    e.detail
                ),
                message: v,
            }
        }
        Leaf::GoalStatus => {
            let g: GoalStatus = msg::decode(payload).map_err(|e| e.to_string())?;
            check(&g.header.robot)?;
            let v = serde_json::to_value(&g).map_err(|e| e.to_string())?;
            Event {
                t_s: g.header.stamp_s,
                robot: id.to_owned(),
                kind: "goal",
                words: format!(
                    "goal_id={} state={}{}",
                    g.goal_id,
                    v["state"].as_str().unwrap_or("?"),
                    g.reason
                        .as_deref()
                        .map_or(String::new(), |r| format!(" reason={r}"))
                ),
                message: v,
            }
        }
        _ => return Ok(None),
    };
    Ok(Some(ev))
}

/// Live events until `count` were shown (or forever).
async fn watch(
    session: &zenoh::Session,
    robot: Option<&str>,
    kinds: &[String],
    count: Option<usize>,
    json_out: bool,
) -> Result<(), Failure> {
    if let Some(r) = robot {
        keys::check_id(r).map_err(|e| Failure::Usage(format!("`{r}`: {e}")))?;
    }
    let id = robot.unwrap_or("*");
    let wanted = |k: &str| kinds.is_empty() || kinds.iter().any(|w| w == k);
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<(String, Vec<u8>, bool)>();
    let mut subscribers = Vec::new();
    for (kind, leaf) in [
        ("command", Leaf::Command),
        ("emergency", Leaf::Emergency),
        ("goal", Leaf::GoalStatus),
    ] {
        if !wanted(kind) {
            continue;
        }
        let tx = tx.clone();
        let sub = session
            .declare_subscriber(leaf.of(id))
            .callback(move |s| {
                let _ = tx.send((
                    s.key_expr().to_string(),
                    s.payload().to_bytes().to_vec(),
                    true,
                ));
            })
            .await
            .doing("subscribing to the robots' events")?;
        subscribers.push(sub);
    }
    let mut presence = None;
    if wanted("presence") {
        let tx = tx.clone();
        presence = Some(
            session
                .liveliness()
                .declare_subscriber(Leaf::Alive.of(id))
                .callback(move |s| {
                    let _ = tx.send((
                        s.key_expr().to_string(),
                        Vec::new(),
                        s.kind() == SampleKind::Put,
                    ));
                })
                .await
                .doing("subscribing to the robots' liveliness")?,
        );
    }
    drop(tx);
    eprintln!("watching the robots' events over Zenoh");
    let mut seen = 0usize;
    while let Some((key, payload, put)) = rx.recv().await {
        let event = if matches!(Leaf::parse(&key), Some((_, Leaf::Alive))) {
            let Some(r) = keys::robot_of(&key) else {
                continue;
            };
            let online = if put { "online" } else { "offline" };
            Event {
                t_s: haptic_runtime::wall_clock_s(),
                robot: r.to_owned(),
                kind: "presence",
                words: online.into(),
                message: json!({"robot": r, "online": put}),
            }
        } else {
            match decode(&key, &payload) {
                Ok(Some(e)) => e,
                Ok(None) => continue,
                Err(why) => {
                    eprintln!("haptic: {why}");
                    continue;
                }
            }
        };
        if json_out {
            say!(
                "{}",
                json!({"kind": event.kind, "robot": event.robot, "message": event.message})
            );
        } else {
            say!(
                "{:>14.3}  {:<12} {:<9} {}",
                event.t_s,
                event.robot,
                event.kind,
                event.words
            );
        }
        seen += 1;
        if count.is_some_and(|c| seen >= c) {
            break;
        }
    }
    drop(subscribers);
    drop(presence);
    Ok(())
}
