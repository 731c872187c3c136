//! `lgrhp serve`: the interactive planner (REST, WebSocket and the web UI) over SQLite.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use lgrhp_server::{run_blocking, Limits, ServerConfig};

use crate::parse;

/// The interactive planner: the web UI at /, REST under /api (OpenAPI at /api/openapi.json), the
/// WebSocket protocol at /ws.
///
/// Terrains and episode runs are kept in an SQLite file (seeded with the demo terrains on first
/// start). Logs go to stderr: LGRHP_LOG=error|warn|info|debug (debug: a line per request). Ctrl-C
/// or SIGTERM stops it: running episodes end their current cycle and are stored as cancelled; a
/// run cut short by a crash is marked interrupted at the next start.
#[derive(Args)]
pub struct ServeArgs {
    /// Where to listen (port 0 picks a free one).
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:8080", value_parser = addr)]
    addr: SocketAddr,
    /// The SQLite database.
    #[arg(long, value_name = "FILE", default_value = "lgrhp.sqlite")]
    db: PathBuf,
    /// Required on every route but loopback binds need none; binding a non-loopback address
    /// without one is refused.
    #[arg(long, env = "LGRHP_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Solver threads (default: the cores less one, at least 1, so that the async runtime keeps a
    /// core: step overhead p99 ~6 ms vs ~10 ms).
    #[arg(long, value_name = "N", value_parser = parse::positive_int)]
    workers: Option<usize>,
    /// The oracle named `default` (default: the shipped oracles/default); other oracles are
    /// directories beside it.
    #[arg(long, value_name = "MODEL_DIR", env = "LGRHP_ORACLE_DIR")]
    oracle: Option<PathBuf>,
    /// Most cycles of an episode or a run.
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_cycles, value_parser = parse::positive_int)]
    max_cycles: usize,
    /// Longest horizon.
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_lookahead, value_parser = parse::positive_int)]
    max_lookahead: usize,
    /// Most REST episodes running at once.
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_episodes, value_parser = parse::positive_int)]
    max_episodes: usize,
    /// Most WebSocket sessions.
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_sessions, value_parser = parse::positive_int)]
    max_sessions: usize,
    /// Seconds a session no client watches stays open to be joined again, e.g. by a reloaded page
    /// (0: closes at once).
    #[arg(long, value_name = "S", default_value_t = Limits::default().session_grace_s, value_parser = grace)]
    session_grace: u64,
    /// Most contact patches in a terrain.
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_patches, value_parser = parse::positive_int)]
    max_patches: usize,
    /// Largest request body or WebSocket message.
    #[arg(long, value_name = "BYTES", default_value_t = Limits::default().max_body_bytes, value_parser = parse::positive_int)]
    max_body: usize,
    /// Most HTTP connections at once, WebSocket ones aside (lowered to stay below the descriptor
    /// limit; 503 beyond).
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_http_connections, value_parser = parse::positive_int)]
    max_http_connections: usize,
    /// Seconds to send a request's headers, and to keep an idle keep-alive connection.
    #[arg(long, value_name = "S", default_value_t = Limits::default().header_timeout_s, value_parser = seconds)]
    header_timeout: u64,
    /// Seconds to send a request's body (408 beyond).
    #[arg(long, value_name = "S", default_value_t = Limits::default().body_timeout_s, value_parser = seconds)]
    body_timeout: u64,
    /// A web origin (http://host:port) besides the server's own whose pages may call the API and
    /// open the WebSocket (repeatable; others get 403).
    #[arg(long = "allow-origin", value_name = "ORIGIN", value_parser = origin)]
    allowed_origins: Vec<String>,
}

fn addr(v: &str) -> Result<SocketAddr, String> {
    v.parse()
        .map_err(|_| format!("`{v}` is not HOST:PORT (e.g. 127.0.0.1:8080)"))
}

fn grace(v: &str) -> Result<u64, String> {
    v.parse::<u64>()
        .ok()
        .filter(|s| *s <= 86_400)
        .ok_or_else(|| format!("`{v}` is not a whole number of seconds in 0..=86400"))
}

fn seconds(v: &str) -> Result<u64, String> {
    parse::positive_int(v).map(|n| n as u64)
}

fn origin(v: &str) -> Result<String, String> {
    let host = v
        .strip_prefix("http://")
        .or_else(|| v.strip_prefix("https://"))
        .map(|h| h.trim_end_matches('/'));
    if host.is_some_and(|h| !h.is_empty() && !h.contains(['/', ' ', '?', '#'].as_slice())) {
        Ok(v.to_string())
    } else {
        Err(format!(
            "`{v}` is not an origin (scheme://host[:port], e.g. http://localhost:3000)"
        ))
    }
}

pub fn run(a: ServeArgs) -> Result<(), String> {
    let limits = Limits {
        max_cycles: a.max_cycles,
        max_lookahead: a.max_lookahead,
        max_episodes: a.max_episodes,
        max_sessions: a.max_sessions,
        session_grace_s: a.session_grace,
        max_patches: a.max_patches,
        max_body_bytes: a.max_body,
        max_http_connections: a.max_http_connections,
        header_timeout_s: a.header_timeout,
        body_timeout_s: a.body_timeout,
        ..Limits::default()
    };
    // one core stays with the async runtime (docs/server.md, Load)
    let workers = a.workers.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get().saturating_sub(1).max(1))
            .unwrap_or(1)
    });
    let db = a.db;
    let cfg = ServerConfig {
        db_path: db.clone(),
        // an empty LGRHP_TOKEN is no token
        token: a.token.filter(|t| !t.is_empty()),
        workers,
        limits,
        oracle_dir: a.oracle.unwrap_or_else(crate::run_cmd::shipped_oracle_dir),
        allowed_origins: a.allowed_origins,
    };
    run_blocking(cfg, a.addr, Duration::from_secs(30), |bound, state| {
        let host = if bound.ip().is_unspecified() {
            format!("localhost:{}", bound.port())
        } else {
            bound.to_string()
        };
        let tok = if state.token.is_some() {
            " (add ?token=YOUR_TOKEN; the API takes Authorization: Bearer YOUR_TOKEN)"
        } else {
            ""
        };
        println!("lgrhp serve: listening on http://{host}/{tok}");
        println!(
            "lgrhp serve: database {}, {} workers, oracles: {}{}",
            db.display(),
            state.pool.workers(),
            state.oracles.names().join(", "),
            match state.interrupted_at_start {
                0 => String::new(),
                n => format!("; {n} runs left by a stopped server marked interrupted"),
            }
        );
        println!("lgrhp serve: Ctrl-C stops it");
    })?;
    println!("lgrhp serve: stopped");
    Ok(())
}
