//! `cotrack deploy k8s`, validated offline as far as this machine allows: no cluster can run
//! here (no image can be pulled for one), so the manifests are rendered by kustomize
//! (`kubectl kustomize`, which also generates the secrets from their files) and every object
//! but the secrets is checked strictly, unknown fields refused, against the Kubernetes 1.32 API
//! schemas (the kubernetes-validate package from the Python package registry).
//! Ignored unless run with --include-ignored (as CI does): it needs kubectl and that registry.

mod deployed;

use deployed::{bounded, cotrack, read_json, text, workspace};
use serde_json::Value;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

/// A Python with kubernetes-validate: a virtual environment under target/, made the first time.
fn python_with_validator() -> PathBuf {
    let venv = workspace().join("target").join("python-k8s");
    let ready = venv.join("ready-kubernetes-validate-1.37.0");
    if !ready.exists() {
        let made = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().expect("python3 -m venv");
        assert!(made.success(), "python3 -m venv {} failed", venv.display());
        let pip = Command::new(venv.join("bin").join("pip"))
            .args(["install", "--quiet", "kubernetes-validate==1.37.0"])
            .status()
            .expect("pip");
        assert!(
            pip.success(),
            "pip install kubernetes-validate==1.37.0 failed (the Python package registry must be reachable)"
        );
        std::fs::write(&ready, "").expect("marker");
    }
    venv.join("bin").join("python")
}

/// Reads kustomize's output on stdin; prints, as JSON, every object but the secrets, the
/// secrets' names and keys only (never their data), and the strict validation's errors.
const CHECK: &str = r#"
import json, sys, yaml, kubernetes_validate
objects, secrets, errors = [], {}, []
for doc in yaml.safe_load_all(sys.stdin):
    if doc is None:
        continue
    if doc.get("kind") == "Secret":
        secrets[doc["metadata"]["name"]] = sorted(doc.get("data", {}))
        continue
    try:
        kubernetes_validate.validate(doc, "1.32.0", strict=True)
    except Exception as e:
        errors.append(f'{doc.get("kind")}/{doc["metadata"].get("name")}: {e}'[:500])
    objects.append(doc)
print(json.dumps({"objects": objects, "secrets": secrets, "errors": errors}))
"#;

/// Runs `command` with its output into `file`, killed after `limit`.
fn bounded_to(mut command: Command, file: std::fs::File, limit: Duration) -> std::process::Output {
    let mut child = command
        .stdout(file)
        .stderr(Stdio::piped())
        .spawn()
        .expect("kubectl (install kubectl, e.g. Debian's kubernetes-client)");
    let deadline = std::time::Instant::now() + limit;
    while std::time::Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
        std::thread::sleep(Duration::from_millis(50));
    }
    if matches!(child.try_wait(), Ok(None)) {
        let _ = child.kill();
    }
    child.wait_with_output().expect("output")
}

fn check(python: &PathBuf, yaml: &[u8]) -> Value {
    let mut child = Command::new(python)
        .args(["-c", CHECK])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python");
    child.stdin.take().expect("stdin").write_all(yaml).expect("write");
    let out = child.wait_with_output().expect("output");
    assert!(out.status.success(), "the check failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
#[ignore = "needs kubectl and the Python package registry (run with --include-ignored)"]
fn kubernetes_manifests_render_with_kustomize_and_pass_strict_validation() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("k8s");
    let d = dir.to_str().expect("utf-8");
    let out = bounded(
        cotrack(&[
            "deploy",
            "k8s",
            "scenarios/case4.toml",
            "--agents",
            "8",
            "--run",
            "kube",
            "--out",
            d,
            "--agents-per-process",
            "3",
            "--node-groups",
            "2",
        ]),
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "deploy k8s: {}", text(&out));
    assert!(text(&out).contains("kubectl apply -k"), "{}", text(&out));
    let written: Vec<String> = ["manifests.yaml", "kustomization.yaml", "results-reader.yaml"]
        .iter()
        .map(|f| std::fs::read_to_string(dir.join(f)).expect("written"))
        .collect();
    let mut identities = 0;
    for entry in std::fs::read_dir(dir.join("secrets")).expect("secrets") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "json") {
            identities += 1;
            let password = read_json(&path)["password"].as_str().expect("a password").to_string();
            assert!(written.iter().all(|w| !w.contains(&password)), "{} leaks into the manifests", path.display());
        }
    }
    // Into a file (of the test's own directory, like the secrets it holds): the output is
    // larger than a pipe holds, and `bounded` reads only at the end.
    let output = tmp.path().join("rendered.yaml");
    let mut kustomize = Command::new("kubectl");
    kustomize.args(["kustomize", d]);
    let rendered =
        bounded_to(kustomize, std::fs::File::create(&output).expect("rendered.yaml"), Duration::from_secs(60));
    assert!(rendered.status.success(), "kubectl kustomize: {}", text(&rendered));
    let python = python_with_validator();
    let result = check(&python, &std::fs::read(&output).expect("rendered"));
    assert_eq!(result["errors"], Value::Array(vec![]), "strict validation against the 1.32 schemas");
    let objects = result["objects"].as_array().expect("objects");
    let count = |kind: &str| objects.iter().filter(|o| o["kind"] == kind).count();
    // Two routers, each a Deployment behind its own Service.
    assert_eq!(
        (
            count("Namespace"),
            count("Deployment"),
            count("Service"),
            count("NetworkPolicy"),
            count("PersistentVolumeClaim"),
            count("ConfigMap")
        ),
        (1, 2, 2, 2, 1, 4)
    );
    assert_eq!(count("Job"), 3 + 3, "three agent hosts of at most 3, target-sim, attacker, collector");
    let secrets = result["secrets"].as_object().expect("secrets");
    assert_eq!(
        secrets.len(),
        identities - 1 + 1,
        "a secret per credential but the CLI's (it stays with the user), and the dictionary"
    );
    assert_eq!(secrets["agent-7-json"], serde_json::json!(["agent-7.json"]));
    assert!(
        objects.iter().all(|o| o["kind"] == "Namespace" || o["metadata"]["namespace"] == "cotrack-kube"),
        "everything in the run's namespace"
    );
    // Each host's pod mounts exactly the secrets of the agents it runs.
    for job in objects
        .iter()
        .filter(|o| o["kind"] == "Job" && o["metadata"]["name"].as_str().is_some_and(|n| n.starts_with("agent-host-")))
    {
        let pod = &job["spec"]["template"]["spec"];
        let args: Vec<&str> =
            pod["containers"][0]["args"].as_array().expect("args").iter().filter_map(Value::as_str).collect();
        let ids = args.windows(2).find(|w| w[0] == "--ids").map(|w| w[1]).expect("--ids");
        let ids: Vec<u32> = ids.parse::<cotrack_net::agent_ids::AgentIds>().expect("ids").ids().to_vec();
        let mounted: Vec<String> = pod["volumes"][0]["projected"]["sources"]
            .as_array()
            .expect("sources")
            .iter()
            .filter_map(|s| s["secret"]["name"].as_str().map(String::from))
            .collect();
        let own: Vec<String> = ids.iter().map(|i| format!("agent-{i}-json")).collect();
        assert_eq!(mounted, own, "{}", job["metadata"]["name"]);
        assert!(pod["nodeSelector"].as_object().is_some_and(|s| s.keys().all(|k| k.starts_with("cotrack-group-"))));
    }
    let reader = check(&python, written[2].as_bytes());
    assert_eq!(reader["errors"], Value::Array(vec![]), "results-reader.yaml");
}
