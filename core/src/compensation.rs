//! From the measured wrench to the external one: the shell's weight and
//! inertia, and the sensors' biases (tare).
//!
//! The shell (mass `m`, centre of mass `c`) accelerates with the arm at `a`
//! while gravity `g` pulls it, both in the armor frame. Newton for the shell
//! with the loads `l_i` it puts on the sensors:
//!
//! ```text
//! sum l_i           = F_ext + m (g - a)
//! sum p_i x l_i     = M_ext + c x m (g - a)        (rotational inertia neglected)
//! ```
//!
//! so the external wrench is the measured one, less the bias, less the wrench
//! of the effective weight `m (g - a)` at `c`. The bias is a wrench, not a
//! per-sensor vector: with three 3-axis sensors the split of the weight
//! between the sensors is statically indeterminate (nine loads, six
//! equations), so only the biases' resultant can be told from the weight,
//! and only the resultant matters downstream.
//!
//! The tare learns the bias while nothing touches the shell: it waits for a
//! window of samples that is still (the force's spread within the noise
//! band), takes its mean, and afterwards follows slow drift with a long time
//! constant, only in windows where the recognizer says the shell is
//! untouched and still.

use crate::math::Vec3;
use crate::sensors::Wrench;
pub use haptic_proto::config::TareConfig;

/// Mass properties of the shell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShellMass {
    pub mass_kg: f64,
    /// Centre of mass in the armor frame, m.
    pub center_of_mass: Vec3,
}

impl ShellMass {
    /// The wrench the shell's effective weight `m (g - a)` puts on the
    /// sensors; `gravity` and `acceleration` in the armor frame, m/s^2.
    pub fn load(&self, gravity: &Vec3, acceleration: &Vec3) -> Wrench {
        Wrench::of_force_at((gravity - acceleration) * self.mass_kg, self.center_of_mass)
    }
}

/// Running sums of one window.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    start_t: f64,
    n: u32,
    sum: [f64; 6],
    sum_sq: [f64; 6],
}

impl Window {
    fn push(&mut self, t: f64, w: &Wrench) {
        if self.n == 0 {
            self.start_t = t;
        }
        self.n += 1;
        let v = [
            w.force.x, w.force.y, w.force.z, w.moment.x, w.moment.y, w.moment.z,
        ];
        for ((sum, sq), x) in self.sum.iter_mut().zip(&mut self.sum_sq).zip(v) {
            *sum += x;
            *sq += x * x;
        }
    }

    fn mean(&self) -> Wrench {
        let n = f64::from(self.n);
        let m: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        Wrench::new(Vec3::new(m[0], m[1], m[2]), Vec3::new(m[3], m[4], m[5]))
    }

    /// Largest standard deviation among the force and the moment components.
    fn spread(&self) -> (f64, f64) {
        let n = f64::from(self.n);
        let sd = |i: usize| {
            let mean = self.sum[i] / n;
            (self.sum_sq[i] / n - mean * mean).max(0.0).sqrt()
        };
        (
            (0..3).map(sd).fold(0.0, f64::max),
            (3..6).map(sd).fold(0.0, f64::max),
        )
    }
}

/// Learns and tracks the sensors' bias wrench.
#[derive(Debug, Clone)]
pub struct Tare {
    params: TareConfig,
    bias: Option<Wrench>,
    window: Window,
    still_windows: u32,
}

impl Tare {
    pub fn new(params: TareConfig) -> Tare {
        Tare {
            params,
            bias: None,
            window: Window::default(),
            still_windows: 0,
        }
    }

    /// The bias once learned.
    pub fn bias(&self) -> Option<Wrench> {
        self.bias
    }

    pub fn is_ready(&self) -> bool {
        self.bias.is_some()
    }

    /// Forgets the bias: the next still window sets it anew.
    pub fn reset(&mut self) {
        self.bias = None;
        self.window = Window::default();
    }

    /// Feeds one sample of `unbiased` = measured wrench less the shell's
    /// load. `untouched` says whether the caller believes nothing touches the
    /// shell; samples that are touched end the current window unused.
    pub fn update(&mut self, t: f64, unbiased: &Wrench, untouched: bool) {
        if !untouched {
            self.window = Window::default();
            return;
        }
        self.window.push(t, unbiased);
        if t - self.window.start_t < self.params.window_s || self.window.n < 3 {
            return;
        }
        let (sd_f, sd_m) = self.window.spread();
        let still = sd_f <= self.params.stillness_std_n && sd_m <= self.params.stillness_std_nm;
        if still {
            let mean = self.window.mean();
            self.bias = Some(match self.bias {
                None => mean,
                Some(b) => {
                    let span = t - self.window.start_t;
                    let alpha = 1.0 - (-span / self.params.drift_time_constant_s).exp();
                    Wrench::new(
                        b.force + (mean.force - b.force) * alpha,
                        b.moment + (mean.moment - b.moment) * alpha,
                    )
                }
            });
            self.still_windows += 1;
        }
        self.window = Window::default();
    }

    /// Number of still windows used so far.
    pub fn still_windows(&self) -> u32 {
        self.still_windows
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn params() -> TareConfig {
        TareConfig::default()
    }

    fn noisy(rng: &mut Rng, base: &Wrench, sd: f64) -> Wrench {
        Wrench::new(
            base.force + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sd,
            base.moment + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sd * 0.05,
        )
    }

    #[test]
    fn a_still_window_sets_the_bias() {
        let mut tare = Tare::new(params());
        let bias = Wrench::new(Vec3::new(0.4, -0.2, 3.1), Vec3::new(0.01, 0.02, 0.0));
        let mut rng = Rng::seed(1);
        for i in 0..150 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &bias, 0.05), true);
        }
        let b = tare.bias().expect("tared after one window");
        assert!((b.force - bias.force).norm() < 0.03);
    }

    #[test]
    fn a_moving_window_is_not_used() {
        let mut tare = Tare::new(params());
        // Someone's hand resting and shifting: a ramp of 2 N over the window.
        for i in 0..300 {
            let t = i as f64 * 1e-3;
            let w = Wrench::new(Vec3::new(0.0, 0.0, 2.0 * (t * 30.0).sin()), Vec3::zeros());
            tare.update(t, &w, true);
        }
        assert!(!tare.is_ready());
    }

    #[test]
    fn drift_is_followed_slowly_and_only_when_untouched() {
        let mut tare = Tare::new(params());
        let mut rng = Rng::seed(2);
        let b0 = Wrench::new(Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        for i in 0..=100 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &b0, 0.02), true);
        }
        assert!(tare.is_ready());
        // The bias steps by 0.1 N; after one time constant about 63 % of it.
        let b1 = Wrench::new(Vec3::new(0.0, 0.0, 1.1), Vec3::zeros());
        for i in 101..5100 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &b1, 0.02), true);
        }
        let z = tare.bias().unwrap().force.z;
        assert!((z - (1.0 + 0.1 * 0.632)).abs() < 0.01, "z {z}");
        // A touch held for 5 s changes nothing.
        let touch = Wrench::new(Vec3::new(0.0, 0.0, 4.0), Vec3::zeros());
        for i in 5100..10100 {
            tare.update(i as f64 * 1e-3, &noisy(&mut rng, &touch, 0.02), false);
        }
        assert_eq!(tare.bias().unwrap().force.z, z);
    }

    #[test]
    fn the_shell_load_follows_orientation_and_acceleration() {
        let m = ShellMass {
            mass_kg: 0.313,
            center_of_mass: Vec3::new(0.0, 0.0, 0.0535),
        };
        let g = Vec3::new(0.0, 0.0, -crate::math::STANDARD_GRAVITY);
        let rest = m.load(&g, &Vec3::zeros());
        assert!((rest.force.z + 0.313 * 9.80665).abs() < 1e-12);
        assert!(
            rest.moment.norm() < 1e-12,
            "weight through the origin's vertical"
        );
        // Accelerating upwards at g doubles the apparent weight.
        let up = m.load(&g, &Vec3::new(0.0, 0.0, crate::math::STANDARD_GRAVITY));
        assert!((up.force.z - 2.0 * rest.force.z).abs() < 1e-12);
        // Tilted: gravity along -x in the armor frame puts a moment about y.
        let tilted = m.load(&Vec3::new(-9.80665, 0.0, 0.0), &Vec3::zeros());
        assert!((tilted.moment.y - 0.0535 * -0.313 * 9.80665).abs() < 1e-12);
    }
}
