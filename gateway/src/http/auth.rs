//! Authentication before anything else: every request's bearer token is
//! looked up (its SHA-256, see [`crate::people`]) before its body is read,
//! and the role its route needs is checked here, in one table
//! ([`required`]). A handler receives the [`Person`] as an extension and
//! records that name, never one the request claims.

use super::AppState;
use super::error::ApiError;
use crate::people::{ANONYMOUS, Key, Person};
use axum::extract::{Request, State};
use axum::http::{Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use haptic_proto::api::Role;

/// The role a route needs; `None`: open to all (health, metrics, the
/// dashboard's files and the OpenAPI document).
pub fn required(method: &Method, path: &str) -> Option<Role> {
    let read = method == Method::GET || method == Method::HEAD;
    match path {
        "/healthz" | "/readyz" | "/metrics" | "/api/v1/openapi.json" => None,
        p if read && !p.starts_with("/api/") => None,
        // Anyone may end the session their cookie names; a session is
        // opened with any valid token.
        "/api/v1/session" if method == Method::DELETE => None,
        "/api/v1/session" => Some(Role::Viewer),
        _ if read => Some(Role::Viewer),
        p if method == Method::POST && p.starts_with("/api/v1/robots/") => Some(Role::Operator),
        _ => Some(Role::Admin),
    }
}

/// The middleware: 401 without a valid token where one is needed, 403
/// when the token's role is not enough.
///
/// A refusal is answered before the request's body is read, so it closes
/// the connection (`Connection: close`): a client must not send its next
/// request on a connection whose unread body the server drops (a reused
/// connection then fails as an incomplete message).
pub async fn authenticate(State(s): State<AppState>, req: Request, next: Next) -> Response {
    match admit(&s, req) {
        Ok(req) => next.run(req).await,
        Err(mut refusal) => {
            refusal.headers_mut().insert(
                header::CONNECTION,
                header::HeaderValue::from_static("close"),
            );
            refusal
        }
    }
}

/// The request with its person, or the refusal.
fn admit(s: &AppState, mut req: Request) -> Result<Request, Response> {
    let need = required(req.method(), req.uri().path());
    let given = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_owned);
    let people = s.people.borrow().clone();
    let person = match given.as_deref() {
        Some(token) => match people.who(token) {
            Some(p) => {
                // Its streams end when the token is taken away.
                req.extensions_mut().insert(Key::of(token));
                p.clone()
            }
            None => {
                return Err(ApiError::new(
                    StatusCode::UNAUTHORIZED,
                    "unauthorized",
                    "this bearer token is not valid",
                )
                .into_response());
            }
        },
        // No token: a browser session's cookie stands for one, on reads.
        None => match session(s, &req, &people) {
            Some((key, p)) => {
                req.extensions_mut().insert(key);
                p
            }
            None if s.anonymous_reads => Person {
                name: ANONYMOUS.into(),
                role: Role::Viewer,
            },
            None => {
                if need.is_none() {
                    return Ok(req);
                }
                return Err(ApiError::new(
                    StatusCode::UNAUTHORIZED,
                    "unauthorized",
                    "a bearer token (or, on reads, a session opened with one: POST /api/v1/session) is required",
                )
                .into_response());
            }
        },
    };
    if let Some(need) = need
        && person.role < need
    {
        let anonymous = person.name == ANONYMOUS;
        let (status, title) = if anonymous {
            (StatusCode::UNAUTHORIZED, "unauthorized")
        } else {
            (StatusCode::FORBIDDEN, "forbidden")
        };
        let detail = if people.is_empty() {
            "no API token is configured: write requests are disabled".to_owned()
        } else if anonymous {
            format!("a bearer token with the {need} role is required")
        } else {
            format!(
                "{} is a {}: this needs the {need} role",
                person.name, person.role
            )
        };
        return Err(ApiError::new(status, title, detail).into_response());
    }
    if need.is_some_and(|n| n > Role::Viewer)
        && let Some(refusal) = standby(s)
    {
        return Err(refusal);
    }
    req.extensions_mut().insert(person);
    Ok(req)
}

/// The person and key of the browser session a read's cookie names, while
/// it is open and its token is someone's.
fn session(s: &AppState, req: &Request, people: &crate::people::People) -> Option<(Key, Person)> {
    if req.method() != Method::GET && req.method() != Method::HEAD {
        return None;
    }
    let header = req.headers().get(header::COOKIE)?.to_str().ok()?;
    let id = crate::people::cookie(header, crate::people::SESSION_COOKIE)?;
    let key = s
        .sessions
        .lock()
        .ok()?
        .key(id, haptic_runtime::wall_clock_s())?;
    Some((key, people.holder(&key)?.clone()))
}

/// Names the cell's active gateway on a write a standby refuses.
pub const ACTIVE_GATEWAY: &str = "haptic-active-gateway";

/// A write on a standby: 503, `Retry-After`, and where the active gateway
/// is when known.
fn standby(s: &AppState) -> Option<Response> {
    let crate::lease::Role::Standby { leader, why } = s.role_now() else {
        return None;
    };
    let detail = match &leader {
        Some(l) => format!(
            "this gateway is a standby: `{}` (epoch {}) is the cell's active gateway, at {}: send writes there",
            l.id, l.epoch, l.url
        ),
        None => format!("this gateway is a standby ({why}): try again in a moment"),
    };
    let mut r = ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "standby", detail).into_response();
    let h = r.headers_mut();
    h.insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
    if let Some(url) = leader.and_then(|l| header::HeaderValue::from_str(&l.url).ok()) {
        h.insert(ACTIVE_GATEWAY, url);
    }
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_route_needs_the_role_it_should() {
        let get = Method::GET;
        assert_eq!(required(&get, "/healthz"), None);
        assert_eq!(required(&get, "/"), None);
        assert_eq!(required(&get, "/assets/app.js"), None);
        assert_eq!(required(&get, "/api/v1/robots"), Some(Role::Viewer));
        assert_eq!(required(&get, "/api/v1/events/stream"), Some(Role::Viewer));
        for p in ["goal", "reset", "touch"] {
            let path = format!("/api/v1/robots/r/{p}");
            assert_eq!(required(&Method::POST, &path), Some(Role::Operator));
        }
        assert_eq!(required(&Method::PUT, "/api/v1/config"), Some(Role::Admin));
        assert_eq!(
            required(&Method::POST, "/api/v1/workspace/places"),
            Some(Role::Admin)
        );
        assert_eq!(
            required(&Method::PUT, "/api/v1/workspace"),
            Some(Role::Admin)
        );
        assert_eq!(
            required(&Method::GET, "/api/v1/workspace"),
            Some(Role::Viewer)
        );
        assert_eq!(
            required(&Method::POST, "/api/v1/session"),
            Some(Role::Viewer)
        );
        assert_eq!(required(&Method::DELETE, "/api/v1/session"), None);
        assert_eq!(
            required(&Method::PATCH, "/api/v1/config"),
            Some(Role::Admin)
        );
        assert_eq!(
            required(&Method::DELETE, "/api/v1/robots/r"),
            Some(Role::Admin)
        );
    }
}
