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
//!
//! That is family (a). Two more families, written so that no stage of the
//! fit was designed around them (README: "Simulator families"):
//!
//! * (b) IEEE Std 1293's pendulous-accelerometer model on every axis. In the
//!   misaligned, non-orthogonal sensing frame `a = N R G`, axis i with
//!   pendulous axis p = i+1 and output axis o = i+2 (cyclic) reads
//!   `E_i = K1_i (b_i + a_i + K2 a_i² + K3 a_i³ + Kip a_i a_p + Kio a_i a_o + δp a_p + δo a_o)`,
//!   K2 ±5 µg/g², K3 ±2 µg/g³, Kip and Kio ±20 µg/g², δ ±0.5 mrad; bias and
//!   scale drift with the loads in other shapes than (a)'s:
//!   `b_i(I) = b0 + βr sin 2I + βa (1 - cos I)²` (±50 µg),
//!   `K1_i(I) = 1 + k + κr sin² I + κa (1 - cos I)³` (±200 ppm).
//! * (c) family (a) plus tool-face-periodic terms, 2T and 3T on every axis,
//!   amplitudes up to 10 µg at any tilt (a case asymmetry that follows the
//!   direction of the radial load, not its size); and a stand whose errors
//!   are correlated (`CorrelatedStand`).

use crate::core::attitude::Attitude;
use crate::core::stations::StandAccuracy;
use crate::sim::rng::Rng;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

const PPM: f64 = 1e-6;
const MICRO_G: f64 = 1e-6;

/// Which error model a simulated sensor follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// Eq. 3 with load drift and second-order terms (this module's first model).
    #[default]
    A,
    /// IEEE Std 1293 pendulous model on every axis.
    B,
    /// (a) with 2T/3T tool-face terms and a stand with correlated errors.
    C,
}

impl Family {
    pub const ALL: [Family; 3] = [Family::A, Family::B, Family::C];

    pub fn name(self) -> &'static str {
        match self {
            Family::A => "a",
            Family::B => "b",
            Family::C => "c",
        }
    }

    pub fn parse(s: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == s)
    }

    /// Whether this family's stand has errors shared by stations: (c) on a
    /// stand that is not exact.
    pub fn correlated_stand(self, stand: StandAccuracy) -> bool {
        self == Family::C && stand != StandAccuracy::EXACT
    }
}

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
    #[serde(default)]
    pub family: Family,
    /// Family (b): K3, µg/g³.
    #[serde(default)]
    pub third_order_ug_per_g3: f64,
    /// Family (b): cross-axis sensitivity δ, mrad.
    #[serde(default)]
    pub cross_axis_mrad: f64,
    /// Family (c): 2T and 3T amplitudes, µg.
    #[serde(default)]
    pub periodic_ug: f64,
    /// Family (c): its stand errs at each station on its own, as (a)'s and
    /// (b)'s do, without the tilt offsets and the wobble its stations
    /// otherwise share: a sensor with 2T and 3T terms on an ordinary stand.
    #[serde(default)]
    pub independent_stand: bool,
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
            family: Family::A,
            third_order_ug_per_g3: 0.0,
            cross_axis_mrad: 0.0,
            periodic_ug: 0.0,
            independent_stand: false,
        }
    }
}

impl ErrorModel {
    /// The stated distributions of one family, with `noise_ug` per sample
    /// (1σ, µg) where given.
    pub fn family(family: Family, noise_ug: Option<f64>) -> Self {
        let base = ErrorModel {
            family,
            noise_mg: noise_ug.map_or(0.01, |n| n * 1e-3),
            ..ErrorModel::default()
        };
        match family {
            Family::A => base,
            Family::B => ErrorModel {
                load_bias_drift_ug: 50.0,
                third_order_ug_per_g3: 2.0,
                cross_axis_mrad: 0.5,
                ..base
            },
            Family::C => ErrorModel {
                periodic_ug: 10.0,
                ..base
            },
        }
    }
}

impl ErrorModel {
    /// Whether this model's runs on a stand of `accuracy` have errors that
    /// stations share (family (c) on a real stand, unless its stand is
    /// independent).
    pub fn correlated_stand(&self, accuracy: StandAccuracy) -> bool {
        crate::sim::exact::Form::of(self).shared_errors(accuracy)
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
    #[serde(default)]
    pub family: Family,
    /// Family (b): K3 per axis, g/g³.
    #[serde(default)]
    pub third_order: [f64; 3],
    /// Family (b): δp, δo per axis, rad.
    #[serde(default)]
    pub cross_axis: [[f64; 2]; 3],
    /// Family (c): per axis the cos 2T, sin 2T, cos 3T, sin 3T terms, g.
    #[serde(default)]
    pub periodic: [[f64; 4]; 3],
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
        let mut truth = Self {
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
            family: model.family,
            third_order: [0.0; 3],
            cross_axis: [[0.0; 2]; 3],
            periodic: [[0.0; 4]; 3],
        };
        // Drawn after (a)'s numbers, so that family (a)'s seeds stay as they were.
        match model.family {
            Family::A => {}
            Family::B => {
                truth.third_order = draw3(rng, model.third_order_ug_per_g3 * MICRO_G);
                let d = model.cross_axis_mrad * 1e-3;
                truth.cross_axis = [0, 1, 2].map(|_| [rng.symmetric(d), rng.symmetric(d)]);
            }
            Family::C => {
                truth.periodic = [0, 1, 2].map(|_| {
                    let mut terms = [0.0; 4];
                    for k in 0..2 {
                        let amplitude = rng.uniform01() * model.periodic_ug * MICRO_G;
                        let phase = rng.uniform01() * std::f64::consts::TAU;
                        terms[2 * k] = amplitude * phase.cos();
                        terms[2 * k + 1] = amplitude * phase.sin();
                    }
                    terms
                });
            }
        }
        truth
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
            family: Family::A,
            third_order: [0.0; 3],
            cross_axis: [[0.0; 2]; 3],
            periodic: [[0.0; 4]; 3],
        }
    }

    /// The numbers of this family's model, in a fixed order, for fitting
    /// the exact form (the noise is not a model number).
    pub fn model_numbers_mut(&mut self) -> Vec<&mut f64> {
        let mut v: Vec<&mut f64> = Vec::new();
        v.extend(self.scale.iter_mut());
        v.extend(self.bias_g.iter_mut());
        v.extend(self.non_orthogonality_rad.iter_mut());
        v.extend(self.misalignment_rad.iter_mut());
        v.extend(self.second_order.iter_mut());
        v.extend(self.cross_coupling.iter_mut().flatten());
        v.extend(self.bias_drift_radial_g.iter_mut());
        v.extend(self.bias_drift_axial_g.iter_mut());
        v.extend(self.scale_drift_radial.iter_mut());
        v.extend(self.scale_drift_axial.iter_mut());
        match self.family {
            Family::A => {}
            Family::B => {
                v.extend(self.third_order.iter_mut());
                v.extend(self.cross_axis.iter_mut().flatten());
            }
            Family::C => v.extend(self.periodic.iter_mut().flatten()),
        }
        v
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

    /// Family (b): the pendulous model of every axis.
    fn pendulous_output(&self, g: &Vector3<f64>) -> Vector3<f64> {
        let norm = g.norm();
        let (sin_i, cos_i) = (g.x.hypot(g.y) / norm, -g.z / norm);
        let a = self.non_orthogonality() * self.rotation() * g;
        Vector3::from_fn(|i, _| {
            let (p, o) = ((i + 1) % 3, (i + 2) % 3);
            let bias = self.bias_g[i]
                + self.bias_drift_radial_g[i] * 2.0 * sin_i * cos_i
                + self.bias_drift_axial_g[i] * (1.0 - cos_i).powi(2);
            let scale = 1.0
                + self.scale[i]
                + self.scale_drift_radial[i] * sin_i * sin_i
                + self.scale_drift_axial[i] * (1.0 - cos_i).powi(3);
            let [k_ip, k_io] = self.cross_coupling[i];
            let [d_p, d_o] = self.cross_axis[i];
            scale
                * (bias
                    + a[i]
                    + self.second_order[i] * a[i] * a[i]
                    + self.third_order[i] * a[i].powi(3)
                    + k_ip * a[i] * a[p]
                    + k_io * a[i] * a[o]
                    + d_p * a[p]
                    + d_o * a[o])
        })
    }

    /// Family (c): 2T and 3T terms of the radial load's direction. Where
    /// that direction vanishes (vertical, up or down) so must they, or the
    /// output would jump there and have no inverse: they fade out
    /// smoothly over the last `PERIODIC_FADE_RAD` to vertical, short of
    /// every plan's test points.
    fn periodic_terms(&self, g: &Vector3<f64>) -> Vector3<f64> {
        let radial = g.x.hypot(g.y);
        if radial == 0.0 {
            return Vector3::zeros();
        }
        let x = (radial / g.norm() / PERIODIC_FADE_RAD.sin()).min(1.0);
        let fade = x * x * (3.0 - 2.0 * x);
        let (c1, s1) = (g.x / radial, g.y / radial);
        let (c2, s2) = (c1 * c1 - s1 * s1, 2.0 * s1 * c1);
        let (c3, s3) = (c2 * c1 - s2 * s1, s2 * c1 + c2 * s1);
        Vector3::from_fn(|i, _| {
            let p = &self.periodic[i];
            fade * (p[0] * c2 + p[1] * s2 + p[2] * c3 + p[3] * s3)
        })
    }

    /// Noiseless sensor output for true gravity `g` (in g).
    pub fn output(&self, g: &Vector3<f64>) -> Vector3<f64> {
        match self.family {
            Family::B => self.pendulous_output(g),
            Family::A | Family::C => {
                let (s, b) = self.linear_terms(g);
                let out = s * (g + b) + self.second_order_terms(g);
                if self.family == Family::C {
                    out + self.periodic_terms(g)
                } else {
                    out
                }
            }
        }
    }

    /// One noisy sample for true gravity `g` (in g): the output plus
    /// independent noise on each axis.
    pub fn sample(&self, g: &Vector3<f64>, rng: &mut Rng) -> Vector3<f64> {
        self.output(g) + Vector3::from_fn(|_, _| self.noise_g * rng.normal())
    }

    /// The exact inverse of `output`: the best any calibration can do with a
    /// noisy sample, which is what defines the noise floor.
    pub fn invert(&self, e: &Vector3<f64>) -> Vector3<f64> {
        if self.family != Family::A {
            return self.invert_newton(e);
        }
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

    /// Newton's method with a finite-difference Jacobian, refreshed twice and
    /// then held (the model is within 1% of linear).
    fn invert_newton(&self, e: &Vector3<f64>) -> Vector3<f64> {
        let jacobian = |g: &Vector3<f64>| {
            let h = 1e-6;
            let mut j = Matrix3::zeros();
            for c in 0..3 {
                let mut d = Vector3::zeros();
                d[c] = h;
                j.set_column(
                    c,
                    &((self.output(&(g + d)) - self.output(&(g - d))) / (2.0 * h)),
                );
            }
            j.try_inverse().expect("sensor model near identity")
        };
        let mut g = *e;
        let mut inverse = jacobian(&g);
        for iteration in 0..60 {
            let step = inverse * (e - self.output(&g));
            g += step;
            if step.norm() < 1e-16 {
                break;
            }
            if iteration < 2 {
                inverse = jacobian(&g);
            }
        }
        g
    }
}

/// Family (c)'s tool-face terms fade out within this of vertical (0.1°).
pub const PERIODIC_FADE_RAD: f64 = 0.1 * std::f64::consts::PI / 180.0;

/// Family (c)'s stand: errors shared by stations, on top of the per-station
/// positioning error. A tilt-axis offset common to all stations at one
/// stand inclination (a tumble), and a 1T wobble of the tool-face axis
/// that tilts the tool by `wobble cos(T + ψ)`. Both follow the position the
/// stand moved to, as it reads it: a plan that asks for 10° and one that
/// asks for 10.008° move it to the same whole count, and the stand's error
/// there cannot depend on how the plan spelled the angle.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrelatedStand {
    pub tumble_offset_half_width_rad: f64,
    pub wobble_rad: f64,
    pub wobble_phase: f64,
    /// Drawn offsets, by the inclination read (`stations::angle_key`).
    pub offsets: std::collections::BTreeMap<i64, f64>,
    /// Whether the errors tilt the tool. Without, the stand still makes its
    /// draws, as it meets each inclination, so that a run without its
    /// shared errors keeps the seed's sensor and noise.
    pub applied: bool,
}

impl CorrelatedStand {
    /// The common offset is drawn from U[-this, this], degrees.
    pub const TUMBLE_OFFSET_HALF_WIDTH_DEG: f64 = 0.0005;
    /// The wobble's amplitude is drawn from U[0, this], degrees, its phase
    /// uniformly.
    pub const MAX_WOBBLE_DEG: f64 = 0.001;

    /// The 1σ of one offset and of each of the wobble's cos/sin components,
    /// radians, as these distributions give them.
    pub fn spread() -> (f64, f64) {
        (
            Self::TUMBLE_OFFSET_HALF_WIDTH_DEG.to_radians() / 3f64.sqrt(),
            Self::MAX_WOBBLE_DEG.to_radians() / 6f64.sqrt(),
        )
    }

    pub fn draw(rng: &mut Rng) -> Self {
        Self {
            tumble_offset_half_width_rad: Self::TUMBLE_OFFSET_HALF_WIDTH_DEG.to_radians(),
            wobble_rad: rng.uniform01() * Self::MAX_WOBBLE_DEG.to_radians(),
            wobble_phase: rng.uniform01() * std::f64::consts::TAU,
            offsets: Default::default(),
            applied: true,
        }
    }

    /// The inclination error the shared terms add at the stand position
    /// `read`.
    fn inclination_error(&mut self, read: Attitude, rng: &mut Rng) -> f64 {
        let key = crate::core::stations::angle_key(read.inclination);
        let half = self.tumble_offset_half_width_rad;
        let offset = *self
            .offsets
            .entry(key)
            .or_insert_with(|| rng.symmetric(half));
        offset + self.wobble_rad * (read.toolface + self.wobble_phase).cos()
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
    /// How well this stand's readings give the tool's attitude.
    pub fn accuracy(&self) -> StandAccuracy {
        match *self {
            Turntable::Ideal => StandAccuracy::EXACT,
            Turntable::Real {
                positioning_sigma_deg,
                ..
            } => StandAccuracy::from_degrees([positioning_sigma_deg; 2]),
        }
    }

    /// What a specification of this stand states for `model`'s runs: its
    /// accuracy, and where the model's stand has shared errors
    /// (`CorrelatedStand`), their spread.
    pub fn declared_accuracy(&self, model: &ErrorModel) -> StandAccuracy {
        let accuracy = self.accuracy();
        if model.correlated_stand(accuracy) {
            let (offset, wobble) = CorrelatedStand::spread();
            accuracy.with_shared_degrees([offset.to_degrees(), wobble.to_degrees()])
        } else {
            accuracy
        }
    }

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
    simulate_with(sensor, turntable, None, stations, samples_per_station, rng)
}

/// As `simulate`, with a stand whose errors are correlated (family c).
pub fn simulate_with(
    sensor: &SensorTruth,
    turntable: Turntable,
    mut correlated: Option<&mut CorrelatedStand>,
    stations: &[Attitude],
    samples_per_station: usize,
    rng: &mut Rng,
) -> Vec<SimSample> {
    let mut out = Vec::with_capacity(stations.len() * samples_per_station);
    for (station, &commanded) in stations.iter().enumerate() {
        let (reference, mut truth) = turntable.position(commanded, rng);
        if let Some(stand) = correlated.as_deref_mut() {
            let error = stand.inclination_error(reference, rng);
            if stand.applied {
                let tilted = Attitude {
                    inclination: truth.inclination + error,
                    toolface: truth.toolface,
                };
                truth = Attitude::from_gravity(&tilted.gravity());
            }
        }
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

    /// Family (c)'s tool-face terms vanish at vertical, so the output has
    /// an inverse there too (before, the floor of a test point at 0° or
    /// 180° came out NaN): every family, at and within a hair of vertical.
    #[test]
    fn every_family_inverts_at_and_near_vertical() {
        for family in [Family::A, Family::B, Family::C] {
            let mut rng = Rng::new(5);
            let sensor = SensorTruth::draw(&ErrorModel::family(family, None), &mut rng);
            for i in [0.0, 1e-4, 0.0007, 0.05, 0.2, 1.8, 179.95, 179.9993, 180.0] {
                for t in [0.0, 12.5, 200.0] {
                    let g = Attitude::from_degrees(i, t).gravity();
                    let noisy = sensor.output(&g) + Vector3::new(1e-5, -1e-5, 0.0);
                    let back = sensor.invert(&noisy);
                    assert!(back.iter().all(|v| v.is_finite()), "{family:?} {i} {t}");
                    let again = sensor.output(&back);
                    assert!((again - noisy).norm() < 1e-12, "{family:?} {i} {t}");
                }
            }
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

    /// Two plans that ask for one whole count in two spellings (10° and
    /// 10.008°, 90° and 90.005°) move the stand to one position, and family
    /// (c)'s stand errs there by one offset and one wobble, as the fit
    /// (which keys by the reading) models it.
    #[test]
    fn the_shared_offset_follows_the_position_not_the_plans_spelling() {
        let turntable = Turntable::Real {
            encoder_deg: 0.018,
            positioning_sigma_deg: 0.0,
        };
        let sensor = SensorTruth::ideal(0.0);
        let mut rng = Rng::new(5);
        let mut stand = CorrelatedStand::draw(&mut rng);
        let stations = [
            Attitude::from_degrees(10.0, 90.0),
            Attitude::from_degrees(10.008, 90.005),
            Attitude::from_degrees(30.0, 90.0),
        ];
        let samples = simulate_with(&sensor, turntable, Some(&mut stand), &stations, 1, &mut rng);
        let error = |k: usize| samples[k].truth.inclination - samples[k].reference.inclination;
        assert_eq!(samples[0].reference, samples[1].reference);
        assert!(
            (error(0) - error(1)).abs() < 1e-15,
            "{} {}",
            error(0),
            error(1)
        );
        assert_eq!(stand.offsets.len(), 2, "{:?}", stand.offsets);
    }
}
