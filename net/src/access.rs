//! Who may do what on a run's router: the zenoh `access_control` section, generated from the
//! deployment. Every process is an [`Identity`] with its own user name (and, with TLS, its own
//! certificate common name); default deny; one subject and one policy per identity, with
//! literal keys wherever the deployment knows them (agent i's neighbours, its own channels).
//!
//! zenoh checks a message against the rules of the link it arrives on (ingress) and of each
//! link it leaves on (egress). So delivering agent 3's put on `agent/3` to agent 5 needs agent
//! 3's ingress `put` on `agent/3`, agent 5's egress `put` on it, agent 5's ingress
//! `declare_subscriber` and, because a client sends only what someone subscribed to, agent 3's
//! egress `declare_subscriber` on it. A rule matches only keys it includes: a subscription to
//! `report/*` needs a rule on `report/*`, not on `report/3`.

use crate::channels::Channel;
use crate::deployment::Deployment;
use crate::keys::{Keys, Role};
use crate::ros2;
use serde_json::{json, Value};

/// One process of a run, as the router knows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Identity {
    /// Router `k` of the run: the routers of a network mesh with each other (`cotrack up`'s
    /// two), and a deployment's routers on several hosts connect to each other.
    Router(u32),
    /// Agent `i`.
    Agent(u32),
    /// The target-sim.
    TargetSim,
    /// The modelled threat: it may inject on every measurement channel, and nothing else.
    Attacker,
    /// Reports, truth and ground truth in; answers `status`.
    Collector,
    /// `cotrack status | attack | down | watch`, and the telemetry's readers.
    Cli,
    /// `cotrack bench net`'s latency probe, on keys of its own.
    Probe,
    /// Agent `i`'s ranging sensor, in a run with external measurements: it may publish on
    /// `range/<i>` and nothing else, so a stolen sensor credential feeds one agent at most.
    Sensor(u32),
    /// A wire recorder (`--record-wire`): reads every channel of the run, sends nothing. It
    /// exists only in a run that records its wire: without it no identity reads every
    /// agent's neighbour channel.
    Recorder,
    /// ROS 2 nodes (on `rmw_zenoh_cpp`) of a run with `--ros2`: they may read the agents'
    /// ROS 2 topics and the ROS 2 graph's liveliness tokens of the run's domain, declare their
    /// own tokens, and nothing else: no key of the run, no publication an agent reads.
    Ros2,
}

impl Identity {
    /// The user name, certificate common name and file name of this identity.
    pub fn name(self) -> String {
        match self {
            Identity::Router(k) => format!("router-{k}"),
            Identity::Agent(i) => format!("agent-{i}"),
            Identity::TargetSim => "target-sim".into(),
            Identity::Attacker => "attacker".into(),
            Identity::Collector => "collector".into(),
            Identity::Cli => "cli".into(),
            Identity::Probe => "probe".into(),
            Identity::Recorder => "recorder".into(),
            Identity::Sensor(i) => format!("sensor-{i}"),
            Identity::Ros2 => "ros2".into(),
        }
    }

    /// The identities of a run of `deployment`: every process, the CLI, and `extra`. A run fed
    /// by sensors has a sensor per agent and no target-sim: a target-sim credential nothing
    /// uses would only be one more that could feed every agent if stolen.
    pub fn of_run(deployment: &Deployment, extra: &[Identity]) -> Vec<Identity> {
        let sensed = deployment.sensor_clock().is_some();
        let mut all = if sensed { Vec::new() } else { vec![Identity::TargetSim] };
        all.extend([Identity::Attacker, Identity::Collector, Identity::Cli]);
        all.extend((0..deployment.agents()).map(Identity::Agent));
        if sensed {
            all.extend((0..deployment.agents()).map(Identity::Sensor));
        }
        if deployment.ros2_domain.is_some() {
            all.push(Identity::Ros2);
        }
        all.extend_from_slice(extra);
        all
    }
}

#[derive(Clone, Copy)]
enum Flow {
    In,
    Out,
}

/// Messages a rule covers (zenoh's names).
const PUT: &str = "put";
const SUB: &str = "declare_subscriber";
const QUERY: &str = "query";
const REPLY: &str = "reply";
const QUERYABLE: &str = "declare_queryable";
const TOKEN: &str = "liveliness_token";
const WATCH: &str = "declare_liveliness_subscriber";
const LIVELINESS_QUERY: &str = "liveliness_query";
/// What routers pass between them.
const EVERY_MESSAGE: &[&str] = &[PUT, "delete", SUB, QUERY, REPLY, QUERYABLE, TOKEN, WATCH, LIVELINESS_QUERY];

struct Grant {
    flow: Flow,
    messages: &'static [&'static str],
    keys: Vec<String>,
}

fn grant(flow: Flow, messages: &'static [&'static str], keys: Vec<String>) -> Grant {
    Grant { flow, messages, keys }
}

/// What `identity` may send (In: to the router) and receive (Out: from it).
fn grants(
    identity: Identity,
    deployment: &Deployment,
    keys: &Keys,
    neighbours: &[Vec<u32>],
    shutdown_by_collector: bool,
) -> Vec<Grant> {
    use Flow::{In, Out};
    let n = deployment.agents();
    let every = |f: &dyn Fn(u32) -> String| (0..n).map(f).collect::<Vec<_>>();
    // Its own token, for `cotrack health` of the process (a liveliness query and its answer).
    let own_token = |role: Role, id: Option<u32>| {
        vec![
            grant(In, &[TOKEN, LIVELINESS_QUERY], vec![keys.alive(role, id)]),
            grant(Out, &[TOKEN], vec![keys.alive(role, id)]),
        ]
    };
    match identity {
        Identity::Router(_) => {
            // A run's routers forward its keys between them, and with --ros2 the domain's
            // topics and graph (outside `cotrack/`; `@ros2_lv` matches no wildcard but itself).
            let mut all = vec![keys.everything()];
            if let Some(domain) = deployment.ros2_domain {
                all.extend([ros2::all_topics(domain), ros2::all_tokens(domain)]);
            }
            vec![grant(In, EVERY_MESSAGE, all.clone()), grant(Out, EVERY_MESSAGE, all)]
        }
        Identity::Agent(i) => {
            let around = &neighbours[i as usize];
            let mut from_neighbours: Vec<String> = around.iter().map(|&j| keys.neighbour(j)).collect();
            // A message for it alone, from each neighbour (equivocation is the only sender).
            from_neighbours.extend(around.iter().map(|&j| keys.neighbour_to(j, i)));
            let to_each: Vec<String> = around.iter().map(|&j| keys.neighbour_to(i, j)).collect();
            let mut inbound = from_neighbours.clone();
            inbound.extend([keys.measurement(i), keys.injection(i), keys.byzantine(i), keys.control()]);
            if deployment.sensor_clock().is_some() {
                inbound.push(keys.range(i));
            }
            let mut watched: Vec<String> = around.iter().map(|&j| keys.alive(Role::Agent, Some(j))).collect();
            watched.push(keys.alive(Role::TargetSim, None));
            let mut g = vec![
                grant(In, &[PUT], [vec![keys.neighbour(i), keys.report(i)], to_each.clone()].concat()),
                grant(In, &[SUB], inbound.clone()),
                grant(Out, &[PUT], inbound),
                // Who listens to what it publishes: its neighbours, the collector and the target-sim.
                grant(Out, &[SUB], [vec![keys.neighbour(i), keys.report(i), keys.all_reports()], to_each].concat()),
                grant(In, &[WATCH], vec![keys.alive_all()]),
                grant(Out, &[TOKEN], watched),
            ];
            g.extend(own_token(Role::Agent, Some(i)));
            if let Some(domain) = deployment.ros2_domain {
                let topics = vec![ros2::Topic::estimate(i).key(domain), ros2::Topic::diagnostics().key(domain)];
                g.extend([
                    grant(In, &[PUT], topics),
                    // Whatever a ROS 2 node subscribes to in the domain that its topics fall in.
                    grant(Out, &[SUB], vec![ros2::all_topics(domain)]),
                    grant(In, &[TOKEN], vec![ros2::agent_tokens(domain, i)]),
                ]);
            }
            g
        }
        Identity::TargetSim => {
            let mut out = every(&|i| keys.measurement(i));
            out.extend([keys.truth(), keys.tick()]);
            let inbound = vec![keys.all_reports(), keys.announce(), keys.control()];
            let mut g = vec![
                grant(In, &[PUT], out.clone()),
                grant(Out, &[SUB], out),
                grant(In, &[SUB], inbound.clone()),
                grant(Out, &[PUT], inbound),
                // Restarted into a realtime run, it asks the collector which tick it was at.
                grant(In, &[QUERY], vec![keys.status()]),
                grant(Out, &[QUERYABLE, REPLY], vec![keys.status()]),
                grant(In, &[WATCH], vec![keys.alive_all()]),
                grant(
                    Out,
                    &[TOKEN],
                    vec![
                        keys.alive_every(Role::Agent),
                        keys.alive(Role::Attacker, None),
                        keys.alive(Role::Collector, None),
                    ],
                ),
            ];
            g.extend(own_token(Role::TargetSim, None));
            g
        }
        Identity::Attacker => {
            let mut out = every(&|i| keys.injection(i));
            out.extend([keys.announce(), keys.attack_log()]);
            let inbound = vec![keys.tick(), keys.attack_control(), keys.control()];
            let mut g = vec![
                grant(In, &[PUT], out.clone()),
                grant(Out, &[SUB], out),
                grant(In, &[SUB], inbound.clone()),
                grant(Out, &[PUT], inbound),
            ];
            g.extend(own_token(Role::Attacker, None));
            g
        }
        Identity::Collector => {
            let inbound = vec![keys.all_reports(), keys.truth(), keys.attack_log(), keys.control()];
            let mut g = vec![
                grant(In, &[SUB], inbound.clone()),
                grant(Out, &[PUT], inbound),
                grant(In, &[QUERYABLE, REPLY], vec![keys.status()]),
                grant(Out, &[QUERY], vec![keys.status()]),
                // Each tick as JSON, for the CLI's dashboard and any client with its credential.
                grant(In, &[PUT], vec![keys.telemetry()]),
                grant(Out, &[SUB], vec![keys.telemetry()]),
                grant(In, &[WATCH], vec![keys.alive_all()]),
                grant(Out, &[TOKEN], vec![keys.alive_every(Role::Agent), keys.alive(Role::TargetSim, None)]),
            ];
            if shutdown_by_collector {
                // A collector of a run with a fixed number of ticks ends it once the results are written.
                g.extend([grant(In, &[PUT], vec![keys.control()]), grant(Out, &[SUB], vec![keys.control()])]);
            }
            g.extend(own_token(Role::Collector, None));
            g
        }
        Identity::Cli => {
            let mut commands = every(&|i| keys.byzantine(i));
            commands.extend([keys.attack_control(), keys.control()]);
            vec![
                grant(In, &[PUT], commands.clone()),
                grant(Out, &[SUB], commands),
                grant(In, &[QUERY], vec![keys.status()]),
                grant(Out, &[QUERYABLE, REPLY], vec![keys.status()]),
                grant(In, &[SUB], vec![keys.telemetry()]),
                grant(Out, &[PUT], vec![keys.telemetry()]),
            ]
        }
        Identity::Probe => {
            vec![grant(In, &[PUT, SUB], vec![keys.probe_all()]), grant(Out, &[PUT, SUB], vec![keys.probe_all()])]
        }
        Identity::Sensor(i) => vec![grant(In, &[PUT], vec![keys.range(i)]), grant(Out, &[SUB], vec![keys.range(i)])],
        Identity::Ros2 => {
            let Some(domain) = deployment.ros2_domain else { return Vec::new() };
            let mut topics = every(&|i| ros2::Topic::estimate(i).key(domain));
            topics.push(ros2::Topic::diagnostics().key(domain));
            let graph = vec![ros2::all_tokens(domain)];
            vec![
                grant(In, &[SUB], vec![ros2::all_topics(domain)]),
                grant(Out, &[PUT], topics),
                grant(In, &[TOKEN, WATCH, LIVELINESS_QUERY], graph.clone()),
                grant(Out, &[TOKEN], graph),
            ]
        }
        Identity::Recorder => {
            // Literal keys, as every other row: a subscription's key must be one the
            // publisher's egress rule names, or the publisher never sends for it.
            let every: Vec<String> = Channel::every(neighbours).into_iter().map(|c| c.key(keys)).collect();
            vec![grant(In, &[SUB], every.clone()), grant(Out, &[PUT], every)]
        }
    }
}

/// The `access_control` section for `identities` of the run of `deployment`. With `tls`, a
/// subject is its user name *and* its certificate's common name, over TLS links only. A router
/// is its certificate's common name over TLS links, with or without `tls`: zenoh's password
/// proves only the side that opens a link, so a router that connects to another knows that
/// one by its certificate alone, and routers of a run connect to each other over mutual TLS
/// whether their clients use it or not.
pub fn access_control(deployment: &Deployment, identities: &[Identity], tls: bool) -> anyhow::Result<Value> {
    let keys = Keys::new(&deployment.run)?;
    let graph = deployment.graph()?;
    let neighbours: Vec<Vec<u32>> = (0..graph.len()).map(|i| graph.neighbours(i).to_vec()).collect();
    let shutdown_by_collector = deployment.ticks.is_some();
    let (mut rules, mut subjects, mut policies) = (Vec::new(), Vec::new(), Vec::new());
    for &identity in identities {
        let name = identity.name();
        let mut ids = Vec::new();
        for (n, g) in grants(identity, deployment, &keys, &neighbours, shutdown_by_collector).into_iter().enumerate() {
            let id = format!("{name}-{n}");
            let flow = match g.flow {
                Flow::In => "ingress",
                Flow::Out => "egress",
            };
            rules.push(json!({ "id": id, "messages": g.messages, "flows": [flow], "permission": "allow", "key_exprs": g.keys }));
            ids.push(id);
        }
        let subject = if matches!(identity, Identity::Router(_)) {
            // Only the run's CA signs a certificate of this common name.
            json!({ "id": name, "cert_common_names": [name], "link_protocols": ["tls"] })
        } else if tls {
            json!({ "id": name, "usernames": [name], "cert_common_names": [name], "link_protocols": ["tls"] })
        } else {
            json!({ "id": name, "usernames": [name] })
        };
        subjects.push(subject);
        policies.push(json!({ "id": name, "rules": ids, "subjects": [name] }));
    }
    Ok(
        json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_what_the_dictionary_and_certificates_use() {
        assert_eq!(Identity::Agent(7).name(), "agent-7");
        assert_eq!(Identity::TargetSim.name(), "target-sim");
    }

    #[test]
    fn a_subject_is_its_name_and_with_tls_its_certificate_too_a_router_its_certificate_always() {
        let mut config = cotrack_core::config::Config::default();
        config.agents = 4;
        let world = cotrack_core::world::World::draw(&config, 1).expect("world");
        let d = Deployment::of_world(
            "t",
            cotrack_core::algorithm::Algorithm::Alg2,
            crate::deployment::TickMode::Lockstep,
            Some(5),
            100,
            &config,
            &world,
        )
        .expect("deployment");
        let acl = access_control(&d, &Identity::of_run(&d, &[Identity::Router(0)]), true).expect("acl");
        let subject = |id: &str| {
            acl["subjects"].as_array().expect("subjects").iter().find(|s| s["id"] == id).cloned().expect("subject")
        };
        assert_eq!(subject("agent-2")["usernames"], json!(["agent-2"]));
        assert_eq!(subject("agent-2")["cert_common_names"], json!(["agent-2"]));
        assert!(subject("router-0").get("usernames").is_none());
        assert_eq!(subject("router-0")["cert_common_names"], json!(["router-0"]));
        let plain =
            access_control(&d, &Identity::of_run(&d, &[Identity::Router(0), Identity::Router(1)]), false).expect("acl");
        let plain_subject = |id: &str| {
            plain["subjects"].as_array().expect("subjects").iter().find(|s| s["id"] == id).cloned().expect("subject")
        };
        assert!(plain_subject("agent-2").get("cert_common_names").is_none());
        // Without TLS for the clients, routers still know each other by certificate only.
        assert_eq!(
            plain_subject("router-1"),
            json!({ "id": "router-1", "cert_common_names": ["router-1"], "link_protocols": ["tls"] })
        );
        assert_eq!(plain["default_permission"], "deny");
    }
}
