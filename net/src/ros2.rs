//! ROS 2 out: what a run with `--ros2` publishes so that ROS 2 nodes on `rmw_zenoh_cpp` (ROS 2
//! Jazzy) see its agents as nodes, their estimates and flags as topics. The key expressions,
//! liveliness tokens, QoS string and attachments follow rmw_zenoh's design document at the
//! commit in [`RMW_ZENOH_DESIGN_COMMIT`]; the type hashes are Jazzy's (RIHS01). Payloads are
//! CDR ([`msgs`]), built from an agent's tick report in [`report`].
//!
//! Each agent is a node `agent_<i>` in the namespace `/cotrack`, on its own zenoh session (its
//! own ROS 2 context), and publishes `/cotrack/agent_<i>/estimate` and `/diagnostics`.

pub mod msgs;
pub mod report;

/// The commit of `docs/design.md` in ros2/rmw_zenoh this mapping follows (its format changed
/// between distributions; Humble's rmw_zenoh differs).
pub const RMW_ZENOH_DESIGN_COMMIT: &str = "2feea92b2e423b74ae2a4c0171c56ac851db45af";

/// A ROS 2 message type as rmw_zenoh names it on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RosType {
    /// The interface name, `package/msg/Name`.
    pub name: &'static str,
    /// The type's DDS name, the key chunk rmw_zenoh uses.
    pub dds: &'static str,
    /// The type hash of REP-2016 (`RIHS01_` and the SHA-256 of its type description).
    pub hash: &'static str,
}

/// Each agent's estimate.
pub const POSE_WITH_COVARIANCE_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/PoseWithCovarianceStamped",
    dds: "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_",
    hash: "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
};

/// Each agent's detector: its flag, statistic, threshold and suspects.
pub const DIAGNOSTIC_ARRAY: RosType = RosType {
    name: "diagnostic_msgs/msg/DiagnosticArray",
    dds: "diagnostic_msgs::msg::dds_::DiagnosticArray_",
    hash: "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
};

/// The namespace of every agent's node.
pub const NAMESPACE: &str = "/cotrack";

/// The frame of every estimate: the scenario's box, metres. `map` is the fixed frame RViz
/// starts with.
pub const FRAME: &str = "map";

/// The QoS of every publisher in rmw_zenoh's compact form: reliable, volatile, keep last 10
/// (only the depth differs from rmw_zenoh's defaults, so only it is written).
pub const QOS: &str = "::,10:,:,:,,";

/// Agent `agent`'s node name.
pub fn node_name(agent: u32) -> String {
    format!("agent_{agent}")
}

/// A topic: its fully qualified name and its type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    /// The fully qualified name, `/` first.
    pub name: String,
    /// Its message type.
    pub ty: RosType,
}

impl Topic {
    /// `/cotrack/agent_<i>/estimate`.
    pub fn estimate(agent: u32) -> Topic {
        Topic { name: format!("{NAMESPACE}/{}/estimate", node_name(agent)), ty: POSE_WITH_COVARIANCE_STAMPED }
    }

    /// `/diagnostics`, where ROS 2's diagnostic tools read every node's status.
    pub fn diagnostics() -> Topic {
        Topic { name: "/diagnostics".into(), ty: DIAGNOSTIC_ARRAY }
    }

    /// `<domain_id>/<fully qualified name>/<type name>/<type hash>`.
    pub fn key(&self, domain: u32) -> String {
        format!("{domain}/{}/{}/{}", self.name.trim_start_matches('/'), self.ty.dds, self.ty.hash)
    }
}

/// A name with every `/` replaced by `%`; an empty one is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// The entity a liveliness token stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntityKind {
    /// A node (`NN`).
    Node,
    /// A message publisher (`MP`).
    Publisher,
    /// A message subscription (`MS`).
    Subscription,
}

impl EntityKind {
    fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
        }
    }
}

/// One ROS 2 node of one zenoh session (a context holding one node, id 0, with no enclave).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeNames {
    /// The ROS 2 domain id.
    pub domain: u32,
    /// The session's zenoh id as zenoh prints it.
    pub zid: String,
    /// The node's namespace, `/` first (empty: none).
    pub namespace: String,
    /// The node's name.
    pub node: String,
}

/// The node id of the one node of each agent's context.
const NODE_ID: u32 = 0;

impl NodeNames {
    fn prefix(&self, entity_id: u32, kind: EntityKind) -> String {
        format!(
            "@ros2_lv/{}/{}/{NODE_ID}/{entity_id}/{}/%/{}/{}",
            self.domain,
            self.zid,
            kind.code(),
            mangle(&self.namespace),
            self.node
        )
    }

    /// The node's own token.
    pub fn node_token(&self) -> String {
        self.prefix(NODE_ID, EntityKind::Node)
    }

    /// The token of its publisher `entity_id` on `topic`, with this project's [`QOS`].
    pub fn publisher_token(&self, entity_id: u32, topic: &Topic) -> String {
        self.endpoint_token(entity_id, EntityKind::Publisher, topic, QOS)
    }

    /// The token of its entity `entity_id` of `kind` on `topic`, with `qos`.
    pub fn endpoint_token(&self, entity_id: u32, kind: EntityKind, topic: &Topic, qos: &str) -> String {
        format!("{}/{}/{}/{}/{qos}", self.prefix(entity_id, kind), mangle(&topic.name), topic.ty.dds, topic.ty.hash)
    }
}

/// What rmw_zenoh attaches to every publication: the publisher's sequence number, the source
/// time (ns since the Unix epoch) and the publisher's GID.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's count of its publications, from 1.
    pub sequence: i64,
    /// When it was published, ns since the Unix epoch.
    pub source_unix_ns: i64,
    /// The publisher's GID.
    pub gid: [u8; 16],
}

impl Attachment {
    /// 8 bytes of sequence number and 8 of timestamp, little endian, the GID's length (16),
    /// then the GID.
    pub fn to_bytes(&self) -> [u8; 33] {
        let mut b = [0u8; 33];
        b[..8].copy_from_slice(&self.sequence.to_le_bytes());
        b[8..16].copy_from_slice(&self.source_unix_ns.to_le_bytes());
        b[16] = 16;
        b[17..].copy_from_slice(&self.gid);
        b
    }

    /// Reads one back; `None` if it is not 33 bytes with a GID of 16.
    pub fn parse(b: &[u8]) -> Option<Attachment> {
        if b.len() != 33 || b[16] != 16 {
            return None;
        }
        let word = |r: std::ops::Range<usize>| b.get(r).and_then(|s| <[u8; 8]>::try_from(s).ok());
        Some(Attachment {
            sequence: i64::from_le_bytes(word(0..8)?),
            source_unix_ns: i64::from_le_bytes(word(8..16)?),
            gid: b[17..].try_into().ok()?,
        })
    }
}

/// A publisher's GID: its session's 16-byte zenoh id with the last byte set to its entity id,
/// unique per publisher of a run (rmw_zenoh requires only uniqueness).
pub fn gid(zid_le_bytes: [u8; 16], entity_id: u8) -> [u8; 16] {
    let mut g = zid_le_bytes;
    g[15] = entity_id;
    g
}

/// Every topic key of domain `domain` (what a ROS 2 node may subscribe to).
pub fn all_topics(domain: u32) -> String {
    format!("{domain}/**")
}

/// Every liveliness token of domain `domain` (the ROS 2 graph).
pub fn all_tokens(domain: u32) -> String {
    format!("@ros2_lv/{domain}/**")
}

/// Every token agent `agent`'s node may declare, whatever its session's id.
pub fn agent_tokens(domain: u32, agent: u32) -> String {
    format!("@ros2_lv/{domain}/*/{NODE_ID}/*/*/%/{}/{}/**", mangle(NAMESPACE), node_name(agent))
}

#[cfg(test)]
mod tests;
