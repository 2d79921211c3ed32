//! The safety reflex, the paper's first rule: on every sample, `|F|` above
//! `F_th` (`recognition.emergency_force_n`) or `|F|` growing faster than
//! `dF_th` (`recognition.emergency_force_rate_n_per_s`) is an emergency.
//!
//! It is its own state, apart from everything that only makes recognition
//! convenient: it runs from the first sample after start-up, on the
//! provisional bias before the tare has learned one, while a phantom is
//! suspected, during a touch of any kind, and across a configuration push
//! (the new pipeline takes over its samples, so the rate is known on the
//! very next sample). `|F|` and its rate come from a short least-squares
//! line fit ([`Trend`]): a two-sample difference would turn 0.05 N of
//! noise into over 100 N/s.
//!
//! The fit's window is `recognition.force_rate_window_s`, or longer when
//! the sensors' measured noise needs it: the rate's noise (the slope of a
//! line fitted to `n` samples `dt` apart has a 1-sigma of
//! `sigma sqrt(12 / (n (n^2 - 1))) / dt`) is kept [`RATE_SIGMAS`] times
//! below `dF_th`, within [`MAX_WINDOW_S`]. Sensors of 0.05 N a channel at
//! 1 kHz keep the configured 3 ms; 0.1 N a channel on three sensors needs
//! 5 ms (a slap is then stopped about a millisecond later), where the 3 ms
//! fit would stop light touches on noise alone (measured: 17 false stops
//! in 120 touches).
//!
//! The rate needs samples over half the window: at a stream's start (and
//! after a gap longer than the window) it is known from the second sample
//! at 250 Hz to 1 kHz, from the 13th at 8 kHz (1.5 ms); the force's test
//! needs only the sample.

use crate::math::Vec3;
use crate::recognition::{Fit, RecognitionConfig, Trend};
use haptic_proto::EmergencyCause;

/// The reflex's state: the recent external force and the thresholds.
#[derive(Debug, Clone)]
pub struct Reflex {
    trend: Trend,
    force_n: f64,
    rate_n_per_s: f64,
    /// The configured window, s, and the force's measured noise (the
    /// largest component's 1-sigma, N) at the measured sample rate (Hz).
    configured_s: f64,
    noise: Option<(f64, f64)>,
}

/// The rate's noise stays this many times below `dF_th`.
pub const RATE_SIGMAS: f64 = 7.0;

/// The longest window the noise may ask for, s (the envelope's default
/// bound on `recognition.force_rate_window_s`).
pub const MAX_WINDOW_S: f64 = 0.01;

/// The 1-sigma of the slope of a line fitted over `window_s` to samples
/// of 1-sigma `sigma` taken at `rate_hz` (at least the last two samples,
/// as the fit takes them).
pub fn rate_noise(sigma: f64, rate_hz: f64, window_s: f64) -> f64 {
    let dt = 1.0 / rate_hz;
    let n = ((window_s * rate_hz + 1e-9).floor() + 1.0).max(2.0);
    sigma * (12.0 / (n * (n * n - 1.0))).sqrt() / dt
}

/// What the reflex says of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The fitted force, its magnitude and their rates.
    pub fit: Fit,
    /// Which threshold the sample is above, if any (the force's first).
    pub trip: Option<EmergencyCause>,
}

impl Reflex {
    pub fn new(config: &RecognitionConfig) -> Reflex {
        Reflex {
            trend: Trend::new(config.force_rate_window_s),
            force_n: config.emergency_force_n,
            rate_n_per_s: config.emergency_force_rate_n_per_s,
            configured_s: config.force_rate_window_s,
            noise: None,
        }
    }

    /// Takes new thresholds and window, keeping the samples seen.
    pub fn retune(&mut self, config: &RecognitionConfig) {
        self.force_n = config.emergency_force_n;
        self.rate_n_per_s = config.emergency_force_rate_n_per_s;
        self.configured_s = config.force_rate_window_s;
        self.fit_window();
    }

    /// The force's noise as measured (its largest component's 1-sigma, N)
    /// and the sample rate (Hz): the window lengthens if the rate's noise
    /// needs it.
    pub fn set_noise(&mut self, sigma_n: f64, rate_hz: f64) {
        self.noise = Some((sigma_n, rate_hz));
        self.fit_window();
    }

    fn fit_window(&mut self) {
        let mut w = self.configured_s;
        if let Some((sigma, rate)) = self.noise {
            let want = self.rate_n_per_s / RATE_SIGMAS;
            // Lengthened a sample period at a time: the noise falls with it.
            while rate_noise(sigma, rate, w) > want && w < MAX_WINDOW_S {
                w = (w + 1.0 / rate).min(MAX_WINDOW_S);
            }
        }
        self.trend.set_window(w);
    }

    /// The 1-sigma of the fitted rate the measured noise gives, N/s.
    pub fn rate_noise(&self) -> Option<f64> {
        self.noise
            .map(|(sigma, rate)| rate_noise(sigma, rate, self.window_s()))
    }

    /// The external force of the sample at `t`, armor frame, N.
    pub fn check(&mut self, t: f64, force: Vec3) -> Verdict {
        let fit = self.trend.push(t, force);
        let trip = if fit.magnitude > self.force_n {
            Some(EmergencyCause::Force)
        } else if fit.magnitude_rate > self.rate_n_per_s {
            Some(EmergencyCause::ForceRate)
        } else {
            None
        };
        Verdict { fit, trip }
    }

    /// The thresholds: `F_th` (N) and `dF_th` (N/s).
    pub fn thresholds(&self) -> (f64, f64) {
        (self.force_n, self.rate_n_per_s)
    }

    /// The fit's window, s.
    pub fn window_s(&self) -> f64 {
        self.trend.window_s()
    }
}

#[cfg(test)]
mod tests;
