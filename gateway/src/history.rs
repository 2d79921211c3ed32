//! The event history in an embedded SQLite database: every presence change,
//! command, emergency, reset, goal and refusal, queryable across restarts.
//!
//! Each event is committed before it is announced on the live stream, so
//! an event a client has seen is never lost by a crash; its row id is the
//! stream's `id:` for resumption.

use crate::robots::HistoryEvent;
use rusqlite::{Connection, params};
use serde::Serialize;
use std::path::Path;

/// A stored event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StoredEvent {
    pub id: i64,
    pub robot: String,
    pub kind: String,
    pub t_s: f64,
    pub detail: serde_json::Value,
}

/// Which events to read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    pub robot: Option<String>,
    pub kind: Option<String>,
    pub since_s: Option<f64>,
    pub until_s: Option<f64>,
    /// Only events after this id (paging, resumption).
    pub after_id: Option<i64>,
    pub limit: usize,
}

#[derive(Debug, thiserror::Error)]
#[error("history database: {0}")]
pub struct HistoryError(#[from] rusqlite::Error);

#[derive(Debug)]
pub struct History {
    db: Connection,
}

impl History {
    /// Opens (or creates) the database at `path`; `:memory:` for none.
    pub fn open(path: &Path) -> Result<History, HistoryError> {
        let db = Connection::open(path)?;
        db.execute_batch(
            "PRAGMA journal_mode = WAL;
             PRAGMA synchronous = NORMAL;
             CREATE TABLE IF NOT EXISTS events (
                 id INTEGER PRIMARY KEY AUTOINCREMENT,
                 t_s REAL NOT NULL,
                 robot TEXT NOT NULL,
                 kind TEXT NOT NULL,
                 detail TEXT NOT NULL
             );
             CREATE INDEX IF NOT EXISTS events_robot_t ON events (robot, t_s);
             CREATE INDEX IF NOT EXISTS events_t ON events (t_s);",
        )?;
        Ok(History { db })
    }

    /// Stores an event and returns it with its id.
    pub fn append(&self, e: &HistoryEvent) -> Result<StoredEvent, HistoryError> {
        self.db
            .prepare_cached(
                "INSERT INTO events (t_s, robot, kind, detail) VALUES (?1, ?2, ?3, ?4)",
            )?
            .execute(params![
                e.t_s,
                e.robot,
                e.kind.as_str(),
                e.detail.to_string()
            ])?;
        Ok(StoredEvent {
            id: self.db.last_insert_rowid(),
            robot: e.robot.clone(),
            kind: e.kind.as_str().to_owned(),
            t_s: e.t_s,
            detail: e.detail.clone(),
        })
    }

    /// Events matching `f`, oldest first.
    pub fn query(&self, f: &Filter) -> Result<Vec<StoredEvent>, HistoryError> {
        let mut stmt = self.db.prepare_cached(
            "SELECT id, t_s, robot, kind, detail FROM events
             WHERE (?1 IS NULL OR robot = ?1) AND (?2 IS NULL OR kind = ?2)
               AND (?3 IS NULL OR t_s >= ?3) AND (?4 IS NULL OR t_s <= ?4)
               AND (?5 IS NULL OR id > ?5)
             ORDER BY id LIMIT ?6",
        )?;
        let rows = stmt.query_map(
            params![
                f.robot,
                f.kind,
                f.since_s,
                f.until_s,
                f.after_id,
                f.limit as i64
            ],
            |r| {
                let detail: String = r.get(4)?;
                Ok(StoredEvent {
                    id: r.get(0)?,
                    t_s: r.get(1)?,
                    robot: r.get(2)?,
                    kind: r.get(3)?,
                    detail: serde_json::from_str(&detail)
                        .unwrap_or(serde_json::Value::String(detail)),
                })
            },
        )?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// Deletes events older than `before_s`; returns how many.
    pub fn prune(&self, before_s: f64) -> Result<usize, HistoryError> {
        Ok(self
            .db
            .execute("DELETE FROM events WHERE t_s < ?1", params![before_s])?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::EventKind;

    fn ev(robot: &str, kind: EventKind, t: f64) -> HistoryEvent {
        HistoryEvent {
            robot: robot.into(),
            kind,
            t_s: t,
            detail: serde_json::json!({ "n": t }),
        }
    }

    #[test]
    fn events_survive_a_reopen_and_filter_and_page() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sqlite");
        {
            let h = History::open(&path).unwrap();
            for i in 0..10 {
                let robot = if i % 2 == 0 { "a" } else { "b" };
                let kind = if i < 5 {
                    EventKind::Command
                } else {
                    EventKind::Goal
                };
                h.append(&ev(robot, kind, f64::from(i))).unwrap();
            }
        }
        let h = History::open(&path).unwrap();
        let all = h
            .query(&Filter {
                limit: 100,
                ..Filter::default()
            })
            .unwrap();
        assert_eq!(all.len(), 10);
        assert_eq!(all[3].detail["n"], 3.0);
        let a_goals = h
            .query(&Filter {
                robot: Some("a".into()),
                kind: Some("goal".into()),
                limit: 100,
                ..Filter::default()
            })
            .unwrap();
        assert_eq!(
            a_goals.iter().map(|e| e.t_s).collect::<Vec<_>>(),
            [6.0, 8.0]
        );
        let page = h
            .query(&Filter {
                after_id: Some(all[7].id),
                limit: 5,
                ..Filter::default()
            })
            .unwrap();
        assert_eq!(page.len(), 2);
        let window = h
            .query(&Filter {
                since_s: Some(2.0),
                until_s: Some(4.0),
                limit: 100,
                ..Filter::default()
            })
            .unwrap();
        assert_eq!(window.len(), 3);
        assert_eq!(h.prune(5.0).unwrap(), 5);
        assert_eq!(
            h.query(&Filter {
                limit: 100,
                ..Filter::default()
            })
            .unwrap()
            .len(),
            5
        );
    }
}
