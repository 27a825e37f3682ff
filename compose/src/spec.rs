//! The compose file of a deployment: one container per process (the routers, the target-sim,
//! the attacker, a collector and N agents) on a private network of the project's own, every one
//! a zenoh client of every router by service name (`router-0`, `router-1`, ...), so that it
//! fails over when its router dies, with multicast scouting off. The routers mesh with each
//! other on [`MESH_PORT`], over mutual TLS when locked down (they know each other by
//! certificate only), each with its own identity. Written as JSON,
//! which is YAML: Compose Specification, no `version:` key. Locked down, each container mounts
//! its own credential file read-only at [`CREDENTIAL`] and nothing of anyone else's; the
//! environment names only paths. A `cli` service (profile `cli`, never started by `up`) holds
//! the CLI's credential for `docker compose run --rm cli status|attack|down` inside the network.
//! With [`ComposeSpec::swarm`], the same services as a Docker Swarm stack ([`crate::swarm`]).

use crate::swarm::{self, Swarm};
use cotrack_net::access::Identity;
use serde_json::{json, Map, Value};

/// The routers' port for clients inside the network (and router k's, plus k, on the host's
/// loopback by default).
pub const ROUTER_PORT: u16 = 7447;
/// The port on which the routers of a deployment link to each other (inside the network only).
pub const MESH_PORT: u16 = 7448;
/// Where the deployment's files are inside every container.
pub const ETC: &str = "/etc/cotrack";
/// Where the collector writes its results inside its container.
pub const RESULTS: &str = "/var/lib/cotrack/results";
/// The live recording of `--record`, in the results directory.
pub const RECORDING: &str = "recording.mcap";
/// Where each container finds its own credential file.
pub const CREDENTIAL: &str = "/run/secrets/cotrack.json";
/// The collector's second credential, the wire recorder's (`--record-wire`).
pub const RECORDER_CREDENTIAL: &str = "/run/secrets/cotrack-recorder.json";
/// Where an agent host's container finds its agents' credential files (`agent-<id>.json`).
pub const HOST_CREDENTIALS: &str = "/run/secrets/agents";
/// Where the router finds its dictionary (beside its credential, which names it relatively).
pub const DICTIONARY: &str = "/run/secrets/router.dict";

pub use cotrack_net::settings::{router_config, zenoh_config, zenoh_settings};

pub struct ComposeSpec<'a> {
    /// The compose project name (also the network's name prefix).
    pub project: &'a str,
    pub run: &'a str,
    pub image: &'a str,
    pub agents: u32,
    /// How many routers, meshed (services `router-0` ... `router-<n-1>`).
    pub routers: u32,
    /// Publish router 0 on the host at this port (router k at the k-th after it), for `cotrack status|attack` and for
    /// agents and routers elsewhere.
    pub host_port: Option<u16>,
    /// The host address the port is published on (127.0.0.1 keeps it to this host).
    pub bind: &'a str,
    /// Other routers these connect to (a deployment spread over several hosts).
    pub peer_routers: &'a [String],
    /// The collector writes results (a deployment with a fixed number of ticks).
    pub results: bool,
    /// The agents take their ranges from sensors outside the deployment: no target-sim.
    pub sensors: bool,
    /// `deploy up` sets tick 1's start this many seconds after it starts the deployment.
    pub sensor_start_after_up_s: Option<f64>,
    /// The collector records every tick to `results/recording.mcap`.
    pub record: bool,
    /// And the wire, as the run's recorder (`record` too).
    pub record_wire: bool,
    /// The user (uid:gid) every container runs as, so that the credentials and results of
    /// whoever deployed are theirs (`None`: the image's own user, 10001).
    pub user: Option<String>,
    /// Credentials and access control (false: `--open`).
    pub locked: bool,
    /// Mutual TLS to the router.
    pub tls: bool,
    /// The agents of each agent-host container (`agent-host-<h>`); empty: one container per
    /// agent (`agent-<i>`).
    pub hosts: &'a [Vec<u32>],
    /// A Docker Swarm stack instead of a compose project (`crate::swarm`).
    pub swarm: Option<Swarm<'a>>,
}

/// Appends `item` to the list `service[key]`, making the list if need be.
fn push(service: &mut Value, key: &str, item: Value) {
    match service.get_mut(key).and_then(Value::as_array_mut) {
        Some(list) => list.push(item),
        None => service[key] = json!([item]),
    }
}

/// `0..=9,12` as `cotrack-agent --ids` reads it.
fn ids_text(ids: &[u32]) -> String {
    cotrack_net::agent_ids::AgentIds::new(ids.to_vec()).map_or_else(|_| String::new(), |a| a.to_string())
}

impl ComposeSpec<'_> {
    fn scheme(&self) -> &'static str {
        if self.tls {
            "tls"
        } else {
            "tcp"
        }
    }

    /// The service of router `k`.
    pub fn router_service(k: u32) -> String {
        format!("router-{k}")
    }

    /// Every router's endpoint for clients, by service name: a client fails over among them.
    fn router_endpoints(&self) -> Vec<String> {
        (0..self.routers.max(1))
            .map(|k| format!("{}/{}:{ROUTER_PORT}", self.scheme(), Self::router_service(k)))
            .collect()
    }

    /// `--connect` for every router.
    fn connect_flags(&self) -> Vec<String> {
        self.router_endpoints().into_iter().flat_map(|e| ["--connect".to_string(), e]).collect()
    }

    /// Gives `service` one secret file of the deployment's (`secrets/<file>`) at `target`,
    /// read-only: a bind mount in compose, a swarm secret in a stack.
    fn mount_secret(&self, service: &mut Value, file: &str, target: &str) {
        match &self.swarm {
            None => push(service, "volumes", json!(format!("./secrets/{file}:{target}:ro"))),
            Some(_) => push(service, "secrets", swarm::secret(file, target, self.user.as_deref())),
        }
    }

    /// Gives `service` one of the deployment's files (`deployment.json`, ...) at `target`,
    /// read-only: a bind mount in compose, a swarm config in a stack (any node can run it).
    fn mount_file(&self, service: &mut Value, file: &str, target: &str) {
        match &self.swarm {
            None => push(service, "volumes", json!(format!("./{file}:{target}:ro"))),
            Some(_) => push(service, "configs", swarm::config(file, target)),
        }
    }

    /// The identity's own credential file (`secrets/<name>.json`), when locked down.
    fn mount_credential(&self, service: &mut Value, name: &str) {
        if self.locked {
            self.mount_secret(service, &format!("{name}.json"), CREDENTIAL);
        }
    }

    fn credential_flags(&self) -> Vec<String> {
        if self.locked {
            vec!["--credentials".into(), CREDENTIAL.into()]
        } else {
            Vec::new()
        }
    }

    /// Settings every service has.
    fn common(&self, role: &str, entrypoint: &str, command: Vec<String>, restart: &str) -> Value {
        let mut service = json!({
            "image": self.image,
            "entrypoint": [entrypoint],
            "command": command,
            "init": true,
            "networks": ["cotrack"],
            "labels": self.labels(role),
            "environment": self.environment(),
            "volumes": [],
        });
        match &self.swarm {
            None => service["restart"] = json!(restart),
            Some(_) => {
                service["deploy"] =
                    json!({ "restart_policy": swarm::restart_policy(restart), "labels": self.labels(role) })
            }
        }
        if let Some(user) = &self.user {
            service["user"] = json!(user);
        }
        service
    }

    fn labels(&self, role: &str) -> Value {
        json!({ "project": "cotrack", "cotrack.run": self.run, "cotrack.role": role })
    }

    /// A service of one cotrack process: its identity (credential name), program, own flags
    /// and healthcheck flags.
    fn process(
        &self,
        identity: &str,
        role: &str,
        program: &str,
        own: &[String],
        health: &[&str],
        restart: &str,
    ) -> Value {
        let deployment = format!("{ETC}/deployment.json");
        let zenoh = format!("{ETC}/zenoh.json5");
        let mut command: Vec<String> = own.to_vec();
        command.extend(["--deployment".into(), deployment.clone(), "--config".into(), zenoh.clone()]);
        command.extend(self.connect_flags());
        command.extend(self.credential_flags());
        if self.swarm.is_some() {
            command.extend(["--cfg".into(), swarm::WAIT_FOR_THE_ROUTER.into()]);
        }
        let mut check: Vec<String> = ["CMD", "cotrack", "health", "--role"].iter().map(|s| s.to_string()).collect();
        check.extend(health.iter().map(|s| s.to_string()));
        check.extend(["--deployment".into(), deployment, "--config".into(), zenoh]);
        check.extend(self.connect_flags());
        check.extend(self.credential_flags());
        let mut service = self.common(role, program, command, restart);
        self.mount_file(&mut service, "deployment.json", &format!("{ETC}/deployment.json"));
        self.mount_file(&mut service, "zenoh.json5", &format!("{ETC}/zenoh.json5"));
        if !identity.is_empty() {
            self.mount_credential(&mut service, identity);
        }
        // A swarm has no start order: there the zenoh settings wait for the router instead.
        if self.swarm.is_none() {
            let healthy: Map<String, Value> = (0..self.routers.max(1))
                .map(|k| (Self::router_service(k), json!({ "condition": "service_healthy" })))
                .collect();
            service["depends_on"] = Value::Object(healthy);
            // Cut off from the network, a lookup of a router hangs for glibc's 5 s by default
            // and holds up the reconnection after the partition heals (5.5 s measured; 1 s
            // with this). A stack has no such option.
            service["dns_opt"] = json!(["timeout:1", "attempts:2"]);
        }
        service["healthcheck"] =
            json!({ "test": check, "interval": "10s", "timeout": "5s", "retries": 3, "start_period": "20s" });
        service
    }

    /// An agent host's service: `--ids` its agents, each agent's credential (and none else)
    /// mounted in [`HOST_CREDENTIALS`], healthy while its first agent's token is there.
    fn host(&self, ids: &[u32]) -> Value {
        let list = ids_text(ids);
        let first = ids.first().copied().unwrap_or_default().to_string();
        let mut service = self.process(
            "",
            "agent",
            "cotrack-agent",
            &["--ids".into(), list],
            &["agent", "--id", &first],
            "on-failure",
        );
        if self.locked {
            let file = |id: &str| format!("{HOST_CREDENTIALS}/agent-{id}.json");
            let retarget = |list: &mut Value, to: String| {
                if let Some(items) = list.as_array_mut() {
                    if let Some(at) = items.iter().position(|v| v == CREDENTIAL) {
                        items[at] = json!(to);
                    }
                }
            };
            retarget(&mut service["command"], HOST_CREDENTIALS.to_string());
            retarget(&mut service["healthcheck"]["test"], file(&first));
            for id in ids {
                self.mount_secret(&mut service, &format!("agent-{id}.json"), &file(&id.to_string()));
            }
        }
        service
    }

    /// Lets `docker compose run --rm cli status` (and `attack`) find the run; names the
    /// credential's path, never its content.
    fn environment(&self) -> Value {
        let mut env = json!({ "COTRACK_RUN": self.run, "COTRACK_CONNECT": self.router_endpoints().join(","), "COTRACK_LOG": "info" });
        if self.locked {
            env["COTRACK_CREDENTIALS"] = json!(CREDENTIAL);
        }
        env
    }

    /// Router `k`'s service: it listens for clients on [`ROUTER_PORT`] and for the other
    /// routers on [`MESH_PORT`], and dials the mesh port of each router before it (one link per
    /// pair, re-dialled by whichever comes back from a restart) and every peer router.
    fn router(&self, k: u32) -> Value {
        // A locked-down router reads its own file: the shared settings plus access control.
        let config_name = if self.locked { "router.json5" } else { "zenoh.json5" };
        let config_file = format!("{ETC}/{config_name}");
        let listen = format!("{}/0.0.0.0:{ROUTER_PORT}", self.scheme());
        let local = format!("{}/127.0.0.1:{ROUTER_PORT}", self.scheme());
        let mut command = vec!["router".to_string(), "--config".into(), config_file.clone(), "--listen".into(), listen];
        if self.routers > 1 {
            let mesh = if self.locked { "tls" } else { "tcp" };
            command.extend(["--listen".into(), format!("{mesh}/0.0.0.0:{MESH_PORT}")]);
            for earlier in 0..k {
                command.extend(["--connect".into(), format!("{mesh}/{}:{MESH_PORT}", Self::router_service(earlier))]);
            }
        }
        for peer in self.peer_routers {
            command.extend(["--connect".into(), peer.clone()]);
        }
        command.extend(self.credential_flags());
        let mut router = self.common("router", "cotrack", command, "unless-stopped");
        self.mount_file(&mut router, config_name, &config_file);
        self.mount_credential(&mut router, &Identity::Router(k).name());
        if self.locked {
            self.mount_secret(&mut router, "router.dict", DICTIONARY);
        }
        let mut check: Vec<String> =
            ["CMD", "cotrack", "health", "--role", "router", "--config", &config_file, "--connect", &local]
                .iter()
                .map(|s| s.to_string())
                .collect();
        check.extend(self.credential_flags());
        router["healthcheck"] =
            json!({ "test": check, "interval": "2s", "timeout": "5s", "retries": 5, "start_period": "10s" });
        if let Some(port) = self.host_port {
            let port = port.saturating_add(k as u16);
            router["ports"] = match &self.swarm {
                None => json!([format!("{}:{port}:{ROUTER_PORT}", self.bind)]),
                Some(_) => swarm::published(port, ROUTER_PORT),
            };
        }
        router
    }

    pub fn to_value(&self) -> Value {
        let mut services = Map::new();
        for k in 0..self.routers.max(1) {
            services.insert(Self::router_service(k), self.router(k));
        }
        if !self.sensors {
            services.insert(
                "target-sim".into(),
                self.process("target-sim", "target-sim", "cotrack-target-sim", &[], &["target-sim"], "on-failure"),
            );
        }
        services.insert(
            "attacker".into(),
            self.process("attacker", "attacker", "cotrack-attacker", &[], &["attacker"], "on-failure"),
        );
        let mut collect = vec!["collect".to_string()];
        if self.results {
            collect.extend(["--results".into(), RESULTS.into(), "--spec".into(), format!("{ETC}/results.json")]);
        }
        if self.record {
            collect.extend(["--record".into(), format!("{RESULTS}/{RECORDING}")]);
        }
        if self.record_wire {
            collect.push("--record-wire".into());
            if self.locked {
                collect.extend(["--recorder-credentials".into(), RECORDER_CREDENTIAL.into()]);
            }
        }
        // A collector restarted half-way would write results missing the ticks before it.
        let mut collector = self.process(
            "collector",
            "collector",
            "cotrack",
            &collect,
            &["collector"],
            if self.results { "no" } else { "on-failure" },
        );
        if self.results {
            self.mount_file(&mut collector, "results.json", &format!("{ETC}/results.json"));
        }
        if self.results || self.record {
            push(&mut collector, "volumes", json!(format!("./results:{RESULTS}")));
        }
        if self.record_wire && self.locked {
            self.mount_secret(&mut collector, &format!("{}.json", Identity::Recorder.name()), RECORDER_CREDENTIAL);
        }
        services.insert("collector".into(), collector);
        let mut agent_containers: Vec<(String, Value)> = Vec::new();
        if self.hosts.is_empty() {
            for i in 0..self.agents {
                let id = i.to_string();
                let name = format!("agent-{i}");
                agent_containers.push((
                    name.clone(),
                    self.process(
                        &name,
                        "agent",
                        "cotrack-agent",
                        &["--id".into(), id.clone()],
                        &["agent", "--id", &id],
                        "on-failure",
                    ),
                ));
            }
        }
        for (h, ids) in self.hosts.iter().enumerate() {
            agent_containers.push((format!("agent-host-{h}"), self.host(ids)));
        }
        for (c, (name, mut service)) in agent_containers.into_iter().enumerate() {
            if let Some(group) = self.swarm.as_ref().and_then(|s| s.groups.get(c)) {
                swarm::constrain(&mut service, &swarm::group_constraint(*group));
            }
            services.insert(name, service);
        }
        let network_labels = json!({ "project": "cotrack", "cotrack.run": self.run });
        let mut meta = json!({ "run": self.run, "project": self.project, "agents": self.agents, "routers": self.routers.max(1), "router_port": self.host_port, "router_bind": self.bind, "locked": self.locked, "tls": self.tls });
        if let Some(after) = self.sensor_start_after_up_s {
            meta["sensor_start_after_up_s"] = json!(after);
        }
        if let Some(placement) = &self.swarm {
            return swarm::stack(services, placement, meta, network_labels, &format!("{}-net", self.project));
        }
        // The CLI inside the network, with the CLI's credential: `docker compose run --rm cli status`.
        let mut cli = self.common("cli", "cotrack", vec!["status".into()], "no");
        self.mount_credential(&mut cli, "cli");
        cli["profiles"] = json!(["cli"]);
        services.insert("cli".into(), cli);
        json!({
            "x-cotrack": meta,
            "services": services,
            "networks": {
                "cotrack": { "name": format!("{}-net", self.project), "driver": "bridge", "labels": network_labels }
            },
        })
    }
}

#[cfg(test)]
mod tests;
