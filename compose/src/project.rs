//! A compose deployment as a directory: writing it (compose.yaml from [`crate::spec`], the
//! deployment, zenoh settings, results spec and, locked down, the router's access control and
//! the secrets), finding it again, and running the compose tool on it (`up`, `down`, `logs`,
//! `ps`). `cotrack status` and `cotrack attack` reach a deployment that is up through the
//! router's port published on the host.

use crate::sensor_start::{self, SensorStart};
use crate::spec::{self, ComposeSpec};
use crate::swarm::Swarm;
use anyhow::{bail, Context, Result};
use cotrack_core::world::World;
use cotrack_experiment::plan::Plan;
use cotrack_experiment::scenario::ResolvedRun;
use cotrack_net::access::Identity;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_runtime::collector_process::ResultsSpec;
use cotrack_runtime::running::Running;
use cotrack_runtime::secrets::{self, RunSecrets};
use cotrack_runtime::security::{self, Security};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::Command;

fn project_name(run: &str) -> String {
    let clean: String = run
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c.to_ascii_lowercase() } else { '-' })
        .collect();
    format!("cotrack-{clean}")
}

/// How a deployment is written (the flags of `cotrack deploy compose`).
#[derive(Clone, Debug)]
pub struct ComposeOptions {
    /// The deployment's directory (default: deployments/<scenario>-<N>).
    pub dir: Option<PathBuf>,
    pub mode: TickMode,
    /// Realtime only: stop after this many ticks.
    pub ticks: Option<u32>,
    /// The run id (default: <scenario>-<N>).
    pub run_id: Option<String>,
    pub image: String,
    /// How many routers, meshed: each client fails over among them.
    pub routers: u32,
    /// Router 0's port on the host (router k's the k-th after it).
    pub port: u16,
    /// The host address the router's port is published on.
    pub bind: String,
    /// Do not publish the router on the host.
    pub no_port: bool,
    pub peer_routers: Vec<String>,
    /// `None`: the mode's default (`cotrack_net::deployment`).
    pub round_timeout_ms: Option<u64>,
    pub lease_ms: u64,
    pub tls: bool,
    pub insecure: bool,
    pub open: bool,
    pub tls_names: Vec<String>,
    pub keep_credentials: bool,
    /// Agents per container (agent hosts; 1: a container per agent) and their placement.
    pub agents_per_process: u32,
    pub placement: cotrack_core::placement::Placement,
    /// What the deployment is written for.
    pub target: Target,
    /// The collector records every tick to `results/recording.mcap`.
    pub record: bool,
    /// And every message of the run's keys, as the run's recorder.
    pub record_wire: bool,
    /// Every agent also publishes in this ROS 2 domain (`--ros2`).
    pub ros2_domain: Option<u32>,
    /// When tick 1 begins, for a run whose agents take their ranges from sensors
    /// (`measurement_source = "external"`); unused otherwise.
    pub sensor_start: SensorStart,
}

/// What runs a deployment. `node_groups`: spread the agents' containers over this many node
/// groups (node labels `cotrack-group-<g>=true`), graph neighbours together; 0: leave it to the
/// scheduler.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Target {
    /// `docker compose` on one engine (compose.yaml).
    #[default]
    Compose,
    /// A Docker Swarm stack (stack.yaml).
    Swarm { node_groups: u32 },
    /// Kubernetes manifests and their kustomization (kustomization.yaml).
    Kubernetes { node_groups: u32 },
}

impl Target {
    /// The file that says which kind a deployment directory holds.
    pub fn file(self) -> &'static str {
        match self {
            Target::Compose => COMPOSE_FILE,
            Target::Swarm { .. } => STACK_FILE,
            Target::Kubernetes { .. } => crate::k8s::KUSTOMIZATION,
        }
    }

    fn node_groups(self) -> u32 {
        match self {
            Target::Compose => 0,
            Target::Swarm { node_groups } | Target::Kubernetes { node_groups } => node_groups,
        }
    }

    /// Swarm and Kubernetes run the containers across machines.
    fn spans_machines(self) -> bool {
        self != Target::Compose
    }

    fn suffix(self) -> &'static str {
        match self {
            Target::Compose => "",
            Target::Swarm { .. } => "-swarm",
            Target::Kubernetes { .. } => "-k8s",
        }
    }

    const ALL: [Target; 3] = [Target::Compose, Target::Swarm { node_groups: 0 }, Target::Kubernetes { node_groups: 0 }];
}

impl ComposeOptions {
    /// Open; locked in plaintext; or locked with TLS, which a router reachable beyond loopback
    /// gets unless `insecure`.
    pub fn security(&self) -> Result<Security> {
        if self.insecure && !self.peer_routers.is_empty() {
            bail!("--insecure with --peer-router: a router knows a router it connects to only by its TLS certificate (zenoh's password proves only the side that connects); routers of a run connect over TLS: drop --insecure");
        }
        // A stack spans machines, and publishes its port on every address of its node.
        let beyond_loopback = (!self.no_port && !matches!(self.bind.as_str(), "127.0.0.1" | "::1" | "localhost"))
            || !self.peer_routers.is_empty()
            || self.target.spans_machines();
        Ok(if self.open {
            Security::Open
        } else {
            Security::Locked { tls: self.tls || (beyond_loopback && !self.insecure) }
        })
    }
}

/// What `write` wrote.
pub struct WriteReport {
    /// The deployment `deploy up` runs (none for Kubernetes: kubectl applies it).
    pub written: Option<Written>,
    pub security: Security,
    /// One line for the user: services, project, mode, security.
    pub summary: String,
}

/// Writes the deployment of `run` (of `plan`, on `world`): the compose file and, beside it,
/// deployment.json, zenoh.json5, results.json, .env, results/ and, locked down, router.json5
/// and secrets/.
pub fn write(plan: &Plan, run: &ResolvedRun, world: &World, options: &ComposeOptions) -> Result<WriteReport> {
    let security = options.security()?;
    let n = run.config.agents;
    let external = run.config.measurement_source == cotrack_core::config::MeasurementSource::External;
    if external {
        if options.mode == TickMode::Lockstep {
            bail!("measurement_source = external runs in realtime only (--mode realtime): the sensors' ticks are the clock's, not the network's");
        }
        if options.ticks.is_some() {
            bail!("--ticks with measurement_source = external: a run fed by sensors has no truth to write results against; it runs until cotrack deploy down, and --record keeps every tick");
        }
        if matches!(options.target, Target::Kubernetes { .. })
            && matches!(options.sensor_start, SensorStart::AfterUp(_))
        {
            bail!("measurement_source = external on Kubernetes: kubectl, not cotrack deploy up, starts it, so tick 1's start must be written now: --sensor-start UNIX_TIME, e.g. --sensor-start $(( $(date +%s) + 300 ))");
        }
    }
    let (mode, ticks) = match options.mode {
        TickMode::Realtime => (TickMode::Realtime, options.ticks),
        TickMode::Lockstep => {
            if options.ticks.is_some() {
                bail!("--ticks is for --mode realtime; a lockstep run has the scenario's ticks (--set ticks=N)");
            }
            (TickMode::Lockstep, Some(run.config.ticks))
        }
    };
    let run_id = options.run_id.clone().unwrap_or_else(|| format!("{}-{n}", plan.name));
    cotrack_net::keys::Keys::new(&run_id).with_context(|| format!("--run {run_id}"))?;
    let project = project_name(&run_id);
    let target = options.target;
    if options.routers == 0 {
        bail!("--routers 0: a deployment needs at least one router");
    }
    if u32::from(options.port) + options.routers - 1 > u32::from(u16::MAX) {
        bail!(
            "--port {}: the {} routers' ports ({} and after) must stay below 65536",
            options.port,
            options.routers,
            options.port
        );
    }
    let dir = options
        .dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("deployments").join(format!("{}-{n}{}", plan.name, target.suffix())));
    let file = dir.join(target.file());
    // One kind of deployment per directory, so that `deploy up DIR` knows which it is.
    if let Some(other) = Target::ALL.iter().map(|t| dir.join(t.file())).find(|f| *f != file && f.is_file()) {
        bail!("{} holds a deployment of another kind ({}): write this one to another --out, or remove that one (once it is down)", dir.display(), other.display());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let round_timeout_ms = options.round_timeout_ms.unwrap_or_else(|| match mode {
        TickMode::Lockstep => cotrack_net::deployment::LOCKSTEP_ROUND_TIMEOUT_MS,
        TickMode::Realtime => cotrack_net::deployment::realtime_round_timeout_ms(run.config.dt),
    });
    let mut deployment =
        Deployment::of_world(&run_id, run.algorithm, mode, ticks, round_timeout_ms, &run.config, world)?;
    deployment.ros2_domain = options.ros2_domain;
    if external {
        deployment.sensor_start_unix_s = Some(sensor_start::written_start(options.sensor_start)?);
    }
    deployment.save(&dir.join("deployment.json"))?;
    let write_file = |name: &str, text: String| {
        std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()))
    };
    write_file("zenoh.json5", spec::zenoh_config(options.lease_ms)?)?;

    // Each router has its own identity; a second host's router connects to these with router
    // 0's credential.
    let mut extra: Vec<Identity> = (0..options.routers).map(Identity::Router).collect();
    if options.record_wire {
        extra.push(Identity::Recorder);
    }
    let identities = Identity::of_run(&deployment, &extra);
    let locked = match security {
        Security::Open => {
            let _ = std::fs::remove_file(dir.join("router.json5"));
            RunSecrets::of(&dir, false).remove();
            None
        }
        Security::Locked { tls } => {
            let mut names = options.tls_names.clone();
            if !matches!(options.bind.as_str(), "0.0.0.0" | "::") {
                names.push(options.bind.clone());
            }
            let secrets = if options.keep_credentials {
                secrets::existing(&dir, &identities, tls)?
            } else {
                secrets::generate(&dir, &run_id, &identities, options.routers, tls.then_some(names.as_slice()))?
            };
            write_file(
                "router.json5",
                spec::router_config(options.lease_ms, security::router_settings(&deployment, &identities, tls)?)?,
            )?;
            Some(secrets)
        }
    };
    write_file("results.json", serde_json::to_string_pretty(&ResultsSpec::of(plan, run))? + "\n")?;
    // Plain `docker compose` in the directory then finds the same project.
    write_file(".env", format!("COMPOSE_PROJECT_NAME={project}\n"))?;
    let results = ticks.is_some();
    let earlier = dir.join("results").join("summary.json");
    if earlier.is_file() {
        eprintln!(
            "warning: {} holds the results of an earlier run; this run overwrites them when it finishes",
            earlier.display()
        );
    }
    // Kubernetes runs every container as the image's user and copies the credentials to it.
    let user = if matches!(target, Target::Kubernetes { .. }) {
        None
    } else {
        container_user(&dir, results || options.record, locked.as_ref())?
    };
    let hosts = if options.agents_per_process > 1 {
        cotrack_core::placement::place(&deployment.graph()?, options.agents_per_process as usize, options.placement)
    } else {
        Vec::new()
    };
    let agent_containers = if hosts.is_empty() { n as usize } else { hosts.len() };
    let groups = match target.node_groups() {
        0 => Vec::new(),
        node_groups => node_groups_of(&deployment, &hosts, node_groups, options.placement)?,
    };
    let compose = ComposeSpec {
        project: &project,
        run: &run_id,
        image: &options.image,
        agents: n,
        routers: options.routers,
        host_port: (!options.no_port).then_some(options.port),
        bind: &options.bind,
        peer_routers: &options.peer_routers,
        results,
        sensors: external,
        sensor_start_after_up_s: match options.sensor_start {
            SensorStart::AfterUp(after) if external => Some(after),
            _ => None,
        },
        record: options.record,
        record_wire: options.record_wire,
        user,
        locked: locked.is_some(),
        tls: security.tls(),
        hosts: &hosts,
        // Kubernetes is written from the stack: both place files and secrets the same way.
        swarm: target.spans_machines().then_some(Swarm { groups: &groups }),
    };
    if matches!(target, Target::Kubernetes { .. }) {
        crate::k8s::write(&dir, &compose.to_value(), results)?;
    } else {
        let text = serde_json::to_string_pretty(&compose.to_value())? + "\n";
        std::fs::write(&file, text).with_context(|| format!("cannot write {}", file.display()))?;
    }
    let how = match security {
        Security::Open => "OPEN (no credentials, no access control)".to_string(),
        Security::Locked { tls } => format!(
            "a credential per container in {}{}",
            dir.join(secrets::SECRETS).display(),
            if tls { ", mutual TLS" } else { "" }
        ),
    };
    let mode_name = match mode {
        TickMode::Lockstep => "lockstep",
        TickMode::Realtime => "realtime",
    };
    let hosted = if hosts.is_empty() {
        String::new()
    } else {
        format!(" in {} agent hosts ({} placement)", hosts.len(), options.placement.name())
    };
    let grouped = match groups.iter().max() {
        Some(last) => format!(" over {} node groups (node labels cotrack-group-0..{last})", last + 1),
        None => String::new(),
    };
    let what = match target {
        Target::Compose => "processes and the cli service, project",
        Target::Swarm { .. } => "processes, stack",
        Target::Kubernetes { .. } => "pods, namespace",
    };
    let sensed = match (external, options.sensor_start) {
        (false, _) => String::new(),
        (true, SensorStart::AfterUp(after)) => {
            format!(", ranges from sensors (no target-sim), tick 1 {after} s after deploy up")
        }
        (true, SensorStart::At(t)) => format!(", ranges from sensors (no target-sim), tick 1 at Unix time {t}"),
    };
    let summary = format!(
        "{}: {} agents{hosted}{grouped}, {} {what} {project}, {mode_name} {}{sensed}, {how}",
        file.display(),
        n,
        agent_containers + if external { 2 } else { 3 } + options.routers as usize,
        ticks.map_or("until down".to_string(), |t| format!("{t} ticks"))
    );
    security.warn_if_open(&format!("the router's port {}:{}", options.bind, options.port));
    let written = match target {
        Target::Kubernetes { .. } => None,
        _ => Some(Written::load(&file)?),
    };
    Ok(WriteReport { written, security, summary })
}

/// The file of a compose deployment, and of a swarm stack, in the deployment's directory.
pub const COMPOSE_FILE: &str = "compose.yaml";
pub const STACK_FILE: &str = "stack.yaml";

/// The node group of each agent container: without agent hosts, the agents placed in groups
/// (graph neighbours together); with them, consecutive hosts.
fn node_groups_of(
    deployment: &Deployment,
    hosts: &[Vec<u32>],
    groups: u32,
    how: cotrack_core::placement::Placement,
) -> Result<Vec<u32>> {
    if !hosts.is_empty() {
        return Ok(crate::swarm::groups_of(hosts.len(), groups));
    }
    let n = deployment.agents() as usize;
    let placed = cotrack_core::placement::place(&deployment.graph()?, n.div_ceil(groups as usize).max(1), how);
    let mut of_agent = vec![0; n];
    for (g, members) in placed.iter().enumerate() {
        for &i in members {
            of_agent[i as usize] = g as u32;
        }
    }
    Ok(of_agent)
}

/// The image's own non-root user.
const IMAGE_UID: u32 = 10001;

/// Who the containers run as. Deployed by a user, as that user, so that the credential files
/// (0600) and the results are theirs and nobody else's. Deployed as root, as the image's own
/// user, who is then given the results directory and each credential file (still 0600; root
/// reads them anyway).
fn container_user(dir: &Path, results: bool, secrets: Option<&RunSecrets>) -> Result<Option<String>> {
    let meta = std::fs::metadata(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let results_dir = dir.join("results");
    if results {
        std::fs::create_dir_all(&results_dir).with_context(|| format!("cannot create {}", results_dir.display()))?;
    }
    if meta.uid() != 0 {
        return Ok(Some(format!("{}:{}", meta.uid(), meta.gid())));
    }
    let mut owned: Vec<PathBuf> = if results { vec![results_dir] } else { Vec::new() };
    if let Some(s) = secrets {
        owned.extend(s.files()?);
    }
    for path in owned {
        std::os::unix::fs::chown(&path, Some(IMAGE_UID), Some(IMAGE_UID))
            .with_context(|| format!("cannot give {} to uid {IMAGE_UID}", path.display()))?;
    }
    Ok(None)
}

mod driving;
pub use driving::{compose_tool, down, require_image, up, Written};
