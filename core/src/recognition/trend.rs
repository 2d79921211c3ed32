//! Force value and rate from a short least-squares line fit.
//!
//! A plain two-sample difference of a force with 0.05 N of noise per sensor
//! axis at 1 kHz has a noise of over 100 N/s per axis, a quarter of the
//! emergency threshold. Fitting a line to the last few milliseconds cuts that
//! to about 40 N/s (4 samples) while a slap's rising edge still shows within
//! 2-3 samples; a first-order low-pass of the same lag would blur the edge.
//!
//! The fit runs on the force vector and on its magnitude together: the
//! emergency test uses the rate of the magnitude (an impact makes the force
//! grow), which a finger's friction building up sideways as a stroke starts
//! barely moves, while it can swing the vector by over 400 N/s.

use crate::math::Vec3;
use nalgebra::Vector4;

/// Ring capacity: the longest window the configuration allows (50 ms) at
/// the fastest rate a node runs at (10 kHz) is 500 samples.
const CAP: usize = 512;

#[derive(Debug, Clone)]
pub struct Trend {
    window_s: f64,
    times: [f64; CAP],
    /// (Fx, Fy, Fz, |F|).
    values: [Vector4<f64>; CAP],
    /// Index of the newest sample.
    head: usize,
    len: usize,
}

/// The fitted line at the newest sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// Fitted force at the newest sample's time, N.
    pub value: Vec3,
    /// Slope, N/s.
    pub rate: Vec3,
    /// Fitted |F| at the newest sample's time, N.
    pub magnitude: f64,
    /// Slope of |F|, N/s (positive when the force grows).
    pub magnitude_rate: f64,
}

impl Fit {
    fn from(value: Vector4<f64>, rate: Vector4<f64>) -> Fit {
        Fit {
            value: value.xyz(),
            rate: rate.xyz(),
            magnitude: value.w,
            magnitude_rate: rate.w,
        }
    }
}

impl Trend {
    pub fn new(window_s: f64) -> Trend {
        Trend {
            window_s,
            times: [0.0; CAP],
            values: [Vector4::zeros(); CAP],
            head: CAP - 1,
            len: 0,
        }
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// The fit's window, s.
    pub fn window_s(&self) -> f64 {
        self.window_s
    }

    /// Fits over `window_s` from now on, keeping the samples seen (the
    /// next sample's fit uses them).
    pub fn set_window(&mut self, window_s: f64) {
        self.window_s = window_s;
    }

    /// Adds a sample and fits the samples of the last `window_s` seconds.
    pub fn push(&mut self, t: f64, f: Vec3) -> Fit {
        self.head = (self.head + 1) % CAP;
        self.times[self.head] = t;
        let f = Vector4::new(f.x, f.y, f.z, f.norm());
        self.values[self.head] = f;
        self.len = (self.len + 1).min(CAP);
        // Samples within the window, newest first, and at least the one
        // before the newest: at a rate slower than the window (250 Hz and a
        // 3 ms window) the fit is the last two samples' slope.
        let mut n = 0;
        while n < self.len {
            let i = (self.head + CAP - n) % CAP;
            if n >= 2 && t - self.times[i] > self.window_s + 1e-9 {
                break;
            }
            n += 1;
        }
        self.len = n.max(1);
        // A fit over much less than the window (the stream just started,
        // at a rate the window holds many samples of) would have the
        // noise of a two-sample difference at that rate: no rate yet.
        let oldest = self.times[(self.head + CAP - (n - 1)) % CAP];
        if t - oldest < 0.5 * self.window_s {
            return Fit::from(f, Vector4::zeros());
        }
        let (mut st, mut sf) = (0.0, Vector4::zeros());
        for k in 0..n {
            let i = (self.head + CAP - k) % CAP;
            st += self.times[i] - t;
            sf += self.values[i];
        }
        let nf = n as f64;
        let (tm, fm) = (st / nf, sf / nf);
        let (mut stt, mut stf) = (0.0, Vector4::zeros());
        for k in 0..n {
            let i = (self.head + CAP - k) % CAP;
            let dt = self.times[i] - t - tm;
            stt += dt * dt;
            stf += (self.values[i] - fm) * dt;
        }
        if stt <= 1e-18 {
            return Fit::from(f, Vector4::zeros());
        }
        let rate = stf / stt;
        Fit::from(fm - rate * tm, rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_is_fitted_exactly() {
        let mut trend = Trend::new(0.003);
        let mut fit = None;
        for i in 0..10 {
            let t = i as f64 * 1e-3;
            fit = Some(trend.push(t, Vec3::new(100.0 * t, -50.0 * t, 2.0)));
        }
        let fit = fit.unwrap();
        assert!((fit.rate - Vec3::new(100.0, -50.0, 0.0)).norm() < 1e-9);
        assert!((fit.value - Vec3::new(0.9, -0.45, 2.0)).norm() < 1e-12);
        // |F| = sqrt(12500 t^2 + 4) is nearly linear over the 3 ms window:
        // the fitted slope is its derivative at the window's middle.
        let tc: f64 = 0.0075;
        let slope = 12500.0 * tc / (12500.0 * tc * tc + 4.0).sqrt();
        assert!(
            (fit.magnitude_rate - slope).abs() < 0.5,
            "{} vs {slope}",
            fit.magnitude_rate
        );
    }

    #[test]
    fn friction_swinging_the_force_sideways_barely_moves_the_magnitude() {
        let mut trend = Trend::new(0.003);
        let mut worst: f64 = 0.0;
        for i in 0..20 {
            // 3 N pressing down; from sample 10 on, 1.5 N of friction appears at once.
            let side = if i >= 10 { 1.5 } else { 0.0 };
            let fit = trend.push(i as f64 * 1e-3, Vec3::new(side, 0.0, -3.0));
            worst = worst.max(fit.magnitude_rate);
            if i == 11 {
                assert!(
                    fit.rate.norm() > 400.0,
                    "the vector rate does see it: {}",
                    fit.rate.norm()
                );
            }
        }
        assert!(worst < 200.0, "magnitude rate {worst}");
    }

    #[test]
    fn the_window_drops_old_samples() {
        let mut trend = Trend::new(0.003);
        for i in 0..10 {
            trend.push(
                i as f64 * 1e-3,
                Vec3::new(if i < 6 { 50.0 } else { 0.0 }, 0.0, 0.0),
            );
        }
        // The last four samples (6..9) are all zero: no rate left.
        let fit = trend.push(0.010, Vec3::zeros());
        assert!(fit.rate.norm() < 1e-9, "{fit:?}");
    }

    #[test]
    fn a_window_shorter_than_the_period_still_fits_two_samples() {
        // 250 Hz with a 3 ms window: the slope of the last two samples.
        let mut trend = Trend::new(0.003);
        trend.push(0.0, Vec3::new(0.0, 0.0, 1.0));
        let fit = trend.push(0.004, Vec3::new(0.0, 0.0, 3.0));
        assert!((fit.rate.z - 500.0).abs() < 1e-9, "{fit:?}");
        assert!((fit.magnitude_rate - 500.0).abs() < 1e-9, "{fit:?}");
    }

    #[test]
    fn the_first_samples_of_a_fast_stream_give_no_rate() {
        // 8 kHz: two samples 0.125 ms apart would turn 0.05 N of noise
        // into 560 N/s.
        let mut trend = Trend::new(0.003);
        trend.push(0.0, Vec3::new(0.0, 0.0, 0.0));
        let fit = trend.push(0.000125, Vec3::new(0.0, 0.0, 0.07));
        assert_eq!(fit.magnitude_rate, 0.0);
    }

    #[test]
    fn repeated_timestamps_do_not_divide_by_zero() {
        let mut trend = Trend::new(0.003);
        trend.push(1.0, Vec3::new(1.0, 0.0, 0.0));
        let fit = trend.push(1.0, Vec3::new(3.0, 0.0, 0.0));
        assert!(fit.rate.iter().all(|r| r.is_finite()));
    }
}
