//! The Foxglove view behind the HTTP listener's door: `GET
//! /api/v1/foxglove` is a WebSocket upgrade that needs a read right like
//! every other read (a bearer token, or the dashboard's session cookie;
//! nothing when reads are anonymous), checked by [`super::auth`] before
//! this runs. The upgrade request's WebSocket headers (never its
//! credentials) are passed to the gateway's own Foxglove server
//! (`foxglove.listen`, on loopback when reads are closed); its answer comes
//! back as it is, and once both sides switched protocols the bytes are
//! copied both ways until either side closes, the gateway shuts down, or
//! the token the connection was opened with is taken away (within a
//! second, as an event stream). Over HTTPS the view is encrypted too.
//!
//! A connection holds a stream slot (`http.max_streams`) for its life, not
//! an HTTP connection: it leaves the connection budget once upgraded.

use super::AppState;
use super::error::ApiError;
use axum::extract::{Extension, Request, State};
use axum::http::{HeaderName, HeaderValue, StatusCode, header};
use axum::response::Response;
use haptic_proto::api;
use haptic_runtime::http_head;
use hyper_util::rt::TokioIo;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::AsyncWriteExt;

/// The request headers passed to the Foxglove server: what a WebSocket
/// handshake needs. `Authorization` and `Cookie` are the gateway's alone.
const PASSED_UP: [HeaderName; 6] = [
    header::UPGRADE,
    header::CONNECTION,
    header::SEC_WEBSOCKET_KEY,
    header::SEC_WEBSOCKET_VERSION,
    header::SEC_WEBSOCKET_PROTOCOL,
    header::SEC_WEBSOCKET_EXTENSIONS,
];

/// The response headers passed back to the client.
const PASSED_DOWN: [HeaderName; 5] = [
    header::UPGRADE,
    header::CONNECTION,
    header::SEC_WEBSOCKET_ACCEPT,
    header::SEC_WEBSOCKET_PROTOCOL,
    header::SEC_WEBSOCKET_EXTENSIONS,
];

/// The longest answer head read from the Foxglove server.
const MAX_HEAD: usize = 16 * 1024;

/// How long the Foxglove server may take to accept and to answer.
const ANSWER: Duration = Duration::from_secs(5);

/// the live Foxglove view as a WebSocket (`foxglove.sdk.v1`, read-only), with any read's token
#[utoipa::path(
    get,
    path = "/api/v1/foxglove",
    responses(
        (status = 101, description = "the Foxglove WebSocket protocol (subprotocol `foxglove.sdk.v1`, read-only): what the gateway's Foxglove server answers, passed through. Send `Upgrade: websocket` with the handshake's headers, and the token as `Authorization: Bearer` (or the dashboard's session cookie); a Foxglove app, which cannot send a header, connects to `haptic foxglove` on its own machine instead."),
        (status = 400, description = "not a WebSocket upgrade, or one the Foxglove server refused (a legacy subprotocol, say)", body = api::Problem, content_type = "application/problem+json"),
        (status = 404, description = "the gateway serves no Foxglove view (`foxglove.listen` is not set)", body = api::Problem, content_type = "application/problem+json"),
        (status = 502, description = "the gateway's Foxglove server did not answer", body = api::Problem, content_type = "application/problem+json"),
        (status = 503, description = "every stream slot is taken (`http.max_streams`, or `http.max_streams_per_client` from this address; with Retry-After)", body = api::Problem, content_type = "application/problem+json"),
    )
)]
pub async fn foxglove(
    State(s): State<AppState>,
    key: Option<Extension<crate::people::Key>>,
    client: Option<Extension<super::serve::ClientAddr>>,
    mut req: Request,
) -> Result<Response, ApiError> {
    let Some(target) = s.foxglove else {
        return Err(ApiError::not_found(
            "this gateway serves no Foxglove view (`foxglove.listen` is not set)".into(),
        ));
    };
    let headers = req.headers().clone();
    let has = |name: HeaderName, token: &str| {
        headers.get_all(name).iter().any(|v| {
            v.to_str()
                .is_ok_and(|v| v.split(',').any(|t| t.trim().eq_ignore_ascii_case(token)))
        })
    };
    if !has(header::UPGRADE, "websocket")
        || !has(header::CONNECTION, "upgrade")
        || !headers.contains_key(header::SEC_WEBSOCKET_KEY)
    {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            "not a WebSocket upgrade",
            "this is the Foxglove WebSocket view: send `Connection: Upgrade`, `Upgrade: websocket` and `Sec-WebSocket-Key` (a WebSocket client does)",
        ));
    }
    let slot = s.stream_slot(client)?;
    let (mut server, answer, rest) = handshake(target, &headers).await?;
    let upgrade = hyper::upgrade::on(&mut req);
    let ends = s.stream_ends(key.map(|k| k.0));
    tokio::spawn(async move {
        let _slot = slot;
        let Ok(upgraded) = upgrade.await else {
            return;
        };
        let mut viewer = TokioIo::new(upgraded);
        let copy = async {
            viewer.write_all(&rest).await?;
            tokio::io::copy_bidirectional(&mut viewer, &mut server).await
        };
        tokio::select! {
            _ = copy => {}
            () = ends.reached() => {}
        }
    });
    Ok(answer)
}

/// Sends the upgrade to the Foxglove server at `target` and reads its
/// answer: the connection, the 101 as the client gets it, and what the
/// server sent after the answer's head (its first messages); any other
/// answer is the error.
async fn handshake(
    target: SocketAddr,
    headers: &axum::http::HeaderMap,
) -> Result<(tokio::net::TcpStream, Response, Vec<u8>), ApiError> {
    let unreachable = |why: String| {
        ApiError::new(
            StatusCode::BAD_GATEWAY,
            "Foxglove server unreachable",
            format!("the gateway's Foxglove server at {target} {why}"),
        )
    };
    let mut server = tokio::time::timeout(ANSWER, tokio::net::TcpStream::connect(target))
        .await
        .map_err(|_| unreachable(format!("did not accept within {ANSWER:?}")))?
        .map_err(|e| unreachable(format!("refused the connection: {e}")))?;
    let _ = server.set_nodelay(true);
    let mut head = format!("GET / HTTP/1.1\r\nhost: {target}\r\n").into_bytes();
    for name in PASSED_UP {
        for value in headers.get_all(&name) {
            // A header value holds no CR or LF (the http crate refuses them).
            http_head::push_header(&mut head, name.as_str().as_bytes(), value.as_bytes());
        }
    }
    head.extend_from_slice(b"\r\n");
    let read = async {
        server.write_all(&head).await?;
        http_head::read(&mut server, MAX_HEAD).await
    };
    let (end, buf) = tokio::time::timeout(ANSWER, read)
        .await
        .map_err(|_| unreachable(format!("did not answer within {ANSWER:?}")))?
        .map_err(|e| unreachable(format!("failed the handshake: {e}")))?;
    let mut parsed = [httparse::EMPTY_HEADER; 32];
    let mut answer = httparse::Response::new(&mut parsed);
    let status = match answer.parse(&buf[..end]) {
        Ok(httparse::Status::Complete(_)) => answer
            .code
            .and_then(|c| StatusCode::from_u16(c).ok())
            .ok_or_else(|| unreachable("answered without a status".into()))?,
        _ => return Err(unreachable("answered something that is not HTTP".into())),
    };
    if status != StatusCode::SWITCHING_PROTOCOLS {
        // Its reason, as far as the head says (the SDK's answer to a
        // legacy subprotocol is a 400).
        let detail = format!(
            "the Foxglove server refused the upgrade (HTTP {status}); it speaks the subprotocol `foxglove.sdk.v1`: {}",
            String::from_utf8_lossy(&buf[end..]).trim()
        );
        let err = if status.is_client_error() {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                "refused by the Foxglove server",
                detail,
            )
        } else {
            unreachable(format!("answered HTTP {status}"))
        };
        return Err(err);
    }
    let mut response = Response::new(axum::body::Body::empty());
    *response.status_mut() = status;
    for h in answer.headers.iter() {
        let Ok(name) = HeaderName::from_bytes(h.name.as_bytes()) else {
            continue;
        };
        if PASSED_DOWN.contains(&name)
            && let Ok(value) = HeaderValue::from_bytes(h.value)
        {
            response.headers_mut().append(name, value);
        }
    }
    let rest = buf[end..].to_vec();
    Ok((server, response, rest))
}
