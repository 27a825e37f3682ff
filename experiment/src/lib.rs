//! cotrack-experiment: everything an experiment is, with no network, no async runtime and no
//! command line. A scenario file ([`scenario`]) or a recorded-inputs file ([`inputs`])
//! resolves to a [`plan::Plan`] of runs over seeds; [`runs`] runs them in process (the core's
//! simulator, in parallel over seeds) and computes the metrics; [`output`] writes and reads the
//! result files, [`plots`] and [`report`] draw the figures. The runtime and the CLI build on
//! this; the paper's claims are tested here (`tests/claims.rs`) without building zenoh.
//!
//! ```no_run
//! use cotrack_experiment::plan::{plan, PlanOptions, Seeds};
//! let options = PlanOptions { seeds: Some(Seeds::one(1)), ..PlanOptions::default() };
//! let plan = plan(std::path::Path::new("scenarios/case4.toml"), &options).unwrap();
//! let results = cotrack_experiment::runs::run_all(&plan.runs, &plan.seeds, plan.recorded.as_ref(), true).unwrap();
//! assert_eq!(results.len(), 3);
//! ```

pub mod compare;
pub mod inputs;
pub mod keys;
pub mod network_view;
pub mod output;
pub mod plan;
pub mod plots;
pub mod recording;
pub mod report;
pub mod runs;
pub mod scenario;
pub mod seeds;
pub mod summary;
