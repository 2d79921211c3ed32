//! The history in an embedded SQLite database (one gateway: the default).
//!
//! One writer thread owns the writing connection: events are appended in
//! the order they are recorded and announced (to the event streams) in the
//! order of their ids, each once it is committed, so an event a client has
//! seen is never lost by a crash and its id resumes the stream. Reads go
//! through a second, read-only connection, off the async workers
//! ([`Sqlite::query`] runs on tokio's blocking pool).
//!
//! When a write fails (a full disk, a broken file), the history is
//! unhealthy ([`Sqlite::health`], which `/readyz` reports with the cause):
//! events are still announced, marked as not stored (no id), and counted;
//! once a write succeeds again a `gap` event records how many were missed
//! and when. The write-ahead log is checkpointed and kept under
//! [`WAL_LIMIT_BYTES`], so it cannot fill a small disk by itself.
//!
//! At start-up the file is checked (`PRAGMA quick_check`) before anything
//! is written to it: a damaged history is refused with its path and left
//! untouched.

use super::{Announce, Filter, Health, HistoryError, columns, parse};
use crate::robots::Record;
use haptic_proto::events::{EventDetail, EventKind, GapRecord, StoredEvent};
use rusqlite::{Connection, OpenFlags, params};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The write-ahead log is truncated to this size after a checkpoint.
pub const WAL_LIMIT_BYTES: i64 = 1 << 20;
/// How often a failing history retries (to record the gap), and how often
/// an idle one truncates its write-ahead log.
const RETRY: Duration = Duration::from_secs(1);
const CHECKPOINT: Duration = Duration::from_secs(30);

enum Job {
    Record(Box<Record>),
    Prune(f64),
    #[cfg(test)]
    Sql(String, std::sync::mpsc::Sender<()>),
}

/// The history: a writer thread and a reader.
#[derive(Debug)]
pub struct Sqlite {
    jobs: Mutex<Option<Sender<Job>>>,
    reader: Arc<Mutex<Connection>>,
    health: Arc<Mutex<Health>>,
    writer: Mutex<Option<JoinHandle<()>>>,
    path: String,
}

fn sqlite(path: &str) -> impl Fn(rusqlite::Error) -> HistoryError + '_ {
    move |source| HistoryError::Sqlite {
        path: path.to_owned(),
        source,
    }
}

impl Sqlite {
    /// Opens (or creates) the database at `path` and starts its writer;
    /// `announce` is called for every event as it is stored (or, while the
    /// history fails, as it would have been).
    pub fn open(path: &Path, announce: Announce) -> Result<Sqlite, HistoryError> {
        let shown = path.display().to_string();
        let err = sqlite(&shown);
        if path.exists() {
            check(path, &shown)?;
        }
        let db = Connection::open(path).map_err(&err)?;
        db.execute_batch(&format!(
            "PRAGMA journal_mode = WAL;
             PRAGMA synchronous = NORMAL;
             PRAGMA wal_autocheckpoint = 256;
             PRAGMA journal_size_limit = {WAL_LIMIT_BYTES};
             CREATE TABLE IF NOT EXISTS events (
                 id INTEGER PRIMARY KEY AUTOINCREMENT,
                 t_s REAL NOT NULL,
                 robot TEXT NOT NULL,
                 kind TEXT NOT NULL,
                 detail TEXT NOT NULL
             );
             CREATE INDEX IF NOT EXISTS events_robot_t ON events (robot, t_s);
             CREATE INDEX IF NOT EXISTS events_t ON events (t_s);"
        ))
        .map_err(&err)?;
        let reader = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(&err)?;
        let health = Arc::new(Mutex::new(Health::Ok));
        let (tx, rx) = channel();
        let writer = Writer {
            db,
            health: health.clone(),
            announce,
        };
        let thread = std::thread::Builder::new()
            .name("history".into())
            .spawn(move || writer.run(rx))
            .map_err(|e| HistoryError::Unavailable(e.to_string()))?;
        Ok(Sqlite {
            jobs: Mutex::new(Some(tx)),
            reader: Arc::new(Mutex::new(reader)),
            health,
            writer: Mutex::new(Some(thread)),
            path: shown.clone(),
        })
    }

    fn send(&self, job: Job) {
        if let Ok(jobs) = self.jobs.lock()
            && let Some(tx) = jobs.as_ref()
        {
            let _ = tx.send(job);
        }
    }

    /// Records an event: stored and announced by the writer, in order. Never
    /// blocks on the database.
    pub fn record(&self, r: Record) {
        self.send(Job::Record(Box::new(r)));
    }

    /// Deletes events older than `before_s` (on the writer).
    pub fn prune(&self, before_s: f64) {
        self.send(Job::Prune(before_s));
    }

    /// Whether the last write worked.
    pub fn health(&self) -> Health {
        Health::of(&self.health)
    }

    /// Events matching `f`, oldest first, read off the async workers.
    pub async fn query(&self, f: Filter) -> Result<Vec<StoredEvent>, HistoryError> {
        let reader = self.reader.clone();
        let path = self.path.clone();
        tokio::task::spawn_blocking(move || {
            let db = reader
                .lock()
                .map_err(|e| HistoryError::Unavailable(e.to_string()))?;
            read(&db, &f).map_err(sqlite(&path))
        })
        .await
        .map_err(|e| HistoryError::Unavailable(e.to_string()))?
    }

    /// Stops the writer once everything recorded so far is written.
    pub fn close(&self) {
        if let Ok(mut jobs) = self.jobs.lock() {
            jobs.take();
        }
        if let Some(t) = self.writer.lock().ok().and_then(|mut w| w.take()) {
            let _ = t.join();
        }
    }

    /// Runs `sql` on the writer, for tests (e.g. to fill the database up).
    #[cfg(test)]
    fn sql(&self, sql: &str) {
        let (tx, rx) = channel();
        self.send(Job::Sql(sql.into(), tx));
        let _ = rx.recv_timeout(Duration::from_secs(5));
    }
}

impl Drop for Sqlite {
    fn drop(&mut self) {
        self.close();
    }
}

/// `PRAGMA quick_check` on a read-only connection: nothing is written to a
/// file before it is known to be sound.
fn check(path: &Path, shown: &str) -> Result<(), HistoryError> {
    let damaged = |check: String| HistoryError::Damaged {
        path: shown.to_owned(),
        check,
    };
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)
        .map_err(|e| damaged(e.to_string()))?;
    let verdict: Result<Vec<String>, rusqlite::Error> = db
        .prepare("PRAGMA quick_check")
        .and_then(|mut s| s.query_map([], |r| r.get::<_, String>(0))?.collect());
    match verdict {
        Ok(lines) if lines.first().map(String::as_str) == Some("ok") => Ok(()),
        Ok(lines) => Err(damaged(
            lines.into_iter().take(3).collect::<Vec<_>>().join("; "),
        )),
        Err(e) => Err(damaged(e.to_string())),
    }
}

pub(super) fn read(db: &Connection, f: &Filter) -> Result<Vec<StoredEvent>, rusqlite::Error> {
    let mut stmt = db.prepare_cached(
        "SELECT id, t_s, robot, kind, detail FROM events
         WHERE (?1 IS NULL OR robot = ?1) AND (?2 IS NULL OR kind = ?2)
           AND (?3 IS NULL OR t_s >= ?3) AND (?4 IS NULL OR t_s <= ?4)
           AND (?5 IS NULL OR id > ?5)
         ORDER BY id LIMIT ?6",
    )?;
    let rows = stmt.query_map(
        params![
            f.robot,
            f.kind.map(EventKind::as_str),
            f.since_s,
            f.until_s,
            f.after_id,
            i64::try_from(f.limit).unwrap_or(i64::MAX)
        ],
        |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, f64>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
                r.get::<_, String>(4)?,
            ))
        },
    )?;
    let mut out = Vec::new();
    for row in rows {
        let (id, t_s, robot, kind, detail) = row?;
        match parse(&kind, &detail) {
            Ok(event) => out.push(StoredEvent {
                id: Some(id),
                robot,
                t_s,
                event,
            }),
            // A row this version cannot read is left in the file and
            // skipped here, with its id in the log.
            Err(e) => tracing::warn!(id, kind, "history row skipped: {e}"),
        }
    }
    Ok(out)
}

struct Writer {
    db: Connection,
    health: Arc<Mutex<Health>>,
    announce: Announce,
}

impl Writer {
    fn run(mut self, jobs: Receiver<Job>) {
        let mut last_checkpoint = Instant::now();
        loop {
            let job = match jobs.recv_timeout(RETRY) {
                Ok(job) => Some(job),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => break,
            };
            match job {
                Some(Job::Record(r)) => {
                    // Everything already waiting goes in the same
                    // transaction.
                    let mut batch = vec![*r];
                    while batch.len() < 512 {
                        match jobs.try_recv() {
                            Ok(Job::Record(r)) => batch.push(*r),
                            Ok(other) => {
                                self.write(batch);
                                batch = Vec::new();
                                self.other(other);
                                break;
                            }
                            Err(_) => break,
                        }
                    }
                    if !batch.is_empty() {
                        self.write(batch);
                    }
                }
                Some(other) => self.other(other),
                None => self.retry(),
            }
            if last_checkpoint.elapsed() >= CHECKPOINT {
                last_checkpoint = Instant::now();
                self.checkpoint();
            }
        }
        self.checkpoint();
    }

    fn other(&mut self, job: Job) {
        match job {
            Job::Record(r) => self.write(vec![*r]),
            Job::Prune(before_s) => {
                match self
                    .db
                    .execute("DELETE FROM events WHERE t_s < ?1", params![before_s])
                {
                    Ok(0) => {}
                    Ok(n) => tracing::info!(pruned = n, "old history events deleted"),
                    Err(e) => tracing::error!("pruning the history: {e}"),
                }
            }
            #[cfg(test)]
            Job::Sql(sql, done) => {
                let _ = self.db.execute_batch(&sql);
                let _ = done.send(());
            }
        }
    }

    /// Appends `batch` in one transaction and announces it; on failure
    /// announces it as not stored.
    fn write(&mut self, batch: Vec<Record>) {
        if matches!(self.health(), Health::Failing { .. }) && !self.recover() {
            self.unstored(batch, None);
            return;
        }
        match self.append(&batch) {
            Ok(stored) => {
                for e in &stored {
                    (self.announce)(e);
                }
            }
            Err(e) => self.unstored(batch, Some(e.to_string())),
        }
    }

    fn append(&mut self, batch: &[Record]) -> Result<Vec<StoredEvent>, rusqlite::Error> {
        let tx = self.db.transaction()?;
        let mut stored = Vec::with_capacity(batch.len());
        {
            let mut insert = tx.prepare_cached(
                "INSERT INTO events (t_s, robot, kind, detail) VALUES (?1, ?2, ?3, ?4)",
            )?;
            for r in batch {
                let (kind, detail) = columns(&r.event)
                    .map_err(|e| rusqlite::Error::ToSqlConversionFailure(Box::new(e)))?;
                insert.execute(params![r.t_s, r.robot, kind, detail])?;
                stored.push(StoredEvent {
                    id: Some(tx.last_insert_rowid()),
                    robot: r.robot.clone(),
                    t_s: r.t_s,
                    event: r.event.clone(),
                });
            }
        }
        tx.commit()?;
        Ok(stored)
    }

    fn health(&self) -> Health {
        self.health.lock().map(|h| h.clone()).unwrap_or(Health::Ok)
    }

    fn set_health(&self, h: Health) {
        if let Ok(mut g) = self.health.lock() {
            *g = h;
        }
    }

    /// Announces events that could not be stored, and counts them.
    fn unstored(&mut self, batch: Vec<Record>, cause: Option<String>) {
        let now = haptic_runtime::wall_clock_s();
        let mut h = self.health();
        match (&mut h, cause) {
            (Health::Failing { missed, .. }, _) => *missed += batch.len() as u64,
            (Health::Ok, cause) => {
                let cause = cause.unwrap_or_else(|| "unknown".into());
                tracing::error!(
                    "the history cannot be written: {cause}; events are streamed but not stored"
                );
                h = Health::Failing {
                    since_s: now,
                    cause,
                    missed: batch.len() as u64,
                };
            }
        }
        self.set_health(h);
        for r in batch {
            (self.announce)(&StoredEvent {
                id: None,
                robot: r.robot,
                t_s: r.t_s,
                event: r.event,
            });
        }
    }

    /// Tries to write the gap record of a failing history; true once it is
    /// healthy again.
    fn recover(&mut self) -> bool {
        let Health::Failing {
            since_s,
            cause,
            missed,
        } = self.health()
        else {
            return true;
        };
        let now = haptic_runtime::wall_clock_s();
        let gap = Record {
            robot: String::new(),
            t_s: now,
            event: EventDetail::Gap(GapRecord {
                missed,
                since_s,
                until_s: now,
                cause,
            }),
            origin: None,
        };
        match self.append(std::slice::from_ref(&gap)) {
            Ok(stored) => {
                self.set_health(Health::Ok);
                tracing::warn!(missed, "the history works again; the gap is recorded");
                for e in &stored {
                    (self.announce)(e);
                }
                self.checkpoint();
                true
            }
            Err(_) => false,
        }
    }

    fn retry(&mut self) {
        if matches!(self.health(), Health::Failing { .. }) {
            self.recover();
        }
    }

    /// Moves the write-ahead log into the database and truncates it.
    fn checkpoint(&mut self) {
        if let Err(e) = self.db.execute_batch("PRAGMA wal_checkpoint(TRUNCATE);") {
            tracing::debug!("checkpointing the history: {e}");
        }
    }
}

/// Where the write-ahead log of the database at `path` is.
pub fn wal_path(path: &Path) -> PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push("-wal");
    PathBuf::from(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_proto::Command;
    use haptic_proto::events::{CommandRecord, NodeStamp, Presence};
    use std::sync::mpsc;

    fn ev(robot: &str, kind: EventKind, t: f64) -> Record {
        let event = match kind {
            EventKind::Command => EventDetail::Command(CommandRecord {
                command: Command::MoveLeft,
                cause: None,
                gesture: None,
                node: NodeStamp {
                    seq: t as u64,
                    stamp_s: t,
                },
            }),
            _ => EventDetail::Presence(Presence { online: true }),
        };
        Record {
            robot: robot.into(),
            t_s: t,
            event,
            origin: None,
        }
    }

    /// A history whose announcements arrive on a channel.
    fn open(path: &Path) -> (Sqlite, mpsc::Receiver<StoredEvent>) {
        let (tx, rx) = mpsc::channel();
        let h = Sqlite::open(
            path,
            Box::new(move |e| {
                let _ = tx.send(e.clone());
            }),
        )
        .unwrap();
        (h, rx)
    }

    fn next(rx: &mpsc::Receiver<StoredEvent>) -> StoredEvent {
        rx.recv_timeout(Duration::from_secs(5))
            .expect("an announcement")
    }

    fn all(h: &Sqlite) -> Vec<StoredEvent> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(h.query(Filter {
            limit: 1000,
            ..Filter::default()
        }))
        .unwrap()
    }

    #[test]
    fn events_are_announced_in_id_order_survive_a_reopen_and_filter_and_page() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sqlite");
        {
            let (h, rx) = open(&path);
            for i in 0..10 {
                let robot = if i % 2 == 0 { "a" } else { "b" };
                let kind = if i < 5 {
                    EventKind::Command
                } else {
                    EventKind::Presence
                };
                h.record(ev(robot, kind, f64::from(i)));
            }
            let ids: Vec<i64> = (0..10).map(|_| next(&rx).id.unwrap()).collect();
            assert!(ids.windows(2).all(|w| w[1] == w[0] + 1), "{ids:?}");
        }
        let (h, _rx) = open(&path);
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let q = |f: Filter| rt.block_on(h.query(f)).unwrap();
        let everything = all(&h);
        assert_eq!(everything.len(), 10);
        let a_presence = q(Filter {
            robot: Some("a".into()),
            kind: Some(EventKind::Presence),
            limit: 100,
            ..Filter::default()
        });
        assert_eq!(
            a_presence.iter().map(|e| e.t_s).collect::<Vec<_>>(),
            [6.0, 8.0]
        );
        let page = q(Filter {
            after_id: everything[7].id,
            limit: 5,
            ..Filter::default()
        });
        assert_eq!(page.len(), 2);
        let window = q(Filter {
            since_s: Some(2.0),
            until_s: Some(4.0),
            limit: 100,
            ..Filter::default()
        });
        assert_eq!(window.len(), 3);
        h.prune(5.0);
        h.sql("SELECT 1;");
        assert_eq!(all(&h).len(), 5);
    }

    #[test]
    fn a_full_disk_streams_events_unstored_and_records_the_gap_once_space_returns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sqlite");
        let (h, rx) = open(&path);
        h.record(ev("a", EventKind::Command, 1.0));
        assert!(next(&rx).id.is_some());
        // The database may not grow any more: SQLite answers SQLITE_FULL,
        // as it does on a full disk.
        let pages: i64 = {
            let db = Connection::open(&path).unwrap();
            db.query_row("PRAGMA page_count", [], |r| r.get(0)).unwrap()
        };
        h.sql(&format!("PRAGMA max_page_count = {pages};"));
        let mut unstored = 0;
        for i in 0..200 {
            h.record(ev("a", EventKind::Command, 2.0 + f64::from(i)));
            if next(&rx).id.is_none() {
                unstored += 1;
            }
        }
        assert!(unstored > 0, "the database never filled");
        match h.health() {
            Health::Failing { cause, missed, .. } => {
                assert!(cause.contains("full"), "{cause}");
                assert_eq!(missed, unstored);
            }
            Health::Ok => panic!("still healthy after {unstored} unstored events"),
        }
        // Space returns: the gap is recorded, then the next event.
        h.sql("PRAGMA max_page_count = 1073741823;");
        h.record(ev("a", EventKind::Command, 500.0));
        let gap = next(&rx);
        match &gap.event {
            EventDetail::Gap(g) => assert_eq!(g.missed, unstored),
            other => panic!("{other:?}"),
        }
        let after = next(&rx);
        assert!(after.id.unwrap() > gap.id.unwrap());
        assert_eq!(h.health(), Health::Ok);
        let stored = all(&h);
        assert!(stored.iter().any(|e| e.kind() == EventKind::Gap));
        // The write-ahead log was truncated.
        let wal = std::fs::metadata(wal_path(&path))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(wal as i64 <= WAL_LIMIT_BYTES, "{wal} bytes of WAL");
    }

    #[test]
    fn a_damaged_database_is_refused_with_its_path_and_left_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sqlite");
        {
            let (h, rx) = open(&path);
            for i in 0..2000 {
                h.record(ev("a", EventKind::Command, f64::from(i)));
            }
            for _ in 0..2000 {
                next(&rx);
            }
        }
        // 8 KiB of garbage in the middle of the file.
        let mut bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 64 * 1024, "{} bytes", bytes.len());
        let mid = bytes.len() / 2;
        for (i, b) in bytes[mid..mid + 8192].iter_mut().enumerate() {
            *b = (i * 7 + 13) as u8;
        }
        std::fs::write(&path, &bytes).unwrap();
        let err = Sqlite::open(&path, Box::new(|_| {})).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains(&path.display().to_string()) && msg.contains("damaged"),
            "{msg}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), bytes, "the file was changed");
    }
}
