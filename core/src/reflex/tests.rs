//! The reflex is unconditional: a property test over the tare's states
//! (waiting, touched at start-up, provisional, a phantom suspected, ready,
//! a re-zero pending), the recognizer's (idle, onset, at the gesture area's
//! edge, a following pending or held, following, a stroke, a release hold,
//! a silent touch from before the tare), a configuration push (the bias
//! kept, or new sensors) and an orientation not known yet.
//!
//! Each case drives a pipeline into one of those states through the
//! simulated armor (0.02 N of noise, 0.3 N of bias per channel), then
//! strikes the shell: a slow overload (10 to 60 N/s, the force threshold's
//! case) or a fast rise (1.5 to 8 times the rate threshold), anywhere on
//! the shell, in any direction into it, on top of whatever is touching it.
//! The oracle is the reflex's own test on the true force the pipeline
//! measures (the same armor without noise, less the bias the pipeline
//! runs on): the pipeline's emergency must come within 2 samples of the
//! oracle's, never before the strike, and in the tared states within 2
//! samples of the true `|F|` passing `F_th` (plus 0.2 N of noise margin);
//! untared, within 2 samples of it passing `F_th` plus the provisional
//! bias's error, which stays within `tare.provisional_max_n` and the
//! sensors' own bias.

use super::*;
use crate::compensation::TareStatus;
use crate::config::NodeConfig;
use crate::pipeline::{Motion, Pipeline};
use crate::rng::Rng;
use crate::sim::scenario::Touch;
use crate::sim::{PointForce, SensorErrors, SimArmor};
use haptic_proto::touch::VirtualTouch;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};
use std::cell::RefCell;
use std::collections::BTreeSet;

/// A press (with the hand's tremor) starting at `t0`.
fn press(t0: f64, point: [f64; 3], force_n: f64, ramp_s: f64, hold_s: f64) -> (f64, VirtualTouch) {
    (
        t0,
        VirtualTouch::Press(haptic_proto::touch::Press {
            point_m: point,
            direction: None,
            force_n,
            ramp_s,
            hold_s,
            palm_radius_m: 0.0,
            palm_points: haptic_proto::schema::Count(5),
        }),
    )
}

const SIDE: [f64; 3] = [0.1, 0.0, 0.05];
const TOP_OFF_AREA: [f64; 3] = [0.06, 0.02, 0.107];
const AREA_EDGE: [f64; 3] = [0.035, 0.0, 0.107];

/// A touch that comes and goes at start-up: the tare is then confirmed.
fn confirm() -> (f64, VirtualTouch) {
    press(0.5, SIDE, 3.0, 0.05, 0.15)
}

/// How a case reaches its state.
#[derive(Debug, Clone)]
struct Prefix {
    name: &'static str,
    touches: Vec<(f64, VirtualTouch)>,
    /// A load nobody holds (no tremor): its force at a point, lifted off
    /// over 0.2 s from this time.
    steady: Option<(PointForce, f64)>,
    /// The strike starts within this span, s.
    strike: (f64, f64),
    /// A configuration push a few samples before the strike, keeping the
    /// tare (or new sensors: it starts over).
    push: Option<bool>,
    /// The orientation is unknown until this time (the armor is tilted 20
    /// degrees: the pipeline assumes the home orientation until then).
    posed_at: Option<f64>,
}

fn prefixes() -> Vec<Prefix> {
    let p = |name, touches, strike| Prefix {
        name,
        touches,
        steady: None,
        strike,
        push: None,
        posed_at: None,
    };
    vec![
        p("first samples", vec![], (0.0, 0.004)),
        p("waiting", vec![], (0.02, 0.25)),
        p(
            "a hand at start-up",
            vec![press(-0.5, TOP_OFF_AREA, 5.0, 0.05, 100.0)],
            (0.3, 1.5),
        ),
        p(
            "a hand at start-up, released",
            vec![press(-0.5, TOP_OFF_AREA, 5.0, 0.05, 1.4)],
            (1.0, 1.3),
        ),
        Prefix {
            steady: Some((
                PointForce {
                    point: Vec3::new(0.0, 0.03, 0.107),
                    force: Vec3::new(0.0, 0.0, -3.0),
                },
                0.8,
            )),
            ..p("a load at start-up, lifted", vec![], (0.9, 1.3))
        },
        p("tared", vec![], (0.45, 1.5)),
        p(
            "the first push",
            vec![press(0.6, SIDE, 6.0, 0.1, 1.0)],
            (0.62, 0.95),
        ),
        p(
            "following",
            vec![confirm(), press(1.2, SIDE, 6.0, 0.1, 1.5)],
            (1.35, 2.2),
        ),
        p(
            "a stroke",
            vec![
                confirm(),
                (
                    1.2,
                    VirtualTouch::stroke([-0.015, 0.0, 0.107], [0.02, 0.0, 0.107], 2.0),
                ),
            ],
            (1.2, 1.6),
        ),
        p(
            "the area's edge",
            vec![confirm(), press(1.2, AREA_EDGE, 2.0, 0.05, 0.6)],
            (1.2, 1.6),
        ),
        p(
            "a touch starting",
            vec![confirm(), press(1.2, SIDE, 6.0, 0.1, 0.5)],
            (1.2, 1.27),
        ),
        p("a release and its re-zero", vec![confirm()], (0.68, 0.9)),
        Prefix {
            push: Some(true),
            ..p("a configuration push", vec![confirm()], (0.9, 1.3))
        },
        Prefix {
            push: Some(false),
            ..p("new sensors pushed", vec![confirm()], (0.9, 1.3))
        },
        Prefix {
            posed_at: Some(5.0),
            ..p("no orientation yet", vec![], (0.05, 1.0))
        },
        Prefix {
            posed_at: Some(0.5),
            ..p("the first pose", vec![], (0.48, 0.56))
        },
    ]
}

/// What a case drew.
#[derive(Debug, Clone)]
struct Case {
    prefix: usize,
    rate_hz: f64,
    /// Where in the prefix's span the strike starts (0 to 1).
    at: f64,
    /// Fast (the rate threshold's case) or slow (the force threshold's).
    fast: bool,
    /// The strike's rise, as a multiple of the threshold it tests (fast)
    /// or in N/s (slow).
    rise: f64,
    point: usize,
    tilt: (f64, f64),
    /// Samples between a configuration push and the strike.
    push_lead: u32,
    seed: u64,
}

fn cases() -> impl Strategy<Value = Case> {
    (
        0..prefixes().len(),
        prop::sample::select(vec![250.0, 1000.0, 8000.0]),
        0.0..1.0f64,
        any::<bool>(),
        0.0..1.0f64,
        0..4usize,
        (0.0..0.5f64, 0.0..std::f64::consts::TAU),
        0..4u32,
        any::<u64>(),
    )
        .prop_map(
            |(prefix, rate_hz, at, fast, r, point, tilt, push_lead, seed)| Case {
                prefix,
                rate_hz,
                at,
                fast,
                rise: if fast { 1.5 + 6.5 * r } else { 10.0 + 50.0 * r },
                point,
                tilt,
                push_lead,
                seed,
            },
        )
}

/// Points the strike lands on, with their outward normals.
const STRIKE_AT: [([f64; 3], [f64; 3]); 4] = [
    ([0.0, 0.0, 0.107], [0.0, 0.0, 1.0]),
    ([0.1, 0.01, 0.06], [1.0, 0.0, 0.0]),
    ([-0.05, -0.0505, 0.05], [0.0, -1.0, 0.0]),
    ([-0.1, 0.02, 0.03], [-1.0, 0.0, 0.0]),
];

/// Above the force threshold by more than the noise, N.
const NOISE_MARGIN_N: f64 = 0.2;

/// What a case saw: the state at the strike, and the verdict.
#[derive(Debug)]
struct Seen {
    state: String,
    /// The pipeline's emergency, the oracle's, and the first sample whose
    /// true |F| is past the force bound.
    tripped: Option<usize>,
    oracle: Option<usize>,
    bound: Option<usize>,
}

fn run_case(c: &Case, coverage: &RefCell<BTreeSet<String>>) -> Result<(), TestCaseError> {
    let prefix = &prefixes()[c.prefix];
    let config = NodeConfig::default();
    let setup = config.validate().expect("the default configuration");
    let errors = SensorErrors {
        noise_n: 0.02,
        bias_n: 0.3,
        ..SensorErrors::default()
    };
    let layout = setup.solver.layout().clone();
    let shell = setup.shell.clone();
    let solver = setup.solver.clone();
    let mass = setup.mass;
    let mut armor = SimArmor::new(layout.clone(), mass, errors, c.seed);
    // The same armor without noise: the true force (its bias the same).
    let mut clean = SimArmor::new(
        layout,
        mass,
        SensorErrors {
            noise_n: 0.0,
            ..errors
        },
        c.seed,
    );
    let mut pipeline = Pipeline::new(setup.clone());
    let mut oracle = Reflex::new(&setup.recognition);
    let mut rng = Rng::seed(c.seed);
    let touches: Vec<(f64, Touch)> = prefix
        .touches
        .iter()
        .map(|(t0, v)| (*t0, Touch::resolve(v, &shell, &mut rng).expect("a touch")))
        .collect();
    let dt = 1.0 / c.rate_hz;
    let ts = prefix.strike.0 + c.at * (prefix.strike.1 - prefix.strike.0);
    let strike_k = (ts / dt).ceil() as usize;
    let (point, normal) = STRIKE_AT[c.point];
    // Into the shell, tilted from the inward normal.
    let inward = -Vec3::from(normal);
    let side = inward.cross(&Vec3::new(0.3, 0.5, 0.8)).normalize();
    let up = inward.cross(&side);
    let (tilt, turn) = c.tilt;
    let dir =
        (inward * tilt.cos() + (side * turn.cos() + up * turn.sin()) * tilt.sin()).normalize();
    let (f_th, df_th) = pipeline.reflex().thresholds();
    let rise = if c.fast { c.rise * df_th } else { c.rise };
    let tilted = Motion {
        gravity: nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), 0.35)
            * Motion::at_rest().gravity,
        ..Motion::at_rest()
    };
    let mut readings = vec![0.0; solver.channels()];
    let mut truth = vec![0.0; solver.channels()];
    let mut contacts = Vec::new();
    let mut seen = Seen {
        state: String::new(),
        tripped: None,
        oracle: None,
        bound: None,
    };
    let mut margin_n = 0.0f64;
    let end = strike_k + ((45.0 / rise + 0.3) / dt) as usize;
    for k in 0..end {
        let t = k as f64 * dt;
        let posed = prefix.posed_at.is_none_or(|at| t >= at);
        // The armor is tilted all along; the pipeline knows it once posed
        // (before, it assumes the home orientation).
        let physical = if prefix.posed_at.is_some() {
            tilted
        } else {
            Motion::at_rest()
        };
        let motion = if posed { physical } else { Motion::at_rest() };
        pipeline.set_learning(posed);
        if let Some(keep) = prefix.push
            && k + c.push_lead as usize == strike_k
        {
            let mut next = config.clone();
            next.recognition.contact_threshold_n = 0.6;
            if !keep {
                next.sensors.three_axis[0].position_m[0] += 0.001;
            }
            let mut p = Pipeline::new(next.validate().expect("pushed configuration"));
            p.adopt(&pipeline, keep);
            pipeline = p;
        }
        contacts.clear();
        for (t0, touch) in &touches {
            if t >= *t0 && t - t0 <= touch.duration() {
                touch.contacts(t - t0, &shell, &mut contacts);
            }
        }
        if let Some((f, lift)) = prefix.steady {
            let share = ((lift + 0.2 - t) / 0.2).clamp(0.0, 1.0);
            contacts.push(PointForce {
                point: f.point,
                force: f.force * (0.5 - 0.5 * (std::f64::consts::PI * share).cos()),
            });
        }
        if k >= strike_k {
            let f = (rise * (t - strike_k as f64 * dt)).min(45.0);
            contacts.push(PointForce {
                point: Vec3::from(point),
                force: dir * f,
            });
        }
        if k == strike_k {
            let (state, silent, releasing) = pipeline.recognizer().state();
            let tare = match pipeline.tare().status() {
                TareStatus::Waiting => "waiting",
                TareStatus::Touched { .. } => "touched",
                TareStatus::Provisional => "provisional",
                TareStatus::Ready => "ready",
            };
            seen.state = format!(
                "{}: tare {tare}, {state:?}{}{}{}",
                prefix.name,
                if silent { ", silent" } else { "" },
                if releasing { ", releasing" } else { "" },
                if pipeline.tare().phantom_suspected(t) {
                    ", phantom suspected"
                } else {
                    ""
                },
            );
            coverage.borrow_mut().insert(format!("tare {tare}"));
            coverage.borrow_mut().insert(format!("{state:?}"));
            for (flag, on) in [
                ("silent", silent),
                ("releasing", releasing),
                ("phantom", pipeline.tare().phantom_suspected(t)),
                ("unposed", !posed),
                ("pushed", prefix.push.is_some()),
            ] {
                if on {
                    coverage.borrow_mut().insert(flag.to_owned());
                }
            }
        }
        armor.readings(t, &contacts, &physical, &mut readings);
        clean.readings(t, &contacts, &physical, &mut truth);
        let before = pipeline.tare().bias().or(pipeline.provisional_bias());
        let out = pipeline.process(t, &readings, &motion);
        let bias = before
            .or(pipeline.provisional_bias())
            .or(pipeline.tare().bias())
            .unwrap_or_default();
        let load = mass.load(&motion.gravity, &motion.acceleration);
        let measured_clean = solver.wrench(&truth) - load - bias;
        if prefix.push.is_some() && k + c.push_lead as usize == strike_k {
            oracle.retune(pipeline.recognizer().params());
        }
        let verdict = oracle.check(t, measured_clean.force);
        let true_force: Vec3 = contacts.iter().map(|c| c.force).sum();
        let emergency = out
            .step
            .command
            .as_ref()
            .is_some_and(|c| c.command == haptic_proto::Command::EmergencyStop);
        if emergency && seen.tripped.is_none() {
            seen.tripped = Some(k);
            prop_assert!(
                k >= strike_k,
                "a false stop at {t:.4} s, before the strike at {ts:.4} s ({:?}; {})",
                out.step.command,
                seen.state
            );
        }
        if k >= strike_k {
            // The force's test with a margin for the noise (6 sigmas of
            // the fitted |F| at 0.02 N a channel): at 8 kHz a slow ramp
            // crosses the noise band over tens of samples.
            let over = verdict.trip == Some(haptic_proto::EmergencyCause::ForceRate)
                || verdict.fit.magnitude > f_th + NOISE_MARGIN_N;
            if over && seen.oracle.is_none() {
                seen.oracle = Some(k);
            }
            // How far the bias the stops run on is from the true one.
            let error = (measured_clean.force - true_force).norm();
            margin_n = margin_n.max(error);
            if seen.bound.is_none() && true_force.norm() > f_th + error + NOISE_MARGIN_N {
                seen.bound = Some(k);
            }
        }
        if seen.tripped.is_some() && seen.oracle.is_some() && seen.bound.is_some() {
            break;
        }
    }
    let tripped = seen
        .tripped
        .ok_or_else(|| TestCaseError::fail(format!("no emergency at all: {seen:?}, case {c:?}")))?;
    if let Some(o) = seen.oracle {
        prop_assert!(
            tripped <= o + 2,
            "{} samples after the reflex's own test on the true force: {seen:?}, case {c:?}",
            tripped - o
        );
    }
    if let Some(b) = seen.bound {
        prop_assert!(
            tripped <= b + 2,
            "{} samples after |F| passed the bound: {seen:?}, case {c:?}",
            tripped - b
        );
    }
    // The bias's error: the noise once tared (but for a load learned at
    // start-up, until it is lifted and cleared: the phantom); before,
    // within the provisional bound and the sensors' own bias (3 x 0.3 N x
    // sqrt(3)).
    let untared = !seen.state.contains("provisional") && !seen.state.contains("ready");
    let allowed = if untared {
        setup.tare.provisional_max_n + 1.6
    } else if let Some((load, _)) = prefix.steady {
        load.force.norm() + 0.1
    } else {
        0.1
    };
    prop_assert!(
        margin_n <= allowed,
        "the bias was {margin_n:.2} N off ({seen:?})"
    );
    Ok(())
}

#[test]
fn an_input_above_either_threshold_stops_within_2_samples_in_every_state() {
    let coverage = RefCell::new(BTreeSet::new());
    let mut runner = TestRunner::new(Config {
        cases: 400,
        rng_seed: RngSeed::Fixed(20261221),
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&cases(), |c| run_case(&c, &coverage));
    if let Err(e) = result {
        panic!("{e}");
    }
    let covered = coverage.into_inner();
    for want in [
        "tare waiting",
        "tare touched",
        "tare provisional",
        "tare ready",
        "Idle",
        "Onset",
        "Undecided",
        "FollowPending",
        "Following",
        "Gesture",
        "silent",
        "releasing",
        "phantom",
        "unposed",
        "pushed",
    ] {
        assert!(
            covered.contains(want),
            "no case struck in `{want}`: {covered:?}"
        );
    }
}
