//! The WebSocket endpoint `/ws` and protocol version 1 (schema:
//! `docs/protocol/ws-protocol.schema.json`, prose: `docs/server.md`).
//!
//! Every message is a JSON object with `"v": 1` and a `"type"`. A client creates a session on a
//! terrain (or joins one by id), then edits, resets, steps, runs and stops it; every change is
//! broadcast to all the session's clients as numbered (`seq`) messages. A request may carry a
//! `"req"` value, echoed in the messages it causes. Bad requests are answered with an `error`
//! message (`code` as the HTTP status it would be) and the connection stays open.
//!
//! [`connection`] runs one client over a stream of incoming texts and a channel of outgoing ones,
//! so the protocol is tested without a socket.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use futures_util::{SinkExt, Stream, StreamExt};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::{json, Map, Value};
use tokio::sync::{mpsc, Notify};

use crate::edit::Edit;
use crate::episodes::EpisodeSpec;
use crate::session::{impossible_steps, spec_with_terrain, Client, Session, CLIENT_QUEUE};
use crate::{ApiError, AppState, PROTOCOL_VERSION};

static NEXT_CONN: AtomicU64 = AtomicU64::new(1);

/// What a client sent.
#[derive(Clone, Debug, PartialEq)]
pub enum Incoming {
    Text(String),
    /// A binary frame (not part of the protocol: answered with an error).
    Binary,
}

struct ConnGuard(AppState);

impl Drop for ConnGuard {
    fn drop(&mut self) {
        self.0.connections.fetch_sub(1, Ordering::Relaxed);
    }
}

pub async fn upgrade(
    State(s): State<AppState>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Response {
    let ws = match ws {
        Ok(ws) => ws,
        Err(e) => {
            return ApiError::new(
                e.status(),
                format!("/ws is a WebSocket endpoint: {}", e.body_text()),
            )
            .into_response()
        }
    };
    let n = s.connections.fetch_add(1, Ordering::Relaxed);
    if n >= s.limits.max_connections {
        s.connections.fetch_sub(1, Ordering::Relaxed);
        return ApiError::too_many(format!(
            "{n} WebSocket connections are open (limit {}); retry later",
            s.limits.max_connections
        ))
        .into_response();
    }
    let guard = ConnGuard(s.clone());
    ws.max_message_size(s.limits.max_body_bytes)
        .on_upgrade(move |socket| async move {
            handle_socket(s, socket).await;
            drop(guard);
        })
}

async fn handle_socket(s: AppState, socket: WebSocket) {
    let (mut sink, stream) = socket.split();
    let (tx, mut rx) = mpsc::channel::<Arc<str>>(CLIENT_QUEUE);
    let writer = tokio::spawn(async move {
        while let Some(m) = rx.recv().await {
            if sink
                .send(Message::Text(m.to_string().into()))
                .await
                .is_err()
            {
                break;
            }
        }
        let _ = sink.close().await;
    });
    let incoming = stream
        .take_while(|m| std::future::ready(matches!(m, Ok(m) if !matches!(m, Message::Close(_)))))
        .filter_map(|m| {
            std::future::ready(match m {
                Ok(Message::Text(t)) => Some(Incoming::Text(t.to_string())),
                Ok(Message::Binary(_)) => Some(Incoming::Binary),
                _ => None,
            })
        });
    connection(s, Box::pin(incoming), tx, Arc::new(Notify::new())).await;
    let _ = writer.await;
}

fn send(tx: &mpsc::Sender<Arc<str>>, v: Value) {
    let _ = tx.try_send(Arc::from(v.to_string()));
}

fn error_msg(e: &ApiError, request: &str, req: &Value) -> Value {
    json!({
        "v": PROTOCOL_VERSION, "type": "error", "req": req, "request": request,
        "code": e.status.as_u16(), "message": e.public_message(),
    })
}

/// The fields of a request besides `v`, `type` and `req`, as `T` (unknown fields are errors).
fn body<T: DeserializeOwned>(kind: &str, rest: Map<String, Value>) -> Result<T, ApiError> {
    serde_json::from_value(Value::Object(rest))
        .map_err(|e| ApiError::bad_request(format!("{kind}: {e}")))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JoinBody {
    session: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EditBody {
    edit: Edit,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RunBody {
    cycles: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Empty {}

struct Conn {
    id: u64,
    client: Client,
    session: Option<Arc<Session>>,
}

impl Conn {
    fn leave(&mut self, s: &AppState) {
        if let Some(sess) = self.session.take() {
            if sess.leave(self.id) {
                s.sessions.remove_if_empty(s, &sess.id);
            }
        }
    }

    fn session(&self) -> Result<Arc<Session>, ApiError> {
        self.session
            .clone()
            .ok_or_else(|| ApiError::conflict("not in a session: send create or join first"))
    }
}

/// Handles one request; the replies go out through the client's channel or the session's
/// broadcast.
async fn handle(
    s: &AppState,
    conn: &mut Conn,
    text: &str,
) -> Result<(), (ApiError, String, Value)> {
    let fail = |e: ApiError, kind: &str, req: &Value| (e, kind.to_string(), req.clone());
    let v: Value = serde_json::from_str(text).map_err(|e| {
        fail(
            ApiError::bad_request(format!("invalid JSON: {e}{}", crate::error::nan_hint(text))),
            "",
            &Value::Null,
        )
    })?;
    let Value::Object(mut m) = v else {
        return Err(fail(
            ApiError::bad_request("a message must be a JSON object"),
            "",
            &Value::Null,
        ));
    };
    let req = m.remove("req").unwrap_or(Value::Null);
    let kind = match m.remove("type") {
        Some(Value::String(t)) => t,
        Some(_) => {
            return Err(fail(
                ApiError::bad_request("type: must be a string"),
                "",
                &req,
            ))
        }
        None => return Err(fail(ApiError::bad_request("type: missing"), "", &req)),
    };
    match m.remove("v") {
        Some(v) if v == json!(PROTOCOL_VERSION) => {}
        Some(v) => {
            return Err(fail(
                ApiError::bad_request(format!(
                "v: protocol version {v} is not supported (this server speaks {PROTOCOL_VERSION})"
            )),
                &kind,
                &req,
            ))
        }
        None => {
            return Err(fail(
                ApiError::bad_request(format!(
                    "v: missing (the protocol version, {PROTOCOL_VERSION})"
                )),
                &kind,
                &req,
            ))
        }
    }
    let k = kind.as_str();
    let r = async {
        match k {
            "ping" => {
                body::<Empty>(k, m)?;
                send(&conn.client.tx, json!({"v": PROTOCOL_VERSION, "type": "pong", "req": req}));
            }
            "create" => {
                let spec: EpisodeSpec = body(k, m)?;
                // an LP per step: on a blocking thread, not the runtime's nor under a lock
                let s2 = s.clone();
                let (p, impossible) = crate::blocking(&s.checks, move || {
                    let p = spec.prepare(&s2)?;
                    let impossible = impossible_steps(&p.file);
                    Ok::<_, ApiError>((p, impossible))
                })
                .await??;
                let sess = s.sessions.create(s, p, impossible)?;
                conn.leave(s);
                sess.join(conn.id, conn.client.clone(), "created", &req);
                conn.session = Some(sess);
            }
            "join" => {
                let b: JoinBody = body(k, m)?;
                let sess = s.sessions.get(&b.session).ok_or_else(|| {
                    ApiError::not_found(format!("session: no session `{}`", b.session))
                })?;
                if conn.session.as_ref().is_some_and(|c| c.id == sess.id) {
                    return Err(ApiError::conflict(format!("already in session {}", sess.id)));
                }
                conn.leave(s);
                sess.join(conn.id, conn.client.clone(), "joined", &req);
                conn.session = Some(sess);
            }
            "leave" => {
                body::<Empty>(k, m)?;
                conn.session()?;
                conn.leave(s);
                send(&conn.client.tx, json!({"v": PROTOCOL_VERSION, "type": "ack", "req": req, "request": k}));
            }
            "edit" => {
                let b: EditBody = body(k, m)?;
                conn.session()?.edit(s, &b.edit, &req).await?;
            }
            "reset" => {
                let sess = conn.session()?;
                let prepared = if m.is_empty() {
                    None
                } else {
                    let spec: EpisodeSpec = body(k, m)?;
                    let keep = spec.terrain.is_none() && spec.terrain_id.is_none();
                    let (file, id) = sess.terrain();
                    let s2 = s.clone();
                    let (mut p, impossible) = crate::blocking(&s.checks, move || {
                        let p = spec_with_terrain(spec, &file).prepare(&s2)?;
                        let impossible = impossible_steps(&p.file);
                        Ok::<_, ApiError>((p, impossible))
                    })
                    .await??;
                    if keep {
                        p.terrain_id = id;
                    }
                    Some((p, impossible))
                };
                sess.reset(s, prepared, &req)?;
            }
            "step" => {
                body::<Empty>(k, m)?;
                let sess = conn.session()?;
                // planned in its own task: this connection keeps reading (stop, edits, ping)
                let (s2, req2, tx) = (s.clone(), req.clone(), conn.client.tx.clone());
                tokio::spawn(async move {
                    if let Err(e) = sess.step(&s2, &req2, false).await {
                        send(&tx, error_msg(&e, "step", &req2));
                    }
                });
            }
            "run" => {
                let b: RunBody = body(k, m)?;
                conn.session()?.start_run(s, b.cycles, conn.id, &req)?;
            }
            "stop" => {
                body::<Empty>(k, m)?;
                conn.session()?.stop()?;
                send(&conn.client.tx, json!({"v": PROTOCOL_VERSION, "type": "ack", "req": req, "request": k}));
            }
            other => {
                return Err(ApiError::bad_request(format!(
                    "type: unknown message type `{other}` (create, join, leave, edit, reset, step, run, stop, ping)"
                )))
            }
        }
        Ok::<(), ApiError>(())
    }
    .await;
    r.map_err(|e| fail(e, &kind, &req))
}

/// One client: reads requests from `incoming` until it ends (the client left), the session
/// drops the client as too slow (`close`) or the server shuts down; writes to `tx`.
pub async fn connection<S>(
    s: AppState,
    mut incoming: S,
    tx: mpsc::Sender<Arc<str>>,
    close: Arc<Notify>,
) where
    S: Stream<Item = Incoming> + Unpin,
{
    let mut conn = Conn {
        id: NEXT_CONN.fetch_add(1, Ordering::Relaxed),
        client: Client {
            tx: tx.clone(),
            close: close.clone(),
        },
        session: None,
    };
    let mut shutdown = s.shutdown.subscribe();
    send(
        &tx,
        json!({"v": PROTOCOL_VERSION, "type": "hello", "server": "lgrhp", "version": env!("CARGO_PKG_VERSION"),
               "protocol": PROTOCOL_VERSION, "limits": s.limits}),
    );
    if *shutdown.borrow() {
        return;
    }
    loop {
        tokio::select! {
            m = incoming.next() => match m {
                None => break,
                Some(Incoming::Binary) => send(&tx, error_msg(
                    &ApiError::bad_request("binary messages are not part of the protocol: send JSON text"),
                    "", &Value::Null)),
                Some(Incoming::Text(t)) => {
                    if let Err((e, kind, req)) = handle(&s, &mut conn, &t).await {
                        send(&tx, error_msg(&e, &kind, &req));
                    }
                }
            },
            _ = close.notified() => {
                send(&tx, error_msg(&ApiError::too_many("too slow: messages were piling up, the connection is closed"), "", &Value::Null));
                break;
            }
            _ = shutdown.changed() => break,
        }
    }
    conn.leave(&s);
}
