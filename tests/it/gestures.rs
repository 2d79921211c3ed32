//! Taught gestures through the simulated armor: an L and a circle are
//! demonstrated three times each on the gesture area (the contact points
//! at the live stream's 50 Hz, as the dashboard records them), taught
//! with `teach`, and then recognised on new, varied instances drawn by the
//! simulated hand, with the four built-in strokes and still presses on the
//! gesture area mixed in. Targets: each taught gesture >= 95 % recognised,
//! no confusion either way, every built-in stroke and press taken exactly
//! as with no taught template.

use crate::support::scoring::{layouts, setup_for, simulate_and_run_on};
use haptic_core::config::NodeConfig;
use haptic_core::math::Vec3;
use haptic_core::recognition::stroke::TrackPoint;
use haptic_core::recognition::teach::teach;
use haptic_core::recognition::track_weight;
use haptic_core::rng::Rng;
use haptic_core::sim::SensorErrors;
use haptic_core::sim::scenario::{EpisodeSpec, EpisodeTruth, Scenario, VirtualTouch};
use haptic_proto::Command;
use haptic_proto::config::TaughtConfig;

/// The top face's height, where the gesture area lies (u = x, v = y).
const TOP_Z: f64 = 0.107;

/// An L in area coordinates: 30 mm along +u, then `second` times that
/// along +v, scaled, turned by `turn` rad and moved.
fn ell(scale: f64, second: f64, turn: f64, at: [f64; 2]) -> Vec<[f64; 2]> {
    let (s, c) = turn.sin_cos();
    [[-0.01, -0.01], [0.02, -0.01], [0.02, -0.01 + 0.03 * second]]
        .map(|p| {
            let (x, y) = (p[0] * scale, p[1] * scale);
            [at[0] + x * c - y * s, at[1] + x * s + y * c]
        })
        .to_vec()
}

/// A circle of radius 15 mm (scaled) about `at`, from its top, clockwise.
fn circle(scale: f64, at: [f64; 2]) -> Vec<[f64; 2]> {
    (0..=24)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 24.0;
            let r = 0.015 * scale;
            [at[0] + r * a.sin(), at[1] + r * a.cos()]
        })
        .collect()
}

/// A finger drawn through `corners` on the top face.
fn stroke(corners: &[[f64; 2]], force_n: f64, speed_mps: f64, wobble_m: f64) -> EpisodeSpec {
    let p = |c: &[f64; 2]| [c[0], c[1], TOP_Z];
    EpisodeSpec {
        touch: VirtualTouch::Stroke(haptic_proto::touch::Stroke {
            from_m: p(&corners[0]),
            to_m: p(&corners[corners.len() - 1]),
            via_m: corners[1..corners.len() - 1].iter().map(p).collect(),
            force_n,
            speed_mps,
            dwell_s: 0.05,
            ramp_s: 0.04,
            wobble_m,
            friction: 0.3,
            presliding_m: 0.001,
        }),
        expect: None,
    }
}

/// Real sensors, as in the corpus: 2 % gain error, 0.5 % cross-talk,
/// timestamp jitter and lost samples.
fn scenario(seed: u64, rate_hz: f64, episodes: Vec<EpisodeSpec>) -> Scenario {
    Scenario {
        seed,
        rate_hz,
        lead_in_s: 0.5,
        gap_s: 0.6,
        sensors: SensorErrors {
            noise_n: 0.02,
            gain_error: 0.02,
            cross_talk: 0.005,
            ..SensorErrors::default()
        },
        jitter: 0.2,
        missing: 0.01,
        episodes,
        batches: Vec::new(),
    }
}

/// What one episode was taken as: its commands with their gesture names.
type Taken = Vec<(Command, Option<String>)>;

/// Plays `scenario` on `config`; returns each episode with its commands
/// and its located points at 50 Hz (a demonstration, as recorded).
fn play(scenario: &Scenario, config: &NodeConfig) -> Vec<(EpisodeTruth, Taken, Vec<TrackPoint>)> {
    let setup = setup_for(config);
    let area = setup.recognition.area.clone();
    let mut commands = Vec::new();
    let mut located: Vec<(f64, Vec3, Vec3)> = Vec::new();
    let truth = simulate_and_run_on(scenario, setup, |t, out| {
        if let Some(c) = &out.step.command {
            commands.push((
                t,
                c.command,
                c.stroke.as_ref().and_then(|s| s.gesture.clone()),
            ));
        }
        if let (Some(l), Some(_)) = (out.contact.located, out.step.phase)
            && located.last().is_none_or(|(last, _, _)| t - last >= 0.02)
        {
            located.push((t, l.position, l.sigma));
        }
    });
    truth
        .episodes
        .into_iter()
        .map(|e| {
            // Commands come at the release, up to the release hold later.
            let (t0, t1) = (e.t_start, e.t_end + 0.3);
            let taken = commands
                .iter()
                .filter(|(t, _, _)| (t0..t1).contains(t))
                .map(|(_, c, g)| (*c, g.as_deref().map(str::to_owned)))
                .collect();
            let demo = located
                .iter()
                .filter(|(t, _, _)| (t0..t1).contains(t))
                .map(|(t, p, s)| TrackPoint {
                    t: t - t0,
                    uv: area.uv(p),
                    weight: track_weight(s),
                })
                .collect();
            (e, taken, demo)
        })
        .collect()
}

/// Teaches an L and a circle on `config` from three demonstrations each.
fn taught(config: &NodeConfig, rate_hz: f64) -> NodeConfig {
    let mut episodes = Vec::new();
    for scale in [0.9, 1.0, 1.1] {
        episodes.push(stroke(&ell(scale, 1.0, 0.0, [0.0, 0.0]), 2.5, 0.12, 0.0));
    }
    for scale in [0.9, 1.0, 1.1] {
        episodes.push(stroke(&circle(scale, [0.0, 0.0]), 2.5, 0.12, 0.0));
    }
    let demos: Vec<Vec<TrackPoint>> = play(&scenario(7, rate_hz, episodes), config)
        .into_iter()
        .map(|(_, _, d)| d)
        .collect();
    let mut config = config.clone();
    for (name, demos) in [("ell", &demos[..3]), ("circle", &demos[3..])] {
        let setup = config.validate().unwrap();
        let t = teach(
            name,
            demos,
            &setup.recognition.templates,
            &config.recognition.stroke,
        )
        .unwrap_or_else(|e| panic!("teaching {name}: {e}"));
        eprintln!(
            "taught {name}: spread {:.3}, nearest {:?}",
            t.spread, t.nearest
        );
        config.recognition.stroke.taught.push(TaughtConfig {
            name: name.into(),
            path: t.template.path,
        });
    }
    config
}

#[test]
fn taught_gestures_are_recognised_on_new_strokes_without_confusion() {
    for (layout, base) in layouts() {
        for rate_hz in [250.0, 1000.0, 8000.0] {
            let config = taught(&base, rate_hz);
            let mut rng = Rng::seed(rate_hz as u64 + 3);
            let mut want = Vec::new();
            let mut episodes = Vec::new();
            for i in 0..90 {
                let scale = rng.uniform(0.8, 1.2);
                let at = [rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005)];
                let force = rng.uniform(1.0, 4.0);
                let speed = rng.uniform(0.06, 0.3);
                let wobble = rng.uniform(0.0, 0.002);
                let (name, path) = match i % 3 {
                    0 => {
                        let second = rng.uniform(0.8, 1.25);
                        let turn = rng.uniform(-10.0f64, 10.0).to_radians();
                        (Some("ell"), ell(scale, second, turn, at))
                    }
                    1 => (Some("circle"), circle(scale, at)),
                    _ => {
                        // A built-in stroke, up to 20 degrees off its axis.
                        let axis = [[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]][i / 3 % 4];
                        let a = rng.uniform(-20.0f64, 20.0).to_radians();
                        let len = rng.uniform(0.03, 0.05);
                        let d = [
                            (axis[0] * a.cos() - axis[1] * a.sin()) * len,
                            (axis[0] * a.sin() + axis[1] * a.cos()) * len,
                        ];
                        let from = [at[0] - d[0] / 2.0, at[1] - d[1] / 2.0];
                        (None, vec![from, [from[0] + d[0], from[1] + d[1]]])
                    }
                };
                want.push(name);
                episodes.push(stroke(&path, force, speed, wobble));
            }
            // Still presses on the gesture area: never a gesture (a press's
            // jitter makes a long path about a point).
            for _ in 0..15 {
                want.push(None);
                episodes.push(EpisodeSpec {
                    touch: VirtualTouch::Press(haptic_proto::touch::Press {
                        point_m: [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), TOP_Z],
                        direction: None,
                        force_n: rng.uniform(1.5, 4.0),
                        ramp_s: 0.1,
                        hold_s: rng.uniform(0.5, 3.0),
                        palm_radius_m: 0.0,
                        palm_points: haptic_proto::schema::Count(0),
                    }),
                    expect: None,
                });
            }
            let s = scenario(rate_hz as u64, rate_hz, episodes);
            let got = play(&s, &config);
            // The same strokes with no taught template: what the built-in
            // strokes were before.
            let before = play(&s, &base);
            let (mut right, mut total, mut builtin_right, mut builtins) = (0, 0, 0, 0);
            for ((want, (e, taken, _)), (_, untaught, _)) in want.iter().zip(&got).zip(&before) {
                match want {
                    Some(name) => {
                        total += 1;
                        match taken.as_slice() {
                            [(Command::Gesture, Some(g))] if g == name => right += 1,
                            [] => eprintln!(
                                "{layout} {rate_hz} Hz: {name} {} not recognised",
                                e.index
                            ),
                            other => panic!(
                                "{layout} {rate_hz} Hz: {name} {} confused with {other:?}",
                                e.index
                            ),
                        }
                    }
                    None => {
                        builtins += 1;
                        // (a built-in stroke or a press)
                        let commands: Vec<Command> = taken.iter().map(|(c, _)| *c).collect();
                        assert!(
                            !commands.contains(&Command::Gesture),
                            "{layout} {rate_hz} Hz: built-in stroke {} taken as {taken:?}",
                            e.index
                        );
                        assert!(
                            taken == untaught,
                            "{layout} {rate_hz} Hz: built-in stroke {} taken as {taken:?} with the taught templates, {untaught:?} without",
                            e.index
                        );
                        if commands == e.expected {
                            builtin_right += 1;
                        } else {
                            eprintln!(
                                "{layout} {rate_hz} Hz: stroke {} expected {:?}, got {commands:?}",
                                e.index, e.expected
                            );
                        }
                    }
                }
            }
            eprintln!(
                "{layout} {rate_hz} Hz: taught {right}/{total}, built-in strokes and presses {builtin_right}/{builtins}"
            );
            assert!(
                right * 100 >= total * 95,
                "{layout} {rate_hz} Hz: {right}/{total}"
            );
            assert!(
                builtin_right * 100 >= builtins * 95,
                "{layout} {rate_hz} Hz: {builtin_right}/{builtins}"
            );
        }
    }
}
