//! Load benchmark of the server, in one process on 127.0.0.1 (a free port): concurrent WebSocket
//! sessions stepping LG-RHP episodes and concurrent REST episode runs, all on the real planner.
//!
//! Checks that no cycle message is lost or reordered (every broadcast's `seq` follows the one
//! before, every cycle's index the one before) and reports the overhead of a step beyond the
//! planning: the time from sending `step` to receiving its `cycle`, minus the worker's time on the
//! cycle (`work_s`: its computation and the check of its plan) and its wait for a free worker
//! (`queue_s`), as p50 / p99 / max; and the process's resident
//! memory before, during and after.
//!
//! ```sh
//! cargo run --release -p lgrhp-server --example load -- [--sessions 20] [--episodes 10] [--cycles 6] [--workers 2]
//! ```

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use lgrhp_server::{AppState, Limits, ServerConfig};
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;

fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

async fn http(
    addr: std::net::SocketAddr,
    method: &str,
    path: &str,
    body: &str,
) -> Result<(u16, Value), String> {
    let mut s = tokio::net::TcpStream::connect(addr)
        .await
        .map_err(|e| e.to_string())?;
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes())
        .await
        .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&out);
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or("no status line")?;
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("");
    Ok((status, serde_json::from_str(body).unwrap_or(Value::Null)))
}

/// One WebSocket session stepping `cycles` cycles: the overheads (s), and problems found.
async fn session(addr: std::net::SocketAddr, cycles: usize) -> Result<Vec<f64>, String> {
    let (mut ws, _) =
        tokio_tungstenite::connect_async_with_config(format!("ws://{addr}/ws"), None, true)
            .await
            .map_err(|e| e.to_string())?;
    let create =
        json!({"v": 1, "type": "create", "terrain_id": 1, "method": "lg-rhp", "cycles": cycles});
    ws.send(Message::Text(create.to_string().into()))
        .await
        .map_err(|e| e.to_string())?;
    let mut last_seq: Option<u64> = None;
    let mut overheads = vec![];
    let mut sent_at = Instant::now();
    let mut expect = 0;
    while let Some(m) = tokio::time::timeout(Duration::from_secs(300), ws.next())
        .await
        .map_err(|_| "no message for 300 s")?
    {
        let Message::Text(t) = m.map_err(|e| e.to_string())? else {
            continue;
        };
        let v: Value = serde_json::from_str(t.as_str()).map_err(|e| e.to_string())?;
        if v["type"] == "session" {
            last_seq = v["seq"].as_u64();
        } else if let Some(seq) = v["seq"].as_u64() {
            if let Some(l) = last_seq {
                if seq != l + 1 {
                    return Err(format!(
                        "seq {seq} after {l}: a message was lost or reordered"
                    ));
                }
            }
            last_seq = Some(seq);
        }
        match v["type"].as_str() {
            Some("session") | Some("cycle") => {
                if v["type"] == "cycle" {
                    let c = &v["cycle"];
                    let latency = sent_at.elapsed().as_secs_f64();
                    if c["index"] != expect {
                        return Err(format!("cycle {} where {expect} was expected", c["index"]));
                    }
                    expect += 1;
                    let work =
                        c["work_s"].as_f64().unwrap_or(0.0) + c["queue_s"].as_f64().unwrap_or(0.0);
                    overheads.push((latency - work).max(0.0));
                    if v["done"] == true || expect >= cycles {
                        break;
                    }
                }
                sent_at = Instant::now();
                ws.send(Message::Text(
                    json!({"v": 1, "type": "step"}).to_string().into(),
                ))
                .await
                .map_err(|e| e.to_string())?;
            }
            Some("error") => return Err(format!("server: {}", v["message"])),
            _ => {}
        }
    }
    let _ = ws.close(None).await;
    Ok(overheads)
}

/// One REST episode run to its end: the cycles planned.
async fn rest_episode(addr: std::net::SocketAddr, cycles: usize) -> Result<usize, String> {
    let body = json!({"terrain_id": 1, "method": "lg-rhp", "cycles": cycles}).to_string();
    let (st, v) = http(addr, "POST", "/api/episodes", &body).await?;
    if st != 202 {
        return Err(format!("POST /api/episodes: {st} {v}"));
    }
    let id = v["id"].as_i64().ok_or("no id")?;
    let t0 = Instant::now();
    loop {
        let (_, v) = http(addr, "GET", &format!("/api/episodes/{id}?record=false"), "").await?;
        match v["status"].as_str() {
            Some("queued") | Some("running") => {}
            Some("done") => {
                let (_, v) = http(addr, "GET", &format!("/api/episodes/{id}"), "").await?;
                let cs = v["record"]["cycles"].as_array().ok_or("no record")?;
                for (i, c) in cs.iter().enumerate() {
                    if c["index"] != i {
                        return Err(format!(
                            "episode {id}: cycle {} at position {i}",
                            c["index"]
                        ));
                    }
                }
                return Ok(cs.len());
            }
            s => return Err(format!("episode {id} ended {s:?}: {}", v["error"])),
        }
        if t0.elapsed() > Duration::from_secs(600) {
            return Err(format!("episode {id} did not end in 600 s"));
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

fn pct(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i]
}

/// Asks `/api/health` every 10 ms over one keep-alive connection until `done`: the latencies (s).
async fn poll_health(
    addr: std::net::SocketAddr,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Result<Vec<f64>, String> {
    use tokio::io::AsyncBufReadExt;
    let tcp = tokio::net::TcpStream::connect(addr)
        .await
        .map_err(|e| e.to_string())?;
    let _ = tcp.set_nodelay(true);
    let (rd, mut wr) = tcp.into_split();
    let mut rd = tokio::io::BufReader::new(rd);
    let mut out = vec![];
    while !done.load(std::sync::atomic::Ordering::Relaxed) {
        let t0 = Instant::now();
        let req = format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\n\r\n");
        wr.write_all(req.as_bytes())
            .await
            .map_err(|e| e.to_string())?;
        let mut len = 0;
        loop {
            let mut line = String::new();
            rd.read_line(&mut line).await.map_err(|e| e.to_string())?;
            if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                len = v.trim().parse().map_err(|_| "bad content-length")?;
            }
            if line == "\r\n" || line.is_empty() {
                break;
            }
        }
        let mut body = vec![0u8; len];
        rd.read_exact(&mut body).await.map_err(|e| e.to_string())?;
        out.push(t0.elapsed().as_secs_f64());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    Ok(out)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opt = |name: &str, d: usize| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1)?.parse().ok())
            .unwrap_or(d)
    };
    let (sessions, episodes, cycles, workers) = (
        opt("--sessions", 20),
        opt("--episodes", 10),
        opt("--cycles", 6),
        opt("--workers", 2),
    );
    let oracle = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../oracles/default");
    let mut cfg = ServerConfig::new(":memory:", oracle);
    cfg.workers = workers;
    cfg.limits = Limits {
        max_episodes: episodes.max(1),
        max_sessions: sessions.max(1),
        // sessions close when their clients go, as in the measurements of docs/server.md
        session_grace_s: 0,
        ..Limits::default()
    };
    let state = AppState::open(&cfg)?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(|e| e.to_string())?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    tokio::spawn(lgrhp_server::serve(
        listener,
        state.clone(),
        std::future::pending(),
    ));
    let rss0 = rss_mb();
    println!(
        "load: {sessions} WebSocket sessions x {cycles} steps and {episodes} REST episodes x {cycles} cycles \
         (LG-RHP, flat demo terrain) on {workers} workers, server at {addr}"
    );
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let health = tokio::spawn(poll_health(addr, done.clone()));
    let t0 = Instant::now();
    let ws: Vec<_> = (0..sessions)
        .map(|_| tokio::spawn(session(addr, cycles)))
        .collect();
    let rest: Vec<_> = (0..episodes)
        .map(|_| tokio::spawn(rest_episode(addr, cycles)))
        .collect();
    let mut peak = rss0;
    let mut overheads = vec![];
    let mut problems = vec![];
    for h in ws {
        match h.await {
            Ok(Ok(o)) => overheads.extend(o),
            Ok(Err(e)) => problems.push(e),
            Err(e) => problems.push(e.to_string()),
        }
        peak = peak.max(rss_mb());
    }
    let mut rest_cycles = 0;
    for h in rest {
        match h.await {
            Ok(Ok(n)) => rest_cycles += n,
            Ok(Err(e)) => problems.push(e),
            Err(e) => problems.push(e.to_string()),
        }
        peak = peak.max(rss_mb());
    }
    let wall = t0.elapsed().as_secs_f64();
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let mut health = health.await.map_err(|e| e.to_string())??;
    health.sort_by(f64::total_cmp);
    tokio::time::sleep(Duration::from_millis(500)).await;
    let rss1 = rss_mb();
    overheads.sort_by(f64::total_cmp);
    println!(
        "load: {} WebSocket cycles, {rest_cycles} REST cycles in {wall:.1} s; lost or reordered: {}",
        overheads.len(),
        problems.iter().filter(|p| p.contains("lost") || p.contains("expected") || p.contains("position")).count()
    );
    println!(
        "load: step overhead beyond planning and queueing: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        pct(&overheads, 0.5) * 1e3,
        pct(&overheads, 0.99) * 1e3,
        overheads.last().copied().unwrap_or(f64::NAN) * 1e3
    );
    println!(
        "load: /api/health meanwhile ({} requests): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        health.len(),
        pct(&health, 0.5) * 1e3,
        pct(&health, 0.99) * 1e3,
        health.last().copied().unwrap_or(f64::NAN) * 1e3
    );
    println!("load: resident memory {rss0:.0} MB at start, {peak:.0} MB at peak, {rss1:.0} MB after (sessions left: {})", state.sessions.len());
    if !problems.is_empty() {
        for p in &problems {
            eprintln!("load: {p}");
        }
        return Err(format!("{} problems", problems.len()));
    }
    Ok(())
}
