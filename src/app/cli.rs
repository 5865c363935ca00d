//! The `tiltcal` command line: its arguments (clap) and what each command runs.

use super::AppError;
use super::{field, offline};
use crate::core::balance::BalanceVariant;
use crate::core::calibration::Stage;
use crate::core::intervals::DetectorSettings;
use crate::sim::Turntable;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "tiltcal",
    version,
    about = "Tilt attitude calibration for downhole tools: fit, correct, simulate, evaluate, report"
)]
pub struct Cli {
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

impl StageArg {
    fn stage(self) -> Stage {
        match self {
            StageArg::Raw => Stage::Raw,
            StageArg::Efpf => Stage::EfPf,
            StageArg::Tumble => Stage::Tumble,
            StageArg::Balance => Stage::Balance,
        }
    }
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
    /// With --reference-free: from a recording (time_s,ax,ay,az in any linear
    /// unit) of a tool placed by hand in many orientations, without a stand.
    Fit {
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        output: PathBuf,
        /// Serial number of the tool, recorded in the calibration.
        #[arg(long)]
        tool_serial: Option<String>,
        /// Sign the calibration with this ed25519 private key (PKCS#8 PEM,
        /// from `tiltcal keygen`).
        #[arg(long, value_name = "KEY")]
        sign: Option<PathBuf>,
        /// No stand: the ellipsoid fit (bias, scale, non-orthogonality) on the
        /// static intervals of a recording. Misalignment to the tool axes and
        /// the attitude-dependent stages are not calibrated; the file is
        /// applied as the efpf stage.
        #[arg(long)]
        reference_free: bool,
        /// The stand's positioning accuracy, 1σ degrees, inclination and tool face
        /// ("I,T", each 0 to 1): every station is weighted by its sensor noise plus
        /// this carried into gravity. Two more values ("I,T,O,W") declare errors
        /// that stations share: a tilt offset common to each commanded inclination
        /// and each component of a 1T wobble of the tool-face axis. Declared, the
        /// fit estimates them with these as their spread (the wobble, and of the
        /// offsets what no smooth change of the sensor with inclination makes),
        /// tilts every reference by them, and the live inclination sigmas carry
        /// what is left of them. Replaces whole what the CSV declares in a `# stand_accuracy_deg:
        /// I, T[, O, W]` line (tiltcal simulate writes it: 0 for an ideal
        /// turntable, else the plan's or the simulated stand's); default
        /// 0.001,0.001.
        #[arg(long, value_name = "I,T[,O,W]", value_parser = parse_stand_accuracy, conflicts_with = "reference_free")]
        stand_accuracy_deg: Option<crate::core::stations::StandAccuracy>,
        /// Leave out the tool-face harmonics across inclination (2T and 3T of
        /// the tool face): near vertical a wobble of the stand's tool-face axis
        /// and a sensor's 2T look alike, and the harmonics take an undeclared
        /// wobble into the calibration (declared, the fit takes it out first).
        #[arg(long, conflicts_with = "reference_free")]
        no_toolface_harmonics: bool,
        /// The recording's unit, written into the calibration (reference-free;
        /// default: m/s^2 for a bag, whose Imu messages are SI, counts for a CSV).
        #[arg(long, requires = "reference_free")]
        input_unit: Option<String>,
        /// Local gravity where the recording was made, m/s² (reference-free).
        #[arg(long, default_value_t = field::DEFAULT_GRAVITY_MPS2, requires = "reference_free")]
        gravity_mps2: f64,
        #[command(flatten)]
        detector: DetectorArgs,
        #[command(flatten)]
        topics: TopicArgs,
    },
    /// The G-total test of survey QC on a recording (time_s,ax,ay,az in the
    /// calibration's unit): at every static interval, the corrected |g|
    /// against local gravity. Exit 0 when every interval passes, 3 when one
    /// fails, 1 or 2 on errors.
    Check {
        #[arg(long)]
        calibration: PathBuf,
        #[arg(long)]
        input: PathBuf,
        /// Local gravity, m/s² (default: the calibration's own, 9.80665 for a
        /// stand calibration).
        #[arg(long)]
        gravity_mps2: Option<f64>,
        /// Largest |(|g| - local g) / local g| that passes.
        #[arg(long, default_value_t = field::CHECK_TOLERANCE)]
        tolerance: f64,
        #[command(flatten)]
        detector: DetectorArgs,
        /// Write an HTML page with the intervals drawn on the raw signal.
        #[arg(long, value_name = "PATH")]
        report: Option<PathBuf>,
        /// Refuse the calibration unless signed by one of these public keys (PEM).
        #[arg(long, value_name = "PUB")]
        trusted_key: Vec<PathBuf>,
        #[command(flatten)]
        topics: TopicArgs,
    },
    /// Write a new ed25519 key pair for signing calibrations:
    /// DIR/tiltcal_signing.pem (private, mode 0600) and DIR/tiltcal_signing.pub.pem.
    Keygen {
        #[arg(long)]
        output_dir: PathBuf,
    },
    /// Correct rows of ax,ay,az (in the calibration's unit: m/s² for a stand
    /// calibration); writes one row per input row, in order. A bag (rosbag2
    /// directory or .mcap) is corrected into a new bag: attitude and
    /// imu/data_corrected per Imu message.
    Correct {
        #[arg(long)]
        calibration: PathBuf,
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        output: PathBuf,
        /// How far the correction goes (default: the full pipeline; efpf for a
        /// reference-free calibration).
        #[arg(long, value_enum)]
        stage: Option<StageArg>,
        /// Balance variant (default: the one the calibration names).
        #[arg(long, value_enum)]
        balance_variant: Option<VariantArg>,
        /// Refuse the calibration unless signed by one of these public keys
        /// (PEM); may be given more than once.
        #[arg(long, value_name = "PUB")]
        trusted_key: Vec<PathBuf>,
        /// With a bag: also copy the input's channels into the output bag.
        #[arg(long)]
        keep_input: bool,
        #[command(flatten)]
        topics: TopicArgs,
    },
    /// Simulate a stand: writes DIR/fit.csv, DIR/test.csv (with truth and noise floor) and DIR/truth.yaml.
    Simulate {
        #[command(flatten)]
        run: SimulatedRun,
        #[command(flatten)]
        family: FamilyArgs,
        #[arg(long)]
        output_dir: PathBuf,
        /// Also the same data as rosbag2 bags (MCAP): DIR/fit_bag (imu/data_raw and
        /// turntable/reference, the stand settling before each station) and
        /// DIR/test_bag (imu/data_raw of test.csv), at 100 Hz.
        #[arg(long)]
        bag: bool,
        /// With --bag: also DIR/stream_bag, a continuous imu/data_raw stream of
        /// this many seconds (the sensor held at each test position for 1 s),
        /// for throughput benchmarks.
        #[arg(long, default_value_t = 0.0, requires = "bag")]
        stream_seconds: f64,
        /// Sample rate of DIR/stream_bag, Hz.
        #[arg(long, default_value_t = 1000.0, requires = "bag")]
        stream_rate_hz: f64,
    },
    /// The paper's Tables 3 and 4 for each stage on a test set with truth,
    /// beside the noise floor and, with --fit, the 12-parameter linear baseline.
    Evaluate(Scored),
    /// Write the HTML report (tables and SVG plots) for a calibration and a test set.
    Report {
        #[command(flatten)]
        scored: Scored,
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
        #[command(flatten)]
        run: SimulatedRun,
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
    Sequence(SequenceCli),
    /// Accuracy over many seeds: RMS of dI and dT per inclination against the noise floor.
    Benchmark {
        /// Seeds to run, each checked on its own (at least 1).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
        seeds: u64,
        #[arg(long, default_value = "params/paper_plan.yaml")]
        plan: PathBuf,
        #[arg(long, value_enum, default_value = "real")]
        turntable: TurntableArg,
        #[command(flatten)]
        family: FamilyArgs,
        /// Exit with status 1 when a seed misses a stated bound: full pipeline
        /// within 1.1x the floor (ideal stand) or 1.15x (real), within 1.05x the
        /// exact-form reference (real; family c on its own stand is judged by this
        /// alone, on an independent one by both), no stage more than 2% worse than
        /// the one before, nor than the linear fit.
        #[arg(long)]
        check: bool,
    },
}

/// Which simulated error model, and how noisy.
#[derive(clap::Args)]
struct FamilyArgs {
    /// Error-model family: a (eq. 3 with load drift), b (IEEE 1293 pendulous
    /// model), c (a with 2T/3T tool-face terms and a stand with correlated errors).
    #[arg(long, value_enum, default_value = "a")]
    family: FamilyArg,
    /// Sensor noise per sample, µg 1σ (5 to 20); default 10.
    #[arg(long, value_parser = parse_noise_ug)]
    noise_ug: Option<f64>,
    /// Family c only: its stand errs at each station on its own, as a's and
    /// b's do, without the tilt offsets and the wobble its stations otherwise
    /// share (the same seed's sensor and noise): a sensor with 2T and 3T terms
    /// on an ordinary stand. Nothing changes on an ideal stand.
    #[arg(long)]
    independent_stand: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FamilyArg {
    A,
    B,
    C,
}

impl FamilyArg {
    fn family(self) -> crate::sim::Family {
        match self {
            FamilyArg::A => crate::sim::Family::A,
            FamilyArg::B => crate::sim::Family::B,
            FamilyArg::C => crate::sim::Family::C,
        }
    }
}

impl FamilyArgs {
    /// The family's error model as the options give it.
    fn model(&self) -> Result<crate::sim::ErrorModel, AppError> {
        independent_stand_for_c(self.independent_stand, Some(self.family))?;
        Ok(crate::sim::ErrorModel {
            independent_stand: self.independent_stand,
            ..crate::sim::ErrorModel::family(self.family.family(), self.noise_ug)
        })
    }
}

/// `--independent-stand` is family (c)'s alone: the others' stands have no
/// shared errors to leave out.
fn independent_stand_for_c(independent: bool, family: Option<FamilyArg>) -> Result<(), AppError> {
    if independent && family != Some(FamilyArg::C) {
        return Err(AppError::Argument(
            "--independent-stand is for --family c: the stands of families a and b err at \
             each station on their own already"
                .into(),
        ));
    }
    Ok(())
}

fn parse_stand_accuracy(s: &str) -> Result<crate::core::stations::StandAccuracy, String> {
    // checked_degrees refuses a count other than two or four.
    let degrees = s
        .split(',')
        .map(|v| v.trim().parse().map_err(|e| format!("`{}`: {e}", v.trim())))
        .collect::<Result<Vec<f64>, String>>()?;
    crate::core::stations::StandAccuracy::checked_degrees(&degrees)
}

/// A ROS name made absolute: tokens of letters, digits and `_`, none
/// starting with a digit, joined by `/`.
fn absolute_ros_name(s: &str) -> Result<String, String> {
    let name = if s.starts_with('/') {
        s.to_string()
    } else {
        format!("/{s}")
    };
    let tokens: Vec<&str> = name[1..].split('/').collect();
    let bad = tokens.iter().find(|t| {
        t.is_empty()
            || t.starts_with(|c: char| c.is_ascii_digit())
            || !t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    });
    match bad {
        Some(t) => Err(format!(
            "`{s}` is not a ROS name: `{t}` must be letters, digits and _, not starting with a digit"
        )),
        None => Ok(name),
    }
}

fn parse_noise_ug(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if (5.0..=20.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} µg is outside 5..20"))
    }
}

/// The topics of a bag input (a rosbag2 directory or an .mcap file).
#[derive(clap::Args)]
struct TopicArgs {
    /// The bag's sensor_msgs/msg/Imu topic.
    #[arg(long, default_value = crate::io::bag::IMU_TOPIC)]
    imu_topic: String,
    /// The bag's tiltcal_msgs/msg/StandReference topic (stand fits).
    #[arg(long, default_value = crate::io::bag::REFERENCE_TOPIC)]
    reference_topic: String,
}

impl TopicArgs {
    fn topics(&self) -> super::bags::BagTopics {
        super::bags::BagTopics {
            imu: self.imu_topic.clone(),
            reference: self.reference_topic.clone(),
        }
    }
}

/// The static-interval detector of a recording.
#[derive(clap::Args)]
struct DetectorArgs {
    /// Width of the variance window, seconds.
    #[arg(long, default_value_t = DetectorSettings::default().window_s)]
    window_s: f64,
    /// Static where the windowed variance is below this multiple of the
    /// recording's noise floor (its 10th percentile).
    #[arg(long, default_value_t = DetectorSettings::default().threshold)]
    threshold: f64,
    /// Shortest static interval kept, seconds.
    #[arg(long, default_value_t = DetectorSettings::default().min_duration_s)]
    min_interval_s: f64,
}

impl DetectorArgs {
    fn settings(&self) -> DetectorSettings {
        DetectorSettings {
            window_s: self.window_s,
            threshold: self.threshold,
            min_duration_s: self.min_interval_s,
        }
    }
}

/// A simulated stand run: which plan, which seed, which stand.
#[derive(clap::Args)]
struct SimulatedRun {
    #[arg(long, default_value = "params/paper_plan.yaml")]
    plan: PathBuf,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_enum, default_value = "real")]
    turntable: TurntableArg,
}

/// A calibration scored on a test set.
#[derive(clap::Args)]
struct Scored {
    #[arg(long)]
    calibration: PathBuf,
    #[arg(long)]
    input: PathBuf,
    /// The fit set, to fit the linear baseline for comparison.
    #[arg(long)]
    fit: Option<PathBuf>,
    /// With --fit: also fit this simulator family's exact model form to the fit
    /// set (the achievable reference, column "exact"), weighted by the stand
    /// accuracy the calibration states.
    #[arg(long, value_enum, requires = "fit")]
    family: Option<FamilyArg>,
    /// With --family c: the exact form without the stand's shared errors,
    /// for data simulated with `--independent-stand`.
    #[arg(long, requires = "family")]
    independent_stand: bool,
}

impl Scored {
    fn form(&self) -> Result<Option<crate::sim::exact::Form>, AppError> {
        independent_stand_for_c(self.independent_stand, self.family)?;
        Ok(self.family.map(|f| crate::sim::exact::Form {
            family: f.family(),
            independent_stand: self.independent_stand,
        }))
    }
}

#[derive(clap::Args)]
struct SequenceCli {
    #[arg(long)]
    plan: PathBuf,
    /// The stand's move_to service (a relative name is taken from /).
    #[arg(long, default_value = "/tiltcal_sim/move_to", value_parser = absolute_ros_name)]
    move_to: String,
    /// The recorder node (its record_station, refit and parameter services;
    /// a relative name is taken from /).
    #[arg(long, default_value = "/tiltcal_tumble", value_parser = absolute_ros_name)]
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
}

/// A command-line duration that is not one.
#[derive(Debug, thiserror::Error)]
#[error("`{0}` is not a number of seconds in [0, 86400]")]
struct NotSeconds(String);

/// A duration in seconds on the command line: finite, not negative, at most a day.
fn seconds(text: &str) -> Result<f64, NotSeconds> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=86_400.0).contains(&v) => Ok(v),
        _ => Err(NotSeconds(text.into())),
    }
}

/// Parses the process's arguments, runs the command, and returns the exit
/// status: 0, 1 for a failed command, 2 for a bad command line (clap's).
pub fn main() -> i32 {
    match run(Cli::parse()) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("tiltcal: error: {e}");
            e.exit_code()
        }
    }
}

fn run_fit(fit: Command) -> Result<(), AppError> {
    let Command::Fit {
        input,
        output,
        tool_serial,
        sign,
        reference_free,
        stand_accuracy_deg,
        no_toolface_harmonics,
        input_unit,
        gravity_mps2,
        detector,
        topics,
    } = fit
    else {
        unreachable!("run_fit is given a fit")
    };
    if !reference_free {
        return offline::fit(
            &input,
            &output,
            tool_serial,
            sign.as_deref(),
            stand_accuracy_deg,
            !no_toolface_harmonics,
            &topics.topics(),
        )
        .map(|_| ());
    }
    field::fit_reference_free(&field::FreeFitArgs {
        input: &input,
        output: &output,
        tool_serial,
        sign: sign.as_deref(),
        unit: input_unit,
        gravity_mps2,
        detector: detector.settings(),
        topics: topics.topics(),
    })
    .map(|_| ())
}

fn run_simulate(simulate: Command) -> Result<(), AppError> {
    let Command::Simulate {
        run: r,
        family,
        output_dir,
        bag,
        stream_seconds,
        stream_rate_hz,
    } = simulate
    else {
        unreachable!("run_simulate is given a simulate")
    };
    if bag {
        offline::bags_absent(&output_dir, (stream_seconds, stream_rate_hz))?;
    }
    let model = family.model()?;
    offline::simulate(
        &r.plan,
        r.seed,
        r.turntable.turntable(),
        &model,
        &output_dir,
    )?;
    if bag {
        let stream = (stream_seconds, stream_rate_hz);
        offline::simulate_bags(
            &r.plan,
            r.seed,
            r.turntable.turntable(),
            &model,
            &output_dir,
            stream,
        )?;
    }
    Ok(())
}

fn run_check(check: Command) -> Result<(), AppError> {
    let Command::Check {
        calibration,
        input,
        gravity_mps2,
        tolerance,
        detector,
        report,
        trusted_key,
        topics,
    } = check
    else {
        unreachable!("run_check is given a check")
    };
    let passed = field::check(&field::CheckArgs {
        calibration: &calibration,
        input: &input,
        trusted: &trusted_key,
        gravity_mps2,
        tolerance,
        detector: detector.settings(),
        report: report.as_deref(),
        topics: topics.topics(),
    })?;
    if passed {
        Ok(())
    } else {
        Err(AppError::CheckFailed(format!(
            "{}: the G-total check failed",
            input.display()
        )))
    }
}

pub fn run(cli: Cli) -> Result<(), AppError> {
    match cli.command {
        fit @ Command::Fit { .. } => run_fit(fit),
        check @ Command::Check { .. } => run_check(check),
        Command::Keygen { output_dir } => offline::keygen(&output_dir),
        Command::Correct {
            calibration,
            input,
            output,
            stage,
            balance_variant,
            trusted_key,
            keep_input,
            topics,
        } => {
            let variant = balance_variant.map(|v| match v {
                VariantArg::ThreePoint => BalanceVariant::ThreePoint,
                VariantArg::AllStations => BalanceVariant::AllStations,
            });
            let files = offline::CorrectFiles {
                calibration: &calibration,
                input: &input,
                output: &output,
                trusted: &trusted_key,
                topics: topics.topics(),
                keep_input,
            };
            offline::correct(&files, stage.map(StageArg::stage), variant)
        }
        simulate @ Command::Simulate { .. } => run_simulate(simulate),
        Command::Evaluate(s) => {
            offline::evaluate(&s.calibration, &s.input, s.fit.as_deref(), s.form()?)
        }
        Command::Report { scored: s, output } => offline::report(
            &s.calibration,
            &s.input,
            s.fit.as_deref(),
            s.form()?,
            &output,
        ),
        Command::Demo {
            output_dir,
            run: r,
            offline: true,
            ..
        } => offline::demo(&r.plan, r.seed, r.turntable.turntable(), &output_dir),
        Command::Demo {
            output_dir,
            run,
            stride,
            check,
            ..
        } => live_demo(output_dir, run, stride, check),
        Command::Sequence(args) => sequence(args),
        Command::Benchmark {
            seeds,
            plan,
            turntable,
            family,
            check,
        } => {
            let plan = offline::load_plan(&plan)?;
            let settings = super::benchmark::BenchmarkSettings {
                seeds,
                turntable: turntable.turntable(),
                model: family.model()?,
            };
            let ok = super::benchmark::run(&plan, &settings)?;
            if check && !ok {
                return Err(AppError::Check("a bound was missed (see above)".into()));
            }
            Ok(())
        }
    }
}

#[cfg(feature = "ros")]
fn live_demo(
    output_dir: PathBuf,
    run: SimulatedRun,
    stride: usize,
    check: bool,
) -> Result<(), AppError> {
    let SimulatedRun {
        plan,
        seed,
        turntable,
    } = run;
    let exe = std::env::current_exe().map_err(|source| AppError::Read {
        path: "the tiltcal binary".into(),
        source,
    })?;
    let options = super::demo::DemoOptions {
        output_dir,
        plan: offline::load_plan(&plan)?,
        seed,
        turntable: if turntable == TurntableArg::Ideal {
            "ideal".into()
        } else {
            "real".into()
        },
        bin_dir: exe.parent().map(PathBuf::from).unwrap_or_default(),
        stride,
        per_position: 16,
        check,
    };
    let outcome = super::demo::run(&options)?;
    print!("{}", crate::eval::report::text(&outcome.evaluation));
    println!("report: {}", outcome.report.display());
    if check && !outcome.within_bound {
        return Err(AppError::Check(
            "live accuracy after the refit is outside the bound".into(),
        ));
    }
    Ok(())
}

#[cfg(not(feature = "ros"))]
fn live_demo(_: PathBuf, _: SimulatedRun, _: usize, _: bool) -> Result<(), AppError> {
    Err(AppError::NeedsRos("demo (without --offline)"))
}

#[cfg(feature = "ros")]
fn sequence(a: SequenceCli) -> Result<(), AppError> {
    let args = super::stand::SequenceArgs {
        plan: offline::load_plan(&a.plan)?,
        plan_path: a.plan.display().to_string(),
        move_to: a.move_to,
        recorder: a.recorder,
        journal: a.journal,
        settle: a.settle,
        duration: a.duration,
        attempts: a.attempts,
        limits: crate::sim::stand::StandLimits {
            min_inclination_deg: a.min_inclination_deg,
            max_inclination_deg: a.max_inclination_deg,
        },
        move_timeout: a.move_timeout,
        no_refit: a.no_refit,
    };
    Ok(super::stand::run(args)?)
}

#[cfg(not(feature = "ros"))]
fn sequence(_: SequenceCli) -> Result<(), AppError> {
    Err(AppError::NeedsRos("sequence"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_names_are_made_absolute_and_bad_ones_refused() {
        assert_eq!(absolute_ros_name("other11").unwrap(), "/other11");
        assert_eq!(absolute_ros_name("/a/b_c").unwrap(), "/a/b_c");
        for bad in ["/9bad", "~/x", "/a//b", "/a b", "/"] {
            let e = absolute_ros_name(bad).unwrap_err();
            assert!(e.contains("not a ROS name"), "{bad}: {e}");
        }
    }
}
