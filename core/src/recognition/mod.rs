//! Touch-command recognition: the paper's flowchart (Fig. 7) as a state
//! machine fed one sample at a time, with time passed in.
//!
//! ```text
//!            every sample: |F| > F_th or d|F|/dt > dF_th ──> emergency_stop
//!                          (outranks everything, any time: crate::reflex)
//! idle ──|F| > F_contact for debounce──> onset ──(where did it start?)──┐
//!  ^                                                                    │
//!  │            inside the definite area: gesture ── at release: stroke ┤
//!  │            outside: force following ── direction from the force    │
//!  └──────────────── |F| < F_release for release_hold ──────────────────┘
//! ```
//!
//! "Where it started" is decided robustly: during the first `onset_s` of
//! a touch (longer, up to `onset_max_s`, while the estimate is still too
//! uncertain) the located points are fitted (weighted by inverse variance, so
//! the noisy points of the first light touch count little) by a line in time,
//! and the fit is evaluated at the touch's first sample. A moving finger is
//! therefore placed where it landed, not where it was `onset_s` later.
//!
//! Following uses only the force, never the point, which is what makes palm
//! pushes (several contacts, a wandering resultant) as reliable as finger
//! pushes.
//!
//! The emergency test itself is the [`crate::reflex`]'s, fed in with every
//! sample: the recognizer turns its verdict into the touch's one
//! `emergency_stop` (a touch that tripped it is `Stopped` until released),
//! and no state of the recognizer can hold it back. Until the tare has
//! learned the bias ([`Recognizer::recognize`]), touches are tracked but
//! give nothing else.

pub mod stroke;
pub mod teach;
mod trend;

use crate::contact::ContactEstimate;
use crate::math::Vec3;
use crate::reflex::Verdict;
pub use haptic_proto::config::{FollowingConfig, RecognitionConfig};
use haptic_proto::msg::Recognized;
use haptic_proto::{Command, ContactFlag, ContactPhase, EmergencyCause};
pub use stroke::{Rejection, Stroke, StrokeConfig, StrokeTemplate, TrackPoint};
pub use trend::{Fit, Trend};

/// The gesture ("definite") area: a disc on a face of the shell.
#[derive(Debug, Clone, PartialEq)]
pub struct DefiniteArea {
    /// Centre of the disc, armor frame, m.
    pub center: Vec3,
    /// Unit outward normal of the face it lies on.
    pub normal: Vec3,
    /// Unit vector in the face giving the area's u axis (v = normal x u).
    pub u_axis: Vec3,
    pub radius_m: f64,
    /// A start point further than this from the area's plane is not in it, m.
    pub plane_tolerance_m: f64,
}

impl DefiniteArea {
    /// The v axis of the area's coordinates.
    pub fn v_axis(&self) -> Vec3 {
        self.normal.cross(&self.u_axis)
    }

    /// Area coordinates of a point (projected onto the area's plane).
    pub fn uv(&self, p: &Vec3) -> [f64; 2] {
        let r = p - self.center;
        [r.dot(&self.u_axis), r.dot(&self.v_axis())]
    }

    pub fn contains(&self, p: &Vec3) -> bool {
        self.margin(p) >= 0.0
    }

    /// How far inside the area a point is, m: its distance from the disc's
    /// edge (or from the plane tolerance, whichever is nearer), negative
    /// outside.
    pub fn margin(&self, p: &Vec3) -> f64 {
        let r = p - self.center;
        let h = r.dot(&self.normal);
        let radial = r - self.normal * h;
        (self.radius_m - radial.norm()).min(self.plane_tolerance_m - h.abs())
    }
}

/// The weight of a located point in a stroke's track: its inverse
/// variance, from its 1-sigma per coordinate (m).
pub fn track_weight(sigma: &Vec3) -> f64 {
    1.0 / (sigma.norm_squared() + 1e-8)
}

/// Following speed for a force magnitude: the gain times the force above
/// the contact threshold, capped.
pub fn follow_speed(f: &FollowingConfig, force_n: f64, contact_threshold_n: f64) -> f64 {
    (f.gain_mps_per_n * (force_n - contact_threshold_n)).clamp(0.0, f.max_speed_mps)
}

/// The recognizer's parameters: its configuration (read as it is, see
/// [`RecognitionConfig`]) and what validation built from it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecognitionParams {
    pub config: RecognitionConfig,
    /// The gesture area, its axes normalised.
    pub area: DefiniteArea,
    /// The stroke templates, resampled.
    pub templates: Vec<StrokeTemplate>,
}

impl std::ops::Deref for RecognitionParams {
    type Target = RecognitionConfig;

    fn deref(&self) -> &RecognitionConfig {
        &self.config
    }
}

/// A recognised command.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub command: Command,
    /// For an emergency: what tripped it.
    pub cause: Option<EmergencyCause>,
    /// |F| when decided, N.
    pub force_norm_n: f64,
    /// d|F|/dt when decided, N/s.
    pub force_rate_n_per_s: f64,
    /// For following: unit direction of motion, armor frame.
    pub direction: Option<Vec3>,
    /// For following: the speed at the start, m/s.
    pub speed_mps: Option<f64>,
    /// Where the touch started, when it was located.
    pub start: Option<Vec3>,
    /// For a stroke: its summary.
    pub stroke: Option<Stroke>,
    /// For following and strokes: the start's margin inside the gesture
    /// area (negative outside) and its 1-sigma, m.
    pub area_margin: Option<(f64, f64)>,
}

/// The wire form of a recognized command (what a node publishes and
/// `haptic-node replay` prints): the one conversion from the recognizer's
/// own.
impl From<&Decision> for Recognized {
    fn from(c: &Decision) -> Recognized {
        Recognized {
            command: c.command,
            cause: c.cause,
            force_norm_n: c.force_norm_n,
            force_rate_n_per_s: c.force_rate_n_per_s,
            direction: c.direction.map(Into::into),
            speed_mps: c.speed_mps,
            start_m: c.start.map(Into::into),
            stroke_length_m: c.stroke.as_ref().map(|s| s.length_m),
            gesture: c
                .stroke
                .as_ref()
                .and_then(|s| s.gesture.as_deref().map(str::to_owned)),
            area_margin_m: c.area_margin.map(|m| m.0),
            area_margin_sigma_m: c.area_margin.map(|m| m.1),
        }
    }
}

/// What the recognizer says about one sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Step {
    /// `Some` for every sample of a touch.
    pub phase: Option<ContactPhase>,
    pub command: Option<Decision>,
    /// While following: the current speed, m/s.
    pub follow_speed_mps: Option<f64>,
    /// Smoothed |F| and d|F|/dt (the emergency test's inputs).
    pub force_n: f64,
    pub force_rate_n_per_s: f64,
    /// A stroke rejected at the end of this touch, and why.
    pub rejection: Option<Rejection>,
    /// The touch started before recognition could run (no tare yet): it
    /// gives an emergency if it trips the reflex, nothing else, and is
    /// not a touch to confirm or re-zero the tare by.
    pub silent: bool,
}

/// Where the recognizer stands, for diagnostics and tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RecognizerState {
    /// No touch.
    Idle,
    /// The force is above the contact threshold, not yet for the debounce.
    Debouncing,
    /// A touch whose start is being placed.
    Onset,
    /// Placed at the gesture area's edge: watching whether it slides.
    Undecided,
    /// Outside the area, waiting for a clear direction (or held: a
    /// suspected phantom).
    FollowPending,
    Following,
    /// A stroke in the area.
    Gesture,
    /// The touch tripped the reflex; nothing else until it is released.
    Stopped,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Touch observed, start not yet placed.
    Onset,
    /// Placed too near the gesture area's edge to tell: watching whether
    /// the point slides.
    Undecided,
    /// Started outside the area; waiting for a clear direction.
    FollowPending,
    Following(Command),
    /// Started inside the area: recording the stroke.
    Gesture,
    /// An emergency was raised in this touch; nothing else until release.
    Stopped,
}

/// Weighted sums for the line fit of the start point.
#[derive(Debug, Clone, Copy, Default)]
struct OnsetFit {
    w: f64,
    wt: f64,
    wtt: f64,
    wp: Vec3,
    wtp: Vec3,
    n: u32,
}

impl OnsetFit {
    fn push(&mut self, t: f64, p: Vec3, w: f64) {
        self.w += w;
        self.wt += w * t;
        self.wtt += w * t * t;
        self.wp += p * w;
        self.wtp += p * (w * t);
        self.n += 1;
    }

    /// The weighted mean of the points and its 1-sigma, m.
    fn mean(&self) -> Option<(Vec3, f64)> {
        (self.w > 0.0).then(|| (self.wp / self.w, 1.0 / self.w.sqrt()))
    }

    /// Rough 1-sigma of the fitted start point, m: that of the weighted
    /// mean, doubled for the extrapolation to the first sample.
    fn start_sigma(&self) -> f64 {
        if self.w > 0.0 {
            2.0 / self.w.sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// The fitted point at `t = 0` (the touch's first sample).
    fn start(&self) -> Option<Vec3> {
        if self.n == 0 || self.w <= 0.0 {
            return None;
        }
        let mean = self.wp / self.w;
        let det = self.w * self.wtt - self.wt * self.wt;
        if self.n < 4 || det <= 1e-18 * self.w * self.w {
            return Some(mean);
        }
        let slope = (self.wtp * self.w - self.wp * self.wt) / det;
        Some(mean - slope * (self.wt / self.w))
    }
}

/// The recognizer's state.
#[derive(Debug, Clone)]
pub struct Recognizer {
    params: RecognitionParams,
    lpf: Vec3,
    /// The low-pass gain for the last sample interval: (dt, alpha).
    alpha_dt: (f64, f64),
    last_t: Option<f64>,
    /// First sample above the contact threshold, while debouncing.
    above_since: Option<f64>,
    /// First sample below the release threshold, while in a touch.
    below_since: Option<f64>,
    /// The touch in progress: its first sample's time and its mode.
    touch: Option<(f64, Mode)>,
    onset: OnsetFit,
    /// Largest filtered |F| of the touch in progress, N.
    peak_n: f64,
    /// The start's margin inside the gesture area and its sigma, once placed.
    margin: Option<(f64, f64)>,

    track: Vec<TrackPoint>,
    bins: Vec<[f64; 3]>,
    /// Following may not start (see [`Recognizer::hold_following`]).
    hold: bool,
    /// Touches may give commands (see [`Recognizer::recognize`]).
    recognizing: bool,
    /// The force's measured noise (its largest component's 1-sigma, N) and
    /// the sample rate (Hz), and the touch thresholds they give (see
    /// [`Recognizer::set_noise`]): contact, release, N.
    noise: Option<(f64, f64)>,
    thresholds: (f64, f64),
    /// The touch in progress started while not recognizing.
    silent: bool,
}

/// The release threshold stays this many times the low-passed force's
/// noise (per axis) above it.
pub const RELEASE_SIGMAS: f64 = 3.5;

/// A stroke longer than this many samples keeps only its first part.
const MAX_TRACK: usize = 60_000;

impl Recognizer {
    pub fn new(params: RecognitionParams) -> Recognizer {
        let mut r = Recognizer {
            params,
            lpf: Vec3::zeros(),
            alpha_dt: (f64::NAN, 0.0),
            last_t: None,
            above_since: None,
            below_since: None,
            touch: None,
            onset: OnsetFit::default(),
            peak_n: 0.0,
            margin: None,
            track: Vec::with_capacity(4096),
            bins: Vec::with_capacity(512),
            hold: false,
            recognizing: true,
            silent: false,
            noise: None,
            thresholds: (0.0, 0.0),
        };
        r.update_thresholds();
        r
    }

    /// The sensors' force noise as measured (its largest component's
    /// 1-sigma, N) at the measured sample rate (Hz). The touch thresholds
    /// are the configured ones, raised where the low-passed force's noise
    /// would cross them by itself: the release threshold to
    /// [`RELEASE_SIGMAS`] times that noise (its magnitude, three axes, stays
    /// below it 99.4 % of the time), the contact threshold as far above it
    /// as configured. Only very noisy sensors at low rates need it: 0.1 N a
    /// channel on three sensors at 250 Hz raises them to about 0.4 and
    /// 0.6 N; at 1 kHz, or below 0.07 N a channel, nothing changes.
    pub fn set_noise(&mut self, sigma_n: f64, rate_hz: f64) {
        self.noise = Some((sigma_n, rate_hz));
        self.update_thresholds();
    }

    /// The touch thresholds in use: contact and release, N.
    pub fn thresholds(&self) -> (f64, f64) {
        self.thresholds
    }

    fn update_thresholds(&mut self) {
        let p = &self.params;
        let release = match self.noise {
            Some((sigma, rate)) => {
                let a = 1.0 - (-1.0 / (rate * p.force_filter_s)).exp();
                let filtered = sigma * (a / (2.0 - a)).sqrt();
                p.release_threshold_n.max(RELEASE_SIGMAS * filtered)
            }
            None => p.release_threshold_n,
        };
        self.thresholds = (
            p.contact_threshold_n + (release - p.release_threshold_n),
            release,
        );
    }

    /// Whether touches that start from now on may give commands (false
    /// until the tare has learned the bias: the force is then measured
    /// against a provisional one). A touch that started while not
    /// recognizing stays silent to its end; the reflex's emergency is
    /// never held.
    pub fn recognize(&mut self, on: bool) {
        self.recognizing = on;
    }

    /// Holds force following from starting while `hold` (the tare suspects
    /// the touch is a phantom of its own error, see
    /// [`crate::compensation::Tare::phantom_suspected`]): a pending
    /// following starts once the hold is lifted. Emergencies are never
    /// held.
    pub fn hold_following(&mut self, hold: bool) {
        self.hold = hold;
    }

    pub fn params(&self) -> &RecognitionParams {
        &self.params
    }

    /// Replaces the parameters; refused (returns false) during a touch.
    pub fn set_params(&mut self, params: RecognitionParams) -> bool {
        if self.in_touch() {
            return false;
        }
        self.alpha_dt = (f64::NAN, 0.0);
        self.params = params;
        self.update_thresholds();
        true
    }

    /// Where the recognizer stands, whether the touch in progress is
    /// silent, and whether it is in its release hold.
    pub fn state(&self) -> (RecognizerState, bool, bool) {
        let state = match self.touch {
            None if self.above_since.is_some() => RecognizerState::Debouncing,
            None => RecognizerState::Idle,
            Some((_, Mode::Onset)) => RecognizerState::Onset,
            Some((_, Mode::Undecided)) => RecognizerState::Undecided,
            Some((_, Mode::FollowPending)) => RecognizerState::FollowPending,
            Some((_, Mode::Following(_))) => RecognizerState::Following,
            Some((_, Mode::Gesture)) => RecognizerState::Gesture,
            Some((_, Mode::Stopped)) => RecognizerState::Stopped,
        };
        let touched = state != RecognizerState::Idle;
        (
            state,
            touched && self.silent,
            self.touch.is_some() && self.below_since.is_some(),
        )
    }

    /// Whether a touch is in progress (or an emergency is waiting for release).
    pub fn in_touch(&self) -> bool {
        self.touch.is_some() || self.above_since.is_some()
    }

    /// Whether the shell counts as untouched for the tare: no touch and the
    /// filtered force under the release threshold.
    pub fn is_untouched(&self) -> bool {
        !self.in_touch() && self.lpf.norm() < self.thresholds.1
    }

    /// Processes one sample of external force, its contact estimate and
    /// the reflex's verdict on it.
    pub fn step(&mut self, t: f64, est: &ContactEstimate, reflex: &Verdict) -> Step {
        let p = &self.params;
        let dt = self.last_t.map_or(0.0, |l| (t - l).max(0.0));
        self.last_t = Some(t);
        let alpha = if dt > 0.0 {
            // Rows come at a steady rate: reuse the gain while dt repeats.
            if dt != self.alpha_dt.0 {
                self.alpha_dt = (dt, 1.0 - (-dt / p.force_filter_s).exp());
            }
            self.alpha_dt.1
        } else if self.lpf == Vec3::zeros() {
            1.0
        } else {
            0.0
        };
        self.lpf += (est.force - self.lpf) * alpha;
        let force_n = reflex.fit.magnitude;
        let rate = reflex.fit.magnitude_rate;
        let lpf_n = self.lpf.norm();
        let mut step = Step {
            force_n,
            force_rate_n_per_s: rate,
            silent: self.in_touch() && self.silent,
            ..Step::default()
        };

        // 1. Emergency, at any time, once per touch.
        let stopped = matches!(self.touch, Some((_, Mode::Stopped)));
        if let Some(cause) = reflex.trip.filter(|_| !stopped) {
            step.command = Some(Decision {
                command: Command::EmergencyStop,
                cause: Some(cause),
                force_norm_n: force_n,
                force_rate_n_per_s: rate,
                direction: None,
                speed_mps: None,
                start: None,
                stroke: None,
                area_margin: None,
            });
            match &mut self.touch {
                Some((_, mode)) => *mode = Mode::Stopped,
                // An impact faster than the debounce: the touch starts
                // now, already stopped, and ends like any other.
                None => {
                    self.touch = Some((self.above_since.unwrap_or(t), Mode::Stopped));
                    if self.above_since.is_none() {
                        self.silent = !self.recognizing;
                    }
                    step.silent = self.silent;
                    self.below_since = None;
                    self.track.clear();
                    step.phase = Some(ContactPhase::Start);
                    return step;
                }
            }
        }

        // 2. Touch start and end, with hysteresis and debounce.
        let Some((t0, mode)) = self.touch else {
            if lpf_n > self.thresholds.0 {
                if self.above_since.is_none() {
                    self.silent = !self.recognizing;
                }
                let since = *self.above_since.get_or_insert(t);
                if t - since >= p.contact_debounce_s - 1e-9 {
                    self.touch = Some((since, Mode::Onset));
                    self.below_since = None;
                    self.onset = OnsetFit::default();
                    self.margin = None;
                    self.peak_n = lpf_n;
                    self.track.clear();
                    step.phase = Some(ContactPhase::Start);
                    step.silent = self.silent;
                    self.observe(t, since, est, &mut step);
                }
            } else {
                self.above_since = None;
            }
            return step;
        };
        if lpf_n < self.thresholds.1 {
            let since = *self.below_since.get_or_insert(t);
            if t - since >= p.release_hold_s - 1e-9 {
                step.phase = Some(ContactPhase::End);
                self.end_touch(t, mode, &mut step);
                return step;
            }
        } else {
            self.below_since = None;
        }
        step.phase = Some(ContactPhase::Update);
        self.peak_n = self.peak_n.max(lpf_n);
        self.observe(t, t0, est, &mut step);
        step
    }

    /// Works on one sample inside a touch that started at `t0`.
    fn observe(&mut self, t: f64, t0: f64, est: &ContactEstimate, step: &mut Step) {
        let Some((_, mode)) = self.touch else {
            return;
        };
        if self.silent {
            return;
        }
        // Samples after the force fell under the release threshold belong to
        // the lifting finger: they neither place nor draw anything.
        let usable = self.below_since.is_none();
        let located = est
            .located
            .filter(|_| usable && !est.flags.contains(ContactFlag::Weak));
        let weight = located.map(|l| track_weight(&l.sigma));
        match mode {
            Mode::Stopped => {}
            Mode::Onset => {
                if let (Some(l), Some(w)) = (located, weight) {
                    self.keep_point(t - t0, t, &l.position, w);
                }
                let age = t - t0;
                let placed = self.onset.start_sigma() <= self.params.onset_sigma_m;
                if (age >= self.params.onset_s - 1e-9 && placed && self.onset.n >= 3)
                    || (age >= self.params.onset_max_s - 1e-9 && self.onset.n >= 1)
                {
                    self.place(age, step);
                }
            }
            Mode::Undecided => {
                if let (Some(l), Some(w)) = (located, weight) {
                    self.keep_point(t - t0, t, &l.position, w);
                }
                if self.has_slid(t) {
                    self.set_mode(Mode::Gesture);
                } else if t - t0 >= self.params.boundary_wait_s - 1e-9 {
                    if self.decide_by_mean() {
                        self.set_mode(Mode::Gesture);
                    } else {
                        self.set_mode(Mode::FollowPending);
                        self.try_follow(self.onset.start(), step);
                    }
                }
            }
            Mode::FollowPending => {
                let start = self.onset.start();
                self.try_follow(start, step);
            }
            Mode::Following(_) => {
                let p = &self.params;
                step.follow_speed_mps = Some(follow_speed(
                    &p.following,
                    self.lpf.norm(),
                    p.contact_threshold_n,
                ));
            }
            Mode::Gesture => {
                if let (Some(l), Some(w)) = (located, weight) {
                    self.track_point(t, &l.position, w);
                }
            }
        }
    }

    /// Decides where a touch `age` seconds old started: inside the area
    /// (a gesture), outside (following), or too near its edge to tell yet.
    fn place(&mut self, age: f64, step: &mut Step) {
        let p = &self.params;
        let start = self.onset.start();
        let sigma = self.onset.start_sigma();
        self.margin = start.map(|s| (p.area.margin(&s), sigma));
        let band = (p.boundary_sigmas * sigma).max(p.boundary_floor_m);
        match self.margin {
            Some((m, _)) if m.abs() < band && age < p.boundary_wait_s => {
                self.set_mode(Mode::Undecided);
            }
            Some((m, _)) if m >= 0.0 => self.set_mode(Mode::Gesture),
            _ => {
                self.set_mode(Mode::FollowPending);
                self.try_follow(start, step);
            }
        }
    }

    /// A touch that stayed put near the edge: the side its averaged point
    /// is on (true: inside), which becomes the reported margin.
    fn decide_by_mean(&mut self) -> bool {
        let area = &self.params.area;
        self.margin = self.onset.mean().map(|(p, sigma)| (area.margin(&p), sigma));
        self.margin.is_some_and(|m| m.0 >= 0.0)
    }

    /// Whether the touch's point has moved: the weighted mean of the last
    /// `stroke.smoothing_s` of points is further from the weighted mean of
    /// all its points than `slide_m` and three sigmas of their difference.
    /// (Weighted by inverse variance, the mean of all is the firm part of
    /// the touch's; the placed start, fitted on the first light samples,
    /// would be too uncertain a reference.)
    fn has_slid(&self, t: f64) -> bool {
        let Some((all, all_sigma)) = self.onset.mean() else {
            return false;
        };
        let s = self.params.area.uv(&all);
        let (mut w, mut u, mut v) = (0.0, 0.0, 0.0);
        for p in self.track.iter().rev() {
            if t - p.t > self.params.stroke.smoothing_s {
                break;
            }
            w += p.weight;
            u += p.uv[0] * p.weight;
            v += p.uv[1] * p.weight;
        }
        if w <= 0.0 {
            return false;
        }
        let moved = (u / w - s[0]).hypot(v / w - s[1]);
        let sigma = (1.0 / w + all_sigma * all_sigma).sqrt();
        moved > self.params.slide_m.max(3.0 * sigma)
    }

    fn set_mode(&mut self, mode: Mode) {
        if let Some((_, m)) = &mut self.touch {
            *m = mode;
        }
    }

    /// A point while the start is being placed: for the placement's fit
    /// and the stroke's track.
    fn keep_point(&mut self, age: f64, t: f64, pos: &Vec3, weight: f64) {
        self.onset.push(age, *pos, weight);
        self.track_point(t, pos, weight);
    }

    fn track_point(&mut self, t: f64, pos: &Vec3, weight: f64) {
        if self.track.len() < MAX_TRACK {
            self.track.push(TrackPoint {
                t,
                uv: self.params.area.uv(pos),
                weight,
            });
        }
    }

    /// Emits a following command once the force has a clear direction.
    fn try_follow(&mut self, start: Option<Vec3>, step: &mut Step) {
        if self.hold {
            return;
        }
        let p = &self.params;
        let f = self.lpf;
        let mag = f.norm();
        if mag < p.command_force_n {
            return;
        }
        let (axis_value, command) = if f.x.abs() >= f.z.abs() {
            (
                f.x,
                if f.x < 0.0 {
                    Command::FollowLeft
                } else {
                    Command::FollowRight
                },
            )
        } else {
            (
                f.z,
                if f.z < 0.0 {
                    Command::FollowDown
                } else {
                    Command::FollowUp
                },
            )
        };
        if axis_value.abs() < p.following.min_dominance * mag {
            return;
        }
        let speed = follow_speed(&p.following, mag, p.contact_threshold_n);
        step.command = Some(Decision {
            command,
            cause: None,
            force_norm_n: mag,
            force_rate_n_per_s: step.force_rate_n_per_s,
            direction: command.follow_direction().map(Vec3::from),
            speed_mps: Some(speed),
            start,
            stroke: None,
            area_margin: self.margin,
        });
        step.follow_speed_mps = Some(speed);
        self.set_mode(Mode::Following(command));
    }

    fn end_touch(&mut self, _t: f64, mode: Mode, step: &mut Step) {
        if !self.silent
            && let Mode::Gesture | Mode::Onset | Mode::Undecided = mode
        {
            // A touch that ended before it was placed is judged as a stroke
            // only if it started inside the area; one still undecided, if
            // its averaged point is inside.
            let start = self.onset.start();
            let inside = match mode {
                Mode::Gesture => true,
                Mode::Undecided => self.decide_by_mean(),
                _ => start.is_some_and(|s| self.params.area.contains(&s)),
            };
            let p = &self.params;
            if inside && self.peak_n < p.command_force_n {
                step.rejection = Some(Rejection::TooLight {
                    peak_n: self.peak_n,
                });
            } else if inside {
                match stroke::classify(&self.track, &p.stroke, &p.templates, &mut self.bins) {
                    Ok(s) => {
                        step.command = Some(Decision {
                            command: s.command,
                            cause: None,
                            force_norm_n: step.force_n,
                            force_rate_n_per_s: step.force_rate_n_per_s,
                            direction: None,
                            speed_mps: None,
                            start,
                            stroke: Some(s),
                            area_margin: self.margin,
                        });
                    }
                    Err(r) => step.rejection = Some(r),
                }
            }
        }
        self.touch = None;
        self.above_since = None;
        self.below_since = None;
        self.track.clear();
    }
}

#[cfg(test)]
mod tests;
