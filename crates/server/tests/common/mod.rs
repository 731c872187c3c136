//! Helpers shared by the server tests: a state over a private database, requests through the
//! router without a socket, and a small JSON Schema checker for the protocol's messages.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use lgrhp_server::{app, AppState, ServerConfig};
use serde_json::Value;
use tower::ServiceExt;

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn oracle_dir() -> PathBuf {
    workspace().join("oracles/default")
}

pub fn config(db: impl Into<PathBuf>) -> ServerConfig {
    ServerConfig::new(db, oracle_dir())
}

pub fn memory_state() -> AppState {
    AppState::open(&config(":memory:")).expect("state opens")
}

/// A fresh file path in the target's temporary directory.
pub fn temp_db(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("server-tests");
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(format!("{name}-{}.sqlite", std::process::id()));
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", p.display()));
    }
    p
}

pub fn demo_text(name: &str) -> String {
    std::fs::read_to_string(workspace().join("terrains/demo").join(name)).expect("demo terrain")
}

/// Sends one request through the router (no socket); the status and the body as JSON (or as a
/// string for a body that is not JSON).
pub async fn call(
    state: &AppState,
    method: &str,
    uri: &str,
    body: Option<String>,
) -> (StatusCode, Value) {
    call_with(state, method, uri, body, &[]).await
}

pub async fn call_with(
    state: &AppState,
    method: &str,
    uri: &str,
    body: Option<String>,
    headers: &[(&str, &str)],
) -> (StatusCode, Value) {
    let mut req = Request::builder().method(method).uri(uri);
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    if body.is_some() {
        req = req.header("content-type", "application/json");
    }
    let req = req
        .body(body.map_or(Body::empty(), Body::from))
        .expect("request");
    let resp = app(state.clone()).oneshot(req).await.expect("infallible");
    let status = resp.status();
    let bytes = resp.into_body().collect().await.expect("body").to_bytes();
    let text = String::from_utf8_lossy(&bytes).to_string();
    let v = serde_json::from_str(&text).unwrap_or(Value::String(text));
    (status, v)
}

/// The error message of an error answer (panics if the body is not `{"error": "..."}`).
pub fn error_of(v: &Value) -> &str {
    v.get("error")
        .and_then(Value::as_str)
        .unwrap_or_else(|| panic!("not an error body: {v}"))
}

/// The protocol's JSON Schema.
pub fn protocol_schema() -> Value {
    serde_json::from_str(lgrhp_server::PROTOCOL_SCHEMA).expect("the schema is JSON")
}

/// Checks `v` against `schema` for the keywords the protocol schema uses ($ref to `#/$defs/..`,
/// type, const, enum, required, properties, additionalProperties: false, items, minItems,
/// maxItems, oneOf, allOf, minimum, maximum); the errors found.
pub fn schema_errors(root: &Value, schema: &Value, v: &Value, path: &str) -> Vec<String> {
    let mut errs = vec![];
    let Some(s) = schema.as_object() else {
        return errs;
    };
    if let Some(r) = s.get("$ref").and_then(Value::as_str) {
        let name = r.strip_prefix("#/$defs/").expect("local $ref");
        let target = &root["$defs"][name];
        assert!(!target.is_null(), "unknown $ref {r}");
        errs.extend(schema_errors(root, target, v, path));
    }
    if let Some(t) = s.get("type") {
        let types: Vec<&str> = match t {
            Value::String(t) => vec![t.as_str()],
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let ok = types.iter().any(|t| match *t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_i64() || v.is_u64(),
            "boolean" => v.is_boolean(),
            "null" => v.is_null(),
            _ => false,
        });
        if !ok {
            errs.push(format!("{path}: {v} is not of type {t}"));
            return errs;
        }
    }
    if let Some(c) = s.get("const") {
        if c != v {
            errs.push(format!("{path}: {v} is not {c}"));
        }
    }
    if let Some(Value::Array(e)) = s.get("enum") {
        if !e.contains(v) {
            errs.push(format!("{path}: {v} is not one of {e:?}"));
        }
    }
    if let (Some(min), Some(x)) = (s.get("minimum").and_then(Value::as_f64), v.as_f64()) {
        if x < min {
            errs.push(format!("{path}: {x} < {min}"));
        }
    }
    if let (Some(max), Some(x)) = (s.get("maximum").and_then(Value::as_f64), v.as_f64()) {
        if x > max {
            errs.push(format!("{path}: {x} > {max}"));
        }
    }
    if let Some(o) = v.as_object() {
        if let Some(Value::Array(req)) = s.get("required") {
            for k in req.iter().filter_map(Value::as_str) {
                if !o.contains_key(k) {
                    errs.push(format!("{path}: missing `{k}`"));
                }
            }
        }
        let props = s.get("properties").and_then(Value::as_object);
        for (k, x) in o {
            match props.and_then(|p| p.get(k)) {
                Some(ps) => errs.extend(schema_errors(root, ps, x, &format!("{path}.{k}"))),
                None => {
                    if s.get("additionalProperties") == Some(&Value::Bool(false)) {
                        errs.push(format!("{path}: unexpected field `{k}`"));
                    }
                }
            }
        }
    }
    if let Some(a) = v.as_array() {
        if let Some(items) = s.get("items") {
            for (i, x) in a.iter().enumerate() {
                errs.extend(schema_errors(root, items, x, &format!("{path}[{i}]")));
            }
        }
        if let Some(n) = s.get("minItems").and_then(Value::as_u64) {
            if (a.len() as u64) < n {
                errs.push(format!("{path}: fewer than {n} items"));
            }
        }
        if let Some(n) = s.get("maxItems").and_then(Value::as_u64) {
            if (a.len() as u64) > n {
                errs.push(format!("{path}: more than {n} items"));
            }
        }
    }
    if let Some(Value::Array(all)) = s.get("allOf") {
        for sub in all {
            errs.extend(schema_errors(root, sub, v, path));
        }
    }
    if let Some(Value::Array(one)) = s.get("oneOf") {
        let matching = one
            .iter()
            .filter(|sub| schema_errors(root, sub, v, path).is_empty())
            .count();
        if matching != 1 {
            errs.push(format!(
                "{path}: matches {matching} of the oneOf alternatives, not 1: {}",
                v.to_string().chars().take(200).collect::<String>()
            ));
        }
    }
    errs
}

/// Panics unless `msg` is a valid message of kind `def` (`ServerMessage` or `ClientMessage`).
pub fn assert_valid(def: &str, msg: &Value) {
    let root = protocol_schema();
    let errs = schema_errors(&root, &root["$defs"][def], msg, "$");
    assert!(
        errs.is_empty(),
        "{def} does not match the schema: {errs:?}\nmessage: {}",
        msg.to_string().chars().take(400).collect::<String>()
    );
}
