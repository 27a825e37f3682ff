//! Running `docker stack` on a stack written by `cotrack deploy swarm`: deploy it from a manager
//! (after checking the engine is one and that every node group has a node), remove it and wait
//! until its containers and network are gone, its services' logs, its tasks.

use crate::project::Written;
use anyhow::{bail, Context, Result};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn docker(args: &[&str]) -> Result<String> {
    let out = Command::new("docker")
        .args(args)
        .stderr(Stdio::piped())
        .output()
        .context("cannot run docker: is the Docker engine installed?")?;
    if !out.status.success() {
        bail!("docker {} failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Runs docker with its output going to ours.
fn docker_shown(args: &[&str]) -> Result<()> {
    let status =
        Command::new("docker").args(args).status().context("cannot run docker: is the Docker engine installed?")?;
    if !status.success() {
        return Err(cotrack_runtime::failure(format!("docker {} failed: {status}", args.join(" "))));
    }
    Ok(())
}

/// Refuses, saying what to do, an engine that is not a manager of an active swarm.
fn require_manager() -> Result<()> {
    let state = docker(&["info", "--format", "{{.Swarm.LocalNodeState}} {{.Swarm.ControlAvailable}}"])?;
    match state.split_whitespace().collect::<Vec<_>>().as_slice() {
        ["active", "true"] => Ok(()),
        ["active", _] => bail!("this Docker engine is a swarm worker: deploy the stack from a manager (docker node ls there)"),
        [other, ..] => bail!("this Docker engine is not in a swarm (state {other}): docker swarm init --advertise-addr ADDRESS on the first machine, docker swarm join on the others (docs/src/deployment.md, Docker Swarm)"),
        [] => bail!("docker info said nothing of a swarm"),
    }
}

/// The node labels of every node of the swarm, one JSON object per node.
fn node_labels() -> Result<Vec<serde_json::Value>> {
    let ids = docker(&["node", "ls", "--quiet"])?;
    let ids: Vec<&str> = ids.split_whitespace().collect();
    let mut args = vec!["node", "inspect", "--format", "{{json .Spec.Labels}}"];
    args.extend(&ids);
    let text = docker(&args)?;
    Ok(text.lines().map(|l| serde_json::from_str(l).unwrap_or(serde_json::Value::Null)).collect())
}

/// The groups (of `groups`) that no node is labelled for: their containers would never start.
fn unplaced_groups(groups: u32) -> Result<Vec<u32>> {
    let labels = node_labels()?;
    Ok((0..groups).filter(|g| !labels.iter().any(|l| l[crate::swarm::group_label(*g)] == "true")).collect())
}

/// `docker stack deploy` of the deployment (with the image already on the node, as no registry
/// serves it: `--resolve-image never`).
pub fn up(w: &Written, services: &[String]) -> Result<()> {
    if !services.is_empty() {
        bail!("--services is for compose deployments: a stack is deployed whole (place its agents with deploy swarm --node-groups and node labels)");
    }
    require_manager()?;
    crate::project::require_image(&w.image)?;
    let groups = w.groups;
    let missing = unplaced_groups(groups)?;
    if !missing.is_empty() {
        let labels: Vec<String> =
            missing.iter().map(|g| format!("--label-add {}=true", crate::swarm::group_label(*g))).collect();
        bail!("no node of the swarm is labelled for agent group(s) {missing:?} of {groups}: their containers would wait forever; label nodes first, e.g. docker node update {} NODE (several groups may share a node)", labels.join(" "));
    }
    let file = w.file.to_str().context("the stack file's path is not UTF-8")?;
    docker_shown(&[
        "stack",
        "deploy",
        "--compose-file",
        file,
        "--resolve-image",
        "never",
        "--prune",
        "--detach=true",
        &w.project,
    ])
}

/// Containers and networks of the stack that are still there.
fn leftovers(project: &str) -> Result<usize> {
    let label = format!("label=com.docker.stack.namespace={project}");
    let containers = docker(&["ps", "--all", "--quiet", "--filter", &label])?;
    let networks = docker(&["network", "ls", "--quiet", "--filter", &label])?;
    Ok(containers.split_whitespace().count() + networks.split_whitespace().count())
}

/// `docker stack rm`, then waits (at most a minute) until its containers and its network are
/// gone: swarm removes them in the background, and a stack deployed again meanwhile would find
/// the old network.
pub fn down(w: &Written) -> Result<()> {
    docker_shown(&["stack", "rm", &w.project])?;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let left = leftovers(&w.project)?;
        if left == 0 {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("stack {} removed, but {left} of its containers and networks are still there after 60 s (docker ps -a --filter label=com.docker.stack.namespace={})", w.project, w.project);
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// The stack's services (`router`, `agent-3`, ...), without the stack's prefix.
fn services(w: &Written) -> Result<Vec<String>> {
    let names = docker(&["stack", "services", "--format", "{{.Name}}", &w.project])?;
    let prefix = format!("{}_", w.project);
    Ok(names.lines().filter_map(|n| n.strip_prefix(&prefix)).map(String::from).collect())
}

/// `docker service logs` of these services (all when none is named); following, of one.
pub fn logs(w: &Written, follow: bool, tail: Option<u32>, named: &[String]) -> Result<()> {
    let chosen = if named.is_empty() { services(w)? } else { named.to_vec() };
    if follow && chosen.len() != 1 {
        bail!("--follow on a stack follows one service: name it with --services (e.g. --services collector)");
    }
    for service in chosen {
        let full = format!("{}_{service}", w.project);
        let tail = tail.map(|n| n.to_string());
        let mut args = vec!["service", "logs", "--no-task-ids"];
        if follow {
            args.push("--follow");
        }
        if let Some(n) = &tail {
            args.extend(["--tail", n]);
        }
        args.push(&full);
        docker_shown(&args)?;
    }
    Ok(())
}

/// The stack's tasks: which node runs each container, and its state.
pub fn ps(w: &Written) -> Result<()> {
    docker_shown(&["stack", "ps", "--format", "table {{.Name}}\t{{.Node}}\t{{.CurrentState}}\t{{.Error}}", &w.project])
}
