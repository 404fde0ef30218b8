//! The replay page in a real headless Chromium (Debian's `chromium`, installed by
//! scripts/setup.sh), driven over its DevTools pipe: pixels at the robots' positions against
//! the run's LEDs, scrubbing with the page's own slider, keyboard and buttons, selecting a
//! robot, damaged files, and the HD100 page's size and first-frame time.
//!
//! Without a `chromium` on PATH the tests print a loud SKIPPED line and pass, unless
//! QS_REQUIRE_CHROMIUM=1 (scripts/test.sh sets it, after setup.sh installed the browser).
//! Every browser is killed when its test ends, also on failure; every wait is bounded.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use host_sim::experiment::{Experiment, ExperimentFile};
use host_sim::replay::record::{Recording, LED_COMMITTED, LED_QUORUM};
use host_sim::replay::{replay_page, ReplayChoice};
use serde_json::{json, Value};

/// Longest wait for one DevTools answer or page condition.
const WAIT: Duration = Duration::from_secs(30);

/// The `chromium` binary, or `None` (with the loud message) when the test may skip.
fn chromium_binary() -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join("chromium"))
            .find(|c| c.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var("QS_REQUIRE_CHROMIUM").as_deref() != Ok("1"),
            "chromium is not installed but QS_REQUIRE_CHROMIUM=1: run scripts/setup.sh"
        );
        // Straight to stderr, past the test harness's capture, so the skip is seen.
        let _ = writeln!(
            std::io::stderr(),
            "\n*** SKIPPED: no `chromium` on PATH, the replay's browser tests did not run (scripts/setup.sh installs it) ***\n"
        );
    }
    found
}

/// A headless Chromium on `--remote-debugging-pipe` (commands on its fd 3, answers on its fd
/// 4, NUL-terminated JSON), attached to one page. Dropping it kills the browser.
struct Browser {
    child: Child,
    commands: File,
    answers: Receiver<Value>,
    next_id: u64,
    session: String,
    _profile: tempfile::TempDir,
}

fn pipe() -> (OwnedFd, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: `fds` is a valid array of two ints for pipe2 to fill; on success both are fresh
    // descriptors that nothing else owns, so wrapping them in OwnedFd is sound.
    unsafe {
        assert_eq!(
            libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC),
            0,
            "pipe2 failed"
        );
        (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1]))
    }
}

impl Browser {
    fn launch(binary: &Path) -> Browser {
        let profile = tempfile::tempdir().unwrap();
        let (cmd_read, cmd_write) = pipe();
        let (ans_read, ans_write) = pipe();
        let (cr, aw) = (cmd_read.as_raw_fd(), ans_write.as_raw_fd());
        let mut command = Command::new(binary);
        command
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--remote-debugging-pipe",
                "--no-first-run",
            ])
            .args([
                "--no-default-browser-check",
                "--hide-scrollbars",
                "--window-size=1280,1000",
                "--force-device-scale-factor=1",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            // Its own process group, so that dropping the browser ends its helpers too.
            .process_group(0);
        // SAFETY: between fork and exec the closure calls only fcntl and dup2, which are
        // async-signal-safe. It copies the pipe ends above fd 10 first (close-on-exec), so that
        // neither can be overwritten or be already at 3 or 4, then onto the fds 3 and 4 Chromium
        // expects; dup2 clears close-on-exec on those.
        unsafe {
            command.pre_exec(move || {
                let high_cr = libc::fcntl(cr, libc::F_DUPFD_CLOEXEC, 10);
                let high_aw = libc::fcntl(aw, libc::F_DUPFD_CLOEXEC, 10);
                if high_cr < 0
                    || high_aw < 0
                    || libc::dup2(high_cr, 3) < 0
                    || libc::dup2(high_aw, 4) < 0
                {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command.spawn().expect("chromium does not start");
        drop((cmd_read, ans_write));
        let (tx, answers) = channel();
        let mut from_browser = File::from(ans_read);
        std::thread::spawn(move || {
            let mut pending = Vec::new();
            let mut chunk = [0u8; 1 << 16];
            while let Ok(n) = from_browser.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                pending.extend_from_slice(&chunk[..n]);
                while let Some(end) = pending.iter().position(|&b| b == 0) {
                    let message: Vec<u8> = pending.drain(..=end).collect();
                    if let Ok(v) = serde_json::from_slice::<Value>(&message[..end]) {
                        if tx.send(v).is_err() {
                            return;
                        }
                    }
                }
            }
        });
        let mut b = Browser {
            child,
            commands: File::from(cmd_write),
            answers,
            next_id: 0,
            session: String::new(),
            _profile: profile,
        };
        let start = Instant::now();
        let target = loop {
            let targets = b.call("Target.getTargets", json!({}));
            let page = targets["targetInfos"]
                .as_array()
                .and_then(|t| t.iter().find(|t| t["type"] == "page").cloned());
            if let Some(p) = page {
                break p["targetId"].as_str().unwrap().to_string();
            }
            assert!(start.elapsed() < WAIT, "chromium shows no page target");
            std::thread::sleep(Duration::from_millis(100));
        };
        let attached = b.call(
            "Target.attachToTarget",
            json!({ "targetId": target, "flatten": true }),
        );
        b.session = attached["sessionId"]
            .as_str()
            .expect("no session")
            .to_string();
        b.call(
            "Emulation.setDeviceMetricsOverride",
            json!({ "width": 1280, "height": 1000, "deviceScaleFactor": 1, "mobile": false }),
        );
        b
    }

    /// Sends one command (to the page's session once attached) and waits for its answer.
    fn call(&mut self, method: &str, params: Value) -> Value {
        self.try_call(method, params)
            .unwrap_or_else(|e| panic!("{method}: {e}"))
    }

    /// [`Browser::call`], with DevTools' error answer as `Err`.
    fn try_call(&mut self, method: &str, params: Value) -> Result<Value, String> {
        self.next_id += 1;
        let id = self.next_id;
        let mut message = json!({ "id": id, "method": method, "params": params });
        if !self.session.is_empty() {
            message["sessionId"] = json!(self.session);
        }
        let mut bytes = serde_json::to_vec(&message).unwrap();
        bytes.push(0);
        self.commands
            .write_all(&bytes)
            .expect("chromium closed its command pipe");
        let deadline = Instant::now() + WAIT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.answers.recv_timeout(left) {
                Ok(v) if v["id"] == id => {
                    return match v.get("error") {
                        Some(e) => Err(e.to_string()),
                        None => Ok(v["result"].clone()),
                    };
                }
                Ok(_) => {} // events and other answers
                Err(RecvTimeoutError::Timeout) => panic!("{method}: no answer within {WAIT:?}"),
                Err(RecvTimeoutError::Disconnected) => panic!("{method}: chromium exited"),
            }
        }
    }

    /// Evaluates `expression` in the page and returns its value (JSON).
    fn eval(&mut self, expression: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({ "expression": expression, "returnByValue": true, "awaitPromise": true }),
        );
        assert!(
            r.get("exceptionDetails").is_none(),
            "{expression}: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    /// Polls `expression` until it is true (an evaluation failing while the page navigates
    /// counts as false); panics after [`WAIT`].
    fn wait_for(&mut self, expression: &str) {
        let start = Instant::now();
        let params = json!({ "expression": expression, "returnByValue": true });
        while self
            .try_call("Runtime.evaluate", params.clone())
            .map(|r| r["result"]["value"].clone())
            != Ok(json!(true))
        {
            assert!(start.elapsed() < WAIT, "page never reached: {expression}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Opens `path` (with `#hash`) and waits until the page is ready or shows an error;
    /// returns the wall time from the navigation command to that point.
    fn open(&mut self, path: &Path, hash: &str) -> Duration {
        // Through about:blank, so that a new hash on the same file loads it again.
        self.call("Page.navigate", json!({ "url": "about:blank" }));
        self.wait_for("location.href === 'about:blank'");
        let start = Instant::now();
        self.call(
            "Page.navigate",
            json!({ "url": format!("file://{}#{hash}", path.display()) }),
        );
        self.wait_for("location.protocol === 'file:' && document.readyState !== 'loading' && (document.body.dataset.ready === '1' || 'error' in document.body.dataset)");
        start.elapsed()
    }

    fn body(&mut self, attribute: &str) -> String {
        self.eval(&format!("document.body.dataset.{attribute} ?? ''"))
            .as_str()
            .unwrap_or("")
            .to_string()
    }

    fn click(&mut self, x: f64, y: f64) {
        for kind in ["mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({ "type": kind, "x": x, "y": y, "button": "left", "clickCount": 1 }),
            );
        }
    }

    fn key(&mut self, key: &str, code: u32) {
        for kind in ["keyDown", "keyUp"] {
            self.call(
                "Input.dispatchKeyEvent",
                json!({ "type": kind, "key": key, "code": key, "windowsVirtualKeyCode": code }),
            );
        }
    }

    /// A PNG screenshot of the viewport, as (width, RGB bytes).
    fn screenshot(&mut self) -> (usize, Vec<u8>, Vec<u8>) {
        let shot = self.call("Page.captureScreenshot", json!({ "format": "png" }));
        let png_bytes = base64_decode(shot["data"].as_str().unwrap());
        let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes.clone()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let channels = info.color_type.samples();
        let rgb = buf[..info.buffer_size()]
            .chunks(channels)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        (info.width as usize, rgb, png_bytes)
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if let Ok(pid) = i32::try_from(self.child.id()) {
            // SAFETY: kill has no memory effects; -pid names the group this browser leads
            // (process_group(0) at spawn), which holds only it and its helpers.
            unsafe {
                libc::kill(-pid, libc::SIGKILL);
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let digits: Vec<u8> = text.bytes().filter(|&c| c != b'=').map(value).collect();
    let mut out = Vec::with_capacity(digits.len() * 3 / 4);
    for c in digits.chunks(4) {
        let w = c
            .iter()
            .enumerate()
            .fold(0u32, |w, (i, &d)| w | (d as u32) << (18 - 6 * i));
        out.extend(&w.to_be_bytes()[1..c.len()]);
    }
    out
}

fn hd25(duration_s: u32) -> Experiment {
    let mut f = ExperimentFile::paper(&["hd25".into()]).unwrap();
    f.duration_s = duration_s;
    f.resolve().unwrap()
}

/// The page's mapping from the run's millimetres to viewport pixels, as it reports it.
struct ArenaMap {
    left: f64,
    top: f64,
    scale: f64,
    height_mm: f64,
}

impl ArenaMap {
    fn read(b: &mut Browser) -> ArenaMap {
        let v: Vec<f64> = b
            .body("arena")
            .split(',')
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(v.len(), 4, "data-arena");
        ArenaMap {
            left: v[0],
            top: v[1],
            scale: v[2],
            height_mm: v[3],
        }
    }
    fn px(&self, x_mm: u16, y_mm: u16) -> (f64, f64) {
        (
            self.left + x_mm as f64 * self.scale,
            self.top + (self.height_mm - y_mm as f64) * self.scale,
        )
    }
}

/// The LED colour the page must draw for an LED byte: kilolib levels 0..=3 on 0..=255.
fn led_rgb(b: u8) -> [u8; 3] {
    let level = |v: u8| [0u8, 85, 170, 255][(v & 3) as usize];
    [level(b), level(b >> 2), level(b >> 4)]
}

/// Robots whose centre no robot drawn later can cover at `step` (disk, halo, heading line).
fn uncovered(rec: &Recording, map: &ArenaMap, step: usize) -> Vec<usize> {
    let r_px = 16.5 * map.scale;
    let at = |i: usize| {
        map.px(
            rec.x_mm[i * rec.steps + step],
            rec.y_mm[i * rec.steps + step],
        )
    };
    (0..rec.n)
        .filter(|&i| {
            let (xi, yi) = at(i);
            (i + 1..rec.n).all(|j| {
                let (xj, yj) = at(j);
                (xi - xj).hypot(yi - yj) > r_px + 5.0
            })
        })
        .collect()
}

/// Checks the screenshot's pixel at every uncovered robot's centre against its LED at `step`;
/// returns how many robots were checked and how many distinct colours they showed.
fn check_pixels(b: &mut Browser, rec: &Recording, step: usize) -> (usize, usize) {
    let map = ArenaMap::read(b);
    let (width, rgb, _) = b.screenshot();
    let pixel = |x: f64, y: f64| {
        let k = (y.floor() as usize * width + x.floor() as usize) * 3;
        [rgb[k], rgb[k + 1], rgb[k + 2]]
    };
    let close = |a: [u8; 3], e: [u8; 3]| a.iter().zip(e).all(|(&a, e)| a.abs_diff(e) <= 3);
    let checked = uncovered(rec, &map, step);
    let mut colours = std::collections::BTreeSet::new();
    for &i in &checked {
        let k = i * rec.steps + step;
        let (x, y) = map.px(rec.x_mm[k], rec.y_mm[k]);
        let expect = led_rgb(rec.led[k]);
        let got = pixel(x, y);
        assert!(
            close(got, expect),
            "robot {i} at step {step}: pixel ({x:.1}, {y:.1}) is {got:?}, its LED is {expect:?}"
        );
        colours.insert(expect);
    }
    // The walls and an empty patch of floor, to show the mapping is the page's.
    assert!(
        close(pixel(map.left - 2.0, map.top + 50.0), [0x37, 0x47, 0x4f]),
        "wall left of the arena"
    );
    (checked.len(), colours.len())
}

#[test]
fn pixels_scrubbing_and_selection_in_chromium() {
    let Some(chromium) = chromium_binary() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let exp = hd25(120);
    let (html, rec) = replay_page(&exp, "hd25", 2, &ReplayChoice::default()).unwrap();
    let page = dir.path().join("hd25.html");
    std::fs::write(&page, &html).unwrap();
    let mut b = Browser::launch(&chromium);

    // A fixed time from the address: #t=61.3 is step 613.
    b.open(&page, "t=61.3");
    assert_eq!(b.body("ready"), "1", "error: {}", b.body("error"));
    assert_eq!(b.body("robots"), "25");
    assert_eq!(b.body("step"), "613");
    let (checked, colours) = check_pixels(&mut b, &rec, 613);
    assert!(
        checked >= 15,
        "only {checked} of 25 robots were free to check"
    );
    assert!(
        colours >= 2,
        "every checked robot had the same LED colour: the check cannot tell states apart"
    );

    // Scrub by clicking the page's own slider at 3/4 of its width.
    let s: Value = serde_json::from_str(
        b.eval("JSON.stringify(document.getElementById('slider').getBoundingClientRect())")
            .as_str()
            .unwrap(),
    )
    .unwrap();
    let (left, width, mid) = (
        s["left"].as_f64().unwrap(),
        s["width"].as_f64().unwrap(),
        s["top"].as_f64().unwrap() + s["height"].as_f64().unwrap() / 2.0,
    );
    b.click(left + 0.75 * width, mid);
    let step: usize = b.body("step").parse().unwrap();
    let expect = 0.75 * (rec.steps - 1) as f64;
    assert!(
        (step as f64 - expect).abs() < 0.03 * rec.steps as f64,
        "slider click at 3/4 gave step {step}, expected about {expect}"
    );
    let check_dom = |b: &mut Browser, step: usize| {
        assert_eq!(b.body("step"), step.to_string());
        assert_eq!(
            b.eval("document.getElementById('slider').value"),
            json!(step.to_string())
        );
        assert_eq!(b.body("time"), format!("{:.1}", step as f64 / 10.0));
        let quorum = (0..rec.n)
            .filter(|&i| rec.led[i * rec.steps + step] & LED_QUORUM != 0)
            .count();
        let committed = (0..rec.n)
            .filter(|&i| rec.led[i * rec.steps + step] & LED_COMMITTED != 0)
            .count();
        assert_eq!(
            b.body("quorum"),
            quorum.to_string(),
            "b_q count at step {step}"
        );
        assert_eq!(b.body("committed"), committed.to_string());
        let clock = b.eval("document.getElementById('clock').textContent");
        assert!(
            clock
                .as_str()
                .unwrap()
                .contains(&format!("t = {:.1} s", step as f64 / 10.0)),
            "{clock}"
        );
    };
    check_dom(&mut b, step);
    let (checked, _) = check_pixels(&mut b, &rec, step);
    assert!(checked >= 15);
    // The slider has focus now: the arrow key moves one step.
    b.key("ArrowRight", 39);
    check_dom(&mut b, step + 1);
    let step = step + 1;

    // Click an uncovered robot: its receptions of the last second and its buffer.
    let map = ArenaMap::read(&mut b);
    let i = *uncovered(&rec, &map, step).first().unwrap();
    let (x, y) = map.px(
        rec.x_mm[i * rec.steps + step],
        rec.y_mm[i * rec.steps + step],
    );
    b.click(x, y);
    assert_eq!(b.body("selected"), i.to_string());
    let mut first = 0usize;
    let mut rx = 0;
    for s in 0..=step {
        let count = rec.rx_per_step[s] as usize;
        if s + 10 > step {
            rx += rec.rx_to[first..first + count]
                .iter()
                .filter(|&&to| to as usize == i)
                .count();
        }
        first += count;
    }
    assert_eq!(
        b.body("selectedRx"),
        rx.to_string(),
        "robot {i}'s receptions in the last second"
    );
    assert_eq!(
        b.body("selectedBuffer"),
        rec.buffer_len[i * rec.seconds + step / 10].to_string()
    );
    let listed = b.eval("document.querySelectorAll('#rx-list li:not(.muted)').length");
    assert_eq!(listed, json!(rx));

    // Play, then pause, with the page's button.
    let p: Value = serde_json::from_str(
        b.eval("JSON.stringify(document.getElementById('play').getBoundingClientRect())")
            .as_str()
            .unwrap(),
    )
    .unwrap();
    let (bx, by) = (
        p["left"].as_f64().unwrap() + 10.0,
        p["top"].as_f64().unwrap() + 8.0,
    );
    b.click(bx, by);
    b.wait_for(&format!("Number(document.body.dataset.step) > {step}"));
    b.click(bx, by);
    assert_eq!(b.body("playing"), "0");
    let paused: usize = b.body("step").parse().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        b.body("step"),
        paused.to_string(),
        "still moving after pause"
    );
    check_dom(&mut b, paused);
}

#[test]
fn damaged_pages_say_so_in_chromium() {
    let Some(chromium) = chromium_binary() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (html, _) = replay_page(&hd25(30), "hd25", 0, &ReplayChoice::default()).unwrap();
    let start = html.find("id=\"data\">").unwrap() + "id=\"data\">".len();
    let end = start + html[start..].find("</script>").unwrap();
    let data = &html[start..end];
    let flipped = {
        let mut d = data.as_bytes().to_vec();
        let k = d.len() / 2;
        d[k] = if d[k] == b'A' { b'B' } else { b'A' };
        String::from_utf8(d).unwrap()
    };
    let cases = [
        (
            "data block cut in half",
            format!(
                "{}{}{}",
                &html[..start],
                &data[..data.len() / 2],
                &html[end..]
            ),
        ),
        (
            "file truncated inside the data block",
            html[..start + data.len() / 2].to_string(),
        ),
        (
            "one character changed",
            format!("{}{}{}", &html[..start], flipped, &html[end..]),
        ),
        (
            "data block removed",
            format!(
                "{}{}",
                &html[..start - "<script type=\"application/octet-stream\" id=\"data\">".len()],
                "</body></html>"
            ),
        ),
    ];
    let mut b = Browser::launch(&chromium);
    for (name, text) in &cases {
        let page = dir.path().join("damaged.html");
        std::fs::write(&page, text).unwrap();
        b.open(&page, "");
        let error = b.body("error");
        assert!(!error.is_empty(), "{name}: no error reported");
        assert_ne!(b.body("ready"), "1", "{name}");
        let shown = b.eval("document.getElementById('error').hidden === false && document.getElementById('error').innerText");
        let shown = shown
            .as_str()
            .unwrap_or_else(|| panic!("{name}: error not visible"));
        assert!(
            shown.contains("cannot be shown")
                && (shown.contains("damaged")
                    || shown.contains("truncated")
                    || shown.contains("missing")),
            "{name}: {shown}"
        );
        assert_eq!(
            b.body("robots"),
            "25",
            "{name}: the metadata still says how many robots"
        );
    }
    // The intact page loads in the same browser (the damage, not the browser, made the errors).
    let page = dir.path().join("intact.html");
    std::fs::write(&page, &html).unwrap();
    b.open(&page, "");
    assert_eq!(b.body("ready"), "1");
    assert_eq!(b.body("error"), "");
}

/// The figures: size <= 10 MB and first frame within 2 s for a 900 s HD100 run.
#[test]
fn hd100_page_size_and_first_frame_in_chromium() {
    let Some(chromium) = chromium_binary() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let exp = ExperimentFile::paper(&["hd100".into()])
        .unwrap()
        .resolve()
        .unwrap();
    let (html, rec) = replay_page(&exp, "hd100", 0, &ReplayChoice::default()).unwrap();
    let page = dir.path().join("hd100.html");
    std::fs::write(&page, &html).unwrap();
    assert!(
        html.len() <= 10_000_000,
        "HD100 page is {} bytes",
        html.len()
    );
    let mut b = Browser::launch(&chromium);
    let wall = b.open(&page, "t=450");
    assert_eq!(b.body("ready"), "1", "error: {}", b.body("error"));
    let first_frame_ms: f64 = b.body("firstFrameMs").parse().unwrap();
    eprintln!(
        "hd100 900 s replay: {} bytes ({:.2} MB), {} receptions; first frame {first_frame_ms} ms after navigation start (page clock), {} ms wall from the navigate command",
        html.len(),
        html.len() as f64 / 1e6,
        rec.rx_from.len(),
        wall.as_millis()
    );
    assert!(
        first_frame_ms <= 2000.0,
        "first frame after {first_frame_ms} ms"
    );
    let (checked, _) = check_pixels(&mut b, &rec, 4500);
    assert!(checked >= 50, "only {checked} of 100 robots free to check");
    if let Ok(shot) = std::env::var("QS_REPLAY_SCREENSHOT") {
        b.open(&page, "t=300&robot=5");
        let (_, _, png) = b.screenshot();
        std::fs::write(&shot, png).unwrap();
    }
}
