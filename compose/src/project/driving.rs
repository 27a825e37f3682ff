//! A written deployment found again and driven with the compose tool: `up`, `down`, `logs`,
//! `ps`, and the endpoints and credential the CLI reaches it with.

use super::*;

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
    /// Fed by sensors, with tick 1 this many seconds after `deploy up` starts it.
    pub sensor_start_after_up_s: Option<f64>,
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
            sensor_start_after_up_s: meta["sensor_start_after_up_s"].as_f64(),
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
    // Before the containers read it: they all count ticks from the start it holds.
    if let Some(after) = w.sensor_start_after_up_s {
        crate::sensor_start::start_at_up(&w.dir, after, !services.is_empty())?;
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
    match Deployment::load(&w.dir.join("deployment.json"))?.sensor_clock() {
        Some((start, _)) => {
            let ahead = start - crate::sensor_start::now_unix_s()?;
            println!(
                "  ranges from sensors: tick 1 begins at Unix time {start:.3} ({}); each sensor publishes on \
                 cotrack/{}/range/<i> with secrets/sensor-<i>.json, e.g. python3 examples/sensor.py ranges.csv",
                if ahead >= 0.0 { format!("in {ahead:.1} s") } else { format!("{:.1} s ago", -ahead) },
                w.run
            );
        }
        None => println!("  results (lockstep): {}", w.dir.join("results").display()),
    }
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
