//! ROS 2 adapters (feature `ros`): the command line and environment, message
//! types, typed parameters, DDS set-up, the node skeleton, clients, the stand
//! sequence, and the nodes under [`nodes`].

pub mod args;
pub mod client;
pub mod dds;
pub mod msgs;
pub mod node;
pub mod nodes;
pub mod params;
pub mod sequence;
