//! Presence by liveliness tokens: each process declares one after its subscribers, and watches
//! the others' with history, so it sees who is there now and who joins or leaves later.

use crate::keys::{Keys, Role};
use zenoh::sample::SampleKind;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Presence {
    Joined(Role, Option<u32>),
    Left(Role, Option<u32>),
}

/// Declares this process's token; keep the returned token alive for as long as the process is.
pub async fn announce(session: &zenoh::Session, keys: &Keys, role: Role, id: Option<u32>) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
    session
        .liveliness()
        .declare_token(keys.alive(role, id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))
}

/// Calls `on_change` with every presence change of the run (first, with everyone already present).
pub async fn watch(
    session: &zenoh::Session,
    keys: &Keys,
    on_change: impl Fn(Presence) + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let parse_keys = keys.clone();
    session
        .liveliness()
        .declare_subscriber(keys.alive_all())
        .history(true)
        .callback(move |sample| {
            if let Some((role, id)) = parse_keys.parse_alive(sample.key_expr().as_str()) {
                let event = match sample.kind() {
                    SampleKind::Put => Presence::Joined(role, id),
                    SampleKind::Delete => Presence::Left(role, id),
                };
                on_change(event);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("watching liveliness: {e}"))
}
