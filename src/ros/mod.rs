//! ROS 2 adapters: command line, message types, DDS set-up. The nodes in
//! `src/bin/` are thin shells over these and the pure core.

pub mod args;
pub mod client;
pub mod dds;
pub mod msgs;
pub mod node;
pub mod sequence;
