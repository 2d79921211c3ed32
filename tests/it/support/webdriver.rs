//! A W3C WebDriver client for the browser tests: a chromedriver process
//! (killed with its chromium when dropped), its sessions, and what the
//! dashboard tests do with a page (clicks, drags on the shell views,
//! polling a condition, layouts and screenshots into `target/artifacts/`).

use serde_json::{Value, json};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
pub const CHROMIUM: &str = "/usr/bin/chromium";
/// How long any page condition may take to come true.
pub const WAIT: Duration = Duration::from_secs(20);
/// How often a condition is polled while waiting for it.
pub const POLL: Duration = Duration::from_millis(50);
pub const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

/// A chromedriver child process, killed when dropped.
pub struct Driver {
    child: Child,
    base: String,
    http: reqwest::Client,
}

impl Drop for Driver {
    fn drop(&mut self) {
        // The whole process group: chromedriver and the chromium it started.
        // A test that fails before it quits its session would otherwise
        // leave chromium running, at a fifth of a core each, under every
        // later test and benchmark.
        let _ = Command::new("kill")
            .args(["-KILL", "--", &format!("-{}", self.child.id())])
            .status();
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Driver {
    pub async fn start() -> Driver {
        for (path, what) in [(CHROMEDRIVER, "chromedriver"), (CHROMIUM, "chromium")] {
            assert!(
                std::path::Path::new(path).exists(),
                "{path} ({what}) is missing: the browser test needs it; install with \
                 `tests/setup.sh` (Debian: apt-get install chromium chromium-driver; the README test command runs it)"
            );
        }
        // A free loopback port for the driver.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let child = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            // Its own process group, so that dropping the driver ends the
            // browser too.
            .process_group(0)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting chromedriver");
        let driver = Driver {
            child,
            base: format!("http://127.0.0.1:{port}"),
            http: reqwest::Client::new(),
        };
        let deadline = Instant::now() + WAIT;
        loop {
            let ready = driver
                .http
                .get(format!("{}/status", driver.base))
                .timeout(Duration::from_secs(2))
                .send()
                .await;
            if let Ok(r) = ready
                && let Ok(v) = r.json::<Value>().await
                && v["value"]["ready"] == true
            {
                return driver;
            }
            assert!(Instant::now() < deadline, "chromedriver did not get ready");
            tokio::time::sleep(POLL).await;
        }
    }

    pub async fn session(&self, width: u32, height: u32) -> Session<'_> {
        let caps = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": CHROMIUM,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage", format!("--window-size={width},{height}")],
            },
        }}});
        let r: Value = self
            .http
            .post(format!("{}/session", self.base))
            .json(&caps)
            .timeout(Duration::from_secs(60))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let id = r["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no WebDriver session: {r}"))
            .to_owned();
        Session { driver: self, id }
    }
}

/// One browser session.
pub struct Session<'a> {
    driver: &'a Driver,
    id: String,
}

impl Session<'_> {
    pub async fn call(&self, method: reqwest::Method, path: &str, body: Option<Value>) -> Value {
        let url = format!("{}/session/{}{path}", self.driver.base, self.id);
        let mut req = self
            .driver
            .http
            .request(method, &url)
            .timeout(Duration::from_secs(30));
        if let Some(b) = body {
            req = req.json(&b);
        }
        let r: Value = req.send().await.unwrap().json().await.unwrap();
        if let Some(err) = r["value"]["error"].as_str() {
            panic!("WebDriver {path}: {err}: {}", r["value"]["message"]);
        }
        r["value"].clone()
    }

    pub async fn post(&self, path: &str, body: Value) -> Value {
        self.call(reqwest::Method::POST, path, Some(body)).await
    }

    pub async fn goto(&self, url: &str) {
        self.post("/url", json!({ "url": url })).await;
    }

    pub async fn find(&self, css: &str) -> String {
        let v = self
            .post("/element", json!({ "using": "css selector", "value": css }))
            .await;
        v[ELEMENT].as_str().unwrap().to_owned()
    }

    pub async fn click(&self, css: &str) {
        let e = self.find(css).await;
        self.post(&format!("/element/{e}/click"), json!({})).await;
    }

    pub async fn type_into(&self, css: &str, text: &str) {
        let e = self.find(css).await;
        self.post(&format!("/element/{e}/value"), json!({ "text": text }))
            .await;
    }

    pub async fn js(&self, script: &str) -> Value {
        self.post("/execute/sync", json!({ "script": script, "args": [] }))
            .await
    }

    /// Polls `script` (an expression) until it is truthy; returns its value.
    pub async fn until(&self, what: &str, script: &str) -> Value {
        let deadline = Instant::now() + WAIT;
        let wrapped = format!("try {{ return ({script}); }} catch (e) {{ return null; }}");
        loop {
            let v = self.js(&wrapped).await;
            let truthy = match &v {
                Value::Null => false,
                Value::Bool(b) => *b,
                Value::String(s) => !s.is_empty(),
                Value::Number(n) => n.as_f64() != Some(0.0),
                _ => true,
            };
            if truthy {
                return v;
            }
            if Instant::now() > deadline {
                let errors = self.js("return window.dashboardErrors || []").await;
                let shot = self.screenshot("timeout").await;
                panic!(
                    "the page did not show {what} within {WAIT:?} ({script}); page errors: {errors}; screenshot {}",
                    shot.display()
                );
            }
            tokio::time::sleep(POLL).await;
        }
    }

    /// The viewport position of an armor-frame point on a shell view.
    pub async fn at(&self, view: &str, p: [f64; 3]) -> (i64, i64) {
        let v = self
            .js(&format!(
                "const q = window.dashboard.screenOf('{view}', {p:?}); return [Math.round(q.x), Math.round(q.y)];"
            ))
            .await;
        (v[0].as_i64().unwrap(), v[1].as_i64().unwrap())
    }

    /// Press at `from`, move to `to` in steps, release.
    pub async fn drag(&self, from: (i64, i64), to: (i64, i64)) {
        self.drag_through(&[from, to]).await;
    }

    /// Press at the first point, move through the others in steps,
    /// release at the last.
    pub async fn drag_through(&self, points: &[(i64, i64)]) {
        let from = points[0];
        let mut moves = vec![
            json!({ "type": "pointerMove", "duration": 0, "origin": "viewport", "x": from.0, "y": from.1 }),
            json!({ "type": "pointerDown", "button": 0 }),
        ];
        for w in points.windows(2) {
            let (a, b) = (w[0], w[1]);
            for k in 1..=8 {
                let x = a.0 + (b.0 - a.0) * k / 8;
                let y = a.1 + (b.1 - a.1) * k / 8;
                moves.push(json!({ "type": "pointerMove", "duration": 40, "origin": "viewport", "x": x, "y": y }));
            }
        }
        moves.push(json!({ "type": "pointerUp", "button": 0 }));
        self.post(
            "/actions",
            json!({ "actions": [{ "type": "pointer", "id": "mouse", "parameters": { "pointerType": "mouse" }, "actions": moves }] }),
        )
        .await;
        self.call(reqwest::Method::DELETE, "/actions", None).await;
    }

    /// Shift+click at a point.
    pub async fn shift_click(&self, at: (i64, i64)) {
        let shift = "\u{E008}";
        self.post(
            "/actions",
            json!({ "actions": [
                { "type": "key", "id": "keyboard", "actions": [
                    { "type": "keyDown", "value": shift }, { "type": "pause" }, { "type": "pause" },
                    { "type": "keyUp", "value": shift } ] },
                { "type": "pointer", "id": "mouse", "parameters": { "pointerType": "mouse" }, "actions": [
                    { "type": "pointerMove", "duration": 0, "origin": "viewport", "x": at.0, "y": at.1 },
                    { "type": "pointerDown", "button": 0 }, { "type": "pointerUp", "button": 0 },
                    { "type": "pause" } ] },
            ] }),
        )
        .await;
        self.call(reqwest::Method::DELETE, "/actions", None).await;
    }

    pub async fn resize(&self, width: u32, height: u32) {
        self.post("/window/rect", json!({ "width": width, "height": height }))
            .await;
    }

    /// Sizes the window so that the page's viewport is `width` x `height`
    /// CSS pixels (the window is larger by whatever the browser keeps).
    pub async fn viewport(&self, width: u32, height: u32) {
        self.resize(width, height).await;
        let v = self
            .js("return [window.innerWidth, window.innerHeight]")
            .await;
        let extra = |got: &Value, want: u32| i64::from(want) - got.as_i64().unwrap_or(0);
        let (w, h) = (
            i64::from(width) + extra(&v[0], width),
            i64::from(height) + extra(&v[1], height),
        );
        self.post("/window/rect", json!({ "width": w, "height": h }))
            .await;
        self.until(
            &format!("a {width}x{height} viewport"),
            &format!("window.innerWidth === {width} && window.innerHeight === {height}"),
        )
        .await;
        self.settle().await;
    }

    /// Waits until the page has drawn two more frames (so that a resize or
    /// a new state is laid out and rendered).
    pub async fn settle(&self) {
        self.js("window.__frames = 0; const f = () => { if (++window.__frames < 2) requestAnimationFrame(f); }; requestAnimationFrame(f);")
            .await;
        self.until("two frames drawn", "window.__frames >= 2").await;
    }

    /// Saves a PNG screenshot under `target/artifacts/`.
    pub async fn screenshot(&self, name: &str) -> std::path::PathBuf {
        let v = self.call(reqwest::Method::GET, "/screenshot", None).await;
        let png = base64_decode(v.as_str().unwrap());
        let dir = crate::support::root().join("target").join("artifacts");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("dashboard-{name}.png"));
        std::fs::write(&path, png).unwrap();
        eprintln!("screenshot: {}", path.display());
        path
    }

    /// Saves a PNG of the whole page, beyond the viewport, under
    /// `target/artifacts/` (Chrome's DevTools screenshot through the driver).
    pub async fn full_screenshot(&self, name: &str) -> std::path::PathBuf {
        let size = self
            .js("return [document.documentElement.scrollWidth, document.documentElement.scrollHeight]")
            .await;
        let v = self
            .post(
                "/goog/cdp/execute",
                json!({ "cmd": "Page.captureScreenshot", "params": {
                    "captureBeyondViewport": true,
                    "clip": { "x": 0, "y": 0, "width": size[0], "height": size[1], "scale": 1 },
                } }),
            )
            .await;
        let png = base64_decode(v["data"].as_str().unwrap());
        let dir = crate::support::root().join("target").join("artifacts");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("dashboard-{name}-full.png"));
        std::fs::write(&path, png).unwrap();
        eprintln!("screenshot: {}", path.display());
        path
    }

    pub async fn quit(self) {
        self.call(reqwest::Method::DELETE, "", None).await;
    }
}

/// Standard base64 (the WebDriver screenshot encoding).
pub fn base64_decode(s: &str) -> Vec<u8> {
    let value = |c: u8| -> Option<u32> {
        match c {
            b'A'..=b'Z' => Some(u32::from(c - b'A')),
            b'a'..=b'z' => Some(u32::from(c - b'a') + 26),
            b'0'..=b'9' => Some(u32::from(c - b'0') + 52),
            b'+' => Some(62),
            b'/' => Some(63),
            _ => None,
        }
    };
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for v in s.bytes().filter_map(value) {
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    out
}

#[test]
fn base64_decodes_what_webdriver_sends() {
    assert_eq!(base64_decode("aGFwdGlj"), b"haptic");
    assert_eq!(base64_decode("aGFwdGljIQ=="), b"haptic!");
}
