//! `tiltcal_sim`: see `tiltcal::ros::nodes::sim`.

fn main() {
    tiltcal::ros::nodes::sim::main();
}
