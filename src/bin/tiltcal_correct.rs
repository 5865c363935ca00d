//! `tiltcal_correct`: see `tiltcal::ros::nodes::correct`.

fn main() {
    tiltcal::ros::nodes::correct::main();
}
