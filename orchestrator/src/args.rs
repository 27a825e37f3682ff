//! Flags that several commands share, flattened into each: the scenario of a network that runs
//! a single consensus run (`cotrack up`, `cotrack deploy compose`), how a run is locked down,
//! and which running network a live command talks to. No command imports another; they all
//! import this.

use anyhow::{bail, Context, Result};
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::Args;
use cotrack_core::config::Profile;
use cotrack_core::placement::Placement;
use cotrack_core::world::World;
use cotrack_experiment::keys::Assignment;
use cotrack_experiment::plan::{self, Plan, PlanOptions, Seeds};
use cotrack_experiment::scenario::{Algorithm, ResolvedRun};
use cotrack_runtime::client::RunAddress;
use cotrack_runtime::network::Hosting;
use cotrack_runtime::running::Running;
use cotrack_runtime::security::Security;
use std::path::PathBuf;

/// A flag whose value is one of the core's names (a profile, an algorithm, an attack shape):
/// typed, with the names in `--help` and in the error for any other value.
pub fn named<T: Clone + Send + Sync + 'static>(
    names: &'static [&'static str],
    parse: fn(&str) -> Option<T>,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(names).try_map(move |s| parse(&s).ok_or_else(|| format!("unknown name {s}")))
}

/// The scenario flags of `sim`, `run`, `up` and `deploy compose`.
#[derive(Args, Clone, Debug)]
pub struct ScenarioArgs {
    /// A scenario file, e.g. scenarios/case4.toml (for sim, also a recorded-inputs JSON file).
    pub scenario: PathBuf,
    /// One seed (default: the scenario's `seed` key, 1 unless set).
    #[arg(long, conflicts_with = "seeds")]
    pub seed: Option<u64>,
    /// Seeds A..=B, both ends included (`1..=20` is twenty seeds). The older `1..20` means the
    /// same, twenty seeds, as it always has here (a note says so).
    #[arg(long, value_name = "A..=B")]
    pub seeds: Option<String>,
    /// stable (default) or literal (the paper's equations as written).
    #[arg(long, value_parser = named(Profile::NAMES, Profile::parse))]
    pub profile: Option<Profile>,
    /// Override a scenario key, e.g. `--set p=0.3 --set attack.victims=3`; applied last.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Assignment>,
    /// Only the runs of these algorithms, e.g. alg2 or alg1,ckf,dkf (default: every run of the
    /// scenario; for up and deploy compose, which run one network: alg2). One the scenario
    /// has no run of is added with the scenario's keys.
    #[arg(long, value_delimiter = ',', value_parser = named(Algorithm::NAMES, Algorithm::parse))]
    pub algorithm: Vec<Algorithm>,
}

impl ScenarioArgs {
    /// The plan of the scenario with these flags, `extra` keys after `--set`, only the runs of
    /// the chosen algorithms.
    pub fn plan(&self, extra: &[Assignment]) -> Result<Plan> {
        let seeds = match (self.seed, self.seeds.as_deref()) {
            (Some(seed), _) => Some(Seeds::one(seed)),
            (None, Some(text)) => {
                let seeds = text.parse::<Seeds>().context("--seeds")?;
                if text.contains("..") && !text.contains("..=") {
                    eprintln!(
                        "note: --seeds {text} includes both ends, as it always has here; {} says so",
                        text.replacen("..", "..=", 1)
                    );
                }
                Some(seeds)
            }
            (None, None) => None,
        };
        let mut overrides = self.set.clone();
        overrides.extend_from_slice(extra);
        let options = PlanOptions { seeds, profile: self.profile, overrides, algorithms: self.algorithm.clone() };
        plan::plan(&self.scenario, &options).map_err(|e| {
            if e.is::<plan::SeedsDoNotApply>() {
                e.context("--seed/--seeds")
            } else {
                e
            }
        })
    }

    /// For a network that runs one consensus run on one seed (`up`, `deploy compose`): the
    /// plan, its run of the chosen algorithm (alg2 unless told) and the world drawn for it.
    pub fn one_run(&self, extra: &[Assignment]) -> Result<(Plan, ResolvedRun, World)> {
        let algorithm = match self.algorithm.as_slice() {
            [] => Algorithm::Alg2,
            [Algorithm::Ckf] => bail!("--algorithm ckf: the centralised filter is no network; alg1 | alg2 | dkf"),
            [one] => *one,
            _ => bail!("--algorithm: one network runs one algorithm, alg1, alg2 or dkf"),
        };
        let plan = self.plan(extra)?;
        if plan.recorded.is_some() {
            bail!(
                "{}: a network draws its world from the seed; replay recorded inputs with cotrack sim",
                self.scenario.display()
            );
        }
        if plan.seeds.len() > 1 {
            bail!("--seeds: a network runs one seed (--seed N); cotrack sim runs many");
        }
        let run =
            plan.runs.iter().find(|r| r.algorithm == algorithm).cloned().with_context(|| {
                format!("{}: the scenario has no {} run", self.scenario.display(), algorithm.name())
            })?;
        let world = World::draw(&run.config, plan.seeds[0])
            .with_context(|| format!("{}: seed {}", run.label, plan.seeds[0]))?;
        Ok((plan, run, world))
    }
}

/// The flags `cotrack run`, `up` and `bench net` share.
#[derive(Args, Clone, Debug, Default)]
pub struct SecurityArgs {
    /// Mutual TLS between every process and the router, with a private CA and a certificate
    /// per process made for this run (on top of the passwords and access control).
    #[arg(long, conflicts_with = "open")]
    pub tls: bool,
    /// No authentication, no access control, no TLS: anyone who reaches the router can read
    /// every message, forge any process's and stop the run. For debugging only.
    #[arg(long)]
    pub open: bool,
}

impl SecurityArgs {
    pub fn security(&self) -> Security {
        if self.open {
            Security::Open
        } else {
            Security::Locked { tls: self.tls }
        }
    }
}

/// ROS 2 out: the flags of `cotrack up` and `cotrack deploy`.
#[derive(Args, Clone, Debug, Default)]
pub struct Ros2Args {
    /// Every agent is also a ROS 2 node (/cotrack/agent_<i>) publishing its estimate
    /// (geometry_msgs/msg/PoseWithCovarianceStamped on /cotrack/agent_<i>/estimate) and its
    /// detector (diagnostic_msgs/msg/DiagnosticArray on /diagnostics) exactly as rmw_zenoh
    /// (ROS 2 Jazzy) does, for ROS 2 nodes on rmw_zenoh_cpp that connect to the run's router
    /// with the credential secrets/ros2.json (docs: "ROS 2").
    #[arg(long)]
    pub ros2: bool,
    /// The ROS 2 domain (ROS_DOMAIN_ID) of --ros2.
    #[arg(long, default_value_t = 0, value_name = "ID", requires = "ros2",
          value_parser = clap::value_parser!(u32).range(0..=i64::from(cotrack_net::deployment::MAX_ROS2_DOMAIN)))]
    pub ros2_domain: u32,
}

impl Ros2Args {
    /// The domain to publish in, if any.
    pub fn domain(&self) -> Option<u32> {
        self.ros2.then_some(self.ros2_domain)
    }
}

/// How many agents share a process: the flags of `cotrack run`, `up` and `bench net`.
#[derive(Args, Clone, Debug)]
pub struct HostingArgs {
    /// Agents per process (agent hosts): hosted neighbours exchange in memory with no router
    /// hop, each agent keeps its own session, credential and keys. 1 runs one process per agent.
    #[arg(long, default_value_t = 1, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub agents_per_process: u32,
    /// Which agents share a process: graph (greedy graph growing keeps neighbours together)
    /// or contiguous (ids in order, k at a time).
    #[arg(long, default_value = "graph", value_parser = placement())]
    pub placement: Placement,
}

/// `--placement graph|contiguous`.
pub fn placement() -> impl TypedValueParser<Value = Placement> {
    named(&["graph", "contiguous"], |s| match s {
        "graph" => Some(Placement::Graph),
        "contiguous" => Some(Placement::Contiguous),
        _ => None,
    })
}

impl HostingArgs {
    pub fn hosting(&self) -> Hosting {
        Hosting { per_process: self.agents_per_process, placement: self.placement }
    }
}

/// Which network to talk to: `--run`/`--connect`, else the one `cotrack up` started.
#[derive(Args, Clone, Debug)]
pub struct Target {
    /// The run id (default: from the state file of `cotrack up` / `cotrack deploy up`).
    #[arg(long, env = "COTRACK_RUN")]
    pub run: Option<String>,
    /// A router of the run to connect to, repeatable or comma-separated; tried in order
    /// (default: the run's routers, from the state file).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT", env = "COTRACK_CONNECT", value_delimiter = ',')]
    pub connect: Vec<String>,
    /// The CLI's credential file of the run (default: from the state file; it is the run's
    /// secrets/cli.json).
    #[arg(long, value_name = "FILE", env = "COTRACK_CREDENTIALS")]
    pub credentials: Option<PathBuf>,
}

impl Target {
    pub fn resolve(&self) -> Result<RunAddress> {
        match (&self.run, self.connect.is_empty()) {
            (Some(run), false) => Ok(RunAddress {
                run: run.clone(),
                endpoints: self.connect.clone(),
                credentials: self.credentials.clone(),
            }),
            _ => {
                let state = Running::load()?;
                // The state's credential belongs to the state's run and routers only.
                let same = self.run.as_ref().is_none_or(|r| r == state.run())
                    && self.connect.iter().all(|c| state.endpoints().contains(c));
                let credentials =
                    self.credentials.clone().or(if same { state.credentials().map(Into::into) } else { None });
                Ok(RunAddress {
                    run: self.run.clone().unwrap_or_else(|| state.run().to_string()),
                    endpoints: if self.connect.is_empty() { state.endpoints().to_vec() } else { self.connect.clone() },
                    credentials,
                })
            }
        }
    }
}

/// A run whose ranges come from sensors at run time has nothing to simulate them from.
pub fn refuse_external(plan: &Plan, command: &str) -> Result<()> {
    if let Some(run) =
        plan.runs.iter().find(|r| r.config.measurement_source == cotrack_core::config::MeasurementSource::External)
    {
        bail!(
            "{}: measurement_source = external takes each agent's ranges from its sensor while the network runs, and {command} has no sensors; run it with cotrack up (or cotrack deploy) and feed it, e.g. with examples/sensor.py",
            run.label
        );
    }
    Ok(())
}
