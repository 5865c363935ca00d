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
        let toolface = wrap_toolface(atan2(g.y, g.x));
        Self {
            inclination: atan2(radial, -g.z),
            toolface,
        }
    }
}

/// `y.atan2(x)`, inlined: the library's call was a third of the live path
/// (`perf`), two per sample. One division and a polynomial, whose chain
/// the two calls of a sample run side by side. Within 2 ulp of the
/// library's over the plane (`tests`); the library's own where the larger
/// of `|x|`, `|y|` is zero, infinite or NaN (a NaN gives NaN either way).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (low, high) = if swap { (ax, ay) } else { (ay, ax) };
    // Zero, infinite or NaN (a NaN fails both comparisons or stays NaN).
    if !(high > 0.0 && high < f64::INFINITY) {
        return y.atan2(x);
    }
    // atan(low/high) on [0, 1]; above tan(π/8) as π/4 + atan((l-h)/(l+h)),
    // so that the polynomial only needs |a| ≤ √2 - 1.
    let reduce = low > (std::f64::consts::SQRT_2 - 1.0) * high;
    let (a, offset) = if reduce {
        ((low - high) / (low + high), FRAC_PI_4)
    } else {
        (low / high, 0.0)
    };
    let t = a * a;
    // atan(a) = a (1 + t P(t)): P interpolated at Chebyshev nodes of
    // [0, 3 - 2√2], 2.8e-18 from atan there; evaluated by Estrin's scheme,
    // whose products are independent.
    let t2 = t * t;
    let t4 = t2 * t2;
    let p01 = ATAN_P[1] * t + ATAN_P[0];
    let p23 = ATAN_P[3] * t + ATAN_P[2];
    let p45 = ATAN_P[5] * t + ATAN_P[4];
    let p67 = ATAN_P[7] * t + ATAN_P[6];
    let p89 = ATAN_P[9] * t + ATAN_P[8];
    let p03 = p23 * t2 + p01;
    let p47 = p67 * t2 + p45;
    let p8 = ATAN_P[10] * t2 + p89;
    let p = (p8 * t4 + p47) * t4 + p03;
    let mut angle = offset + (a + a * t * p);
    if swap {
        angle = FRAC_PI_2 - angle;
    }
    if x.is_sign_negative() {
        angle = PI - angle;
    }
    angle.copysign(y)
}

const ATAN_P: [f64; 11] = [
    -0.333_333_333_333_333_3,
    0.199_999_999_999_955_2,
    -0.142_857_142_846_665_42,
    0.111_111_110_152_563_61,
    -0.090_909_045_781_239_03,
    0.076_921_831_908_260_87,
    -0.066_645_114_473_819_48,
    0.058_581_489_128_022_1,
    -0.050_854_497_379_402_6,
    0.039_231_658_295_587_19,
    -0.019_176_887_119_062_26,
];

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

    /// Units in the last place between two angles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        assert_eq!(
            a.is_sign_negative(),
            b.is_sign_negative(),
            "{a} against {b}"
        );
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn atan2_is_the_librarys_within_two_ulp() {
        // Directions over the whole turn, finely near the axes and the
        // diagonals (where the reduction switches), at magnitudes from
        // subnormal to near overflow.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst = 0;
        for k in 0..400_000 {
            let angle = match k % 4 {
                0 => next() * TAU,
                1 => (next() - 0.5) * 1e-6 + (k % 8) as f64 * std::f64::consts::FRAC_PI_4,
                2 => (next() - 0.5) * 1e-12 + (k % 16) as f64 * std::f64::consts::FRAC_PI_8,
                _ => (next() - 0.5) * 1e-300,
            };
            let magnitude = 10f64.powf(next() * 600.0 - 300.0);
            let (y, x) = (angle.sin() * magnitude, angle.cos() * magnitude);
            let (ours, library) = (atan2(y, x), y.atan2(x));
            let u = ulps(ours, library);
            assert!(
                u <= 2,
                "atan2({y:e}, {x:e}) = {ours:e}, the library's {library:e}"
            );
            worst = worst.max(u);
        }
        assert!(worst > 0, "the test would not see a difference");
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            5e-324,
            -5e-324,
        ];
        for y in special {
            for x in special {
                let (ours, library) = (atan2(y, x), y.atan2(x));
                assert!(
                    ours.to_bits() == library.to_bits()
                        || ulps(ours, library) <= 2
                        || (ours.is_nan() && library.is_nan()),
                    "atan2({y}, {x}) = {ours}, the library's {library}"
                );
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
