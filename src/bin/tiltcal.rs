//! `tiltcal`: calibration files offline, the benchmark, the demo and the
//! stand sequence; see `tiltcal::app::cli`.

fn main() {
    std::process::exit(tiltcal::app::cli::main());
}
