//! One module per node: its settings table, the node as a type that tests
//! drive without DDS, and the `run` that wires it to topics and services.

pub mod correct;
pub mod sim;
pub mod tumble;
