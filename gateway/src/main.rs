//! `haptic-gateway`: the shared workspace brain.

use anyhow::{Context, Result};
use clap::Parser;
use haptic_gateway::config::GatewayConfig;
use haptic_gateway::runtime::{GatewayOptions, run};
use haptic_node::runtime::zenoh_config::ZenohArgs;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// The haptic gateway: watches every robot node on Zenoh and turns their
/// gesture commands into goals in the shared workspace.
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    /// Gateway configuration (TOML); the paper's two territories when omitted.
    #[arg(long, short = 'c', value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where the HTTP API listens (overrides `http.listen`).
    #[arg(long, value_name = "ADDR")]
    http_listen: Option<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Where the gateway listens when neither `--listen` nor a Zenoh
/// configuration file says otherwise: loopback, the Zenoh default port.
const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

fn main() -> ExitCode {
    haptic_node::runtime::init_logging();
    match start(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn start(mut cli: Cli) -> Result<()> {
    let mut config = GatewayConfig::load(cli.config.as_deref())?;
    if let Some(addr) = &cli.http_listen {
        config.http.listen = addr.clone();
    }
    config.validate()?;
    if cli.zenoh.listen.is_empty() && cli.zenoh.config_file.is_none() {
        cli.zenoh.listen.push(DEFAULT_LISTEN.to_owned());
    }
    let opts = GatewayOptions {
        config,
        zenoh: cli.zenoh.to_config()?,
        token: None,
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel::<haptic_gateway::runtime::Running>();
    rt.spawn(async move {
        if let Ok(r) = ready_rx.await {
            // Where to look, on stdout (tests read the `HTTP API` line).
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "haptic-gateway ready");
            for line in haptic_gateway::demo::where_to_look(r.http_addr, &r.locators) {
                let _ = writeln!(out, "{line}");
            }
            let _ = out.flush();
        }
    });
    rt.block_on(run(
        opts,
        Some(ready_tx),
        haptic_node::runtime::shutdown_signal(),
    ))?;
    Ok(())
}
