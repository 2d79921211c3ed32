//! What the node measures about its own sensors, sample by sample: each
//! channel's white noise and the floor it has shown, its level while the
//! shell is untouched and how fast that level drifts, its largest recent
//! reading, and the sample rate. `sensors.noise_n` (and a six-axis
//! sensor's `torque_noise_nm`) is only the prior until the first window is
//! measured, and an alarm bound; the tare, the contact's uncertainty and
//! the sensor health run on what is measured here.
//!
//! # Noise
//! A channel's white noise is measured on its second divided difference,
//! scaled so that white noise of 1-sigma `s` gives values of 1-sigma `s`
//! whatever the sample times (jitter, lost samples):
//!
//! ```text
//! z = ((x2 - x1) / h2 - (x1 - x0) / h1) / sqrt(1/h2^2 + (1/h1 + 1/h2)^2 + 1/h1^2)
//! ```
//!
//! `z` is zero on any straight line (the shell's weight, a drift, a slow
//! push, an overload ramp), and passes a sinusoid of frequency `f` at about
//! `(2 sin(pi f h))^2 / sqrt(6)` of its amplitude: a hand's tremor (8-12 Hz)
//! at 0.3 % at 1 kHz and 2.6 % at 250 Hz. A tremor of 2 % of a 5 N lean
//! thus adds about 2 mN (in quadrature) to the noise measured at 250 Hz,
//! nothing at 1 kHz: the spectrum tells a hand from the sensors' noise, not
//! the level.
//!
//! Each window of `window_s` (the tare's) gives one estimate per channel:
//! the mean of `|z|`, each value clipped at [`CLIP`] times the current
//! estimate (a slap's few samples count no more than that each; in the
//! first window 20 times the configured noise), divided by `sqrt(2/pi)`
//! (the mean of `|z|` for Gaussian noise; the clipping costs under 0.1 %).
//! The channel's noise is the (lower) median of the last [`WINDOWS`]
//! windows' estimates: a touch's onset or release, which does pass the
//! difference, spoils a window now and then, never most of them. A rise of
//! the noise shows within about half a second.
//!
//! # Floor, level, drift, peak
//! - the **floor** is the lowest noise the channel has shown: it follows
//!   the noise down at once and up with a time constant of
//!   [`FLOOR_RISE_S`] (warm-up); noise well above it is a loose cable or
//!   interference ([`crate::health`]);
//! - the **level** is the channel's mean over the last window that was
//!   untouched throughout (it holds the channel's bias and its share of the
//!   shell's weight); its **drift** is the rate at which the level moves
//!   while the orientation stays, from two exponential averages (time
//!   constants [`LEVEL_FAST_S`] and [`LEVEL_SLOW_S`]: their difference over
//!   the difference of their time constants is the slope of a ramp);
//! - the **peak** is the largest `|reading|` of the last ten windows (the
//!   saturation margin's measure).

use crate::math::{Mat6, Mat6x3, Vec3};

/// No channel's noise is taken below this (its unit): the resolution of
/// the arithmetic on readings of a few newtons, far below any sensor's
/// noise (a noise-free simulation still tares).
pub const MIN_NOISE: f64 = 1e-6;

/// A value of `|z|` counts at most this many current sigmas.
pub const CLIP: f64 = 4.0;
/// ... and in the first window, this many of the configured noise (a slap
/// in the first 0.1 s must not pass for noise; a sensor 5 times noisier
/// than configured is measured whole).
const FIRST_CLIP: f64 = CLIP * 5.0;
/// The channel's noise is the median of this many windows' estimates.
pub const WINDOWS: usize = 9;
/// The floor follows a rise of the noise with this time constant, s.
pub const FLOOR_RISE_S: f64 = 3600.0;
/// The level's fast and slow averages, s.
pub const LEVEL_FAST_S: f64 = 5.0;
pub const LEVEL_SLOW_S: f64 = 50.0;
/// The peak is the largest reading of this many windows.
const PEAK_WINDOWS: usize = 10;
/// Samples further apart than this do not make a difference (a gap in the
/// stream starts the differences over), s.
const MAX_GAP_S: f64 = 0.05;
/// `E|z| / sigma` for Gaussian noise, clipped at [`CLIP`] sigmas.
const MEAN_ABS: f64 = 0.797_88;
/// The armor's gravity direction may move this much (a unit vector's
/// change) and the level still counts as the same orientation's.
const SAME_ORIENTATION: f64 = 1e-3;

/// What is measured of one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelStats {
    /// The configured 1-sigma noise (the prior, and the alarm bound's
    /// unit).
    pub prior: f64,
    /// 1-sigma white noise, the channel's unit (N, or N m for a six-axis
    /// sensor's torques); the prior until the first window.
    pub noise: f64,
    /// The lowest noise the channel has shown.
    pub floor: f64,
    /// The mean reading of the last untouched window.
    pub level: Option<f64>,
    /// How fast that level moves at a constant orientation, per s (once
    /// [`LEVEL_SLOW_S`] of untouched windows were seen).
    pub drift_per_s: Option<f64>,
    /// The largest `|reading|` of the last ten windows.
    pub peak: f64,
}

/// The channels' per-sample state, one array a quantity (the per-sample
/// loop runs down them, vectorized), apart from what only the window's end
/// reads.
#[derive(Debug, Clone, Default)]
struct Hot {
    /// The previous two readings, newest first.
    x0: Vec<f64>,
    x1: Vec<f64>,
    /// This window's clipped `|z|` sums and readings sums, the largest
    /// `|reading|`s.
    abs_z: Vec<f64>,
    sum: Vec<f64>,
    peak: Vec<f64>,
    /// A `|z|` counts at most this much ([`CLIP`] times the noise measured;
    /// in the first window [`FIRST_CLIP`] times the configured one).
    clip: Vec<f64>,
}

/// One channel's measures.
#[derive(Debug, Clone)]
struct Channel {
    /// The last windows' noise estimates (a ring) and the last windows'
    /// peaks.
    estimates: [f64; WINDOWS],
    peaks: [f64; PEAK_WINDOWS],
    stats: ChannelStats,
    /// The level's two averages.
    fast: f64,
    slow: f64,
}

/// Measures every channel of one sensor layout.
#[derive(Debug, Clone)]
pub struct SensorMonitor {
    window_s: f64,
    hot: Hot,
    channels: Vec<Channel>,
    /// The last sample intervals and the difference's weights they give.
    scale: ((f64, f64), (f64, f64)),
    /// The readings-to-wrench map of each block of three channels.
    maps: Vec<Mat6x3>,
    /// The previous two sample times, newest first, and how many of them
    /// the differences may use (0 to 2).
    t: [f64; 2],
    history: u8,
    /// This window: its first sample's time, its samples, its differences.
    start_t: f64,
    n: u32,
    nz: u32,
    /// Every sample of this window was untouched, at one orientation.
    untouched: bool,
    gravity: Vec3,
    /// Windows measured so far.
    windows: u64,
    /// The orientation the level's averages belong to, and when they were
    /// last updated and since when.
    level_gravity: Option<Vec3>,
    level_t: f64,
    level_since: f64,
    rate_hz: Option<f64>,
    wrench_cov: Mat6,
}

impl SensorMonitor {
    /// A monitor of the channels the block `maps` combine (three per
    /// block), with a prior 1-sigma noise for each channel, judged in
    /// windows of `window_s`.
    pub fn new(maps: Vec<Mat6x3>, prior: &[f64], window_s: f64) -> SensorMonitor {
        debug_assert_eq!(prior.len(), maps.len() * 3);
        let channels = prior
            .iter()
            .map(|&p| Channel {
                estimates: [p; WINDOWS],
                peaks: [0.0; PEAK_WINDOWS],
                stats: ChannelStats {
                    prior: p,
                    noise: p,
                    floor: p,
                    level: None,
                    drift_per_s: None,
                    peak: 0.0,
                },
                fast: 0.0,
                slow: 0.0,
            })
            .collect();
        let zeros = vec![0.0; prior.len()];
        let hot = Hot {
            x0: zeros.clone(),
            x1: zeros.clone(),
            abs_z: zeros.clone(),
            sum: zeros.clone(),
            peak: zeros,
            clip: prior.iter().map(|p| FIRST_CLIP * p).collect(),
        };
        let mut m = SensorMonitor {
            window_s,
            hot,
            channels,
            scale: ((f64::NAN, f64::NAN), (0.0, 0.0)),
            maps,
            t: [0.0; 2],
            history: 0,
            start_t: 0.0,
            n: 0,
            nz: 0,
            untouched: true,
            gravity: Vec3::zeros(),
            windows: 0,
            level_gravity: None,
            level_t: 0.0,
            level_since: 0.0,
            rate_hz: None,
            wrench_cov: Mat6::zeros(),
        };
        m.wrench_cov = m.covariance();
        m
    }

    /// Feeds one sample: its time, readings (one per channel), whether the
    /// shell was untouched, and the gravity direction in the armor frame
    /// (the level's drift is measured at one orientation). Returns true
    /// when a window closed on it (the noise may have changed).
    pub fn push(&mut self, t: f64, readings: &[f64], untouched: bool, gravity: &Vec3) -> bool {
        let h2 = t - self.t[0];
        let h1 = self.t[0] - self.t[1];
        if self.history > 0 && !(h2 > 0.0 && h2 <= MAX_GAP_S) {
            // Time went back, stood still or jumped: differences start over
            // (the window carries on).
            self.history = 0;
        }
        let differenced = self.history == 2;
        let (c1, c2) = self.scale.0;
        // (A steady rate's intervals differ in their last bits: within a
        // picosecond they are the same.)
        if differenced && !((h1 - c1).abs() <= 1e-12 && (h2 - c2).abs() <= 1e-12) {
            // The weights of the normalised difference (the same while the
            // rate is steady).
            let (a, b) = (1.0 / h2, 1.0 / h1);
            let norm = 1.0 / (a * a + (a + b) * (a + b) + b * b).sqrt();
            self.scale = ((h1, h2), (a * norm, b * norm));
        }
        let (a, b) = self.scale.1;
        if self.n == 0 {
            self.start_t = t;
            self.untouched = true;
            self.gravity = *gravity;
        }
        self.untouched = self.untouched
            && untouched
            && (gravity - self.gravity).norm_squared() <= SAME_ORIENTATION * SAME_ORIENTATION;
        let h = &mut self.hot;
        let n = readings.len().min(h.x0.len());
        let r = &readings[..n];
        let (x0, x1) = (&mut h.x0[..n], &mut h.x1[..n]);
        if differenced {
            let (abs_z, clip) = (&mut h.abs_z[..n], &h.clip[..n]);
            for i in 0..n {
                let z = ((r[i] - x0[i]) * a - (x0[i] - x1[i]) * b).abs();
                abs_z[i] += z.min(clip[i]);
            }
        }
        let (sum, peak) = (&mut h.sum[..n], &mut h.peak[..n]);
        for i in 0..n {
            x1[i] = x0[i];
            x0[i] = r[i];
            sum[i] += r[i];
            peak[i] = peak[i].max(r[i].abs());
        }
        self.nz += u32::from(differenced);
        self.t = [t, self.t[0]];
        self.history = (self.history + 1).min(2);
        self.n += 1;
        if self.n >= 3 && t - self.start_t >= self.window_s - 1e-9 {
            self.close(t);
            return true;
        }
        false
    }

    fn close(&mut self, t: f64) {
        let span = t - self.start_t;
        let n = f64::from(self.n);
        let rate = (n - 1.0) / span;
        self.rate_hz = Some(match self.rate_hz {
            Some(r) => r + (rate - r) * 0.2,
            None => rate,
        });
        let slot = (self.windows % WINDOWS as u64) as usize;
        let used = (self.windows as usize + 1).min(WINDOWS);
        // The level's averages: only over untouched windows at the
        // orientation they started at.
        let rest = self.untouched;
        let same = self
            .level_gravity
            .is_some_and(|g| (g - self.gravity).norm() <= SAME_ORIENTATION);
        let dt = t - self.level_t;
        for (k, c) in self.channels.iter_mut().enumerate() {
            let h = &mut self.hot;
            if self.nz >= 2 {
                let estimate = (h.abs_z[k] / f64::from(self.nz) / MEAN_ABS).max(MIN_NOISE);
                c.estimates[slot] = estimate;
                let mut recent = c.estimates;
                let recent = &mut recent[..used];
                recent.sort_by(f64::total_cmp);
                // The lower median: of two, the smaller (one window
                // spoiled by a touch does not double the noise).
                let noise = recent[(used - 1) / 2];
                c.stats.noise = noise;
                c.stats.floor = if self.windows == 0 || noise < c.stats.floor {
                    noise
                } else {
                    c.stats.floor + (noise - c.stats.floor) * (span / FLOOR_RISE_S).min(1.0)
                };
            }
            c.peaks[(self.windows % PEAK_WINDOWS as u64) as usize] = h.peak[k];
            c.stats.peak = c.peaks.iter().copied().fold(0.0, f64::max);
            if rest {
                let mean = h.sum[k] / n;
                c.stats.level = Some(mean);
                if same {
                    c.fast += (mean - c.fast) * (1.0 - (-dt / LEVEL_FAST_S).exp());
                    c.slow += (mean - c.slow) * (1.0 - (-dt / LEVEL_SLOW_S).exp());
                } else {
                    (c.fast, c.slow) = (mean, mean);
                }
            }
            h.abs_z[k] = 0.0;
            h.sum[k] = 0.0;
            h.peak[k] = 0.0;
            h.clip[k] = CLIP * c.stats.noise;
        }
        if rest {
            if !same {
                self.level_gravity = Some(self.gravity);
                self.level_since = t;
            }
            self.level_t = t;
            let settled = t - self.level_since >= LEVEL_SLOW_S;
            for c in &mut self.channels {
                c.stats.drift_per_s =
                    settled.then(|| (c.fast - c.slow) / (LEVEL_SLOW_S - LEVEL_FAST_S));
            }
        }
        self.windows += 1;
        self.n = 0;
        self.nz = 0;
        self.wrench_cov = self.covariance();
    }

    /// Takes over another monitor's measures of the same channels (a new
    /// configuration of the same sensors), keeping this one's maps and
    /// window.
    pub fn adopt(&mut self, other: &SensorMonitor) {
        if other.channels.len() != self.channels.len() {
            return;
        }
        let (maps, window_s) = (std::mem::take(&mut self.maps), self.window_s);
        *self = other.clone();
        self.maps = maps;
        self.window_s = window_s;
        self.wrench_cov = self.covariance();
    }

    /// What is measured of each channel.
    pub fn channels(&self) -> impl ExactSizeIterator<Item = &ChannelStats> {
        self.channels.iter().map(|c| &c.stats)
    }

    /// The number of channels.
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// Windows measured so far (0: every noise is still the prior).
    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// The sample rate measured over the windows, Hz.
    pub fn rate_hz(&self) -> Option<f64> {
        self.rate_hz
    }

    /// The relative standard error of a channel's noise as measured now:
    /// about `1 / sqrt(n)` for one window of `n` samples (the differences
    /// are correlated), the median of `m` windows a `sqrt(0.64 m)` better.
    pub fn noise_relative_error(&self) -> f64 {
        let per_window = match self.rate_hz {
            Some(r) => (r * self.window_s).max(3.0),
            None => return 1.0,
        };
        let used = (self.windows as usize).clamp(1, WINDOWS) as f64;
        1.0 / (per_window * 0.64 * used).sqrt()
    }

    /// The covariance of the wrench `[F; M]` the measured channel noise
    /// gives, the channels independent.
    pub fn wrench_covariance(&self) -> &Mat6 {
        &self.wrench_cov
    }

    /// The 1-sigma of each wrench component from the measured noise.
    pub fn wrench_sd(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.wrench_cov[(i, i)].max(0.0).sqrt())
    }

    fn covariance(&self) -> Mat6 {
        self.maps.iter().zip(self.channels.chunks_exact(3)).fold(
            Mat6::zeros(),
            |acc, (j, block)| {
                let var = nalgebra::Matrix3::from_diagonal(&Vec3::from_fn(|i, _| {
                    block[i].stats.noise * block[i].stats.noise
                }));
                acc + j * var * j.transpose()
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn monitor(channels: usize, prior: f64) -> SensorMonitor {
        let maps = (0..channels / 3)
            .map(|b| {
                let mut m = Mat6x3::zeros();
                m.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&nalgebra::Matrix3::identity());
                m.fixed_view_mut::<3, 3>(3, 0)
                    .copy_from(&crate::math::skew(&Vec3::new(0.08 * b as f64, 0.0, 0.0)));
                m
            })
            .collect();
        SensorMonitor::new(maps, &vec![prior; channels], 0.1)
    }

    const DOWN: Vec3 = Vec3::new(0.0, 0.0, -9.8);

    /// Feeds `seconds` of white noise of the given 1-sigma per channel on
    /// top of `signal(t, channel)`, at `rate` Hz with +-20 % jitter.
    fn feed(
        m: &mut SensorMonitor,
        rng: &mut Rng,
        from: f64,
        seconds: f64,
        rate: f64,
        sigma: &[f64],
        signal: impl Fn(f64, usize) -> f64,
    ) -> f64 {
        let mut r = vec![0.0; sigma.len()];
        let mut t = from;
        while t < from + seconds {
            for (c, x) in r.iter_mut().enumerate() {
                *x = signal(t, c) + sigma[c] * rng.normal();
            }
            m.push(t, &r, true, &DOWN);
            t += rng.uniform(0.8, 1.2) / rate;
        }
        t
    }

    #[test]
    fn white_noise_is_measured_at_any_rate_level_and_channel() {
        for rate in [250.0, 1000.0, 8000.0] {
            for level in [0.002, 0.02, 0.1] {
                // Channels differing by 3x from each other.
                let sigma: Vec<f64> = (0..9).map(|c| level * [1.0, 1.7, 3.0][c % 3]).collect();
                let mut m = monitor(9, 0.02);
                let mut rng = Rng::seed(rate as u64 + (level * 1e4) as u64);
                // On a slow ramp (a drift, a push) and the shell's weight.
                feed(&mut m, &mut rng, 0.0, 3.0, rate, &sigma, |t, c| {
                    -1.0 + 2.0 * t + 0.1 * c as f64
                });
                // The error it claims: about 1 / sqrt(0.64 x 9 windows x
                // their samples) (measured over 40 seeds: 8.0 % at 250 Hz,
                // 4.0 % at 1 kHz, 1.6 % at 8 kHz, no bias).
                let claimed = m.noise_relative_error();
                assert!(claimed < 0.09, "{claimed}");
                for (c, s) in m.channels().enumerate() {
                    let err = s.noise / sigma[c] - 1.0;
                    assert!(
                        err.abs() < 3.5 * claimed,
                        "{rate} Hz, {level} N, channel {c}: measured {} for {}",
                        s.noise,
                        sigma[c]
                    );
                }
                let r = m.rate_hz().unwrap();
                assert!((r / rate - 1.0).abs() < 0.02, "rate {r}");
            }
        }
    }

    #[test]
    fn a_hands_tremor_and_a_slap_leave_the_noise_alone() {
        for rate in [250.0, 1000.0] {
            let sigma = vec![0.01; 9];
            let mut m = monitor(9, 0.02);
            let mut rng = Rng::seed(3);
            // A 5 N lean with a 2 % tremor at 9 Hz, and a 20 N slap every
            // half second (a 10 ms half-sine).
            feed(&mut m, &mut rng, 0.0, 3.0, rate, &sigma, |t, _| {
                let tremor = 5.0 * (1.0 + 0.02 * (2.0 * std::f64::consts::PI * 9.0 * t).sin());
                let p = t % 0.5;
                let slap = if p < 0.01 {
                    20.0 * (std::f64::consts::PI * p / 0.01).sin()
                } else {
                    0.0
                };
                tremor / 3.0 + slap
            });
            for s in m.channels() {
                assert!(
                    (s.noise / 0.01 - 1.0).abs() < 0.2,
                    "{rate} Hz: measured {}",
                    s.noise
                );
            }
        }
    }

    #[test]
    fn a_rise_shows_within_a_second_and_the_floor_remembers() {
        let mut m = monitor(3, 0.02);
        let mut rng = Rng::seed(9);
        let t = feed(&mut m, &mut rng, 0.0, 2.0, 1000.0, &[0.01; 3], |_, _| 0.0);
        // A loose connector: 6x the noise on one channel.
        feed(
            &mut m,
            &mut rng,
            t,
            1.0,
            1000.0,
            &[0.06, 0.01, 0.01],
            |_, _| 0.0,
        );
        let s: Vec<ChannelStats> = m.channels().copied().collect();
        assert!(s[0].noise > 0.05, "{}", s[0].noise);
        assert!(s[0].floor < 0.012, "{}", s[0].floor);
        assert!(s[1].noise < 0.012);
    }

    #[test]
    fn the_level_and_its_drift_are_measured_while_untouched() {
        let mut m = monitor(3, 0.02);
        let mut rng = Rng::seed(4);
        // Drifting 0.01 N/s from 1.2 N.
        feed(&mut m, &mut rng, 0.0, 120.0, 500.0, &[0.02; 3], |t, _| {
            1.2 + 0.01 * t
        });
        let s = m.channels().next().copied().unwrap();
        let drift = s.drift_per_s.expect("drift after a minute");
        assert!((drift - 0.01).abs() < 0.002, "{drift}");
        assert!((s.level.unwrap() - (1.2 + 0.01 * 120.0)).abs() < 0.02);
        assert!((s.peak - 2.4).abs() < 0.1, "{}", s.peak);
        // Turned: the level changes, no drift until it settles again.
        let mut r = [0.0; 3];
        m.push(120.5, &r, true, &Vec3::new(0.0, -9.8, 0.0));
        r[0] = 5.0;
        for k in 0..200 {
            m.push(
                120.502 + k as f64 * 0.002,
                &r,
                true,
                &Vec3::new(0.0, -9.8, 0.0),
            );
        }
        assert!(m.channels().next().unwrap().drift_per_s.is_none());
    }

    #[test]
    fn the_wrench_covariance_follows_the_measured_noise() {
        let mut m = monitor(6, 0.5);
        let mut rng = Rng::seed(5);
        feed(&mut m, &mut rng, 0.0, 2.0, 1000.0, &[0.03; 6], |_, _| 0.0);
        // Two blocks summed: sqrt(2) x 0.03 per force axis.
        let sd = m.wrench_sd();
        assert!((sd[0] / (0.03 * 2f64.sqrt()) - 1.0).abs() < 0.1, "{sd:?}");
        assert!(m.noise_relative_error() < 0.05);
    }
}
