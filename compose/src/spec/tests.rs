use super::*;

fn spec() -> ComposeSpec<'static> {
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
        tls: false,
        hosts: &[],
        swarm: None,
    }
}

fn command(s: &Value) -> Vec<&str> {
    s["command"].as_array().expect("command").iter().filter_map(Value::as_str).collect()
}

fn volumes(s: &Value) -> Vec<&str> {
    s["volumes"].as_array().expect("volumes").iter().filter_map(Value::as_str).collect()
}

#[test]
fn one_service_per_process_each_a_client_of_every_router_by_name() {
    let v = spec().to_value();
    assert!(v.get("version").is_none(), "Compose Specification: no version key");
    let services = v["services"].as_object().expect("services");
    let names: Vec<&str> = services.keys().map(String::as_str).collect();
    for name in ["router-0", "router-1", "target-sim", "attacker", "collector", "agent-0", "agent-1", "agent-2", "cli"]
    {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    assert_eq!(services.len(), 9);
    for (name, s) in services.iter().filter(|(n, _)| *n != "cli") {
        assert_eq!(s["networks"], json!(["cotrack"]), "{name}");
        assert_eq!(s["labels"]["project"], "cotrack", "{name}");
        assert!(s["healthcheck"]["test"][0] == "CMD", "{name} has a healthcheck");
        assert!(s["restart"].is_string(), "{name} has a restart policy");
        let command = command(s);
        if !name.starts_with("router-") {
            assert_eq!(
                s["dns_opt"],
                json!(["timeout:1", "attempts:2"]),
                "{name} does not hang on a lookup when cut off"
            );
            assert!(
                command.windows(2).any(|w| w == ["--config", "/etc/cotrack/zenoh.json5"]),
                "{name} reads the zenoh settings"
            );
            for router in ["router-0", "router-1"] {
                assert!(
                    command.windows(2).any(|w| w == ["--connect", &format!("tcp/{router}:7447")]),
                    "{name} can fail over to {router}: {command:?}"
                );
                assert_eq!(s["depends_on"][router]["condition"], "service_healthy");
            }
        }
    }
    assert_eq!(services["agent-2"]["command"][1], "2");
    assert_eq!(v["networks"]["cotrack"]["name"], "cotrack-t-net");
    assert_eq!(services["router-0"]["ports"], json!(["127.0.0.1:7447:7447"]));
    assert_eq!(
        services["router-1"]["ports"],
        json!(["127.0.0.1:7448:7447"]),
        "router k on the k-th port after the first"
    );
    assert_eq!(services["cli"]["environment"]["COTRACK_CONNECT"], "tcp/router-0:7447,tcp/router-1:7447");
    assert_eq!(services["cli"]["profiles"], json!(["cli"]), "the CLI service starts only when run");
}

#[test]
fn each_container_mounts_its_own_credential_and_no_other() {
    let v = spec().to_value();
    for (name, s) in v["services"].as_object().expect("services") {
        let secrets: Vec<&str> = volumes(s).into_iter().filter(|m| m.starts_with("./secrets/")).collect();
        let own = format!("./secrets/{name}.json:{CREDENTIAL}:ro");
        assert!(secrets.contains(&own.as_str()), "{name} mounts {secrets:?}");
        let expected = if name.starts_with("router-") { 2 } else { 1 };
        assert_eq!(secrets.len(), expected, "{name} mounts only its own: {secrets:?}");
        assert_eq!(s["environment"]["COTRACK_CREDENTIALS"], CREDENTIAL, "{name}: the environment names a path");
        if name != "cli" {
            assert!(command(s).windows(2).any(|w| w == ["--credentials", CREDENTIAL]), "{name}");
        }
    }
    for router in ["router-0", "router-1"] {
        assert!(
            command(&v["services"][router]).windows(2).any(|w| w == ["--config", "/etc/cotrack/router.json5"]),
            "{router} reads its access control"
        );
    }
    let mut open = spec();
    open.locked = false;
    let v = open.to_value();
    for (name, s) in v["services"].as_object().expect("services") {
        assert!(!volumes(s).iter().any(|m| m.contains("secrets")), "{name} of an open deployment mounts no credential");
    }
}

#[test]
fn with_tls_every_endpoint_is_tls() {
    let mut s = spec();
    s.tls = true;
    let v = s.to_value();
    assert!(command(&v["services"]["router-1"]).windows(2).any(|w| w == ["--listen", "tls/0.0.0.0:7447"]));
    assert!(command(&v["services"]["agent-0"]).windows(2).any(|w| w == ["--connect", "tls/router-1:7447"]));
    assert_eq!(v["services"]["cli"]["environment"]["COTRACK_CONNECT"], "tls/router-0:7447,tls/router-1:7447");
    assert_eq!(v["x-cotrack"]["tls"], true);
}

#[test]
fn a_router_of_a_deployment_over_several_hosts_connects_to_the_others() {
    let peers = ["tls/10.0.0.1:7447".to_string()];
    let mut s = spec();
    s.peer_routers = &peers;
    s.bind = "0.0.0.0";
    let v = s.to_value();
    for router in ["router-0", "router-1"] {
        assert!(
            command(&v["services"][router]).windows(2).any(|w| w == ["--connect", "tls/10.0.0.1:7447"]),
            "{router}"
        );
    }
    assert_eq!(v["services"]["router-0"]["ports"], json!(["0.0.0.0:7447:7447"]));
}

#[test]
fn the_zenoh_settings_turn_multicast_off_and_shorten_the_lease() {
    let text = zenoh_config(3000).expect("text");
    let body: String = text.lines().filter(|l| !l.starts_with("//")).collect::<Vec<_>>().join("\n");
    let v: Value = serde_json::from_str(&body).expect("json");
    assert_eq!(v["scouting"]["multicast"]["enabled"], false);
    assert_eq!(v["transport"]["link"]["tx"]["lease"], 3000);
    assert_eq!(v["connect"]["retry"]["period_max_ms"], 1000);
    let mut config = zenoh::Config::from_json5(&text).expect("zenoh reads it");
    assert!(config.insert_json5("mode", "\"client\"").is_ok());
    let router =
        router_config(3000, json!({ "transport": { "unicast": { "accept_timeout": 5000 } } })).expect("router");
    let config = zenoh::Config::from_json5(&router).expect("zenoh reads it");
    assert_eq!(config.get_json("transport/unicast/accept_timeout").expect("key"), "5000");
    assert_eq!(config.get_json("transport/link/tx/lease").expect("key"), "3000", "merged, not replaced");
}

#[test]
fn only_a_results_collector_mounts_the_results_directory() {
    let mut s = spec();
    let v = s.to_value();
    assert_eq!(v["services"]["collector"]["restart"], "no");
    assert!(volumes(&v["services"]["collector"]).iter().any(|m| m.ends_with(RESULTS)));
    s.results = false;
    s.locked = false;
    let v = s.to_value();
    assert_eq!(volumes(&v["services"]["collector"]).len(), 2);
    assert_eq!(
        v["services"]["collector"]["command"],
        json!([
            "collect",
            "--deployment",
            "/etc/cotrack/deployment.json",
            "--config",
            "/etc/cotrack/zenoh.json5",
            "--connect",
            "tcp/router-0:7447",
            "--connect",
            "tcp/router-1:7447"
        ])
    );
}

#[test]
fn the_routers_mesh_over_tls_when_locked_each_dialling_those_before_it() {
    let v = spec().to_value();
    let (r0, r1) = (command(&v["services"]["router-0"]), command(&v["services"]["router-1"]));
    assert!(r0.windows(2).any(|w| w == ["--listen", "tls/0.0.0.0:7448"]), "{r0:?}");
    assert!(!r0.contains(&"--connect"), "router 0 dials nobody: {r0:?}");
    assert!(r1.windows(2).any(|w| w == ["--connect", "tls/router-0:7448"]), "{r1:?}");
    assert_eq!(v["x-cotrack"]["routers"], 2);
    let mut open = spec();
    open.locked = false;
    let v = open.to_value();
    assert!(
        command(&v["services"]["router-1"]).windows(2).any(|w| w == ["--connect", "tcp/router-0:7448"]),
        "open: a plain mesh"
    );
    let mut one = spec();
    one.routers = 1;
    let v = one.to_value();
    assert!(v["services"].get("router-1").is_none());
    assert!(!command(&v["services"]["router-0"]).iter().any(|a| a.contains("7448")), "one router listens for no mesh");
}
#[test]
fn an_agent_host_container_runs_its_agents_with_their_credentials_and_no_others() {
    let hosts = [vec![0, 2], vec![1]];
    let mut s = spec();
    s.hosts = &hosts;
    let v = s.to_value();
    let services = v["services"].as_object().expect("services");
    assert!(!services.contains_key("agent-0"), "no container per agent beside the hosts");
    let host = &v["services"]["agent-host-0"];
    let cmd = command(host);
    assert!(cmd.windows(2).any(|w| w == ["--ids", "0,2"]), "{cmd:?}");
    assert!(cmd.windows(2).any(|w| w == ["--credentials", HOST_CREDENTIALS]), "{cmd:?}");
    let mounts = volumes(host);
    let secrets: Vec<&&str> = mounts.iter().filter(|m| m.starts_with("./secrets/")).collect();
    assert_eq!(
        secrets,
        [
            &"./secrets/agent-0.json:/run/secrets/agents/agent-0.json:ro",
            &"./secrets/agent-2.json:/run/secrets/agents/agent-2.json:ro"
        ]
    );
    let check: Vec<&str> =
        host["healthcheck"]["test"].as_array().expect("test").iter().filter_map(Value::as_str).collect();
    assert!(check.windows(2).any(|w| w == ["--credentials", "/run/secrets/agents/agent-0.json"]), "{check:?}");
    assert!(check.windows(2).any(|w| w == ["--id", "0"]), "{check:?}");
    assert!(command(&v["services"]["agent-host-1"]).windows(2).any(|w| w == ["--ids", "1"]));
}

#[test]
fn a_recorded_deployment_gives_its_collector_the_recording_and_the_results_volume() {
    let mut realtime = spec();
    realtime.results = false;
    let plain = realtime.to_value();
    assert!(!command(&plain["services"]["collector"]).contains(&"--record"));
    assert!(!volumes(&plain["services"]["collector"]).iter().any(|v| v.starts_with("./results:")));
    realtime.record = true;
    let recorded = realtime.to_value();
    let collector = &recorded["services"]["collector"];
    assert!(
        command(collector).windows(2).any(|w| w == ["--record", "/var/lib/cotrack/results/recording.mcap"]),
        "{:?}",
        command(collector)
    );
    assert!(volumes(collector).contains(&"./results:/var/lib/cotrack/results"), "{:?}", volumes(collector));
    assert!(!command(collector).contains(&"--record-wire"));
    assert!(!volumes(collector).iter().any(|v| v.contains("recorder")), "a recorder credential without --record-wire");
    // With the wire: the recorder's own credential, mounted beside the collector's and named.
    realtime.record_wire = true;
    let wired = realtime.to_value();
    let collector = &wired["services"]["collector"];
    assert!(
        command(collector).windows(2).any(|w| w == ["--recorder-credentials", "/run/secrets/cotrack-recorder.json"]),
        "{:?}",
        command(collector)
    );
    assert!(
        volumes(collector).contains(&"./secrets/recorder.json:/run/secrets/cotrack-recorder.json:ro"),
        "{:?}",
        volumes(collector)
    );
    assert!(
        volumes(collector).contains(&"./secrets/collector.json:/run/secrets/cotrack.json:ro"),
        "{:?}",
        volumes(collector)
    );
}

#[test]
fn a_deployment_fed_by_sensors_has_no_target_sim_and_says_when_deploy_up_starts_its_clock() {
    let mut fed = spec();
    fed.results = false;
    fed.sensors = true;
    fed.sensor_start_after_up_s = Some(20.0);
    let v = fed.to_value();
    let services = v["services"].as_object().expect("services");
    assert!(!services.contains_key("target-sim"), "{:?}", services.keys().collect::<Vec<_>>());
    for name in ["router-0", "router-1", "attacker", "collector", "agent-0", "agent-1", "agent-2", "cli"] {
        assert!(services.contains_key(name), "{name} missing");
    }
    assert_eq!(v["x-cotrack"]["sensor_start_after_up_s"], 20.0);
    assert!(spec().to_value()["x-cotrack"].get("sensor_start_after_up_s").is_none());
}
