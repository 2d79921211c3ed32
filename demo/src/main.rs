//! `haptic-demo`: the whole system on one machine, with simulated robots.

use anyhow::{Context, Result};
use clap::Parser;
use haptic_core::config::NodeConfig;
use haptic_demo::{DemoOptions, run};
use haptic_gateway::config::GatewayConfig;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// The haptic system on one machine: the gateway with its HTTP API and
/// simulated robot nodes (simulated armor and arm), joined by Zenoh over
/// loopback. Runs until Ctrl-C.
#[derive(Debug, Parser)]
#[command(
    version,
    after_help = "Examples:\n  haptic-demo --tour                       the tour, then keeps running (Ctrl-C stops it)\n  haptic-demo --robots 4 --data-dir demo   four robots, the history kept in ./demo\n  haptic-demo --foxglove 127.0.0.1:8765    the live Foxglove view too (open ws://127.0.0.1:8765 in Foxglove)\n  HAPTIC_TOKEN=secret haptic-demo          the API token from the environment"
)]
struct Cli {
    /// Play a scripted tour: a stroke that sends robot-1 to the other
    /// territory, a push it follows, a slap that stops it, a reset, and a
    /// stroke back.
    #[arg(long)]
    tour: bool,
    /// How many simulated robots.
    #[arg(long, default_value_t = 2, value_name = "N")]
    robots: usize,
    /// Where the HTTP API listens.
    #[arg(long, default_value = "127.0.0.1:8080", value_name = "ADDR")]
    http_listen: String,
    /// Serve the live Foxglove view on this address, such as
    /// 127.0.0.1:8765 (off by default).
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<String>,
    /// Publish each simulated robot's ROS 2 topics (rmw_zenoh's format, on
    /// the demo's Zenoh router; `[ros2]` of the node configuration).
    #[arg(long)]
    ros2: bool,
    /// Where the gateway's Zenoh router listens (connect Zenoh clients here,
    /// with the workstation's client file the demo prints). `tls/`: Zenoh
    /// over mutual TLS, the demo's own certificates; `tcp/`: in clear.
    #[arg(long, default_value = "tls/127.0.0.1:7447", value_name = "ENDPOINT")]
    zenoh_listen: String,
    /// Gateway configuration (TOML); the paper's two territories when omitted.
    #[arg(long, value_name = "FILE")]
    gateway_config: Option<PathBuf>,
    /// Robot node configuration (TOML); the paper's armor when omitted.
    #[arg(long, value_name = "FILE")]
    node_config: Option<PathBuf>,
    /// Keep the history and shared configuration here [default: a fresh
    /// temporary directory, removed at exit].
    #[arg(long, value_name = "DIR")]
    data_dir: Option<PathBuf>,
    /// The API token for write requests [default: $HAPTIC_TOKEN, else `demo`].
    #[arg(long, value_name = "TOKEN")]
    token: Option<String>,
}

fn main() -> ExitCode {
    haptic_runtime::init_logging("warn");
    match start(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn start(cli: Cli) -> Result<()> {
    haptic_gateway::config::check_listen(&cli.http_listen)
        .map_err(|m| anyhow::anyhow!("--http-listen: {m}"))?;
    let mut gateway = GatewayConfig::load(cli.gateway_config.as_deref())?;
    gateway.http.listen = cli.http_listen.clone();
    if let Some(addr) = &cli.foxglove {
        haptic_gateway::config::check_listen(addr)
            .map_err(|m| anyhow::anyhow!("--foxglove: {m}"))?;
        gateway.foxglove.listen = Some(addr.clone());
    }
    gateway.validate()?;
    let mut node = NodeConfig::load(cli.node_config.as_deref(), &[])?;
    node.ros2.enabled |= cli.ros2;
    node.validate()?;
    let temp;
    let data_dir = match &cli.data_dir {
        Some(d) => d.clone(),
        None => {
            temp = tempfile::tempdir().context("creating a temporary directory")?;
            temp.path().to_owned()
        }
    };
    let token = cli
        .token
        .clone()
        .or_else(|| std::env::var(&gateway.http.token_env).ok())
        .unwrap_or_else(|| "demo".into());
    let opts = DemoOptions {
        robots: cli.robots,
        gateway,
        node,
        zenoh_listen: cli.zenoh_listen.clone(),
        data_dir,
        token,
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let say = |line: String| {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{line}");
        let _ = out.flush();
    };
    rt.block_on(run(opts, cli.tour, say, haptic_runtime::shutdown_signal()))?;
    say("stopped".into());
    Ok(())
}
