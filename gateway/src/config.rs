//! `config/gateway.toml`, declared once (type, default, range, meaning)
//! and validated into the workspace.

use crate::workspace::Workspace;
use haptic_proto::config::WorkspaceConfig;
use haptic_proto::schema::{FieldProblem, above, any, chars, check_doc, range};

haptic_proto::section! {
    /// The gateway's configuration.
    pub struct GatewayConfig {
        /// One key chunk: A-Z a-z 0-9 _ -. Nodes watch this gateway's
        /// liveliness as the deadman of the goals it sends.
        pub gateway_id: String = "gateway-1".into(); chars(1, 64),
        /// Cruise speed of the goals sent to robots, m/s.
        pub goal_speed_mps: f64 = 0.2; above(0.0, 0.25)
            .because("0.25 m/s is the hand-guiding limit of ISO 10218-1"),
        /// How long a request to a robot (a reset, a configuration push)
        /// waits for its answer, s. The request expires on the robot half a
        /// second earlier, so that one answered "no answer" is never applied
        /// later.
        pub robot_answer_s: f64 = 3.0; range(0.6, 30.0),
        pub http: HttpConfig = HttpConfig::default(); any(),
        pub history: HistoryConfig = HistoryConfig::default(); any(),
        pub store: StoreConfig = StoreConfig::default(); any(),
        pub foxglove: FoxgloveConfig = FoxgloveConfig::default(); any(),
        pub ros2: GatewayRos2Config = GatewayRos2Config::default(); any(),
        /// Where the shared configuration (workspace and node settings) is
        /// kept once changed through the API; it overrides `workspace` below.
        pub config_store: String = "haptic-config.json".into(); chars(1, 4096),
        pub workspace: WorkspaceConfig = WorkspaceConfig::default(); any(),
    }
}

haptic_proto::section! {
    /// The HTTP API.
    pub struct HttpConfig {
        /// The IP address and port to bind, e.g. 127.0.0.1:8080 (loopback by
        /// default).
        pub listen: String = "127.0.0.1:8080".into(); chars(1, 64),
        /// The bearer token for write requests; when absent it is read from
        /// the variable named by `token_env`. Never logged.
        pub token: Option<String> = None; chars(1, 4096),
        /// Environment variable holding the bearer token for write requests.
        pub token_env: String = "HAPTIC_TOKEN".into(); chars(1, 256),
        /// People's own tokens, hashed, with their roles (viewer, operator,
        /// admin): `haptic-gateway token add NAME --role ROLE`. Read again
        /// every 0.25 s while the gateway runs: a change takes effect within
        /// a second. The single token above, when set, is an admin's named
        /// `admin`.
        pub tokens_file: Option<String> = None; chars(1, 4096),
        /// Requests without a token may read (the viewer role); false: every
        /// request but /healthz, /readyz, /metrics and the dashboard's files
        /// needs a token.
        pub anonymous_reads: bool = true; any(),
        /// Largest accepted request body, bytes.
        pub max_body_bytes: usize = 64 * 1024; range(1024.0, 16.0 * 1024.0 * 1024.0),
        /// Longest a request may take, s.
        pub request_timeout_s: f64 = 10.0; above(0.0, 300.0),
        /// A client must send its request's headers within this, s: also
        /// a kept-alive connection idle between requests is closed after it.
        pub header_read_timeout_s: f64 = 10.0; range(0.1, 300.0),
        /// HTTP connections open at once at most; one more closes the one
        /// idle longest (no request in progress), or, when every one is
        /// busy, is answered 503 and closed (idle sockets cannot use up the
        /// file descriptors the Zenoh session needs, nor keep a request
        /// out). Above `max_streams`: the rest is for
        /// requests, so that a goal or a reset finds a connection while
        /// every stream slot is taken (the gateway raises its open-files
        /// limit to the system's hard limit at start).
        pub max_connections: usize = 4096; range(2.0, 65_536.0),
        /// Event and live streams open at once at most (each holds its
        /// connection); one more is answered 503 with `Retry-After`.
        pub max_streams: usize = 512; range(1.0, 65_535.0),
        /// Streams open at once from one client address at most: one
        /// machine cannot take every slot.
        pub max_streams_per_client: usize = 32; range(1.0, 65_535.0),
        /// HTTPS: the certificate chain (PEM) the listener presents; with
        /// `tls_private_key`, the API is served over TLS only (for a
        /// listener that is not on loopback).
        pub tls_certificate: Option<String> = None; chars(1, 4096),
        /// HTTPS: its private key (PEM, PKCS#8, PKCS#1 or SEC1).
        pub tls_private_key: Option<String> = None; chars(1, 4096),
    }
}

haptic_proto::section! {
    /// The live Foxglove view (the Foxglove WebSocket protocol, read-only).
    pub struct FoxgloveConfig {
        /// The IP address and port of the Foxglove server, e.g.
        /// 127.0.0.1:8765 (port 0: any free one); absent: not served.
        /// Viewers also reach it through the HTTP listener at GET
        /// /api/v1/foxglove, with the token any read needs. Its own port
        /// has no authentication: an address that is not loopback needs
        /// `http.anonymous_reads` (anyone may read the same over HTTP
        /// then) and no HTTPS.
        pub listen: Option<String> = None; chars(1, 64),
    }
}

haptic_proto::section! {
    /// Goals for robots whose arm a ROS motion stack drives: each goal
    /// sent to one of them also goes out as a geometry_msgs/msg/PoseStamped
    /// on `/haptic/<robot id, every other character as _>/goal_pose`
    /// (rmw_zenoh's format, on the gateway's session).
    pub struct GatewayRos2Config {
        /// Their ids (at most 256).
        pub robots: Vec<String> = Vec::new(); chars(1, 64).items(0, 256),
        /// ROS_DOMAIN_ID, 0 to 232.
        pub domain_id: u32 = 0; range(0.0, 232.0),
        /// The frame the goals are in: the workspace frame's name in the
        /// robots' TF tree.
        pub frame_id: String = "world".into(); chars(1, 255),
    }
}

haptic_proto::section! {
    /// The event history.
    pub struct HistoryConfig {
        /// SQLite file; relative paths are relative to the working directory.
        pub database: String = "haptic-history.sqlite".into(); chars(1, 4096),
        /// Events older than this are deleted, days.
        pub retention_days: f64 = 30.0; above(0.0, 36_500.0),
    }
}

haptic_proto::section! {
    /// The store shared by the gateways of one cell (PostgreSQL). Without
    /// it the gateway is the cell's only one, always active.
    pub struct StoreConfig {
        /// A PostgreSQL URL, e.g. `postgresql://haptic@db-host:5432/haptic`:
        /// the gateways of the cell hold a lease in it, one active at a
        /// time, the others hot standbys. Absent: no shared store.
        pub postgres_url: Option<String> = None; chars(1, 4096),
        /// The cell's name in the store (several cells may share one).
        pub cell: String = "cell".into(); chars(1, 64).key_chars(),
        /// How long the active gateway's claim holds, s: a standby takes
        /// over at most this (plus `renew_s`) after the active gateway
        /// was lost.
        pub lease_s: f64 = 0.6; range(0.2, 30.0),
        /// How often the lease is renewed (and a standby tries to take it),
        /// s; at most a third of `lease_s`.
        pub renew_s: f64 = 0.1; range(0.02, 10.0),
    }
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
    #[error("{}", haptic_proto::schema::joined(.0))]
    Invalid(Vec<FieldProblem>),
}

/// Checks an HTTP listening address: an IP address and a port (host names
/// are not resolved, so that what is bound is what was written).
pub fn check_listen(addr: &str) -> Result<std::net::SocketAddr, String> {
    addr.parse().map_err(|_| {
        format!("`{addr}` is not an IP address and port such as 127.0.0.1:8080 (host names are not resolved)")
    })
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
        toml::from_str(text).map_err(|e: toml::de::Error| GatewayConfigError::Parse {
            origin: origin.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })
    }

    /// Checks everything and builds the workspace.
    pub fn validate(&self) -> Result<Workspace, GatewayConfigError> {
        let mut problems = Vec::new();
        check_doc(self, "", &mut problems);
        if let Err(e) = haptic_proto::keys::check_id(&self.gateway_id) {
            problems.push(FieldProblem {
                field: "gateway_id".into(),
                message: e.to_string(),
            });
        }
        if self.http.max_streams >= self.http.max_connections {
            problems.push(FieldProblem {
                field: "http.max_streams".into(),
                message: format!(
                    "{} leaves no connection for requests: keep it below http.max_connections ({})",
                    self.http.max_streams, self.http.max_connections
                ),
            });
        }
        if self.http.tls_certificate.is_some() != self.http.tls_private_key.is_some() {
            problems.push(FieldProblem {
                field: "http.tls_private_key".into(),
                message: "HTTPS needs both tls_certificate and tls_private_key".into(),
            });
        }
        if self.store.renew_s * 3.0 > self.store.lease_s {
            problems.push(FieldProblem {
                field: "store.renew_s".into(),
                message: format!(
                    "{} s is more than a third of store.lease_s ({} s): two renewals could be lost without losing the lease",
                    self.store.renew_s, self.store.lease_s
                ),
            });
        }
        if let Err(m) = check_listen(&self.http.listen) {
            problems.push(FieldProblem {
                field: "http.listen".into(),
                message: m,
            });
        }
        for (i, r) in self.ros2.robots.iter().enumerate() {
            if let Err(e) = haptic_proto::keys::check_id(r) {
                problems.push(FieldProblem {
                    field: format!("ros2.robots[{i}]"),
                    message: e.to_string(),
                });
            }
        }
        if let Some(addr) = &self.foxglove.listen {
            match check_listen(addr) {
                Err(m) => problems.push(FieldProblem {
                    field: "foxglove.listen".into(),
                    message: m,
                }),
                Ok(a) if !a.ip().is_loopback() && !self.http.anonymous_reads => {
                    problems.push(FieldProblem {
                        field: "foxglove.listen".into(),
                        message: format!(
                            "`{addr}` is not loopback, and the Foxglove server's own port has no \
                             authentication while http.anonymous_reads is false: serve it on \
                             127.0.0.1; viewers reach it through the HTTP listener \
                             (GET /api/v1/foxglove with a token, or `haptic foxglove`)"
                        ),
                    });
                }
                Ok(a) if !a.ip().is_loopback() && self.http.tls_certificate.is_some() => {
                    problems.push(FieldProblem {
                        field: "foxglove.listen".into(),
                        message: format!(
                            "`{addr}` is not loopback, and the Foxglove server's own port is not \
                             encrypted while the HTTP API is (https): serve it on 127.0.0.1; \
                             viewers reach it through the HTTPS listener (wss://.../api/v1/foxglove)"
                        ),
                    });
                }
                Ok(_) => {}
            }
        }
        if !problems.is_empty() {
            return Err(GatewayConfigError::Invalid(problems));
        }
        Workspace::from_config(&self.workspace).map_err(|p| GatewayConfigError::Invalid(vec![p]))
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
        cfg = GatewayConfig::default();
        cfg.foxglove.listen = Some("0.0.0.0:8765".into());
        cfg.validate().unwrap();
        cfg.http.anonymous_reads = false;
        let err = cfg.validate().unwrap_err().to_string();
        assert!(
            err.starts_with("foxglove.listen: `0.0.0.0:8765` is not loopback"),
            "{err}"
        );
        cfg.foxglove.listen = Some("127.0.0.1:8765".into());
        cfg.validate().unwrap();
        cfg.http.anonymous_reads = true;
        cfg.http.tls_certificate = Some("cert.pem".into());
        cfg.http.tls_private_key = Some("key.pem".into());
        cfg.validate().unwrap();
        cfg.foxglove.listen = Some("192.168.1.5:8765".into());
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains("not encrypted while the HTTP API is"), "{err}");
        cfg.http.tls_certificate = None;
        cfg.http.tls_private_key = None;
        cfg.foxglove.listen = Some("8765".into());
        let err = cfg.validate().unwrap_err().to_string();
        assert!(
            err.starts_with("foxglove.listen: `8765` is not an IP address"),
            "{err}"
        );
        cfg = GatewayConfig::default();
        cfg.http.listen = "localhost:8080".into();
        let err = cfg.validate().unwrap_err().to_string();
        assert!(
            err.starts_with("http.listen: `localhost:8080` is not an IP address"),
            "{err}"
        );
    }
}
