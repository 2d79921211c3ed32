//! Contact accuracy on presses at 9 top and 9 side points, as in the
//! paper's Table I (11, 24 and 7 mm mean error in x, y, z on hardware).
//!
//! Each press is held; its estimate is the inverse-variance weighted mean of
//! the located points during the hold, as a person reading Fig. 8 would take
//! it. Targets: at 3 N, mean error per axis at most 0.5 mm with
//! 0.02 N noise and no calibration error, at most 2 mm with 3 % gain error
//! (1-sigma per channel). The per-sample 1-sigma must cover the true
//! coordinate about 68 % of the time. With the sensors drifting (0.25 N a
//! minute per channel) and presses following each other with 0.6 s
//! pauses, at most 1 mm, at every sample rate and on every sensor layout.

use crate::support::scoring::{layouts, setup_for, simulate_and_run_on};
use haptic_core::calibration::{self, Calibration, Plan, Simulated};
use haptic_core::config::NodeConfig;
use haptic_core::math::Vec3;
use haptic_core::sim::SensorErrors;
use haptic_core::sim::scenario::{EpisodeSpec, Scenario, VirtualTouch};

/// The 18 points: a 3x3 grid on the top face and one on the front face
/// (towards the person), with the force pushing straight in.
fn points() -> Vec<([f64; 3], [f64; 3])> {
    let mut out = Vec::new();
    for x in [-0.06, 0.0, 0.06] {
        for y in [-0.03, 0.0, 0.03] {
            out.push(([x, y, 0.107], [0.0, 0.0, -1.0]));
        }
    }
    for x in [-0.06, 0.0, 0.06] {
        for z in [0.025, 0.055, 0.085] {
            out.push(([x, -0.0505, z], [0.0, 1.0, 0.0]));
        }
    }
    out
}

struct Accuracy {
    /// Mean absolute error per axis over the presses, m.
    mean_error: Vec3,
    /// Share of per-sample coordinates within their 1-sigma (axes with a
    /// non-zero sigma only).
    coverage: f64,
}

/// How a measurement is taken.
struct Session {
    config: NodeConfig,
    rate_hz: f64,
    gap_s: f64,
    /// Times round the 18 points.
    rounds: usize,
    calibration: Option<Calibration>,
}

impl Default for Session {
    fn default() -> Self {
        Session {
            config: NodeConfig::default(),
            rate_hz: 1000.0,
            gap_s: 0.3,
            rounds: 1,
            calibration: None,
        }
    }
}

fn measure(force_n: f64, errors: SensorErrors, seed: u64) -> Accuracy {
    measure_in(&Session::default(), force_n, errors, seed)
}

fn measure_in(session: &Session, force_n: f64, errors: SensorErrors, seed: u64) -> Accuracy {
    let pts: Vec<_> = (0..session.rounds).flat_map(|_| points()).collect();
    let scenario = Scenario {
        seed,
        rate_hz: session.rate_hz,
        lead_in_s: 0.5,
        gap_s: session.gap_s,
        sensors: errors,
        jitter: if session.rate_hz == 1000.0 { 0.0 } else { 0.2 },
        missing: if session.rate_hz == 1000.0 { 0.0 } else { 0.01 },
        episodes: pts
            .iter()
            .map(|(p, d)| EpisodeSpec {
                touch: VirtualTouch::Press(haptic_proto::touch::Press {
                    point_m: *p,
                    direction: Some(*d),
                    force_n,
                    ramp_s: 0.1,
                    hold_s: 0.5,
                    palm_radius_m: 0.0,
                    palm_points: haptic_proto::schema::Count(0),
                }),
                expect: None,
            })
            .collect(),
        batches: Vec::new(),
    };
    let mut samples = Vec::new();
    let mut setup = setup_for(&session.config);
    if let Some(c) = &session.calibration {
        c.apply(&mut setup).unwrap();
    }
    let truth = simulate_and_run_on(&scenario, setup, |t, out| {
        if let Some(l) = out.contact.located {
            samples.push((t, l.position, l.sigma));
        }
    });
    let (mut err_sum, mut inside, mut counted) = (Vec3::zeros(), 0usize, 0usize);
    for e in &truth.episodes {
        let [h0, h1] = e.hold.unwrap();
        let truth_p = Vec3::from(e.point_m);
        let (mut wsum, mut psum) = (0.0, Vec3::zeros());
        for (_, p, s) in samples.iter().filter(|(t, _, _)| *t >= h0 && *t <= h1) {
            let w = 1.0 / (s.norm_squared() + 1e-12);
            wsum += w;
            psum += p * w;
            for axis in 0..3 {
                if s[axis] > 1e-6 {
                    counted += 1;
                    inside += usize::from((p[axis] - truth_p[axis]).abs() <= s[axis]);
                }
            }
        }
        assert!(wsum > 0.0, "press {} was never located", e.index);
        err_sum += (psum / wsum - truth_p).abs();
    }
    Accuracy {
        mean_error: err_sum / truth.episodes.len() as f64,
        coverage: inside as f64 / counted as f64,
    }
}

fn noise_only() -> SensorErrors {
    SensorErrors {
        noise_n: 0.02,
        bias_n: 0.3,
        gain_error: 0.0,
        cross_talk: 0.0,
        ..SensorErrors::default()
    }
}

fn mm(v: Vec3) -> String {
    format!(
        "x {:.3} y {:.3} z {:.3} mm",
        v.x * 1e3,
        v.y * 1e3,
        v.z * 1e3
    )
}

#[test]
fn presses_are_located_within_half_a_millimetre() {
    for force in [1.0, 3.0, 10.0] {
        let a = measure(force, noise_only(), 31);
        eprintln!(
            "noise 0.02 N, {force:>4} N: mean error {}, 1-sigma coverage {:.1} %",
            mm(a.mean_error),
            a.coverage * 100.0
        );
        if force >= 3.0 {
            assert!(
                a.mean_error.max() <= 0.0005,
                "{force} N: {}",
                mm(a.mean_error)
            );
        }
        assert!(
            (0.63..=0.73).contains(&a.coverage),
            "{force} N: 1-sigma covers {:.3}",
            a.coverage
        );
    }
}

#[test]
fn presses_are_located_within_two_millimetres_with_gain_error() {
    let errors = SensorErrors {
        gain_error: 0.03,
        ..noise_only()
    };
    // Several draws of the sensors' gains: the figure must hold for each.
    for seed in [41, 42, 43] {
        for force in [1.0, 3.0, 10.0] {
            let a = measure(force, errors, seed);
            eprintln!(
                "gain error 3 %, seed {seed}, {force:>4} N: mean error {}",
                mm(a.mean_error)
            );
            if force >= 3.0 {
                assert!(
                    a.mean_error.max() <= 0.002,
                    "{force} N: {}",
                    mm(a.mean_error)
                );
            }
        }
    }
}

#[test]
fn presses_are_located_within_a_millimetre_while_the_sensors_drift() {
    let errors = SensorErrors {
        noise_n: 0.02,
        bias_n: 0.5,
        gain_error: 0.0,
        cross_talk: 0.0,
        drift_n_per_s: 0.25 / 60.0,
        ..SensorErrors::default()
    };
    let mut worst: f64 = 0.0;
    for (layout, config) in layouts() {
        for rate_hz in [250.0, 1000.0, 8000.0] {
            // Four rounds of the 18 points: about 80 s, the channels
            // drift by about 0.3 N each. (Without the re-zero after each
            // touch the error reaches 3 mm.)
            let session = Session {
                config: config.clone(),
                rate_hz,
                gap_s: 0.6,
                rounds: 4,
                calibration: None,
            };
            let a = measure_in(&session, 3.0, errors, 51);
            eprintln!(
                "drift 0.25 N/min, {layout} at {rate_hz} Hz, 3 N: mean error {}",
                mm(a.mean_error)
            );
            worst = worst.max(a.mean_error.max());
        }
    }
    assert!(worst <= 0.001, "worst mean error {:.2} mm", worst * 1e3);
}

/// The calibration `haptic-node calibrate` fits from the default plan's
/// session, simulated on the armor a scenario of `seed` simulates (the
/// same sensors, with their errors unknown to the fit).
fn calibrate(errors: SensorErrors, seed: u64) -> Calibration {
    let setup = NodeConfig::default().validate().unwrap();
    let path = crate::support::root().join("config/calibration-plan.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut plan = Plan::from_toml(&text, &path.display().to_string()).unwrap();
    plan.simulate = Some(Simulated {
        // The same sensors, and so the same errors, as the scenario's.
        seed: Scenario {
            seed,
            ..Scenario::from_toml("", "seed").unwrap()
        }
        .armor_seed(),
        sensors: errors,
        rate_hz: 1000.0,
    });
    let mut rows = Vec::new();
    calibration::simulate(&plan, &setup, |t, r| rows.push((t, r.to_vec()))).unwrap();
    calibration::fit(&plan, &setup, rows.iter().map(|(t, r)| (*t, r.as_slice())))
        .unwrap()
        .calibration
}

#[test]
fn calibrated_sensors_locate_presses_within_a_third_of_a_millimetre() {
    let errors = SensorErrors {
        gain_error: 0.03,
        cross_talk: 0.01,
        ..noise_only()
    };
    for seed in [61, 62, 63] {
        let raw = measure(3.0, errors, seed);
        let session = Session {
            calibration: Some(calibrate(errors, seed)),
            ..Session::default()
        };
        let calibrated = measure_in(&session, 3.0, errors, seed);
        eprintln!(
            "3 % gain error, 1 % cross-talk, seed {seed}, 3 N: mean error {} uncalibrated, {} calibrated",
            mm(raw.mean_error),
            mm(calibrated.mean_error)
        );
        assert!(
            calibrated.mean_error.max() <= 0.0003,
            "seed {seed}: {}",
            mm(calibrated.mean_error)
        );
    }
}
