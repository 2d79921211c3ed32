//! The simulated haptic armor: external point forces on the shell to the
//! readings its sensors would give.
//!
//! Physics, in order:
//! 1. The external wrench is the sum of the point forces' wrenches, plus the
//!    shell's effective weight `m (g - a)` at its centre of mass.
//! 2. Load sharing: the shell is rigid and each sensor a linear spring
//!    (stiffer along its own z axis than across it, by
//!    `shear_stiffness_ratio`). The shell settles at the small displacement
//!    `(u, theta)` where the springs' forces `K_i (u + theta x p_i)` balance
//!    the wrench — six equations, six unknowns — so the loads are always
//!    equilibrium-consistent, whatever the number of sensors. A six-axis
//!    sensor carries the whole wrench.
//! 3. Sensor errors per channel block: gain error and cross-talk (a matrix
//!    `I + G + C` on each sensor's three axes), a constant bias, a linear
//!    drift and white Gaussian noise.
//!
//! This is a faithful quasi-static model of the paper's armor: it neglects
//! the shell's own vibration modes (hundreds of hertz for a 3 mm acrylic
//! shell on stiff sensors) and the sensors' bandwidth.

pub mod scenario;

use crate::compensation::ShellMass;
use crate::math::{Mat3, Mat6, Vec3, skew};
use crate::pipeline::Motion;
use crate::rng::Rng;
use crate::sensors::{SensorLayout, Wrench};
use serde::{Deserialize, Serialize};

/// How the simulated sensors err.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorErrors {
    /// White noise, 1-sigma per channel, N (N m for six-axis torques: scaled by 0.05 m).
    pub noise_n: f64,
    /// Constant bias, 1-sigma per channel, N.
    pub bias_n: f64,
    /// Gain error, 1-sigma relative, per channel.
    pub gain_error: f64,
    /// Cross-talk between a sensor's axes, 1-sigma relative.
    pub cross_talk: f64,
    /// Bias drift, 1-sigma per channel, N/s.
    pub drift_n_per_s: f64,
    /// Shear over axial stiffness of the mounts (load sharing only).
    pub shear_stiffness_ratio: f64,
    /// The channels' noise differs by this factor from the quietest to the
    /// noisiest (each channel `noise_n` times a factor from
    /// `spread^-1/2` to `spread^1/2`, evenly spaced in ratio, shuffled); 1:
    /// every channel alike.
    pub noise_spread: f64,
}

impl Default for SensorErrors {
    fn default() -> Self {
        SensorErrors {
            noise_n: 0.02,
            bias_n: 0.3,
            gain_error: 0.0,
            cross_talk: 0.0,
            drift_n_per_s: 0.0,
            shear_stiffness_ratio: 0.5,
            noise_spread: 1.0,
        }
    }
}

/// One external point force on the shell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointForce {
    pub point: Vec3,
    pub force: Vec3,
}

/// Drawn, per-channel error parameters.
#[derive(Debug, Clone)]
struct DrawnErrors {
    /// Per three-channel block: the gain/cross-talk matrix.
    mix: Vec<Mat3>,
    bias: Vec<f64>,
    drift: Vec<f64>,
    noise: Vec<f64>,
}

/// The simulated armor.
#[derive(Debug, Clone)]
pub struct SimArmor {
    layout: SensorLayout,
    mass: ShellMass,
    /// For a three-axis layout: per sensor, the 3x6 map from the wrench to
    /// its load in its own frame.
    shares: Vec<nalgebra::Matrix3x6<f64>>,
    errors: DrawnErrors,
    rng: Rng,
    clean: Vec<f64>,
}

impl SimArmor {
    /// A simulated armor for a sensor layout; `seed` draws the sensors'
    /// errors and their noise.
    pub fn new(layout: SensorLayout, mass: ShellMass, errors: SensorErrors, seed: u64) -> SimArmor {
        let mut rng = Rng::seed(seed);
        let shares = match &layout {
            SensorLayout::ThreeAxis { sensors, .. } => {
                let ratio = errors.shear_stiffness_ratio.max(1e-3);
                let ks: Vec<Mat3> = sensors
                    .iter()
                    .map(|m| {
                        m.rotation
                            * Mat3::from_diagonal(&Vec3::new(ratio, ratio, 1.0))
                            * m.rotation.transpose()
                    })
                    .collect();
                // H x = w with x = (u, theta): the springs' total wrench.
                let mut h = Mat6::zeros();
                let mut maps = Vec::new();
                for (m, k) in sensors.iter().zip(&ks) {
                    let mut a = nalgebra::Matrix3x6::<f64>::zeros();
                    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&Mat3::identity());
                    a.fixed_view_mut::<3, 3>(0, 3)
                        .copy_from(&-skew(&m.position));
                    let f = k * a; // load for a unit (u, theta)
                    let px = skew(&m.position);
                    let mut rows = Mat6::zeros();
                    rows.fixed_view_mut::<3, 6>(0, 0).copy_from(&f);
                    rows.fixed_view_mut::<3, 6>(3, 0).copy_from(&(px * f));
                    h += rows;
                    maps.push(f);
                }
                let hinv = h.try_inverse().unwrap_or_else(Mat6::zeros);
                sensors
                    .iter()
                    .zip(maps)
                    .map(|(m, f)| m.rotation.transpose() * f * hinv)
                    .collect()
            }
            SensorLayout::SixAxis { .. } => Vec::new(),
        };
        let channels = match &layout {
            SensorLayout::ThreeAxis { sensors, .. } => sensors.len() * 3,
            SensorLayout::SixAxis { .. } => 6,
        };
        let blocks = channels / 3;
        let mix = (0..blocks)
            .map(|_| {
                let mut m = Mat3::identity();
                for i in 0..3 {
                    for j in 0..3 {
                        let s = if i == j {
                            errors.gain_error
                        } else {
                            errors.cross_talk
                        };
                        m[(i, j)] += rng.normal() * s;
                    }
                }
                m
            })
            .collect();
        let torque_scale = |c: usize| {
            if matches!(layout, SensorLayout::SixAxis { .. }) && c >= 3 {
                0.05
            } else {
                1.0
            }
        };
        let bias = (0..channels)
            .map(|c| rng.normal() * errors.bias_n * torque_scale(c))
            .collect();
        let drift = (0..channels)
            .map(|c| rng.normal() * errors.drift_n_per_s * torque_scale(c))
            .collect();
        let mut spread: Vec<f64> = (0..channels)
            .map(|k| {
                let x = k as f64 / (channels.max(2) - 1) as f64 - 0.5;
                errors.noise_spread.max(1.0).powf(x)
            })
            .collect();
        // Drawn last, and only when spread, so that every other error of a
        // seed stays what it was.
        if errors.noise_spread > 1.0 {
            for k in (1..channels).rev() {
                spread.swap(k, rng.below(k + 1));
            }
        }
        let noise = (0..channels)
            .map(|c| errors.noise_n * torque_scale(c) * spread[c])
            .collect();
        SimArmor {
            layout,
            mass,
            shares,
            errors: DrawnErrors {
                mix,
                bias,
                drift,
                noise,
            },
            rng,
            clean: vec![0.0; channels],
        }
    }

    pub fn channels(&self) -> usize {
        self.clean.len()
    }

    /// The error-free loads on the sensors for a total wrench on them.
    pub fn clean_readings(&self, w: &Wrench, out: &mut [f64]) {
        let wv = nalgebra::Vector6::new(
            w.force.x, w.force.y, w.force.z, w.moment.x, w.moment.y, w.moment.z,
        );
        match &self.layout {
            SensorLayout::ThreeAxis { .. } => {
                for (block, share) in out.chunks_exact_mut(3).zip(&self.shares) {
                    let l = share * wv;
                    block.copy_from_slice(l.as_slice());
                }
            }
            SensorLayout::SixAxis { mounting, .. } => {
                let rt = mounting.rotation.transpose();
                let f = rt * w.force;
                let m = rt * (w.moment - mounting.position.cross(&w.force));
                out[..3].copy_from_slice(f.as_slice());
                out[3..6].copy_from_slice(m.as_slice());
            }
        }
    }

    /// Readings at time `t` (for the drift) with these contacts and this motion.
    pub fn readings(&mut self, t: f64, contacts: &[PointForce], motion: &Motion, out: &mut [f64]) {
        let mut w = self.mass.load(&motion.gravity, &motion.acceleration);
        for c in contacts {
            w += Wrench::of_force_at(c.force, c.point);
        }
        let mut clean = std::mem::take(&mut self.clean);
        self.clean_readings(&w, &mut clean);
        for (b, (src, dst)) in clean
            .chunks_exact(3)
            .zip(out.chunks_exact_mut(3))
            .enumerate()
        {
            let v = self.errors.mix[b] * Vec3::new(src[0], src[1], src[2]);
            for k in 0..3 {
                let c = 3 * b + k;
                dst[k] = v[k]
                    + self.errors.bias[c]
                    + self.errors.drift[c] * t
                    + self.rng.normal() * self.errors.noise[c];
            }
        }
        self.clean = clean;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NodeConfig;
    use crate::sensors::WrenchSolver;

    #[test]
    fn the_load_split_is_in_equilibrium_with_the_wrench() {
        let setup = NodeConfig::default().validate().unwrap();
        let errors = SensorErrors {
            noise_n: 0.0,
            bias_n: 0.0,
            ..SensorErrors::default()
        };
        let sim = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, 1);
        let solver = WrenchSolver::new(setup.solver.layout().clone());
        let w = Wrench::of_force_at(Vec3::new(1.0, -2.0, -5.0), Vec3::new(0.04, 0.03, 0.107));
        let mut out = vec![0.0; 9];
        sim.clean_readings(&w, &mut out);
        let back = solver.wrench(&out);
        assert!((back.force - w.force).norm() < 1e-9);
        assert!((back.moment - w.moment).norm() < 1e-9);
        // A press over sensor 1 loads it the most.
        let w = Wrench::of_force_at(Vec3::new(0.0, 0.0, -3.0), Vec3::new(0.08, 0.0, 0.107));
        sim.clean_readings(&w, &mut out);
        assert!(out[2] < out[5] && out[2] < out[8], "{out:?}");
    }

    #[test]
    fn at_rest_the_sensors_carry_the_weight() {
        let setup = NodeConfig::default().validate().unwrap();
        let errors = SensorErrors {
            noise_n: 0.0,
            bias_n: 0.0,
            ..SensorErrors::default()
        };
        let mut sim = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, 1);
        let mut out = vec![0.0; 9];
        sim.readings(0.0, &[], &Motion::at_rest(), &mut out);
        let fz: f64 = out.chunks(3).map(|c| c[2]).sum();
        assert!((fz + 0.313 * crate::math::STANDARD_GRAVITY).abs() < 1e-9);
    }
}
