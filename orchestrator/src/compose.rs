//! The compose file of a deployment: one container per process (a router, the target-sim, the
//! attacker, a collector and N agents) on a private network of the project's own, every one a
//! zenoh client of the router by service name with multicast scouting off. Written as JSON,
//! which is YAML: Compose Specification, no `version:` key.

use serde_json::{json, Map, Value};

/// The router's port inside the network (and, by default, on the host's loopback).
pub const ROUTER_PORT: u16 = 7447;
/// Where the deployment's files are inside every container.
pub const ETC: &str = "/etc/cotrack";
/// Where the collector writes its results inside its container.
pub const RESULTS: &str = "/var/lib/cotrack/results";

/// The zenoh settings every process of a compose deployment reads (`zenoh.json5`).
/// The lease is short so that a partitioned or killed agent is declared gone within seconds
/// instead of zenoh's default 10 s, during which a lockstep network would wait for it.
pub fn zenoh_config(lease_ms: u64) -> String {
    let value = json!({
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false }, "delay": 0 },
        "transport": { "link": { "tx": { "lease": lease_ms, "keep_alive": 4 } } },
        // A client cut off from the router retries at most a second apart (zenoh: 4 s), so a
        // healed partition is noticed within about a second.
        "connect": { "retry": { "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2 } },
    });
    format!(
        "// zenoh settings of every cotrack process of this deployment (client or router).\n\
         // Multicast scouting stays off: every process connects to the router by name.\n{}\n",
        serde_json::to_string_pretty(&value).unwrap_or_default()
    )
}

pub struct ComposeSpec<'a> {
    /// The compose project name (also the network's name prefix).
    pub project: &'a str,
    pub run: &'a str,
    pub image: &'a str,
    pub agents: u32,
    /// Publish the router on the host at this port, for `cotrack status|attack` and for
    /// agents and routers elsewhere.
    pub host_port: Option<u16>,
    /// The host address the port is published on (127.0.0.1 keeps it to this host).
    pub bind: &'a str,
    /// Other routers this one connects to (a deployment spread over several hosts).
    pub peer_routers: &'a [String],
    /// The collector writes results (a deployment with a fixed number of ticks).
    pub results: bool,
    /// The collector's user (uid:gid), so its results belong to whoever deployed.
    pub collector_user: Option<String>,
}

fn strings(items: &[&str]) -> Value {
    Value::Array(items.iter().map(|s| Value::String((*s).to_string())).collect())
}

impl ComposeSpec<'_> {
    fn router_endpoint(&self) -> String {
        format!("tcp/router:{ROUTER_PORT}")
    }

    fn labels(&self, role: &str) -> Value {
        json!({ "project": "cotrack", "cotrack.run": self.run, "cotrack.role": role })
    }

    /// A service of one cotrack process: its program, its own flags, its healthcheck flags.
    fn process(&self, role: &str, program: &str, own: &[String], health: &[&str], restart: &str) -> Value {
        let deployment = format!("{ETC}/deployment.json");
        let zenoh = format!("{ETC}/zenoh.json5");
        let endpoint = self.router_endpoint();
        let mut command: Vec<String> = own.to_vec();
        command.extend(["--deployment".into(), deployment.clone(), "--config".into(), zenoh.clone(), "--connect".into(), endpoint.clone()]);
        let mut check = vec!["CMD", "cotrack", "health", "--role"];
        check.extend_from_slice(health);
        check.extend(["--deployment", &deployment, "--config", &zenoh, "--connect", &endpoint]);
        json!({
            "image": self.image,
            "entrypoint": [program],
            "command": command,
            "init": true,
            "restart": restart,
            "networks": ["cotrack"],
            "labels": self.labels(role),
            "environment": self.environment(),
            "volumes": ["./deployment.json:/etc/cotrack/deployment.json:ro", "./zenoh.json5:/etc/cotrack/zenoh.json5:ro"],
            "depends_on": { "router": { "condition": "service_healthy" } },
            // Cut off from the network, a lookup of `router` hangs for glibc's 5 s by default
            // and holds up the reconnection after the partition heals (5.5 s measured; 1 s with this).
            "dns_opt": ["timeout:1", "attempts:2"],
            "healthcheck": { "test": strings(&check), "interval": "10s", "timeout": "5s", "retries": 3, "start_period": "20s" },
        })
    }

    /// Lets `docker compose exec <service> cotrack status` (and `attack`) find the run.
    fn environment(&self) -> Value {
        json!({ "COTRACK_RUN": self.run, "COTRACK_CONNECT": self.router_endpoint(), "COTRACK_LOG": "info" })
    }

    pub fn to_value(&self) -> Value {
        let mut services = Map::new();
        let zenoh = format!("{ETC}/zenoh.json5");
        let listen = format!("tcp/0.0.0.0:{ROUTER_PORT}");
        let local = format!("tcp/127.0.0.1:{ROUTER_PORT}");
        let mut router_command = vec!["router".to_string(), "--config".into(), zenoh.clone(), "--listen".into(), listen];
        for peer in self.peer_routers {
            router_command.extend(["--connect".into(), peer.clone()]);
        }
        let mut router = json!({
            "image": self.image,
            "entrypoint": ["cotrack"],
            "command": router_command,
            "init": true,
            "restart": "unless-stopped",
            "networks": ["cotrack"],
            "labels": self.labels("router"),
            "environment": self.environment(),
            "volumes": ["./zenoh.json5:/etc/cotrack/zenoh.json5:ro"],
            "healthcheck": {
                "test": ["CMD", "cotrack", "health", "--role", "router", "--config", zenoh, "--connect", local],
                "interval": "2s", "timeout": "5s", "retries": 5, "start_period": "10s",
            },
        });
        if let Some(port) = self.host_port {
            router["ports"] = json!([format!("{}:{port}:{ROUTER_PORT}", self.bind)]);
        }
        services.insert("router".into(), router);
        services.insert("target-sim".into(), self.process("target-sim", "cotrack-target-sim", &[], &["target-sim"], "on-failure"));
        services.insert("attacker".into(), self.process("attacker", "cotrack-attacker", &[], &["attacker"], "on-failure"));
        let mut collect = vec!["collect".to_string()];
        if self.results {
            collect.extend(["--results".into(), RESULTS.into(), "--spec".into(), format!("{ETC}/results.json")]);
        }
        // A collector restarted half-way would write results missing the ticks before it.
        let mut collector = self.process("collector", "cotrack", &collect, &["collector"], if self.results { "no" } else { "on-failure" });
        if self.results {
            if let Some(volumes) = collector["volumes"].as_array_mut() {
                volumes.push(json!("./results.json:/etc/cotrack/results.json:ro"));
                volumes.push(json!(format!("./results:{RESULTS}")));
            }
            if let Some(user) = &self.collector_user {
                collector["user"] = json!(user);
            }
        }
        services.insert("collector".into(), collector);
        for i in 0..self.agents {
            let id = i.to_string();
            services.insert(format!("agent-{i}"), self.process("agent", "cotrack-agent", &["--id".into(), id.clone()], &["agent", "--id", &id], "on-failure"));
        }
        json!({
            "x-cotrack": { "run": self.run, "project": self.project, "agents": self.agents, "router_port": self.host_port, "router_bind": self.bind },
            "services": services,
            "networks": {
                "cotrack": { "name": format!("{}-net", self.project), "driver": "bridge", "labels": { "project": "cotrack", "cotrack.run": self.run } }
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ComposeSpec<'static> {
        ComposeSpec { project: "cotrack-t", run: "t", image: "cotrack:local", agents: 3, host_port: Some(7447), bind: "127.0.0.1", peer_routers: &[], results: true, collector_user: None }
    }

    #[test]
    fn one_service_per_process_each_a_client_of_the_router_by_name() {
        let v = spec().to_value();
        assert!(v.get("version").is_none(), "Compose Specification: no version key");
        let services = v["services"].as_object().expect("services");
        let names: Vec<&str> = services.keys().map(String::as_str).collect();
        for name in ["router", "target-sim", "attacker", "collector", "agent-0", "agent-1", "agent-2"] {
            assert!(names.contains(&name), "{name} missing from {names:?}");
        }
        assert_eq!(services.len(), 7);
        for (name, s) in services {
            assert_eq!(s["networks"], json!(["cotrack"]), "{name}");
            assert_eq!(s["labels"]["project"], "cotrack", "{name}");
            assert!(s["healthcheck"]["test"][0] == "CMD", "{name} has a healthcheck");
            assert!(s["restart"].is_string(), "{name} has a restart policy");
            if name != "router" {
                assert_eq!(s["dns_opt"], json!(["timeout:1", "attempts:2"]), "{name} does not hang on a lookup when cut off");
            }
            let command: Vec<&str> = s["command"].as_array().expect("command").iter().filter_map(Value::as_str).collect();
            assert!(command.windows(2).any(|w| w == ["--config", "/etc/cotrack/zenoh.json5"]), "{name} reads the zenoh settings");
            if name != "router" {
                assert!(command.windows(2).any(|w| w == ["--connect", "tcp/router:7447"]), "{name}: {command:?}");
                assert_eq!(s["depends_on"]["router"]["condition"], "service_healthy");
            }
        }
        assert_eq!(services["agent-2"]["command"][1], "2");
        assert_eq!(v["networks"]["cotrack"]["name"], "cotrack-t-net");
        assert_eq!(services["router"]["ports"], json!(["127.0.0.1:7447:7447"]));
    }

    #[test]
    fn a_router_of_a_deployment_over_several_hosts_connects_to_the_others() {
        let peers = ["tcp/10.0.0.1:7447".to_string()];
        let mut s = spec();
        s.peer_routers = &peers;
        s.bind = "0.0.0.0";
        let v = s.to_value();
        let command: Vec<&str> = v["services"]["router"]["command"].as_array().expect("command").iter().filter_map(Value::as_str).collect();
        assert!(command.windows(2).any(|w| w == ["--connect", "tcp/10.0.0.1:7447"]), "{command:?}");
        assert_eq!(v["services"]["router"]["ports"], json!(["0.0.0.0:7447:7447"]));
    }

    #[test]
    fn the_zenoh_settings_turn_multicast_off_and_shorten_the_lease() {
        let text = zenoh_config(3000);
        let body: String = text.lines().filter(|l| !l.starts_with("//")).collect::<Vec<_>>().join("\n");
        let v: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(v["scouting"]["multicast"]["enabled"], false);
        assert_eq!(v["transport"]["link"]["tx"]["lease"], 3000);
        assert_eq!(v["connect"]["retry"]["period_max_ms"], 1000);
        let mut config = zenoh::Config::from_json5(&text).expect("zenoh reads it");
        assert!(config.insert_json5("mode", "\"client\"").is_ok());
    }

    #[test]
    fn only_a_results_collector_mounts_the_results_directory() {
        let mut s = spec();
        let v = s.to_value();
        assert_eq!(v["services"]["collector"]["restart"], "no");
        assert!(v["services"]["collector"]["volumes"].as_array().expect("volumes").iter().any(|m| m.as_str().is_some_and(|m| m.ends_with(RESULTS))));
        s.results = false;
        let v = s.to_value();
        assert_eq!(v["services"]["collector"]["volumes"].as_array().expect("volumes").len(), 2);
        assert_eq!(v["services"]["collector"]["command"], json!(["collect", "--deployment", "/etc/cotrack/deployment.json", "--config", "/etc/cotrack/zenoh.json5", "--connect", "tcp/router:7447"]));
    }
}
