//! The pure core: attitude, stations, the fit pipeline and its stages, the
//! calibration model and the live corrector, the recorder's state machine
//! and the refit gates. No files, no clock, no DDS: the caller passes data
//! and the time, and gets results and reports back.

pub mod attitude;
pub mod balance;
pub mod calibration;
pub mod check;
pub mod efpf;
pub mod fit;
pub mod intervals;
pub mod live;
pub mod lm;
pub mod periodic;
pub mod record;
pub mod recorder;
pub mod reference_free;
pub mod refit;
pub mod series;
pub mod stand_errors;
pub mod stations;
pub mod tumble;
