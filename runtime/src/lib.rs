//! What every haptic binary needs around its work, in one place: the Zenoh
//! session's options from the command line ([`zenoh`]), logging
//! ([`init_logging`]), the shutdown signal ([`shutdown_signal`]) and the
//! wall clock ([`wall_clock_s`]). The node, the gateway and the demo use
//! these; the pure crates (`haptic-proto`, `haptic-core`) never do.

pub mod acl;
pub mod http_head;
pub mod ros2;
pub mod throttle;
pub mod zenoh;

pub use throttle::Throttle;

use std::io::IsTerminal;
use std::time::{SystemTime, UNIX_EPOCH};

/// Logs to stderr, filtered by `RUST_LOG`, else by `default` (`info`,
/// `warn`, ...). Colours only when stderr is a terminal: a redirected log
/// has no escape codes.
pub fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    // Zenoh's own notes (session ids, each retried link) are for debugging
    // Zenoh: its errors are ours to report, once, in our words.
    let filter = match std::env::var("RUST_LOG") {
        Ok(_) => filter,
        Err(_) => filter.add_directive("zenoh=error".parse().unwrap_or_else(|_| {
            tracing_subscriber::filter::Directive::from(tracing::Level::ERROR)
        })),
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(filter)
        .init();
}

/// Resolves on Ctrl-C or SIGTERM: what the binaries pass as `shutdown`.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    tracing::info!("stopping");
}

/// An error and its causes on one line: `writing x: No space left on
/// device`. (Each error says only what it adds: its cause is its source.)
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let more = c.to_string();
        if !text.ends_with(&more) {
            text.push_str(": ");
            text.push_str(&more);
        }
        cause = c.source();
    }
    text
}

/// Wall-clock time, seconds since the Unix epoch: the stamp of events.
pub fn wall_clock_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Raises this process's limit of open files to its hard limit (at most
/// 65 536): a gateway's clients (streams, idle sockets) and its Zenoh
/// session share it, and the usual soft limit (1 024) is far below what
/// the connection caps allow. The limit now.
pub fn raise_open_files_limit() -> Option<u64> {
    use rustix::process::{Resource, getrlimit, setrlimit};
    let mut limit = getrlimit(Resource::Nofile);
    let hard = limit.maximum.unwrap_or(65_536).min(65_536);
    if limit.current.is_some_and(|c| c < hard) {
        limit.current = Some(hard);
        if setrlimit(Resource::Nofile, limit).is_err() {
            return getrlimit(Resource::Nofile).current;
        }
    }
    getrlimit(Resource::Nofile).current
}
