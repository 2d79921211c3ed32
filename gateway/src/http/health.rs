//! Liveness, readiness and metrics.

use super::AppState;
use super::error::ApiError;
use crate::history::{Filter, Health};
use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use haptic_proto::api::{self, Readiness, Status};

#[utoipa::path(
    get,
    path = "/healthz",
    responses((status = 200, description = "the process is alive", body = Status))
)]
pub async fn healthz() -> Json<Status> {
    Json(Status {
        status: "ok".into(),
    })
}

/// Ready while the history is written and read and the gateway is not
/// shutting down; otherwise 503 with the cause.
#[utoipa::path(
    get,
    path = "/readyz",
    responses(
        (status = 200, description = "ready", body = Readiness),
        (status = 503, description = "not ready: shutting down, or the history cannot be written or read (the cause is in `detail`)", body = api::Problem, content_type = "application/problem+json"),
    )
)]
pub async fn readyz(State(s): State<AppState>) -> Result<Json<Readiness>, ApiError> {
    let unready =
        |detail: String| ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "not ready", detail);
    if *s.closing.borrow() {
        return Err(unready("shutting down".into()));
    }
    if let Health::Failing {
        since_s,
        cause,
        missed,
    } = s.history.health()
    {
        return Err(unready(format!(
            "the history cannot be written since {since_s:.3} (Unix s): {cause}; {missed} events streamed but not stored"
        )));
    }
    s.history
        .query(Filter {
            limit: 1,
            ..Filter::default()
        })
        .await
        .map_err(|e| {
            unready(format!(
                "the history cannot be read: {}",
                haptic_runtime::error_chain(&e)
            ))
        })?;
    Ok(Json(Readiness {
        status: "ready".into(),
    }))
}

#[utoipa::path(
    get,
    path = "/metrics",
    responses((status = 200, description = "Prometheus text format", body = String, content_type = "text/plain"))
)]
pub async fn metrics(State(s): State<AppState>) -> Result<impl IntoResponse, ApiError> {
    let (online, total, strays) = {
        let book = s.book.lock().map_err(ApiError::internal)?;
        let (on, all) = book
            .robots()
            .fold((0, 0), |(on, all), r| (on + usize::from(r.online), all + 1));
        (on, all, book.strays())
    };
    let failing = u8::from(matches!(s.history.health(), Health::Failing { .. }));
    let body = format!(
        "# HELP haptic_robots Robots known to the gateway.\n# TYPE haptic_robots gauge\nhaptic_robots {total}\n\
         # HELP haptic_robots_online Robots whose node is online.\n# TYPE haptic_robots_online gauge\nhaptic_robots_online {online}\n\
         # HELP haptic_event_stream_clients Live event stream clients.\n# TYPE haptic_event_stream_clients gauge\nhaptic_event_stream_clients {}\n\
         # HELP haptic_stray_messages_total Messages about robots never seen online (dropped).\n# TYPE haptic_stray_messages_total counter\nhaptic_stray_messages_total {strays}\n\
         # HELP haptic_history_failing Whether the history cannot be written.\n# TYPE haptic_history_failing gauge\nhaptic_history_failing {failing}\n",
        s.sse.receiver_count()
    );
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body))
}

/// Who the gateway takes the caller for: the dashboard signs in with this.
#[utoipa::path(
    get,
    path = "/api/v1/whoami",
    security((), ("bearer" = [])),
    responses((status = 200, description = "the token's holder and role (`anonymous`, viewer, without a token)", body = api::WhoAmI))
)]
pub async fn whoami(
    axum::extract::Extension(person): axum::extract::Extension<crate::people::Person>,
) -> Json<api::WhoAmI> {
    Json(api::WhoAmI {
        name: person.name,
        role: person.role,
    })
}
