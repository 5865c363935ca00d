//! `tiltcal`: calibration files offline. A thin shell over the library.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use std::io::Write;
use std::path::{Path, PathBuf};
use tiltcal::core::attitude::STANDARD_GRAVITY;
use tiltcal::core::balance::BalanceVariant;
use tiltcal::core::calibration::{Calibration, Stage};
use tiltcal::core::fit::{self, FitOptions};
use tiltcal::eval::baseline::LinearBaseline;
use tiltcal::eval::evaluate::{self, Evaluation, Method};
use tiltcal::io::calfile;
use tiltcal::io::csvio;
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment;
use tiltcal::sim::{ErrorModel, Turntable};

#[derive(Parser)]
#[command(
    name = "tiltcal",
    version,
    about = "Tilt attitude calibration for downhole tools: fit, correct, simulate, evaluate, report"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum StageArg {
    Raw,
    Efpf,
    Tumble,
    Balance,
}

#[derive(Clone, Copy, ValueEnum)]
enum VariantArg {
    ThreePoint,
    AllStations,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum TurntableArg {
    /// References are the true attitude.
    Ideal,
    /// Whole 0.018° encoder counts read back, 0.001° positioning error per station.
    Real,
}

impl TurntableArg {
    fn turntable(self) -> Turntable {
        match self {
            TurntableArg::Ideal => Turntable::Ideal,
            TurntableArg::Real => Turntable::REAL,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Fit a calibration from rows of ax,ay,az (m/s²) and inclination_deg,toolface_deg,
    /// or from a tiltcal_tumble journal. Stations, rotation sets and tumble
    /// inclinations are found from the reference angles.
    Fit {
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        output: PathBuf,
        /// Serial number of the tool, recorded in the calibration.
        #[arg(long)]
        tool_serial: Option<String>,
    },
    /// Correct rows of ax,ay,az (m/s²); writes one row per input row, in order.
    Correct {
        #[arg(long)]
        calibration: PathBuf,
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        output: PathBuf,
        /// How far the correction goes (default: the full pipeline).
        #[arg(long, value_enum, default_value = "balance")]
        stage: StageArg,
        /// Balance variant (default: the one the calibration names).
        #[arg(long, value_enum)]
        balance_variant: Option<VariantArg>,
    },
    /// Simulate a stand: writes DIR/fit.csv, DIR/test.csv (with truth and noise floor) and DIR/truth.yaml.
    Simulate {
        #[arg(long, default_value = "params/paper_plan.yaml")]
        plan: PathBuf,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, value_enum, default_value = "real")]
        turntable: TurntableArg,
        #[arg(long)]
        output_dir: PathBuf,
    },
    /// The paper's Tables 3 and 4 for each stage on a test set with truth,
    /// beside the noise floor and, with --fit, the 12-parameter linear baseline.
    Evaluate {
        #[arg(long)]
        calibration: PathBuf,
        #[arg(long)]
        input: PathBuf,
        /// The fit set, to fit the linear baseline for comparison.
        #[arg(long)]
        fit: Option<PathBuf>,
    },
    /// Write the HTML report (tables and SVG plots) for a calibration and a test set.
    Report {
        #[arg(long)]
        calibration: PathBuf,
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        fit: Option<PathBuf>,
        #[arg(long)]
        output: PathBuf,
    },
    /// The whole system on a simulated stand over ROS 2: starts tiltcal_sim,
    /// tiltcal_tumble and tiltcal_correct on a free DDS domain (127.0.0.1 only),
    /// measures test positions live, runs the plan, refits, lets the corrector
    /// hot-reload, measures again and prints Tables 3 and 4 before and after.
    /// With --offline: simulate → fit → evaluate → report on files, no ROS.
    Demo {
        #[arg(long, default_value = "out/demo")]
        output_dir: PathBuf,
        #[arg(long, default_value = "params/paper_plan.yaml")]
        plan: PathBuf,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, value_enum, default_value = "real")]
        turntable: TurntableArg,
        /// Files only: no nodes, no DDS.
        #[arg(long, conflicts_with_all = ["check", "stride"])]
        offline: bool,
        /// Measure every N-th test position of the plan (live demo).
        #[arg(long, default_value_t = 3)]
        stride: usize,
        /// Exit with status 1 unless the live accuracy after the refit (RMS over the
        /// noise floor, per inclination) is as good as the offline evaluation of the
        /// same plan and seed, and at least 1.3 (1.1 on an ideal stand), allowing two
        /// standard errors of the live estimate.
        #[arg(long)]
        check: bool,
    },
    /// Drive a stand through a plan over ROS 2: for each station move
    /// (--move-to), record (--recorder/record_station), at the end refit.
    /// Stations already in the recorder's journal (--journal) are skipped.
    Sequence {
        #[arg(long)]
        plan: PathBuf,
        /// The stand's move_to service.
        #[arg(long, default_value = "/tiltcal_sim/move_to")]
        move_to: String,
        /// The recorder node (its record_station and refit services).
        #[arg(long, default_value = "/tiltcal_tumble")]
        recorder: String,
        /// The recorder's journal_dir, to skip stations already recorded.
        #[arg(long)]
        journal: Option<PathBuf>,
        /// Seconds to settle before recording (0: the recorder's default).
        #[arg(long, default_value_t = 0.0, value_parser = seconds)]
        settle: f64,
        /// Seconds of data per station (0: the recorder's default).
        #[arg(long, default_value_t = 0.0, value_parser = seconds)]
        duration: f64,
        /// Attempts per station before it is reported as failed.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
        attempts: u32,
        #[arg(long, default_value_t = 0.0)]
        min_inclination_deg: f64,
        #[arg(long, default_value_t = 180.0)]
        max_inclination_deg: f64,
        /// Seconds to wait for the stand to arrive.
        #[arg(long, default_value_t = 60.0, value_parser = seconds)]
        move_timeout: f64,
        /// Record only; do not ask for a refit at the end.
        #[arg(long)]
        no_refit: bool,
    },
    /// Accuracy over many seeds: RMS of dI and dT per inclination against the noise floor.
    Benchmark {
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        #[arg(long, default_value = "params/paper_plan.yaml")]
        plan: PathBuf,
        #[arg(long, value_enum, default_value = "real")]
        turntable: TurntableArg,
        /// Exit with status 1 when a stated bound is missed.
        #[arg(long)]
        check: bool,
    },
}

/// A duration in seconds on the command line: finite, not negative, at most a day.
fn seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=86_400.0).contains(&v) => Ok(v),
        _ => Err(format!("`{text}` is not a number of seconds in [0, 86400]")),
    }
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("tiltcal: error: {e:#}");
        std::process::exit(1);
    }
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

fn open(path: &Path) -> Result<std::fs::File> {
    std::fs::File::open(path).with_context(|| format!("{}: cannot open", display(path)))
}

/// Writes through a temporary file in the same directory and renames it, so
/// a failure leaves no partial output behind.
fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<&std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    tiltcal::io::files::write_atomic(path, write)
        .with_context(|| format!("{}: cannot write", display(path)))
}

fn load_plan(path: &Path) -> Result<Plan> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", display(path)))?;
    Ok(Plan::from_yaml(&display(path), &text)?)
}

fn load_calibration(path: &Path) -> Result<Calibration> {
    Ok(calfile::load(&display(path))?)
}

fn now() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

/// Fit rows from a CSV file or a recorder's journal (it has a `check` column).
fn read_fit(path: &Path) -> Result<Vec<tiltcal::core::stations::FitRow>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", display(path)))?;
    if tiltcal::io::journal::is_journal(&text) {
        let recovered = tiltcal::io::journal::parse(&display(path), &text)?;
        for w in &recovered.warnings {
            eprintln!("tiltcal: warning: {w}");
        }
        if recovered.stations.is_empty() {
            bail!("{}: the journal holds no complete station", display(path));
        }
        return Ok(tiltcal::core::recorder::fit_rows(&recovered.stations));
    }
    Ok(csvio::read_fit_rows(&display(path), text.as_bytes())?)
}

fn read_test(path: &Path) -> Result<Vec<tiltcal::core::stations::TestRow>> {
    Ok(csvio::read_test_rows(&display(path), open(path)?)?)
}

fn do_fit(input: &Path, output: &Path, tool_serial: Option<String>) -> Result<Calibration> {
    let rows = read_fit(input)?;
    eprintln!(
        "tiltcal: fitting {} rows from {}",
        rows.len(),
        display(input)
    );
    let cal = fit::fit(
        &rows,
        &FitOptions {
            created: now(),
            tool_serial,
        },
    )
    .with_context(|| format!("{}: fit failed", display(input)))?;
    let yaml = calfile::to_yaml(&cal.record);
    write_atomic(output, |w| w.write_all(yaml.as_bytes()))?;
    print_fit_summary(&cal);
    eprintln!(
        "tiltcal: calibration {} written to {}",
        cal.id(),
        display(output)
    );
    Ok(cal)
}

fn print_fit_summary(cal: &Calibration) {
    let f = &cal.record;
    eprintln!(
        "  {} stations, noise {:.3e} g, EF radius rms {:.3e} g, {} plane sets, tumble harmonics {}",
        f.statistics.stations,
        f.noise_sigma_g,
        f.statistics.ellipsoid.radius_rms_g,
        f.statistics.planes.len(),
        f.tumble
            .as_ref()
            .map(|t| t.harmonics.to_string())
            .unwrap_or_else(|| "-".into())
    );
    for b in &f.bands {
        eprintln!(
            "  band {:8.3}°: {:3} stations, rms efpf {:.2e} tumble {} {}",
            b.inclination_deg,
            b.stations,
            b.stage_rms.efpf_g,
            b.stage_rms
                .tumble_g
                .map(|v| format!("{v:.2e}"))
                .unwrap_or_else(|| "-".into()),
            b.notes.join("; ")
        );
    }
    for n in &f.statistics.notes {
        eprintln!("  note: {n}");
    }
}

fn evaluation(
    cal: &Calibration,
    test: &[tiltcal::core::stations::TestRow],
    fit_rows: Option<&[tiltcal::core::stations::FitRow]>,
) -> Evaluation {
    let baseline = fit_rows.and_then(LinearBaseline::fit);
    evaluate::evaluate(cal, baseline.as_ref(), test)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Fit {
            input,
            output,
            tool_serial,
        } => {
            do_fit(&input, &output, tool_serial)?;
        }
        Command::Correct {
            calibration,
            input,
            output,
            stage,
            balance_variant,
        } => {
            let cal = load_calibration(&calibration)?;
            let samples = csvio::read_accel_rows(&display(&input), open(&input)?)?;
            let stage = match stage {
                StageArg::Raw => Stage::Raw,
                StageArg::Efpf => Stage::EfPf,
                StageArg::Tumble => Stage::Tumble,
                StageArg::Balance => Stage::Balance,
            };
            let variant = match balance_variant {
                Some(VariantArg::ThreePoint) => BalanceVariant::ThreePoint,
                Some(VariantArg::AllStations) => BalanceVariant::AllStations,
                None => cal.default_variant(),
            };
            let corrected: Vec<_> = samples
                .iter()
                .map(|e| cal.correct_with(e, stage, variant))
                .collect();
            let short = corrected.iter().filter(|c| c.stage < stage).count();
            if short > 0 {
                eprintln!(
                    "tiltcal: warning: {short} of {} rows corrected only to a lower stage (the calibration lacks `{}` there; see the `stage` column)",
                    corrected.len(),
                    stage.name()
                );
            }
            write_atomic(&output, |w| {
                csvio::write_rows(
                    w,
                    &[
                        "inclination_deg",
                        "toolface_deg",
                        "gravity_mps2",
                        "band",
                        "quadrant",
                        "stage",
                    ],
                    corrected.iter().map(|c| {
                        vec![
                            c.attitude.inclination.to_degrees(),
                            c.attitude.toolface.to_degrees(),
                            c.gravity_mps2(),
                            c.band as f64,
                            c.quadrant as f64,
                            c.stage as u8 as f64,
                        ]
                    }),
                )
            })?;
            eprintln!(
                "tiltcal: {} rows corrected to {}",
                corrected.len(),
                display(&output)
            );
        }
        Command::Simulate {
            plan,
            seed,
            turntable,
            output_dir,
        } => {
            simulate(&plan, seed, turntable, &output_dir)?;
        }
        Command::Evaluate {
            calibration,
            input,
            fit,
        } => {
            let cal = load_calibration(&calibration)?;
            let test = read_test(&input)?;
            let fit_rows = fit.as_deref().map(read_fit).transpose()?;
            let ev = evaluation(&cal, &test, fit_rows.as_deref());
            print!("{}", tiltcal::eval::report::text(&ev));
        }
        Command::Report {
            calibration,
            input,
            fit,
            output,
        } => {
            let cal = load_calibration(&calibration)?;
            let test = read_test(&input)?;
            let fit_rows = fit.as_deref().map(read_fit).transpose()?;
            let ev = evaluation(&cal, &test, fit_rows.as_deref());
            let html = tiltcal::eval::report::html(&cal, &ev, &test, &display(&input));
            write_atomic(&output, |w| w.write_all(html.as_bytes()))?;
            eprintln!("tiltcal: report written to {}", display(&output));
        }
        Command::Demo {
            output_dir,
            plan,
            seed,
            turntable,
            offline: true,
            ..
        } => {
            eprintln!("tiltcal demo: 1/4 simulating the plan (seed {seed})");
            simulate(&plan, seed, turntable, &output_dir)?;
            let (fit_csv, test_csv) = (output_dir.join("fit.csv"), output_dir.join("test.csv"));
            let cal_path = output_dir.join("calibration.yaml");
            eprintln!("tiltcal demo: 2/4 fitting");
            let cal = do_fit(&fit_csv, &cal_path, None)?;
            eprintln!("tiltcal demo: 3/4 evaluating on the held-out test set");
            let test = read_test(&test_csv)?;
            let fit_rows = read_fit(&fit_csv)?;
            let ev = evaluation(&cal, &test, Some(&fit_rows));
            print!("{}", tiltcal::eval::report::text(&ev));
            eprintln!("tiltcal demo: 4/4 writing the report");
            let report = output_dir.join("report.html");
            let html = tiltcal::eval::report::html(&cal, &ev, &test, &display(&test_csv));
            write_atomic(&report, |w| w.write_all(html.as_bytes()))?;
            println!("report: {}", display(&report));
        }
        Command::Demo {
            output_dir,
            plan,
            seed,
            turntable,
            offline: false,
            stride,
            check,
        } => {
            let options = tiltcal::app::demo::DemoOptions {
                output_dir,
                plan: load_plan(&plan)?,
                seed,
                turntable: if turntable == TurntableArg::Ideal {
                    "ideal".into()
                } else {
                    "real".into()
                },
                bin_dir: std::env::current_exe()?
                    .parent()
                    .context("no binary directory")?
                    .to_path_buf(),
                stride,
                per_position: 16,
                check,
            };
            let outcome = tiltcal::app::demo::run(&options).map_err(anyhow::Error::msg)?;
            print!("{}", tiltcal::eval::report::text(&outcome.evaluation));
            println!("report: {}", display(&outcome.report));
            if check && !outcome.within_bound {
                bail!("live accuracy after the refit is outside the bound");
            }
        }
        Command::Sequence {
            plan,
            move_to,
            recorder,
            journal,
            settle,
            duration,
            attempts,
            min_inclination_deg,
            max_inclination_deg,
            move_timeout,
            no_refit,
        } => {
            sequence(Sequence {
                plan,
                move_to,
                recorder,
                journal,
                settle,
                duration,
                attempts,
                limits: tiltcal::sim::stand::StandLimits {
                    min_inclination_deg,
                    max_inclination_deg,
                },
                move_timeout,
                no_refit,
            })?;
        }
        Command::Benchmark {
            seeds,
            plan,
            turntable,
            check,
        } => {
            let plan = load_plan(&plan)?;
            let ok = benchmark(&plan, seeds, turntable)?;
            if check && !ok {
                bail!("a bound was missed (see above)");
            }
        }
    }
    Ok(())
}

fn simulate(plan: &Path, seed: u64, turntable: TurntableArg, dir: &Path) -> Result<()> {
    let plan_data = load_plan(plan)?;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", display(dir)))?;
    let run = experiment::simulate_run(
        &plan_data,
        &ErrorModel::default(),
        turntable.turntable(),
        seed,
    );
    let mps2 = |v: f64| v * STANDARD_GRAVITY;
    write_atomic(&dir.join("fit.csv"), |w| {
        csvio::write_rows(
            w,
            &["ax", "ay", "az", "inclination_deg", "toolface_deg"],
            run.fit.iter().map(|s| {
                vec![
                    mps2(s.accel_g.x),
                    mps2(s.accel_g.y),
                    mps2(s.accel_g.z),
                    s.reference.inclination.to_degrees(),
                    s.reference.toolface.to_degrees(),
                ]
            }),
        )
    })?;
    write_atomic(&dir.join("test.csv"), |w| {
        csvio::write_rows(
            w,
            &[
                "ax",
                "ay",
                "az",
                "inclination_deg",
                "toolface_deg",
                "true_inclination_deg",
                "true_toolface_deg",
                "floor_inclination_deg",
                "floor_toolface_deg",
            ],
            run.test.iter().map(|s| {
                vec![
                    mps2(s.accel_g.x),
                    mps2(s.accel_g.y),
                    mps2(s.accel_g.z),
                    s.reference.inclination.to_degrees(),
                    s.reference.toolface.to_degrees(),
                    s.truth.inclination.to_degrees(),
                    s.truth.toolface.to_degrees(),
                    s.floor.inclination.to_degrees(),
                    s.floor.toolface.to_degrees(),
                ]
            }),
        )
    })?;
    let truth = format!(
        "# Ground truth of the simulated sensor: for scoring only, never for fitting.\nseed: {seed}\nturntable: {}\nsensor:\n{}",
        if turntable == TurntableArg::Ideal {
            "ideal"
        } else {
            "real (0.018 deg counts, 0.001 deg positioning)"
        },
        serde_yaml::to_string(&run.sensor)?
            .lines()
            .map(|l| format!("  {l}\n"))
            .collect::<String>()
    );
    write_atomic(&dir.join("truth.yaml"), |w| w.write_all(truth.as_bytes()))?;
    eprintln!(
        "tiltcal: simulated {} fit rows and {} test rows into {}",
        run.fit.len(),
        run.test.len(),
        display(dir)
    );
    Ok(())
}

fn benchmark(plan: &Plan, seeds: u64, turntable: TurntableArg) -> Result<bool> {
    let bound = if turntable == TurntableArg::Ideal {
        1.1
    } else {
        1.3
    };
    let mut total = Evaluation::default();
    let start = std::time::Instant::now();
    for seed in 0..seeds {
        let run =
            experiment::simulate_run(plan, &ErrorModel::default(), turntable.turntable(), seed);
        let rows = experiment::fit_rows(&run.fit);
        let cal = fit::fit(&rows, &FitOptions::default())
            .with_context(|| format!("seed {seed}: fit failed"))?;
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
    print!("{}", tiltcal::eval::report::text(&total));
    let full = Method::Balance(fit::DEFAULT_BALANCE_VARIANT);
    let chain = [
        Method::Stage(Stage::Raw),
        Method::Stage(Stage::EfPf),
        Method::Stage(Stage::Tumble),
        full,
    ];
    let mut ok = true;
    println!(
        "checks ({} seeds, {} turntable, full pipeline = {}):",
        seeds,
        if bound < 1.2 { "ideal" } else { "real" },
        full.name()
    );
    for i in total.inclinations_deg() {
        let Some(floor) = total.get(i, Method::Floor) else {
            continue;
        };
        let rms = |m: Method| {
            total
                .get(i, m)
                .map(|c| (c.inclination.rms(), c.toolface.rms()))
        };
        let Some(best) = rms(full) else { continue };
        let ratio = (
            best.0 / floor.inclination.rms(),
            best.1 / floor.toolface.rms(),
        );
        let within = ratio.0 <= bound && ratio.1 <= bound;
        let mut line = format!(
            "  I {i:7.3}: full/floor dI {:.3} dT {:.3} (bound {bound}) {}",
            ratio.0,
            ratio.1,
            if within { "ok" } else { "MISSED" }
        );
        ok &= within;
        for pair in chain.windows(2) {
            if let (Some(a), Some(b)) = (rms(pair[0]), rms(pair[1])) {
                line += &format!(
                    "; {}/{} {:.3} {:.3}",
                    pair[1].name(),
                    pair[0].name(),
                    b.0 / a.0,
                    b.1 / a.1
                );
            }
        }
        if let Some(lin) = rms(Method::LinearBaseline) {
            line += &format!(
                "; full/linear12 {:.3} {:.3}",
                best.0 / lin.0,
                best.1 / lin.1
            );
        }
        println!("{line}");
    }
    Ok(ok)
}

struct Sequence {
    plan: PathBuf,
    move_to: String,
    recorder: String,
    journal: Option<PathBuf>,
    settle: f64,
    duration: f64,
    attempts: u32,
    limits: tiltcal::sim::stand::StandLimits,
    move_timeout: f64,
    no_refit: bool,
}

fn sequence(args: Sequence) -> Result<()> {
    use std::time::Duration;
    use tiltcal::ros::{client, sequence as seq};
    let plan = load_plan(&args.plan)?;
    // Every station with the name of its sweep, for the messages.
    let named: Vec<(String, tiltcal::core::attitude::Attitude)> = plan
        .fit
        .iter()
        .flat_map(|sweep| {
            let one = Plan {
                fit: vec![sweep.clone()],
                ..plan.clone()
            };
            one.fit_stations()
                .into_iter()
                .map(move |a| (sweep.name.clone(), a))
        })
        .collect();
    seq::check_plan(&named, &args.limits).map_err(|e| {
        anyhow::anyhow!(
            "{}: refused before anything moved: {e}",
            display(&args.plan)
        )
    })?;
    let done = match &args.journal {
        Some(dir) => match tiltcal::io::journal::sessions(dir).last() {
            Some(&n) => {
                let path = tiltcal::io::journal::session_path(dir, n);
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("{}: cannot read", path.display()))?;
                tiltcal::io::journal::parse(&path.display().to_string(), &text)?.stations
            }
            None => vec![],
        },
        None => vec![],
    };
    let env = tiltcal::ros::args::RosEnv::from_env(|k| std::env::var(k).ok())
        .map_err(anyhow::Error::msg)?;
    let options = seq::SequenceOptions {
        settle_time_s: args.settle,
        duration_s: args.duration,
        sample_count: plan.samples_per_station as u32,
        attempts: args.attempts,
        move_timeout: Duration::from_secs_f64(args.move_timeout),
        limits: args.limits,
    };
    let stations: Vec<_> = named.into_iter().map(|(_, a)| a).collect();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let local = tokio::task::LocalSet::new();
    local
        .block_on(&runtime, async {
            let mut ros =
                client::RosClient::new(&env, &format!("tiltcal_sequence_{}", std::process::id()))?;
            let services = client::StandServices::new(&mut ros, &args.move_to, &args.recorder)?;
            let report = seq::run(&ros, &services, &stations, &done, &options, true).await?;
            eprintln!(
                "tiltcal sequence: {} recorded, {} skipped (already in the journal), {} failed",
                report.recorded,
                report.skipped,
                report.failed.len()
            );
            for f in &report.failed {
                eprintln!("  failed: {f}");
            }
            if !args.no_refit {
                let r = services
                    .refit
                    .call(
                        &ros.node,
                        tiltcal::ros::msgs::TriggerRequest::default(),
                        Duration::from_secs(300),
                    )
                    .await?;
                println!(
                    "refit: {} {}",
                    if r.success { "ok:" } else { "refused:" },
                    r.message
                );
                if !r.success {
                    return Err(format!("refit refused: {}", r.message));
                }
            }
            if report.failed.is_empty() {
                Ok(())
            } else {
                Err(format!("{} stations failed", report.failed.len()))
            }
        })
        .map_err(anyhow::Error::msg)
}
