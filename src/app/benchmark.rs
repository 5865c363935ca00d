//! `tiltcal benchmark`: accuracy over many seeds of one error-model family,
//! against the noise floor and the family's exact-form reference, with the
//! stated bounds checked on every seed on its own.

use super::AppError;
use super::offline::{evaluation, reference_fit, score_exact};
use crate::core::fit::{self, FitOptions};
use crate::eval::bounds::{self, Bounds, CheckLine, FULL};
use crate::eval::evaluate::{Evaluation, Method};
use crate::io::plan::Plan;
use crate::sim::exact::Form;
use crate::sim::{ErrorModel, Turntable, experiment};

/// What one benchmark runs.
#[derive(Debug, Clone)]
pub struct BenchmarkSettings {
    pub seeds: u64,
    pub turntable: Turntable,
    /// The family's error model, with its noise (`ErrorModel::family`)
    /// and, for family (c), its stand shared or independent.
    pub model: ErrorModel,
}

/// Fits and evaluates `seeds` simulated runs of `plan`; prints the pooled
/// tables and the worst seed's checks. `Ok(true)` when every seed meets
/// every bound.
pub fn run(plan: &Plan, settings: &BenchmarkSettings) -> Result<bool, AppError> {
    let ideal = settings.turntable == Turntable::Ideal;
    let model = &settings.model;
    let stand = settings.turntable.declared_accuracy(model);
    let bounds = Bounds::stated(ideal, model.correlated_stand(stand));
    let mut total = Evaluation::default();
    let mut per_seed = Vec::new();
    let start = std::time::Instant::now();
    let seeds = settings.seeds;
    for seed in 0..seeds {
        let run = experiment::simulate_run(plan, model, settings.turntable, seed);
        let rows = experiment::fit_rows(&run.fit);
        let options = FitOptions {
            stand_accuracy: stand,
            ..FitOptions::default()
        };
        let cal = fit::fit(&rows, &options).map_err(|source| AppError::Fit {
            input: format!("seed {seed}"),
            source,
        })?;
        let test = experiment::test_rows(&run.test);
        // The same points without noise: the calibration's error alone.
        let clean = experiment::noise_free_test_rows(&run);
        let mut ev = evaluation(&cal, &test, Some(&rows));
        let mut ev_clean = evaluation(&cal, &clean, None);
        if let Some(reference) = reference_fit(&cal, &rows, Form::of(model)) {
            score_exact(&reference, &test, &mut ev);
            score_exact(&reference, &clean, &mut ev_clean);
        }
        let mut lines = bounds::check(&ev, bounds);
        bounds::add_expected(&mut lines, &ev, &ev_clean);
        per_seed.push(lines);
        total.merge(&ev);
        eprint!(
            "\rtiltcal benchmark: seed {}/{seeds}, {:.0} s",
            seed + 1,
            start.elapsed().as_secs_f64()
        );
    }
    eprintln!();
    print!("{}", crate::eval::report::text(&total));
    let failing = seeds_missing(&per_seed, CheckLine::missed);
    println!(
        "checks, worst seed at each inclination ({seeds} seeds, family {}, {} turntable{}, \
         noise {} µg, full pipeline = {}; bounds: floor {}, exact {}, stage step {}):",
        model.family.name(),
        if ideal { "ideal" } else { "real" },
        if model.independent_stand && !ideal {
            " (its errors independent)"
        } else {
            ""
        },
        model.noise_mg * 1e3,
        FULL.name(),
        bounds.floor.map_or("-".into(), |b| b.to_string()),
        bounds.exact.map_or("-".into(), |b| b.to_string()),
        bounds.step,
    );
    for line in &bounds::worst(&per_seed) {
        println!("{}", line.render());
    }
    print_missing("seeds missing a bound", &failing, seeds);
    print_missing(
        "with the test noise averaged out (each seed's calibration scored on noise-free \
         copies of its test points; a diagnostic, not a bound), seeds whose ratios miss the \
         floor or exact-form bound",
        &seeds_missing(&per_seed, CheckLine::missed_expected),
        seeds,
    );
    let honest = print_pooled_honesty(&total, bounds, seeds);
    Ok(failing.is_empty() && honest)
}

/// Each seed that misses something by `what`, with the misses ("I° bound
/// ratios").
fn seeds_missing(
    per_seed: &[Vec<CheckLine>],
    what: fn(&CheckLine) -> Vec<String>,
) -> Vec<(u64, Vec<String>)> {
    per_seed
        .iter()
        .zip(0..)
        .map(|(lines, seed)| {
            let each = lines.iter().flat_map(|l| {
                what(l)
                    .into_iter()
                    .map(|m| format!("{:.3}° {m}", l.inclination_deg))
            });
            (seed, each.collect::<Vec<_>>())
        })
        .filter(|(_, m)| !m.is_empty())
        .collect()
}

fn print_missing(title: &str, missing: &[(u64, Vec<String>)], seeds: u64) {
    let list: Vec<u64> = missing.iter().map(|(seed, _)| *seed).collect();
    println!(
        "{title}: {}",
        if list.is_empty() {
            "none".to_string()
        } else {
            format!("{} of {seeds} ({list:?})", list.len())
        }
    );
    for (seed, m) in missing {
        println!("  seed {seed}: {}", m.join("; "));
    }
}

/// The error over the published sigma, all seeds pooled, beside what the
/// exact model reaches over the noise alone; whether it is within bounds.
fn print_pooled_honesty(total: &Evaluation, bounds: Bounds, seeds: u64) -> bool {
    let pooled = bounds::check(total, bounds);
    let (low, high) = bounds.standardized;
    println!(
        "error over the published sigma, {seeds} seeds pooled (bound {low}..{high}; floor/sigma: the exact model's error over the noise alone):"
    );
    let floor_z = |i: f64| {
        total
            .get(i, Method::FloorStandardized)
            .map_or("-".into(), |c| {
                format!("{:.3} {:.3}", c.inclination.rms(), c.toolface.rms())
            })
    };
    // Below this many samples per inclination the RMS itself scatters by
    // more than a quarter of the band's half-width: no verdict.
    const JUDGED_SAMPLES: usize = 2000;
    let mut honest = true;
    for line in &pooled {
        let (Some((di, dt)), Some(cell)) = (
            line.standardized,
            total.get(line.inclination_deg, Method::Standardized),
        ) else {
            continue;
        };
        let n = cell.inclination.n;
        let verdict = if n < JUDGED_SAMPLES {
            format!(
                "not judged ({n} samples: standard error {:.0}%)",
                100.0 / (2.0 * n as f64).sqrt()
            )
        } else if line.honest() {
            "ok".into()
        } else {
            honest = false;
            "MISSED".into()
        };
        println!(
            "  I {:7.3}: error/sigma dI {di:.3} dT {dt:.3} {verdict}; floor/sigma {}",
            line.inclination_deg,
            floor_z(line.inclination_deg),
        );
    }
    honest
}
