//! What `cotrack deploy` writes, read back without docker: one service per process, locked
//! down by default, TLS beyond loopback, and errors that say what is wrong; and the process
//! binaries' exit code on a broken deployment file.

mod common;

use std::process::{Command, Output};

fn cotrack(args: &[&str]) -> Output {
    common::cotrack().args(args).output().expect("the cotrack binary runs")
}

fn stderr(output: &Output) -> String {
    common::stderr(output)
}

#[test]
fn deploy_compose_writes_a_self_contained_directory_of_one_service_per_process() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("d");
    let file = dir.join("compose.yaml");
    let out = cotrack(&[
        "deploy",
        "compose",
        "scenarios/case4.toml",
        "--agents",
        "5",
        "--run",
        "t1",
        "--out",
        dir.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let dir = file.parent().expect("dir");
    for name in [
        "deployment.json",
        "zenoh.json5",
        "router.json5",
        "results.json",
        ".env",
        "secrets/cli.json",
        "secrets/router-0.json",
        "secrets/router-1.json",
        "secrets/router.dict",
    ] {
        assert!(dir.join(name).is_file(), "{name} missing");
    }
    assert!(dir.join("results").is_dir());
    let compose: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&file).expect("compose")).expect("compose.yaml is JSON");
    let services = compose["services"].as_object().expect("services");
    assert_eq!(services.len(), 5 + 6, "5 agents, two routers, target-sim, attacker, collector, and the cli service");
    assert_eq!(compose["x-cotrack"]["run"], "t1");
    let deployment: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("deployment.json")).expect("deployment")).expect("json");
    assert_eq!(deployment["positions"].as_array().map(Vec::len), Some(5));
    assert_eq!(
        (deployment["mode"].as_str(), deployment["ticks"].as_u64(), deployment["algorithm"].as_str()),
        (Some("lockstep"), Some(200), Some("alg2"))
    );
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).expect("spec")).expect("json");
    assert_eq!((spec["scenario"].as_str(), spec["label"].as_str()), (Some("case4"), Some("alg2")));
    assert_eq!(std::fs::read_to_string(dir.join(".env")).expect(".env"), "COMPOSE_PROJECT_NAME=cotrack-t1\n");
}

/// `--ros2` reaches the deployment: its domain in deployment.json, a `ros2` credential, and a
/// router row for it that reads the domain's topics and graph and no key of the run.
#[test]
fn deploy_compose_with_ros2_writes_the_domain_and_a_ros2_identity() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("r");
    let out = cotrack(&[
        "deploy",
        "compose",
        "scenarios/case4.toml",
        "--agents",
        "3",
        "--run",
        "r1",
        "--mode",
        "realtime",
        "--ros2",
        "--ros2-domain",
        "7",
        "--out",
        dir.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let read = |name: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        // router.json5 is JSON after its comment lines.
        let json: String = text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n");
        serde_json::from_str(&json).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    assert_eq!(read("deployment.json")["ros2_domain"], 7);
    assert!(dir.join("secrets/ros2.json").is_file(), "the ros2 credential");
    let acl = read("router.json5")["access_control"].clone();
    let rules: Vec<&serde_json::Value> = acl["rules"]
        .as_array()
        .expect("rules")
        .iter()
        .filter(|r| r["id"].as_str().is_some_and(|id| id.starts_with("ros2-")))
        .collect();
    let keys: Vec<&str> =
        rules.iter().flat_map(|r| r["key_exprs"].as_array().expect("keys")).filter_map(|k| k.as_str()).collect();
    assert!(keys.contains(&"7/**") && keys.contains(&"@ros2_lv/7/**"), "{keys:?}");
    assert!(keys.iter().all(|k| !k.starts_with("cotrack/")), "the ros2 identity has no key of the run: {keys:?}");
    let out = cotrack(&[
        "deploy",
        "compose",
        "scenarios/case4.toml",
        "--ros2-domain",
        "3",
        "--out",
        tmp.path().join("x").to_str().expect("utf-8"),
    ]);
    assert!(!out.status.success() && stderr(&out).contains("--ros2"), "a domain without --ros2: {}", stderr(&out));
}

/// Which security a deployment gets: locked by default, TLS by default when the router is
/// reachable beyond loopback, plaintext there only with --insecure, nothing with --open; fresh
/// credentials each time unless kept.
#[test]
fn deploy_compose_locks_down_by_default_and_uses_tls_beyond_loopback() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let write = |name: &str, extra: &[&str]| {
        let dir = tmp.path().join(name);
        let file = dir.join("compose.yaml");
        let mut args = vec![
            "deploy",
            "compose",
            "scenarios/case4.toml",
            "--agents",
            "3",
            "--run",
            name,
            "--out",
            dir.to_str().expect("utf-8"),
        ];
        args.extend_from_slice(extra);
        let out = cotrack(&args);
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        let compose: serde_json::Value = serde_json::from_slice(&std::fs::read(&file).expect("compose")).expect("json");
        (compose["x-cotrack"]["locked"].as_bool(), compose["x-cotrack"]["tls"].as_bool(), stderr(&out))
    };
    assert_eq!(write("local", &[]).0, Some(true));
    assert_eq!(write("local", &[]).1, Some(false), "loopback only: plaintext");
    assert_eq!(write("wide", &["--bind", "0.0.0.0"]).1, Some(true), "a router reachable from other hosts gets TLS");
    assert_eq!(write("peer", &["--peer-router", "tls/10.0.0.1:7447"]).1, Some(true));
    assert_eq!(write("insecure", &["--bind", "0.0.0.0", "--insecure"]).1, Some(false));
    let (locked, _, warned) = write("open", &["--open"]);
    assert_eq!(locked, Some(false));
    assert!(warned.contains("--open"), "an open deployment says so: {warned}");
    assert!(!tmp.path().join("open").join("secrets").exists(), "an open deployment has no credentials");
    let cli = |name: &str| {
        std::fs::read_to_string(tmp.path().join(name).join("secrets").join("cli.json")).expect("cli credential")
    };
    let first = cli("wide");
    write("wide", &["--bind", "0.0.0.0", "--keep-credentials"]);
    assert_eq!(cli("wide"), first, "--keep-credentials keeps them");
    write("wide", &["--bind", "0.0.0.0"]);
    assert_ne!(cli("wide"), first, "written again, the deployment gets fresh credentials");
    let out = cotrack(&[
        "deploy",
        "compose",
        "scenarios/case4.toml",
        "--agents",
        "3",
        "--run",
        "wide",
        "--insecure",
        "--keep-credentials",
        "--out",
        tmp.path().join("wide").to_str().expect("utf-8"),
    ]);
    assert!(
        !out.status.success() && stderr(&out).contains("TLS"),
        "kept credentials must match the TLS choice: {}",
        stderr(&out)
    );
    let out = cotrack(&[
        "deploy",
        "compose",
        "scenarios/case4.toml",
        "--agents",
        "3",
        "--run",
        "peers",
        "--peer-router",
        "tcp/10.0.0.1:7447",
        "--insecure",
        "--out",
        tmp.path().join("peers").to_str().expect("utf-8"),
    ]);
    assert!(
        !out.status.success() && stderr(&out).contains("drop --insecure"),
        "routers connect over TLS: {}",
        stderr(&out)
    );
}

#[test]
fn deploy_errors_say_what_is_wrong() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("d");
    let f = dir.to_str().expect("utf-8");
    let file = dir.join("compose.yaml");
    let cases: [(&[&str], &str); 10] = [
        (
            &["deploy", "compose", "scenarios/case4.toml", "--out", file.to_str().expect("utf-8")],
            "--out is the deployment's directory",
        ),
        (&["deploy", "compose", "scenarios/case4.toml", "--ticks", "5", "--out", f], "--ticks is for --mode realtime"),
        (&["deploy", "compose", "scenarios/case4.toml", "--algorithm", "ckf", "--out", f], "alg1 | alg2"),
        (&["deploy", "compose", "scenarios/case4.toml", "--run", "a/b", "--out", f], "--run a/b"),
        (&["deploy", "compose", "scenarios/missing.toml", "--out", f], "missing.toml"),
        (&["deploy", "up", tmp.path().to_str().expect("utf-8")], "write one with cotrack deploy compose"),
        (
            &["deploy", "compose", "scenarios/case4.toml", "--external-measurements", "--mode", "lockstep", "--out", f],
            "realtime only",
        ),
        (
            &["deploy", "compose", "scenarios/case4.toml", "--external-measurements", "--ticks", "50", "--out", f],
            "no truth to write results against",
        ),
        (
            &["deploy", "compose", "scenarios/case4.toml", "--sensor-start", "up+5", "--out", f],
            "add --external-measurements",
        ),
        (&["deploy", "k8s", "scenarios/case4.toml", "--external-measurements", "--out", f], "--sensor-start UNIX_TIME"),
    ];
    for (args, expected) in cases {
        let out = cotrack(args);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr(&out).contains(expected), "{args:?}: {}", stderr(&out));
    }
}

/// A deployment fed by sensors: no target-sim, a sensor credential per agent, realtime, and a
/// start that `deploy up` sets (`up+S`) or one written once for every host (a Unix time).
#[test]
fn deploy_compose_with_external_measurements_writes_sensors_instead_of_a_target_sim() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let read = |path: std::path::PathBuf| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
            .expect("json")
    };
    let dir = tmp.path().join("after-up");
    let written_at = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock").as_secs_f64();
    let d = dir.to_str().expect("utf-8");
    let out =
        cotrack(&["deploy", "compose", "scenarios/case4.toml", "--agents", "4", "--external-measurements", "--out", d]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("tick 1 20 s after deploy up"), "{}", stderr(&out));
    let compose = read(dir.join("compose.yaml"));
    let services = compose["services"].as_object().expect("services");
    assert!(!services.contains_key("target-sim"), "{:?}", services.keys().collect::<Vec<_>>());
    assert_eq!(services.len(), 4 + 5, "4 agents, two routers, attacker, collector, and the cli service");
    assert_eq!(compose["x-cotrack"]["sensor_start_after_up_s"], 20.0);
    let deployment = read(dir.join("deployment.json"));
    assert_eq!(deployment["mode"], "realtime");
    assert_eq!(deployment["config"]["measurement_source"], "external");
    let start = deployment["sensor_start_unix_s"].as_f64().expect("a start");
    assert!((start - written_at - 20.0).abs() < 10.0, "start {start}, written at {written_at}");
    for i in 0..4 {
        assert!(dir.join(format!("secrets/sensor-{i}.json")).is_file(), "sensor {i}'s credential");
    }
    assert!(!dir.join("secrets/target-sim.json").exists(), "a target-sim credential beside the sensors");
    let router = std::fs::read_to_string(dir.join("router.json5")).expect("router.json5");
    assert!(router.contains("sensor-3"), "no access-control row for sensor 3");

    // A fixed start, as for several hosts and Kubernetes: written once, as given.
    let fixed = tmp.path().join("k8s");
    let out = cotrack(&[
        "deploy",
        "k8s",
        "scenarios/case4.toml",
        "--agents",
        "4",
        "--external-measurements",
        "--sensor-start",
        "1900000000",
        "--out",
        fixed.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(read(fixed.join("deployment.json"))["sensor_start_unix_s"], 1_900_000_000.0);
    for file in ["kustomization.yaml", "manifests.yaml"] {
        let text = std::fs::read_to_string(fixed.join(file)).expect(file);
        assert!(!text.contains("target-sim"), "{file} names a target-sim: {text}");
    }
    // The sensors are outside the cluster: their credentials stay in secrets/ for them, and
    // the router's access control (a ConfigMap) has their rows.
    assert!(fixed.join("secrets/sensor-3.json").is_file());
    assert!(std::fs::read_to_string(fixed.join("router.json5")).expect("router.json5").contains("sensor-3"));
}

/// A process binary given a broken deployment exits 2 (bad input) and says which file.
#[test]
fn a_process_with_a_broken_deployment_exits_2_naming_the_file() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let file = tmp.path().join("deployment.json");
    std::fs::write(&file, "{\"run\": \"x\"}").expect("write");
    for binary in ["cotrack-agent", "cotrack-target-sim", "cotrack-attacker"] {
        let path = std::path::Path::new(env!("CARGO_BIN_EXE_cotrack")).with_file_name(binary);
        let mut args = vec!["--deployment", file.to_str().expect("utf-8"), "-e", "tcp/127.0.0.1:9"];
        if binary == "cotrack-agent" {
            args.extend(["--id", "0"]);
        }
        let out = Command::new(&path).args(&args).output().expect("runs");
        assert_eq!(out.status.code(), Some(2), "{binary}: {}", stderr(&out));
        assert!(stderr(&out).contains("deployment.json"), "{binary}: {}", stderr(&out));
    }
}
