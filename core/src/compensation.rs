//! From the measured wrench to the external one: the shell's weight and
//! inertia, and the sensors' biases (tare).
//!
//! The shell (mass `m`, centre of mass `c`) accelerates with the arm at `a`
//! while gravity `g` pulls it, both in the armor frame. Newton for the shell
//! with the loads `l_i` it puts on the sensors:
//!
//! ```text
//! sum l_i           = F_ext + m (g - a)
//! sum p_i x l_i     = M_ext + c x m (g - a)        (rotational inertia neglected)
//! ```
//!
//! so the external wrench is the measured one, less the bias, less the wrench
//! of the effective weight `m (g - a)` at `c`. The bias is a wrench, not a
//! per-sensor vector: with three 3-axis sensors the split of the weight
//! between the sensors is statically indeterminate (nine loads, six
//! equations), so only the biases' resultant can be told from the weight,
//! and only the resultant matters downstream.
//!
//! The tare learns the bias while nothing touches the shell. It judges
//! windows of `window_s`: a window is *quiet* when every component's spread
//! is within `quiet_noise_ratio` of what the sensors' noise alone gives,
//! and its tremor band (6-25 Hz) within `tremor_ratio` of what that noise
//! puts in it. The noise is the one measured
//! ([`crate::monitor::SensorMonitor`]: each channel's white noise from its
//! second differences, which a hand's slow force and tremor hardly reach,
//! propagated to the wrench with the channels independent), never the
//! configured one: a window's low-frequency spread and tremor band are
//! compared with the high-frequency floor of the same sensors. A person's
//! hand is never that quiet (its force wanders and trembles, on every
//! channel at once), so:
//!
//! - **start-up**: `startup_s` of consecutive quiet windows sets the bias.
//!   A shell touched at start-up is not quiet: recognition waits
//!   ([`TareStatus::Touched`], "shell touched during tare") until the hand
//!   has gone.
//! - **a load nobody holds at start-up** (a steady lean, an object) is
//!   quiet and is learned; its release then reads as a touch of the
//!   opposite force that never ends. So until one touch has come and gone
//!   after the start-up tare, the bias is *provisional*: a touch quiet for
//!   `phantom_s` is that error, and the bias is learned again from it --
//!   when that takes the bias back to within `provisional_max_n` of the
//!   last bias kept across restarts, or moves it by at most
//!   `provisional_max_n` in a touch that did not trip the stops (a
//!   machine's steady overload is no phantom to tare away). Otherwise the
//!   steady force is *unexplained*: following is held to the touch's end,
//!   and the sensor health says so.
//! - **re-zero**: after every touch, the first quiet window sets the bias
//!   (strain gauges drift; F/T users re-zero before each interaction),
//!   unless that moves it by more than `rezero_max_n` / `rezero_max_nm`
//!   (a load left resting is not drift).
//! - **drift** in between: windows that are still (the absolute stillness
//!   bounds) while untouched pull the bias with `drift_time_constant_s`.
//!
//! Every test is in seconds, never in samples: any sample rate tares alike.

use crate::math::Vec3;
use crate::sensors::Wrench;
pub use haptic_proto::config::TareConfig;

/// Mass properties of the shell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShellMass {
    pub mass_kg: f64,
    /// Centre of mass in the armor frame, m.
    pub center_of_mass: Vec3,
}

impl ShellMass {
    /// The wrench the shell's effective weight `m (g - a)` puts on the
    /// sensors; `gravity` and `acceleration` in the armor frame, m/s^2.
    pub fn load(&self, gravity: &Vec3, acceleration: &Vec3) -> Wrench {
        Wrench::of_force_at((gravity - acceleration) * self.mass_kg, self.center_of_mass)
    }
}

/// Running sums of one window.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    start_t: f64,
    end_t: f64,
    n: u32,
    sum: [f64; 6],
    sum_sq: [f64; 6],
    /// Sums of the tremor band's squares, per force component, and the
    /// number of samples they hold.
    band_sq: [f64; 3],
    band_n: u32,
}

/// The armor's linear acceleration from a real arm's pose stream (for the
/// inertia compensation): the second difference of its last three
/// positions, by their own stamps (the driver's clock: arrival times
/// jitter), smoothed over `smoothing_s` and bounded by the arm's
/// acceleration limit (a pose stream's noise must never weigh more than the
/// arm can). A sample not newer than the last, or one after a gap of more
/// than `max_gap_s`, starts over from rest.
#[derive(Debug, Clone)]
pub struct PoseAcceleration {
    smoothing_s: f64,
    max_gap_s: f64,
    limit_mps2: f64,
    /// The last three (stamp, position), oldest first.
    samples: Vec<(f64, Vec3)>,
    estimate: Vec3,
}

impl PoseAcceleration {
    pub fn new(smoothing_s: f64, max_gap_s: f64, limit_mps2: f64) -> PoseAcceleration {
        PoseAcceleration {
            smoothing_s,
            max_gap_s,
            limit_mps2,
            samples: Vec::with_capacity(3),
            estimate: Vec3::zeros(),
        }
    }

    /// A position (base frame, m) stamped `stamp_s`.
    pub fn push(&mut self, stamp_s: f64, position: Vec3) {
        match self.samples.last() {
            Some(&(t, _)) if stamp_s <= t || stamp_s - t > self.max_gap_s => {
                self.samples.clear();
                self.estimate = Vec3::zeros();
            }
            _ => {}
        }
        if self.samples.len() == 3 {
            self.samples.remove(0);
        }
        self.samples.push((stamp_s, position));
        let [(t0, p0), (t1, p1), (t2, p2)] = match self.samples.as_slice() {
            &[a, b, c] => [a, b, c],
            _ => return,
        };
        let raw = ((p2 - p1) / (t2 - t1) - (p1 - p0) / (t1 - t0)) * (2.0 / (t2 - t0));
        let k = (t2 - t1) / (self.smoothing_s + (t2 - t1));
        self.estimate += (raw - self.estimate) * k;
        let n = self.estimate.norm();
        if n > self.limit_mps2 {
            self.estimate *= self.limit_mps2 / n;
        }
    }

    /// The acceleration, base frame, m/s^2 (zero until three samples).
    pub fn get(&self) -> Vec3 {
        self.estimate
    }
}

impl Window {
    fn push(&mut self, t: f64, w: &Wrench) {
        self.push_band(t, w, None);
    }

    fn push_band(&mut self, t: f64, w: &Wrench, band: Option<Vec3>) {
        if let Some(band) = band {
            for (sq, b) in self.band_sq.iter_mut().zip(band.iter()) {
                *sq += b * b;
            }
            self.band_n += 1;
        }
        if self.n == 0 {
            self.start_t = t;
        }
        self.end_t = t;
        self.n += 1;
        let v = [
            w.force.x, w.force.y, w.force.z, w.moment.x, w.moment.y, w.moment.z,
        ];
        for ((sum, sq), x) in self.sum.iter_mut().zip(&mut self.sum_sq).zip(v) {
            *sum += x;
            *sq += x * x;
        }
    }

    /// Appends a later window.
    fn merge(&mut self, other: &Window) {
        if other.n == 0 {
            return;
        }
        if self.n == 0 {
            *self = *other;
            return;
        }
        self.end_t = other.end_t;
        self.n += other.n;
        for i in 0..6 {
            self.sum[i] += other.sum[i];
            self.sum_sq[i] += other.sum_sq[i];
        }
        for i in 0..3 {
            self.band_sq[i] += other.band_sq[i];
        }
        self.band_n += other.band_n;
    }

    /// The RMS of the tremor band, per force component.
    fn band_rms(&self) -> [f64; 3] {
        let n = f64::from(self.band_n.max(1));
        self.band_sq.map(|s| (s / n).sqrt())
    }

    /// Whether the window holds samples covering `duration` (n samples
    /// cover n periods).
    fn covers(&self, duration: f64) -> bool {
        self.n > 0 && self.span() + self.mean_dt() >= duration - 1e-9
    }

    /// Whether the window is long enough to be judged: `window_s` and
    /// three samples.
    fn is_full(&self, window_s: f64) -> bool {
        self.n >= 3 && self.span() >= window_s - 1e-9
    }

    /// The mean sample interval, s.
    fn mean_dt(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            self.span() / f64::from(self.n - 1)
        }
    }

    /// From its first sample to its last, s (n samples at rate r span
    /// (n - 1) / r; see `covers`).
    fn span(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.end_t - self.start_t
        }
    }

    fn mean(&self) -> Wrench {
        let n = f64::from(self.n);
        let m: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        Wrench::new(Vec3::new(m[0], m[1], m[2]), Vec3::new(m[3], m[4], m[5]))
    }

    /// Standard deviation of each component.
    fn sd(&self) -> [f64; 6] {
        let n = f64::from(self.n.max(1));
        std::array::from_fn(|i| {
            let mean = self.sum[i] / n;
            (self.sum_sq[i] / n - mean * mean).max(0.0).sqrt()
        })
    }

    /// Largest standard deviation among the force and the moment components.
    fn spread(&self) -> (f64, f64) {
        let sd = self.sd();
        (
            sd[..3].iter().copied().fold(0.0, f64::max),
            sd[3..].iter().copied().fold(0.0, f64::max),
        )
    }
}

/// The band of a hand's tremor: the difference of two first-order
/// low-passes (corners 6 and 25 Hz) of the force, which passes 8-12 Hz
/// at about half and white sensor noise hardly at all (a fifth of its RMS
/// at 1 kHz, a third at 250 Hz). A step (a touch ending) rings in it for
/// about 0.15 s. Backward Euler on each sample's
/// own interval, so any rate and any jitter filter alike.
#[derive(Debug, Clone, Copy, Default)]
struct TremorBand {
    fast: Vec3,
    slow: Vec3,
    last_t: Option<f64>,
    /// The first sample's time: the band settles in `BAND_SETTLE_S`.
    first_t: f64,
}

/// The band's filters start from the first sample, noise included; that
/// error dies away in about two slow time constants.
const BAND_SETTLE_S: f64 = 2.0 * BAND_SLOW_S;

const BAND_FAST_S: f64 = 1.0 / (2.0 * std::f64::consts::PI * 25.0);
const BAND_SLOW_S: f64 = 1.0 / (2.0 * std::f64::consts::PI * 6.0);

impl TremorBand {
    /// The band of the force at `t`; `None` while it settles.
    fn push(&mut self, t: f64, f: &Vec3) -> Option<Vec3> {
        match self.last_t.replace(t) {
            None => {
                self.fast = *f;
                self.slow = *f;
                self.first_t = t;
            }
            Some(last) => {
                let dt = (t - last).max(0.0);
                self.fast += (f - self.fast) * (dt / (BAND_FAST_S + dt));
                self.slow += (f - self.slow) * (dt / (BAND_SLOW_S + dt));
            }
        }
        (t - self.first_t >= BAND_SETTLE_S).then(|| self.fast - self.slow)
    }

    /// The band's RMS for white noise of unit RMS sampled every `dt`: the
    /// energy of its impulse response, in closed form.
    fn noise_gain(dt: f64) -> f64 {
        if dt <= 0.0 {
            return 1.0;
        }
        let a = dt / (BAND_FAST_S + dt);
        let b = dt / (BAND_SLOW_S + dt);
        let (qa, qb) = (1.0 - a, 1.0 - b);
        let energy =
            a * a / (1.0 - qa * qa) + b * b / (1.0 - qb * qb) - 2.0 * a * b / (1.0 - qa * qb);
        energy.max(0.0).sqrt()
    }
}

/// Where the tare stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TareStatus {
    /// Not learned yet: waiting for the shell to be quiet.
    Waiting,
    /// Not learned: the last window looked touched (or was beyond the
    /// stillness bounds), its spread or its tremor band this many times
    /// what the sensors' measured noise gives, whichever is more (`noise_n`:
    /// that noise, the largest force component's 1-sigma, N).
    Touched {
        noise_ratio: f64,
        noise_n: f64,
    },
    /// Learned, but a load present at start-up may be in it (until a
    /// touch has come and gone).
    Provisional,
    Ready,
}

impl TareStatus {
    /// The bias is learned (recognition runs).
    pub fn is_ready(&self) -> bool {
        matches!(self, TareStatus::Provisional | TareStatus::Ready)
    }
}

impl std::fmt::Display for TareStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TareStatus::Waiting => write!(f, "taring: keep the shell untouched"),
            TareStatus::Touched {
                noise_ratio,
                noise_n,
            } => write!(
                f,
                "shell touched during tare (its force varies {noise_ratio:.1} times the {noise_n:.3} N the sensors' noise gives): release it; if nothing touches it, the shell vibrates or the sensors' noise is not white (tare.quiet_noise_ratio, tare.tremor_ratio)"
            ),
            TareStatus::Provisional => {
                write!(f, "tared (provisional until a touch has come and gone)")
            }
            TareStatus::Ready => write!(f, "tared"),
        }
    }
}

/// What [`Tare::update`] did with a sample, when it changed the bias.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TareEvent {
    /// The start-up tare is learned.
    Learned,
    /// Re-zeroed after a touch, the bias's force moved by this much, N.
    Rezeroed { moved_n: f64 },
    /// A quiet "touch" after a provisional tare was that tare's error:
    /// the bias moved by this much, N.
    PhantomCleared { moved_n: f64 },
}

/// Consecutive quiet windows, judged one `window_s` chunk at a time.
#[derive(Debug, Clone, Copy, Default)]
struct QuietRun {
    chunk: Window,
    run: Window,
}

/// Learns and tracks the sensors' bias wrench.
#[derive(Debug, Clone)]
pub struct Tare {
    params: TareConfig,
    /// The sensors' noise alone: 1-sigma of each wrench component, as
    /// measured (the prior until [`Tare::set_noise`]), and the relative
    /// error of that measure.
    noise: [f64; 6],
    noise_error: f64,
    measured: bool,
    bias: Option<Wrench>,
    status: TareStatus,
    /// Slow drift tracking.
    window: Window,
    quiet: QuietRun,
    band: TremorBand,
    /// A touch has ended: the next quiet window re-zeroes.
    rezero_pending: bool,
    /// The previous sample's `untouched`.
    was_untouched: bool,
    /// The touch in progress had its phantom cleared (its end confirms
    /// nothing).
    cleared_in_touch: bool,
    /// A re-zero was refused: a load rests on the shell; drift tracking
    /// waits for the next touch to end.
    resting: bool,
    still_windows: u32,
    /// The touch in progress: when it started, how many quiet-run chunks
    /// of it were judged, and whether one after its first two was not
    /// quiet (a hand's tremor).
    touch: Option<(f64, u32, bool)>,
    /// The bias's history: when it last changed, and the fast and slow
    /// averages of its force (their difference is its drift), since when.
    changed_t: Option<f64>,
    drift: Option<BiasDrift>,
    /// The last bias kept across restarts, if any: a phantom may take the
    /// bias back to it.
    prior: Option<Wrench>,
    /// The touch in progress tripped the stops.
    stopped_in_touch: bool,
    /// The touch in progress was quiet for `phantom_s` and could not be
    /// taken for a phantom: its force, N (following is held to its end).
    unexplained: Option<f64>,
}

/// Two exponential averages of the bias's force, [`DRIFT_FAST_S`] and
/// [`DRIFT_SLOW_S`]: for a bias drifting steadily, their difference over
/// the difference of their time constants is the drift's rate.
#[derive(Debug, Clone, Copy)]
struct BiasDrift {
    since: f64,
    last: f64,
    fast: Vec3,
    slow: Vec3,
}

const DRIFT_FAST_S: f64 = 5.0;
const DRIFT_SLOW_S: f64 = 50.0;

impl Tare {
    /// `noise`: the prior 1-sigma of each of the wrench's six components
    /// (Fx, Fy, Fz in N, Mx, My, Mz in N m) with the shell untouched, from
    /// the configured sensor noise: the stillness bounds use it until the
    /// noise is measured; no window is judged quiet or touched before that.
    pub fn new(params: TareConfig, noise: [f64; 6]) -> Tare {
        Tare {
            params,
            noise,
            noise_error: 1.0,
            measured: false,
            bias: None,
            status: TareStatus::Waiting,
            window: Window::default(),
            quiet: QuietRun::default(),
            band: TremorBand::default(),
            rezero_pending: false,
            was_untouched: true,
            cleared_in_touch: false,
            resting: false,
            still_windows: 0,
            touch: None,
            changed_t: None,
            drift: None,
            prior: None,
            stopped_in_touch: false,
            unexplained: None,
        }
    }

    /// The last bias kept across restarts.
    pub fn set_prior(&mut self, prior: Wrench) {
        self.prior = Some(prior);
    }

    /// A steady force the touch in progress holds that the tare could not
    /// take for a phantom, N: a load rests on the shell (or rested there
    /// when the node started, and is gone).
    pub fn unexplained_n(&self) -> Option<f64> {
        self.unexplained
    }

    /// The touch in progress tripped the stops: it is never taken for a
    /// phantom.
    pub fn touch_stopped(&mut self) {
        self.stopped_in_touch = true;
    }

    /// When the bias was last learned, re-zeroed or cleared of a phantom.
    pub fn changed_t(&self) -> Option<f64> {
        self.changed_t
    }

    /// How fast the bias's force moves, N/s (once a minute of its
    /// history: its re-zeros and drift tracking).
    pub fn drift_n_per_s(&self) -> Option<f64> {
        let d = self.drift?;
        (d.last - d.since >= DRIFT_SLOW_S)
            .then(|| (d.fast - d.slow).norm() / (DRIFT_SLOW_S - DRIFT_FAST_S))
    }

    /// The bias moved (any way) at `t`: its history.
    fn moved(&mut self, t: f64, event: bool) {
        if event {
            self.changed_t = Some(t);
        }
        let Some(b) = self.bias else {
            return;
        };
        let d = self.drift.get_or_insert(BiasDrift {
            since: t,
            last: t,
            fast: b.force,
            slow: b.force,
        });
        let dt = (t - d.last).max(0.0);
        d.fast += (b.force - d.fast) * (1.0 - (-dt / DRIFT_FAST_S).exp());
        d.slow += (b.force - d.slow) * (1.0 - (-dt / DRIFT_SLOW_S).exp());
        d.last = t;
    }

    /// Whether the touch in progress may be a phantom of the provisional
    /// start-up tare (a load learned then, lifted off since): quiet so far
    /// but for its first two windows (its rise, and the tremor band ringing
    /// from it), and younger than `phantom_s` and four windows. The
    /// recognizer holds following meanwhile: a hand's tremor ends the hold
    /// about three windows (0.3 s) into its first touch, a phantom is
    /// cleared once quiet for `phantom_s` after its rise (about 0.6 s).
    /// A touch whose phantom was cleared stays held until it ends (what is
    /// left of it is the filters catching up).
    pub fn phantom_suspected(&self, t: f64) -> bool {
        self.touch.is_some_and(|(since, _, noisy)| {
            self.cleared_in_touch
                || self.unexplained.is_some()
                || (self.status == TareStatus::Provisional
                    && !noisy
                    && t - since <= self.params.phantom_s + 4.0 * self.params.window_s)
        })
    }

    /// The bias once learned.
    pub fn bias(&self) -> Option<Wrench> {
        self.bias
    }

    pub fn is_ready(&self) -> bool {
        self.bias.is_some()
    }

    pub fn status(&self) -> TareStatus {
        self.status
    }

    pub fn params(&self) -> &TareConfig {
        &self.params
    }

    /// Takes over another tare's learned state (bias, status, what it
    /// waits for, the noise measured), keeping this one's parameters: a
    /// configuration push that changes only the tare's keys keeps the bias
    /// and obeys the new keys.
    pub fn adopt(&mut self, other: &Tare) {
        let params = self.params.clone();
        *self = other.clone();
        self.params = params;
    }

    /// The sensors' noise as measured now: the 1-sigma of each wrench
    /// component and the measure's relative standard error.
    pub fn set_noise(&mut self, noise: [f64; 6], relative_error: f64) {
        self.noise = noise;
        self.noise_error = relative_error;
        self.measured = true;
    }

    /// The noise the tare judges against: each wrench component's 1-sigma.
    pub fn noise(&self) -> &[f64; 6] {
        &self.noise
    }

    /// How far a re-zero over `n` samples may move the bias (force N,
    /// moment N m): `rezero_max_n` / `rezero_max_nm`, or five standard
    /// errors of the mean's norm where that is more.
    fn rezero_bounds(&self, n: u32) -> (f64, f64) {
        let n = f64::from(n.max(1));
        let err = |r: std::ops::Range<usize>| {
            5.0 * self.noise[r].iter().map(|s| s * s).sum::<f64>().sqrt() / n.sqrt()
        };
        (
            self.params.rezero_max_n.max(err(0..3)),
            self.params.rezero_max_nm.max(err(3..6)),
        )
    }

    /// The stillness bounds (force N, moment N m): the configured ones, or
    /// twice the measured noise where that is more (noisy sensors are
    /// still too).
    fn stillness(&self) -> (f64, f64) {
        let most = |r: std::ops::Range<usize>| self.noise[r].iter().copied().fold(0.0, f64::max);
        (
            self.params.stillness_std_n.max(2.0 * most(0..3)),
            self.params.stillness_std_nm.max(2.0 * most(3..6)),
        )
    }

    /// The largest ratio of a component's spread to the sensors' noise.
    fn noise_ratio(&self, w: &Window) -> f64 {
        w.sd()
            .iter()
            .zip(&self.noise)
            .map(|(sd, n)| sd / n.max(1e-12))
            .fold(0.0, f64::max)
    }

    /// The largest ratio of a force component's tremor band to what the
    /// sensors' noise puts in it.
    fn tremor_ratio(&self, w: &Window) -> f64 {
        let gain = TremorBand::noise_gain(w.mean_dt());
        w.band_rms()
            .iter()
            .zip(&self.noise)
            .map(|(rms, n)| rms / (n * gain).max(1e-12))
            .fold(0.0, f64::max)
    }

    /// Quiet: within the stillness bounds, the tremor band within
    /// `tremor_ratio` of the noise's share of it, and every spread within
    /// `quiet_noise_ratio` of the noise, plus 2.5 standard errors of a
    /// spread measured on that many samples and of the noise's own measure
    /// (so that a window of noise alone is quiet at any rate: 25 samples at
    /// 250 Hz measure a spread to 14 %, 800 at 8 kHz to 2.5 %; the noise is
    /// measured to 8 % at 250 Hz, 1.6 % at 8 kHz).
    fn is_quiet(&self, w: &Window) -> bool {
        let (sd_f, sd_m) = w.spread();
        let (still_f, still_m) = self.stillness();
        let n = f64::from(w.n.max(2));
        let e = self.noise_error;
        let limit = self.params.quiet_noise_ratio + 2.5 * (1.0 / (2.0 * (n - 1.0)) + e * e).sqrt();
        sd_f <= still_f
            && sd_m <= still_m
            && self.noise_ratio(w) <= limit
            && self.tremor_ratio(w) <= self.params.tremor_ratio * (1.0 + 2.5 * e)
    }

    /// Feeds one sample to the quiet run: true when a chunk was judged.
    fn push_quiet(&mut self, t: f64, w: &Wrench) -> bool {
        let band = self.band.push(t, &w.force);
        self.quiet.chunk.push_band(t, w, band);
        if !self.quiet.chunk.is_full(self.params.window_s) {
            return false;
        }
        let chunk = self.quiet.chunk;
        self.quiet.chunk = Window::default();
        if !self.measured {
            // Nothing to judge it against yet.
            return false;
        }
        if let Some((_, judged, _)) = &mut self.touch {
            *judged += 1;
        }
        if self.is_quiet(&chunk) {
            self.quiet.run.merge(&chunk);
            if !self.is_quiet(&self.quiet.run) {
                // The chunks are quiet but their means wander (a slow push):
                // start again from this chunk.
                self.quiet.run = chunk;
            }
        } else {
            self.quiet.run = Window::default();
            if let Some((_, judged, noisy)) = &mut self.touch {
                *noisy |= *judged > 2;
            }
            if self.bias.is_none() {
                self.status = TareStatus::Touched {
                    noise_ratio: self.noise_ratio(&chunk).max(self.tremor_ratio(&chunk)),
                    noise_n: self.noise[..3].iter().copied().fold(0.0, f64::max),
                };
            }
        }
        true
    }

    /// Feeds one sample of `unbiased` = measured wrench less the shell's
    /// load. `untouched` says whether the caller believes nothing touches the
    /// shell (always true before the bias is learned); `touch_ended`, that a
    /// touch (one the recognizer counted, not a light brush) ended on this
    /// sample.
    pub fn update(
        &mut self,
        t: f64,
        unbiased: &Wrench,
        untouched: bool,
        touch_ended: bool,
    ) -> Option<TareEvent> {
        if untouched != self.was_untouched {
            self.quiet = QuietRun::default();
            self.window = Window::default();
            self.was_untouched = untouched;
            self.touch = (!untouched).then_some((t, 0, false));
            if untouched {
                // A touch, or a brush under the contact threshold, is over.
                if touch_ended && !self.cleared_in_touch && self.status == TareStatus::Provisional {
                    self.status = TareStatus::Ready;
                }
                self.cleared_in_touch = false;
                self.stopped_in_touch = false;
                self.unexplained = None;
            }
        }
        if touch_ended {
            self.quiet = QuietRun::default();
            self.rezero_pending = true;
            self.resting = false;
        }
        // The quiet run is only needed to tare at start-up, to clear a
        // phantom, or to re-zero after a touch; skipped otherwise (the
        // common cases, untouched or touched, pay nothing for it), and
        // started afresh when needed again, its band settling anew.
        let phantom_possible = self.status == TareStatus::Provisional
            && !self.cleared_in_touch
            && self.unexplained.is_none();
        let needed = self.bias.is_none()
            || (!untouched && phantom_possible)
            || (untouched && self.rezero_pending);
        let judged = if needed {
            self.push_quiet(t, unbiased)
        } else {
            if self.band.last_t.is_some() {
                self.quiet = QuietRun::default();
                self.band = TremorBand::default();
            }
            false
        };
        let Some(bias) = self.bias else {
            if judged && self.quiet.run.covers(self.params.startup_s) {
                self.bias = Some(self.quiet.run.mean());
                self.status = TareStatus::Provisional;
                self.quiet = QuietRun::default();
                self.stopped_in_touch = false;
                self.moved(t, true);
                return Some(TareEvent::Learned);
            }
            return None;
        };
        if !untouched {
            if judged && phantom_possible && self.quiet.run.covers(self.params.phantom_s) {
                let mean = self.quiet.run.mean();
                // A phantom takes the bias back to within provisional_max_n
                // of the one kept, or moves it by no more than that in a
                // touch that did not trip the stops.
                let max = self.params.provisional_max_n;
                let to_prior = self
                    .prior
                    .is_some_and(|p| (mean.force - p.force).norm() <= max);
                let moved_n = (mean.force - bias.force).norm();
                if !(to_prior || (moved_n <= max && !self.stopped_in_touch)) {
                    self.unexplained = Some(moved_n);
                    self.quiet = QuietRun::default();
                    return None;
                }
                self.bias = Some(mean);
                self.cleared_in_touch = true;
                self.quiet = QuietRun::default();
                self.moved(t, true);
                return Some(TareEvent::PhantomCleared {
                    moved_n: (mean.force - bias.force).norm(),
                });
            }
            return None;
        }
        if judged && self.rezero_pending && self.quiet.run.n > 0 {
            self.rezero_pending = false;
            let mean = self.quiet.run.mean();
            let moved_n = (mean.force - bias.force).norm();
            // A window's mean is only known to the noise over its samples:
            // noisy sensors move it further than rezero_max_n by chance.
            let (max_n, max_nm) = self.rezero_bounds(self.quiet.run.n);
            if moved_n <= max_n && (mean.moment - bias.moment).norm() <= max_nm {
                self.bias = Some(mean);
                self.moved(t, true);
                return Some(TareEvent::Rezeroed { moved_n });
            }
            // A load left resting: not drift, and not to be tracked as such
            // either, until the next touch ends.
            self.resting = true;
        }
        if !self.resting {
            self.track_drift(t, unbiased);
        }
        None
    }

    /// Slow drift tracking on still windows while untouched.
    fn track_drift(&mut self, t: f64, unbiased: &Wrench) {
        self.window.push(t, unbiased);
        if !self.window.is_full(self.params.window_s) {
            return;
        }
        let (sd_f, sd_m) = self.window.spread();
        let (still_f, still_m) = self.stillness();
        if sd_f <= still_f && sd_m <= still_m {
            let mean = self.window.mean();
            if let Some(b) = self.bias {
                let alpha = 1.0 - (-self.window.span() / self.params.drift_time_constant_s).exp();
                self.bias = Some(Wrench::new(
                    b.force + (mean.force - b.force) * alpha,
                    b.moment + (mean.moment - b.moment) * alpha,
                ));
                self.moved(t, false);
            }
            self.still_windows += 1;
        }
        self.window = Window::default();
    }

    /// Number of still windows used for drift tracking so far.
    pub fn still_windows(&self) -> u32 {
        self.still_windows
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_streams_acceleration_is_its_second_difference_smoothed_and_bounded() {
        // 0.5 m/s^2 along x, 100 Hz, stamps a little uneven.
        let mut a = PoseAcceleration::new(0.02, 0.1, 1.0);
        let mut t = 0.0;
        for k in 0..100 {
            t += if k % 2 == 0 { 0.009 } else { 0.011 };
            a.push(t, Vec3::new(0.25 * t * t, 0.4, 0.3));
        }
        assert!(
            (a.get() - Vec3::new(0.5, 0.0, 0.0)).norm() < 1e-6,
            "{}",
            a.get()
        );
        // Jerky (1 mm noise at 100 Hz would be tens of m/s^2): bounded.
        let mut rng = crate::rng::Rng::seed(7);
        for _ in 0..200 {
            t += 0.01;
            a.push(t, Vec3::new(0.001 * rng.normal(), 0.4, 0.3));
            assert!(a.get().norm() <= 1.0 + 1e-12);
        }
        // A sample out of order, or after a gap: from rest again.
        a.push(t - 0.005, Vec3::zeros());
        assert_eq!(a.get(), Vec3::zeros());
        a.push(t + 1.0, Vec3::zeros());
        assert_eq!(a.get(), Vec3::zeros());
    }
    use crate::rng::Rng;

    /// Sensor noise of the tests' samples: 0.03 N per force axis, 1.5 mN m
    /// per moment axis.
    const SD: f64 = 0.03;

    /// A tare fed as the pipeline feeds it: a touch ends on the first
    /// untouched sample after touched ones.
    struct Fed {
        tare: Tare,
        was_untouched: bool,
    }

    impl Fed {
        fn update(&mut self, t: f64, w: &Wrench, untouched: bool) -> Option<TareEvent> {
            let ended = untouched && !self.was_untouched;
            self.was_untouched = untouched;
            self.tare.update(t, w, untouched, ended)
        }
    }

    impl std::ops::Deref for Fed {
        type Target = Tare;
        fn deref(&self) -> &Tare {
            &self.tare
        }
    }

    /// A tare whose noise was measured (to 4 %: a second at 1 kHz).
    fn tare() -> Fed {
        let noise = [SD, SD, SD, SD * 0.05, SD * 0.05, SD * 0.05];
        let mut tare = Tare::new(TareConfig::default(), noise);
        tare.set_noise(noise, 0.04);
        Fed {
            tare,
            was_untouched: true,
        }
    }

    fn noisy(rng: &mut Rng, base: &Wrench, sd: f64) -> Wrench {
        Wrench::new(
            base.force + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sd,
            base.moment + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sd * 0.05,
        )
    }

    /// A 3 N press from above with a hand's tremor (2 % at 10 Hz).
    fn pressed(t: f64, bias: &Wrench) -> Wrench {
        let f = 3.0 * (1.0 + 0.02 * (2.0 * std::f64::consts::PI * 10.0 * t).sin());
        *bias + Wrench::of_force_at(Vec3::new(0.0, 0.0, -f), Vec3::new(0.03, 0.01, 0.107))
    }

    #[test]
    fn a_quiet_start_sets_the_bias_in_startup_s() {
        for (rate, seed) in [250.0, 1000.0, 8000.0]
            .into_iter()
            .flat_map(|r| (1..=20).map(move |s| (r, s)))
        {
            let mut tare = tare();
            let bias = Wrench::new(Vec3::new(0.4, -0.2, 3.1), Vec3::new(0.01, 0.02, 0.0));
            let mut rng = Rng::seed(seed);
            let mut learned_at = None;
            for i in 0..(0.5 * rate) as usize {
                let t = i as f64 / rate;
                if tare.update(t, &noisy(&mut rng, &bias, SD), true) == Some(TareEvent::Learned) {
                    learned_at = Some(t);
                }
            }
            let t = learned_at.expect("tared");
            assert!(
                (0.3..0.42).contains(&t),
                "{rate} Hz, seed {seed}: tared at {t} s"
            );
            assert_eq!(tare.status(), TareStatus::Provisional);
            let b = tare.bias().unwrap();
            assert!((b.force - bias.force).norm() < 0.03, "{rate} Hz");
        }
    }

    #[test]
    fn a_shell_touched_at_start_up_is_not_tared_until_released() {
        let mut tare = tare();
        let bias = Wrench::new(Vec3::new(0.2, 0.1, -0.5), Vec3::zeros());
        let mut rng = Rng::seed(2);
        for i in 0..2000 {
            let t = i as f64 * 1e-3;
            let w = noisy(&mut rng, &pressed(t, &bias), SD);
            assert_eq!(
                tare.update(t, &w, true),
                None,
                "tared under a press at {t} s"
            );
        }
        let TareStatus::Touched { noise_ratio, .. } = tare.status() else {
            panic!("{:?}", tare.status());
        };
        assert!(noise_ratio > 1.3, "{noise_ratio}");
        assert!(
            tare.status()
                .to_string()
                .contains("shell touched during tare")
        );
        // Released at 2 s: tared from what follows.
        for i in 2000..2700 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &bias, SD), true);
        }
        let b = tare.bias().expect("tared after the release");
        assert!((b.force - bias.force).norm() < 0.03, "{b:?}");
    }

    #[test]
    fn a_slow_push_is_not_quiet() {
        let mut tare = tare();
        // A ramp of 2 N/s: every 0.1 s window is nearly within the noise,
        // their means are not.
        let mut rng = Rng::seed(3);
        for i in 0..1000 {
            let t = i as f64 * 1e-3;
            let w = Wrench::new(Vec3::new(0.0, 0.0, -2.0 * t), Vec3::zeros());
            tare.update(t, &noisy(&mut rng, &w, SD), true);
        }
        assert!(!tare.is_ready());
    }

    /// Runs a provisional tare learned under a steady lean through its
    /// release; `untouched` is what a recognizer would say.
    #[test]
    fn a_steady_lean_learned_at_start_up_is_cleared_after_its_release() {
        let mut tare = tare();
        let bias = Wrench::new(Vec3::new(0.1, 0.0, 0.3), Vec3::zeros());
        let lean =
            bias + Wrench::of_force_at(Vec3::new(0.0, 0.0, -3.0), Vec3::new(0.0, 0.0, 0.107));
        let mut rng = Rng::seed(4);
        for i in 0..1000 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &lean, SD), true);
        }
        assert_eq!(tare.status(), TareStatus::Provisional);
        // Released: the phantom is a touch until the tare clears it.
        let mut cleared = None;
        for i in 1000..2000 {
            let t = i as f64 * 1e-3;
            let w = noisy(&mut rng, &bias, SD);
            let untouched = (w.force - tare.bias().unwrap().force).norm() < 0.3;
            if let Some(TareEvent::PhantomCleared { moved_n }) = tare.update(t, &w, untouched) {
                assert!((moved_n - 3.0).abs() < 0.05, "{moved_n}");
                cleared = Some(t);
            }
        }
        let t = cleared.expect("cleared");
        assert!(t - 1.0 <= 0.85, "cleared {} s after the release", t - 1.0);
        assert!((tare.bias().unwrap().force - bias.force).norm() < 0.03);
    }

    /// A provisional tare learned on `bias` plus `start_load` (quiet,
    /// 1 s at 1 kHz), then that load lifted at once and `touch` put on the
    /// shell instead, held quiet (no tremor) for 1.5 s: what the tare did.
    fn after_start_up(
        tare: &mut Fed,
        bias: Wrench,
        start_load: Wrench,
        touch: Wrench,
        stopped: bool,
    ) -> Vec<TareEvent> {
        let mut rng = Rng::seed(8);
        for i in 0..1000 {
            tare.update(
                i as f64 * 1e-3,
                &noisy(&mut rng, &(bias + start_load), SD),
                true,
            );
        }
        assert_eq!(tare.status(), TareStatus::Provisional);
        let mut events = Vec::new();
        for i in 1000..2500 {
            let t = i as f64 * 1e-3;
            let w = noisy(&mut rng, &(bias + touch), SD);
            if stopped && i == 1001 {
                tare.tare.touch_stopped();
            }
            events.extend(tare.update(t, &w, false));
        }
        events
    }

    #[test]
    fn a_steady_touch_far_from_the_bias_is_no_phantom_and_is_not_followed() {
        // A machine pressing 15 N, quiet: not taken for a phantom (nothing
        // kept to go back to, and more than provisional_max_n): following
        // stays held to the touch's end, and the health can say why.
        let mut tare = tare();
        let bias = Wrench::new(Vec3::new(0.2, 0.0, 0.5), Vec3::zeros());
        let press = Wrench::of_force_at(Vec3::new(0.0, 0.0, -15.0), Vec3::new(0.0, 0.0, 0.107));
        let events = after_start_up(&mut tare, bias, Wrench::default(), press, false);
        assert!(events.is_empty(), "{events:?}");
        let n = tare.unexplained_n().expect("unexplained");
        assert!((n - 15.0).abs() < 0.1, "{n}");
        assert!(tare.phantom_suspected(2.5));
        assert!((tare.bias().unwrap().force - bias.force).norm() < 0.02);
        // Released: the touch ends, nothing is left of it.
        tare.update(2.5, &bias, true);
        assert_eq!(tare.unexplained_n(), None);
        assert!(!tare.phantom_suspected(2.6));
    }

    #[test]
    fn a_phantom_back_to_the_kept_bias_is_cleared_even_after_a_stop() {
        // A 30 N object on the shell at start-up, learned; lifted, its
        // phantom trips the stop. With the bias kept across restarts, the
        // tare takes it back there; without, it cannot tell, and holds.
        let bias = Wrench::new(Vec3::new(0.2, 0.0, 0.5), Vec3::zeros());
        let object = Wrench::of_force_at(Vec3::new(0.0, 0.0, -30.0), Vec3::new(0.0, 0.0, 0.107));
        let mut kept = tare();
        kept.tare.set_prior(bias);
        let events = after_start_up(&mut kept, bias, object, Wrench::default(), true);
        assert!(
            matches!(events.as_slice(), [TareEvent::PhantomCleared { moved_n }] if (moved_n - 30.0).abs() < 0.1),
            "{events:?}"
        );
        assert!((kept.bias().unwrap().force - bias.force).norm() < 0.02);
        let mut unkept = tare();
        let events = after_start_up(&mut unkept, bias, object, Wrench::default(), true);
        assert!(events.is_empty(), "{events:?}");
        assert!(unkept.unexplained_n().is_some());
    }

    #[test]
    fn a_held_touch_is_never_cleared_and_a_confirmed_tare_stays() {
        let mut tare = tare();
        let bias = Wrench::new(Vec3::new(0.0, 0.0, 0.3), Vec3::zeros());
        let mut rng = Rng::seed(5);
        for i in 0..500 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &bias, SD), true);
        }
        let learned = tare.bias().unwrap();
        // A person's press (with tremor) held 3 s: not a phantom.
        for i in 500..3500 {
            let t = i as f64 * 1e-3;
            assert_eq!(
                tare.update(t, &noisy(&mut rng, &pressed(t, &bias), SD), false),
                None
            );
        }
        assert_eq!(tare.bias(), Some(learned));
        // It came and went: the tare is confirmed.
        tare.update(3.5, &noisy(&mut rng, &bias, SD), true);
        assert_eq!(tare.status(), TareStatus::Ready);
        // Now even a quiet touch is a touch (a load set down on the shell).
        let load =
            bias + Wrench::of_force_at(Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 0.0, 0.107));
        for i in 3501..5000 {
            let t = i as f64 * 1e-3;
            assert_eq!(tare.update(t, &noisy(&mut rng, &load, SD), false), None);
        }
    }

    #[test]
    fn each_touch_ends_with_a_re_zero_within_bounds() {
        let mut tare = tare();
        let mut rng = Rng::seed(6);
        let b0 = Wrench::new(Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        for i in 0..400 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &b0, SD), true);
        }
        // The sensors drifted by 0.08 N during a touch.
        for i in 400..800 {
            let t = i as f64 * 1e-3;
            tare.update(t, &noisy(&mut rng, &pressed(t, &b0), SD), false);
        }
        let b1 = Wrench::new(Vec3::new(0.0, 0.05, 1.06), Vec3::zeros());
        let mut event = None;
        // (The release's step rings in the tremor band for about 0.2 s.)
        for i in 800..1200 {
            event = event.or(tare.update(i as f64 * 1e-3, &noisy(&mut rng, &b1, SD), true));
        }
        assert!(
            matches!(event, Some(TareEvent::Rezeroed { .. })),
            "{event:?}"
        );
        assert!((tare.bias().unwrap().force - b1.force).norm() < 0.02);
        // A 0.3 N load left resting after the next touch is not drift.
        for i in 1200..1600 {
            let t = i as f64 * 1e-3;
            tare.update(t, &noisy(&mut rng, &pressed(t, &b1), SD), false);
        }
        let rest = b1 + Wrench::of_force_at(Vec3::new(0.0, 0.0, -0.3), Vec3::new(0.05, 0.0, 0.107));
        let before = tare.bias().unwrap();
        for i in 1600..5000 {
            let e = tare.update(i as f64 * 1e-3, &noisy(&mut rng, &rest, SD), true);
            assert!(!matches!(e, Some(TareEvent::Rezeroed { .. })), "{e:?}");
        }
        // Nor is it tracked as drift while it rests.
        assert_eq!(tare.bias().unwrap(), before);
    }

    #[test]
    fn drift_is_followed_slowly_and_only_when_untouched() {
        let mut tare = tare();
        let mut rng = Rng::seed(2);
        let b0 = Wrench::new(Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        for i in 0..=400 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &b0, 0.02), true);
        }
        assert!(tare.is_ready());
        let start = tare.bias().unwrap().force.z;
        // The bias steps by 0.1 N; after one time constant about 63 % of it.
        let b1 = Wrench::new(Vec3::new(0.0, 0.0, 1.1), Vec3::zeros());
        for i in 401..5401 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &b1, 0.02), true);
        }
        let z = tare.bias().unwrap().force.z;
        let want = start + (1.1 - start) * 0.632;
        assert!((z - want).abs() < 0.01, "z {z}, want {want}");
        // A person's touch held for 5 s changes nothing.
        for i in 5401..10401 {
            let t = i as f64 * 1e-3;
            tare.update(t, &noisy(&mut rng, &pressed(t, &b1), 0.02), false);
        }
        assert_eq!(tare.bias().unwrap().force.z, z);
    }

    #[test]
    fn the_shell_load_follows_orientation_and_acceleration() {
        let m = ShellMass {
            mass_kg: 0.313,
            center_of_mass: Vec3::new(0.0, 0.0, 0.0535),
        };
        let g = Vec3::new(0.0, 0.0, -crate::math::STANDARD_GRAVITY);
        let rest = m.load(&g, &Vec3::zeros());
        assert!((rest.force.z + 0.313 * 9.80665).abs() < 1e-12);
        assert!(
            rest.moment.norm() < 1e-12,
            "weight through the origin's vertical"
        );
        // Accelerating upwards at g doubles the apparent weight.
        let up = m.load(&g, &Vec3::new(0.0, 0.0, crate::math::STANDARD_GRAVITY));
        assert!((up.force.z - 2.0 * rest.force.z).abs() < 1e-12);
        // Tilted: gravity along -x in the armor frame puts a moment about y.
        let tilted = m.load(&Vec3::new(-9.80665, 0.0, 0.0), &Vec3::zeros());
        assert!((tilted.moment.y - 0.0535 * -0.313 * 9.80665).abs() < 1e-12);
    }
}
