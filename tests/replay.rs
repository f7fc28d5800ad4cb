//! The 3D replay page `replay.html` of `tandem run` and `tandem compare`:
//! its data equal the CSV, it refers to nothing outside itself, and a real
//! browser (headless Chromium) draws the robot, differently at two times.
//!
//! The browser tests need `chromium` on the PATH (CI installs it, see
//! `.ci/run`); without it they fail, unless `TANDEM_SKIP_BROWSER=1` is set.
//! Their screenshots are kept in `<target>/tmp/replay-screenshots/`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use tandem::replay::{DIGITS, TIME_DIGITS, embedded_json, fmt_sig};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty folder under the test target's temporary folder (the
/// same one each time: the outputs of the last run stay there to look at).
fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("replay-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn tandem(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_tandem")).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "tandem {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `tandem run` of a shipped scenario into a fresh folder.
fn run_scenario(file: &str, name: &str) -> PathBuf {
    let dir = fresh_dir(name);
    let problem = root().join("problems").join(file);
    tandem(&[
        "run",
        problem.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    dir
}

fn page_data(html_path: &Path) -> (String, Value) {
    let html = std::fs::read_to_string(html_path).unwrap();
    let json = embedded_json(&html).expect("the page has its data block");
    let data: Value = serde_json::from_str(json).unwrap();
    (html, data)
}

fn numbers(v: &Value) -> Vec<Option<f64>> {
    v.as_array().unwrap().iter().map(Value::as_f64).collect()
}

/// The CSV as (header, rows of fields).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    (header, rows)
}

/// `page` is the CSV field printed to `digits` significant digits (empty
/// field = null).
fn assert_printed(page: Option<f64>, field: &str, digits: usize, what: &str) {
    if field.is_empty() {
        assert_eq!(page, None, "{what}: empty in the CSV");
        return;
    }
    let csv: f64 = field.parse().unwrap();
    let printed: Option<f64> = fmt_sig(csv, digits).parse().ok();
    match (page, printed) {
        (Some(p), Some(c)) => assert!((p - c).abs() <= 1e-12 * c.abs(), "{what}: page {p}, CSV {field}"),
        (None, None) => {}
        other => panic!("{what}: page/CSV {other:?}, CSV field {field}"),
    }
}

/// Checks the page's rows against the CSV's rows at the page's steps.
fn assert_data_equals_csv(dir: &Path) -> Vec<usize> {
    let (_, data) = page_data(&dir.join("replay.html"));
    let (header, rows) = read_csv(&dir.join("trajectory.csv"));
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("column {name}"))
    };
    let runs = data["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1);
    let run = &runs[0];
    let steps: Vec<usize> = numbers(&run["step"]).iter().map(|s| s.unwrap() as usize).collect();
    assert_eq!(steps[0], 0);
    assert_eq!(*steps.last().unwrap(), rows.len() - 1, "the last row is shown");
    assert!(steps.windows(2).all(|w| w[0] < w[1]));
    let q_names: Vec<&str> = data["robot"]["q_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let u_names: Vec<&str> = data["robot"]["u_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let (nq, nu) = (q_names.len(), u_names.len());
    let t = numbers(&run["t"]);
    let q = numbers(&run["q"]);
    let u = numbers(&run["u"]);
    assert_eq!(q.len(), nq * steps.len());
    assert_eq!(u.len(), nu * steps.len());
    let statuses: Vec<&str> = run["statuses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let status = numbers(&run["status"]);
    let stuck = numbers(&run["stuck"]);
    let scalar = ["error_norm", "manipulability", "arm_manipulability", "min_distance"].map(|k| (k, numbers(&run[k])));
    for (i, &k) in steps.iter().enumerate() {
        let row = &rows[k];
        assert_printed(t[i], &row[col("t")], TIME_DIGITS, &format!("t of step {k}"));
        for (j, name) in q_names.iter().enumerate() {
            assert_printed(
                q[i * nq + j],
                &row[col(&format!("q_{name}"))],
                DIGITS,
                &format!("q_{name} of step {k}"),
            );
        }
        for (j, name) in u_names.iter().enumerate() {
            assert_printed(
                u[i * nu + j],
                &row[col(&format!("u_{name}"))],
                DIGITS,
                &format!("u_{name} of step {k}"),
            );
        }
        for (key, values) in &scalar {
            assert_printed(values[i], &row[col(key)], DIGITS, &format!("{key} of step {k}"));
        }
        assert_eq!(
            statuses[status[i].unwrap() as usize],
            row[col("status")],
            "status of step {k}"
        );
        assert_eq!(stuck[i].unwrap().to_string(), row[col("stuck")], "stuck of step {k}");
    }
    steps
}

#[test]
fn the_page_data_equal_the_csv() {
    // S1 (1801 steps): every step is in the page.
    let dir = run_scenario("s1_whiteboard_qp.toml", "s1-data");
    let steps = assert_data_equals_csv(&dir);
    assert_eq!(steps, (0..1801).collect::<Vec<_>>());
    // A run longer than the figures' cap (G0 over 60 s: 6001 steps) is
    // decimated like the figures: evenly spaced steps, and the last one.
    let text = std::fs::read_to_string(root().join("problems/g0_blackboard.toml"))
        .unwrap()
        .replace("robots/", &format!("{}/", root().join("problems/robots").display()));
    let dir = fresh_dir("g0-long");
    let file = dir.join("g0_long.toml");
    let long = regex_free_set(&text, "duration", "60.0");
    std::fs::write(&file, long).unwrap();
    let out = dir.join("out");
    tandem(&["run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    let steps = assert_data_equals_csv(&out);
    let stride = steps[1] - steps[0];
    assert!(stride > 1 && steps.len() <= 2 * tandem::report::Decimator::CAP + 1);
    assert!(steps[..steps.len() - 1].windows(2).all(|w| w[1] - w[0] == stride));
}

/// `text` with the `[simulation]` table's `key = …` line set to `value`.
fn regex_free_set(text: &str, key: &str, value: &str) -> String {
    let mut in_sim = false;
    text.lines()
        .map(|l| {
            if l.starts_with('[') {
                in_sim = l.trim() == "[simulation]";
            }
            if in_sim && l.trim_start().starts_with(&format!("{key} ")) {
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_page_refers_to_nothing_outside_itself() {
    let dir = run_scenario("s1_whiteboard_qp.toml", "s1-offline");
    let (html, data) = page_data(&dir.join("replay.html"));
    let lower = html.to_lowercase();
    for banned in [
        "http://",
        "https://",
        "//cdn",
        "src=",
        "href=",
        "url(",
        "@import",
        "import(",
        "fetch(",
        "xmlhttprequest",
        "websocket",
        "eventsource",
        "sendbeacon",
        "<link",
        "<iframe",
        "<img",
        "<object",
        "<embed",
    ] {
        assert!(!lower.contains(banned), "the page contains {banned:?}");
    }
    assert!(html.contains("Content-Security-Policy\" content=\"default-src 'none'"));
    // One page with its styles, its program and its data inline.
    assert_eq!(html.matches("<script").count(), 2);
    assert!(html.contains("<style>"));
    // The header's facts.
    assert_eq!(data["scenario"]["name"], "s1_whiteboard_qp");
    assert_eq!(data["robot"]["name"], "frankie");
    assert_eq!(data["runs"][0]["label"], "qp");
    assert_eq!(data["scenario"]["stopping_distance"], 0.03);
    // Size: a whole 1801-step Frankie run in well under 2 MB.
    assert!(html.len() < 2_000_000, "{} bytes", html.len());
}

#[test]
fn compare_writes_one_page_with_both_runs() {
    let dir = fresh_dir("s1-compare");
    let problem = root().join("problems/s1_whiteboard_qp.toml");
    tandem(&["compare", problem.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    let (_, data) = page_data(&dir.join("replay.html"));
    let labels: Vec<&str> = data["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, ["pinv", "qp"]);
    for side in ["pinv", "qp"] {
        let (_, d) = page_data(&dir.join(side).join("replay.html"));
        assert_eq!(d["runs"][0]["label"], side);
    }
    // The pseudo-inverse side's command bounds are the robot's limits
    // (Frankie: |v| ≤ 1 m/s, |ω| ≤ 1.5 rad/s).
    assert_eq!(data["runs"][0]["u_upper"][0], 1.0);
    assert_eq!(data["runs"][0]["u_upper"][1], 1.5);
}

/// Float32 numbers of a page's `frames`.
fn decode_frames(b64: &str) -> Vec<f32> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let mut bytes = vec![];
    for chunk in b64.as_bytes().chunks(4) {
        let n = chunk.iter().enumerate().fold(0u32, |n, (k, &c)| {
            if c == b'=' {
                n
            } else {
                n | u32::from(value(c)) << (18 - 6 * k)
            }
        });
        let len = chunk.iter().filter(|&&c| c != b'=').count() - 1;
        bytes.extend(&[(n >> 16) as u8, (n >> 8) as u8, n as u8][..len]);
    }
    bytes
        .chunks(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

#[test]
fn the_page_has_every_obstacle_shape_and_moving_obstacles_at_their_pose_of_the_moment() {
    let dir = fresh_dir("shapes");
    let robot = root().join("problems/robots/pmm2r.toml");
    let scenario = format!(
        r#"
name = "shapes"
robot = "{}"
[initial]
q = [0.0, 0.0, 0.0, 0.785398, 1.570796]
[task]
kind = "planar_position"
gain = 2.0
[trajectory]
kind = "line"
start = [0.0, 0.7071, 0.0]
end = [1.0, 0.7071, 0.0]
duration = 2.0
[controller]
kind = "pinv"
[simulation]
dt = 0.01
duration = 2.0
[[obstacles]]
name = "rolling ball"
shape = "ball"
radius = 0.1
xyz = [2.0, -1.0, 0.1]
velocity = [0.0, 0.5, 0.0]
[[obstacles]]
name = "cube"
shape = "convex"
points = [[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0.2, 0.2, 0], [0, 0, 0.2], [0.2, 0, 0.2], [0, 0.2, 0.2], [0.2, 0.2, 0.2], [0.1, 0.1, 0.1]]
xyz = [-1.0, 1.0, 0.0]
[[obstacles]]
name = "post"
shape = "capsule"
radius = 0.05
height = 0.5
xyz = [-1.0, -1.0, 0.3]
[[obstacles]]
name = "wall"
shape = "half_space"
normal = [1.0, 0.0, 0.0]
xyz = [-2.0, 0.0, 0.0]
"#,
        robot.display()
    );
    let file = dir.join("shapes.toml");
    std::fs::write(&file, scenario).unwrap();
    let out = dir.join("out");
    tandem(&["run", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    let (_, data) = page_data(&out.join("replay.html"));
    let obstacles = data["obstacles"].as_array().unwrap();
    let shapes: Vec<&str> = obstacles.iter().map(|o| o["shape"].as_str().unwrap()).collect();
    assert_eq!(shapes, ["ball", "convex", "capsule", "half_space"]);
    assert_eq!(obstacles[1]["triangles"].as_array().unwrap().len(), 12, "a cube's hull");
    assert_eq!(obstacles[0]["moving"], 0);
    assert!(obstacles[1]["moving"].is_null());
    let run = &data["runs"][0];
    let layout = &run["layout"];
    let stride = layout["stride"].as_u64().unwrap() as usize;
    let frames = decode_frames(run["frames"].as_str().unwrap());
    let t = numbers(&run["t"]);
    assert_eq!(frames.len(), stride * t.len());
    let (ob, ee, bodies) = (
        layout["obstacles"].as_u64().unwrap() as usize,
        layout["ee"].as_u64().unwrap() as usize,
        layout["bodies"].as_u64().unwrap() as usize,
    );
    let n_bodies = data["robot"]["bodies"].as_array().unwrap().len();
    for (i, t) in t.iter().enumerate() {
        let t = t.unwrap();
        let f = &frames[i * stride..(i + 1) * stride];
        // The ball at Obstacle::pose_at(t).
        let expected = [2.0, -1.0 + 0.5 * t, 0.1];
        for k in 0..3 {
            assert!((f64::from(f[ob + k]) - expected[k]).abs() < 1e-5, "ball at t = {t}");
        }
        // The last arm body ends at the EE.
        let last = bodies + 6 * (n_bodies - 1) + 3;
        for k in 0..3 {
            assert!((f[last + k] - f[ee + k]).abs() < 1e-5);
        }
    }
}

// ---------------------------------------------------------------------------
// Headless Chromium.

/// The `chromium` executable, or `None` when the browser tests are skipped
/// with `TANDEM_SKIP_BROWSER=1`; panics when it is missing otherwise.
fn chromium() -> Option<PathBuf> {
    let found = std::env::var_os("PATH")
        .map(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join("chromium"))
                .find(|p| p.is_file())
        })
        .unwrap_or_default();
    match found {
        Some(p) => Some(p),
        None if std::env::var("TANDEM_SKIP_BROWSER").is_ok_and(|v| v == "1") => {
            eprintln!("chromium not found: browser test skipped (TANDEM_SKIP_BROWSER=1)");
            None
        }
        None => panic!(
            "the browser test needs `chromium` on the PATH (Debian: apt-get install -y chromium; \
             .ci/run installs it); set TANDEM_SKIP_BROWSER=1 to skip it"
        ),
    }
}

/// Runs headless Chromium on `url` with `extra` arguments; returns stdout.
/// WebGL comes from SwiftShader (`--disable-gpu`; recent versions want
/// `--enable-unsafe-swiftshader` for it); `--virtual-time-budget` lets the
/// page load and draw before the screenshot or the DOM dump is taken.
fn run_chromium(chromium: &Path, url: &str, extra: &[String]) -> String {
    run_chromium_for(chromium, url, extra, 5000)
}

/// As [`run_chromium`] with a virtual-time budget of `budget_ms` (a playing
/// page draws frames all along, and each costs real time in SwiftShader).
fn run_chromium_for(chromium: &Path, url: &str, extra: &[String], budget_ms: u32) -> String {
    let profile = tempdir_in_target("chromium-profile");
    // stdout goes to a file: a pipe left unread while waiting would fill
    // up with a large DOM dump and stall the browser.
    let stdout_path = profile.with_extension("stdout");
    let stdout = std::fs::File::create(&stdout_path).unwrap();
    let mut child = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-unsafe-swiftshader",
            "--window-size=1200,900",
            "--hide-scrollbars",
        ])
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("chromium did not finish within 60 s on {url}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = std::fs::read(&stdout_path).unwrap();
    let _ = std::fs::remove_dir_all(&profile);
    let _ = std::fs::remove_file(&stdout_path);
    String::from_utf8_lossy(&out).into_owned()
}

fn tempdir_in_target(name: &str) -> PathBuf {
    static COUNT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// An RGB image.
struct Image {
    width: usize,
    height: usize,
    rgb: Vec<[u8; 3]>,
}

impl Image {
    fn read(path: &Path) -> Image {
        let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
        let mut decoder = png::Decoder::new(file);
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => panic!("unexpected PNG colour type {other:?}"),
        };
        let (width, height) = (info.width as usize, info.height as usize);
        let rgb = (0..width * height)
            .map(|i| {
                let (y, x) = (i / width, i % width);
                let p = &buf[y * info.line_size + x * channels..];
                [p[0], p[1], p[2]]
            })
            .collect();
        Image { width, height, rgb }
    }

    fn at(&self, x: usize, y: usize) -> [u8; 3] {
        self.rgb[y * self.width + x]
    }

    /// The bounding box (x0, y0, x1, y1) of the pixels of `color`: the 3D
    /// view is the part of the page cleared to its background colour.
    fn bbox_of(&self, color: [u8; 3]) -> Option<(usize, usize, usize, usize)> {
        let mut b: Option<(usize, usize, usize, usize)> = None;
        for y in 0..self.height {
            for x in 0..self.width {
                if self.at(x, y) == color {
                    b = Some(match b {
                        None => (x, y, x, y),
                        Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
                    });
                }
            }
        }
        b
    }

    /// Centres of the solid `size`×`size` blocks of pixels that satisfy
    /// `is` inside the region (a body, not a line, of that colour).
    fn solid_blocks(
        &self,
        region: (usize, usize, usize, usize),
        size: usize,
        is: impl Fn([u8; 3]) -> bool,
    ) -> Vec<(usize, usize)> {
        let (x0, y0, x1, y1) = region;
        let mask: Vec<bool> = self.rgb.iter().map(|p| is(*p)).collect();
        let mut out = vec![];
        for y in (y0..y1.saturating_sub(size)).step_by(2) {
            for x in (x0..x1.saturating_sub(size)).step_by(2) {
                if (0..size).all(|dy| (0..size).all(|dx| mask[(y + dy) * self.width + x + dx])) {
                    out.push((x + size / 2, y + size / 2));
                }
            }
        }
        out
    }
}

/// Pixels of a colour of the given hue family, as the page's lighting shades
/// it: the colour (r, g, b) scaled by 0.3–1.1, ratios kept within `tol`.
fn shade_of(base: [u8; 3], tol: f64) -> impl Fn([u8; 3]) -> bool {
    move |p: [u8; 3]| {
        let (bmax, pmax) = (
            f64::from(*base.iter().max().unwrap()),
            f64::from(*p.iter().max().unwrap()),
        );
        if pmax < 0.3 * bmax {
            return false;
        }
        (0..3).all(|k| (f64::from(p[k]) / pmax - f64::from(base[k]) / bmax).abs() < tol)
    }
}

/// The page's view background (the WebGL clear colour 0.984, 0.984, 0.988).
const VIEW_BACKGROUND: [u8; 3] = [251, 251, 252];

fn centroid(points: &[(usize, usize)]) -> (f64, f64) {
    let n = points.len() as f64;
    (
        points.iter().map(|p| p.0 as f64).sum::<f64>() / n,
        points.iter().map(|p| p.1 as f64).sum::<f64>() / n,
    )
}

/// Screenshot of `html#fragment`, after checking with a DOM dump that the
/// page's program ran without an error and has a WebGL context.
fn shoot(chromium: &Path, html: &Path, fragment: &str, png: &Path) -> Image {
    shoot_with_dom(chromium, html, fragment, png).0
}

/// As [`shoot`], with the DOM dump.
fn shoot_with_dom(chromium: &Path, html: &Path, fragment: &str, png: &Path) -> (Image, String) {
    let url = format!("file://{}#{fragment}", html.display());
    let dom = run_chromium(chromium, &url, &["--dump-dom".into()]);
    let body = dom
        .find("<body")
        .map(|i| &dom[i..i + dom[i..].find('>').unwrap_or(0)])
        .expect("a <body> in the DOM dump");
    assert!(!body.contains("data-error"), "the page reported an error: {body}");
    assert!(
        body.contains("data-ready=\"1\""),
        "the page did not finish drawing: {body}"
    );
    assert!(
        body.contains("data-webgl=\"1\""),
        "no WebGL context in headless Chromium: {body}"
    );
    let _ = std::fs::remove_file(png);
    run_chromium(chromium, &url, &[format!("--screenshot={}", png.display())]);
    assert!(png.exists(), "chromium wrote no screenshot {}", png.display());
    (Image::read(png), dom)
}

/// The time shown by the page (`t = 1.63 s / …` in #time) in a DOM dump.
fn shown_time(dom: &str) -> f64 {
    let at = dom.find("id=\"time\">t = ").expect("the time readout") + "id=\"time\">t = ".len();
    dom[at..].split(' ').next().unwrap().parse().unwrap()
}

fn screenshot_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay-screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn headless_chromium_draws_the_robot_at_two_times() {
    let Some(chromium) = chromium() else { return };
    let dir = run_scenario("s1_whiteboard_qp.toml", "s1-browser");
    let html = dir.join("replay.html");
    let shots = screenshot_dir();
    let (a, dom_a) = shoot_with_dom(&chromium, &html, "t=1.0", &shots.join("s1_qp_t1.png"));
    let (b, dom_b) = shoot_with_dom(&chromium, &html, "t=12.0", &shots.join("s1_qp_t12.png"));
    assert_eq!(
        (shown_time(&dom_a), shown_time(&dom_b)),
        (1.0, 12.0),
        "the deep links' times are shown"
    );
    assert_eq!((a.width, a.height), (1200, 900));
    // The 3D view: wide, in the upper half of the page.
    let view = a.bbox_of(VIEW_BACKGROUND).expect("the 3D view is drawn");
    assert!(
        view.2 - view.0 > 900 && view.3 - view.1 > 250 && view.1 < 300,
        "view {view:?}"
    );
    // The platform (orange, as the platform path of topview.svg) is drawn
    // as a solid body in the view at both times, and it has moved.
    let orange = shade_of([255, 127, 14], 0.12);
    let pa = a.solid_blocks(view, 10, &orange);
    let pb = b.solid_blocks(view, 10, &orange);
    assert!(
        pa.len() > 20 && pb.len() > 20,
        "platform blocks: {} and {}",
        pa.len(),
        pb.len()
    );
    let (ca, cb) = (centroid(&pa), centroid(&pb));
    assert!(
        (ca.0 - cb.0).hypot(ca.1 - cb.1) > 15.0,
        "the platform moved between t = 1 s and t = 12 s: {ca:?} → {cb:?}"
    );
    // The arm (slate capsules) is drawn above the platform at t = 12 s.
    let arm = b.solid_blocks(view, 6, shade_of([95, 107, 120], 0.06));
    assert!(
        arm.iter().any(|p| (p.1 as f64) < cb.1 - 20.0),
        "arm blocks above the platform: {}",
        arm.len()
    );
    // The two frames differ in the view and in the plots' time cursors.
    let differ = |y0: usize, y1: usize| {
        (y0..y1)
            .flat_map(|y| (0..a.width).map(move |x| (x, y)))
            .filter(|&(x, y)| a.at(x, y) != b.at(x, y))
            .count()
    };
    assert!(
        differ(view.1, view.3) > 2000,
        "3D views differ by {} pixels",
        differ(view.1, view.3)
    );
    assert!(
        differ(view.3 + 1, a.height) > 200,
        "plots differ by {} pixels",
        differ(view.3 + 1, a.height)
    );
    // #…&play plays from t = 1 s: within the browser's time budget the
    // time has moved on (how far depends on the frames the browser ran).
    let url = format!("file://{}#t=1.0&play", html.display());
    let dom = run_chromium_for(&chromium, &url, &["--dump-dom".into()], 1000);
    let t = shown_time(&dom);
    assert!(t > 1.0 && t <= 18.0, "after playing from 1 s the page shows t = {t} s");
}

#[test]
fn headless_chromium_draws_both_robots_of_a_comparison() {
    let Some(chromium) = chromium() else { return };
    let dir = fresh_dir("s1-compare-browser");
    let problem = root().join("problems/s1_whiteboard_qp.toml");
    tandem(&["compare", problem.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    let img = shoot(
        &chromium,
        &dir.join("replay.html"),
        "t=9",
        &screenshot_dir().join("s1_compare_t9.png"),
    );
    let view = img.bbox_of(VIEW_BACKGROUND).expect("the 3D view is drawn");
    let mid = (view.0 + view.2) / 2;
    // Side by side: the pseudo-inverse robot (blue platform) on the left,
    // the QP robot (red platform) on the right.
    let blue = img.solid_blocks(view, 10, shade_of([31, 119, 180], 0.1));
    let red = img.solid_blocks(view, 10, shade_of([214, 39, 40], 0.1));
    assert!(
        blue.len() > 10 && red.len() > 10,
        "blue {} red {}",
        blue.len(),
        red.len()
    );
    assert!(blue.iter().all(|p| p.0 < mid) && red.iter().all(|p| p.0 > mid));
}
