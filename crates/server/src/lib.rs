//! The interactive planner: an axum server (REST and WebSocket) over the planner, SQLite
//! persistence, and the web UI.
//!
//! - [`app`] is the whole HTTP surface as a function of the state (`Router` + `oneshot` in the
//!   tests, no socket needed); [`routes`] lists every route and is what the OpenAPI document
//!   ([`openapi`]) is checked against;
//! - [`rest`]: terrains, one-cycle solves and episode runs over JSON;
//! - [`ws`] and [`session`]: the versioned WebSocket protocol (`docs/protocol/ws-protocol.schema.json`)
//!   with shared sessions that several clients watch;
//! - [`edit`]: terrain edits (move, tilt, vertices, insert, delete), validated;
//! - [`db`]: terrains and runs in SQLite, written in transactions;
//! - [`WorkerPool`]: every solve runs on `spawn_blocking` behind a semaphore, so the async
//!   runtime keeps serving while the solver works.
//!
//! No mock planner: every cycle is planned by `lgrhp-rhp` / `lgrhp-ocp`.

use std::collections::HashMap;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{on, MethodFilter, MethodRouter};
use axum::Router;
use lgrhp_rhp::Predictor;
use lgrhp_terrain::file::TerrainFile;
use serde::Serialize;
use tokio::sync::Semaphore;

pub mod db;
pub mod edit;
pub mod episodes;
pub mod error;
pub mod openapi;
pub mod rest;
pub mod session;
pub mod validate;
pub mod ws;

pub use error::ApiError;

/// Version of the WebSocket protocol (the `"v"` field of every message).
pub const PROTOCOL_VERSION: u32 = 1;
/// The protocol's JSON Schema (also served at `/api/protocol/schema`).
pub const PROTOCOL_SCHEMA: &str = include_str!("../../../docs/protocol/ws-protocol.schema.json");
/// The terrain file's JSON Schema (a component of the OpenAPI document).
pub const TERRAIN_SCHEMA: &str = include_str!("../../../schemas/terrain.schema.json");

/// The demo terrains every new database starts with.
pub const DEMO_TERRAINS: [(&str, &str); 4] = [
    ("flat", include_str!("../../../terrains/demo/flat.json")),
    (
        "moderate",
        include_str!("../../../terrains/demo/moderate.json"),
    ),
    (
        "large-slope",
        include_str!("../../../terrains/demo/large-slope.json"),
    ),
    (
        "large-slope-sideways",
        include_str!("../../../terrains/demo/large-slope-sideways.json"),
    ),
];

const INDEX_HTML: &str = include_str!("../../../web/index.html");
const APP_JS: &str = include_str!("../../../web/app.js");
const STYLE_CSS: &str = include_str!("../../../web/style.css");

/// What the server accepts; beyond each limit a request gets a 4xx (413, 400 or 429) saying so.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Limits {
    /// Largest request body and WebSocket message (bytes).
    pub max_body_bytes: usize,
    /// Most contact patches in a terrain.
    pub max_patches: usize,
    /// Longest horizon (steps per cycle) of a solve, an episode or a session.
    pub max_lookahead: usize,
    /// Most cycles of an episode or a session.
    pub max_cycles: usize,
    /// Most REST episodes queued or running at once (429 beyond).
    pub max_episodes: usize,
    /// Most WebSocket sessions at once.
    pub max_sessions: usize,
    /// Seconds a session no client watches stays open, to be joined again (a reloaded page);
    /// 0 closes it at once.
    pub session_grace_s: u64,
    /// Most WebSocket connections at once (429 on the upgrade beyond).
    pub max_connections: usize,
    /// Most one-cycle solves waiting for a worker (429 beyond).
    pub max_queued_solves: usize,
    /// What a client's solver settings may ask for.
    pub solver: validate::SolverLimits,
    /// Most HTTP connections at once, WebSocket ones aside (a 503 beyond); lowered at start to
    /// stay below the process's descriptor limit.
    pub max_http_connections: usize,
    /// Seconds a client has to send a request's headers; also how long an idle keep-alive
    /// connection stays open.
    pub header_timeout_s: u64,
    /// Seconds a client has to send a request's whole body (408 beyond).
    pub body_timeout_s: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_body_bytes: 2 * 1024 * 1024,
            max_patches: 400,
            max_lookahead: 4,
            max_cycles: 200,
            max_episodes: 8,
            max_sessions: 32,
            session_grace_s: 60,
            max_connections: 64,
            max_queued_solves: 16,
            solver: validate::SolverLimits::default(),
            max_http_connections: 512,
            header_timeout_s: 10,
            body_timeout_s: 30,
        }
    }
}

impl Limits {
    /// The limits within what the planner itself supports.
    pub fn check(&self) -> Result<(), String> {
        let (h, c) = (lgrhp_ocp::spec::MAX_HORIZON, lgrhp_rhp::episode::MAX_CYCLES);
        if self.max_lookahead > h {
            return Err(format!(
                "max_lookahead: {} exceeds the planner's longest horizon, {h}",
                self.max_lookahead
            ));
        }
        if self.max_cycles > c {
            return Err(format!(
                "max_cycles: {} exceeds the planner's limit of {c} cycles",
                self.max_cycles
            ));
        }
        Ok(())
    }
}

/// How the server runs.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The SQLite file (`:memory:` for a private in-memory database).
    pub db_path: PathBuf,
    /// Required on every API route and the WebSocket upgrade when set.
    pub token: Option<String>,
    /// Solver threads (the bounded worker pool).
    pub workers: usize,
    pub limits: Limits,
    /// The oracle named `default`; other names are directories beside it.
    pub oracle_dir: PathBuf,
    /// Origins (`http://host:port`) besides the server's own whose pages may call it.
    pub allowed_origins: Vec<String>,
}

impl ServerConfig {
    pub fn new(db_path: impl Into<PathBuf>, oracle_dir: impl Into<PathBuf>) -> Self {
        ServerConfig {
            db_path: db_path.into(),
            token: None,
            workers: 2,
            limits: Limits::default(),
            oracle_dir: oracle_dir.into(),
            allowed_origins: vec![],
        }
    }
}

/// Runs blocking solver work on `spawn_blocking`, at most `workers` at a time.
pub struct WorkerPool {
    sem: Arc<Semaphore>,
    workers: usize,
    waiting: AtomicUsize,
    /// One-cycle solves (`POST /api/solve`) among the waiting.
    solves_waiting: AtomicUsize,
    busy: Arc<AtomicUsize>,
}

/// Decrements a counter when dropped: a waiter whose caller went away gives its place back.
struct Count<'a>(&'a AtomicUsize);

impl<'a> Count<'a> {
    fn up(c: &'a AtomicUsize) -> Self {
        c.fetch_add(1, Ordering::Relaxed);
        Count(c)
    }
}

impl Drop for Count<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

impl WorkerPool {
    pub fn new(workers: usize) -> Self {
        let workers = workers.max(1);
        WorkerPool {
            sem: Arc::new(Semaphore::new(workers)),
            workers,
            waiting: AtomicUsize::new(0),
            solves_waiting: AtomicUsize::new(0),
            busy: Arc::new(AtomicUsize::new(0)),
        }
    }

    pub fn workers(&self) -> usize {
        self.workers
    }
    /// Workers solving now.
    pub fn busy(&self) -> usize {
        self.busy.load(Ordering::Relaxed)
    }
    /// Tasks waiting for a worker.
    pub fn waiting(&self) -> usize {
        self.waiting.load(Ordering::Relaxed)
    }
    /// One-cycle solves waiting for a worker.
    pub fn solves_waiting(&self) -> usize {
        self.solves_waiting.load(Ordering::Relaxed)
    }

    /// Runs `f` on a worker once one is free. The worker stays taken until `f` returns, even if
    /// the caller stops waiting (a solve cannot be interrupted half-way); a caller that goes
    /// away before a worker is free leaves the queue. A panic in `f` is a 500, not a crash.
    pub async fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        self.run_counted(None, f).await
    }

    /// [`WorkerPool::run`], counted in `also` too while it waits.
    async fn run_counted<T: Send + 'static>(
        &self,
        also: Option<&AtomicUsize>,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        let waiting = (Count::up(&self.waiting), also.map(Count::up));
        let permit = self.sem.clone().acquire_owned().await;
        drop(waiting);
        let permit = permit.map_err(|_| ApiError::internal("the worker pool is closed"))?;
        let busy = self.busy.clone();
        busy.fetch_add(1, Ordering::Relaxed);
        let h = tokio::task::spawn_blocking(move || {
            // released however `f` ends, a panic included
            let _busy = BusyGuard(busy);
            let _permit = permit;
            f()
        });
        h.await.map_err(|e| {
            if e.is_panic() {
                tracing::error!("a solver task panicked: {e}");
            }
            ApiError::internal(format!("the solver task failed: {e}"))
        })
    }

    /// [`WorkerPool::run`] for a one-cycle solve, or a 429 if `max_waiting` one-cycle solves
    /// already wait (WebSocket steps and episode cycles are not counted: they have their own
    /// limits).
    pub async fn try_run<T: Send + 'static>(
        &self,
        max_waiting: usize,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        let n = self.solves_waiting();
        if self.sem.available_permits() == 0 && n >= max_waiting {
            return Err(ApiError::too_many(format!(
                "server busy: {} workers solving and {n} one-cycle solves waiting (limit {max_waiting}); retry later",
                self.workers,
            )));
        }
        self.run_counted(Some(&self.solves_waiting), f).await
    }
}

struct BusyGuard(Arc<AtomicUsize>);

impl Drop for BusyGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Runs short CPU work (checks, not solves) on a blocking thread, off the async runtime, at
/// most `permits` at once (few threads: each keeps its own allocator arena); a panic in `f`
/// is a 500.
pub async fn blocking<T: Send + 'static>(
    permits: &Semaphore,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    let _permit = permits
        .acquire()
        .await
        .map_err(|_| ApiError::internal("the check pool is closed"))?;
    tokio::task::spawn_blocking(f).await.map_err(|e| {
        if e.is_panic() {
            tracing::error!("a check panicked: {e}");
        }
        ApiError::internal(format!("a check failed: {e}"))
    })
}

/// Oracles by name, loaded once.
pub struct Oracles {
    default_dir: PathBuf,
    loaded: Mutex<HashMap<String, Arc<dyn Predictor>>>,
}

impl Oracles {
    pub fn new(default_dir: PathBuf) -> Self {
        Oracles {
            default_dir,
            loaded: Mutex::new(HashMap::new()),
        }
    }

    /// The directory of oracle `name`: `default` is the configured one, other names (letters,
    /// digits, `-`, `_`) are directories beside it; never a path a client chose.
    pub fn dir(&self, name: &str) -> Result<PathBuf, ApiError> {
        if name == "default" {
            return Ok(self.default_dir.clone());
        }
        let ok = !name.is_empty()
            && name.len() <= 64
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            return Err(ApiError::bad_request(format!(
                "oracle: `{name}` is not an oracle name (letters, digits, - and _; see GET /api/health for the list)"
            )));
        }
        let parent = self.default_dir.parent().unwrap_or(Path::new("."));
        Ok(parent.join(name))
    }

    /// The names of the oracles found (directories with a `config.json`).
    pub fn names(&self) -> Vec<String> {
        let mut out = vec![];
        if self.default_dir.join("config.json").is_file() {
            out.push("default".to_string());
        }
        if let Some(parent) = self.default_dir.parent() {
            if let Ok(rd) = std::fs::read_dir(parent) {
                let mut more: Vec<String> = rd
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().join("config.json").is_file())
                    .filter_map(|e| e.file_name().into_string().ok())
                    .filter(|n| n != "default" && self.dir(n).is_ok())
                    .collect();
                more.sort();
                out.extend(more);
            }
        }
        out
    }

    /// Oracle `name`, loaded on first use.
    pub fn get(&self, name: &str) -> Result<Arc<dyn Predictor>, ApiError> {
        let dir = self.dir(name)?;
        let mut loaded = self.loaded.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(o) = loaded.get(name) {
            return Ok(o.clone());
        }
        if !dir.join("config.json").is_file() {
            return Err(ApiError::bad_request(format!(
                "oracle: no oracle named `{name}` (known: {})",
                self.names().join(", ")
            )));
        }
        let o: Arc<dyn Predictor> = if name == "default" {
            // with oracles/large-slope beside it, the default chooses by slope (BySlope)
            lgrhp_rhp::load_default_oracle(&dir)
                .map_err(|e| ApiError::internal(format!("oracle `{name}` does not load: {e}")))?
        } else {
            Arc::new(
                lgrhp_oracle::Oracle::load(&dir).map_err(|e| {
                    ApiError::internal(format!("oracle `{name}` does not load: {e}"))
                })?,
            )
        };
        loaded.insert(name.to_string(), o.clone());
        Ok(o)
    }
}

pub struct Inner {
    pub db: db::Db,
    pub limits: Limits,
    pub pool: WorkerPool,
    pub oracles: Oracles,
    pub token: Option<String>,
    pub allowed_origins: Vec<String>,
    pub jobs: episodes::Jobs,
    pub sessions: session::Sessions,
    pub connections: AtomicUsize,
    /// Checks (the impossible steps of a terrain) running at once: [`blocking`].
    pub checks: Semaphore,
    /// Set to `true` when the server shuts down: WebSocket connections close.
    pub shutdown: tokio::sync::watch::Sender<bool>,
    /// Set when the server shuts down: every solve in progress (a session's step, a one-cycle
    /// solve) ends within an SQP iteration. Episode runs have their own flag each.
    pub stopping: lgrhp_sqp::Cancel,
    pub started: Instant,
    /// Runs marked interrupted when the database was opened.
    pub interrupted_at_start: usize,
}

/// The shared state of every handler.
#[derive(Clone)]
pub struct AppState(pub Arc<Inner>);

impl std::ops::Deref for AppState {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

impl AppState {
    /// Opens the database (marking interrupted runs), seeds the demo terrains on first start.
    pub fn open(cfg: &ServerConfig) -> Result<AppState, String> {
        if let Some(t) = &cfg.token {
            if t.len() < 8 || !t.chars().all(|c| c.is_ascii_graphic()) {
                return Err(
                    "the token must be at least 8 printable ASCII characters without spaces".into(),
                );
            }
        }
        cfg.limits.check()?;
        let (db, marked) = db::Db::open(&cfg.db_path)?;
        let demos = DEMO_TERRAINS
            .iter()
            .map(|(name, text)| {
                TerrainFile::from_json(text).map_err(|e| format!("demo terrain {name}: {e}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        db.seed_once("seeded_demo_terrains", &demos)
            .map_err(|e| e.message)?;
        Ok(AppState(Arc::new(Inner {
            db,
            limits: cfg.limits.clone(),
            pool: WorkerPool::new(cfg.workers),
            oracles: Oracles::new(cfg.oracle_dir.clone()),
            token: cfg.token.clone(),
            allowed_origins: cfg
                .allowed_origins
                .iter()
                .map(|o| o.trim_end_matches('/').to_ascii_lowercase())
                .collect(),
            jobs: episodes::Jobs::default(),
            sessions: session::Sessions::default(),
            connections: AtomicUsize::new(0),
            checks: Semaphore::new(std::thread::available_parallelism().map_or(2, |n| n.get())),
            shutdown: tokio::sync::watch::channel(false).0,
            stopping: lgrhp_sqp::Cancel::new(),
            started: Instant::now(),
            interrupted_at_start: marked,
        })))
    }

    pub fn limits(&self) -> &Limits {
        &self.0.limits
    }

    /// Stops every running episode and session run, and every solve in progress within an SQP
    /// iteration.
    pub fn cancel_all(&self) {
        self.stopping.set();
        self.jobs.cancel_all();
        self.sessions.cancel_all();
        self.shutdown.send_replace(true);
    }
}

/// One route: method and path (OpenAPI syntax, `{id}`), and its handler.
pub struct RouteDef {
    pub method: Method,
    pub path: &'static str,
    router: MethodRouter<AppState>,
}

fn route<H, T>(method: Method, path: &'static str, handler: H) -> RouteDef
where
    H: axum::handler::Handler<T, AppState>,
    T: 'static,
{
    let filter = MethodFilter::try_from(method.clone()).unwrap_or(MethodFilter::GET);
    RouteDef {
        method,
        path,
        router: on(filter, handler),
    }
}

/// Every route of the server, the one list the router is built from.
pub fn routes() -> Vec<RouteDef> {
    use rest::*;
    let (get, post, put, delete) = (Method::GET, Method::POST, Method::PUT, Method::DELETE);
    vec![
        route(get.clone(), "/", index),
        route(get.clone(), "/favicon.ico", favicon),
        route(get.clone(), "/api/health", health),
        route(get.clone(), "/api/openapi.json", openapi_doc),
        route(get.clone(), "/api/protocol/schema", protocol_schema),
        route(get.clone(), "/api/terrains", list_terrains),
        route(post.clone(), "/api/terrains", create_terrain),
        route(post.clone(), "/api/terrains/generate", generate_terrain),
        route(get.clone(), "/api/terrains/{id}", get_terrain),
        route(put, "/api/terrains/{id}", update_terrain),
        route(delete.clone(), "/api/terrains/{id}", delete_terrain),
        route(post.clone(), "/api/solve", solve),
        route(get.clone(), "/api/episodes", episodes::list),
        route(post.clone(), "/api/episodes", episodes::create),
        route(get.clone(), "/api/episodes/{id}", episodes::get),
        route(delete, "/api/episodes/{id}", episodes::delete),
        route(post, "/api/episodes/{id}/cancel", episodes::cancel),
        route(get, "/ws", ws::upgrade),
    ]
}

async fn not_found(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::not_found(format!(
        "no route {method} {} (see /api/openapi.json)",
        uri.path()
    ))
}

async fn method_not_allowed(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!(
            "method {method} is not allowed on {} (see /api/openapi.json)",
            uri.path()
        ),
    )
}

/// Compares two strings in time independent of where they differ.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The `token` of a query string, URL-decoded (`?token=a%2Fb` is `a/b`).
#[derive(serde::Deserialize)]
struct TokenQuery {
    token: Option<String>,
}

/// `uri` without its `token=` query pairs, so that handlers (and logs) never see the token.
fn without_token(uri: &axum::http::Uri) -> Option<axum::http::Uri> {
    let q = uri.query()?;
    let is_token = |kv: &str| kv == "token" || kv.starts_with("token=");
    if !q.split('&').any(is_token) {
        return None;
    }
    let rest: Vec<&str> = q.split('&').filter(|kv| !is_token(kv)).collect();
    let pq = if rest.is_empty() {
        uri.path().to_string()
    } else {
        format!("{}?{}", uri.path(), rest.join("&"))
    };
    let mut parts = uri.clone().into_parts();
    parts.path_and_query = pq.parse().ok();
    axum::http::Uri::from_parts(parts).ok()
}

/// The token check: `Authorization: Bearer TOKEN` or `?token=TOKEN` (URL-encoded, for the
/// browser's page and WebSocket). The token itself is never logged or echoed, and the query
/// pair is removed before the request goes on.
async fn auth(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let query = match axum::extract::Query::<TokenQuery>::try_from_uri(req.uri()) {
        Ok(q) => q.0.token,
        Err(_) if state.token.is_some() => {
            return ApiError::bad_request("query: not a valid URL-encoded query string")
                .into_response()
        }
        Err(_) => None,
    };
    if let Some(uri) = without_token(req.uri()) {
        *req.uri_mut() = uri;
    }
    let Some(token) = &state.token else {
        return next.run(req).await;
    };
    // the browser asks for the icon without the page's token
    if req.uri().path() == "/favicon.ico" {
        return next.run(req).await;
    }
    let header = req
        .headers()
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    let given = header.map(str::to_string).or(query);
    match given {
        Some(g) if same_secret(g.as_bytes(), token.as_bytes()) => next.run(req).await,
        Some(_) => ApiError::unauthorized("wrong token").into_response(),
        None => ApiError::unauthorized(
            "this server needs a token: send `Authorization: Bearer TOKEN` or add `?token=TOKEN` (URL-encoded) to the URL",
        )
        .into_response(),
    }
}

/// Whether `host` (a `Host` header: name or address, and port) names this machine.
fn is_loopback_host(host: &str) -> bool {
    let name = match host.rsplit_once(':') {
        Some((n, p)) if p.bytes().all(|b| b.is_ascii_digit()) && !n.ends_with(':') => n,
        _ => host,
    };
    let name = name.trim_start_matches('[').trim_end_matches(']');
    name.eq_ignore_ascii_case("localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Cross-origin protection: a request or WebSocket upgrade whose `Origin` is neither the
/// server's own nor allowed is a 403 (requests without `Origin` come from no web page); a
/// state-changing request with a body must be `Content-Type: application/json` (415), which a
/// page cannot send to another origin without the server's consent.
async fn origin_guard(State(state): State<AppState>, req: Request, next: Next) -> Response {
    use axum::http::header;
    let h = req.headers();
    if let Some(origin) = h.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("").trim_end_matches('/');
        let host = h
            .get(header::HOST)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        let authority = origin
            .strip_prefix("http://")
            .or_else(|| origin.strip_prefix("https://"));
        // the page's own server; on loopback without a token only under a loopback name,
        // so that a rebound DNS name cannot pass for it
        let own = authority.is_some_and(|a| {
            a.eq_ignore_ascii_case(host) && (state.token.is_some() || is_loopback_host(host))
        });
        let allowed = state
            .allowed_origins
            .iter()
            .any(|o| o.eq_ignore_ascii_case(origin));
        if !(own || allowed) {
            let shown: String = origin.chars().take(100).collect();
            return ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "origin `{shown}` may not use this server (start it with --allow-origin {shown} to allow it)"
                ),
            )
            .into_response();
        }
    }
    let changes = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    if changes {
        let ctype = h.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok());
        let has_body = h.contains_key(header::TRANSFER_ENCODING)
            || h.get(header::CONTENT_LENGTH)
                .and_then(|v| v.to_str().ok())
                .is_some_and(|n| n.trim() != "0");
        let json = ctype.is_some_and(|c| {
            c.split(';')
                .next()
                .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
        });
        if (ctype.is_some() || has_body) && !json {
            return ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                format!(
                    "content-type: {} {} needs `Content-Type: application/json`, got {}",
                    req.method(),
                    req.uri().path(),
                    ctype.map_or("none".to_string(), |c| format!(
                        "`{}`",
                        c.chars().take(80).collect::<String>()
                    ))
                ),
            )
            .into_response();
        }
    }
    next.run(req).await
}

/// The whole HTTP surface over `state`.
pub fn app(state: AppState) -> Router {
    let mut by_path: Vec<(&'static str, MethodRouter<AppState>)> = Vec::new();
    for r in routes() {
        match by_path.iter_mut().find(|(p, _)| *p == r.path) {
            Some((_, mr)) => {
                let prev = std::mem::take(mr);
                *mr = prev.merge(r.router);
            }
            None => by_path.push((r.path, r.router)),
        }
    }
    let mut router = Router::new();
    for (path, mr) in by_path {
        router = router.route(path, mr);
    }
    router
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            origin_guard,
        ))
        .layer(axum::middleware::from_fn_with_state(state.clone(), auth))
        .layer(DefaultBodyLimit::max(state.limits.max_body_bytes))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            |p: Box<dyn std::any::Any + Send>| {
                let what = p
                    .downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| p.downcast_ref::<&str>().copied())
                    .unwrap_or("(no message)");
                ApiError::internal(format!("a handler panicked: {what}")).into_response()
            },
        ))
        .layer(tower_http::request_id::PropagateRequestIdLayer::x_request_id())
        .layer(
            tower_http::trace::TraceLayer::new_for_http()
                .make_span_with(request_span)
                .on_request(())
                .on_response(
                    tower_http::trace::DefaultOnResponse::new().level(tracing::Level::DEBUG),
                ),
        )
        .layer(tower_http::request_id::SetRequestIdLayer::x_request_id(
            RequestIds::default(),
        ))
        .with_state(state)
}

/// Request ids: 1, 2, 3, ... (a client's own `x-request-id` is kept).
#[derive(Clone, Default)]
struct RequestIds(Arc<std::sync::atomic::AtomicU64>);

impl tower_http::request_id::MakeRequestId for RequestIds {
    fn make_request_id<B>(
        &mut self,
        _: &axum::http::Request<B>,
    ) -> Option<tower_http::request_id::RequestId> {
        let n = self.0.fetch_add(1, Ordering::Relaxed) + 1;
        Some(tower_http::request_id::RequestId::new(n.into()))
    }
}

/// The span of a request: its id, method and path (never the query, which may hold the token).
fn request_span<B>(req: &axum::http::Request<B>) -> tracing::Span {
    let id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("-");
    tracing::info_span!("request", id, method = %req.method(), path = req.uri().path())
}

/// Log lines to stderr (`LGRHP_LOG`: error, warn, info (the default), debug or trace; debug
/// has a line per request). Once per process; later calls do nothing.
pub fn init_logging() {
    let level = std::env::var("LGRHP_LOG")
        .ok()
        .and_then(|l| l.parse::<tracing::Level>().ok())
        .unwrap_or(tracing::Level::INFO);
    let _ = tracing_subscriber::fmt()
        .with_max_level(level)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// The web UI: one page with its script and style inlined (one request, no external one).
pub fn index_page() -> String {
    INDEX_HTML
        .replace("/*STYLE*/", STYLE_CSS)
        .replace("/*SCRIPT*/", APP_JS)
}

/// Resolves when the process gets Ctrl-C (SIGINT) or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = ctrl_c => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => ctrl_c.await,
        }
    }
    #[cfg(not(unix))]
    ctrl_c.await;
}

/// The descriptors left for HTTP connections: the soft `RLIMIT_NOFILE` less what the
/// database, the WebSocket connections and the runtime need.
fn descriptor_budget(limits: &Limits) -> usize {
    // Linux: "Max open files  SOFT  HARD  files" in /proc/self/limits
    let soft = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3))
                .and_then(|n| n.parse::<usize>().ok())
        });
    match soft {
        Some(n) => n.saturating_sub(64 + limits.max_connections).max(8),
        None => limits.max_http_connections,
    }
}

/// Answers a connection over the cap with a 503 and closes it.
async fn refuse(mut tcp: tokio::net::TcpStream, cap: usize) {
    use tokio::io::AsyncWriteExt;
    let body = serde_json::json!({
        "error": format!("server busy: {cap} connections are open (the limit); retry later")
    })
    .to_string();
    let msg = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\nretry-after: 1\r\n\r\n{body}",
        body.len()
    );
    let _ = tokio::time::timeout(std::time::Duration::from_secs(1), async {
        let _ = tcp.write_all(msg.as_bytes()).await;
        let _ = tcp.shutdown().await;
    })
    .await;
}

/// Serves `state` on `listener` until `shutdown` resolves; then stops accepting, asks running
/// episodes to stop, and waits for open requests to finish.
///
/// HTTP/1.1 (hyper) with a header-read timeout that also closes idle keep-alive connections,
/// and at most [`Limits::max_http_connections`] connections (below the descriptor limit;
/// a 503 beyond). The body-read timeout is in [`error::TextBody`].
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), String> {
    use hyper_util::rt::{TokioIo, TokioTimer};
    let cap = state
        .limits
        .max_http_connections
        .min(descriptor_budget(&state.limits))
        .max(1);
    let header_timeout = std::time::Duration::from_secs(state.limits.header_timeout_s.max(1));
    let router = app(state.clone());
    let permits = Arc::new(Semaphore::new(cap));
    let (close_tx, close_rx) = tokio::sync::watch::channel(false);
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let tcp = tokio::select! {
            r = listener.accept() => match r {
                Ok((tcp, _)) => tcp,
                Err(e) => {
                    // out of descriptors or a reset connection: wait a little, go on
                    tracing::warn!("accept failed: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut shutdown => break,
        };
        // small WebSocket messages go out at once (no Nagle delay)
        let _ = tcp.set_nodelay(true);
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            tokio::spawn(refuse(tcp, cap));
            continue;
        };
        let svc = hyper_util::service::TowerToHyperService::new(router.clone());
        let mut close = close_rx.clone();
        tokio::spawn(async move {
            let mut b = hyper::server::conn::http1::Builder::new();
            b.timer(TokioTimer::new())
                .header_read_timeout(header_timeout)
                .keep_alive(true);
            let conn = b.serve_connection(TokioIo::new(tcp), svc).with_upgrades();
            let mut conn = std::pin::pin!(conn);
            tokio::select! {
                _ = conn.as_mut() => {}
                _ = close.changed() => {
                    conn.as_mut().graceful_shutdown();
                    let _ = conn.await;
                }
            }
            drop(permit);
        });
    }
    drop(listener);
    state.cancel_all();
    close_tx.send_replace(true);
    // open requests end (WebSocket connections close on the shutdown flag)
    let _ = permits.acquire_many(cap as u32).await;
    Ok(())
}

/// Whether serving on `addr` needs a token (anything but a loopback address).
pub fn needs_token(addr: &std::net::SocketAddr) -> bool {
    !addr.ip().is_loopback()
}

/// `lgrhp serve`: opens the state, binds `addr`, calls `on_ready` with the bound address, serves
/// until Ctrl-C or SIGTERM, then lets running episodes end their cycle (at most `grace`) so
/// that they are stored as cancelled rather than interrupted.
pub fn run_blocking(
    cfg: ServerConfig,
    addr: std::net::SocketAddr,
    grace: std::time::Duration,
    on_ready: impl FnOnce(std::net::SocketAddr, &AppState),
) -> Result<(), String> {
    if needs_token(&addr) && cfg.token.is_none() {
        return Err(format!(
            "serving on {addr} (not a loopback address) needs a token: --token TOKEN or LGRHP_TOKEN"
        ));
    }
    init_logging();
    let state = AppState::open(&cfg)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .max_blocking_threads(cfg.workers.max(1) + 8)
        .build()
        .map_err(|e| format!("cannot start the runtime: {e}"))?;
    let served = rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|e| format!("cannot bind {addr}: {e}"))?;
        let bound = listener
            .local_addr()
            .map_err(|e| format!("cannot bind {addr}: {e}"))?;
        on_ready(bound, &state);
        serve(listener, state.clone(), shutdown_signal()).await?;
        state.cancel_all();
        state.jobs.wait_idle(grace).await;
        Ok(())
    });
    // every solve stops within an SQP iteration once cancelled; none holds the process longer
    rt.shutdown_timeout(grace);
    served
}
