//! The WebSocket protocol over a real socket (127.0.0.1, a free port): a session that two clients
//! watch, edits, a step with its plan, a run, stop, errors; every message checked against the
//! protocol's JSON Schema and its `seq` numbers checked for gaps. And the protocol over channels,
//! no socket.
#![allow(clippy::too_many_lines)] // a session reads top to bottom

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use futures_util::{SinkExt, StreamExt};
use lgrhp_server::ws::{connection, Incoming};
use lgrhp_server::AppState;
use serde_json::{json, Value};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, Notify};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Planning a cycle in a debug build takes seconds.
const WAIT: Duration = Duration::from_secs(300);

async fn start(state: AppState) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(lgrhp_server::serve(listener, state, std::future::pending()));
    addr
}

struct Client {
    ws: Ws,
    last_seq: Option<u64>,
}

impl Client {
    async fn connect(addr: std::net::SocketAddr) -> Client {
        let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
            .await
            .expect("upgrade");
        let mut c = Client { ws, last_seq: None };
        let hello = c.recv().await;
        assert_eq!(hello["type"], "hello");
        assert_eq!(hello["protocol"], 1);
        c
    }

    async fn send(&mut self, msg: Value) {
        assert_valid("ClientMessage", &msg);
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .await
            .unwrap();
    }

    /// The next message; checks it against the schema and that session broadcasts come in order
    /// with no gap.
    async fn recv(&mut self) -> Value {
        loop {
            let m = tokio::time::timeout(WAIT, self.ws.next())
                .await
                .expect("a message in time")
                .expect("open")
                .expect("frame");
            if let Message::Text(t) = m {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                assert_valid("ServerMessage", &v);
                if v["type"] == "session" {
                    self.last_seq = v["seq"].as_u64();
                } else if let Some(seq) = v.get("seq").and_then(Value::as_u64) {
                    if let Some(last) = self.last_seq {
                        assert_eq!(seq, last + 1, "lost or reordered message: {v}");
                    }
                    self.last_seq = Some(seq);
                }
                return v;
            }
        }
    }

    /// Skips messages until one of type `t`.
    async fn until(&mut self, t: &str) -> Value {
        loop {
            let v = self.recv().await;
            if v["type"] == t {
                return v;
            }
            assert_ne!(v["type"], "error", "while waiting for {t}: {v}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_watched_by_two_clients() {
    // a session no client watches closes after its grace, here 1 s
    let mut cfg = config(":memory:");
    cfg.limits.session_grace_s = 1;
    let s = AppState::open(&cfg).unwrap();
    let addr = start(s.clone()).await;
    let mut a = Client::connect(addr).await;
    let mut b = Client::connect(addr).await;

    // A creates a session on the flat demo terrain, LG-RHP (1-step cycles: quick in debug too)
    a.send(
        json!({"v": 1, "type": "create", "req": "c1", "terrain_id": 1,
                  "method": "lg-rhp", "cycles": 4, "preset": "data"}),
    )
    .await;
    let sess = a.until("session").await;
    assert_eq!(sess["reason"], "created");
    assert_eq!(sess["req"], "c1");
    assert_eq!(sess["terrain"]["name"], "flat");
    assert_eq!(sess["state"]["cycle"], 0);
    let id = sess["session"].as_str().unwrap().to_string();

    // B joins and gets the whole session
    b.send(json!({"v": 1, "type": "join", "session": id})).await;
    let joined = b.until("session").await;
    assert_eq!(joined["reason"], "joined");
    assert_eq!(joined["clients"], 2);
    // A saw its own join (1 client), then B's (2)
    assert_eq!(a.until("clients").await["clients"], 1);
    assert_eq!(a.until("clients").await["clients"], 2);

    // an edit by A reaches both
    a.send(json!({"v": 1, "type": "edit", "req": 7,
                  "edit": {"op": "tilt", "patch": 6, "kind": "X_positive", "angle": 0.1}}))
        .await;
    for c in [&mut a, &mut b] {
        let t = c.until("terrain").await;
        assert_eq!(t["revision"], 1);
        assert_eq!(t["edit"]["op"], "tilt");
        let f = lgrhp_terrain::TerrainFile::from_json(&t["terrain"].to_string()).unwrap();
        let slope = f.validate().unwrap().patches[6].slope();
        assert!((slope - 0.1).abs() < 1e-12);
    }
    // an invalid edit: an error to A only, nothing changes
    let mut bad = lgrhp_terrain::TerrainFile::from_json(&joined["terrain"].to_string())
        .unwrap()
        .patches[3]
        .clone();
    bad[0][2] += 0.05;
    a.send(json!({"v": 1, "type": "edit", "req": 8,
                  "edit": {"op": "set_vertices", "patch": 3, "vertices": bad}}))
        .await;
    let e = a.until("error").await;
    assert_eq!(e["code"], 400);
    assert_eq!(e["req"], 8);
    assert!(e["message"].as_str().unwrap().contains("planar"), "{e}");

    // A steps one cycle: both receive it with its plan, time, budget, online flag and status
    a.send(json!({"v": 1, "type": "step", "req": "s1"})).await;
    let ca = a.until("cycle").await;
    let cb = b.until("cycle").await;
    assert_eq!(ca, cb, "the same broadcast");
    let cy = &ca["cycle"];
    assert_eq!(cy["index"], 0);
    assert_eq!(ca["req"], "s1");
    assert!(cy["converged"].as_bool().unwrap(), "{}", cy["status"]);
    assert_eq!(cy["plan"]["knots"].as_array().unwrap().len(), 25);
    // an LG-RHP cycle carries the oracle's local objective (its predicted landing and timing)
    let lo = &cy["local_objective"];
    assert_eq!(lo["landing"].as_array().map(Vec::len), Some(3), "{lo}");
    assert_eq!(lo["durations"].as_array().map(Vec::len), Some(3), "{lo}");
    assert!(cy["compute_s"].as_f64().unwrap() > 0.0);
    assert!(
        cy["budget_s"].is_null() && cy["online"].is_null(),
        "cycle 0 is not scored"
    );
    assert_eq!(ca["state"]["cycle"], 1);
    assert_eq!(ca["state"]["locked"], 1);

    // patch 0 is stepped on now: editing it is refused
    a.send(
        json!({"v": 1, "type": "edit", "edit": {"op": "move", "patch": 0, "offset": [0, 0, 0.01]}}),
    )
    .await;
    let e = a.until("error").await;
    assert!(
        e["message"].as_str().unwrap().contains("already planned"),
        "{e}"
    );

    // B runs 2 cycles: run_started, a cycle each, run_end, seen by A too
    b.send(json!({"v": 1, "type": "run", "cycles": 2})).await;
    for c in [&mut a, &mut b] {
        c.until("run_started").await;
        let c1 = c.until("cycle").await;
        assert_eq!(c1["cycle"]["index"], 1);
        let c2 = c.until("cycle").await;
        assert_eq!(c2["cycle"]["index"], 2);
        assert!(
            c2["cycle"]["budget_s"].as_f64().unwrap() > 0.0,
            "cycle 2 is scored"
        );
        assert!(c2["cycle"]["online"].is_boolean());
        let end = c.until("run_end").await;
        assert_eq!(end["reason"], "count");
        assert_eq!(end["cycles_run"], 2);
    }

    // a late client sees the cycles so far
    let mut late = Client::connect(addr).await;
    late.send(json!({"v": 1, "type": "join", "session": id}))
        .await;
    let snap = late.until("session").await;
    assert_eq!(snap["cycles"].as_array().unwrap().len(), 3);
    assert_ne!(
        snap["terrain"]["patches"][6], joined["terrain"]["patches"][6],
        "a late client gets the edited terrain"
    );

    // reset: back to cycle 0 for everyone
    a.send(json!({"v": 1, "type": "reset"})).await;
    for c in [&mut a, &mut b] {
        let r = c.until("session").await;
        assert_eq!(r["reason"], "reset");
        assert_eq!(r["state"]["cycle"], 0);
        assert!(r["cycles"].as_array().unwrap().is_empty());
    }
    drop(late);

    // a run stops when asked
    a.send(json!({"v": 1, "type": "run", "cycles": 4})).await;
    a.until("run_started").await;
    a.send(json!({"v": 1, "type": "stop", "req": "halt"})).await;
    let ack = a.until("ack").await;
    assert_eq!(ack["request"], "stop");
    let end = a.until("run_end").await;
    assert!(
        ["stopped", "done"].contains(&end["reason"].as_str().unwrap()),
        "{end}"
    );
    assert!(end["cycles_run"].as_u64().unwrap() < 4);

    // when every client has gone, the session goes
    drop(a);
    drop(b);
    let t0 = std::time::Instant::now();
    while !s.sessions.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(10), "the session stays");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Bad requests over the protocol, without a socket: each an `error` naming the problem, and
/// the connection keeps serving.
#[tokio::test]
async fn protocol_errors_over_channels() {
    // no grace: the session closes when its last client leaves
    let mut cfg = config(":memory:");
    cfg.limits.session_grace_s = 0;
    let s = AppState::open(&cfg).unwrap();
    let (in_tx, in_rx) = mpsc::channel::<Incoming>(16);
    let (out_tx, mut out_rx) = mpsc::channel::<Arc<str>>(64);
    let conn = tokio::spawn(connection(
        s.clone(),
        Box::pin(tokio_stream_from(in_rx)),
        out_tx,
        Arc::new(Notify::new()),
    ));
    assert_eq!(next(&mut out_rx).await["type"], "hello");
    let cases: Vec<(Incoming, u16, &str)> = vec![
        (Incoming::Text("{oops".into()), 400, "invalid JSON"),
        (Incoming::Text("[1]".into()), 400, "JSON object"),
        (
            Incoming::Text(json!({"type": "step"}).to_string()),
            400,
            "v: missing",
        ),
        (
            Incoming::Text(json!({"v": 2, "type": "step"}).to_string()),
            400,
            "not supported",
        ),
        (
            Incoming::Text(json!({"v": 1}).to_string()),
            400,
            "type: missing",
        ),
        (
            Incoming::Text(json!({"v": 1, "type": "dance"}).to_string()),
            400,
            "unknown message type",
        ),
        (
            Incoming::Text(json!({"v": 1, "type": "step"}).to_string()),
            409,
            "not in a session",
        ),
        (
            Incoming::Text(json!({"v": 1, "type": "join", "session": "s999"}).to_string()),
            404,
            "no session",
        ),
        (
            Incoming::Text(json!({"v": 1, "type": "run", "cycles": "many"}).to_string()),
            400,
            "run:",
        ),
        (
            Incoming::Text(
                json!({"v": 1, "type": "create", "terrain_id": 1, "cycles": 100000}).to_string(),
            ),
            400,
            "cycles",
        ),
        (
            Incoming::Text(
                json!({"v": 1, "type": "create", "terrain_id": 1, "colour": 1}).to_string(),
            ),
            400,
            "unknown field",
        ),
        (
            Incoming::Text(
                json!({"v": 1, "type": "create", "terrain_id": 1, "settings": {"qp_tol": -1.0}})
                    .to_string(),
            ),
            400,
            "settings.qp_tol: -1 is outside [1e-10, 0.01]",
        ),
        (
            Incoming::Text(json!({"v": 1, "type": "create", "terrain": {"name": "x"}}).to_string()),
            400,
            "start: missing",
        ),
        (Incoming::Binary, 400, "binary"),
    ];
    for (msg, code, expect) in cases {
        in_tx.send(msg.clone()).await.unwrap();
        let e = next(&mut out_rx).await;
        assert_eq!(e["type"], "error", "{msg:?}");
        assert_eq!(e["code"], code, "{msg:?}: {e}");
        assert!(
            e["message"].as_str().unwrap().contains(expect),
            "{msg:?}: {e}"
        );
    }
    // still serving
    in_tx
        .send(Incoming::Text(
            json!({"v": 1, "type": "ping", "req": 1}).to_string(),
        ))
        .await
        .unwrap();
    let p = next(&mut out_rx).await;
    assert_eq!(
        (p["type"].as_str(), p["req"].as_i64()),
        (Some("pong"), Some(1))
    );
    // a session over channels: create, then an edit that deletes too many patches
    in_tx
        .send(Incoming::Text(
            json!({"v": 1, "type": "create", "terrain_id": 3, "cycles": 11, "lookahead": 2})
                .to_string(),
        ))
        .await
        .unwrap();
    let sess = next(&mut out_rx).await;
    assert_eq!(sess["type"], "session", "{sess}");
    assert_eq!(sess["impossible_steps"], json!([]), "the demo is walkable");
    assert_eq!(next(&mut out_rx).await["type"], "clients");
    in_tx
        .send(Incoming::Text(
            json!({"v": 1, "type": "edit", "edit": {"op": "delete", "patch": 11}}).to_string(),
        ))
        .await
        .unwrap();
    let e = next(&mut out_rx).await;
    assert_eq!(e["type"], "error");
    assert!(
        e["message"].as_str().unwrap().contains("contact patches"),
        "{e}"
    );
    in_tx
        .send(Incoming::Text(
            json!({"v": 1, "type": "edit", "edit": {"op": "tilt", "patch": 5, "kind": "sideways", "angle": 0.1}}).to_string(),
        ))
        .await
        .unwrap();
    let e = next(&mut out_rx).await;
    assert!(
        e["message"].as_str().unwrap().contains("unknown tilt kind"),
        "{e}"
    );
    // a 24.6° slope falling away from the other foot: the edit is applied, and the terrain message
    // names the step no plan can take (lgrhp terrain stances on the same patch: margin -0.0101 m)
    in_tx
        .send(Incoming::Text(
            json!({"v": 1, "type": "edit", "edit": {"op": "tilt", "patch": 5, "kind": "X_positive", "angle": 0.43}}).to_string(),
        ))
        .await
        .unwrap();
    let t = next(&mut out_rx).await;
    assert_eq!(t["type"], "terrain", "{t}");
    let bad = t["impossible_steps"].as_array().unwrap();
    assert_eq!(bad.len(), 1, "{t}");
    assert_eq!(bad[0]["step"], 5);
    assert_eq!(bad[0]["right_patch"], "patches[5]");
    let m = bad[0]["margin"].as_f64().unwrap();
    assert!((m + 0.0101).abs() < 1e-4, "{m}");
    assert!(bad[0]["why"]
        .as_str()
        .unwrap()
        .contains("no double support"));
    assert_eq!(s.sessions.len(), 1);
    drop(in_tx);
    conn.await.unwrap();
    assert_eq!(
        s.sessions.len(),
        0,
        "the last client left: the session is gone"
    );
}

async fn next(rx: &mut mpsc::Receiver<Arc<str>>) -> Value {
    let t = tokio::time::timeout(Duration::from_secs(30), rx.recv())
        .await
        .unwrap()
        .unwrap();
    let v: Value = serde_json::from_str(&t).unwrap();
    assert_valid("ServerMessage", &v);
    v
}

/// A stream over an mpsc receiver.
fn tokio_stream_from(
    mut rx: mpsc::Receiver<Incoming>,
) -> impl futures_util::Stream<Item = Incoming> {
    futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx))
}

/// Issue 33 "Plus": a session's episode is stored like a REST run (`GET /api/episodes`): at its
/// first cycle, running; with its record once over; a reset stores the episode so far as
/// cancelled. A session no client watches stays open for its grace, so a reloaded page joins
/// it again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_episodes_are_stored_and_a_left_session_can_be_joined_again() {
    let s = memory_state();
    assert_eq!(s.limits.session_grace_s, 60);
    let addr = start(s.clone()).await;
    let mut a = Client::connect(addr).await;
    a.send(
        json!({"v": 1, "type": "create", "terrain_id": 1, "method": "lg-rhp",
                  "cycles": 2, "preset": "data"}),
    )
    .await;
    let sess = a.until("session").await;
    assert_eq!(
        sess["episode_id"],
        Value::Null,
        "nothing stored before a cycle"
    );
    let id = sess["session"].as_str().unwrap().to_string();
    let (_, list) = call(&s, "GET", "/api/episodes", None).await;
    assert_eq!(list["episodes"], json!([]));

    a.send(json!({"v": 1, "type": "step"})).await;
    let c = a.until("cycle").await;
    let e1 = c["episode_id"]
        .as_i64()
        .expect("the episode is stored at its first cycle");
    let (_, list) = call(&s, "GET", "/api/episodes", None).await;
    let row = &list["episodes"][0];
    assert_eq!(row["id"], e1, "{list}");
    assert_eq!(row["status"], "running", "{row}");
    assert_eq!(row["terrain_id"], 1);
    assert_eq!(row["terrain_name"], "flat");
    assert_eq!(row["progress"]["cycles_done"], 1, "{row}");
    assert_eq!(row["progress"]["cycles_requested"], 2, "{row}");
    assert_eq!(row["config"]["viability"], 0.28, "{row}");

    a.send(json!({"v": 1, "type": "step"})).await;
    let c = a.until("cycle").await;
    assert_eq!(c["done"], true);
    assert_eq!(c["episode_id"], e1);
    let ep = wait_status(&s, e1, "done").await;
    let cycles = ep["record"]["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 2, "{ep}");
    assert_eq!(ep["summary"]["cycles_requested"], 2, "{ep}");
    assert_eq!(ep["progress"]["cycles_done"], 2, "{ep}");

    // a new episode after a reset, stored when its first cycle is planned
    a.send(json!({"v": 1, "type": "reset"})).await;
    assert_eq!(a.until("session").await["episode_id"], Value::Null);
    a.send(json!({"v": 1, "type": "step"})).await;
    let e2 = a.until("cycle").await["episode_id"].as_i64().unwrap();
    assert_ne!(e2, e1);

    // A goes (a page reloads): the session waits, B joins it and finds the cycle planned
    drop(a);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(s.sessions.len(), 1, "the session stays for its grace");
    let mut b = Client::connect(addr).await;
    b.send(json!({"v": 1, "type": "join", "session": id})).await;
    let joined = b.until("session").await;
    assert_eq!(joined["reason"], "joined");
    assert_eq!(joined["cycles"].as_array().unwrap().len(), 1);
    assert_eq!(joined["episode_id"], e2);
    // B resets: the episode so far is stored as cancelled, with its one cycle
    b.send(json!({"v": 1, "type": "reset"})).await;
    b.until("session").await;
    let ep = wait_status(&s, e2, "cancelled").await;
    assert_eq!(ep["record"]["cycles"].as_array().unwrap().len(), 1, "{ep}");
    let (_, list) = call(&s, "GET", "/api/episodes", None).await;
    assert_eq!(list["episodes"].as_array().unwrap().len(), 2, "{list}");
}

/// The stored episode `id` once its status is `status` (the end is written off the async threads).
async fn wait_status(s: &AppState, id: i64, status: &str) -> Value {
    let t0 = std::time::Instant::now();
    loop {
        let (_, v) = call(s, "GET", &format!("/api/episodes/{id}"), None).await;
        if v["status"] == status {
            return v;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "episode {id} is not {status}: {v}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
