//! From sensor readings to the resultant wrench at the standard point
//! (the paper's eqs. 1-2), and the noise of that wrench.
//!
//! Sign convention: a reading is the load the shell puts on the sensor. With
//! the shell's weight and the biases tared away, the external force on the
//! shell is then the sum of the loads and its moment about the standard point
//! (the armor frame's origin) is the sum of `p_i x f_i`. The paper writes the
//! same equilibrium with the forces the sensors put on the shell, which are
//! the opposite.

use crate::math::{Mat3, Mat6, Mat6x3, Vec3, skew};

/// A force and a moment about the armor frame's origin, armor frame, N and N m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    pub force: Vec3,
    pub moment: Vec3,
}

impl Wrench {
    pub fn new(force: Vec3, moment: Vec3) -> Wrench {
        Wrench { force, moment }
    }

    /// The wrench of a force `force` applied at `point`.
    pub fn of_force_at(force: Vec3, point: Vec3) -> Wrench {
        Wrench {
            force,
            moment: point.cross(&force),
        }
    }
}

impl std::ops::Add for Wrench {
    type Output = Wrench;
    fn add(self, o: Wrench) -> Wrench {
        Wrench::new(self.force + o.force, self.moment + o.moment)
    }
}

impl std::ops::Sub for Wrench {
    type Output = Wrench;
    fn sub(self, o: Wrench) -> Wrench {
        Wrench::new(self.force - o.force, self.moment - o.moment)
    }
}

impl std::ops::AddAssign for Wrench {
    fn add_assign(&mut self, o: Wrench) {
        *self = *self + o;
    }
}

/// A sensor's mounting: where it sits and how its axes are turned, in the
/// armor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    pub position: Vec3,
    /// Rotation from the sensor's frame to the armor frame.
    pub rotation: Mat3,
}

/// The sensors carrying the shell.
#[derive(Debug, Clone, PartialEq)]
pub enum SensorLayout {
    /// N >= 3 three-axis force sensors; readings are `[f1x, f1y, f1z, f2x, ...]`
    /// in each sensor's own frame, N.
    ThreeAxis {
        sensors: Vec<Mounting>,
        /// 1-sigma noise per axis, N.
        noise_n: f64,
    },
    /// One six-axis force/torque sensor; readings are `[fx, fy, fz, mx, my, mz]`
    /// in its frame, the moment about its origin, N and N m.
    SixAxis {
        mounting: Mounting,
        force_noise_n: f64,
        torque_noise_nm: f64,
    },
}

/// The layout with its per-sample maps precomputed.
#[derive(Debug, Clone)]
pub struct WrenchSolver {
    layout: SensorLayout,
    /// For each block of three channels: (force map, moment map) to the armor frame.
    blocks: Vec<(Mat3, Mat3)>,
    noise: Mat6,
}

impl WrenchSolver {
    pub fn new(layout: SensorLayout) -> WrenchSolver {
        let mut blocks = Vec::new();
        // Jacobian columns of the wrench with respect to each channel block,
        // and that block's noise variance.
        let mut jac: Vec<(Mat6x3, f64)> = Vec::new();
        match &layout {
            SensorLayout::ThreeAxis { sensors, noise_n } => {
                for m in sensors {
                    let fm = m.rotation;
                    let mm = skew(&m.position) * m.rotation;
                    blocks.push((fm, mm));
                    jac.push((stack(fm, mm), noise_n * noise_n));
                }
            }
            SensorLayout::SixAxis {
                mounting,
                force_noise_n,
                torque_noise_nm,
            } => {
                let r = mounting.rotation;
                let fm = (r, skew(&mounting.position) * r);
                let tm = (Mat3::zeros(), r);
                blocks.push(fm);
                blocks.push(tm);
                jac.push((stack(fm.0, fm.1), force_noise_n * force_noise_n));
                jac.push((stack(tm.0, tm.1), torque_noise_nm * torque_noise_nm));
            }
        }
        let noise = jac.iter().fold(Mat6::zeros(), |acc, (j, var)| {
            acc + j * j.transpose() * *var
        });
        WrenchSolver {
            layout,
            blocks,
            noise,
        }
    }

    pub fn layout(&self) -> &SensorLayout {
        &self.layout
    }

    /// Number of reading channels per sample.
    pub fn channels(&self) -> usize {
        self.blocks.len() * 3
    }

    /// The wrench of one sample of readings (length [`Self::channels`]).
    pub fn wrench(&self, readings: &[f64]) -> Wrench {
        debug_assert_eq!(readings.len(), self.channels());
        let mut w = Wrench::default();
        for (block, (fm, mm)) in readings.chunks_exact(3).zip(&self.blocks) {
            let r = Vec3::new(block[0], block[1], block[2]);
            w.force += fm * r;
            w.moment += mm * r;
        }
        w
    }

    /// For each block of three channels, the 6x3 map from its readings to
    /// the wrench `[F; M]`.
    pub fn block_maps(&self) -> Vec<Mat6x3> {
        self.blocks.iter().map(|(fm, mm)| stack(*fm, *mm)).collect()
    }

    /// This solver with each block's readings corrected by its gain
    /// matrix (`r` becomes `G r`; see `calibration`). Its noise
    /// covariance stays that of the uncorrected sensors (the corrections
    /// are a few per cent).
    pub fn calibrated(&self, gains: &[Mat3]) -> Result<WrenchSolver, String> {
        if gains.len() != self.blocks.len() {
            return Err(format!(
                "the calibration has {} blocks of three channels, the sensors {}",
                gains.len(),
                self.blocks.len()
            ));
        }
        let mut out = self.clone();
        for ((fm, mm), g) in out.blocks.iter_mut().zip(gains) {
            *fm *= g;
            *mm *= g;
        }
        Ok(out)
    }

    /// Covariance of the wrench `[F; M]` from the configured sensor noise.
    /// It depends on the geometry only, so it is computed once.
    pub fn noise_covariance(&self) -> &Mat6 {
        &self.noise
    }

    /// Readings that a given wrench on the sensors produces, for a layout
    /// whose sensors share load as rigid mounts of equal stiffness (the
    /// minimum-norm split). The simulator has its own, configurable split;
    /// this one serves tests and tools.
    pub fn min_norm_readings(&self, w: &Wrench) -> Vec<f64> {
        // J maps readings to the wrench; the minimum-norm preimage is
        // J^T (J J^T)^-1 w.
        let n = self.channels();
        let mut j = nalgebra::DMatrix::<f64>::zeros(6, n);
        for (b, (fm, mm)) in self.blocks.iter().enumerate() {
            j.view_mut((0, 3 * b), (3, 3)).copy_from(fm);
            j.view_mut((3, 3 * b), (3, 3)).copy_from(mm);
        }
        let jjt = &j * j.transpose();
        let wv = nalgebra::DVector::from_column_slice(&[
            w.force.x, w.force.y, w.force.z, w.moment.x, w.moment.y, w.moment.z,
        ]);
        match jjt.try_inverse() {
            Some(inv) => (j.transpose() * inv * wv).iter().copied().collect(),
            None => vec![0.0; n],
        }
    }
}

fn stack(top: Mat3, bottom: Mat3) -> Mat6x3 {
    let mut m = Mat6x3::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&top);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&bottom);
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rotation_from_rpy;
    use crate::rng::Rng;

    fn paper_layout() -> SensorLayout {
        let at = |x, y| Mounting {
            position: Vec3::new(x, y, 0.0),
            rotation: Mat3::identity(),
        };
        SensorLayout::ThreeAxis {
            sensors: vec![at(0.08, 0.0), at(-0.08, 0.04), at(-0.08, -0.04)],
            noise_n: 0.02,
        }
    }

    #[test]
    fn loads_of_a_point_force_give_back_its_wrench() {
        let solver = WrenchSolver::new(paper_layout());
        let w = Wrench::of_force_at(Vec3::new(0.5, -1.0, -3.0), Vec3::new(0.03, 0.02, 0.107));
        let readings = solver.min_norm_readings(&w);
        let back = solver.wrench(&readings);
        assert!((back.force - w.force).norm() < 1e-12);
        assert!((back.moment - w.moment).norm() < 1e-12);
    }

    #[test]
    fn turned_sensors_and_a_six_axis_sensor_agree_with_the_world() {
        let mut rng = Rng::seed(3);
        let layouts = [
            SensorLayout::ThreeAxis {
                sensors: (0..4)
                    .map(|_| Mounting {
                        position: Vec3::new(
                            rng.uniform(-0.1, 0.1),
                            rng.uniform(-0.1, 0.1),
                            rng.uniform(0.0, 0.02),
                        ),
                        rotation: rotation_from_rpy([rng.normal(), rng.normal(), rng.normal()]),
                    })
                    .collect(),
                noise_n: 0.02,
            },
            SensorLayout::SixAxis {
                mounting: Mounting {
                    position: Vec3::new(0.0, 0.0, -0.03),
                    rotation: rotation_from_rpy([0.1, -0.2, 0.7]),
                },
                force_noise_n: 0.05,
                torque_noise_nm: 0.002,
            },
        ];
        for layout in layouts {
            let solver = WrenchSolver::new(layout);
            for _ in 0..50 {
                let w = Wrench::new(rng.unit_vector() * 4.0, rng.unit_vector() * 0.3);
                let back = solver.wrench(&solver.min_norm_readings(&w));
                assert!((back.force - w.force).norm() < 1e-9);
                assert!((back.moment - w.moment).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn six_axis_torque_is_moved_to_the_standard_point() {
        let mounting = Mounting {
            position: Vec3::new(0.0, 0.0, -0.05),
            rotation: Mat3::identity(),
        };
        let solver = WrenchSolver::new(SensorLayout::SixAxis {
            mounting,
            force_noise_n: 0.0,
            torque_noise_nm: 0.0,
        });
        // 2 N along x measured with no torque at the sensor: about the
        // origin, 5 cm above, the moment is p x F.
        let w = solver.wrench(&[2.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((w.moment - Vec3::new(0.0, -0.1, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn the_noise_covariance_matches_the_spread_of_noisy_wrenches() {
        let solver = WrenchSolver::new(paper_layout());
        let mut rng = Rng::seed(5);
        let n = 40_000;
        let mut acc = Mat6::zeros();
        for _ in 0..n {
            let r: Vec<f64> = (0..9).map(|_| rng.normal() * 0.02).collect();
            let w = solver.wrench(&r);
            let v = nalgebra::Vector6::new(
                w.force.x, w.force.y, w.force.z, w.moment.x, w.moment.y, w.moment.z,
            );
            acc += v * v.transpose();
        }
        acc /= n as f64;
        let c = solver.noise_covariance();
        for i in 0..6 {
            let rel = (acc[(i, i)] - c[(i, i)]).abs() / c[(i, i)].max(1e-12);
            assert!(
                rel < 0.05,
                "variance {i}: sampled {} predicted {}",
                acc[(i, i)],
                c[(i, i)]
            );
        }
    }
}
