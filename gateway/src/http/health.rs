//! Liveness, readiness and metrics.

use super::AppState;
use super::error::ApiError;
use crate::runtime::history::{Filter, Health};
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
    Ok(Json(readiness(&s)))
}

/// Ready: and as what (active or standby), with the lease.
fn readiness(s: &AppState) -> Readiness {
    let role = s.role_now();
    let lease_age_s = s.lease_renewed.as_ref().and_then(|r| r.age_s());
    match role {
        crate::lease::Role::Active { epoch } => Readiness {
            status: "ready".into(),
            role: "active".into(),
            epoch: Some(epoch),
            active_gateway: None,
            active_url: None,
            lease_age_s,
            why: None,
        },
        crate::lease::Role::Standby { leader, why } => Readiness {
            status: "ready".into(),
            role: "standby".into(),
            epoch: None,
            active_gateway: leader.as_ref().map(|l| l.id.clone()),
            active_url: leader.map(|l| l.url),
            lease_age_s,
            why: Some(why),
        },
    }
}

#[utoipa::path(
    get,
    path = "/metrics",
    responses((status = 200, description = "Prometheus text format", body = String, content_type = "text/plain"))
)]
pub async fn metrics(State(s): State<AppState>) -> Result<impl IntoResponse, ApiError> {
    let (online, total, strays, sensors) = {
        let book = s.book.lock().map_err(ApiError::internal)?;
        let (on, all) = book
            .robots()
            .fold((0, 0), |(on, all), r| (on + usize::from(r.online), all + 1));
        (on, all, book.strays(), sensor_metrics(book.robots()))
    };
    let failing = u8::from(matches!(s.history.health(), Health::Failing { .. }));
    let ready = readiness(&s);
    let active = u8::from(ready.role == "active");
    let epoch = ready.epoch.unwrap_or(0);
    let lease_age = ready
        .lease_age_s
        .map(|a| format!("# HELP haptic_lease_age_seconds Since this gateway last renewed or took the cell's lease.\n# TYPE haptic_lease_age_seconds gauge\nhaptic_lease_age_seconds {a:.3}\n"))
        .unwrap_or_default();
    let body = format!(
        "# HELP haptic_robots Robots known to the gateway.\n# TYPE haptic_robots gauge\nhaptic_robots {total}\n\
         # HELP haptic_robots_online Robots whose node is online.\n# TYPE haptic_robots_online gauge\nhaptic_robots_online {online}\n\
         # HELP haptic_event_stream_clients Live event stream clients.\n# TYPE haptic_event_stream_clients gauge\nhaptic_event_stream_clients {}\n\
         # HELP haptic_stray_messages_total Messages about robots never seen online (dropped).\n# TYPE haptic_stray_messages_total counter\nhaptic_stray_messages_total {strays}\n\
         # HELP haptic_history_failing Whether the history cannot be written.\n# TYPE haptic_history_failing gauge\nhaptic_history_failing {failing}\n\
         # HELP haptic_gateway_active Whether this gateway is the cell's active one (1) or a standby (0).\n# TYPE haptic_gateway_active gauge\nhaptic_gateway_active {active}\n\
         # HELP haptic_gateway_epoch The epoch it holds while active (0: a standby).\n# TYPE haptic_gateway_epoch gauge\nhaptic_gateway_epoch {epoch}\n{lease_age}{sensors}",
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

/// Each online robot's sensor health as its node last published it: the
/// levels (0 ok, 1 warn, 2 error), the tare and its alarm, the reflex's
/// window and the noise of its inputs, and per channel the measured noise,
/// its floor and the saturation margin.
pub fn sensor_metrics<'a>(robots: impl Iterator<Item = &'a api::RobotView>) -> String {
    use haptic_proto::health::{ChannelHealth, SensorHealth};
    type Robot = fn(&SensorHealth) -> Option<f64>;
    type Channel = fn(&ChannelHealth) -> f64;
    let per_robot: [(&str, &str, Robot); 9] = [
        (
            "haptic_sensor_health",
            "The robot's sensor health: 0 ok, 1 warn, 2 error.",
            |h| Some(f64::from(h.level.ros_level())),
        ),
        (
            "haptic_tared",
            "Whether the robot's tare has learned the sensors' bias.",
            |h| Some(f64::from(u8::from(h.tare.tared))),
        ),
        (
            "haptic_tare_alarm",
            "Whether the robot could not tare within tare.alarm_after_s.",
            |h| Some(f64::from(u8::from(h.tare.alarm.is_some()))),
        ),
        (
            "haptic_tare_age_seconds",
            "Since the robot's bias was last learned or re-zeroed, s.",
            |h| h.tare.since_s,
        ),
        (
            "haptic_sample_rate_hertz",
            "The robot's sample rate, measured from the samples' times.",
            |h| Some(h.rate_hz),
        ),
        (
            "haptic_reflex_rate_window_seconds",
            "The window of the rate stop's line fit, as the noise needs it, s.",
            |h| Some(h.reflex.rate_window_s),
        ),
        (
            "haptic_reflex_force_noise_newtons",
            "The 1-sigma the measured noise gives the force stop's |F|, N.",
            |h| Some(h.reflex.force_noise_n),
        ),
        (
            "haptic_reflex_rate_noise_newtons_per_second",
            "The 1-sigma the measured noise gives the rate stop's d|F|/dt, N/s.",
            |h| Some(h.reflex.rate_noise_n_per_s),
        ),
        (
            "haptic_sensor_records_lost_total",
            "Records the robot's sensor source lost (a Net F/T counts them).",
            |h| h.records_lost.map(|n| n as f64),
        ),
    ];
    let per_channel: [(&str, &str, Channel); 4] = [
        (
            "haptic_sensor_channel_health",
            "A channel's health: 0 ok, 1 warn, 2 error.",
            |c| f64::from(c.level.ros_level()),
        ),
        (
            "haptic_sensor_channel_noise",
            "A channel's measured 1-sigma white noise, in its unit.",
            |c| c.noise,
        ),
        (
            "haptic_sensor_channel_noise_floor",
            "The lowest noise a channel has shown, in its unit.",
            |c| c.noise_floor,
        ),
        (
            "haptic_sensor_channel_saturation_margin",
            "node.saturation_n less a channel's largest recent reading.",
            |c| c.saturation_margin,
        ),
    ];
    let healths: Vec<(&str, &SensorHealth)> = robots
        .filter(|r| r.online)
        .filter_map(|r| Some((r.id.as_str(), r.state.as_ref()?.health.as_ref()?)))
        .collect();
    let mut out = String::new();
    let head = |out: &mut String, name: &str, help: &str| {
        let kind = if name.ends_with("_total") {
            "counter"
        } else {
            "gauge"
        };
        out.push_str(&format!("# HELP {name} {help}\n# TYPE {name} {kind}\n"));
    };
    for (name, help, value) in per_robot {
        head(&mut out, name, help);
        for (robot, h) in &healths {
            if let Some(v) = value(h) {
                out.push_str(&format!("{name}{{robot=\"{robot}\"}} {v}\n"));
            }
        }
    }
    for (name, help, value) in per_channel {
        head(&mut out, name, help);
        for (robot, h) in &healths {
            for sensor in &h.sensors {
                for c in &sensor.channels {
                    out.push_str(&format!(
                        "{name}{{robot=\"{robot}\",sensor=\"{}\",channel=\"{}\",unit=\"{}\"}} {}\n",
                        label(&sensor.name),
                        label(&c.name),
                        label(&c.unit),
                        value(c)
                    ));
                }
            }
        }
    }
    out
}

/// A Prometheus label value: backslash, quote and newline escaped (the
/// names come from the robots' own states).
fn label(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}
