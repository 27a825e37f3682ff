//! The `cotrack` command line as a library, so that integration tests drive the same code.
//!
//! ```no_run
//! let plan = cotrack::cmd::sim::plan(std::path::Path::new("scenarios/case4.toml"), Some(1), None, None, &[]).unwrap();
//! let results = cotrack::experiment::run_all(&plan.runs, &plan.seeds, plan.recorded.as_ref(), true).unwrap();
//! assert_eq!(results.len(), 3);
//! ```

pub mod cli;
pub mod cmd;
pub mod collect;
pub mod compose;
pub mod experiment;
pub mod inputs;
pub mod launch;
pub mod network;
pub mod output;
pub mod plots;
pub mod scenario;
pub mod secrets;
pub mod security;
