//! The event history: every presence change, command, emergency, reset,
//! goal and refusal, queryable across restarts, in one of two stores:
//!
//! - [`sqlite`]: an embedded SQLite database, the default (one gateway);
//! - [`postgres`]: PostgreSQL shared by the cell's gateways (`[store]
//!   postgres_url`): an event heard by both is kept once, and the ids come
//!   from the store, so a stream resumed on the other gateway with
//!   `Last-Event-ID` has no gap and no repeat.
//!
//! Both keep the same columns (`id, t_s, robot, kind, detail`) and announce
//! every event once, in id order; an event that cannot be stored is still
//! announced, without an id, and counted in [`Health::Failing`].

pub mod postgres;
pub mod sqlite;

use crate::robots::Record;
use haptic_proto::events::{EventDetail, EventKind, StoredEvent};
pub use sqlite::{WAL_LIMIT_BYTES, wal_path};
use std::path::Path;

/// Which events to read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    pub robot: Option<String>,
    pub kind: Option<EventKind>,
    pub since_s: Option<f64>,
    pub until_s: Option<f64>,
    /// Only events after this id (paging, resumption).
    pub after_id: Option<i64>,
    pub limit: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    #[error("history database {path}")]
    Sqlite {
        path: String,
        source: rusqlite::Error,
    },
    #[error(
        "history database {path} is damaged ({check}); it is left untouched: move it aside or restore it from a backup"
    )]
    Damaged { path: String, check: String },
    #[error("the history's reader is unavailable: {0}")]
    Unavailable(String),
    /// The shared store (its URL without the password, and why).
    #[error("the shared history: {0}")]
    Store(String),
}

/// Whether the last write worked.
#[derive(Debug, Clone, PartialEq)]
pub enum Health {
    Ok,
    /// Writes fail since `since_s`: `cause` says why; `missed` events were
    /// announced but not stored.
    Failing {
        since_s: f64,
        cause: String,
        missed: u64,
    },
}

impl Health {
    /// What `shared` says (a poisoned lock: failing, said so).
    fn of(shared: &std::sync::Mutex<Health>) -> Health {
        shared.lock().map(|h| h.clone()).unwrap_or(Health::Failing {
            since_s: 0.0,
            cause: "the history's state is poisoned".into(),
            missed: 0,
        })
    }
}

/// What the history announces: each event once, in id order.
pub type Announce = Box<dyn Fn(&StoredEvent) + Send>;

/// The history, in the store the configuration names.
#[derive(Debug)]
pub enum History {
    Sqlite(sqlite::Sqlite),
    Postgres(postgres::Postgres),
}

impl History {
    /// The embedded history: the SQLite database at `path`.
    pub fn open(path: &Path, announce: Announce) -> Result<History, HistoryError> {
        sqlite::Sqlite::open(path, announce).map(History::Sqlite)
    }

    /// Records an event: stored and announced in order. Never blocks.
    pub fn record(&self, r: Record) {
        match self {
            History::Sqlite(h) => h.record(r),
            History::Postgres(h) => h.record(r),
        }
    }

    /// Deletes events older than `before_s`.
    pub fn prune(&self, before_s: f64) {
        match self {
            History::Sqlite(h) => h.prune(before_s),
            History::Postgres(h) => h.prune(before_s),
        }
    }

    /// Whether the last write worked.
    pub fn health(&self) -> Health {
        match self {
            History::Sqlite(h) => h.health(),
            History::Postgres(h) => h.health(),
        }
    }

    /// Events matching `f`, oldest first.
    pub async fn query(&self, f: Filter) -> Result<Vec<StoredEvent>, HistoryError> {
        match self {
            History::Sqlite(h) => h.query(f).await,
            History::Postgres(h) => h.query(f).await,
        }
    }

    /// Stops once everything recorded so far is written (blocks: call it
    /// off the async workers).
    pub fn close(&self) {
        match self {
            History::Sqlite(h) => h.close(),
            History::Postgres(h) => h.close(),
        }
    }
}

/// Copies the SQLite history at `file` into the shared store `config`
/// names (`[store] postgres_url`, `cell`): how many events were read, how
/// many were new.
pub async fn import(
    config: &crate::config::GatewayConfig,
    file: &Path,
) -> Result<(u64, u64), HistoryError> {
    let Some(url) = &config.store.postgres_url else {
        return Err(HistoryError::Store(
            "the configuration has no `store.postgres_url`: there is no shared store to import into"
                .into(),
        ));
    };
    if !file.is_file() {
        return Err(HistoryError::Unavailable(format!(
            "{}: no such file",
            file.display()
        )));
    }
    let shared = postgres::Postgres::open(
        url,
        &config.store.cell,
        &config.gateway_id,
        Box::new(|_| {}),
    )
    .await?;
    let counts = shared.import(file).await;
    drop(shared);
    counts
}

/// An event from its `kind` and `detail` columns.
fn parse(kind: &str, detail: &str) -> Result<EventDetail, serde_json::Error> {
    let detail: serde_json::Value = serde_json::from_str(detail)?;
    serde_json::from_value(serde_json::json!({ "kind": kind, "detail": detail }))
}

/// The `kind` and `detail` columns of an event.
fn columns(e: &EventDetail) -> Result<(&'static str, String), serde_json::Error> {
    let v = serde_json::to_value(e)?;
    Ok((e.kind().as_str(), v["detail"].to_string()))
}
