//! Typed node parameters from one table per node.
//!
//! A node's settings are a plain struct; its table names each field once,
//! with its description, range and whether it is read-only. From the table
//! come the start-up settings (`-p` and params files checked, low level: type
//! and range; then the node's own cross-checks, high level), the answers of
//! the six parameter services, and the parameter part of `--help`. Pure: no
//! DDS, so the services' logic is tested without a participant.

use super::args::ParamValue;
use ros2_client::ParameterValue;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::*;
use std::collections::BTreeMap;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    #[error("unknown parameter `{0}`")]
    Unknown(String),
    /// What the parameter services answer for a name the node does not have.
    #[error("no parameter `{0}`")]
    NoSuch(String),
    /// A value refused with a message that says it all (it names the
    /// parameter or the file itself).
    #[error("{0}")]
    Invalid(String),
    #[error("`{name}` is a {expected}, not a {got}")]
    WrongType {
        name: String,
        expected: &'static str,
        got: &'static str,
    },
    #[error("`{name}` = {value} is outside [{lo}, {hi}]")]
    OutOfRange {
        name: String,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("`{0}` is read-only (set it at start with -p)")]
    ReadOnly(String),
    #[error("`{0}`: no value given")]
    NoValue(String),
    /// The value is well typed but the node refuses it.
    #[error("`{name}`: {reason}")]
    Refused { name: String, reason: String },
}

impl ParamError {
    pub fn refused(name: &str, reason: impl std::fmt::Display) -> Self {
        ParamError::Refused {
            name: name.into(),
            reason: reason.to_string(),
        }
    }
}

/// Longest string parameter (a path's PATH_MAX).
pub const MAX_STRING_CHARS: usize = 4096;

/// A Rust type that a parameter can hold.
pub trait ParamType: Clone + 'static {
    fn to_value(&self) -> ParamValue;
    /// From a value already checked against the type of `to_value`.
    fn from_value(value: &ParamValue) -> Self;
}

impl ParamType for f64 {
    fn to_value(&self) -> ParamValue {
        ParamValue::Double(*self)
    }
    fn from_value(value: &ParamValue) -> Self {
        match value {
            ParamValue::Double(d) => *d,
            ParamValue::Integer(i) => *i as f64,
            _ => f64::NAN,
        }
    }
}

macro_rules! integer_param {
    ($($t:ty),*) => {$(
        impl ParamType for $t {
            fn to_value(&self) -> ParamValue {
                ParamValue::Integer(*self as i64)
            }
            fn from_value(value: &ParamValue) -> Self {
                match value {
                    ParamValue::Integer(i) => *i as $t,
                    _ => 0,
                }
            }
        }
    )*};
}
integer_param!(i64, u64, u32, usize);

impl ParamType for bool {
    fn to_value(&self) -> ParamValue {
        ParamValue::Bool(*self)
    }
    fn from_value(value: &ParamValue) -> Self {
        matches!(value, ParamValue::Bool(true))
    }
}

impl ParamType for Vec<String> {
    fn to_value(&self) -> ParamValue {
        ParamValue::StringArray(self.clone())
    }
    fn from_value(value: &ParamValue) -> Self {
        match value {
            ParamValue::StringArray(a) => a.clone(),
            _ => Vec::new(),
        }
    }
}

impl ParamType for Vec<f64> {
    fn to_value(&self) -> ParamValue {
        ParamValue::DoubleArray(self.clone())
    }
    fn from_value(value: &ParamValue) -> Self {
        match value {
            ParamValue::DoubleArray(a) => a.clone(),
            _ => Vec::new(),
        }
    }
}

impl ParamType for String {
    fn to_value(&self) -> ParamValue {
        ParamValue::String(self.clone())
    }
    fn from_value(value: &ParamValue) -> Self {
        match value {
            ParamValue::String(s) => s.clone(),
            _ => String::new(),
        }
    }
}

type Getter<S> = Box<dyn Fn(&S) -> ParamValue>;
type Setter<S> = Box<dyn Fn(&mut S, &ParamValue)>;

/// One parameter: a field of the settings `S`.
pub struct Param<S> {
    pub name: &'static str,
    pub description: &'static str,
    /// Fixed after start (QoS, for example).
    pub read_only: bool,
    /// Inclusive range for numbers.
    pub range: Option<(f64, f64)>,
    get: Getter<S>,
    set: Setter<S>,
}

impl<S: 'static> Param<S> {
    /// The parameter `name` is the field that `field` points at.
    pub fn new<T: ParamType>(
        name: &'static str,
        description: &'static str,
        field: fn(&mut S) -> &mut T,
    ) -> Self
    where
        S: Clone,
    {
        Self {
            name,
            description,
            read_only: false,
            range: None,
            get: Box::new(move |s: &S| field(&mut s.clone()).to_value()),
            set: Box::new(move |s: &mut S, v: &ParamValue| *field(s) = T::from_value(v)),
        }
    }

    pub fn range(mut self, lo: f64, hi: f64) -> Self {
        self.range = Some((lo, hi));
        self
    }

    pub fn read_only(mut self) -> Self {
        self.read_only = true;
        self
    }

    pub fn value(&self, settings: &S) -> ParamValue {
        (self.get)(settings)
    }

    /// Checks a value against type and range; integers are accepted for doubles.
    pub fn check(
        &self,
        default: &ParamValue,
        value: &ParamValue,
    ) -> Result<ParamValue, ParamError> {
        let value = match (default, value) {
            (ParamValue::Double(_), ParamValue::Integer(i)) => ParamValue::Double(*i as f64),
            // `[0, 0]` is a double array to a user, and `[]` any empty one.
            (ParamValue::DoubleArray(_), ParamValue::IntegerArray(a)) => {
                ParamValue::DoubleArray(a.iter().map(|&i| i as f64).collect())
            }
            (ParamValue::DoubleArray(_), ParamValue::StringArray(a)) if a.is_empty() => {
                ParamValue::DoubleArray(Vec::new())
            }
            (a, b) if std::mem::discriminant(a) == std::mem::discriminant(b) => b.clone(),
            (a, b) => {
                return Err(ParamError::WrongType {
                    name: self.name.into(),
                    expected: a.type_name(),
                    got: b.type_name(),
                });
            }
        };
        if let ParamValue::String(s) = &value
            && s.chars().count() > MAX_STRING_CHARS
        {
            return Err(ParamError::Invalid(format!(
                "`{}` is a string of {} characters, beyond the limit of {MAX_STRING_CHARS}",
                self.name,
                s.chars().count()
            )));
        }
        let number = match &value {
            ParamValue::Double(d) => Some(*d),
            ParamValue::Integer(i) => Some(*i as f64),
            _ => None,
        };
        if let (Some((lo, hi)), Some(x)) = (self.range, number)
            && !(lo..=hi).contains(&x)
        {
            return Err(ParamError::OutOfRange {
                name: self.name.into(),
                value: x,
                lo,
                hi,
            });
        }
        Ok(value)
    }
}

/// A node's parameters: its settings type and its table.
pub trait NodeParams: Clone + Default + 'static {
    /// The table, in the order `--help` and `list_parameters` show.
    fn table() -> Vec<Param<Self>>;

    /// Cross-checks that no single value can show (high level); the error
    /// names the parameter.
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// The input QoS pair of every node that subscribes: reliable or best
/// effort (the sensor-data profile), and the history depth. Fixed at start.
pub fn input_qos<S: Clone + 'static>(
    reliable: fn(&mut S) -> &mut bool,
    depth: fn(&mut S) -> &mut usize,
) -> [Param<S>; 2] {
    [
        Param::new(
            "input_reliable",
            "Reliable input QoS; false is best effort (sensor data).",
            reliable,
        )
        .read_only(),
        Param::new("input_depth", "Input history depth.", depth)
            .range(1.0, 100_000.0)
            .read_only(),
    ]
}

/// The table with the defaults it was built from.
pub struct ParamTable<S> {
    pub params: Vec<Param<S>>,
    defaults: S,
}

impl<S: NodeParams> Default for ParamTable<S> {
    fn default() -> Self {
        Self {
            params: S::table(),
            defaults: S::default(),
        }
    }
}

impl<S: NodeParams> ParamTable<S> {
    pub fn get(&self, name: &str) -> Option<&Param<S>> {
        self.params.iter().find(|p| p.name == name)
    }

    pub fn default_value(&self, param: &Param<S>) -> ParamValue {
        param.value(&self.defaults)
    }

    /// The settings at start: defaults, then the given values, each checked,
    /// then the node's cross-checks.
    pub fn settings(&self, given: &BTreeMap<String, ParamValue>) -> Result<S, ParamError> {
        let mut settings = self.defaults.clone();
        for (name, value) in given {
            let param = self
                .get(name)
                .ok_or_else(|| ParamError::Unknown(name.clone()))?;
            let value = param.check(&self.default_value(param), value)?;
            (param.set)(&mut settings, &value);
        }
        settings.validate()?;
        Ok(settings)
    }

    /// Every parameter and its value, for declaring them on the node.
    pub fn values(&self, settings: &S) -> Vec<(&'static str, ParamValue)> {
        self.params
            .iter()
            .map(|p| (p.name, p.value(settings)))
            .collect()
    }

    /// The parameter part of `--help`.
    pub fn help(&self) -> String {
        let mut out = String::from("Parameters (name, type, default, range):\n");
        for p in &self.params {
            let default = self.default_value(p);
            let shown = match &default {
                ParamValue::String(s) => format!("{s:?}"),
                ParamValue::Double(d) => format!("{d}"),
                ParamValue::Integer(i) => format!("{i}"),
                ParamValue::Bool(b) => format!("{b}"),
                other => format!("{other:?}"),
            };
            let range = p
                .range
                .map(|(lo, hi)| format!(", [{lo}, {hi}]"))
                .unwrap_or_default();
            let fixed = if p.read_only { ", read-only" } else { "" };
            out.push_str(&format!(
                "  {} ({}, {shown}{range}{fixed})\n      {}\n",
                p.name,
                default.type_name(),
                p.description
            ));
        }
        out
    }

    fn descriptor(&self, name: &str) -> raw::ParameterDescriptor {
        let mut d = raw::ParameterDescriptor {
            name: name.to_string(),
            r#type: 0,
            description: String::new(),
            additional_constraints: String::new(),
            read_only: false,
            dynamic_typing: false,
            floating_point_range: vec![],
            integer_range: vec![],
        };
        let Some(p) = self.get(name) else { return d };
        let default = self.default_value(p);
        d.r#type = raw::ParameterValue::from(to_ros(&default)).ptype;
        d.description = p.description.to_string();
        d.read_only = p.read_only;
        match (p.range, &default) {
            (Some((lo, hi)), ParamValue::Double(_)) => {
                d.floating_point_range = vec![raw::FloatingPointRange {
                    from_value: lo,
                    to_value: hi,
                    step: 0.0,
                }]
            }
            (Some((lo, hi)), ParamValue::Integer(_)) => {
                d.integer_range = vec![raw::IntegerRange {
                    from_value: lo as i64,
                    to_value: hi as i64,
                    step: 0,
                }]
            }
            _ => {}
        }
        d
    }

    /// One change checked and written into `settings` (not yet applied).
    fn stage(&self, settings: &mut S, p: &raw::Parameter) -> Result<(), ParamError> {
        let param = self
            .get(&p.name)
            .ok_or_else(|| ParamError::NoSuch(p.name.clone()))?;
        if param.read_only {
            return Err(ParamError::ReadOnly(p.name.clone()));
        }
        let value = from_ros(&ParameterValue::from(p.value.clone()))
            .ok_or_else(|| ParamError::NoValue(p.name.clone()))?;
        let value = param.check(&self.default_value(param), &value)?;
        (param.set)(settings, &value);
        Ok(())
    }
}

/// What owns the settings: it answers from them and applies changes.
pub trait Configurable {
    type Settings: NodeParams;
    fn table(&self) -> &ParamTable<Self::Settings>;
    fn settings(&self) -> &Self::Settings;
    /// Makes `proposed` take effect, all of it or none of it; `changed`
    /// names what differs. An error leaves everything as it was.
    fn apply(&mut self, changed: &[String], proposed: Self::Settings) -> Result<(), ParamError>;
}

/// A call to one of the six parameter services.
pub enum ParamCall {
    Get(GetParametersRequest),
    Set(SetParametersRequest),
    SetAtomically(SetParametersRequest),
    List(ListParametersRequest),
    Describe(DescribeParametersRequest),
    Types(GetParameterTypesRequest),
}

/// Its answer; `changed` lists what took effect, for the node's own store.
pub enum ParamAnswer {
    Get(GetParametersResponse),
    Set(SetParametersResponse),
    SetAtomically(SetParametersAtomicallyResponse),
    List(ListParametersResponse),
    Describe(DescribeParametersResponse),
    Types(GetParameterTypesResponse),
}

fn result(outcome: Result<(), ParamError>) -> raw::SetParametersResult {
    match outcome {
        Ok(()) => raw::SetParametersResult {
            successful: true,
            reason: String::new(),
        },
        Err(e) => raw::SetParametersResult {
            successful: false,
            reason: e.to_string(),
        },
    }
}

/// The settings that `params` would make, checked (type, range, read-only,
/// the node's cross-checks) but not applied, and the names they change.
pub fn propose<C: Configurable>(
    host: &C,
    params: &[raw::Parameter],
) -> Result<(Vec<String>, C::Settings), ParamError> {
    let mut proposed = host.settings().clone();
    for p in params {
        host.table().stage(&mut proposed, p)?;
    }
    proposed.validate()?;
    Ok((params.iter().map(|p| p.name.clone()).collect(), proposed))
}

/// Stages every change on a copy, validates it, and applies it at once.
fn set_all<C: Configurable>(host: &mut C, params: &[raw::Parameter]) -> Result<(), ParamError> {
    let (changed, proposed) = propose(host, params)?;
    host.apply(&changed, proposed)
}

/// Answers one call. `set` applies each parameter on its own (each may fail
/// alone); `set_atomically` applies all or none.
pub fn answer<C: Configurable>(host: &mut C, call: ParamCall) -> ParamAnswer {
    // ROS 2 declares `use_sim_time` on every node; ours run on the wall clock.
    let value = |host: &C, name: &str| match host.table().get(name) {
        Some(p) => to_ros(&p.value(host.settings())),
        None if name == "use_sim_time" => ParameterValue::Boolean(false),
        None => ParameterValue::NotSet,
    };
    match call {
        ParamCall::Get(r) => ParamAnswer::Get(GetParametersResponse {
            values: r.names.iter().map(|n| value(host, n).into()).collect(),
        }),
        ParamCall::Types(r) => ParamAnswer::Types(GetParameterTypesResponse {
            values: r
                .names
                .iter()
                .map(|n| raw::ParameterValue::from(value(host, n)).ptype)
                .collect(),
        }),
        ParamCall::List(_) => ParamAnswer::List(ListParametersResponse {
            result: ListParametersResult {
                names: host
                    .table()
                    .params
                    .iter()
                    .map(|p| p.name.to_string())
                    .collect(),
                prefixes: vec![],
            },
        }),
        ParamCall::Describe(r) => ParamAnswer::Describe(DescribeParametersResponse {
            values: r.names.iter().map(|n| host.table().descriptor(n)).collect(),
        }),
        ParamCall::Set(r) => ParamAnswer::Set(SetParametersResponse {
            results: r
                .parameter
                .iter()
                .map(|p| result(set_all(host, std::slice::from_ref(p))))
                .collect(),
        }),
        ParamCall::SetAtomically(r) => {
            ParamAnswer::SetAtomically(SetParametersAtomicallyResponse {
                result: result(set_all(host, &r.parameter)),
            })
        }
    }
}

pub fn to_ros(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Integer(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::BoolArray(a) => ParameterValue::BooleanArray(a.clone()),
        ParamValue::IntegerArray(a) => ParameterValue::IntegerArray(a.clone()),
        ParamValue::DoubleArray(a) => ParameterValue::DoubleArray(a.clone()),
        ParamValue::StringArray(a) => ParameterValue::StringArray(a.clone()),
    }
}

pub fn from_ros(v: &ParameterValue) -> Option<ParamValue> {
    Some(match v {
        ParameterValue::Boolean(b) => ParamValue::Bool(*b),
        ParameterValue::Integer(i) => ParamValue::Integer(*i),
        ParameterValue::Double(d) => ParamValue::Double(*d),
        ParameterValue::String(s) => ParamValue::String(s.clone()),
        ParameterValue::BooleanArray(a) => ParamValue::BoolArray(a.clone()),
        ParameterValue::IntegerArray(a) => ParamValue::IntegerArray(a.clone()),
        ParameterValue::DoubleArray(a) => ParamValue::DoubleArray(a.clone()),
        ParameterValue::StringArray(a) => ParamValue::StringArray(a.clone()),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Debug, PartialEq)]
    struct Demo {
        gain: f64,
        depth: usize,
        label: String,
        fixed: bool,
    }

    impl Default for Demo {
        fn default() -> Self {
            Self {
                gain: 0.5,
                depth: 5,
                label: "a".into(),
                fixed: false,
            }
        }
    }

    impl NodeParams for Demo {
        fn table() -> Vec<Param<Self>> {
            vec![
                Param::new("gain", "A gain.", |s: &mut Demo| &mut s.gain).range(0.0, 1.0),
                Param::new("depth", "A depth.", |s: &mut Demo| &mut s.depth).range(1.0, 10.0),
                Param::new("label", "A label.", |s: &mut Demo| &mut s.label),
                Param::new("fixed", "Fixed.", |s: &mut Demo| &mut s.fixed).read_only(),
            ]
        }
        fn validate(&self) -> Result<(), ParamError> {
            if self.label == "forbidden" && self.gain > 0.9 {
                return Err(ParamError::refused("label", "not with a gain above 0.9"));
            }
            Ok(())
        }
    }

    struct Host {
        table: ParamTable<Demo>,
        settings: Demo,
        applied: Vec<Vec<String>>,
    }

    impl Configurable for Host {
        type Settings = Demo;
        fn table(&self) -> &ParamTable<Demo> {
            &self.table
        }
        fn settings(&self) -> &Demo {
            &self.settings
        }
        fn apply(&mut self, changed: &[String], proposed: Demo) -> Result<(), ParamError> {
            if proposed.label == "unloadable" {
                return Err(ParamError::refused("label", "cannot load"));
            }
            self.applied.push(changed.to_vec());
            self.settings = proposed;
            Ok(())
        }
    }

    fn param(name: &str, value: ParameterValue) -> raw::Parameter {
        raw::Parameter {
            name: name.into(),
            value: value.into(),
        }
    }

    #[test]
    fn start_up_checks_type_range_and_names() {
        let table = ParamTable::<Demo>::default();
        let given = |k: &str, v: ParamValue| BTreeMap::from([(k.to_string(), v)]);
        let s = table
            .settings(&given("gain", ParamValue::Integer(1)))
            .unwrap();
        assert_eq!(s.gain, 1.0);
        let e = table
            .settings(&given("gain", ParamValue::Double(2.0)))
            .unwrap_err();
        assert!(e.to_string().contains("outside [0, 1]"), "{e}");
        let e = table
            .settings(&given("depth", ParamValue::String("x".into())))
            .unwrap_err();
        assert!(e.to_string().contains("is a integer, not a string"), "{e}");
        let e = table
            .settings(&given("nope", ParamValue::Bool(true)))
            .unwrap_err();
        assert_eq!(e, ParamError::Unknown("nope".into()));
        let help = table.help();
        assert!(help.contains("gain (double, 0.5, [0, 1])") && help.contains("read-only"));
    }

    #[test]
    fn atomic_sets_apply_all_or_nothing() {
        let mut host = Host {
            table: ParamTable::default(),
            settings: Demo::default(),
            applied: vec![],
        };
        let atomically =
            |params| ParamCall::SetAtomically(SetParametersRequest { parameter: params });
        // The second change is refused by the node: the first does not stay.
        let ParamAnswer::SetAtomically(r) = answer(
            &mut host,
            atomically(vec![
                param("gain", ParameterValue::Double(0.25)),
                param("label", ParameterValue::String("unloadable".into())),
            ]),
        ) else {
            panic!()
        };
        assert!(!r.result.successful && r.result.reason.contains("cannot load"));
        assert_eq!(host.settings, Demo::default());
        // A read-only parameter refuses the whole set too.
        let ParamAnswer::SetAtomically(r) = answer(
            &mut host,
            atomically(vec![
                param("gain", ParameterValue::Double(0.25)),
                param("fixed", ParameterValue::Boolean(true)),
            ]),
        ) else {
            panic!()
        };
        assert!(!r.result.successful && r.result.reason.contains("read-only"));
        assert_eq!(host.settings, Demo::default());
        // A cross-check on the combination.
        let ParamAnswer::SetAtomically(r) = answer(
            &mut host,
            atomically(vec![
                param("gain", ParameterValue::Double(0.95)),
                param("label", ParameterValue::String("forbidden".into())),
            ]),
        ) else {
            panic!()
        };
        assert!(!r.result.successful && r.result.reason.contains("gain above"));
        // A good set takes effect in one application.
        let ParamAnswer::SetAtomically(r) = answer(
            &mut host,
            atomically(vec![
                param("gain", ParameterValue::Double(0.25)),
                param("depth", ParameterValue::Integer(7)),
            ]),
        ) else {
            panic!()
        };
        assert!(r.result.successful);
        assert_eq!((host.settings.gain, host.settings.depth), (0.25, 7));
        assert_eq!(host.applied, vec![vec!["gain".to_string(), "depth".into()]]);
    }

    #[test]
    fn plain_sets_apply_each_alone_and_gets_read_the_settings() {
        let mut host = Host {
            table: ParamTable::default(),
            settings: Demo::default(),
            applied: vec![],
        };
        let ParamAnswer::Set(r) = answer(
            &mut host,
            ParamCall::Set(SetParametersRequest {
                parameter: vec![
                    param("gain", ParameterValue::Double(0.75)),
                    param("depth", ParameterValue::Integer(99)),
                ],
            }),
        ) else {
            panic!()
        };
        assert!(r.results[0].successful && !r.results[1].successful);
        let ParamAnswer::Get(g) = answer(
            &mut host,
            ParamCall::Get(GetParametersRequest {
                names: vec![
                    "gain".into(),
                    "depth".into(),
                    "nope".into(),
                    "use_sim_time".into(),
                ],
            }),
        ) else {
            panic!()
        };
        let values: Vec<ParameterValue> = g.values.into_iter().map(Into::into).collect();
        assert_eq!(
            values,
            vec![
                ParameterValue::Double(0.75),
                ParameterValue::Integer(5),
                ParameterValue::NotSet,
                ParameterValue::Boolean(false),
            ]
        );
        let ParamAnswer::Describe(d) = answer(
            &mut host,
            ParamCall::Describe(DescribeParametersRequest {
                names: vec!["depth".into()],
            }),
        ) else {
            panic!()
        };
        assert_eq!(d.values[0].integer_range[0].to_value, 10);
    }
}
