//! The HTTP listener, with the limits `axum::serve` does not set: a client
//! must send its request headers within `header_read_timeout` (also while
//! a kept-alive connection sits idle between requests: hyper restarts the
//! timer after each response), and at most `max_connections` are open at
//! once; one more is answered 503 (a problem document) and closed at once.
//! So idle or slow sockets cannot use up the process's file descriptors,
//! which the gateway's Zenoh session (its router, in the demo) needs too.

use super::error::ApiError;
use axum::Router;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use haptic_runtime::{Throttle, warn_throttled};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

/// The listener's limits (`http.header_read_timeout_s`,
/// `http.max_connections`).
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub header_read_timeout: Duration,
    pub max_connections: usize,
}

/// How long the connections still open get to finish at shutdown.
const DRAIN: Duration = Duration::from_secs(5);

/// Serves `router` on `listener` until `shutdown`, then lets the open
/// connections finish (at most [`DRAIN`]).
pub async fn serve(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    shutdown: impl Future<Output = ()>,
) {
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    let graceful = GracefulShutdown::new();
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        .keep_alive(true);
    let accept_failed = Throttle::default();
    let refused = Throttle::default();
    tokio::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors, say: wait a little rather
                    // than spin on the error.
                    warn_throttled!(accept_failed, "HTTP: accepting a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let _ = stream.set_nodelay(true);
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            warn_throttled!(
                refused,
                "HTTP: {} connections open, the most allowed: {peer} answered 503",
                limits.max_connections
            );
            tokio::spawn(too_many(stream, limits.max_connections));
            continue;
        };
        let conn = http.serve_connection(
            TokioIo::new(stream),
            TowerToHyperService::new(router.clone()),
        );
        let conn = graceful.watch(conn);
        tokio::spawn(async move {
            // A timed-out or reset connection is the client's business.
            let _ = conn.await;
            drop(permit);
        });
    }
    let _ = tokio::time::timeout(DRAIN, graceful.shutdown()).await;
}

/// The answer to a connection over the limit, written without reading the
/// request, then the connection closed.
async fn too_many(mut stream: tokio::net::TcpStream, max: usize) {
    let problem = ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "too many connections",
        format!("the gateway already has {max} HTTP connections open: try again shortly"),
    )
    .into_response();
    let body = match axum::body::to_bytes(problem.into_body(), 4096).await {
        Ok(b) => b,
        Err(_) => return,
    };
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/problem+json\r\ncontent-length: {}\r\nretry-after: 1\r\nconnection: close\r\n\r\n",
        body.len()
    );
    let write = async {
        stream.write_all(head.as_bytes()).await?;
        stream.write_all(&body).await?;
        stream.shutdown().await
    };
    let _ = tokio::time::timeout(Duration::from_secs(1), write).await;
}
