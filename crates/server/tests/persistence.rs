//! Persistence: what was written before the server went away is there after a restart, and runs
//! that were going on are marked interrupted. Once with the state dropped in-process, once with
//! a server process killed (SIGKILL) in the middle of a run.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::*;
use lgrhp_server::AppState;
use serde_json::{json, Value};

async fn wait_done(s: &AppState, id: i64) -> Value {
    let t0 = Instant::now();
    loop {
        let (_, v) = call(s, "GET", &format!("/api/episodes/{id}"), None).await;
        if !["queued", "running"].contains(&v["status"].as_str().unwrap()) {
            return v;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "still running");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reopened_database_keeps_terrains_and_runs() {
    let db = temp_db("reopen");
    let cfg = config(&db);
    let (tid, eid, record) = {
        let s = AppState::open(&cfg).unwrap();
        let (st, v) = call(
            &s,
            "POST",
            "/api/terrains/generate",
            Some(json!({"kind": "moderate", "seed": 11, "steps": 10, "name": "kept"}).to_string()),
        )
        .await;
        assert_eq!(st, StatusCode::CREATED);
        let tid = v["id"].as_i64().unwrap();
        let body = json!({"terrain_id": 1, "method": "lg-rhp", "cycles": 1, "preset": "data"});
        let (st, v) = call(&s, "POST", "/api/episodes", Some(body.to_string())).await;
        assert_eq!(st, StatusCode::ACCEPTED);
        let eid = v["id"].as_i64().unwrap();
        let v = wait_done(&s, eid).await;
        assert_eq!(v["status"], "done", "{v}");
        (tid, eid, v["record"].clone())
    }; // the state (and its connection) dropped here
    let s = AppState::open(&cfg).unwrap();
    assert_eq!(s.interrupted_at_start, 0);
    let (st, v) = call(&s, "GET", &format!("/api/terrains/{tid}"), None).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(v["name"], "kept");
    let (_, v) = call(&s, "GET", &format!("/api/episodes/{eid}"), None).await;
    assert_eq!(v["status"], "done");
    assert_eq!(v["record"], record);
    // the demo terrains are seeded once: a deleted demo stays deleted
    let (st, _) = call(&s, "DELETE", "/api/terrains/2", None).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    drop(s);
    let s = AppState::open(&cfg).unwrap();
    let (_, list) = call(&s, "GET", "/api/terrains", None).await;
    let ids: Vec<i64> = list["terrains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, [1, 3, 4, tid]);
}

/// One HTTP/1.1 request over a plain socket: status and JSON body.
fn http(addr: SocketAddr, method: &str, path: &str, body: &str) -> (u16, Value) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).expect("response");
    let status = out
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status line");
    let body = out.split("\r\n\r\n").nth(1).unwrap_or("");
    (status, serde_json::from_str(body).unwrap_or(Value::Null))
}

const CHILD_DB: &str = "LGRHP_TEST_CHILD_DB";
const CHILD_ADDR: &str = "LGRHP_TEST_CHILD_ADDR_FILE";

/// Not a test on its own: the server process of `a_killed_server_loses_nothing_finished`,
/// started by it (this test binary run again with `--ignored --exact`).
#[test]
#[ignore = "run by a_killed_server_loses_nothing_finished as its server process"]
fn child_server() {
    let (Ok(db), Ok(addr_file)) = (std::env::var(CHILD_DB), std::env::var(CHILD_ADDR)) else {
        return;
    };
    let cfg = config(PathBuf::from(db));
    lgrhp_server::run_blocking(
        cfg,
        "127.0.0.1:0".parse().unwrap(),
        Duration::from_secs(1),
        |addr, _| {
            std::fs::write(&addr_file, addr.to_string()).unwrap();
        },
    )
    .unwrap();
}

#[test]
fn a_killed_server_loses_nothing_finished() {
    let db = temp_db("killed");
    let addr_file = db.with_extension("addr");
    let _ = std::fs::remove_file(&addr_file);
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["child_server", "--exact", "--ignored", "--nocapture"])
        .env(CHILD_DB, &db)
        .env(CHILD_ADDR, &addr_file)
        .stdout(Stdio::null())
        .spawn()
        .expect("server process");
    let t0 = Instant::now();
    let addr: SocketAddr = loop {
        if let Ok(t) = std::fs::read_to_string(&addr_file) {
            if let Ok(a) = t.parse() {
                break a;
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the server did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let copy = demo_text("moderate.json").replacen("moderate-seed-1", "moderate-copy", 1);
    let (st, v) = http(addr, "POST", "/api/terrains", &copy);
    assert_eq!(st, 201, "{v}");
    let tid = v["id"].as_i64().unwrap();
    // a finished run
    let body = json!({"terrain_id": 1, "method": "lg-rhp", "cycles": 1, "preset": "data"});
    let (st, v) = http(addr, "POST", "/api/episodes", &body.to_string());
    assert_eq!(st, 202, "{v}");
    let done_id = v["id"].as_i64().unwrap();
    let t0 = Instant::now();
    loop {
        let (_, v) = http(
            addr,
            "GET",
            &format!("/api/episodes/{done_id}?record=false"),
            "",
        );
        if v["status"] == "done" {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "{v}");
        std::thread::sleep(Duration::from_millis(100));
    }
    // a run going on when the process dies
    let body = json!({"terrain_id": 1, "method": "lg-rhp", "cycles": 30, "preset": "data"});
    let (st, v) = http(addr, "POST", "/api/episodes", &body.to_string());
    assert_eq!(st, 202, "{v}");
    let running_id = v["id"].as_i64().unwrap();
    let (_, v) = http(addr, "GET", &format!("/api/episodes/{running_id}"), "");
    assert!(
        ["queued", "running"].contains(&v["status"].as_str().unwrap()),
        "{v}"
    );
    child.kill().expect("SIGKILL");
    child.wait().unwrap();

    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let s = AppState::open(&config(&db)).unwrap();
        assert_eq!(s.interrupted_at_start, 1);
        let (st, v) = call(&s, "GET", &format!("/api/terrains/{tid}"), None).await;
        assert_eq!(st, StatusCode::OK);
        assert_eq!(v["name"], "moderate-copy");
        let (_, v) = call(&s, "GET", &format!("/api/episodes/{done_id}"), None).await;
        assert_eq!(v["status"], "done");
        assert_eq!(v["record"]["cycles"].as_array().unwrap().len(), 1);
        let (_, v) = call(&s, "GET", &format!("/api/episodes/{running_id}"), None).await;
        assert_eq!(v["status"], "interrupted", "{v}");
        assert!(v["error"].as_str().unwrap().contains("stopped"));
    });
}
