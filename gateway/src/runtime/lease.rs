//! The cell's lease in PostgreSQL: one row per cell (holder, its URL, its
//! epoch, the expiry on the store's own clock), claimed in one statement
//! every `renew_s` by every gateway of the cell. The holder renews its
//! tenure (same epoch); once it has expired, the first gateway to claim it
//! takes it with a new epoch: above the last one and at least the store's
//! time in ms, so epochs only grow, across restarts of anything. What each
//! claim gave goes to the pure [`crate::lease::Lease`], and every change of
//! role to the rest of the gateway on a watch channel.

use crate::lease::{Claim, Leader, Lease, LeaseParams, Role};
use crate::runtime::pg::{connect, redact};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tokio_postgres::Client;

/// Why the lease could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LeaseError {
    #[error("the store at {url}: {why}")]
    Store { url: String, why: String },
}

const SCHEMA: &str = "CREATE TABLE IF NOT EXISTS haptic_lease (
    cell text PRIMARY KEY,
    holder text NOT NULL,
    holder_url text NOT NULL,
    epoch bigint NOT NULL,
    expires_at timestamptz NOT NULL
);
CREATE TABLE IF NOT EXISTS haptic_gateways (
    cell text NOT NULL,
    gateway text NOT NULL,
    robots_online bigint NOT NULL,
    seen_at timestamptz NOT NULL,
    PRIMARY KEY (cell, gateway)
)";

/// What each gateway sees, said at every claim: how many robots it has
/// online. A gateway may renew or take the lease only while no other one
/// that claimed within the lease sees more (a gateway cut off from the
/// robots but not from the store gives way to one that reaches both).
const SEEN: &str = "INSERT INTO haptic_gateways (cell, gateway, robots_online, seen_at)
    VALUES ($1, $2, $3, clock_timestamp())
    ON CONFLICT (cell, gateway) DO UPDATE SET
        robots_online = EXCLUDED.robots_online, seen_at = EXCLUDED.seen_at";

const BETTER: &str = "SELECT gateway, robots_online FROM haptic_gateways
    WHERE cell = $1 AND gateway <> $2 AND robots_online > $3
      AND seen_at > clock_timestamp() - make_interval(secs => $4)
    ORDER BY robots_online DESC, gateway LIMIT 1";

/// Renews the tenure held (`$5`, the epoch this gateway holds, or NULL), or
/// takes an expired lease with a new epoch; no row back: another holds it.
const CLAIM: &str = "INSERT INTO haptic_lease AS l (cell, holder, holder_url, epoch, expires_at)
    VALUES ($1, $2, $3, (extract(epoch FROM clock_timestamp()) * 1000)::bigint,
            clock_timestamp() + make_interval(secs => $4))
    ON CONFLICT (cell) DO UPDATE SET
        holder = EXCLUDED.holder,
        holder_url = EXCLUDED.holder_url,
        epoch = CASE WHEN l.holder = EXCLUDED.holder AND l.epoch = $5
                          AND l.expires_at > clock_timestamp()
                     THEN l.epoch
                     ELSE GREATEST(l.epoch + 1, EXCLUDED.epoch) END,
        expires_at = EXCLUDED.expires_at
    WHERE (l.holder = EXCLUDED.holder AND l.epoch = $5 AND l.expires_at > clock_timestamp())
       OR l.expires_at <= clock_timestamp()
    RETURNING epoch";

const HOLDER: &str = "SELECT holder, holder_url, epoch,
        extract(epoch FROM expires_at - clock_timestamp())::float8
    FROM haptic_lease WHERE cell = $1";

/// Gives the lease up at once (a gateway stopping): a standby takes over
/// at its next claim instead of waiting for the expiry.
const RELEASE: &str = "UPDATE haptic_lease SET expires_at = clock_timestamp() WHERE cell = $1 AND holder = $2 AND epoch = $3";

/// Who claims, for which cell, where.
#[derive(Clone)]
pub struct Claimant {
    pub url: String,
    pub cell: String,
    pub gateway: String,
    /// This gateway's HTTP API, for the standbys to send writes to.
    pub http_base: String,
    pub params: LeaseParams,
    /// How many robots this gateway reaches now (online, states coming).
    pub robots_reached: Arc<dyn Fn() -> u64 + Send + Sync>,
}

impl std::fmt::Debug for Claimant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Claimant")
            .field("cell", &self.cell)
            .field("gateway", &self.gateway)
            .field("http_base", &self.http_base)
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

async fn claim(client: &Client, c: &Claimant, held: Option<u64>) -> Result<Claim, String> {
    let held = held.map(|e| e as i64);
    let mine = (c.robots_reached)();
    let seen = i64::try_from(mine).unwrap_or(i64::MAX);
    client
        .execute(SEEN, &[&c.cell, &c.gateway, &seen])
        .await
        .map_err(|e| e.to_string())?;
    let better = client
        .query_opt(BETTER, &[&c.cell, &c.gateway, &seen, &c.params.lease_s])
        .await
        .map_err(|e| e.to_string())?;
    if let Some(row) = better {
        // A standby says who leads (for its clients to follow); the
        // holder itself steps down, saying why.
        return Ok(match holder(client, c).await? {
            Some(leader) if leader.id != c.gateway => Claim::Held(leader),
            _ => Claim::Outseen {
                by: row.get(0),
                theirs: u64::try_from(row.get::<_, i64>(1)).unwrap_or(0),
                mine,
            },
        });
    }
    let won = client
        .query_opt(
            CLAIM,
            &[&c.cell, &c.gateway, &c.http_base, &c.params.lease_s, &held],
        )
        .await
        .map_err(|e| e.to_string())?;
    if let Some(row) = won {
        let epoch: i64 = row.get(0);
        return Ok(Claim::Won {
            epoch: epoch as u64,
        });
    }
    let leader = holder(client, c)
        .await?
        .ok_or("the lease row is missing right after it was claimed")?;
    Ok(Claim::Held(leader))
}

/// Who holds the cell's lease, if anyone ever did.
async fn holder(client: &Client, c: &Claimant) -> Result<Option<Leader>, String> {
    let row = client
        .query_opt(HOLDER, &[&c.cell])
        .await
        .map_err(|e| e.to_string())?;
    Ok(row.map(|row| Leader {
        id: row.get(0),
        url: row.get(1),
        epoch: row.get::<_, i64>(2) as u64,
        expires_in_s: row.get(3),
    }))
}

/// When the lease was last renewed or taken (for `/readyz`, `/metrics`,
/// and for a write arriving before the claiming task saw the lease lapse:
/// a gateway resumed after a hang).
#[derive(Debug, Clone)]
pub struct Renewed(Arc<Mutex<Option<Instant>>>, Duration);

impl Renewed {
    fn new(lease: Duration) -> Renewed {
        Renewed(Arc::default(), lease)
    }

    /// The last renewal is older than the lease: whatever the role says,
    /// this gateway may not be active any more.
    pub fn lapsed(&self) -> bool {
        self.age_s().is_none_or(|a| a >= self.1.as_secs_f64())
    }

    /// Seconds since, if ever.
    pub fn age_s(&self) -> Option<f64> {
        self.0
            .lock()
            .ok()
            .and_then(|t| t.map(|t| t.elapsed().as_secs_f64()))
    }

    fn set(&self, at: Instant) {
        if let Ok(mut t) = self.0.lock() {
            *t = Some(at);
        }
    }
}

/// The running claimant: the role on a watch channel, and the task.
#[derive(Debug)]
pub struct Claiming {
    pub role: watch::Receiver<Role>,
    pub renewed: Renewed,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

/// A gateway that fails to start after its claiming began (or is dropped
/// without [`Claiming::stop`]) stops claiming: its lease then expires.
impl Drop for Claiming {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl Claiming {
    /// Stops claiming and gives the lease up if held.
    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), &mut self.task).await;
    }
}

/// Connects to the store (a clear error if it cannot) and claims the lease
/// every `renew_s` until stopped.
pub async fn start(c: Claimant) -> Result<Claiming, LeaseError> {
    let client = connect(&c.url, SCHEMA)
        .await
        .map_err(|why| LeaseError::Store {
            url: redact(&c.url),
            why,
        })?;
    let (role_tx, role_rx) = watch::channel(Lease::new(c.params).role().clone());
    let (stop_tx, mut stop_rx) = tokio::sync::oneshot::channel::<()>();
    let renewed = Renewed::new(Duration::from_secs_f64(c.params.lease_s));
    let renewing = renewed.clone();
    let task = tokio::spawn(async move {
        let origin = Instant::now();
        let now = || origin.elapsed().as_secs_f64();
        let mut lease = Lease::new(c.params);
        let mut client = Some(client);
        let every = Duration::from_secs_f64(c.params.renew_s);
        let mut ticker = tokio::time::interval(every);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let refused = haptic_runtime::Throttle::default();
        loop {
            tokio::select! {
                _ = &mut stop_rx => break,
                _ = ticker.tick() => {}
            }
            let sent_at = Instant::now();
            let sent = now();
            let outcome = match &client {
                Some(cl) => tokio::time::timeout(every * 2, claim(cl, &c, lease.held()))
                    .await
                    .unwrap_or_else(|_| Err("no answer within two renewal periods".into())),
                None => Err("not connected".into()),
            };
            let outcome = match outcome {
                Ok(claim) => claim,
                Err(why) => {
                    haptic_runtime::warn_throttled!(refused, "the lease: {why}");
                    // A new connection for the next claim.
                    client = match tokio::time::timeout(every * 2, connect(&c.url, SCHEMA)).await {
                        Ok(Ok(cl)) => Some(cl),
                        _ => None,
                    };
                    Claim::Failed(why)
                }
            };
            if matches!(outcome, Claim::Won { .. }) {
                renewing.set(sent_at);
            }
            let mut changed = lease.claimed(sent, outcome);
            if let Some(r) = lease.tick(now()) {
                changed = Some(r);
            }
            if let Some(role) = changed {
                match &role {
                    Role::Active { epoch } => tracing::info!(epoch, "this gateway is active"),
                    Role::Standby { why, .. } => tracing::info!("this gateway is a standby: {why}"),
                }
                let _ = role_tx.send(role);
            }
        }
        if let (Some(cl), Some(epoch)) = (&client, lease.held()) {
            let _ = role_tx.send(Role::Standby {
                leader: None,
                why: "stopping".into(),
            });
            let _ = tokio::time::timeout(
                Duration::from_secs(1),
                cl.execute(RELEASE, &[&c.cell, &c.gateway, &(epoch as i64)]),
            )
            .await;
        }
    });
    Ok(Claiming {
        role: role_rx,
        renewed,
        stop: Some(stop_tx),
        task,
    })
}
