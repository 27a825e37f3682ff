//! ROS 2 out (`--ros2`): a hosted agent as the ROS 2 node `/cotrack/agent_<i>` on its own
//! session, publishing its estimate and its detector after each tick with the key
//! expressions, liveliness tokens and attachments of `rmw_zenoh` ([`cotrack_net::ros2`]).
//! It reads nothing: what ROS 2 nodes do cannot reach the agent.

use anyhow::Result;
use cotrack_net::messages::TickReportMsg;
use cotrack_net::ros2::{self, msgs, report, Attachment, NodeNames, Topic};
use cotrack_net::ZenohResultExt;
use zenoh::Wait;

/// One ROS 2 publisher: its zenoh publisher, GID and next sequence number.
struct RosPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
    _token: zenoh::liveliness::LivelinessToken,
}

async fn token(session: &zenoh::Session, key: String) -> Result<zenoh::liveliness::LivelinessToken> {
    Ok(session.liveliness().declare_token(key.clone()).await.doing(|| format!("declaring the ROS 2 token {key}"))?)
}

impl RosPublisher {
    /// The publisher `entity_id` of the node `names` on `topic`: the zenoh publisher first,
    /// then its token, which tells ROS 2 nodes it is there.
    async fn declare(session: &zenoh::Session, names: &NodeNames, entity_id: u8, topic: Topic) -> Result<RosPublisher> {
        let key = topic.key(names.domain);
        let publisher =
            session.declare_publisher(key.clone()).await.doing(|| format!("declaring the ROS 2 publisher {key}"))?;
        let token = token(session, names.publisher_token(u32::from(entity_id), &topic)).await?;
        Ok(RosPublisher {
            publisher,
            gid: ros2::gid(session.zid().to_le_bytes(), entity_id),
            sequence: 0,
            _token: token,
        })
    }

    fn put(&mut self, payload: Vec<u8>, unix_ns: i64) -> Result<()> {
        self.sequence += 1;
        let attachment = Attachment { sequence: self.sequence, source_unix_ns: unix_ns, gid: self.gid };
        self.publisher
            .put(payload)
            .attachment(attachment.to_bytes().to_vec())
            .wait()
            .doing(|| format!("publishing on {}", self.publisher.key_expr()))?;
        Ok(())
    }
}

pub struct Ros2Out {
    estimate: RosPublisher,
    diagnostics: RosPublisher,
    _node: zenoh::liveliness::LivelinessToken,
}

impl Ros2Out {
    /// Declares agent `agent`'s node and its two publishers in ROS 2 domain `domain`.
    pub async fn open(session: &zenoh::Session, domain: u32, agent: u32) -> Result<Ros2Out> {
        let names = NodeNames {
            domain,
            zid: session.zid().to_string(),
            namespace: ros2::NAMESPACE.into(),
            node: ros2::node_name(agent),
        };
        let node = token(session, names.node_token()).await?;
        let estimate = RosPublisher::declare(session, &names, 1, Topic::estimate(agent)).await?;
        let diagnostics = RosPublisher::declare(session, &names, 2, Topic::diagnostics()).await?;
        Ok(Ros2Out { estimate, diagnostics, _node: node })
    }

    /// Publishes `report`'s estimate and detector, both stamped `unix_ns`.
    pub fn publish(&mut self, report: &TickReportMsg, unix_ns: i64) -> Result<()> {
        self.estimate.put(msgs::to_cdr(&report::estimate(report, unix_ns))?, unix_ns)?;
        self.diagnostics.put(msgs::to_cdr(&report::diagnostics(report, unix_ns))?, unix_ns)
    }
}
