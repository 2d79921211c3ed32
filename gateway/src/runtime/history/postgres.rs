//! The history in PostgreSQL, shared by the gateways of a cell (`[store]
//! postgres_url`): one table, `haptic_events`, the cell in every row.
//!
//! - **Once, whichever gateway heard it.** Every row has an origin, unique
//!   in its cell: a node's event is `robot/boot/key/seq` (the same on every
//!   gateway that heard it), what a gateway saw or did is
//!   `gateway:<id>/<start ms>/<n>`. Every gateway writes what it heard;
//!   the second insert of an origin does nothing. A batch retried after a
//!   lost answer is therefore never stored twice.
//! - **Ids from the store, visible in their order.** Every insert runs
//!   under one transaction-scoped advisory lock, so ids are committed in
//!   increasing order: a reader that has seen id `n` never sees a smaller
//!   one appear later. Each gateway announces what the table holds (a
//!   tail, woken by its own writes and every [`TAIL_EVERY`]), not what it
//!   wrote: both gateways stream the same events under the same ids, and
//!   a client resuming on either with `Last-Event-ID` has no gap and no
//!   repeat.
//! - **Nothing lost while the store is away.** Records wait in memory (up
//!   to [`MAX_PENDING`]) and are written when it answers again; meanwhile
//!   they are announced at once without an id (once: the tail skips them
//!   when they are stored) and the history is [`Health::Failing`]. Only
//!   records beyond the bound are lost, and a `gap` event then says how
//!   many.
//!
//! A SQLite history can be imported ([`Postgres::import`]): its events go
//! in under the origin `sqlite:<file>/<id>`, so importing a file twice
//! adds nothing the second time.

use super::{Announce, Filter, Health, HistoryError, columns, parse};
use crate::robots::Record;
use crate::runtime::pg::Reconnecting;
use haptic_proto::events::{EventDetail, EventKind, GapRecord, StoredEvent};
use std::collections::{HashSet, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{Notify, mpsc};

/// At most this many records wait for a store that does not answer.
pub const MAX_PENDING: usize = 100_000;
/// How often the tail reads what other gateways stored.
pub const TAIL_EVERY: Duration = Duration::from_millis(100);
/// Rows per insert, and per read of the tail.
const BATCH: usize = 512;
/// How often a failing history tries the store again.
const RETRY: Duration = Duration::from_secs(1);
/// One answer from the store, at most.
const ANSWER: Duration = Duration::from_secs(2);

const SCHEMA: &str = "CREATE TABLE IF NOT EXISTS haptic_events (
        id bigserial PRIMARY KEY,
        cell text NOT NULL,
        t_s double precision NOT NULL,
        robot text NOT NULL,
        kind text NOT NULL,
        detail text NOT NULL,
        origin text NOT NULL,
        UNIQUE (cell, origin)
    );
    CREATE INDEX IF NOT EXISTS haptic_events_robot_t ON haptic_events (cell, robot, t_s);
    CREATE INDEX IF NOT EXISTS haptic_events_t ON haptic_events (cell, t_s)";

/// Every insert holds it until its commit: ids become visible in order.
const INSERT_LOCK: &str = "SELECT pg_advisory_xact_lock(7447001)";

const INSERT: &str = "INSERT INTO haptic_events (cell, t_s, robot, kind, detail, origin)
    SELECT $1, t, r, k, d, o
    FROM unnest($2::float8[], $3::text[], $4::text[], $5::text[], $6::text[])
         WITH ORDINALITY AS u(t, r, k, d, o, n)
    ORDER BY n
    ON CONFLICT (cell, origin) DO NOTHING";

const READ: &str = "SELECT id, t_s, robot, kind, detail FROM haptic_events
    WHERE cell = $1 AND ($2::text IS NULL OR robot = $2) AND ($3::text IS NULL OR kind = $3)
      AND ($4::float8 IS NULL OR t_s >= $4) AND ($5::float8 IS NULL OR t_s <= $5)
      AND ($6::int8 IS NULL OR id > $6)
    ORDER BY id LIMIT $7";

const TAIL: &str = "SELECT id, t_s, robot, kind, detail, origin FROM haptic_events
    WHERE cell = $1 AND id > $2 ORDER BY id LIMIT $3";

const LAST: &str = "SELECT coalesce(max(id), 0) FROM haptic_events WHERE cell = $1";

const PRUNE: &str = "DELETE FROM haptic_events WHERE cell = $1 AND t_s < $2";

enum Job {
    Record(Box<Record>),
    Prune(f64),
}

/// The shared history of one cell, as one gateway sees it.
pub struct Postgres {
    cell: String,
    jobs: Mutex<Option<mpsc::UnboundedSender<Job>>>,
    health: Arc<Mutex<Health>>,
    reads: Arc<Reconnecting>,
    writer_done: Mutex<Option<std::sync::mpsc::Receiver<()>>>,
    tail: tokio::task::JoinHandle<()>,
}

impl std::fmt::Debug for Postgres {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Postgres")
            .field("cell", &self.cell)
            .finish_non_exhaustive()
    }
}

/// What the tail and the writer share: the announcement, and the origins
/// announced without an id (the tail skips them once they are stored).
#[derive(Clone)]
struct Announcer {
    announce: Arc<Mutex<Announce>>,
    unstored: Arc<Mutex<HashSet<String>>>,
}

impl Announcer {
    fn stored(&self, e: &StoredEvent, origin: &str) {
        let early = self
            .unstored
            .lock()
            .map(|mut u| u.remove(origin))
            .unwrap_or(false);
        if !early && let Ok(a) = self.announce.lock() {
            a(e);
        }
    }

    fn unstored(&self, r: &Record, origin: &str) {
        if let Ok(mut u) = self.unstored.lock() {
            u.insert(origin.to_owned());
        }
        if let Ok(a) = self.announce.lock() {
            a(&StoredEvent {
                id: None,
                robot: r.robot.clone(),
                t_s: r.t_s,
                event: r.event.clone(),
            });
        }
    }

    fn forget(&self, origin: &str) {
        if let Ok(mut u) = self.unstored.lock() {
            u.remove(origin);
        }
    }
}

impl Postgres {
    /// Connects (a clear error if the store cannot be reached), makes the
    /// table if missing, and starts the writer and the tail: events stored
    /// from now on are announced; what is already there is only read.
    /// `gateway` names the origins of what this gateway records itself.
    pub async fn open(
        url: &str,
        cell: &str,
        gateway: &str,
        announce: Announce,
    ) -> Result<Postgres, HistoryError> {
        let writes = Reconnecting::open(url, SCHEMA, ANSWER)
            .await
            .map_err(HistoryError::Store)?;
        let reads = Arc::new(
            Reconnecting::open(url, SCHEMA, ANSWER)
                .await
                .map_err(HistoryError::Store)?,
        );
        let cell_owned = cell.to_owned();
        let last: i64 = reads
            .run(async |c| c.query_one(LAST, &[&cell_owned]).await.map(|r| r.get(0)))
            .await
            .map_err(HistoryError::Store)?;
        let announcer = Announcer {
            announce: Arc::new(Mutex::new(announce)),
            unstored: Arc::default(),
        };
        let health = Arc::new(Mutex::new(Health::Ok));
        let wake = Arc::new(Notify::new());
        let (tx, rx) = mpsc::unbounded_channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        let writer = Writer {
            store: writes,
            cell: cell.to_owned(),
            origin: format!(
                "gateway:{gateway}/{}",
                (haptic_runtime::wall_clock_s() * 1e3) as u64
            ),
            next: 0,
            pending: VecDeque::new(),
            lost: None,
            health: health.clone(),
            announcer: announcer.clone(),
            wake: wake.clone(),
        };
        tokio::spawn(async move {
            writer.run(rx).await;
            let _ = done_tx.send(());
        });
        let tail = tokio::spawn(tail(reads.clone(), cell.to_owned(), last, announcer, wake));
        Ok(Postgres {
            cell: cell.to_owned(),
            jobs: Mutex::new(Some(tx)),
            health,
            reads,
            writer_done: Mutex::new(Some(done_rx)),
            tail,
        })
    }

    fn send(&self, job: Job) {
        if let Ok(jobs) = self.jobs.lock()
            && let Some(tx) = jobs.as_ref()
        {
            let _ = tx.send(job);
        }
    }

    pub fn record(&self, r: Record) {
        self.send(Job::Record(Box::new(r)));
    }

    pub fn prune(&self, before_s: f64) {
        self.send(Job::Prune(before_s));
    }

    pub fn health(&self) -> Health {
        Health::of(&self.health)
    }

    pub async fn query(&self, f: Filter) -> Result<Vec<StoredEvent>, HistoryError> {
        let limit = i64::try_from(f.limit).unwrap_or(i64::MAX);
        let kind = f.kind.map(EventKind::as_str);
        let rows = self
            .reads
            .run(async |c| {
                c.query(
                    READ,
                    &[
                        &self.cell,
                        &f.robot,
                        &kind,
                        &f.since_s,
                        &f.until_s,
                        &f.after_id,
                        &limit,
                    ],
                )
                .await
            })
            .await
            .map_err(HistoryError::Store)?;
        Ok(rows
            .iter()
            .filter_map(|row| {
                event(
                    row.get(0),
                    row.get(1),
                    row.get(2),
                    row.get::<_, &str>(3),
                    row.get(4),
                )
            })
            .collect())
    }

    /// Writes what was recorded (within a few seconds if the store does
    /// not answer) and stops. Blocks: call it off the async workers.
    pub fn close(&self) {
        if let Ok(mut jobs) = self.jobs.lock() {
            jobs.take();
        }
        if let Some(done) = self.writer_done.lock().ok().and_then(|mut d| d.take()) {
            let _ = done.recv_timeout(ANSWER * 4);
        }
        self.tail.abort();
    }

    /// Copies the events of the SQLite history at `path` into this cell's
    /// (read only: the file is not changed). Answers how many were read and
    /// how many were new (an event imported before is not imported again).
    pub async fn import(&self, path: &Path) -> Result<(u64, u64), HistoryError> {
        let shown = path.display().to_string();
        let db =
            rusqlite::Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
                .map_err(|source| HistoryError::Sqlite {
                    path: shown.clone(),
                    source,
                })?;
        let label = std::fs::canonicalize(path).map_or(shown.clone(), |p| p.display().to_string());
        let (mut read, mut new) = (0, 0);
        let mut after = None;
        loop {
            let page = super::sqlite::read(
                &db,
                &Filter {
                    after_id: after,
                    limit: 5000,
                    ..Filter::default()
                },
            )
            .map_err(|source| HistoryError::Sqlite {
                path: shown.clone(),
                source,
            })?;
            let Some(last) = page.last() else { break };
            after = last.id;
            read += page.len() as u64;
            let rows: Vec<Row> = page
                .into_iter()
                .filter_map(|e| {
                    Row::of(
                        &Record {
                            robot: e.robot,
                            t_s: e.t_s,
                            event: e.event,
                            origin: None,
                        },
                        format!("sqlite:{label}/{}", e.id.unwrap_or_default()),
                    )
                })
                .collect();
            new += self
                .reads
                .run(async |c| insert(c, &self.cell, &rows).await)
                .await
                .map_err(HistoryError::Store)?;
        }
        Ok((read, new))
    }
}

impl Drop for Postgres {
    fn drop(&mut self) {
        if let Ok(mut jobs) = self.jobs.lock() {
            jobs.take();
        }
        self.tail.abort();
    }
}

/// An event from its columns; a row this version cannot read is skipped,
/// with its id in the log.
fn event(id: i64, t_s: f64, robot: String, kind: &str, detail: &str) -> Option<StoredEvent> {
    match parse(kind, detail) {
        Ok(event) => Some(StoredEvent {
            id: Some(id),
            robot,
            t_s,
            event,
        }),
        Err(e) => {
            tracing::warn!(id, kind, "history row skipped: {e}");
            None
        }
    }
}

/// A record as its columns.
struct Row {
    t_s: f64,
    robot: String,
    kind: &'static str,
    detail: String,
    origin: String,
}

impl Row {
    fn of(r: &Record, origin: String) -> Option<Row> {
        match columns(&r.event) {
            Ok((kind, detail)) => Some(Row {
                t_s: r.t_s,
                robot: r.robot.clone(),
                kind,
                detail,
                origin,
            }),
            Err(e) => {
                tracing::error!("encoding a history event: {e}");
                None
            }
        }
    }
}

/// Inserts `rows` in one transaction under the insert lock; answers how
/// many were new.
async fn insert(
    c: &mut tokio_postgres::Client,
    cell: &str,
    rows: &[Row],
) -> Result<u64, tokio_postgres::Error> {
    let t: Vec<f64> = rows.iter().map(|r| r.t_s).collect();
    let robot: Vec<&str> = rows.iter().map(|r| r.robot.as_str()).collect();
    let kind: Vec<&str> = rows.iter().map(|r| r.kind).collect();
    let detail: Vec<&str> = rows.iter().map(|r| r.detail.as_str()).collect();
    let origin: Vec<&str> = rows.iter().map(|r| r.origin.as_str()).collect();
    let tx = c.transaction().await?;
    tx.execute(INSERT_LOCK, &[]).await?;
    let new = tx
        .execute(INSERT, &[&cell, &t, &robot, &kind, &detail, &origin])
        .await?;
    tx.commit().await?;
    Ok(new)
}

/// A record waiting to be stored.
struct Pending {
    record: Record,
    origin: String,
    /// Announced already, without an id.
    announced: bool,
}

struct Writer {
    store: Reconnecting,
    cell: String,
    /// `gateway:<id>/<start ms>`, for what this gateway records itself.
    origin: String,
    next: u64,
    pending: VecDeque<Pending>,
    /// Records dropped beyond [`MAX_PENDING`]: how many, since when, why.
    lost: Option<(u64, f64, String)>,
    health: Arc<Mutex<Health>>,
    announcer: Announcer,
    wake: Arc<Notify>,
}

impl Writer {
    async fn run(mut self, mut jobs: mpsc::UnboundedReceiver<Job>) {
        let mut open = true;
        // When what waits is tried next: at once while the store answers,
        // RETRY after a failure.
        let mut next_try = Instant::now();
        let mut tries_closing = 0;
        loop {
            if open {
                // Something to do, or (with records waiting) the next try.
                let got = if self.pending.is_empty() {
                    Ok(jobs.recv().await)
                } else {
                    tokio::time::timeout_at(next_try.into(), jobs.recv()).await
                };
                match got {
                    Ok(Some(job)) => self.take(job).await,
                    Ok(None) => open = false,
                    Err(_) => {}
                }
                while open && self.pending.len() < BATCH {
                    match jobs.try_recv() {
                        Ok(job) => self.take(job).await,
                        Err(mpsc::error::TryRecvError::Empty) => break,
                        Err(mpsc::error::TryRecvError::Disconnected) => open = false,
                    }
                }
            } else {
                if self.pending.is_empty() {
                    break;
                }
                if tries_closing == 2 {
                    tracing::error!(
                        waiting = self.pending.len(),
                        "stopping with history events the shared store never took"
                    );
                    break;
                }
                tries_closing += 1;
                tokio::time::sleep_until(next_try.into()).await;
            }
            if self.pending.is_empty() || (open && Instant::now() < next_try) {
                continue;
            }
            next_try = if self.flush().await {
                Instant::now()
            } else {
                Instant::now() + RETRY
            };
        }
    }

    /// The origin of the next record this gateway makes itself.
    fn next_origin(&mut self) -> String {
        self.next += 1;
        format!("{}/{}", self.origin, self.next)
    }

    fn failing(&self) -> bool {
        matches!(
            self.health.lock().map(|h| h.clone()),
            Ok(Health::Failing { .. })
        )
    }

    async fn take(&mut self, job: Job) {
        match job {
            Job::Prune(before_s) => {
                let cell = self.cell.clone();
                match self
                    .store
                    .run(async |c| c.execute(PRUNE, &[&cell, &before_s]).await)
                    .await
                {
                    Ok(0) => {}
                    Ok(n) => tracing::info!(pruned = n, "old history events deleted"),
                    Err(e) => tracing::warn!("pruning the history: {e}"),
                }
            }
            Job::Record(r) => {
                let origin = match &r.origin {
                    Some(o) => o.clone(),
                    None => self.next_origin(),
                };
                let mut p = Pending {
                    record: *r,
                    origin,
                    announced: false,
                };
                if self.failing() {
                    self.announcer.unstored(&p.record, &p.origin);
                    p.announced = true;
                }
                self.pending.push_back(p);
                if self.pending.len() > MAX_PENDING
                    && let Some(dropped) = self.pending.pop_front()
                {
                    self.announcer.forget(&dropped.origin);
                    let cause = match self.health.lock().map(|h| h.clone()) {
                        Ok(Health::Failing { cause, .. }) => cause,
                        _ => "the store does not answer".into(),
                    };
                    let now = haptic_runtime::wall_clock_s();
                    let lost = self.lost.get_or_insert((0, now, cause));
                    lost.0 += 1;
                }
                self.count_missed();
            }
        }
    }

    fn count_missed(&self) {
        if let Ok(mut h) = self.health.lock()
            && let Health::Failing { missed, .. } = &mut *h
        {
            *missed = self.pending.len() as u64 + self.lost.as_ref().map_or(0, |l| l.0);
        }
    }

    /// Writes what waits, a batch at a time; false when the store failed.
    async fn flush(&mut self) -> bool {
        while !self.pending.is_empty() {
            let n = self.pending.len().min(BATCH);
            let rows: Vec<Row> = self
                .pending
                .iter()
                .take(n)
                .filter_map(|p| Row::of(&p.record, p.origin.clone()))
                .collect();
            let cell = self.cell.clone();
            match self
                .store
                .run(async |c| insert(c, &cell, &rows).await)
                .await
            {
                Ok(_) => {
                    self.pending.drain(..n);
                    self.wake.notify_one();
                    if self.failing() {
                        self.recovered();
                    }
                }
                Err(why) => {
                    self.failed(why);
                    return false;
                }
            }
        }
        true
    }

    fn failed(&mut self, why: String) {
        if !self.failing() {
            tracing::error!(
                "the shared history cannot be written: {why}; events are streamed, and kept until it can"
            );
            if let Ok(mut h) = self.health.lock() {
                *h = Health::Failing {
                    since_s: haptic_runtime::wall_clock_s(),
                    cause: why,
                    missed: 0,
                };
            }
        }
        for p in self.pending.iter_mut().filter(|p| !p.announced) {
            self.announcer.unstored(&p.record, &p.origin);
            p.announced = true;
        }
        self.count_missed();
    }

    /// The store answers again: healthy, and what was lost beyond the
    /// bound said in a gap event.
    fn recovered(&mut self) {
        if let Ok(mut h) = self.health.lock() {
            *h = Health::Ok;
        }
        tracing::warn!("the shared history works again");
        if let Some((missed, since_s, cause)) = self.lost.take() {
            let now = haptic_runtime::wall_clock_s();
            let origin = self.next_origin();
            self.pending.push_front(Pending {
                record: Record {
                    robot: String::new(),
                    t_s: now,
                    event: EventDetail::Gap(GapRecord {
                        missed,
                        since_s,
                        until_s: now,
                        cause,
                    }),
                    origin: None,
                },
                origin,
                announced: false,
            });
        }
    }
}

/// Announces what the table holds beyond `last`, in id order: woken by
/// this gateway's writes, and every [`TAIL_EVERY`] for the others'.
async fn tail(
    reads: Arc<Reconnecting>,
    cell: String,
    mut last: i64,
    announcer: Announcer,
    wake: Arc<Notify>,
) {
    let failing = haptic_runtime::Throttle::default();
    let batch = BATCH as i64;
    loop {
        tokio::select! {
            _ = wake.notified() => {}
            _ = tokio::time::sleep(TAIL_EVERY) => {}
        }
        loop {
            let rows = reads
                .run(async |c| c.query(TAIL, &[&cell, &last, &batch]).await)
                .await;
            let rows = match rows {
                Ok(rows) => rows,
                Err(why) => {
                    haptic_runtime::warn_throttled!(failing, "reading the shared history: {why}");
                    break;
                }
            };
            for row in &rows {
                last = row.get(0);
                let origin: &str = row.get(5);
                if let Some(e) = event(last, row.get(1), row.get(2), row.get(3), row.get(4)) {
                    announcer.stored(&e, origin);
                }
            }
            if rows.len() < BATCH {
                break;
            }
        }
    }
}
