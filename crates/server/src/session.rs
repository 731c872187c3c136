//! Shared planning sessions: one terrain, one episode, stepped cycle by cycle, watched by every
//! client that joined. Everything a session does is broadcast to all of its clients, in order,
//! numbered by `seq`.
//!
//! A cycle is solved on the worker pool while the session stays free for edits; an edit made
//! while a cycle is being planned applies from the next cycle on, to the patches not yet planned.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use lgrhp_ocp::robot::KinematicModel;
use lgrhp_ocp::stance::terrain_stances;
use lgrhp_rhp::{CycleRecord, Episode, EpisodeConfig, Predictor};
use lgrhp_terrain::file::TerrainFile;
use serde_json::{json, Value};
use tokio::sync::{mpsc, Notify};

use crate::db::NewEpisode;
use crate::edit::{apply, Edit};
use crate::episodes::{EpisodeSpec, Prepared};
use crate::rest::validate_terrain;
use crate::{ApiError, AppState, PROTOCOL_VERSION};

/// Messages queued for one client before it counts as too slow and is dropped.
pub const CLIENT_QUEUE: usize = 1024;

/// Where a session sends a client's messages (serialised JSON), and how it closes it.
#[derive(Clone)]
pub struct Client {
    pub tx: mpsc::Sender<Arc<str>>,
    pub close: Arc<Notify>,
}

struct Run {
    owner: u64,
    cancel: Arc<AtomicBool>,
}

struct State {
    terrain_id: Option<i64>,
    file: TerrainFile,
    /// [`impossible_steps`] of `file`, computed when `file` changes (an LP per step).
    impossible: Value,
    /// Revision of `file` (bumped by every edit) and the one the episode has.
    revision: u64,
    episode_revision: u64,
    config: EpisodeConfig,
    oracle: Option<Arc<dyn Predictor>>,
    /// `None` while a cycle is being planned.
    episode: Option<Episode>,
    next_cycle: usize,
    done: bool,
    stepping: bool,
    run: Option<Run>,
    clients: BTreeMap<u64, Client>,
    seq: u64,
    /// Bumped by a reset: a cycle planned for an earlier episode is dropped.
    generation: u64,
    /// The `cycle` payloads so far (for clients that join later).
    history: Vec<Value>,
    /// The episode's row in the database (`GET /api/episodes`): written at its first cycle,
    /// ended with its record when it is over, reset or the session closes.
    row: Option<i64>,
    /// The episode's row, ended or not (`episode_id` of `session` messages).
    episode_id: Option<i64>,
    /// The session was removed (a cycle being planned ends its row when it returns).
    closed: bool,
}

/// One session.
pub struct Session {
    pub id: String,
    st: Mutex<State>,
}

/// How a step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepEnd {
    /// A cycle was planned; whether the episode is over.
    Planned { done: bool },
    /// The session was reset while the cycle was being planned: the cycle was dropped.
    Discarded,
}

/// The steps of a terrain no plan can take (no double support: [`lgrhp_ocp::stance`]), for the
/// `impossible_steps` of `session` and `terrain` messages; empty for a walkable or invalid terrain.
pub fn impossible_steps(file: &TerrainFile) -> Value {
    let Ok(t) = file.validate() else {
        return json!([]);
    };
    let stances = terrain_stances(KinematicModel::talos(), &t);
    Value::Array(
        stances
            .iter()
            .filter(|s| s.margin() < 0.0)
            .map(|s| {
                let (margin, why) = match &s.stance {
                    Ok(st) => (
                        json!(st.margin),
                        format!(
                            "no double support: the best stance misses the kinematic polytopes by {:.1} mm",
                            -st.margin * 1000.0
                        ),
                    ),
                    Err(e) => (Value::Null, e.to_string()),
                };
                json!({"step": s.step, "left_patch": s.left_patch, "right_patch": s.right_patch,
                       "margin": margin, "why": why})
            })
            .collect(),
    )
}

/// What a session's episode row is created with.
struct RowSpec {
    terrain_id: Option<i64>,
    terrain_name: String,
    method: String,
    config: String,
    cycles: usize,
}

/// Stores that a session's episode has planned `n` cycles: its row (`row.0`), or a new one
/// (`row.1`); the row's id (`None` if the database refused: logged, the session goes on).
fn store_progress(app: &AppState, row: (Option<i64>, Option<RowSpec>), n: usize) -> Option<i64> {
    let id = match row {
        (Some(id), _) => id,
        (None, Some(r)) => {
            let new = NewEpisode {
                terrain_id: r.terrain_id,
                terrain_name: &r.terrain_name,
                method: &r.method,
                config: &r.config,
                cycles_requested: r.cycles,
            };
            match app.db.insert_episode(&new) {
                Ok(id) => id,
                Err(e) => {
                    tracing::warn!("a session's episode is not stored: {e}");
                    return None;
                }
            }
        }
        (None, None) => return None,
    };
    if let Err(e) = app.db.episode_progress(id, "running", n) {
        tracing::warn!("episode {id}: progress not stored: {e}");
    }
    Some(id)
}

/// Writes the end of a session's episode row (the record serialised off the async threads).
fn finish_row(app: &AppState, id: i64, ep: &Episode, error: Option<String>) {
    let rec = ep.record();
    let status = match (&error, ep.is_done() && !rec.summary.cancelled) {
        (Some(_), _) => "error",
        (None, true) => "done",
        (None, false) => "cancelled",
    };
    let app = app.clone();
    tokio::task::spawn_blocking(move || {
        let summary = serde_json::to_string(&rec.summary).ok();
        let record = serde_json::to_string(&rec).ok();
        let r = app.db.finish_episode(
            id,
            status,
            rec.cycles.len(),
            summary.as_deref(),
            record.as_deref(),
            error.as_deref(),
        );
        if let Err(e) = r {
            tracing::warn!("episode {id}: its end is not stored: {e}");
        }
    });
}

fn cycle_payload(c: &CycleRecord, lookahead: usize) -> Value {
    json!({
        "index": c.index,
        "status": c.result.status,
        "converged": c.converged(),
        "compute_s": c.compute_s,
        "budget_s": c.budget_s,
        "online": c.online,
        "motion_s": c.motion_s,
        "iterations": c.result.iterations,
        "solve_ms": c.result.solve_ms,
        "objective": c.result.objective,
        "attempts": c.attempts,
        "check": c.check,
        "predict_s": c.predict_s,
        "worst_constraint": c.result.worst_constraint,
        "swing": c.problem.swing,
        "feet": c.problem.feet,
        "horizon": (c.index..c.index + lookahead).collect::<Vec<_>>(),
        "plan": c.result.plan,
        "local_objective": c.problem.local_objective,
    })
}

impl State {
    /// After a cycle: the row (written on the worker) is the episode's; its end is stored
    /// when the episode is over or the session closed.
    fn stored_cycle(&mut self, app: &AppState, row: Option<i64>) {
        if let Some(id) = row {
            self.row = Some(id);
            self.episode_id = Some(id);
        }
        if self.done || self.closed {
            self.finish_row(app, None);
        }
    }

    /// Ends the episode's row (if any) with the record so far: `done` if the episode is over,
    /// `error` with `error`, else `cancelled` (reset, or the session closed).
    fn finish_row(&mut self, app: &AppState, error: Option<String>) {
        let Some(ep) = &self.episode else { return };
        let Some(id) = self.row.take() else { return };
        finish_row(app, id, ep, error);
    }

    fn locked(&self) -> usize {
        self.next_cycle + usize::from(self.stepping)
    }

    fn robot(&self) -> Value {
        let running = self.run.is_some();
        match &self.episode {
            Some(ep) => {
                let r = ep.robot();
                json!({
                    "cycle": self.next_cycle, "done": self.done, "stepping": self.stepping,
                    "running": running, "locked": self.locked(),
                    "com": r.state.com, "com_vel": r.state.com_vel, "feet": r.feet,
                    "swing": r.swing(),
                })
            }
            None => json!({
                "cycle": self.next_cycle, "done": self.done, "stepping": self.stepping,
                "running": running, "locked": self.locked(),
            }),
        }
    }

    /// Numbers the message and sends it to every client; a client whose queue is full is
    /// dropped (and its connection closed).
    fn broadcast(&mut self, id: &str, mut msg: Value) {
        self.seq += 1;
        msg["v"] = json!(PROTOCOL_VERSION);
        msg["session"] = json!(id);
        msg["seq"] = json!(self.seq);
        let text: Arc<str> = Arc::from(msg.to_string());
        let mut slow = vec![];
        for (cid, c) in &self.clients {
            if c.tx.try_send(text.clone()).is_err() {
                slow.push(*cid);
            }
        }
        for cid in slow {
            if let Some(c) = self.clients.remove(&cid) {
                c.close.notify_one();
            }
        }
    }

    fn snapshot(&self, id: &str, reason: &str, req: &Value) -> Value {
        json!({
            "v": PROTOCOL_VERSION,
            "type": "session",
            "req": req,
            "session": id,
            "reason": reason,
            "seq": self.seq,
            "terrain_id": self.terrain_id,
            "terrain": self.file,
            "revision": self.revision,
            "config": self.config,
            "cycles": self.history,
            "state": self.robot(),
            "clients": self.clients.len(),
            "impossible_steps": self.impossible,
            "episode_id": self.episode_id,
        })
    }
}

impl Session {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.st.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn clients(&self) -> usize {
        self.lock().clients.len()
    }

    /// Adds a client and sends it the snapshot first (so it misses nothing that follows).
    pub fn join(&self, cid: u64, client: Client, reason: &str, req: &Value) {
        let mut st = self.lock();
        st.clients.insert(cid, client.clone());
        let snap = st.snapshot(&self.id, reason, req);
        let _ = client.tx.try_send(Arc::from(snap.to_string()));
        let n = st.clients.len();
        st.broadcast(&self.id, json!({"type": "clients", "clients": n}));
    }

    /// Removes a client; a run it started stops. `true` if no client is left.
    pub fn leave(&self, cid: u64) -> bool {
        let mut st = self.lock();
        st.clients.remove(&cid);
        if st.run.as_ref().is_some_and(|r| r.owner == cid) || st.clients.is_empty() {
            if let Some(r) = &st.run {
                r.cancel.store(true, Ordering::Relaxed);
            }
        }
        let n = st.clients.len();
        if n > 0 {
            st.broadcast(&self.id, json!({"type": "clients", "clients": n}));
        }
        n == 0
    }

    fn cancel_run(&self) {
        if let Some(r) = &self.lock().run {
            r.cancel.store(true, Ordering::Relaxed);
        }
    }

    /// Applies an edit (validated against the format, the server's limits and the episode), and
    /// broadcasts the new terrain. The impossible-step check (an LP per step) runs on a blocking
    /// thread, outside the session's lock; if a cycle starts meanwhile the edit is made again.
    pub async fn edit(&self, app: &AppState, edit: &Edit, req: &Value) -> Result<(), ApiError> {
        for _ in 0..3 {
            let (new, base, locked) = {
                let st = self.lock();
                let locked = st.locked();
                let new = apply(&st.file, edit, locked).map_err(ApiError::bad_request)?;
                validate_terrain(app, &new)?;
                let t = new
                    .validate()
                    .map_err(|e| ApiError::bad_request(e.to_string()))?;
                t.require_patches(st.config.cycles, st.config.method.lookahead())
                    .map_err(|e| ApiError::bad_request(e.to_string()))?;
                (new, st.revision, locked)
            };
            let f = new.clone();
            let impossible = crate::blocking(&app.checks, move || impossible_steps(&f)).await?;
            let mut st = self.lock();
            if st.revision != base || st.locked() != locked {
                continue;
            }
            let revision = st.revision + 1;
            if let Some(ep) = &mut st.episode {
                ep.update_terrain(new.clone())
                    .map_err(|e| ApiError::bad_request(e.to_string()))?;
                st.episode_revision = revision;
            }
            st.impossible = impossible;
            st.file = new;
            st.revision = revision;
            let msg = json!({
                "type": "terrain", "req": req, "revision": revision, "terrain": st.file,
                "edit": edit, "locked": locked, "impossible_steps": st.impossible,
            });
            st.broadcast(&self.id, msg);
            return Ok(());
        }
        Err(ApiError::conflict(
            "edit: the session changed while the edit was checked; send it again",
        ))
    }

    /// Starts the episode again from the terrain's start (with a new configuration if given);
    /// a run stops, a cycle being planned is dropped.
    /// `prepared` comes with the [`impossible_steps`] of its terrain.
    pub fn reset(
        &self,
        app: &AppState,
        prepared: Option<(Prepared, Value)>,
        req: &Value,
    ) -> Result<(), ApiError> {
        let mut st = self.lock();
        // the episode so far is stored as cancelled (a cycle being planned stores it on return)
        st.finish_row(app, None);
        st.row = None;
        st.episode_id = None;
        let episode = match prepared {
            Some((p, impossible)) => {
                st.terrain_id = p.terrain_id;
                st.file = p.file;
                st.impossible = impossible;
                st.config = p.config;
                st.oracle = p.oracle;
                st.revision += 1;
                p.episode
            }
            None => Episode::with_oracle(st.file.clone(), st.config.clone(), st.oracle.clone())
                .map_err(|e| ApiError::bad_request(e.to_string()))?,
        };
        if let Some(r) = st.run.take() {
            r.cancel.store(true, Ordering::Relaxed);
            st.broadcast(
                &self.id,
                json!({"type": "run_end", "reason": "reset", "cycles_run": 0}),
            );
        }
        st.generation += 1;
        st.episode = Some(episode);
        st.episode_revision = st.revision;
        st.next_cycle = 0;
        st.done = false;
        st.stepping = false;
        st.history.clear();
        st.seq += 1;
        let snap = st.snapshot(&self.id, "reset", req);
        let text: Arc<str> = Arc::from(snap.to_string());
        for c in st.clients.values() {
            let _ = c.tx.try_send(text.clone());
        }
        Ok(())
    }

    /// Plans the next cycle on the worker pool and broadcasts it. `from_run` is the run's own
    /// step (a plain step is refused while a run goes on).
    pub async fn step(
        &self,
        app: &AppState,
        req: &Value,
        from_run: bool,
    ) -> Result<StepEnd, ApiError> {
        let (mut ep, generation, lookahead, row) = {
            let mut st = self.lock();
            if st.run.is_some() && !from_run {
                return Err(ApiError::conflict("a run is in progress: stop it first"));
            }
            if st.stepping {
                return Err(ApiError::conflict("a cycle is being planned already"));
            }
            if st.done {
                return Err(ApiError::conflict(
                    "the episode is over: reset to start again",
                ));
            }
            let Some(mut ep) = st.episode.take() else {
                return Err(ApiError::conflict("a cycle is being planned already"));
            };
            if st.episode_revision != st.revision {
                if let Err(e) = ep.update_terrain(st.file.clone()) {
                    st.episode = Some(ep);
                    return Err(ApiError::bad_request(e.to_string()));
                }
                st.episode_revision = st.revision;
            }
            st.stepping = true;
            // a shutdown stops the solve in progress (a stopped run only skips the next cycle)
            ep.set_cancel(app.stopping.clone());
            // the episode's row, written at its first cycle
            let new_row = st.row.is_none().then(|| RowSpec {
                terrain_id: st.terrain_id,
                terrain_name: st.file.name.clone(),
                method: st.config.method.name(),
                config: serde_json::to_string(&st.config).unwrap_or_default(),
                cycles: st.config.cycles,
            });
            (
                ep,
                st.generation,
                st.config.method.lookahead(),
                (st.row, new_row),
            )
        };
        let asked = std::time::Instant::now();
        let db = app.clone();
        let out = app
            .pool
            .run(move || {
                let queue_s = asked.elapsed().as_secs_f64();
                let started = std::time::Instant::now();
                let r = ep.step().map(|c| {
                    c.map(|c| {
                        let mut p = cycle_payload(c, lookahead);
                        p["queue_s"] = json!(queue_s);
                        p["work_s"] = json!(started.elapsed().as_secs_f64());
                        p
                    })
                });
                // the database writes here, off the async threads
                let row = match &r {
                    Ok(Some(_)) => store_progress(&db, row, ep.cycles().len()),
                    _ => row.0,
                };
                (ep, r, row)
            })
            .await;
        let mut st = self.lock();
        if st.generation != generation {
            // reset meanwhile: the old episode's row ends here
            if let Ok((ep, _, Some(id))) = &out {
                finish_row(app, *id, ep, None);
            }
            return Ok(StepEnd::Discarded);
        }
        st.stepping = false;
        let (mut ep, res, row) = match out {
            Ok(x) => x,
            Err(e) => {
                // the solver panicked: the episode is lost, start it again
                let fresh =
                    Episode::with_oracle(st.file.clone(), st.config.clone(), st.oracle.clone());
                st.episode = fresh.ok();
                st.row = None;
                st.episode_id = None;
                st.next_cycle = 0;
                st.history.clear();
                st.episode_revision = st.revision;
                return Err(e);
            }
        };
        // an edit made while the cycle was planned applies from the next cycle on
        if st.episode_revision != st.revision {
            match ep.update_terrain(st.file.clone()) {
                Ok(()) => st.episode_revision = st.revision,
                Err(e) => {
                    let msg = json!({"type": "error", "code": 400, "request": "edit",
                        "message": format!("an edit could not be applied: {e}")});
                    st.broadcast(&self.id, msg);
                }
            }
        }
        let result = match res {
            Ok(Some(payload)) => {
                st.next_cycle = ep.robot().cycle;
                st.done = ep.is_done();
                st.history.push(payload.clone());
                st.episode = Some(ep);
                st.stored_cycle(app, row);
                let episode_id = row;
                let robot = st.robot();
                let done = st.done;
                let msg = json!({"type": "cycle", "req": req, "cycle": payload, "state": robot,
                                 "done": done, "episode_id": episode_id});
                st.broadcast(&self.id, msg);
                Ok(StepEnd::Planned { done })
            }
            Ok(None) => {
                st.done = true;
                st.episode = Some(ep);
                Err(ApiError::conflict(
                    "the episode is over: reset to start again",
                ))
            }
            Err(e) => {
                st.done = true;
                st.episode = Some(ep);
                st.row = row;
                st.finish_row(app, Some(e.to_string()));
                Err(ApiError::bad_request(e.to_string()))
            }
        };
        result
    }

    /// Plans up to `n` cycles in a background task, broadcasting each; `stop` ends it after the
    /// cycle being planned.
    pub fn start_run(
        self: &Arc<Self>,
        app: &AppState,
        n: usize,
        owner: u64,
        req: &Value,
    ) -> Result<(), ApiError> {
        if n == 0 || n > app.limits.max_cycles {
            return Err(ApiError::bad_request(format!(
                "cycles: {n} is outside 1..={} (this server's limit)",
                app.limits.max_cycles
            )));
        }
        let cancel = Arc::new(AtomicBool::new(false));
        let generation = {
            let mut st = self.lock();
            if st.run.is_some() {
                return Err(ApiError::conflict("a run is in progress already"));
            }
            if st.stepping {
                return Err(ApiError::conflict("a cycle is being planned: wait for it"));
            }
            if st.done {
                return Err(ApiError::conflict(
                    "the episode is over: reset to start again",
                ));
            }
            st.run = Some(Run {
                owner,
                cancel: cancel.clone(),
            });
            st.broadcast(
                &self.id,
                json!({"type": "run_started", "req": req, "cycles": n}),
            );
            st.generation
        };
        let me = self.clone();
        let app = app.clone();
        let req = req.clone();
        tokio::spawn(async move {
            let mut ran = 0;
            let mut reason = "count".to_string();
            let mut message = None;
            for _ in 0..n {
                if cancel.load(Ordering::Relaxed) {
                    reason = "stopped".into();
                    break;
                }
                match me.step(&app, &req, true).await {
                    Ok(StepEnd::Planned { done }) => {
                        ran += 1;
                        if done {
                            reason = "done".into();
                            break;
                        }
                    }
                    Ok(StepEnd::Discarded) => return,
                    Err(e) => {
                        reason = "error".into();
                        message = Some(e.message);
                        break;
                    }
                }
            }
            if reason == "count" && cancel.load(Ordering::Relaxed) {
                reason = "stopped".into();
            }
            let mut st = me.lock();
            if st.generation != generation {
                return;
            }
            st.run = None;
            let robot = st.robot();
            st.broadcast(
                &me.id,
                json!({"type": "run_end", "req": req, "reason": reason, "cycles_run": ran,
                       "message": message, "state": robot}),
            );
        });
        Ok(())
    }

    /// Stops the run after the cycle being planned.
    pub fn stop(&self) -> Result<(), ApiError> {
        match &self.lock().run {
            Some(r) => {
                r.cancel.store(true, Ordering::Relaxed);
                Ok(())
            }
            None => Err(ApiError::conflict("no run is in progress")),
        }
    }
}

/// The sessions of the server, by id.
#[derive(Default)]
pub struct Sessions {
    map: Mutex<HashMap<String, Arc<Session>>>,
    next: AtomicU64,
}

impl Sessions {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<Session>>> {
        self.map.lock().unwrap_or_else(|e| e.into_inner())
    }
    pub fn len(&self) -> usize {
        self.lock().len()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn get(&self, id: &str) -> Option<Arc<Session>> {
        self.lock().get(id).cloned()
    }
    pub fn cancel_all(&self) {
        for s in self.lock().values() {
            s.cancel_run();
        }
    }

    /// A new session from a prepared episode and the [`impossible_steps`] of its terrain,
    /// computed before (not under this lock); 429 beyond the limit.
    pub fn create(
        &self,
        app: &AppState,
        p: Prepared,
        impossible: Value,
    ) -> Result<Arc<Session>, ApiError> {
        let mut map = self.lock();
        if map.len() >= app.limits.max_sessions {
            return Err(ApiError::too_many(format!(
                "{} sessions are open (limit {}); join one or retry later",
                map.len(),
                app.limits.max_sessions
            )));
        }
        let n = self.next.fetch_add(1, Ordering::Relaxed) + 1;
        let id = format!("s{n}");
        let s = Arc::new(Session {
            id: id.clone(),
            st: Mutex::new(State {
                terrain_id: p.terrain_id,
                impossible,
                file: p.file,
                revision: 0,
                episode_revision: 0,
                config: p.config,
                oracle: p.oracle,
                episode: Some(p.episode),
                next_cycle: 0,
                done: false,
                stepping: false,
                run: None,
                clients: BTreeMap::new(),
                seq: 0,
                generation: 0,
                history: vec![],
                row: None,
                episode_id: None,
                closed: false,
            }),
        });
        map.insert(id, s.clone());
        Ok(s)
    }

    /// Removes a session that no client watches any more (its run, if any, was stopped), at
    /// once or, with a grace, if no client joined it again by then.
    pub fn remove_if_empty(&self, app: &AppState, id: &str) {
        let grace = app.limits.session_grace_s;
        if grace == 0 {
            self.remove_now(app, id);
            return;
        }
        let (app, id) = (app.clone(), id.to_string());
        tokio::spawn(async move {
            tokio::time::sleep(std::time::Duration::from_secs(grace)).await;
            app.sessions.remove_now(&app, &id);
        });
    }

    fn remove_now(&self, app: &AppState, id: &str) {
        let mut map = self.lock();
        if map.get(id).is_some_and(|s| s.clients() == 0) {
            if let Some(s) = map.remove(id) {
                s.cancel_run();
                let mut st = s.lock();
                st.closed = true;
                st.finish_row(app, None);
            }
        }
    }
}

/// The terrain of a session spec, defaulting to the session's own (for a reset with new
/// settings).
pub fn spec_with_terrain(mut spec: EpisodeSpec, file: &TerrainFile) -> EpisodeSpec {
    if spec.terrain.is_none() && spec.terrain_id.is_none() {
        spec.terrain = serde_json::to_value(file).ok();
    }
    spec
}

impl Session {
    /// The session's terrain file and its saved id.
    pub fn terrain(&self) -> (TerrainFile, Option<i64>) {
        let st = self.lock();
        (st.file.clone(), st.terrain_id)
    }
}
