//! What every user of the shared PostgreSQL store needs: a connection
//! (its tables made if missing), made again when it is lost, and the
//! store's URL without its password for messages.

use std::time::Duration;
use tokio_postgres::{Client, NoTls};

/// The advisory lock key under which the tables are made.
const SCHEMA_LOCK: i64 = 0x6861_7074_6963; // "haptic"

/// Connects to `url`, runs `schema` (idempotent `CREATE ... IF NOT
/// EXISTS`, under one advisory lock so that gateways starting together do
/// not race on it), and drives the connection on a task until it ends.
pub async fn connect(url: &str, schema: &str) -> Result<Client, String> {
    let (client, connection) = tokio_postgres::connect(url, NoTls)
        .await
        .map_err(|e| haptic_runtime::error_chain(&e))?;
    tokio::spawn(async move {
        if let Err(e) = connection.await {
            tracing::warn!("the store's connection ended: {e}");
        }
    });
    client
        .batch_execute(&format!(
            "BEGIN; SELECT pg_advisory_xact_lock({SCHEMA_LOCK}); {schema}; COMMIT;"
        ))
        .await
        .map_err(|e| haptic_runtime::error_chain(&e))?;
    Ok(client)
}

/// A client that connects again (at most once per call, within `timeout`)
/// when its connection was lost.
#[derive(Debug)]
pub struct Reconnecting {
    url: String,
    schema: &'static str,
    timeout: Duration,
    client: tokio::sync::Mutex<Option<Client>>,
}

impl Reconnecting {
    /// Connected once, or a clear error naming the store.
    pub async fn open(
        url: &str,
        schema: &'static str,
        timeout: Duration,
    ) -> Result<Reconnecting, String> {
        let client = tokio::time::timeout(timeout, connect(url, schema))
            .await
            .unwrap_or_else(|_| Err(format!("no answer within {timeout:?}")))
            .map_err(|why| format!("the store at {}: {why}", redact(url)))?;
        Ok(Reconnecting {
            url: url.to_owned(),
            schema,
            timeout,
            client: tokio::sync::Mutex::new(Some(client)),
        })
    }

    /// Runs `f` on the client (connected again first if it was lost), all
    /// within the timeout. An error drops the connection: the next call
    /// makes a new one.
    pub async fn run<T>(
        &self,
        f: impl AsyncFnOnce(&mut Client) -> Result<T, tokio_postgres::Error>,
    ) -> Result<T, String> {
        let mut guard = self.client.lock().await;
        let outcome = tokio::time::timeout(self.timeout, async {
            if guard.as_ref().is_none_or(Client::is_closed) {
                *guard = Some(connect(&self.url, self.schema).await?);
            }
            let client = guard.as_mut().ok_or("not connected")?;
            f(client).await.map_err(|e| haptic_runtime::error_chain(&e))
        })
        .await
        .unwrap_or_else(|_| Err(format!("no answer within {:?}", self.timeout)));
        if outcome.is_err() {
            *guard = None;
        }
        outcome.map_err(|why| format!("the store at {}: {why}", redact(&self.url)))
    }
}

/// The store's URL without its password, for messages.
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let creds = &url[s + 3..at];
            match creds.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &url[..s + 3], &url[at..]),
                None => url.to_owned(),
            }
        }
        _ => url.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_password_never_shows_in_a_message() {
        assert_eq!(
            super::redact("postgresql://haptic:s3cret@db:5432/haptic"),
            "postgresql://haptic:***@db:5432/haptic"
        );
        assert_eq!(
            super::redact("postgresql://postgres@127.0.0.1:5432/haptic"),
            "postgresql://postgres@127.0.0.1:5432/haptic"
        );
    }
}
