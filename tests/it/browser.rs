//! The dashboard in a real headless browser (Debian's chromium and
//! chromium-driver), driven over the W3C WebDriver protocol from the test:
//! a gateway and a live simulated node, strokes and a slap with the mouse on
//! the shell views, the configuration editor, the log, in a wide window, a
//! tablet's and a phone's, with the layout checked in the page at each size
//! (no workspace labels overlapping, territory names inside their boxes, no
//! panels overlapping or stretched empty, no horizontal overflow); and ten
//! fake robots streaming at realistic rates, with the page's frame and delay
//! figures printed (never asserted). Screenshots, of the viewport and of the
//! whole page, go to `target/artifacts/`.

use crate::support::api::Api;
use crate::support::gateway::{Cell, Gateway, TOKEN};
use crate::support::node::Harness;
use crate::support::webdriver::{Driver, Session};
use haptic_proto::events::{EventDetail, GapRecord, RefusalRecord, StoredEvent};
use haptic_proto::keys;
use haptic_proto::msg::{self, ContactEvent, Header, LoopStats, MotionState, Pose, RobotState};
use serde_json::{Value, json};
use std::time::Duration;

/// The page has no horizontal overflow (nothing cut off on a tablet).
async fn fits(s: &Session<'_>) {
    let v = s
        .js("return [document.documentElement.scrollWidth, window.innerWidth]")
        .await;
    let (scroll, inner) = (v[0].as_i64().unwrap(), v[1].as_i64().unwrap());
    assert!(
        scroll <= inner,
        "the page is {scroll} px wide in a {inner} px window"
    );
}

/// What is wrong with the page's layout, in words (an empty list when
/// nothing is): boxes are the browser's own (`getBoundingClientRect`, the
/// text cell of SVG text), compared with half a pixel of rounding allowed.
const LAYOUT_PROBLEMS: &str = r#"
const problems = [];
const box = (e) => e.getBoundingClientRect();
const shown = (e) => { const b = box(e); return b.width > 0 && b.height > 0; };
const at = (b) => `(${Math.round(b.left)}, ${Math.round(b.top)}) ${Math.round(b.width)}x${Math.round(b.height)}`;
const overlap = (a, b) => Math.min(a.right, b.right) - Math.max(a.left, b.left) > 0.5
  && Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top) > 0.5;
const within = (a, b) => a.left >= b.left - 0.5 && a.right <= b.right + 0.5
  && a.top >= b.top - 0.5 && a.bottom <= b.bottom + 0.5;
const said = (e) => JSON.stringify(e.textContent.trim());

// The workspace view: no two of its labels intersect, none is cut off.
const view = document.getElementById('workspace-view');
const labels = [...view.querySelectorAll('text')].filter((t) => t.textContent.trim() && shown(t));
if (labels.length === 0) problems.push('the workspace view has no labels');
labels.forEach((a, i) => {
  if (!within(box(a), box(view))) problems.push(`workspace label ${said(a)} ${at(box(a))} is cut off by the view ${at(box(view))}`);
  for (const b of labels.slice(i + 1)) {
    if (overlap(box(a), box(b))) problems.push(`workspace labels ${said(a)} ${at(box(a))} and ${said(b)} ${at(box(b))} overlap`);
  }
});
// Every territory's name inside its box (the n-th name belongs to the n-th box).
const territories = [...view.querySelectorAll('rect.territory')];
const names = [...view.querySelectorAll('text.tname')];
if (territories.length === 0 || territories.length !== names.length) {
  problems.push(`${territories.length} territory boxes but ${names.length} territory names`);
}
names.forEach((n, i) => {
  const t = territories[i];
  if (t && !within(box(n), box(t))) problems.push(`territory name ${said(n)} ${at(box(n))} spills out of its box ${at(box(t))}`);
});
// Every robot drawn is named.
const robots = view.querySelectorAll('rect.robot').length;
const robotNames = view.querySelectorAll('text.rname').length;
if (robots === 0 || robotNames !== robots) problems.push(`${robots} robots drawn, ${robotNames} robot names`);

// The page's panels: none overlaps another; none holds content wider than
// itself; none is stretched with a large empty area at its bottom (more
// than 40 px: two lines of text).
const panels = [document.querySelector('header.top'), document.getElementById('banner'), document.getElementById('alarm'), ...document.querySelectorAll('main > .panel')].filter(shown);
const what = (p) => p.className.split(' ').pop() || p.id;
panels.forEach((a, i) => {
  for (const b of panels.slice(i + 1)) {
    if (overlap(box(a), box(b))) problems.push(`${what(a)} ${at(box(a))} and ${what(b)} ${at(box(b))} overlap`);
  }
});
for (const p of document.querySelectorAll('main > .panel')) {
  if (p.scrollWidth > p.clientWidth + 1) problems.push(`${what(p)} holds content ${p.scrollWidth} px wide in ${p.clientWidth} px`);
  const style = getComputedStyle(p);
  const inner = box(p).bottom - parseFloat(style.borderBottomWidth) - parseFloat(style.paddingBottom);
  const content = Math.max(...[...p.children].filter(shown).map((c) => box(c).bottom));
  if (inner - content > 40) problems.push(`${what(p)} ${at(box(p))} is ${Math.round(inner - content)} px taller than its content`);
}
// No horizontal overflow.
const wide = document.documentElement.scrollWidth;
if (wide > window.innerWidth) problems.push(`the page is ${wide} px wide in a ${window.innerWidth} px window`);
return problems;
"#;

/// Checks the layout at the current size (see [`LAYOUT_PROBLEMS`]) and
/// saves a screenshot of the viewport and one of the whole page.
async fn check_layout(s: &Session<'_>, name: &str) {
    s.settle().await;
    let problems = s.js(LAYOUT_PROBLEMS).await;
    let size = s
        .js("return `${window.innerWidth}x${window.innerHeight}`")
        .await;
    let shot = s.screenshot(name).await;
    s.full_screenshot(name).await;
    assert_eq!(
        problems,
        json!([]),
        "the layout at {size} has problems (screenshot {})",
        shot.display()
    );
}

/// A wide window on the dashboard, once it shows the live robot `arm-1`
/// in territory 1 and its stream flows.
async fn open_on_live_robot(s: &Session<'_>, gw: &Gateway) {
    s.viewport(1400, 1000).await;
    s.goto(&crate::support::gateway::url(gw, "/")).await;
    s.until(
        "the robot in territory 1",
        "document.body.dataset.ready === 'true' && document.querySelector('#place').textContent.includes('territory-1')",
    )
    .await;
    s.until("the live stream", "window.dashboardStats().samples > 5")
        .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_strokes_slaps_and_resets_a_live_robot_in_a_browser() {
    let driver = Driver::start().await;
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw, robot: h, api, ..
    } = Cell::with_tared_robot(dir.path(), "arm-1").await;
    let s = driver.session(1400, 1000).await;
    open_on_live_robot(&s, &gw).await;
    fits(&s).await;
    // The robot sits on its level: its name and the level's are both shown,
    // apart.
    s.until(
        "the robot in the workspace view",
        "document.querySelectorAll('#workspace-view rect.robot').length === 1",
    )
    .await;
    check_layout(&s, "wide").await;
    the_icon_is_served_and_linked(&s, &gw).await;
    signs_in(&s).await;
    a_stroke_moves_it_and_a_push_is_followed(&s).await;
    its_sensor_health_is_shown(&s).await;
    a_slap_is_one_line_and_a_reset_clears_it(&s, &api).await;
    the_config_editor_checks_ranges_and_shows_the_apis_refusal(&s, &gw).await;
    a_tablet_strokes_it_back_and_sends_a_goal(&s).await;
    unstored_events_and_their_gap_are_told(&s, &gw).await;
    a_place_is_taught_with_the_mouse_and_tried(&s, &api).await;
    a_phone_fits_even_a_long_territory_name(&s, &api).await;

    let errors = s.js("return window.dashboardErrors").await;
    assert_eq!(errors, json!([]), "errors on the page");
    eprintln!(
        "figures (ms): {}",
        s.js("return window.dashboardStats()").await
    );
    s.quit().await;
    h.stop().await;
    gw.stop().await;
}

/// With reads closed (`http.anonymous_reads = false`) the dashboard asks
/// for a token first, opens a browser session with it (an HttpOnly cookie
/// its event streams carry: an EventSource cannot send a token), and works:
/// the robot in its place, its live stream, the event log of a stroke. No
/// URL the page asked for holds the token; without the cookie a stream is
/// refused; signing out ends the session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_works_with_reads_closed() {
    let driver = Driver::start().await;
    let dir = tempfile::tempdir().unwrap();
    let cell =
        Cell::with_robot_where(dir.path(), "arm-1", |c| c.http.anonymous_reads = false).await;
    cell.robot.tared().await;
    let Cell { gw, robot: h, .. } = cell;
    let stream = crate::support::gateway::url(&gw, "/api/v1/events/stream");
    let r = reqwest::get(&stream).await.unwrap();
    assert_eq!(
        r.status(),
        reqwest::StatusCode::UNAUTHORIZED,
        "a stream without a token or session"
    );
    let s = driver.session(1400, 1000).await;
    s.goto(&crate::support::gateway::url(&gw, "/")).await;
    s.until(
        "the sign-in dialog before anything is read",
        "document.querySelector('#token-dialog').open",
    )
    .await;
    s.type_into("#token-input", TOKEN).await;
    s.click("#token-ok").await;
    s.until(
        "the robot in territory 1",
        "document.body.dataset.ready === 'true' && document.querySelector('#place').textContent.includes('territory-1')",
    )
    .await;
    s.until("the live stream", "window.dashboardStats().samples > 5")
        .await;
    s.until(
        "the event stream open",
        "document.querySelector('#link').textContent === 'live'",
    )
    .await;
    let from = s.at("top", [0.01, 0.0, 0.107]).await;
    let to = s.at("top", [-0.04, 0.0, 0.107]).await;
    s.drag(from, to).await;
    s.until(
        "the stroke's command in the log, from the event stream",
        "document.querySelector('#log').textContent.includes('move left')",
    )
    .await;
    let urls = s
        .js("return performance.getEntriesByType('resource').map((e) => e.name).concat([location.href])")
        .await;
    let urls: Vec<String> = serde_json::from_value(urls).unwrap();
    assert!(
        urls.iter().any(|u| u.contains("/api/v1/session")),
        "{urls:?}"
    );
    assert!(
        urls.iter().all(|u| !u.contains(TOKEN)),
        "a token in a URL: {urls:?}"
    );
    let cookie = s.js("return document.cookie").await;
    assert_eq!(cookie, json!(""), "the session cookie is HttpOnly");
    s.screenshot("reads-closed").await;
    // Signing out ends the session: the page's next stream is refused.
    s.click("#token-button").await;
    s.until(
        "the session ended",
        "(() => { const x = new XMLHttpRequest(); x.open('GET', '/api/v1/events?limit=1', false); x.send(); return x.status === 401 || null; })()",
    )
    .await;
    let errors = s.js("return window.dashboardErrors").await;
    assert_eq!(errors, json!([]), "errors on the page");
    s.quit().await;
    h.stop().await;
    gw.stop().await;
}

/// The icon: at /favicon.ico, where browsers look for it, and where the
/// page links it.
async fn the_icon_is_served_and_linked(s: &Session<'_>, gw: &Gateway) {
    // The icon: at /favicon.ico, where browsers look for it, and where the
    // page links it.
    let icon = reqwest::get(crate::support::gateway::url(gw, "/favicon.ico"))
        .await
        .unwrap();
    assert_eq!(icon.status(), 200);
    let kind = icon.headers()["content-type"].to_str().unwrap().to_owned();
    assert!(kind.starts_with("image/"), "/favicon.ico is {kind}");
    s.js("window.__icon = null; fetch(document.querySelector('link[rel=icon]').href).then((r) => { window.__icon = [r.status, r.headers.get('content-type')]; });")
        .await;
    let linked = s.until("the linked icon", "window.__icon").await;
    assert_eq!(linked[0], 200, "{linked}");
    assert!(
        linked[1].as_str().unwrap_or("").starts_with("image/"),
        "{linked}"
    );
}

/// Sign in once; the token stays in the tab's session storage.
async fn signs_in(s: &Session<'_>) {
    // Sign in once; the token stays in the tab's session storage.
    s.click("#token-button").await;
    s.until(
        "the sign-in dialog",
        "document.querySelector('#token-dialog').open",
    )
    .await;
    // A wrong token is refused in the dialog, with the gateway's reason.
    s.type_into("#token-input", "not-the-token").await;
    s.click("#token-ok").await;
    let why = s
        .until(
            "the refusal",
            "document.querySelector('#token-error').textContent || null",
        )
        .await;
    assert!(why.as_str().unwrap().contains("not valid"), "{why}");
    s.js("document.querySelector('#token-input').value = ''")
        .await;
    s.type_into("#token-input", TOKEN).await;
    s.click("#token-ok").await;
    s.until(
        "the token kept",
        "sessionStorage.getItem('haptic.token') !== null && !document.querySelector('#token-dialog').open",
    )
    .await;
    // The button shows the name and role the gateway gave the token.
    let shown = s
        .until(
            "the role shown",
            "document.querySelector('#token-button').textContent",
        )
        .await;
    assert_eq!(shown, "admin (admin) · sign out", "{shown}");
}

/// A stroke to the left on the top face (move_left, to territory 2), then
/// a push that it follows.
async fn a_stroke_moves_it_and_a_push_is_followed(s: &Session<'_>) {
    // A stroke to the left on the top face: move_left, territory 2.
    let from = s.at("top", [0.01, 0.0, 0.107]).await;
    let to = s.at("top", [-0.04, 0.0, 0.107]).await;
    s.drag(from, to).await;
    let sent = s
        .until(
            "the stroke sent",
            "document.querySelector('#touch-msg').textContent",
        )
        .await;
    assert!(sent.as_str().unwrap().starts_with("sent: stroke"), "{sent}");
    s.until(
        "the stroke trail",
        "Math.max(...[...document.querySelectorAll('#top-view .trail')].map((e) => (e.getAttribute('points') || '').split(' ').length)) > 3",
    )
    .await;
    s.until(
        "territory 2",
        "document.querySelector('#place').textContent.includes('territory-2')",
    )
    .await;
    s.until(
        "the command in the log",
        "document.querySelector('#log').textContent.includes('move left')",
    )
    .await;
    s.screenshot("wide-stroke").await;
    s.until(
        "the goal reached",
        "document.querySelector('#goal').textContent === 'none'",
    )
    .await;

    // A push on the front view, from inside the shell's outline towards
    // the middle: a press on the face it enters, outside the gesture area,
    // so the robot follows it.
    let from = s.at("side", [0.05, 0.0, 0.05]).await;
    let to = s.at("side", [0.0, 0.0, 0.05]).await;
    s.drag(from, to).await;
    let sent = s
        .until(
            "the push sent",
            "document.querySelector('#touch-msg').textContent.startsWith('sent: push') && document.querySelector('#touch-msg').textContent",
        )
        .await;
    assert!(sent.as_str().unwrap().contains(" N"), "{sent}");
    s.until(
        "the follow command in the log",
        "document.querySelector('#log').textContent.includes('follow ')",
    )
    .await;
    // The push lasts 1.2 s; the reset below is refused while the shell is
    // still pressed.
    s.until(
        "the arm following",
        "document.querySelector('#robot-motion').textContent === 'following'",
    )
    .await;
    s.until(
        "the arm at rest again",
        "document.querySelector('#robot-motion').textContent === 'idle'",
    )
    .await;
}

/// The sensor health of the robot: ok, with its nine channels' noise.
async fn its_sensor_health_is_shown(s: &Session<'_>) {
    // The sensor health of the robot: ok, with its nine channels' noise.
    let rows = s
        .until(
            "the sensor health",
            "document.querySelector('#sensor-level').textContent === 'ok' && document.querySelectorAll('#sensor-table tbody tr').length",
        )
        .await;
    assert_eq!(rows, json!(9));
}

/// A slap: the emergency banner with its cause, one line in the log; a
/// reset clears it.
async fn a_slap_is_one_line_and_a_reset_clears_it(s: &Session<'_>, api: &Api) {
    // A slap: the emergency banner with its cause; a reset clears it.
    let centre = s.at("top", [0.0, 0.0, 0.107]).await;
    s.shift_click(centre).await;
    let banner = s
        .until(
            "the emergency banner",
            "!document.querySelector('#banner').hidden && document.querySelector('#banner-list').textContent",
        )
        .await;
    assert!(banner.as_str().unwrap().contains("arm-1"), "{banner}");
    assert!(banner.as_str().unwrap().contains("force rate"), "{banner}");
    // One emergency, one line in the log: the emergency_stop command and
    // the emergency it raised are two events of the history, told together
    // once the page has both.
    let mut ids = Vec::new();
    for kind in ["command", "emergency"] {
        let page = api
            .events(&format!("robot=arm-1&kind={kind}&limit=1000"))
            .await;
        let id = page
            .events
            .iter()
            .rev()
            .find(|e| match &e.event {
                EventDetail::Command(c) => c.command == haptic_proto::Command::EmergencyStop,
                EventDetail::Emergency(_) => true,
                _ => false,
            })
            .and_then(|e| e.id)
            .unwrap_or_else(|| panic!("no {kind} event of the slap in the history: {page:?}"));
        ids.push(id);
    }
    s.until(
        "the emergency and its command in the log",
        &format!(
            "{ids:?}.every((id) => [...document.querySelectorAll('#log li')].some((li) => (li.dataset.ids || '').split(' ').includes(String(id))))"
        ),
    )
    .await;
    let lines = s
        .js("return [...document.querySelectorAll('#log li')].filter((li) => /emergency stop/i.test(li.textContent)).map((li) => li.textContent)")
        .await;
    assert_eq!(
        lines.as_array().map(Vec::len),
        Some(1),
        "one emergency, one line: {lines}"
    );
    let line = lines[0].as_str().unwrap();
    assert!(
        line.contains("force rate") && line.contains("N/s"),
        "{line}"
    );
    s.screenshot("wide-emergency").await;
    s.click("#banner-list li[data-robot='arm-1'] button.reset")
        .await;
    s.until(
        "the banner cleared",
        "document.querySelector('#banner').hidden",
    )
    .await;
    s.until(
        "the reset in the log",
        "document.querySelector('#log').textContent.includes('emergency reset by admin')",
    )
    .await;
}

/// The configuration editor is built from the served schema; it refuses
/// a value out of its range itself, and shows the API's refusal of one
/// within it beside the field.
async fn the_config_editor_checks_ranges_and_shows_the_apis_refusal(s: &Session<'_>, gw: &Gateway) {
    // The configuration editor is built from the served schema: its label
    // is the schema's description and its range the schema's bounds.
    let schema: Value = reqwest::get(crate::support::gateway::url(gw, "/api/v1/openapi.json"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let recognition = &schema["components"]["schemas"]["SharedConfig"]["properties"]["node"]["properties"]
        ["recognition"]["properties"];
    let force = &recognition["emergency_force_n"];
    let shown = s
        .js("const f = document.querySelector(\".field[data-path='node.recognition.emergency_force_n']\"); return [f.querySelector('.label').textContent, f.querySelector('.range').textContent]")
        .await;
    assert_eq!(shown[0], force["description"], "{shown}");
    assert_eq!(
        shown[1].as_str().unwrap(),
        format!(
            "({}, {}]",
            force["exclusiveMinimum"].as_f64().unwrap(),
            force["maximum"].as_f64().unwrap()
        ),
        "{shown}"
    );
    let version = s
        .js("return document.querySelector('#config-version').textContent")
        .await;

    // A value out of its range is refused in the browser, which says which
    // bound it breaks; nothing is sent.
    let field = "#config-form input[data-path='node.recognition.emergency_force_n']";
    let e = s.find(field).await;
    s.post(&format!("/element/{e}/clear"), json!({})).await;
    s.type_into(field, "-1").await;
    s.click("#config-form button[type='submit']").await;
    let problem = s
        .until(
            "the field's problem",
            "document.querySelector(\".field[data-path='node.recognition.emergency_force_n'] .problem\").textContent",
        )
        .await;
    assert!(!problem.as_str().unwrap().contains("node."), "{problem}");
    assert!(
        problem.as_str().unwrap().contains("above 0"),
        "the broken bound named: {problem}"
    );
    let marked = s
        .js(&format!(
            "return document.querySelector(\"{field}\").classList.contains('invalid')"
        ))
        .await;
    assert_eq!(marked, json!(true), "{problem}");
    let message = s
        .js("return document.querySelector('#config-msg').textContent")
        .await;
    assert!(
        message.as_str().unwrap().starts_with("not saved"),
        "{message}"
    );
    s.js("document.querySelector('.config-panel').scrollIntoView()")
        .await;
    s.screenshot("wide-config-problem").await;
    s.click("#config-reload").await;

    // A value within its range that the API refuses (a rule between two
    // fields): the API's 422 shows beside the field it names.
    let field = "#config-form input[data-path='node.recognition.release_threshold_n']";
    s.until(
        "the reloaded form",
        &format!("document.querySelector(\"{field}\") && !document.querySelector('#config-form .invalid')"),
    )
    .await;
    let e = s.find(field).await;
    s.post(&format!("/element/{e}/clear"), json!({})).await;
    s.type_into(field, "0.9").await;
    s.click("#config-form button[type='submit']").await;
    let problem = s
        .until(
            "the API's problem beside the field",
            "document.querySelector(\".field[data-path='node.recognition.release_threshold_n'] .problem\").textContent",
        )
        .await;
    assert!(
        problem.as_str().unwrap().contains("contact_threshold_n"),
        "{problem}"
    );
    assert!(!problem.as_str().unwrap().contains("node."), "{problem}");
    let marked = s
        .js(&format!(
            "return document.querySelector(\"{field}\").classList.contains('invalid')"
        ))
        .await;
    assert_eq!(marked, json!(true), "{problem}");
    s.until(
        "the refusal said",
        "document.querySelector('#config-msg').textContent.startsWith('not saved')",
    )
    .await;
    assert_eq!(
        s.js("return document.querySelector('#config-version').textContent")
            .await,
        version,
        "nothing was stored"
    );
    s.screenshot("wide-config-refused").await;
    s.click("#config-reload").await;
    s.js("window.scrollTo(0, 0)").await;
}

/// A tablet-sized window: same page, one stroke back to territory 1, and
/// the goal form.
async fn a_tablet_strokes_it_back_and_sends_a_goal(s: &Session<'_>) {
    // A tablet-sized window: same page, one stroke back to territory 1.
    s.resize(800, 1100).await;
    s.until("the narrow window", "window.innerWidth <= 800")
        .await;
    fits(s).await;
    s.js("document.getElementById('top-view').scrollIntoView({ block: 'center' })")
        .await;
    let from = s.at("top", [-0.01, 0.0, 0.107]).await;
    let to = s.at("top", [0.04, 0.0, 0.107]).await;
    s.drag(from, to).await;
    s.until(
        "territory 1 again",
        "document.querySelector('#place').textContent.includes('territory-1')",
    )
    .await;
    s.js("window.scrollTo(0, 0)").await;
    s.screenshot("narrow").await;
    check_layout(s, "tablet").await;

    // The goal form: territory 2 and its first level, sent with the token.
    s.js("const t = document.querySelector('#goal-territory'); t.value = 'territory-2'; t.dispatchEvent(new Event('change'));")
        .await;
    s.until(
        "the levels of territory 2",
        "document.querySelector('#goal-level').options.length > 0",
    )
    .await;
    s.click("#goal-form button[type='submit']").await;
    s.until(
        "territory 2 by the goal form",
        "document.querySelector('#place').textContent.includes('territory-2')",
    )
    .await;
    let goal_msg = s.find("#goal-msg").await;
    let shown = s
        .call(
            reqwest::Method::GET,
            &format!("/element/{goal_msg}/text"),
            None,
        )
        .await;
    assert!(
        shown.as_str().unwrap_or("").starts_with("sent ("),
        "{shown}"
    );
}

/// Events the history could not store are streamed without an id, and a
/// gap event says how many were missed once it works again.
async fn unstored_events_and_their_gap_are_told(s: &Session<'_>, gw: &Gateway) {
    // Events the history could not store are streamed without an id, and a
    // gap event says how many were missed once it works again: the log
    // shows both (sent here as the gateway does, the disk being full).
    let now = haptic_runtime::wall_clock_s();
    let unstored = StoredEvent {
        id: None,
        robot: "arm-1".into(),
        t_s: now,
        event: EventDetail::Refusal(RefusalRecord {
            command: Some(haptic_proto::Command::GoForward),
            reason: "already at the nearest level".into(),
        }),
    };
    let gap = StoredEvent {
        // Stored, past any id of this test's history.
        id: Some(1 << 40),
        robot: String::new(),
        t_s: now,
        event: EventDetail::Gap(GapRecord {
            missed: 3,
            since_s: now - 2.0,
            until_s: now - 1.0,
            cause: "database or disk is full".into(),
        }),
    };
    for e in [&unstored, &gap] {
        gw.running
            .sse
            .send(haptic_gateway::http::sse_frame(e).unwrap())
            .unwrap();
    }
    let told = s
        .until(
            "the unstored event and the gap in the log",
            "(() => { const lines = [...document.querySelectorAll('#log li')]; const gap = lines.find((li) => li.dataset.kind === 'gap'); const refusal = lines.find((li) => li.textContent.includes('already at the nearest level')); return gap && refusal && [refusal.textContent, gap.textContent]; })()",
        )
        .await;
    let (refusal, gap) = (told[0].as_str().unwrap(), told[1].as_str().unwrap());
    assert!(refusal.contains("not stored"), "{refusal}");
    assert!(
        gap.contains("3 events") && gap.contains("disk is full") && !gap.contains("not stored"),
        "{gap}"
    );
}

/// A phone, and a territory named at length.
/// Teaching a place with the mouse: a push on the front view moves the
/// arm, "Save here" saves where it stands as a new territory, the goal
/// form's level says who taught it, and "Try slowly" sends the robot there
/// from elsewhere.
async fn a_place_is_taught_with_the_mouse_and_tried(s: &Session<'_>, api: &Api) {
    s.js("document.getElementById('side-view').scrollIntoView({ block: 'center' })")
        .await;
    let from = s.at("side", [0.05, 0.0, 0.05]).await;
    let to = s.at("side", [0.0, 0.0, 0.05]).await;
    s.drag(from, to).await;
    s.until(
        "the arm following the push",
        "document.querySelector('#robot-motion').textContent === 'following'",
    )
    .await;
    s.until(
        "the arm standing where the push left it",
        "document.querySelector('#robot-motion').textContent === 'idle'",
    )
    .await;
    s.js("document.getElementById('place-form').scrollIntoView({ block: 'center' })")
        .await;
    s.type_into("#place-territory", "bench").await;
    s.type_into("#place-level", "home").await;
    let mut said = Value::Null;
    for _ in 0..50 {
        s.click("#place-save").await;
        said = s
            .until(
                "the place saved",
                "(t => t && t !== 'saving…' ? t : null)(document.querySelector('#place-msg').textContent)",
            )
            .await;
        if !said.as_str().unwrap_or("").contains("still stopping") {
            break;
        }
    }
    let said = said.as_str().unwrap_or("").to_owned();
    assert!(
        said.starts_with("bench/home saved (a new territory) at "),
        "{said}"
    );
    let (ws, _) = api.workspace().await;
    let bench = ws
        .territories
        .iter()
        .find(|t| t.name == "bench")
        .expect("bench");
    let taught = bench.levels[0].taught.as_ref().expect("who taught it");
    assert_eq!(
        (taught.by.as_str(), taught.robot.as_str()),
        ("admin", "arm-1")
    );
    let at = api
        .robot("arm-1")
        .await
        .unwrap()
        .state
        .unwrap()
        .pose
        .position_m;
    assert_eq!(bench.levels[0].position_m, at);
    s.screenshot("place-saved").await;
    // Elsewhere first (the goal form, to territory 2's home), then the
    // taught place tried slowly: the level says who taught it.
    s.until(
        "the new territory in the goal form",
        "[...document.querySelector('#goal-territory').options].some((o) => o.value === 'bench')",
    )
    .await;
    s.js("const t = document.querySelector('#goal-territory'); t.value = 'territory-2'; t.dispatchEvent(new Event('change')); document.querySelector('#goal-level').value = 'home';")
        .await;
    s.click("#goal-form button[type='submit']").await;
    s.until(
        "territory 2 again",
        "document.querySelector('#place').textContent.includes('territory-2') && document.querySelector('#goal').textContent === 'none'",
    )
    .await;
    s.js("const t = document.querySelector('#goal-territory'); t.value = 'bench'; t.dispatchEvent(new Event('change'));")
        .await;
    let label = s
        .until(
            "the taught level's label",
            "document.querySelector('#goal-level').selectedOptions[0].textContent",
        )
        .await;
    assert!(
        label
            .as_str()
            .unwrap_or("")
            .starts_with("home (taught by admin, "),
        "{label}"
    );
    s.click("#goal-try").await;
    let trying = s
        .until(
            "the try sent",
            "document.querySelector('#goal-msg').textContent.startsWith('trying') && document.querySelector('#goal-msg').textContent",
        )
        .await;
    assert!(trying.as_str().unwrap().contains("0.05 m/s"), "{trying}");
    s.until(
        "the robot at the taught place",
        "document.querySelector('#place').textContent.includes('bench') && document.querySelector('#goal').textContent === 'none'",
    )
    .await;
    let back = api
        .robot("arm-1")
        .await
        .unwrap()
        .state
        .unwrap()
        .pose
        .position_m;
    for i in 0..3 {
        assert!((back[i] - at[i]).abs() < 1e-3, "{back:?} vs {at:?}");
    }
}

async fn a_phone_fits_even_a_long_territory_name(s: &Session<'_>, api: &Api) {
    // A phone.
    s.viewport(390, 844).await;
    fits(s).await;
    check_layout(s, "phone").await;

    // A territory named at length (the schema allows 64 characters) still
    // has its name inside its box, smaller or shortened.
    let long = "the territory of the person by the window, on the right";
    let mut territories = api.config().await.workspace.territories;
    territories[0].name = long.into();
    let patch = json!({ "workspace": { "territories": territories } });
    api.patch_config(&patch, "*")
        .await
        .expect("a long territory name");
    s.until(
        "the long name in the workspace view",
        &format!(
            "[...document.querySelectorAll('#workspace-view text.tname')].some((t) => t.dataset.territory === {long:?})"
        ),
    )
    .await;
    check_layout(s, "phone-long-name").await;
}

/// Teach mode: an L drawn three times with the mouse on the top view is
/// taught (the dashboard records the robot's contacts from its live stream
/// and posts them), listed, recognised when drawn again (the log says
/// `gesture:ell`, and the robot goes where it was taught to), and deleted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_teaches_a_gesture_drawn_on_the_shell() {
    let driver = Driver::start().await;
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let h = Harness::launch("arm-1", |_| {}, None, gw.running.locators.clone()).await;
    h.tared().await;
    let s = driver.session(1400, 1000).await;
    open_on_live_robot(&s, &gw).await;
    s.js(&format!(
        "sessionStorage.setItem('haptic.token', {TOKEN:?}); sessionStorage.setItem('haptic.name', 'admin'); sessionStorage.setItem('haptic.role', 'admin'); document.dispatchEvent(new Event('haptic-auth'));"
    ))
    .await;
    s.click("#gestures summary").await;
    s.until(
        "no gesture yet",
        "document.querySelector('#gesture-list').textContent.includes('none yet')",
    )
    .await;
    s.type_into("#teach-name", "ell").await;
    s.js("const t = document.querySelector('#teach-territory'); t.value = 'territory-2'; t.dispatchEvent(new Event('change')); document.querySelector('#teach-level').value = 'near';")
        .await;
    s.click("#teach-start").await;
    let ell = |x: f64, y: f64, second: f64| {
        [
            [x, y, 0.107],
            [x + 0.03, y, 0.107],
            [x + 0.03, y + second, 0.107],
        ]
    };
    for (k, second) in [0.027, 0.03, 0.033].into_iter().enumerate() {
        let mut pts = Vec::new();
        for p in ell(-0.012, -0.01, second) {
            pts.push(s.at("top", p).await);
        }
        s.drag_through(&pts).await;
        let sent = s
            .until("the L sent", "document.querySelector('#touch-msg').textContent.startsWith('sent: stroke') && document.querySelector('#touch-msg').textContent")
            .await;
        assert!(
            sent.as_str().unwrap().contains("through"),
            "a shaped stroke: {sent}"
        );
        s.js("document.querySelector('#touch-msg').textContent = ''")
            .await;
        let want = if k < 2 {
            format!("recorded {} of 3", k + 1)
        } else {
            "taught gesture:ell".to_owned()
        };
        let said = s
            .until(
                &want,
                &format!("document.querySelector('#teach-msg').textContent.includes({want:?}) && document.querySelector('#teach-msg').textContent"),
            )
            .await;
        eprintln!("teach: {said}");
    }
    s.until("the gesture listed", "document.querySelector('#gesture-list').textContent.includes('gesture:ell → territory-2 · near')")
        .await;
    // Drawn again: recognised, and the robot goes where it was taught to.
    let mut pts = Vec::new();
    for p in ell(-0.008, -0.012, 0.034) {
        pts.push(s.at("top", p).await);
    }
    s.drag_through(&pts).await;
    s.until(
        "the gesture in the log",
        "document.querySelector('#log').textContent.includes('gesture:ell')",
    )
    .await;
    s.until(
        "territory 2",
        "document.querySelector('#place').textContent.includes('territory-2')",
    )
    .await;
    s.screenshot("wide-taught-gesture").await;
    s.click("#gesture-list li[data-gesture='ell'] button").await;
    s.until(
        "the gesture deleted",
        "document.querySelector('#gesture-list').textContent.includes('none yet')",
    )
    .await;
    let errors = s.js("return window.dashboardErrors").await;
    assert_eq!(errors, json!([]), "errors on the page");
    s.quit().await;
    h.stop().await;
    gw.stop().await;
}

/// Ten fake robots on one Zenoh session, publishing the node's wire types
/// at the node's rates (state 50 Hz, wrench and contacts 100 Hz: every
/// robot is being touched all the time, a worst case for the page).
async fn fake_robots(
    locators: Vec<String>,
    n: usize,
    stop: tokio::sync::watch::Receiver<bool>,
) -> tokio::task::JoinHandle<()> {
    let zenoh = haptic_runtime::zenoh::ZenohArgs {
        connect: locators,
        ..Default::default()
    }
    .to_config("tcp/127.0.0.1:0")
    .unwrap();
    let session = zenoh::open(zenoh).await.unwrap();
    // Their sensor health: a second of the simulated armor's; fake-02's
    // with the tare's alarm.
    let health = crate::support::simulated_health(None);
    let mut alarmed = health.clone();
    alarmed.level = haptic_proto::health::HealthLevel::Error;
    alarmed.message = "not tared 12 s after start-up: shell touched during tare".into();
    alarmed.tare.alarm = Some(alarmed.message.clone());
    let mut robots = Vec::new();
    for r in 0..n {
        let id = format!("fake-{r:02}");
        let token = session
            .liveliness()
            .declare_token(keys::robot_alive(&id))
            .await
            .unwrap();
        let state = session.declare_publisher(keys::state(&id)).await.unwrap();
        let wrench = session.declare_publisher(keys::wrench(&id)).await.unwrap();
        let contact = session.declare_publisher(keys::contact(&id)).await.unwrap();
        robots.push((id, token, state, wrench, contact));
    }
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        let mut k: u64 = 0;
        while !*stop.borrow() {
            tick.tick().await;
            k += 1;
            let t = haptic_runtime::wall_clock_s();
            for (i, (id, _token, state, wrench, contact)) in robots.iter().enumerate() {
                let phase = (k as f64) * 0.01 * 2.0 + i as f64;
                let p = [0.03 * phase.cos(), 0.03 * phase.sin(), 0.107];
                let f = [0.0, 0.0, -(2.0 + 1.5 * (phase * 3.0).sin())];
                let w = msg::WrenchEvent {
                    header: Header::new(id, k, t),
                    force_n: f,
                    moment_nm: [0.0; 3],
                };
                wrench.put(msg::encode(&w).unwrap()).await.unwrap();
                let c = ContactEvent {
                    header: Header::new(id, k, t),
                    contact: haptic_proto::msg::ContactInfo {
                        phase: if k == 1 {
                            haptic_proto::ContactPhase::Start
                        } else {
                            haptic_proto::ContactPhase::Update
                        },
                        position_m: Some(p),
                        sigma_m: Some([0.0005; 3]),
                        force_n: f,
                        force_norm_n: -f[2],
                        face: Some("top".into()),
                        flags: Vec::new(),
                        follow_speed_mps: None,
                    },
                };
                contact.put(msg::encode(&c).unwrap()).await.unwrap();
                if k.is_multiple_of(2) {
                    let x = -0.3 + 0.6 * (i as f64) / (n as f64 - 1.0);
                    let st = RobotState {
                        header: Header::new(id, k / 2, t),
                        pose: Pose {
                            position_m: [x + 0.05 * phase.sin(), 0.4, 0.3],
                            rpy_rad: [0.0; 3],
                        },
                        velocity_mps: [0.0; 3],
                        acceleration_mps2: [0.0; 3],
                        motion: MotionState::Following,
                        goal: None,
                        emergency: None,
                        touched: true,
                        tared: true,
                        tare_note: None,
                        last_command: None,
                        last_command_s: None,
                        source: "fake".into(),
                        config_version: None,
                        commanded_by: None,
                        loop_stats: LoopStats::default(),
                        health: Some(if i == 2 {
                            alarmed.clone()
                        } else {
                            health.clone()
                        }),
                        envelope: None,
                        reach: None,
                    };
                    state.put(msg::encode(&st).unwrap()).await.unwrap();
                }
            }
        }
        let _ = session.close().await;
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_keeps_up_with_ten_streaming_robots() {
    let driver = Driver::start().await;
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let fakes = fake_robots(gw.running.locators.clone(), 10, stop_rx).await;

    let s = driver.session(1400, 1000).await;
    s.viewport(1400, 1000).await;
    s.goto(&crate::support::gateway::url(&gw, "/#robot=fake-03"))
        .await;
    s.until(
        "ten robots online",
        "document.querySelectorAll('#robots button.online').length === 10",
    )
    .await;
    s.until(
        "fake-03 selected and streaming",
        "window.dashboard.selected() === 'fake-03' && window.dashboardStats().samples > 20",
    )
    .await;
    // fake-02 cannot tare: its alarm, on the page whichever robot is
    // selected.
    let alarm = s
        .until(
            "the sensor alarm",
            "!document.querySelector('#alarm').hidden && document.querySelector('#alarm-list').textContent",
        )
        .await;
    assert!(
        alarm.as_str().unwrap().starts_with("fake-02: not tared"),
        "{alarm}"
    );
    s.until(
        "fake-02's button says it",
        "document.querySelector(\"#robots button[data-robot='fake-02']\").classList.contains('sensor-error')",
    )
    .await;
    // Switching robots switches the views.
    s.click("#robots button[data-robot='fake-07']").await;
    s.until(
        "fake-07's shell",
        "document.querySelector('#robot-name').textContent === 'fake-07' && document.querySelector('#contact-readout').textContent.includes('on top')",
    )
    .await;
    // Measure over about five seconds of the selected robot's 50 Hz stream,
    // once the start-up is over.
    s.js("window.dashboardStatsReset()").await;
    let before = s.js("return window.dashboardStats().samples").await;
    let target = before.as_i64().unwrap() + 250;
    s.until(
        "five more seconds of samples",
        &format!("window.dashboardStats().samples >= {target}"),
    )
    .await;
    let stats = s.js("return window.dashboardStats()").await;
    eprintln!("10 robots streaming, figures (ms): {stats}");
    check_layout(&s, "ten-robots").await;
    let errors = s.js("return window.dashboardErrors").await;
    assert_eq!(errors, json!([]), "errors on the page");
    assert_eq!(stats["robots"], 10);
    s.quit().await;
    let _ = stop_tx.send(true);
    tokio::time::timeout(Duration::from_secs(10), fakes)
        .await
        .unwrap()
        .unwrap();
    gw.stop().await;
}
