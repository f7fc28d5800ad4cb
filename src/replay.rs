//! `replay.html`: a 3D replay of a run (or of the two runs of a comparison)
//! in one self-contained HTML file that any browser opens offline.
//!
//! The page is made of the files under `src/replay/` (`replay.html`,
//! `replay.css`, `replay.js`), inlined at build time, and of the run's data
//! in a `<script type="application/json" id="replay-data">` block. It fetches
//! nothing: its content-security policy forbids every network request, and
//! the renderer (WebGL for the 3D view, Canvas 2D for the plots) is written
//! against the browser's own APIs.
//!
//! The data are the rows the figures are drawn from ([`crate::report::Decimator`]:
//! every row of a run of up to 4000 steps, evenly spaced rows and the last
//! one for a longer run). Per row:
//!
//! * the logged values as JSON numbers: `step` (the CSV row index), `t`
//!   ([`TIME_DIGITS`] significant digits), `q`, `u`, `error_norm`,
//!   `manipulability`, `arm_manipulability`, `min_distance` (null without
//!   obstacles), the status (an index into `statuses`), the fallback detail
//!   and `stuck`, all other numbers to [`DIGITS`] significant digits;
//! * `frames`: little-endian float32 numbers, base64, `layout.stride` per row:
//!   the platform posture (x, y, θ) and steering angles, both end points of
//!   every collision body of the arm (world frame, m), the EE position and
//!   orientation (unit quaternion x, y, z, w), the reference position and
//!   orientation, the platform reference of a decomposition, and the
//!   position of every moving obstacle ([`Obstacle::pose_at`]).
//!
//! The robot is drawn from its collision geometry (platform box or
//! cylinder, link capsules) and its wheels, the obstacles from their shapes.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{Value, json};

use crate::collision::{Obstacle, ObstacleShape};
use crate::error::{Error, Result};
use crate::kinematics::{Body, Kinematics};
use crate::model::{PlatformShape, WheelKind};
use crate::problem::{ControllerKind, Scenario};
use crate::sim::{LogRow, Summary};

/// Significant digits of the logged values embedded in the page (all but t).
pub const DIGITS: usize = 6;

/// Significant digits of the times embedded in the page.
pub const TIME_DIGITS: usize = 10;

/// The id of the page's data block.
pub const DATA_ID: &str = "replay-data";

const TEMPLATE: &str = include_str!("replay/replay.html");
const CSS: &str = include_str!("replay/replay.css");
const JS: &str = include_str!("replay/replay.js");

/// One run shown in a replay.
#[derive(Debug, Clone)]
pub struct ReplayRun<'a> {
    /// Name shown in the page (`pinv`, `qp`, …); also the controller's name.
    pub label: &'a str,
    /// The rows to show, in time order (usually [`crate::report::RunReport::figure_rows`]).
    pub rows: &'a [LogRow],
    /// The run's summary (the header's key outcomes).
    pub summary: &'a Summary,
    /// Lower and upper bounds of u drawn with the commands (length n_u;
    /// infinite = unbounded).
    pub bounds: (Vec<f64>, Vec<f64>),
}

impl<'a> ReplayRun<'a> {
    /// A run with the bounds of [`command_bounds`] for its controller.
    pub fn new(scenario: &Scenario, label: &'a str, rows: &'a [LogRow], summary: &'a Summary) -> Result<Self> {
        Ok(ReplayRun {
            label,
            rows,
            summary,
            bounds: command_bounds(scenario, label)?,
        })
    }
}

/// The bounds of the command u drawn with a run: the QP's velocity box for
/// a controller named `qp` (the scenario's `[controller]` settings, or the
/// QP defaults), the robot's own limits otherwise (platform velocity limits,
/// joint speeds, steering rates).
pub fn command_bounds(scenario: &Scenario, controller: &str) -> Result<(Vec<f64>, Vec<f64>)> {
    if controller == "qp" {
        let v = scenario.qp_settings()?.velocity;
        return Ok((v.lower, v.upper));
    }
    let robot = &scenario.robot;
    let (mut lo, mut hi) = robot.eta_bounds();
    for r in &robot.platform().limits().steering_rate_max {
        lo.push(-r);
        hi.push(*r);
    }
    Ok((lo, hi))
}

/// The obstacle dampers' stopping distance d_s of the scenario (its QP
/// settings), `None` when it has no obstacle dampers.
pub fn stopping_distance(scenario: &Scenario) -> Option<f64> {
    scenario.qp_settings().ok()?.obstacles.map(|o| o.stopping)
}

/// Writes the replay of `runs` (one run, or the two sides of a comparison on
/// one time axis) to `path`.
pub fn write_replay(scenario: &Scenario, runs: &[ReplayRun], path: &Path) -> Result<()> {
    let html = replay_html(scenario, runs)?;
    std::fs::write(path, html).map_err(|source| Error::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The text of the JSON data block of a page written by [`replay_html`].
pub fn embedded_json(html: &str) -> Option<&str> {
    let open = format!("<script type=\"application/json\" id=\"{DATA_ID}\">");
    let start = html.find(&open)? + open.len();
    let len = html[start..].find("</script>")?;
    Some(&html[start..start + len])
}

/// The replay page of `runs` (see the module docs).
pub fn replay_html(scenario: &Scenario, runs: &[ReplayRun]) -> Result<String> {
    if runs.is_empty() {
        return Err(Error::param("replay", "needs at least one run"));
    }
    let mut data = String::with_capacity(1 << 20);
    data.push('{');
    let _ = write!(data, "\"format\":1,\"scenario\":{}", scenario_json(scenario));
    let _ = write!(data, ",\"robot\":{}", robot_json(scenario));
    let moving: Vec<&Obstacle> = scenario
        .obstacles
        .iter()
        .filter(|o| o.velocity != Vector3::zeros())
        .collect();
    let _ = write!(data, ",\"obstacles\":{}", obstacles_json(scenario));
    data.push_str(",\"runs\":[");
    for (i, run) in runs.iter().enumerate() {
        if i > 0 {
            data.push(',');
        }
        run_json(&mut data, scenario, run, &moving)?;
    }
    data.push_str("]}");
    // Inside a <script> element only "</script" (and "<!--") can end or
    // confuse the block; `<` occurs in JSON only inside strings, where the
    // escape \u003c means the same character.
    let data = data.replace('<', "\\u003c");
    let title = format!("{} — replay", scenario.name);
    Ok(fill(
        TEMPLATE,
        &[
            ("{{TITLE}}", &escape_html(&title)),
            ("{{CSS}}", CSS),
            ("{{DATA}}", &data),
            ("{{JS}}", JS),
        ],
    ))
}

/// The template with each placeholder replaced once; the inserted texts are
/// not searched for placeholders.
fn fill(template: &str, parts: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() + parts.iter().map(|p| p.1.len()).sum::<usize>());
    let mut rest = template;
    loop {
        let next = parts
            .iter()
            .filter_map(|(k, v)| rest.find(k).map(|i| (i, *k, *v)))
            .min_by_key(|p| p.0);
        let Some((i, k, v)) = next else {
            out.push_str(rest);
            return out;
        };
        out.push_str(&rest[..i]);
        out.push_str(v);
        rest = &rest[i + k.len()..];
    }
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `x` rounded to `digits` significant digits, in the shorter of the plain
/// decimal and the exponent notation (both JSON numbers); `null` when not
/// finite.
pub fn fmt_sig(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return "null".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let e = format!("{:.*e}", digits.saturating_sub(1), x);
    let rounded: f64 = e.parse().unwrap_or(x);
    let (mantissa, exponent) = e.split_once('e').unwrap_or((&e, "0"));
    let mantissa = if mantissa.contains('.') {
        mantissa.trim_end_matches('0').trim_end_matches('.')
    } else {
        mantissa
    };
    let short_e = if exponent == "0" {
        mantissa.to_string()
    } else {
        format!("{mantissa}e{exponent}")
    };
    let plain = format!("{rounded}");
    if plain.len() <= short_e.len() { plain } else { short_e }
}

fn push_numbers(out: &mut String, values: impl Iterator<Item = f64>, digits: usize) {
    out.push('[');
    for (i, v) in values.enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str(&fmt_sig(v, digits));
    }
    out.push(']');
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}

fn finite_or_null(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

fn scenario_json(s: &Scenario) -> Value {
    json!({
        "name": s.name,
        "description": s.description,
        "dt": s.simulation.dt,
        "duration": s.simulation.duration,
        "task": s.task.rows().name(),
        "controller_kind": s.controller.kind().name(),
        "stopping_distance": stopping_distance(s),
        "decomposed": s.controller.kind() == ControllerKind::Decomposed,
    })
}

fn robot_json(s: &Scenario) -> Value {
    let robot = &s.robot;
    let geo = robot.collision();
    let platform = match geo.platform {
        Some(PlatformShape::Box { half_extents, center }) => {
            json!({"shape": "box", "half_extents": vec3(&half_extents), "center": vec3(&center)})
        }
        Some(PlatformShape::Cylinder {
            radius,
            half_height,
            center,
        }) => json!({"shape": "cylinder", "radius": radius, "half_height": half_height, "center": vec3(&center)}),
        None => Value::Null,
    };
    let wheels: Vec<Value> = robot
        .platform()
        .wheels()
        .iter()
        .map(|w| {
            let (kind, steer) = match w.kind {
                WheelKind::Fixed => ("fixed", Value::Null),
                WheelKind::Steerable { index } => ("steerable", json!(index)),
                WheelKind::Swedish { .. } => ("swedish", Value::Null),
            };
            json!({
                "name": w.name, "kind": kind, "steer": steer,
                "position": [w.position.x, w.position.y], "beta": w.beta, "radius": w.radius,
            })
        })
        .collect();
    let bodies: Vec<Value> = arm_bodies(s)
        .iter()
        .map(|b| json!({"name": format!("link{}", b.index), "radius": b.radius, "ball": b.ball}))
        .collect();
    json!({
        "name": robot.name(),
        "class": robot.platform().class_name(),
        "arm_dof": robot.arm().dof(),
        "mobile": robot.platform().posture_dim() == 3,
        "platform": platform,
        "wheels": wheels,
        "bodies": bodies,
        "q_names": robot.q_names(),
        "u_names": robot.u_names(),
    })
}

/// An arm collision body: body index, the end of its core segment in the
/// body frame, its radius; `ball` when the segment has no length.
struct ArmBody {
    index: usize,
    end: Vector3<f64>,
    radius: f64,
    ball: bool,
}

/// The arm bodies of the collision model (those the collision world checks:
/// a body without length and radius is left out).
fn arm_bodies(s: &Scenario) -> Vec<ArmBody> {
    let arm = s.robot.arm();
    let n = arm.dof();
    (0..=n)
        .filter_map(|i| {
            let end = if i < n {
                arm.joints()[i].origin.translation.vector
            } else {
                arm.tool().translation.vector
            };
            let radius = s.robot.collision().link_radii[i];
            let ball = end.norm() < 1e-12;
            (!(radius == 0.0 && ball)).then_some(ArmBody {
                index: i,
                end,
                radius,
                ball,
            })
        })
        .collect()
}

fn obstacles_json(s: &Scenario) -> Value {
    let mut moving = 0usize;
    let mut list: Vec<Value> = Vec::new();
    for o in &s.obstacles {
        let r = o.pose.rotation.matrix();
        let index = if o.velocity != Vector3::zeros() {
            moving += 1;
            json!(moving - 1)
        } else {
            Value::Null
        };
        let rotation = json!(
            (0..3)
                .flat_map(|i| (0..3).map(move |j| r[(i, j)]))
                .collect::<Vec<f64>>()
        );
        let entry = |shape: Value, offset: Option<Vector3<f64>>| {
            let mut v = shape;
            v["name"] = json!(o.name);
            let d = offset.unwrap_or_else(Vector3::zeros);
            v["position"] = vec3(&(o.pose.translation.vector + d));
            if offset.is_some() {
                v["offset"] = vec3(&d);
            }
            v["rotation"] = rotation.clone();
            v["velocity"] = vec3(&o.velocity);
            v["moving"] = index.clone();
            v
        };
        // The offset of an element centred at c in the obstacle frame.
        let at = |c: &[f64; 3]| Some(r * Vector3::from(*c));
        match &o.shape {
            ObstacleShape::Ball { radius } => list.push(entry(json!({"shape": "ball", "radius": radius}), None)),
            ObstacleShape::Cuboid { half_extents } => {
                list.push(entry(json!({"shape": "cuboid", "half_extents": half_extents}), None))
            }
            ObstacleShape::Capsule { half_height, radius } => list.push(entry(
                json!({"shape": "capsule", "half_height": half_height, "radius": radius}),
                None,
            )),
            ObstacleShape::Cylinder { half_height, radius } => list.push(entry(
                json!({"shape": "cylinder", "half_height": half_height, "radius": radius}),
                None,
            )),
            ObstacleShape::ConvexPolyhedron { points } => list.push(entry(
                json!({"shape": "convex", "points": points, "triangles": hull_triangles(points)}),
                None,
            )),
            ObstacleShape::HalfSpace { normal } => {
                list.push(entry(json!({"shape": "half_space", "normal": normal}), None))
            }
            // Sets are drawn element by element.
            ObstacleShape::Spheres { radius, centres } => {
                for c in centres {
                    list.push(entry(json!({"shape": "ball", "radius": radius}), at(c)));
                }
            }
            ObstacleShape::Boxes { half_extents, centres } => {
                for c in centres {
                    list.push(entry(json!({"shape": "cuboid", "half_extents": half_extents}), at(c)));
                }
            }
            ObstacleShape::TriangleMesh { vertices, triangles } => list.push(entry(
                json!({"shape": "convex", "points": vertices, "triangles": triangles}),
                None,
            )),
            ObstacleShape::ConvexHulls { hulls } => {
                for h in hulls {
                    list.push(entry(
                        json!({"shape": "convex", "points": h, "triangles": hull_triangles(h)}),
                        None,
                    ));
                }
            }
        }
    }
    Value::Array(list)
}

/// Offsets of the parts of one row of `frames` (in float32 numbers).
struct Layout {
    stride: usize,
    platform: Option<usize>,
    steer: Option<usize>,
    bodies: usize,
    ee: usize,
    reference: usize,
    platform_reference: Option<usize>,
    obstacles: Option<usize>,
}

impl Layout {
    fn new(s: &Scenario, n_bodies: usize, n_moving: usize) -> Self {
        let mut at = 0;
        let mut take = |n: usize| {
            let o = at;
            at += n;
            o
        };
        let mobile = s.robot.platform().posture_dim() == 3;
        let ds = s.robot.platform().steerability();
        let platform = mobile.then(|| take(3));
        let steer = (ds > 0).then(|| take(ds));
        let bodies = take(6 * n_bodies);
        let ee = take(7);
        let reference = take(7);
        let platform_reference = (s.controller.kind() == ControllerKind::Decomposed && mobile).then(|| take(3));
        let obstacles = (n_moving > 0).then(|| take(3 * n_moving));
        Layout {
            stride: at,
            platform,
            steer,
            bodies,
            ee,
            reference,
            platform_reference,
            obstacles,
        }
    }

    fn json(&self) -> Value {
        json!({
            "stride": self.stride, "platform": self.platform, "steer": self.steer, "bodies": self.bodies,
            "ee": self.ee, "reference": self.reference, "platform_reference": self.platform_reference,
            "obstacles": self.obstacles,
        })
    }
}

/// Appends the unit quaternion (x, y, z, w) of a rotation matrix (closed
/// form: the matrices here are rotations already).
fn push_quaternion(f: &mut Vec<f32>, r: &nalgebra::Matrix3<f64>) {
    let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*r));
    f.extend([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
}

/// The float32 geometry of every row (see the module docs).
fn frames(s: &Scenario, rows: &[LogRow], moving: &[&Obstacle], layout: &Layout) -> Result<Vec<f32>> {
    let robot = &s.robot;
    let mut kin = Kinematics::new(robot);
    let bodies = arm_bodies(s);
    let so = robot.steering_offset();
    let ds = robot.platform().steerability();
    let planner = if layout.platform_reference.is_some() {
        Some(s.decomposed_controller()?)
    } else {
        None
    };
    let mut out = Vec::with_capacity(rows.len() * layout.stride);
    // The platform, the steering angles, the bodies and the EE come first
    // in a row: a configuration the kinematics refuse (non-finite, as in a
    // run that failed, or a degenerate steering) leaves them NaN, and the
    // page does not draw the robot at that row.
    let robot_part = layout.ee + 7;
    for r in rows {
        if kin.update(&r.q).is_err() {
            out.extend(std::iter::repeat_n(f32::NAN, robot_part));
        } else {
            robot_geometry(&mut out, &kin, r, &bodies, layout, so..so + ds);
        }
        let target = s.reference.sample(r.t);
        let p = target.position;
        out.extend([p.x as f32, p.y as f32, p.z as f32]);
        push_quaternion(&mut out, &target.rotation);
        if let Some(c) = &planner {
            let (g, _) = c.planner().sample(&target);
            out.extend([g.x as f32, g.y as f32, g.z as f32]);
        }
        for o in moving {
            let p = o.pose_at(r.t).translation.vector;
            out.extend([p.x as f32, p.y as f32, p.z as f32]);
        }
        debug_assert_eq!(out.len() % layout.stride, 0);
    }
    Ok(out)
}

/// The robot's part of a row of `frames`, from the kinematics at the row's q.
fn robot_geometry(
    out: &mut Vec<f32>,
    kin: &Kinematics,
    r: &LogRow,
    bodies: &[ArmBody],
    layout: &Layout,
    steer: std::ops::Range<usize>,
) {
    if layout.platform.is_some() {
        let p = kin.platform_pose().translation.vector;
        out.extend([p.x as f32, p.y as f32, r.q[2] as f32]);
    }
    out.extend(r.q[steer].iter().map(|b| *b as f32));
    for b in bodies {
        let frame = kin.body_frame(Body::Link(b.index)).copied().unwrap_or_default();
        let a = frame.translation.vector;
        let e = frame * nalgebra::Point3::from(b.end);
        out.extend([a.x, a.y, a.z, e.x, e.y, e.z].map(|v| v as f32));
    }
    let ee = kin.ee_pose();
    let p = ee.translation.vector;
    out.extend([p.x as f32, p.y as f32, p.z as f32]);
    push_quaternion(out, ee.rotation.matrix());
}

fn run_json(out: &mut String, s: &Scenario, run: &ReplayRun, moving: &[&Obstacle]) -> Result<()> {
    let robot = &s.robot;
    let rows = run.rows;
    let (nq, nu) = (robot.nq(), robot.n_u());
    if let Some(r) = rows.iter().find(|r| r.q.len() != nq || r.u.len() != nu) {
        return Err(Error::param(
            "replay",
            format!("a row at t = {} does not match the robot's q and u", r.t),
        ));
    }
    let layout = Layout::new(s, arm_bodies(s).len(), moving.len());
    let mut statuses: Vec<&str> = vec![];
    let mut details: Vec<String> = vec![String::new()];
    let mut status_idx = Vec::with_capacity(rows.len());
    let mut detail_idx = Vec::with_capacity(rows.len());
    for r in rows {
        let i = statuses.iter().position(|x| *x == r.status).unwrap_or_else(|| {
            statuses.push(r.status);
            statuses.len() - 1
        });
        status_idx.push(i);
        let unmet = r.unmet.names();
        let d = match (r.fallback_reason, unmet.is_empty()) {
            (None, true) => String::new(),
            (Some(reason), true) => reason.to_string(),
            (None, false) => format!("unmet: {unmet}"),
            (Some(reason), false) => format!("{reason}; unmet: {unmet}"),
        };
        let j = details.iter().position(|x| *x == d).unwrap_or_else(|| {
            details.push(d);
            details.len() - 1
        });
        detail_idx.push(j);
    }
    let (lo, hi) = &run.bounds;
    let head = json!({
        "label": run.label,
        "summary": run.summary,
        "u_lower": lo.iter().map(|v| finite_or_null(*v)).collect::<Vec<_>>(),
        "u_upper": hi.iter().map(|v| finite_or_null(*v)).collect::<Vec<_>>(),
        "statuses": statuses,
        "details": details,
        "layout": layout.json(),
    });
    // The head's fields, then the columns, in one object.
    let head = serde_json::to_string(&head).map_err(|e| Error::param("replay", e.to_string()))?;
    out.push_str(&head[..head.len() - 1]);
    let dt = s.simulation.dt;
    out.push_str(",\"step\":");
    push_numbers(out, rows.iter().map(|r| (r.t / dt).round()), 16);
    out.push_str(",\"t\":");
    push_numbers(out, rows.iter().map(|r| r.t), TIME_DIGITS);
    for (key, f) in [
        ("error_norm", (|r: &LogRow| r.error_norm) as fn(&LogRow) -> f64),
        ("manipulability", |r| r.manipulability),
        ("arm_manipulability", |r| r.arm_manipulability),
        ("min_distance", |r| r.min_distance.unwrap_or(f64::NAN)),
    ] {
        let _ = write!(out, ",\"{key}\":");
        push_numbers(out, rows.iter().map(f), DIGITS);
    }
    out.push_str(",\"q\":");
    push_numbers(out, rows.iter().flat_map(|r| r.q.iter().copied()), DIGITS);
    out.push_str(",\"u\":");
    push_numbers(out, rows.iter().flat_map(|r| r.u.iter().copied()), DIGITS);
    out.push_str(",\"status\":");
    push_numbers(out, status_idx.iter().map(|i| *i as f64), 16);
    out.push_str(",\"detail\":");
    push_numbers(out, detail_idx.iter().map(|i| *i as f64), 16);
    out.push_str(",\"stuck\":");
    push_numbers(out, rows.iter().map(|r| f64::from(u8::from(r.stuck))), 1);
    let f = frames(s, rows, moving, &layout)?;
    out.push_str(",\"frames\":\"");
    base64_f32(out, &f);
    out.push_str("\"}");
    Ok(())
}

/// Appends the little-endian bytes of `values` in standard base64 (with padding).
fn base64_f32(out: &mut String, values: &[f32]) {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    out.reserve(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
}

/// The triangles of the convex hull of `points`, each `[a, b, c]` counter-
/// clockwise seen from outside (incremental hull; points closer than 1e−9 of
/// the scene's size to a face count as on it). Empty when the points span
/// no volume.
pub fn hull_triangles(points: &[[f64; 3]]) -> Vec<[usize; 3]> {
    let p: Vec<Vector3<f64>> = points.iter().map(|v| Vector3::from(*v)).collect();
    if p.len() < 4 {
        return vec![];
    }
    let scale = p.iter().map(|v| v.amax()).fold(1e-12, f64::max);
    let eps = 1e-9 * scale;
    // Initial tetrahedron: two far-apart points, the farthest from their
    // line, the farthest from their plane.
    let i0 = 0;
    let i1 = (0..p.len())
        .max_by(|&a, &b| (p[a] - p[i0]).norm().total_cmp(&(p[b] - p[i0]).norm()))
        .unwrap_or(0);
    let line = p[i1] - p[i0];
    let dist_line = |k: usize| line.cross(&(p[k] - p[i0])).norm();
    let i2 = (0..p.len())
        .max_by(|&a, &b| dist_line(a).total_cmp(&dist_line(b)))
        .unwrap_or(0);
    let normal = line.cross(&(p[i2] - p[i0]));
    if normal.norm() < eps * scale {
        return vec![];
    }
    let dist_plane = |k: usize| normal.dot(&(p[k] - p[i0])).abs();
    let i3 = (0..p.len())
        .max_by(|&a, &b| dist_plane(a).total_cmp(&dist_plane(b)))
        .unwrap_or(0);
    if dist_plane(i3) < eps * normal.norm() {
        return vec![];
    }
    let centre = (p[i0] + p[i1] + p[i2] + p[i3]) / 4.0;
    let orient = |f: [usize; 3]| {
        let n = (p[f[1]] - p[f[0]]).cross(&(p[f[2]] - p[f[0]]));
        if n.dot(&(p[f[0]] - centre)) < 0.0 {
            [f[0], f[2], f[1]]
        } else {
            f
        }
    };
    let mut faces: Vec<[usize; 3]> = [[i0, i1, i2], [i0, i1, i3], [i0, i2, i3], [i1, i2, i3]]
        .into_iter()
        .map(orient)
        .collect();
    let outside = |f: &[usize; 3], k: usize| {
        let n = (p[f[1]] - p[f[0]]).cross(&(p[f[2]] - p[f[0]]));
        let len = n.norm();
        len > 0.0 && n.dot(&(p[k] - p[f[0]])) / len > eps
    };
    for k in 0..p.len() {
        if [i0, i1, i2, i3].contains(&k) {
            continue;
        }
        let visible: Vec<bool> = faces.iter().map(|f| outside(f, k)).collect();
        if !visible.iter().any(|v| *v) {
            continue;
        }
        // The horizon: directed edges of visible faces whose reverse belongs
        // to no visible face.
        let mut edges = vec![];
        for (f, _) in faces.iter().zip(&visible).filter(|(_, v)| **v) {
            for e in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
                edges.push(e);
            }
        }
        let horizon: Vec<(usize, usize)> = edges
            .iter()
            .copied()
            .filter(|(a, b)| !edges.contains(&(*b, *a)))
            .collect();
        let mut kept: Vec<[usize; 3]> = faces
            .iter()
            .zip(&visible)
            .filter(|(_, v)| !**v)
            .map(|(f, _)| *f)
            .collect();
        kept.extend(horizon.into_iter().map(|(a, b)| [a, b, k]));
        faces = kept;
    }
    faces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits() {
        assert_eq!(fmt_sig(0.0, 6), "0");
        assert_eq!(fmt_sig(1.0, 6), "1");
        assert_eq!(fmt_sig(0.123456789, 6), "0.123457");
        assert_eq!(fmt_sig(-1.5e-9, 6), "-1.5e-9");
        assert_eq!(fmt_sig(123456789.0, 6), "123457000");
        assert_eq!(fmt_sig(1.23456789e20, 6), "1.23457e20");
        assert_eq!(fmt_sig(f64::NAN, 6), "null");
        assert_eq!(fmt_sig(17.99, 10), "17.99");
        for x in [1e-300, 3.0e-7, 0.1, 2.5, 1234.5678, 1e20] {
            let v: f64 = fmt_sig(x, 6).parse().unwrap();
            assert!((v - x).abs() <= 5e-6 * x.abs(), "{x} {v}");
        }
    }

    #[test]
    fn base64_of_floats() {
        let mut s = String::new();
        base64_f32(&mut s, &[1.0, -2.5]);
        // 1.0 = 00 00 80 3f, −2.5 = 00 00 20 c0.
        assert_eq!(s, "AACAPwAAIMA=");
    }

    #[test]
    fn a_row_the_kinematics_refuse_leaves_the_robot_out_of_that_row() {
        let mut scenario = Scenario::builtin("blackboard").unwrap();
        scenario.simulation.duration = 0.05;
        let mut controller = scenario.controller().unwrap();
        let mut monitor = scenario.monitor().unwrap();
        let outcome = crate::sim::simulate(
            controller.as_mut(),
            &mut scenario.reference.clone(),
            &mut monitor,
            &scenario.q0,
            &scenario.simulation,
            &mut |_| {},
        )
        .unwrap();
        let mut rows = outcome.rows;
        rows[2].q[0] = f64::NAN;
        let summary = Summary::from_rows(&scenario.name, "pinv", monitor.task(), &rows, None);
        let run = ReplayRun::new(&scenario, "pinv", &rows, &summary).unwrap();
        let html = replay_html(&scenario, &[run]).unwrap();
        let data: Value = serde_json::from_str(embedded_json(&html).unwrap()).unwrap();
        assert_eq!(data["runs"][0]["q"][2 * scenario.robot.nq()], Value::Null);
    }

    #[test]
    fn hull_of_a_cube_with_an_inner_point() {
        let mut pts: Vec<[f64; 3]> = (0..8)
            .map(|i| [f64::from(i & 1), f64::from((i >> 1) & 1), f64::from((i >> 2) & 1)])
            .collect();
        pts.push([0.5, 0.5, 0.5]);
        let tris = hull_triangles(&pts);
        assert_eq!(tris.len(), 12);
        let c = Vector3::new(0.5, 0.5, 0.5);
        for t in &tris {
            assert!(!t.contains(&8));
            let [a, b, d] = t.map(|i| Vector3::from(pts[i]));
            assert!((b - a).cross(&(d - a)).dot(&(a - c)) > 0.0, "outward");
        }
        assert!(hull_triangles(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]).is_empty());
    }
}
