//! Box motion: closed-form vertical sine with a smooth amplitude ramp.
//!
//! z_box(t) = A·s(τ)·sin(2πf(t−t₀)), τ = (t−t₀)/T_ramp clamped to [0, 1], with the smoothstep ramp
//! s(τ) = τ²(3−2τ) **(ours)**: s(0) = 0, s(1) = 1, s'(0) = s'(1) = 0, so the box velocity is
//! continuous when shaking starts and when the ramp ends. The velocity and acceleration returned
//! are the exact time derivatives of this position (ramp term included). Before t₀ (settling) and
//! without a drive the box is at rest at z = 0. The pose is evaluated in closed form every step,
//! never integrated.
use super::vec::V3;
use crate::scenario::DriveConfig;
use std::f64::consts::PI;

/// Box pose along world z at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoxPose {
    /// Displacement (m).
    pub z_m: f64,
    /// Velocity (m/s).
    pub v_m_per_s: f64,
    /// Acceleration (m/s²).
    pub a_m_per_s2: f64,
}

impl BoxPose {
    /// Velocity of the box and so of every wall (m/s): vertical, the pose's velocity.
    #[inline]
    pub fn wall_velocity(&self) -> V3 {
        V3::new(0.0, 0.0, self.v_m_per_s)
    }
}

/// A vertical sine drive with its start time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Displacement amplitude A (m); 0 for no drive.
    pub amplitude_m: f64,
    /// Frequency f (Hz).
    pub frequency_hz: f64,
    /// Ramp-up time (s); 0 means a sudden start.
    pub ramp_up_s: f64,
    /// Start time t₀ (s); `f64::INFINITY` while not started.
    pub start_s: f64,
}

impl Drive {
    /// The drive of a scenario, not yet started. `None` → zero amplitude.
    /// A = a/(2πf)² when the acceleration amplitude is given.
    pub fn from_config(cfg: &DriveConfig) -> Drive {
        match cfg {
            DriveConfig::None => Drive {
                amplitude_m: 0.0,
                frequency_hz: 0.0,
                ramp_up_s: 0.0,
                start_s: f64::INFINITY,
            },
            DriveConfig::Sine {
                acceleration_amplitude_m_per_s2,
                displacement_amplitude_m,
                frequency_hz,
                ramp_up_s,
                ..
            } => {
                let w = 2.0 * PI * frequency_hz;
                let amplitude_m = match (displacement_amplitude_m, acceleration_amplitude_m_per_s2)
                {
                    (Some(d), _) => *d,
                    (None, Some(a)) => a / (w * w),
                    (None, None) => 0.0,
                };
                Drive {
                    amplitude_m,
                    frequency_hz: *frequency_hz,
                    ramp_up_s: ramp_up_s.max(0.0),
                    start_s: f64::INFINITY,
                }
            }
        }
    }

    /// Whether the drive moves the box at all.
    pub fn is_active(&self) -> bool {
        self.amplitude_m != 0.0 && self.frequency_hz > 0.0
    }

    /// Exact pose at time `t_s`.
    #[inline]
    pub fn pose(&self, t_s: f64) -> BoxPose {
        if !self.is_active() || t_s <= self.start_s {
            return BoxPose::default();
        }
        let u = t_s - self.start_s;
        let w = 2.0 * PI * self.frequency_hz;
        let (sn, cs) = (w * u).sin_cos();
        let (s, ds, dds) = if self.ramp_up_s > 0.0 && u < self.ramp_up_s {
            let tr = self.ramp_up_s;
            let tau = u / tr;
            (
                tau * tau * (3.0 - 2.0 * tau),
                6.0 * tau * (1.0 - tau) / tr,
                (6.0 - 12.0 * tau) / (tr * tr),
            )
        } else {
            (1.0, 0.0, 0.0)
        };
        let a = self.amplitude_m;
        BoxPose {
            z_m: a * s * sn,
            v_m_per_s: a * (ds * sn + s * w * cs),
            a_m_per_s2: a * (dds * sn + 2.0 * ds * w * cs - s * w * w * sn),
        }
    }
}
