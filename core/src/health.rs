//! The sensor health a node publishes: what [`crate::monitor`] measured of
//! each channel, the tare, and the reflex as it runs on that noise, each
//! with a level (ROS's OK / WARN / ERROR) and why.
//!
//! | level | when |
//! |---|---|
//! | warn | a channel's noise [`RISE_WARN`] times the floor it showed (a loose cable, interference), or [`BOUND_WARN`] times the configured noise (`sensors.noise_n`, `torque_noise_nm`); a reading within [`NEAR_SATURATION`] of `node.saturation_n`; the touch thresholds raised by the noise (light touches are not seen); not tared yet |
//! | error | a reading at saturation; the noise of the stops' inputs within [`FORCE_SIGMAS`] (force) or [`RATE_SIGMAS`] (rate) of their thresholds (noise alone would trip them); not tared `tare.alarm_after_s` after start-up (the alarm); a steady force the provisional tare cannot explain |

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
/// `node.saturation_n`, the records the source lost (when it can tell) and
/// what is wrong with how it times its samples (a warning).
pub fn assess(
    pipeline: &Pipeline,
    t: f64,
    saturation_n: f64,
    records_lost: Option<u64>,
    source_note: Option<&str>,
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
    if let Some(note) = source_note {
        overall.add(HealthLevel::Warn, clip(note.to_owned(), 300));
    }
    SensorHealth {
        level: overall.level(),
        message: overall.message(),
        // Within the documented range whatever the samples' times did.
        rate_hz: monitor.rate_hz().unwrap_or(0.0).clamp(0.0, 1e6),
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
    // (Within their documented ranges whatever the samples did: a state
    // that cannot be encoded would not be published at all.)
    ReflexHealth {
        force_threshold_n,
        rate_threshold_n_per_s,
        rate_window_s: r.window_s(),
        force_noise_n: force_noise_n.clamp(0.0, 1e6),
        rate_noise_n_per_s: rate_noise_n_per_s.clamp(0.0, 1e9),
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
        (None, _) if tare.unexplained_n().is_some() => {
            let n = tare.unexplained_n().unwrap_or_default();
            overall.add(
                HealthLevel::Error,
                format!(
                    "a steady {n:.1} N on the shell that the start-up tare cannot explain: a load rests on it, or rested on it when the node started and is gone (then restart the node with nothing on the shell; node.tare_file lets the tare tell); following is held meanwhile"
                ),
            );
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NodeConfig;
    use crate::pipeline::Motion;
    use crate::sim::{SensorErrors, SimArmor};

    /// A default pipeline fed `seconds` of an untouched armor whose
    /// channels have the given noise (from `from` on), sampled at 1 kHz.
    fn feed(p: &mut Pipeline, armor: &mut SimArmor, from: f64, seconds: f64) -> f64 {
        let mut r = vec![0.0; p.channels()];
        let mut t = from;
        while t < from + seconds {
            armor.readings(t, &[], &Motion::at_rest(), &mut r);
            p.process(t, &r, &Motion::at_rest());
            t += 1e-3;
        }
        t
    }

    fn armor(p: &Pipeline, noise_n: f64, seed: u64) -> SimArmor {
        SimArmor::new(
            p.solver().layout().clone(),
            NodeConfig::default().validate().unwrap().mass,
            SensorErrors {
                noise_n,
                ..SensorErrors::default()
            },
            seed,
        )
    }

    #[test]
    fn a_quiet_sensor_is_ok_a_rising_noise_a_warning_and_noise_the_stops_cannot_take_an_error() {
        let mut p = Pipeline::new(NodeConfig::default().validate().unwrap());
        let mut quiet = armor(&p, 0.02, 1);
        let t = feed(&mut p, &mut quiet, 0.0, 2.0);
        let h = assess(&p, t, 200.0, None, None);
        assert_eq!(h.level, HealthLevel::Ok, "{}", h.message);
        assert!(h.tare.tared && h.tare.alarm.is_none());
        let fz = &h.sensors[0].channels[2];
        assert!((fz.noise / 0.02 - 1.0).abs() < 0.15, "{}", fz.noise);
        assert!(fz.saturation_margin > 190.0, "{}", fz.saturation_margin);
        // A loose connector: five times the noise. A warning, naming the
        // channels and their floor.
        let mut loose = armor(&p, 0.1, 1);
        let t = feed(&mut p, &mut loose, t, 1.5);
        let h = assess(&p, t, 200.0, None, None);
        assert_eq!(h.level, HealthLevel::Warn, "{}", h.message);
        assert!(
            h.sensors[0].message.contains("times the") && h.message.contains("sensor 1"),
            "{}",
            h.message
        );
        // Beyond what the stops take (the rate fit at its longest): an
        // error, saying which stop.
        let mut wild = armor(&p, 0.6, 1);
        let t = feed(&mut p, &mut wild, t, 1.5);
        let h = assess(&p, t, 200.0, None, None);
        assert_eq!(h.level, HealthLevel::Error, "{}", h.message);
        assert!(
            h.message.contains("would trip the rate stop"),
            "{}",
            h.message
        );
        assert!(h.reflex.rate_window_s > 0.003, "{:?}", h.reflex);
    }

    #[test]
    fn the_contacts_sigma_follows_the_noise_measured_not_the_noise_configured() {
        // Told 0.2 N, the sensors have 0.02 N: once measured, a press is
        // located with the sigma a node told 0.02 N gives.
        let press = |noise_configured: f64| {
            let mut config = NodeConfig::default();
            config.sensors.noise_n = noise_configured;
            let setup = config.validate().unwrap();
            let mut p = Pipeline::new(setup);
            let mut a = armor(&p, 0.02, 3);
            let t = feed(&mut p, &mut a, 0.0, 1.0);
            let force = crate::sim::PointForce {
                point: crate::math::Vec3::new(0.03, 0.01, 0.107),
                force: crate::math::Vec3::new(0.0, 0.0, -3.0),
            };
            let mut r = vec![0.0; p.channels()];
            a.readings(t, &[force], &Motion::at_rest(), &mut r);
            let o = p.process(t, &r, &Motion::at_rest());
            o.contact.located.expect("located").sigma.norm()
        };
        let (told_right, told_wrong) = (press(0.02), press(0.2));
        assert!(
            (told_wrong / told_right - 1.0).abs() < 0.1,
            "sigma {told_wrong} told 0.2 N, {told_right} told 0.02 N"
        );
    }
}
