//! `lgrhp serve`: the interactive planner (REST, WebSocket and the web UI) over SQLite.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use lgrhp_server::{run_blocking, Limits, ServerConfig};

pub const USAGE: &str = "\
lgrhp serve [--addr 127.0.0.1:8080] [--db lgrhp.sqlite] [OPTIONS]
    the interactive planner: the web UI at /, REST under /api (OpenAPI at /api/openapi.json),
    the WebSocket protocol at /ws; terrains and episode runs are kept in an SQLite file
    (seeded with the demo terrains on first start)

    --addr HOST:PORT        where to listen (default 127.0.0.1:8080; port 0 picks a free one)
    --db FILE               the SQLite database (default lgrhp.sqlite in the working directory)
    --token TOKEN           required on every route but loopback binds need none (default
                            $LGRHP_TOKEN); binding a non-loopback address without one is refused
    --workers N             solver threads (default: the cores less one, at least 1, so that
                            the async runtime keeps a core: step overhead p99 ~6 ms vs ~10 ms)
    --oracle MODEL_DIR      the oracle named `default` (default $LGRHP_ORACLE_DIR or the
                            shipped oracles/default); other oracles are directories beside it
    --max-cycles N          most cycles of an episode or a run (default 200)
    --max-lookahead N       longest horizon (default 4)
    --max-episodes N        most REST episodes running at once (default 8)
    --max-sessions N        most WebSocket sessions (default 32)
    --session-grace S       seconds a session no client watches stays open to be joined
                            again, e.g. by a reloaded page (default 60; 0: closes at once)
    --max-patches N         most contact patches in a terrain (default 400)
    --max-body BYTES        largest request body or WebSocket message (default 2097152)
    --max-http-connections N  most HTTP connections at once, WebSocket ones aside (default
                            512, lowered to stay below the descriptor limit; 503 beyond)
    --header-timeout S      seconds to send a request's headers, and to keep an idle
                            keep-alive connection (default 10)
    --body-timeout S        seconds to send a request's body (default 30; 408 beyond)
    --allow-origin ORIGIN   a web origin (http://host:port) besides the server's own whose
                            pages may call the API and open the WebSocket (repeatable;
                            others get 403)

Logs go to stderr: LGRHP_LOG=error|warn|info|debug (debug: a line per request).

Ctrl-C or SIGTERM stops it: running episodes end their current cycle and are stored as
cancelled; a run cut short by a crash is marked interrupted at the next start.
";

pub fn run(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{USAGE}");
        return Ok(());
    }
    let mut addr: SocketAddr = ([127, 0, 0, 1], 8080).into();
    let mut db = PathBuf::from("lgrhp.sqlite");
    let mut token = std::env::var("LGRHP_TOKEN").ok().filter(|t| !t.is_empty());
    // one core stays with the async runtime (docs/server.md, Load)
    let mut workers = std::thread::available_parallelism()
        .map(|n| n.get().saturating_sub(1).max(1))
        .unwrap_or(1);
    let mut oracle = crate::run_cmd::default_oracle_dir();
    let mut limits = Limits::default();
    let mut allowed_origins = vec![];
    let mut i = 0;
    while i < args.len() {
        let a = args[i].as_str();
        i += 1;
        let val = args
            .get(i)
            .cloned()
            .ok_or_else(|| format!("{a} needs a value (see lgrhp serve --help)"));
        let num = |v: Result<String, String>| -> Result<usize, String> {
            let v = v?;
            v.parse::<usize>()
                .ok()
                .filter(|n| *n > 0)
                .ok_or_else(|| format!("{a}: `{v}` is not a positive integer"))
        };
        match a {
            "--addr" => {
                let v = val?;
                addr = v
                    .parse()
                    .map_err(|_| format!("--addr: `{v}` is not HOST:PORT (e.g. 127.0.0.1:8080)"))?;
            }
            "--db" => db = PathBuf::from(val?),
            "--token" => token = Some(val?),
            "--workers" => workers = num(val)?,
            "--oracle" => oracle = PathBuf::from(val?),
            "--max-cycles" => limits.max_cycles = num(val)?,
            "--max-lookahead" => limits.max_lookahead = num(val)?,
            "--max-episodes" => limits.max_episodes = num(val)?,
            "--max-sessions" => limits.max_sessions = num(val)?,
            "--session-grace" => {
                let v = val?;
                limits.session_grace_s = v
                    .parse::<u64>()
                    .ok()
                    .filter(|s| *s <= 86_400)
                    .ok_or_else(|| {
                        format!(
                            "--session-grace: `{v}` is not a whole number of seconds in 0..=86400"
                        )
                    })?;
            }
            "--max-patches" => limits.max_patches = num(val)?,
            "--max-body" => limits.max_body_bytes = num(val)?,
            "--max-http-connections" => limits.max_http_connections = num(val)?,
            "--header-timeout" => limits.header_timeout_s = num(val)? as u64,
            "--body-timeout" => limits.body_timeout_s = num(val)? as u64,
            "--allow-origin" => {
                let v = val?;
                let host = v
                    .strip_prefix("http://")
                    .or_else(|| v.strip_prefix("https://"))
                    .map(|h| h.trim_end_matches('/'));
                let ok = host
                    .is_some_and(|h| !h.is_empty() && !h.contains(['/', ' ', '?', '#'].as_slice()));
                if !ok {
                    return Err(format!(
                        "--allow-origin: `{v}` is not an origin (scheme://host[:port], e.g. http://localhost:3000)"
                    ));
                }
                allowed_origins.push(v);
            }
            s => {
                return Err(format!(
                    "serve: unknown option {s} (see lgrhp serve --help)"
                ))
            }
        }
        i += 1;
    }
    let cfg = ServerConfig {
        db_path: db.clone(),
        token,
        workers,
        limits,
        oracle_dir: oracle,
        allowed_origins,
    };
    run_blocking(cfg, addr, Duration::from_secs(30), |bound, state| {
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
