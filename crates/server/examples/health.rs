//! `/api/health` latency while many sessions are created at once on a large terrain, in one
//! process on 127.0.0.1: the impossible-step check of each create (an LP per step) must not
//! hold the async runtime or the sessions lock.
//!
//! Generates a moderate terrain of `--patches` (400, the server's limit) contact patches, opens
//! `--sessions` (20) WebSocket connections and sends `create` on all of them at once, while one
//! HTTP/1.1 keep-alive client asks `/api/health` every 5 ms until every session is created;
//! reports the health latency p50 / p99 / max and how long the creates took.
//!
//! ```sh
//! cargo run --release -p lgrhp-server --example health -- [--sessions 20] [--patches 400] [--workers 1]
//! ```

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use lgrhp_server::{AppState, ServerConfig};
use serde_json::{json, Value};
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio_tungstenite::tungstenite::Message;

fn arg(args: &[String], name: &str, default: usize) -> usize {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse().expect("a number"))
        .unwrap_or(default)
}

/// One `create` on its own connection: the time to its `session` message.
async fn create(addr: std::net::SocketAddr, terrain: Value) -> Result<f64, String> {
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
        .await
        .map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let msg = json!({"v": 1, "type": "create", "terrain": terrain, "method": "long", "cycles": 5});
    ws.send(Message::Text(msg.to_string().into()))
        .await
        .map_err(|e| e.to_string())?;
    while let Some(m) = ws.next().await {
        let Message::Text(t) = m.map_err(|e| e.to_string())? else {
            continue;
        };
        let v: Value = serde_json::from_str(t.as_str()).map_err(|e| e.to_string())?;
        match v["type"].as_str() {
            Some("session") => return Ok(t0.elapsed().as_secs_f64()),
            Some("error") => return Err(format!("server: {}", v["message"])),
            _ => {}
        }
    }
    Err("closed before the session came".into())
}

fn pct(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

#[tokio::main]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sessions = arg(&args, "--sessions", 20);
    let patches = arg(&args, "--patches", 400);
    let workers = arg(&args, "--workers", 1);
    let oracle = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../oracles/default");
    let mut cfg = ServerConfig::new(":memory:", oracle);
    cfg.workers = workers;
    let state = AppState::open(&cfg).expect("state");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(lgrhp_server::serve(listener, state, std::future::pending()));
    let terrain = serde_json::to_value(lgrhp_terrain::generate_file(
        lgrhp_terrain::GeneratorKind::Moderate,
        3,
        patches,
    ))
    .unwrap();

    // the health client: one keep-alive connection
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    tcp.set_nodelay(true).unwrap();
    let (rd, mut wr) = tcp.into_split();
    let mut rd = BufReader::new(rd);
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let d = done.clone();
    let health = tokio::spawn(async move {
        let mut lat = vec![];
        while !d.load(std::sync::atomic::Ordering::Relaxed) {
            let t0 = Instant::now();
            let req = format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\n\r\n");
            wr.write_all(req.as_bytes()).await.unwrap();
            let mut len = 0;
            loop {
                let mut line = String::new();
                rd.read_line(&mut line).await.unwrap();
                if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap();
                }
                if line == "\r\n" {
                    break;
                }
            }
            let mut body = vec![0u8; len];
            rd.read_exact(&mut body).await.unwrap();
            lat.push(t0.elapsed().as_secs_f64() * 1000.0);
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        lat
    });
    tokio::time::sleep(Duration::from_millis(200)).await;
    let t0 = Instant::now();
    let creates: Vec<_> = (0..sessions)
        .map(|_| tokio::spawn(create(addr, terrain.clone())))
        .collect();
    let mut times = vec![];
    for c in creates {
        times.push(c.await.unwrap().expect("create"));
    }
    let wall = t0.elapsed().as_secs_f64();
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let mut lat = health.await.unwrap();
    lat.sort_by(f64::total_cmp);
    times.sort_by(f64::total_cmp);
    println!(
        "{sessions} creates on a {patches}-patch terrain ({workers} workers): all in {wall:.2} s (each {:.2}..{:.2} s)",
        times[0],
        times[times.len() - 1]
    );
    println!(
        "/api/health meanwhile: {} requests, p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        lat.len(),
        pct(&lat, 0.5),
        pct(&lat, 0.99),
        lat[lat.len() - 1]
    );
}
