//! REST handlers through the router, no socket (`oneshot`): health, terrains, validation errors,
//! limits, the token, the OpenAPI document, one-cycle solves and a real episode run.

mod common;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::*;
use lgrhp_server::{AppState, Limits};
use lgrhp_terrain::file::TerrainFile;
use serde_json::{json, Value};

#[tokio::test]
async fn health_and_ui() {
    let s = memory_state();
    let (st, v) = call(&s, "GET", "/api/health", None).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(v["status"], "ok");
    assert_eq!(v["protocol"], 1);
    assert_eq!(v["workers"], 2);
    assert!(v["oracles"].as_array().unwrap().contains(&json!("default")));
    let (st, v) = call(&s, "GET", "/", None).await;
    assert_eq!(st, StatusCode::OK);
    let html = v.as_str().expect("HTML");
    assert!(
        html.contains("<canvas") || html.contains("<svg"),
        "no drawing surface"
    );
    assert!(!html.contains("/*SCRIPT*/"), "the script is inlined");
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no external request"
    );
    let (st, v) = call(&s, "GET", "/api/protocol/schema", None).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(v["$defs"]["v"]["const"], 1);
}

#[tokio::test]
async fn demo_terrains_are_seeded() {
    let s = memory_state();
    let (st, v) = call(&s, "GET", "/api/terrains", None).await;
    assert_eq!(st, StatusCode::OK);
    let names: Vec<&str> = v["terrains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "flat",
            "moderate-seed-1",
            "large-slope-seed-7",
            "large-slope-seed-22"
        ]
    );
}

#[tokio::test]
async fn terrain_crud_round_trip() {
    let s = memory_state();
    // under a name of its own: the seeded demo has the file's
    let text = demo_text("moderate.json").replacen("moderate-seed-1", "moderate-copy", 1);
    let (st, v) = call(&s, "POST", "/api/terrains", Some(text.clone())).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let id = v["id"].as_i64().expect("the answer carries the id");
    let (st, got) = call(&s, "GET", &format!("/api/terrains/{id}"), None).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(got["id"], id);
    // the terrain file reads back as posted (the `id` field is ignored by the reader)
    let back = TerrainFile::from_json(&got.to_string()).unwrap();
    assert_eq!(back, TerrainFile::from_json(&text).unwrap());
    // update
    let mut f = back.clone();
    f.name = "renamed".into();
    let (st, v) = call(
        &s,
        "PUT",
        &format!("/api/terrains/{id}"),
        Some(serde_json::to_string(&f).unwrap()),
    )
    .await;
    assert_eq!(st, StatusCode::OK, "{v}");
    let (_, got) = call(&s, "GET", &format!("/api/terrains/{id}"), None).await;
    assert_eq!(got["name"], "renamed");
    let (_, list) = call(&s, "GET", "/api/terrains", None).await;
    assert!(list["terrains"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| t["id"] == id && t["name"] == "renamed" && t["patches"] == 40));
    // delete
    let (st, _) = call(&s, "DELETE", &format!("/api/terrains/{id}"), None).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (st, v) = call(&s, "GET", &format!("/api/terrains/{id}"), None).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    assert!(error_of(&v).contains(&id.to_string()));
    let (st, _) = call(&s, "DELETE", &format!("/api/terrains/{id}"), None).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (st, v) = call(
        &s,
        "PUT",
        "/api/terrains/9999",
        Some(serde_json::to_string(&f).unwrap()),
    )
    .await;
    assert_eq!(st, StatusCode::NOT_FOUND, "{v}");
}

#[tokio::test]
async fn bad_terrains_are_clear_400s_and_nothing_is_stored() {
    let s = memory_state();
    let good = demo_text("flat.json");
    let mut cases: Vec<(String, String, &str)> = vec![];
    cases.push((
        "malformed JSON".into(),
        "{\"name\": \"x\",".into(),
        "invalid JSON",
    ));
    let mut nan: Value = serde_json::from_str(&good).unwrap();
    nan["patches"][4][1][0] = json!("__NAN__");
    cases.push((
        "NaN vertex".into(),
        nan.to_string().replace("\"__NAN__\"", "NaN"),
        "NaN and Infinity are not JSON numbers",
    ));
    cases.push((
        "wrong type".into(),
        good.replacen("\"flat\"", "42", 1),
        "name: must be a string",
    ));
    // a non-planar patch: lift one vertex of contact patch 2
    let mut f = TerrainFile::from_json(&good).unwrap();
    f.patches[2][0][2] += 0.05;
    cases.push((
        "non-planar patch".into(),
        serde_json::to_string(&f).unwrap(),
        "patches[2]",
    ));
    cases.push(("not an object".into(), "[1, 2]".into(), "must be an object"));
    cases.push(("empty body".into(), String::new(), "invalid JSON"));
    for (what, body, expect) in &cases {
        let (st, v) = call(&s, "POST", "/api/terrains", Some(body.clone())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{what}: {v}");
        let msg = error_of(&v);
        assert!(msg.contains(expect), "{what}: `{msg}` lacks `{expect}`");
    }
    // non-planar: the message says what is wrong
    let (_, v) = call(&s, "POST", "/api/terrains", Some(cases[3].1.clone())).await;
    assert!(error_of(&v).to_lowercase().contains("planar"), "{v}");
    let (_, list) = call(&s, "GET", "/api/terrains", None).await;
    assert_eq!(
        list["terrains"].as_array().unwrap().len(),
        4,
        "nothing stored"
    );
    // the server keeps serving
    let (st, _) = call(&s, "GET", "/api/health", None).await;
    assert_eq!(st, StatusCode::OK);
}

#[tokio::test]
async fn generate_terrains() {
    let s = memory_state();
    let (st, v) = call(
        &s,
        "POST",
        "/api/terrains/generate",
        Some(json!({"kind": "moderate", "seed": 5, "steps": 12}).to_string()),
    )
    .await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    assert_eq!(v["name"], "moderate-seed-5");
    assert_eq!(v["patches"].as_array().unwrap().len(), 12);
    let id = v["id"].as_i64().unwrap();
    let (st, _) = call(&s, "GET", &format!("/api/terrains/{id}"), None).await;
    assert_eq!(st, StatusCode::OK);
    for (body, expect) in [
        (
            json!({"kind": "hilly", "seed": 1}),
            "kind: unknown terrain kind",
        ),
        (json!({"kind": "flat", "seed": -1}), "invalid JSON"),
        (json!({"kind": "flat", "steps": 100000}), "steps: 100000"),
        (json!({"kind": "flat", "colour": "red"}), "unknown field"),
    ] {
        let (st, v) = call(&s, "POST", "/api/terrains/generate", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
        assert!(error_of(&v).contains(expect), "{v} lacks {expect}");
    }
}

#[tokio::test]
async fn limits_answer_4xx() {
    let mut cfg = config(":memory:");
    cfg.limits = Limits {
        max_body_bytes: 64 * 1024,
        max_cycles: 20,
        ..Limits::default()
    };
    let s = AppState::open(&cfg).unwrap();
    // a body over the limit: 413 with a JSON message
    let huge = format!("{{\"name\": \"{}\"}}", "x".repeat(100 * 1024));
    for uri in ["/api/terrains", "/api/solve", "/api/episodes"] {
        let (st, v) = call(&s, "POST", uri, Some(huge.clone())).await;
        assert_eq!(st, StatusCode::PAYLOAD_TOO_LARGE, "{uri}: {v}");
        assert!(error_of(&v).contains("65536"), "{v}");
    }
    // too many cycles, too long a horizon, unknown terrain, bad method
    for (body, status, expect) in [
        (
            json!({"terrain_id": 1, "cycles": 5000}),
            StatusCode::BAD_REQUEST,
            "cycles: 5000 is outside 1..=20",
        ),
        (
            json!({"terrain_id": 1, "method": "long", "lookahead": 7}),
            StatusCode::BAD_REQUEST,
            "lookahead: 7",
        ),
        (
            json!({"terrain_id": 77}),
            StatusCode::NOT_FOUND,
            "no terrain with id 77",
        ),
        (
            json!({"terrain_id": 1, "method": "greedy"}),
            StatusCode::BAD_REQUEST,
            "unknown method",
        ),
        (
            json!({"terrain_id": 1, "method": "lg-rhp", "oracle": "../../etc"}),
            StatusCode::BAD_REQUEST,
            "not an oracle name",
        ),
        (
            json!({"terrain_id": 1, "method": "lg-rhp", "oracle": "nonexistent"}),
            StatusCode::BAD_REQUEST,
            "no oracle named",
        ),
        (json!({}), StatusCode::BAD_REQUEST, "terrain: missing"),
        (
            json!({"terrain_id": 1, "budget_scale": -1.0}),
            StatusCode::BAD_REQUEST,
            "budget_scale",
        ),
        (
            json!({"terrain_id": 3, "cycles": 12, "lookahead": 2}),
            StatusCode::BAD_REQUEST,
            "contact patches",
        ),
        (
            json!({"terrain_id": 1, "method": "lg-rhp", "viability": 0.9}),
            StatusCode::BAD_REQUEST,
            "viability: 0.9",
        ),
        (
            json!({"terrain_id": 1, "settings": {"max_iterations": 0}}),
            StatusCode::BAD_REQUEST,
            "settings.max_iterations: 0 is outside 1..=400 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "settings": {"max_iteration": 7}}),
            StatusCode::BAD_REQUEST,
            "unknown field `max_iteration`",
        ),
        (
            json!({"terrain_id": 1, "method": "lg-rhp", "rescue": 6}),
            StatusCode::BAD_REQUEST,
            "rescue: a 6-step horizon is outside 2..=4",
        ),
        (
            json!({"terrain_id": 1, "method": "long", "rescue": 2}),
            StatusCode::BAD_REQUEST,
            "rescue: only LG-RHP",
        ),
        (
            json!({"terrain_id": 1, "settings": [1, 2]}),
            StatusCode::BAD_REQUEST,
            "settings: expected an object of solver settings (fields of SqpSettings), got an array",
        ),
    ] {
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, status, "{body}: {v}");
        assert!(error_of(&v).contains(expect), "{v} lacks {expect}");
    }
    let (_, list) = call(&s, "GET", "/api/episodes", None).await;
    assert!(list["episodes"].as_array().unwrap().is_empty());
}

#[tokio::test]
async fn unknown_routes_methods_and_ids() {
    let s = memory_state();
    let (st, v) = call(&s, "GET", "/api/nothing", None).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    assert!(error_of(&v).contains("/api/nothing"));
    let (st, v) = call(&s, "PATCH", "/api/terrains", None).await;
    assert_eq!(st, StatusCode::METHOD_NOT_ALLOWED);
    assert!(error_of(&v).contains("PATCH"));
    for uri in ["/api/terrains/abc", "/api/terrains/-3", "/api/episodes/0"] {
        let (st, v) = call(&s, "GET", uri, None).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{uri}");
        assert!(error_of(&v).contains("not a positive integer"));
    }
    let (st, v) = call(&s, "GET", "/ws", None).await;
    assert!(st.is_client_error(), "{st}");
    assert!(error_of(&v).contains("WebSocket"));
    let (st, v) = call(&s, "GET", "/api/episodes/1?record=maybe", None).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
}

#[tokio::test]
async fn the_token_guards_every_route() {
    let mut cfg = config(":memory:");
    cfg.token = Some("s3cret-token-123".into());
    let s = AppState::open(&cfg).unwrap();
    for (m, uri) in [
        ("GET", "/api/health"),
        ("GET", "/"),
        ("GET", "/api/terrains"),
        ("POST", "/api/solve"),
        ("GET", "/ws"),
        ("GET", "/api/nothing"),
    ] {
        let (st, v) = call(&s, m, uri, None).await;
        assert_eq!(st, StatusCode::UNAUTHORIZED, "{m} {uri}");
        assert!(error_of(&v).contains("token"));
        let (st, v) = call_with(
            &s,
            m,
            uri,
            None,
            &[("authorization", "Bearer wrong-token-0000")],
        )
        .await;
        assert_eq!(st, StatusCode::UNAUTHORIZED, "{m} {uri}");
        assert!(
            !v.to_string().contains("s3cret"),
            "the token is never echoed"
        );
    }
    let (st, _) = call_with(
        &s,
        "GET",
        "/api/health",
        None,
        &[("authorization", "Bearer s3cret-token-123")],
    )
    .await;
    assert_eq!(st, StatusCode::OK);
    let (st, _) = call(&s, "GET", "/?token=s3cret-token-123", None).await;
    assert_eq!(st, StatusCode::OK);
    assert!(lgrhp_server::needs_token(&"0.0.0.0:8080".parse().unwrap()));
    assert!(!lgrhp_server::needs_token(
        &"127.0.0.1:8080".parse().unwrap()
    ));
    // a non-loopback bind without a token is refused
    let err = lgrhp_server::run_blocking(
        config(":memory:"),
        "0.0.0.0:0".parse().unwrap(),
        Duration::from_secs(1),
        |_, _| {},
    )
    .unwrap_err();
    assert!(err.contains("needs a token"), "{err}");
}

/// The OpenAPI document lists exactly the router's routes (paths and methods).
#[tokio::test]
async fn openapi_matches_the_routes() {
    let s = memory_state();
    let (st, doc) = call(&s, "GET", "/api/openapi.json", None).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(doc["openapi"], "3.1.0");
    let mut documented = BTreeSet::new();
    for (path, ops) in doc["paths"].as_object().unwrap() {
        for m in ops.as_object().unwrap().keys() {
            documented.insert((m.to_uppercase(), path.clone()));
        }
    }
    let routed: BTreeSet<(String, String)> = lgrhp_server::routes()
        .iter()
        .map(|r| (r.method.to_string(), r.path.to_string()))
        .collect();
    assert_eq!(documented, routed);
    // and every listed route is served by the router (not its 404/405 fallbacks)
    for (m, path) in &routed {
        let uri = path.replace("{id}", "999999");
        let (st, v) = call(&s, m, &uri, None).await;
        let fallback = v
            .get("error")
            .and_then(Value::as_str)
            .is_some_and(|e| e.starts_with("no route") || e.starts_with("method"));
        assert!(!fallback, "{m} {path} is not routed: {st} {v}");
    }
}

#[tokio::test]
async fn solve_one_cycle() {
    let s = memory_state();
    let problem =
        std::fs::read_to_string(workspace().join("examples/seed0_n1.problem.json")).unwrap();
    // the data preset has no wall-clock limit (debug builds are slow)
    let (st, v) = call(&s, "POST", "/api/solve?preset=data", Some(problem.clone())).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    assert_eq!(v["status"], "converged", "{}", v["status"]);
    assert_eq!(v["plan"]["knots"].as_array().unwrap().len(), 25);
    assert_eq!(v["plan"]["durations"].as_array().unwrap().len(), 3);
    assert!(v["solve_ms"].as_f64().unwrap() > 0.0);
    // the result is in the solve format
    let r: lgrhp_ocp::io::CycleResultJson = serde_json::from_value(v).unwrap();
    assert!(r.succeeded());
    // bad problems are 400s that name the field
    let mut p: Value = serde_json::from_str(&problem).unwrap();
    p["horizon"] = json!([]);
    let (st, v) = call(&s, "POST", "/api/solve", Some(p.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert!(error_of(&v).contains("horizon"), "{v}");
    let mut p: Value = serde_json::from_str(&problem).unwrap();
    p["swing"] = json!("middle");
    let (st, v) = call(&s, "POST", "/api/solve", Some(p.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert!(error_of(&v).contains("swing"), "{v}");
    let (st, v) = call(
        &s,
        "POST",
        "/api/solve?friction=sticky",
        Some(problem.clone()),
    )
    .await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert!(error_of(&v).contains("friction"), "{v}");
    let mut p: Value = serde_json::from_str(&problem).unwrap();
    p["state"]["com"][0] = json!("__NAN__");
    let text = p.to_string().replace("\"__NAN__\"", "NaN");
    let (st, v) = call(&s, "POST", "/api/solve", Some(text)).await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert!(error_of(&v).contains("NaN"), "{v}");
    let mut p: Value = serde_json::from_str(&problem).unwrap();
    p["horizon"] = json!(vec![p["horizon"][0].clone(); 6]);
    let (st, v) = call(&s, "POST", "/api/solve", Some(p.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert!(error_of(&v).contains("limit of 4"), "{v}");
}

async fn wait_for(s: &AppState, id: i64, timeout: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let (st, v) = call(s, "GET", &format!("/api/episodes/{id}"), None).await;
        assert_eq!(st, StatusCode::OK, "{v}");
        let status = v["status"].as_str().unwrap().to_string();
        if !["queued", "running"].contains(&status.as_str()) {
            return v;
        }
        assert!(t0.elapsed() < timeout, "episode {id} still {status}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// A real long-horizon episode (n = 2) on the flat demo terrain, 2 cycles.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_runs_to_done_with_a_record() {
    let s = memory_state();
    let body = json!({"terrain_id": 1, "method": "long", "lookahead": 2, "cycles": 2});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_i64().unwrap();
    let v = wait_for(&s, id, Duration::from_secs(600)).await;
    assert_eq!(v["status"], "done", "{}", v["error"]);
    assert_eq!(v["method"], "long-n2");
    let rec = &v["record"];
    let cycles = rec["cycles"].as_array().expect("the record is there");
    assert!(!cycles.is_empty());
    assert_eq!(v["progress"]["cycles_done"], cycles.len());
    assert_eq!(rec["config"]["method"]["lookahead"], 2);
    assert_eq!(v["summary"], rec["summary"]);
    // the record is an episode record
    let r: lgrhp_rhp::EpisodeRecord = serde_json::from_value(rec.clone()).unwrap();
    assert_eq!(r.terrain.name, "flat");
    if !cfg!(debug_assertions) {
        // in release the realtime preset plans both cycles (debug builds may hit its time limit)
        assert!(r.summary.completed, "{:?}", r.summary);
        assert_eq!(cycles.len(), 2);
    }
    // listed without the record
    let (_, list) = call(&s, "GET", "/api/episodes", None).await;
    let e = &list["episodes"][0];
    assert_eq!(e["id"], id);
    assert!(e.get("record").is_none());
    // record=false leaves it out
    let (_, v) = call(&s, "GET", &format!("/api/episodes/{id}?record=false"), None).await;
    assert!(v.get("record").is_none());
    // cancelling a finished run is a conflict; delete removes it
    let (st, v) = call(&s, "POST", &format!("/api/episodes/{id}/cancel"), None).await;
    assert_eq!(st, StatusCode::CONFLICT, "{v}");
    let (st, _) = call(&s, "DELETE", &format!("/api/episodes/{id}"), None).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (st, _) = call(&s, "GET", &format!("/api/episodes/{id}"), None).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
}

/// LG-RHP with the shipped oracle, an inline terrain, the concurrent-episode limit and a cancel.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lg_rhp_inline_terrain_limit_and_cancel() {
    let mut cfg = config(":memory:");
    cfg.limits.max_episodes = 1;
    let s = AppState::open(&cfg).unwrap();
    let terrain: Value = serde_json::from_str(&demo_text("flat.json")).unwrap();
    let body = json!({"terrain": terrain, "method": "lg-rhp", "cycles": 30, "preset": "data"});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_i64().unwrap();
    // a second one exceeds the limit of 1
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::TOO_MANY_REQUESTS, "{v}");
    assert!(error_of(&v).contains("limit 1"));
    // wait for the first cycle, then cancel
    let t0 = Instant::now();
    loop {
        let (_, v) = call(&s, "GET", &format!("/api/episodes/{id}?record=false"), None).await;
        if v["progress"]["cycles_done"].as_u64().unwrap() >= 1 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(300));
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (st, v) = call(&s, "POST", &format!("/api/episodes/{id}/cancel"), None).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let v = wait_for(&s, id, Duration::from_secs(300)).await;
    assert_eq!(v["status"], "cancelled");
    assert_eq!(v["summary"]["cancelled"], true);
    let n = v["record"]["cycles"].as_array().unwrap().len();
    assert!((1..30).contains(&n), "{n} cycles");
    assert_eq!(v["record"]["config"]["method"]["kind"], "lg-rhp");
    assert!(v["record"]["cycles"][0]["problem"]["local_objective"].is_object());
    // the slot is free again
    assert_eq!(s.jobs.active(), 0);
}

/// LG-RHP with terminal viability rows: the option reaches the record and every cycle's problem.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lg_rhp_with_terminal_viability() {
    let s = memory_state();
    let body = json!({"terrain_id": 1, "method": "lg-rhp", "cycles": 2, "viability": 0.1, "phase_limits": true});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let v = wait_for(&s, v["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
    assert_eq!(v["status"], "done", "{}", v["error"]);
    let rec = &v["record"];
    assert_eq!(rec["config"]["viability"], 0.1);
    assert_eq!(rec["config"]["phase_limits"], true);
    for c in rec["cycles"].as_array().unwrap() {
        assert_eq!(c["problem"]["local_objective"]["terminal_viability"], 0.1);
        if c["result"]["status"] == "converged" {
            assert_eq!(c["check"]["passes"], true, "{}", c["check"]);
        }
    }
}

/// `"method": "lg-rhp"` is lgrhp's LG-RHP (terminal viability 0.28 s, the phase limits, the
/// rescue with the horizon chosen by terrain: 2 on the moderate demo terrain); `"authors": true`
/// the LG-RHP as published; 0 turns an option off. (Requests that give a long horizon a rescue,
/// or a bad τ, are 400s: `limits_answer_4xx`.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lg_rhp_defaults_to_lgrhps_variant_and_authors_gives_the_published_one() {
    let s = memory_state();
    let cases = [
        (json!({}), Some(0.28), Some(true), Some(2)),
        (json!({"authors": true}), None, None, None),
        (json!({"authors": true, "rescue": 3}), None, None, Some(3)),
        (json!({"viability": 0, "rescue": 0}), None, Some(true), None),
    ];
    for (extra, viability, phase_limits, rescue) in cases {
        let mut body = json!({"terrain_id": 1, "method": "lg-rhp", "cycles": 1});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::ACCEPTED, "{body}: {v}");
        let v = wait_for(&s, v["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
        assert_eq!(v["status"], "done", "{body}: {}", v["error"]);
        let cfg = &v["record"]["config"];
        assert_eq!(cfg["viability"].as_f64(), viability, "{body}: {cfg}");
        assert_eq!(cfg["phase_limits"].as_bool(), phase_limits, "{body}: {cfg}");
        assert_eq!(cfg["rescue"].as_u64(), rescue, "{body}: {cfg}");
        let lo = &v["record"]["cycles"][0]["problem"]["local_objective"];
        assert_eq!(lo["terminal_viability"].as_f64(), viability, "{body}: {lo}");
    }
}

/// Solver settings over the preset reach the solver and the record: a cap of 2 SQP iterations
/// stops the cold first cycle (8 iterations unconstrained) at the cap.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn solver_settings_reach_the_solver_and_the_record() {
    let s = memory_state();
    let body = json!({"terrain_id": 1, "cycles": 2, "settings": {"max_iterations": 2}});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let v = wait_for(&s, v["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
    assert_eq!(v["status"], "done", "{}", v["error"]);
    let rec = &v["record"];
    assert_eq!(rec["config"]["settings"]["max_iterations"], 2);
    let first = &rec["cycles"][0]["result"];
    assert_eq!(first["status"], "iteration_limit", "{first}");
    assert_eq!(first["iterations"], 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_anytime_stop_reaches_the_episode_and_its_record() {
    let s = memory_state();
    // a budget of a millionth of the motion is over before cycle 2's solve starts: with the
    // stop, that solve returns its first feasible point
    let body = json!({"terrain_id": 1, "cycles": 3, "budget_scale": 1e-6, "deadline": true,
                      "preset": "data"});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let v = wait_for(&s, v["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
    assert_eq!(v["status"], "done", "{}", v["error"]);
    let rec = &v["record"];
    assert_eq!(rec["config"]["deadline"], true);
    let c2 = &rec["cycles"][2];
    let status = c2["result"]["status"].as_str().unwrap_or_default();
    assert!(
        status == "near_optimal" || status == "converged",
        "{}",
        c2["result"]
    );
    assert_eq!(c2["online"], false);
    let (st, v) = call(
        &s,
        "POST",
        "/api/episodes",
        Some(json!({"terrain_id": 1, "deadline": "yes"}).to_string()),
    )
    .await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
}

/// Issue 33 item 14: a terrain's name is 1..=80 characters and no other terrain's (400 naming
/// `name`); the shipped demo terrains are flagged in the list (the UI asks before overwriting).
#[tokio::test]
async fn terrain_names_are_bounded_and_unique() {
    let s = memory_state();
    let named =
        |name: &str| demo_text("flat.json").replacen("\"flat\"", &json!(name).to_string(), 1);
    let long: String = "W".repeat(81);
    let (st, v) = call(&s, "POST", "/api/terrains", Some(named(&long))).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert_eq!(
        error_of(&v),
        "name: 81 characters exceed this server's limit of 80"
    );
    for bad in ["", "  ", "two\nlines"] {
        let (st, v) = call(&s, "POST", "/api/terrains", Some(named(bad))).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{bad:?}: {v}");
        assert!(error_of(&v).starts_with("name: "), "{v}");
    }
    let (st, v) = call(&s, "POST", "/api/terrains", Some(named(&long[..80]))).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let id = v["id"].as_i64().unwrap();
    // a name taken: by a demo, by the terrain just saved
    let (st, v) = call(&s, "POST", "/api/terrains", Some(named("flat"))).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert_eq!(
        error_of(&v),
        "name: a terrain named `flat` exists already (id 1); choose another name"
    );
    let (st, v) = call(&s, "PUT", "/api/terrains/2", Some(named(&long[..80]))).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(
        error_of(&v).contains(&format!("exists already (id {id})")),
        "{v}"
    );
    // a terrain keeps its own name when saved again
    let (st, v) = call(&s, "PUT", "/api/terrains/1", Some(named("flat"))).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    // generated: the generator's name, or one given, under the same rules
    let gen = json!({"kind": "moderate", "seed": 3, "steps": 10});
    let (st, v) = call(&s, "POST", "/api/terrains/generate", Some(gen.to_string())).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let (st, v) = call(&s, "POST", "/api/terrains/generate", Some(gen.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(
        error_of(&v).starts_with("name: a terrain named `moderate-seed-3` exists already"),
        "{v}"
    );
    let gen = json!({"kind": "flat", "name": long, "save": false});
    let (st, v) = call(&s, "POST", "/api/terrains/generate", Some(gen.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(error_of(&v).starts_with("name: 81 characters"), "{v}");
    // the list: the demos flagged, nothing stored by the refused requests
    let (_, list) = call(&s, "GET", "/api/terrains", None).await;
    let flags: Vec<(i64, bool)> = list["terrains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["id"].as_i64().unwrap(), t["demo"].as_bool().unwrap()))
        .collect();
    assert_eq!(
        flags,
        vec![
            (1, true),
            (2, true),
            (3, true),
            (4, true),
            (id, false),
            (id + 1, false)
        ]
    );
}

/// Issue 33 item 16: `/favicon.ico` is an SVG icon, not a 404, and needs no token.
#[tokio::test]
async fn the_favicon_is_served_without_a_token() {
    let mut cfg = config(":memory:");
    cfg.token = Some("secret-token-1".into());
    let s = AppState::open(&cfg).unwrap();
    let (st, v) = call(&s, "GET", "/favicon.ico", None).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    let svg = v.as_str().expect("SVG text");
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"), "{svg}");
    // the rest still needs the token
    let (st, _) = call(&s, "GET", "/api/terrains", None).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
}
