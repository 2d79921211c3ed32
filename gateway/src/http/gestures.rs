//! Taught gestures: list them, teach one from demonstrations, delete one.
//! Teaching writes the template into `node.recognition.stroke.taught` and
//! its action into `workspace.gestures` through the configuration's one
//! write path (validated, stored, in the history, pushed to every robot).

use super::AppState;
use super::config::{IfMatch, apply};
use super::error::problems::ConfigWrite;
use super::error::{ApiError, ApiJson};
use crate::people::Person;
use axum::Json;
use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use haptic_core::math::Vec3;
use haptic_core::recognition::stroke::TrackPoint;
use haptic_core::recognition::teach::{TeachError, teach};
use haptic_core::recognition::track_weight;
use haptic_proto::api::{
    self, Demonstration, GestureList, GestureTaught, GestureView, TeachRequest,
};
use haptic_proto::config::{GestureActionConfig, SharedConfig, TaughtConfig};
use haptic_proto::schema::FieldProblem;

/// A demonstration may start this far outside the gesture area, m (the
/// recognizer's own edge band is a few millimetres).
const START_TOLERANCE_M: f64 = 0.005;

fn views(c: &SharedConfig) -> Vec<GestureView> {
    c.node
        .recognition
        .stroke
        .taught
        .iter()
        .map(|t| {
            let action = c.workspace.gestures.iter().find(|g| g.name == t.name);
            GestureView {
                name: t.name.clone(),
                territory: action.map(|a| a.territory.clone()).unwrap_or_default(),
                level: action.and_then(|a| a.level.clone()),
                path: t.path.clone(),
            }
        })
        .collect()
}

#[utoipa::path(
    get,
    path = "/api/v1/gestures",
    responses((status = 200, description = "every taught gesture, with its action and template", body = GestureList))
)]
pub async fn list(State(s): State<AppState>) -> Result<Json<GestureList>, ApiError> {
    let store = s.store.lock().map_err(ApiError::internal)?;
    Ok(Json(GestureList {
        gestures: views(store.config()),
    }))
}

#[utoipa::path(
    post,
    path = "/api/v1/gestures",
    request_body(content = TeachRequest, description = "the gesture's name, its action and 3 to 10 demonstrations"),
    params(("If-Match" = Option<String>, Header, description = "optional: the configuration's ETag, to teach only on that version")),
    security(("bearer" = [])),
    responses(
        (status = 201, description = "taught, stored and pushed; what teaching measured and the robots' acknowledgements", body = GestureTaught,
            headers(("ETag" = String, description = "the configuration's new version"))),
        (status = 409, description = "a gesture of that name exists", body = api::Problem, content_type = "application/problem+json"),
        (status = 422, description = "refused: a bad field, an unknown place, inconsistent or too short demonstrations, or a template too close to another (with the distance)", body = api::Problem, content_type = "application/problem+json"),
        ConfigWrite,
    )
)]
pub async fn create(
    State(s): State<AppState>,
    headers: HeaderMap,
    Extension(person): Extension<Person>,
    ApiJson(req): ApiJson<TeachRequest>,
) -> Result<Response, ApiError> {
    api::check(&req).map_err(|p| ApiError::invalid("invalid gesture", &p))?;
    let mut measured = None;
    let change = Some(format!("gesture {} taught", req.name));
    let (etag, written) = apply(
        &s,
        &headers,
        IfMatch::WhenGiven,
        &person,
        change,
        |current| {
            let taught = learn(current, &req)?;
            let mut new = current.clone();
            new.node.recognition.stroke.taught.push(TaughtConfig {
                name: req.name.clone(),
                path: taught.template.path.clone(),
            });
            new.workspace.gestures.push(GestureActionConfig {
                name: req.name.clone(),
                territory: req.territory.clone(),
                level: Some(req.level.clone()),
            });
            measured = Some(taught);
            Ok(new)
        },
    )
    .await?;
    let taught = measured.ok_or_else(|| ApiError::internal("no template"))?;
    tracing::info!(person = %person.name, gesture = %req.name, spread = taught.spread, "gesture taught");
    let (nearest, nearest_distance) = taught.nearest.unzip();
    Ok((
        StatusCode::CREATED,
        etag,
        Json(GestureTaught {
            gesture: GestureView {
                name: req.name.clone(),
                territory: req.territory.clone(),
                level: Some(req.level.clone()),
                path: taught.template.path,
            },
            spread: taught.spread,
            nearest,
            nearest_distance,
            written,
        }),
    )
        .into_response())
}

/// Teaches the request's gesture against the current configuration's
/// templates, in its gesture area.
fn learn(
    current: &SharedConfig,
    req: &TeachRequest,
) -> Result<haptic_core::recognition::teach::Taught, ApiError> {
    let refused = |field: String, message: String| {
        ApiError::invalid("gesture refused", &[FieldProblem { field, message }])
    };
    if current
        .node
        .recognition
        .stroke
        .taught
        .iter()
        .any(|t| t.name == req.name)
    {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "gesture exists",
            format!("a gesture named `{}` exists: delete it first", req.name),
        ));
    }
    let setup = haptic_core::config::validate_sensing(&current.node).map_err(ApiError::internal)?;
    let area = &setup.recognition.area;
    let mut tracks = Vec::with_capacity(req.demonstrations.len());
    for (i, Demonstration { samples }) in req.demonstrations.iter().enumerate() {
        let at = format!("demonstrations[{i}].samples");
        if let Some(k) = samples.windows(2).position(|w| w[1].t_s < w[0].t_s) {
            return Err(refused(
                format!("{at}[{}].t_s", k + 1),
                "goes back in time: samples are in time order".into(),
            ));
        }
        // Every point on the area's face: a stroke on the gesture area
        // slides over it (its start on the area, checked below).
        for (k, x) in samples.iter().enumerate() {
            let off = (Vec3::from(x.position_m) - area.center).dot(&area.normal);
            if off.abs() > area.plane_tolerance_m {
                return Err(refused(
                    format!("{at}[{k}].position_m"),
                    format!(
                        "is {:.1} mm off the gesture area's face (at most {:.1} mm): a gesture is drawn on it",
                        off.abs() * 1e3,
                        area.plane_tolerance_m * 1e3
                    ),
                ));
            }
        }
        let first = Vec3::from(samples[0].position_m);
        let margin = area.margin(&first);
        if margin < -START_TOLERANCE_M {
            return Err(refused(
                format!("{at}[0].position_m"),
                format!(
                    "starts {:.1} mm outside the gesture area: gestures start on it",
                    -margin * 1e3
                ),
            ));
        }
        tracks.push(
            samples
                .iter()
                .map(|x| TrackPoint {
                    t: x.t_s,
                    uv: area.uv(&Vec3::from(x.position_m)),
                    weight: track_weight(&Vec3::from(x.sigma_m)),
                })
                .collect::<Vec<_>>(),
        );
    }
    teach(
        &req.name,
        &tracks,
        &setup.recognition.templates,
        &current.node.recognition.stroke,
    )
    .map_err(|e| {
        let field = match &e {
            TeachError::Demonstration { index, .. }
            | TeachError::Inconsistent { index, .. }
            | TeachError::Ambiguous { index, .. } => format!("demonstrations[{index}]"),
            TeachError::Count(_) => "demonstrations".into(),
            TeachError::TooClose { .. } => "demonstrations".into(),
        };
        refused(field, e.to_string())
    })
}

#[utoipa::path(
    delete,
    path = "/api/v1/gestures/{name}",
    params(
        ("name" = String, Path, description = "the gesture's name"),
        ("If-Match" = Option<String>, Header, description = "optional: the configuration's ETag"),
    ),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "deleted (template and action), stored and pushed", body = api::ConfigWritten,
            headers(("ETag" = String, description = "the configuration's new version"))),
        (status = 404, description = "no gesture of that name", body = api::Problem, content_type = "application/problem+json"),
        ConfigWrite,
    )
)]
pub async fn delete(
    State(s): State<AppState>,
    headers: HeaderMap,
    Extension(person): Extension<Person>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    let change = Some(format!("gesture {name} forgotten"));
    let (etag, written) = apply(
        &s,
        &headers,
        IfMatch::WhenGiven,
        &person,
        change,
        |current| {
            let mut new = current.clone();
            let before = new.node.recognition.stroke.taught.len();
            new.node
                .recognition
                .stroke
                .taught
                .retain(|t| t.name != name);
            if new.node.recognition.stroke.taught.len() == before {
                return Err(ApiError::not_found(format!("no gesture `{name}`")));
            }
            new.workspace.gestures.retain(|g| g.name != name);
            Ok(new)
        },
    )
    .await?;
    tracing::info!(person = %person.name, gesture = %name, "gesture deleted");
    Ok((etag, Json(written)).into_response())
}
