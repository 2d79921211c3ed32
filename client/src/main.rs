//! `haptic`: the terminal client for workstations, over the gateway's HTTP
//! API, or over Zenoh directly (`--zenoh`, reading only: see [`zenoh`]),
//! with the proto's types (no hand-written JSON).
//!
//! Exit codes a script can use: 0 done, 1 refused by the gateway (a 4xx:
//! its problem is printed, with the field when it names one), 2 bad usage
//! (arguments, an unknown key or kind, the token file: nothing was asked),
//! 3 the gateway (or the Zenoh router) is unreachable, 4 the gateway failed
//! (a 5xx).

mod zenoh;

use anyhow::{Context, anyhow};
use clap::{Parser, Subcommand};
use haptic_proto::api::{GoalRequest, Problem, ResetBody, RobotList, TouchBody};
use haptic_proto::config::SharedConfig;
use haptic_proto::events::{EventKind, StoredEvent};
use haptic_proto::touch::VirtualTouch;
use serde_json::Value;
use std::process::ExitCode;

/// A line on stdout (a closed pipe is not an error worth a panic).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($t)*);
    }};
}
pub(crate) use say;

#[derive(Debug, Parser)]
#[command(
    name = "haptic",
    version,
    about = "The haptic workstation client: robots, events, goals, resets, touches and the shared configuration, over the gateway's HTTP API (or, reading only, over Zenoh)",
    after_help = "Examples:\n  haptic robots\n  haptic watch robot-1 --kind command,emergency\n  haptic history --since 10m --json\n  haptic goal robot-1 territory-2 near\n  haptic reset robot-1 --reason \"checked the cell\"\n  haptic touch robot-1 stroke --from 0.01,0 --to -0.04,0\n  haptic config get workspace.territories\n  haptic config set node.recognition.emergency_force_n=30\n  haptic --zenoh tcp/127.0.0.1:7447 robots\n  haptic --zenoh tcp/router:7447 --zenoh-config workstation.json5 watch --kind command\n\nThe token (for goals, resets, touches, configuration) comes from --token-file or HAPTIC_TOKEN.\nOver Zenoh (--zenoh) only robots and watch (command, emergency, goal, presence) work: the rest is the gateway's.\nExit codes: 0 done, 1 refused (4xx), 2 usage (nothing asked), 3 unreachable, 4 gateway error (5xx)."
)]
struct Cli {
    /// The gateway's HTTP address.
    #[arg(long, default_value = "http://127.0.0.1:8080", global = true)]
    url: String,
    /// A file holding the API token (else HAPTIC_TOKEN).
    #[arg(long, global = true)]
    token_file: Option<std::path::PathBuf>,
    /// JSON out (one document, or one event a line) instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// Talk to the robots over Zenoh through this router endpoint (such as
    /// tcp/127.0.0.1:7447) instead of the gateway's HTTP API: robots and
    /// watch only.
    #[arg(long, global = true, value_name = "ENDPOINT", conflicts_with_all = ["url", "token_file"])]
    zenoh: Option<String>,
    /// The workstation's Zenoh client file (json5: credentials, TLS), with
    /// --zenoh.
    #[arg(long, global = true, value_name = "FILE", requires = "zenoh")]
    zenoh_config: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Cmd {
    /// Every robot: presence, territory, level, goal, emergency.
    Robots,
    /// Live events, as they happen (Ctrl-C to stop).
    Watch {
        /// Only this robot's.
        robot: Option<String>,
        /// Only these kinds (comma-separated: command,emergency,goal,...).
        #[arg(long, value_delimiter = ',')]
        kind: Vec<String>,
        /// Stop after this many events.
        #[arg(long)]
        count: Option<usize>,
    },
    /// Stored events: the last `--since` (e.g. 90s, 10m, 2h, 1d).
    History {
        #[arg(long, default_value = "10m")]
        since: String,
        /// Only this robot's.
        #[arg(long)]
        robot: Option<String>,
        /// Only these kinds (comma-separated: command,goal,...).
        #[arg(long, value_delimiter = ',')]
        kind: Vec<String>,
    },
    /// Send a robot to a territory's level (default: its entry level).
    Goal {
        robot: String,
        territory: String,
        level: Option<String>,
    },
    /// Reset a robot's latched emergency stop.
    Reset {
        robot: String,
        #[arg(long)]
        reason: String,
    },
    /// A virtual touch on a simulated robot.
    Touch {
        robot: String,
        #[command(subcommand)]
        kind: TouchKind,
    },
    /// The shared configuration.
    Config {
        #[command(subcommand)]
        op: ConfigOp,
    },
}

#[derive(Debug, Subcommand)]
enum TouchKind {
    /// A stroke on the gesture area, in its (u, v) coordinates, m.
    Stroke {
        #[arg(long, value_parser = pair, allow_hyphen_values = true)]
        from: [f64; 2],
        #[arg(long, value_parser = pair, allow_hyphen_values = true)]
        to: [f64; 2],
        /// Normal force, N.
        #[arg(long, default_value_t = 2.5)]
        force: f64,
    },
}

#[derive(Debug, Subcommand)]
enum ConfigOp {
    /// Print it, or one dotted key of it (workspace.territories, node.recognition.stroke).
    Get { key: Option<String> },
    /// Change keys (KEY=VALUE, VALUE as JSON, or a plain string), with the
    /// ETag of what was read: nothing is lost to a concurrent change.
    Set {
        #[arg(required = true, value_parser = assignment)]
        assignments: Vec<(String, String)>,
    },
}

fn pair(s: &str) -> Result<[f64; 2], String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("`{s}`: give u,v in metres, e.g. 0.01,0"))?;
    let num = |x: &str| {
        x.trim()
            .parse::<f64>()
            .map_err(|e| format!("`{x}`: {e}"))
            .and_then(|v| {
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(format!("`{x}` is not finite"))
                }
            })
    };
    Ok([num(a)?, num(b)?])
}

fn assignment(s: &str) -> Result<(String, String), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: give KEY=VALUE"))?;
    if k.is_empty() {
        return Err(format!("`{s}`: the key is empty"));
    }
    Ok((k.to_owned(), v.to_owned()))
}

/// How a command failed, and so the exit code.
#[derive(Debug, thiserror::Error)]
pub(crate) enum Failure {
    /// Bad usage found before asking the gateway (exit 2, as clap's).
    #[error("{0}")]
    Usage(String),
    #[error("{0}")]
    Refused(String),
    #[error("{0}")]
    Unreachable(String),
    #[error("{0}")]
    Gateway(String),
    #[error(transparent)]
    Other(#[from] anyhow::Error),
}

impl Failure {
    fn code(&self) -> u8 {
        match self {
            Failure::Usage(_) => 2,
            Failure::Refused(_) => 1,
            Failure::Other(_) => 2,
            Failure::Unreachable(_) => 3,
            Failure::Gateway(_) => 4,
        }
    }
}

struct Api {
    http: reqwest::Client,
    base: String,
    token: Option<String>,
}

impl Api {
    fn unreachable(&self, e: reqwest::Error) -> Failure {
        Failure::Unreachable(format!("the gateway at {} is unreachable: {e}", self.base))
    }

    async fn send(&self, req: reqwest::RequestBuilder) -> Result<reqwest::Response, Failure> {
        let req = match &self.token {
            Some(t) => req.bearer_auth(t),
            None => req,
        };
        let r = req.send().await.map_err(|e| self.unreachable(e))?;
        let status = r.status();
        if status.is_success() {
            return Ok(r);
        }
        let text = r.text().await.unwrap_or_default();
        let why = match serde_json::from_str::<Problem>(&text) {
            Ok(p) => match &p.field {
                Some(f) if !f.is_empty() => {
                    format!("{} ({}): {f}: {}", p.title, p.status, p.detail)
                }
                _ => format!("{} ({}): {}", p.title, p.status, p.detail),
            },
            Err(_) => format!("HTTP {status}: {text}"),
        };
        Err(if status.is_server_error() {
            Failure::Gateway(why)
        } else {
            Failure::Refused(why)
        })
    }

    async fn get<T: serde::de::DeserializeOwned>(
        &self,
        path: &str,
    ) -> Result<(T, Option<String>), Failure> {
        let r = self
            .send(self.http.get(format!("{}{path}", self.base)))
            .await?;
        let etag = r
            .headers()
            .get("etag")
            .and_then(|v| v.to_str().ok())
            .map(str::to_owned);
        let body = r
            .json::<T>()
            .await
            .map_err(|e| Failure::Gateway(format!("{path}: an answer that is not ours: {e}")))?;
        Ok((body, etag))
    }

    async fn post<B: serde::Serialize>(&self, path: &str, body: &B) -> Result<Value, Failure> {
        let r = self
            .send(self.http.post(format!("{}{path}", self.base)).json(body))
            .await?;
        Ok(r.json::<Value>().await.unwrap_or(Value::Null))
    }
}

fn token(cli: &Cli) -> anyhow::Result<Option<String>> {
    if let Some(path) = &cli.token_file {
        let t = std::fs::read_to_string(path)
            .with_context(|| format!("reading the token file {}", path.display()))?;
        return Ok(Some(t.trim().to_owned()));
    }
    Ok(std::env::var("HAPTIC_TOKEN").ok().filter(|t| !t.is_empty()))
}

/// `90s`, `10m`, `2h`, `1d` in seconds.
fn duration_s(s: &str) -> Result<f64, String> {
    let (n, unit) = s.split_at(
        s.find(|c: char| !c.is_ascii_digit() && c != '.')
            .unwrap_or(s.len()),
    );
    let n: f64 = n
        .parse()
        .map_err(|_| format!("`{s}`: give a duration like 90s, 10m, 2h or 1d"))?;
    let k = match unit {
        "s" | "" => 1.0,
        "m" => 60.0,
        "h" => 3600.0,
        "d" => 86400.0,
        _ => return Err(format!("`{s}`: the unit is s, m, h or d")),
    };
    Ok(n * k)
}

fn kind_of(name: &str) -> Result<EventKind, Failure> {
    serde_json::from_value(Value::String(name.to_owned()))
        .map_err(|_| Failure::Usage(format!("`{name}` is not an event kind (command, emergency, goal, place, presence, reset, refusal, config, gap)")))
}

/// One event in words.
fn line(e: &StoredEvent) -> String {
    let detail = serde_json::to_value(&e.event)
        .ok()
        .and_then(|v| v.get("detail").cloned())
        .unwrap_or(Value::Null);
    let kind = serde_json::to_value(e.event.kind())
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default();
    let words = match &detail {
        Value::Object(m) => m
            .iter()
            .filter(|(k, _)| !["seq", "stamp_s"].contains(&k.as_str()))
            .map(|(k, v)| match v {
                Value::String(s) => format!("{k}={s}"),
                v => format!("{k}={v}"),
            })
            .collect::<Vec<_>>()
            .join(" "),
        _ => String::new(),
    };
    let robot = if e.robot.is_empty() { "-" } else { &e.robot };
    format!("{}  {robot:<12} {kind:<9} {words}", local_time(e.t_s))
}

/// A stamp as people read it: this machine's local time, to the
/// millisecond (`--json` keeps Unix seconds).
fn local_time(t_s: f64) -> String {
    let ms = (t_s * 1000.0).round();
    match chrono::DateTime::from_timestamp_millis(ms as i64) {
        Some(utc) if ms.is_finite() => utc
            .with_timezone(&chrono::Local)
            .format("%Y-%m-%d %H:%M:%S%.3f")
            .to_string(),
        _ => format!("{t_s:.3}"),
    }
}

async fn run(cli: Cli) -> Result<(), Failure> {
    if let Some(endpoint) = &cli.zenoh {
        return zenoh::run(
            &cli.command,
            endpoint,
            cli.zenoh_config.as_deref(),
            cli.json,
        )
        .await;
    }
    let api = Api {
        http: reqwest::Client::new(),
        base: cli.url.trim_end_matches('/').to_owned(),
        token: token(&cli)?,
    };
    match &cli.command {
        Cmd::Robots => {
            let (list, _) = api.get::<RobotList>("/api/v1/robots").await?;
            if cli.json {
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
        }
        Cmd::History { since, robot, kind } => {
            let since_s = duration_s(since).map_err(Failure::Usage)?;
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_err(|e| anyhow!(e))?
                .as_secs_f64();
            // Up to now: a busy gateway's new events do not keep the
            // paging going.
            let mut query = vec![
                ("since_s", format!("{}", (now - since_s).max(0.0))),
                ("until_s", format!("{now}")),
                ("limit", "1000".to_owned()),
            ];
            if let Some(r) = robot {
                query.push(("robot", r.clone()));
            }
            let kinds = kind
                .iter()
                .map(|k| kind_of(k))
                .collect::<Result<Vec<_>, _>>()?;
            // One kind is the gateway's filter; several are this side's
            // (over the same pages of every kind).
            if let [k] = kind.as_slice() {
                query.push(("kind", k.clone()));
            }
            let mut after: Option<i64> = None;
            loop {
                let mut q = query.clone();
                if let Some(a) = after {
                    q.push(("after_id", a.to_string()));
                }
                let qs: String = q
                    .iter()
                    .map(|(k, v)| format!("{k}={}", urlencode(v)))
                    .collect::<Vec<_>>()
                    .join("&");
                let (page, _) = api
                    .get::<haptic_proto::api::EventPage>(&format!("/api/v1/events?{qs}"))
                    .await?;
                for e in &page.events {
                    if kinds.is_empty() || kinds.contains(&e.event.kind()) {
                        print_event(e, cli.json)?;
                    }
                }
                match page.next_after_id {
                    Some(a) => after = Some(a),
                    None => break,
                }
            }
        }
        Cmd::Watch { robot, kind, count } => {
            let kinds = kind
                .iter()
                .map(|k| kind_of(k))
                .collect::<Result<Vec<_>, _>>()?;
            let mut r = api
                .send(api.http.get(format!("{}/api/v1/events/stream", api.base)))
                .await?;
            eprintln!("watching the events of {}", api.base);
            // Server-Sent Events: lines split on bytes (a character may span
            // two chunks), `data:` lines joined by newlines, the `event:`
            // name kept (the gateway says `lagged` when this client fell
            // behind and skipped events).
            let (mut buf, mut data, mut name, mut seen) =
                (Vec::<u8>::new(), String::new(), String::new(), 0usize);
            while let Some(chunk) = r.chunk().await.map_err(|e| api.unreachable(e))? {
                buf.extend_from_slice(&chunk);
                while let Some(i) = buf.iter().position(|b| *b == b'\n') {
                    let raw: Vec<u8> = buf.drain(..=i).collect();
                    let l = String::from_utf8_lossy(&raw[..i]);
                    let l = l.trim_end_matches('\r');
                    let field = |prefix: &str| {
                        l.strip_prefix(prefix)
                            .map(|v| v.strip_prefix(' ').unwrap_or(v).to_owned())
                    };
                    if let Some(d) = field("data:") {
                        if !data.is_empty() {
                            data.push('\n');
                        }
                        data.push_str(&d);
                    } else if let Some(n) = field("event:") {
                        name = n;
                    } else if l.is_empty() {
                        let text = std::mem::take(&mut data);
                        let kind = std::mem::take(&mut name);
                        if kind == "lagged" {
                            eprintln!(
                                "haptic: this client fell behind: events were skipped (see `haptic history`)"
                            );
                            continue;
                        }
                        if text.is_empty() {
                            continue;
                        }
                        let Ok(e) = serde_json::from_str::<StoredEvent>(&text) else {
                            continue;
                        };
                        let wanted = robot.as_ref().is_none_or(|r| &e.robot == r)
                            && (kinds.is_empty() || kinds.contains(&e.event.kind()));
                        if wanted {
                            print_event(&e, cli.json)?;
                            seen += 1;
                            if count.is_some_and(|c| seen >= c) {
                                return Ok(());
                            }
                        }
                    }
                }
            }
            return Err(Failure::Unreachable(
                "the gateway closed the event stream".into(),
            ));
        }
        Cmd::Goal {
            robot,
            territory,
            level,
        } => {
            let level = match level {
                Some(l) => l.clone(),
                None => {
                    let (config, _) = api.get::<SharedConfig>("/api/v1/config").await?;
                    config
                        .workspace
                        .territories
                        .iter()
                        .find(|t| &t.name == territory)
                        .map(|t| t.entry_level.clone())
                        .ok_or_else(|| {
                            Failure::Refused(format!("no territory `{territory}` in the workspace"))
                        })?
                }
            };
            let body = GoalRequest {
                territory: territory.clone(),
                level: level.clone(),
                by: "haptic".into(),
            };
            let answer = api
                .post(&format!("/api/v1/robots/{}/goal", urlencode(robot)), &body)
                .await?;
            if cli.json {
                say!("{answer}");
            } else {
                say!(
                    "goal sent to {robot}: {territory}/{level} ({})",
                    answer["goal_id"].as_str().unwrap_or("?")
                );
            }
        }
        Cmd::Reset { robot, reason } => {
            let body = ResetBody {
                by: "haptic".into(),
                reason: reason.clone(),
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
        }
        Cmd::Touch { robot, kind } => {
            let TouchKind::Stroke { from, to, force } = kind;
            // Area coordinates to the armor frame, on the area's face.
            let (config, _) = api.get::<SharedConfig>("/api/v1/config").await?;
            let a = &config.node.recognition.definite_area;
            let v = cross(a.normal, a.u_axis);
            let at =
                |p: &[f64; 2]| [0, 1, 2].map(|i| a.center_m[i] + p[0] * a.u_axis[i] + p[1] * v[i]);
            let body = TouchBody {
                touch: VirtualTouch::stroke(at(from), at(to), *force),
            };
            api.post(&format!("/api/v1/robots/{}/touch", urlencode(robot)), &body)
                .await?;
            say!("{robot}: stroke sent");
        }
        Cmd::Config { op } => {
            match op {
                ConfigOp::Get { key } => {
                    let (config, etag) = api.get::<Value>("/api/v1/config").await?;
                    let shown = match key {
                        Some(k) => at_key(&config, k)
                            .ok_or_else(|| {
                                Failure::Usage(format!("no key `{k}` in the configuration"))
                            })?
                            .clone(),
                        None => config,
                    };
                    if !cli.json
                        && let Some(e) = etag
                    {
                        eprintln!("version {e}");
                    }
                    say!(
                        "{}",
                        serde_json::to_string_pretty(&shown).map_err(anyhow::Error::from)?
                    );
                }
                ConfigOp::Set { assignments } => {
                    let (mut config, etag) = api.get::<Value>("/api/v1/config").await?;
                    for (k, v) in assignments {
                        let value = serde_json::from_str::<Value>(v)
                            .unwrap_or_else(|_| Value::String(v.clone()));
                        let slot = at_key_mut(&mut config, k).ok_or_else(|| {
                            Failure::Usage(format!("no key `{k}` in the configuration"))
                        })?;
                        *slot = value;
                    }
                    // Typed here first: a value of the wrong type is named
                    // before anything is sent.
                    let typed: SharedConfig = serde_json::from_value(config)
                        .map_err(|e| Failure::Usage(format!("not a configuration: {e}")))?;
                    let etag = etag.ok_or_else(|| {
                    Failure::Gateway("the gateway sent the configuration without its ETag: not writing blind".into())
                })?;
                    let req = api
                        .http
                        .put(format!("{}/api/v1/config", api.base))
                        .header("if-match", etag)
                        .json(&typed);
                    let r = api.send(req).await?;
                    let written: Value = r.json().await.unwrap_or(Value::Null);
                    if cli.json {
                        say!("{written}");
                    } else {
                        say!("configuration version {}", written["version"]);
                    }
                }
            }
        }
    }
    Ok(())
}

fn print_event(e: &StoredEvent, json: bool) -> Result<(), Failure> {
    if json {
        say!("{}", serde_json::to_string(e).map_err(anyhow::Error::from)?);
    } else {
        say!("{}", line(e));
    }
    Ok(())
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn at_key<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    key.split('.').try_fold(v, |v, k| match v {
        Value::Array(a) => a.get(k.parse::<usize>().ok()?),
        _ => v.get(k),
    })
}

fn at_key_mut<'a>(v: &'a mut Value, key: &str) -> Option<&'a mut Value> {
    key.split('.').try_fold(v, |v, k| match v {
        Value::Array(a) => a.get_mut(k.parse::<usize>().ok()?),
        _ => v.get_mut(k),
    })
}

fn urlencode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            b => format!("%{b:02X}"),
        })
        .collect()
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Multi-threaded: Zenoh refuses tokio's current-thread scheduler.
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("haptic: {e}");
            return ExitCode::from(4);
        }
    };
    match rt.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("haptic: {e}");
            ExitCode::from(e.code())
        }
    }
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
