//! Episode runs over REST: `POST /api/episodes` answers 202 at once and a background task plans
//! the cycles one at a time on the worker pool; its cancel flag also stops the solve in progress; the run
//! and its record are written to SQLite when it ends.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::{Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use lgrhp_ocp::io::CycleStatus;
use lgrhp_ocp::robot::{terminal_viability_ok, MAX_TERMINAL_VIABILITY_S};
use lgrhp_rhp::{Episode, EpisodeConfig, LgRhpVariant, Method, Predictor, WarmStart};
use lgrhp_terrain::file::TerrainFile;
use serde::Deserialize;
use serde_json::{json, Value};

use crate::db::{EpisodeRow, NewEpisode};
use crate::error::{parse_json, TextBody};
use crate::rest::{validate_terrain, IdPath};
use crate::validate::MAX_BUDGET_SCALE;
use crate::{ApiError, AppState};

/// Default cycles of an episode or a session when the request names none.
pub const DEFAULT_CYCLES: usize = 10;

/// The method of a request: `"long"` / `"lg-rhp"` with the fields beside it, or the record's
/// own form `{"kind": "long", "lookahead": 2}`.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum MethodField {
    Name(String),
    Full(Method),
}

/// What an episode (REST) or a session (WebSocket) is planned with.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeSpec {
    /// A saved terrain, or a terrain file inline (exactly one of them).
    pub terrain_id: Option<i64>,
    pub terrain: Option<Value>,
    /// `long` (default) or `lg-rhp`, or `{"kind": ...}`.
    pub method: Option<MethodField>,
    /// Steps per cycle of `long` (default 2).
    pub lookahead: Option<usize>,
    /// The oracle of `lg-rhp` (default `default`).
    pub oracle: Option<String>,
    /// LG-RHP's timing slack in (0, 1) (default: the paper's for the terrain).
    pub slack: Option<f64>,
    /// LG-RHP as the authors published it: no terminal viability, phase limits or rescue
    /// unless given below (default false: lgrhp's LG-RHP, with all three).
    pub authors: Option<bool>,
    /// LG-RHP's terminal viability τ in (0, 0.5] s, 0 for none (beyond the authors; default
    /// 0.28, none with `authors`).
    pub viability: Option<f64>,
    /// LG-RHP: keep the long horizon's phase limits too (default true, false with `authors`).
    pub phase_limits: Option<bool>,
    /// Cycles to plan (default 10).
    pub cycles: Option<usize>,
    /// Budget of cycle r = this × the motion duration of cycle r−1 (default 1).
    pub budget_scale: Option<f64>,
    /// `two-back` (the long horizons' default), `shift`, `guided` (LG-RHP's default) or `cold`.
    pub warm_start: Option<String>,
    /// `pyramid` (default, the authors' outer pyramid), `inscribed` or `cone`.
    pub friction: Option<String>,
    /// The friction coefficient to plan with, in (0, 1] (default 0.3, the formulation's; below
    /// it, a safety margin on the terrain's friction).
    pub mu: Option<f64>,
    /// `realtime` (default), `offline` or `data`.
    pub preset: Option<String>,
    /// Solver settings over the preset: an object of `SqpSettings` fields (e.g.
    /// `{"max_iterations": 50}`), checked before the first cycle and kept in the record.
    pub settings: Option<Value>,
    /// LG-RHP: look one cycle ahead and rescue dead ends with the long horizon of this many
    /// steps, 0 for none (beyond the authors; default 3 on a terrain with a patch steeper than
    /// 15°, else 2; none with `authors`).
    pub rescue: Option<usize>,
    /// Stop a scored cycle's solver at the end of its budget with its best feasible point
    /// (beyond the authors; default false).
    pub deadline: Option<bool>,
}

/// A checked episode, ready to plan.
pub struct Prepared {
    pub terrain_id: Option<i64>,
    pub file: TerrainFile,
    pub config: EpisodeConfig,
    pub oracle: Option<Arc<dyn Predictor>>,
    pub episode: Episode,
}

impl EpisodeSpec {
    /// The terrain and the configuration, checked against the server's limits; each problem a
    /// 400 (404 for an unknown terrain id) naming the field.
    pub fn prepare(&self, s: &AppState) -> Result<Prepared, ApiError> {
        let (terrain_id, file) = self.terrain(s)?;
        validate_terrain(s, &file).map_err(|e| ApiError::bad_request(format!("terrain: {e}")))?;
        let (method, oracle) = self.method(s)?;
        let config = self.config(s, method)?;
        let episode = Episode::with_oracle(file.clone(), config.clone(), oracle.clone())
            .map_err(|e| ApiError::bad_request(e.to_string()))?;
        Ok(Prepared {
            terrain_id,
            file,
            config,
            oracle,
            episode,
        })
    }

    /// The saved terrain named by `terrain_id`, or the terrain file given inline.
    fn terrain(&self, s: &AppState) -> Result<(Option<i64>, TerrainFile), ApiError> {
        Ok(match (&self.terrain_id, &self.terrain) {
            (Some(_), Some(_)) => {
                return Err(ApiError::bad_request(
                    "give either terrain_id or terrain, not both",
                ))
            }
            (None, None) => return Err(ApiError::bad_request(
                "terrain: missing (give terrain_id, a saved terrain, or terrain, a terrain file)",
            )),
            (Some(id), None) => (
                Some(*id),
                s.db.terrain(*id)?.ok_or_else(|| {
                    ApiError::not_found(format!("terrain_id: no terrain with id {id}"))
                })?,
            ),
            (None, Some(v)) => {
                let text = v.to_string();
                let f = TerrainFile::from_json(&text)
                    .map_err(|e| ApiError::bad_request(format!("terrain: {e}")))?;
                crate::validate::terrain_fields(v).map_err(|e| e.prefixed("terrain"))?;
                (None, f)
            }
        })
    }

    /// The method and, for LG-RHP, its oracle.
    fn method(&self, s: &AppState) -> Result<(Method, Option<Arc<dyn Predictor>>), ApiError> {
        Ok(match &self.method {
            Some(MethodField::Full(Method::LgRhp { oracle, slack })) => (
                Method::LgRhp {
                    oracle: oracle.clone(),
                    slack: *slack,
                },
                Some(s.oracles.get(oracle)?),
            ),
            Some(MethodField::Full(m)) => (m.clone(), None),
            None => (
                Method::Long {
                    lookahead: self.lookahead.unwrap_or(2),
                },
                None,
            ),
            Some(MethodField::Name(n)) if n == "long" => (
                Method::Long {
                    lookahead: self.lookahead.unwrap_or(2),
                },
                None,
            ),
            Some(MethodField::Name(n)) if n == "lg-rhp" => {
                let name = self.oracle.clone().unwrap_or_else(|| "default".into());
                let o = s.oracles.get(&name)?;
                (
                    Method::LgRhp {
                        oracle: name,
                        slack: self.slack,
                    },
                    Some(o),
                )
            }
            Some(MethodField::Name(n)) => {
                return Err(ApiError::bad_request(format!(
                    "method: unknown method `{n}` (long or lg-rhp)"
                )))
            }
        })
    }

    /// The episode's configuration, every field checked against the server's limits.
    fn config(&self, s: &AppState, method: Method) -> Result<EpisodeConfig, ApiError> {
        // the server's limits, named in the messages (the planner's own are wider)
        let max_n = s.limits.max_lookahead;
        let n = method.lookahead();
        if n == 0 || n > max_n {
            return Err(ApiError::bad_request(format!(
                "lookahead: {n} steps is outside 1..={max_n} (this server's limit)"
            )));
        }
        if let Some(k) = self.rescue.filter(|&k| k != 0 && !(2..=max_n).contains(&k)) {
            return Err(ApiError::bad_request(format!(
                "rescue: a {k}-step horizon is outside 2..={max_n} (this server's limit; 0 for none)"
            )));
        }
        let cycles = self.cycles.unwrap_or(DEFAULT_CYCLES);
        let max_c = s.limits.max_cycles;
        if cycles == 0 || cycles > max_c {
            return Err(ApiError::bad_request(format!(
                "cycles: {cycles} is outside 1..={max_c} (this server's limit)"
            )));
        }
        let warm_start = match &self.warm_start {
            None => WarmStart::default_for(&method),
            Some(w) => w
                .parse()
                .map_err(|e| ApiError::bad_request(format!("warm_start: {e}")))?,
        };
        let budget_scale = self.budget_scale.unwrap_or(1.0);
        if !(budget_scale > 0.0 && budget_scale <= MAX_BUDGET_SCALE) {
            return Err(ApiError::bad_request(format!(
                "budget_scale: {budget_scale} is outside (0, {MAX_BUDGET_SCALE}] (this server's limit)"
            )));
        }
        if let Some(Value::Object(m)) = &self.settings {
            s.limits.solver.check(m)?;
        }
        if let Some(mu) = self.mu {
            if !(mu.is_finite() && mu > 0.0 && mu <= 1.0) {
                return Err(ApiError::bad_request(format!(
                    "mu: {mu} is not a friction coefficient in (0, 1]"
                )));
            }
        }
        let config = EpisodeConfig {
            method,
            cycles,
            budget_scale,
            warm_start,
            cold_fallback: true,
            friction: self.friction.clone().unwrap_or_else(|| "pyramid".into()),
            mu: self.mu,
            preset: self.preset.clone().unwrap_or_else(|| "realtime".into()),
            phase_limits: false,
            viability: None,
            rescue: None,
            rescue_auto: false,
            deadline: self.deadline.unwrap_or(false),
            warm_max_iterations: None,
            monotone_retry: false,
            settings: match &self.settings {
                None => None,
                Some(Value::Object(m)) => Some(m.clone()),
                Some(other) => {
                    return Err(ApiError::bad_request(format!(
                        "settings: expected an object of solver settings (fields of SqpSettings), got {}",
                        lgrhp_terrain::file::kind_of(other)
                    )))
                }
            },
        };
        let mut config = config;
        if self.rescue.is_some_and(|k| k > 0) && !matches!(config.method, Method::LgRhp { .. }) {
            return Err(ApiError::bad_request(
                "rescue: only LG-RHP looks ahead and rescues (method long plans its own horizon)",
            ));
        }
        LgRhpVariant {
            authors: self.authors.unwrap_or(false),
            phase_limits: self.phase_limits,
            viability: match self.viability {
                Some(t) if !(t == 0.0 || terminal_viability_ok(t)) => {
                    return Err(ApiError::bad_request(format!(
                        "viability: {t} is not a time in (0, {MAX_TERMINAL_VIABILITY_S}] s (0: none)"
                    )))
                }
                v => v,
            },
            rescue: self.rescue,
        }
        .apply(&mut config);
        Ok(config)
    }
}

/// A run in progress.
pub struct Job {
    /// Stops the run within an SQP iteration (the cycle in progress is not recorded).
    pub cancel: lgrhp_sqp::Cancel,
    pub cycles_done: AtomicUsize,
    /// Status of the last cycle planned.
    pub last_status: Mutex<Option<CycleStatus>>,
}

/// The runs in progress, by id.
#[derive(Default)]
pub struct Jobs {
    map: Mutex<HashMap<i64, Arc<Job>>>,
}

impl Jobs {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<i64, Arc<Job>>> {
        self.map.lock().unwrap_or_else(|e| e.into_inner())
    }
    pub fn active(&self) -> usize {
        self.lock().len()
    }
    pub fn get(&self, id: i64) -> Option<Arc<Job>> {
        self.lock().get(&id).cloned()
    }
    pub fn cancel_all(&self) {
        for j in self.lock().values() {
            j.cancel.set();
        }
    }
    /// Waits until no run is in progress, at most `timeout`; whether none is left.
    pub async fn wait_idle(&self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while self.active() > 0 {
            if t0.elapsed() > timeout {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        true
    }
}

fn parse_stored(text: &Option<String>) -> Value {
    text.as_deref()
        .and_then(|t| serde_json::from_str(t).ok())
        .unwrap_or(Value::Null)
}

fn row_json(s: &AppState, row: &EpisodeRow) -> Value {
    let job = s.jobs.get(row.id);
    let done = job
        .as_ref()
        .map_or(row.cycles_done, |j| j.cycles_done.load(Ordering::Relaxed));
    let mut v = json!({
        "id": row.id,
        "status": row.status,
        "terrain_id": row.terrain_id,
        "terrain_name": row.terrain_name,
        "method": row.method,
        "config": parse_stored(&Some(row.config.clone())),
        "progress": {"cycles_done": done, "cycles_requested": row.cycles_requested},
        "summary": parse_stored(&row.summary),
        "error": row.error,
        "created_at": row.created_at,
        "updated_at": row.updated_at,
    });
    if let Some(j) = &job {
        let last = *j.last_status.lock().unwrap_or_else(|e| e.into_inner());
        v["progress"]["last_status"] = json!(last);
        v["cancel_requested"] = json!(j.cancel.is_set());
    }
    if row.record.is_some() {
        v["record"] = parse_stored(&row.record);
    }
    v
}

pub async fn create(
    State(s): State<AppState>,
    TextBody(text): TextBody,
) -> Result<Response, ApiError> {
    let spec: EpisodeSpec = parse_json("request body", &text)?;
    let p = spec.prepare(&s)?;
    let limit = s.limits.max_episodes;
    // reserve the slot and write the row under the lock, so that the limit holds under races
    let job = Arc::new(Job {
        cancel: lgrhp_sqp::Cancel::new(),
        cycles_done: AtomicUsize::new(0),
        last_status: Mutex::new(None),
    });
    let config_text = serde_json::to_string(&p.config).unwrap_or_default();
    let id = {
        let mut map = s.jobs.lock();
        if map.len() >= limit {
            return Err(ApiError::too_many(format!(
                "{} episodes are already running (limit {limit}); retry when one ends or cancel one",
                map.len()
            )));
        }
        let id = s.db.insert_episode(&NewEpisode {
            terrain_id: p.terrain_id,
            terrain_name: &p.file.name,
            method: &p.config.method.name(),
            config: &config_text,
            cycles_requested: p.config.cycles,
        })?;
        map.insert(id, job.clone());
        id
    };
    let mut episode = p.episode;
    episode.set_cancel(job.cancel.clone());
    tokio::spawn(run(s.clone(), id, job, episode));
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, format!("/api/episodes/{id}"))],
        Json(json!({"id": id, "status": "queued", "url": format!("/api/episodes/{id}")})),
    )
        .into_response())
}

/// Plans the episode cycle by cycle, then writes its end.
async fn run(s: AppState, id: i64, job: Arc<Job>, episode: Episode) {
    let mut ep = Some(episode);
    let mut error: Option<String> = None;
    let mut cancelled = false;
    let _ = s.db.episode_progress(id, "running", 0);
    loop {
        let Some(e) = ep.take() else { break };
        if e.is_done() {
            ep = Some(e);
            break;
        }
        if job.cancel.is_set() {
            cancelled = true;
            ep = Some(e);
            break;
        }
        let mut e = e;
        let out = s
            .pool
            .run(move || {
                let r = e.step().map(|c| c.map(|c| c.result.status));
                (e, r)
            })
            .await;
        match out {
            Ok((e, Ok(status))) => {
                let n = e.cycles().len();
                job.cycles_done.store(n, Ordering::Relaxed);
                *job.last_status.lock().unwrap_or_else(|p| p.into_inner()) = status;
                let _ = s.db.episode_progress(id, "running", n);
                ep = Some(e);
            }
            Ok((e, Err(err))) => {
                error = Some(err.to_string());
                ep = Some(e);
                break;
            }
            Err(err) => {
                error = Some(err.message);
                break;
            }
        }
    }
    let (status, done, summary, record) = match &ep {
        Some(e) => {
            let mut rec = e.record();
            // (the episode marks itself cancelled when the flag stopped a solve)
            rec.summary.cancelled |= cancelled;
            let cancelled = rec.summary.cancelled;
            let status = match (&error, cancelled) {
                (Some(_), _) => "error",
                (None, true) => "cancelled",
                (None, false) => "done",
            };
            (
                status,
                rec.cycles.len(),
                serde_json::to_string(&rec.summary).ok(),
                serde_json::to_string(&rec).ok(),
            )
        }
        None => ("error", job.cycles_done.load(Ordering::Relaxed), None, None),
    };
    let db_s = s.clone();
    let err = error.clone();
    let _ = tokio::task::spawn_blocking(move || {
        db_s.db.finish_episode(
            id,
            status,
            done,
            summary.as_deref(),
            record.as_deref(),
            err.as_deref(),
        )
    })
    .await;
    s.jobs.lock().remove(&id);
}

pub async fn list(State(s): State<AppState>) -> Result<Json<Value>, ApiError> {
    let rows = s.db.list_episodes()?;
    Ok(Json(
        json!({"episodes": rows.iter().map(|r| row_json(&s, r)).collect::<Vec<_>>()}),
    ))
}

/// Query of `GET /api/episodes/{id}`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GetQuery {
    /// Include the record (default true).
    pub record: Option<bool>,
}

pub async fn get(
    State(s): State<AppState>,
    IdPath(id): IdPath,
    query: Result<Query<GetQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::bad_request(format!("query: {}", e.body_text())))?;
    let row =
        s.db.episode(id, q.record.unwrap_or(true))?
            .ok_or_else(|| ApiError::not_found(format!("no episode with id {id}")))?;
    Ok(Json(row_json(&s, &row)))
}

pub async fn cancel(State(s): State<AppState>, IdPath(id): IdPath) -> Result<Response, ApiError> {
    match s.jobs.get(id) {
        Some(j) => {
            j.cancel.set();
            Ok((
                StatusCode::ACCEPTED,
                Json(json!({"id": id, "status": "cancelling"})),
            )
                .into_response())
        }
        None => match s.db.episode(id, false)? {
            Some(row) => Err(ApiError::conflict(format!(
                "episode {id} is not running (status {})",
                row.status
            ))),
            None => Err(ApiError::not_found(format!("no episode with id {id}"))),
        },
    }
}

pub async fn delete(State(s): State<AppState>, IdPath(id): IdPath) -> Result<StatusCode, ApiError> {
    if let Some(j) = s.jobs.get(id) {
        j.cancel.set();
    }
    if s.db.delete_episode(id)? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found(format!("no episode with id {id}")))
    }
}
