//! `tiltcal_tumble`: see `tiltcal::ros::nodes::tumble`.

fn main() {
    tiltcal::ros::nodes::tumble::main();
}
