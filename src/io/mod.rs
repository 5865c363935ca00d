//! Files: the calibration file (YAML, its id and its validation at load),
//! CSV tables, the recorder's journal, station plans, and atomic writes.

pub mod bag;
pub mod calfile;
pub mod csvio;
pub mod files;
pub mod journal;
pub mod limits;
pub mod messages;
pub mod plan;
pub mod requests;
pub mod signing;
