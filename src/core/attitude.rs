//! Attitude from gravity and back (paper eq. 1).
//!
//! Tool frame: z along the tool axis, towards the bit. An accelerometer reads
//! specific force (REP 145: at rest, the reaction to gravity, pointing up),
//! so a tool hanging straight down (I = 0) reads `[0, 0, -1]` g, and the
//! normalised reading is `G` of eq. 1.

use nalgebra::Vector3;
use std::f64::consts::TAU;

/// Standard gravity, the unit that converts m/s² to g.
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// Inclination and gravity tool face, radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// Angle between the tool axis and vertical, [0, π].
    pub inclination: f64,
    /// Gravity tool face, [0, 2π).
    pub toolface: f64,
}

impl Attitude {
    pub fn from_degrees(inclination_deg: f64, toolface_deg: f64) -> Self {
        Self {
            inclination: inclination_deg.to_radians(),
            toolface: toolface_deg.to_radians(),
        }
    }

    /// Unit gravity vector in the tool frame (eq. 1).
    pub fn gravity(&self) -> Vector3<f64> {
        let (si, ci) = self.inclination.sin_cos();
        let (st, ct) = self.toolface.sin_cos();
        Vector3::new(si * ct, si * st, -ci)
    }

    /// Unit vectors along which gravity moves when I and when T grow:
    /// `∂G/∂I = [cos I cos T, cos I sin T, sin I]` and `[-sin T, cos T, 0]`
    /// (`∂G/∂T` over sin I). An error's components along them are dI and
    /// dT·sin I.
    pub fn tangents(&self) -> (Vector3<f64>, Vector3<f64>) {
        let (si, ci) = self.inclination.sin_cos();
        let (st, ct) = self.toolface.sin_cos();
        (
            Vector3::new(ci * ct, ci * st, si),
            Vector3::new(-st, ct, 0.0),
        )
    }

    /// Inverse of eq. 1. The magnitude of `g` does not matter. Exactly on the
    /// axis (`gx = gy = 0`) tool face is undefined and reported as 0; the
    /// caller flags tool face unreliable below its near-vertical threshold.
    pub fn from_gravity(g: &Vector3<f64>) -> Self {
        // sqrt of the sum rather than hypot: |g| is near 1, and hypot is slower.
        // The root is taken while the tool face's atan2 runs, which does
        // not wait for it.
        let radial = (g.x * g.x + g.y * g.y).sqrt();
        let toolface = wrap_toolface(g.y.atan2(g.x));
        Self {
            inclination: radial.atan2(-g.z),
            toolface,
        }
    }
}

/// Maps any angle to [0, 2π). The common case (an `atan2` result) takes
/// one comparison; `rem_euclid` (an fmod) only for the rest. A tiny negative
/// input rounds to exactly 2π, which is folded back to 0.
pub fn wrap_toolface(angle: f64) -> f64 {
    let wrapped = if (0.0..TAU).contains(&angle) {
        angle
    } else if (-TAU..0.0).contains(&angle) {
        angle + TAU
    } else {
        angle.rem_euclid(TAU)
    };
    if wrapped >= TAU { 0.0 } else { wrapped }
}

/// Signed smallest difference `a - b` of two angles, in (-π, π].
pub fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    if d > std::f64::consts::PI { d - TAU } else { d }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_over_the_sphere() {
        for i in 1..36 {
            for t in 0..72 {
                let a = Attitude::from_degrees(i as f64 * 5.0, t as f64 * 5.0);
                let b = Attitude::from_gravity(&(a.gravity() * 9.8));
                assert!((a.inclination - b.inclination).abs() < 1e-12);
                assert!(angle_difference(a.toolface, b.toolface).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn vertical_and_wrap_are_defined() {
        let down = Attitude::from_gravity(&Vector3::new(0.0, 0.0, -1.0));
        assert_eq!(down.inclination, 0.0);
        assert_eq!(down.toolface, 0.0);
        let up = Attitude::from_gravity(&Vector3::new(0.0, 0.0, 1.0));
        assert!((up.inclination - std::f64::consts::PI).abs() < 1e-15);
        let just_below = Attitude::from_gravity(&Vector3::new(1.0, -1e-300, -1.0));
        assert!(just_below.toolface >= 0.0 && just_below.toolface < TAU);
        assert_eq!(wrap_toolface(-1e-18), 0.0);
        assert!((angle_difference(0.01, TAU - 0.01) - 0.02).abs() < 1e-12);
    }
}
