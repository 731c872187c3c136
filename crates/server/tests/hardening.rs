//! Issue 33, the server part: each defect a hostile client found, through the router (no socket).

mod common;

use axum::http::StatusCode;
use common::*;
use lgrhp_server::{AppState, Limits};
use serde_json::json;

/// Item 8: `+1`, ` 1` and `1e0` are not ids; `DELETE /api/terrains/+1` deletes nothing.
#[tokio::test]
async fn ids_are_decimal_digits_only() {
    let s = memory_state();
    for uri in [
        "/api/terrains/+1",
        "/api/terrains/%2B1",
        "/api/terrains/%201",
        "/api/terrains/1e0",
    ] {
        let (st, v) = call(&s, "DELETE", uri, None).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{uri}: {v}");
        assert!(error_of(&v).contains("decimal digits only"), "{uri}: {v}");
    }
    let (st, v) = call(&s, "GET", "/api/episodes/+1", None).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(error_of(&v).starts_with("id: `+1`"), "{v}");
    let (st, _) = call(&s, "GET", "/api/terrains/1", None).await;
    assert_eq!(st, StatusCode::OK, "terrain 1 is still there");
}

/// Item 4: the `?token=` query is URL-decoded, as the page's `encodeURIComponent` sends it.
#[tokio::test]
async fn the_query_token_is_url_decoded() {
    let mut cfg = config(":memory:");
    cfg.token = Some("a/b:c+d=e&f%g".into());
    let s = AppState::open(&cfg).unwrap();
    let encoded = "a%2Fb%3Ac%2Bd%3De%26f%25g";
    let (st, v) = call(&s, "GET", &format!("/api/health?token={encoded}"), None).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    // the token pair is removed before the handler reads its own query
    let (st, v) = call(
        &s,
        "GET",
        &format!("/api/episodes/1?token={encoded}&record=false"),
        None,
    )
    .await;
    assert_eq!(st, StatusCode::NOT_FOUND, "{v}");
    let (st, v) = call(&s, "GET", "/api/health?token=a/b:c+d", None).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED, "{v}");
    assert_eq!(error_of(&v), "wrong token");
}

/// Item 10: messages quote the server's limits, not the planner's.
#[tokio::test]
async fn messages_quote_the_servers_limits() {
    let s = memory_state();
    let l = Limits::default();
    assert_eq!((l.max_lookahead, l.max_cycles), (4, 200));
    for (body, expect) in [
        (
            json!({"terrain_id": 1, "method": "long", "lookahead": 0}),
            "lookahead: 0 steps is outside 1..=4 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "method": "long", "lookahead": 6}),
            "lookahead: 6 steps is outside 1..=4 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "cycles": 0}),
            "cycles: 0 is outside 1..=200 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "cycles": 500}),
            "cycles: 500 is outside 1..=200 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "method": "lg-rhp", "rescue": 1}),
            "rescue: a 1-step horizon is outside 2..=4 (this server's limit; 0 for none)",
        ),
    ] {
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{body}: {v}");
        assert_eq!(error_of(&v), expect, "{body}");
    }
    // a server limit beyond the planner's is refused at start
    let mut cfg = config(":memory:");
    cfg.limits.max_lookahead = 9;
    let err = AppState::open(&cfg).err().unwrap();
    assert!(err.contains("max_lookahead: 9 exceeds"), "{err}");
}

/// The flat demo as JSON, changed by `f`.
fn flat_with(f: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(&demo_text("flat.json")).unwrap();
    f(&mut v);
    v.to_string()
}

/// Item 7: coordinates in a sane box, the start CoM where the feet hold it, the goal bounded,
/// unknown fields refused (terrain files, inline terrains, solve problems), budget_scale bounded.
#[tokio::test]
async fn terrains_and_problems_are_bounded_and_strict() {
    let s = memory_state();
    let cases: Vec<(String, &str)> = vec![
        (
            flat_with(|v| v["goal"] = json!([1e308, 0])),
            "goal[0]: 1e308 m is outside ±1000 m",
        ),
        (
            flat_with(|v| v["start"]["com"] = json!([1e308, 0, 0.75])),
            "start.com: x = 1e308 m is outside ±1000 m",
        ),
        (
            flat_with(|v| v["start"]["com"][2] = json!(-5.0)),
            "start.com: (",
        ),
        (
            flat_with(|v| {
                for p in v["patches"][3].as_array_mut().unwrap() {
                    p[0] = json!(p[0].as_f64().unwrap() + 1e15);
                }
            }),
            "patches[3][0]: x = 1.0000000000000014e15 m is outside ±1000 m",
        ),
        (
            flat_with(|v| v["colour"] = json!("red")),
            "json: unknown field `colour`",
        ),
        (
            flat_with(|v| v["start"]["feet"]["middle"] = json!([0, 0, 0])),
            "start.feet: unknown field `middle`",
        ),
    ];
    for (body, expect) in &cases {
        let (st, v) = call(&s, "POST", "/api/terrains", Some(body.clone())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{expect}: {v}");
        assert!(error_of(&v).starts_with(expect), "{v} lacks {expect}");
        // inline in an episode: the same, after `terrain: `
        let ep = format!(r#"{{"terrain": {body}, "cycles": 1}}"#);
        let (st, v) = call(&s, "POST", "/api/episodes", Some(ep)).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{expect}: {v}");
        assert!(
            error_of(&v).starts_with(&format!("terrain: {expect}")),
            "{v} lacks {expect}"
        );
    }
    // a patch wider than 10 m
    let wide = flat_with(|v| {
        v["patches"][2] = json!([
            [20.0, 1.0, 0.0],
            [0.2, 1.0, 0.0],
            [0.2, 0.0, 0.0],
            [20.0, 0.0, 0.0]
        ])
    });
    let (st, v) = call(&s, "POST", "/api/terrains", Some(wide)).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(error_of(&v).contains("more than 10 m"), "{v}");
    // the `id` of GET /api/terrains/{id} may come back
    let with_id = flat_with(|v| v["id"] = json!(1));
    let (st, v) = call(&s, "PUT", "/api/terrains/1", Some(with_id)).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    // solve problems: unknown top-level fields and far coordinates
    let problem =
        std::fs::read_to_string(workspace().join("examples/seed0_n1.problem.json")).unwrap();
    let mut p: serde_json::Value = serde_json::from_str(&problem).unwrap();
    p["extra"] = json!(1);
    let (st, v) = call(&s, "POST", "/api/solve", Some(p.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(
        error_of(&v).starts_with("problem: json: unknown field `extra`"),
        "{v}"
    );
    let mut p: serde_json::Value = serde_json::from_str(&problem).unwrap();
    p["horizon"][0][1][1] = json!(5e5);
    let (st, v) = call(&s, "POST", "/api/solve", Some(p.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(
        error_of(&v).starts_with("problem: horizon[0][1]: y = 500000 m is outside ±1000 m"),
        "{v}"
    );
    // budget_scale
    for b in [1e9, 0.0] {
        let body = json!({"terrain_id": 1, "cycles": 1, "budget_scale": b});
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
        assert!(
            error_of(&v).starts_with(&format!("budget_scale: {b} is outside (0, 100]")),
            "{v}"
        );
    }
    // the planning friction coefficient, for a run and for one solve
    for mu in [0.0, 1.5, -0.3] {
        let body = json!({"terrain_id": 1, "cycles": 1, "mu": mu});
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
        assert!(
            error_of(&v).starts_with(&format!("mu: {mu} is not a friction coefficient")),
            "{v}"
        );
    }
    let (st, v) = call(&s, "POST", "/api/solve?mu=2", Some(problem.clone())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert!(error_of(&v).starts_with("mu: 2 is not"), "{v}");
    let (_, list) = call(&s, "GET", "/api/terrains", None).await;
    assert_eq!(
        list["terrains"].as_array().unwrap().len(),
        4,
        "nothing stored"
    );
}

/// Item 1 (the server's part): client solver settings within the server's limits.
#[tokio::test]
async fn client_solver_settings_are_bounded() {
    let s = memory_state();
    let issue = json!({"terrain_id": 2, "method": "long", "lookahead": 4, "cycles": 1, "preset": "data",
        "settings": {"max_iterations": 1000000000u64, "time_limit_s": 1e9, "tol_primal": 1e-300, "tol_dual": 1e-300,
                     "tol_comp": 1e-300, "near_optimal_window": 0, "min_step": 1e-300}});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(issue.to_string())).await;
    assert_eq!(st, StatusCode::BAD_REQUEST, "{v}");
    assert_eq!(
        error_of(&v),
        "settings.max_iterations: 1000000000 is outside 1..=400 (this server's limit)"
    );
    for (field, value, expect) in [
        (
            "time_limit_s",
            json!(1e9),
            "settings.time_limit_s: 1e9 is outside (0, 120]",
        ),
        (
            "tol_primal",
            json!(1e-300),
            "settings.tol_primal: 1e-300 is outside [1e-10, 0.01]",
        ),
        (
            "tol_dual",
            json!(1e-300),
            "settings.tol_dual: 1e-300 is outside [1e-10, 0.01]",
        ),
        (
            "tol_comp",
            json!(1e-300),
            "settings.tol_comp: 1e-300 is outside [1e-10, 0.01]",
        ),
        (
            "min_step",
            json!(1e-300),
            "settings.min_step: 1e-300 is outside [1e-10, 1]",
        ),
        (
            "near_optimal_window",
            json!(1000),
            "settings.near_optimal_window: 1000 is outside 0..=50",
        ),
        (
            "deadline_s",
            json!(1e6),
            "settings.deadline_s: 1e6 is outside (0, 120]",
        ),
        ("verbose", json!(true), "settings.verbose: not available"),
    ] {
        let body = json!({"terrain_id": 2, "cycles": 1, "settings": {field: value}});
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::BAD_REQUEST, "{field}: {v}");
        assert!(error_of(&v).starts_with(expect), "{v} lacks {expect}");
    }
    // the limits are in /api/health
    let (_, h) = call(&s, "GET", "/api/health", None).await;
    assert_eq!(h["limits"]["solver"]["max_iterations"], 400);
    let (_, list) = call(&s, "GET", "/api/episodes", None).await;
    assert!(list["episodes"].as_array().unwrap().is_empty());
}

/// One request with exactly these headers (no content type added).
async fn raw(
    s: &AppState,
    method: &str,
    uri: &str,
    body: &str,
    headers: &[(&str, &str)],
) -> (StatusCode, serde_json::Value) {
    use http_body_util::BodyExt;
    use tower::ServiceExt;
    let mut req = axum::http::Request::builder().method(method).uri(uri);
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    if !body.is_empty() {
        req = req.header("content-length", body.len().to_string());
    }
    let req = req.body(axum::body::Body::from(body.to_string())).unwrap();
    let resp = lgrhp_server::app(s.clone()).oneshot(req).await.unwrap();
    let st = resp.status();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (
        st,
        serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null),
    )
}

/// Item 5: a page of another origin cannot drive the server; bodies must be JSON.
#[tokio::test]
async fn foreign_origins_and_non_json_bodies_are_refused() {
    let mut cfg = config(":memory:");
    cfg.allowed_origins = vec!["http://viewer.local:9000".into()];
    let s = AppState::open(&cfg).unwrap();
    let terrain = demo_text("flat.json");
    let host = ("host", "127.0.0.1:8080");
    // the issue's request: text/plain from a foreign page
    let (st, v) = raw(
        &s,
        "POST",
        "/api/terrains",
        &terrain,
        &[
            host,
            ("origin", "http://evil.example"),
            ("content-type", "text/plain"),
        ],
    )
    .await;
    assert_eq!(st, StatusCode::FORBIDDEN, "{v}");
    assert!(
        error_of(&v).contains("origin `http://evil.example` may not use this server"),
        "{v}"
    );
    assert!(error_of(&v).contains("--allow-origin"), "{v}");
    // text/plain without an Origin (curl): 415
    let (st, v) = raw(
        &s,
        "POST",
        "/api/terrains",
        &terrain,
        &[host, ("content-type", "text/plain")],
    )
    .await;
    assert_eq!(st, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{v}");
    assert!(
        error_of(&v).contains("needs `Content-Type: application/json`, got `text/plain`"),
        "{v}"
    );
    let (st, v) = raw(&s, "POST", "/api/terrains", &terrain, &[host]).await;
    assert_eq!(st, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{v}");
    // a form post without fields, from a foreign page
    let (st, _) = raw(
        &s,
        "POST",
        "/api/episodes/1/cancel",
        "",
        &[
            host,
            ("origin", "null"),
            ("content-type", "application/x-www-form-urlencoded"),
        ],
    )
    .await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    // a WebSocket upgrade from a foreign page
    let ws = [
        host,
        ("origin", "http://evil.example"),
        ("connection", "upgrade"),
        ("upgrade", "websocket"),
        ("sec-websocket-version", "13"),
        ("sec-websocket-key", "dGhlIHNhbXBsZSBub25jZQ=="),
    ];
    let (st, v) = raw(&s, "GET", "/ws", "", &ws).await;
    assert_eq!(st, StatusCode::FORBIDDEN, "{v}");
    // a rebound DNS name is not loopback, even when Host matches Origin
    let (st, _) = raw(
        &s,
        "GET",
        "/api/terrains",
        "",
        &[
            ("host", "evil.example:8080"),
            ("origin", "http://evil.example:8080"),
        ],
    )
    .await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    // the server's own page, and an allowed origin
    for origin in ["http://127.0.0.1:8080", "http://viewer.local:9000"] {
        let (st, v) = raw(
            &s,
            "POST",
            "/api/terrains",
            &terrain.replacen("\"flat\"", &format!("\"flat from {origin}\""), 1),
            &[
                host,
                ("origin", origin),
                ("content-type", "application/json; charset=utf-8"),
            ],
        )
        .await;
        assert_eq!(st, StatusCode::CREATED, "{origin}: {v}");
    }
    let (_, list) = call(&s, "GET", "/api/terrains", None).await;
    assert_eq!(list["terrains"].as_array().unwrap().len(), 6);
}

/// Item 3: a second server on the same database file refuses to start, and touches nothing.
#[test]
fn a_second_server_on_the_same_database_refuses_to_start() {
    let db = temp_db("locked");
    let first = AppState::open(&config(&db)).unwrap();
    let err = AppState::open(&config(&db))
        .err()
        .expect("the second open fails");
    assert!(err.contains("is in use by another lgrhp server"), "{err}");
    assert!(err.contains(&db.display().to_string()), "{err}");
    drop(first);
    AppState::open(&config(&db)).expect("free again once the first is gone");
}

struct Chan {
    tx: tokio::sync::mpsc::Sender<lgrhp_server::ws::Incoming>,
    rx: tokio::sync::mpsc::Receiver<std::sync::Arc<str>>,
}

/// A protocol connection over channels, its `hello` read.
async fn open(s: &AppState) -> Chan {
    let (tx, mut in_rx) = tokio::sync::mpsc::channel(16);
    let (out_tx, rx) = tokio::sync::mpsc::channel(256);
    let incoming = futures_util::stream::poll_fn(move |cx| in_rx.poll_recv(cx));
    tokio::spawn(lgrhp_server::ws::connection(
        s.clone(),
        Box::pin(incoming),
        out_tx,
        std::sync::Arc::new(tokio::sync::Notify::new()),
    ));
    let mut c = Chan { tx, rx };
    assert_eq!(c.next().await["type"], "hello");
    c
}

impl Chan {
    async fn send(&self, v: serde_json::Value) {
        self.tx
            .send(lgrhp_server::ws::Incoming::Text(v.to_string()))
            .await
            .unwrap();
    }
    async fn next(&mut self) -> serde_json::Value {
        let t = tokio::time::timeout(std::time::Duration::from_secs(120), self.rx.recv())
            .await
            .expect("a message in time")
            .expect("open");
        serde_json::from_str(&t).unwrap()
    }
}

/// Item 2: the impossible-step check (an LP per step) of a create or an edit holds neither the
/// async runtime nor a lock: on a one-thread runtime, another connection's ping is answered
/// while a session on a 400-patch terrain is being created, and while it is being edited.
#[tokio::test(flavor = "current_thread")]
async fn the_impossible_step_check_leaves_the_runtime_free() {
    let s = memory_state();
    let big = lgrhp_terrain::generate_file(lgrhp_terrain::GeneratorKind::Moderate, 3, 400);
    let mut a = open(&s).await;
    let mut b = open(&s).await;
    a.send(json!({"v": 1, "type": "create", "terrain": big, "method": "long", "cycles": 5}))
        .await;
    b.send(json!({"v": 1, "type": "ping", "req": "b"})).await;
    assert_eq!(b.next().await["type"], "pong");
    assert!(
        a.rx.try_recv().is_err(),
        "the session was created before another client's ping was answered"
    );
    let m = a.next().await;
    assert_eq!(m["type"], "session", "{m}");
    assert!(m["impossible_steps"].as_array().is_some());
    assert_eq!(a.next().await["type"], "clients");
    let edit = json!({"op": "move", "patch": 300, "offset": [0.0, 0.0, 0.01]});
    a.send(json!({"v": 1, "type": "edit", "edit": edit})).await;
    b.send(json!({"v": 1, "type": "ping", "req": "b"})).await;
    assert_eq!(b.next().await["type"], "pong");
    assert!(
        a.rx.try_recv().is_err(),
        "the edit was checked before another client's ping was answered"
    );
    let m = a.next().await;
    assert_eq!(m["type"], "terrain", "{m}");
    assert_eq!(m["revision"], 1);
}

/// Item 9: `/api/solve`'s 429 counts one-cycle solves only, and a solve whose caller went away
/// gives its place in the queue back.
#[tokio::test]
async fn the_solve_queue_counts_solves_and_releases_abandoned_ones() {
    use std::sync::Arc;
    let pool = Arc::new(lgrhp_server::WorkerPool::new(1));
    let (release, hold) = std::sync::mpsc::channel::<()>();
    // the one worker is taken
    let p = pool.clone();
    let busy = tokio::spawn(async move { p.run(move || hold.recv().is_ok()).await });
    while pool.busy() == 0 {
        tokio::task::yield_now().await;
    }
    // three episode cycles or WebSocket steps wait: they do not count against solves
    let mut others = vec![];
    for _ in 0..3 {
        let p = pool.clone();
        others.push(tokio::spawn(async move { p.run(|| 0).await }));
    }
    while pool.waiting() < 3 {
        tokio::task::yield_now().await;
    }
    // two solves wait, then their callers go away
    let mut solves = vec![];
    for _ in 0..2 {
        let p = pool.clone();
        solves.push(tokio::spawn(async move { p.try_run(2, || 1).await }));
    }
    while pool.solves_waiting() < 2 {
        tokio::task::yield_now().await;
    }
    let p = pool.clone();
    let third = p.try_run(2, || 1).await.unwrap_err();
    assert_eq!(third.status, StatusCode::TOO_MANY_REQUESTS, "{third}");
    assert!(
        third
            .message
            .contains("2 one-cycle solves waiting (limit 2)"),
        "{third}"
    );
    for s in &solves {
        s.abort();
    }
    for s in solves {
        let _ = s.await;
    }
    assert_eq!((pool.solves_waiting(), pool.waiting()), (0, 3));
    // a new solve is queued, not refused
    let p = pool.clone();
    let queued = tokio::spawn(async move { p.try_run(2, || 7).await });
    while pool.solves_waiting() < 1 {
        tokio::task::yield_now().await;
    }
    release.send(()).unwrap();
    assert!(busy.await.unwrap().unwrap());
    assert_eq!(queued.await.unwrap().unwrap(), 7);
    for o in others {
        assert_eq!(o.await.unwrap().unwrap(), 0);
    }
    assert_eq!((pool.busy(), pool.waiting()), (0, 0));
}

/// Serves `state` on a free loopback port.
async fn start(state: AppState) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(lgrhp_server::serve(listener, state, std::future::pending()));
    addr
}

/// What the server sends on `s` until it closes the connection (`None` if it does not
/// within 10 s).
fn read_to_close(s: &mut std::net::TcpStream) -> Option<String> {
    use std::io::Read;
    s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .unwrap();
    let mut out = vec![];
    let mut buf = [0u8; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return Some(String::from_utf8_lossy(&out).into_owned()),
            Ok(n) => out.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => {
                return Some(String::from_utf8_lossy(&out).into_owned())
            }
            Err(_) => return None,
        }
    }
}

/// Item 6: slow headers, slow bodies and idle keep-alive connections are closed; connections
/// beyond the cap get a 503 at once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_and_idle_connections_are_closed_and_capped() {
    use std::io::Write;
    let mut cfg = config(":memory:");
    cfg.limits.header_timeout_s = 1;
    cfg.limits.body_timeout_s = 1;
    cfg.limits.max_http_connections = 3;
    let addr = start(AppState::open(&cfg).unwrap()).await;
    let out = tokio::task::spawn_blocking(move || {
        let connect = || std::net::TcpStream::connect(addr).unwrap();
        // headers never finished
        let mut slow_head = connect();
        slow_head.write_all(b"GET /api/health HTTP/1.1\r\nHo").unwrap();
        let head = read_to_close(&mut slow_head);
        // a body that never comes whole
        let mut slow_body = connect();
        slow_body
            .write_all(b"POST /api/terrains HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"name\"")
            .unwrap();
        let body = read_to_close(&mut slow_body);
        // one request, then idle
        let mut idle = connect();
        idle.write_all(b"GET /api/health HTTP/1.1\r\nHost: x\r\n\r\n")
            .unwrap();
        let kept = read_to_close(&mut idle);
        // three open connections, then a fourth
        let held: Vec<_> = (0..3).map(|_| connect()).collect();
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut extra = connect();
        let refused = read_to_close(&mut extra);
        drop(held);
        (head, body, kept, refused)
    })
    .await
    .unwrap();
    let (head, body, kept, refused) = out;
    assert!(
        head.is_some(),
        "a connection with unfinished headers stays open"
    );
    let body = body.expect("a slow body is cut");
    assert!(body.starts_with("HTTP/1.1 408"), "{body}");
    assert!(
        body.contains("request body: not received within 1 s"),
        "{body}"
    );
    let kept = kept.expect("an idle keep-alive connection is closed");
    assert!(kept.starts_with("HTTP/1.1 200"), "{kept}");
    let refused = refused.expect("the connection over the cap is closed");
    assert!(refused.starts_with("HTTP/1.1 503"), "{refused}");
    assert!(refused.contains("3 connections are open"), "{refused}");
}

/// A log sink for one test.
#[derive(Clone, Default)]
struct Sink(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

impl std::io::Write for Sink {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Logging: a panic in a solve is logged with its details and its request's id; the client's
/// 500 says nothing internal; every response carries an `x-request-id`.
#[test]
fn a_500_is_logged_and_its_body_says_nothing_internal() {
    use axum::response::IntoResponse;
    use http_body_util::BodyExt;
    let sink = Sink::default();
    let w = sink.clone();
    let sub = tracing_subscriber::fmt()
        .with_writer(move || w.clone())
        .with_ansi(false)
        .finish();
    let _guard = tracing::subscriber::set_default(sub);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let pool = lgrhp_server::WorkerPool::new(1);
        let span = tracing::info_span!("request", id = "r-77");
        let err = {
            use tracing::Instrument;
            pool.run(|| -> u8 { panic!("secret detail at /srv/data") })
                .instrument(span)
                .await
                .unwrap_err()
        };
        assert_eq!(err.status, StatusCode::INTERNAL_SERVER_ERROR);
        let resp = err.into_response();
        let body = resp.into_body().collect().await.unwrap().to_bytes();
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["error"], lgrhp_server::error::INTERNAL_MESSAGE);
        assert!(!body.windows(6).any(|w| w == b"secret"), "no internal text");
        // a response through the router has its request id
        let s = memory_state();
        let req = axum::http::Request::get("/api/health")
            .body(axum::body::Body::empty())
            .unwrap();
        use tower::ServiceExt;
        let resp = lgrhp_server::app(s).oneshot(req).await.unwrap();
        assert!(resp.headers().contains_key("x-request-id"));
    });
    let log = String::from_utf8(sink.0.lock().unwrap().clone()).unwrap();
    assert!(log.contains("ERROR"), "{log}");
    assert!(log.contains("secret detail at /srv/data"), "{log}");
    assert!(
        log.contains("r-77"),
        "the line carries the request's span: {log}"
    );
}

/// Item 1: a cancel stops the solve in progress. The one cycle of a cold long n = 4 episode
/// takes seconds; cancelled while it is planned, the run ends `cancelled` with no cycle (were the
/// flag read only between cycles, that cycle would be planned and the run `done`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_stops_the_solve_in_progress() {
    use std::time::{Duration, Instant};
    let s = memory_state();
    let body =
        json!({"terrain_id": 2, "method": "long", "lookahead": 4, "cycles": 1, "preset": "data"});
    let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_i64().unwrap();
    let status = |v: &serde_json::Value| v["status"].as_str().unwrap_or("").to_string();
    let t0 = Instant::now();
    loop {
        let (_, v) = call(&s, "GET", &format!("/api/episodes/{id}?record=false"), None).await;
        if status(&v) == "running" {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "{v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (st, v) = call(&s, "POST", &format!("/api/episodes/{id}/cancel"), None).await;
    assert_eq!(st, StatusCode::ACCEPTED, "{v}");
    let t0 = Instant::now();
    let v = loop {
        let (_, v) = call(&s, "GET", &format!("/api/episodes/{id}"), None).await;
        if !["queued", "running"].contains(&status(&v).as_str()) {
            break v;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "{v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert_eq!(v["status"], "cancelled", "{v}");
    assert_eq!(v["summary"]["cancelled"], true, "{v}");
    assert_eq!(
        v["record"]["cycles"].as_array().map(Vec::len),
        Some(0),
        "{v}"
    );
    assert_eq!(s.jobs.active(), 0);
}
