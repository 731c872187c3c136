//! Drives a session of a running `lgrhp serve` over the WebSocket protocol: creates a session,
//! tilts a patch, steps some cycles, prints each, then keeps the session open so that a browser
//! (`http://HOST/?session=ID`) or another viewer can join it.
//!
//! ```sh
//! cargo run --release -p lgrhp-server --example drive -- ws://127.0.0.1:8080/ws [TERRAIN_ID] [STEPS] [HOLD_S]
//! ```

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::Message;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn send(ws: &mut Ws, v: Value) -> Result<(), String> {
    ws.send(Message::Text(v.to_string().into()))
        .await
        .map_err(|e| e.to_string())
}

#[tokio::main]
async fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let url = args
        .first()
        .cloned()
        .unwrap_or_else(|| "ws://127.0.0.1:8080/ws".into());
    let arg = |i: usize, d: u64| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(d);
    let (terrain, steps, hold) = (arg(1, 1), arg(2, 3), arg(3, 60));
    let (mut ws, _) = tokio_tungstenite::connect_async(url.as_str())
        .await
        .map_err(|e| format!("{url}: {e}"))?;
    send(
        &mut ws,
        json!({"v": 1, "type": "create", "terrain_id": terrain, "method": "lg-rhp", "cycles": steps.max(1) + 2}),
    )
    .await?;
    let mut stepped = 0;
    while let Some(m) = ws.next().await {
        let Ok(Message::Text(t)) = m else { continue };
        let v: Value = serde_json::from_str(t.as_str()).map_err(|e| e.to_string())?;
        match v["type"].as_str() {
            Some("session") => {
                println!("session {} on {}", v["session"], v["terrain"]["name"]);
                send(
                    &mut ws,
                    json!({"v": 1, "type": "edit", "edit": {"op": "tilt", "patch": 4, "kind": "Y_negative", "angle": 0.15}}),
                )
                .await?;
                send(&mut ws, json!({"v": 1, "type": "run", "cycles": steps})).await?;
            }
            Some("cycle") => {
                let c = &v["cycle"];
                stepped += 1;
                println!(
                    "cycle {}: {} in {:.3} s, budget {}, online {}",
                    c["index"], c["status"], c["compute_s"], c["budget_s"], c["online"]
                );
            }
            Some("run_end") => {
                println!(
                    "run ended ({}), {stepped} cycles; holding the session for {hold} s",
                    v["reason"]
                );
                break;
            }
            Some("error") => return Err(format!("server: {}", v["message"])),
            _ => {}
        }
    }
    let deadline = tokio::time::sleep(Duration::from_secs(hold));
    tokio::pin!(deadline);
    loop {
        tokio::select! {
            _ = &mut deadline => break,
            m = ws.next() => if m.is_none() { break },
        }
    }
    Ok(())
}
