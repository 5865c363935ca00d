//! What the `tiltcal` command runs: the demo (offline, and live over ROS 2
//! with the `ros` feature) and the accuracy benchmark.

#[cfg(feature = "ros")]
pub mod demo;
