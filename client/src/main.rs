//! `haptic`: the terminal client for workstations, over the gateway's HTTP
//! API, or over Zenoh directly (`--zenoh`, reading only: see [`zenoh`]),
//! with the proto's types (no hand-written JSON).
//!
//! Exit codes a script can use: 0 done, 1 refused by the gateway (a 4xx:
//! its problem is printed, with the field when it names one), 2 bad usage
//! (arguments, an unknown key or kind, the token file: nothing was asked),
//! 3 the gateway (or the Zenoh router) is unreachable, 4 the gateway failed
//! (a 5xx).

mod api;
mod config;
mod events;
mod foxglove;
mod robots;
mod workspace;
mod zenoh;

use api::Api;

use anyhow::Context;
use clap::{Parser, Subcommand};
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
    after_help = "Examples:\n  haptic robots\n  haptic watch robot-1 --kind command,emergency\n  haptic history --since 10m --json\n  haptic goal robot-1 territory-2 near\n  haptic reset robot-1 --reason \"checked the cell\"\n  haptic touch robot-1 stroke --from 0.01,0 --to -0.04,0\n  haptic config get workspace.territories\n  haptic config set node.recognition.emergency_force_n=30\n  haptic --zenoh tls/127.0.0.1:7447 --zenoh-config .../workstation.json5 robots   (the demo's)\n  haptic --zenoh tcp/router:7447 --zenoh-config workstation.json5 watch --kind command\n\nThe token (for goals, resets, touches, configuration) comes from --token-file or HAPTIC_TOKEN.\nOver Zenoh (--zenoh) only robots and watch (command, emergency, goal, presence) work: the rest is the gateway's.\nExit codes: 0 done, 1 refused (4xx), 2 usage (nothing asked), 3 unreachable, 4 gateway error (5xx)."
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
        /// A slower cruise speed, m/s (above 0; the gateway's goal speed
        /// caps it): to try a newly taught place. Any touch stops it.
        #[arg(long, value_name = "MPS")]
        max_speed: Option<f64>,
    },
    /// Save where a robot is as a territory's level (admin): push the robot
    /// there first (it follows), then teach. A new territory is created
    /// with it; an existing level is taught again.
    Teach {
        robot: String,
        territory: String,
        level: String,
        /// For a new level: the level it is farther from the person than
        /// (default: the new level is the nearest).
        #[arg(long, value_name = "LEVEL")]
        farther_than: Option<String>,
        /// Make it the territory's entry level.
        #[arg(long)]
        entry: bool,
    },
    /// The workspace (territories, levels, gesture actions) as a file.
    Workspace {
        #[command(subcommand)]
        op: WorkspaceOp,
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
    /// The gateway's Foxglove view for a Foxglove app on this machine:
    /// listens on loopback and passes each connection to the gateway with
    /// the token (a Foxglove app sends none). Runs until stopped.
    Foxglove {
        /// Where the app connects (loopback only: whoever connects reads
        /// with the token).
        #[arg(long, default_value = "127.0.0.1:8765")]
        listen: String,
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
enum WorkspaceOp {
    /// Write the workspace to FILE (JSON; `-` for stdout).
    Export { file: std::path::PathBuf },
    /// Replace the workspace with FILE's (admin), with the ETag of what was
    /// read; the rest of the configuration is left as it is.
    Import {
        file: std::path::PathBuf,
        /// Add this to every place's position, m (x,y,z): a twin cell
        /// whose robot stands elsewhere.
        #[arg(long, value_name = "X,Y,Z", value_parser = triple, allow_hyphen_values = true)]
        offset_m: Option<[f64; 3]>,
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

fn triple(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [x, y, z] = parts[..] else {
        return Err(format!("`{s}`: give x,y,z in metres, e.g. 0.5,0,0"));
    };
    let num = |v: &str| match v.trim().parse::<f64>() {
        Ok(n) if n.is_finite() && n.abs() <= 10.0 => Ok(n),
        Ok(n) => Err(format!("`{v}`: {n} is not within -10 to 10 m")),
        Err(e) => Err(format!("`{v}`: {e}")),
    };
    Ok([num(x)?, num(y)?, num(z)?])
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

impl From<haptic_runtime::zenoh::ZenohError> for Failure {
    fn from(e: haptic_runtime::zenoh::ZenohError) -> Failure {
        Failure::Unreachable(e.to_string())
    }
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

fn token(cli: &Cli) -> anyhow::Result<Option<String>> {
    if let Some(path) = &cli.token_file {
        let t = std::fs::read_to_string(path)
            .with_context(|| format!("reading the token file {}", path.display()))?;
        return Ok(Some(t.trim().to_owned()));
    }
    Ok(std::env::var("HAPTIC_TOKEN").ok().filter(|t| !t.is_empty()))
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
        Cmd::Robots => robots::robots(&api, cli.json).await,
        Cmd::History { since, robot, kind } => {
            events::history(&api, since, robot, kind, cli.json).await
        }
        Cmd::Watch { robot, kind, count } => {
            events::watch(&api, robot, kind, count, cli.json).await
        }
        Cmd::Goal {
            robot,
            territory,
            level,
            max_speed,
        } => robots::goal(&api, robot, territory, level, *max_speed, cli.json).await,
        Cmd::Teach {
            robot,
            territory,
            level,
            farther_than,
            entry,
        } => {
            let req = haptic_proto::api::PlaceRequest {
                robot: robot.clone(),
                territory: territory.clone(),
                level: level.clone(),
                farther_than: farther_than.clone(),
                entry: *entry,
            };
            workspace::teach(&api, &req, cli.json).await
        }
        Cmd::Workspace { op } => workspace::workspace(&api, op, cli.json).await,
        Cmd::Reset { robot, reason } => robots::reset(&api, robot, reason).await,
        Cmd::Touch { robot, kind } => robots::touch(&api, robot, kind).await,
        Cmd::Config { op } => config::config(&api, op, cli.json).await,
        Cmd::Foxglove { listen } => foxglove::foxglove(&api, listen, cli.json).await,
    }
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
