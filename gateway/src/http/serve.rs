//! The HTTP listener, with the limits `axum::serve` does not set: a client
//! must send its request headers within `header_read_timeout` (also while
//! a kept-alive connection sits idle between requests: hyper restarts the
//! timer after each response), and at most `max_connections` are open at
//! once. When they all are, a new connection closes the one that has been
//! idle longest (no request in progress: it never sent one, or it is kept
//! alive between two): sockets that only sit open cannot keep a request
//! out, however many there are. Only when every connection is busy (a
//! request or a stream in progress on each) is one more answered 503 (a
//! problem document; over TLS, no answer) and closed at once.
//! So idle or slow sockets cannot use up the process's file descriptors,
//! which the gateway's Zenoh session (its router, in the demo) needs too.

use super::error::ApiError;
use axum::Router;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use haptic_runtime::{Throttle, warn_throttled};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

/// The listener's limits (`http.header_read_timeout_s`,
/// `http.max_connections`) and, for HTTPS, its TLS configuration.
#[derive(Debug, Clone)]
pub struct Limits {
    pub header_read_timeout: Duration,
    pub max_connections: usize,
    pub tls: Option<Arc<rustls::ServerConfig>>,
}

/// Why the HTTPS certificate or key cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("HTTPS: {path}: {why}")]
pub struct TlsError {
    path: String,
    why: String,
}

/// The TLS configuration of a listener presenting the PEM certificate
/// chain at `certificate` with the private key at `key` (TLS 1.2 and 1.3,
/// the ring provider's safe defaults, no client certificates).
pub fn tls_config(certificate: &str, key: &str) -> Result<Arc<rustls::ServerConfig>, TlsError> {
    use rustls::pki_types::pem::PemObject;
    use rustls::pki_types::{CertificateDer, PrivateKeyDer};
    let bad = |path: &str, why: String| TlsError {
        path: path.to_owned(),
        why,
    };
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(certificate)
        .map_err(|e| bad(certificate, e.to_string()))?
        .collect::<Result<_, _>>()
        .map_err(|e| bad(certificate, e.to_string()))?;
    if chain.is_empty() {
        return Err(bad(certificate, "no certificate in it".into()));
    }
    let key = PrivateKeyDer::from_pem_file(key).map_err(|e| bad(key, e.to_string()))?;
    // ring, not aws-lc: no C toolchain beyond the one ring needs, and no
    // post-quantum key exchange, which an API on a cell's network can do
    // without.
    #[allow(deprecated)]
    let provider = rustls::crypto::ring::default_provider();
    let config = rustls::ServerConfig::builder_with_provider(Arc::new(provider))
        .with_safe_default_protocol_versions()
        .map_err(|e| bad(certificate, e.to_string()))?
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .map_err(|e| bad(certificate, e.to_string()))?;
    Ok(Arc::new(config))
}

/// The address a request came from (its connection's peer): set by
/// [`serve`] on every request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientAddr(pub std::net::IpAddr);

/// The streams' own budget (`http.max_streams`, and
/// `http.max_streams_per_client` from one address), apart from the
/// connections' (`http.max_connections`), so that passive streams cannot
/// take the connections that goals and resets need.
#[derive(Debug)]
pub struct StreamBudget {
    total: Arc<Semaphore>,
    max: usize,
    per_client: usize,
    open: Arc<std::sync::Mutex<std::collections::HashMap<std::net::IpAddr, usize>>>,
}

/// One open stream's place in the budget, given back when it is dropped.
#[derive(Debug)]
pub struct StreamSlot {
    _total: tokio::sync::OwnedSemaphorePermit,
    client: std::net::IpAddr,
    open: Arc<std::sync::Mutex<std::collections::HashMap<std::net::IpAddr, usize>>>,
}

impl Drop for StreamSlot {
    fn drop(&mut self) {
        if let Ok(mut open) = self.open.lock()
            && let Some(n) = open.get_mut(&self.client)
        {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.client);
            }
        }
    }
}

impl StreamBudget {
    pub fn new(max: usize, per_client: usize) -> StreamBudget {
        StreamBudget {
            total: Arc::new(Semaphore::new(max)),
            max,
            per_client,
            open: Arc::default(),
        }
    }

    /// A slot for a stream of `client`, or why not (503).
    pub fn take(&self, client: std::net::IpAddr) -> Result<StreamSlot, ApiError> {
        let full = |detail: String| {
            ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "too many streams", detail)
                .with_retry_after(1)
        };
        let mut open = self.open.lock().map_err(ApiError::internal)?;
        let mine = open.get(&client).copied().unwrap_or(0);
        if mine >= self.per_client {
            return Err(full(format!(
                "{client} has {mine} streams open, the most one client may: close one first"
            )));
        }
        let Ok(total) = self.total.clone().try_acquire_owned() else {
            return Err(full(format!(
                "the gateway has {} streams open, the most it serves: try again shortly (goals, resets and every other request are still served)",
                self.max
            )));
        };
        *open.entry(client).or_default() += 1;
        Ok(StreamSlot {
            _total: total,
            client,
            open: self.open.clone(),
        })
    }
}

/// The open connections and whether each has a request in progress.
#[derive(Debug, Default)]
struct Pool {
    open: std::sync::Mutex<std::collections::HashMap<u64, Conn>>,
}

#[derive(Debug)]
struct Conn {
    /// Requests in progress (their responses not yet all sent).
    busy: usize,
    /// Since when none has been.
    idle_since: std::time::Instant,
    close: Arc<tokio::sync::Notify>,
}

impl Pool {
    fn lock(&self) -> std::sync::MutexGuard<'_, std::collections::HashMap<u64, Conn>> {
        self.open.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Room for connection `id`: at most `max` open, closing the one idle
    /// longest if they all are. False if every one is busy.
    fn admit(&self, id: u64, max: usize, close: Arc<tokio::sync::Notify>) -> bool {
        let mut open = self.lock();
        if open.len() >= max {
            let idlest = open
                .iter()
                .filter(|(_, c)| c.busy == 0)
                .min_by_key(|(_, c)| c.idle_since)
                .map(|(id, _)| *id);
            match idlest.and_then(|i| open.remove(&i)) {
                Some(c) => c.close.notify_one(),
                None => return false,
            }
        }
        open.insert(
            id,
            Conn {
                busy: 0,
                idle_since: std::time::Instant::now(),
                close,
            },
        );
        true
    }

    fn gone(&self, id: u64) {
        self.lock().remove(&id);
    }

    /// A request on `id` begins: busy until the guard (kept by its
    /// response's body) is dropped.
    fn begin(self: &Arc<Pool>, id: u64) -> Busy {
        if let Some(c) = self.lock().get_mut(&id) {
            c.busy += 1;
        }
        Busy {
            pool: self.clone(),
            id,
        }
    }
}

/// A request in progress (see [`Pool::begin`]).
#[derive(Debug)]
struct Busy {
    pool: Arc<Pool>,
    id: u64,
}

impl Drop for Busy {
    fn drop(&mut self) {
        if let Some(c) = self.pool.lock().get_mut(&self.id) {
            c.busy = c.busy.saturating_sub(1);
            if c.busy == 0 {
                c.idle_since = std::time::Instant::now();
            }
        }
    }
}

/// A response body holding its request's [`Busy`] until it is sent (or
/// dropped): a stream keeps its connection busy for as long as it runs.
struct Tracked {
    inner: axum::body::Body,
    _busy: Busy,
}

impl http_body::Body for Tracked {
    type Data = axum::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        std::pin::Pin::new(&mut self.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// How long the connections still open get to finish at shutdown.
const DRAIN: Duration = Duration::from_secs(5);

/// Serves one connection with upgrades (a WebSocket handed to its
/// handler, see `http::foxglove`) until it ends or `stop` turns true; then
/// it finishes the request in progress and closes. `_open` is dropped with
/// it: [`serve`] waits for every one at shutdown.
async fn drive<I, S>(
    http: &hyper::server::conn::http1::Builder,
    io: I,
    service: S,
    mut stop: tokio::sync::watch::Receiver<bool>,
    _open: tokio::sync::mpsc::Sender<()>,
) where
    I: hyper::rt::Read + hyper::rt::Write + Unpin + Send + 'static,
    S: hyper::service::HttpService<hyper::body::Incoming> + Send,
    S::Future: Send + 'static,
    S::Error: Into<Box<dyn std::error::Error + Send + Sync>>,
    S::ResBody: Send + 'static,
    <S::ResBody as http_body::Body>::Error: Into<Box<dyn std::error::Error + Send + Sync>>,
{
    let conn = http.serve_connection(io, service).with_upgrades();
    tokio::pin!(conn);
    tokio::select! {
        _ = conn.as_mut() => return,
        _ = stop.wait_for(|s| *s) => conn.as_mut().graceful_shutdown(),
    }
    let _ = conn.await;
}

/// Serves `router` on `listener` until `shutdown`, then lets the open
/// connections finish (at most 5 s).
pub async fn serve(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    shutdown: impl Future<Output = ()>,
) {
    let pool = Arc::new(Pool::default());
    let mut next_id = 0u64;
    // Shutdown for every connection, and each one's mark: when every
    // sender is gone, every connection has ended.
    let (stop, stopping) = tokio::sync::watch::channel(false);
    let (open, mut all_ended) = tokio::sync::mpsc::channel::<()>(1);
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
        next_id += 1;
        let id = next_id;
        let close = Arc::new(tokio::sync::Notify::new());
        if !pool.admit(id, limits.max_connections, close.clone()) {
            warn_throttled!(
                refused,
                "HTTP: {} connections open, each busy, the most allowed: {peer} answered 503",
                limits.max_connections
            );
            if limits.tls.is_none() {
                tokio::spawn(too_many(stream, limits.max_connections));
            }
            continue;
        }
        let client = ClientAddr(peer.ip());
        let tracked = pool.clone();
        let service =
            TowerToHyperService::new(router.clone().layer(axum::Extension(client)).layer(
                axum::middleware::from_fn(
                    move |request: axum::extract::Request, next: axum::middleware::Next| {
                        let busy = tracked.begin(id);
                        async move {
                            let (parts, body) = next.run(request).await.into_parts();
                            axum::response::Response::from_parts(
                                parts,
                                axum::body::Body::new(Tracked {
                                    inner: body,
                                    _busy: busy,
                                }),
                            )
                        }
                    },
                ),
            ));
        // The connection served to its end (a timed-out or reset one is the
        // client's business), or until it is closed for a new one.
        let http = http.clone();
        let (stopping, open) = (stopping.clone(), open.clone());
        let served: std::pin::Pin<Box<dyn Future<Output = ()> + Send>> = match &limits.tls {
            None => Box::pin(async move {
                drive(&http, TokioIo::new(stream), service, stopping, open).await;
            }),
            Some(tls) => {
                let acceptor = tokio_rustls::TlsAcceptor::from(tls.clone());
                let handshake = limits.header_read_timeout;
                Box::pin(async move {
                    // The handshake within the header timeout too.
                    if let Ok(Ok(tls)) =
                        tokio::time::timeout(handshake, acceptor.accept(stream)).await
                    {
                        drive(&http, TokioIo::new(tls), service, stopping, open).await;
                    }
                })
            }
        };
        let pool = pool.clone();
        tokio::spawn(async move {
            tokio::select! {
                () = served => {}
                () = close.notified() => {}
            }
            pool.gone(id);
        });
    }
    let _ = stop.send(true);
    drop(open);
    let _ = tokio::time::timeout(DRAIN, all_ended.recv()).await;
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

#[cfg(test)]
mod tests {
    use super::*;
    use axum::routing::get;
    use tokio::io::AsyncReadExt;

    fn files(dir: &std::path::Path) -> (String, String) {
        let cert = rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
        let (c, k) = (dir.join("cert.pem"), dir.join("key.pem"));
        std::fs::write(&c, cert.cert.pem()).unwrap();
        std::fs::write(&k, cert.signing_key.serialize_pem()).unwrap();
        (c.display().to_string(), k.display().to_string())
    }

    #[tokio::test]
    async fn https_serves_over_tls_only() {
        let dir = tempfile::tempdir().unwrap();
        let (cert, key) = files(dir.path());
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let limits = Limits {
            header_read_timeout: Duration::from_secs(5),
            max_connections: 8,
            tls: Some(tls_config(&cert, &key).unwrap()),
        };
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(serve(
            listener,
            Router::new().route("/healthz", get(|| async { "ok" })),
            limits,
            async {
                let _ = stopped.await;
            },
        ));
        let wait = Duration::from_secs(10);
        // A client that trusts the certificate.
        let mut roots = rustls::RootCertStore::empty();
        use rustls::pki_types::pem::PemObject;
        for c in rustls::pki_types::CertificateDer::pem_file_iter(&cert).unwrap() {
            roots.add(c.unwrap()).unwrap();
        }
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        let client = rustls::ClientConfig::builder_with_provider(Arc::new(provider))
            .with_safe_default_protocol_versions()
            .unwrap()
            .with_root_certificates(roots)
            .with_no_client_auth();
        let connector = tokio_rustls::TlsConnector::from(Arc::new(client));
        let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        let name = rustls::pki_types::ServerName::try_from("localhost").unwrap();
        let mut tls = tokio::time::timeout(wait, connector.connect(name, tcp))
            .await
            .unwrap()
            .unwrap();
        tls.write_all(b"GET /healthz HTTP/1.1\r\nhost: localhost\r\nconnection: close\r\n\r\n")
            .await
            .unwrap();
        let mut answer = Vec::new();
        let _ = tokio::time::timeout(wait, tls.read_to_end(&mut answer))
            .await
            .unwrap();
        let answer = String::from_utf8_lossy(&answer);
        assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
        assert!(answer.ends_with("ok"), "{answer}");
        // Plain HTTP gets no answer: the handshake fails and the link closes.
        let mut plain = tokio::net::TcpStream::connect(addr).await.unwrap();
        plain
            .write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n")
            .await
            .unwrap();
        let mut got = Vec::new();
        let _ = tokio::time::timeout(wait, plain.read_to_end(&mut got))
            .await
            .unwrap();
        assert!(!String::from_utf8_lossy(&got).contains("200"), "{got:?}");
        let _ = stop.send(());
        tokio::time::timeout(wait, server).await.unwrap().unwrap();
    }

    /// One request on a new connection: its status line.
    async fn status_of(addr: std::net::SocketAddr, path: &str) -> String {
        let mut c = tokio::net::TcpStream::connect(addr).await.unwrap();
        c.write_all(
            format!("GET {path} HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n").as_bytes(),
        )
        .await
        .unwrap();
        let mut got = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(10), c.read_to_end(&mut got))
            .await
            .unwrap();
        String::from_utf8_lossy(&got)
            .lines()
            .next()
            .unwrap_or("")
            .to_owned()
    }

    #[tokio::test]
    async fn idle_sockets_give_way_to_a_request_and_busy_ones_do_not() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let release = Arc::new(Semaphore::new(0));
        let (entered, mut inside) = tokio::sync::mpsc::unbounded_channel::<()>();
        let held = release.clone();
        let router = Router::new()
            .route("/healthz", get(|| async { "ok" }))
            .route(
                "/slow",
                get(move || {
                    let (held, entered) = (held.clone(), entered.clone());
                    async move {
                        let _ = entered.send(());
                        let _ = held.acquire().await;
                        "done"
                    }
                }),
            );
        let limits = Limits {
            header_read_timeout: Duration::from_secs(30),
            max_connections: 4,
            tls: None,
        };
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(serve(listener, router, limits, async {
            let _ = stopped.await;
        }));
        // Forty sockets that only sit open: each new one closes the idlest.
        let mut idle = Vec::new();
        for _ in 0..40 {
            idle.push(tokio::net::TcpStream::connect(addr).await.unwrap());
        }
        assert_eq!(status_of(addr, "/healthz").await, "HTTP/1.1 200 OK");
        // Four requests in progress: nothing idle to close, so one more is
        // refused, and answered again once they are done.
        let mut slow = Vec::new();
        for _ in 0..4 {
            slow.push(tokio::spawn(status_of(addr, "/slow")));
            tokio::time::timeout(Duration::from_secs(10), inside.recv())
                .await
                .unwrap();
        }
        assert!(
            status_of(addr, "/healthz")
                .await
                .starts_with("HTTP/1.1 503"),
            "a fifth connection while four are busy"
        );
        release.add_permits(4);
        for s in slow {
            assert_eq!(s.await.unwrap(), "HTTP/1.1 200 OK");
        }
        assert_eq!(status_of(addr, "/healthz").await, "HTTP/1.1 200 OK");
        drop(idle);
        let _ = stop.send(());
        tokio::time::timeout(Duration::from_secs(10), server)
            .await
            .unwrap()
            .unwrap();
    }

    #[test]
    fn a_missing_or_bad_certificate_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let (cert, key) = files(dir.path());
        let missing = dir.path().join("nope.pem").display().to_string();
        let err = tls_config(&missing, &key).unwrap_err().to_string();
        assert!(err.contains("nope.pem"), "{err}");
        std::fs::write(&key, "not a key").unwrap();
        let err = tls_config(&cert, &key).unwrap_err().to_string();
        assert!(err.contains("key.pem"), "{err}");
    }
}
