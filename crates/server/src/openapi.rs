//! The OpenAPI 3.1 document of the REST routes, served at `/api/openapi.json` (a test checks that
//! its paths and methods are exactly [`crate::routes`]).

use serde_json::{json, Value};

fn error_response(what: &str) -> Value {
    json!({"description": what, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}})
}

fn json_response(what: &str, schema: Value) -> Value {
    json!({"description": what, "content": {"application/json": {"schema": schema}}})
}

fn body(schema: Value) -> Value {
    json!({"required": true, "content": {"application/json": {"schema": schema}}})
}

fn id_param(what: &str) -> Value {
    json!([{"name": "id", "in": "path", "required": true, "description": what,
            "schema": {"type": "integer", "minimum": 1}}])
}

fn obj() -> Value {
    json!({"type": "object"})
}

/// The document.
pub fn document() -> Value {
    let terrain_ref = json!({"$ref": "#/components/schemas/TerrainFile"});
    let bad = error_response("bad input: the message names the field and what is wrong");
    let not_found = error_response("no such resource");
    let too_large = error_response("the body exceeds the server's limit");
    let busy = error_response("a limit on concurrent work is reached; retry later");
    let terrain_paths = json!({
        "get": {"summary": "A saved terrain: the terrain file with its `id`", "operationId": "getTerrain",
                "parameters": id_param("terrain id"),
                "responses": {"200": json_response("the terrain file plus `id`", json!({"allOf": [terrain_ref, {"type": "object", "properties": {"id": {"type": "integer"}}, "required": ["id"]}]})),
                              "404": not_found}},
        "put": {"summary": "Replace a saved terrain (validated; its name 1..=80 characters, not another terrain's)", "operationId": "updateTerrain",
                "parameters": id_param("terrain id"), "requestBody": body(terrain_ref.clone()),
                "responses": {"200": json_response("saved", json!({"$ref": "#/components/schemas/TerrainRef"})),
                              "400": bad, "404": not_found, "413": too_large}},
        "delete": {"summary": "Delete a saved terrain", "operationId": "deleteTerrain",
                   "parameters": id_param("terrain id"),
                   "responses": {"204": {"description": "deleted"}, "404": not_found}},
    });
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "lgrhp interactive planner",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "REST API of `lgrhp serve`. Every error is `{\"error\": \"...\"}` with a 4xx for bad input. With a token configured, every route needs `Authorization: Bearer TOKEN` (or `?token=TOKEN`, URL-encoded). On every route: 403 for an `Origin` that is not the server's own nor allowed (`--allow-origin`), 415 for a body that is not `Content-Type: application/json`, 408 for a body not received in time; a 5xx body says only that the details are in the server's log under the response's `x-request-id`. The WebSocket protocol of `/ws` is described by the JSON Schema at `/api/protocol/schema`."
        },
        "components": {
            "securitySchemes": {"token": {"type": "http", "scheme": "bearer"}},
            "schemas": {
                "Error": {"type": "object", "properties": {"error": {"type": "string"}}, "required": ["error"]},
                "TerrainFile": {"description": "A terrain file: schemas/terrain.schema.json of the repository (draft 2020-12)", "type": "object",
                                "required": ["name", "start", "patches", "goal"]},
                "TerrainRef": {"type": "object", "properties": {"id": {"type": "integer"}, "name": {"type": "string"}, "patches": {"type": "integer"}}, "required": ["id", "name"]},
                "CycleProblem": {"description": "One cycle problem in the `lgrhp solve` format (README: Solve a cycle)", "type": "object",
                                 "required": ["left_patch", "right_patch", "horizon", "state", "feet", "swing"]},
                "CycleResult": {"description": "The result in the `lgrhp solve` format", "type": "object",
                                "required": ["status", "objective", "iterations", "solve_ms", "plan"]},
                "EpisodeRequest": {"type": "object", "properties": {
                    "terrain_id": {"type": "integer"}, "terrain": {"$ref": "#/components/schemas/TerrainFile"},
                    "method": {"oneOf": [{"type": "string", "enum": ["long", "lg-rhp"]}, {"type": "object"}]},
                    "lookahead": {"type": "integer", "minimum": 1}, "oracle": {"type": "string"},
                    "slack": {"type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": 1},
                    "authors": {"type": "boolean", "description": "LG-RHP as the authors published it: no terminal viability, phase limits or rescue unless given (default false: lgrhp's LG-RHP, with all three)"},
                    "viability": {"type": "number", "minimum": 0, "maximum": 0.5, "description": "LG-RHP: terminal viability time (s), 0 for none (default 0.28; none with authors)"},
                    "phase_limits": {"type": "boolean", "description": "LG-RHP: keep the long horizon's phase limits (default true; false with authors)"},
                    "cycles": {"type": "integer", "minimum": 1}, "budget_scale": {"type": "number", "exclusiveMinimum": 0},
                    "warm_start": {"type": "string", "enum": ["two-back", "shift", "guided", "cold"]},
                    "friction": {"type": "string", "enum": ["pyramid", "inscribed", "cone"]},
                    "mu": {"type": "number", "exclusiveMinimum": 0, "maximum": 1, "description": "friction coefficient to plan with (default 0.3; below it, a safety margin)"},
                    "preset": {"type": "string", "enum": ["realtime", "offline", "data"]},
                    "rescue": {"type": "integer", "minimum": 0, "maximum": 4, "description": "LG-RHP: solve each next cycle (and, in the time a cycle leaves, the one after) ahead, and plan a cycle whose next one would fail with the long horizon of this many steps (2..4; 0 for none; default 3 on a terrain with a patch steeper than 15 degrees, else 2; none with authors)"},
                    "deadline": {"type": "boolean", "description": "stop a scored cycle's solver at the end of its budget with its best feasible plan (default false)"},
                    "settings": {"description": "solver settings over the preset (fields of SqpSettings, e.g. {\"max_iterations\": 50})", "type": "object"}}},
                "Episode": {"type": "object", "properties": {
                    "id": {"type": "integer"},
                    "status": {"type": "string", "enum": ["queued", "running", "done", "cancelled", "error", "interrupted"]},
                    "progress": {"type": "object", "properties": {"cycles_done": {"type": "integer"}, "cycles_requested": {"type": "integer"}}},
                    "summary": {"type": ["object", "null"]}, "record": {"type": ["object", "null"]},
                    "error": {"type": ["string", "null"]}}, "required": ["id", "status", "progress"]},
            }
        },
        "security": [{}, {"token": []}],
        "paths": {
            "/": {"get": {"summary": "The web UI (one HTML page, nothing external)", "operationId": "webUi",
                          "responses": {"200": {"description": "HTML", "content": {"text/html": {}}}}}},
            "/favicon.ico": {"get": {"summary": "The page's icon (SVG; no token needed)", "operationId": "favicon",
                                     "responses": {"200": {"description": "SVG", "content": {"image/svg+xml": {}}}}}},
            "/ws": {"get": {"summary": "WebSocket upgrade: protocol v1 (see /api/protocol/schema)", "operationId": "webSocket",
                            "responses": {"101": {"description": "switching protocols"}, "400": bad, "429": busy}}},
            "/api/health": {"get": {"summary": "Liveness, version, workers, limits and oracles", "operationId": "health",
                                    "responses": {"200": json_response("ok", obj())}}},
            "/api/openapi.json": {"get": {"summary": "This document", "operationId": "openapi",
                                          "responses": {"200": json_response("OpenAPI 3.1", obj())}}},
            "/api/protocol/schema": {"get": {"summary": "JSON Schema of the WebSocket protocol", "operationId": "protocolSchema",
                                             "responses": {"200": {"description": "JSON Schema (draft 2020-12)", "content": {"application/schema+json": {}}}}}},
            "/api/terrains": {
                "get": {"summary": "The saved terrains (id, name, patches, created_at, updated_at, demo: one of the shipped demo terrains)", "operationId": "listTerrains",
                        "responses": {"200": json_response("list", json!({"type": "object", "properties": {"terrains": {"type": "array", "items": {"type": "object", "properties": {
                            "id": {"type": "integer"}, "name": {"type": "string"}, "patches": {"type": "integer"},
                            "created_at": {"type": "integer"}, "updated_at": {"type": "integer"}, "demo": {"type": "boolean"}}}}}}))}},
                "post": {"summary": "Save a terrain file (validated; its name 1..=80 characters, not another terrain's: 400 otherwise); answers with its `id`", "operationId": "createTerrain",
                         "requestBody": body(terrain_ref.clone()),
                         "responses": {"201": json_response("created", json!({"$ref": "#/components/schemas/TerrainRef"})), "400": bad, "413": too_large}}
            },
            "/api/terrains/generate": {"post": {"summary": "Generate a terrain (kind, seed[, steps, name, save])", "operationId": "generateTerrain",
                "requestBody": body(json!({"type": "object", "required": ["kind"], "properties": {
                    "kind": {"type": "string", "enum": ["moderate", "large-slope", "flat"]},
                    "seed": {"type": "integer", "minimum": 0}, "steps": {"type": "integer", "minimum": 1},
                    "name": {"type": "string"}, "save": {"type": "boolean", "default": true}}})),
                "responses": {"201": json_response("saved: the terrain file plus `id`", terrain_ref.clone()),
                              "200": json_response("not saved (save: false): the terrain file", terrain_ref.clone()), "400": bad}}},
            "/api/terrains/{id}": terrain_paths,
            "/api/solve": {"post": {"summary": "Solve one planning cycle (the `lgrhp solve` formats)", "operationId": "solve",
                "parameters": [
                    {"name": "friction", "in": "query", "schema": {"type": "string", "enum": ["pyramid", "inscribed", "cone"]}},
                    {"name": "mu", "in": "query", "schema": {"type": "number", "exclusiveMinimum": 0, "maximum": 1}},
                    {"name": "preset", "in": "query", "schema": {"type": "string", "enum": ["realtime", "offline", "data"]}}],
                "requestBody": body(json!({"$ref": "#/components/schemas/CycleProblem"})),
                "responses": {"200": json_response("the result, whatever the solver's status", json!({"$ref": "#/components/schemas/CycleResult"})),
                              "400": bad, "413": too_large, "429": busy}}},
            "/api/episodes": {
                "get": {"summary": "Episode runs (without records)", "operationId": "listEpisodes",
                        "responses": {"200": json_response("list", json!({"type": "object", "properties": {"episodes": {"type": "array", "items": {"$ref": "#/components/schemas/Episode"}}}}))}},
                "post": {"summary": "Start an episode run in the background", "operationId": "createEpisode",
                         "requestBody": body(json!({"$ref": "#/components/schemas/EpisodeRequest"})),
                         "responses": {"202": json_response("accepted", json!({"type": "object", "properties": {"id": {"type": "integer"}, "status": {"type": "string"}, "url": {"type": "string"}}, "required": ["id"]})),
                                       "400": bad, "404": not_found, "413": too_large, "429": busy}}
            },
            "/api/episodes/{id}": {
                "get": {"summary": "Status, progress, summary and (once ended) the episode record", "operationId": "getEpisode",
                        "parameters": [id_param("episode id")[0].clone(), {"name": "record", "in": "query", "schema": {"type": "boolean", "default": true}}],
                        "responses": {"200": json_response("the run", json!({"$ref": "#/components/schemas/Episode"})), "404": not_found}},
                "delete": {"summary": "Cancel (if running) and delete a run", "operationId": "deleteEpisode",
                           "parameters": id_param("episode id"),
                           "responses": {"204": {"description": "deleted"}, "404": not_found}}
            },
            "/api/episodes/{id}/cancel": {"post": {"summary": "Stop a run: its solve in progress ends within an SQP iteration, that cycle unrecorded", "operationId": "cancelEpisode",
                "parameters": id_param("episode id"),
                "responses": {"202": json_response("cancelling", obj()), "404": not_found,
                              "409": error_response("the run is not running")}}},
        }
    })
}
