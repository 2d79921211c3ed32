//! Stroke gestures: the contact-point trajectory of a touch that started in
//! the definite area, smoothed and matched against templates.
//!
//! The trajectory is first smoothed into time bins (each the
//! uncertainty-weighted mean of its samples, so the noisy points of a light
//! landing or lifting finger count little), then gated — long enough, straight
//! enough — and finally compared with every template after both are
//! resampled by arc length and normalised (translated to start at the
//! origin, scaled by their chord). A stroke is accepted only when the best
//! template is close and clearly closer than the runner-up: an ambiguous
//! stroke is rejected, never guessed.
//!
//! Templates are polylines in the area's (u, v) coordinates, so gestures
//! beyond the paper's four straight strokes (an L, a zig-zag) are data, not
//! code.
//!
//! **Taught gestures** (see [`super::teach`]) may be closed (a circle has no
//! chord), so when any template is taught every stroke is first compared
//! in a second normalisation, by arc length about the centroid
//! ([`Shape`]) when it spans at least `min_length_m` (a still press never
//! does): a taught template that is the closest there, clearly, is the
//! stroke's command ([`Command::Gesture`] with its name) when the paper's
//! path above refused the stroke, or when the taught template is curved
//! (an L, a circle: its own lateral ratio above `max_lateral_ratio`). A
//! straight taught template (a diagonal) so never takes a stroke the
//! paper's path takes, and a curved one only a stroke clearly closer to it
//! than to any straight template.

use haptic_proto::Command;
pub use haptic_proto::config::StrokeConfig;
use std::sync::Arc;

/// Number of points both stroke and template are resampled to.
const RESAMPLE: usize = 16;
/// Number of points of a [`Shape`].
pub const SHAPE_POINTS: usize = 32;

/// A path resampled to [`SHAPE_POINTS`] by arc length, translated to its
/// centroid and scaled by its length: only its shape and its direction of
/// travel remain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape(pub [[f64; 2]; SHAPE_POINTS]);

impl Shape {
    /// `None` for fewer than two points or no length.
    pub fn of(path: &[[f64; 2]]) -> Option<Shape> {
        let length = arc_length(path);
        if path.len() < 2 || length < 1e-12 {
            return None;
        }
        let mut pts = resample::<SHAPE_POINTS>(path, length);
        let n = SHAPE_POINTS as f64;
        let c = [
            pts.iter().map(|p| p[0]).sum::<f64>() / n,
            pts.iter().map(|p| p[1]).sum::<f64>() / n,
        ];
        for p in &mut pts {
            *p = [(p[0] - c[0]) / length, (p[1] - c[1]) / length];
        }
        Some(Shape(pts))
    }

    /// Mean distance between corresponding points, in path lengths: 0 for
    /// the same shape, about 0.2 between an L and its first leg, 0.35
    /// between perpendicular lines.
    pub fn distance(&self, other: &Shape) -> f64 {
        self.0
            .iter()
            .zip(&other.0)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .sum::<f64>()
            / SHAPE_POINTS as f64
    }
}

/// A polyline's RMS distance from its chord over the chord's length, its
/// points resampled evenly by arc length (infinite without a chord).
fn lateral_ratio(path: &[[f64; 2]]) -> f64 {
    let (Some(a), Some(b)) = (path.first(), path.last()) else {
        return f64::INFINITY;
    };
    let chord = (b[0] - a[0]).hypot(b[1] - a[1]);
    let length = arc_length(path);
    if chord < 1e-9 * length.max(1e-12) || path.len() < 2 {
        return f64::INFINITY;
    }
    let (cu, cv) = ((b[0] - a[0]) / chord, (b[1] - a[1]) / chord);
    let pts = resample::<SHAPE_POINTS>(path, length);
    let ms = pts
        .iter()
        .map(|p| ((p[0] - a[0]) * cv - (p[1] - a[1]) * cu).powi(2))
        .sum::<f64>()
        / SHAPE_POINTS as f64;
    ms.sqrt() / chord
}

/// Length of a polyline.
pub fn arc_length(path: &[[f64; 2]]) -> f64 {
    path.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// A gesture template.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeTemplate {
    pub command: Command,
    /// A taught gesture's name (its command is [`Command::Gesture`]).
    pub name: Option<Arc<str>>,
    /// Polyline in area coordinates; only its shape matters.
    pub path: Vec<[f64; 2]>,
    /// A built-in template resampled and normalised by its chord.
    normalized: Option<[[f64; 2]; RESAMPLE]>,
    /// Normalised by arc length.
    shape: Shape,
    /// The path's RMS distance from its chord over the chord's length
    /// (infinite for a closed path): above `max_lateral_ratio`, curved.
    pub lateral_ratio: f64,
}

impl StrokeTemplate {
    /// A built-in template: `None` when the path has fewer than two points
    /// or no chord.
    pub fn new(command: Command, path: Vec<[f64; 2]>) -> Option<StrokeTemplate> {
        Some(StrokeTemplate {
            command,
            name: None,
            normalized: Some(normalize(&path)?),
            shape: Shape::of(&path)?,
            lateral_ratio: lateral_ratio(&path),
            path,
        })
    }

    /// A taught gesture: `None` when the path has fewer than two points or
    /// no length (it may be closed).
    pub fn taught(name: &str, path: Vec<[f64; 2]>) -> Option<StrokeTemplate> {
        Some(StrokeTemplate {
            command: Command::Gesture,
            name: Some(name.into()),
            normalized: None,
            shape: Shape::of(&path)?,
            lateral_ratio: lateral_ratio(&path),
            path,
        })
    }

    /// The template normalised by arc length.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    /// What it is called: `move_left`, or `gesture:<name>` when taught.
    pub fn label(&self) -> String {
        match &self.name {
            Some(n) => format!("gesture:{n}"),
            None => self.command.to_string(),
        }
    }
}

/// Why a stroke was not recognised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// The touch never pressed hard enough to command anything.
    TooLight {
        peak_n: f64,
    },
    TooFewPoints,
    TooShort {
        length_m: f64,
    },
    NotStraight {
        lateral_ratio: f64,
    },
    NoTemplate {
        distance: f64,
    },
    Ambiguous {
        best: Command,
        runner_up: Command,
    },
}

impl Rejection {
    /// A short code for it: `too_light`, `too_few_points`, `too_short`,
    /// `not_straight`, `no_template` or `ambiguous`.
    pub fn code(&self) -> &'static str {
        match self {
            Rejection::TooLight { .. } => "too_light",
            Rejection::TooFewPoints => "too_few_points",
            Rejection::TooShort { .. } => "too_short",
            Rejection::NotStraight { .. } => "not_straight",
            Rejection::NoTemplate { .. } => "no_template",
            Rejection::Ambiguous { .. } => "ambiguous",
        }
    }
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::TooLight { peak_n } => write!(
                f,
                "the touch peaked at {peak_n:.2} N, below the command force"
            ),
            Rejection::TooFewPoints => f.write_str("the touch was too brief to draw a stroke"),
            Rejection::TooShort { length_m } => write!(
                f,
                "stroke {:.1} mm is shorter than the minimum",
                length_m * 1e3
            ),
            Rejection::NotStraight { lateral_ratio } => write!(
                f,
                "lateral deviation {:.0} % of the stroke's length",
                lateral_ratio * 100.0
            ),
            Rejection::NoTemplate { distance } => {
                write!(f, "nearest template {distance:.2} chord lengths away")
            }
            Rejection::Ambiguous { best, runner_up } => {
                write!(f, "between {best} and {runner_up}")
            }
        }
    }
}

/// A recognised stroke.
#[derive(Debug, Clone, PartialEq)]
pub struct Stroke {
    pub command: Command,
    /// For a taught gesture: its name.
    pub gesture: Option<Arc<str>>,
    /// A built-in stroke's extent along its chord, a taught gesture's arc
    /// length, m.
    pub length_m: f64,
    /// RMS distance from the chord over its length (0 for a taught
    /// gesture, which need not be straight).
    pub lateral_ratio: f64,
    /// Mean distance to the template, in chord lengths (a taught gesture:
    /// in path lengths, see [`Shape::distance`]).
    pub template_distance: f64,
    pub start: [f64; 2],
    pub end: [f64; 2],
}

/// One trajectory sample: time, area coordinates, weight (inverse variance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub t: f64,
    pub uv: [f64; 2],
    pub weight: f64,
}

/// Classifies a finished trajectory. `bins` is scratch space, reused
/// between calls.
///
/// The stroke's ends are the weighted means of its first and last fifths
/// (one to three bins each), so a single noisy bin where the finger lands or
/// lifts cannot swing its direction; the straightness gate measures the
/// smoothed path's RMS distance from the line between those ends.
pub fn classify(
    track: &[TrackPoint],
    params: &StrokeConfig,
    templates: &[StrokeTemplate],
    bins: &mut Vec<[f64; 3]>,
) -> Result<Stroke, Rejection> {
    let pts = smoothed_path(track, params.smoothing_s, bins).ok_or(Rejection::TooFewPoints)?;
    let paper = classify_paper(&pts, bins, params, templates);
    if templates.iter().all(|t| t.name.is_none()) {
        return paper;
    }
    let taught = classify_taught(&pts, params, templates).filter(|(i, _, _)| {
        // A straight taught gesture (a diagonal) takes only what the
        // paper's path refuses; a curved one (an L, a circle) also what it
        // would take as a straight stroke, being clearly closer to it.
        paper.is_err() || templates[*i].lateral_ratio > params.max_lateral_ratio
    });
    match taught {
        Some((i, length, distance)) => Ok(Stroke {
            command: Command::Gesture,
            gesture: templates[i].name.clone(),
            length_m: length,
            lateral_ratio: 0.0,
            template_distance: distance,
            start: pts[0],
            end: pts[pts.len() - 1],
        }),
        None => paper,
    }
}

/// The paper's path: a straight stroke, matched by its chord against the
/// built-in templates. `pts` is the smoothed path, `bins` its time bins.
fn classify_paper(
    pts: &[[f64; 2]],
    bins: &[[f64; 3]],
    params: &StrokeConfig,
    templates: &[StrokeTemplate],
) -> Result<Stroke, Rejection> {
    let (start, end) = (pts[0], pts[pts.len() - 1]);
    let chord = [end[0] - start[0], end[1] - start[1]];
    let chord_len = chord[0].hypot(chord[1]);
    if chord_len < 1e-9 {
        return Err(Rejection::TooShort { length_m: 0.0 });
    }
    let (cu, cv) = (chord[0] / chord_len, chord[1] / chord_len);
    // The length is the bins' extent along the chord: the averaged ends sit
    // inside the path when the finger moves during the first or last fifth,
    // the extent does not.
    let (lo, hi) = bins
        .iter()
        .map(|b| (b[0] - start[0]) * cu + (b[1] - start[1]) * cv)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(s), hi.max(s))
        });
    let length = hi - lo;
    if length < params.min_length_m {
        return Err(Rejection::TooShort { length_m: length });
    }
    let (mut lat, mut wsum) = (0.0, 0.0);
    for b in bins.iter() {
        let d = (b[0] - start[0]) * cv - (b[1] - start[1]) * cu;
        lat += d * d * b[2];
        wsum += b[2];
    }
    let lateral_ratio = (lat / wsum).sqrt() / length;
    if lateral_ratio > params.max_lateral_ratio {
        return Err(Rejection::NotStraight { lateral_ratio });
    }
    let Some(shape) = normalize_between(pts, start, length) else {
        return Err(Rejection::TooShort { length_m: length });
    };
    let mut best: Option<(f64, Command)> = None;
    let mut runner_up: Option<(f64, Command)> = None;
    for tpl in templates {
        let Some(normalized) = &tpl.normalized else {
            continue;
        };
        let d = shape
            .iter()
            .zip(normalized)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .sum::<f64>()
            / RESAMPLE as f64;
        match best {
            Some((bd, _)) if d >= bd => {
                if runner_up.is_none_or(|(rd, _)| d < rd) {
                    runner_up = Some((d, tpl.command));
                }
            }
            _ => {
                runner_up = best;
                best = Some((d, tpl.command));
            }
        }
    }
    let Some((best_d, best)) = best else {
        return Err(Rejection::NoTemplate {
            distance: f64::INFINITY,
        });
    };
    if best_d > params.max_template_distance {
        return Err(Rejection::NoTemplate { distance: best_d });
    }
    if let Some((second_d, second)) = runner_up
        && second != best
        && second_d - best_d < params.min_template_margin
    {
        return Err(Rejection::Ambiguous {
            best,
            runner_up: second,
        });
    }
    Ok(Stroke {
        command: best,
        gesture: None,
        length_m: length,
        lateral_ratio,
        template_distance: best_d,
        start,
        end,
    })
}

/// A trajectory's path as strokes are compared: its time bins (`bins`,
/// scratch space) smoothed once more by a 3-bin moving average, between
/// its two ends (the weighted means of its first and last fifths, one to
/// three bins each). `None` for fewer than three bins.
pub fn smoothed_path(
    track: &[TrackPoint],
    smoothing_s: f64,
    bins: &mut Vec<[f64; 3]>,
) -> Option<Vec<[f64; 2]>> {
    smooth(track, smoothing_s, bins);
    let n = bins.len();
    if n < 3 {
        return None;
    }
    let k = (n / 5).clamp(1, 3);
    let mean = |bs: &[[f64; 3]]| {
        let w: f64 = bs.iter().map(|b| b[2]).sum();
        [
            bs.iter().map(|b| b[0] * b[2]).sum::<f64>() / w,
            bs.iter().map(|b| b[1] * b[2]).sum::<f64>() / w,
        ]
    };
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(n + 2);
    pts.push(mean(&bins[..k]));
    pts.extend((0..n).map(|i| mean(&bins[i.saturating_sub(1)..=(i + 1).min(n - 1)])));
    pts.push(mean(&bins[n - k..]));
    Some(pts)
}

/// The comparison by shape, for a stroke the paper's path refused: the
/// taught template's index, the path's length and its distance when the
/// stroke spans at least `min_length_m` and a taught template is the
/// closest, close enough and clearly closer than any other template (built-in
/// ones included); `None` otherwise.
fn classify_taught(
    pts: &[[f64; 2]],
    params: &StrokeConfig,
    templates: &[StrokeTemplate],
) -> Option<(usize, f64, f64)> {
    // The extent, not the arc length: a still press's jitter adds up to a
    // long path that normalises to a point (0.16 from any circle).
    if extent(pts) < params.min_length_m {
        return None;
    }
    let length = arc_length(pts);
    let shape = Shape::of(pts)?;
    let mut ranked: Vec<(f64, usize)> = templates
        .iter()
        .enumerate()
        .map(|(i, t)| (shape.distance(&t.shape), i))
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (best_d, best) = *ranked.first()?;
    templates[best].name.as_ref()?;
    let clear = ranked
        .iter()
        .find(|(_, i)| templates[*i].label() != templates[best].label())
        .is_none_or(|(d, _)| d - best_d >= params.min_template_margin);
    (clear && best_d <= params.max_template_distance).then_some((best, length, best_d))
}

/// The diagonal of a path's bounding box, m: how far it spans.
pub fn extent(path: &[[f64; 2]]) -> f64 {
    let (lo, hi) = path.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    (hi[0] - lo[0]).hypot(hi[1] - lo[1])
}

/// Time bins of `width_s`: `[u, v, weight]`, dropping bins whose weight is
/// under 10 % of the heaviest (landing and lifting, where the force is small
/// and the point is noisy).
fn smooth(track: &[TrackPoint], width_s: f64, bins: &mut Vec<[f64; 3]>) {
    bins.clear();
    let Some(first) = track.first() else {
        return;
    };
    let mut bin_start = first.t;
    let mut acc = [0.0f64; 3];
    let flush = |acc: &mut [f64; 3], bins: &mut Vec<[f64; 3]>| {
        if acc[2] > 0.0 {
            bins.push([acc[0] / acc[2], acc[1] / acc[2], acc[2]]);
        }
        *acc = [0.0; 3];
    };
    for p in track {
        if p.t - bin_start >= width_s {
            flush(&mut acc, bins);
            bin_start = p.t;
        }
        acc[0] += p.uv[0] * p.weight;
        acc[1] += p.uv[1] * p.weight;
        acc[2] += p.weight;
    }
    flush(&mut acc, bins);
    let heaviest = bins.iter().map(|b| b[2]).fold(0.0, f64::max);
    bins.retain(|b| b[2] >= 0.1 * heaviest);
}

/// Resamples a polyline by arc length, translated by `origin` and scaled by
/// `scale`.
fn normalize_between(
    path: &[[f64; 2]],
    origin: [f64; 2],
    scale: f64,
) -> Option<[[f64; 2]; RESAMPLE]> {
    let total = arc_length(path);
    if path.len() < 2 || total < 1e-12 || scale < 1e-12 {
        return None;
    }
    let mut out = resample::<RESAMPLE>(path, total);
    for p in &mut out {
        *p = [(p[0] - origin[0]) / scale, (p[1] - origin[1]) / scale];
    }
    Some(out)
}

/// `N` points evenly spaced along a polyline of at least two points and
/// length `total`.
fn resample<const N: usize>(path: &[[f64; 2]], total: f64) -> [[f64; 2]; N] {
    let seg = |i: usize| (path[i + 1][0] - path[i][0]).hypot(path[i + 1][1] - path[i][1]);
    let mut out = [[0.0; 2]; N];
    let mut i = 0;
    let mut walked = 0.0;
    for (k, slot) in out.iter_mut().enumerate() {
        let target = total * k as f64 / (N - 1) as f64;
        while i < path.len() - 2 && walked + seg(i) < target {
            walked += seg(i);
            i += 1;
        }
        let len = seg(i);
        let a = if len > 0.0 {
            ((target - walked) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        *slot = [
            path[i][0] + a * (path[i + 1][0] - path[i][0]),
            path[i][1] + a * (path[i + 1][1] - path[i][1]),
        ];
    }
    out
}

/// A template: resampled from its first point, scaled by its chord.
fn normalize(path: &[[f64; 2]]) -> Option<[[f64; 2]; RESAMPLE]> {
    let (first, last) = (path.first()?, path.last()?);
    let chord = (last[0] - first[0]).hypot(last[1] - first[1]);
    normalize_between(path, *first, chord)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn params() -> StrokeConfig {
        StrokeConfig::default()
    }

    /// The default templates: the paper's four strokes on the top face.
    fn templates() -> Vec<StrokeTemplate> {
        StrokeConfig::default()
            .templates
            .into_iter()
            .filter_map(|t| StrokeTemplate::new(t.command, t.path))
            .collect()
    }

    fn line(from: [f64; 2], to: [f64; 2], noise: f64, rng: &mut Rng) -> Vec<TrackPoint> {
        (0..300)
            .map(|i| {
                let a = i as f64 / 299.0;
                TrackPoint {
                    t: i as f64 * 1e-3,
                    uv: [
                        from[0] + a * (to[0] - from[0]) + rng.normal() * noise,
                        from[1] + a * (to[1] - from[1]) + rng.normal() * noise,
                    ],
                    weight: 1.0,
                }
            })
            .collect()
    }

    #[test]
    fn the_four_strokes_are_recognised_through_noise() {
        let mut rng = Rng::seed(4);
        let mut bins = Vec::new();
        for (to, want) in [
            ([-0.04, 0.0], Command::MoveLeft),
            ([0.04, 0.003], Command::MoveRight),
            ([0.002, -0.035], Command::GoForward),
            ([-0.004, 0.035], Command::GoBackward),
        ] {
            let track = line([0.0, 0.0], to, 0.002, &mut rng);
            let s = classify(&track, &params(), &templates(), &mut bins).unwrap();
            assert_eq!(s.command, want);
        }
    }

    #[test]
    fn short_crooked_and_diagonal_strokes_are_rejected() {
        let mut rng = Rng::seed(5);
        let mut bins = Vec::new();
        let short = line([0.0, 0.0], [0.01, 0.0], 0.0005, &mut rng);
        assert!(matches!(
            classify(&short, &params(), &templates(), &mut bins),
            Err(Rejection::TooShort { .. })
        ));
        let diagonal = line([0.0, 0.0], [0.03, 0.03], 0.0005, &mut rng);
        assert!(matches!(
            classify(&diagonal, &params(), &templates(), &mut bins),
            Err(Rejection::NoTemplate { .. } | Rejection::Ambiguous { .. })
        ));
        // An L: out along +x, then back along +y.
        let mut l = line([0.0, 0.0], [0.04, 0.0], 0.0005, &mut rng);
        let mut up = line([0.04, 0.0], [0.04, 0.04], 0.0005, &mut rng);
        for p in &mut up {
            p.t += 0.3;
        }
        l.extend(up);
        assert!(matches!(
            classify(&l, &params(), &templates(), &mut bins),
            Err(Rejection::NotStraight { .. })
        ));
    }

    #[test]
    fn a_new_template_is_only_data() {
        let mut p = params();
        let mut tpls = templates();
        // A "hook": right then forward, recognised once it is a template.
        p.max_lateral_ratio = 1.0;
        tpls.push(
            StrokeTemplate::new(
                Command::GoForward,
                vec![[0.0, 0.0], [1.0, 0.0], [1.0, -1.0]],
            )
            .unwrap(),
        );
        let mut rng = Rng::seed(6);
        let mut track = line([0.0, 0.0], [0.04, 0.0], 0.0005, &mut rng);
        let mut down = line([0.04, 0.0], [0.04, -0.04], 0.0005, &mut rng);
        for q in &mut down {
            q.t += 0.3;
        }
        track.extend(down);
        let s = classify(&track, &p, &tpls, &mut Vec::new()).unwrap();
        assert_eq!(s.command, Command::GoForward);
        assert!(s.template_distance < 0.1, "{s:?}");
    }
}
