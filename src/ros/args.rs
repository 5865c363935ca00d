//! The ROS 2 command line and environment, which ros2-client does not parse:
//! `--ros-args` with `-p`, `--params-file`, `-r` (including `__ns` and
//! `__node`), `--log-level`; `ROS_DOMAIN_ID`, `ROS_LOCALHOST_ONLY`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE`, `RMW_IMPLEMENTATION`. Pure: the caller
//! hands in the arguments, the environment and a file reader.

use std::collections::BTreeMap;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum ArgsError {
    #[error("unknown argument `{0}` (node options go after --ros-args; see --help)")]
    Unknown(String),
    #[error("`{flag}` needs a value")]
    MissingValue { flag: String },
    #[error("`{flag} {value}`: {reason}")]
    Malformed {
        flag: String,
        value: String,
        reason: String,
    },
    #[error("{path}: {reason}")]
    ParamsFile { path: String, reason: String },
    #[error("environment variable {name}={value}: {reason}")]
    Environment {
        name: String,
        value: String,
        reason: String,
    },
}

/// Why a YAML value is not a parameter value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ValueError {
    #[error("number out of range")]
    OutOfRange,
    #[error("mixed array")]
    Mixed,
    #[error("nested arrays are not parameters")]
    Nested,
    #[error("empty value")]
    Empty,
    #[error("not a parameter value")]
    NotAValue,
    #[error("{0}")]
    Yaml(String),
    #[error("parameter names must be strings")]
    Name,
    #[error("parameter `{name}`: {source}")]
    Param {
        name: String,
        source: Box<ValueError>,
    },
}

/// A parameter value as ROS 2 types them.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
    BoolArray(Vec<bool>),
    IntegerArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

impl ParamValue {
    /// Types a YAML value as rcl does (`1` integer, `1.0` double, ...).
    pub fn from_yaml(v: &serde_yaml::Value) -> Result<Self, ValueError> {
        use serde_yaml::Value as Y;
        Ok(match v {
            Y::Bool(b) => ParamValue::Bool(*b),
            Y::Number(n) if n.is_i64() => ParamValue::Integer(n.as_i64().unwrap()),
            Y::Number(n) => ParamValue::Double(n.as_f64().ok_or(ValueError::OutOfRange)?),
            Y::String(s) => ParamValue::String(s.clone()),
            Y::Sequence(items) => {
                let typed: Result<Vec<ParamValue>, ValueError> =
                    items.iter().map(ParamValue::from_yaml).collect();
                let typed = typed?;
                match typed.first() {
                    None => ParamValue::StringArray(vec![]),
                    Some(ParamValue::Bool(_)) => ParamValue::BoolArray(
                        typed
                            .iter()
                            .map(|t| match t {
                                ParamValue::Bool(b) => Ok(*b),
                                _ => Err(ValueError::Mixed),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Some(ParamValue::Integer(_)) => ParamValue::IntegerArray(
                        typed
                            .iter()
                            .map(|t| match t {
                                ParamValue::Integer(i) => Ok(*i),
                                _ => Err(ValueError::Mixed),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Some(ParamValue::Double(_)) => ParamValue::DoubleArray(
                        typed
                            .iter()
                            .map(|t| match t {
                                ParamValue::Double(d) => Ok(*d),
                                ParamValue::Integer(i) => Ok(*i as f64),
                                _ => Err(ValueError::Mixed),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Some(ParamValue::String(_)) => ParamValue::StringArray(
                        typed
                            .iter()
                            .map(|t| match t {
                                ParamValue::String(s) => Ok(s.clone()),
                                _ => Err(ValueError::Mixed),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Some(_) => return Err(ValueError::Nested),
                }
            }
            Y::Null => return Err(ValueError::Empty),
            _ => return Err(ValueError::NotAValue),
        })
    }

    pub fn parse(text: &str) -> Result<Self, ValueError> {
        let v: serde_yaml::Value =
            serde_yaml::from_str(text).map_err(|e| ValueError::Yaml(e.to_string()))?;
        Self::from_yaml(&v)
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::Bool(_) => "bool",
            ParamValue::Integer(_) => "integer",
            ParamValue::Double(_) => "double",
            ParamValue::String(_) => "string",
            ParamValue::BoolArray(_) => "bool array",
            ParamValue::IntegerArray(_) => "integer array",
            ParamValue::DoubleArray(_) => "double array",
            ParamValue::StringArray(_) => "string array",
        }
    }
}

/// Log severity of `--log-level`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    Debug,
    Info,
    Warn,
    Error,
    Fatal,
}

impl LogLevel {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "debug" => LogLevel::Debug,
            "info" => LogLevel::Info,
            "warn" | "warning" => LogLevel::Warn,
            "error" => LogLevel::Error,
            "fatal" => LogLevel::Fatal,
            _ => return None,
        })
    }
}

/// Which rmw's service wire format to serve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rmw {
    /// rmw_fastrtps_cpp, ROS 2's default: ros2-client's `Enhanced` mapping.
    FastRtps,
    /// rmw_cyclonedds_cpp: ros2-client's `Cyclone` mapping.
    CycloneDds,
}

/// What the environment says about DDS.
#[derive(Debug, Clone, PartialEq)]
pub struct RosEnv {
    pub domain_id: u16,
    /// Restrict DDS to 127.0.0.1.
    pub localhost_only: bool,
    pub rmw: Rmw,
}

impl RosEnv {
    /// `get` returns a variable's value. tiltcal's nodes stay on localhost
    /// unless told otherwise: `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` or
    /// `SYSTEM_DEFAULT` (or `ROS_LOCALHOST_ONLY=0`) opens the other interfaces.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Self, ArgsError> {
        let bad = |name: &str, value: &str, reason: &str| ArgsError::Environment {
            name: name.into(),
            value: value.into(),
            reason: reason.into(),
        };
        let domain_id = match get("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty()) {
            None => 0,
            Some(v) => match v.trim().parse::<u16>() {
                Ok(d) if d <= 232 => d,
                _ => return Err(bad("ROS_DOMAIN_ID", &v, "must be an integer in 0..=232")),
            },
        };
        let range = get("ROS_AUTOMATIC_DISCOVERY_RANGE").filter(|v| !v.is_empty());
        let localhost_only = match (range.as_deref(), get("ROS_LOCALHOST_ONLY").as_deref()) {
            (Some("LOCALHOST"), _) => true,
            (Some("SUBNET" | "SYSTEM_DEFAULT"), _) => false,
            (Some("OFF"), _) => true,
            (Some(other), _) => {
                return Err(bad(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE",
                    other,
                    "expected LOCALHOST, SUBNET, SYSTEM_DEFAULT or OFF",
                ));
            }
            (None, Some("0")) => false,
            (None, _) => true,
        };
        let rmw = match get("RMW_IMPLEMENTATION")
            .filter(|v| !v.is_empty())
            .as_deref()
        {
            None | Some("rmw_fastrtps_cpp") | Some("rmw_fastrtps_dynamic_cpp") => Rmw::FastRtps,
            Some("rmw_cyclonedds_cpp") => Rmw::CycloneDds,
            Some(other) => {
                return Err(bad(
                    "RMW_IMPLEMENTATION",
                    other,
                    "tiltcal serves rmw_fastrtps_cpp or rmw_cyclonedds_cpp",
                ));
            }
        };
        Ok(Self {
            domain_id,
            localhost_only,
            rmw,
        })
    }
}

/// The parsed command line of a node.
#[derive(Debug, Clone, PartialEq)]
pub struct RosArgs {
    pub node_name: String,
    /// Absolute, no trailing slash ("" for the root namespace).
    pub namespace: String,
    /// Parameters, params files first (in order), then `-p` (in order).
    pub params: BTreeMap<String, ParamValue>,
    /// `from:=to`, both fully qualified.
    pub remaps: Vec<(String, String)>,
    pub log_level: LogLevel,
}

fn split_assign<'a>(flag: &str, value: &'a str) -> Result<(&'a str, &'a str), ArgsError> {
    value.split_once(":=").ok_or_else(|| ArgsError::Malformed {
        flag: flag.into(),
        value: value.into(),
        reason: "expected name:=value".into(),
    })
}

fn valid_token(s: &str) -> bool {
    !s.is_empty()
        && !s.starts_with(|c: char| c.is_ascii_digit())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// A topic or service name as ROS 2 allows it: tokens of letters, digits
/// and `_` (not starting with a digit) joined by single `/`, optionally
/// absolute or private (`~/`).
fn valid_name(s: &str) -> bool {
    let body = s
        .strip_prefix("~/")
        .or_else(|| s.strip_prefix('/'))
        .unwrap_or(s);
    s != "~" && !body.is_empty() && body.split('/').all(valid_token)
}

/// What the command line holds, before names are resolved.
struct Scanned {
    files: Vec<String>,
    overrides: Vec<(String, ParamValue)>,
    /// (only for this node, from, to).
    raw_remaps: Vec<(Option<String>, String, String)>,
    log_level: LogLevel,
}

/// Reads the `--ros-args` sections; anything outside them is an error.
fn scan(args: &[String]) -> Result<Scanned, ArgsError> {
    let mut files = Vec::new();
    let mut overrides: Vec<(String, ParamValue)> = Vec::new();
    let mut raw_remaps: Vec<(Option<String>, String, String)> = Vec::new();
    let mut log_level = LogLevel::Info;
    let mut in_ros = false;
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        if arg == "--ros-args" {
            in_ros = true;
            continue;
        }
        if arg == "--" {
            in_ros = false;
            continue;
        }
        if !in_ros {
            return Err(ArgsError::Unknown(arg.clone()));
        }
        let mut value = |flag: &str| {
            it.next()
                .cloned()
                .ok_or(ArgsError::MissingValue { flag: flag.into() })
        };
        match arg.as_str() {
            "-p" | "--param" => {
                let v = value(arg)?;
                let (name, text) = split_assign(arg, &v)?;
                let parsed = ParamValue::parse(text).map_err(|reason| ArgsError::Malformed {
                    flag: arg.clone(),
                    value: v.clone(),
                    reason: reason.to_string(),
                })?;
                overrides.push((name.to_string(), parsed));
            }
            "--params-file" => files.push(value(arg)?),
            "-r" | "--remap" => {
                let v = value(arg)?;
                let (from, to) = split_assign(arg, &v)?;
                // `node:from:=to` applies to that node only.
                let (only, from) = match from.split_once(':') {
                    Some((n, f)) if !f.is_empty() => (Some(n.to_string()), f),
                    _ => (None, from),
                };
                if to.is_empty() || from.is_empty() {
                    return Err(ArgsError::Malformed {
                        flag: arg.clone(),
                        value: v.clone(),
                        reason: "empty name".into(),
                    });
                }
                let names_ok = valid_name(from) && valid_name(to);
                if !from.starts_with("__") && !names_ok {
                    return Err(ArgsError::Malformed {
                        flag: arg.clone(),
                        value: v.clone(),
                        reason: "a name is tokens of letters, digits and _ joined by single /"
                            .into(),
                    });
                }
                raw_remaps.push((only, from.to_string(), to.to_string()));
            }
            "--log-level" => {
                let v = value(arg)?;
                let level = v.rsplit(":=").next().unwrap_or(&v);
                log_level = LogLevel::parse(level).ok_or_else(|| ArgsError::Malformed {
                    flag: arg.clone(),
                    value: v.clone(),
                    reason: "expected debug, info, warn, error or fatal".into(),
                })?;
            }
            other => return Err(ArgsError::Unknown(other.to_string())),
        }
    }
    Ok(Scanned {
        files,
        overrides,
        raw_remaps,
        log_level,
    })
}

/// `__node` and `__ns` first: they decide which remaps and file sections apply.
fn names(
    raw_remaps: &[(Option<String>, String, String)],
    default_node_name: &str,
) -> Result<(String, String), ArgsError> {
    let mut node_name = default_node_name.to_string();
    let mut namespace = String::new();
    for (only, from, to) in raw_remaps {
        if only.as_ref().is_some_and(|n| n != default_node_name) {
            continue;
        }
        match from.as_str() {
            "__node" | "__name" => {
                if !valid_token(to) {
                    return Err(ArgsError::Malformed {
                        flag: "-r".into(),
                        value: format!("{from}:={to}"),
                        reason:
                            "a node name is letters, digits and _ and does not start with a digit"
                                .into(),
                    });
                }
                node_name = to.clone();
            }
            "__ns" => {
                let ns = to.trim_end_matches('/');
                if !to.starts_with('/') || ns.split('/').skip(1).any(|t| !valid_token(t)) {
                    return Err(ArgsError::Malformed {
                        flag: "-r".into(),
                        value: format!("{from}:={to}"),
                        reason: "a namespace is absolute, like /rig1".into(),
                    });
                }
                namespace = ns.to_string();
            }
            _ => {}
        }
    }
    Ok((node_name, namespace))
}

impl RosArgs {
    /// Parses `args` (without the program name). Only `--ros-args` sections
    /// are accepted; anything outside them is an error. `read` returns a
    /// params file's text.
    pub fn parse(
        args: &[String],
        default_node_name: &str,
        read: impl Fn(&str) -> std::io::Result<String>,
    ) -> Result<Self, ArgsError> {
        let Scanned {
            files,
            overrides,
            raw_remaps,
            log_level,
        } = scan(args)?;
        let (node_name, namespace) = names(&raw_remaps, default_node_name)?;
        let mut out = RosArgs {
            node_name,
            namespace,
            params: BTreeMap::new(),
            remaps: Vec::new(),
            log_level,
        };
        for (only, from, to) in raw_remaps {
            if only
                .as_ref()
                .is_some_and(|n| *n != out.node_name && n != default_node_name)
                || from.starts_with("__")
            {
                continue;
            }
            let (f, t) = (out.qualify(&from), out.qualify(&to));
            out.remaps.push((f, t));
        }
        for path in files {
            let text = read(&path).map_err(|e| ArgsError::ParamsFile {
                path: path.clone(),
                reason: e.to_string(),
            })?;
            out.load_params_file(&path, &text)?;
        }
        for (name, value) in overrides {
            out.params.insert(name, value);
        }
        Ok(out)
    }

    fn load_params_file(&mut self, path: &str, text: &str) -> Result<(), ArgsError> {
        let err = |reason: String| ArgsError::ParamsFile {
            path: path.into(),
            reason,
        };
        let doc: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| err(e.to_string()))?;
        let Some(top) = doc.as_mapping() else {
            return Err(err(
                "expected `node_name: ros__parameters: ...` sections".into()
            ));
        };
        let fq = self.fully_qualified_node_name();
        for (key, section) in top {
            let key = key
                .as_str()
                .ok_or_else(|| err("section names must be strings".into()))?;
            let matches = key == "/**"
                || key == self.node_name
                || key == fq
                || key.trim_start_matches('/') == fq.trim_start_matches('/')
                || key == format!("/**/{}", self.node_name);
            if !matches {
                continue;
            }
            let params = section
                .get("ros__parameters")
                .ok_or_else(|| err(format!("section `{key}` has no `ros__parameters`")))?;
            let mut flat = Vec::new();
            flatten("", params, &mut flat).map_err(|e| err(format!("section `{key}`: {e}")))?;
            for (name, value) in flat {
                self.params.insert(name, value);
            }
        }
        Ok(())
    }

    pub fn fully_qualified_node_name(&self) -> String {
        format!("{}/{}", self.namespace, self.node_name)
    }

    /// A name made absolute: `~/x` is private to the node, `x` is relative
    /// to the namespace.
    pub fn qualify(&self, name: &str) -> String {
        if let Some(rest) = name.strip_prefix("~/") {
            format!("{}/{rest}", self.fully_qualified_node_name())
        } else if name.starts_with('/') {
            name.to_string()
        } else {
            format!("{}/{name}", self.namespace)
        }
    }

    /// The final absolute name of a topic or service after remapping.
    pub fn resolve(&self, name: &str) -> String {
        let q = self.qualify(name);
        self.remaps
            .iter()
            .find(|(from, _)| *from == q)
            .map(|(_, to)| to.clone())
            .unwrap_or(q)
    }
}

fn flatten(
    prefix: &str,
    v: &serde_yaml::Value,
    out: &mut Vec<(String, ParamValue)>,
) -> Result<(), ValueError> {
    match v.as_mapping() {
        Some(map) => {
            for (k, v) in map {
                let k = k.as_str().ok_or(ValueError::Name)?;
                let name = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, v, out)?;
            }
            Ok(())
        }
        None => {
            let value = ParamValue::from_yaml(v).map_err(|e| ValueError::Param {
                name: prefix.to_string(),
                source: Box::new(e),
            })?;
            out.push((prefix.to_string(), value));
            Ok(())
        }
    }
}

/// Splits an absolute name into (namespace, base) for ros2-client's `Name`.
pub fn split_name(absolute: &str) -> (String, String) {
    match absolute.rsplit_once('/') {
        Some(("", base)) => ("/".to_string(), base.to_string()),
        Some((ns, base)) => (ns.to_string(), base.to_string()),
        None => ("/".to_string(), absolute.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    fn no_files(_: &str) -> std::io::Result<String> {
        Err(std::io::Error::other("no such file"))
    }

    #[test]
    fn parameters_remaps_namespace_and_node_name() {
        let a = RosArgs::parse(
            &args("--ros-args -p gravity_tolerance:=0.02 -p frame_id:=imu_link -p near:=1 -r __ns:=/rig1 -r __node:=corr -r imu/data_raw:=/stand/imu --log-level warn"),
            "tiltcal_correct",
            no_files,
        )
        .unwrap();
        assert_eq!(a.params["gravity_tolerance"], ParamValue::Double(0.02));
        assert_eq!(a.params["frame_id"], ParamValue::String("imu_link".into()));
        assert_eq!(a.params["near"], ParamValue::Integer(1));
        assert_eq!(a.fully_qualified_node_name(), "/rig1/corr");
        assert_eq!(a.resolve("imu/data_raw"), "/stand/imu");
        assert_eq!(a.resolve("attitude"), "/rig1/attitude");
        assert_eq!(a.resolve("~/reload"), "/rig1/corr/reload");
        assert_eq!(a.resolve("/diagnostics"), "/diagnostics");
        assert_eq!(a.log_level, LogLevel::Warn);
        assert_eq!(
            split_name("/rig1/corr/reload"),
            ("/rig1/corr".into(), "reload".into())
        );
        assert_eq!(split_name("/attitude"), ("/".into(), "attitude".into()));
    }

    #[test]
    fn params_files_match_the_node_and_the_wildcard() {
        let file = "/**:\n  ros__parameters:\n    a: 1\n    nested:\n      b: [1.0, 2.5]\ncorr:\n  ros__parameters:\n    a: 2\nother:\n  ros__parameters:\n    a: 3\n";
        let read = |_: &str| Ok(file.to_string());
        let a = RosArgs::parse(
            &args("--ros-args --params-file p.yaml -r __node:=corr"),
            "x",
            read,
        )
        .unwrap();
        assert_eq!(a.params["a"], ParamValue::Integer(2));
        assert_eq!(
            a.params["nested.b"],
            ParamValue::DoubleArray(vec![1.0, 2.5])
        );
        let b =
            RosArgs::parse(&args("--ros-args --params-file p.yaml -p a:=9"), "x", read).unwrap();
        assert_eq!(b.params["a"], ParamValue::Integer(9));
    }

    #[test]
    fn bad_arguments_are_named() {
        let e = RosArgs::parse(&args("--frobnicate"), "x", no_files).unwrap_err();
        assert!(e.to_string().contains("--frobnicate"));
        let e = RosArgs::parse(&args("--ros-args -p novalue"), "x", no_files).unwrap_err();
        assert!(e.to_string().contains("name:=value"), "{e}");
        let e = RosArgs::parse(&args("--ros-args -p"), "x", no_files).unwrap_err();
        assert_eq!(e, ArgsError::MissingValue { flag: "-p".into() });
        let e = RosArgs::parse(
            &args("--ros-args --params-file missing.yaml"),
            "x",
            no_files,
        )
        .unwrap_err();
        assert!(
            e.to_string().starts_with("missing.yaml: no such file"),
            "{e}"
        );
        let e = RosArgs::parse(&args("--ros-args -r __ns:=relative"), "x", no_files).unwrap_err();
        assert!(e.to_string().contains("absolute"), "{e}");
        let e = RosArgs::parse(&args("--ros-args --log-level loud"), "x", no_files).unwrap_err();
        assert!(e.to_string().contains("loud"), "{e}");
        // A remap to a name DDS cannot take is a bad command line, not a start-up error.
        for bad in [
            "imu/data_raw:=/bad//x",
            "imu/data_raw:=/2d",
            "imu:=/a/",
            "a b:=c",
        ] {
            let a = vec!["--ros-args".to_string(), "-r".into(), bad.into()];
            let e = RosArgs::parse(&a, "x", no_files).unwrap_err();
            assert!(matches!(e, ArgsError::Malformed { .. }), "{bad}: {e}");
        }
        let fine = vec![
            "--ros-args".to_string(),
            "-r".into(),
            "~/reload:=/stand/reload".into(),
        ];
        assert!(RosArgs::parse(&fine, "x", no_files).is_ok());
    }

    #[test]
    fn environment() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|p| p.0 == k).map(|p| p.1.to_string())
        };
        let e = RosEnv::from_env(env(&[])).unwrap();
        assert_eq!(
            (e.domain_id, e.localhost_only, e.rmw),
            (0, true, Rmw::FastRtps)
        );
        let e = RosEnv::from_env(env(&[
            ("ROS_DOMAIN_ID", "42"),
            ("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp"),
        ]))
        .unwrap();
        assert_eq!((e.domain_id, e.rmw), (42, Rmw::CycloneDds));
        assert!(
            !RosEnv::from_env(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")]))
                .unwrap()
                .localhost_only
        );
        assert!(
            RosEnv::from_env(env(&[("ROS_LOCALHOST_ONLY", "1")]))
                .unwrap()
                .localhost_only
        );
        assert!(RosEnv::from_env(env(&[("ROS_DOMAIN_ID", "300")])).is_err());
        assert!(RosEnv::from_env(env(&[("RMW_IMPLEMENTATION", "rmw_zenoh_cpp")])).is_err());
    }
}
