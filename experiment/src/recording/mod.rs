//! Recordings: a run written as an MCAP file (the container of ROS 2 bags and of Foxglove),
//! and read back for a replay. One file holds every run of an experiment on one seed, each on
//! its own channels `/<run>/setup`, `inputs`, `truth`, `agents`, `metrics` and `scene`
//! ([`messages`]); every channel is JSON with a JSON Schema ([`schemas`]), chunks compressed with
//! zstd; with the run's wire, as a recorder received it, on `/<run>/wire/...` ([`wire`]).
//! docs/src/recordings.md says what each channel holds and how to open a file.

pub mod messages;
mod read;
pub mod replay;
mod scene;
mod schemas;
pub mod wire;
mod write;

pub use read::{read, read_bytes, RecordedRun, Recording};
pub use write::{record_plan, tick_nanos, write, LiveRecording, LiveTick, RunToRecord, Written, FORMAT};

#[cfg(test)]
mod tests;
