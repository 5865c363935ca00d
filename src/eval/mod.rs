//! Evaluation against truth: per-inclination statistics, the baselines,
//! the benchmark's bounds, text tables and the HTML report.

pub mod baseline;
pub mod bounds;
pub mod evaluate;
pub mod report;
