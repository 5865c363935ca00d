//! What the `tiltcal` command runs: the offline commands on files, the
//! accuracy benchmark, the demo (offline, and live over ROS 2 with the `ros`
//! feature) and the stand sequence (`ros`). The binary only calls
//! [`cli::main`].

pub mod bags;
pub mod benchmark;
pub mod cli;
#[cfg(feature = "ros")]
pub mod demo;
pub mod field;
pub mod offline;
pub mod process;
#[cfg(feature = "ros")]
pub mod stand;

use std::path::PathBuf;
use thiserror::Error;

/// Why a command failed; every message names the file or the step.
#[derive(Debug, Error)]
pub enum AppError {
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot create: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Csv(#[from] crate::io::csvio::CsvError),
    #[error(transparent)]
    Calibration(#[from] crate::io::calfile::CalibrationFileError),
    #[error(transparent)]
    Plan(#[from] crate::io::plan::PlanError),
    #[error(transparent)]
    Journal(#[from] crate::io::journal::JournalError),
    #[error(transparent)]
    Signing(#[from] crate::io::signing::SigningError),
    #[error(transparent)]
    Bag(#[from] crate::io::bag::BagError),
    #[error("{}: the journal holds no complete station", path.display())]
    EmptyJournal { path: PathBuf },
    #[error("{input}: fit failed: {source}")]
    Fit {
        input: String,
        source: crate::core::fit::FitError,
    },
    #[error(
        "{}:{line}: the correction is not finite: the sample is beyond what the calibration can correct",
        path.display()
    )]
    NotFinite { path: PathBuf, line: u64 },
    #[error("the simulated sensor's truth: {0}")]
    Truth(serde_yaml::Error),
    /// An output that would overwrite an input: a bad command line.
    #[error("the output {} is the input {} or inside it: choose another output", output.display(), input.display())]
    OutputIsInput { output: PathBuf, input: PathBuf },
    /// A check the command was asked to make did not pass.
    #[error("{0}")]
    Check(String),
    /// `tiltcal check` ran and an interval failed: exit status 3.
    #[error("{0}")]
    CheckFailed(String),
    #[error("{}: {reason}", path.display())]
    Recording { path: PathBuf, reason: String },
    /// A bad option value: exit status 2.
    #[error("{0}")]
    Argument(String),
    #[error("`tiltcal {0}` needs ROS 2: build tiltcal with its default feature `ros`")]
    NeedsRos(&'static str),
    #[cfg(feature = "ros")]
    #[error(transparent)]
    Demo(#[from] demo::DemoError),
    #[cfg(feature = "ros")]
    #[error(transparent)]
    Stand(#[from] stand::StandRunError),
}

/// The error for an input whose rows are mostly half a g or more off after
/// the calibration: another unit than the one the calibration takes.
pub fn other_unit(
    input: &std::path::Path,
    cal: &crate::core::calibration::Calibration,
    far: u64,
    rows: u64,
) -> AppError {
    AppError::Recording {
        path: input.to_path_buf(),
        reason: format!(
            "{far} of {rows} samples are half a g or more off after the calibration: it takes samples in {}; is the input in that unit?",
            cal.input_unit()
        ),
    }
}

impl AppError {
    /// The exit status: 2 for a bad command line (as clap's), 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            AppError::OutputIsInput { .. } | AppError::Argument(_) => 2,
            AppError::CheckFailed(_) => 3,
            _ => 1,
        }
    }

    pub fn read(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> AppError + '_ {
        move |source| AppError::Read {
            path: path.to_path_buf(),
            source,
        }
    }
}
