//! One hosted agent's own zenoh session: its credential, its subscriptions (measurement,
//! injections, compromise commands, and the neighbours that are not in this process), its
//! publishers and its liveliness token. Every hosted agent has one, so the router's access
//! control sees each agent as itself, host process or not.

use crate::ros2_out::Ros2Out;
use crate::Input;
use anyhow::Result;
use cotrack_core::ids::AgentId;
use cotrack_core::wire::NeighborMessage;
use cotrack_net::deployment::Deployment;
use cotrack_net::keys::{Keys, Role};
use cotrack_net::messages::{self, ByzantineCommand, Drops, InjectionMsg, MeasurementMsg, RangeMsg};
use cotrack_net::presence;
use cotrack_net::ZenohArgs;
use cotrack_net::ZenohResultExt;
use serde::de::DeserializeOwned;
use std::sync::mpsc::Sender;
use std::sync::Arc;

pub struct Link {
    pub session: zenoh::Session,
    pub out: zenoh::pubsub::Publisher<'static>,
    pub reports: zenoh::pubsub::Publisher<'static>,
    /// Messages of this agent's subscriptions that did not decode or were refused.
    pub drops: Arc<Drops>,
    /// Its ROS 2 node, in a run with `--ros2`.
    pub ros2: Option<Ros2Out>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    token: Option<zenoh::liveliness::LivelinessToken>,
}

/// Subscribes `key`, turning each decoded message into an `Input`.
async fn forward<T, F>(
    session: &zenoh::Session,
    key: String,
    run: String,
    drops: Arc<Drops>,
    tx: Sender<Input>,
    wrap: F,
) -> Result<zenoh::pubsub::Subscriber<()>>
where
    T: DeserializeOwned + Send + 'static,
    F: Fn(T) -> Result<Input, messages::DecodeError> + Send + Sync + 'static,
{
    cotrack_net::subscribe(session, key, run, drops, move |m: T, _key: &str| {
        let _ = tx.send(wrap(m)?);
        Ok(())
    })
    .await
}

/// Subscribes the agent's sensor channel: JSON readings, not postcard envelopes (a sensor is
/// written in any language). One that does not parse is counted and logged once.
async fn sensor(
    session: &zenoh::Session,
    key: String,
    slot: usize,
    drops: Arc<Drops>,
    tx: Sender<Input>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    Ok(session
        .declare_subscriber(key.clone())
        .callback(move |sample| match serde_json::from_slice::<RangeMsg>(&sample.payload().to_bytes()) {
            Ok(reading) => {
                let _ = tx.send(Input::Range(slot, reading));
            }
            Err(e) => drops.record(
                "range_malformed",
                &format!("a reading on {} that is not a range's JSON: {e}", sample.key_expr()),
            ),
        })
        .await
        .doing(|| format!("subscribing to {key}"))?)
}

impl Link {
    /// Opens agent `id`'s session (hosted as `slot`) and subscribes what it reads over zenoh:
    /// `remote` are its neighbours in other processes. With sensors in `deployment`, it reads
    /// its sensor; with ROS 2 out, it is a ROS 2 node too.
    pub async fn open(
        zenoh: &ZenohArgs,
        keys: &Keys,
        id: u32,
        slot: usize,
        remote: &[u32],
        tx: &Sender<Input>,
        deployment: &Deployment,
    ) -> Result<Link> {
        let (sensed, ros2_domain) = (deployment.sensor_clock().is_some(), deployment.ros2_domain);
        let session = cotrack_net::open(zenoh).await.map_err(|e| e.context(format!("agent {id}")))?;
        let drops = Arc::new(Drops::default());
        let run = keys.run().to_string();
        let mut subscribers = Vec::new();
        for &j in remote {
            // What j sends to all its neighbours, and what it sends to this agent alone.
            for key in [keys.neighbour(j), keys.neighbour_to(j, id)] {
                subscribers.push(
                    forward::<NeighborMessage, _>(&session, key, run.clone(), drops.clone(), tx.clone(), move |m| {
                        messages::check_sender(Some(AgentId(j)), m.sender)?;
                        Ok(Input::Neighbour(slot, m))
                    })
                    .await?,
                );
            }
        }
        subscribers.push(
            forward::<MeasurementMsg, _>(
                &session,
                keys.measurement(id),
                run.clone(),
                drops.clone(),
                tx.clone(),
                move |m| {
                    messages::check_sender(Some(AgentId(id)), m.agent)?;
                    Ok(Input::Measurement(slot, m))
                },
            )
            .await?,
        );
        if sensed {
            subscribers.push(sensor(&session, keys.range(id), slot, drops.clone(), tx.clone()).await?);
        }
        subscribers.push(
            forward::<InjectionMsg, _>(
                &session,
                keys.injection(id),
                run.clone(),
                drops.clone(),
                tx.clone(),
                move |m| {
                    messages::check_sender(Some(AgentId(id)), m.agent)?;
                    Ok(Input::Injection(slot, m))
                },
            )
            .await?,
        );
        subscribers.push(
            forward::<ByzantineCommand, _>(&session, keys.byzantine(id), run, drops.clone(), tx.clone(), move |c| {
                Ok(Input::Byzantine(slot, c))
            })
            .await?,
        );
        // Each agent sees its own neighbours' tokens (and the target-sim's), no others: the
        // router's access control shows a session only those.
        let t = tx.clone();
        subscribers.push(
            presence::watch(&session, keys, move |p| {
                let _ = t.send(Input::Presence(p));
            })
            .await?,
        );
        let out = cotrack_net::publisher(&session, keys.neighbour(id)).await?;
        let reports = cotrack_net::publisher(&session, keys.report(id)).await?;
        let ros2 = match ros2_domain {
            Some(domain) => Some(Ros2Out::open(&session, domain, id).await?),
            None => None,
        };
        Ok(Link { session, out, reports, drops, ros2, subscribers, token: None })
    }

    /// The run's shutdown, read once per process (on its first agent's session).
    pub async fn watch_shutdown(&mut self, keys: &Keys, tx: &Sender<Input>) -> Result<()> {
        let t = tx.clone();
        self.subscribers.push(
            cotrack_net::on_shutdown(&self.session, keys, self.drops.clone(), move || {
                let _ = t.send(Input::Shutdown);
            })
            .await?,
        );
        Ok(())
    }

    /// Declares the agent present: only once every subscription of it is in place, since a
    /// neighbour starts sending when it sees the token.
    pub async fn announce(&mut self, keys: &Keys, id: u32) -> Result<()> {
        self.token = Some(presence::announce(&self.session, keys, Role::Agent, Some(id)).await?);
        Ok(())
    }

    /// Closing writes what is still queued onto the wire (zenoh drains its transmission
    /// pipeline on close): the last reports reach the router without a sleep.
    pub async fn close(self, id: u32) -> Result<()> {
        drop(self.subscribers);
        drop(self.ros2);
        drop(self.token);
        Ok(self.session.close().await.doing(|| format!("agent {id}: closing the session"))?)
    }
}
