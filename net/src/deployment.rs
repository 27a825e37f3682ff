//! What every process of one run is told at start: the run id, the algorithm, the tick mode,
//! the resolved scenario keys and the network's layout (positions, graph, initial estimates).
//! The orchestrator draws these once and writes them to a JSON file each process reads; the
//! target-sim and the attacker redraw their own parts (trajectory, noise, attack plan) from
//! the same seed and keys, so the run sees exactly the inputs `cotrack sim` would.

use anyhow::{bail, Context, Result};
use cotrack_core::agent::{AgentParams, AgentSetup, Neighbour};
use cotrack_core::algorithm::Algorithm;
use cotrack_core::byzantine::Liar;
use cotrack_core::config::{Config, FMode};
use cotrack_core::graph::Graph;
use cotrack_core::ids::AgentId;
use cotrack_core::multilateration::Geometry;
use cotrack_core::ncv::State;
use cotrack_core::world::World;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How a running network moves from tick to tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TickMode {
    /// The next tick starts when every live agent has reported the last one.
    Lockstep,
    /// A tick every `dt` of wall clock.
    Realtime,
}

/// Everything every process of a run reads at start: the run, its keys and its world, resolved once.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Deployment {
    /// The run id, one chunk of every key.
    pub run: String,
    /// `alg1` or `alg2` (the CKF is no network).
    pub algorithm: Algorithm,
    /// Lockstep or realtime.
    pub mode: TickMode,
    /// The world's seed.
    pub seed: u64,
    /// Ticks to run; `None` runs until shut down (`cotrack up`).
    pub ticks: Option<u32>,
    /// D of the distributed f^.
    pub hull_rounds: u32,
    /// How long a stage waits for a live but silent neighbour.
    pub round_timeout_ms: u64,
    /// The resolved scenario keys.
    pub config: Config,
    /// Each agent's position, metres.
    pub positions: Vec<[f64; 3]>,
    /// Who talks to whom, 0/1.
    pub adjacency: Vec<Vec<u8>>,
    /// Each agent's estimate before the start-up phase.
    pub x0: Vec<[f64; 6]>,
    /// With `measurement_source = "external"`: the Unix time at which tick 1's window opens
    /// (each tick is the scenario's `dt`), on the clock every agent and sensor shares.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_start_unix_s: Option<f64>,
    /// With `--ros2`: the ROS 2 domain (`ROS_DOMAIN_ID`) every agent also publishes its
    /// estimate and detector in, as `rmw_zenoh` does (see [`crate::ros2`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2_domain: Option<u32>,
}

/// The largest ROS 2 domain id (ROS 2's own limit, from the DDS port arithmetic).
pub const MAX_ROS2_DOMAIN: u32 = 232;

/// The round deadline of a lockstep run: far above a round's milliseconds, so that a loaded
/// machine never closes a stage early, which would change the numbers.
pub const LOCKSTEP_ROUND_TIMEOUT_MS: u64 = 2000;

/// The round deadline of a realtime run: two ticks, so that a silent neighbour costs at most
/// the next tick (200 ms at the usual dt of 0.1 s).
pub fn realtime_round_timeout_ms(dt: f64) -> u64 {
    (2000.0 * dt).round().max(1.0) as u64
}

/// `f_mode = exact` hands every agent the true f(k-1) of the whole network, which only the
/// in-process simulator knows: no process of a distributed run can (no message carries it).
fn refuse_exact(config: &Config) -> Result<()> {
    if config.f_mode == FMode::Exact {
        bail!("f_mode = exact needs the whole network's f(k-1) at every agent, which only the in-process simulator has (cotrack sim); a distributed run learns it by max/min consensus: f_mode = distributed (the default)");
    }
    Ok(())
}

impl Deployment {
    /// The deployment of `world` (drawn from `config` and `seed`).
    pub fn of_world(
        run: &str,
        algorithm: Algorithm,
        mode: TickMode,
        ticks: Option<u32>,
        round_timeout_ms: u64,
        config: &Config,
        world: &World,
    ) -> Result<Deployment> {
        refuse_exact(config)?;
        Ok(Deployment {
            run: run.to_string(),
            algorithm,
            mode,
            seed: world.seed,
            ticks,
            hull_rounds: if algorithm == Algorithm::Dkf { 0 } else { world.hull_rounds(config)? },
            round_timeout_ms,
            config: config.clone(),
            positions: world.positions.iter().map(|p| [p.x, p.y, p.z]).collect(),
            adjacency: world.graph.adjacency(),
            x0: world.initial_estimates.iter().map(|x| [x[0], x[1], x[2], x[3], x[4], x[5]]).collect(),
            sensor_start_unix_s: None,
            ros2_domain: None,
        })
    }

    /// The run's sensor clock, `(tick 1's Unix start, dt)`, when its agents take their ranges
    /// from sensors outside the project.
    pub fn sensor_clock(&self) -> Option<(f64, f64)> {
        self.sensor_start_unix_s.map(|start| (start, self.config.dt))
    }

    /// Reads and checks a deployment file; any problem is [`crate::process::BadInput`].
    pub fn load(path: &Path) -> Result<Deployment> {
        Deployment::read(path).map_err(|e| crate::process::BadInput(format!("{e:#}")).into())
    }

    fn read(path: &Path) -> Result<Deployment> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read deployment {}", path.display()))?;
        let deployment: Deployment =
            serde_json::from_str(&text).with_context(|| format!("deployment {} is not valid", path.display()))?;
        deployment.check().with_context(|| format!("deployment {}", path.display()))?;
        Ok(deployment)
    }

    /// Writes it as JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        std::fs::write(path, serde_json::to_string(self)?).with_context(|| format!("cannot write {}", path.display()))
    }

    fn check(&self) -> Result<()> {
        self.config.validate().context("config")?;
        refuse_exact(&self.config)?;
        let n = self.positions.len();
        if self.adjacency.len() != n || self.x0.len() != n {
            bail!(
                "positions ({n}), adjacency ({}) and x0 ({}) must list the same agents",
                self.adjacency.len(),
                self.x0.len()
            );
        }
        if !self.algorithm.is_distributed() {
            bail!("algorithm {}: the centralised filter is no network; alg1 | alg2 | dkf", self.algorithm.name());
        }
        self.graph()?;
        let external = self.config.measurement_source == cotrack_core::config::MeasurementSource::External;
        match (external, self.sensor_start_unix_s) {
            (true, None) => bail!("measurement_source = external needs the run's sensor_start_unix_s: the Unix time tick 1 begins, which every agent and sensor shares"),
            (false, Some(_)) => bail!("sensor_start_unix_s is set, but the scenario's measurement_source is not external"),
            (true, Some(t)) if !(t.is_finite() && t > 0.0) => bail!("sensor_start_unix_s = {t}: a Unix time in seconds"),
            _ => {}
        }
        if let Some(domain) = self.ros2_domain.filter(|&d| d > MAX_ROS2_DOMAIN) {
            bail!("ros2_domain = {domain}: ROS 2 domain ids run from 0 to {MAX_ROS2_DOMAIN}");
        }
        if external && self.mode != TickMode::Realtime {
            bail!("measurement_source = external runs in realtime only: a sensor's ticks are the clock's, not the network's");
        }
        Ok(())
    }

    /// The number of agents.
    pub fn agents(&self) -> u32 {
        self.positions.len() as u32
    }

    /// The graph of `adjacency`.
    pub fn graph(&self) -> Result<Graph> {
        Graph::from_adjacency(&self.adjacency).context("adjacency")
    }

    /// The positions as vectors.
    pub fn positions(&self) -> Vec<Vector3<f64>> {
        self.positions.iter().map(|p| Vector3::new(p[0], p[1], p[2])).collect()
    }

    /// Agent `id`'s setup, exactly as the in-process simulator builds it.
    pub fn agent_setup(&self, id: u32) -> Result<AgentSetup> {
        let config = &self.config;
        let graph = self.graph()?;
        let i = id as usize;
        if i >= self.positions.len() {
            bail!("agent {id} does not exist: the deployment has agents 0..{}", self.positions.len());
        }
        let positions = self.positions();
        Ok(AgentSetup {
            id: AgentId(id),
            position: positions[i],
            neighbours: Neighbour::all_of(&graph, &positions, i),
            initial_estimate: State::from(self.x0[i]),
            params: AgentParams::new(config, self.algorithm, self.hull_rounds),
            liar: Liar::of_agent(config, self.seed, id, positions[i]),
        })
    }

    /// Agent `agent`'s measurement model: its position and its neighbours'.
    pub fn geometry(&self, agent: u32) -> Result<Geometry> {
        let graph = self.graph()?;
        let positions = self.positions();
        let i = agent as usize;
        let neighbours: Vec<Vector3<f64>> = graph.neighbours(i).iter().map(|&j| positions[j as usize]).collect();
        Ok(Geometry::new(positions[i], &neighbours, true))
    }
}
