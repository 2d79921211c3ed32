//! Browser sessions (see [`crate::people::Sessions`]): a dashboard signed
//! in with a token opens one, and its event streams carry the cookie, so
//! the dashboard works with `http.anonymous_reads = false`. The token
//! itself never leaves the page's own requests, never enters a URL.

use super::AppState;
use super::error::ApiError;
use crate::people::{Key, Person, SESSION_COOKIE, SESSION_S, cookie};
use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use haptic_proto::api;
use haptic_runtime::wall_clock_s;

#[utoipa::path(
    post,
    path = "/api/v1/session",
    security(("bearer" = [])),
    responses(
        (status = 201, description = "a session for this token: its id in the `haptic_session` cookie (HttpOnly, SameSite=Strict, Path=/, 12 h; Secure over HTTPS). The gateway takes the cookie for the token on reads only (GET, HEAD: the event streams), while the token is someone's; sessions are this gateway's own", body = api::WhoAmI,
            headers(("Set-Cookie" = String, description = "haptic_session=<id>; HttpOnly; SameSite=Strict; Path=/; Max-Age=43200"))),
    )
)]
pub async fn open(
    State(s): State<AppState>,
    key: Option<Extension<Key>>,
    Extension(person): Extension<Person>,
) -> Result<Response, ApiError> {
    let Some(Extension(key)) = key else {
        return Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "a session is opened with a bearer token",
        ));
    };
    let id = s
        .sessions
        .lock()
        .map_err(ApiError::internal)?
        .open(key, wall_clock_s())
        .map_err(ApiError::internal)?;
    let secure = if s.secure_cookies { "; Secure" } else { "" };
    let set = format!(
        "{SESSION_COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/; Max-Age={}{secure}",
        SESSION_S as u64
    );
    tracing::info!(person = %person.name, "browser session opened");
    Ok((
        StatusCode::CREATED,
        [(header::SET_COOKIE, set)],
        Json(api::WhoAmI {
            name: person.name,
            role: person.role,
        }),
    )
        .into_response())
}

#[utoipa::path(
    delete,
    path = "/api/v1/session",
    responses(
        (status = 204, description = "the session the cookie names, ended (if any), and the cookie cleared",
            headers(("Set-Cookie" = String, description = "haptic_session=; Max-Age=0"))),
    )
)]
pub async fn close(State(s): State<AppState>, headers: HeaderMap) -> Result<Response, ApiError> {
    let id = headers
        .get(header::COOKIE)
        .and_then(|v| v.to_str().ok())
        .and_then(|h| cookie(h, SESSION_COOKIE));
    if let Some(id) = id {
        s.sessions.lock().map_err(ApiError::internal)?.close(id);
    }
    let clear = format!("{SESSION_COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0");
    Ok((StatusCode::NO_CONTENT, [(header::SET_COOKIE, clear)]).into_response())
}
