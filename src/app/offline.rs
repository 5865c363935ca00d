//! The offline commands on files: fit, correct, simulate, evaluate, report,
//! and the offline demo that chains them.

use super::AppError;
use crate::core::attitude::STANDARD_GRAVITY;
use crate::core::balance::BalanceVariant;
use crate::core::calibration::{Calibration, Stage};
use crate::core::fit::{self, FitOptions};
use crate::core::stations::{FitRow, StandAccuracy, TestRow};
use crate::eval::baseline::LinearBaseline;
use crate::eval::evaluate::{self, Evaluation};
use crate::io::plan::Plan;
use crate::io::{calfile, csvio, journal};
use crate::sim::exact::Form;
use crate::sim::{ErrorModel, Turntable, experiment};
use std::io::Write;
use std::path::Path;

fn display(p: &Path) -> String {
    p.display().to_string()
}

/// Writes through a temporary file in the same directory and renames it, so
/// a failure leaves no partial output behind.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<&std::fs::File>) -> std::io::Result<()>,
) -> Result<(), AppError> {
    crate::io::files::write_atomic(path, write).map_err(|source| AppError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Refuses an output that is one of the inputs (the same file, also through
/// a link), before anything is read or written.
pub fn distinct_output(output: &Path, inputs: &[&Path]) -> Result<(), AppError> {
    let resolved = |p: &Path| {
        let p = crate::io::files::resolve_links(p).unwrap_or_else(|_| p.to_path_buf());
        match (p.parent(), p.file_name()) {
            (Some(dir), Some(name)) => std::fs::canonicalize(if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            })
            .map(|d| d.join(name))
            .unwrap_or(p),
            _ => p,
        }
    };
    let out = resolved(output);
    for input in inputs {
        let input_path = resolved(input);
        // A bag is a directory: nothing may be written inside it (nor inside
        // the bag of an .mcap file given on its own).
        let bag_dir = if input_path.is_dir() {
            Some(input_path.clone())
        } else {
            input_path
                .parent()
                .filter(|d| d.join("metadata.yaml").exists())
                .map(Path::to_path_buf)
        };
        if input_path == out || bag_dir.is_some_and(|d| out.starts_with(d)) {
            return Err(AppError::OutputIsInput {
                output: output.to_path_buf(),
                input: input.to_path_buf(),
            });
        }
    }
    Ok(())
}

pub fn load_plan(path: &Path) -> Result<Plan, AppError> {
    let text = match crate::io::limits::read_bounded(path, crate::io::limits::MAX_PLAN_BYTES) {
        Ok(text) => text,
        Err(crate::io::limits::LimitError::Io(e)) => return Err(AppError::read(path)(e)),
        Err(source) => {
            return Err(AppError::Plan(crate::io::plan::PlanError::Limit {
                path: display(path),
                source,
            }));
        }
    };
    Ok(Plan::from_yaml(&display(path), &text)?)
}

pub fn load_calibration(path: &Path) -> Result<Calibration, AppError> {
    Ok(calfile::load(&display(path))?)
}

pub fn now() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

/// What `fit` reads from its input besides the rows.
#[derive(Debug, Default)]
pub struct FitInput {
    pub rows: Vec<FitRow>,
    /// The noise of one raw sample where the rows are means (a journal's spread).
    pub sample_noise_g: Option<f64>,
    /// The stand accuracy the file declares (`# stand_accuracy_deg: I, T`).
    pub stand_accuracy: Option<StandAccuracy>,
}

/// Fit rows from a CSV or a recorder's journal (it has a `check` column),
/// with what the file says of itself.
pub fn read_fit(path: &Path) -> Result<FitInput, AppError> {
    let limit = crate::io::limits::MAX_FIT_BYTES;
    let text = crate::io::limits::read_bounded(path, limit).map_err(|e| match e {
        crate::io::limits::LimitError::Io(e) => AppError::read(path)(e),
        other => AppError::Recording {
            path: path.to_path_buf(),
            reason: other.to_string(),
        },
    })?;
    if journal::is_journal_behind_comments(&text) {
        return Err(AppError::Recording {
            path: path.to_path_buf(),
            reason: "a recorder's journal with lines before its header: a journal is read as \
                     the recorder wrote it (its rows are checked), so remove them; give the \
                     stand accuracy with --stand-accuracy-deg"
                .into(),
        });
    }
    if journal::is_journal(&text) {
        let recovered = journal::parse(&display(path), &text)?;
        for w in &recovered.warnings {
            eprintln!("tiltcal: warning: {w}");
        }
        if recovered.stations.is_empty() {
            return Err(AppError::EmptyJournal {
                path: path.to_path_buf(),
            });
        }
        let sample_noise_g = crate::core::recorder::sample_noise_g(&recovered.stations);
        if sample_noise_g.is_none() {
            eprintln!(
                "tiltcal: warning: {}: no station keeps its raw spread: the noise is pooled from \
                 its rows, which are means, so the live sigmas will be too small",
                display(path)
            );
        }
        return Ok(FitInput {
            rows: crate::core::recorder::fit_rows(&recovered.stations),
            sample_noise_g,
            stand_accuracy: None,
        });
    }
    Ok(FitInput {
        rows: csvio::read_fit_rows(&display(path), text.as_bytes())?,
        sample_noise_g: None,
        stand_accuracy: csvio::declared_stand_accuracy(&display(path), &text)?,
    })
}

pub fn read_test(path: &Path) -> Result<Vec<TestRow>, AppError> {
    let file = std::fs::File::open(path).map_err(AppError::read(path))?;
    Ok(csvio::read_test_rows(&display(path), file)?)
}

/// `tiltcal fit`: rows in, the calibration file out, a summary on stderr.
/// `tiltcal keygen`.
pub fn keygen(dir: &Path) -> Result<(), AppError> {
    let (private, public) = crate::io::signing::keygen(dir)?;
    eprintln!(
        "tiltcal: key pair written: {} (private: keep it so) and {}",
        display(&private),
        display(&public)
    );
    Ok(())
}

pub fn fit(
    input: &Path,
    output: &Path,
    tool_serial: Option<String>,
    sign: Option<&Path>,
    stand_accuracy: Option<StandAccuracy>,
    toolface_harmonics: bool,
    topics: &super::bags::BagTopics,
) -> Result<Calibration, AppError> {
    distinct_output(output, &[input])?;
    let key = sign.map(crate::io::signing::load_signing_key).transpose()?;
    let FitInput {
        rows,
        sample_noise_g,
        stand_accuracy: declared,
    } = if crate::io::bag::is_bag(input) {
        FitInput {
            rows: super::bags::read_fit_rows(input, topics)?,
            ..FitInput::default()
        }
    } else {
        read_fit(input)?
    };
    eprintln!(
        "tiltcal: fitting {} rows from {}",
        rows.len(),
        display(input)
    );
    let defaults = FitOptions::default();
    // The flag wins over what the file declares, which wins over the default.
    if let (Some(flag), Some(file)) = (stand_accuracy, declared)
        && file.has_shared_errors()
        && !flag.has_shared_errors()
    {
        eprintln!(
            "tiltcal: the file declares shared stand errors {:?}; --stand-accuracy-deg replaces \
             the declaration whole and states none (give four values to keep them)",
            file.declared_degrees()
        );
    }
    let (accuracy, source) = match (stand_accuracy, declared) {
        (Some(a), _) => (a, "--stand-accuracy-deg"),
        (None, Some(a)) => (a, "the file's declaration"),
        (None, None) => (defaults.stand_accuracy, "the default"),
    };
    let [i, t] = accuracy.degrees();
    eprintln!(
        "tiltcal: references weighted by a stand accuracy of {}°, {}° 1σ ({source})",
        csvio::short(i),
        csvio::short(t)
    );
    if accuracy.has_shared_errors() {
        // As declared, not the radians' round trip.
        let declared = accuracy.declared_degrees();
        eprintln!(
            "tiltcal: shared stand errors declared, 1σ offset per inclination {}°, wobble {}°: \
             fitted and taken out of the references (the notes say what was found), and the \
             live inclination sigmas carry what is left of them",
            csvio::short(declared[2]),
            csvio::short(declared[3])
        );
    }
    let options = FitOptions {
        created: now(),
        tool_serial,
        stand_accuracy: accuracy,
        sample_noise_g,
        toolface_harmonics,
        ..FitOptions::default()
    };
    let cal = fit::fit(&rows, &options).map_err(|source| AppError::Fit {
        input: display(input),
        source,
    })?;
    let record = match &key {
        Some(k) => crate::io::signing::sign(cal.record.clone(), k),
        None => cal.record.clone(),
    };
    let yaml = calfile::to_yaml(&record);
    write_atomic(output, |w| w.write_all(yaml.as_bytes()))?;
    eprint!("{}", fit_summary(&cal));
    eprintln!(
        "tiltcal: calibration {} written to {}",
        cal.id(),
        display(output)
    );
    Ok(cal)
}

fn fit_summary(cal: &Calibration) -> String {
    let f = &cal.record;
    let mut out = format!(
        "  {} stations, noise {:.3e} g, EF radius rms {:.3e} g, {} plane sets, tumble harmonics {}\n",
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
        out += &format!(
            "  band {:8.3}°: {:3} stations, rms efpf {:.2e} tumble {} {}\n",
            b.inclination_deg,
            b.stations,
            b.stage_rms.efpf_g,
            b.stage_rms
                .tumble_g
                .map(|v| format!("{v:.2e}"))
                .unwrap_or_else(|| "-".into()),
            b.notes.join("; ")
        );
        if let Some(v) = &b.validation {
            out += &format!("    {}\n", v.summary());
        }
    }
    for n in &f.statistics.notes {
        out += &format!("  note: {n}\n");
    }
    out
}

/// The files of `tiltcal correct`.
pub struct CorrectFiles<'a> {
    pub calibration: &'a Path,
    pub input: &'a Path,
    pub output: &'a Path,
    /// Public keys, one of which must have signed the calibration (if any).
    pub trusted: &'a [std::path::PathBuf],
    /// For a bag input: its Imu topic, and whether to copy its channels.
    pub topics: super::bags::BagTopics,
    pub keep_input: bool,
}

/// `tiltcal correct`: one output row per input row, in order.
pub fn correct(
    files: &CorrectFiles,
    stage: Option<Stage>,
    variant: Option<BalanceVariant>,
) -> Result<(), AppError> {
    let CorrectFiles {
        calibration,
        input,
        output,
        trusted,
        ..
    } = *files;
    distinct_output(output, &[calibration, input])?;
    let keys = trusted
        .iter()
        .map(|p| crate::io::signing::load_public_key(p))
        .collect::<Result<Vec<_>, _>>()?;
    let cal = calfile::load_verified(&display(calibration), &keys)?;
    if cal.is_reference_free() {
        eprintln!(
            "tiltcal: warning: {}",
            crate::core::reference_free::LIMITATIONS
        );
    }
    if crate::io::bag::is_bag(input) {
        if stage.is_some() || variant.is_some() {
            return Err(AppError::Argument(
                "--stage and --balance-variant are for CSV input: a bag is corrected as tiltcal_correct publishes (the calibration's full pipeline)".into(),
            ));
        }
        let n = super::bags::correct(cal, input, output, &files.topics, files.keep_input)?;
        eprintln!(
            "tiltcal: {n} Imu messages corrected into the bag {}",
            display(output)
        );
        return Ok(());
    }
    correct_csv(&cal, input, output, stage, variant)
}

/// `correct` on a CSV: every row to `stage` (default: the full pipeline, or
/// efpf for a reference-free calibration).
fn correct_csv(
    cal: &Calibration,
    input: &Path,
    output: &Path,
    stage: Option<Stage>,
    variant: Option<BalanceVariant>,
) -> Result<(), AppError> {
    let asked = stage;
    let stage = stage.unwrap_or(if cal.is_reference_free() {
        Stage::EfPf
    } else {
        Stage::Balance
    });
    let file = std::fs::File::open(input).map_err(AppError::read(input))?;
    let variant = variant.unwrap_or_else(|| cal.default_variant());
    let header = [
        "inclination_deg",
        "toolface_deg",
        "inclination_sigma_deg",
        "toolface_sigma_deg",
        "gravity_mps2",
        "band",
        "quadrant",
        "stage",
    ];
    // Row in, row out: memory does not grow with the file. A failure inside
    // is kept here and the partial output discarded by write_atomic.
    let mut failure: Option<AppError> = None;
    let (mut rows, mut short, mut far) = (0u64, 0u64, 0u64);
    let mut by_stage = [0u64; 4];
    let written = write_atomic(output, |w| {
        csvio::write_rows(w, &header, std::iter::empty())?;
        let streamed = csvio::for_each_accel_row(&display(input), file, |line, raw| {
            let c = cal.correct_with(&cal.to_g(&raw), stage, variant);
            let gravity = c.gravity_g.norm() * cal.mps2_per_g();
            // The sigmas tiltcal_correct publishes: per-sample noise and the
            // calibration's own held-out error at this band and stage.
            let (sigma_i, sigma_t) = cal.sigmas(&c, cal.noise_g());
            let outputs = [
                c.attitude.inclination,
                c.attitude.toolface,
                sigma_i,
                sigma_t,
                gravity,
            ];
            if !outputs.iter().all(|v| v.is_finite()) {
                return Err(AppError::NotFinite {
                    path: input.to_path_buf(),
                    line,
                });
            }
            rows += 1;
            short += u64::from(c.stage < stage);
            by_stage[c.stage as usize] += 1;
            far += u64::from((c.gravity_g.norm() - 1.0).abs() > 0.5);
            let row = [
                c.attitude.inclination.to_degrees(),
                c.attitude.toolface.to_degrees(),
                sigma_i.to_degrees(),
                sigma_t.to_degrees(),
                gravity,
                c.band as f64,
                c.quadrant as f64,
                c.stage as u8 as f64,
            ];
            csvio::write_row(w, &row).map_err(|source| AppError::Write {
                path: output.to_path_buf(),
                source,
            })
        });
        // Most rows half a g off is no shock: the input is in another unit
        // than the calibration takes, and its output would be nonsense.
        let streamed = streamed.and_then(|n| match far * 2 > n {
            true => Err(super::other_unit(input, cal, far, n)),
            false => Ok(()),
        });
        streamed.map_err(|e| {
            failure = Some(e);
            std::io::Error::other("stopped")
        })
    });
    if let Some(e) = failure {
        return Err(e);
    }
    written?;
    say_stages(asked, stage, rows, short, &by_stage);
    eprintln!("tiltcal: {rows} rows corrected to {}", display(output));
    Ok(())
}

/// What `correct` reached: without a stage asked for, the full pipeline is
/// whatever the calibration has at each row, said as a count per stage;
/// a stage asked for and not reached at `short` of `rows` is a warning.
fn say_stages(asked: Option<Stage>, stage: Stage, rows: u64, short: u64, by_stage: &[u64; 4]) {
    match asked {
        None if short > 0 => {
            let applied: Vec<String> = Stage::ALL
                .into_iter()
                .filter(|&s| by_stage[s as usize] > 0)
                .map(|s| format!("{} {}", s.name(), by_stage[s as usize]))
                .collect();
            eprintln!(
                "tiltcal: the full pipeline by the calibration's stages: {} rows (see the `stage` column)",
                applied.join(", ")
            );
        }
        Some(_) if short > 0 => eprintln!(
            "tiltcal: warning: {short} of {rows} rows corrected only to a lower stage (the calibration lacks `{}` there; see the `stage` column)",
            stage.name()
        ),
        _ => {}
    }
}

/// Every method of the evaluation on `test`; with fit rows, the linear baseline too.
pub fn evaluation(cal: &Calibration, test: &[TestRow], fit_rows: Option<&[FitRow]>) -> Evaluation {
    let baseline = fit_rows.and_then(LinearBaseline::fit);
    evaluate::evaluate(cal, baseline.as_ref(), test)
}

/// Scores a fitted exact form on the test rows as `Method::Exact`.
pub fn score_exact(fit: &crate::sim::exact::ExactFit, rows: &[TestRow], ev: &mut Evaluation) {
    for row in rows {
        let g = fit.sensor.invert(&row.accel_g);
        ev.add(
            row.reference.inclination.to_degrees(),
            evaluate::Method::Exact,
            crate::core::attitude::Attitude::from_gravity(&g),
            row.truth,
        );
    }
}

/// `evaluation` with the exact-form reference `form` fitted to the fit
/// rows, weighted by the stand accuracy the calibration states.
pub fn evaluation_with_reference(
    cal: &Calibration,
    test: &[TestRow],
    fit_rows: Option<&[FitRow]>,
    form: Option<Form>,
) -> Evaluation {
    if let Some(rows) = fit_rows
        && fit::rows_hash(rows) != cal.record.input_hash
    {
        eprintln!(
            "tiltcal: warning: the fit rows are not the ones this calibration was fitted \
             from (their input_hash differs): the linear12 and exact columns are fitted to \
             other data"
        );
    }
    let mut ev = evaluation(cal, test, fit_rows);
    if let (Some(rows), Some(form)) = (fit_rows, form) {
        say_which_form(cal, form);
        if let Some(reference) = reference_fit(cal, rows, form) {
            score_exact(&reference, test, &mut ev);
        }
    }
    ev
}

/// Says which exact form `evaluate` and `report` fit, and warns where the
/// calibration's declaration of the stand suggests the other: a file
/// cannot tell which stand its rows came from.
fn say_which_form(cal: &Calibration, form: Form) {
    let stand = cal.stand_accuracy();
    let shared = form.shared_errors(stand);
    eprintln!(
        "tiltcal: the exact-form reference: family {}'s form{}",
        form.family.name(),
        if shared {
            ", with the stand's shared errors (a tilt offset per inclination and the wobble)"
        } else {
            ""
        }
    );
    if shared && !stand.has_shared_errors() {
        eprintln!(
            "tiltcal: warning: the calibration declares no errors the stand's stations share; \
             if its rows were simulated with --independent-stand, give that flag here too"
        );
    } else if form.independent_stand && stand.has_shared_errors() {
        eprintln!(
            "tiltcal: warning: --independent-stand, but the calibration declares errors the \
             stand's stations share: the exact form is fitted without them"
        );
    }
}

/// The exact form `form` fitted to the fit rows, weighted by the stand
/// accuracy the calibration states; `None`, said on stderr, where there
/// are too few stations for its numbers.
pub fn reference_fit(
    cal: &Calibration,
    fit_rows: &[FitRow],
    form: Form,
) -> Option<crate::sim::exact::ExactFit> {
    let stand = cal.stand_accuracy();
    let reference =
        crate::sim::exact::fit_with(form.family, fit_rows, stand, form.shared_errors(stand));
    if reference.is_none() {
        eprintln!("tiltcal: the exact-form reference could not be fitted (too few stations)");
    }
    reference
}

/// `tiltcal evaluate`: the tables on stdout.
pub fn evaluate(
    calibration: &Path,
    input: &Path,
    fit: Option<&Path>,
    form: Option<Form>,
) -> Result<(), AppError> {
    let cal = load_calibration(calibration)?;
    let test = read_test(input)?;
    let fit_rows = fit.map(read_fit).transpose()?.map(|f| f.rows);
    let ev = evaluation_with_reference(&cal, &test, fit_rows.as_deref(), form);
    print!("{}", crate::eval::report::text(&ev));
    Ok(())
}

/// `tiltcal report`: the HTML page.
pub fn report(
    calibration: &Path,
    input: &Path,
    fit: Option<&Path>,
    form: Option<Form>,
    output: &Path,
) -> Result<(), AppError> {
    let inputs: Vec<&Path> = [Some(calibration), Some(input), fit]
        .into_iter()
        .flatten()
        .collect();
    distinct_output(output, &inputs)?;
    let cal = load_calibration(calibration)?;
    let test = read_test(input)?;
    let fit_rows = fit.map(read_fit).transpose()?.map(|f| f.rows);
    let ev = evaluation_with_reference(&cal, &test, fit_rows.as_deref(), form);
    let html = crate::eval::report::html(&cal, &ev, &test, &display(input));
    write_atomic(output, |w| w.write_all(html.as_bytes()))?;
    eprintln!("tiltcal: report written to {}", display(output));
    Ok(())
}

fn mps2(v: f64) -> f64 {
    v * STANDARD_GRAVITY
}

/// Refuses `simulate --bag` before anything is written when a bag it would
/// write exists: the CSVs and the bags would come from different seeds.
pub fn bags_absent(dir: &Path, (seconds, rate_hz): (f64, f64)) -> Result<(), AppError> {
    let within = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
    if !within(seconds, 0.0, 86_400.0) || !within(rate_hz, 1.0, 100_000.0) {
        return Err(AppError::Argument(format!(
            "--stream-seconds {seconds} must be in [0, 86400] and --stream-rate-hz {rate_hz} in [1, 100000]"
        )));
    }
    for name in ["fit_bag", "test_bag", "stream_bag"] {
        let path = dir.join(name);
        if path.exists() {
            return Err(AppError::Argument(format!(
                "{} exists: simulate --bag writes new bags (remove it or choose another --output-dir)",
                display(&path)
            )));
        }
    }
    Ok(())
}

/// What the stand says of itself, which travels with its rows: the plan's
/// statement, else the simulated stand's own (0 on an ideal one).
fn declared_stand(plan: &Plan, turntable: Turntable, model: &ErrorModel) -> StandAccuracy {
    match turntable {
        Turntable::Ideal => StandAccuracy::EXACT,
        Turntable::Real { .. } => plan
            .stand_accuracy()
            .unwrap_or_else(|| turntable.declared_accuracy(model)),
    }
}

/// `tiltcal simulate --bag`: DIR/fit_bag and DIR/test_bag, the rows of
/// fit.csv and test.csv as bags (the same seed gives the same samples).
pub fn simulate_bags(
    plan: &Path,
    seed: u64,
    turntable: Turntable,
    model: &ErrorModel,
    dir: &Path,
    (stream_seconds, stream_rate_hz): (f64, f64),
) -> Result<(), AppError> {
    let plan_data = load_plan(plan)?;
    let run = experiment::simulate_run(&plan_data, model, turntable, seed);
    let accel = |a: nalgebra::Vector3<f64>| [mps2(a.x), mps2(a.y), mps2(a.z)];
    let fit_rows: Vec<_> = run
        .fit
        .iter()
        .map(|s| (accel(s.accel_g), s.reference))
        .collect();
    super::bags::write_stand_bag(&dir.join("fit_bag"), &fit_rows)?;
    super::bags::write_imu_bag(
        &dir.join("test_bag"),
        run.test.iter().map(|s| accel(s.accel_g)),
    )?;
    eprintln!(
        "tiltcal: bags {} and {} written",
        display(&dir.join("fit_bag")),
        display(&dir.join("test_bag"))
    );
    // A bag's stand references carry no accuracy; fit.csv's first line does.
    let declared = declared_stand(&plan_data, turntable, model);
    if declared != StandAccuracy::from_degrees(StandAccuracy::DEFAULT_DEG) {
        eprintln!(
            "tiltcal: note: fit_bag carries no stand accuracy, and `fit` takes the default for \
             it; fit it with --stand-accuracy-deg {} as fit.csv declares",
            declared
                .declared_degrees()
                .iter()
                .map(|d| format!("{d}"))
                .collect::<Vec<_>>()
                .join(",")
        );
    }
    if stream_seconds > 0.0 {
        let mut rng = crate::sim::rng::Rng::new(seed ^ 0x5eed);
        let n = super::bags::write_stream_bag(
            &dir.join("stream_bag"),
            &run.sensor,
            &plan_data.test_stations(),
            stream_rate_hz,
            stream_seconds,
            &mut rng,
        )?;
        eprintln!(
            "tiltcal: {n} samples in {}",
            display(&dir.join("stream_bag"))
        );
    }
    Ok(())
}

/// Family (c)'s drawn stand errors, for truth.yaml: the wobble and the
/// offset at each inclination the stand read, degrees.
fn stand_truth_yaml(stand: &crate::sim::CorrelatedStand) -> String {
    let mut out = format!(
        "stand_shared_errors:\n  wobble_deg: {:e}\n  wobble_phase_deg: {}\n  offsets_deg:\n",
        stand.wobble_rad.to_degrees(),
        stand.wobble_phase.to_degrees()
    );
    for (key, offset) in &stand.offsets {
        let inclination = *key as f64 * crate::core::stations::SAME_ANGLE_DEG;
        out += &format!("    {inclination}: {:e}\n", offset.to_degrees());
    }
    out
}

/// `tiltcal simulate`: DIR/fit.csv, DIR/test.csv and DIR/truth.yaml.
pub fn simulate(
    plan: &Path,
    seed: u64,
    turntable: Turntable,
    model: &ErrorModel,
    dir: &Path,
) -> Result<(), AppError> {
    let plan_data = load_plan(plan)?;
    std::fs::create_dir_all(dir).map_err(|source| AppError::Create {
        path: dir.to_path_buf(),
        source,
    })?;
    let run = experiment::simulate_run(&plan_data, model, turntable, seed);
    let declared = declared_stand(&plan_data, turntable, model);
    if declared.has_shared_errors() && run.stand.is_none() {
        eprintln!(
            "tiltcal: warning: the plan declares errors the stand's stations share, which \
             this stand does not have: fit.csv declares them all the same, as the plan states"
        );
    }
    write_atomic(&dir.join("fit.csv"), |w| {
        writeln!(w, "{}", csvio::stand_accuracy_comment(&declared))?;
        csvio::write_rows(
            w,
            &["ax", "ay", "az", "inclination_deg", "toolface_deg"],
            run.fit.iter().map(|s| {
                let (a, r) = (s.accel_g, s.reference);
                let (i, t) = (r.inclination.to_degrees(), r.toolface.to_degrees());
                vec![mps2(a.x), mps2(a.y), mps2(a.z), i, t]
            }),
        )
    })?;
    write_atomic(&dir.join("test.csv"), |w| {
        csvio::write_rows(
            w,
            &csvio::TEST_COLUMNS,
            run.test.iter().map(|s| {
                let mut row = vec![mps2(s.accel_g.x), mps2(s.accel_g.y), mps2(s.accel_g.z)];
                for a in [s.reference, s.truth, s.floor] {
                    row.extend([a.inclination.to_degrees(), a.toolface.to_degrees()]);
                }
                row
            }),
        )
    })?;
    let sensor = serde_yaml::to_string(&run.sensor).map_err(AppError::Truth)?;
    let truth = format!(
        "# Ground truth of the simulated sensor: for scoring only, never for fitting.\nseed: {seed}\nturntable: {}\nsensor:\n{}",
        match turntable {
            Turntable::Ideal => "ideal",
            Turntable::Real { .. } if model.independent_stand => {
                "real (0.018 deg counts, 0.001 deg positioning), its errors each station's \
                 own: family c's shared errors left out (--independent-stand)"
            }
            Turntable::Real { .. } => "real (0.018 deg counts, 0.001 deg positioning)",
        },
        sensor
            .lines()
            .map(|l| format!("  {l}\n"))
            .collect::<String>()
    );
    let truth = match &run.stand {
        Some(stand) => truth + &stand_truth_yaml(stand),
        None => truth,
    };
    write_atomic(&dir.join("truth.yaml"), |w| w.write_all(truth.as_bytes()))?;
    eprintln!(
        "tiltcal: simulated {} fit rows and {} test rows into {}",
        run.fit.len(),
        run.test.len(),
        display(dir)
    );
    Ok(())
}

/// `tiltcal demo --offline`: simulate, fit, evaluate, report, on files.
pub fn demo(plan: &Path, seed: u64, turntable: Turntable, dir: &Path) -> Result<(), AppError> {
    eprintln!("tiltcal demo: 1/4 simulating the plan (seed {seed})");
    simulate(plan, seed, turntable, &ErrorModel::default(), dir)?;
    let (fit_csv, test_csv) = (dir.join("fit.csv"), dir.join("test.csv"));
    eprintln!("tiltcal demo: 2/4 fitting");
    let cal = fit(
        &fit_csv,
        &dir.join("calibration.yaml"),
        None,
        None,
        Some(turntable.accuracy()),
        true,
        &super::bags::BagTopics::default(),
    )?;
    eprintln!("tiltcal demo: 3/4 evaluating on the held-out test set");
    let test = read_test(&test_csv)?;
    let fit_rows = read_fit(&fit_csv)?.rows;
    let ev = evaluation(&cal, &test, Some(&fit_rows));
    print!("{}", crate::eval::report::text(&ev));
    eprintln!("tiltcal demo: 4/4 writing the report");
    let report = dir.join("report.html");
    let html = crate::eval::report::html(&cal, &ev, &test, &display(&test_csv));
    write_atomic(&report, |w| w.write_all(html.as_bytes()))?;
    println!("report: {}", display(&report));
    Ok(())
}
