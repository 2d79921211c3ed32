//! What a node measures about its sensors and its tare, as it publishes it
//! in its state ([`crate::msg::RobotState::health`]), on ROS 2's
//! `/diagnostics` and as the gateway shows it. Levels are ROS's
//! (`diagnostic_msgs/msg/DiagnosticStatus`: OK, WARN, ERROR).
//!
//! Declared once with [`section!`](crate::section): each field's type,
//! documented range and meaning here give the serde struct, the range
//! check naming the dotted path (every state a node publishes or a gateway
//! receives is checked) and the JSON Schema of the HTTP API.

use crate::ranges::{CHANNEL, DETAIL, SINCE_S};
use crate::schema::{any, chars, range};
use serde::{Deserialize, Serialize};

/// How a sensor, the tare or the node's sensing as a whole is doing.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum HealthLevel {
    #[default]
    Ok,
    /// Works, but something is off: a channel's noise well above the floor
    /// it showed, above what the configuration expects, a reading near
    /// saturation, the tare not learned for a while.
    Warn,
    /// Beyond what the stops and the recognition tolerate: the noise would
    /// trip a stop or start touches by itself, a channel saturated.
    Error,
}

impl HealthLevel {
    /// ROS's `DiagnosticStatus.level` byte: 0, 1, 2.
    pub fn ros_level(self) -> u8 {
        self as u8
    }

    /// The word, as on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            HealthLevel::Ok => "ok",
            HealthLevel::Warn => "warn",
            HealthLevel::Error => "error",
        }
    }
}

impl std::fmt::Display for HealthLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

crate::any_value!(
    HealthLevel = [HealthLevel::Ok, HealthLevel::Warn, HealthLevel::Error],
    "How a sensor, the tare or the node's sensing is doing: ok, warn or error (ROS's diagnostic levels)."
);

crate::section! {
    required;
    /// What the node measures about its sensors and its tare.
    pub struct SensorHealth {
        /// The worst level of the sensors, the tare and the reflex.
        pub level: HealthLevel = HealthLevel::Ok; any(),
        /// What is wrong when the level is not ok, the most serious first
        /// (0 to 1000 characters).
        pub message: String = String::new(); DETAIL,
        /// The sample rate measured from the samples' own times, Hz (0
        /// until measured).
        pub rate_hz: f64 = 0.0; range(0.0, 1e6),
        /// The safety reflex as it runs on this noise.
        pub reflex: ReflexHealth = ReflexHealth::default(); any(),
        pub tare: TareHealth = TareHealth::default(); any(),
        /// Each sensor: the three-axis ones in the configuration's order,
        /// or the one six-axis sensor (1 to 64).
        pub sensors: Vec<SensorStatus> = Vec::new(); any().items(1, 64),
        /// Records the source lost since start-up (a Net F/T counts them
        /// from its sequence numbers); absent when the source cannot tell.
        pub records_lost: Option<u64> = None; any(),
    }
}

crate::section! {
    required;
    /// The stops as they run: thresholds, the rate fit's window (longer
    /// than configured when the noise needs it) and the noise of their
    /// inputs.
    pub struct ReflexHealth {
        /// F_th, N.
        pub force_threshold_n: f64 = 0.0; range(0.0, 1e6),
        /// dF_th, N/s.
        pub rate_threshold_n_per_s: f64 = 0.0; range(0.0, 1e9),
        /// The window of the line fit giving |F| and its rate, s.
        pub rate_window_s: f64 = 0.0; range(0.0, 1.0),
        /// The 1-sigma the measured noise gives the fitted |F|, N.
        pub force_noise_n: f64 = 0.0; range(0.0, 1e6),
        /// ... and its rate, N/s.
        pub rate_noise_n_per_s: f64 = 0.0; range(0.0, 1e9),
        /// The touch thresholds in use (raised above the configured ones
        /// when the noise would cross them): contact, N.
        pub contact_threshold_n: f64 = 0.0; range(0.0, 1e6),
        /// ... release, N.
        pub release_threshold_n: f64 = 0.0; range(0.0, 1e6),
    }
}

crate::section! {
    required;
    /// The tare: the sensors' bias (as a wrench) and how it is doing.
    pub struct TareHealth {
        pub level: HealthLevel = HealthLevel::Ok; any(),
        /// The bias is learned (until then the stops run on a provisional
        /// one, and nothing else is recognised).
        pub tared: bool = false; any(),
        /// Not tared `tare.alarm_after_s` after start-up: why, with the
        /// noise measured. An alarm that clears once tared (1 to 1000
        /// characters).
        pub alarm: Option<String> = None; chars(1, 1000),
        /// Since the bias was last learned, re-zeroed or cleared of a
        /// phantom, s; absent before the first.
        pub since_s: Option<f64> = None; SINCE_S,
        /// The bias the stops run on, its force, N (the provisional one
        /// until tared).
        pub bias_force_n: [f64; 3] = [0.0; 3]; CHANNEL,
        /// ... its moment, N m.
        pub bias_moment_nm: [f64; 3] = [0.0; 3]; CHANNEL,
        /// How fast the bias's force moves, N/s, over its re-zeros and
        /// drift tracking (absent until a minute of it).
        pub drift_n_per_s: Option<f64> = None; range(0.0, 1e6),
    }
}

crate::section! {
    required;
    /// One sensor and its channels.
    pub struct SensorStatus {
        /// `sensor 1`, `sensor 2`, ... (three-axis), or `six-axis`.
        pub name: String = String::new(); chars(1, 64),
        /// The worst level of its channels.
        pub level: HealthLevel = HealthLevel::Ok; any(),
        /// What is wrong when not ok (0 to 1000 characters).
        pub message: String = String::new(); DETAIL,
        /// Its channels, in the readings' order (3 or 6).
        pub channels: Vec<ChannelHealth> = Vec::new(); any().items(3, 6),
    }
}

crate::section! {
    required;
    /// One channel of a sensor, in its unit.
    pub struct ChannelHealth {
        /// `fx`, `fy`, `fz` (the sensor's own axes), `mx`, `my`, `mz` for
        /// a six-axis sensor's torques (1 to 8 characters).
        pub name: String = String::new(); chars(1, 8),
        /// `N`, or `N m` for torques (1 to 8 characters).
        pub unit: String = String::new(); chars(1, 8),
        pub level: HealthLevel = HealthLevel::Ok; any(),
        /// The 1-sigma white noise measured now.
        pub noise: f64 = 0.0; range(0.0, 1e6),
        /// The lowest it has been since start-up (the floor a rise is
        /// judged against).
        pub noise_floor: f64 = 0.0; range(0.0, 1e6),
        /// The mean reading the last time the shell was untouched: the
        /// channel's bias and its share of the shell's weight.
        pub level_reading: Option<f64> = None; CHANNEL,
        /// How fast that reading moves at a constant orientation, per
        /// second (absent until a minute of it).
        pub drift_per_s: Option<f64> = None; CHANNEL,
        /// `node.saturation_n` less the largest reading of the last
        /// second.
        pub saturation_margin: f64 = 0.0; CHANNEL,
    }
}
