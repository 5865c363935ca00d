//! The simulated sensor and stand, and seeded experiments made of them.
//! The truth they carry is for scoring only; the fit never sees it.

pub mod exact;
pub mod experiment;
pub mod rng;
pub mod sensor;
pub mod stand;

pub use sensor::{
    CorrelatedStand, ErrorModel, Family, SensorTruth, SimSample, Turntable, simulate, simulate_with,
};
