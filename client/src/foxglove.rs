//! `haptic foxglove`: the gateway's Foxglove view for a Foxglove app on
//! this machine. A Foxglove app connects to a bare `ws://` address and
//! sends no credentials, so this listens on a loopback address, and passes
//! each connection to the gateway's `GET /api/v1/foxglove` with the token
//! added (`Authorization: Bearer`); whatever the app sent as credentials is
//! dropped. Only loopback: the forwarder lends the token to whoever
//! connects.

use crate::{Failure, api::Api, say};
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

/// The gateway's route.
const ROUTE: &str = "/api/v1/foxglove";

/// The longest request or answer head passed on.
const MAX_HEAD: usize = 16 * 1024;

/// How long a head may take to come.
const HEAD_WITHIN: Duration = Duration::from_secs(10);

/// Where and as whom connections are passed on.
struct Upstream {
    /// `host:port` of the gateway, to connect to and to name in `Host`.
    authority: String,
    token: Option<String>,
}

/// Serves `listen` until the process is stopped.
pub(crate) async fn foxglove(api: &Api, listen: &str, json: bool) -> Result<(), Failure> {
    let addr: SocketAddr = listen.parse().map_err(|e| {
        Failure::Usage(format!(
            "--listen `{listen}`: not an IP address and port ({e})"
        ))
    })?;
    if !addr.ip().is_loopback() {
        return Err(Failure::Usage(format!(
            "--listen `{listen}` is not loopback: every connection to it gets your token's reads, so only this machine may connect (127.0.0.1:PORT)"
        )));
    }
    let url = reqwest::Url::parse(&api.base)
        .map_err(|e| Failure::Usage(format!("--url `{}`: {e}", api.base)))?;
    if url.scheme() != "http" {
        return Err(Failure::Usage(format!(
            "--url `{}`: haptic speaks plain http:// only (reach an HTTPS gateway through a TLS tunnel on loopback)",
            api.base
        )));
    }
    let (Some(host), Some(port)) = (url.host_str(), url.port_or_known_default()) else {
        return Err(Failure::Usage(format!(
            "--url `{}`: no host in it",
            api.base
        )));
    };
    // The token and the view, before anything listens: 401/403 and 404
    // (no Foxglove view) are said now, not at the app's first connection.
    let me: haptic_proto::api::WhoAmI = api.get("/api/v1/whoami").await?.0;
    // Where it is served, a request that is not an upgrade is a 400.
    let probe = api.http.get(format!("{}{ROUTE}", api.base));
    let probe = match &api.token {
        Some(t) => probe.bearer_auth(t),
        None => probe,
    };
    let r = probe.send().await.map_err(|e| api.unreachable(e))?;
    if r.status().is_success() {
        return Err(Failure::Gateway(format!(
            "{ROUTE} answered {} to a request that is not a WebSocket upgrade: not a haptic gateway?",
            r.status()
        )));
    }
    if r.status() != reqwest::StatusCode::BAD_REQUEST {
        return Err(crate::api::failure(r).await);
    }
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| Failure::Usage(format!("--listen `{listen}`: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(|e| Failure::Other(e.into()))?;
    if json {
        say!(
            "{}",
            serde_json::json!({"listen": format!("ws://{local}"), "name": me.name, "role": me.role})
        );
    } else {
        say!(
            "Foxglove: in the Foxglove app, Open connection > Foxglove WebSocket > ws://{local} (the view of {}, with the token of `{}`, a {}; Ctrl-C to stop)",
            api.base,
            me.name,
            me.role
        );
    }
    let upstream = std::sync::Arc::new(Upstream {
        authority: format!("{host}:{port}"),
        token: api.token.clone(),
    });
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(a) => a,
            Err(e) => {
                eprintln!("haptic foxglove: accepting a connection: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let upstream = upstream.clone();
        tokio::spawn(async move {
            if let Err(e) = relay(stream, &upstream).await {
                eprintln!("haptic foxglove: the connection from {peer}: {e}");
            }
        });
    }
}

/// Reads an HTTP head (up to the blank line) from `from`, within
/// [`HEAD_WITHIN`]: the head's length and everything read.
async fn head(from: &mut TcpStream, what: &str) -> Result<(usize, Vec<u8>), String> {
    tokio::time::timeout(HEAD_WITHIN, haptic_runtime::http_head::read(from, MAX_HEAD))
        .await
        .map_err(|_| format!("{what} did not come within {HEAD_WITHIN:?}"))?
        .map_err(|e| format!("{what}: {e}"))
}

/// One app connection: its upgrade request to the gateway's route with
/// the token, the answer back, then the bytes both ways.
async fn relay(mut app: TcpStream, up: &Upstream) -> Result<(), String> {
    let _ = app.set_nodelay(true);
    let (end, request) = head(&mut app, "the app's request").await?;
    let mut parsed = [httparse::EMPTY_HEADER; 64];
    let mut req = httparse::Request::new(&mut parsed);
    match req.parse(&request[..end]) {
        Ok(httparse::Status::Complete(_)) if req.method == Some("GET") => {}
        _ => return Err("the app's request is not an HTTP GET".into()),
    }
    let mut out = format!("GET {ROUTE} HTTP/1.1\r\nhost: {}\r\n", up.authority).into_bytes();
    for h in req.headers.iter() {
        let name = h.name.to_ascii_lowercase();
        if ["host", "authorization", "cookie"].contains(&name.as_str()) {
            continue;
        }
        haptic_runtime::http_head::push_header(&mut out, h.name.as_bytes(), h.value);
    }
    if let Some(t) = &up.token {
        haptic_runtime::http_head::push_header(
            &mut out,
            b"authorization",
            format!("Bearer {t}").as_bytes(),
        );
    }
    out.extend_from_slice(b"\r\n");
    out.extend_from_slice(&request[end..]);
    let mut gateway = TcpStream::connect(&up.authority)
        .await
        .map_err(|e| format!("the gateway at {}: {e}", up.authority))?;
    let _ = gateway.set_nodelay(true);
    gateway
        .write_all(&out)
        .await
        .map_err(|e| format!("the gateway at {}: {e}", up.authority))?;
    let (end, answer) = head(&mut gateway, "the gateway's answer").await?;
    app.write_all(&answer)
        .await
        .map_err(|e| format!("answering the app: {e}"))?;
    let mut parsed = [httparse::EMPTY_HEADER; 64];
    let mut res = httparse::Response::new(&mut parsed);
    let code = match res.parse(&answer[..end]) {
        Ok(httparse::Status::Complete(_)) => res.code,
        _ => None,
    };
    if code != Some(101) {
        // Its problem document, as far as it came with the head.
        let why = String::from_utf8_lossy(&answer[end..]);
        return Err(format!(
            "the gateway refused it: HTTP {}: {}",
            code.map_or("?".into(), |c| c.to_string()),
            why.trim()
        ));
    }
    let _ = tokio::io::copy_bidirectional(&mut app, &mut gateway).await;
    Ok(())
}
