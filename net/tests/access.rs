//! The generated access control on a real zenoh router (in this process, on loopback), with
//! real user/password authentication: who can open a session, and which puts, subscriptions and
//! tokens get through. Every check that something is *not* delivered has, in the same test, an
//! allowed message on the same path that *is* delivered, so a check cannot pass by accident.

use cotrack_core::config::Config as Scenario;
use cotrack_core::world::World;
use cotrack_net::access::{self, Identity};
use cotrack_net::credentials::Credential;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_net::keys::{Keys, Role};
use cotrack_net::ZenohArgs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

const WAIT: Duration = Duration::from_millis(400);

struct Run {
    deployment: Deployment,
    keys: Keys,
    dir: PathBuf,
    endpoint: String,
    _router: zenoh::Session,
}

fn deployment(run: &str, sensed: bool) -> Deployment {
    // The default scenario's size: 20 agents, G(20, 0.5).
    let mut config = Scenario::default();
    config.ticks = 10;
    if sensed {
        config.measurement_source = cotrack_core::config::MeasurementSource::External;
    }
    let world = World::draw(&config, 1).expect("world");
    let mode = if sensed { TickMode::Realtime } else { TickMode::Lockstep };
    let mut d =
        Deployment::of_world(run, cotrack_core::algorithm::Algorithm::Alg2, mode, Some(10), 100, &config, &world)
            .expect("deployment");
    if sensed {
        d.sensor_start_unix_s = Some(1.0e9);
    }
    d
}

fn password(identity: Identity) -> String {
    format!("pw-{}-0123456789", identity.name())
}

impl Run {
    async fn start(name: &str) -> Run {
        Run::start_with(name, &[]).await
    }

    /// A run whose router also knows `extra` (the recorder of `--record-wire`).
    async fn start_with(name: &str, extra: &[Identity]) -> Run {
        Run::start_of(name, extra, false).await
    }

    /// A run whose agents take their ranges from sensors (`measurement_source = external`).
    async fn start_sensed(name: &str) -> Run {
        Run::start_of(name, &[], true).await
    }

    async fn start_of(name: &str, extra: &[Identity], sensed: bool) -> Run {
        let run = format!("{name}-{}", std::process::id());
        let deployment = deployment(&run, sensed);
        let keys = Keys::new(&run).expect("keys");
        let dir = std::env::temp_dir().join(format!("cotrack-access-{run}"));
        std::fs::create_dir_all(&dir).expect("dir");
        let identities = Identity::of_run(&deployment, extra);
        let dictionary: String = identities.iter().map(|i| format!("{}:{}\n", i.name(), password(*i))).collect();
        cotrack_net::credentials::write_private(&dir.join("router.dict"), dictionary.as_bytes()).expect("dictionary");
        for identity in &identities {
            let c = Credential { user: identity.name(), password: password(*identity), tls: None, dictionary: None };
            c.save(&dir.join(format!("{}.json", identity.name()))).expect("credential");
        }
        let router_cred = Credential {
            user: "router".into(),
            password: "router-pw-0123".into(),
            tls: None,
            dictionary: Some("router.dict".into()),
        };
        router_cred.save(&dir.join("router.json")).expect("router credential");
        let acl = access::access_control(&deployment, &identities, false).expect("acl");
        std::fs::write(dir.join("router.json5"), serde_json::json!({ "access_control": acl }).to_string())
            .expect("router config");
        let port = std::net::TcpListener::bind("127.0.0.1:0").expect("port").local_addr().expect("addr").port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let args = ZenohArgs {
            config: Some(dir.join("router.json5").display().to_string()),
            mode: Some(cotrack_net::args::Mode::Router),
            listen: vec![endpoint.clone()],
            credentials: Some(dir.join("router.json")),
            ..ZenohArgs::default()
        };
        let router = tokio::time::timeout(Duration::from_secs(10), cotrack_net::open(&args))
            .await
            .expect("in time")
            .expect("router opens");
        Run { deployment, keys, dir, endpoint, _router: router }
    }

    fn credential(&self, identity: Identity) -> PathBuf {
        self.dir.join(format!("{}.json", identity.name()))
    }

    async fn session(&self, identity: Identity) -> zenoh::Session {
        self.open(Some(&self.credential(identity)))
            .await
            .unwrap_or_else(|e| panic!("{identity:?} opens a session: {e:#}"))
    }

    async fn open(&self, credentials: Option<&Path>) -> anyhow::Result<zenoh::Session> {
        let mut args = ZenohArgs::client_of(&self.endpoint).with_credentials(credentials);
        args.cfg.push("connect/timeout_ms:{ router: -1, peer: -1, client: 2000 }".into());
        tokio::time::timeout(Duration::from_secs(10), cotrack_net::open(&args)).await?
    }

    fn neighbours(&self, i: u32) -> Vec<u32> {
        self.deployment.graph().expect("graph").neighbours(i as usize).to_vec()
    }

    /// An agent that is not a neighbour of `i`, and not `i`.
    fn stranger(&self, i: u32) -> u32 {
        (0..self.deployment.agents()).find(|j| *j != i && !self.neighbours(i).contains(j)).expect("a non-neighbour")
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A subscriber on `key`, counting what arrives.
struct Listener {
    count: Arc<AtomicUsize>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

async fn listen(session: &zenoh::Session, key: &str) -> Listener {
    let count = Arc::new(AtomicUsize::new(0));
    let c = count.clone();
    let sub = session.declare_subscriber(key.to_string()).callback(move |_| {
        c.fetch_add(1, Ordering::SeqCst);
    });
    let sub = tokio::time::timeout(Duration::from_secs(5), sub).await.expect("in time").expect("subscribes");
    Listener { count, _sub: sub }
}

/// Declares a publisher on `key` and puts `n` times; returns how many `listener` saw.
async fn put_seen(session: &zenoh::Session, key: &str, n: usize, listener: &Listener) -> usize {
    let before = listener.count.load(Ordering::SeqCst);
    let publisher = session.declare_publisher(key.to_string()).await.expect("publisher");
    // The subscriber's declaration must reach the publisher first (a put nobody subscribed to is dropped at the source).
    tokio::time::sleep(WAIT).await;
    for _ in 0..n {
        // A denied put still returns Ok: only delivery says anything.
        publisher.put(b"probe".to_vec()).await.expect("put returns Ok");
    }
    settle(listener).await - before
}

/// Waits until none of the counts moves (bounded), and returns them.
async fn settle_all(listeners: &[&Listener]) -> Vec<usize> {
    let counts = || listeners.iter().map(|l| l.count.load(Ordering::SeqCst)).collect::<Vec<_>>();
    let mut last = Vec::new();
    for _ in 0..50 {
        tokio::time::sleep(WAIT).await;
        let now = counts();
        if now == last {
            return now;
        }
        last = now;
    }
    last
}

/// Waits until the count stops moving (bounded), and returns it.
async fn settle(listener: &Listener) -> usize {
    let mut last = usize::MAX;
    for _ in 0..50 {
        tokio::time::sleep(WAIT).await;
        let now = listener.count.load(Ordering::SeqCst);
        if now == last {
            return now;
        }
        last = now;
    }
    last
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_refuses_sessions_without_valid_credentials() {
    let run = Run::start("auth").await;
    let none = run.open(None).await;
    assert!(none.is_err(), "a client without credentials opened a session: is zenoh's auth_usrpwd feature on?");
    let wrong = run.dir.join("wrong.json");
    Credential { user: "agent-3".into(), password: "not-the-password".into(), tls: None, dictionary: None }
        .save(&wrong)
        .expect("save");
    assert!(run.open(Some(&wrong)).await.is_err(), "a wrong password opened a session");
    let unknown = run.dir.join("unknown.json");
    Credential { user: "mallory".into(), password: password(Identity::Agent(3)), tls: None, dictionary: None }
        .save(&unknown)
        .expect("save");
    assert!(run.open(Some(&unknown)).await.is_err(), "an unknown user opened a session");
    let ok = run.open(Some(&run.credential(Identity::Agent(3)))).await;
    assert!(ok.is_ok(), "agent 3's own credential: {:?}", ok.err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_agent_may_write_only_its_own_keys() {
    let run = Run::start("agent-puts").await;
    let (me, victim) = (3u32, run.neighbours(3)[0]);
    let watcher_of_victim = *run.neighbours(victim).iter().find(|w| **w != me).unwrap_or(&me);
    let me_session = run.session(Identity::Agent(me)).await;
    // Agent 3 forging its neighbour's consensus messages: the victim's neighbours see nothing.
    let watcher = run.session(Identity::Agent(watcher_of_victim)).await;
    let on_victim = listen(&watcher, &run.keys.neighbour(victim)).await;
    assert_eq!(
        put_seen(&me_session, &run.keys.neighbour(victim), 20, &on_victim).await,
        0,
        "agent {me} forged agent/{victim}"
    );
    let victim_session = run.session(Identity::Agent(victim)).await;
    assert_eq!(
        put_seen(&victim_session, &run.keys.neighbour(victim), 20, &on_victim).await,
        20,
        "agent {victim}'s own messages arrive"
    );
    // Nor the victim's messages to one neighbour alone (the link keys of equivocation).
    let link = run.keys.neighbour_to(victim, watcher_of_victim);
    let on_link = listen(&watcher, &link).await;
    assert_eq!(put_seen(&me_session, &link, 20, &on_link).await, 0, "agent {me} forged {link}");
    assert_eq!(put_seen(&victim_session, &link, 20, &on_link).await, 20, "agent {victim}'s own link messages arrive");
    // Its own key reaches its neighbours.
    let neighbour = run.session(Identity::Agent(victim)).await;
    let on_me = listen(&neighbour, &run.keys.neighbour(me)).await;
    assert_eq!(
        put_seen(&me_session, &run.keys.neighbour(me), 20, &on_me).await,
        20,
        "agent {me}'s own messages arrive"
    );
    // Measurements, injections, control, compromise and attack commands are not an agent's to send.
    let own = run.session(Identity::Agent(me)).await;
    for (key, rightful) in [
        (run.keys.measurement(me), Identity::TargetSim),
        (run.keys.injection(me), Identity::Attacker),
        (run.keys.control(), Identity::Cli),
        // Only the CLI compromises an agent live: no agent can switch another (or itself) to lying.
        (run.keys.byzantine(me), Identity::Cli),
    ] {
        let listener = listen(&own, &key).await;
        let forger = run.session(Identity::Agent(run.stranger(me))).await;
        assert_eq!(put_seen(&forger, &key, 20, &listener).await, 0, "an agent put on {key}");
        assert_eq!(put_seen(&me_session, &key, 20, &listener).await, 0, "agent {me} put on {key}");
        let sender = run.session(rightful).await;
        assert_eq!(put_seen(&sender, &key, 20, &listener).await, 20, "{rightful:?} on {key}");
    }
    let attacker = run.session(Identity::Attacker).await;
    let commands = listen(&attacker, &run.keys.attack_control()).await;
    assert_eq!(
        put_seen(&me_session, &run.keys.attack_control(), 20, &commands).await,
        0,
        "agent {me} started an attack"
    );
    let cli = run.session(Identity::Cli).await;
    assert_eq!(put_seen(&cli, &run.keys.attack_control(), 20, &commands).await, 20, "the CLI's attack command arrives");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_agent_cannot_see_truth_attack_log_or_others_channels() {
    let run = Run::start("agent-subs").await;
    let me = 3u32;
    let spy = run.session(Identity::Agent(me)).await;
    let collector = run.session(Identity::Collector).await;
    let stranger = run.stranger(me);
    for (key, sender) in [
        (run.keys.truth(), Identity::TargetSim),
        (run.keys.attack_log(), Identity::Attacker),
        (run.keys.announce(), Identity::Attacker),
        (run.keys.measurement(stranger), Identity::TargetSim),
        (run.keys.injection(stranger), Identity::Attacker),
        (run.keys.neighbour(stranger), Identity::Agent(stranger)),
    ] {
        let spying = listen(&spy, &key).await;
        let allowed_watcher = match sender {
            Identity::Agent(s) => run.session(Identity::Agent(run.neighbours(s)[0])).await,
            Identity::TargetSim if key == run.keys.truth() => collector.clone(),
            Identity::Attacker if key == run.keys.attack_log() => collector.clone(),
            Identity::Attacker if key == run.keys.announce() => run.session(Identity::TargetSim).await,
            _ => run.session(Identity::Agent(stranger)).await,
        };
        let rightful = listen(&allowed_watcher, &key).await;
        let from = run.session(sender).await;
        let seen_rightful = put_seen(&from, &key, 10, &rightful).await;
        assert_eq!(seen_rightful, 10, "{key} reaches its rightful subscriber");
        assert_eq!(spying.count.load(Ordering::SeqCst), 0, "agent {me} read {key}");
    }
    // A wildcard subscription sees only what is the agent's own to see.
    let everything = listen(&spy, &run.keys.everything()).await;
    let sim = run.session(Identity::TargetSim).await;
    let own = put_seen(&sim, &run.keys.measurement(me), 5, &everything).await;
    assert_eq!(own, 0, "a subscription on ** is not covered by the agent's literal rules");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_collector_publishes_telemetry_and_only_the_cli_reads_it() {
    let run = Run::start("telemetry").await;
    let key = run.keys.telemetry();
    let cli = run.session(Identity::Cli).await;
    let reader = listen(&cli, &key).await;
    let spy_session = run.session(Identity::Agent(3)).await;
    let spy = listen(&spy_session, &key).await;
    let attacker_session = run.session(Identity::Attacker).await;
    let attacker_spy = listen(&attacker_session, &key).await;
    let collector = run.session(Identity::Collector).await;
    assert_eq!(put_seen(&collector, &key, 20, &reader).await, 20, "the collector's telemetry reaches the CLI");
    assert_eq!(spy.count.load(Ordering::SeqCst), 0, "an agent read the telemetry (ground truth in it)");
    assert_eq!(attacker_spy.count.load(Ordering::SeqCst), 0, "the attacker read the telemetry");
    for forger in [Identity::Agent(3), Identity::Attacker, Identity::TargetSim] {
        let session = run.session(forger).await;
        assert_eq!(put_seen(&session, &key, 20, &reader).await, 0, "{forger:?} forged telemetry");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_attacker_may_inject_but_not_forge_agents_or_measurements() {
    let run = Run::start("attacker").await;
    let attacker = run.session(Identity::Attacker).await;
    let (victim, watcher) = (2u32, run.neighbours(2)[0]);
    let victim_session = run.session(Identity::Agent(victim)).await;
    let watcher_session = run.session(Identity::Agent(watcher)).await;
    let injected = listen(&victim_session, &run.keys.injection(victim)).await;
    assert_eq!(
        put_seen(&attacker, &run.keys.injection(victim), 10, &injected).await,
        10,
        "the modelled attack gets through"
    );
    let measured = listen(&victim_session, &run.keys.measurement(victim)).await;
    assert_eq!(
        put_seen(&attacker, &run.keys.measurement(victim), 10, &measured).await,
        0,
        "the attacker forged a measurement"
    );
    let on_victim = listen(&watcher_session, &run.keys.neighbour(victim)).await;
    assert_eq!(
        put_seen(&attacker, &run.keys.neighbour(victim), 10, &on_victim).await,
        0,
        "the attacker forged agent/{victim}"
    );
    assert_eq!(put_seen(&victim_session, &run.keys.neighbour(victim), 10, &on_victim).await, 10);
    let sim = run.session(Identity::TargetSim).await;
    assert_eq!(put_seen(&sim, &run.keys.measurement(victim), 10, &measured).await, 10);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn of_twenty_agents_putting_on_agent_0_only_agent_0_gets_through() {
    let run = Run::start("many").await;
    let key = run.keys.neighbour(0);
    let watcher = run.session(Identity::Agent(run.neighbours(0)[0])).await;
    let seen = listen(&watcher, &key).await;
    let mut sessions = Vec::new();
    for i in 0..run.deployment.agents() {
        sessions.push(run.session(Identity::Agent(i)).await);
    }
    let mut publishers = Vec::new();
    for s in &sessions {
        publishers.push(s.declare_publisher(key.clone()).await.expect("publisher"));
    }
    tokio::time::sleep(WAIT).await;
    for _ in 0..1000 {
        for p in &publishers {
            p.put(b"probe".to_vec()).await.expect("put returns Ok");
        }
    }
    assert_eq!(settle(&seen).await, 1000, "exactly agent 0's 1000 puts arrive, none of the other 19 agents' 19 000");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_agent_can_announce_only_itself() {
    let run = Run::start("tokens").await;
    let sim = run.session(Identity::TargetSim).await;
    let seen = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let s = seen.clone();
    let _watch = sim
        .liveliness()
        .declare_subscriber(run.keys.alive_all())
        .callback(move |sample| s.lock().expect("lock").push(sample.key_expr().to_string()))
        .await
        .expect("watch");
    let liar = run.session(Identity::Agent(3)).await;
    // A dead agent kept alive by a forged token would hold a lockstep run forever.
    let _forged = liar.liveliness().declare_token(run.keys.alive(Role::Agent, Some(4))).await.expect("token call");
    let _attacker = liar.liveliness().declare_token(run.keys.alive(Role::Attacker, None)).await.expect("token call");
    let _own = liar.liveliness().declare_token(run.keys.alive(Role::Agent, Some(3))).await.expect("token");
    tokio::time::sleep(WAIT * 3).await;
    let seen = seen.lock().expect("lock").clone();
    assert_eq!(seen, vec![run.keys.alive(Role::Agent, Some(3))], "only agent 3's own token is seen");
}

/// `--record-wire`'s recorder reads every channel of the run, literal key by literal key, and
/// sends on none; a run without it has no such identity, and the collector, which writes
/// `--record`, reads no agent's neighbour channel either way.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorder_reads_every_channel_sends_nothing_and_exists_only_when_asked_for() {
    let plain = Run::start("no-recorder").await;
    let stray = plain.dir.join("recorder.json");
    Credential { user: Identity::Recorder.name(), password: password(Identity::Recorder), tls: None, dictionary: None }
        .save(&stray)
        .expect("save");
    assert!(plain.open(Some(&stray)).await.is_err(), "a recorder opened a session in a run that records no wire");
    drop(plain);

    let run = Run::start_with("recorder", &[Identity::Recorder]).await;
    let (me, other) = (3u32, run.neighbours(3)[0]);
    let k = &run.keys;
    // (key, its rightful sender, a rightful reader)
    let channels = [
        (k.neighbour(me), Identity::Agent(me), Identity::Agent(other)),
        (k.neighbour_to(me, other), Identity::Agent(me), Identity::Agent(other)),
        (k.measurement(me), Identity::TargetSim, Identity::Agent(me)),
        (k.injection(me), Identity::Attacker, Identity::Agent(me)),
        (k.report(me), Identity::Agent(me), Identity::Collector),
        (k.truth(), Identity::TargetSim, Identity::Collector),
        (k.attack_log(), Identity::Attacker, Identity::Collector),
        (k.announce(), Identity::Attacker, Identity::TargetSim),
        (k.tick(), Identity::TargetSim, Identity::Attacker),
        (k.control(), Identity::Cli, Identity::Agent(me)),
        (k.byzantine(me), Identity::Cli, Identity::Agent(me)),
        (k.attack_control(), Identity::Cli, Identity::Attacker),
        (k.telemetry(), Identity::Collector, Identity::Cli),
    ];
    let mut sessions: std::collections::BTreeMap<Identity, zenoh::Session> = Default::default();
    for (_, sender, reader) in &channels {
        for identity in [*sender, *reader, Identity::Recorder, Identity::Collector] {
            if let std::collections::btree_map::Entry::Vacant(slot) = sessions.entry(identity) {
                slot.insert(run.session(identity).await);
            }
        }
    }
    let mut listeners = Vec::new();
    for (key, _, reader) in &channels {
        listeners.push((listen(&sessions[&Identity::Recorder], key).await, listen(&sessions[reader], key).await));
    }
    let collector_spying = [
        listen(&sessions[&Identity::Collector], &k.neighbour(me)).await,
        listen(&sessions[&Identity::Collector], &k.neighbour_to(me, other)).await,
    ];
    let put_all = |from: &dyn Fn(Identity) -> Identity| {
        let mut puts = Vec::new();
        for (key, sender, _) in &channels {
            puts.push((key.clone(), sessions[&from(*sender)].clone()));
        }
        async move {
            let mut publishers = Vec::new();
            for (key, session) in &puts {
                publishers.push(session.declare_publisher(key.clone()).await.expect("publisher"));
            }
            tokio::time::sleep(WAIT).await;
            for p in &publishers {
                for _ in 0..10 {
                    p.put(b"probe".to_vec()).await.expect("put returns Ok");
                }
            }
        }
    };
    let every: Vec<&Listener> =
        listeners.iter().flat_map(|(recorder, rightful)| [recorder, rightful]).chain(&collector_spying).collect();
    put_all(&|sender| sender).await;
    let seen = settle_all(&every).await;
    for (n, (key, _, reader)) in channels.iter().enumerate() {
        assert_eq!(seen[2 * n + 1], 10, "{key} reaches {reader:?}");
        assert_eq!(seen[2 * n], 10, "the recorder reads {key}");
    }
    for (n, key) in [k.neighbour(me), k.neighbour_to(me, other)].iter().enumerate() {
        assert_eq!(seen[2 * channels.len() + n], 0, "the collector read {key}");
    }
    put_all(&|_| Identity::Recorder).await;
    let after = settle_all(&every).await;
    for (n, (key, _, reader)) in channels.iter().enumerate() {
        assert_eq!(after[2 * n + 1], 10, "the recorder sent on {key} to {reader:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sensor_feeds_its_own_agent_only_and_exists_only_in_a_run_with_sensors() {
    let plain = Run::start("no-sensors").await;
    let stray = plain.dir.join("sensor-3.json");
    let sensor = Identity::Sensor(3);
    Credential { user: sensor.name(), password: password(sensor), tls: None, dictionary: None }
        .save(&stray)
        .expect("save");
    assert!(plain.open(Some(&stray)).await.is_err(), "a sensor opened a session in a run fed by the target-sim");
    drop(plain);

    let run = Run::start_sensed("sensors").await;
    let (me, other) = (3u32, 4u32);
    let k = &run.keys;
    let sensor = run.session(Identity::Sensor(me)).await;
    let (agent, other_agent) = (run.session(Identity::Agent(me)).await, run.session(Identity::Agent(other)).await);
    let collector = run.session(Identity::Collector).await;
    let own = listen(&agent, &k.range(me)).await;
    let others = listen(&other_agent, &k.range(other)).await;
    let nosy_collector = listen(&collector, &k.range(me)).await;
    // A session of its own: a session's puts reach its own subscribers without the router.
    let ears = run.session(Identity::Sensor(me)).await;
    let sensor_reads = [listen(&ears, &k.neighbour(me)).await, listen(&ears, &k.report(me)).await];
    assert_eq!(put_seen(&sensor, &k.range(me), 20, &own).await, 20, "sensor {me}'s ranges reach agent {me}");
    assert_eq!(settle(&nosy_collector).await, 0, "the collector read a sensor's ranges");
    assert_eq!(put_seen(&sensor, &k.range(other), 20, &others).await, 0, "sensor {me} fed agent {other}");
    // Nor does an agent (or anyone else) forge a sensor, nor a sensor anything else.
    assert_eq!(put_seen(&agent, &k.range(other), 20, &others).await, 0, "agent {me} forged sensor {other}");
    let attacker = run.session(Identity::Attacker).await;
    assert_eq!(put_seen(&attacker, &k.range(other), 20, &others).await, 0, "the attacker forged sensor {other}");
    let neighbour = run.session(Identity::Agent(run.neighbours(me)[0])).await;
    let on_me = listen(&neighbour, &k.neighbour(me)).await;
    assert_eq!(put_seen(&sensor, &k.neighbour(me), 20, &on_me).await, 0, "sensor {me} spoke as agent {me}");
    // What the agent publishes does not reach the sensor.
    put_seen(&agent, &k.neighbour(me), 10, &on_me).await;
    put_seen(&agent, &k.report(me), 10, &sensor_reads[1]).await;
    let heard: Vec<usize> = settle_all(&sensor_reads.iter().collect::<Vec<_>>()).await;
    assert_eq!(heard, vec![0, 0], "a sensor read the run's other channels");
    // Nor is there a target-sim to feed the agents measurements: its credential is refused.
    let target_sim = Identity::TargetSim;
    let stray = run.dir.join("stray-target-sim.json");
    Credential { user: target_sim.name(), password: password(target_sim), tls: None, dictionary: None }
        .save(&stray)
        .expect("save");
    assert!(run.open(Some(&stray)).await.is_err(), "a target-sim opened a session in a run fed by sensors");
}
