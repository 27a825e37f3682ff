//! The same deployment as a Docker Swarm stack (`docker stack deploy`): what compose bind-mounts
//! becomes swarm objects any node can receive (each credential a swarm secret, mounted 0400 for
//! the container's user in its own container only; the deployment's files swarm configs), the
//! network an overlay across the nodes, restart policies under `deploy`, and placement: the
//! router and the collector on a manager (the router's port and the results directory are
//! there), the agents' containers spread over node groups that the operator assigns with node
//! labels (`docker node update --label-add cotrack-group-0=true NODE`). A node may carry several
//! groups' labels, so one machine can stand in for several.

use serde_json::{json, Map, Value};

/// How a stack places its agents' containers.
#[derive(Clone, Debug, Default)]
pub struct Swarm<'a> {
    /// The node group of each agent container, in order (`agent-<i>`, or `agent-host-<h>`);
    /// empty: no constraint, swarm's scheduler spreads them over the nodes itself.
    pub groups: &'a [u32],
}

/// The node label of a group.
pub fn group_label(group: u32) -> String {
    format!("cotrack-group-{group}")
}

/// The placement constraint that keeps a container on a node labelled for its group.
pub fn group_constraint(group: u32) -> String {
    format!("node.labels.{} == true", group_label(group))
}

/// Where the router and the collector run: a manager, where the stack was deployed from, so
/// that the router's port is on the host the CLI runs on and the results land in the
/// deployment's directory there.
pub const ON_A_MANAGER: &str = "node.role == manager";

/// Client processes wait for the router however long it takes: a swarm starts services in no
/// order, and a collector that gave up before the router was up would leave a run without
/// results (it is not restarted, lest it write results missing the ticks before it).
pub const WAIT_FOR_THE_ROUTER: &str = "connect/timeout_ms:{ router: -1, peer: -1, client: -1 }";

/// The name of a swarm object made from one of the deployment's files (`agent-3.json` ->
/// `agent-3-json`): object names allow no other dot-separated file names unambiguously.
pub fn object_name(file: &str) -> String {
    file.replace('.', "-")
}

/// The image's own user, when the containers run as it.
const IMAGE_UID: &str = "10001";

/// A secret reference: the file `secrets/<file>` at `target`, readable only by `user`
/// (`uid:gid`), which the credential loader insists on (mode 0400).
pub fn secret(file: &str, target: &str, user: Option<&str>) -> Value {
    let (uid, gid) = user.and_then(|u| u.split_once(':')).unwrap_or((IMAGE_UID, IMAGE_UID));
    json!({ "source": object_name(file), "target": target, "uid": uid, "gid": gid, "mode": 0o400 })
}

/// A config reference: one of the deployment's files at `target`, world-readable (no secret).
pub fn config(file: &str, target: &str) -> Value {
    json!({ "source": object_name(file), "target": target, "mode": 0o444 })
}

/// Compose's `restart` as a swarm restart policy. A swarm would restart a container that exits
/// 0 under `any`, so only the router, which runs until the stack is removed, gets it.
pub fn restart_policy(restart: &str) -> Value {
    match restart {
        "unless-stopped" | "always" => json!({ "condition": "any", "delay": "1s" }),
        "on-failure" => json!({ "condition": "on-failure", "delay": "2s" }),
        _ => json!({ "condition": "none" }),
    }
}

/// The router's port on the node it runs on. A swarm cannot bind one host address: `host` mode
/// binds every address of that node (`ingress` would open it on every node).
pub fn published(port: u16, target: u16) -> Value {
    json!([{ "target": target, "published": port, "protocol": "tcp", "mode": "host" }])
}

/// Adds a placement constraint to a service.
pub fn constrain(service: &mut Value, constraint: &str) {
    let placement = &mut service["deploy"]["placement"]["constraints"];
    match placement.as_array_mut() {
        Some(list) => list.push(json!(constraint)),
        None => *placement = json!([constraint]),
    }
}

/// The stack file: the services (already written for a swarm), their secrets and configs
/// declared from the deployment's files, the router and collector on a manager, and an
/// overlay network.
pub fn stack(
    mut services: Map<String, Value>,
    placement: &Swarm<'_>,
    mut meta: Value,
    network_labels: Value,
    network: &str,
) -> Value {
    let mut secrets = Map::new();
    let mut configs = Map::new();
    for (name, service) in services.iter_mut() {
        let router = name.starts_with("router-");
        if router || name == "collector" {
            constrain(service, ON_A_MANAGER);
        }
        // Clients reach the router at its task's own address: a virtual IP needs the kernel's
        // IPVS, which not every node has (here, connections to it found no route), and the
        // router is one task, so there is nothing to balance.
        if router {
            service["deploy"]["endpoint_mode"] = json!("dnsrr");
        }
        for (kind, declared, dir) in [("secrets", &mut secrets, "./secrets/"), ("configs", &mut configs, "./")] {
            for reference in service[kind].as_array().into_iter().flatten() {
                if let Some(source) = reference["source"].as_str() {
                    declared.insert(
                        source.to_string(),
                        json!({ "file": format!("{dir}{}", file_of(source)), "labels": network_labels }),
                    );
                }
            }
        }
    }
    meta["orchestrator"] = json!("swarm");
    meta["groups"] = json!(placement.groups.iter().copied().max().map_or(0, |g| g + 1));
    json!({
        "x-cotrack": meta,
        "services": services,
        "secrets": secrets,
        "configs": configs,
        "networks": {
            // Attachable: `docker run --network` can reach the router for debugging.
            "cotrack": { "name": network, "driver": "overlay", "attachable": true, "labels": network_labels }
        },
    })
}

/// The file an object was made from (`agent-3-json` -> `agent-3.json`): the last dash is the
/// dot, as every file of a deployment has one extension.
pub(crate) fn file_of(object: &str) -> String {
    match object.rsplit_once('-') {
        Some((stem, ext)) => format!("{stem}.{ext}"),
        None => object.to_string(),
    }
}

/// Node groups for `containers` agent-host containers: `groups` groups of consecutive hosts
/// (in the order the placement grew them), as even as can be.
pub fn groups_of(containers: usize, groups: u32) -> Vec<u32> {
    let groups = groups.max(1) as usize;
    (0..containers).map(|c| (c * groups / containers.max(1)) as u32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::spec::{ComposeSpec, CREDENTIAL, HOST_CREDENTIALS};

    fn stack_of(hosts: &[Vec<u32>], groups: &[u32]) -> Value {
        let spec = ComposeSpec {
            project: "cotrack-t",
            run: "t",
            image: "cotrack:local",
            agents: 3,
            routers: 2,
            host_port: Some(7447),
            bind: "0.0.0.0",
            peer_routers: &[],
            results: true,
            sensors: false,
            sensor_start_after_up_s: None,
            record: false,
            record_wire: false,
            user: Some("1000:1000".into()),
            locked: true,
            tls: true,
            hosts,
            swarm: Some(Swarm { groups }),
        };
        spec.to_value()
    }

    fn strings(v: &Value) -> Vec<&str> {
        v.as_array().into_iter().flatten().filter_map(Value::as_str).collect()
    }

    #[test]
    fn a_stack_mounts_nothing_from_the_host_but_the_collectors_results() {
        let v = stack_of(&[], &[0, 1, 1]);
        assert_eq!(v["x-cotrack"]["orchestrator"], "swarm");
        assert_eq!(v["networks"]["cotrack"]["driver"], "overlay");
        let services = v["services"].as_object().expect("services");
        assert!(!services.contains_key("cli"), "no one-off service in a stack");
        for (name, s) in services {
            for key in ["restart", "depends_on", "dns_opt", "profiles"] {
                assert!(s.get(key).is_none(), "{name} has {key}, which a stack refuses or ignores");
            }
            assert!(s["deploy"]["restart_policy"]["condition"].is_string(), "{name}");
            let volumes = strings(&s["volumes"]);
            let expected: Vec<&str> =
                if name == "collector" { vec!["./results:/var/lib/cotrack/results"] } else { vec![] };
            assert_eq!(volumes, expected, "{name}: files reach a node as configs and secrets");
            if !name.starts_with("router-") {
                assert!(
                    strings(&s["command"]).windows(2).any(|w| w == ["--cfg", WAIT_FOR_THE_ROUTER]),
                    "{name} waits for the router"
                );
            }
        }
        for router in ["router-0", "router-1"] {
            assert_eq!(services[router]["deploy"]["restart_policy"]["condition"], "any");
            assert_eq!(services[router]["ports"][0]["mode"], "host");
            assert_eq!(services[router]["deploy"]["endpoint_mode"], "dnsrr");
        }
        assert_eq!(services["router-1"]["ports"][0]["published"], 7448, "router k on the k-th port after the first");
        assert_eq!(
            services["collector"]["deploy"]["restart_policy"]["condition"], "none",
            "a restarted collector would lose ticks"
        );
        assert_eq!(services["agent-0"]["deploy"]["restart_policy"]["condition"], "on-failure");
        for name in ["router-0", "router-1", "collector"] {
            assert_eq!(strings(&services[name]["deploy"]["placement"]["constraints"]), [ON_A_MANAGER], "{name}");
        }
        assert_eq!(
            strings(&services["agent-0"]["deploy"]["placement"]["constraints"]),
            ["node.labels.cotrack-group-0 == true"]
        );
        assert_eq!(
            strings(&services["agent-2"]["deploy"]["placement"]["constraints"]),
            ["node.labels.cotrack-group-1 == true"]
        );
        assert_eq!(v["x-cotrack"]["groups"], 2);
    }

    #[test]
    fn each_service_gets_its_own_credential_as_a_secret_for_its_user_only() {
        let v = stack_of(&[], &[]);
        let services = v["services"].as_object().expect("services");
        for (name, s) in services {
            let secrets = s["secrets"].as_array().expect("secrets");
            let own = secrets
                .iter()
                .find(|r| r["target"] == CREDENTIAL)
                .unwrap_or_else(|| panic!("{name} has no credential"));
            assert_eq!(own["source"], format!("{name}-json"), "{name}");
            assert_eq!(
                (own["uid"].as_str(), own["gid"].as_str(), own["mode"].as_u64()),
                (Some("1000"), Some("1000"), Some(0o400)),
                "{name}"
            );
            assert_eq!(secrets.len(), if name.starts_with("router-") { 2 } else { 1 }, "{name}: only its own");
            assert!(s["configs"].as_array().expect("configs").iter().all(|c| c["mode"] == 0o444));
        }
        let declared = v["secrets"].as_object().expect("declared secrets");
        assert_eq!(declared["agent-1-json"]["file"], "./secrets/agent-1.json");
        assert_eq!(declared["router-dict"]["file"], "./secrets/router.dict");
        assert_eq!(v["configs"]["deployment-json"]["file"], "./deployment.json");
        assert_eq!(v["configs"]["router-json5"]["file"], "./router.json5");
        assert_eq!(
            declared.len(),
            3 + 5 + 1,
            "agents, two routers, target-sim, attacker, collector, dictionary: no cli"
        );
    }

    #[test]
    fn an_agent_host_of_a_stack_gets_its_agents_secrets() {
        let hosts = [vec![0, 2], vec![1]];
        let v = stack_of(&hosts, &[0, 0]);
        let host = &v["services"]["agent-host-0"];
        let targets: Vec<&str> =
            host["secrets"].as_array().expect("secrets").iter().filter_map(|r| r["target"].as_str()).collect();
        assert_eq!(targets, [format!("{HOST_CREDENTIALS}/agent-0.json"), format!("{HOST_CREDENTIALS}/agent-2.json")]);
        assert_eq!(v["x-cotrack"]["groups"], 1);
    }

    #[test]
    fn object_names_map_back_to_their_files() {
        for file in ["agent-3.json", "router.dict", "deployment.json", "zenoh.json5", "results.json", "router.json5"] {
            assert_eq!(file_of(&object_name(file)), file);
        }
    }

    #[test]
    fn groups_are_consecutive_and_even() {
        assert_eq!(groups_of(5, 2), [0, 0, 0, 1, 1]);
        assert_eq!(groups_of(4, 4), [0, 1, 2, 3]);
        assert_eq!(groups_of(3, 1), [0, 0, 0]);
    }
}
