//! REST handlers: health, the documents, terrains and one-cycle solves (episodes are in
//! [`crate::episodes`]).

use std::str::FromStr;

use axum::extract::{FromRequestParts, Query, State};
use axum::http::request::Parts;
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::Json;
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, CycleSpec, FrictionModel, SolveOptions};
use lgrhp_sqp::SqpSettings;
use lgrhp_terrain::file::TerrainFile;
use lgrhp_terrain::GeneratorKind;
use serde::Deserialize;
use serde_json::{json, Value};

use crate::error::{parse_json, JsonBody, TextBody};
use crate::{ApiError, AppState, PROTOCOL_SCHEMA, PROTOCOL_VERSION};

/// The `{id}` of a path, a positive integer (a JSON 400 otherwise).
pub struct IdPath(pub i64);

impl<S: Send + Sync> FromRequestParts<S> for IdPath {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        let axum::extract::Path(raw) =
            axum::extract::Path::<String>::from_request_parts(parts, state)
                .await
                .map_err(|e| ApiError::bad_request(format!("path: {e}")))?;
        parse_id(&raw).map(IdPath)
    }
}

/// A positive id written in decimal digits only (no sign, space or leading `+`).
pub fn parse_id(raw: &str) -> Result<i64, ApiError> {
    let digits = !raw.is_empty() && raw.bytes().all(|b| b.is_ascii_digit());
    digits
        .then(|| raw.parse::<i64>().ok())
        .flatten()
        .filter(|id| *id > 0)
        .ok_or_else(|| {
            let shown: String = raw.chars().take(40).collect();
            ApiError::bad_request(format!(
                "id: `{shown}` is not a positive integer (decimal digits only, at most {})",
                i64::MAX
            ))
        })
}

pub async fn index() -> Html<String> {
    Html(crate::index_page())
}

/// The page's icon, an SVG (a green patch and a blue foot); served without a token.
pub const FAVICON_SVG: &str = concat!(
    r##"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 32 32">"##,
    r##"<path d="M2 26 L30 18 L30 24 L2 30 Z" fill="#6c6"/>"##,
    r##"<rect x="9" y="8" width="14" height="8" rx="3" fill="#2a6fdb"/></svg>"##
);

pub async fn favicon() -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CACHE_CONTROL, "max-age=86400"),
        ],
        FAVICON_SVG,
    )
        .into_response()
}

pub async fn health(State(s): State<AppState>) -> Json<Value> {
    Json(json!({
        "status": "ok",
        "version": env!("CARGO_PKG_VERSION"),
        "protocol": PROTOCOL_VERSION,
        "workers": s.pool.workers(),
        "busy_workers": s.pool.busy(),
        "waiting": s.pool.waiting(),
        "solves_waiting": s.pool.solves_waiting(),
        "episodes_active": s.jobs.active(),
        "sessions": s.sessions.len(),
        "oracles": s.oracles.names(),
        "limits": s.limits,
        "uptime_s": s.started.elapsed().as_secs_f64(),
    }))
}

pub async fn openapi_doc() -> Json<Value> {
    Json(crate::openapi::document())
}

pub async fn protocol_schema() -> Response {
    (
        [(header::CONTENT_TYPE, "application/schema+json")],
        PROTOCOL_SCHEMA,
    )
        .into_response()
}

/// Parses and validates a terrain file against the server's limits; 400 naming the field.
pub fn check_terrain(s: &AppState, text: &str) -> Result<TerrainFile, ApiError> {
    let file = TerrainFile::from_json(text).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let v: Value = serde_json::from_str(text).unwrap_or(Value::Null);
    crate::validate::terrain_fields(&v)?;
    validate_terrain(s, &file)?;
    Ok(file)
}

/// Validates a terrain file against the format and the server's patch limit.
pub fn validate_terrain(s: &AppState, file: &TerrainFile) -> Result<(), ApiError> {
    if file.patches.len() > s.limits.max_patches {
        return Err(ApiError::bad_request(format!(
            "patches: {} contact patches exceed this server's limit of {}",
            file.patches.len(),
            s.limits.max_patches
        )));
    }
    let t = file
        .validate()
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
    crate::validate::terrain_bounds(file, &t)
}

/// A terrain file as JSON with its `id` beside its fields.
pub fn terrain_with_id(id: i64, file: &TerrainFile) -> Value {
    let mut v = serde_json::to_value(file).unwrap_or(Value::Null);
    if let Value::Object(m) = &mut v {
        m.insert("id".into(), json!(id));
    }
    v
}

pub async fn list_terrains(State(s): State<AppState>) -> Result<Json<Value>, ApiError> {
    Ok(Json(json!({ "terrains": s.db.list_terrains()? })))
}

pub async fn get_terrain(
    State(s): State<AppState>,
    IdPath(id): IdPath,
) -> Result<Json<Value>, ApiError> {
    let file =
        s.db.terrain(id)?
            .ok_or_else(|| ApiError::not_found(format!("no terrain with id {id}")))?;
    Ok(Json(terrain_with_id(id, &file)))
}

pub async fn create_terrain(
    State(s): State<AppState>,
    TextBody(text): TextBody,
) -> Result<Response, ApiError> {
    let file = check_terrain(&s, &text)?;
    let id = s.db.insert_terrain(&file)?;
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, format!("/api/terrains/{id}"))],
        Json(json!({ "id": id, "name": file.name, "patches": file.patches.len() })),
    )
        .into_response())
}

pub async fn update_terrain(
    State(s): State<AppState>,
    IdPath(id): IdPath,
    TextBody(text): TextBody,
) -> Result<Json<Value>, ApiError> {
    let file = check_terrain(&s, &text)?;
    if !s.db.update_terrain(id, &file)? {
        return Err(ApiError::not_found(format!("no terrain with id {id}")));
    }
    Ok(Json(
        json!({ "id": id, "name": file.name, "patches": file.patches.len() }),
    ))
}

pub async fn delete_terrain(
    State(s): State<AppState>,
    IdPath(id): IdPath,
) -> Result<StatusCode, ApiError> {
    if s.db.delete_terrain(id)? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found(format!("no terrain with id {id}")))
    }
}

/// The body of `POST /api/terrains/generate`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerateRequest {
    /// `moderate`, `large-slope` or `flat`.
    pub kind: String,
    #[serde(default)]
    pub seed: u64,
    /// Contact patches (default: the generator's, 40 or 12).
    pub steps: Option<usize>,
    /// A name instead of the generator's (`moderate-seed-S`).
    pub name: Option<String>,
    /// Save it (default true); `false` only answers with the file.
    pub save: Option<bool>,
}

pub async fn generate_terrain(
    State(s): State<AppState>,
    JsonBody(req): JsonBody<GenerateRequest>,
) -> Result<Response, ApiError> {
    let kind = GeneratorKind::from_str(&req.kind)
        .map_err(|e| ApiError::bad_request(format!("kind: {e}")))?;
    let steps = req.steps.unwrap_or(kind.default_steps());
    if steps < kind.min_steps() || steps > s.limits.max_patches {
        return Err(ApiError::bad_request(format!(
            "steps: {steps} is outside {}..={} for a {kind} terrain",
            kind.min_steps(),
            s.limits.max_patches
        )));
    }
    let mut file = lgrhp_terrain::generate_file(kind, req.seed, steps);
    if let Some(n) = req.name {
        file.name = n;
    }
    crate::db::check_name(&file.name)?;
    validate_terrain(&s, &file)?;
    if req.save == Some(false) {
        return Ok(Json(serde_json::to_value(&file).unwrap_or(Value::Null)).into_response());
    }
    let id = s.db.insert_terrain(&file)?;
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, format!("/api/terrains/{id}"))],
        Json(terrain_with_id(id, &file)),
    )
        .into_response())
}

/// Query of `POST /api/solve`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveQuery {
    /// `pyramid` (default, the authors' outer pyramid), `inscribed` or `cone`.
    pub friction: Option<String>,
    /// `realtime` (default), `offline` or `data`.
    pub preset: Option<String>,
    /// The friction coefficient to plan with, in (0, 1] (default 0.3).
    pub mu: Option<f64>,
}

/// Solver options of a query, checked.
pub fn solve_options(
    friction: Option<&str>,
    preset: Option<&str>,
    mu: Option<f64>,
) -> Result<SolveOptions, ApiError> {
    if let Some(m) = mu {
        if !(m.is_finite() && m > 0.0 && m <= 1.0) {
            return Err(ApiError::bad_request(format!(
                "mu: {m} is not a friction coefficient in (0, 1]"
            )));
        }
    }
    let friction = match friction {
        None => FrictionModel::Pyramid,
        Some(f) => FrictionModel::from_str(f)
            .map_err(|e| ApiError::bad_request(format!("friction: {e}")))?,
    };
    let preset = preset.unwrap_or("realtime");
    let settings = SqpSettings::preset(preset).ok_or_else(|| {
        ApiError::bad_request(format!(
            "preset: unknown solver preset `{preset}` (realtime, offline or data)"
        ))
    })?;
    Ok(SolveOptions {
        friction,
        settings,
        exact_hessian: false,
        cancel: None,
        mu,
    })
}

pub async fn solve(
    State(s): State<AppState>,
    query: Result<Query<SolveQuery>, axum::extract::rejection::QueryRejection>,
    TextBody(text): TextBody,
) -> Result<Json<Value>, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::bad_request(format!("query: {}", e.body_text())))?;
    let mut opts = solve_options(q.friction.as_deref(), q.preset.as_deref(), q.mu)?;
    opts.cancel = Some(s.stopping.clone());
    let problem: CycleProblemJson = parse_json("problem", &text)?;
    let raw: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
    crate::validate::problem_fields(&raw).map_err(|e| e.prefixed("problem"))?;
    crate::validate::problem_bounds(&problem).map_err(|e| e.prefixed("problem"))?;
    if problem.horizon.len() > s.limits.max_lookahead {
        return Err(ApiError::bad_request(format!(
            "horizon: {} steps exceed this server's limit of {}",
            problem.horizon.len(),
            s.limits.max_lookahead
        )));
    }
    // bad input is a 400 before any worker is taken
    CycleSpec::from_json(&problem).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let limit = s.limits.max_queued_solves;
    let sol = s
        .pool
        .try_run(limit, move || solve_problem(&problem, &opts))
        .await?
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
    Ok(Json(serde_json::to_value(&sol.result).map_err(|e| {
        ApiError::internal(format!("cannot write the result: {e}"))
    })?))
}
