//! Where the shell is touched: the line of action of the external force
//! (the paper's eqs. 3-5) intersected with the shell (eq. 6), with the
//! uncertainty of the point propagated from the sensor noise.
//!
//! A single point force `F` at `P` has the moment `M = P x F` about the
//! standard point, so every point of the line `P0 + s F/|F|` with
//! `P0 = F x M / |F|^2` explains the wrench. Of the two points where that
//! line crosses a convex shell, the contact is the one where the force
//! pushes inward: the line's entry point when travelling along `F`.
//!
//! Real data is not that clean. A moment component along `F` (no single
//! point force makes one) means several contacts or a twisting finger; a line
//! that misses the shell by a little is noise on a grazing push and is
//! answered with the shell point nearest to it; a force too small to locate
//! gets no point at all.
//!
//! Uncertainty: at the contact, linearising `P x F = M` and the surface
//! constraint `n . dP = 0` gives
//! `dP = (|F|^2 I - F F^T + n n^T)^-1 [F]x ([-[P]x | I] dW)`,
//! a 3x6 Jacobian `J`, and `Cov(P) = J Cov(W) J^T` with `Cov(W)` from the
//! sensor noise (constant for a given layout).

use crate::math::{Mat3, Mat3x6, Mat6, Vec3, skew};
use crate::sensors::Wrench;
use crate::shell::Shell;
use haptic_proto::ContactFlag;
pub use haptic_proto::config::ContactConfig;

/// Flags of one estimate, as a small bit set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Flags(u8);

impl Flags {
    const ALL: [ContactFlag; 4] = [
        ContactFlag::OffShell,
        ContactFlag::Weak,
        ContactFlag::MultiContact,
        ContactFlag::Untouchable,
    ];

    fn bit(f: ContactFlag) -> u8 {
        match f {
            ContactFlag::OffShell => 1,
            ContactFlag::Weak => 2,
            ContactFlag::MultiContact => 4,
            ContactFlag::Untouchable => 8,
        }
    }

    pub fn set(&mut self, f: ContactFlag) {
        self.0 |= Flags::bit(f);
    }

    pub fn contains(self, f: ContactFlag) -> bool {
        self.0 & Flags::bit(f) != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn iter(self) -> impl Iterator<Item = ContactFlag> {
        Flags::ALL.into_iter().filter(move |f| self.contains(*f))
    }
}

/// The located contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    /// Contact point on the shell, armor frame, m.
    pub position: Vec3,
    /// Index of the shell surface it lies on.
    pub surface: usize,
    /// 1-sigma of each coordinate of `position`, m.
    pub sigma: Vec3,
    /// How far the line of action missed the shell (0 when it crossed it), m.
    pub miss_m: f64,
}

/// One contact estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEstimate {
    /// External force, armor frame, N.
    pub force: Vec3,
    /// The point, when the force could be located.
    pub located: Option<Located>,
    pub flags: Flags,
}

/// Locates contacts on one shell for one sensor layout.
#[derive(Debug, Clone)]
pub struct ContactEstimator {
    shell: Shell,
    params: ContactConfig,
    wrench_cov: Mat6,
}

impl ContactEstimator {
    /// `wrench_cov`: covariance of the external wrench `[F; M]` (from
    /// [`crate::sensors::WrenchSolver::noise_covariance`]).
    pub fn new(shell: Shell, params: ContactConfig, wrench_cov: Mat6) -> ContactEstimator {
        ContactEstimator {
            shell,
            params,
            wrench_cov,
        }
    }

    /// The external wrench's noise covariance from now on (as measured).
    pub fn set_wrench_covariance(&mut self, wrench_cov: Mat6) {
        self.wrench_cov = wrench_cov;
    }

    pub fn shell(&self) -> &Shell {
        &self.shell
    }

    /// Estimates the contact of an external wrench.
    pub fn estimate(&self, w: &Wrench) -> ContactEstimate {
        let f = w.force;
        let f2 = f.norm_squared();
        let mut flags = Flags::default();
        let mut out = ContactEstimate {
            force: f,
            located: None,
            flags,
        };
        if f2 < self.params.min_locate_force_n * self.params.min_locate_force_n || !f2.is_finite() {
            flags.set(ContactFlag::Weak);
            out.flags = flags;
            return out;
        }
        let fnorm = f2.sqrt();
        let dir = f / fnorm;
        // The part of M along F: zero for a single point force.
        let m_par = w.moment.dot(&dir);
        let var_par = {
            // Var(M . dir) with dir held fixed.
            let c = self.wrench_cov.fixed_view::<3, 3>(3, 3);
            (dir.transpose() * c * dir)[(0, 0)]
        };
        if m_par.abs()
            > self.params.multi_contact_sigmas * var_par.sqrt() + self.params.multi_contact_floor_nm
        {
            flags.set(ContactFlag::MultiContact);
        }
        let p0 = f.cross(&w.moment) / f2;
        let (position, surface, miss) = match self.shell.clip_line(&p0, &dir) {
            Some(hit) => (p0 + dir * hit.enter_s, hit.enter_surface, 0.0),
            None => {
                let (p, k, miss) = self.shell.nearest_to_line(&p0, &dir);
                flags.set(ContactFlag::OffShell);
                (p, k, miss)
            }
        };
        if miss > self.params.max_miss_m {
            // So far off that no point of the shell explains it: a couple
            // more than a push.
            flags.set(ContactFlag::Weak);
            out.flags = flags;
            return out;
        }
        if !self.shell.surfaces()[surface].touchable {
            flags.set(ContactFlag::Untouchable);
        }
        let normal = self.shell.surfaces()[surface].outward_normal(&position);
        let jac = point_jacobian(&f, &position, &normal);
        let cov = jac * self.wrench_cov * jac.transpose();
        let sigma = Vec3::new(cov[(0, 0)], cov[(1, 1)], cov[(2, 2)]).map(|v| v.max(0.0).sqrt());
        out.located = Some(Located {
            position,
            surface,
            sigma,
            miss_m: miss,
        });
        out.flags = flags;
        out
    }
}

/// Jacobian of the contact point with respect to the wrench `[F; M]`, for a
/// point `p` on a surface with outward normal `n`.
pub fn point_jacobian(f: &Vec3, p: &Vec3, n: &Vec3) -> Mat3x6 {
    let a = Mat3::identity() * f.norm_squared() - f * f.transpose()
        + n * n.transpose() * f.norm_squared();
    // The normal term is scaled by |F|^2 so that `a` stays well conditioned;
    // the solution is the same because n . dP = 0 is homogeneous.
    let b = a.try_inverse().unwrap_or_else(Mat3::zeros);
    let fx = skew(f);
    let mut rhs = Mat3x6::zeros();
    rhs.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-fx * skew(p)));
    rhs.fixed_view_mut::<3, 3>(0, 3).copy_from(&fx);
    b * rhs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::sensors::{Mounting, SensorLayout, WrenchSolver};

    fn estimator(noise: f64) -> (ContactEstimator, WrenchSolver) {
        let at = |x, y| Mounting {
            position: Vec3::new(x, y, 0.0),
            rotation: Mat3::identity(),
        };
        let solver = WrenchSolver::new(SensorLayout::ThreeAxis {
            sensors: vec![at(0.08, 0.0), at(-0.08, 0.04), at(-0.08, -0.04)],
            noise_n: noise,
        });
        let shell =
            Shell::cuboid(Vec3::new(-0.1, -0.0505, 0.0), Vec3::new(0.1, 0.0505, 0.107)).unwrap();
        let params = ContactConfig::default();
        (
            ContactEstimator::new(shell, params, *solver.noise_covariance()),
            solver,
        )
    }

    #[test]
    fn a_press_on_the_top_is_located_exactly() {
        let (est, _) = estimator(0.02);
        let p = Vec3::new(0.03, -0.02, 0.107);
        let e = est.estimate(&Wrench::of_force_at(Vec3::new(0.2, 0.1, -3.0), p));
        let loc = e.located.unwrap();
        assert!((loc.position - p).norm() < 1e-12);
        assert_eq!(est.shell().surfaces()[loc.surface].name, "top");
        assert!(e.flags.is_empty());
        // On the top face the height is known exactly; x and y are not.
        assert!(loc.sigma.z < 1e-9);
        assert!(loc.sigma.x > 1e-5 && loc.sigma.y > 1e-5);
    }

    #[test]
    fn the_jacobian_matches_finite_differences() {
        let (est, _) = estimator(0.02);
        let p = Vec3::new(0.1, 0.01, 0.06); // right face
        let f = Vec3::new(-2.0, 0.3, -0.4);
        let w = Wrench::of_force_at(f, p);
        let n = Vec3::x();
        let j = point_jacobian(&f, &p, &n);
        let h = 1e-6;
        for k in 0..6 {
            let mut dw = w;
            if k < 3 {
                dw.force[k] += h;
            } else {
                dw.moment[k - 3] += h;
            }
            let q = est.estimate(&dw).located.unwrap().position;
            let fd = (q - p) / h;
            let an = j.column(k);
            assert!(
                (fd - an).norm() < 1e-4 * (1.0 + fd.norm()),
                "column {k}: {fd:?} vs {an:?}"
            );
        }
    }

    #[test]
    fn weak_forces_and_pure_couples_get_no_point() {
        let (est, _) = estimator(0.02);
        let e = est.estimate(&Wrench::new(Vec3::new(0.0, 0.0, -0.1), Vec3::zeros()));
        assert!(e.located.is_none() && e.flags.contains(ContactFlag::Weak));
        // A twist: 1 N with a moment that puts the line 30 cm away.
        let e = est.estimate(&Wrench::new(
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.3, 0.0, 0.0),
        ));
        assert!(e.located.is_none() && e.flags.contains(ContactFlag::Weak));
    }

    #[test]
    fn a_grazing_line_gets_the_nearest_point_and_a_flag() {
        let (est, _) = estimator(0.02);
        // Pushing straight down 2 mm outside the right face.
        let e = est.estimate(&Wrench::of_force_at(
            Vec3::new(0.0, 0.0, -2.0),
            Vec3::new(0.102, 0.0, 0.05),
        ));
        let loc = e.located.unwrap();
        assert!(e.flags.contains(ContactFlag::OffShell));
        assert!((loc.miss_m - 0.002).abs() < 1e-6);
        assert!((loc.position.x - 0.1).abs() < 1e-9);
    }

    #[test]
    fn two_fingers_twisting_are_flagged_as_multi_contact() {
        let (est, _) = estimator(0.02);
        let w = Wrench::of_force_at(Vec3::new(1.0, 0.0, -2.0), Vec3::new(-0.05, 0.0, 0.107))
            + Wrench::of_force_at(Vec3::new(-1.0, 0.0, -2.0), Vec3::new(0.05, 0.02, 0.107))
            + Wrench::of_force_at(Vec3::new(0.0, 1.5, 0.0), Vec3::new(0.05, -0.0505, 0.05));
        let e = est.estimate(&w);
        assert!(e.flags.contains(ContactFlag::MultiContact), "{e:?}");
    }

    #[test]
    fn the_reported_sigma_covers_the_noise_like_a_1_sigma() {
        let (est, solver) = estimator(0.02);
        let mut rng = Rng::seed(9);
        let (mut inside, mut total) = (0usize, 0usize);
        for _ in 0..4000 {
            let p = Vec3::new(rng.uniform(-0.09, 0.09), rng.uniform(-0.045, 0.045), 0.107);
            let f = Vec3::new(
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
                -rng.uniform(1.0, 10.0),
            );
            let clean = solver.min_norm_readings(&Wrench::of_force_at(f, p));
            let noisy: Vec<f64> = clean.iter().map(|r| r + rng.normal() * 0.02).collect();
            let e = est.estimate(&solver.wrench(&noisy));
            let loc = e.located.unwrap();
            for axis in 0..2 {
                total += 1;
                if (loc.position[axis] - p[axis]).abs() <= loc.sigma[axis] {
                    inside += 1;
                }
            }
        }
        let share = inside as f64 / total as f64;
        assert!((0.63..0.73).contains(&share), "1-sigma covered {share}");
    }
}
