//! The sensor health a node publishes: what [`crate::monitor`] measured of
//! each channel, the tare, and the reflex as it runs on that noise, each
//! with a level (ROS's OK / WARN / ERROR) and why.
//!
//! | level | when |
//! |---|---|
//! | warn | a channel's noise [`RISE_WARN`] times the floor it showed (a loose cable, interference), or [`BOUND_WARN`] times the configured noise (`sensors.noise_n`, `torque_noise_nm`); a reading within [`NEAR_SATURATION`] of `node.saturation_n`; the touch thresholds raised by the noise (light touches are not seen); not tared yet |
//! | error | a reading at saturation; the noise of the stops' inputs within [`FORCE_SIGMAS`] (force) or [`RATE_SIGMAS`] (rate) of their thresholds (noise alone would trip them); not tared `tare.alarm_after_s` after start-up (the alarm) |

use crate::compensation::TareStatus;
use crate::monitor::ChannelStats;
use crate::pipeline::Pipeline;
use crate::sensors::SensorLayout;
use haptic_proto::health::{
    ChannelHealth, HealthLevel, ReflexHealth, SensorHealth, SensorStatus, TareHealth,
};
use haptic_proto::schema::clip;

/// A channel whose noise rose this many times over its floor is a warning.
pub const RISE_WARN: f64 = 3.0;
/// A channel this many times noisier than configured is a warning.
pub const BOUND_WARN: f64 = 5.0;
/// A reading within this share of `node.saturation_n` is a warning.
pub const NEAR_SATURATION: f64 = 0.1;
/// The force stop's threshold within this many sigmas of its input's
/// noise is an error.
pub const FORCE_SIGMAS: f64 = 10.0;
/// The rate stop's threshold within this many sigmas of its input's noise
/// is an error (the fit's window lengthens to keep
/// [`crate::reflex::RATE_SIGMAS`]; this is when it cannot).
pub const RATE_SIGMAS: f64 = 5.0;

/// Problems at one level, the most serious first.
#[derive(Debug, Default)]
struct Findings(Vec<(HealthLevel, String)>);

impl Findings {
    fn add(&mut self, level: HealthLevel, why: String) {
        self.0.push((level, why));
    }

    fn level(&self) -> HealthLevel {
        self.0
            .iter()
            .map(|(l, _)| *l)
            .max()
            .unwrap_or(HealthLevel::Ok)
    }

    fn message(mut self) -> String {
        self.0.sort_by_key(|f| std::cmp::Reverse(f.0));
        let text = self
            .0
            .into_iter()
            .map(|(_, w)| w)
            .collect::<Vec<_>>()
            .join("; ");
        clip(text, 1000)
    }
}

/// The sensors' and the tare's health at loop time `t`, with
/// `node.saturation_n` and the records the source lost (when it can tell).
pub fn assess(
    pipeline: &Pipeline,
    t: f64,
    saturation_n: f64,
    records_lost: Option<u64>,
) -> SensorHealth {
    let monitor = pipeline.monitor();
    let measured = monitor.windows() > 0;
    let layout = pipeline.solver().layout();
    let names = channel_names(layout);
    let stats: Vec<&ChannelStats> = monitor.channels().collect();
    let per_sensor = match layout {
        SensorLayout::SixAxis { .. } => 6,
        SensorLayout::ThreeAxis { .. } => 3,
    };
    let mut overall = Findings::default();
    let mut sensors = Vec::new();
    for (b, (names, stats)) in names
        .chunks(per_sensor)
        .zip(stats.chunks(per_sensor))
        .enumerate()
    {
        let name = match layout {
            SensorLayout::SixAxis { .. } => "six-axis".to_owned(),
            SensorLayout::ThreeAxis { .. } => format!("sensor {}", b + 1),
        };
        let mut f = Findings::default();
        let channels = names
            .iter()
            .zip(stats)
            .map(|(&(channel_name, unit), s)| {
                let (health, why) = channel(channel_name, unit, s, measured, saturation_n);
                if let Some(why) = why {
                    f.add(health.level, format!("{channel_name}: {why}"));
                }
                health
            })
            .collect();
        let level = f.level();
        let message = f.message();
        if level != HealthLevel::Ok {
            overall.add(level, format!("{name}: {message}"));
        }
        sensors.push(SensorStatus {
            name,
            level,
            message,
            channels,
        });
    }
    let reflex = reflex(pipeline, &mut overall);
    let tare = tare(pipeline, t, &mut overall);
    SensorHealth {
        level: overall.level(),
        message: overall.message(),
        rate_hz: monitor.rate_hz().unwrap_or(0.0),
        reflex,
        tare,
        sensors,
        records_lost,
    }
}

/// A channel's health, and why when it is not ok.
fn channel(
    name: &str,
    unit: &str,
    s: &ChannelStats,
    measured: bool,
    saturation_n: f64,
) -> (ChannelHealth, Option<String>) {
    let mut f = Findings::default();
    let margin = saturation_n - s.peak;
    if margin <= 0.0 {
        f.add(
            HealthLevel::Error,
            format!("saturated: read {:.1} {unit}", s.peak),
        );
    } else if margin < NEAR_SATURATION * saturation_n {
        f.add(
            HealthLevel::Warn,
            format!(
                "read {:.1} {unit}, within {:.0} % of saturation (node.saturation_n)",
                s.peak,
                NEAR_SATURATION * 100.0
            ),
        );
    }
    if measured && s.noise > RISE_WARN * s.floor {
        f.add(
            HealthLevel::Warn,
            format!(
                "noise {:.4} {unit}, {:.1} times the {:.4} it showed (a loose cable, interference?)",
                s.noise,
                s.noise / s.floor,
                s.floor
            ),
        );
    }
    if measured && s.noise > BOUND_WARN * s.prior {
        f.add(
            HealthLevel::Warn,
            format!(
                "noise {:.4} {unit}, {:.1} times the configured {:.4}",
                s.noise,
                s.noise / s.prior,
                s.prior
            ),
        );
    }
    let level = f.level();
    let health = ChannelHealth {
        name: name.to_owned(),
        unit: unit.to_owned(),
        level,
        noise: s.noise,
        noise_floor: s.floor,
        level_reading: s.level,
        drift_per_s: s.drift_per_s,
        saturation_margin: margin,
    };
    (health, (level != HealthLevel::Ok).then(|| f.message()))
}

fn reflex(pipeline: &Pipeline, overall: &mut Findings) -> ReflexHealth {
    let r = pipeline.reflex();
    let (force_threshold_n, rate_threshold_n_per_s) = r.thresholds();
    let sd = pipeline.tare().noise();
    let force_noise_n = sd[..3].iter().copied().fold(0.0, f64::max);
    let rate_noise_n_per_s = r.rate_noise().unwrap_or(0.0);
    let (contact, release) = pipeline.recognizer().thresholds();
    let configured = &pipeline.recognizer().params().config;
    if pipeline.monitor().windows() > 0 {
        if force_threshold_n < FORCE_SIGMAS * force_noise_n {
            overall.add(
                HealthLevel::Error,
                format!(
                    "the force's noise ({force_noise_n:.3} N) is within {FORCE_SIGMAS} sigmas of the force stop's {force_threshold_n} N"
                ),
            );
        }
        if rate_threshold_n_per_s < RATE_SIGMAS * rate_noise_n_per_s {
            overall.add(
                HealthLevel::Error,
                format!(
                    "the force rate's noise ({rate_noise_n_per_s:.0} N/s over {:.1} ms) would trip the rate stop ({rate_threshold_n_per_s} N/s)",
                    r.window_s() * 1e3
                ),
            );
        }
        if contact > configured.contact_threshold_n + 1e-9 {
            overall.add(
                HealthLevel::Warn,
                format!(
                    "the noise raises the touch thresholds to {contact:.2} / {release:.2} N (configured {} / {}): lighter touches are not seen",
                    configured.contact_threshold_n, configured.release_threshold_n
                ),
            );
        }
    }
    ReflexHealth {
        force_threshold_n,
        rate_threshold_n_per_s,
        rate_window_s: r.window_s(),
        force_noise_n,
        rate_noise_n_per_s,
        contact_threshold_n: contact,
        release_threshold_n: release,
    }
}

fn tare(pipeline: &Pipeline, t: f64, overall: &mut Findings) -> TareHealth {
    let tare = pipeline.tare();
    let alarm = pipeline.tare_alarm(t).map(|a| clip(a, 1000));
    let level = match (&alarm, tare.status()) {
        (Some(a), _) => {
            overall.add(HealthLevel::Error, a.clone());
            HealthLevel::Error
        }
        (None, TareStatus::Waiting | TareStatus::Touched { .. }) => {
            overall.add(
                HealthLevel::Warn,
                format!("not tared yet: {}", tare.status()),
            );
            HealthLevel::Warn
        }
        _ => HealthLevel::Ok,
    };
    let bias = tare
        .bias()
        .or(pipeline.provisional_bias())
        .unwrap_or_default();
    TareHealth {
        level,
        tared: tare.is_ready(),
        alarm,
        since_s: tare.changed_t().map(|c| (t - c).max(0.0)),
        bias_force_n: bias.force.into(),
        bias_moment_nm: bias.moment.into(),
        drift_n_per_s: tare.drift_n_per_s(),
    }
}

/// Each channel's name and unit, in the readings' order.
fn channel_names(layout: &SensorLayout) -> Vec<(&'static str, &'static str)> {
    match layout {
        SensorLayout::ThreeAxis { sensors, .. } => sensors
            .iter()
            .flat_map(|_| [("fx", "N"), ("fy", "N"), ("fz", "N")])
            .collect(),
        SensorLayout::SixAxis { .. } => vec![
            ("fx", "N"),
            ("fy", "N"),
            ("fz", "N"),
            ("mx", "N m"),
            ("my", "N m"),
            ("mz", "N m"),
        ],
    }
}
