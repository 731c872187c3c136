//! End to end in headless Chromium (Debian's `chromium`, driven over the DevTools protocol): the
//! web UI loads, a person opens a session, clicks a patch in the top view and re-tilts it, steps
//! three cycles, and the plan, the cycle table and the time bars appear. Screenshots go to
//! `target/tmp/server-tests/`.
//!
//! Skipped (with a note) when no Chromium is installed; `LGRHP_CHROMIUM` names another binary.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::Message;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("LGRHP_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|b| std::env::split_paths(&path).map(move |d| d.join(b)))
        .find(|p| p.is_file())
}

struct Browser {
    child: Child,
    ws: Ws,
    next: u64,
    session: Option<String>,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Browser {
    async fn launch(bin: &Path, profile: &Path) -> Browser {
        let mut child = Command::new(bin)
            .args([
                "--headless=new",
                "--no-sandbox",
                // the viewer's flags (viewer/lgrhp_viewer/export.py): software WebGL asked for
                // explicitly, no GPU process, no background networking on a closed network
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--disable-gpu",
                "--disable-quic",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--hide-scrollbars",
                "--remote-debugging-port=0",
                "--window-size=1400,1100",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("chromium starts");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(i) = line.find("ws://") {
                    let _ = tx.send(line[i..].trim().to_string());
                }
            }
        });
        let url = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("DevTools listening on ws://...");
        let (ws, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .expect("DevTools connection");
        Browser {
            child,
            ws,
            next: 0,
            session: None,
        }
    }

    async fn call(&mut self, method: &str, params: Value) -> Value {
        self.next += 1;
        let id = self.next;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = &self.session {
            msg["sessionId"] = json!(s);
        }
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .await
            .unwrap();
        loop {
            let m = tokio::time::timeout(Duration::from_secs(120), self.ws.next())
                .await
                .expect("DevTools answers")
                .expect("open")
                .expect("frame");
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
    }

    /// Evaluates JavaScript in the page; its value.
    async fn eval(&mut self, js: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({"expression": js, "returnByValue": true, "awaitPromise": true}),
            )
            .await;
        assert!(r.get("exceptionDetails").is_none(), "{js}: {r}");
        r["result"]["value"].clone()
    }

    async fn wait_for(&mut self, js: &str, timeout: Duration) {
        let t0 = Instant::now();
        // the page may still be loading: an exception counts as "not yet"
        let guarded =
            format!("(() => {{ try {{ return ({js}); }} catch (e) {{ return false; }} }})()");
        while self.eval(&guarded).await != json!(true) {
            let errors = self
                .eval("(() => { const e = document.getElementById('errors'); return e ? e.innerText : '(page not loaded)'; })()")
                .await;
            assert!(
                t0.elapsed() < timeout,
                "waited for {js}; errors shown: {errors}"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    async fn click_at(&mut self, x: f64, y: f64) {
        for kind in ["mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1}),
            )
            .await;
        }
    }

    async fn click(&mut self, id: &str) {
        let r = self
            .eval(&format!(
                "(() => {{ const r = document.getElementById('{id}').getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; }})()"
            ))
            .await;
        self.click_at(r[0].as_f64().unwrap(), r[1].as_f64().unwrap())
            .await;
    }

    /// Presses "Open session" (with the settings the page shows) and waits for the session.
    async fn open_session(&mut self) {
        self.click("btnOpen").await;
        self.wait_for(
            "ui.session !== null && ui.terrain !== null",
            Duration::from_secs(60),
        )
        .await;
    }

    async fn screenshot(&mut self, name: &str) -> PathBuf {
        let r = self
            .call("Page.captureScreenshot", json!({"format": "png"}))
            .await;
        let png = base64_decode(r["data"].as_str().unwrap());
        assert_eq!(&png[1..4], b"PNG");
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("server-tests");
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, png).unwrap();
        p
    }
}

fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let bytes: Vec<u8> = s.bytes().filter(|c| *c != b'=' && *c != b'\n').collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, c) in chunk.iter().enumerate() {
            n |= u32::from(val(*c)) << (18 - 6 * i);
        }
        out.push((n >> 16) as u8);
        if chunk.len() > 2 {
            out.push((n >> 8) as u8);
        }
        if chunk.len() > 3 {
            out.push(n as u8);
        }
    }
    out
}

/// The server on an in-memory database and a headless Chromium on its page (1400 × 1100),
/// connected and listing the demo terrains, or
/// `None` (with a note) where no Chromium is installed and CI did not ask for one.
async fn open_ui(profile_name: &str) -> Option<(Browser, PathBuf)> {
    let Some(bin) = chromium() else {
        // CI installs Chromium and sets LGRHP_REQUIRE_CHROMIUM: there a missing browser fails
        assert!(
            std::env::var_os("LGRHP_REQUIRE_CHROMIUM").is_none(),
            "LGRHP_REQUIRE_CHROMIUM is set but no chromium was found"
        );
        eprintln!("skipped: no chromium found (apt-get install chromium, or set LGRHP_CHROMIUM)");
        return None;
    };
    let s = memory_state();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(lgrhp_server::serve(listener, s, std::future::pending()));

    let profile = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("chromium-{profile_name}-{}", std::process::id()));
    let mut b = Browser::launch(&bin, &profile).await;
    let t = b
        .call(
            "Target.createTarget",
            json!({"url": format!("http://{addr}/")}),
        )
        .await;
    let a = b
        .call(
            "Target.attachToTarget",
            json!({"targetId": t["targetId"], "flatten": true}),
        )
        .await;
    b.session = a["sessionId"].as_str().map(str::to_string);
    b.call("Page.enable", json!({})).await;
    b.call(
        "Emulation.setDeviceMetricsOverride",
        json!({"width": 1400, "height": 1100, "deviceScaleFactor": 1, "mobile": false}),
    )
    .await;
    // the page loads, connects and lists the demo terrains
    b.wait_for(
        "document.getElementById('conn').textContent === 'connected' && document.getElementById('terrainSel').options.length === 4",
        Duration::from_secs(60),
    )
    .await;
    Some((b, profile))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ui_edits_a_patch_and_steps_three_cycles() {
    let Some((mut b, profile)) = open_ui("profile").await else {
        return;
    };

    // LG-RHP is the UI's default method, with its fields shown and the long horizon's hidden
    let shown = b
        .eval("(() => [document.getElementById('method').value, !document.getElementById('orWrap').hidden, \
                 !document.getElementById('viaWrap').hidden, !document.getElementById('rescueWrap').hidden, \
                 document.getElementById('laWrap').hidden])()")
        .await;
    assert_eq!(
        shown,
        serde_json::json!(["lg-rhp", true, true, true, true]),
        "{shown}"
    );
    // open a session on the flat demo terrain with it (quick cycles even in debug builds)
    b.eval("(() => { document.getElementById('preset').value = 'data'; document.getElementById('terrainSel').value = '1'; return true; })()").await;
    b.open_session().await;
    // lgrhp's LG-RHP by default: both check boxes on, and the session has the server's defaults
    let cfg = b
        .eval("(() => ({ boxes: [document.getElementById('viability').checked, document.getElementById('rescue').checked], \
                 viability: ui.config.viability, phase_limits: ui.config.phase_limits, rescue_auto: ui.config.rescue_auto }))()")
        .await;
    assert_eq!(
        cfg,
        serde_json::json!({"boxes": [true, true], "viability": 0.28, "phase_limits": true, "rescue_auto": true}),
        "{cfg}"
    );

    // click patch 4 in the top view, then tilt it by 8 degrees about x
    let at = b
        .eval(
            "(() => { const p = ui.terrain.patches[4]; const cx = (p[0][0] + p[2][0]) / 2, cy = (p[0][1] + p[2][1]) / 2; \
              const r = document.getElementById('top').getBoundingClientRect(); \
              return [r.left + topXf.X(cx) / devicePixelRatio, r.top + topXf.Y(cy) / devicePixelRatio]; })()",
        )
        .await;
    b.click_at(at[0].as_f64().unwrap(), at[1].as_f64().unwrap())
        .await;
    b.wait_for("ui.selected === 4", Duration::from_secs(10))
        .await;
    b.eval("(() => { document.getElementById('tiltKind').value = 'X_positive'; document.getElementById('tiltDeg').value = '8'; return true; })()").await;
    b.click("btnTilt").await;
    b.wait_for(
        "Math.abs(slope(ui.terrain.patches[4]) * 180 / Math.PI - 8) < 1e-6",
        Duration::from_secs(30),
    )
    .await;
    b.screenshot("ui-edited.png").await;

    // step three cycles
    for k in 1..=3 {
        b.click("btnStep").await;
        b.wait_for(
            &format!("ui.cycles.length === {k} && !ui.state.stepping"),
            Duration::from_secs(300),
        )
        .await;
    }
    let summary = b
        .eval(
            "(() => ({ cycles: ui.cycles.length, converged: ui.cycles.every((c) => c.converged), \
               knots: ui.cycles[2].plan.knots.length, rows: document.getElementById('cycleTable').tBodies[0].rows.length, \
               errors: document.getElementById('errors').children.length, \
               bars: (() => { const c = document.getElementById('bars'); const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
                      let n = 0; for (let i = 0; i < d.length; i += 4) { if ((d[i] === 0x9d && d[i + 1] === 0xb7) || (d[i] === 0x43 && d[i + 1] === 0xa0) || (d[i] === 0xe5 && d[i + 1] === 0x39)) n++; } return n; })(), \
               path: (() => { const c = document.getElementById('top'); const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
                      let n = 0; for (let i = 0; i < d.length; i += 4) { if (d[i] === 0x2a && d[i + 1] === 0x6f && d[i + 2] === 0xdb) n++; } return n; })() }))()",
        )
        .await;
    let shot = b.screenshot("ui-three-cycles.png").await;
    assert_eq!(summary["cycles"], 3, "{summary}");
    assert_eq!(summary["converged"], true, "{summary}");
    assert_eq!(summary["knots"], 25, "{summary}");
    assert_eq!(summary["rows"], 3, "{summary}");
    assert_eq!(summary["errors"], 0, "{summary}");
    assert!(
        summary["bars"].as_u64().unwrap() > 100,
        "no time bars drawn: {summary}"
    );
    assert!(
        summary["path"].as_u64().unwrap() > 20,
        "no CoM path drawn: {summary}"
    );
    eprintln!("screenshots: {}", shot.display());

    // an error from the server is shown to the person: tilt a stepped-on patch
    b.eval("(() => { ui.selected = 0; document.getElementById('tiltDeg').value = '5'; return true; })()")
        .await;
    b.click("btnTilt").await;
    b.wait_for(
        "document.getElementById('errors').innerText.includes('already planned')",
        Duration::from_secs(30),
    )
    .await;
    let _ = std::fs::remove_dir_all(&profile);
}

/// The picture of the README and docs/server.md: the large-slope demo walked by lgrhp's LG-RHP
/// (the default: shipped oracle, viability and phase limits, look-ahead rescue), all 8 cycles in
/// one Run, in a release build.
/// Not part of the test run (it takes a minute and only makes the picture); checks that the walk
/// got over the slope before writing it.
///
///     cargo test --release -p lgrhp-server --test browser -- --ignored docs_picture
///
/// writes `target/tmp/server-tests/ui-large-slope.png` (copied to docs/server-ui.png).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "makes the docs picture: cargo test --release -p lgrhp-server --test browser -- --ignored docs_picture"]
async fn docs_picture_of_a_walk_over_the_large_slope() {
    let Some((mut b, profile)) = open_ui("picture").await else {
        return;
    };
    b.eval(
        "(() => { const m = document.getElementById('method'); m.value = 'lg-rhp'; m.onchange(); \
           document.getElementById('viability').checked = true; document.getElementById('cycles').value = '8'; \
           const sel = document.getElementById('terrainSel'); \
           sel.value = [...sel.options].find((o) => o.text.includes('large-slope-seed-7')).value; \
           document.getElementById('runN').value = '8'; return true; })()",
    )
    .await;
    b.open_session().await;
    b.click("btnRun").await;
    b.wait_for(
        "ui.cycles.length === 8 && !ui.running",
        Duration::from_secs(600),
    )
    .await;
    let converged = b.eval("ui.cycles.every((c) => c.converged)").await;
    assert_eq!(converged, true, "the walk did not get over the slope");
    let shot = b.screenshot("ui-large-slope.png").await;
    eprintln!("picture: {}", shot.display());
    let _ = std::fs::remove_dir_all(&profile);
}
