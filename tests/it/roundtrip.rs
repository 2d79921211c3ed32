//! Random contacts on every face, with random inward forces, turned into
//! sensor loads by the simulator's load-sharing model and located again.

use crate::support::default_setup;
use haptic_core::config::NodeConfig;
use haptic_core::contact::ContactEstimator;
use haptic_core::math::Vec3;
use haptic_core::pipeline::{Motion, Pipeline};
use haptic_core::rng::Rng;
use haptic_core::sensors::{Wrench, WrenchSolver};
use haptic_core::shell::Shell;
use haptic_core::sim::{PointForce, SensorErrors, SimArmor};

/// A random point on `surface` and a random force pushing into it at
/// least 30 degrees from tangent.
fn contact_on(shell: &Shell, surface: usize, rng: &mut Rng) -> Option<(Vec3, Vec3)> {
    for _ in 0..10_000 {
        let dir = rng.unit_vector();
        let hit = shell.clip_line(&shell.interior(), &dir)?;
        if hit.exit_surface != surface {
            continue;
        }
        let p = shell.interior() + dir * hit.exit_s;
        // Keep clear of edges, where the entry surface is a coin toss.
        let others_clear = shell
            .surfaces()
            .iter()
            .enumerate()
            .all(|(k, s)| k == surface || s.signed_distance(&p) < -0.003);
        if !others_clear {
            continue;
        }
        let n = shell.surfaces()[surface].outward_normal(&p);
        let f = -n + rng.unit_vector() * rng.uniform(0.0, 0.8);
        if f.normalize().dot(&-n) < 0.5 {
            continue;
        }
        return Some((p, f.normalize() * rng.uniform(0.5, 20.0)));
    }
    None
}

fn check_layout(text: &str, per_surface: usize, seed: u64) {
    let setup = NodeConfig::from_toml(text, "test")
        .unwrap()
        .validate()
        .unwrap();
    let errors = SensorErrors {
        noise_n: 0.0,
        bias_n: 0.0,
        ..SensorErrors::default()
    };
    let sim = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, seed);
    let solver = WrenchSolver::new(setup.solver.layout().clone());
    let est = ContactEstimator::new(
        setup.shell.clone(),
        setup.contact,
        *solver.noise_covariance(),
    );
    let mut rng = Rng::seed(seed);
    let mut readings = vec![0.0; sim.channels()];
    for surface in 0..setup.shell.surfaces().len() {
        for _ in 0..per_surface {
            let (p, f) =
                contact_on(&setup.shell, surface, &mut rng).expect("a point on every surface");
            sim.clean_readings(&Wrench::of_force_at(f, p), &mut readings);
            let e = est.estimate(&solver.wrench(&readings));
            let loc = e.located.expect("located");
            assert!(
                (loc.position - p).norm() < 1e-7,
                "surface {surface}: {:?} vs {p:?}",
                loc.position
            );
            assert_eq!(loc.surface, surface);
            assert!((e.force - f).norm() < 1e-9);
            assert!(e.flags.is_empty(), "{:?}", e.flags);
        }
    }
}

#[test]
fn every_face_of_the_default_armor_gives_back_point_and_force() {
    check_layout("", 300, 1);
}

#[test]
fn a_curved_shell_on_a_six_axis_sensor_gives_back_point_and_force() {
    // The shipped curved-shell example, carried by a turned six-axis sensor.
    let text =
        std::fs::read_to_string(crate::support::root().join("config/curved-shell.toml")).unwrap();
    let text = format!(
        "{text}\n[sensors]\nthree_axis = []\n[sensors.six_axis]\nposition_m = [0.0, 0.0, -0.04]\nrotation_rpy_rad = [0.0, 0.0, 0.4]\ntorque_noise_nm = 0.002\n"
    );
    check_layout(&text, 200, 2);
}

#[test]
fn four_turned_three_axis_sensors_give_back_point_and_force() {
    let text = r#"
        [[sensors.three_axis]]
        position_m = [0.08, 0.04, 0.0]
        rotation_rpy_rad = [0.0, 0.0, 0.785]
        [[sensors.three_axis]]
        position_m = [-0.08, 0.04, 0.0]
        rotation_rpy_rad = [0.1, 0.0, 2.3]
        [[sensors.three_axis]]
        position_m = [-0.08, -0.04, 0.0]
        rotation_rpy_rad = [0.0, -0.1, -2.3]
        [[sensors.three_axis]]
        position_m = [0.08, -0.04, 0.0]
        rotation_rpy_rad = [0.0, 0.0, -0.785]
    "#;
    check_layout(text, 200, 3);
}

/// The same through the whole pipeline, with the shell's weight and
/// biases on the sensors: the tare removes them.
#[test]
fn the_pipeline_gives_back_point_and_force_after_the_tare() {
    let setup = default_setup();
    let errors = SensorErrors {
        noise_n: 0.0,
        bias_n: 0.8,
        ..SensorErrors::default()
    };
    let mut sim = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, 5);
    let shell = setup.shell.clone();
    let mut pipeline = Pipeline::new(setup);
    let mut rng = Rng::seed(5);
    let mut readings = vec![0.0; 9];
    let motion = Motion::at_rest();
    let mut t = 0.0;
    for _ in 0..500 {
        sim.readings(t, &[], &motion, &mut readings);
        pipeline.process(t, &readings, &motion);
        t += 1e-3;
    }
    assert!(pipeline.tare().is_ready());
    for k in 0..300 {
        let surface = k % shell.surfaces().len();
        let (p, f) = contact_on(&shell, surface, &mut rng).unwrap();
        sim.readings(
            t,
            &[PointForce { point: p, force: f }],
            &motion,
            &mut readings,
        );
        let out = pipeline.process(t, &readings, &motion);
        t += 1e-3;
        let loc = out.contact.located.unwrap();
        assert!((loc.position - p).norm() < 1e-7);
        assert!((out.external.force - f).norm() < 1e-9);
    }
}
