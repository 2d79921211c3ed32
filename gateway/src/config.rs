//! `config/gateway.toml`, typed and validated into the workspace.

use crate::workspace::{Level, Territory, Workspace};
use haptic_proto::msg::Pose;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatewayConfig {
    /// One key chunk: letters, digits, `_` and `-`. Nodes watch this
    /// gateway's liveliness as the deadman of the goals it sends.
    pub gateway_id: String,
    /// Cruise speed of the goals sent to robots, m/s.
    pub goal_speed_mps: f64,
    pub http: HttpConfig,
    pub history: HistoryConfig,
    /// Where the shared configuration (workspace and node settings) is kept
    /// once changed through the API; it overrides `workspace` below.
    pub config_store: String,
    pub workspace: WorkspaceConfig,
}

impl Default for GatewayConfig {
    fn default() -> Self {
        GatewayConfig {
            gateway_id: "gateway-1".into(),
            goal_speed_mps: 0.2,
            http: HttpConfig::default(),
            history: HistoryConfig::default(),
            config_store: "haptic-config.json".into(),
            workspace: WorkspaceConfig::default(),
        }
    }
}

/// The HTTP API.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HttpConfig {
    /// Address to bind; loopback by default.
    pub listen: String,
    /// The bearer token for write requests; when absent it is read from
    /// the variable named by `token_env`. Never logged.
    pub token: Option<String>,
    /// Environment variable holding the bearer token for write requests.
    pub token_env: String,
    /// Largest accepted request body, bytes.
    pub max_body_bytes: usize,
    /// Longest a request may take, s.
    pub request_timeout_s: f64,
}

impl Default for HttpConfig {
    fn default() -> Self {
        HttpConfig {
            listen: "127.0.0.1:8080".into(),
            token: None,
            token_env: "HAPTIC_TOKEN".into(),
            max_body_bytes: 64 * 1024,
            request_timeout_s: 10.0,
        }
    }
}

/// The event history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HistoryConfig {
    /// SQLite file; relative paths are relative to the working directory.
    pub database: String,
    /// Events older than this are deleted, days.
    pub retention_days: f64,
}

impl Default for HistoryConfig {
    fn default() -> Self {
        HistoryConfig {
            database: "haptic-history.sqlite".into(),
            retention_days: 30.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceConfig {
    pub territories: Vec<TerritoryConfig>,
}

impl Default for WorkspaceConfig {
    fn default() -> Self {
        // The paper's two territories: territory 1 on the right, 2 on the left.
        let territory = |name: &str, x: f64| TerritoryConfig {
            name: name.into(),
            entry_level: "home".into(),
            levels: [("far", 0.6), ("home", 0.4), ("near", 0.25)]
                .into_iter()
                .map(|(n, y)| LevelConfig {
                    name: n.into(),
                    position_m: [x, y, 0.3],
                    rpy_rad: [0.0; 3],
                })
                .collect(),
        };
        WorkspaceConfig {
            territories: vec![
                territory("territory-1", 0.3),
                territory("territory-2", -0.3),
            ],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerritoryConfig {
    pub name: String,
    /// The level a robot entering the territory goes to.
    pub entry_level: String,
    /// From the farthest from the person to the nearest.
    pub levels: Vec<LevelConfig>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelConfig {
    pub name: String,
    /// The armor frame's pose there, workspace frame.
    pub position_m: [f64; 3],
    #[serde(default)]
    pub rpy_rad: [f64; 3],
}

/// What is wrong with a gateway configuration.
#[derive(Debug, thiserror::Error)]
pub enum GatewayConfigError {
    /// The cause follows in the error's source chain.
    #[error("cannot read {path}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
}

impl GatewayConfig {
    /// The configuration in the TOML file at `path`, or the defaults (the
    /// paper's two territories) without one. Not validated yet.
    pub fn load(path: Option<&std::path::Path>) -> Result<GatewayConfig, GatewayConfigError> {
        let Some(p) = path else {
            return Ok(GatewayConfig::default());
        };
        let text = std::fs::read_to_string(p).map_err(|source| GatewayConfigError::Read {
            path: p.display().to_string(),
            source,
        })?;
        GatewayConfig::from_toml(&text, &p.display().to_string())
    }

    pub fn from_toml(text: &str, origin: &str) -> Result<GatewayConfig, GatewayConfigError> {
        toml::from_str(text).map_err(|e| GatewayConfigError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })
    }

    /// Checks everything and builds the workspace.
    pub fn validate(&self) -> Result<Workspace, GatewayConfigError> {
        let invalid = |field: &str, message: String| GatewayConfigError::Invalid {
            field: field.to_owned(),
            message,
        };
        haptic_proto::keys::check_id(&self.gateway_id)
            .map_err(|e| invalid("gateway_id", e.to_string()))?;
        if self.http.listen.parse::<std::net::SocketAddr>().is_err() {
            return Err(invalid(
                "http.listen",
                format!("`{}` is not an address:port", self.http.listen),
            ));
        }
        if self.http.max_body_bytes == 0 {
            return Err(invalid("http.max_body_bytes", "must be positive".into()));
        }
        if !(self.http.request_timeout_s.is_finite() && self.http.request_timeout_s > 0.0) {
            return Err(invalid("http.request_timeout_s", "must be positive".into()));
        }
        if !(self.history.retention_days.is_finite() && self.history.retention_days > 0.0) {
            return Err(invalid("history.retention_days", "must be positive".into()));
        }
        if !(self.goal_speed_mps.is_finite()
            && self.goal_speed_mps > 0.0
            && self.goal_speed_mps <= 0.25)
        {
            return Err(invalid(
                "goal_speed_mps",
                format!("must be in (0, 0.25] m/s, got {}", self.goal_speed_mps),
            ));
        }
        let mut territories = Vec::new();
        for (i, t) in self.workspace.territories.iter().enumerate() {
            let entry = t
                .levels
                .iter()
                .position(|l| l.name == t.entry_level)
                .ok_or_else(|| {
                    invalid(
                        &format!("workspace.territories[{i}].entry_level"),
                        format!(
                            "no level named `{}` in territory `{}`",
                            t.entry_level, t.name
                        ),
                    )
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
        Workspace::new(territories).map_err(|e| invalid("workspace.territories", e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_is_the_default_and_valid() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/gateway.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let cfg = GatewayConfig::from_toml(&text, path).unwrap();
        assert_eq!(cfg, GatewayConfig::default());
        let ws = cfg.validate().unwrap();
        assert_eq!(ws.territories()[0].name, "territory-2", "left first");
    }

    #[test]
    fn mistakes_are_named() {
        let err = GatewayConfig::from_toml("gateway_idd = \"x\"\n", "t").unwrap_err();
        assert!(err.to_string().contains("gateway_idd"), "{err}");
        let mut cfg = GatewayConfig::default();
        cfg.workspace.territories[1].entry_level = "kitchen".into();
        let err = cfg.validate().unwrap_err();
        assert!(
            err.to_string()
                .starts_with("workspace.territories[1].entry_level"),
            "{err}"
        );
        cfg = GatewayConfig::default();
        cfg.goal_speed_mps = 1.0;
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .starts_with("goal_speed_mps")
        );
    }
}
