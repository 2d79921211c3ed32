//! Standard Zenoh options for our binaries, turned into a `zenoh::Config`
//! in one place: loopback only and multicast scouting off unless asked.

use super::NodeError;
use std::path::PathBuf;

/// Zenoh command-line options.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Zenoh mode: peer, client or router.
    #[arg(long, value_name = "MODE")]
    pub mode: Option<String>,
    /// Endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on [default: tcp/127.0.0.1:0, loopback only] (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A Zenoh configuration file (json5); the options above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub config_file: Option<PathBuf>,
    /// Turn multicast scouting on (off by default).
    #[arg(long)]
    pub multicast_scouting: bool,
}

impl ZenohArgs {
    /// The Zenoh configuration these options describe.
    pub fn to_config(&self) -> Result<zenoh::Config, NodeError> {
        let bad =
            |what: &str, e: &dyn std::fmt::Display| NodeError::Setup(format!("zenoh {what}: {e}"));
        let mut c = match &self.config_file {
            Some(p) => zenoh::Config::from_file(p)
                .map_err(|e| bad(&format!("configuration {}", p.display()), &e))?,
            None => zenoh::Config::default(),
        };
        let mut set = |key: &str, value: serde_json::Value| {
            c.insert_json5(key, &value.to_string())
                .map_err(|e| bad(key, &e))
        };
        if let Some(mode) = &self.mode {
            set("mode", serde_json::json!(mode))?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", serde_json::json!(self.connect))?;
        }
        if !self.listen.is_empty() {
            set("listen/endpoints", serde_json::json!(self.listen))?;
        } else if self.config_file.is_none() {
            set("listen/endpoints", serde_json::json!(["tcp/127.0.0.1:0"]))?;
        }
        if self.multicast_scouting || self.config_file.is_none() {
            set(
                "scouting/multicast/enabled",
                serde_json::json!(self.multicast_scouting),
            )?;
        }
        Ok(c)
    }
}
