//! The arm the armor is mounted on, behind a trait so that a real arm
//! driver can replace the simulated one.
//!
//! [`SimArm`] is a kinematic Cartesian arm: it moves the armor frame's
//! origin with an acceleration limit (a trapezoidal velocity profile for
//! goals, a ramp for following and stops), turns the armor towards a goal's
//! orientation at a bounded angular speed, keeps inside a workspace box
//! (braking so as to stop on its faces, never crossing them), and halts dead
//! on an emergency. Pure: time comes in as `dt`.

use haptic_core::config::ArmConfig;
use haptic_core::math::{STANDARD_GRAVITY, Vec3, rotation_from_rpy};
use haptic_proto::msg::{MotionState, Pose};

/// Limits of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLimits {
    /// Highest Cartesian speed, m/s.
    pub max_speed_mps: f64,
    /// Highest Cartesian acceleration, m/s^2.
    pub max_accel_mps2: f64,
    /// Highest rate of each roll, pitch and yaw angle, rad/s.
    pub max_angular_speed_rad_s: f64,
    /// The workspace box the armor's origin stays in, workspace frame.
    pub bounds_min_m: Vec3,
    pub bounds_max_m: Vec3,
}

/// What the arm reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    pub position: Vec3,
    pub rpy: [f64; 3],
    pub velocity: Vec3,
    pub acceleration: Vec3,
    pub motion: MotionState,
}

impl ArmState {
    pub fn pose(&self) -> Pose {
        Pose {
            position_m: self.position.into(),
            rpy_rad: self.rpy,
        }
    }

    /// Gravity and the armor's acceleration in the armor frame, as the
    /// sensing pipeline needs them.
    pub fn armor_motion(&self) -> haptic_core::pipeline::Motion {
        let r = rotation_from_rpy(self.rpy);
        haptic_core::pipeline::Motion {
            gravity: r.transpose() * Vec3::new(0.0, 0.0, -STANDARD_GRAVITY),
            acceleration: r.transpose() * self.acceleration,
        }
    }

    /// A vector of the armor frame in the workspace frame.
    pub fn to_workspace(&self, v: &Vec3) -> Vec3 {
        rotation_from_rpy(self.rpy) * v
    }
}

/// A robot arm as the node drives it.
pub trait Arm: Send {
    /// Advances the arm by `dt` seconds.
    fn step(&mut self, dt: f64);
    /// Moves to a pose; refused (with the reason) outside the bounds or
    /// while halted.
    fn goal(&mut self, target: Pose, max_speed_mps: Option<f64>) -> Result<(), String>;
    /// Moves at a velocity (workspace frame) until told otherwise.
    fn follow(&mut self, velocity: Vec3);
    /// Decelerates to a stop.
    fn stop(&mut self);
    /// Stops dead, now, and stays stopped until [`Arm::release`].
    fn halt(&mut self);
    /// Leaves the halt after a reset.
    fn release(&mut self);
    fn state(&self) -> ArmState;
    /// Whether the last goal was reached (cleared by any new command).
    fn goal_reached(&self) -> bool;
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Idle,
    Goal {
        target: Vec3,
        rpy: [f64; 3],
        speed: f64,
    },
    Follow(Vec3),
    Stopping,
    Halted,
}

/// The simulated arm.
#[derive(Debug, Clone)]
pub struct SimArm {
    limits: ArmLimits,
    position: Vec3,
    rpy: [f64; 3],
    velocity: Vec3,
    acceleration: Vec3,
    mode: Mode,
    reached: bool,
}

impl SimArm {
    pub fn new(limits: ArmLimits, home: Pose) -> SimArm {
        SimArm {
            limits,
            position: Vec3::from(home.position_m),
            rpy: home.rpy_rad,
            velocity: Vec3::zeros(),
            acceleration: Vec3::zeros(),
            mode: Mode::Idle,
            reached: false,
        }
    }

    /// The simulated arm of a node's `[arm]` section, at its home pose.
    pub fn from_config(a: &ArmConfig) -> SimArm {
        SimArm::new(
            ArmLimits {
                max_speed_mps: a.max_speed_mps,
                max_accel_mps2: a.max_accel_mps2,
                max_angular_speed_rad_s: a.max_angular_speed_rad_s,
                bounds_min_m: Vec3::from(a.bounds_min_m),
                bounds_max_m: Vec3::from(a.bounds_max_m),
            },
            Pose {
                position_m: a.home_position_m,
                rpy_rad: a.home_rpy_rad,
            },
        )
    }

    fn inside(&self, p: &Vec3) -> bool {
        (0..3).all(|i| {
            p[i] >= self.limits.bounds_min_m[i] - 1e-9 && p[i] <= self.limits.bounds_max_m[i] + 1e-9
        })
    }

    /// Caps a desired velocity so that the arm can still stop at the bounds.
    fn brake_for_bounds(&self, mut v: Vec3) -> Vec3 {
        let a = self.limits.max_accel_mps2;
        for i in 0..3 {
            let room_up = (self.limits.bounds_max_m[i] - self.position[i]).max(0.0);
            let room_down = (self.position[i] - self.limits.bounds_min_m[i]).max(0.0);
            v[i] = v[i]
                .min((2.0 * a * room_up).sqrt())
                .max(-(2.0 * a * room_down).sqrt());
        }
        v
    }

    /// Moves the velocity towards `desired` within the acceleration limit.
    fn approach(&mut self, desired: Vec3, dt: f64) {
        let dv = desired - self.velocity;
        let max_dv = self.limits.max_accel_mps2 * dt;
        let dv = if dv.norm() > max_dv {
            dv * (max_dv / dv.norm())
        } else {
            dv
        };
        self.velocity += dv;
    }
}

impl Arm for SimArm {
    fn step(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let before = self.velocity;
        match self.mode {
            Mode::Halted => self.velocity = Vec3::zeros(),
            Mode::Idle => self.velocity = Vec3::zeros(),
            Mode::Stopping => {
                self.approach(Vec3::zeros(), dt);
                if self.velocity.norm() < 1e-9 {
                    self.velocity = Vec3::zeros();
                    self.mode = Mode::Idle;
                }
            }
            Mode::Follow(v) => {
                let capped = if v.norm() > self.limits.max_speed_mps {
                    v * (self.limits.max_speed_mps / v.norm())
                } else {
                    v
                };
                let desired = self.brake_for_bounds(capped);
                self.approach(desired, dt);
            }
            Mode::Goal { target, rpy, speed } => {
                let to = target - self.position;
                let d = to.norm();
                let a = self.limits.max_accel_mps2;
                // Trapezoid: cruise at `speed`, brake so as to stop on the target.
                let cruise = speed.min((2.0 * a * d).sqrt());
                // Orientation, each angle at a bounded rate.
                let step = self.limits.max_angular_speed_rad_s * dt;
                for (cur, want) in self.rpy.iter_mut().zip(rpy) {
                    *cur += (want - *cur).clamp(-step, step);
                }
                let turned = self.rpy.iter().zip(rpy).all(|(c, w)| (c - w).abs() < 1e-9);
                if d < 1e-4 && self.velocity.norm() <= a * dt + 1e-12 && turned {
                    // Close enough and slow enough to stop within one step.
                    self.position = target;
                    self.velocity = Vec3::zeros();
                    self.mode = Mode::Idle;
                    self.reached = true;
                    self.acceleration = (self.velocity - before) / dt;
                    return;
                }
                let desired = if d > 1e-12 {
                    to / d * cruise
                } else {
                    Vec3::zeros()
                };
                self.approach(desired, dt);
            }
        }
        self.position += self.velocity * dt;
        // Never outside the box, whatever rounding did.
        for i in 0..3 {
            let (lo, hi) = (self.limits.bounds_min_m[i], self.limits.bounds_max_m[i]);
            if self.position[i] < lo || self.position[i] > hi {
                self.position[i] = self.position[i].clamp(lo, hi);
                self.velocity[i] = 0.0;
            }
        }
        self.acceleration = (self.velocity - before) / dt;
    }

    fn goal(&mut self, target: Pose, max_speed_mps: Option<f64>) -> Result<(), String> {
        if self.mode == Mode::Halted {
            return Err("the arm is halted by an emergency stop".into());
        }
        let p = Vec3::from(target.position_m);
        if !p.iter().chain(target.rpy_rad.iter()).all(|c| c.is_finite()) {
            return Err("the goal pose has a non-finite coordinate".into());
        }
        if !self.inside(&p) {
            return Err(format!(
                "the goal position {:?} is outside the workspace bounds",
                target.position_m
            ));
        }
        let speed = max_speed_mps.unwrap_or(self.limits.max_speed_mps);
        if !(speed.is_finite() && speed > 0.0) {
            return Err(format!("max_speed_mps must be positive, got {speed}"));
        }
        self.mode = Mode::Goal {
            target: p,
            rpy: target.rpy_rad,
            speed: speed.min(self.limits.max_speed_mps),
        };
        self.reached = false;
        Ok(())
    }

    fn follow(&mut self, velocity: Vec3) {
        if self.mode != Mode::Halted {
            self.mode = Mode::Follow(velocity);
            self.reached = false;
        }
    }

    fn stop(&mut self) {
        if !matches!(self.mode, Mode::Halted | Mode::Idle) {
            self.mode = Mode::Stopping;
        }
    }

    fn halt(&mut self) {
        self.mode = Mode::Halted;
        self.velocity = Vec3::zeros();
        self.reached = false;
    }

    fn release(&mut self) {
        if self.mode == Mode::Halted {
            self.mode = Mode::Idle;
        }
    }

    fn state(&self) -> ArmState {
        ArmState {
            position: self.position,
            rpy: self.rpy,
            velocity: self.velocity,
            acceleration: self.acceleration,
            motion: match self.mode {
                Mode::Idle => MotionState::Idle,
                Mode::Goal { .. } => MotionState::ToGoal,
                Mode::Follow(_) => MotionState::Following,
                Mode::Stopping => MotionState::Stopping,
                Mode::Halted => MotionState::Halted,
            },
        }
    }

    fn goal_reached(&self) -> bool {
        self.reached
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> SimArm {
        SimArm::new(
            ArmLimits {
                max_speed_mps: 0.25,
                max_accel_mps2: 1.0,
                max_angular_speed_rad_s: 1.0,
                bounds_min_m: Vec3::new(-0.6, 0.1, 0.05),
                bounds_max_m: Vec3::new(0.6, 0.8, 0.8),
            },
            Pose {
                position_m: [0.3, 0.4, 0.3],
                rpy_rad: [0.0; 3],
            },
        )
    }

    #[test]
    fn a_goal_is_reached_with_a_trapezoid_within_the_limits() {
        let mut a = arm();
        a.goal(
            Pose {
                position_m: [-0.3, 0.4, 0.3],
                rpy_rad: [0.0, 0.3, 0.0],
            },
            None,
        )
        .unwrap();
        let (mut top, mut t) = (0.0f64, 0.0f64);
        while !a.goal_reached() && t < 10.0 {
            a.step(1e-3);
            t += 1e-3;
            let s = a.state();
            top = top.max(s.velocity.norm());
            assert!(s.acceleration.norm() <= 1.0 + 1e-6, "{:?}", s.acceleration);
        }
        assert!(a.goal_reached());
        assert!((top - 0.25).abs() < 1e-6, "cruise {top}");
        // 0.6 m at 0.25 m/s with 0.25 s ramps: 0.6 / 0.25 + 0.25 = 2.65 s.
        assert!((t - 2.65).abs() < 0.05, "took {t}");
        let s = a.state();
        assert!((s.position - Vec3::new(-0.3, 0.4, 0.3)).norm() < 1e-6);
        assert!((s.rpy[1] - 0.3).abs() < 1e-9);
        assert_eq!(s.motion, MotionState::Idle);
    }

    #[test]
    fn following_stops_at_the_bounds_and_halt_is_immediate() {
        let mut a = arm();
        a.follow(Vec3::new(0.0, 0.0, -0.2));
        for _ in 0..5000 {
            a.step(1e-3);
        }
        let s = a.state();
        assert!((s.position.z - 0.05).abs() < 1e-3, "{:?}", s.position);
        assert!(s.velocity.norm() < 1e-3);
        a.follow(Vec3::new(0.2, 0.0, 0.0));
        for _ in 0..300 {
            a.step(1e-3);
        }
        assert!(a.state().velocity.x > 0.19);
        a.halt();
        assert_eq!(a.state().velocity, Vec3::zeros());
        a.step(1e-3);
        assert_eq!(a.state().motion, MotionState::Halted);
        assert!(a.goal(a.state().pose(), None).is_err());
        a.release();
        assert_eq!(a.state().motion, MotionState::Idle);
    }

    #[test]
    fn goals_outside_the_bounds_are_refused() {
        let mut a = arm();
        let err = a
            .goal(
                Pose {
                    position_m: [0.0, 2.0, 0.3],
                    rpy_rad: [0.0; 3],
                },
                None,
            )
            .unwrap_err();
        assert!(err.contains("outside"), "{err}");
    }

    #[test]
    fn a_tilted_armor_sees_gravity_in_its_own_frame() {
        let mut a = arm();
        a.rpy = [0.0, std::f64::consts::FRAC_PI_2, 0.0];
        let m = a.state().armor_motion();
        // Pitched 90 degrees about y: the armor's x axis points down.
        assert!(
            (m.gravity - Vec3::new(STANDARD_GRAVITY, 0.0, 0.0)).norm() < 1e-9,
            "{:?}",
            m.gravity
        );
    }
}
