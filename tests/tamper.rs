//! A calibration edited on purpose, with its id recomputed so that only the
//! plausibility checks stand in the way. The id is recomputed here from the
//! canonical encoding as README documents it, by code of this test's own,
//! so the test checks the documentation too.

use serde_yaml::Value;
use sha2::{Digest, Sha256};
use tiltcal::io::calfile;

const EXAMPLE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/params/example_calibration.yaml"
);

/// README's canonical encoding: a tag byte and its payload.
fn encode(v: &Value, out: &mut Vec<u8>) {
    let len = |out: &mut Vec<u8>, n: usize| out.extend((n as u64).to_le_bytes());
    match v {
        Value::Null => out.push(b'n'),
        Value::Bool(true) => out.push(b't'),
        Value::Bool(false) => out.push(b'f'),
        Value::Number(n) => {
            out.push(b'd');
            out.extend(n.as_f64().unwrap().to_le_bytes());
        }
        Value::String(s) => {
            out.push(b's');
            len(out, s.len());
            out.extend(s.as_bytes());
        }
        Value::Sequence(items) => {
            out.push(b'l');
            len(out, items.len());
            items.iter().for_each(|i| encode(i, out));
        }
        Value::Mapping(map) => {
            let mut entries: Vec<(&str, &Value)> =
                map.iter().map(|(k, v)| (k.as_str().unwrap(), v)).collect();
            entries.sort_by_key(|(k, _)| k.as_bytes().to_vec());
            out.push(b'm');
            len(out, entries.len());
            for (k, v) in entries {
                encode(&Value::String(k.into()), out);
                encode(v, out);
            }
        }
        Value::Tagged(t) => encode(&t.value, out),
    }
}

fn id_of(tree: &Value) -> String {
    let mut content = tree.clone();
    content.as_mapping_mut().unwrap().remove("id");
    let mut bytes = Vec::new();
    encode(&content, &mut bytes);
    let hash: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    hash[..16].to_string()
}

fn example() -> Value {
    serde_yaml::from_str(&std::fs::read_to_string(EXAMPLE).unwrap()).unwrap()
}

/// The value at a path like `bands.0.tumble.x.params.1`.
fn at<'a>(tree: &'a mut Value, path: &str) -> &'a mut Value {
    path.split('.').fold(tree, |v, k| match k.parse::<usize>() {
        Ok(i) => &mut v[i],
        Err(_) => &mut v[k],
    })
}

/// Applies `edit`, recomputes the id, and loads the text.
fn load_edited(edit: impl FnOnce(&mut Value)) -> Result<(), String> {
    let mut tree = example();
    edit(&mut tree);
    let id = id_of(&tree);
    tree["id"] = Value::String(id);
    let text = serde_yaml::to_string(&tree).unwrap();
    calfile::from_yaml("edited.yaml", &text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[test]
fn the_documented_encoding_gives_the_files_own_id() {
    let tree = example();
    assert_eq!(id_of(&tree), tree["id"].as_str().unwrap());
    assert_eq!(load_edited(|_| {}), Ok(()));
}

#[test]
fn absurd_numbers_are_refused_by_key_even_with_a_matching_id() {
    let number = |path: &'static str, value: f64| {
        move |t: &mut Value| *at(t, path) = Value::Number(value.into())
    };
    type Edit = Box<dyn FnOnce(&mut Value)>;
    let cases: Vec<(Edit, &[&str])> = vec![
        (
            Box::new(number("tumble.coefficients.0.0", 1e300)),
            &["tumble.coefficients[0]", "beyond the plausible"],
        ),
        (
            Box::new(number("global.offset_g.0", 1e300)),
            &["global.offset_g", "beyond the plausible"],
        ),
        (
            Box::new(number("bands.0.tumble.x.params.1", f64::NAN)),
            &["bands[0].tumble.x.params[1]", "not a finite number"],
        ),
        (
            Box::new(number("bands.0.stage_rms.efpf_g", f64::NAN)),
            &["bands[0].stage_rms.efpf_g", "not a finite number"],
        ),
        (
            Box::new(|t: &mut Value| {
                let rows = [[1000.0, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 1.0]];
                t["global"]["matrix"] = serde_yaml::to_value(rows).unwrap();
            }),
            &["global.matrix", "singular values"],
        ),
        (
            Box::new(number("noise_sigma_g", 5.0)),
            &["noise_sigma_g", "above the plausible"],
        ),
        (
            // Within every per-number bound, but 40 mg of correction: the
            // self-check of the whole calibration refuses it.
            Box::new(number("tumble.band_residuals.0.6", 0.04)),
            &["calibration", "self-check failed"],
        ),
    ];
    for (edit, needles) in cases {
        let e = load_edited(edit).expect_err("refused");
        assert!(
            !e.contains("key `id`"),
            "the id check answered, not plausibility: {e}"
        );
        for n in needles {
            assert!(e.contains(n), "`{n}` not in: {e}");
        }
    }
}

/// A `tumble.periodic` record as the fit writes one: 2T constant in I,
/// no 3T.
fn harmonics() -> Value {
    serde_yaml::from_str(
        "harmonics_2t: 0
harmonics_3t: null
coefficients: [[1.0e-6], [-2.0e-6], [], [], [0.0], [3.0e-6], [], [], [1.0e-6], [0.0], [], []]
held_out_without: 1.4
cross_validation: [[0, null, 1.1], [1, null, 1.2]]",
    )
    .unwrap()
}

#[test]
fn tool_face_harmonics_are_checked_by_key() {
    let with = |edit: fn(&mut Value)| {
        move |t: &mut Value| {
            let mut p = harmonics();
            edit(&mut p);
            t["tumble"]["periodic"] = p;
        }
    };
    assert_eq!(load_edited(with(|_| {})), Ok(()), "a good record loads");
    assert_eq!(
        load_edited(with(|p| {
            p["envelope"] = Value::String("vanishing".into());
            p["cross_validation_vanishing"] = serde_yaml::from_str("[[0, null, 1.0]]").unwrap();
        })),
        Ok(()),
        "and one of the vanishing envelope"
    );
    type Case = (fn(&mut Value), &'static [&'static str]);
    let cases: Vec<Case> = vec![
        (
            |p| p["held_out_without"] = Value::Number((-5.0).into()),
            &["tumble.periodic.held_out_without", "not a held-out score"],
        ),
        (
            |p| p["coefficients"][0][0] = Value::Number(f64::NAN.into()),
            &["tumble.periodic.coefficients[0]"],
        ),
        (
            |p| p["coefficients"][1][0] = Value::Number(0.5.into()),
            &["tumble.periodic.coefficients[1]", "beyond the plausible"],
        ),
        (
            |p| p["harmonics_2t"] = Value::Number(9.into()),
            &["tumble.periodic.harmonics_2t", "exceeds"],
        ),
        (
            // The 2T count's key missing: refused by name.
            |p| {
                p.as_mapping_mut().unwrap().remove("harmonics_2t");
            },
            &["harmonics_2t"],
        ),
        (
            // Null while its series hold numbers.
            |p| p["harmonics_2t"] = Value::Null,
            &["tumble.periodic.harmonics_2t", "null or missing"],
        ),
        (
            |p| {
                p["harmonics_2t"] = Value::Null;
                for q in 0..12 {
                    p["coefficients"][q] = Value::Sequence(vec![]);
                }
            },
            &["tumble.periodic", "neither 2T nor 3T"],
        ),
        (
            |p| p["cross_validation"][0][0] = Value::Number(99.into()),
            &["tumble.periodic.cross_validation[0]"],
        ),
        (
            |p| p["coefficients"][0] = serde_yaml::from_str("[1.0e-6, 0.0, 0.0]").unwrap(),
            &["tumble.periodic.coefficients[0]", "has 3 terms, needs 1"],
        ),
        (
            |p| p["envelope"] = Value::String("sideways".into()),
            &["envelope", "sideways"],
        ),
        (
            |p| {
                p["cross_validation_vanishing"] =
                    serde_yaml::from_str("[[0, null, 1.0], [null, 1, -3.0]]").unwrap()
            },
            &["tumble.periodic.cross_validation_vanishing[1]"],
        ),
        (
            // Counts kept that the list of their envelope never tried.
            |p| p["cross_validation"] = serde_yaml::from_str("[[1, null, 1.2]]").unwrap(),
            &["tumble.periodic.harmonics_2t", "not among the pairs tried"],
        ),
        (
            // One pair with two scores.
            |p| {
                p["cross_validation"] =
                    serde_yaml::from_str("[[0, null, 1.1], [1, null, 1.2], [0, null, 0.9]]")
                        .unwrap()
            },
            &[
                "tumble.periodic.cross_validation[2]",
                "repeats the pair",
                "[0]",
            ],
        ),
        (
            // The choice of axes in a format 4 file.
            |p| p["tool_axis"] = Value::Bool(false),
            &["tumble.periodic", "format_version 6"],
        ),
        (
            |p| p["cross_validation_off_axis"] = serde_yaml::from_str("[[0, null, 1.0]]").unwrap(),
            &["tumble.periodic", "format_version 6"],
        ),
    ];
    for (edit, needles) in cases {
        let e = load_edited(with(edit)).expect_err("refused");
        for n in needles {
            assert!(e.contains(n), "`{n}` not in: {e}");
        }
    }
}
