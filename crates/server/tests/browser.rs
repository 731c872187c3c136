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

    /// Clicks element `id` from the page's script (`element.click()`: no coordinates needed).
    async fn press(&mut self, id: &str) {
        let ok = self
            .eval(&format!(
                "(() => {{ const e = document.getElementById('{id}'); if (!e) return false; e.click(); return true; }})()"
            ))
            .await;
        assert_eq!(ok, json!(true), "no element #{id}");
    }

    /// Sets the value of inputs and selects by id.
    async fn set(&mut self, fields: &[(&str, &str)]) {
        let js: String = fields
            .iter()
            .map(|(id, v)| format!("document.getElementById('{id}').value = {};", json!(v)))
            .collect();
        self.eval(&format!("(() => {{ {js} return true; }})()"))
            .await;
    }

    /// Opens `url` in a new tab (1400 × 1100) and makes it the tab the calls go to; the tab
    /// the calls went to before.
    async fn open_tab(&mut self, url: &str) -> Option<String> {
        let before = self.session.take();
        let t = self.call("Target.createTarget", json!({"url": url})).await;
        let a = self
            .call(
                "Target.attachToTarget",
                json!({"targetId": t["targetId"], "flatten": true}),
            )
            .await;
        self.session = a["sessionId"].as_str().map(str::to_string);
        self.call("Page.enable", json!({})).await;
        self.call(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": 1400, "height": 1100, "deviceScaleFactor": 1, "mobile": false}),
        )
        .await;
        before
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
    b.open_tab(&format!("http://{addr}/")).await;
    wait_loaded(&mut b).await;
    Some((b, profile))
}

/// Waits until the page has loaded, connected and listed the demo terrains.
async fn wait_loaded(b: &mut Browser) {
    b.wait_for(
        "document.getElementById('conn').textContent === 'connected' && document.getElementById('terrainSel').options.length >= 4",
        Duration::from_secs(60),
    )
    .await;
}

/// Records, in the page, every promise rejection nobody handled (`window.__rejections`), and
/// answers `confirm` with `window.__confirmAnswer` (recording the questions in `__confirms`).
const PAGE_PROBES: &str = "(() => { window.__rejections = []; \
    addEventListener('unhandledrejection', (e) => __rejections.push(String(e.reason && e.reason.message || e.reason))); \
    window.__confirms = []; window.__confirmAnswer = false; \
    window.confirm = (m) => { __confirms.push(m); return __confirmAnswer; }; return true; })()";

/// The slope of patch `k` of the session's terrain, in degrees.
fn slope_js(k: usize) -> String {
    format!("slope(ui.terrain.patches[{k}]) * 180 / Math.PI")
}

/// Selects patch `k` and re-tilts it about x by `deg` degrees (through the patch editor), and
/// waits for the edit to come back.
async fn tilt(b: &mut Browser, k: usize, deg: f64) {
    b.eval(&format!(
        "(() => {{ ui.selected = {k}; updatePatchEditor(); draw(); return true; }})()"
    ))
    .await;
    b.set(&[("tiltKind", "X_positive"), ("tiltDeg", &deg.to_string())])
        .await;
    b.press("btnTilt").await;
    b.wait_for(
        &format!("Math.abs({} - {deg}) < 1e-6", slope_js(k)),
        Duration::from_secs(30),
    )
    .await;
}

/// The text of the page's error boxes.
async fn errors(b: &mut Browser) -> String {
    b.eval("document.getElementById('errors').innerText")
        .await
        .as_str()
        .unwrap()
        .to_string()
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

/// Issue 33 item 11 and "Plus": LG-RHP's check boxes outlive a long-horizon session; a tab that
/// joins a session shows its settings; the session is in the URL, and a reload joins it again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ui_keeps_lg_rhp_settings_and_a_reload_rejoins_the_session() {
    let Some((mut b, profile)) = open_ui("settings").await else {
        return;
    };
    // tab A: lg-rhp without viability and phase limits, 7 cycles
    b.set(&[("terrainSel", "1"), ("preset", "data"), ("cycles", "7")])
        .await;
    b.eval("(() => { document.getElementById('viability').checked = false; return true; })()")
        .await;
    b.open_session().await;
    let cfg = b
        .eval("[ui.config.viability ?? null, ui.config.phase_limits ?? false, ui.config.rescue_auto, location.search]")
        .await;
    assert_eq!(cfg, json!([null, false, true, "?session=s1"]), "{cfg}");

    // tab B opens the page with ?session=s1 and shows the session's settings
    let origin = b.eval("location.origin").await;
    let tab_a = b
        .open_tab(&format!("{}/?session=s1", origin.as_str().unwrap()))
        .await;
    wait_loaded(&mut b).await;
    b.wait_for("ui.session === 's1'", Duration::from_secs(30))
        .await;
    let shown = b
        .eval("(() => { const v = (id) => document.getElementById(id); \
                 return [v('method').value, v('viability').checked, v('rescue').checked, v('cycles').value, \
                         v('preset').value, v('sessinfo').textContent]; })()")
        .await;
    assert_eq!(
        shown,
        json!([
            "lg-rhp",
            false,
            true,
            "7",
            "data",
            "session s1 · flat · lg-rhp (default, rescue)"
        ]),
        "{shown}"
    );

    // tab A: both boxes on, then a long-horizon session (reset) and back
    let tab_b = std::mem::replace(&mut b.session, tab_a);
    b.eval("(() => { document.getElementById('viability').checked = true; \
              const m = document.getElementById('method'); m.value = 'long'; m.onchange(); return true; })()")
        .await;
    b.set(&[("lookahead", "1")]).await;
    b.press("btnReset").await;
    b.wait_for("ui.config.method.kind === 'long'", Duration::from_secs(30))
        .await;
    let boxes = b
        .eval("[document.getElementById('viability').checked, document.getElementById('rescue').checked]")
        .await;
    assert_eq!(boxes, json!([true, true]), "a long session unchecked them");
    b.eval("(() => { const m = document.getElementById('method'); m.value = 'lg-rhp'; m.onchange(); return true; })()")
        .await;
    b.press("btnReset").await;
    b.wait_for(
        "ui.config.method.kind === 'lg-rhp' && ui.config.viability === 0.28 && ui.config.phase_limits === true && ui.config.rescue_auto === true",
        Duration::from_secs(30),
    )
    .await;
    // tab B follows the reset
    let tab_a = std::mem::replace(&mut b.session, tab_b);
    b.wait_for(
        "document.getElementById('method').value === 'lg-rhp' && document.getElementById('viability').checked && document.getElementById('sessinfo').textContent.includes('viability 0.28 s, phase limits')",
        Duration::from_secs(30),
    )
    .await;

    // tab A steps a cycle and reloads: it joins s1 again and finds the cycle
    b.session = tab_a;
    b.press("btnStep").await;
    b.wait_for(
        "ui.cycles.length === 1 && !ui.busy",
        Duration::from_secs(120),
    )
    .await;
    b.call("Page.reload", json!({})).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    wait_loaded(&mut b).await;
    b.wait_for(
        "ui.session === 's1' && ui.cycles.length === 1 && location.search === '?session=s1'",
        Duration::from_secs(30),
    )
    .await;
    assert_eq!(errors(&mut b).await, "");
    let _ = std::fs::remove_dir_all(&profile);
}

/// Issue 33 items 12, 14 and 16: "Save" writes the terrain shown (after "Save as new", the new
/// one) and asks before overwriting a demo terrain; "Undo edit" takes the last edits back;
/// names are limited and unique, a long one does not widen the page; a REST error is shown,
/// never an uncaught promise error; the icon is served.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ui_saves_the_terrain_shown_and_undoes_edits() {
    let Some((mut b, profile)) = open_ui("save").await else {
        return;
    };
    b.eval(PAGE_PROBES).await;
    b.set(&[("terrainSel", "1"), ("preset", "data")]).await;
    b.open_session().await;
    let before = |k: usize| format!("JSON.stringify(ui.terrain.patches[{k}])");
    let patch4 = b.eval(&before(4)).await;
    tilt(&mut b, 4, 8.0).await;

    // Save over demo terrain 1: asked first; "no" keeps the demo
    b.press("btnSave").await;
    b.wait_for("__confirms.length === 1", Duration::from_secs(10))
        .await;
    let q = b.eval("__confirms[0]").await;
    assert!(q.as_str().unwrap().contains("shipped demo"), "{q}");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let saved = "(async (id, k) => { const t = await (await fetch('/api/terrains/' + id)).json(); \
                 return Math.round(slope(t.patches[k]) * 180 / Math.PI * 1e6) / 1e6; })";
    assert_eq!(b.eval(&format!("{saved}(1, 4)")).await, json!(0));

    // Save as new, then Save writes the new terrain, without asking
    b.eval("(() => { window.prompt = () => 'flat edited in the UI'; return true; })()")
        .await;
    b.press("btnSaveAs").await;
    b.wait_for("ui.saveId === 5", Duration::from_secs(10)).await;
    let patch6 = b.eval(&before(6)).await;
    tilt(&mut b, 6, 5.0).await;
    b.press("btnSave").await;
    let t0 = Instant::now();
    while b.eval(&format!("{saved}(5, 6)")).await != json!(5) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "terrain 5 not saved"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    assert_eq!(b.eval("__confirms.length").await, json!(1));
    // the demo terrains are as shipped
    assert_eq!(b.eval(&format!("{saved}(1, 6)")).await, json!(0));
    let demos = b
        .eval("(async () => (await (await fetch('/api/terrains')).json()).terrains.filter((t) => t.demo).map((t) => [t.id, t.updated_at === t.created_at]))()")
        .await;
    assert_eq!(demos, json!([[1, true], [2, true], [3, true], [4, true]]));

    // Undo: the tilt of patch 6, then that of patch 4; then nothing is left to undo
    b.press("btnUndo").await;
    b.wait_for(
        &format!("{} === {}", before(6), json!(patch6.as_str().unwrap())),
        Duration::from_secs(30),
    )
    .await;
    b.press("btnUndo").await;
    b.wait_for(
        &format!("{} === {}", before(4), json!(patch4.as_str().unwrap())),
        Duration::from_secs(30),
    )
    .await;
    assert_eq!(
        b.eval("document.getElementById('btnUndo').disabled").await,
        json!(true)
    );

    // names: 81 characters refused, 80 kept inside the list's box; a name taken refused
    b.eval("(() => { window.prompt = () => 'W'.repeat(81); return true; })()")
        .await;
    b.press("btnSaveAs").await;
    b.wait_for(
        "document.getElementById('errors').innerText.includes(\"name: 81 characters exceed this server's limit of 80\")",
        Duration::from_secs(10),
    )
    .await;
    b.eval("(() => { window.prompt = () => 'W'.repeat(80); return true; })()")
        .await;
    b.press("btnSaveAs").await;
    b.wait_for(
        "ui.saveId === 6 && document.getElementById('terrainSel').options.length === 6",
        Duration::from_secs(10),
    )
    .await;
    let layout = b
        .eval("(() => { const r = (id) => document.getElementById(id).getBoundingClientRect(); \
                 return [r('terrainSel').right <= document.querySelector('aside').getBoundingClientRect().right + 0.5, \
                         document.documentElement.scrollWidth <= innerWidth, r('sessinfo').right <= innerWidth]; })()")
        .await;
    assert_eq!(layout, json!([true, true, true]), "the page overflows");
    b.eval("(() => { window.prompt = () => 'flat'; return true; })()")
        .await;
    b.press("btnSaveAs").await;
    b.wait_for(
        "document.getElementById('errors').innerText.includes('name: a terrain named `flat` exists already (id 1)')",
        Duration::from_secs(10),
    )
    .await;

    // no REST error above left an uncaught promise error; the icon is there
    assert_eq!(b.eval("__rejections").await, json!([]));
    let icon = b
        .eval("(async () => { const r = await fetch('/favicon.ico'); return [r.status, r.headers.get('content-type')]; })()")
        .await;
    assert_eq!(icon, json!([200, "image/svg+xml"]));
    let _ = std::fs::remove_dir_all(&profile);
}

/// Issue 33 items 13 and 15: a step shows its elapsed time with Step disabled, Stop shows
/// "stopping…"; an empty field is an error, not 0; no message repeats its prefix; the patch
/// editor empties when nothing is selected.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ui_shows_work_in_progress_and_refuses_empty_fields() {
    let Some((mut b, profile)) = open_ui("busy").await else {
        return;
    };
    b.eval(PAGE_PROBES).await;
    // an empty cycles field: an error, no session
    b.set(&[("terrainSel", "1"), ("preset", "data"), ("cycles", "")])
        .await;
    b.press("btnOpen").await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let e = errors(&mut b).await;
    assert!(
        e.contains("cycles: the field is empty: give a number"),
        "{e}"
    );
    assert!(!e.contains("outside"), "{e}");
    assert_eq!(b.eval("ui.session").await, Value::Null);
    b.set(&[("cycles", "10")]).await;
    b.open_session().await;

    // the patch editor: a patch shown, then nothing once a click misses every patch (behind
    // the first one)
    tilt(&mut b, 4, 8.0).await;
    let verts = b.eval("document.getElementById('verts').value").await;
    assert!(verts.as_str().unwrap().starts_with("[["), "{verts}");
    let off = b
        .eval("(() => { const r = document.getElementById('top').getBoundingClientRect(); \
                 const x = topXf.x0 + 0.05; \
                 if (ui.terrain.patches.some((p) => p.some((v) => v[0] <= x))) return null; \
                 return [r.left + topXf.X(x) / devicePixelRatio, r.top + topXf.Y(0) / devicePixelRatio]; })()")
        .await;
    b.click_at(off[0].as_f64().unwrap(), off[1].as_f64().unwrap())
        .await;
    b.wait_for("ui.selected === null", Duration::from_secs(10))
        .await;
    let editor = b
        .eval("[document.getElementById('patchIdx').textContent, document.getElementById('verts').value, document.getElementById('tiltDeg').value]")
        .await;
    assert_eq!(editor, json!(["(click one)", "", ""]));

    // an empty angle: an error, and the patch keeps its 8°
    b.eval("(() => { ui.selected = 4; updatePatchEditor(); document.getElementById('tiltDeg').value = ''; return true; })()")
        .await;
    b.press("btnTilt").await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let e = errors(&mut b).await;
    assert!(e.contains("angle°: the field is empty"), "{e}");
    let s4 = b.eval(&slope_js(4)).await.as_f64().unwrap();
    assert!((s4 - 8.0).abs() < 1e-6, "{s4}");
    // a server error quoting its request: the prefix once
    b.eval("(() => { send('edit', { edit: { op: 'spin', patch: 4 } }); return true; })()")
        .await;
    b.wait_for(
        "document.getElementById('errors').innerText.includes('edit: unknown variant')",
        Duration::from_secs(10),
    )
    .await;
    assert!(!errors(&mut b).await.contains("edit: edit:"));

    // a step: busy at once (Step disabled, the time counting), idle after the cycle
    let busy = b
        .eval("(() => { document.getElementById('btnStep').click(); \
                 return [document.getElementById('btnStep').disabled, document.getElementById('status').textContent]; })()")
        .await;
    assert_eq!(busy[0], true, "{busy}");
    let text = busy[1].as_str().unwrap();
    assert!(text.contains("planning cycle 0… 0.0 s"), "{text}");
    b.wait_for(
        "ui.cycles.length === 1 && !ui.busy",
        Duration::from_secs(120),
    )
    .await;
    let idle = b
        .eval("[document.getElementById('btnStep').disabled, document.getElementById('status').textContent]")
        .await;
    assert_eq!(idle[0], false, "{idle}");
    assert!(!idle[1].as_str().unwrap().contains('…'), "{idle}");

    // a run, stopped: "stopping…" until it ends
    b.set(&[("runN", "8")]).await;
    let stopping = b
        .eval("(async () => { document.getElementById('btnRun').click(); \
                 const t0 = performance.now(); \
                 while (!ui.running && performance.now() - t0 < 30000) await new Promise((r) => setTimeout(r, 5)); \
                 document.getElementById('btnStop').click(); \
                 return [document.getElementById('status').textContent, document.getElementById('btnStop').disabled, document.getElementById('btnStep').disabled]; })()")
        .await;
    assert!(
        stopping[0].as_str().unwrap().contains("stopping…"),
        "{stopping}"
    );
    assert_eq!(stopping[1], true, "{stopping}");
    assert_eq!(stopping[2], true, "{stopping}");
    b.wait_for("!ui.running && !ui.busy", Duration::from_secs(120))
        .await;
    let after = b
        .eval("[document.getElementById('status').textContent, ui.cycles.length, document.getElementById('log').textContent.includes('run ended: stopped')]")
        .await;
    assert!(!after[0].as_str().unwrap().contains("stopping"), "{after}");
    assert!(after[1].as_u64().unwrap() < 9, "{after}");
    assert_eq!(after[2], true, "{after}");
    assert_eq!(b.eval("__rejections").await, json!([]));
    let _ = std::fs::remove_dir_all(&profile);
}

/// Issue 33 items 17 and 18: a failed cycle names its violated constraint and attempts and its
/// plan is drawn; the 3 m and 5 m windows differ in scale; the side view outlines sideways
/// patches as convex shapes, both start patches, and names its z scale truthfully; the axes
/// have ticks in metres. Plus the link to the stored episode.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ui_explains_a_failed_cycle_and_draws_to_scale() {
    let Some((mut b, profile)) = open_ui("views").await else {
        return;
    };
    b.set(&[("terrainSel", "1"), ("preset", "data")]).await;
    b.open_session().await;
    let scale = |w: &str| {
        format!(
            "(() => {{ document.getElementById('follow').checked = false; document.getElementById('win').value = '{w}'; draw(); \
               return [topXf.s, document.getElementById('top').width, sideXf.ratio, document.getElementById('sideTitle').textContent, \
                       topXf.ticks.x, topXf.x0, topXf.x1, sideXf.ticks.z]; }})()"
        )
    };
    let w3 = b.eval(&scale("3")).await;
    let w5 = b.eval(&scale("5")).await;
    let w14 = b.eval(&scale("14")).await;
    let f = |v: &Value, i: usize| v[i].as_f64().unwrap();
    assert!((f(&w3, 0) - f(&w3, 1) / 3.0).abs() < 1e-9, "{w3}");
    assert!((f(&w5, 0) - f(&w5, 1) / 5.0).abs() < 1e-9, "{w5}");
    for w in [&w3, &w5, &w14] {
        // "exaggerated" only when z's scale exceeds x's
        let title = w[3].as_str().unwrap();
        assert_eq!(title.contains("exaggerated"), f(w, 2) > 1.02, "{w}");
        // ticks: a whole step apart, inside the window
        let xs: Vec<f64> = w[4]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(xs.len() >= 3, "{w}");
        let step = xs[1] - xs[0];
        assert!(
            [0.25, 0.5, 1.0, 2.0]
                .iter()
                .any(|s| (s - step).abs() < 1e-9),
            "{w}"
        );
        assert!(
            xs.windows(2).all(|p| (p[1] - p[0] - step).abs() < 1e-9),
            "{w}"
        );
        assert!(
            xs[0] >= f(w, 5) - 1e-9 && *xs.last().unwrap() <= f(w, 6) + 1e-9,
            "{w}"
        );
        assert!(w[7].as_array().unwrap().len() >= 2, "{w}");
    }
    assert!(w3[3].as_str().unwrap().contains("compressed"), "{w3}");
    assert!(w14[3].as_str().unwrap().contains("exaggerated ×"), "{w14}");

    // the sideways demo: every outline convex, the right start patch among them
    b.set(&[("terrainSel", "4")]).await;
    b.open_session().await;
    b.wait_for("ui.terrainId === 4", Duration::from_secs(30))
        .await;
    let side = b
        .eval("(() => { draw(); const convex = (q) => { let sgn = 0; \
                 for (let i = 0; i < q.length; i++) { const a = q[i], b = q[(i + 1) % q.length], c = q[(i + 2) % q.length]; \
                   const z = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]); \
                   if (Math.abs(z) < 1e-9) continue; if (sgn && Math.sign(z) !== sgn) return false; sgn = Math.sign(z); } return true; }; \
               return [sideXf.outlines.length, ui.terrain.patches.length, sideXf.outlines.map((o) => o.what).includes('start right'), \
                       sideXf.outlines.every((o) => convex(o.points)), \
                       ui.terrain.patches.filter((p) => Math.abs(normal(p)[1]) > 0.1).length]; })()")
        .await;
    let n = side[1].as_u64().unwrap();
    assert_eq!(side[0].as_u64().unwrap(), n + 2, "{side}");
    assert_eq!(side[2], true, "{side}");
    assert_eq!(side[3], true, "a crossed outline: {side}");
    assert!(side[4].as_u64().unwrap() > 0, "no sideways patch: {side}");

    // a cycle that fails (one SQP iteration): its constraint, its attempts, its plan drawn
    b.eval("(() => { send('create', { terrain_id: 1, method: 'long', lookahead: 2, cycles: 3, preset: 'data', settings: { max_iterations: 1 } }); return true; })()")
        .await;
    b.wait_for(
        "ui.config && ui.config.settings && ui.config.settings.max_iterations === 1",
        Duration::from_secs(30),
    )
    .await;
    b.press("btnStep").await;
    b.wait_for(
        "ui.cycles.length === 1 && !ui.busy",
        Duration::from_secs(120),
    )
    .await;
    let failed = b
        .eval("(() => { const c = ui.cycles[0]; document.getElementById('win').value = '3'; draw(); \
                 const t = document.getElementById('top'); const d = t.getContext('2d').getImageData(0, 0, t.width, t.height).data; \
                 let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i] === 0xd8 && d[i + 1] === 0x1b && d[i + 2] === 0x60) n++; \
                 return { converged: c.converged, worst: c.worst_constraint, attempts: c.attempts.map((a) => a.start), \
                          errors: document.getElementById('errors').innerText, pixels: n, episode: ui.episodeId, \
                          link: document.getElementById('recordLink').getAttribute('href') }; })()")
        .await;
    assert_eq!(failed["converged"], false, "{failed}");
    let text = failed["errors"].as_str().unwrap();
    let worst = failed["worst"]["name"]
        .as_str()
        .expect("a failed cycle names its worst constraint");
    assert!(
        text.contains(&format!("worst constraint {worst} violated by")),
        "{failed}"
    );
    let attempts = failed["attempts"].as_array().unwrap();
    assert!(!attempts.is_empty(), "{failed}");
    for a in attempts {
        assert!(
            text.contains(&format!("{}: ", a.as_str().unwrap())),
            "{failed}"
        );
    }
    assert!(
        failed["pixels"].as_u64().unwrap() > 20,
        "the failed plan is not drawn: {failed}"
    );
    // the episode is stored, with a link to its record
    let id = failed["episode"].as_i64().expect("stored as an episode");
    assert_eq!(failed["link"], json!(format!("/api/episodes/{id}")));
    let stored = b
        .eval(&format!("(async () => {{ for (let i = 0; i < 50; i++) {{ const e = await (await fetch('/api/episodes/{id}')).json(); \
                  if (e.status !== 'running') return [e.status, e.record.cycles.length]; await new Promise((r) => setTimeout(r, 100)); }} return null; }})()"))
        .await;
    assert_eq!(stored, json!(["done", 1]), "{stored}");
    b.screenshot("ui-failed-cycle.png").await;
    let _ = std::fs::remove_dir_all(&profile);
}
