//! Standard Zenoh options for our binaries, turned into a `zenoh::Config`
//! in one place: loopback only and multicast scouting off unless asked.
//! Every option is checked here, so that a mistake is one clear line
//! naming the option, not a dump of Zenoh's configuration internals.

use haptic_proto::keys::Delivery;
use std::path::PathBuf;
use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};

/// A Zenoh option that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ZenohArgsError {
    #[error("--{option} `{value}`: {why}")]
    Option {
        option: &'static str,
        value: String,
        why: String,
    },
    #[error("zenoh configuration {path}: {why}")]
    File { path: String, why: String },
}

/// Zenoh command-line options.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Zenoh mode: peer, client or router.
    #[arg(long, value_name = "MODE")]
    pub mode: Option<String>,
    /// Endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable) [default:
    /// loopback only, see the program's description].
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A Zenoh configuration file (json5); the options above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub config_file: Option<PathBuf>,
    /// Turn multicast scouting on (off by default).
    #[arg(long)]
    pub multicast_scouting: bool,
}

/// `cmd` with the `--listen` help saying its default, `endpoint`.
pub fn default_listen_help(cmd: clap::Command, endpoint: &str) -> clap::Command {
    cmd.mut_arg("listen", |a| {
        a.help(format!(
            "Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable) [default: {endpoint}]"
        ))
    })
}

/// The transports this build of Zenoh has (the `transport_*` features of
/// the workspace's `zenoh` dependency: a test checks they agree).
const TRANSPORTS: &[&str] = &["tcp", "tls"];

/// Checks one endpoint: `tcp/<host>:<port>` (or `tls/`), with an optional
/// `#config`.
fn check_endpoint(option: &'static str, value: &str) -> Result<(), ZenohArgsError> {
    let bad = |why: String| ZenohArgsError::Option {
        option,
        value: value.to_owned(),
        why,
    };
    let Some((proto, rest)) = value.split_once('/') else {
        return Err(bad(format!(
            "an endpoint is <transport>/<host>:<port>, e.g. tcp/{value}"
        )));
    };
    if !TRANSPORTS.contains(&proto) {
        return Err(bad(format!(
            "transport `{proto}` is not built in (built in: {})",
            TRANSPORTS.join(", ")
        )));
    }
    let addr = rest.split(['#', '?']).next().unwrap_or("");
    let port = addr.rsplit_once(':').map(|(_, p)| p);
    if port.is_none_or(|p| p.parse::<u16>().is_err()) {
        return Err(bad("the address needs a port: <host>:<port>".into()));
    }
    Ok(())
}

impl ZenohArgs {
    /// The Zenoh configuration these options describe. Without `--listen`
    /// and without a configuration file, the session listens on
    /// `default_listen` (loopback).
    pub fn to_config(&self, default_listen: &str) -> Result<zenoh::Config, ZenohArgsError> {
        if let Some(mode) = &self.mode
            && !["peer", "client", "router"].contains(&mode.as_str())
        {
            return Err(ZenohArgsError::Option {
                option: "mode",
                value: mode.clone(),
                why: "must be peer, client or router".into(),
            });
        }
        for e in &self.connect {
            check_endpoint("connect", e)?;
        }
        for e in &self.listen {
            check_endpoint("listen", e)?;
        }
        let mut c = match &self.config_file {
            Some(p) => zenoh::Config::from_file(p).map_err(|e| ZenohArgsError::File {
                path: p.display().to_string(),
                why: first_line(&e.to_string()),
            })?,
            None => zenoh::Config::default(),
        };
        let mut set = |key: &'static str, value: serde_json::Value| {
            c.insert_json5(key, &value.to_string())
                .map_err(|e| ZenohArgsError::Option {
                    option: key,
                    value: value.to_string(),
                    why: first_line(&e.to_string()),
                })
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
            set("listen/endpoints", serde_json::json!([default_listen]))?;
        }
        if self.multicast_scouting || self.config_file.is_none() {
            set(
                "scouting/multicast/enabled",
                serde_json::json!(self.multicast_scouting),
            )?;
        }
        log_certificates(&certificates(&c));
        Ok(c)
    }
}

/// How often a running process looks at its certificates again.
pub const CERTIFICATES_EVERY: std::time::Duration = std::time::Duration::from_secs(6 * 3600);

/// This session's certificate files (`transport/link/tls`'s connect and
/// listen certificates): the key and the path of each.
fn certificates(c: &zenoh::Config) -> Vec<(&'static str, String)> {
    ["connect_certificate", "listen_certificate"]
        .into_iter()
        .filter_map(|key| {
            let json = c.get_json(&format!("transport/link/tls/{key}")).ok()?;
            let path = serde_json::from_str::<Option<String>>(&json).ok()??;
            Some((key, path))
        })
        .collect()
}

/// What to log of the certificate in the file at `path` (read as `pem`)
/// at `now`: an error when it has expired or is not valid yet (a peer
/// refuses it at the handshake), a warning when it expires within
/// [`crate::acl::tls::WARN_DAYS`], nothing when it is good.
fn certificate_line(
    key: &str,
    path: &str,
    pem: std::io::Result<Vec<u8>>,
    now: std::time::SystemTime,
) -> Option<(tracing::Level, String)> {
    use crate::acl::tls::{Standing, read_validity};
    let validity = pem
        .map_err(|e| e.to_string())
        .and_then(|pem| read_validity(&pem, path).map_err(|e| e.to_string()));
    let v = match validity {
        Ok(v) => v,
        Err(e) => return Some((tracing::Level::ERROR, format!("TLS {key} {path}: {e}"))),
    };
    let days = |d: std::time::Duration| d.as_secs_f64() / 86_400.0;
    let renew = format!(
        "renew it: haptic-gateway renew-certificate --out <cell directory> {}",
        v.common_name
    );
    match v.at(now) {
        Standing::Expired(ago) => Some((
            tracing::Level::ERROR,
            format!(
                "TLS certificate {path} (`{}`) expired {:.1} days ago: every peer refuses it at the handshake (links already open stay up until they close); {renew}",
                v.common_name,
                days(ago)
            ),
        )),
        Standing::NotYetValid(until) => Some((
            tracing::Level::ERROR,
            format!(
                "TLS certificate {path} (`{}`) is valid only in {:.1} days (is this clock right?): every peer refuses it at the handshake",
                v.common_name,
                days(until)
            ),
        )),
        Standing::ExpiresSoon(left) => Some((
            tracing::Level::WARN,
            format!(
                "TLS certificate {path} (`{}`) expires in {:.1} days; {renew}",
                v.common_name,
                days(left)
            ),
        )),
        Standing::Valid => None,
    }
}

/// Logs this session's certificates that are not good now (see
/// [`certificate_line`]). The session is opened anyway (it keeps
/// retrying: the node's safety reflex needs no network). On the refused
/// side Zenoh logs only a timeout, so this is the line that says why.
fn log_certificates(files: &[(&'static str, String)]) {
    for (key, path) in files {
        match certificate_line(key, path, std::fs::read(path), std::time::SystemTime::now()) {
            Some((tracing::Level::ERROR, line)) => tracing::error!("{line}"),
            Some((_, line)) => tracing::warn!("{line}"),
            None => {}
        }
    }
}

/// Looks at the certificates of `config` again every
/// [`CERTIFICATES_EVERY`] while the process runs (they are logged when the
/// configuration is made, see [`ZenohArgs::to_config`]): one that expires
/// while the process runs is said before and when it does, and the links
/// that reconnect after it fail. Dropping the guard stops it.
pub fn watch_certificates(config: &zenoh::Config) -> CertificateWatch {
    let files = certificates(config);
    if files.is_empty() {
        return CertificateWatch(None);
    }
    CertificateWatch(Some(tokio::spawn(async move {
        let mut every = tokio::time::interval(CERTIFICATES_EVERY);
        every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        // The first tick is now: logged already.
        every.tick().await;
        loop {
            every.tick().await;
            log_certificates(&files);
        }
    })))
}

/// The task of [`watch_certificates`], stopped when dropped.
#[derive(Debug)]
pub struct CertificateWatch(Option<tokio::task::JoinHandle<()>>);

impl Drop for CertificateWatch {
    fn drop(&mut self) {
        if let Some(t) = self.0.take() {
            t.abort();
        }
    }
}

/// Runs a Zenoh router with `config` until `shutdown`: one of a cell's
/// routers on a host with no `zenohd` (`haptic-gateway router`). `ready`
/// is told its id and where it listens once it does. A configuration whose
/// mode is not `router` is refused, naming the mode.
pub async fn router(
    config: zenoh::Config,
    ready: impl FnOnce(String, Vec<String>),
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), ZenohError> {
    let mode = config.get_json("mode").unwrap_or_default();
    if mode.trim_matches('"') != "router" {
        return Err(ZenohError {
            doing: "starting a router".into(),
            why: format!(
                "the configuration's mode is {mode}: a router's is \"router\" \
                 (the provisioned router.json5, or --mode router)"
            ),
        });
    }
    let _certificates = watch_certificates(&config);
    let session = zenoh::open(config).await.doing("opening the router")?;
    let locators = session.info().locators().await;
    ready(
        session.info().zid().await.to_string(),
        locators.iter().map(|l| l.to_string()).collect(),
    );
    shutdown.await;
    session.close().await.doing("closing the router")
}

/// The Zenoh settings of a delivery class: priority, congestion control,
/// express.
pub fn qos(d: Delivery) -> (Priority, CongestionControl, bool) {
    match d {
        Delivery::Safety => (Priority::RealTime, CongestionControl::Block, true),
        Delivery::Event => (Priority::InteractiveHigh, CongestionControl::Block, true),
        Delivery::Telemetry => (Priority::Data, CongestionControl::Drop, false),
    }
}

/// A publisher of JSON payloads on `key` with the settings of `delivery`.
pub async fn publisher(
    session: &Session,
    key: String,
    delivery: Delivery,
) -> zenoh::Result<Publisher<'static>> {
    let (priority, congestion, express) = qos(delivery);
    session
        .declare_publisher(key)
        .encoding(Encoding::APPLICATION_JSON)
        .priority(priority)
        .congestion_control(congestion)
        .express(express)
        .await
}

/// One JSON put on `key` with the settings of `delivery`.
pub async fn put(
    session: &Session,
    key: String,
    payload: Vec<u8>,
    delivery: Delivery,
) -> zenoh::Result<()> {
    let (priority, congestion, express) = qos(delivery);
    session
        .put(key, payload)
        .encoding(Encoding::APPLICATION_JSON)
        .priority(priority)
        .congestion_control(congestion)
        .express(express)
        .await
}

/// A Zenoh operation that failed: what we were doing (with the key or
/// topic) and Zenoh's reason, in words on one line (see [`tidy`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("zenoh: {doing}: {why}")]
pub struct ZenohError {
    /// What we were doing, e.g. `declaring the publisher on haptic/robot/r1/state`.
    pub doing: String,
    /// Zenoh's reason.
    pub why: String,
}

impl ZenohError {
    pub fn new(doing: impl Into<String>, e: &dyn std::fmt::Display) -> ZenohError {
        ZenohError {
            doing: doing.into(),
            why: tidy(e),
        }
    }
}

/// `.doing("opening the session")?` on anything Zenoh returns.
pub trait Doing<T> {
    /// The error, said as what failed while doing `what`.
    fn doing(self, what: impl Into<String>) -> Result<T, ZenohError>;
    /// The same, `what` computed only on an error (for puts on a hot path).
    fn doing_with(self, what: impl FnOnce() -> String) -> Result<T, ZenohError>;
}

impl<T, E: std::fmt::Display> Doing<T> for Result<T, E> {
    fn doing(self, what: impl Into<String>) -> Result<T, ZenohError> {
        self.map_err(|e| ZenohError::new(what, &e))
    }

    fn doing_with(self, what: impl FnOnce() -> String) -> Result<T, ZenohError> {
        self.map_err(|e| ZenohError::new(what(), &e))
    }
}

/// A Zenoh error in words: without the source locations of Zenoh's own
/// code it carries (` at /…/zenoh-link-tcp-1.10.2/src/unicast.rs:338.`),
/// and on one line.
pub fn tidy(e: &dyn std::fmt::Display) -> String {
    let text = first_line(&e.to_string());
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(i) = rest.find(" at /") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 4..];
        rest = match after.find(".rs:") {
            Some(j) => {
                let digits = after[j + 4..]
                    .find(|c: char| !c.is_ascii_digit())
                    .map_or(after.len(), |k| j + 4 + k);
                after[digits..]
                    .strip_prefix('.')
                    .unwrap_or(&after[digits..])
            }
            None => "",
        };
    }
    out.push_str(rest);
    out.replace(": [", ": ")
        .replace(" [", ": ")
        .replace(']', "")
        .trim()
        .to_owned()
}

/// Zenoh's errors can span lines (and name its internals); one line of it.
fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").trim().to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A certificate that is good at start and expires while the process
    /// runs is said on a later look: a warning within WARN_DAYS, an error
    /// once it has expired, naming the command that renews it.
    #[test]
    fn a_certificate_expiring_while_running_is_said_on_a_later_look() {
        use std::time::{Duration, SystemTime};
        let day = Duration::from_secs(86_400);
        let ca = crate::acl::tls::Authority::create(400).unwrap();
        let start = SystemTime::now();
        let cert = ca
            .issue_valid("arm-1", &[], start - day, start + 40 * day)
            .unwrap();
        let pem = || Ok(cert.certificate_pem.clone().into_bytes());
        let at = |t| certificate_line("connect_certificate", "arm-1.pem", pem(), t);
        assert_eq!(at(start), None, "good at start");
        let (level, line) = at(start + 15 * day).expect("said within WARN_DAYS");
        assert_eq!(level, tracing::Level::WARN);
        assert!(line.contains("expires in 25.0 days"), "{line}");
        let (level, line) = at(start + 41 * day).expect("said once expired");
        assert_eq!(level, tracing::Level::ERROR);
        assert!(line.contains("expired 1.0 days ago"), "{line}");
        assert!(
            line.contains("renew-certificate --out <cell directory> arm-1"),
            "{line}"
        );
        // The watch looks every few hours, well within the warning's
        // window: the warning comes before the end.
        assert!(CERTIFICATES_EVERY < Duration::from_secs(crate::acl::tls::WARN_DAYS * 86_400));
        let (level, line) = certificate_line(
            "listen_certificate",
            "gone.pem",
            Err(std::io::Error::from(std::io::ErrorKind::NotFound)),
            start,
        )
        .expect("a file that cannot be read is said");
        assert_eq!(level, tracing::Level::ERROR);
        assert!(
            line.starts_with("TLS listen_certificate gone.pem: "),
            "{line}"
        );
    }

    fn args(listen: &str) -> ZenohArgs {
        ZenohArgs {
            listen: vec![listen.into()],
            ..ZenohArgs::default()
        }
    }

    #[test]
    fn the_transports_accepted_are_the_ones_built_in() {
        let manifest = include_str!("../../Cargo.toml");
        let line = manifest
            .lines()
            .find(|l| l.starts_with("zenoh = "))
            .expect("the workspace's zenoh dependency");
        let built: Vec<&str> = line
            .split('"')
            .filter_map(|w| w.strip_prefix("transport_"))
            .collect();
        assert_eq!(built, TRANSPORTS, "{line}");
        args("tls/127.0.0.1:7447")
            .to_config("tcp/127.0.0.1:0")
            .unwrap();
    }

    #[test]
    fn endpoints_without_a_transport_or_port_are_one_clear_line() {
        let err = args("127.0.0.1:28447")
            .to_config("tcp/127.0.0.1:0")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "--listen `127.0.0.1:28447`: an endpoint is <transport>/<host>:<port>, e.g. tcp/127.0.0.1:28447"
        );
        let err = args("udp/127.0.0.1:1")
            .to_config("tcp/127.0.0.1:0")
            .unwrap_err()
            .to_string();
        assert!(err.contains("transport `udp` is not built in"), "{err}");
        let err = args("tcp/localhost")
            .to_config("tcp/127.0.0.1:0")
            .unwrap_err()
            .to_string();
        assert!(err.contains("needs a port"), "{err}");
        let bad_mode = ZenohArgs {
            mode: Some("server".into()),
            ..ZenohArgs::default()
        };
        assert!(
            bad_mode
                .to_config("tcp/127.0.0.1:0")
                .unwrap_err()
                .to_string()
                .starts_with("--mode `server`")
        );
    }

    #[test]
    fn zenoh_errors_lose_their_source_locations() {
        let raw = "Can not create a new TCP listener bound to tcp/127.0.0.1:17490: [127.0.0.1:17490: Address already in use (os error 98) at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-link-commons-1.10.2/src/tcp.rs:61.] at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-link-tcp-1.10.2/src/unicast.rs:338.";
        assert_eq!(
            tidy(&raw),
            "Can not create a new TCP listener bound to tcp/127.0.0.1:17490: 127.0.0.1:17490: Address already in use (os error 98)"
        );
    }

    #[test]
    fn a_zenoh_error_says_what_was_being_done_on_one_line() {
        let failed: Result<(), &str> =
            Err("Unable to connect to any of [tcp/127.0.0.1:9]!\n at /src/zenoh/src/net.rs:12.");
        let e = failed
            .doing_with(|| "declaring the token haptic/robot/r1/alive".into())
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "zenoh: declaring the token haptic/robot/r1/alive: Unable to connect to any of: tcp/127.0.0.1:9!"
        );
        let ok: Result<u8, &str> = Ok(7);
        assert_eq!(ok.doing("anything"), Ok(7));
    }

    #[test]
    fn good_options_make_a_config_with_loopback_by_default() {
        let c = ZenohArgs::default()
            .to_config("tcp/127.0.0.1:7447")
            .unwrap();
        let listen = c.get_json("listen/endpoints").unwrap();
        assert!(listen.contains("tcp/127.0.0.1:7447"), "{listen}");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        let c = args("tcp/127.0.0.1:0#iface=lo").to_config("x").unwrap();
        assert!(c.get_json("listen/endpoints").unwrap().contains("iface=lo"));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn a_router_runs_until_shutdown_and_a_client_configuration_is_refused() {
        let client = ZenohArgs {
            mode: Some("client".into()),
            ..args("tcp/127.0.0.1:0")
        };
        let e = router(client.to_config("x").unwrap(), |_, _| {}, async {})
            .await
            .unwrap_err();
        assert!(e.to_string().contains("mode is \"client\""), "{e}");
        let routed = ZenohArgs {
            mode: Some("router".into()),
            ..args("tcp/127.0.0.1:0")
        };
        let mut heard = Vec::new();
        router(routed.to_config("x").unwrap(), |_, at| heard = at, async {})
            .await
            .unwrap();
        assert!(heard[0].starts_with("tcp/127.0.0.1:"), "{heard:?}");
    }
}
