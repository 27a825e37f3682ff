//! `cotrack deploy`: a scenario as containers. `compose` writes a directory (compose.yaml,
//! deployment.json, zenoh.json5, results.json, results/); `up`, `down`, `logs` and `status`
//! wrap the compose tool on it. `cotrack status` and `cotrack attack` reach a deployment that
//! is up through the router's port published on the host.

use crate::cmd::collect::ResultsSpec;
use crate::cmd::live::{self, UpState};
use crate::compose::{self, ComposeSpec};
use crate::cmd::one_run::OneRunArgs;
use crate::secrets::{self, RunSecrets};
use crate::security;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use cotrack_net::access::Identity;
use cotrack_net::deployment::{Deployment, TickMode};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Subcommand)]
#[allow(clippy::large_enum_variant, reason = "parsed once per command line")]
pub enum DeployArgs {
    /// Write a compose deployment of a scenario: one container per agent and per process.
    Compose(ComposeArgs),
    /// Start a compose deployment (docker compose up -d); then status, attack, logs, down.
    Up(UpArgs),
    /// Stop a compose deployment and remove its containers and network.
    Down(FileArg),
    /// The containers' logs.
    Logs(LogsArgs),
    /// The containers (docker compose ps) and the run's status.
    Status(FileArg),
}

#[derive(Args)]
pub struct ComposeArgs {
    #[command(flatten)]
    pub run: OneRunArgs,
    /// Number of agents (sets the scenario key `agents`).
    #[arg(long)]
    pub agents: Option<u32>,
    /// The compose file to write; its directory gets the deployment's other files
    /// (default: deployments/<scenario>-<N>/compose.yaml).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// lockstep: the scenario's ticks, then results and exit; realtime: a tick every dt.
    #[arg(long, default_value = "lockstep", value_parser = ["lockstep", "realtime"])]
    pub mode: String,
    /// realtime only: stop after this many ticks (default: run until `cotrack deploy down`).
    #[arg(long)]
    pub ticks: Option<u32>,
    /// The run id (default: <scenario>-<N>); the compose project is cotrack-<run>.
    #[arg(long = "run", value_name = "RUN")]
    pub run_id: Option<String>,
    /// The cotrack image (deploy/build-image.sh builds cotrack:local offline).
    #[arg(long, default_value = "cotrack:local")]
    pub image: String,
    /// The router's port on the host (see --bind), for `cotrack status|attack` from the host.
    #[arg(long, default_value_t = compose::ROUTER_PORT)]
    pub port: u16,
    /// The host address the router's port is published on: 0.0.0.0 lets agents and routers
    /// on other hosts connect (see the README, several hosts).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// Do not publish the router on the host (use `docker compose exec collector cotrack ...`).
    #[arg(long, conflicts_with = "bind")]
    pub no_port: bool,
    /// A router on another host for this deployment's router to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub peer_router: Vec<String>,
    /// How long a consensus stage waits for a live neighbour that stays silent.
    #[arg(long, default_value_t = 2000)]
    pub round_timeout_ms: u64,
    /// zenoh's lease: how soon a silent process (killed, cut off) counts as gone.
    #[arg(long, default_value_t = 3000)]
    pub lease_ms: u64,
    /// Mutual TLS between every container and the router, with a private CA made for this
    /// deployment. The default when the router is reachable beyond loopback (--bind other than
    /// 127.0.0.1, or --peer-router).
    #[arg(long, conflicts_with_all = ["open", "insecure"])]
    pub tls: bool,
    /// Plaintext (still with passwords and access control) although the router is reachable
    /// beyond loopback (not with --peer-router: routers connect to each other over TLS).
    #[arg(long, conflicts_with = "open")]
    pub insecure: bool,
    /// No authentication, no access control, no TLS: for debugging only.
    #[arg(long)]
    pub open: bool,
    /// Another name (DNS name or IP address) the router's certificate is valid for: the
    /// address other hosts reach it at, e.g. 10.0.0.1 (repeatable).
    #[arg(long = "tls-name", value_name = "NAME")]
    pub tls_names: Vec<String>,
    /// Keep the credentials already in the directory (the same run written again, e.g. with
    /// --peer-router on a second host) instead of making fresh ones.
    #[arg(long)]
    pub keep_credentials: bool,
}

impl ComposeArgs {
    /// Open; locked in plaintext; or locked with TLS, which a router reachable beyond loopback
    /// gets unless `--insecure`.
    fn security(&self) -> Result<security::Security> {
        if self.insecure && !self.peer_router.is_empty() {
            bail!("--insecure with --peer-router: a router knows a router it connects to only by its TLS certificate (zenoh's password proves only the side that connects); routers of a run connect over TLS: drop --insecure");
        }
        let beyond_loopback = (!self.no_port && !matches!(self.bind.as_str(), "127.0.0.1" | "::1" | "localhost")) || !self.peer_router.is_empty();
        Ok(if self.open {
            security::Security::Open
        } else {
            security::Security::Locked { tls: self.tls || (beyond_loopback && !self.insecure) }
        })
    }
}

#[derive(Args)]
pub struct FileArg {
    /// The deployment's compose.yaml or its directory (default: the one `deploy up` started).
    pub compose: Option<PathBuf>,
}

#[derive(Args)]
pub struct UpArgs {
    #[command(flatten)]
    pub file: FileArg,
    /// Only these services, e.g. router,agent-4,agent-5 on a second host (default: all).
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
}

#[derive(Args)]
pub struct LogsArgs {
    #[command(flatten)]
    pub file: FileArg,
    /// Only these services (e.g. agent-3 target-sim).
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
    #[arg(long, short)]
    pub follow: bool,
    /// Lines from the end of each log.
    #[arg(long)]
    pub tail: Option<u32>,
}

pub fn run(args: DeployArgs) -> Result<()> {
    match args {
        DeployArgs::Compose(a) => write(a),
        DeployArgs::Up(a) => up(&Written::find(a.file.compose.as_deref())?, &a.services),
        DeployArgs::Down(f) => down(&Written::find(f.compose.as_deref())?),
        DeployArgs::Logs(a) => {
            let w = Written::find(a.file.compose.as_deref())?;
            let mut args: Vec<String> = vec!["logs".into(), "--no-color".into()];
            if a.follow {
                args.push("--follow".into());
            }
            if let Some(n) = a.tail {
                args.extend(["--tail".into(), n.to_string()]);
            }
            args.extend(a.services);
            w.compose(&args)
        }
        DeployArgs::Status(f) => {
            let w = Written::find(f.compose.as_deref())?;
            w.compose(&["ps".into()])?;
            let status = match w.endpoint() {
                Some(endpoint) => live::status(live::StatusArgs { target: live::Target { run: Some(w.run.clone()), connect: Some(endpoint), credentials: w.credentials() }, json: false }),
                None => w.compose(&["run".into(), "--rm".into(), "-T".into(), "cli".into(), "status".into()]),
            };
            let summary = w.dir.join("results").join("summary.json");
            match status {
                Err(_) if summary.is_file() => {
                    println!("the run is over: results in {}", summary.parent().map_or_else(String::new, |p| p.display().to_string()));
                    Ok(())
                }
                other => other,
            }
        }
    }
}

fn project_name(run: &str) -> String {
    let clean: String = run.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c.to_ascii_lowercase() } else { '-' }).collect();
    format!("cotrack-{clean}")
}

fn write(args: ComposeArgs) -> Result<()> {
    let security = args.security()?;
    let agents: Vec<String> = args.agents.iter().map(|n| format!("agents={n}")).collect();
    let (plan, run, world) = args.run.resolve(&agents)?;
    let n = run.config.agents;
    let (mode, ticks) = match args.mode.as_str() {
        "realtime" => (TickMode::Realtime, args.ticks),
        _ => {
            if args.ticks.is_some() {
                bail!("--ticks is for --mode realtime; a lockstep run has the scenario's ticks (--set ticks=N)");
            }
            (TickMode::Lockstep, Some(run.config.ticks))
        }
    };
    let run_id = args.run_id.clone().unwrap_or_else(|| format!("{}-{n}", plan.name));
    cotrack_net::keys::Keys::new(&run_id).map_err(|e| anyhow::anyhow!("--run {run_id}: {e}"))?;
    let project = project_name(&run_id);
    let file = args.out.clone().unwrap_or_else(|| PathBuf::from("deployments").join(format!("{}-{n}", plan.name)).join("compose.yaml"));
    let dir = file.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let deployment = Deployment::of_world(&run_id, run.algorithm.name(), mode, ticks, args.round_timeout_ms, &run.config, &world)?;
    deployment.save(&dir.join("deployment.json"))?;
    let write_file = |name: &str, text: String| std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()));
    write_file("zenoh.json5", compose::zenoh_config(args.lease_ms)?)?;
    // A second host's router connects to this one with the router's credential.
    let identities = Identity::of_run(&deployment, &[Identity::Router]);
    let locked = match security {
        security::Security::Open => {
            let _ = std::fs::remove_file(dir.join("router.json5"));
            RunSecrets::of(&dir, false).remove();
            None
        }
        security::Security::Locked { tls } => {
            let mut names = args.tls_names.clone();
            if !matches!(args.bind.as_str(), "0.0.0.0" | "::") {
                names.push(args.bind.clone());
            }
            let secrets = if args.keep_credentials {
                secrets::existing(&dir, &identities, tls)?
            } else {
                secrets::generate(&dir, &run_id, &identities, tls.then_some(names.as_slice()))?
            };
            write_file("router.json5", compose::router_config(args.lease_ms, security::router_settings(&deployment, &identities, tls)?)?)?;
            Some(secrets)
        }
    };
    write_file("results.json", serde_json::to_string_pretty(&ResultsSpec::of(&plan, &run))? + "\n")?;
    // Plain `docker compose` in the directory then finds the same project.
    write_file(".env", format!("COMPOSE_PROJECT_NAME={project}\n"))?;
    let results = ticks.is_some();
    let earlier = dir.join("results").join("summary.json");
    if earlier.is_file() {
        eprintln!("warning: {} holds the results of an earlier run; this run overwrites them when it finishes", earlier.display());
    }
    let user = container_user(&dir, results, locked.as_ref())?;
    let spec = ComposeSpec {
        project: &project,
        run: &run_id,
        image: &args.image,
        agents: n,
        host_port: (!args.no_port).then_some(args.port),
        bind: &args.bind,
        peer_routers: &args.peer_router,
        results,
        user,
        locked: locked.is_some(),
        tls: security.tls(),
    };
    let text = serde_json::to_string_pretty(&spec.to_value())? + "\n";
    std::fs::write(&file, text).with_context(|| format!("cannot write {}", file.display()))?;
    let how = match security {
        security::Security::Open => "OPEN (no credentials, no access control)".to_string(),
        security::Security::Locked { tls } => format!("a credential per container in {}{}", dir.join(secrets::SECRETS).display(), if tls { ", mutual TLS" } else { "" }),
    };
    println!("{}: {} agents, {} processes and the cli service, project {project}, {} {}, {how}", file.display(), n, n + 4, args.mode, ticks.map_or("until down".to_string(), |t| format!("{t} ticks")));
    security.warn_if_open(&format!("the router's port {}:{}", args.bind, args.port));
    println!("  cotrack deploy up {}    (image {}: deploy/build-image.sh builds it offline)", file.display(), args.image);
    Ok(())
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
        std::os::unix::fs::chown(&path, Some(IMAGE_UID), Some(IMAGE_UID)).with_context(|| format!("cannot give {} to uid {IMAGE_UID}", path.display()))?;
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
    pub port: Option<u16>,
    /// The host address the router's port is published on.
    pub bind: String,
    pub image: String,
    /// Credentials and access control (false: written with --open).
    pub locked: bool,
    pub tls: bool,
}

impl Written {
    pub fn load(path: &Path) -> Result<Written> {
        let file = if path.is_dir() { path.join("compose.yaml") } else { path.to_path_buf() };
        let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {} (write one with cotrack deploy compose)", file.display()))?;
        let value: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{} was not written by cotrack deploy compose", file.display()))?;
        let meta = &value["x-cotrack"];
        let (Some(run), Some(project), Some(agents)) = (meta["run"].as_str(), meta["project"].as_str(), meta["agents"].as_u64()) else {
            bail!("{}: no x-cotrack section (run, project, agents); write it with cotrack deploy compose", file.display());
        };
        let dir = file.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        Ok(Written {
            file: file.clone(),
            dir,
            run: run.to_string(),
            project: project.to_string(),
            agents: agents as u32,
            port: meta["router_port"].as_u64().and_then(|p| u16::try_from(p).ok()),
            bind: meta["router_bind"].as_str().unwrap_or("127.0.0.1").to_string(),
            image: value["services"]["router"]["image"].as_str().unwrap_or("cotrack:local").to_string(),
            locked: meta["locked"].as_bool().unwrap_or(false),
            tls: meta["tls"].as_bool().unwrap_or(false),
        })
    }

    /// The given file, else the one of the deployment that is up.
    fn find(path: Option<&Path>) -> Result<Written> {
        match path {
            Some(p) => Written::load(p),
            None => match live::load_state().context("no deployment named, and none is up: pass its directory (cotrack deploy compose writes one)")?.compose {
                Some(file) => Written::load(&file),
                None => bail!("the network that is up was started by cotrack up, not deploy up: use cotrack down"),
            },
        }
    }

    /// Where this host reaches the router.
    pub fn endpoint(&self) -> Option<String> {
        let host = if self.bind == "0.0.0.0" { "127.0.0.1" } else { self.bind.as_str() };
        let scheme = if self.tls { "tls" } else { "tcp" };
        self.port.map(|p| format!("{scheme}/{host}:{p}"))
    }

    /// The CLI's credential file of this deployment (none if it was written with --open).
    pub fn credentials(&self) -> Option<PathBuf> {
        self.locked.then(|| RunSecrets::of(&self.dir, self.tls).credential(Identity::Cli))
    }

    /// Runs the compose tool on this deployment, its output going to ours.
    pub fn compose(&self, args: &[String]) -> Result<()> {
        let mut command = compose_tool()?;
        command.arg("--project-name").arg(&self.project).arg("--project-directory").arg(&self.dir).arg("--file").arg(&self.file).args(args);
        let status = command.status().context("running the compose tool")?;
        if !status.success() {
            bail!("{:?} {} failed: {status}", command.get_program(), args.join(" "));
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
        let works = Command::new(program).args(rest).arg("version").stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status().is_ok_and(|s| s.success());
        if works {
            let mut command = Command::new(program);
            command.args(rest);
            return Ok(command);
        }
    }
    bail!("no compose tool found: install docker-compose or the docker compose plugin (or set COTRACK_COMPOSE)")
}

fn up(w: &Written, services: &[String]) -> Result<()> {
    if let Ok(state) = live::load_state() {
        if state.compose.as_deref() != Some(w.file.as_path()) && state.pids.iter().any(|(_, pid)| crate::launch::alive(*pid)) {
            bail!("a network is already up (run {}); cotrack down first, or set COTRACK_STATE for another", state.run);
        }
    }
    // Offline, compose would try to pull a missing image and fail with a registry error.
    let image_present = Command::new("docker").args(["image", "inspect", &w.image]).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status();
    match image_present {
        Ok(s) if s.success() => {}
        Ok(_) => bail!("image {} not found: build it with deploy/build-image.sh {} (offline) or docker build -f deploy/Dockerfile -t {} .", w.image, w.image, w.image),
        Err(e) => bail!("cannot run docker ({e}): is the Docker engine installed?"),
    }
    let mut args = vec!["up".to_string(), "--detach".into(), "--no-build".into()];
    args.extend(services.iter().cloned());
    w.compose(&args)?;
    if let Some(endpoint) = w.endpoint() {
        let state = UpState { run: w.run.clone(), endpoint, dir: w.dir.clone(), agents: w.agents, pids: Vec::new(), compose: Some(w.file.clone()), credentials: w.credentials() };
        std::fs::write(live::state_path(), serde_json::to_string_pretty(&state)?)?;
    }
    println!("deployment {} is up: {} agent containers (project {})", w.run, w.agents, w.project);
    println!("  cotrack status | cotrack attack start --agents 1,2 --level high | cotrack deploy logs | cotrack deploy down");
    println!("  inside the network: docker compose run --rm cli status (the CLI's credential, nobody else's)");
    println!("  results (lockstep): {}", w.dir.join("results").display());
    Ok(())
}

pub fn down(w: &Written) -> Result<()> {
    w.compose(&["down".into(), "--volumes".into(), "--remove-orphans".into(), "--timeout".into(), "5".into()])?;
    if live::load_state().is_ok_and(|s| s.compose.as_deref() == Some(w.file.as_path())) {
        let _ = std::fs::remove_file(live::state_path());
    }
    println!("deployment {} is down", w.run);
    Ok(())
}
