//! The history: pages of it, and its live stream.

use super::AppState;
use super::error::problems::HistoryRead;
use super::error::{ApiError, ApiQuery};
use super::robots::SseMessage;
use crate::runtime::history::Filter;
use axum::Json;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;
use haptic_proto::api::{self, EventPage};
use haptic_proto::events::{EventKind, StoredEvent};
use serde::Deserialize;

/// The largest page of the history, and the largest backlog a resumed
/// stream sends before going live (a client further behind reads the rest
/// with /api/v1/events): many clients reconnecting at once cannot hold the
/// gateway's workers.
pub const MAX_PAGE: usize = 1000;
pub const MAX_BACKLOG: usize = 1000;

/// History filters and paging.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct EventQuery {
    /// Only this robot's events.
    robot: Option<String>,
    /// Only events of this kind.
    kind: Option<EventKind>,
    /// Only events at or after this time, Unix seconds.
    #[param(minimum = 0.0, maximum = 1.0e11)]
    since_s: Option<f64>,
    /// Only events at or before this time, Unix seconds.
    #[param(minimum = 0.0, maximum = 1.0e11)]
    until_s: Option<f64>,
    /// Only events after this id (the previous page's `next_after_id`).
    #[param(minimum = 0, maximum = 9_223_372_036_854_775_807_i64)]
    after_id: Option<i64>,
    /// Page size, 1 to 1000 (100 when absent).
    #[param(minimum = 1, maximum = 1000)]
    limit: Option<usize>,
}

impl EventQuery {
    fn filter(self) -> Result<Filter, ApiError> {
        let limit = self.limit.unwrap_or(100);
        if !(1..=MAX_PAGE).contains(&limit) {
            return Err(ApiError::bad_query(format!(
                "limit must be within 1..={MAX_PAGE}, got {limit}"
            )));
        }
        for (name, v) in [("since_s", self.since_s), ("until_s", self.until_s)] {
            if let Some(t) = v
                && !(t.is_finite() && (0.0..=1.0e11).contains(&t))
            {
                return Err(ApiError::bad_query(format!(
                    "{name} must be a Unix time in seconds within [0, 1e11], got {t}"
                )));
            }
        }
        if self.after_id.is_some_and(|id| id < 0) {
            return Err(ApiError::bad_query("after_id must be 0 or more"));
        }
        if let Some(r) = &self.robot {
            haptic_proto::keys::check_id(r)
                .map_err(|e| ApiError::bad_query(format!("robot: {e}")))?;
        }
        Ok(Filter {
            robot: self.robot,
            kind: self.kind,
            since_s: self.since_s,
            until_s: self.until_s,
            after_id: self.after_id,
            limit,
        })
    }
}

#[utoipa::path(
    get,
    path = "/api/v1/events",
    params(EventQuery),
    responses(
        (status = 200, description = "events oldest first, and `next_after_id` when there may be more", body = EventPage),
        (status = 400, description = "a filter out of its range", body = api::Problem, content_type = "application/problem+json"),
        HistoryRead,
    )
)]
pub async fn events(
    State(s): State<AppState>,
    ApiQuery(q): ApiQuery<EventQuery>,
) -> Result<Json<EventPage>, ApiError> {
    let filter = q.filter()?;
    let limit = filter.limit;
    let events = s.history.query(filter).await.map_err(unreadable)?;
    let next_after_id = if events.len() == limit {
        events.last().and_then(|e| e.id)
    } else {
        None
    };
    Ok(Json(EventPage {
        events,
        next_after_id,
    }))
}

fn unreadable(e: crate::runtime::history::HistoryError) -> ApiError {
    tracing::error!("reading the history: {}", haptic_runtime::error_chain(&e));
    ApiError::new(
        axum::http::StatusCode::SERVICE_UNAVAILABLE,
        "history unavailable",
        "the history cannot be read: see the gateway's log",
    )
}

/// A history event as an event-stream frame: `id:` its id (none when it
/// could not be stored), `event:` its kind.
pub fn sse_frame(e: &StoredEvent) -> Result<crate::runtime::sse::Frame, serde_json::Error> {
    let json = serde_json::to_string(e)?;
    Ok(crate::runtime::sse::Frame::new(
        e.id,
        Some(&e.robot),
        e.kind().as_str(),
        &json,
    ))
}

/// The `Last-Event-ID` of a resuming client.
fn last_event_id(headers: &HeaderMap) -> Result<Option<i64>, ApiError> {
    let Some(v) = headers.get("last-event-id") else {
        return Ok(None);
    };
    let bad = || ApiError::bad_query("Last-Event-ID must be an event id: an integer from 0");
    let id: i64 = v
        .to_str()
        .map_err(|_| bad())?
        .trim()
        .parse()
        .map_err(|_| bad())?;
    if id < 0 {
        return Err(bad());
    }
    Ok(Some(id))
}

#[utoipa::path(
    get,
    path = "/api/v1/events/stream",
    params(("Last-Event-ID" = Option<i64>, Header, description = "resume after this event id (an integer from 0): the stored events after it come first, then the live ones; more than 1000 behind, the next 1000, then `lagged` and the end of the stream (resume again from the last id)", minimum = 0, maximum = 9_223_372_036_854_775_807_i64)),
    responses(
        (status = 200, description = "text/event-stream of history events: `id:` is the event id (absent for an event the history could not store), `event:` its kind, `data:` the event (a StoredEvent) as in /api/v1/events; `lagged` if this client fell more than 4096 events behind (it may resume with Last-Event-ID); a `: keep-alive` comment every 15 s", body = SseMessage, content_type = "text/event-stream"),
        (status = 400, description = "Last-Event-ID is not an event id", body = api::Problem, content_type = "application/problem+json"),
        (status = 503, description = "the history cannot be read for the backlog, or every stream slot is taken (`http.max_streams`, or `http.max_streams_per_client` from this address; with Retry-After)", body = api::Problem, content_type = "application/problem+json"),
    )
)]
pub async fn stream(
    State(s): State<AppState>,
    key: Option<axum::Extension<crate::people::Key>>,
    client: Option<axum::Extension<super::serve::ClientAddr>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let after = last_event_id(&headers)?;
    let slot = s.stream_slot(client)?;
    // Subscribe first, then read the backlog: nothing falls in between; the
    // live part skips what the backlog already gave.
    let live = s.sse.subscribe();
    let backlog = match after {
        Some(id) => s
            .history
            .query(Filter {
                after_id: Some(id),
                limit: MAX_BACKLOG,
                ..Filter::default()
            })
            .await
            .map_err(unreadable)?,
        None => Vec::new(),
    };
    let last = backlog
        .last()
        .and_then(|e| e.id)
        .or(after)
        .unwrap_or(i64::MIN);
    // Formatted off the async workers, as it was read.
    let frames = tokio::task::spawn_blocking(move || {
        backlog
            .iter()
            .map(|e| sse_frame(e).map(|f| f.bytes))
            .collect::<Result<Vec<_>, _>>()
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(ApiError::internal)?;
    if frames.len() == MAX_BACKLOG {
        return Ok(crate::runtime::sse::response(crate::runtime::sse::behind(
            frames,
        )));
    }
    // Live frames: those after the backlog, and those the history could not
    // store (no id), which only the live stream carries.
    let ends = s.stream_ends(key.map(|k| k.0));
    // The stream holds its slot until it ends.
    let stream = crate::runtime::sse::follow(frames, live, ends, move |f| {
        let _slot = &slot;
        f.id.is_none_or(|id| id > last)
    });
    Ok(crate::runtime::sse::response(stream))
}
