//! Recognition through the whole pipeline, on simulated touches.

use crate::compensation::TareEvent;
use crate::config::NodeConfig;
use crate::math::{STANDARD_GRAVITY, Vec3, rotation_from_rpy};
use crate::pipeline::{Motion, Pipeline};
use crate::recognition::Decision;
use crate::rng::Rng;
use crate::sim::scenario::{Scenario, Truth};
use crate::sim::scenario::{Touch, VirtualTouch};
use crate::sim::{PointForce, SensorErrors, SimArmor};
use haptic_proto::{Command, EmergencyCause};

struct Run {
    truth: Truth,
    commands: Vec<(f64, Decision)>,
    contact_samples: usize,
}

fn run(scenario: &str) -> Run {
    let scenario = Scenario::from_toml(scenario, "test").unwrap();
    // The default configuration: the node measures the sensors' noise.
    let setup = NodeConfig::default().validate().unwrap();
    let sim = scenario.plan(&setup).unwrap();
    let mut pipeline = Pipeline::new(setup);
    let mut commands = Vec::new();
    let mut contact_samples = 0;
    let truth = sim.run(|t, r| {
        let out = pipeline.process(t, r, &Motion::at_rest());
        if out.step.phase.is_some() {
            contact_samples += 1;
        }
        if let Some(c) = out.step.command {
            commands.push((t, c));
        }
    });
    Run {
        truth,
        commands,
        contact_samples,
    }
}

fn names(run: &Run) -> Vec<Command> {
    run.commands.iter().map(|(_, c)| c.command).collect()
}

#[test]
fn a_minute_of_noise_never_trips_anything() {
    // No episodes: 60 s of untouched shell at the worst noise level.
    let r = run("lead_in_s = 60.0\n[sensors]\nnoise_n = 0.05\ngain_error = 0.02\nbias_n = 1.0\n");
    assert!(r.commands.is_empty(), "{:?}", r.commands);
    assert_eq!(r.contact_samples, 0);
    assert!(r.truth.samples >= 60_000);
}

#[test]
fn the_gentlest_slap_is_stopped_within_three_samples() {
    // 5 N over 20 ms has the slowest rising edge the corpus allows.
    let r = run(
        "[sensors]\nnoise_n = 0.05\n[[episode]]\nkind = \"slap\"\npoint_m = [0.05, 0.0, 0.107]\npeak_n = 5.0\nduration_s = 0.02\n",
    );
    assert_eq!(names(&r), vec![Command::EmergencyStop]);
    let (t, c) = r.commands[0].clone();
    assert_eq!(c.cause, Some(EmergencyCause::ForceRate));
    let delay = t - r.truth.episodes[0].t_start;
    assert!(
        delay <= 0.003 + 1e-9,
        "stopped {:.1} ms after onset",
        delay * 1e3
    );
    // The force was far below F_th: only the rate could catch it.
    assert!(c.force_norm_n < 5.0);
}

#[test]
fn a_slow_overload_is_stopped_on_force_before_35_newtons() {
    let r =
        run("[[episode]]\nkind = \"overload\"\npoint_m = [0.0, 0.0, 0.107]\nrate_n_per_s = 30.0\n");
    assert_eq!(names(&r), vec![Command::EmergencyStop]);
    let (t, c) = r.commands[0].clone();
    assert_eq!(c.cause, Some(EmergencyCause::Force));
    assert!(t < r.truth.episodes[0].t_over_35_n.unwrap());
    assert!(
        c.force_norm_n > 25.0 && c.force_norm_n < 27.0,
        "{}",
        c.force_norm_n
    );
}

#[test]
fn pushes_are_followed_in_their_direction_faster_when_harder() {
    let r = run(r#"
        [[episode]]
        kind = "press"
        point_m = [0.1, 0.0, 0.05]
        direction = [-1.0, 0.0, -0.2]
        force_n = 3.0
        [[episode]]
        kind = "press"
        point_m = [-0.1, 0.01, 0.06]
        force_n = 8.0
        [[episode]]
        kind = "press"
        point_m = [0.03, 0.0, 0.0]
        force_n = 4.0
        [[episode]]
        kind = "press"
        point_m = [0.07, 0.02, 0.107]
        force_n = 4.0
        "#);
    assert_eq!(
        names(&r),
        vec![
            Command::FollowLeft,
            Command::FollowRight,
            Command::FollowUp,
            Command::FollowDown
        ]
    );
    let left = r.commands[0].1.clone();
    assert_eq!(left.direction, Some(Vec3::new(-1.0, 0.0, 0.0)));
    assert!(left.speed_mps.unwrap() > 0.0);
}

#[test]
fn a_palm_push_is_followed_like_a_finger() {
    let r = run(r#"
        seed = 21
        [sensors]
        noise_n = 0.05
        [[episode]]
        kind = "press"
        point_m = [0.1, 0.0, 0.055]
        direction = [-1.0, 0.0, 0.0]
        force_n = 6.0
        hold_s = 1.5
        palm_radius_m = 0.04
        palm_points = 6
        "#);
    assert_eq!(names(&r), vec![Command::FollowLeft]);
}

#[test]
fn emergency_outranks_following_at_any_time() {
    let r = run(r#"
        [[episode]]
        kind = "overload"
        point_m = [0.1, 0.0, 0.05]
        direction = [-1.0, 0.0, 0.0]
        rate_n_per_s = 20.0
        "#);
    assert_eq!(names(&r), vec![Command::FollowLeft, Command::EmergencyStop]);
}

#[test]
fn strokes_in_the_area_are_gestures_and_outside_are_following() {
    let r = run(r#"
        [[episode]]
        kind = "stroke"
        from_m = [0.01, 0.0, 0.107]
        to_m = [-0.04, 0.0, 0.107]
        [[episode]]
        kind = "stroke"
        from_m = [0.0, 0.01, 0.107]
        to_m = [0.0, -0.03, 0.107]
        [[episode]]
        kind = "stroke"
        from_m = [0.06, 0.0, 0.107]
        to_m = [0.095, 0.0, 0.107]
        "#);
    assert_eq!(
        names(&r),
        vec![Command::MoveLeft, Command::GoForward, Command::FollowDown]
    );
    let s = r.commands[0].1.stroke.clone().unwrap();
    assert!((s.length_m - 0.05).abs() < 0.01, "{}", s.length_m);
}

#[test]
fn a_still_press_in_the_area_and_a_light_touch_mean_nothing() {
    let r = run(r#"
        [[episode]]
        kind = "press"
        point_m = [0.005, 0.0, 0.107]
        force_n = 4.0
        [[episode]]
        kind = "press"
        point_m = [0.1, 0.0, 0.05]
        force_n = 0.3
        "#);
    assert!(r.commands.is_empty(), "{:?}", r.commands);
}

#[test]
fn new_parameters_are_refused_during_a_touch() {
    let setup = NodeConfig::default().validate().unwrap();
    let mut rec = super::Recognizer::new(setup.recognition.clone());
    let mut reflex = crate::reflex::Reflex::new(&setup.recognition);
    let mut step = |rec: &mut super::Recognizer, t: f64, f: Vec3| {
        let est = crate::contact::ContactEstimate {
            force: f,
            located: None,
            flags: Default::default(),
        };
        let verdict = reflex.check(t, f);
        rec.step(t, &est, &verdict);
    };
    for i in 0..20 {
        step(&mut rec, i as f64 * 1e-3, Vec3::new(0.0, 0.0, -2.0));
    }
    assert!(rec.in_touch());
    assert!(!rec.set_params(setup.recognition.clone()));
    for i in 20..60 {
        step(&mut rec, i as f64 * 1e-3, Vec3::zeros());
    }
    assert!(!rec.in_touch());
    assert!(rec.set_params(setup.recognition));
}

/// Tilting the armor changes how its weight loads the sensors; with the
/// orientation passed in, the pipeline must see no contact. Without it (the
/// control) the same tilt reads as a touch.
#[test]
fn a_tilting_accelerating_arm_makes_no_phantom_contact() {
    let setup = NodeConfig::default().validate().unwrap();
    let errors = SensorErrors {
        noise_n: 0.02,
        bias_n: 0.5,
        ..SensorErrors::default()
    };
    let mut sim = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, 4);
    let mut compensated = Pipeline::new(setup.clone());
    let mut control = Pipeline::new(setup);
    let mut readings = vec![0.0; 9];
    let (mut phantom, mut control_contacts) = (0, 0);
    for k in 0..6000 {
        let t = k as f64 * 1e-3;
        // Still for 0.5 s, then tilt up to 40 degrees about x and y while
        // accelerating at up to 3 m/s^2.
        let s = ((t - 0.5).max(0.0) * 1.5).min(1.0);
        let r = rotation_from_rpy([0.7 * s * (2.0 * t).sin(), 0.5 * s, 0.0]);
        let gravity = r.transpose() * Vec3::new(0.0, 0.0, -STANDARD_GRAVITY);
        let acceleration = Vec3::new(3.0 * s * (3.0 * t).sin(), 0.0, 2.0 * s * (5.0 * t).cos());
        let motion = Motion {
            gravity,
            acceleration,
        };
        sim.readings(t, &[], &motion, &mut readings);
        if compensated
            .process(t, &readings, &motion)
            .step
            .phase
            .is_some()
        {
            phantom += 1;
        }
        if control
            .process(t, &readings, &Motion::at_rest())
            .step
            .phase
            .is_some()
        {
            control_contacts += 1;
        }
    }
    assert_eq!(phantom, 0);
    assert!(
        control_contacts > 1000,
        "the control must see the tilt: {control_contacts}"
    );
}

/// What [`start_under`] saw: the tare's events and the commands, with
/// their times, the largest |F| of the untouched shell at the end, and the
/// pipeline.
type StartUnder = (Vec<(f64, TareEvent)>, Vec<(f64, Decision)>, f64, Pipeline);

/// Plays `load` (point forces at a time) on the default armor from the
/// first sample for 4 s, with a slap on the top at 3.0 s; returns the
/// tare's events, the commands, and the largest |F| the untouched shell
/// read between 3.4 and 4 s.
fn start_under(load: impl Fn(f64, &mut Vec<PointForce>)) -> StartUnder {
    let setup = NodeConfig::default().validate().unwrap();
    let errors = SensorErrors {
        noise_n: 0.02,
        bias_n: 0.3,
        ..SensorErrors::default()
    };
    let shell = setup.shell.clone();
    let slap = Touch::resolve(
        &VirtualTouch::Slap(haptic_proto::touch::Slap {
            point_m: [0.0, 0.0, 0.107],
            direction: None,
            peak_n: 10.0,
            duration_s: 0.012,
        }),
        &shell,
        &mut Rng::seed(1),
    )
    .unwrap();
    let mut sim = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, 8);
    let mut p = Pipeline::new(setup);
    let (mut events, mut commands, mut idle) = (Vec::new(), Vec::new(), 0.0f64);
    let mut readings = vec![0.0; 9];
    let mut contacts = Vec::new();
    for k in 0..4000 {
        let t = k as f64 * 1e-3;
        contacts.clear();
        load(t, &mut contacts);
        slap.contacts(t - 3.0, &shell, &mut contacts);
        sim.readings(t, &contacts, &Motion::at_rest(), &mut readings);
        let o = p.process(t, &readings, &Motion::at_rest());
        events.extend(o.tare_event.map(|e| (t, e)));
        commands.extend(o.step.command.map(|c| (t, c)));
        if t > 3.4 {
            idle = idle.max(o.external.force.norm());
        }
    }
    (events, commands, idle, p)
}

#[test]
fn a_hand_on_the_shell_at_start_up_holds_the_tare_until_it_is_released() {
    // A person's press (with tremor) from the first sample, released at 2 s.
    let press = Touch::resolve(
        &VirtualTouch::Press(haptic_proto::touch::Press {
            point_m: [0.1, 0.0, 0.05],
            direction: None,
            force_n: 3.0,
            ramp_s: 0.05,
            hold_s: 1.9,
            palm_radius_m: 0.0,
            palm_points: haptic_proto::schema::Count(0),
        }),
        &NodeConfig::default().validate().unwrap().shell,
        &mut Rng::seed(1),
    )
    .unwrap();
    let shell = NodeConfig::default().validate().unwrap().shell;
    let (events, commands, idle, p) = start_under(|t, out| press.contacts(t, &shell, out));
    let (learned_at, first) = events[0];
    assert_eq!(first, TareEvent::Learned);
    assert!(
        (2.0..2.6).contains(&learned_at),
        "tared at {learned_at} s: {events:?}"
    );
    // Nothing was recognised before, the slap after is, and the shell
    // reads nothing once untouched.
    assert_eq!(commands.len(), 1, "{commands:?}");
    assert_eq!(commands[0].1.command, Command::EmergencyStop);
    assert!(idle < 0.3, "{idle} N");
    assert!(p.tare().is_ready());
}

#[test]
fn a_steady_load_learned_at_start_up_is_cleared_once_released() {
    // A load nobody holds (no tremor: an object, a perfectly steady lean)
    // is quiet, and the start-up tare learns it; lifted off over 60 ms at
    // 2.0 s, it reads as a touch of -3 N that the provisional tare clears.
    let (events, commands, idle, p) = start_under(|t, out| {
        let left = ((2.06 - t) / 0.06).clamp(0.0, 1.0);
        if left > 0.0 {
            out.push(PointForce {
                point: Vec3::new(0.1, 0.0, 0.05),
                force: Vec3::new(-3.0 * left, 0.0, 0.0),
            })
        }
    });
    assert_eq!(events[0].1, TareEvent::Learned);
    let (cleared_at, cleared) = events
        .iter()
        .copied()
        .find(|(_, e)| matches!(e, TareEvent::PhantomCleared { .. }))
        .expect("the phantom is cleared");
    assert!(
        (2.0..3.0).contains(&cleared_at),
        "cleared at {cleared_at} s"
    );
    let TareEvent::PhantomCleared { moved_n } = cleared else {
        unreachable!()
    };
    assert!((moved_n - 3.0).abs() < 0.1, "{moved_n}");
    // The phantom is neither followed (following is held while the tare
    // suspects it) nor stopped for; the slap after it is, and the
    // untouched shell reads nothing.
    assert!(
        commands.iter().all(|(t, _)| *t >= 3.0),
        "the phantom was acted on: {commands:?}"
    );
    let stops: Vec<f64> = commands
        .iter()
        .filter(|(_, c)| c.command == Command::EmergencyStop)
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(stops.len(), 1, "{commands:?}");
    assert!(stops[0] >= 3.0, "{commands:?}");
    assert!(
        commands
            .iter()
            .all(|(t, _)| *t < cleared_at + 0.05 || *t >= 3.0),
        "{commands:?}"
    );
    assert!(idle < 0.3, "{idle} N");
    assert!(p.tare().is_ready());
}

#[test]
fn the_first_push_after_start_up_is_followed_after_its_tremor_shows() {
    // Under the provisional start-up tare, a push is held until its
    // tremor shows (the second window of it): a real hand's first push is
    // followed a little later than the next ones, never lost.
    let shell = NodeConfig::default().validate().unwrap().shell;
    let push = Touch::resolve(
        &VirtualTouch::Press(haptic_proto::touch::Press {
            point_m: [0.1, 0.0, 0.05],
            direction: None,
            force_n: 3.0,
            ramp_s: 0.1,
            hold_s: 1.0,
            palm_radius_m: 0.0,
            palm_points: haptic_proto::schema::Count(0),
        }),
        &shell,
        &mut Rng::seed(2),
    )
    .unwrap();
    let (_, commands, _, p) = start_under(|t, out| push.contacts(t - 1.0, &shell, out));
    let (t, c) = commands
        .iter()
        .find(|(_, c)| c.command != Command::EmergencyStop)
        .expect("the push is followed");
    assert_eq!(c.command, Command::FollowLeft);
    eprintln!(
        "first push followed {:.0} ms after it began",
        (t - 1.0) * 1e3
    );
    assert!(*t - 1.0 < 0.35, "followed {:.3} s after it began", t - 1.0);
    assert!(
        p.tare().is_ready(),
        "the push, come and gone, confirms the tare"
    );
}

#[test]
fn presses_of_3_n_and_more_at_start_up_are_seen_as_touches() {
    // 30 placements on the right face at 3, 4 and 5 N: none is tared
    // while pressed (a 2 N press's tremor, 0.03 N, is near the summed
    // sensors' 0.035 N of noise: a few of those are tared, and cleared
    // as phantoms after the release).
    let shell = NodeConfig::default().validate().unwrap().shell;
    for k in 0..30 {
        let z = 0.02 + 0.002 * k as f64;
        let force_n = 3.0 + (k % 3) as f64;
        let press = Touch::resolve(
            &VirtualTouch::Press(haptic_proto::touch::Press {
                point_m: [0.1, 0.0, z],
                direction: None,
                force_n,
                ramp_s: 0.05,
                hold_s: 1.9,
                palm_radius_m: 0.0,
                palm_points: haptic_proto::schema::Count(0),
            }),
            &shell,
            &mut Rng::seed(1),
        )
        .unwrap();
        let (events, ..) = start_under(|t, out| press.contacts(t, &shell, out));
        assert!(
            events[0].0 >= 2.0,
            "{force_n} N at z {z}: tared at {} s",
            events[0].0
        );
    }
}

/// Touches whose start lies at the gesture area's edge (radius 35 mm on
/// the top face, centred at the origin), each decided on more evidence.
#[test]
fn a_start_at_the_areas_edge_is_decided_by_whether_it_slides() {
    // Sensors with 2 % gain error; one touch per run.
    let edge = |episode: &str| {
        run(&format!(
            "[sensors]\nnoise_n = 0.02\ngain_error = 0.02\n[[episode]]\n{episode}"
        ))
    };
    let press = |point: &str, extra: &str| {
        edge(&format!(
            "kind = \"press\"\npoint_m = {point}\ndirection = [0.0, 0.0, -1.0]\n{extra}"
        ))
    };
    // A 1 N stroke from 2 mm inside the edge towards -x: it slides, a stroke.
    let r = edge(
        "kind = \"stroke\"\nfrom_m = [0.033, 0.0, 0.107]\nto_m = [-0.012, 0.0, 0.107]\nforce_n = 1.0\n",
    );
    assert_eq!(names(&r), vec![Command::MoveLeft]);
    let margin = r.commands[0].1.area_margin.expect("a margin");
    assert!(margin.0 > -0.004 && margin.0 < 0.006, "{margin:?}");
    // A 1.7 N push 3 mm outside the edge that stays put: following, decided
    // by its averaged point once 0.35 s have passed.
    let r = press("[0.038, 0.0, 0.107]", "force_n = 1.7");
    assert_eq!(names(&r), vec![Command::FollowDown]);
    let (t, c) = r.commands[0].clone();
    let margin = c.area_margin.expect("a margin");
    assert!(margin.0 < 0.0, "{margin:?}");
    let waited = t - r.truth.episodes[0].t_start;
    assert!(
        waited >= 0.3,
        "decided after {waited} s, before the evidence"
    );
    // A still press 3 mm inside: nothing.
    let r = press("[0.032, 0.0, 0.107]", "force_n = 1.7");
    assert_eq!(names(&r), vec![]);
    // A tap 2 mm inside the edge, over before the evidence is in: its
    // averaged point is inside, and it did not slide, so nothing.
    let r = press(
        "[0.0, 0.033, 0.107]",
        "force_n = 2.0\nramp_s = 0.03\nhold_s = 0.05",
    );
    assert_eq!(names(&r), vec![]);
}
