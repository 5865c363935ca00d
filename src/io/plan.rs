//! Station plans: which attitudes a stand visits, for the fit set and for
//! the held-out test set.

use crate::core::attitude::Attitude;
use crate::core::stations::StandAccuracy;
use serde::{Deserialize, Serialize};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PlanError {
    #[error("{path}: {source}")]
    Yaml {
        path: String,
        source: serde_yaml::Error,
    },
    #[error("{path}: {source}")]
    Limit {
        path: String,
        source: crate::io::limits::LimitError,
    },
    #[error("{path}: {key}: {reason}")]
    Invalid {
        path: String,
        key: String,
        reason: String,
    },
}

/// What is wrong with a list or range of angles, under its key.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key}: {problem}")]
pub struct AnglesError {
    pub key: &'static str,
    pub problem: AnglesProblem,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum AnglesProblem {
    #[error("empty list")]
    Empty,
    #[error("{0} is not a finite angle")]
    NotFinite(f64),
    #[error("from, to and step must be finite")]
    RangeNotFinite,
    #[error("needs step > 0 and to >= from")]
    BadStep,
    #[error("more than 100000 angles")]
    TooMany,
}

/// A list of angles, or an inclusive range `{from, to, step}`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Angles {
    List(Vec<f64>),
    Range { from: f64, to: f64, step: f64 },
}

/// Largest plan: stations per section, samples per station, samples per section.
pub const MAX_STATIONS: usize = 1_000_000;
pub const MAX_SAMPLES_PER_STATION: usize = 10_000;
pub const MAX_SAMPLES: usize = 20_000_000;

impl Angles {
    /// How many angles, without making them (a range is checked first).
    fn count(&self) -> usize {
        match self {
            Angles::List(v) => v.len(),
            Angles::Range { from, to, step } => ((to - from) / step + 1e-9).floor() as usize + 1,
        }
    }

    fn values(&self) -> Vec<f64> {
        match self {
            Angles::List(v) => v.clone(),
            Angles::Range { from, to, step } => {
                let n = ((to - from) / step + 1e-9).floor() as usize;
                (0..=n).map(|k| from + k as f64 * step).collect()
            }
        }
    }

    fn check(&self, key: &'static str) -> Result<(), AnglesError> {
        let error = |problem| Err(AnglesError { key, problem });
        match self {
            Angles::List(v) if v.is_empty() => error(AnglesProblem::Empty),
            Angles::List(v) => match v.iter().find(|x| !x.is_finite()) {
                Some(x) => error(AnglesProblem::NotFinite(*x)),
                None => Ok(()),
            },
            Angles::Range { from, to, step } => {
                if !(from.is_finite() && to.is_finite() && step.is_finite()) {
                    error(AnglesProblem::RangeNotFinite)
                } else if *step <= 0.0 || to < from {
                    error(AnglesProblem::BadStep)
                } else if (to - from) / step > 100_000.0 {
                    error(AnglesProblem::TooMany)
                } else {
                    Ok(())
                }
            }
        }
    }
}

/// Every combination of the inclinations and tool faces given.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    pub name: String,
    pub inclinations_deg: Angles,
    pub toolfaces_deg: Angles,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub samples_per_station: usize,
    /// The stand's positioning accuracy, 1σ degrees [inclination, tool
    /// face], that a fit of this plan's stations weights them by (below
    /// `fit --stand-accuracy-deg` and the recorder's parameter); two more
    /// values declare the errors stations share [offset, wobble]
    /// (`StandAccuracy`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stand_accuracy_deg: Option<Vec<f64>>,
    pub fit: Vec<Sweep>,
    pub test: Vec<Sweep>,
}

/// `path:line` of the top-level `key` in `text`, or `path` where not found.
fn key_line(path: &str, text: &str, key: &str) -> String {
    text.lines()
        .position(|l| {
            l.strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with(':'))
        })
        .map_or_else(|| path.to_string(), |n| format!("{path}:{}", n + 1))
}

impl Plan {
    pub fn from_yaml(path: &str, text: &str) -> Result<Self, PlanError> {
        use crate::io::limits;
        limits::check_yaml(text, limits::MAX_PLAN_BYTES).map_err(|source| PlanError::Limit {
            path: path.into(),
            source,
        })?;
        let plan: Plan = serde_yaml::from_str(text).map_err(|source| PlanError::Yaml {
            path: path.to_string(),
            source,
        })?;
        plan.validate(path)?;
        if let Some(values) = &plan.stand_accuracy_deg {
            StandAccuracy::checked_degrees(values).map_err(|reason| PlanError::Invalid {
                path: key_line(path, text, "stand_accuracy_deg"),
                key: "stand_accuracy_deg".into(),
                reason,
            })?;
        }
        Ok(plan)
    }

    /// The stand accuracy the plan states, checked when it was read.
    pub fn stand_accuracy(&self) -> Option<StandAccuracy> {
        self.stand_accuracy_deg
            .as_ref()
            .and_then(|v| StandAccuracy::checked_degrees(v).ok())
    }

    fn validate(&self, path: &str) -> Result<(), PlanError> {
        let invalid = |key: String, reason: String| PlanError::Invalid {
            path: path.to_string(),
            key,
            reason,
        };
        if !(1..=MAX_SAMPLES_PER_STATION).contains(&self.samples_per_station) {
            return Err(invalid(
                "samples_per_station".into(),
                format!(
                    "{} is outside [1, {MAX_SAMPLES_PER_STATION}]",
                    self.samples_per_station
                ),
            ));
        }
        for (section, sweeps) in [("fit", &self.fit), ("test", &self.test)] {
            if sweeps.is_empty() {
                return Err(invalid(section.into(), "no sweeps".into()));
            }
            for (n, sweep) in sweeps.iter().enumerate() {
                let key = format!("{section}[{n}] ({})", sweep.name);
                sweep
                    .inclinations_deg
                    .check("inclinations_deg")
                    .and_then(|_| sweep.toolfaces_deg.check("toolfaces_deg"))
                    .map_err(|reason| invalid(key.clone(), reason.to_string()))?;
                if let Some(i) = sweep
                    .inclinations_deg
                    .values()
                    .into_iter()
                    .find(|i| !(0.0..=180.0).contains(i))
                {
                    return Err(invalid(key, format!("inclination {i}° outside [0, 180]")));
                }
            }
        }
        // Counted before anything is expanded: a plan too large is refused
        // with the number, not an allocation failure.
        for (section, sweeps) in [("fit", &self.fit), ("test", &self.test)] {
            let stations: u128 = sweeps
                .iter()
                .map(|s| s.inclinations_deg.count() as u128 * s.toolfaces_deg.count() as u128)
                .sum();
            let samples = stations * self.samples_per_station as u128;
            if stations > MAX_STATIONS as u128 || samples > MAX_SAMPLES as u128 {
                return Err(invalid(
                    section.into(),
                    format!(
                        "{stations} stations ({samples} samples) exceed the limit of {MAX_STATIONS} stations and {MAX_SAMPLES} samples"
                    ),
                ));
            }
        }
        Ok(())
    }

    pub fn fit_stations(&self) -> Vec<Attitude> {
        stations(&self.fit)
    }

    /// Every fit station with the name of its sweep, for messages.
    pub fn named_fit_stations(&self) -> Vec<(String, Attitude)> {
        self.fit
            .iter()
            .flat_map(|sweep| {
                stations(std::slice::from_ref(sweep))
                    .into_iter()
                    .map(move |a| (sweep.name.clone(), a))
            })
            .collect()
    }

    pub fn test_stations(&self) -> Vec<Attitude> {
        stations(&self.test)
    }
}

fn stations(sweeps: &[Sweep]) -> Vec<Attitude> {
    sweeps
        .iter()
        .flat_map(|s| {
            let tfs = s.toolfaces_deg.values();
            s.inclinations_deg.values().into_iter().flat_map(move |i| {
                tfs.clone()
                    .into_iter()
                    .map(move |t| Attitude::from_degrees(i, t.rem_euclid(360.0)))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_inclusive_and_errors_name_the_key() {
        let text = "samples_per_station: 2\nfit:\n  - name: a\n    inclinations_deg: [1.8]\n    toolfaces_deg: {from: 0, to: 355, step: 5}\ntest:\n  - name: b\n    inclinations_deg: [2]\n    toolfaces_deg: [1, 2]\n";
        let plan = Plan::from_yaml("p.yaml", text).unwrap();
        assert_eq!(plan.fit_stations().len(), 72);
        let bad = text.replace("[2]", "[200]");
        let err = Plan::from_yaml("p.yaml", &bad).unwrap_err().to_string();
        assert!(
            err.contains("p.yaml") && err.contains("test[0]") && err.contains("200"),
            "{err}"
        );
        let unknown = text.replace("samples_per_station", "samples");
        let err = Plan::from_yaml("p.yaml", &unknown).unwrap_err().to_string();
        assert!(err.contains("samples"), "{err}");
    }

    #[test]
    fn a_stand_accuracy_in_a_plan_is_checked_and_refused_with_its_line() {
        let text = "samples_per_station: 2\nfit:\n  - name: a\n    inclinations_deg: [1.8]\n    toolfaces_deg: [0, 90]\ntest:\n  - name: b\n    inclinations_deg: [2]\n    toolfaces_deg: [1, 2]\n";
        assert_eq!(
            Plan::from_yaml("p.yaml", text).unwrap().stand_accuracy(),
            None
        );
        let good = format!("{text}stand_accuracy_deg: [0.002, 0.0005]\n");
        let plan = Plan::from_yaml("p.yaml", &good).unwrap();
        let [i, t] = plan.stand_accuracy().unwrap().degrees();
        assert!((i - 0.002).abs() < 1e-15 && (t - 0.0005).abs() < 1e-15);
        let shared = format!("{text}stand_accuracy_deg: [0.002, 0.0005, 0.0003, 0.0004]\n");
        let a = Plan::from_yaml("p.yaml", &shared)
            .unwrap()
            .stand_accuracy()
            .unwrap();
        assert!((a.shared_offset.to_degrees() - 0.0003).abs() < 1e-15);
        assert!((a.shared_wobble.to_degrees() - 0.0004).abs() < 1e-15);
        for bad in [
            "[-0.001, 0.001]",
            "[.nan, 0.001]",
            "[2, 0.001]",
            "[0.001]",
            "[0.001, 0.001, 0.001]",
            "[0.001, 0.001, -0.0003, 0.0004]",
            "[0.001, 0.001, 0.0003, .inf]",
            "[0.001, 0.001, 0.0003, 0.0004, 0]",
        ] {
            let text = format!("{text}stand_accuracy_deg: {bad}\n");
            let err = Plan::from_yaml("p.yaml", &text).unwrap_err().to_string();
            assert!(
                err.contains("p.yaml:10") && err.contains("stand_accuracy_deg"),
                "{bad}: {err}"
            );
        }
    }
}
