//! A compose deployment as a directory: writing it (compose.yaml from [`crate::spec`], the
//! deployment, zenoh settings, results spec and, locked down, the router's access control and
//! the secrets), finding it again, and running the compose tool on it (`up`, `down`, `logs`,
//! `ps`). `cotrack status` and `cotrack attack` reach a deployment that is up through the
//! router's port published on the host.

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
    cotrack_net::keys::Keys::new(&run_id).map_err(|e| anyhow::anyhow!("--run {run_id}: {e}"))?;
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
    let deployment = Deployment::of_world(&run_id, run.algorithm, mode, ticks, round_timeout_ms, &run.config, world)?;
    deployment.save(&dir.join("deployment.json"))?;
    let write_file = |name: &str, text: String| {
        std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()))
    };
    write_file("zenoh.json5", spec::zenoh_config(options.lease_ms)?)?;

    // Each router has its own identity; a second host's router connects to these with router
    // 0's credential.
    let routers: Vec<Identity> = (0..options.routers).map(Identity::Router).collect();
    let identities = Identity::of_run(&deployment, &routers);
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
        container_user(&dir, results, locked.as_ref())?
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
    let summary = format!(
        "{}: {} agents{hosted}{grouped}, {} {what} {project}, {mode_name} {}, {how}",
        file.display(),
        n,
        agent_containers + 3 + options.routers as usize,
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

/// A deployment directory written by `deploy compose`.
pub struct Written {
    pub file: PathBuf,
    pub dir: PathBuf,
    pub run: String,
    pub project: String,
    pub agents: u32,
    /// How many routers (`router-0` ...), router k published at `port` + k.
    pub routers: u32,
    /// Router 0's port on the host, if published.
    pub port: Option<u16>,
    /// The host address the routers' ports are published on.
    pub bind: String,
    pub image: String,
    /// Credentials and access control (false: written with --open).
    pub locked: bool,
    pub tls: bool,
    /// A swarm stack (`cotrack deploy swarm`), not a compose project.
    pub swarm: bool,
    /// The node groups a stack's agent containers are spread over (0: not constrained).
    pub groups: u32,
}

impl Written {
    pub fn load(path: &Path) -> Result<Written> {
        let file = if path.is_dir() {
            if path.join(crate::k8s::KUSTOMIZATION).is_file() {
                bail!(
                    "{} holds Kubernetes manifests: kubectl apply -k {} (and kubectl delete -k to remove them)",
                    path.display(),
                    path.display()
                );
            }
            let stack = path.join(STACK_FILE);
            if stack.is_file() {
                stack
            } else {
                path.join(COMPOSE_FILE)
            }
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&file).with_context(|| {
            format!("cannot read {} (write one with cotrack deploy compose or cotrack deploy swarm)", file.display())
        })?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} was not written by cotrack deploy compose", file.display()))?;
        let meta = &value["x-cotrack"];
        let (Some(run), Some(project), Some(agents)) =
            (meta["run"].as_str(), meta["project"].as_str(), meta["agents"].as_u64())
        else {
            bail!(
                "{}: no x-cotrack section (run, project, agents); write it with cotrack deploy compose",
                file.display()
            );
        };
        let dir =
            file.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        Ok(Written {
            file: file.clone(),
            dir,
            run: run.to_string(),
            project: project.to_string(),
            agents: agents as u32,
            routers: meta["routers"].as_u64().map_or(1, |r| r as u32),
            port: meta["router_port"].as_u64().and_then(|p| u16::try_from(p).ok()),
            bind: meta["router_bind"].as_str().unwrap_or("127.0.0.1").to_string(),
            image: value["services"]["collector"]["image"].as_str().unwrap_or("cotrack:local").to_string(),
            locked: meta["locked"].as_bool().unwrap_or(false),
            tls: meta["tls"].as_bool().unwrap_or(false),
            swarm: meta["orchestrator"] == "swarm",
            groups: meta["groups"].as_u64().map_or(0, |g| g as u32),
        })
    }

    /// The given file, else the one of the deployment that is up.
    pub fn find(path: Option<&Path>) -> Result<Written> {
        match path {
            Some(p) => Written::load(p),
            None => match Running::load().context(
                "no deployment named, and none is up: pass its directory (cotrack deploy compose writes one)",
            )? {
                Running::Compose { file, .. } => Written::load(&file),
                Running::Processes { .. } => {
                    bail!("the network that is up was started by cotrack up, not deploy up: use cotrack down")
                }
            },
        }
    }

    /// Where this host reaches each router (none if their ports are not published).
    pub fn endpoints(&self) -> Vec<String> {
        let host = if self.bind == "0.0.0.0" { "127.0.0.1" } else { self.bind.as_str() };
        let scheme = if self.tls { "tls" } else { "tcp" };
        let Some(port) = self.port else { return Vec::new() };
        (0..self.routers.max(1))
            .filter_map(|k| u16::try_from(u32::from(port) + k).ok())
            .map(|p| format!("{scheme}/{host}:{p}"))
            .collect()
    }

    /// The CLI's credential file of this deployment (none if it was written with --open).
    pub fn credentials(&self) -> Option<PathBuf> {
        self.locked.then(|| RunSecrets::of(&self.dir, self.tls).credential(Identity::Cli))
    }

    /// The containers' logs (of these services, or all).
    pub fn logs(&self, follow: bool, tail: Option<u32>, services: &[String]) -> Result<()> {
        if self.swarm {
            return crate::stack::logs(self, follow, tail, services);
        }
        let mut args: Vec<String> = vec!["logs".into(), "--no-color".into()];
        if follow {
            args.push("--follow".into());
        }
        if let Some(n) = tail {
            args.extend(["--tail".into(), n.to_string()]);
        }
        args.extend(services.iter().cloned());
        self.compose(&args)
    }

    /// The containers and their state (a stack's: on which node).
    pub fn ps(&self) -> Result<()> {
        if self.swarm {
            crate::stack::ps(self)
        } else {
            self.compose(&["ps".into()])
        }
    }

    /// Runs the compose tool on this deployment, its output going to ours.
    pub fn compose(&self, args: &[String]) -> Result<()> {
        let mut command = compose_tool()?;
        command
            .arg("--project-name")
            .arg(&self.project)
            .arg("--project-directory")
            .arg(&self.dir)
            .arg("--file")
            .arg(&self.file)
            .args(args);
        let status = command.status().context("running the compose tool")?;
        if !status.success() {
            return Err(cotrack_runtime::failure(format!(
                "{:?} {} failed: {status}",
                command.get_program(),
                args.join(" ")
            )));
        }
        Ok(())
    }
}

/// `docker-compose` (v1), else `docker compose` (v2); COTRACK_COMPOSE overrides, e.g. "podman-compose".
pub fn compose_tool() -> Result<Command> {
    let candidates: Vec<Vec<String>> = match std::env::var("COTRACK_COMPOSE") {
        Ok(tool) => vec![tool.split_whitespace().map(String::from).collect()],
        Err(_) => vec![vec!["docker-compose".into()], vec!["docker".into(), "compose".into()]],
    };
    for words in &candidates {
        let Some((program, rest)) = words.split_first() else { continue };
        let works = Command::new(program)
            .args(rest)
            .arg("version")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if works {
            let mut command = Command::new(program);
            command.args(rest);
            return Ok(command);
        }
    }
    bail!("no compose tool found: install docker-compose or the docker compose plugin (or set COTRACK_COMPOSE)")
}

/// `docker compose up -d` of the deployment (of these services only, or all), recorded as
/// the running network when its router is published on this host.
pub fn up(w: &Written, services: &[String]) -> Result<()> {
    if let Ok(state) = Running::load() {
        if state.has_live_processes() {
            bail!(
                "a network is already up (run {}); cotrack down first, or set COTRACK_STATE for another",
                state.run()
            );
        }
    }
    if w.swarm {
        crate::stack::up(w, services)?;
    } else {
        require_image(&w.image)?;
        let mut args = vec!["up".to_string(), "--detach".into(), "--no-build".into()];
        args.extend(services.iter().cloned());
        w.compose(&args)?;
    }
    let endpoints = w.endpoints();
    if !endpoints.is_empty() {
        Running::Compose {
            run: w.run.clone(),
            endpoints,
            dir: w.dir.clone(),
            agents: w.agents,
            file: w.file.clone(),
            credentials: w.credentials(),
        }
        .save()?;
    }
    let kind = if w.swarm { "stack" } else { "project" };
    println!("deployment {} is up: {} agents ({kind} {})", w.run, w.agents, w.project);
    println!(
        "  cotrack status | cotrack attack start --agents 1,2 --level high | cotrack deploy logs | cotrack deploy down"
    );
    if !w.swarm {
        println!("  inside the network: docker compose run --rm cli status (the CLI's credential, nobody else's)");
    }
    println!("  results (lockstep): {}", w.dir.join("results").display());
    Ok(())
}

/// Refuses an image the engine does not have: offline, compose or swarm would try to pull it
/// and fail with a registry error.
pub fn require_image(image: &str) -> Result<()> {
    let present = Command::new("docker")
        .args(["image", "inspect", image])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status();
    match present {
        Ok(s) if s.success() => Ok(()),
        Ok(_) => bail!("image {image} not found: build it with deploy/build-image.sh {image} (offline) or docker build -f deploy/Dockerfile -t {image} . (on every node of a swarm)"),
        Err(e) => bail!("cannot run docker ({e}): is the Docker engine installed?"),
    }
}

/// `docker compose down` of the deployment: containers and network removed.
pub fn down(w: &Written) -> Result<()> {
    if w.swarm {
        crate::stack::down(w)?;
    } else {
        w.compose(&["down".into(), "--volumes".into(), "--remove-orphans".into(), "--timeout".into(), "5".into()])?;
    }
    if Running::load().is_ok_and(|s| matches!(s, Running::Compose { ref file, .. } if *file == w.file)) {
        Running::forget();
    }
    println!("deployment {} is down", w.run);
    Ok(())
}
