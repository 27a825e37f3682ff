//! cotrack-core: the pure estimation core of cotrack, a runtime for resilient consensus-based
//! target tracking (Ghods & Doostmohammadian, "Resilient Consensus-Based Target Tracking under
//! False Data Injection Attacks in Multi-Agent Networks").
//!
//! No I/O, no async, no clock, no global RNG: every equation and the per-tick state machine of
//! one agent ([`agent::Agent`]) live here, and both the in-process simulator ([`sim`]) and the
//! distributed runtime drive the same code, so the same inputs give the same bits.
//!
//! ```
//! use cotrack_core::{config::Config, sim::{self, Algorithm, Delivery}, world::World};
//! let mut config = Config::default();
//! config.ticks = 20;
//! let world = World::draw(&config, 1).expect("a connected graph");
//! let run = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("runs");
//! assert_eq!(run.reports.len(), 20);
//! ```

#![warn(missing_docs)]

pub mod agent;
pub mod algorithm;
pub mod attack;
pub mod bias;
pub mod byzantine;
pub mod ckf;
pub mod config;
pub mod consensus;
pub mod cross_check;
pub mod detector;
pub mod estimator;
pub mod faults;
pub mod fix;
pub mod graph;
pub mod ids;
mod inbox;
pub mod information;
pub mod metrics;
pub mod multilateration;
pub mod ncv;
pub mod node;
pub mod placement;
pub mod resilient;
pub mod rng;
pub mod robustness;
pub mod sensor;
pub mod sim;
pub mod suspicion;
pub mod toa;
pub mod wire;
pub mod world;
