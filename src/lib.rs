//! tiltcal: live attitude correction for downhole drilling tools.
//!
//! The folders are the layers, and imports run one way
//! (`app` → `ros` → `eval`/`sim`/`io` → `core`); see ARCHITECTURE.md.
//!
//! - [`core`]: pure math: nalgebra and f64 in, results and reports out.
//! - [`io`]: files: the calibration file, CSV, the journal, plans, atomic writes.
//! - [`sim`]: the simulated sensor and stand, seeded experiments.
//! - [`eval`]: evaluation against truth, reports, the benchmark's bounds.
//! - [`ros`]: ROS 2 adapters and the nodes (feature `ros`).
//! - [`app`]: the demo and the benchmark, what the `tiltcal` CLI runs.

#![deny(clippy::too_many_lines)]

pub mod app;
pub mod core;
pub mod eval;
pub mod io;
#[cfg(feature = "ros")]
pub mod ros;
pub mod sim;
