//! The HTTP side: one embedded page, its data and its push channel, every path behind the
//! token (a query parameter `token`, or `Authorization: Bearer`); a missing or wrong one gets
//! 401 and nothing else.

use crate::live::{self, AttackRequest, LiveFeed};
use crate::replay::Replay;
use crate::token::Token;
use axum::extract::{Query, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::{self, Next};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::json;
use std::collections::HashMap;
use std::sync::Arc;
use tokio_stream::wrappers::BroadcastStream;
use tokio_stream::StreamExt;

/// The page, with its script and style inline: nothing is fetched from anywhere else.
const PAGE: &str = include_str!("../page/index.html");

/// What the page shows.
pub enum Source {
    Live(LiveFeed),
    Replay(Replay),
}

#[derive(Clone)]
pub struct App {
    pub token: Token,
    pub source: Arc<Source>,
}

pub fn router(app: App) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/api/info", get(info))
        .route("/api/replay", get(replay))
        .route("/events", get(events))
        .route("/api/attack", post(attack))
        .layer(middleware::from_fn_with_state(app.clone(), gate))
        .with_state(app)
}

/// The token from `?token=` or `Authorization: Bearer`.
fn given_token(request: &Request) -> Option<String> {
    let from_query =
        request.uri().query().and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("token=")).map(str::to_string));
    let from_header = || {
        request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::to_string)
    };
    from_query.or_else(from_header)
}

async fn gate(State(app): State<App>, request: Request, next: Next) -> Response {
    match given_token(&request) {
        Some(t) if app.token.matches(&t) => next.run(request).await,
        _ => (StatusCode::UNAUTHORIZED, "401: this page needs the token that `cotrack watch` printed when it started (open the address it printed)\n").into_response(),
    }
}

async fn page() -> impl IntoResponse {
    let mut headers = HeaderMap::new();
    // The token is in the address: keep it out of other sites' Referer headers and caches.
    headers.insert(header::REFERRER_POLICY, header::HeaderValue::from_static("no-referrer"));
    headers.insert(header::CACHE_CONTROL, header::HeaderValue::from_static("no-store"));
    (headers, Html(PAGE))
}

async fn info(State(app): State<App>) -> Json<serde_json::Value> {
    Json(match app.source.as_ref() {
        Source::Live(feed) => {
            json!({ "mode": "live", "run": feed.target.run, "endpoint": feed.target.endpoints.join(", "), "endpoints": feed.target.endpoints })
        }
        Source::Replay(r) => {
            json!({ "mode": "replay", "run": r.run, "runs": r.runs, "seed": r.seed, "dir": r.dir, "scenario": r.scenario, "ticks": r.frames.len(), "has_truth": r.has_truth })
        }
    })
}

async fn replay(State(app): State<App>, Query(query): Query<HashMap<String, String>>) -> Response {
    let Source::Replay(r) = app.source.as_ref() else {
        return (StatusCode::NOT_FOUND, "a live run has no replay\n").into_response();
    };
    match query.get("run").filter(|run| **run != r.run) {
        None => Json(&r.frames).into_response(),
        // Another run of the same directory and seed, read when asked for.
        Some(run) => match crate::replay::load(std::path::Path::new(&r.dir), Some(run), Some(r.seed)) {
            Ok(other) => Json(&other.frames).into_response(),
            Err(e) => (StatusCode::NOT_FOUND, Json(json!({ "error": format!("{e:#}") }))).into_response(),
        },
    }
}

async fn events(State(app): State<App>) -> Response {
    let Source::Live(feed) = app.source.as_ref() else {
        return (StatusCode::NOT_FOUND, "a replay has no live events\n").into_response();
    };
    let first = feed.latest.lock().unwrap_or_else(|p| p.into_inner()).clone();
    // A page that falls behind skips the ticks it missed rather than lagging further.
    let later = BroadcastStream::new(feed.ticks.subscribe()).filter_map(Result::ok);
    let stream = tokio_stream::iter(first)
        .chain(later)
        .map(|text| Ok::<_, std::convert::Infallible>(Event::default().data(text.as_ref())));
    Sse::new(stream).keep_alive(KeepAlive::default()).into_response()
}

async fn attack(State(app): State<App>, Json(request): Json<AttackRequest>) -> Response {
    let Source::Live(feed) = app.source.as_ref() else {
        return (StatusCode::NOT_FOUND, Json(json!({ "error": "a replay cannot be attacked" }))).into_response();
    };
    let agents = feed.agents.load(std::sync::atomic::Ordering::Relaxed);
    if agents == 0 {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(json!({ "error": "no telemetry yet: the run's size is unknown" })),
        )
            .into_response();
    }
    let command = match request.command(agents) {
        Ok(c) => c,
        Err(e) => return (StatusCode::BAD_REQUEST, Json(json!({ "error": format!("{e:#}") }))).into_response(),
    };
    match live::send(&feed.target, &command).await {
        Ok(()) => {
            tracing::info!("sent from the page: {request:?}");
            Json(json!({ "sent": format!("{request:?}") })).into_response()
        }
        Err(e) => (StatusCode::BAD_GATEWAY, Json(json!({ "error": format!("{e:#}") }))).into_response(),
    }
}
