//! The live touch model: a scripted touch resolved on the shell, and the
//! point forces it puts on the simulated armor over time.

use super::{EpisodeSpec, ScenarioError};
use crate::math::Vec3;
use crate::rng::Rng;
use crate::shell::Shell;
use crate::sim::PointForce;
use haptic_proto::Command;
use haptic_proto::touch::VirtualTouch;
use std::f64::consts::PI;

/// Touches the simulated armor holds at once at most.
pub const MAX_HELD: usize = 8;
/// The total of their peak forces at most, N: two touches at the largest
/// force a virtual touch may have.
pub const MAX_LOAD_N: f64 = 300.0;

/// Whether the armor, holding `held`, can take `new` too: within
/// [`MAX_HELD`] touches and [`MAX_LOAD_N`] of load.
pub fn admit<'a>(held: impl Iterator<Item = &'a Touch>, new: &Touch) -> Result<(), String> {
    let (mut n, mut load) = (0, new.peak_force_n());
    for t in held {
        n += 1;
        load += t.peak_force_n();
    }
    if n >= MAX_HELD {
        return Err(format!(
            "the simulated armor already holds {n} touches (at most {MAX_HELD})"
        ));
    }
    if load > MAX_LOAD_N {
        return Err(format!(
            "the simulated armor would hold {load:.0} N of virtual load (at most {MAX_LOAD_N} N)"
        ));
    }
    Ok(())
}

/// A touch with everything resolved: what the simulated armor plays.
#[derive(Debug, Clone)]
pub enum Touch {
    Press {
        point: Vec3,
        dir: Vec3,
        force: f64,
        ramp: f64,
        hold: f64,
        palm: Vec<PalmPoint>,
    },
    Slap {
        point: Vec3,
        dir: Vec3,
        peak: f64,
        duration: f64,
    },
    Stroke {
        from: Vec3,
        to: Vec3,
        /// The points it passes through between `from` and `to`.
        via: Vec<Vec3>,
        normal_force: f64,
        speed: f64,
        dwell: f64,
        ramp: f64,
        wobble: f64,
        friction: f64,
        presliding: f64,
    },
    Overload {
        point: Vec3,
        dir: Vec3,
        rate: f64,
        peak: f64,
        palm: Vec<PalmPoint>,
    },
}

/// One contact of a palm: where, which way, and how its share wanders.
#[derive(Debug, Clone, Copy)]
pub struct PalmPoint {
    point: Vec3,
    dir: Vec3,
    freq_hz: f64,
    phase: f64,
}

/// A hand's force tremor: the relative fluctuation of a held force at `t`.
///
/// Physiological tremor makes a force held by a person fluctuate by 1-3 %
/// (coefficient of variation of isometric finger forces at low levels),
/// mostly at 8-12 Hz, with a slower wander below 1 Hz. Modelled as three
/// sines in that band (1.5 % RMS together) and one at 0.7 Hz (0.7 % RMS),
/// their phases fixed by `key` (the touch's own start point), so a touch
/// replays identically.
pub(super) fn tremor(t: f64, key: f64) -> f64 {
    const BAND: [(f64, f64); 4] = [(8.3, 0.0122), (9.7, 0.0122), (11.1, 0.0122), (0.7, 0.01)];
    BAND.iter()
        .enumerate()
        .map(|(i, (hz, amp))| {
            let phase = (key * (i as f64 + 1.0) * 7919.0).sin() * PI;
            amp * (2.0 * PI * hz * t + phase).sin()
        })
        .sum()
}

pub(super) fn raised_cosine(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    0.5 - 0.5 * (PI * x).cos()
}

impl Touch {
    /// The kind's name; a press below the contact threshold is `light`.
    pub(super) fn kind(&self, contact_threshold_n: f64) -> &'static str {
        match self {
            Touch::Press { force, .. } if *force < contact_threshold_n => "light",
            Touch::Press { .. } => "press",
            Touch::Slap { .. } => "slap",
            Touch::Stroke { .. } => "stroke",
            Touch::Overload { .. } => "overload",
        }
    }

    /// Resolves a virtual touch on a shell (points checked to lie on it,
    /// directions to push into it); `rng` draws a palm's contacts.
    pub fn resolve(
        touch: &VirtualTouch,
        shell: &Shell,
        rng: &mut Rng,
    ) -> Result<Touch, ScenarioError> {
        let spec = EpisodeSpec {
            touch: touch.clone(),
            expect: None,
        };
        resolve(&spec, shell, rng, "touch").map(|(t, _)| t)
    }

    /// The largest force it applies, N (a stroke's normal force with its
    /// friction).
    pub fn peak_force_n(&self) -> f64 {
        match self {
            Touch::Press { force, .. } => *force,
            Touch::Slap { peak, .. } | Touch::Overload { peak, .. } => *peak,
            Touch::Stroke {
                normal_force,
                friction,
                ..
            } => normal_force * (1.0 + friction.abs()),
        }
    }

    /// How long the touch lasts, s.
    pub fn duration(&self) -> f64 {
        match self {
            Touch::Press { ramp, hold, .. } => 2.0 * ramp + hold,
            Touch::Slap { duration, .. } => *duration,
            Touch::Stroke {
                speed, dwell, ramp, ..
            } => 2.0 * ramp + 2.0 * dwell + self.stroke_length() / speed,
            Touch::Overload { rate, peak, .. } => 2.0 * peak / rate,
        }
    }

    /// A stroke's corners in order, from `from` through `via` to `to`
    /// (empty for other touches).
    fn corners(&self) -> impl Iterator<Item = &Vec3> {
        let (from, via, to) = match self {
            Touch::Stroke { from, via, to, .. } => (Some(from), &via[..], Some(to)),
            _ => (None, &[][..], None),
        };
        from.into_iter().chain(via).chain(to)
    }

    /// A stroke's segments in order, as (start, vector); no allocation.
    fn segments(&self) -> impl Iterator<Item = (&Vec3, Vec3)> {
        self.corners()
            .zip(self.corners().skip(1))
            .map(|(a, b)| (a, b - a))
    }

    /// The length of a stroke's polyline, m (0 for other touches).
    fn stroke_length(&self) -> f64 {
        self.segments().map(|(_, s)| s.norm()).sum()
    }

    /// Where along a stroke's polyline a travel of `d` m is, and the unit
    /// direction of the segment it is on.
    fn along_stroke(&self, d: f64) -> (Vec3, Vec3) {
        let mut left = d.max(0.0);
        let mut last = (
            self.start_point(),
            self.segments()
                .map(|(_, s)| s)
                .find(|s| s.norm() >= 1e-12)
                .map_or(Vec3::x(), |s| s.normalize()),
        );
        for (a, seg) in self.segments() {
            let len = seg.norm();
            if len < 1e-12 {
                continue;
            }
            let dir = seg / len;
            if left <= len {
                return (a + dir * left, dir);
            }
            left -= len;
            last = (a + seg, dir);
        }
        last
    }

    pub(super) fn start_point(&self) -> Vec3 {
        match self {
            Touch::Press { point, .. }
            | Touch::Slap { point, .. }
            | Touch::Overload { point, .. } => *point,
            Touch::Stroke { from, .. } => *from,
        }
    }

    pub(super) fn is_palm(&self) -> bool {
        matches!(self, Touch::Press { palm, .. } | Touch::Overload { palm, .. } if !palm.is_empty())
    }

    pub(super) fn peak(&self) -> f64 {
        match self {
            Touch::Press { force, .. } => *force,
            Touch::Slap { peak, .. } | Touch::Overload { peak, .. } => *peak,
            Touch::Stroke {
                normal_force,
                friction,
                ..
            } => normal_force * (1.0 + friction * friction).sqrt(),
        }
    }

    pub(super) fn hold(&self) -> Option<(f64, f64)> {
        match self {
            Touch::Press {
                ramp, hold, palm, ..
            } if palm.is_empty() => Some((*ramp, ramp + hold)),
            _ => None,
        }
    }

    /// The hand's tremor factor at `t` (1 for a slap: too short to matter).
    fn tremor_factor(&self, t: f64) -> f64 {
        let p = self.start_point();
        match self {
            Touch::Slap { .. } => 1.0,
            _ => 1.0 + tremor(t, p.x * 31.0 + p.y * 17.0 + p.z * 13.0),
        }
    }

    /// The magnitude of the total force at `t` (since the episode's start),
    /// with the hand's tremor.
    pub(super) fn magnitude(&self, t: f64) -> f64 {
        self.tremor_factor(t) * self.held_magnitude(t)
    }

    /// The magnitude a perfectly steady hand would apply.
    fn held_magnitude(&self, t: f64) -> f64 {
        match self {
            Touch::Press {
                force, ramp, hold, ..
            } => {
                if t < *ramp {
                    force * raised_cosine(t / ramp)
                } else if t < ramp + hold {
                    *force
                } else {
                    force * raised_cosine((2.0 * ramp + hold - t) / ramp)
                }
            }
            Touch::Slap { peak, duration, .. } => {
                if (0.0..=*duration).contains(&t) {
                    peak * (PI * t / duration).sin()
                } else {
                    0.0
                }
            }
            Touch::Overload { rate, peak, .. } => {
                let up = peak / rate;
                if t < up {
                    rate * t
                } else {
                    (peak - rate * (t - up)).max(0.0)
                }
            }
            Touch::Stroke { .. } => self.peak(),
        }
    }

    /// The point forces at `t` since the touch's start (none before it
    /// starts or after it ends).
    pub fn contacts(&self, t: f64, shell: &Shell, out: &mut Vec<PointForce>) {
        if !(0.0..=self.duration()).contains(&t) {
            return;
        }
        match self {
            Touch::Press {
                point, dir, palm, ..
            }
            | Touch::Overload {
                point, dir, palm, ..
            } => {
                let f = self.magnitude(t);
                spread(*point, *dir, f, palm, t, out);
            }
            Touch::Slap { point, dir, .. } => out.push(PointForce {
                point: *point,
                force: dir * self.magnitude(t),
            }),
            Touch::Stroke {
                from,
                normal_force,
                speed,
                dwell,
                ramp,
                wobble,
                friction,
                presliding,
                ..
            } => {
                let length = self.stroke_length();
                let travel = length / speed;
                let move_start = ramp + dwell;
                let tau = ((t - move_start) / travel).clamp(0.0, 1.0);
                // Smooth start and stop (3 tau^2 - 2 tau^3) along the
                // polyline, with lateral wobble.
                let s = 3.0 * tau * tau - 2.0 * tau.powi(3);
                let (on_path, along) = self.along_stroke(length * s);
                let n0 = shell.surfaces()[shell.signed_distance(from).1].outward_normal(from);
                let side = n0.cross(&along);
                let p = on_path + side * (wobble * (2.0 * PI * tau).sin());
                let (p, k) = shell.project_to_surface(p);
                let n = shell.surfaces()[k].outward_normal(&p);
                let level = if t < *ramp {
                    raised_cosine(t / ramp)
                } else if t > 2.0 * dwell + ramp + travel {
                    raised_cosine((2.0 * ramp + 2.0 * dwell + travel - t) / ramp)
                } else {
                    1.0
                };
                let normal = normal_force * level * self.tremor_factor(t);
                // Friction drags the surface along the finger's motion. Skin
                // shears before it slides, so the tangential force builds
                // over the first millimetre of travel (an exponential
                // pre-sliding law, as in Dahl's model) instead of stepping
                // to mu N, which would be an impact no finger makes.
                let travelled = length * s;
                let built = if *presliding > 0.0 {
                    1.0 - (-travelled / presliding).exp()
                } else if travelled > 0.0 {
                    1.0
                } else {
                    0.0
                };
                let tangential = along * (friction * normal * built);
                out.push(PointForce {
                    point: p,
                    force: -n * normal + tangential,
                });
            }
        }
    }
}

/// A force of magnitude `f` along `dir` at `point`, or spread over a palm.
pub(super) fn spread(
    point: Vec3,
    dir: Vec3,
    f: f64,
    palm: &[PalmPoint],
    t: f64,
    out: &mut Vec<PointForce>,
) {
    if palm.is_empty() {
        out.push(PointForce {
            point,
            force: dir * f,
        });
        return;
    }
    let shares: Vec<f64> = palm
        .iter()
        .map(|p| 1.0 + 0.6 * (2.0 * PI * p.freq_hz * t + p.phase).sin())
        .collect();
    let total: f64 = shares.iter().sum();
    // Scale so that the resultant's magnitude is `f` even though the
    // contacts do not push exactly the same way.
    let resultant: Vec3 = palm
        .iter()
        .zip(&shares)
        .map(|(p, s)| p.dir * (s / total))
        .sum();
    let scale = if resultant.norm() > 1e-9 {
        f / resultant.norm()
    } else {
        0.0
    };
    for (p, s) in palm.iter().zip(&shares) {
        out.push(PointForce {
            point: p.point,
            force: p.dir * (s / total * scale),
        });
    }
}

/// Checks a point lies on the shell and returns it.
pub(super) fn on_shell(shell: &Shell, p: [f64; 3], field: &str) -> Result<Vec3, ScenarioError> {
    let v = Vec3::from(p);
    if !v.iter().all(|c| c.is_finite()) {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: "has a non-finite coordinate".into(),
        });
    }
    let (d, _) = shell.signed_distance(&v);
    if d.abs() > 1e-3 {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: format!("{:?} is {:.1} mm off the shell's surface", p, d * 1e3),
        });
    }
    Ok(shell.project_to_surface(v).0)
}

pub(super) fn inward(shell: &Shell, p: &Vec3) -> Vec3 {
    let (_, k) = shell.signed_distance(p);
    -shell.surfaces()[k].outward_normal(p)
}

pub(super) fn direction(
    shell: &Shell,
    point: &Vec3,
    dir: Option<[f64; 3]>,
    field: &str,
) -> Result<Vec3, ScenarioError> {
    let Some(d) = dir else {
        return Ok(inward(shell, point));
    };
    let v = Vec3::from(d);
    let n = v.norm();
    if !(n.is_finite() && n > 1e-9) {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: "must be a finite, non-zero vector".into(),
        });
    }
    let v = v / n;
    if v.dot(&inward(shell, point)) <= 0.05 {
        return Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: "must push into the shell at the point".into(),
        });
    }
    Ok(v)
}

pub(super) fn positive(v: f64, field: &str) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ScenarioError::Invalid {
            field: field.to_owned(),
            message: format!("must be finite and positive, got {v}"),
        })
    }
}

pub(super) fn resolve(
    spec: &EpisodeSpec,
    shell: &Shell,
    rng: &mut Rng,
    at: &str,
) -> Result<(Touch, Option<Vec<Command>>), ScenarioError> {
    let f = |k: &str| format!("{at}.{k}");
    Ok(match &spec.touch {
        VirtualTouch::Press(haptic_proto::touch::Press {
            point_m,
            direction: d,
            force_n,
            ramp_s,
            hold_s,
            palm_radius_m,
            palm_points,
        }) => {
            let point = on_shell(shell, *point_m, &f("point_m"))?;
            let dir = direction(shell, &point, *d, &f("direction"))?;
            let palm = if *palm_radius_m > 0.0 {
                make_palm(shell, point, dir, *palm_radius_m, palm_points.0.max(2), rng)
            } else {
                Vec::new()
            };
            (
                Touch::Press {
                    point,
                    dir,
                    force: positive(*force_n, &f("force_n"))?,
                    ramp: positive(*ramp_s, &f("ramp_s"))?,
                    hold: positive(*hold_s, &f("hold_s"))?,
                    palm,
                },
                spec.expect.clone(),
            )
        }
        VirtualTouch::Slap(haptic_proto::touch::Slap {
            point_m,
            direction: d,
            peak_n,
            duration_s,
        }) => {
            let point = on_shell(shell, *point_m, &f("point_m"))?;
            (
                Touch::Slap {
                    point,
                    dir: direction(shell, &point, *d, &f("direction"))?,
                    peak: positive(*peak_n, &f("peak_n"))?,
                    duration: positive(*duration_s, &f("duration_s"))?,
                },
                spec.expect.clone(),
            )
        }
        VirtualTouch::Stroke(haptic_proto::touch::Stroke {
            from_m,
            to_m,
            via_m,
            force_n,
            speed_mps,
            dwell_s,
            ramp_s,
            wobble_m,
            friction,
            presliding_m,
        }) => {
            let from = on_shell(shell, *from_m, &f("from_m"))?;
            let to = on_shell(shell, *to_m, &f("to_m"))?;
            let via = via_m
                .iter()
                .enumerate()
                .map(|(i, p)| on_shell(shell, *p, &f(&format!("via_m[{i}]"))))
                .collect::<Result<Vec<_>, _>>()?;
            let length: f64 = std::iter::once(&from)
                .chain(&via)
                .zip(via.iter().chain([&to]))
                .map(|(a, b)| (b - a).norm())
                .sum();
            if length < 1e-4 {
                return Err(ScenarioError::Invalid {
                    field: f("to_m"),
                    message: "a stroke needs a length (distinct ends, or points between)".into(),
                });
            }
            if !(dwell_s.is_finite() && *dwell_s >= 0.0 && wobble_m.is_finite() && *wobble_m >= 0.0)
            {
                return Err(ScenarioError::Invalid {
                    field: f("dwell_s"),
                    message: "dwell_s and wobble_m must be finite and non-negative".into(),
                });
            }
            if !(friction.is_finite() && (0.0..=1.5).contains(friction)) {
                return Err(ScenarioError::Invalid {
                    field: f("friction"),
                    message: "must be within 0..1.5".into(),
                });
            }
            if !(presliding_m.is_finite() && *presliding_m >= 0.0) {
                return Err(ScenarioError::Invalid {
                    field: f("presliding_m"),
                    message: "must be finite and non-negative".into(),
                });
            }
            (
                Touch::Stroke {
                    from,
                    to,
                    via,
                    normal_force: positive(*force_n, &f("force_n"))?,
                    speed: positive(*speed_mps, &f("speed_mps"))?,
                    dwell: *dwell_s,
                    ramp: positive(*ramp_s, &f("ramp_s"))?,
                    wobble: *wobble_m,
                    friction: *friction,
                    presliding: *presliding_m,
                },
                spec.expect.clone(),
            )
        }
        VirtualTouch::Overload(haptic_proto::touch::Overload {
            point_m,
            direction: d,
            rate_n_per_s,
            peak_n,
            palm_radius_m,
        }) => {
            let point = on_shell(shell, *point_m, &f("point_m"))?;
            let dir = direction(shell, &point, *d, &f("direction"))?;
            let palm = if *palm_radius_m > 0.0 {
                make_palm(shell, point, dir, *palm_radius_m, 5, rng)
            } else {
                Vec::new()
            };
            (
                Touch::Overload {
                    point,
                    dir,
                    rate: positive(*rate_n_per_s, &f("rate_n_per_s"))?,
                    peak: positive(*peak_n, &f("peak_n"))?,
                    palm,
                },
                spec.expect.clone(),
            )
        }
    })
}

/// Contacts of a palm centred at `center`: points within `radius` on the
/// same surface, each pushing within about 10 degrees of `dir`.
pub(super) fn make_palm(
    shell: &Shell,
    center: Vec3,
    dir: Vec3,
    radius: f64,
    n: usize,
    rng: &mut Rng,
) -> Vec<PalmPoint> {
    let (_, k) = shell.signed_distance(&center);
    let normal = shell.surfaces()[k].outward_normal(&center);
    let e1 = crate::shell::any_perpendicular(&normal);
    let e2 = normal.cross(&e1);
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 200 {
        tries += 1;
        let r = radius * rng.unit().sqrt();
        let a = rng.uniform(0.0, 2.0 * PI);
        let (p, kk) = shell.project_to_surface(center + e1 * (r * a.cos()) + e2 * (r * a.sin()));
        if kk != k || shell.signed_distance(&p).0.abs() > 1e-6 {
            continue;
        }
        let d = (dir + rng.unit_vector() * 0.15).normalize();
        if d.dot(&-normal) < 0.1 {
            continue;
        }
        out.push(PalmPoint {
            point: p,
            dir: d,
            freq_hz: rng.uniform(1.0, 3.0),
            phase: rng.uniform(0.0, 2.0 * PI),
        });
    }
    out
}

#[cfg(test)]
mod load_tests {
    use super::*;

    fn slap(peak: f64) -> Touch {
        Touch::Slap {
            point: Vec3::new(0.0, 0.0, 0.107),
            dir: Vec3::new(0.0, 0.0, -1.0),
            peak,
            duration: 0.01,
        }
    }

    #[test]
    fn the_armor_bounds_the_touches_it_holds_and_their_load() {
        let held: Vec<Touch> = (0..MAX_HELD - 1).map(|_| slap(10.0)).collect();
        assert!(admit(held.iter(), &slap(10.0)).is_ok());
        let full: Vec<Touch> = (0..MAX_HELD).map(|_| slap(10.0)).collect();
        let err = admit(full.iter(), &slap(1.0)).unwrap_err();
        assert!(err.contains("at most 8"), "{err}");
        let heavy = [slap(150.0), slap(140.0)];
        let err = admit(heavy.iter(), &slap(20.0)).unwrap_err();
        assert!(err.contains("310 N") && err.contains("300 N"), "{err}");
    }
}
