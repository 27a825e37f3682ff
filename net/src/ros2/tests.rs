//! The mapping against the examples of rmw_zenoh's design document (at
//! [`RMW_ZENOH_DESIGN_COMMIT`]) and against type hashes published for Jazzy.

use super::*;

const STRING: RosType = RosType {
    name: "std_msgs/msg/String",
    dds: "std_msgs::msg::dds_::String_",
    hash: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
};

fn chatter() -> Topic {
    Topic { name: "/chatter".into(), ty: STRING }
}

#[test]
fn topic_keys_are_the_design_documents() {
    assert_eq!(
        chatter().key(0),
        "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    );
    let namespaced = Topic { name: "/robot1/chatter".into(), ty: STRING };
    assert_eq!(
        namespaced.key(0),
        "0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    );
}

#[test]
fn liveliness_tokens_are_the_design_documents() {
    let listener = NodeNames {
        domain: 2,
        zid: "aac3178e146ba6f1fc6e6a4085e77f21".into(),
        namespace: String::new(),
        node: "listener".into(),
    };
    assert_eq!(listener.node_token(), "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener");
    assert_eq!(
        listener.endpoint_token(10, EntityKind::Subscription, &chatter(), QOS),
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
    );
    let talker = NodeNames { zid: "8b20917502ee955ac4476e0266340d5c".into(), node: "talker".into(), ..listener };
    assert_eq!(
        talker.endpoint_token(10, EntityKind::Publisher, &chatter(), "::,7:,:,:,,"),
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
    );
}

#[test]
fn an_agents_names_lie_in_its_namespace_and_under_its_token_rule() {
    let agent = NodeNames { domain: 0, zid: "0123abcd".into(), namespace: NAMESPACE.into(), node: node_name(3) };
    assert_eq!(agent.node_token(), "@ros2_lv/0/0123abcd/0/0/NN/%/%cotrack/agent_3");
    assert_eq!(
        agent.publisher_token(1, &Topic::estimate(3)),
        format!("@ros2_lv/0/0123abcd/0/1/MP/%/%cotrack/agent_3/%cotrack%agent_3%estimate/geometry_msgs::msg::dds_::PoseWithCovarianceStamped_/{}/::,10:,:,:,,", POSE_WITH_COVARIANCE_STAMPED.hash)
    );
    assert_eq!(
        Topic::diagnostics().key(7),
        format!("7/diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/{}", DIAGNOSTIC_ARRAY.hash)
    );
    assert_eq!(agent_tokens(0, 3), "@ros2_lv/0/*/0/*/*/%/%cotrack/agent_3/**");
}

#[test]
fn the_type_hashes_are_those_published_for_jazzy() {
    // As several independent ROS 2 implementations quote them for Jazzy; the test in
    // orchestrator/tests/ros2.rs computes them a second time with the Python rosbags package.
    assert_eq!(
        POSE_WITH_COVARIANCE_STAMPED.hash,
        "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e"
    );
    assert_eq!(DIAGNOSTIC_ARRAY.hash, "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e");
    for t in [POSE_WITH_COVARIANCE_STAMPED, DIAGNOSTIC_ARRAY] {
        let hex = t.hash.strip_prefix("RIHS01_").expect("RIHS01");
        assert!(hex.len() == 64 && hex.chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
        let (package, name) = t.name.split_once("/msg/").expect("package/msg/Name");
        assert_eq!(t.dds, format!("{package}::msg::dds_::{name}_"));
    }
}

#[test]
fn an_attachment_is_33_bytes_and_reads_back() {
    let a = Attachment { sequence: 7, source_unix_ns: 1_766_600_000_123_456_789, gid: gid([0xab; 16], 2) };
    let b = a.to_bytes();
    assert_eq!(&b[..8], &7i64.to_le_bytes());
    assert_eq!(&b[8..16], &1_766_600_000_123_456_789i64.to_le_bytes());
    assert_eq!(b[16], 16);
    assert_eq!(b[32], 2);
    assert_eq!(Attachment::parse(&b), Some(a));
    assert_eq!(Attachment::parse(&b[..32]), None);
}
