//! The shared configuration: read it with its ETag, replace or merge-patch
//! it with `If-Match`. A write is validated (422 names the field), stored
//! atomically (507 when the disk is full), applied to the workspace and
//! pushed to every online robot at once; the answer lists each robot's
//! acknowledgement.

use super::AppState;
use super::error::problems::{ConfigWrite, VersionNeeded};
use super::error::{ApiError, ApiJson};
use crate::people::Person;
use crate::runtime::store::StoreError;
use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use haptic_proto::api::ConfigWritten;
use haptic_proto::config::SharedConfig;
use haptic_runtime::error_chain;

#[utoipa::path(
    get,
    path = "/api/v1/config",
    responses((status = 200, description = "the shared configuration", body = SharedConfig,
        headers(("ETag" = String, description = "its version, for If-Match"))))
)]
pub async fn get_config(State(s): State<AppState>) -> Result<Response, ApiError> {
    let store = s.store.lock().map_err(ApiError::internal)?;
    let etag = HeaderValue::from_str(&store.etag()).map_err(ApiError::internal)?;
    Ok(([(header::ETAG, etag)], Json(store.config().clone())).into_response())
}

/// Whether a write needs `If-Match`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum IfMatch {
    /// A whole document or a patch of one: made from a version, so it
    /// must name it.
    Required,
    /// An edit made under the store's lock from the current version (a
    /// taught gesture): checked only when given.
    WhenGiven,
}

/// Checks `If-Match` against the current version.
fn precondition(headers: &HeaderMap, etag: &str, need: IfMatch) -> Result<(), ApiError> {
    match headers.get(header::IF_MATCH).map(|v| v.to_str()) {
        None if need == IfMatch::WhenGiven => Ok(()),
        None => Err(ApiError::new(
            StatusCode::PRECONDITION_REQUIRED,
            "precondition required",
            "send If-Match with the ETag of the configuration you edited",
        )),
        Some(Ok(given)) if given.trim() == etag || given.trim() == "*" => Ok(()),
        Some(given) => Err(ApiError::new(
            StatusCode::PRECONDITION_FAILED,
            "stale configuration",
            format!(
                "the configuration changed since {} (now {etag}): reload it and apply your edit again",
                given.unwrap_or("that version")
            ),
        )),
    }
}

#[utoipa::path(
    put,
    path = "/api/v1/config",
    request_body(content = SharedConfig, description = "the whole shared configuration: workspace and node"),
    params(("If-Match" = String, Header, description = "the ETag read (or `*`)")),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "stored and pushed; the robots' acknowledgements", body = ConfigWritten,
            headers(("ETag" = String, description = "the new version"))),
        ConfigWrite,
        VersionNeeded,
    )
)]
pub async fn put_config(
    State(s): State<AppState>,
    headers: HeaderMap,
    Extension(person): Extension<Person>,
    ApiJson(new): ApiJson<serde_json::Value>,
) -> Result<Response, ApiError> {
    let new = typed(new)?;
    apply(&s, &headers, IfMatch::Required, &person, None, |_| Ok(new))
        .await
        .map(|(headers, written)| (headers, Json(written)).into_response())
}

#[utoipa::path(
    patch,
    path = "/api/v1/config",
    request_body(content = Object, description = "an RFC 7396 merge patch of the shared configuration", content_type = "application/merge-patch+json"),
    params(("If-Match" = String, Header, description = "the ETag read (or `*`)")),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "stored and pushed; the robots' acknowledgements", body = ConfigWritten,
            headers(("ETag" = String, description = "the new version"))),
        ConfigWrite,
        VersionNeeded,
    )
)]
pub async fn patch_config(
    State(s): State<AppState>,
    headers: HeaderMap,
    Extension(person): Extension<Person>,
    ApiJson(patch): ApiJson<serde_json::Value>,
) -> Result<Response, ApiError> {
    if !patch.is_object() {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid configuration",
            "a merge patch of the configuration is a JSON object",
        ));
    }
    apply(&s, &headers, IfMatch::Required, &person, None, |current| {
        let mut doc = serde_json::to_value(current).map_err(ApiError::internal)?;
        crate::runtime::store::merge_patch(&mut doc, &patch);
        typed(doc)
    })
    .await
    .map(|(headers, written)| (headers, Json(written)).into_response())
}

/// A configuration document read from JSON: a value of the wrong type or
/// an unknown key is a 422 naming its dotted path (`field`), said once.
fn typed(doc: serde_json::Value) -> Result<SharedConfig, ApiError> {
    serde_path_to_error::deserialize(doc).map_err(|e| {
        let path = e.path().to_string();
        let problem = haptic_proto::schema::FieldProblem {
            field: if path == "." { String::new() } else { path },
            message: e.into_inner().to_string(),
        };
        ApiError::invalid("invalid configuration", &[problem])
    })
}

/// A configuration that could not be stored: nothing was changed (507 for
/// a full disk, else 503).
fn not_stored(e: &StoreError) -> ApiError {
    let why = error_chain(e);
    if e.is_out_of_space() {
        return ApiError::new(
            StatusCode::INSUFFICIENT_STORAGE,
            "disk full",
            format!("{why}: nothing was changed"),
        );
    }
    tracing::error!("storing the configuration: {why}");
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "not stored",
        format!("{why}: nothing was changed"),
    )
}

/// The common path of every configuration write (PUT, PATCH, taught
/// gestures and places, the workspace): precondition, validation (the
/// places' reach and records too), persistence, the new workspace, and
/// the push to the robots; in the history with who wrote it and `change`,
/// what the write did. Answers the new ETag header and what was written.
pub(super) async fn apply(
    s: &AppState,
    headers: &HeaderMap,
    need: IfMatch,
    person: &Person,
    change: Option<String>,
    make: impl FnOnce(&SharedConfig) -> Result<SharedConfig, ApiError>,
) -> Result<([(header::HeaderName, HeaderValue); 1], ConfigWritten), ApiError> {
    // One write at a time; with a shared store, from its current version
    // (another gateway may have written since this one last read it).
    let _one = s.config_writes.lock().await;
    s.refresh_config().await.map_err(|e| not_stored(&e))?;
    let (new, workspace, from) = {
        let store = s.store.lock().map_err(ApiError::internal)?;
        // An invalid document is refused whatever version it was made
        // from (422); a valid one needs the current version (428, 412).
        let mut new = make(store.config())?;
        crate::places::carry_records(&store.config().workspace, &mut new.workspace);
        let workspace = crate::runtime::store::validate(&new).map_err(|e| match &e {
            StoreError::Invalid(problems) => ApiError::invalid("invalid configuration", problems),
            e => ApiError::internal(e),
        })?;
        // Outside an online robot's safety envelope: it would refuse it,
        // so it is not stored (422 naming the robot, the field, the bound).
        let (breaches, unreachable) = {
            let book = s.book.lock().map_err(ApiError::internal)?;
            let reaches = book.reaches();
            (
                book.envelope_breaches(&new.node),
                crate::places::outside_reach(&store.config().workspace, &new.workspace, &reaches),
            )
        };
        if !breaches.is_empty() {
            return Err(ApiError::invalid(
                "outside a robot's safety envelope",
                &breaches,
            ));
        }
        // A place new or moved that an online robot cannot reach.
        if !unreachable.is_empty() {
            return Err(ApiError::invalid("outside a robot's reach", &unreachable));
        }
        precondition(headers, &store.etag(), need)?;
        (new, workspace, store.version())
    };
    let version = match &s.shared {
        Some(shared) => {
            let version = shared
                .put(from, &new, &person.name)
                .await
                .map_err(|e| not_stored(&e))?
                .ok_or_else(|| {
                    ApiError::new(
                        StatusCode::PRECONDITION_FAILED,
                        "stale configuration",
                        format!(
                            "another gateway stored a version after {from} meanwhile: reload it and apply your edit again"
                        ),
                    )
                })?;
            let mut store = s.store.lock().map_err(ApiError::internal)?;
            store.adopt(version, new);
            version
        }
        None => {
            let mut store = s.store.lock().map_err(ApiError::internal)?;
            store.commit(new).map_err(|e| not_stored(&e))?;
            store.version()
        }
    };
    let (etag, robots) = {
        let store = s.store.lock().map_err(ApiError::internal)?;
        let mut book = s.book.lock().map_err(ApiError::internal)?;
        book.set_workspace(workspace);
        book.set_config_version(version);
        (store.etag(), book.online())
    };
    tracing::info!(person = %person.name, version, "shared configuration changed");
    let acknowledged = s
        .sync_config(robots, &person.name, crate::cell::Push::Write { change })
        .await;
    let tag = HeaderValue::from_str(&etag).map_err(ApiError::internal)?;
    Ok((
        [(header::ETAG, tag)],
        ConfigWritten {
            version,
            etag,
            acknowledged,
        },
    ))
}
