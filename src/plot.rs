//! SVG figures of a run, written without a plotting dependency.
//!
//! * `topview.svg`: world x–y plane with equal axes — obstacles (their
//!   outline at z = 0 of their frame; a set's elements as unstroked shapes;
//!   a moving obstacle as its path and its outline where it was near the
//!   robot at each snapshot), framed on the paths (obstacles more than
//!   1.5 m beyond them are clipped), the platform path, the EE path and its
//!   reference, the robot drawn at regular snapshots (platform outline and
//!   heading, arm links through the joint origins), and the manipulability
//!   ellipse of the (x, y) rows at each snapshot;
//! * `timeplots.svg`: ‖e‖ (log scale), w and w_a, and the minimum obstacle
//!   distance against time.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{DMatrix, Vector3};

use crate::collision::ObstacleShape;
use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::model::PlatformShape;
use crate::problem::Scenario;
use crate::sim::LogRow;

const COLORS: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#7f7f7f"];

/// A rectangular plot area mapping data to SVG coordinates.
struct Panel {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    xr: (f64, f64),
    yr: (f64, f64),
    log_y: bool,
}

impl Panel {
    fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let yv = if self.log_y { y.max(1e-300).log10() } else { y };
        let (ya, yb) = if self.log_y {
            (self.yr.0.log10(), self.yr.1.log10())
        } else {
            self.yr
        };
        (
            self.x0 + (x - self.xr.0) / (self.xr.1 - self.xr.0) * self.w,
            self.y0 + self.h - (yv - ya) / (yb - ya) * self.h,
        )
    }

    fn polyline(&self, svg: &mut String, pts: impl Iterator<Item = (f64, f64)>, color: &str, width: f64, dash: bool) {
        let mut d = String::new();
        for (x, y) in pts {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let (a, b) = self.map(x, y);
            let _ = write!(d, "{a:.2},{b:.2} ");
        }
        let dash = if dash { " stroke-dasharray=\"6,4\"" } else { "" };
        let _ = writeln!(
            svg,
            "<polyline points=\"{d}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"{width}\"{dash}/>"
        );
    }

    fn polygon(&self, svg: &mut String, pts: &[(f64, f64)], fill: &str, stroke: &str) {
        let mut d = String::new();
        for (x, y) in pts {
            let (a, b) = self.map(*x, *y);
            let _ = write!(d, "{a:.2},{b:.2} ");
        }
        let _ = writeln!(
            svg,
            "<polygon points=\"{d}\" fill=\"{fill}\" stroke=\"{stroke}\" stroke-width=\"1\"/>"
        );
    }

    /// A circle of data radius r (the panel has equal axes).
    fn circle(&self, svg: &mut String, c: (f64, f64), r: f64, fill: &str, stroke: &str) {
        let (a, b) = self.map(c.0, c.1);
        let rr = r / (self.xr.1 - self.xr.0) * self.w;
        let _ = writeln!(
            svg,
            "<circle cx=\"{a:.2}\" cy=\"{b:.2}\" r=\"{rr:.2}\" fill=\"{fill}\" stroke=\"{stroke}\" stroke-width=\"1\"/>"
        );
    }

    fn axes(&self, svg: &mut String, xlabel: &str, ylabel: &str, title: &str) {
        let _ = writeln!(
            svg,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"white\" stroke=\"black\"/>",
            self.x0, self.y0, self.w, self.h
        );
        for v in ticks(self.xr.0, self.xr.1) {
            let (x, _) = self.map(v, self.yr.0);
            let yb = self.y0 + self.h;
            let _ = writeln!(
                svg,
                "<line x1=\"{x:.1}\" y1=\"{yb:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/><text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"middle\">{}</text>",
                self.y0,
                yb + 14.0,
                fmt_tick(v)
            );
        }
        let yt: Vec<f64> = if self.log_y {
            log_ticks(self.yr.0, self.yr.1)
        } else {
            ticks(self.yr.0, self.yr.1)
        };
        for v in yt {
            let (_, y) = self.map(self.xr.0, v);
            let _ = writeln!(
                svg,
                "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"end\">{}</text>",
                self.x0,
                self.x0 + self.w,
                self.x0 - 4.0,
                y + 4.0,
                if self.log_y {
                    format!("1e{}", v.log10().round())
                } else {
                    fmt_tick(v)
                }
            );
        }
        let _ = writeln!(
            svg,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"middle\">{xlabel}</text>",
            self.x0 + self.w / 2.0,
            self.y0 + self.h + 30.0
        );
        let (cx, cy) = (self.x0 - 42.0, self.y0 + self.h / 2.0);
        let _ = writeln!(
            svg,
            "<text x=\"{cx:.1}\" y=\"{cy:.1}\" font-size=\"12\" text-anchor=\"middle\" transform=\"rotate(-90 {cx:.1} {cy:.1})\">{ylabel}</text>"
        );
        let _ = writeln!(
            svg,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"13\" font-weight=\"bold\" text-anchor=\"middle\">{title}</text>",
            self.x0 + self.w / 2.0,
            self.y0 - 8.0
        );
    }

    fn legend(&self, svg: &mut String, entries: &[(&str, &str, bool)]) {
        for (i, (label, color, dash)) in entries.iter().enumerate() {
            let (x, y) = (self.x0 + 10.0, self.y0 + 16.0 + 16.0 * i as f64);
            let dash = if *dash { " stroke-dasharray=\"6,4\"" } else { "" };
            let _ = writeln!(
                svg,
                "<line x1=\"{x}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{color}\" stroke-width=\"2\"{dash}/><text x=\"{}\" y=\"{}\" font-size=\"11\">{label}</text>",
                x + 24.0,
                x + 30.0,
                y + 4.0
            );
        }
    }
}

fn nice_step(span: f64) -> f64 {
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    }
}

fn ticks(a: f64, b: f64) -> Vec<f64> {
    let step = nice_step(b - a);
    let mut v = (a / step).ceil() * step;
    let mut out = vec![];
    while v <= b + 1e-9 * step && out.len() < 50 {
        out.push(v);
        v += step;
    }
    out
}

fn log_ticks(a: f64, b: f64) -> Vec<f64> {
    if !(a.is_finite() && b.is_finite() && a > 0.0 && b > a) {
        return vec![];
    }
    let (lo, hi) = (a.log10().ceil().max(-320.0) as i32, b.log10().floor().min(310.0) as i32);
    let every = ((hi - lo) / 8).max(1) as usize;
    (lo..=hi).step_by(every).map(|e| 10f64.powi(e)).collect()
}

/// The opening of an SVG with `n` stacked time panels of height `ph`, and
/// the maker of panel i (time axis [0, t_end]).
fn time_panels(n: usize, ph: f64, t_end: f64) -> (String, impl Fn(usize, (f64, f64), bool) -> Panel) {
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"900\" height=\"{:.0}\" font-family=\"sans-serif\">",
        40.0 + n as f64 * (ph + 70.0)
    );
    let mk = move |i: usize, yr: (f64, f64), log_y: bool| Panel {
        x0: 90.0,
        y0: 40.0 + i as f64 * (ph + 70.0),
        w: 760.0,
        h: ph,
        xr: (0.0, t_end),
        yr,
        log_y,
    };
    (svg, mk)
}

/// Decade-aligned range of the positive finite values (at least one decade,
/// within [1e−16, 1e300]).
fn log_range(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let emax = values
        .clone()
        .filter(|v| v.is_finite())
        .fold(1e-16, f64::max)
        .min(1e300);
    let emin = values.filter(|v| *v > 0.0 && v.is_finite()).fold(emax, f64::min);
    let lo = 10f64.powf(emin.max(1e-16).log10().floor());
    (lo, 10f64.powf(emax.log10().ceil()).max(lo * 10.0))
}

fn fmt_tick(v: f64) -> String {
    if v.abs() < 1e-12 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.0e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn circle_pts(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..48)
        .map(|i| {
            let a = i as f64 / 48.0 * std::f64::consts::TAU;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// An obstacle element's footprint in the x–y plane (world).
enum Outline {
    Circle((f64, f64), f64),
    Polygon(Vec<(f64, f64)>),
}

impl Outline {
    /// Bounding rectangle (x min, x max, y min, y max).
    fn bounds(&self) -> (f64, f64, f64, f64) {
        match self {
            Outline::Circle((x, y), r) => (x - r, x + r, y - r, y + r),
            Outline::Polygon(p) => p.iter().fold(
                (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY),
                |(a, b, c, d), (x, y)| (a.min(*x), b.max(*x), c.min(*y), d.max(*y)),
            ),
        }
    }
}

/// The footprints of an obstacle's elements (its outline at z = 0 of its
/// frame for a single shape; one per sphere, box, triangle or hull of a
/// set), empty for a half-space.
fn obstacle_outlines(shape: &ObstacleShape, pose: &crate::Transform) -> Vec<Outline> {
    let world = |p: &[(f64, f64)]| -> Outline {
        Outline::Polygon(
            p.iter()
                .map(|(x, y)| {
                    let w = pose * nalgebra::Point3::new(*x, *y, 0.0);
                    (w.x, w.y)
                })
                .collect(),
        )
    };
    let at = |c: &[f64; 3]| {
        let w = pose * nalgebra::Point3::from(*c);
        (w.x, w.y)
    };
    let rect = |c: (f64, f64), h: [f64; 3]| {
        vec![
            (c.0 - h[0], c.1 - h[1]),
            (c.0 + h[0], c.1 - h[1]),
            (c.0 + h[0], c.1 + h[1]),
            (c.0 - h[0], c.1 + h[1]),
        ]
    };
    let hull_of = |points: &[[f64; 3]]| {
        let mut p: Vec<(f64, f64)> = points.iter().map(|p| (p[0], p[1])).collect();
        p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        hull(&p)
    };
    match shape {
        ObstacleShape::Ball { radius }
        | ObstacleShape::Cylinder { radius, .. }
        | ObstacleShape::Capsule { radius, .. } => {
            vec![Outline::Circle(at(&[0.0; 3]), *radius)]
        }
        ObstacleShape::Cuboid { half_extents: h } => vec![world(&rect((0.0, 0.0), *h))],
        ObstacleShape::ConvexPolyhedron { points } => vec![world(&hull_of(points))],
        ObstacleShape::HalfSpace { .. } => vec![],
        ObstacleShape::Spheres { radius, centres } => centres.iter().map(|c| Outline::Circle(at(c), *radius)).collect(),
        ObstacleShape::Boxes { half_extents, centres } => centres
            .iter()
            .map(|c| world(&rect((c[0], c[1]), *half_extents)))
            .collect(),
        ObstacleShape::TriangleMesh { vertices, triangles } => triangles
            .iter()
            .map(|t| world(&t.map(|k| (vertices[k as usize][0], vertices[k as usize][1]))))
            .collect(),
        ObstacleShape::ConvexHulls { hulls } => hulls.iter().map(|h| world(&hull_of(h))).collect(),
    }
}

/// Monotone-chain convex hull of sorted points.
fn hull(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut lower: Vec<(f64, f64)> = vec![];
    for &q in p {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], q) <= 0.0 {
            lower.pop();
        }
        lower.push(q);
    }
    let mut upper: Vec<(f64, f64)> = vec![];
    for &q in p.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], q) <= 0.0 {
            upper.pop();
        }
        upper.push(q);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

fn write(path: &Path, svg: String) -> Result<()> {
    std::fs::write(path, svg).map_err(|source| Error::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `topview.svg` and `timeplots.svg` for the logged rows.
pub fn write_figures(scenario: &Scenario, rows: &[LogRow], dir: &Path) -> Result<()> {
    if rows.is_empty() {
        return Ok(());
    }
    write(&dir.join("topview.svg"), topview(scenario, rows)?)?;
    write(&dir.join("timeplots.svg"), timeplots(scenario, rows))
}

fn topview(scenario: &Scenario, rows: &[LogRow]) -> Result<String> {
    let robot = &scenario.robot;
    let mut kin = Kinematics::new(robot);
    let has_posture = robot.platform().posture_dim() == 3;
    let duration = rows.last().map_or(1.0, |r| r.t).max(1e-9);
    let n_snap = 10usize;
    let snaps: Vec<usize> = (0..=n_snap).map(|i| ((rows.len() - 1) * i) / n_snap).collect();
    // Collect paths.
    let mut ee = vec![];
    let mut base = vec![];
    let mut reference = vec![];
    for r in rows {
        kin.update(&r.q)?;
        let p = kin.ee_pose().translation.vector;
        ee.push((p.x, p.y));
        let b = kin.platform_pose().translation.vector;
        base.push((b.x, b.y));
        let s = scenario.reference.sample(r.t);
        reference.push((s.position.x, s.position.y));
    }
    let mut xs: Vec<f64> = ee.iter().chain(&base).chain(&reference).map(|p| p.0).collect();
    let mut ys: Vec<f64> = ee.iter().chain(&base).chain(&reference).map(|p| p.1).collect();
    // The view: the paths, and the obstacles within VIEW_REACH of them (a
    // world of thousands of obstacles does not shrink the robot to a dot);
    // what lies outside is clipped.
    const VIEW_REACH: f64 = 1.5;
    let (px, py) = (range(xs.iter().copied()), range(ys.iter().copied()));
    let near = |b: (f64, f64, f64, f64)| {
        b.1 >= px.0 - VIEW_REACH && b.0 <= px.1 + VIEW_REACH && b.3 >= py.0 - VIEW_REACH && b.2 <= py.1 + VIEW_REACH
    };
    // Static obstacles: their footprints, in view. Moving ones: a thin line
    // along the path of their frame over the run, and their footprints at
    // each snapshot time where they are then within MOVING_REACH of the
    // platform or the EE, shaded as the robot snapshot of that time (a
    // crowd of a hundred stays readable).
    const MOVING_REACH: f64 = 1.2;
    let t_end = rows.last().map_or(0.0, |r| r.t);
    let moving = |o: &&crate::collision::Obstacle| o.velocity != Vector3::zeros();
    let fixed: Vec<(Vec<Outline>, bool)> = scenario
        .obstacles
        .iter()
        .filter(|o| !moving(o))
        .map(|o| {
            let outlines = obstacle_outlines(&o.shape, &o.pose)
                .into_iter()
                .filter(|ol| near(ol.bounds()))
                .collect();
            (outlines, o.shape.is_set())
        })
        .collect();
    let tracks: Vec<[(f64, f64); 2]> = scenario
        .obstacles
        .iter()
        .filter(moving)
        .map(|o| {
            let (a, b) = (o.pose.translation.vector, o.pose_at(t_end).translation.vector);
            [(a.x, a.y), (b.x, b.y)]
        })
        .collect();
    let mut passing: Vec<(usize, Outline)> = vec![];
    for &i in &snaps {
        for o in scenario.obstacles.iter().filter(moving) {
            for ol in obstacle_outlines(&o.shape, &o.pose_at(rows[i].t)) {
                let (x0, x1, y0, y1) = ol.bounds();
                let c = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
                let d = |p: (f64, f64)| ((p.0 - c.0).powi(2) + (p.1 - c.1).powi(2)).sqrt();
                if d(base[i]).min(d(ee[i])) < MOVING_REACH {
                    passing.push((i, ol));
                }
            }
        }
    }
    for o in fixed.iter().flat_map(|(o, _)| o).chain(passing.iter().map(|(_, o)| o)) {
        let (x0, x1, y0, y1) = o.bounds();
        xs.extend([x0, x1]);
        ys.extend([y0, y1]);
    }
    let (mut xr, mut yr) = (range(xs.into_iter()), range(ys.into_iter()));
    let margin = 0.4;
    xr = (xr.0 - margin, xr.1 + margin);
    yr = (yr.0 - margin, yr.1 + margin);
    // Equal aspect ratio inside a 900 × 600 area.
    let (wmax, hmax) = (860.0, 520.0);
    let scale = (wmax / (xr.1 - xr.0)).min(hmax / (yr.1 - yr.0));
    let (w, h) = ((xr.1 - xr.0) * scale, (yr.1 - yr.0) * scale);
    let panel = Panel {
        x0: 70.0,
        y0: 40.0,
        w,
        h,
        xr,
        yr,
        log_y: false,
    };
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"sans-serif\">",
        w + 100.0,
        h + 90.0
    );
    panel.axes(&mut svg, "x [m]", "y [m]", &format!("{} — top view", scenario.name));
    let _ = writeln!(
        svg,
        "<clipPath id=\"view\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath><g clip-path=\"url(#view)\">",
        panel.x0, panel.y0, panel.w, panel.h
    );
    for t in &tracks {
        panel.polyline(&mut svg, t.iter().copied(), "#d4d4d4", 0.8, false);
    }
    let draw = |svg: &mut String, o: &Outline, fill: &str, stroke: &str| match o {
        Outline::Circle(c, r) => panel.circle(svg, *c, *r, fill, stroke),
        Outline::Polygon(p) => panel.polygon(svg, p, fill, stroke),
    };
    for (outlines, set) in &fixed {
        // The elements of a set are drawn without outline strokes, so that
        // thousands of them read as a shaded region.
        let stroke = if *set { "none" } else { "#555555" };
        for o in outlines {
            draw(&mut svg, o, "#bbbbbb", stroke);
        }
    }
    for (i, o) in &passing {
        let shade = 0.25 + 0.75 * (rows[*i].t / duration);
        draw(&mut svg, o, "none", &format!("rgba(150,60,60,{shade:.2})"));
    }
    let _ = writeln!(svg, "</g>");
    // Snapshots: platform outline + heading, arm links, manipulability ellipse.
    let mut jxy = DMatrix::zeros(2, robot.n_eta());
    for (k, &i) in snaps.iter().enumerate() {
        kin.update(&rows[i].q)?;
        let shade = 0.25 + 0.75 * (rows[i].t / duration);
        let color = format!("rgba(60,60,60,{shade:.2})");
        if has_posture {
            let pp = kin.platform_pose();
            let (c, theta) = (pp.translation.vector, rows[i].q[2]);
            let outline: Vec<(f64, f64)> = match robot.collision().platform {
                Some(PlatformShape::Box {
                    half_extents: he,
                    center,
                }) => [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                    .iter()
                    .map(|(sx, sy)| {
                        let p = pp * nalgebra::Point3::new(center.x + sx * he.x, center.y + sy * he.y, 0.0);
                        (p.x, p.y)
                    })
                    .collect(),
                Some(PlatformShape::Cylinder { radius, center, .. }) => {
                    let p = pp * nalgebra::Point3::new(center.x, center.y, 0.0);
                    circle_pts((p.x, p.y), radius)
                }
                None => circle_pts((c.x, c.y), 0.1),
            };
            panel.polygon(&mut svg, &outline, "none", &color);
            let tip = (c.x + 0.25 * theta.cos(), c.y + 0.25 * theta.sin());
            panel.polyline(&mut svg, [(c.x, c.y), tip].into_iter(), &color, 1.5, false);
        }
        let mut chain = vec![];
        let base_t = kin.link_frame(0).map(|f| f.translation.vector).unwrap_or_default();
        chain.push((base_t.x, base_t.y));
        for j in 0..robot.arm().dof() {
            if let Some((_, o)) = kin.joint_axis(j) {
                chain.push((o.x, o.y));
            }
        }
        let p = kin.ee_pose().translation.vector;
        chain.push((p.x, p.y));
        panel.polyline(&mut svg, chain.into_iter(), &color, 2.0, false);
        // Manipulability ellipse of the (x, y) rows: J̄_xy = U Σ Vᵀ, semi-axes σ_i u_i (scaled).
        kin.task_jacobian_into(TaskRows::PlanarPosition, &mut jxy)?;
        let gram = &jxy * jxy.transpose();
        if gram.iter().any(|v| !v.is_finite()) {
            continue;
        }
        let Some(svd) = nalgebra::SymmetricEigen::try_new(gram, f64::EPSILON, 200) else {
            continue;
        };
        let pts: Vec<(f64, f64)> = (0..48)
            .map(|s| {
                let a = s as f64 / 48.0 * std::f64::consts::TAU;
                let mut v = (0.0, 0.0);
                for e in 0..2 {
                    let sig = svd.eigenvalues[e].max(0.0).sqrt() * 0.15;
                    let u = svd.eigenvectors.column(e);
                    let f = if e == 0 { a.cos() } else { a.sin() };
                    v.0 += sig * f * u[0];
                    v.1 += sig * f * u[1];
                }
                (p.x + v.0, p.y + v.1)
            })
            .collect();
        panel.polygon(&mut svg, &pts, "none", COLORS[2]);
        let _ = k;
    }
    panel.polyline(&mut svg, reference.iter().copied(), COLORS[1], 2.0, true);
    panel.polyline(&mut svg, ee.iter().copied(), COLORS[0], 1.5, false);
    if has_posture {
        panel.polyline(&mut svg, base.iter().copied(), COLORS[3], 1.5, false);
    }
    if scenario.controller.kind() == crate::problem::ControllerKind::Decomposed
        && let Ok(c) = scenario.decomposed_controller()
    {
        let pr: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| {
                let (g, _) = c.planner().sample(&scenario.reference.sample(r.t));
                (g.x, g.y)
            })
            .collect();
        panel.polyline(&mut svg, pr.into_iter(), COLORS[4], 1.5, true);
    }
    panel.legend(
        &mut svg,
        &[
            ("EE reference", COLORS[1], true),
            ("EE path", COLORS[0], false),
            ("platform path (O')", COLORS[3], false),
            ("platform reference (decomposition)", COLORS[4], true),
            ("manipulability ellipse ×0.15", COLORS[2], false),
            ("robot snapshots (darker = later)", "#555555", false),
        ],
    );
    svg.push_str("</svg>\n");
    Ok(svg)
}

fn timeplots(scenario: &Scenario, rows: &[LogRow]) -> String {
    let t_end = rows.last().map_or(1.0, |r| r.t).max(1e-9);
    let has_dist = rows.iter().any(|r| r.min_distance.is_some());
    // Decomposition: platform error against its reference and the bound.
    let platform = platform_error(scenario, rows);
    let n_panels = 2 + usize::from(has_dist) + 2 * usize::from(platform.is_some());
    let (mut svg, mk) = time_panels(n_panels, 200.0, t_end);
    // ‖e‖, log scale.
    let (lo, hi) = log_range(rows.iter().map(|r| r.error_norm));
    let p = mk(0, (lo, hi), true);
    p.axes(&mut svg, "t [s]", "‖e‖", &format!("{} — tracking error", scenario.name));
    p.polyline(
        &mut svg,
        rows.iter().map(|r| (r.t, r.error_norm.max(lo))),
        COLORS[0],
        1.5,
        false,
    );
    // w and w_a.
    let yr = range(
        rows.iter()
            .flat_map(|r| [r.manipulability, r.arm_manipulability])
            .chain([0.0]),
    );
    let p = mk(1, yr, false);
    p.axes(&mut svg, "t [s]", "manipulability", "manipulability on the task rows");
    p.polyline(
        &mut svg,
        rows.iter().map(|r| (r.t, r.manipulability)),
        COLORS[0],
        1.5,
        false,
    );
    p.polyline(
        &mut svg,
        rows.iter().map(|r| (r.t, r.arm_manipulability)),
        COLORS[3],
        1.5,
        false,
    );
    p.legend(
        &mut svg,
        &[
            ("w (whole system)", COLORS[0], false),
            ("w_a (arm only)", COLORS[3], false),
        ],
    );
    if has_dist {
        let yr = range(rows.iter().filter_map(|r| r.min_distance).chain([0.0]));
        let p = mk(2, yr, false);
        p.axes(&mut svg, "t [s]", "d_min [m]", "minimum robot–obstacle distance");
        p.polyline(&mut svg, [(0.0, 0.0), (t_end, 0.0)].into_iter(), COLORS[1], 1.0, true);
        p.polyline(
            &mut svg,
            rows.iter().filter_map(|r| r.min_distance.map(|d| (r.t, d))),
            COLORS[0],
            1.5,
            false,
        );
        p.legend(
            &mut svg,
            &[("d_min", COLORS[0], false), ("contact (d = 0)", COLORS[1], true)],
        );
    }
    if let Some((errors, bound, eps2)) = platform {
        let base = 2 + usize::from(has_dist);
        let yr = range(errors.iter().map(|e| e.1).chain([0.0, bound * 1.1]));
        let p = mk(base, yr, false);
        p.axes(
            &mut svg,
            "t [s]",
            "‖p − p_r‖ [m]",
            "platform position error and the bound ε1√(1+ε2²/16)",
        );
        let band = [(0.0, 0.0), (t_end, 0.0), (t_end, bound), (0.0, bound)];
        p.polygon(&mut svg, &band, "rgba(44,160,44,0.15)", "none");
        p.polyline(&mut svg, errors.iter().map(|e| (e.0, e.1)), COLORS[0], 1.5, false);
        p.legend(
            &mut svg,
            &[("‖p − p_r‖", COLORS[0], false), ("bound (band)", COLORS[2], false)],
        );
        let yr = range(errors.iter().map(|e| e.2).chain([-eps2 * 1.1, eps2 * 1.1]));
        let p = mk(base + 1, yr, false);
        p.axes(
            &mut svg,
            "t [s]",
            "θ − θ_r [rad]",
            "platform heading error and the bound ±ε2",
        );
        let band = [(0.0, -eps2), (t_end, -eps2), (t_end, eps2), (0.0, eps2)];
        p.polygon(&mut svg, &band, "rgba(44,160,44,0.15)", "none");
        p.polyline(&mut svg, errors.iter().map(|e| (e.0, e.2)), COLORS[0], 1.5, false);
    }
    svg.push_str("</svg>\n");
    svg
}

/// For a decomposition scenario with transverse functions: per row
/// (t, ‖p − p_r‖, wrap(θ − θ_r)), and the bounds ε1√(1+ε2²/16) and ε2.
#[allow(clippy::type_complexity)]
fn platform_error(scenario: &Scenario, rows: &[LogRow]) -> Option<(Vec<(f64, f64, f64)>, f64, f64)> {
    if scenario.controller.kind() != crate::problem::ControllerKind::Decomposed {
        return None;
    }
    let c = scenario.decomposed_controller().ok()?;
    let d = scenario.controller.decomposed()?;
    let (e1, e2) = (d.eps1?, d.eps2?);
    let errors = rows
        .iter()
        .map(|r| {
            let (g, _) = c.planner().sample(&scenario.reference.sample(r.t));
            let dp = ((r.q[0] - g.x).powi(2) + (r.q[1] - g.y).powi(2)).sqrt();
            (r.t, dp, crate::math::wrap_angle(r.q[2] - g.z))
        })
        .collect();
    Some((errors, e1 * (1.0 + e2 * e2 / 16.0).sqrt(), e2))
}

/// Overlaid time plots of two runs (pseudo-inverse and QP): ‖e‖ (log) and,
/// with obstacles, the minimum distance.
pub fn write_comparison(scenario: &Scenario, pinv: &[LogRow], qp: &[LogRow], path: &Path) -> Result<()> {
    let all = || pinv.iter().chain(qp);
    let t_end = all().map(|r| r.t).fold(1e-9, f64::max);
    let has_dist = all().any(|r| r.min_distance.is_some());
    let n_panels = if has_dist { 2 } else { 1 };
    let (mut svg, mk) = time_panels(n_panels, 220.0, t_end);
    let (lo, hi) = log_range(all().map(|r| r.error_norm));
    let p = mk(0, (lo, hi), true);
    p.axes(
        &mut svg,
        "t [s]",
        "‖e‖",
        &format!("{} — tracking error, pseudo-inverse vs QP", scenario.name),
    );
    p.polyline(
        &mut svg,
        pinv.iter().map(|r| (r.t, r.error_norm.max(lo))),
        COLORS[0],
        1.5,
        false,
    );
    p.polyline(
        &mut svg,
        qp.iter().map(|r| (r.t, r.error_norm.max(lo))),
        COLORS[1],
        1.5,
        true,
    );
    p.legend(
        &mut svg,
        &[("pseudo-inverse", COLORS[0], false), ("QP", COLORS[1], true)],
    );
    if has_dist {
        let yr = range(all().filter_map(|r| r.min_distance).chain([0.0]));
        let p = mk(1, yr, false);
        p.axes(&mut svg, "t [s]", "d_min [m]", "minimum robot–obstacle distance");
        p.polyline(&mut svg, [(0.0, 0.0), (t_end, 0.0)].into_iter(), COLORS[5], 1.0, true);
        p.polyline(
            &mut svg,
            pinv.iter().filter_map(|r| r.min_distance.map(|d| (r.t, d))),
            COLORS[0],
            1.5,
            false,
        );
        p.polyline(
            &mut svg,
            qp.iter().filter_map(|r| r.min_distance.map(|d| (r.t, d))),
            COLORS[1],
            1.5,
            true,
        );
        p.legend(
            &mut svg,
            &[
                ("pseudo-inverse", COLORS[0], false),
                ("QP", COLORS[1], true),
                ("contact", COLORS[5], true),
            ],
        );
    }
    svg.push_str("</svg>\n");
    write(path, svg)
}

/// `comparison.svg` of several runs on one problem: the tracking error (log
/// scale) and, with obstacles, the minimum distance, each run in its own
/// colour (and alternately dashed), overlaid on one time axis.
pub fn write_comparison_many(title: &str, runs: &[(&str, &[LogRow])], path: &Path) -> Result<()> {
    let all = || runs.iter().flat_map(|(_, rows)| rows.iter());
    let t_end = all().map(|r| r.t).fold(1e-9, f64::max);
    let has_dist = all().any(|r| r.min_distance.is_some());
    let n_panels = if has_dist { 2 } else { 1 };
    let (mut svg, mk) = time_panels(n_panels, 220.0, t_end);
    let style = |k: usize| (COLORS[k % (COLORS.len() - 1)], k % 2 == 1);
    let legend: Vec<(&str, &str, bool)> = runs
        .iter()
        .enumerate()
        .map(|(k, (label, _))| {
            let (c, d) = style(k);
            (*label, c, d)
        })
        .collect();
    let (lo, hi) = log_range(all().map(|r| r.error_norm));
    let p = mk(0, (lo, hi), true);
    p.axes(&mut svg, "t [s]", "‖e‖", &format!("{title} — tracking error"));
    for (k, (_, rows)) in runs.iter().enumerate() {
        let (c, d) = style(k);
        p.polyline(&mut svg, rows.iter().map(|r| (r.t, r.error_norm.max(lo))), c, 1.5, d);
    }
    p.legend(&mut svg, &legend);
    if has_dist {
        let yr = range(all().filter_map(|r| r.min_distance).chain([0.0]));
        let p = mk(1, yr, false);
        p.axes(&mut svg, "t [s]", "d_min [m]", "minimum distance (all pairs)");
        p.polyline(&mut svg, [(0.0, 0.0), (t_end, 0.0)].into_iter(), COLORS[5], 1.0, true);
        for (k, (_, rows)) in runs.iter().enumerate() {
            let (c, d) = style(k);
            p.polyline(
                &mut svg,
                rows.iter().filter_map(|r| r.min_distance.map(|x| (r.t, x))),
                c,
                1.5,
                d,
            );
        }
        let mut entries = legend.clone();
        entries.push(("contact", COLORS[5], true));
        p.legend(&mut svg, &entries);
    }
    svg.push_str("</svg>\n");
    write(path, svg)
}
