//! Issue 33 against the real `lgrhp serve` binary over a socket: the exact requests of the
//! issue. The binary is the workspace's `target/<profile>/lgrhp` (built by
//! `cargo test --workspace`, or `cargo build --release -p lgrhp-cli`), or `$LGRHP_BIN`.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::*;
use serde_json::{json, Value};

const TOKEN: &str = "a/b:c+d=e&f";
/// `encodeURIComponent(TOKEN)`, as the web page sends it.
const TOKEN_URL: &str = "a%2Fb%3Ac%2Bd%3De%26f";

fn binary() -> PathBuf {
    if let Ok(b) = std::env::var("LGRHP_BIN") {
        return PathBuf::from(b);
    }
    // target/<profile>/deps/this-test → target/<profile>/lgrhp
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("lgrhp");
    assert!(
        bin.is_file(),
        "{} is missing: build it with `cargo build --release -p lgrhp-cli` (or run the workspace's tests), or set LGRHP_BIN",
        bin.display()
    );
    bin
}

struct Server {
    child: Child,
    addr: SocketAddr,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(db: &std::path::Path) -> Server {
    let mut child = Command::new(binary())
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--header-timeout",
            "1",
            "--token",
            TOKEN,
        ])
        .arg("--db")
        .arg(db)
        .arg("--oracle")
        .arg(oracle_dir())
        .env("LGRHP_TOKEN", "")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("lgrhp serve starts");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|r| r.split('/').next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("no address in {line:?}"));
    // keep reading its stdout so that it never blocks on a full pipe
    std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
    Server { child, addr }
}

/// One request over a fresh socket: the status, the headers (lower-case) and the body as JSON.
fn http(addr: SocketAddr, head: &str, body: &str) -> (u16, String, Value) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let len = if body.is_empty() && !head.starts_with("POST") && !head.starts_with("PUT") {
        String::new()
    } else {
        format!("Content-Length: {}\r\n", body.len())
    };
    write!(
        s,
        "{head}\r\nHost: {addr}\r\nConnection: close\r\n{len}\r\n{body}"
    )
    .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    let status = out
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let (headers, body) = out.split_once("\r\n\r\n").unwrap_or((&out, ""));
    (
        status,
        headers.to_ascii_lowercase(),
        serde_json::from_str(body).unwrap_or(Value::Null),
    )
}

const AUTH: &str = "Authorization: Bearer a/b:c+d=e&f";
const JSON: &str = "Content-Type: application/json";

#[test]
fn the_issues_requests_against_lgrhp_serve() {
    let db = temp_db("binary");
    let server = serve(&db);
    let a = server.addr;

    // 4: the page's URL-encoded token
    let (st, headers, v) = http(
        a,
        &format!("GET /api/health?token={TOKEN_URL} HTTP/1.1"),
        "",
    );
    assert_eq!(st, 200, "{v}");
    // logging: every response carries its request id
    assert!(headers.contains("x-request-id: "), "{headers}");

    // 1: client solver settings beyond the server's limits
    let body = json!({"terrain_id": 2, "method": "long", "lookahead": 4, "cycles": 1, "preset": "data",
        "settings": {"max_iterations": 1000000000u64, "time_limit_s": 1e9, "tol_primal": 1e-300, "tol_dual": 1e-300,
                     "tol_comp": 1e-300, "near_optimal_window": 0, "min_step": 1e-300}});
    let (st, _, v) = http(
        a,
        &format!("POST /api/episodes HTTP/1.1\r\n{AUTH}\r\n{JSON}"),
        &body.to_string(),
    );
    assert_eq!(st, 400, "{v}");
    assert_eq!(
        v["error"],
        "settings.max_iterations: 1000000000 is outside 1..=400 (this server's limit)"
    );

    // 3: a second server on the same database refuses to start
    let second = Command::new(binary())
        .args(["serve", "--addr", "127.0.0.1:0", "--token", TOKEN])
        .arg("--db")
        .arg(&db)
        .arg("--oracle")
        .arg(oracle_dir())
        .output()
        .unwrap();
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("is in use by another lgrhp server"), "{err}");

    // 5: a text/plain POST from another site's page, a WebSocket upgrade from it
    let (st, _, v) = http(
        a,
        &format!("POST /api/terrains HTTP/1.1\r\n{AUTH}\r\nOrigin: http://evil.example\r\nContent-Type: text/plain"),
        &demo_text("flat.json"),
    );
    assert_eq!(st, 403, "{v}");
    let (st, _, v) = http(
        a,
        &format!("GET /ws?token={TOKEN_URL} HTTP/1.1\r\nOrigin: http://evil.example\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ=="),
        "",
    );
    assert_eq!(st, 403, "{v}");
    let (st, _, v) = http(
        a,
        &format!("POST /api/terrains HTTP/1.1\r\n{AUTH}\r\nContent-Type: text/plain"),
        &demo_text("flat.json"),
    );
    assert_eq!(st, 415, "{v}");

    // 6: a client that never finishes its headers is dropped
    let mut slow = TcpStream::connect(a).unwrap();
    slow.write_all(b"GET /api/health HTTP/1.1\r\nHo").unwrap();
    slow.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut buf = [0u8; 64];
    let r = slow.read(&mut buf);
    let closed = match &r {
        Ok(0) => true,
        Err(e) => e.kind() == std::io::ErrorKind::ConnectionReset,
        Ok(_) => false,
    };
    assert!(closed, "the connection is closed within 10 s: {r:?}");

    // 7: the accepted-today terrains
    let flat: Value = serde_json::from_str(&demo_text("flat.json")).unwrap();
    let bad = |f: &dyn Fn(&mut Value)| {
        let mut v = flat.clone();
        f(&mut v);
        v.to_string()
    };
    for (body, expect) in [
        (bad(&|v| v["goal"] = json!([1e308, 0])), "goal[0]"),
        (
            bad(&|v| v["start"]["com"] = json!([1e308, 0, 0.75])),
            "start.com",
        ),
        (bad(&|v| v["start"]["com"][2] = json!(-5)), "start.com"),
        (
            bad(&|v| {
                for p in v["patches"][1].as_array_mut().unwrap() {
                    p[0] = json!(p[0].as_f64().unwrap() + 1e15);
                }
            }),
            "patches[1][0]",
        ),
        (
            bad(&|v| v["colour"] = json!("red")),
            "json: unknown field `colour`",
        ),
    ] {
        let (st, _, v) = http(
            a,
            &format!("POST /api/terrains HTTP/1.1\r\n{AUTH}\r\n{JSON}"),
            &body,
        );
        assert_eq!(st, 400, "{expect}: {v}");
        assert!(v["error"].as_str().unwrap().starts_with(expect), "{v}");
    }

    // 8: `+1` is not an id
    let (st, _, v) = http(
        a,
        &format!("DELETE /api/terrains/+1 HTTP/1.1\r\n{AUTH}"),
        "",
    );
    assert_eq!(st, 400, "{v}");
    let (st, _, _) = http(a, &format!("GET /api/terrains/1 HTTP/1.1\r\n{AUTH}"), "");
    assert_eq!(st, 200, "terrain 1 is still there");

    // 10: the server's limits in the messages
    for (body, expect) in [
        (
            json!({"terrain_id": 1, "method": "long", "lookahead": 0}),
            "lookahead: 0 steps is outside 1..=4 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "cycles": 0}),
            "cycles: 0 is outside 1..=200 (this server's limit)",
        ),
        (
            json!({"terrain_id": 1, "method": "lg-rhp", "rescue": 1}),
            "rescue: a 1-step horizon is outside 2..=4 (this server's limit; 0 for none)",
        ),
    ] {
        let (st, _, v) = http(
            a,
            &format!("POST /api/episodes HTTP/1.1\r\n{AUTH}\r\n{JSON}"),
            &body.to_string(),
        );
        assert_eq!(st, 400, "{v}");
        assert_eq!(v["error"], expect);
    }
    // the first server is unharmed by all of it
    let (st, _, v) = http(a, &format!("GET /api/health HTTP/1.1\r\n{AUTH}"), "");
    assert_eq!((st, v["status"].as_str()), (200, Some("ok")));
    drop(server);
}
