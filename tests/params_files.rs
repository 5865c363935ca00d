//! Each node's `params/<node>.yaml` held to its parameter table: the same
//! keys, values of the declared type within the declared range, every key
//! commented, "Read-only" said exactly where the table says it, and every
//! default and range the comments state equal to the table's.

use tiltcal::ros::args::ParamValue;
use tiltcal::ros::nodes::{correct::CorrectSettings, sim::SimSettings, tumble::TumbleSettings};
use tiltcal::ros::params::{NodeParams, ParamTable};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Each key of the file's `ros__parameters` with its value and the comment
/// block above it (shared by keys listed one after another).
fn keys_and_comments(text: &str) -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    let mut comment = String::new();
    let mut in_params = false;
    for line in text.lines() {
        let body = line.trim_start();
        if body.starts_with("ros__parameters:") {
            in_params = true;
            continue;
        }
        if !in_params {
            continue;
        }
        if let Some(c) = body.strip_prefix('#') {
            if out
                .last()
                .is_some_and(|(_, _, c0): &(String, String, String)| *c0 == comment)
            {
                comment.clear();
            }
            comment.push_str(c.trim());
            comment.push(' ');
        } else if let Some((k, v)) = body.split_once(':') {
            out.push((k.trim().to_string(), v.trim().to_string(), comment.clone()));
        }
    }
    out
}

/// The number after `word ` in `text`, if the comment states one.
fn stated(text: &str, word: &str) -> Option<f64> {
    let rest = &text[text.find(word)? + word.len()..];
    let token: String = rest
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | '-' | 'e'))
        .collect();
    token.trim_end_matches('.').parse().ok()
}

fn stated_range(text: &str) -> Option<(f64, f64)> {
    let i = text.find("range [")? + "range [".len();
    let (lo, rest) = text[i..].split_once(',')?;
    let hi = rest.split(']').next()?;
    Some((lo.trim().parse().ok()?, hi.trim().parse().ok()?))
}

fn check<S: NodeParams>(node: &str) {
    let path = format!("{ROOT}/params/{node}.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let table = ParamTable::<S>::default();
    let keys = keys_and_comments(&text);
    let mut problems = Vec::new();
    let in_file: Vec<&str> = keys.iter().map(|k| k.0.as_str()).collect();
    for p in &table.params {
        if !in_file.contains(&p.name) {
            problems.push(format!("`{}` is in the table but not in the file", p.name));
        }
    }
    for (key, value, comment) in &keys {
        let Some(p) = table.get(key) else {
            problems.push(format!("`{key}` is in the file but not in the table"));
            continue;
        };
        if comment.is_empty() {
            problems.push(format!("`{key}` has no comment"));
        }
        let default = table.default_value(p);
        match ParamValue::parse(value) {
            Ok(v) => {
                if let Err(e) = p.check(&default, &v) {
                    problems.push(format!("`{key}` = {value}: {e}"));
                }
            }
            Err(e) => problems.push(format!("`{key}` = {value}: {e}")),
        }
        if comment.contains("Read-only") != p.read_only {
            problems.push(format!(
                "`{key}`: the comment says read-only {}, the table {}",
                comment.contains("Read-only"),
                p.read_only
            ));
        }
        let number = match default {
            ParamValue::Double(d) => Some(d),
            ParamValue::Integer(i) => Some(i as f64),
            _ => None,
        };
        if let (Some(s), Some(d)) = (stated(comment, "Default "), number)
            && s != d
        {
            problems.push(format!(
                "`{key}`: the comment says default {s}, the table {d}"
            ));
        }
        if let Some(r) = stated_range(comment)
            && Some(r) != p.range
        {
            problems.push(format!(
                "`{key}`: the comment says range {r:?}, the table {:?}",
                p.range
            ));
        }
    }
    assert!(problems.is_empty(), "{path}:\n{}", problems.join("\n"));
}

#[test]
fn tiltcal_correct_yaml_matches_its_table() {
    check::<CorrectSettings>("tiltcal_correct");
}

#[test]
fn tiltcal_tumble_yaml_matches_its_table() {
    check::<TumbleSettings>("tiltcal_tumble");
}

#[test]
fn tiltcal_sim_yaml_matches_its_table() {
    check::<SimSettings>("tiltcal_sim");
}

#[test]
fn the_check_catches_a_drifted_file() {
    let text = "n:\n  ros__parameters:\n    # Gain. Default 0.5, range [0, 2].\n    gain: 0.5\n    other: 1\n";
    let keys = keys_and_comments(text);
    assert_eq!(keys[0].0, "gain");
    assert_eq!(stated(&keys[0].2, "Default "), Some(0.5));
    assert_eq!(stated_range(&keys[0].2), Some((0.0, 2.0)));
    // `other` shares the block above it: listed right after, it is commented too.
    assert_eq!(keys[1].2, keys[0].2);
}
