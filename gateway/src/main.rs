//! `haptic-gateway`: the shared workspace brain.

use anyhow::{Context, Result};
use clap::Parser;
use haptic_gateway::config::GatewayConfig;
use haptic_gateway::runtime::{GatewayOptions, run};
use haptic_node::runtime::zenoh_config::ZenohArgs;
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
    let config = match &cli.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            GatewayConfig::from_toml(&text, &p.display().to_string())?
        }
        None => GatewayConfig::default(),
    };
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
    rt.block_on(run(opts, None, haptic_node::runtime::shutdown_signal()))?;
    Ok(())
}
