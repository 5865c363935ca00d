//! `tiltcal sequence`: drives a stand through a plan over ROS 2 (move,
//! record, and at the end refit), resuming from the recorder's journal.

use crate::io::journal::{self, JournalError};
use crate::io::plan::{Plan, PlanError};
use crate::ros::args::{ArgsError, RosEnv};
use crate::ros::client::{ClientError, RosClient, StandServices};
use crate::ros::msgs::TriggerRequest;
use crate::ros::sequence::{self, SequenceError, SequenceOptions};
use crate::sim::stand::StandLimits;
use std::path::PathBuf;
use std::time::Duration;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StandRunError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("{plan}: refused before anything moved: {source}")]
    Refused { plan: String, source: SequenceError },
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error(transparent)]
    Environment(#[from] ArgsError),
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error(transparent)]
    Sequence(#[from] SequenceError),
    #[error("refit refused: {0}")]
    RefitRefused(String),
    #[error("{0} stations failed")]
    Failed(usize),
    #[error("cannot start the runtime: {0}")]
    Runtime(std::io::Error),
}

/// What `tiltcal sequence` was asked to do.
pub struct SequenceArgs {
    pub plan: Plan,
    pub plan_path: String,
    pub move_to: String,
    pub recorder: String,
    pub journal: Option<PathBuf>,
    pub settle: f64,
    pub duration: f64,
    pub attempts: u32,
    pub limits: StandLimits,
    pub move_timeout: f64,
    pub no_refit: bool,
}

pub fn run(args: SequenceArgs) -> Result<(), StandRunError> {
    let named = args.plan.named_fit_stations();
    sequence::check_plan(&named, &args.limits).map_err(|source| StandRunError::Refused {
        plan: args.plan_path.clone(),
        source,
    })?;
    let done = match &args.journal {
        Some(dir) => journal::read_newest(dir)?.stations,
        None => vec![],
    };
    let env = RosEnv::from_env(|k| std::env::var(k).ok())?;
    let options = SequenceOptions {
        settle_time_s: args.settle,
        duration_s: args.duration,
        sample_count: args.plan.samples_per_station as u32,
        attempts: args.attempts,
        move_timeout: Duration::from_secs_f64(args.move_timeout),
        limits: args.limits,
    };
    let stations: Vec<_> = named.into_iter().map(|(_, a)| a).collect();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(StandRunError::Runtime)?;
    let local = tokio::task::LocalSet::new();
    local.block_on(&runtime, async {
        let name = format!("tiltcal_sequence_{}", std::process::id());
        let mut ros = RosClient::new(&env, &name)?;
        let services = StandServices::new(&mut ros, &args.move_to, &args.recorder)?;
        // The plan's degrees as written (checked when it was read).
        if let Some(plan_deg) = args.plan.stand_accuracy_deg.as_deref() {
            let said =
                sequence::carry_stand_accuracy(&ros, &services, plan_deg, options.move_timeout)
                    .await?;
            eprintln!("tiltcal sequence: {said}");
        }
        let report = sequence::run(&ros, &services, &stations, &done, &options, true).await?;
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
            let timeout = Duration::from_secs(300);
            let r = services
                .refit
                .call(&ros.node, TriggerRequest::default(), timeout)
                .await?;
            let verdict = if r.success { "ok:" } else { "refused:" };
            println!("refit: {verdict} {}", r.message);
            if !r.success {
                return Err(StandRunError::RefitRefused(r.message));
            }
        }
        match report.failed.len() {
            0 => Ok(()),
            n => Err(StandRunError::Failed(n)),
        }
    })
}
