//! tiltcal: live attitude correction for downhole drilling tools.
//!
//! The core is pure math: nalgebra and f64 in, results and reports out.
//! Files, DDS and clocks live in the binaries.

pub mod attitude;
pub mod balance;
pub mod calfile;
pub mod calibration;
pub mod csvio;
pub mod efpf;
pub mod evaluate;
pub mod experiment;
pub mod files;
pub mod fit;
pub mod journal;
pub mod live;
pub mod lm;
pub mod plan;
pub mod recorder;
pub mod refit;
pub mod report;
pub mod rng;
pub mod ros;
pub mod series;
pub mod sim;
pub mod stand;
pub mod stations;
pub mod tumble;
