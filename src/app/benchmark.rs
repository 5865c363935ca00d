//! `tiltcal benchmark`: accuracy over many seeds, pooled, against the noise
//! floor, with the stated bounds checked.

use super::AppError;
use super::offline::evaluation;
use crate::core::fit::{self, FitOptions};
use crate::eval::bounds::{self, FULL};
use crate::eval::evaluate::Evaluation;
use crate::io::plan::Plan;
use crate::sim::{ErrorModel, Turntable, experiment};

/// Fits and evaluates `seeds` simulated runs of `plan`; prints the pooled
/// tables and the checks. `Ok(true)` when every bound is met.
pub fn run(plan: &Plan, seeds: u64, turntable: Turntable) -> Result<bool, AppError> {
    let ideal = turntable == Turntable::Ideal;
    let mut total = Evaluation::default();
    let start = std::time::Instant::now();
    for seed in 0..seeds {
        let run = experiment::simulate_run(plan, &ErrorModel::default(), turntable, seed);
        let rows = experiment::fit_rows(&run.fit);
        let cal = fit::fit(&rows, &FitOptions::default()).map_err(|source| AppError::Fit {
            input: format!("seed {seed}"),
            source,
        })?;
        total.merge(&evaluation(
            &cal,
            &experiment::test_rows(&run.test),
            Some(&rows),
        ));
        eprint!(
            "\rtiltcal benchmark: seed {}/{seeds}, {:.0} s",
            seed + 1,
            start.elapsed().as_secs_f64()
        );
    }
    eprintln!();
    print!("{}", crate::eval::report::text(&total));
    println!(
        "checks ({seeds} seeds, {} turntable, full pipeline = {}):",
        if ideal { "ideal" } else { "real" },
        FULL.name()
    );
    let lines = bounds::check(&total, bounds::stated_bound(ideal));
    for line in &lines {
        println!("{}", line.render());
    }
    Ok(lines.iter().all(|l| l.within()))
}
