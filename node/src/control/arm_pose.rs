//! The armor's pose from a real arm's driver (`ros2.pose_topic`): its
//! orientation gives the gravity compensation, its positions' second
//! difference the inertia compensation; a pose that stops coming is a
//! sensor fault.

use super::Control;
use haptic_core::config::NodeConfig;
use haptic_core::math::Vec3;

/// A real arm's acceleration from its poses is smoothed over this, s.
const POSE_SMOOTHING_S: f64 = 0.02;

/// One pose of the armor from a real arm's driver (a PoseStamped), base
/// frame: its stamp (the driver's clock), position and orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    pub stamp_s: f64,
    pub position_m: [f64; 3],
    /// x, y, z, w.
    pub orientation: [f64; 4],
}

/// The armor's pose from a real arm's driver: its orientation replaces the
/// simulated arm's in the gravity compensation and its positions' second
/// difference the simulated arm's acceleration in the inertia
/// compensation; a pose that stops coming is a sensor fault.
#[derive(Debug, Clone)]
pub(super) struct ArmPose {
    topic: String,
    timeout_s: f64,
    /// The armor's acceleration, base frame, from the poses' positions.
    acceleration: haptic_core::compensation::PoseAcceleration,
    /// When the last pose arrived (loop time), and the first tick.
    last_t: Option<f64>,
    first_t: Option<f64>,
    /// The armor frame in the base frame.
    pub(super) rotation: Option<nalgebra::Rotation3<f64>>,
    /// Why it is stale, as of the last tick.
    pub(super) stale: Option<String>,
}

impl ArmPose {
    /// The pose a node's configuration asks for, if any (a topic, with
    /// ROS 2 on).
    pub(super) fn configured(config: &NodeConfig) -> Option<ArmPose> {
        let topic = config
            .ros2
            .pose_topic
            .as_ref()
            .filter(|_| config.ros2.enabled)?;
        Some(ArmPose {
            topic: topic.clone(),
            timeout_s: config.ros2.pose_timeout_s,
            // Smoothed over two poses at 100 Hz; a pose after more than the
            // timeout starts it over.
            acceleration: haptic_core::compensation::PoseAcceleration::new(
                POSE_SMOOTHING_S,
                config.ros2.pose_timeout_s,
                config.arm.max_accel_mps2,
            ),
            last_t: None,
            first_t: None,
            rotation: None,
            stale: None,
        })
    }

    /// Whether the pose is stale at `t`: the reason when it just became so
    /// (said once; `stale` keeps it for resets), `None` otherwise.
    pub(super) fn judge(&mut self, t: f64) -> Option<String> {
        let since = self.last_t.unwrap_or(*self.first_t.get_or_insert(t));
        let age = t - since;
        if age <= self.timeout_s {
            self.stale = None;
            return None;
        }
        if self.stale.is_some() {
            return None;
        }
        let why = match self.last_t {
            Some(_) => format!(
                "the arm's pose on {} is {:.0} ms old",
                self.topic,
                age * 1e3
            ),
            None => format!("no arm pose on {} for {:.0} ms", self.topic, age * 1e3),
        };
        self.stale = Some(why.clone());
        Some(why)
    }
}

impl Control {
    /// The armor's pose from a real arm's driver arrived at loop time `t`:
    /// its orientation is used from now on, its position for the
    /// acceleration. Refused, with the reason, when its orientation is not
    /// a rotation, a number is not finite, or no pose topic is configured.
    pub fn arm_pose(&mut self, t: f64, pose: PoseSample) -> Result<(), String> {
        let Some(p) = self.arm_pose.as_mut() else {
            return Err("no ros2.pose_topic is configured".into());
        };
        if !pose.stamp_s.is_finite() || !pose.position_m.iter().all(|x| x.is_finite()) {
            return Err(format!(
                "the stamp {} or position {:?} is not finite",
                pose.stamp_s, pose.position_m
            ));
        }
        let orientation = pose.orientation;
        let [x, y, z, w] = orientation;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !n.is_finite() || (n - 1.0).abs() > 0.01 {
            return Err(format!(
                "the orientation {orientation:?} is not a unit quaternion (norm {n:.3})"
            ));
        }
        p.rotation = Some(nalgebra::UnitQuaternion::from_quaternion(q).to_rotation_matrix());
        p.acceleration
            .push(pose.stamp_s, Vec3::from(pose.position_m));
        p.last_t = Some(t);
        Ok(())
    }

    /// Gravity and acceleration in the armor frame: the real arm's, from
    /// its poses, when it gives them; else the simulated arm's.
    pub(super) fn armor_motion(&self) -> haptic_core::pipeline::Motion {
        match self.arm_pose.as_ref() {
            Some(ArmPose {
                rotation: Some(r),
                acceleration,
                ..
            }) => haptic_core::pipeline::Motion {
                gravity: r.transpose() * Vec3::new(0.0, 0.0, -haptic_core::math::STANDARD_GRAVITY),
                acceleration: r.transpose() * acceleration.get(),
            },
            _ => self.arm.state().armor_motion(),
        }
    }
}
