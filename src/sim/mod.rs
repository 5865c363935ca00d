//! The simulated sensor and stand, and seeded experiments made of them.
//! The truth they carry is for scoring only; the fit never sees it.

pub mod experiment;
pub mod rng;
pub mod sensor;
pub mod stand;

pub use sensor::{ErrorModel, SensorTruth, SimSample, Turntable, simulate};
