//! The JSON Schemas a recording carries for its channels. Foxglove reads JSON channels with
//! schema encoding `jsonschema`; it draws `foxglove.SceneUpdate` in its 3D panel by the schema's
//! name, and plots the numeric fields of the other channels in its Plot panel. The scene schema
//! here describes the part of Foxglove's published SceneUpdate the recordings use.

use serde_json::{json, Value};

fn number() -> Value {
    json!({"type": "number"})
}

fn maybe_number() -> Value {
    json!({"type": ["number", "null"]})
}

fn count() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn ids() -> Value {
    json!({"type": "array", "items": count()})
}

fn numbers(len: usize) -> Value {
    json!({"type": "array", "items": number(), "minItems": len, "maxItems": len})
}

fn object(title: &str, description: &str, properties: Value) -> Value {
    let required: Vec<String> = properties.as_object().map(|p| p.keys().cloned().collect()).unwrap_or_default();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

fn xyz() -> Value {
    object("cotrack.Xyz", "metres or metres per second", json!({"x": number(), "y": number(), "z": number()}))
}

pub fn setup() -> Value {
    object(
        "cotrack.Setup",
        "A run's scenario keys, graph and agents, once at time 0",
        json!({
            "scenario": {"type": "string"},
            "description": {"type": "string"},
            "run": {"type": "string"},
            "variant": {"type": ["string", "null"]},
            "algorithm": {"type": "string"},
            "profile": {"type": "string"},
            "seed": count(),
            "config": {"type": "object"},
            "positions": {"type": "array", "items": numbers(3)},
            "adjacency": {"type": "array", "items": {"type": "array", "items": {"enum": [0, 1]}}},
            "x0": {"type": "array", "items": numbers(6)},
            "truth_at_start": numbers(6),
            "liars": ids(),
        }),
    )
}

pub fn inputs() -> Value {
    object(
        "cotrack.Inputs",
        "A tick's ranges and injections as the agents take them, with the attack's ground truth",
        json!({
            "tick": count(),
            "ranges": {"type": "array", "items": maybe_number()},
            "injection": {"type": "array", "items": {"type": "array", "items": number()}},
            "attacked": ids(),
            "outliers": ids(),
        }),
    )
}

pub fn truth() -> Value {
    object(
        "cotrack.Truth",
        "The target's true state",
        json!({"tick": count(), "state": numbers(6), "position": xyz(), "velocity": xyz()}),
    )
}

pub fn agents() -> Value {
    let row = object(
        "cotrack.AgentRow",
        "One agent's tick, as a row of ticks.csv",
        json!({
            "agent": {"type": ["integer", "null"], "minimum": 0},
            "estimate": {"oneOf": [numbers(6), {"type": "null"}]},
            "err_pos": maybe_number(),
            "err_full": maybe_number(),
            "statistic": maybe_number(),
            "threshold": maybe_number(),
            "flagged": {"type": "boolean"},
            "attacked": {"type": "boolean"},
            "byzantine": {"type": "boolean"},
            "suspects": ids(),
            "reacquired": {"type": "boolean"},
            "gap": {"enum": ["outage", "no_measurement", "behind", "rejoined", "unreported", null]},
            "covariance": {"oneOf": [numbers(36), {"type": "null"}]},
        }),
    );
    object(
        "cotrack.AgentTicks",
        "Every agent's estimate, statistic, threshold and flag at a tick",
        json!({"tick": count(), "agents": {"type": "array", "items": row}}),
    )
}

pub fn metrics() -> Value {
    object(
        "cotrack.Metrics",
        "The running MSEE and the tick's counts of flagged, attacked and suspected agents",
        json!({
            "tick": count(),
            "msee_pos": maybe_number(),
            "msee_full": maybe_number(),
            "err_pos_mean": maybe_number(),
            "flagged": count(),
            "attacked": count(),
            "suspected": count(),
        }),
    )
}

/// The SceneUpdate fields the recordings fill: entities of spheres, lines and texts.
pub fn scene_update() -> Value {
    let time = json!({"type": "object", "properties": {"sec": count(), "nsec": count()}, "required": ["sec", "nsec"]});
    let vector = json!({"type": "object", "properties": {"x": number(), "y": number(), "z": number()}});
    let quaternion =
        json!({"type": "object", "properties": {"x": number(), "y": number(), "z": number(), "w": number()}});
    let pose = json!({"type": "object", "properties": {"position": vector, "orientation": quaternion}});
    let color = json!({"type": "object", "properties": {"r": number(), "g": number(), "b": number(), "a": number()}});
    let sphere = json!({"type": "object", "properties": {"pose": pose, "size": vector, "color": color}});
    let line = json!({"type": "object", "properties": {
        "type": {"enum": [0, 1, 2]}, "pose": pose, "thickness": number(), "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": vector}, "color": color,
        "colors": {"type": "array", "items": color}, "indices": ids(),
    }});
    let text = json!({"type": "object", "properties": {
        "pose": pose, "billboard": {"type": "boolean"}, "font_size": number(),
        "scale_invariant": {"type": "boolean"}, "color": color, "text": {"type": "string"},
    }});
    let any = json!({"type": "array"});
    let entity = json!({"type": "object", "properties": {
        "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": time,
        "frame_locked": {"type": "boolean"}, "metadata": any, "arrows": any, "cubes": any,
        "spheres": {"type": "array", "items": sphere}, "cylinders": any,
        "lines": {"type": "array", "items": line}, "triangles": any,
        "texts": {"type": "array", "items": text}, "models": any,
    }});
    json!({
        "title": "foxglove.SceneUpdate",
        "description": "The agents, their links, the target and the estimates in a 3D scene",
        "type": "object",
        "properties": {"deletions": any, "entities": {"type": "array", "items": entity}},
    })
}
