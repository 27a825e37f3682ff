//! A run's wire in a recording (`--record-wire`): every message a recorder received on the
//! run's keys, its raw bytes as they travelled, on a channel per key
//! `/<run>/wire/<key below cotrack/<run-id>/>`. Each channel's schema names the message's Rust
//! type (schema encoding `rust`, its data the fields in wire order); its message encoding is
//! `postcard` (the body inside `Envelope::V1 { run, body }`) or `json` (the telemetry). A
//! message's log time is wall-clock nanoseconds since the recorder started; the metadata
//! record `cotrack.wire` of the run gives that start as Unix time.

use super::write::Recorder;
use anyhow::Result;
use std::collections::BTreeMap;

/// One channel a recorder subscribed to.
#[derive(Clone, Debug, PartialEq)]
pub struct WireChannel {
    /// The whole key, `cotrack/<run-id>/agent/3`.
    pub key: String,
    /// The key below `cotrack/<run-id>/`: `agent/3`.
    pub name: String,
    /// The Rust type of its messages.
    pub type_name: &'static str,
    /// `postcard` or `json`.
    pub encoding: &'static str,
    /// The type's fields in wire order.
    pub layout: &'static str,
}

/// One message as the recorder received it.
#[derive(Clone, Debug, PartialEq)]
pub struct WireMessage {
    /// Its channel, an index into [`WireLog::channels`].
    pub channel: usize,
    /// Nanoseconds since the recorder started.
    pub nanos: u64,
    pub bytes: Vec<u8>,
}

/// What a recorder received during one run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WireLog {
    /// The run id of the keys.
    pub run_id: String,
    /// When the recorder started, Unix nanoseconds.
    pub started_unix_nanos: u64,
    /// Every channel it subscribed to.
    pub channels: Vec<WireChannel>,
    /// In the order received.
    pub messages: Vec<WireMessage>,
}

/// A wire message read back from a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedWire {
    /// The key below `cotrack/<run-id>/`.
    pub name: String,
    /// The run id of the keys (for decoding: every envelope names it).
    pub run_id: String,
    pub nanos: u64,
    pub bytes: Vec<u8>,
}

/// The schema encoding of the wire channels: the schema's data is a Rust type's fields.
pub const SCHEMA_ENCODING: &str = "rust";

/// The wire channels a recording has opened so far: ids and next sequence numbers, by the
/// index of the recorder's channel.
#[derive(Default)]
pub(super) struct WireChannels {
    ids: BTreeMap<usize, (u16, u32)>,
    pub(super) messages: u64,
}

impl<W: std::io::Write + std::io::Seek> Recorder<W> {
    /// Writes `log` as the wire of run `run`: a channel per key that carried anything.
    pub(super) fn wire(&mut self, run: &str, log: &WireLog) -> Result<u64> {
        let mut opened = WireChannels::default();
        self.wire_messages(run, log, &log.messages, &mut opened)?;
        self.wire_metadata(run, log, opened.messages)?;
        Ok(opened.messages)
    }

    /// The metadata record `cotrack.wire` of run `run`.
    pub(super) fn wire_metadata(&mut self, run: &str, log: &WireLog, messages: u64) -> Result<()> {
        let metadata = BTreeMap::from([
            ("run".to_string(), run.to_string()),
            ("run_id".to_string(), log.run_id.clone()),
            ("started_unix_nanos".to_string(), log.started_unix_nanos.to_string()),
            ("channels_subscribed".to_string(), log.channels.len().to_string()),
            ("messages".to_string(), messages.to_string()),
        ]);
        self.writer.write_metadata(&mcap::records::Metadata { name: "cotrack.wire".into(), metadata })?;
        Ok(())
    }

    /// Writes `messages` of the channels of `log`, opening a channel the first time it has one.
    pub(super) fn wire_messages(
        &mut self,
        run: &str,
        log: &WireLog,
        messages: &[WireMessage],
        opened: &mut WireChannels,
    ) -> Result<()> {
        for message in messages {
            let Some(channel) = log.channels.get(message.channel) else {
                anyhow::bail!("a wire message of channel {} of {}", message.channel, log.channels.len());
            };
            let (id, sequence) = match opened.ids.get(&message.channel) {
                Some(entry) => *entry,
                None => {
                    let schema = self.rust_schema(channel)?;
                    let metadata = BTreeMap::from([
                        ("run".to_string(), run.to_string()),
                        ("key".to_string(), channel.key.clone()),
                        ("run_id".to_string(), log.run_id.clone()),
                    ]);
                    let topic = super::messages::topic(run, &format!("wire/{}", channel.name));
                    (self.writer.add_channel(schema, &topic, channel.encoding, &metadata)?, 0)
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence,
                log_time: message.nanos,
                publish_time: message.nanos,
            };
            self.writer.write_to_known_channel(&header, &message.bytes)?;
            opened.ids.insert(message.channel, (id, sequence + 1));
            opened.messages += 1;
        }
        Ok(())
    }

    /// The schema of a channel's type (0, none, for self-describing JSON).
    fn rust_schema(&mut self, channel: &WireChannel) -> Result<u16> {
        if channel.encoding == "json" {
            return Ok(0);
        }
        if let Some(id) = self.wire_schemas.get(channel.type_name) {
            return Ok(*id);
        }
        let data = format!(
            "{} {}\n(postcard 1: the body of Envelope::V1 {{ run: String, body }}; unsigned integers as LEB128 varints, f64 as 8 little-endian bytes, enums as a varint variant index then the fields)\n",
            channel.type_name, channel.layout
        );
        let id = self.writer.add_schema(channel.type_name, SCHEMA_ENCODING, data.as_bytes())?;
        self.wire_schemas.insert(channel.type_name, id);
        Ok(id)
    }
}
