//! The same deployment as Kubernetes manifests, written from the swarm stack (which already
//! says, per process, which secret and which files it gets and where): a namespace of the
//! run's, network policies (nothing reaches a pod but the routers' ports, and pods reach only
//! the routers and the cluster's DNS), each router a Deployment behind a Service, every other
//! process a Job (a lockstep run ends, and its processes with it), each credential a Secret
//! that kustomize generates from its file when `kubectl apply -k` runs, so that no manifest
//! holds one. A pod's credentials are copied by an init container into a memory volume, 0600
//! for the image's user: Kubernetes mounts secrets owned by root, and the credential loader
//! refuses a file others can read. Results go to a PersistentVolumeClaim, read back through
//! `results-reader.yaml`. Written as JSON documents, which are YAML.

use crate::spec::{ETC, RESULTS};
use crate::swarm;
use anyhow::{bail, Context, Result};
use serde_json::{json, Map, Value};
use std::path::Path;

pub const KUSTOMIZATION: &str = "kustomization.yaml";
pub const MANIFESTS: &str = "manifests.yaml";
pub const RESULTS_READER: &str = "results-reader.yaml";
const RESULTS_CLAIM: &str = "results";
/// Where a pod's init container finds the secrets, before copying them to `/run/secrets`.
const SECRETS_IN: &str = "/run/credentials-in";
const SECRETS: &str = "/run/secrets";
/// The image's own user.
const UID: u32 = 10001;
/// A ConfigMap holds at most 1 MiB (each file has its own).
const CONFIG_MAP_LIMIT: u64 = 1 << 20;

fn labels(run: &str, role: &str, service: &str) -> Value {
    json!({ "app.kubernetes.io/part-of": "cotrack", "cotrack.run": run, "cotrack.role": role, "cotrack.service": service })
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array().into_iter().flatten().filter_map(Value::as_str).map(String::from).collect()
}

/// One process's pod: its secrets copied for its user, its files, its node group.
fn pod(name: &str, service: &Value, restart: &str) -> Value {
    let image = &service["image"];
    let mut volumes = Vec::new();
    let mut mounts = Vec::new();
    let mut init = Vec::new();
    let secret_refs = service["secrets"].as_array().cloned().unwrap_or_default();
    if !secret_refs.is_empty() {
        let mut sources = Vec::new();
        let mut copies = Vec::new();
        for r in &secret_refs {
            let (Some(source), Some(target)) = (r["source"].as_str(), r["target"].as_str()) else { continue };
            let path = target.strip_prefix(&format!("{SECRETS}/")).unwrap_or(target);
            sources.push(json!({ "secret": { "name": source, "items": [{ "key": file_key(source), "path": path }] } }));
            copies.push(format!("install -D -m 0600 {SECRETS_IN}/{path} {SECRETS}/{path}"));
        }
        volumes.push(json!({ "name": "credentials-in", "projected": { "sources": sources, "defaultMode": 0o440 } }));
        volumes.push(json!({ "name": "credentials", "emptyDir": { "medium": "Memory", "sizeLimit": "1Mi" } }));
        init.push(json!({
            "name": "credentials",
            "image": image,
            "command": ["/bin/sh", "-c", copies.join(" && ")],
            "volumeMounts": [{ "name": "credentials-in", "mountPath": SECRETS_IN, "readOnly": true }, { "name": "credentials", "mountPath": SECRETS }],
            "securityContext": container_security(),
        }));
        mounts.push(json!({ "name": "credentials", "mountPath": SECRETS, "readOnly": true }));
    }
    let files: Vec<Value> = service["configs"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|c| c["source"].as_str())
        .map(|s| json!({ "configMap": { "name": s, "items": [{ "key": file_key(s), "path": file_key(s) }] } }))
        .collect();
    if !files.is_empty() {
        volumes.push(json!({ "name": "files", "projected": { "sources": files, "defaultMode": 0o444 } }));
        mounts.push(json!({ "name": "files", "mountPath": ETC, "readOnly": true }));
    }
    if strings(&service["volumes"]).iter().any(|v| v.ends_with(RESULTS)) {
        volumes.push(json!({ "name": "results", "persistentVolumeClaim": { "claimName": RESULTS_CLAIM } }));
        mounts.push(json!({ "name": "results", "mountPath": RESULTS }));
    }
    let env: Vec<Value> = service["environment"]
        .as_object()
        .into_iter()
        .flatten()
        .map(|(k, v)| json!({ "name": k, "value": v }))
        .collect();
    let mut container = json!({
        "name": name,
        "image": image,
        "command": service["entrypoint"],
        "args": service["command"],
        "env": env,
        "volumeMounts": mounts,
        "securityContext": container_security(),
    });
    let check = strings(&service["healthcheck"]["test"]);
    if check.first().is_some_and(|c| c == "CMD") {
        container["readinessProbe"] =
            json!({ "exec": { "command": check[1..] }, "periodSeconds": 10, "timeoutSeconds": 5 });
    }
    if let Some(port) = service["ports"][0]["target"].as_u64() {
        container["ports"] = json!([{ "name": "zenoh", "containerPort": port, "protocol": "TCP" }]);
    }
    let mut spec = json!({
        "restartPolicy": restart,
        // The processes never talk to the Kubernetes API, and service links would fill their
        // environment with every service's address.
        "automountServiceAccountToken": false,
        "enableServiceLinks": false,
        "securityContext": { "runAsUser": UID, "runAsGroup": UID, "fsGroup": UID, "runAsNonRoot": true },
        "initContainers": init,
        "containers": [container],
        "volumes": volumes,
    });
    let groups: Map<String, Value> = strings(&service["deploy"]["placement"]["constraints"])
        .iter()
        .filter_map(|c| {
            c.strip_prefix("node.labels.")
                .and_then(|c| c.strip_suffix(" == true"))
                .map(|label| (label.to_string(), json!("true")))
        })
        .collect();
    if !groups.is_empty() {
        spec["nodeSelector"] = Value::Object(groups);
    }
    if service["labels"]["cotrack.role"] == "agent" {
        spec["topologySpreadConstraints"] = json!([{ "maxSkew": 1, "topologyKey": "kubernetes.io/hostname", "whenUnsatisfiable": "ScheduleAnyway", "labelSelector": { "matchLabels": { "cotrack.role": "agent" } } }]);
    }
    spec
}

fn container_security() -> Value {
    json!({ "allowPrivilegeEscalation": false, "capabilities": { "drop": ["ALL"] } })
}

/// The key of a secret's or config's one file (`agent-3-json` -> `agent-3.json`).
fn file_key(object: &str) -> String {
    swarm::file_of(object)
}

/// The manifests of a stack's services, and the network policies, claim and namespace.
pub fn manifests(stack: &Value, results: bool) -> Result<Vec<Value>> {
    let meta = &stack["x-cotrack"];
    let (Some(namespace), Some(run)) = (meta["project"].as_str(), meta["run"].as_str()) else {
        bail!("the stack has no x-cotrack project and run")
    };
    let mut docs = vec![
        json!({ "apiVersion": "v1", "kind": "Namespace", "metadata": { "name": namespace, "labels": { "app.kubernetes.io/part-of": "cotrack", "cotrack.run": run } } }),
    ];
    let services = stack["services"].as_object().context("the stack has no services")?;
    for (name, service) in services {
        let role = service["labels"]["cotrack.role"].as_str().unwrap_or(name);
        let labels = labels(run, role, name);
        let metadata = json!({ "name": name, "labels": labels });
        let template = |restart: &str| json!({ "metadata": { "labels": labels }, "spec": pod(name, service, restart) });
        docs.push(match service["deploy"]["restart_policy"]["condition"].as_str() {
            Some("any") => json!({
                "apiVersion": "apps/v1", "kind": "Deployment", "metadata": metadata,
                "spec": { "replicas": 1, "strategy": { "type": "Recreate" }, "selector": { "matchLabels": { "cotrack.service": name } }, "template": template("Always") }
            }),
            // A collector started again would write results missing the ticks before it.
            Some("none") => json!({ "apiVersion": "batch/v1", "kind": "Job", "metadata": metadata, "spec": { "backoffLimit": 0, "template": template("Never") } }),
            _ => json!({ "apiVersion": "batch/v1", "kind": "Job", "metadata": metadata, "spec": { "backoffLimit": 6, "template": template("OnFailure") } }),
        });
    }
    let (port, mesh) = (crate::spec::ROUTER_PORT, crate::spec::MESH_PORT);
    // A Service per router, so that every client lists each by name and fails over among them.
    for name in services.keys().filter(|n| n.starts_with("router-")) {
        docs.push(json!({
            "apiVersion": "v1", "kind": "Service", "metadata": { "name": name, "labels": labels(run, "router", name) },
            "spec": { "selector": { "cotrack.service": name }, "ports": [
                { "name": "zenoh", "port": port, "targetPort": port, "protocol": "TCP" },
                { "name": "mesh", "port": mesh, "targetPort": mesh, "protocol": "TCP" }
            ] }
        }));
    }
    let routers = json!({ "cotrack.role": "router" });
    let router_ports = json!([{ "protocol": "TCP", "port": port }, { "protocol": "TCP", "port": mesh }]);
    docs.push(json!({
        "apiVersion": "networking.k8s.io/v1", "kind": "NetworkPolicy", "metadata": { "name": "only-the-routers-ports" },
        "spec": { "podSelector": {}, "policyTypes": ["Ingress"], "ingress": [{ "from": [{ "podSelector": {} }], "ports": router_ports }] }
    }));
    let dns = json!({ "namespaceSelector": {}, "podSelector": { "matchLabels": { "k8s-app": "kube-dns" } } });
    docs.push(json!({
        "apiVersion": "networking.k8s.io/v1", "kind": "NetworkPolicy", "metadata": { "name": "out-only-to-the-routers-and-dns" },
        "spec": {
            "podSelector": {}, "policyTypes": ["Egress"],
            "egress": [
                { "to": [{ "podSelector": { "matchLabels": routers } }], "ports": router_ports },
                { "to": [dns], "ports": [{ "protocol": "UDP", "port": 53 }, { "protocol": "TCP", "port": 53 }] }
            ]
        }
    }));
    if results {
        docs.push(json!({
            "apiVersion": "v1", "kind": "PersistentVolumeClaim", "metadata": { "name": RESULTS_CLAIM, "labels": labels(run, "collector", "collector") },
            "spec": { "accessModes": ["ReadWriteOnce"], "resources": { "requests": { "storage": "1Gi" } } }
        }));
    }
    Ok(docs)
}

/// The kustomization: the manifests in the run's namespace, a Secret per credential file and
/// the ConfigMap of the deployment's files, generated from the files beside it.
pub fn kustomization(stack: &Value) -> Value {
    let namespace = &stack["x-cotrack"]["project"];
    let secrets: Vec<Value> = stack["secrets"]
        .as_object()
        .into_iter()
        .flatten()
        .map(|(name, s)| {
            let file = s["file"].as_str().unwrap_or_default().trim_start_matches("./");
            json!({ "name": name, "type": "Opaque", "files": [format!("{}={file}", file_key(name))] })
        })
        .collect();
    let files: Vec<Value> = stack["configs"]
        .as_object()
        .into_iter()
        .flatten()
        .map(|(name, _)| json!({ "name": name, "files": [file_key(name)] }))
        .collect();
    json!({
        "apiVersion": "kustomize.config.k8s.io/v1beta1",
        "kind": "Kustomization",
        "namespace": namespace,
        "resources": [MANIFESTS],
        // Stable names: the manifests name the secrets and the ConfigMap as written.
        "generatorOptions": { "disableNameSuffixHash": true, "labels": { "app.kubernetes.io/part-of": "cotrack", "cotrack.run": stack["x-cotrack"]["run"] } },
        "secretGenerator": secrets,
        "configMapGenerator": files,
    })
}

/// A pod to copy the results out of their claim: `kubectl cp <namespace>/results-reader:...`.
fn results_reader(stack: &Value) -> Value {
    let image = stack["services"]["collector"]["image"].clone();
    json!({
        "apiVersion": "v1", "kind": "Pod",
        "metadata": { "name": "results-reader", "namespace": stack["x-cotrack"]["project"], "labels": { "app.kubernetes.io/part-of": "cotrack" } },
        "spec": {
            "restartPolicy": "Never",
            "automountServiceAccountToken": false,
            "securityContext": { "runAsUser": UID, "runAsGroup": UID, "fsGroup": UID, "runAsNonRoot": true },
            "containers": [{ "name": "reader", "image": image, "command": ["sleep", "3600"], "securityContext": container_security(), "volumeMounts": [{ "name": "results", "mountPath": RESULTS, "readOnly": true }] }],
            "volumes": [{ "name": "results", "persistentVolumeClaim": { "claimName": RESULTS_CLAIM, "readOnly": true } }]
        }
    })
}

/// Rewrites the router's settings without indentation: its access control grows with the
/// edges (1.0 MB pretty at 150 agents of mean degree 10, 0.68 MB compact) and a ConfigMap
/// holds 1 MiB.
fn compact(path: &Path) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
    let body: String = text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n");
    let value: Value =
        serde_json::from_str(&body).with_context(|| format!("{} is not the JSON cotrack wrote", path.display()))?;
    let compact = format!("// zenoh settings of this deployment's router (access control; no secret), unindented to fit a ConfigMap.\n{}\n", serde_json::to_string(&value)?);
    std::fs::write(path, compact).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes kustomization.yaml, manifests.yaml and (with results) results-reader.yaml into `dir`,
/// which already holds the files and secrets they name.
pub fn write(dir: &Path, stack: &Value, results: bool) -> Result<()> {
    compact(&dir.join("router.json5"))?;
    for (name, _) in stack["configs"].as_object().into_iter().flatten() {
        let file = dir.join(file_key(name));
        let size = std::fs::metadata(&file).map_or(0, |m| m.len());
        if size >= CONFIG_MAP_LIMIT {
            bail!("{} is {size} bytes: more than a ConfigMap holds (1 MiB); fewer agents (or fewer edges), or compose or swarm", file.display());
        }
    }
    let put = |name: &str, text: String| {
        std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()))
    };
    let docs: Vec<String> =
        manifests(stack, results)?.iter().map(serde_json::to_string_pretty).collect::<Result<_, _>>()?;
    put(
        MANIFESTS,
        format!(
            "# cotrack {}: kubectl apply -k {} (no secret here: kustomize reads them from secrets/)\n{}\n",
            stack["x-cotrack"]["run"].as_str().unwrap_or_default(),
            dir.display(),
            docs.join("\n---\n")
        ),
    )?;
    put(KUSTOMIZATION, serde_json::to_string_pretty(&kustomization(stack))? + "\n")?;
    if results {
        put(RESULTS_READER, serde_json::to_string_pretty(&results_reader(stack))? + "\n")?;
    } else {
        let _ = std::fs::remove_file(dir.join(RESULTS_READER));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::ComposeSpec;
    use crate::swarm::Swarm;

    fn stack(hosts: &[Vec<u32>], groups: &[u32]) -> Value {
        ComposeSpec {
            project: "cotrack-t",
            run: "t",
            image: "cotrack:local",
            agents: 3,
            routers: 2,
            host_port: Some(7447),
            bind: "127.0.0.1",
            peer_routers: &[],
            results: true,
            sensors: false,
            sensor_start_after_up_s: None,
            record: false,
            record_wire: false,
            user: None,
            locked: true,
            tls: true,
            hosts,
            swarm: Some(Swarm { groups }),
        }
        .to_value()
    }

    fn doc<'a>(docs: &'a [Value], kind: &str, name: &str) -> &'a Value {
        docs.iter()
            .find(|d| d["kind"] == kind && d["metadata"]["name"] == name)
            .unwrap_or_else(|| panic!("no {kind} {name}"))
    }

    #[test]
    fn each_router_is_a_deployment_behind_its_own_service_and_every_other_process_a_job() {
        let docs = manifests(&stack(&[], &[]), true).expect("manifests");
        for router in ["router-0", "router-1"] {
            assert_eq!(doc(&docs, "Deployment", router)["spec"]["template"]["spec"]["restartPolicy"], "Always");
            let service = doc(&docs, "Service", router);
            assert_eq!(service["spec"]["selector"]["cotrack.service"], router);
            let ports: Vec<u64> =
                service["spec"]["ports"].as_array().expect("ports").iter().filter_map(|p| p["port"].as_u64()).collect();
            assert_eq!(ports, [7447, 7448], "clients and the mesh");
        }
        let agent = strings(&doc(&docs, "Job", "agent-1")["spec"]["template"]["spec"]["containers"][0]["args"]);
        assert!(
            agent.windows(2).any(|w| w == ["--connect", "tls/router-1:7447"]),
            "an agent fails over between the routers: {agent:?}"
        );
        let egress = &doc(&docs, "NetworkPolicy", "out-only-to-the-routers-and-dns")["spec"]["egress"][0];
        assert_eq!(egress["to"][0]["podSelector"]["matchLabels"], json!({ "cotrack.role": "router" }));
        assert_eq!(egress["ports"].as_array().map(Vec::len), Some(2), "the routers reach each other's mesh port");
        for name in ["target-sim", "attacker", "agent-0", "agent-2"] {
            assert_eq!(doc(&docs, "Job", name)["spec"]["template"]["spec"]["restartPolicy"], "OnFailure", "{name}");
        }
        let collector = doc(&docs, "Job", "collector");
        assert_eq!(
            (
                collector["spec"]["backoffLimit"].as_u64(),
                collector["spec"]["template"]["spec"]["restartPolicy"].as_str()
            ),
            (Some(0), Some("Never")),
            "a collector is never started twice"
        );
        let volumes = collector["spec"]["template"]["spec"]["volumes"].as_array().expect("volumes");
        assert!(volumes.iter().any(|v| v["persistentVolumeClaim"]["claimName"] == RESULTS_CLAIM));
        doc(&docs, "PersistentVolumeClaim", RESULTS_CLAIM);
        assert!(manifests(&stack(&[], &[]), false)
            .expect("manifests")
            .iter()
            .all(|d| d["kind"] != "PersistentVolumeClaim"));
    }

    #[test]
    fn a_pod_gets_its_own_secrets_copied_for_its_user_and_its_node_group() {
        let hosts = [vec![0, 2], vec![1]];
        let docs = manifests(&stack(&hosts, &[0, 1]), true).expect("manifests");
        let pod = &doc(&docs, "Job", "agent-host-0")["spec"]["template"]["spec"];
        let sources = pod["volumes"][0]["projected"]["sources"].as_array().expect("projected secrets");
        let names: Vec<&str> = sources.iter().filter_map(|s| s["secret"]["name"].as_str()).collect();
        assert_eq!(names, ["agent-0-json", "agent-2-json"], "only its own agents' credentials");
        assert_eq!(sources[1]["secret"]["items"][0], json!({ "key": "agent-2.json", "path": "agents/agent-2.json" }));
        let copy = strings(&pod["initContainers"][0]["command"]);
        assert_eq!(copy[2], "install -D -m 0600 /run/credentials-in/agents/agent-0.json /run/secrets/agents/agent-0.json && install -D -m 0600 /run/credentials-in/agents/agent-2.json /run/secrets/agents/agent-2.json");
        assert_eq!(pod["securityContext"]["runAsUser"], UID);
        assert_eq!(pod["nodeSelector"], json!({ "cotrack-group-0": "true" }));
        assert_eq!(
            doc(&docs, "Job", "agent-host-1")["spec"]["template"]["spec"]["nodeSelector"],
            json!({ "cotrack-group-1": "true" })
        );
        assert!(
            doc(&docs, "Deployment", "router-0")["spec"]["template"]["spec"].get("nodeSelector").is_none(),
            "no manager in Kubernetes"
        );
    }

    #[test]
    fn the_kustomization_generates_every_secret_from_its_file() {
        let stack = stack(&[], &[]);
        let k = kustomization(&stack);
        assert_eq!(k["namespace"], "cotrack-t");
        let secrets = k["secretGenerator"].as_array().expect("secrets");
        assert_eq!(secrets.len(), 3 + 5 + 1, "agents, two routers, target-sim, attacker, collector, dictionary");
        assert!(secrets.contains(
            &json!({ "name": "agent-1-json", "type": "Opaque", "files": ["agent-1.json=secrets/agent-1.json"] })
        ));
        assert!(secrets.contains(
            &json!({ "name": "router-dict", "type": "Opaque", "files": ["router.dict=secrets/router.dict"] })
        ));
        let maps = k["configMapGenerator"].as_array().expect("config maps");
        for f in ["deployment.json", "zenoh.json5", "router.json5", "results.json"] {
            assert!(maps.contains(&json!({ "name": f.replace('.', "-"), "files": [f] })), "{f} in {maps:?}");
        }
    }
}
