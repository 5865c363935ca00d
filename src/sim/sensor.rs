//! The simulated stand: an accelerometer triad on a turntable, seeded, with
//! ground truth. Pure: no files, no clock.
//!
//! Sensor model (eq. 3), in g:
//!
//! ```text
//! E = D(I) N R (G + b(I)) + q(R G) + ε
//! ```
//!
//! * `R` misalignment (three small rotations), `N` non-orthogonality (lower
//!   triangular, three small angles), `D(I)` per-axis scale;
//! * attitude dependence from the gravity load on the sensor mount: the
//!   axial load `cos I` and the radial load `sin I` shift bias and scale,
//!   `b(I) = b0 + βs sin I + βc (1 - cos I)`, `D(I) = 1 + k + κs sin I + κc (1 - cos I)`.
//!   A radial load term depends on |transverse gravity|, which no linear
//!   (12-parameter) model can represent; it is largest in relative terms near
//!   vertical, where `sin I` changes fastest;
//! * `q`: IEEE Std 1293 style second-order and cross-coupling terms of the
//!   acceleration along the sensor axes, `K2 a_i² + Kc a_i a_j`; at a fixed
//!   inclination these leave a 2T harmonic in tool face, which only the
//!   balance correction can take out;
//! * `ε`: white noise per axis.
//!
//! Distributions: Table 1 of the paper for scale, second order,
//! non-orthogonality, misalignment, bias and noise. The paper gives none for
//! the load drift and cross-coupling; the defaults are those of a
//! navigation-grade quartz-flex sensor in a tool housing (cross-coupling
//! ±20 µg/g², load drift ±100 µg and ±200 ppm over 0..90°).

use crate::core::attitude::Attitude;
use crate::sim::rng::Rng;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

const PPM: f64 = 1e-6;
const MICRO_G: f64 = 1e-6;

/// Half-widths of the uniform error distributions (and the noise σ).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorModel {
    pub scale_ppm: f64,
    pub second_order_ug_per_g2: f64,
    pub cross_coupling_ug_per_g2: f64,
    pub non_orthogonality_deg: f64,
    pub misalignment_deg: f64,
    pub bias_mg: f64,
    pub noise_mg: f64,
    pub load_bias_drift_ug: f64,
    pub load_scale_drift_ppm: f64,
}

impl Default for ErrorModel {
    fn default() -> Self {
        Self {
            scale_ppm: 5000.0,
            second_order_ug_per_g2: 5.0,
            cross_coupling_ug_per_g2: 20.0,
            non_orthogonality_deg: 0.5,
            misalignment_deg: 1.0,
            bias_mg: 1.0,
            noise_mg: 0.01,
            load_bias_drift_ug: 100.0,
            load_scale_drift_ppm: 200.0,
        }
    }
}

/// One drawn sensor: the ground truth a calibration should recover.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SensorTruth {
    pub scale: [f64; 3],
    pub bias_g: [f64; 3],
    pub non_orthogonality_rad: [f64; 3],
    pub misalignment_rad: [f64; 3],
    pub second_order: [f64; 3],
    /// Per axis i: coefficients of `a_i a_(i+1)` and `a_i a_(i+2)`, g/g².
    pub cross_coupling: [[f64; 2]; 3],
    pub bias_drift_radial_g: [f64; 3],
    pub bias_drift_axial_g: [f64; 3],
    pub scale_drift_radial: [f64; 3],
    pub scale_drift_axial: [f64; 3],
    pub noise_g: f64,
}

fn draw3(rng: &mut Rng, half_width: f64) -> [f64; 3] {
    [
        rng.symmetric(half_width),
        rng.symmetric(half_width),
        rng.symmetric(half_width),
    ]
}

impl SensorTruth {
    pub fn draw(model: &ErrorModel, rng: &mut Rng) -> Self {
        Self {
            scale: draw3(rng, model.scale_ppm * PPM),
            bias_g: draw3(rng, model.bias_mg * 1e-3),
            non_orthogonality_rad: draw3(rng, model.non_orthogonality_deg.to_radians()),
            misalignment_rad: draw3(rng, model.misalignment_deg.to_radians()),
            second_order: draw3(rng, model.second_order_ug_per_g2 * MICRO_G),
            cross_coupling: [0, 1, 2].map(|_| {
                let h = model.cross_coupling_ug_per_g2 * MICRO_G;
                [rng.symmetric(h), rng.symmetric(h)]
            }),
            bias_drift_radial_g: draw3(rng, model.load_bias_drift_ug * MICRO_G),
            bias_drift_axial_g: draw3(rng, model.load_bias_drift_ug * MICRO_G),
            scale_drift_radial: draw3(rng, model.load_scale_drift_ppm * PPM),
            scale_drift_axial: draw3(rng, model.load_scale_drift_ppm * PPM),
            noise_g: model.noise_mg * 1e-3,
        }
    }

    /// A perfect sensor with the given noise, for tests.
    pub fn ideal(noise_g: f64) -> Self {
        Self {
            scale: [0.0; 3],
            bias_g: [0.0; 3],
            non_orthogonality_rad: [0.0; 3],
            misalignment_rad: [0.0; 3],
            second_order: [0.0; 3],
            cross_coupling: [[0.0; 2]; 3],
            bias_drift_radial_g: [0.0; 3],
            bias_drift_axial_g: [0.0; 3],
            scale_drift_radial: [0.0; 3],
            scale_drift_axial: [0.0; 3],
            noise_g,
        }
    }

    fn rotation(&self) -> Matrix3<f64> {
        let [rx, ry, rz] = self.misalignment_rad;
        *Rotation3::from_euler_angles(rx, ry, rz).matrix()
    }

    fn non_orthogonality(&self) -> Matrix3<f64> {
        let [a, b, c] = self.non_orthogonality_rad;
        Matrix3::new(1.0, 0.0, 0.0, a, 1.0, 0.0, b, c, 1.0)
    }

    /// `D(I) N R` and `b(I)` at the inclination of `g`.
    fn linear_terms(&self, g: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        let norm = g.norm();
        let (radial, axial) = (g.x.hypot(g.y) / norm, 1.0 + g.z / norm); // sin I, 1 - cos I
        let scale = Vector3::from_fn(|i, _| {
            1.0 + self.scale[i]
                + self.scale_drift_radial[i] * radial
                + self.scale_drift_axial[i] * axial
        });
        let bias = Vector3::from_fn(|i, _| {
            self.bias_g[i]
                + self.bias_drift_radial_g[i] * radial
                + self.bias_drift_axial_g[i] * axial
        });
        let s = Matrix3::from_diagonal(&scale) * self.non_orthogonality() * self.rotation();
        (s, bias)
    }

    fn second_order_terms(&self, g: &Vector3<f64>) -> Vector3<f64> {
        let a = self.rotation() * g;
        Vector3::from_fn(|i, _| {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            self.second_order[i] * a[i] * a[i]
                + self.cross_coupling[i][0] * a[i] * a[j]
                + self.cross_coupling[i][1] * a[i] * a[k]
        })
    }

    /// Noiseless sensor output for true gravity `g` (in g).
    pub fn output(&self, g: &Vector3<f64>) -> Vector3<f64> {
        let (s, b) = self.linear_terms(g);
        s * (g + b) + self.second_order_terms(g)
    }

    /// One noisy sample for true gravity `g` (in g): the output plus
    /// independent noise on each axis.
    pub fn sample(&self, g: &Vector3<f64>, rng: &mut Rng) -> Vector3<f64> {
        self.output(g) + Vector3::from_fn(|_, _| self.noise_g * rng.normal())
    }

    /// The exact inverse of `output`: the best any calibration can do with a
    /// noisy sample, which is what defines the noise floor.
    pub fn invert(&self, e: &Vector3<f64>) -> Vector3<f64> {
        let mut g = Vector3::new(0.0, 0.0, -1.0);
        for _ in 0..50 {
            let (s, b) = self.linear_terms(&g);
            let next = s.try_inverse().expect("sensor matrix near identity")
                * (e - self.second_order_terms(&g))
                - b;
            let step = (next - g).norm();
            g = next;
            if step < 1e-16 {
                break;
            }
        }
        g
    }
}

/// How the stand positions the tool and what it reads back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Turntable {
    /// References are the true attitude.
    Ideal,
    /// Moves in whole encoder counts and reads them back; the true attitude
    /// differs from the reading by a positioning error per station and axis.
    Real {
        encoder_deg: f64,
        positioning_sigma_deg: f64,
    },
}

impl Turntable {
    /// The stand of the issue: 0.018° encoder counts, 0.001° positioning error.
    pub const REAL: Turntable = Turntable::Real {
        encoder_deg: 0.018,
        positioning_sigma_deg: 0.001,
    };

    /// Where the stand ends up for a commanded attitude: (reading, truth).
    pub fn position(&self, commanded: Attitude, rng: &mut Rng) -> (Attitude, Attitude) {
        match *self {
            Turntable::Ideal => {
                let a = Attitude {
                    inclination: commanded.inclination,
                    toolface: crate::core::attitude::wrap_toolface(commanded.toolface),
                };
                (a, a)
            }
            Turntable::Real {
                encoder_deg,
                positioning_sigma_deg,
            } => {
                let counts = |rad: f64| (rad.to_degrees() / encoder_deg).round() * encoder_deg;
                let reading = Attitude::from_degrees(
                    counts(commanded.inclination),
                    counts(commanded.toolface),
                );
                let reading = Attitude {
                    inclination: reading.inclination,
                    toolface: crate::core::attitude::wrap_toolface(reading.toolface),
                };
                let sigma = positioning_sigma_deg.to_radians();
                let moved = Attitude {
                    inclination: reading.inclination + sigma * rng.normal(),
                    toolface: reading.toolface + sigma * rng.normal(),
                };
                (reading, Attitude::from_gravity(&moved.gravity()))
            }
        }
    }
}

/// One simulated sample with everything known about it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSample {
    pub station: usize,
    /// Sensor output, g.
    pub accel_g: Vector3<f64>,
    /// What the stand's encoders read.
    pub reference: Attitude,
    /// Where the tool really was.
    pub truth: Attitude,
    /// The exact sensor model applied to this noisy sample.
    pub floor: Attitude,
}

/// Visits `stations` (commanded attitudes) in order and takes
/// `samples_per_station` noisy samples at each.
pub fn simulate(
    sensor: &SensorTruth,
    turntable: Turntable,
    stations: &[Attitude],
    samples_per_station: usize,
    rng: &mut Rng,
) -> Vec<SimSample> {
    let mut out = Vec::with_capacity(stations.len() * samples_per_station);
    for (station, &commanded) in stations.iter().enumerate() {
        let (reference, truth) = turntable.position(commanded, rng);
        for _ in 0..samples_per_station {
            let accel_g = sensor.sample(&truth.gravity(), rng);
            out.push(SimSample {
                station,
                accel_g,
                reference,
                truth,
                floor: Attitude::from_gravity(&sensor.invert(&accel_g)),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_recovers_gravity_exactly() {
        let mut rng = Rng::new(3);
        let sensor = SensorTruth::draw(&ErrorModel::default(), &mut rng);
        for &(i, t) in &[
            (0.0, 0.0),
            (1.8, 33.0),
            (60.0, 200.0),
            (120.0, 359.0),
            (180.0, 5.0),
        ] {
            let g = Attitude::from_degrees(i, t).gravity();
            let back = sensor.invert(&sensor.output(&g));
            assert!((back - g).norm() < 1e-14, "{i} {t}: {}", (back - g).norm());
        }
    }

    #[test]
    fn real_turntable_reads_whole_counts() {
        let mut rng = Rng::new(1);
        let (reading, truth) =
            Turntable::REAL.position(Attitude::from_degrees(10.0, 5.0), &mut rng);
        assert!((reading.inclination.to_degrees() - 10.008).abs() < 1e-9);
        assert!((reading.toolface.to_degrees() - 5.004).abs() < 1e-9);
        let off = (truth.inclination - reading.inclination).abs().to_degrees();
        assert!(off > 0.0 && off < 0.006);
    }
}
