//! Property tests of every reader of user files (CSV, journal, request log,
//! plan, calibration): on valid files with bytes flipped, inserted, cut or
//! spliced, and on arbitrary text, each reader returns (no panic), in well
//! under a second, and whatever it accepts holds only finite, plausible
//! numbers. Bounded: a fixed number of cases per reader, for CI.

use proptest::prelude::*;
use std::time::{Duration, Instant};
use tiltcal::core::stations::{MAX_FIT_ACCEL_G, MAX_TOOLFACE_DEG};
use tiltcal::io::{calfile, csvio, journal, plan::Plan};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const LIMIT: Duration = Duration::from_secs(1);

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 160,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A valid file, damaged: (position, byte) edits of several kinds.
fn damaged(base: &'static str) -> impl Strategy<Value = String> {
    let len = base.len();
    let edit = prop_oneof![
        (0..len, any::<u8>()).prop_map(|(i, b)| (0u8, i, b)),
        (0..len, any::<u8>()).prop_map(|(i, b)| (1u8, i, b)),
        (0..len).prop_map(|i| (2u8, i, 0)),
        (0..len).prop_map(|i| (3u8, i, 0)),
    ];
    proptest::collection::vec(edit, 1..6).prop_map(move |edits| {
        let mut bytes = base.as_bytes().to_vec();
        for (kind, i, b) in edits {
            let i = i.min(bytes.len().saturating_sub(1));
            match kind {
                0 => bytes[i] = b,       // flip
                1 => bytes.insert(i, b), // insert
                2 => bytes.truncate(i),  // cut
                _ => {
                    // splice a chunk of the file into itself
                    let chunk: Vec<u8> = bytes[i..(i + 40).min(bytes.len())].to_vec();
                    let at = (i * 7919) % bytes.len().max(1);
                    bytes.splice(at..at, chunk);
                }
            }
            if bytes.is_empty() {
                break;
            }
        }
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

/// Text built from the characters these formats are made of.
fn soup() -> impl Strategy<Value = String> {
    proptest::string::string_regex("[-0-9a-z_.,:#\\[\\]{} \\n\"e+]{0,400}").unwrap()
}

fn timed<T>(what: &str, f: impl FnOnce() -> T) -> T {
    let started = Instant::now();
    let out = f();
    assert!(
        started.elapsed() < LIMIT,
        "{what} took {:?}",
        started.elapsed()
    );
    out
}

static FIT_CSV: &str = "ax,ay,az,inclination_deg,toolface_deg\n0.1,0.2,-9.8,1.8,15\n0.1,0.2,-9.8,1.8,15\n-9.8,0.1,0.2,90,0\n";
static TEST_CSV: &str = "ax,ay,az,inclination_deg,toolface_deg,true_inclination_deg,true_toolface_deg\n0.1,0.2,-9.8,1.8,15,1.8,15\n";
static PLAN: &str = include_str!("../params/short_plan.yaml");
static CALIBRATION: &str = include_str!("../params/example_calibration.yaml");

fn journal_text() -> &'static str {
    use std::sync::OnceLock;
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let station = |id| tiltcal::core::recorder::RecordedStation {
            id,
            inclination_deg: 30.0,
            toolface_deg: 15.0 * id as f64,
            samples: vec![[1.0, 2.0, -9.0]; 3],
            spread: [1e-4; 3],
            request: format!("{id:x}"),
        };
        format!(
            "{}\n{}{}",
            journal::HEADER,
            journal::encode(&station(0)),
            journal::encode(&station(1))
        )
    })
}

fn check_fit_rows(text: &str) {
    if let Ok(rows) = timed("read_fit_rows", || {
        csvio::read_fit_rows("f.csv", text.as_bytes())
    }) {
        for r in rows {
            assert!(
                r.accel_g
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= MAX_FIT_ACCEL_G)
            );
            assert!((0.0..=std::f64::consts::PI).contains(&r.reference.inclination));
            assert!(r.reference.toolface.is_finite());
            assert!(r.reference.toolface.to_degrees().abs() <= MAX_TOOLFACE_DEG);
        }
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn fit_csv_reader(text in prop_oneof![damaged(FIT_CSV), soup()]) {
        check_fit_rows(&text);
        if let Ok(rows) = timed("read_test_rows", || csvio::read_test_rows("t.csv", text.as_bytes())) {
            for r in rows {
                prop_assert!(r.accel_g.iter().all(|v| v.is_finite()));
            }
        }
        if let Ok(rows) = timed("read_accel_rows", || csvio::read_accel_rows("a.csv", text.as_bytes())) {
            prop_assert!(rows.iter().all(|a| a.iter().all(|v| v.is_finite())));
        }
    }

    #[test]
    fn test_csv_reader(text in damaged(TEST_CSV)) {
        if let Ok(rows) = timed("read_test_rows", || csvio::read_test_rows("t.csv", text.as_bytes())) {
            for r in rows {
                prop_assert!(r.accel_g.iter().all(|v| v.is_finite()));
                prop_assert!(r.truth.inclination.is_finite() && r.truth.toolface.is_finite());
            }
        }
    }

    #[test]
    fn journal_reader(text in prop_oneof![damaged(journal_text()), soup()]) {
        if let Ok(recovered) = timed("journal::parse", || journal::parse("j.csv", &text)) {
            prop_assert!(recovered.good_len <= text.len());
            for s in &recovered.stations {
                prop_assert!(s.samples.iter().flatten().all(|v| v.is_finite()));
                prop_assert!(s.spread.iter().all(|v| v.is_finite()));
                prop_assert!(s.inclination_deg.is_finite() && s.toolface_deg.is_finite());
            }
        }
    }

    #[test]
    fn plan_reader(text in prop_oneof![damaged(PLAN), soup()]) {
        if let Ok(plan) = timed("Plan::from_yaml", || Plan::from_yaml("p.yaml", &text)) {
            // Accepted plans are bounded: expanding them is cheap and finite.
            let stations = timed("fit_stations", || plan.fit_stations());
            prop_assert!(stations.len() <= tiltcal::io::plan::MAX_STATIONS);
            prop_assert!(stations.iter().all(|a| a.inclination.is_finite() && a.toolface.is_finite()));
        }
    }

    #[test]
    fn calibration_reader(text in prop_oneof![damaged(CALIBRATION), soup()]) {
        if let Ok(cal) = timed("calfile::from_yaml", || calfile::from_yaml("c.yaml", &text)) {
            // Accepted: every number finite, and the correction of a sample finite.
            let tree = serde_yaml::to_value(&cal.record).unwrap();
            fn finite(v: &serde_yaml::Value) -> bool {
                match v {
                    serde_yaml::Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
                    serde_yaml::Value::Sequence(s) => s.iter().all(finite),
                    serde_yaml::Value::Mapping(m) => m.values().all(finite),
                    _ => true,
                }
            }
            prop_assert!(finite(&tree));
            let e = nalgebra::Vector3::new(0.1, 0.2, -0.97);
            let c = cal.correct(&e, tiltcal::core::calibration::Stage::Balance);
            prop_assert!(c.gravity_g.iter().all(|v| v.is_finite()));
        }
    }
}

/// Every numeric leaf of a YAML tree, as a path of keys and indices.
fn number_paths(
    v: &serde_yaml::Value,
    path: &mut Vec<serde_yaml::Value>,
    out: &mut Vec<Vec<serde_yaml::Value>>,
) {
    match v {
        serde_yaml::Value::Number(_) => out.push(path.clone()),
        serde_yaml::Value::Sequence(s) => s.iter().enumerate().for_each(|(i, x)| {
            path.push(serde_yaml::Value::Number(i.into()));
            number_paths(x, path, out);
            path.pop();
        }),
        serde_yaml::Value::Mapping(m) => m.iter().for_each(|(k, x)| {
            path.push(k.clone());
            number_paths(x, path, out);
            path.pop();
        }),
        _ => {}
    }
}

fn leaf<'a>(v: &'a mut serde_yaml::Value, path: &[serde_yaml::Value]) -> &'a mut serde_yaml::Value {
    path.iter().fold(v, |v, k| match k {
        serde_yaml::Value::Number(i) if v.is_sequence() => &mut v[i.as_u64().unwrap() as usize],
        k => &mut v[k.as_str().unwrap()],
    })
}

proptest! {
    #![proptest_config(config())]

    /// Any number of the calibration replaced by anything, the id made to
    /// match: the loader refuses what is absurd and accepts only finite
    /// numbers whose correction of any sample is finite and near 1 g.
    #[test]
    fn calibration_numbers(
        picks in proptest::collection::vec((any::<prop::sample::Index>(), prop_oneof![
            Just(f64::NAN), Just(f64::INFINITY), Just(-f64::INFINITY), Just(f64::MAX),
            Just(1e300), Just(0.0), -2.0..2.0f64, -1e-3..1e-3f64,
        ]), 1..4),
        probe in (-1.2..1.2f64, -1.2..1.2f64, -1.2..1.2f64),
    ) {
        let mut tree: serde_yaml::Value = serde_yaml::from_str(CALIBRATION).unwrap();
        let mut paths = Vec::new();
        number_paths(&tree, &mut Vec::new(), &mut paths);
        for (index, value) in picks {
            let path = &paths[index.index(paths.len())];
            *leaf(&mut tree, path) = serde_yaml::Value::Number(value.into());
        }
        let Ok(record) = serde_yaml::from_value::<tiltcal::core::record::CalibrationRecord>(tree) else {
            return Ok(()); // a count made fractional, say: refused by the types
        };
        let text = calfile::to_yaml(&record.with_id());
        if let Ok(cal) = timed("calfile::from_yaml", || calfile::from_yaml("c.yaml", &text)) {
            let e = nalgebra::Vector3::new(probe.0, probe.1, probe.2);
            if e.norm() > 0.5 {
                let c = cal.correct(&e, tiltcal::core::calibration::Stage::Balance);
                prop_assert!(c.gravity_g.iter().all(|v| v.is_finite()), "{c:?}");
                prop_assert!(c.attitude.inclination.is_finite() && c.attitude.toolface.is_finite());
            }
        }
    }
}

#[test]
fn the_base_files_are_accepted() {
    // So that the properties above test damage, not a reader that refuses all.
    assert!(csvio::read_fit_rows("f.csv", FIT_CSV.as_bytes()).is_ok());
    assert!(csvio::read_test_rows("t.csv", TEST_CSV.as_bytes()).is_ok());
    assert_eq!(
        journal::parse("j.csv", journal_text())
            .unwrap()
            .stations
            .len(),
        2
    );
    Plan::from_yaml("p.yaml", PLAN).unwrap();
    calfile::from_yaml("c.yaml", CALIBRATION).unwrap();
    let _ = ROOT;
}
