// The replay page's program. It reads the run data embedded in the page
// (the JSON block #replay-data, written by src/replay.rs), draws the 3D view
// with WebGL and the time plots with Canvas 2D, and keeps both on one time
// cursor driven by the slider, the buttons, the keyboard, the plots and the
// address's #t=SECONDS. It uses only the browser's own APIs and fetches
// nothing.
(function () {
  'use strict';

  // Errors are recorded on <body> (data-error) for whoever inspects the
  // page, e.g. the browser test; data-ready says the first frame is drawn.
  window.addEventListener('error', (e) => {
    document.body.dataset.error = String(e.message || e);
  });

  // ---------------------------------------------------------------------
  // Colours: those of the SVG figures (src/plot.rs COLORS), same meanings.
  // EE path / pseudo-inverse: blue; EE reference / QP / limits: red;
  // manipulability ellipse: green; platform path, w_a: orange; platform
  // reference (decomposition): purple; neutral: gray.
  const C = {
    blue: '#1f77b4', red: '#d62728', green: '#2ca02c', orange: '#ff7f0e', purple: '#9467bd', gray: '#7f7f7f',
  };
  const ROBOT_ARM = '#5f6b78';
  const WHEEL = '#2b2b2b';
  const OBSTACLE = '#b4b4b4';
  // Statuses other than solved/exact, marked on the time axes.
  const STATUS_COLORS = {
    damped: '#bcbd22',
    feasible_uncertified: '#17becf',
    fallback_soft_task: '#ffbb78',
    fallback_no_acceleration_limit: '#ff9896',
    fallback_relaxed_dampers: '#e377c2',
    fallback_box_only: '#c5b0d5',
    fallback_damped_pinv: '#8c564b',
    fallback_safe_stop: '#000000',
    safe_stop: '#000000',
  };
  const OK_STATUSES = ['solved', 'exact'];
  const PALETTE = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f',
    '#bcbd22', '#17becf', '#393b79', '#637939', '#8c6d31', '#843c39'];
  const CONTROLLER_NAMES = { pinv: 'pseudo-inverse', qp: 'QP', decomposed: 'decomposition' };

  const $ = (id) => document.getElementById(id);
  const el = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  };

  function hexRgb(hex, alpha) {
    const v = parseInt(hex.slice(1), 16);
    return [((v >> 16) & 255) / 255, ((v >> 8) & 255) / 255, (v & 255) / 255, alpha === undefined ? 1 : alpha];
  }

  // Numbers as people read them: 3 significant digits, exponent when small or large.
  function fmt(v, digits) {
    if (v === null || v === undefined || !isFinite(v)) return '–';
    const d = digits || 3;
    const a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(d - 1);
    return String(Number(v.toPrecision(d)));
  }

  // ---------------------------------------------------------------------
  // Data.
  const DATA = JSON.parse($('replay-data').textContent);
  const SC = DATA.scenario;
  const ROBOT = DATA.robot;

  function floats(list) {
    const out = new Float64Array(list.length);
    for (let i = 0; i < list.length; i++) out[i] = list[i] === null ? NaN : list[i];
    return out;
  }

  function decodeF32(b64) {
    const bin = atob(b64);
    const view = new DataView(new ArrayBuffer(bin.length));
    for (let i = 0; i < bin.length; i++) view.setUint8(i, bin.charCodeAt(i));
    const out = new Float32Array(bin.length >> 2);
    for (let k = 0; k < out.length; k++) out[k] = view.getFloat32(4 * k, true);
    return out;
  }

  const COMPARE = DATA.runs.length > 1;
  const RUNS = DATA.runs.map((r, k) => {
    const run = {
      label: r.label,
      name: CONTROLLER_NAMES[r.label] || r.label,
      color: COMPARE ? [C.blue, C.red, C.green, C.purple][k % 4] : C.blue,
      dash: COMPARE && k % 2 === 1,
      summary: r.summary,
      n: r.t.length,
      step: r.step,
      t: floats(r.t),
      e: floats(r.error_norm),
      w: floats(r.manipulability),
      wa: floats(r.arm_manipulability),
      d: floats(r.min_distance),
      q: floats(r.q),
      u: floats(r.u),
      status: r.status,
      statuses: r.statuses,
      detail: r.detail,
      details: r.details,
      stuck: r.stuck,
      uLo: r.u_lower,
      uHi: r.u_upper,
      L: r.layout,
      F: decodeF32(r.frames),
    };
    run.nq = run.q.length / Math.max(run.n, 1);
    run.nu = run.u.length / Math.max(run.n, 1);
    return run;
  });
  const T_END = Math.max(...RUNS.map((r) => (r.n ? r.t[r.n - 1] : 0)), 1e-9);
  const HAS_DIST = RUNS.some((r) => r.d.some((v) => isFinite(v)));
  const D_S = SC.stopping_distance;

  // Index of the row shown at time t: the last row at or before t.
  function indexAt(run, t) {
    const a = run.t;
    if (run.n === 0) return -1;
    if (t <= a[0]) return 0;
    let lo = 0, hi = run.n - 1;
    if (t >= a[hi]) return hi;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (a[mid] <= t + 1e-9) lo = mid; else hi = mid;
    }
    return lo;
  }

  // ---------------------------------------------------------------------
  // Header: what was run and how it went.
  function fact(label, value, cls) {
    const s = el('span', 'fact' + (cls ? ' ' + cls : ''));
    s.append(label + ' ');
    s.append(el('b', null, value));
    return s;
  }

  function buildHeader() {
    $('title').textContent = SC.name;
    $('description').textContent = SC.description;
    const controllers = COMPARE ? RUNS.map((r) => r.name).join(' vs ') : RUNS[0].name;
    const arm = ROBOT.arm_dof ? ' carrying a ' + ROBOT.arm_dof + '-joint arm' : '';
    $('facts').textContent = 'robot ' + ROBOT.name + ': ' + ROBOT.class + arm + ' · task ' + SC.task +
      ' · controller ' + controllers + ' · dt ' + SC.dt + ' s, ' + SC.duration + ' s' +
      (D_S !== null ? ' · obstacle dampers stop at d_s = ' + D_S + ' m' : '');
    const box = $('outcomes');
    for (const run of RUNS) {
      const s = run.summary;
      const div = el('div', 'run');
      if (COMPARE) {
        const name = el('span', 'run-name');
        const sw = el('span', 'swatch');
        sw.style.background = run.color;
        name.append(sw, run.name);
        div.append(name);
      }
      if (s.error) {
        const t = s.error_time !== null ? s.error_time : s.time_reached;
        div.append(fact('', 'failed at t = ' + fmt(t, 4) + ' s: ' + s.error, 'bad'));
      } else {
        div.append(fact('', 'completed, ' + s.steps + ' steps', 'good'));
      }
      div.append(fact('final ‖e‖', fmt(s.tracking_error_final)));
      if (s.tracking_error_max_after_transient !== null) {
        div.append(fact('max ‖e‖ after ' + fmt(s.transient_time) + ' s', fmt(s.tracking_error_max_after_transient)));
      }
      if (s.min_obstacle_distance !== null) {
        const d = s.min_obstacle_distance;
        const bad = d < 0 || (D_S !== null && d < D_S - 1e-3);
        const what = d < 0 ? ' (collision)' : (D_S !== null ? (bad ? ' (< d_s)' : ' (≥ d_s − 1 mm)') : '');
        div.append(fact('min distance', fmt(d, 3) + ' m' + what, bad ? 'bad' : 'good'));
      }
      if (s.min_joint_limit_margin !== null) {
        div.append(fact('min joint margin', fmt(s.min_joint_limit_margin), s.min_joint_limit_margin < 0 ? 'bad' : ''));
      }
      div.append(fact('mean w', fmt(s.manipulability_mean)));
      if (s.stuck_since !== null) div.append(fact('stuck from', 't = ' + fmt(s.stuck_since, 4) + ' s', 'bad'));
      const counts = Object.entries(s.status_counts).sort((a, b) => b[1] - a[1]);
      div.append(fact('statuses', counts.map(([k, v]) => k + ' ' + v).join(', ')));
      div.append(fact('cycle median', fmt(s.cycle_time_us.median) + ' µs'));
      box.append(div);
    }
  }

  // ---------------------------------------------------------------------
  // Small linear algebra: 4×4 matrices column-major (as WebGL wants them),
  // 3×3 rotations row-major (as the data has them).
  const V = {
    sub: (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]],
    add: (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]],
    scale: (a, s) => [a[0] * s, a[1] * s, a[2] * s],
    dot: (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
    cross: (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]],
    norm: (a) => Math.hypot(a[0], a[1], a[2]),
    unit: (a) => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; },
  };

  function mul4(a, b) {
    const o = new Float32Array(16);
    for (let c = 0; c < 4; c++) {
      for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
    }
    return o;
  }

  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2);
    const o = new Float32Array(16);
    o[0] = f / aspect; o[5] = f; o[10] = (far + near) / (near - far); o[11] = -1;
    o[14] = (2 * far * near) / (near - far);
    return o;
  }

  function lookAt(eye, target, up) {
    const z = V.unit(V.sub(eye, target));
    let x = V.cross(up, z);
    if (V.norm(x) < 1e-9) x = [1, 0, 0];
    x = V.unit(x);
    const y = V.cross(z, x);
    const o = new Float32Array(16);
    o[0] = x[0]; o[4] = x[1]; o[8] = x[2];
    o[1] = y[0]; o[5] = y[1]; o[9] = y[2];
    o[2] = z[0]; o[6] = z[1]; o[10] = z[2];
    o[12] = -V.dot(x, eye); o[13] = -V.dot(y, eye); o[14] = -V.dot(z, eye); o[15] = 1;
    return o;
  }

  // Model and normal matrices of rotation R (row-major 3×3), translation t
  // and per-axis scale s: M = T·R·S, N = R·S⁻¹.
  function model(R, t, s) {
    const m = new Float32Array(16);
    const n = new Float32Array(9);
    for (let j = 0; j < 3; j++) {
      for (let i = 0; i < 3; i++) {
        m[j * 4 + i] = R[i * 3 + j] * s[j];
        n[j * 3 + i] = R[i * 3 + j] / (s[j] || 1e-9);
      }
    }
    m[12] = t[0]; m[13] = t[1]; m[14] = t[2]; m[15] = 1;
    return { m, n };
  }

  const IDENTITY = [1, 0, 0, 0, 1, 0, 0, 0, 1];

  function rotZ(a) {
    const c = Math.cos(a), s = Math.sin(a);
    return [c, -s, 0, s, c, 0, 0, 0, 1];
  }

  function mul3(a, b) {
    const o = new Array(9).fill(0);
    for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) for (let k = 0; k < 3; k++) o[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
    return o;
  }

  function apply3(R, v) {
    return [R[0] * v[0] + R[1] * v[1] + R[2] * v[2], R[3] * v[0] + R[4] * v[1] + R[5] * v[2],
      R[6] * v[0] + R[7] * v[1] + R[8] * v[2]];
  }

  // A rotation whose z axis is the direction d.
  function alignZ(d) {
    const z = V.unit(d);
    const a = Math.abs(z[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0];
    const x = V.unit(V.cross(a, z));
    const y = V.cross(z, x);
    return [x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]];
  }

  function quatRot(x, y, z, w) {
    return [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
      2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
      2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)];
  }

  // ---------------------------------------------------------------------
  // Geometry of one row of a run, from its frames (world frame, m).
  function frameAt(run, i) {
    const L = run.L, F = run.F, o = i * L.stride;
    const g = {};
    if (L.platform !== null) g.platform = [F[o + L.platform], F[o + L.platform + 1], F[o + L.platform + 2]];
    g.steer = [];
    if (L.steer !== null) for (let k = L.steer; k < L.bodies; k++) g.steer.push(F[o + k]);
    g.bodies = ROBOT.bodies.map((b, k) => {
      const p = o + L.bodies + 6 * k;
      return { a: [F[p], F[p + 1], F[p + 2]], b: [F[p + 3], F[p + 4], F[p + 5]], r: b.radius, ball: b.ball };
    });
    const e = o + L.ee;
    g.ee = [F[e], F[e + 1], F[e + 2]];
    g.eeR = quatRot(F[e + 3], F[e + 4], F[e + 5], F[e + 6]);
    const r = o + L.reference;
    g.ref = [F[r], F[r + 1], F[r + 2]];
    g.refR = quatRot(F[r + 3], F[r + 4], F[r + 5], F[r + 6]);
    if (L.platform_reference !== null) {
      const p = o + L.platform_reference;
      g.platformRef = [F[p], F[p + 1], F[p + 2]];
    }
    g.obstacles = DATA.obstacles.map((ob) => {
      if (ob.moving === null || L.obstacles === null) return ob.position;
      const p = o + L.obstacles + 3 * ob.moving;
      // An element of a set (spheres, boxes, a mesh) sits at a fixed offset
      // (world frame) from the set's moving frame.
      const d = ob.offset || [0, 0, 0];
      return [F[p] + d[0], F[p + 1] + d[1], F[p + 2] + d[2]];
    });
    return g;
  }

  function pathOf(run, fn) {
    const pts = new Float32Array(3 * run.n);
    for (let i = 0; i < run.n; i++) {
      const p = fn(run.L.stride * i, run.F);
      pts[3 * i] = p[0]; pts[3 * i + 1] = p[1]; pts[3 * i + 2] = p[2];
    }
    return pts;
  }

  // Bounding boxes: `robot` of every robot point of every row and the
  // references (what the initial view frames, with the parts of obstacles
  // near it), `all` with the bounded obstacles too (what the grid covers).
  function sceneBoxes() {
    const robot = sceneBox(false);
    const all = sceneBox(true);
    const near = { lo: V.sub(robot.lo, [0.3, 0.3, 0.3]), hi: V.add(robot.hi, [0.3, 0.3, 0.3]) };
    const view = { lo: robot.lo.slice(), hi: robot.hi.slice(), points: robot.points };
    for (const ob of DATA.obstacles) {
      const b = obstacleAabb(ob);
      if (!b) continue;
      const lo = [0, 1, 2].map((k) => Math.max(b.lo[k], near.lo[k]));
      const hi = [0, 1, 2].map((k) => Math.min(b.hi[k], near.hi[k]));
      if ([0, 1, 2].some((k) => lo[k] > hi[k])) continue;
      for (let k = 0; k < 3; k++) {
        view.lo[k] = Math.min(view.lo[k], lo[k]);
        view.hi[k] = Math.max(view.hi[k], hi[k]);
      }
      for (let c = 0; c < 8; c++) view.points.push([c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2]]);
    }
    return { all, view };
  }

  function sceneBox(withObstacles) {
    const lo = [Infinity, Infinity, 0], hi = [-Infinity, -Infinity, 0.5];
    const points = [];
    const add = (p, r) => {
      if (!p.every(isFinite)) return;
      for (let k = 0; k < 3; k++) {
        lo[k] = Math.min(lo[k], p[k] - (r || 0));
        hi[k] = Math.max(hi[k], p[k] + (r || 0));
      }
      points.push(p);
    };
    for (const run of RUNS) {
      const step = Math.max(1, Math.floor(run.n / 200));
      for (let i = 0; i < run.n; i += step) {
        const g = frameAt(run, i);
        if (g.platform) {
          const P = ROBOT.platform;
          const r = P ? (P.shape === 'box' ? Math.hypot(P.half_extents[0], P.half_extents[1]) : P.radius) : 0.3;
          const top = P ? P.center[2] + (P.shape === 'box' ? P.half_extents[2] : P.half_height) : 0.3;
          for (const [dx, dy] of [[r, 0], [-r, 0], [0, r], [0, -r]]) {
            add([g.platform[0] + dx, g.platform[1] + dy, 0], 0);
            add([g.platform[0] + dx, g.platform[1] + dy, top], 0);
          }
        }
        for (const b of g.bodies) { add(b.a, b.r); add(b.b, b.r); }
        add(g.ref, 0);
      }
    }
    for (const ob of withObstacles ? DATA.obstacles : []) {
      const b = obstacleAabb(ob);
      if (b && V.norm(V.sub(b.hi, b.lo)) < 100) { add(b.lo, 0); add(b.hi, 0); }
    }
    if (!isFinite(lo[0])) { lo[0] = lo[1] = -1; hi[0] = hi[1] = 1; }
    return { lo, hi, points };
  }

  // World axis-aligned box of a bounded obstacle at its pose of t = 0.
  function obstacleAabb(ob) {
    let e;
    switch (ob.shape) {
      case 'ball': e = [ob.radius, ob.radius, ob.radius]; break;
      case 'cuboid': e = ob.half_extents; break;
      case 'capsule': e = [ob.radius, ob.radius, ob.half_height + ob.radius]; break;
      case 'cylinder': e = [ob.radius, ob.radius, ob.half_height]; break;
      case 'convex': { const r = obstacleRadius(ob); e = [r, r, r]; break; }
      default: return null;
    }
    const R = ob.rotation;
    const h = [0, 1, 2].map((i) => Math.abs(R[3 * i]) * e[0] + Math.abs(R[3 * i + 1]) * e[1] + Math.abs(R[3 * i + 2]) * e[2]);
    return { lo: V.sub(ob.position, h), hi: V.add(ob.position, h) };
  }

  function obstacleRadius(ob) {
    switch (ob.shape) {
      case 'ball': return ob.radius;
      case 'cuboid': return Math.hypot(...ob.half_extents);
      case 'capsule': return ob.half_height + ob.radius;
      case 'cylinder': return Math.hypot(ob.half_height, ob.radius);
      case 'convex': return Math.max(...ob.points.map((p) => Math.hypot(...p)));
      default: return Infinity;
    }
  }

  // ---------------------------------------------------------------------
  // WebGL renderer.
  const glCanvas = $('gl');
  const overlay = $('overlay');
  const ctx2d = overlay.getContext('2d');
  let gl = null;
  try {
    gl = glCanvas.getContext('webgl', { antialias: true, preserveDrawingBuffer: true, stencil: true, alpha: false });
  } catch (e) {
    gl = null;
  }
  if (!gl) $('gl-error').hidden = false;

  const MESH_VS = `
    attribute vec3 aPos;
    attribute vec3 aNormal;
    uniform mat4 uViewProj;
    uniform mat4 uModel;
    uniform mat3 uNormal;
    varying vec3 vNormal;
    varying vec3 vWorld;
    void main() {
      vec4 w = uModel * vec4(aPos, 1.0);
      vWorld = w.xyz;
      vNormal = uNormal * aNormal;
      gl_Position = uViewProj * w;
    }`;
  // Lambert and a little Blinn–Phong from a light above the camera, plus a
  // sky/ground hemisphere term; uShade = 0 gives the flat colour (shadows).
  const MESH_FS = `
    precision mediump float;
    uniform vec4 uColor;
    uniform vec3 uLight;
    uniform vec3 uEye;
    uniform float uShade;
    varying vec3 vNormal;
    varying vec3 vWorld;
    void main() {
      vec3 n = normalize(vNormal);
      vec3 v = normalize(uEye - vWorld);
      if (dot(n, v) < 0.0) n = -n;
      float diff = max(dot(n, uLight), 0.0);
      float hemi = 0.5 + 0.5 * n.z;
      vec3 h = normalize(uLight + v);
      float spec = pow(max(dot(n, h), 0.0), 48.0) * 0.18;
      vec3 c = uColor.rgb * (0.32 + 0.22 * hemi + 0.5 * diff) + vec3(spec);
      gl_FragColor = vec4(mix(uColor.rgb, c, uShade), uColor.a);
    }`;
  // Lines of a width in pixels: each segment is a quad pushed sideways in
  // screen space; aDist (m along the line) makes the dashes.
  const LINE_VS = `
    attribute vec3 aA;
    attribute vec3 aB;
    attribute vec2 aCorner;
    attribute float aDist;
    uniform mat4 uViewProj;
    uniform vec2 uViewport;
    uniform float uWidth;
    uniform vec3 uOffset;
    varying float vDist;
    void main() {
      vec4 ca = uViewProj * vec4(aA + uOffset, 1.0);
      vec4 cb = uViewProj * vec4(aB + uOffset, 1.0);
      vec4 c = aCorner.x < 0.5 ? ca : cb;
      vec2 sa = ca.xy / ca.w * uViewport;
      vec2 sb = cb.xy / cb.w * uViewport;
      vec2 d = sb - sa;
      d = length(d) < 1e-6 ? vec2(1.0, 0.0) : normalize(d);
      c.xy += vec2(-d.y, d.x) * aCorner.y * uWidth / uViewport * c.w;
      c.z -= 2e-4 * c.w;
      vDist = aDist;
      gl_Position = c;
    }`;
  const LINE_FS = `
    #ifdef GL_FRAGMENT_PRECISION_HIGH
    precision highp float;
    #else
    precision mediump float;
    #endif
    uniform vec4 uColor;
    uniform vec2 uDash;
    varying float vDist;
    void main() {
      if (uDash.x > 0.0 && mod(vDist, uDash.x + uDash.y) > uDash.x) discard;
      gl_FragColor = uColor;
    }`;

  function program(vs, fs) {
    const mk = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, mk(gl.VERTEX_SHADER, vs));
    gl.attachShader(p, mk(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    const info = { p, a: {}, u: {} };
    for (let i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_ATTRIBUTES); i++) {
      const a = gl.getActiveAttrib(p, i);
      info.a[a.name] = gl.getAttribLocation(p, a.name);
    }
    for (let i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); i++) {
      const u = gl.getActiveUniform(p, i);
      info.u[u.name] = gl.getUniformLocation(p, u.name);
    }
    return info;
  }

  // A mesh: interleaved position and normal, triangles.
  function mesh(pos, nrm, idx) {
    const data = new Float32Array(pos.length * 2);
    for (let i = 0; i < pos.length / 3; i++) {
      data.set(pos.slice(3 * i, 3 * i + 3), 6 * i);
      data.set(nrm.slice(3 * i, 3 * i + 3), 6 * i + 3);
    }
    const vb = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, vb);
    gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
    const ib = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ib);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint16Array(idx), gl.STATIC_DRAW);
    return { vb, ib, count: idx.length };
  }

  // Unit sphere.
  function sphereMesh(rings, segs) {
    const pos = [], idx = [];
    for (let i = 0; i <= rings; i++) {
      const th = (Math.PI * i) / rings;
      for (let j = 0; j <= segs; j++) {
        const ph = (2 * Math.PI * j) / segs;
        pos.push(Math.sin(th) * Math.cos(ph), Math.sin(th) * Math.sin(ph), Math.cos(th));
      }
    }
    for (let i = 0; i < rings; i++) {
      for (let j = 0; j < segs; j++) {
        const a = i * (segs + 1) + j, b = a + segs + 1;
        idx.push(a, b, a + 1, a + 1, b, b + 1);
      }
    }
    return mesh(pos, pos, idx);
  }

  // Unit cylinder: radius 1 around z, from z = 0 to z = 1, with or without caps.
  function cylinderMesh(segs, caps) {
    const pos = [], nrm = [], idx = [];
    for (let j = 0; j <= segs; j++) {
      const ph = (2 * Math.PI * j) / segs, c = Math.cos(ph), s = Math.sin(ph);
      pos.push(c, s, 0, c, s, 1);
      nrm.push(c, s, 0, c, s, 0);
    }
    for (let j = 0; j < segs; j++) {
      const a = 2 * j;
      idx.push(a, a + 2, a + 1, a + 1, a + 2, a + 3);
    }
    if (caps) {
      for (const z of [0, 1]) {
        const centre = pos.length / 3;
        pos.push(0, 0, z);
        nrm.push(0, 0, z ? 1 : -1);
        for (let j = 0; j <= segs; j++) {
          const ph = (2 * Math.PI * j) / segs;
          pos.push(Math.cos(ph), Math.sin(ph), z);
          nrm.push(0, 0, z ? 1 : -1);
        }
        for (let j = 0; j < segs; j++) {
          if (z) idx.push(centre, centre + 1 + j, centre + 2 + j);
          else idx.push(centre, centre + 2 + j, centre + 1 + j);
        }
      }
    }
    return mesh(pos, nrm, idx);
  }

  // Cube [−1, 1]³ with one normal per face.
  function boxMesh() {
    const pos = [], nrm = [], idx = [];
    const faces = [[0, 1], [0, -1], [1, 1], [1, -1], [2, 1], [2, -1]];
    for (const [axis, sign] of faces) {
      const u = (axis + 1) % 3, v = (axis + 2) % 3;
      const base = pos.length / 3;
      for (const [a, b] of [[-1, -1], [1, -1], [1, 1], [-1, 1]]) {
        const p = [0, 0, 0];
        p[axis] = sign; p[u] = a * sign; p[v] = b;
        pos.push(...p);
        const n = [0, 0, 0];
        n[axis] = sign;
        nrm.push(...n);
      }
      idx.push(base, base + 1, base + 2, base, base + 2, base + 3);
    }
    return mesh(pos, nrm, idx);
  }

  // Square [−1, 1]² in the plane z = 0.
  function quadMesh() {
    return mesh([-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0], [0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1], [0, 1, 2, 0, 2, 3]);
  }

  // Convex hull triangles with flat normals (obstacle frame).
  function convexMesh(points, triangles) {
    const pos = [], nrm = [], idx = [];
    for (const t of triangles) {
      const [a, b, c] = t.map((i) => points[i]);
      const n = V.unit(V.cross(V.sub(b, a), V.sub(c, a)));
      const base = pos.length / 3;
      pos.push(...a, ...b, ...c);
      nrm.push(...n, ...n, ...n);
      idx.push(base, base + 1, base + 2);
    }
    return mesh(pos, nrm, idx);
  }

  // Line buffers: one quad (6 vertices of 9 floats) per segment.
  // segments: array of [a, b, distA, distB]; `into`: a buffer of as many
  // segments to overwrite (for lines that move every frame).
  function lineBuffer(segments, into) {
    const data = new Float32Array(segments.length * 6 * 9);
    const corners = [[0, -1], [0, 1], [1, -1], [1, -1], [0, 1], [1, 1]];
    let o = 0;
    for (const [a, b, da, db] of segments) {
      for (const [cx, cy] of corners) {
        data[o++] = a[0]; data[o++] = a[1]; data[o++] = a[2];
        data[o++] = b[0]; data[o++] = b[1]; data[o++] = b[2];
        data[o++] = cx; data[o++] = cy;
        data[o++] = cx ? db : da;
      }
    }
    if (into) {
      gl.bindBuffer(gl.ARRAY_BUFFER, into.vb);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, data);
      return into;
    }
    const vb = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, vb);
    gl.bufferData(gl.ARRAY_BUFFER, data, gl.DYNAMIC_DRAW);
    return { vb, segments: segments.length };
  }

  // A polyline through points (Float32Array xyz…), skipping non-finite points.
  function polylineBuffer(pts) {
    const segs = [];
    let dist = 0;
    for (let i = 0; i + 1 < pts.length / 3; i++) {
      const a = [pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]];
      const b = [pts[3 * i + 3], pts[3 * i + 4], pts[3 * i + 5]];
      const len = V.norm(V.sub(b, a));
      if (!isFinite(len)) { segs.push([a, a, dist, dist]); continue; }
      segs.push([a, b, dist, dist + len]);
      dist += len;
    }
    return lineBuffer(segs);
  }

  let MESH, LINE, SPHERE, CYL, CYL_CAPS, BOX, QUAD;
  const OBSTACLE_MESHES = [];
  const OBSTACLE_EDGES = [];
  const PATHS = [];
  let GRID = null;
  let TRIAD = null;

  function initGL() {
    MESH = program(MESH_VS, MESH_FS);
    LINE = program(LINE_VS, LINE_FS);
    SPHERE = sphereMesh(12, 20);
    CYL = cylinderMesh(24, false);
    CYL_CAPS = cylinderMesh(32, true);
    BOX = boxMesh();
    QUAD = quadMesh();
    for (const ob of DATA.obstacles) {
      OBSTACLE_MESHES.push(ob.shape === 'convex' && ob.triangles.length ? convexMesh(ob.points, ob.triangles) : null);
      const edges = obstacleEdges(ob);
      OBSTACLE_EDGES.push(edges.length ? lineBuffer(edges) : null);
    }
    for (const run of RUNS) {
      const L = run.L;
      PATHS.push({
        ee: polylineBuffer(pathOf(run, (o, F) => [F[o + L.ee], F[o + L.ee + 1], F[o + L.ee + 2]])),
        ref: polylineBuffer(pathOf(run, (o, F) => [F[o + L.reference], F[o + L.reference + 1], F[o + L.reference + 2]])),
        platform: L.platform === null ? null
          : polylineBuffer(pathOf(run, (o, F) => [F[o + L.platform], F[o + L.platform + 1], 0.004])),
        platformRef: L.platform_reference === null ? null
          : polylineBuffer(pathOf(run, (o, F) => [F[o + L.platform_reference], F[o + L.platform_reference + 1], 0.004])),
      });
    }
    gl.enable(gl.DEPTH_TEST);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
  }

  // The ground grid: spacing from the scene size, lines every step and
  // bolder ones every 5 steps, the world axes at the origin.
  function niceStep(span, n) {
    const raw = span / n;
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const f = raw / mag;
    return mag * (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10);
  }

  function buildGrid(box) {
    const span = Math.max(box.hi[0] - box.lo[0], box.hi[1] - box.lo[1], 1);
    const step = niceStep(span, 10);
    const x0 = Math.floor(Math.min(box.lo[0], 0) / step - 1) * step, x1 = Math.ceil(Math.max(box.hi[0], 0) / step + 1) * step;
    const y0 = Math.floor(Math.min(box.lo[1], 0) / step - 1) * step, y1 = Math.ceil(Math.max(box.hi[1], 0) / step + 1) * step;
    const minor = [], major = [];
    const isMajor = (v) => Math.abs(v / (5 * step) - Math.round(v / (5 * step))) < 1e-6;
    for (let x = x0; x <= x1 + 1e-9; x += step) (isMajor(x) ? major : minor).push([[x, y0, 0], [x, y1, 0], 0, 0]);
    for (let y = y0; y <= y1 + 1e-9; y += step) (isMajor(y) ? major : minor).push([[x0, y, 0], [x1, y, 0], 0, 0]);
    const axis = 2 * step;
    return {
      step, x0, x1, y0, y1, axis,
      minor: lineBuffer(minor), major: lineBuffer(major),
      axes: [[0, 0, 0], [axis, 0, 0], [0, axis, 0], [0, 0, axis]],
      axisBuffers: [0, 1, 2].map((k) => lineBuffer([[[0, 0, 0.001], [[axis, 0, 0.001], [0, axis, 0.001], [0, 0, axis]][k], 0, 0]])),
    };
  }

  // Camera: orbit about a target (azimuth, elevation, distance), z up.
  const FOV = (35 * Math.PI) / 180;
  let SCENE = null, HOME = null;
  const cam = { target: [0, 0, 0], az: -2.2, el: 0.5, dist: 5 };
  let follow = false;
  let layout = COMPARE ? 'side' : 'single';

  function eyeOf(c) {
    return [c.target[0] + c.dist * Math.cos(c.el) * Math.cos(c.az), c.target[1] + c.dist * Math.cos(c.el) * Math.sin(c.az),
      c.target[2] + c.dist * Math.sin(c.el)];
  }

  // The initial view: the robot's motion and what is near it, from the
  // direction (twelve azimuths, two elevations) from which the fewest
  // sampled robot points (EE, mid-arm, platform) hide behind an obstacle
  // or, for the EE, behind the platform of the same moment.
  function homeView(box, aspect) {
    const centre = [0.5 * (box.lo[0] + box.hi[0]), 0.5 * (box.lo[1] + box.hi[1]), 0.5 * (box.lo[2] + box.hi[2])];
    const radius = 0.5 * V.norm(V.sub(box.hi, box.lo));
    const half = Math.min(FOV / 2, Math.atan(Math.tan(FOV / 2) * aspect));
    const dist = (radius / Math.sin(half)) * 0.92;
    const P = ROBOT.platform;
    const samples = [];
    for (const run of RUNS) {
      const step = Math.max(1, Math.floor(run.n / 40));
      for (let i = 0; i < run.n; i += step) {
        const g = frameAt(run, i);
        if (!g.ee.every(isFinite)) continue;
        let own = null;
        if (g.platform && P) {
          const r = P.shape === 'box' ? Math.hypot(P.half_extents[0], P.half_extents[1]) : P.radius;
          const top = P.center[2] + (P.shape === 'box' ? P.half_extents[2] : P.half_height);
          own = { lo: [g.platform[0] - r, g.platform[1] - r, 0], hi: [g.platform[0] + r, g.platform[1] + r, top] };
          samples.push({ p: [g.platform[0], g.platform[1], 0.5 * top], own: null });
        }
        samples.push({ p: g.ee, own, ee: true });
        const mid = g.bodies[Math.floor(g.bodies.length / 2)];
        if (mid) samples.push({ p: mid.a, own: null });
      }
    }
    const boxes = DATA.obstacles.map(obstacleAabb).filter((b) => b !== null);
    // An EE path that spans an area of the ground plane (a circle, not a
    // line) is seen better from higher up.
    const el = horizontalSpread(samples.filter((q) => q.ee).map((q) => q.p)) ? 0.8 : 0.45;
    let best = null;
    {
      for (let k = 0; k < 12; k++) {
        const az = -Math.PI + (k * Math.PI) / 6 + Math.PI / 12;
        const eye = eyeOf({ target: centre, az, el, dist });
        let hidden = 0;
        for (const s of samples) {
          if ((s.own && segmentHitsBox(s.p, eye, s.own)) || boxes.some((b) => segmentHitsBox(s.p, eye, b))) hidden++;
        }
        // Among equals: the view from the robot's back-left (−x, −y).
        const score = hidden / Math.max(1, samples.length) + 0.005 * Math.abs(az + 2.2);
        if (!best || score < best.score) best = { score, az, el };
      }
    }
    const view = { target: centre, az: best.az, el: best.el, dist };
    fitDistance(view, box.points, aspect);
    return view;
  }

  // Whether points spread over an area of the x–y plane: the smaller
  // principal spread is over 5 cm and over a quarter of the larger one.
  function horizontalSpread(points) {
    const n = points.length;
    if (n < 3) return false;
    let mx = 0, my = 0;
    for (const p of points) { mx += p[0] / n; my += p[1] / n; }
    let a = 0, b = 0, c = 0;
    for (const p of points) {
      const dx = p[0] - mx, dy = p[1] - my;
      a += dx * dx / n; b += dx * dy / n; c += dy * dy / n;
    }
    const m = 0.5 * (a + c), d = Math.sqrt(Math.max(0, 0.25 * (a - c) * (a - c) + b * b));
    const small = Math.sqrt(Math.max(0, m - d)), large = Math.sqrt(m + d);
    return small > 0.05 && small > 0.25 * large;
  }

  // The distance at which the points fill the view (bisection on their
  // projection, with a margin).
  function fitDistance(view, corners, aspect) {
    const fits = (dist) => {
      const c = Object.assign({}, view, { dist });
      const M = mul4(perspective(FOV, aspect, 0.01, 1000), lookAt(eyeOf(c), c.target, [0, 0, 1]));
      return corners.every((p) => {
        const w = M[3] * p[0] + M[7] * p[1] + M[11] * p[2] + M[15];
        if (w <= 0.05) return false;
        const x = (M[0] * p[0] + M[4] * p[1] + M[8] * p[2] + M[12]) / w;
        const y = (M[1] * p[0] + M[5] * p[1] + M[9] * p[2] + M[13]) / w;
        return Math.abs(x) < 0.9 && Math.abs(y) < 0.86;
      });
    };
    let lo = 0.1 * view.dist, hi = 3 * view.dist;
    for (let i = 0; i < 40; i++) {
      const mid = 0.5 * (lo + hi);
      if (fits(mid)) hi = mid; else lo = mid;
    }
    view.dist = hi;
  }

  // Whether the segment p→q enters the box (slab test) after leaving p.
  function segmentHitsBox(p, q, b) {
    const lo = b.lo, hi = b.hi;
    let t0 = 0, t1 = 1;
    for (let k = 0; k < 3; k++) {
      const d = q[k] - p[k];
      if (Math.abs(d) < 1e-12) {
        if (p[k] < lo[k] || p[k] > hi[k]) return false;
        continue;
      }
      let a = (lo[k] - p[k]) / d, c = (hi[k] - p[k]) / d;
      if (a > c) [a, c] = [c, a];
      t0 = Math.max(t0, a); t1 = Math.min(t1, c);
      if (t0 > t1) return false;
    }
    return t0 > 1e-6;
  }

  // Draw calls.
  function drawMesh(m, mat, color, shade) {
    gl.bindBuffer(gl.ARRAY_BUFFER, m.vb);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.ib);
    gl.enableVertexAttribArray(MESH.a.aPos);
    gl.vertexAttribPointer(MESH.a.aPos, 3, gl.FLOAT, false, 24, 0);
    if (MESH.a.aNormal !== undefined) {
      gl.enableVertexAttribArray(MESH.a.aNormal);
      gl.vertexAttribPointer(MESH.a.aNormal, 3, gl.FLOAT, false, 24, 12);
    }
    gl.uniformMatrix4fv(MESH.u.uModel, false, mat.m);
    gl.uniformMatrix3fv(MESH.u.uNormal, false, mat.n);
    gl.uniform4fv(MESH.u.uColor, color);
    gl.uniform1f(MESH.u.uShade, shade === undefined ? 1 : shade);
    gl.drawElements(gl.TRIANGLES, m.count, gl.UNSIGNED_SHORT, 0);
  }

  function drawLine(buf, color, width, dash, first, count, offset) {
    if (!buf) return;
    const n = count === undefined ? buf.segments - (first || 0) : count;
    if (n <= 0) return;
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.vb);
    const a = LINE.a;
    gl.enableVertexAttribArray(a.aA);
    gl.vertexAttribPointer(a.aA, 3, gl.FLOAT, false, 36, 0);
    gl.enableVertexAttribArray(a.aB);
    gl.vertexAttribPointer(a.aB, 3, gl.FLOAT, false, 36, 12);
    gl.enableVertexAttribArray(a.aCorner);
    gl.vertexAttribPointer(a.aCorner, 2, gl.FLOAT, false, 36, 24);
    gl.enableVertexAttribArray(a.aDist);
    gl.vertexAttribPointer(a.aDist, 1, gl.FLOAT, false, 36, 32);
    gl.uniform4fv(LINE.u.uColor, color);
    gl.uniform3fv(LINE.u.uOffset, offset || [0, 0, 0]);
    gl.uniform1f(LINE.u.uWidth, width * DPR);
    gl.uniform2fv(LINE.u.uDash, dash || [0, 0]);
    gl.drawArrays(gl.TRIANGLES, 6 * (first || 0), 6 * n);
  }

  function disableAttribs() {
    for (let i = 0; i < 4; i++) gl.disableVertexAttribArray(i);
  }

  // The meshes of the robot in one row: [mesh, matrices, colour] triples
  // (none in a row whose configuration the kinematics refused).
  function robotParts(g, platformColor) {
    const parts = [];
    if (!g.ee.every(isFinite)) return parts;
    if (g.platform && ROBOT.platform) {
      const P = ROBOT.platform;
      const R = rotZ(g.platform[2]);
      const origin = [g.platform[0], g.platform[1], 0];
      const c = V.add(origin, apply3(R, P.center));
      if (P.shape === 'box') parts.push([BOX, model(R, c, P.half_extents), platformColor]);
      else parts.push([CYL_CAPS, model(R, V.sub(c, [0, 0, P.half_height]), [P.radius, P.radius, 2 * P.half_height]), platformColor]);
    }
    if (g.platform) {
      const R = rotZ(g.platform[2]);
      const origin = [g.platform[0], g.platform[1], 0];
      for (const w of ROBOT.wheels) {
        const beta = w.steer !== null && w.steer < g.steer.length ? g.steer[w.steer] : w.beta;
        // The wheel turns about its axle, normal to the rolling direction β.
        const axle = apply3(R, [-Math.sin(beta), Math.cos(beta), 0]);
        const width = Math.max(0.03, 0.35 * w.radius);
        const centre = V.add(origin, apply3(R, [w.position[0], w.position[1], w.radius]));
        parts.push([CYL_CAPS, model(alignZ(axle), V.sub(centre, V.scale(axle, width / 2)), [w.radius, w.radius, width]), hexRgb(WHEEL)]);
      }
    }
    const arm = hexRgb(ROBOT_ARM);
    for (const b of g.bodies) {
      const r = Math.max(b.r, 0.012);
      const d = V.sub(b.b, b.a);
      const len = V.norm(d);
      parts.push([SPHERE, model(IDENTITY, b.a, [r, r, r]), arm]);
      if (!b.ball && len > 1e-9) {
        parts.push([CYL, model(alignZ(d), b.a, [r, r, len]), arm]);
        parts.push([SPHERE, model(IDENTITY, b.b, [r, r, r]), arm]);
      }
    }
    return parts;
  }

  function obstacleParts(g) {
    const all = [];
    DATA.obstacles.forEach((ob, k) => {
      const R = ob.rotation, p = g.obstacles[k];
      const parts = [];
      switch (ob.shape) {
        case 'ball': parts.push([SPHERE, model(R, p, [ob.radius, ob.radius, ob.radius])]); break;
        case 'cuboid': parts.push([BOX, model(R, p, ob.half_extents)]); break;
        case 'cylinder': {
          const base = V.sub(p, apply3(R, [0, 0, ob.half_height]));
          parts.push([CYL_CAPS, model(R, base, [ob.radius, ob.radius, 2 * ob.half_height])]);
          break;
        }
        case 'capsule': {
          const a = V.sub(p, apply3(R, [0, 0, ob.half_height]));
          const b = V.add(p, apply3(R, [0, 0, ob.half_height]));
          const r = ob.radius;
          parts.push([CYL, model(R, a, [r, r, 2 * ob.half_height])]);
          parts.push([SPHERE, model(R, a, [r, r, r])]);
          parts.push([SPHERE, model(R, b, [r, r, r])]);
          break;
        }
        case 'convex':
          if (OBSTACLE_MESHES[k]) parts.push([OBSTACLE_MESHES[k], model(R, p, [1, 1, 1])]);
          break;
        default: break;
      }
      for (const part of parts) {
        part.centre = p;
        all.push(part);
      }
    });
    return all;
  }

  // Outline of an obstacle at its pose of t = 0 (world segments): the
  // edges of boxes and hulls, the rims of cylinders and capsules (balls
  // have none).
  function obstacleEdges(ob) {
    const R = ob.rotation, p = ob.position;
    const w = (v) => V.add(p, apply3(R, v));
    const segs = [];
    const circle = (r, z) => {
      for (let j = 0; j < 40; j++) {
        const a = (2 * Math.PI * j) / 40, b = (2 * Math.PI * (j + 1)) / 40;
        segs.push([w([r * Math.cos(a), r * Math.sin(a), z]), w([r * Math.cos(b), r * Math.sin(b), z]), 0, 0]);
      }
    };
    switch (ob.shape) {
      case 'cuboid': {
        const h = ob.half_extents;
        for (let axis = 0; axis < 3; axis++) {
          for (const s1 of [-1, 1]) {
            for (const s2 of [-1, 1]) {
              const a = [0, 0, 0], b = [0, 0, 0];
              const u = (axis + 1) % 3, v = (axis + 2) % 3;
              a[axis] = -h[axis]; b[axis] = h[axis];
              a[u] = b[u] = s1 * h[u]; a[v] = b[v] = s2 * h[v];
              segs.push([w(a), w(b), 0, 0]);
            }
          }
        }
        break;
      }
      case 'cylinder': circle(ob.radius, -ob.half_height); circle(ob.radius, ob.half_height); break;
      case 'capsule': circle(ob.radius, -ob.half_height); circle(ob.radius, ob.half_height); break;
      case 'convex': {
        // Edges between faces that are not coplanar.
        const normal = (t) => V.unit(V.cross(V.sub(ob.points[t[1]], ob.points[t[0]]), V.sub(ob.points[t[2]], ob.points[t[0]])));
        const byEdge = new Map();
        for (const t of ob.triangles) {
          for (let k = 0; k < 3; k++) {
            const a = t[k], b = t[(k + 1) % 3];
            const key = Math.min(a, b) + ',' + Math.max(a, b);
            (byEdge.get(key) || byEdge.set(key, []).get(key)).push(normal(t));
          }
        }
        for (const [key, ns] of byEdge) {
          if (ns.length === 2 && V.dot(ns[0], ns[1]) > 1 - 1e-6) continue;
          const [a, b] = key.split(',').map(Number);
          segs.push([w(ob.points[a]), w(ob.points[b]), 0, 0]);
        }
        break;
      }
      default: break;
    }
    return segs;
  }

  // Half-spaces: a square patch of their boundary plane around the scene.
  function halfSpaceParts(g) {
    const parts = [];
    const centre = [0.5 * (SCENE.lo[0] + SCENE.hi[0]), 0.5 * (SCENE.lo[1] + SCENE.hi[1]), 0.5 * (SCENE.lo[2] + SCENE.hi[2])];
    const size = 0.75 * V.norm(V.sub(SCENE.hi, SCENE.lo)) + 1;
    DATA.obstacles.forEach((ob, k) => {
      if (ob.shape !== 'half_space') return;
      const n = V.unit(apply3(ob.rotation, ob.normal));
      const p = g.obstacles[k];
      const foot = V.sub(centre, V.scale(n, V.dot(V.sub(centre, p), n)));
      parts.push([QUAD, model(alignZ(n), foot, [size, size, 1])]);
    });
    return parts;
  }

  // Planar shadow: the light's direction projects every point onto z = 0.
  const SHADOW_DIR = V.unit([0.35, 0.25, 1]);
  const SHADOW = (() => {
    const m = new Float32Array(16);
    m[0] = 1; m[5] = 1; m[15] = 1;
    m[8] = -SHADOW_DIR[0] / SHADOW_DIR[2];
    m[9] = -SHADOW_DIR[1] / SHADOW_DIR[2];
    m[10] = 0;
    m[14] = 0.002;
    return m;
  })();

  let DPR = 1;
  let W = 0, H = 0;

  // The viewports: one, or one per run side by side.
  function viewports() {
    if (layout === 'side') {
      const w = Math.floor(W / RUNS.length);
      return RUNS.map((run, k) => ({ x: k * w, y: 0, w: k === RUNS.length - 1 ? W - k * w : w, h: H, runs: [k] }));
    }
    return [{ x: 0, y: 0, w: W, h: H, runs: RUNS.map((_, k) => k) }];
  }

  function viewProj(vp) {
    const eye = eyeOf(cam);
    const near = Math.max(0.01, cam.dist * 0.02), far = cam.dist * 30 + 50;
    return { vp: mul4(perspective(FOV, vp.w / vp.h, near, far), lookAt(eye, cam.target, [0, 0, 1])), eye };
  }

  // Light from high up on the camera's right, so that the top, the side and
  // the front of a box get three different shades.
  function lightDir() {
    const eye = V.unit(V.sub(eyeOf(cam), cam.target));
    const right = V.unit(V.cross([0, 0, 1], eye));
    return V.unit(V.add(V.add(V.scale(eye, 0.35), V.scale(right, 0.7)), [0, 0, 1]));
  }

  function render() {
    if (!gl) return;
    const rows = RUNS.map((run) => Math.max(0, indexAt(run, state.t)));
    const frames = RUNS.map((run, k) => frameAt(run, rows[k]));
    if (follow && frames[0].platform) {
      cam.target[0] = frames[0].platform[0];
      cam.target[1] = frames[0].platform[1];
    }
    gl.viewport(0, 0, W, H);
    gl.disable(gl.SCISSOR_TEST);
    gl.clearColor(0.984, 0.984, 0.988, 1);
    gl.clearStencil(0);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT | gl.STENCIL_BUFFER_BIT);
    const labels = [];
    for (const vp of viewports()) {
      gl.viewport(vp.x, vp.y, vp.w, vp.h);
      gl.enable(gl.SCISSOR_TEST);
      gl.scissor(vp.x, vp.y, vp.w, vp.h);
      gl.clear(gl.DEPTH_BUFFER_BIT | gl.STENCIL_BUFFER_BIT);
      const { vp: M, eye } = viewProj(vp);
      drawScene(vp, M, eye, frames, rows);
      labels.push({ vp, M });
    }
    gl.disable(gl.SCISSOR_TEST);
    drawLabels(labels, frames);
  }

  function drawScene(vp, M, eye, frames, rows) {
    const light = lightDir();
    const primary = frames[vp.runs[0]];
    // Ground.
    gl.useProgram(MESH.p);
    gl.uniformMatrix4fv(MESH.u.uViewProj, false, M);
    gl.uniform3fv(MESH.u.uLight, light);
    gl.uniform3fv(MESH.u.uEye, eye);
    gl.disable(gl.CULL_FACE);
    gl.depthMask(true);
    const gx = 0.5 * (GRID.x0 + GRID.x1), gy = 0.5 * (GRID.y0 + GRID.y1);
    drawMesh(QUAD, model(IDENTITY, [gx, gy, -0.002], [0.5 * (GRID.x1 - GRID.x0), 0.5 * (GRID.y1 - GRID.y0), 1]), hexRgb('#eef0f3'), 0);
    disableAttribs();
    // Grid and axes.
    gl.useProgram(LINE.p);
    gl.uniformMatrix4fv(LINE.u.uViewProj, false, M);
    gl.uniform2fv(LINE.u.uViewport, [vp.w / 2, vp.h / 2]);
    // The grid writes no depth: it lies on the ground and hides nothing.
    gl.depthMask(false);
    drawLine(GRID.minor, hexRgb('#d3d7dd'), 1);
    drawLine(GRID.major, hexRgb('#aeb4bc'), 1.3);
    gl.depthMask(true);
    [C.red, C.green, C.blue].forEach((c, k) => drawLine(GRID.axisBuffers[k], hexRgb(c), 2.5));
    disableAttribs();
    // Robots and their shadows.
    const robots = vp.runs.map((k) => {
      const platformColor = COMPARE ? hexRgb(RUNS[k].color) : hexRgb(C.orange);
      return robotParts(frames[k], platformColor);
    });
    const obstacles = obstacleParts(primary);
    gl.useProgram(MESH.p);
    gl.enable(gl.STENCIL_TEST);
    gl.stencilFunc(gl.EQUAL, 0, 0xff);
    gl.stencilOp(gl.KEEP, gl.KEEP, gl.INCR);
    gl.depthMask(false);
    const shadowColor = [0.1, 0.12, 0.15, 0.16];
    for (const parts of robots.concat([obstacles])) {
      for (const [m, mat] of parts) drawMesh(m, { m: mul4(SHADOW, mat.m), n: mat.n }, shadowColor, 0);
    }
    gl.disable(gl.STENCIL_TEST);
    gl.depthMask(true);
    for (const parts of robots) for (const [m, mat, color] of parts) drawMesh(m, mat, color, 1);
    // EE and reference markers.
    vp.runs.forEach((k) => {
      const g = frames[k];
      if (g.ee.every(isFinite)) drawMesh(SPHERE, model(IDENTITY, g.ee, [0.022, 0.022, 0.022]), hexRgb(RUNS[k].color), 1);
    });
    drawMesh(SPHERE, model(IDENTITY, primary.ref, [0.02, 0.02, 0.02]), hexRgb(COMPARE ? C.gray : C.red), 1);
    disableAttribs();
    // Paths: the reference whole, the robot's paths bold up to now and faint after.
    gl.useProgram(LINE.p);
    gl.uniformMatrix4fv(LINE.u.uViewProj, false, M);
    gl.uniform2fv(LINE.u.uViewport, [vp.w / 2, vp.h / 2]);
    drawLine(PATHS[vp.runs[0]].ref, hexRgb(COMPARE ? C.gray : C.red, 0.9), 2, [0.05, 0.035]);
    for (const k of vp.runs) {
      const P = PATHS[k], i = rows[k];
      const ee = COMPARE ? RUNS[k].color : C.blue;
      const base = COMPARE ? RUNS[k].color : C.orange;
      drawLine(P.platformRef, hexRgb(C.purple, 0.9), 2, [0.06, 0.04]);
      drawLine(P.platform, hexRgb(base, 0.3), 2, null, i);
      drawLine(P.platform, hexRgb(base), 2.5, null, 0, i);
      drawLine(P.ee, hexRgb(ee, 0.28), 2, null, i);
      drawLine(P.ee, hexRgb(ee), 2.5, null, 0, i);
      // EE frame: x red, y green, z blue.
      const g = frames[k];
      if (!g.ee.every(isFinite)) continue;
      const axes = [0, 1, 2].map((c) => [g.eeR[c], g.eeR[3 + c], g.eeR[6 + c]]);
      const len = 0.1;
      TRIAD = lineBuffer(axes.map((a) => [g.ee, V.add(g.ee, V.scale(a, len)), 0, 0]), TRIAD);
      [C.red, C.green, C.blue].forEach((c, j) => drawLine(TRIAD, hexRgb(c), 3, null, j, 1));
    }
    disableAttribs();
    // Transparent obstacles, far to near, front faces only.
    gl.useProgram(MESH.p);
    gl.enable(gl.CULL_FACE);
    gl.cullFace(gl.BACK);
    gl.depthMask(false);
    const sorted = obstacles.slice().sort((a, b) => V.norm(V.sub(b.centre, eye)) - V.norm(V.sub(a.centre, eye)));
    for (const [m, mat] of sorted) drawMesh(m, mat, hexRgb(OBSTACLE, 0.5), 1);
    gl.disable(gl.CULL_FACE);
    for (const [m, mat] of halfSpaceParts(primary)) drawMesh(m, mat, hexRgb(OBSTACLE, 0.22), 1);
    gl.depthMask(true);
    disableAttribs();
    gl.useProgram(LINE.p);
    DATA.obstacles.forEach((ob, k) => {
      drawLine(OBSTACLE_EDGES[k], hexRgb('#7c7c7c', 0.75), 1.2, null, 0, undefined, V.sub(primary.obstacles[k], ob.position));
    });
    disableAttribs();
  }

  // Text over the 3D view: axis names, grid coordinates, obstacle names,
  // the name of each side.
  function drawLabels(list, frames) {
    ctx2d.setTransform(1, 0, 0, 1, 0, 0);
    ctx2d.clearRect(0, 0, overlay.width, overlay.height);
    ctx2d.setTransform(DPR, 0, 0, DPR, 0, 0);
    for (const { vp, M } of list) {
      const ox = vp.x / DPR, w = vp.w / DPR, h = vp.h / DPR;
      const project = (p) => {
        const x = M[0] * p[0] + M[4] * p[1] + M[8] * p[2] + M[12];
        const y = M[1] * p[0] + M[5] * p[1] + M[9] * p[2] + M[13];
        const ww = M[3] * p[0] + M[7] * p[1] + M[11] * p[2] + M[15];
        if (ww <= 1e-6) return null;
        return [ox + (x / ww * 0.5 + 0.5) * w, (1 - (y / ww * 0.5 + 0.5)) * h];
      };
      ctx2d.save();
      ctx2d.beginPath();
      ctx2d.rect(ox, 0, w, h);
      ctx2d.clip();
      const placed = [];
      // Side by side: each half's controller name, on a patch of the
      // background at the top; the labels below keep clear of it.
      if (layout === 'side') {
        const run = RUNS[vp.runs[0]];
        ctx2d.font = 'bold 13px "DejaVu Sans", Arial, sans-serif';
        ctx2d.textAlign = 'center';
        const tw = ctx2d.measureText(run.name).width + 16;
        ctx2d.fillStyle = 'rgba(251,251,252,0.92)';
        ctx2d.fillRect(ox + w / 2 - tw / 2, 6, tw, 20);
        ctx2d.fillStyle = run.color;
        ctx2d.fillText(run.name, ox + w / 2, 21);
        placed.push([ox + w / 2 - tw / 2, 0, ox + w / 2 + tw / 2, 28]);
      }
      // `avoid`: leave the label out where it would overlap one placed before.
      const text = (s, p, color, font, align, avoid) => {
        const q = project(p);
        if (!q) return;
        ctx2d.font = font || '11px "DejaVu Sans", Arial, sans-serif';
        ctx2d.textAlign = align || 'center';
        if (avoid) {
          const w = ctx2d.measureText(s).width + 4;
          const r = [q[0] - w / 2, q[1] - 11, q[0] + w / 2, q[1] + 2];
          if (placed.some((o) => r[0] < o[2] && o[0] < r[2] && r[1] < o[3] && o[1] < r[3])) return;
          placed.push(r);
        }
        ctx2d.lineWidth = 3;
        ctx2d.strokeStyle = 'rgba(251,251,252,0.9)';
        ctx2d.strokeText(s, q[0], q[1]);
        ctx2d.fillStyle = color;
        ctx2d.fillText(s, q[0], q[1]);
      };
      // Grid coordinates along the two edges nearest to the camera.
      const eye = eyeOf(cam);
      const yEdge = Math.abs(eye[1] - GRID.y0) < Math.abs(eye[1] - GRID.y1) ? GRID.y0 : GRID.y1;
      const xEdge = Math.abs(eye[0] - GRID.x0) < Math.abs(eye[0] - GRID.x1) ? GRID.x0 : GRID.x1;
      const lines = Math.round(Math.max(GRID.x1 - GRID.x0, GRID.y1 - GRID.y0) / GRID.step);
      const every = GRID.step * (lines > 24 ? 5 : lines > 8 ? 2 : 1);
      const label = (v) => String(Number(v.toFixed(6)));
      for (let x = Math.ceil(GRID.x0 / every) * every; x <= GRID.x1 + 1e-9; x += every) {
        text(label(x), [x, yEdge + (yEdge === GRID.y0 ? -0.35 : 0.35) * GRID.step, 0], '#777');
      }
      for (let y = Math.ceil(GRID.y0 / every) * every; y <= GRID.y1 + 1e-9; y += every) {
        text(label(y), [xEdge + (xEdge === GRID.x0 ? -0.35 : 0.35) * GRID.step, y, 0], '#777');
      }
      const mid = (a, b) => 0.5 * (a + b);
      text('x [m]', [mid(GRID.x0, GRID.x1), yEdge + (yEdge === GRID.y0 ? -1.1 : 1.1) * GRID.step, 0], '#555', 'bold 11px sans-serif');
      text('y [m]', [xEdge + (xEdge === GRID.x0 ? -1.1 : 1.1) * GRID.step, mid(GRID.y0, GRID.y1), 0], '#555', 'bold 11px sans-serif');
      // Labels hidden behind a platform or an (other) obstacle are left out:
      // the overlay has no depth buffer, so boxes stand in for the bodies.
      const g = frames[vp.runs[0]];
      const occluders = DATA.obstacles.map((ob, k) => {
        const b = obstacleAabb(ob);
        if (!b) return null;
        const d = V.sub(g.obstacles[k], ob.position);
        return { lo: V.add(b.lo, d), hi: V.add(b.hi, d), k };
      }).filter((b) => b !== null);
      for (const k of vp.runs) {
        const f = frames[k], P = ROBOT.platform;
        if (!f.platform || !P) continue;
        const r = P.shape === 'box' ? Math.hypot(P.half_extents[0], P.half_extents[1]) : P.radius;
        const top = P.center[2] + (P.shape === 'box' ? P.half_extents[2] : P.half_height);
        occluders.push({ lo: [f.platform[0] - r, f.platform[1] - r, 0], hi: [f.platform[0] + r, f.platform[1] + r, top], k: -1 });
      }
      const visible = (p, own) => !occluders.some((b) => b.k !== own && segmentHitsBox(p, eye, b));
      const a = GRID.axis * 1.12;
      for (const [name, p, c] of [['x', [a, 0, 0], C.red], ['y', [0, a, 0], C.green], ['z', [0, 0, a], C.blue]]) {
        if (visible(p, null)) text(name, p, c, 'bold 12px sans-serif');
      }
      // Obstacle names above them.
      DATA.obstacles.forEach((ob, k) => {
        const r = obstacleRadius(ob);
        if (!isFinite(r)) return;
        const p = g.obstacles[k];
        const top = ob.shape === 'cuboid' ? ob.half_extents[2] : ob.shape === 'cylinder' ? ob.half_height
          : ob.shape === 'capsule' ? ob.half_height + ob.radius : ob.shape === 'ball' ? ob.radius : r;
        const at = [p[0], p[1], p[2] + top + 0.06];
        if (visible(at, k)) text(ob.name, at, '#555', null, null, true);
      });
      if (vp.x > 0) {
        ctx2d.fillStyle = '#c9cdd3';
        ctx2d.fillRect(ox, 0, 1, h);
      }
      ctx2d.restore();
    }
    // Scale: the grid's spacing, on a patch of the background.
    const scale = 'grid ' + GRID.step + ' m, bold lines every ' + 5 * GRID.step + ' m';
    ctx2d.font = '11px "DejaVu Sans", Arial, sans-serif';
    ctx2d.textAlign = 'right';
    const sw = ctx2d.measureText(scale).width;
    ctx2d.fillStyle = 'rgba(251,251,252,0.9)';
    ctx2d.fillRect(W / DPR - 16 - sw, H / DPR - 24, sw + 12, 20);
    ctx2d.fillStyle = '#666';
    ctx2d.fillText(scale, W / DPR - 10, H / DPR - 10);
  }

  function buildLegend() {
    const box = $('legend');
    const item = (color, label, dash, shape) => {
      const d = el('div');
      const s = el('span', 'swatch');
      if (shape === 'block') { s.style.height = '10px'; s.style.width = '14px'; }
      s.style.background = dash ? 'repeating-linear-gradient(90deg, ' + color + ' 0 6px, transparent 6px 10px)' : color;
      d.append(s, label);
      box.append(d);
    };
    if (COMPARE) {
      for (const run of RUNS) item(run.color, run.name + ': platform, EE path', false, 'block');
      item(C.gray, 'EE reference (ball: now)', true);
    } else {
      const shape = ROBOT.platform ? ROBOT.platform.shape : null;
      if (ROBOT.mobile) item(C.orange, 'platform' + (shape ? ' (collision ' + shape + ')' : '') + ' and its path', false, 'block');
      item(ROBOT_ARM, 'arm (collision capsules)', false, 'block');
      item(C.blue, 'EE path (bold: so far)');
      item(C.red, 'EE reference (ball: now)', true);
    }
    if (SC.decomposed) item(C.purple, 'platform reference', true);
    if (DATA.obstacles.length) {
      const moving = DATA.obstacles.some((o) => o.moving !== null);
      item(OBSTACLE, 'obstacles' + (moving ? ' (moving ones at their pose of the moment)' : ''), false, 'block');
    }
    const d = el('div');
    d.append('EE frame: ');
    for (const [c, n] of [[C.red, 'x '], [C.green, 'y '], [C.blue, 'z']]) {
      const s = el('b', null, n);
      s.style.color = c;
      d.append(s);
    }
    box.append(d);
  }

  // Mouse and touch: orbit, pan, zoom.
  function cameraChanged() {
    viewMoved = true;
    requestDraw();
    scheduleHash();
  }

  function bindCamera() {
    let drag = null;
    overlay.addEventListener('contextmenu', (e) => e.preventDefault());
    overlay.addEventListener('pointerdown', (e) => {
      overlay.setPointerCapture(e.pointerId);
      overlay.classList.add('dragging');
      drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.button === 1 || e.shiftKey };
    });
    overlay.addEventListener('pointermove', (e) => {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      drag.x = e.clientX; drag.y = e.clientY;
      if (drag.pan) {
        const eye = eyeOf(cam);
        const fwd = V.unit(V.sub(cam.target, eye));
        const right = V.unit(V.cross(fwd, [0, 0, 1]));
        const up = V.cross(right, fwd);
        const k = (2 * cam.dist * Math.tan(FOV / 2)) / (H / DPR);
        cam.target = V.add(cam.target, V.add(V.scale(right, -dx * k), V.scale(up, dy * k)));
        follow = false;
        $('btn-follow').classList.remove('on');
      } else {
        cam.az -= dx * 0.008;
        cam.el = Math.max(-0.1, Math.min(1.55, cam.el + dy * 0.008));
      }
      cameraChanged();
    });
    const end = () => { drag = null; overlay.classList.remove('dragging'); };
    overlay.addEventListener('pointerup', end);
    overlay.addEventListener('pointercancel', end);
    overlay.addEventListener('wheel', (e) => {
      e.preventDefault();
      cam.dist = Math.max(0.2, Math.min(200, cam.dist * Math.exp(e.deltaY * 0.0015)));
      cameraChanged();
    }, { passive: false });
    const reset = () => {
      Object.assign(cam, copyView(HOME));
      cameraChanged();
      viewMoved = false;
    };
    overlay.addEventListener('dblclick', reset);
    $('btn-reset').addEventListener('click', reset);
    $('btn-top').addEventListener('click', () => { cam.el = 1.55; cam.az = -Math.PI / 2; cameraChanged(); });
    $('btn-follow').addEventListener('click', () => {
      follow = !follow;
      $('btn-follow').classList.toggle('on', follow);
      requestDraw();
    });
    if (COMPARE) {
      const b = $('btn-layout');
      b.hidden = false;
      b.addEventListener('click', () => {
        layout = layout === 'side' ? 'overlay' : 'side';
        b.textContent = layout === 'side' ? 'overlay' : 'side by side';
        resize();
      });
    }
  }

  function copyView(v) {
    return { target: v.target.slice(), az: v.az, el: v.el, dist: v.dist };
  }

  // ---------------------------------------------------------------------
  // Plots (Canvas 2D). Each has a static layer (axes, curves, status marks)
  // drawn once per size, and the time cursor drawn over it.
  function logRange(values) {
    let hi = 1e-16, lo = Infinity;
    for (const v of values) if (isFinite(v)) hi = Math.max(hi, v);
    hi = Math.min(hi, 1e300);
    for (const v of values) if (v > 0 && isFinite(v)) lo = Math.min(lo, v);
    if (!isFinite(lo)) lo = hi;
    const a = Math.pow(10, Math.floor(Math.log10(Math.max(lo, 1e-16))));
    return [a, Math.max(Math.pow(10, Math.ceil(Math.log10(hi))), a * 10)];
  }

  function linRange(values) {
    let lo = Infinity, hi = -Infinity;
    for (const v of values) if (isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!isFinite(lo)) return [0, 1];
    if (hi - lo < 1e-9) return [lo - 0.5, hi + 0.5];
    const pad = 0.06 * (hi - lo);
    return [lo - pad, hi + pad];
  }

  function ticks(a, b, n) {
    const step = niceStep(b - a, n || 5);
    const out = [];
    for (let v = Math.ceil(a / step) * step; v <= b + 1e-9 * step && out.length < 50; v += step) out.push(Math.abs(v) < 1e-12 * step ? 0 : v);
    return out;
  }

  class Plot {
    constructor(spec) {
      this.spec = spec;
      this.div = el('div', 'plot');
      this.canvas = el('canvas');
      this.div.append(this.canvas);
      this.hidden = new Set();
      if (spec.chips) {
        const chips = el('div', 'chips');
        spec.series.forEach((s, k) => {
          const c = el('span', null, s.label);
          c.style.color = s.color;
          c.title = 'show or hide ' + s.label;
          c.addEventListener('click', () => {
            if (this.hidden.has(k)) this.hidden.delete(k); else this.hidden.add(k);
            c.classList.toggle('off', this.hidden.has(k));
            this.layout();
            this.cursor(state.t);
          });
          chips.append(c);
        });
        this.div.append(chips);
      }
      $('plots').append(this.div);
      this.static = document.createElement('canvas');
      const seekAt = (e) => {
        const r = this.canvas.getBoundingClientRect();
        const x = e.clientX - r.left;
        seek(this.tOf(x), true);
      };
      let down = false;
      this.canvas.addEventListener('pointerdown', (e) => { down = true; this.canvas.setPointerCapture(e.pointerId); seekAt(e); });
      this.canvas.addEventListener('pointermove', (e) => { if (down) seekAt(e); });
      this.canvas.addEventListener('pointerup', () => { down = false; });
    }

    tOf(x) {
      return ((x - this.x0) / this.w) * T_END;
    }

    xOf(t) {
      return this.x0 + (t / T_END) * this.w;
    }

    yOf(v) {
      const [a, b] = this.yr;
      if (this.spec.log) {
        const lv = Math.log10(Math.max(v, 1e-300));
        return this.y0 + this.h - ((lv - Math.log10(a)) / (Math.log10(b) - Math.log10(a))) * this.h;
      }
      return this.y0 + this.h - ((v - a) / (b - a)) * this.h;
    }

    layout() {
      const css = this.canvas.getBoundingClientRect();
      const dpr = DPR;
      const cw = Math.max(200, Math.round(css.width)), ch = Math.max(100, Math.round(css.height));
      this.cw = cw; this.ch = ch;
      for (const c of [this.canvas, this.static]) { c.width = cw * dpr; c.height = ch * dpr; }
      const strips = RUNS.length;
      this.x0 = 62; this.w = cw - this.x0 - 12;
      this.y0 = 32; this.h = ch - this.y0 - 30 - 6 * strips;
      const spec = this.spec;
      const all = [];
      spec.series.forEach((s, k) => { if (!this.hidden.has(k)) for (const v of s.y) all.push(v); });
      for (const l of spec.hlines || []) all.push(l.y);
      this.yr = spec.log ? logRange(all) : (spec.range ? spec.range(all) : linRange(all.concat(spec.zero ? [0] : [])));
      const g = this.static.getContext('2d');
      g.setTransform(dpr, 0, 0, dpr, 0, 0);
      g.fillStyle = '#fff';
      g.fillRect(0, 0, cw, ch);
      // Stuck periods: shaded.
      RUNS.forEach((run) => {
        g.fillStyle = COMPARE ? hexWithAlpha(run.color, 0.08) : 'rgba(0,0,0,0.07)';
        spans(run, (i) => run.stuck[i] === 1, (t0, t1) => {
          g.fillRect(this.xOf(t0), this.y0, Math.max(1, this.xOf(t1) - this.xOf(t0)), this.h);
        });
      });
      // Grid and ticks.
      g.strokeStyle = '#e3e5e8';
      g.fillStyle = '#555';
      g.font = '10px "DejaVu Sans", Arial, sans-serif';
      g.lineWidth = 1;
      g.textAlign = 'center';
      for (const t of ticks(0, T_END, 8)) {
        const x = Math.round(this.xOf(t)) + 0.5;
        g.beginPath(); g.moveTo(x, this.y0); g.lineTo(x, this.y0 + this.h); g.stroke();
        g.fillText(fmt(t), x, this.y0 + this.h + 6 * strips + 13);
      }
      g.textAlign = 'right';
      const yt = spec.log ? logTicks(this.yr[0], this.yr[1]) : ticks(this.yr[0], this.yr[1], 4);
      for (const v of yt) {
        const y = Math.round(this.yOf(v)) + 0.5;
        g.beginPath(); g.moveTo(this.x0, y); g.lineTo(this.x0 + this.w, y); g.stroke();
        g.fillText(spec.log ? '1e' + Math.round(Math.log10(v)) : fmt(v), this.x0 - 4, y + 3);
      }
      g.strokeStyle = '#999';
      g.strokeRect(this.x0 + 0.5, this.y0 + 0.5, this.w, this.h);
      g.fillStyle = '#333';
      g.textAlign = 'left';
      g.font = 'bold 12px "DejaVu Sans", Arial, sans-serif';
      g.fillText(spec.title, this.x0, 15);
      g.font = '10px "DejaVu Sans", Arial, sans-serif';
      g.textAlign = 'center';
      g.fillText('t [s]', this.x0 + this.w / 2, ch - 3);
      g.save();
      g.translate(12, this.y0 + this.h / 2);
      g.rotate(-Math.PI / 2);
      g.fillText(spec.ylabel, 0, 0);
      g.restore();
      // Reference lines, then the curves.
      g.save();
      g.beginPath();
      g.rect(this.x0, this.y0, this.w, this.h);
      g.clip();
      for (const l of spec.hlines || []) {
        g.strokeStyle = l.color;
        g.lineWidth = 1.2;
        g.setLineDash(l.dash ? [6, 4] : []);
        const y = this.yOf(l.y);
        g.beginPath(); g.moveTo(this.x0, y); g.lineTo(this.x0 + this.w, y); g.stroke();
        if (l.label) {
          g.setLineDash([]);
          g.fillStyle = l.color;
          g.textAlign = l.right ? 'right' : 'left';
          g.fillText(l.label, l.right ? this.x0 + this.w - 4 : this.x0 + 4, y - this.y0 < 14 ? y + 11 : y - 3);
        }
      }
      spec.series.forEach((s, k) => {
        if (this.hidden.has(k)) return;
        g.strokeStyle = s.color;
        g.lineWidth = s.width || 1.5;
        g.setLineDash(s.dash ? [6, 4] : []);
        g.beginPath();
        let pen = false;
        for (let i = 0; i < s.x.length; i++) {
          const v = spec.log ? Math.max(s.y[i], this.yr[0]) : s.y[i];
          if (!isFinite(v)) { pen = false; continue; }
          const x = this.xOf(s.x[i]), y = this.yOf(v);
          if (pen) g.lineTo(x, y); else g.moveTo(x, y);
          pen = true;
        }
        g.stroke();
      });
      g.restore();
      g.setLineDash([]);
      // Statuses other than solved/exact, one strip per run under the axis.
      RUNS.forEach((run, r) => {
        const y = this.y0 + this.h + 2 + 6 * r;
        g.fillStyle = '#f1f2f4';
        g.fillRect(this.x0, y, this.w, 4);
        spans(run, (i) => !OK_STATUSES.includes(run.statuses[run.status[i]]), (t0, t1, i) => {
          g.fillStyle = STATUS_COLORS[run.statuses[run.status[i]]] || C.gray;
          g.fillRect(this.xOf(t0), y, Math.max(1.5, this.xOf(t1) - this.xOf(t0)), 4);
        }, true);
        if (COMPARE) {
          g.fillStyle = run.color;
          g.fillRect(this.x0 - 8, y, 5, 4);
        }
      });
    }

    // The static layer, the cursor at t and the values there.
    cursor(t) {
      const g = this.canvas.getContext('2d');
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.drawImage(this.static, 0, 0);
      g.setTransform(DPR, 0, 0, DPR, 0, 0);
      const x = this.xOf(t);
      g.strokeStyle = '#222';
      g.lineWidth = 1;
      g.beginPath(); g.moveTo(x, this.y0); g.lineTo(x, this.y0 + this.h); g.stroke();
      const values = [];
      this.spec.series.forEach((s, k) => {
        if (this.hidden.has(k)) return;
        const i = indexAt(s.run, t);
        const v = s.y[i];
        if (i < 0 || !isFinite(v) || t > s.x[s.x.length - 1] + 1e-9) return;
        const y = this.yOf(this.spec.log ? Math.max(v, this.yr[0]) : v);
        g.fillStyle = s.color;
        g.beginPath(); g.arc(this.xOf(s.x[i]), y, 3, 0, 2 * Math.PI); g.fill();
        values.push([s, v]);
      });
      if (!this.spec.chips) {
        g.font = '11px "DejaVu Sans", Arial, sans-serif';
        g.textAlign = 'right';
        let xr = this.x0 + this.w;
        for (const [s, v] of values.reverse()) {
          const txt = s.label + ' ' + fmt(v, 3);
          g.fillStyle = s.color;
          g.fillText(txt, xr, 27);
          xr -= g.measureText(txt).width + 12;
        }
      }
    }
  }

  function hexWithAlpha(hex, a) {
    const c = hexRgb(hex);
    return 'rgba(' + Math.round(c[0] * 255) + ',' + Math.round(c[1] * 255) + ',' + Math.round(c[2] * 255) + ',' + a + ')';
  }

  function logTicks(a, b) {
    const lo = Math.ceil(Math.log10(a)), hi = Math.floor(Math.log10(b));
    const every = Math.max(1, Math.floor((hi - lo) / 5));
    const out = [];
    for (let e = lo; e <= hi; e += every) out.push(Math.pow(10, e));
    return out;
  }

  // Calls fn(t0, t1, i) for each maximal run of rows where pred holds (each
  // row covering up to the next row's time); `split` also splits where the
  // status changes.
  function spans(run, pred, fn, split) {
    let start = -1;
    for (let i = 0; i <= run.n; i++) {
      const inside = i < run.n && pred(i);
      const change = split && start >= 0 && inside && run.status[i] !== run.status[start];
      if (start >= 0 && (!inside || change)) {
        fn(run.t[start], i < run.n ? run.t[i] : run.t[run.n - 1] + SC.dt, start);
        start = -1;
      }
      if (inside && start < 0) start = i;
    }
  }

  function displayName(name) {
    if (name === 'omega') return 'ω';
    return name.replace(/_dot$/, '');
  }

  const PLOTS = [];

  function buildPlots() {
    const series = (fn, extra) => RUNS.map((run) => Object.assign({
      run, x: run.t, y: fn(run), color: run.color, dash: run.dash, label: COMPARE ? run.name : '',
    }, extra || {}));
    PLOTS.push(new Plot({
      title: 'Tracking error ‖e‖ (log scale)',
      ylabel: SC.task === 'pose' ? '‖e‖ [m, rad]' : '‖e‖ [m]',
      log: true,
      series: series((r) => r.e, COMPARE ? {} : { label: '‖e‖' }),
    }));
    if (HAS_DIST) {
      const hl = [{ y: 0, color: '#888', label: 'contact' }];
      if (D_S !== null) hl.push({ y: D_S, color: C.red, dash: true, right: true, label: 'd_s = ' + D_S + ' m (stopping distance)' });
      PLOTS.push(new Plot({
        title: 'Minimum distance robot–obstacles' + (D_S !== null ? ' against d_s' : ''),
        ylabel: 'd_min [m]',
        zero: true,
        series: series((r) => r.d, COMPARE ? {} : { label: 'd_min' }),
        hlines: hl,
      }));
    }
    if (COMPARE) {
      PLOTS.push(new Plot({ title: 'Manipulability w on the task rows', ylabel: 'w', zero: true, series: series((r) => r.w) }));
    } else {
      const run = RUNS[0];
      PLOTS.push(new Plot({
        title: 'Manipulability on the task rows', ylabel: 'w', zero: true,
        series: [
          { run, x: run.t, y: run.w, color: C.blue, label: 'w (whole system)' },
          { run, x: run.t, y: run.wa, color: C.orange, label: 'w_a (arm only)' },
        ],
      }));
    }
    for (const run of RUNS) {
      const names = ROBOT.u_names;
      const list = [];
      const unbounded = [];
      names.forEach((name, j) => {
        const hi = run.uHi[j], lo = run.uLo[j];
        if (hi === null || lo === null || hi <= 0 || lo >= 0) { unbounded.push(displayName(name)); return; }
        const y = new Float64Array(run.n);
        for (let i = 0; i < run.n; i++) {
          const v = run.u[i * run.nu + j];
          y[i] = v >= 0 ? v / hi : -v / lo;
        }
        const platform = j < names.length - ROBOT.arm_dof;
        list.push({ run, x: run.t, y, color: PALETTE[list.length % PALETTE.length], width: platform ? 2 : 1.1, label: displayName(name) });
      });
      PLOTS.push(new Plot({
        title: 'Velocity commands / their bounds' + (COMPARE ? ' — ' + run.name : '') +
          (unbounded.length ? ' (unbounded: ' + unbounded.join(', ') + ')' : ''),
        ylabel: 'u_i / bound_i',
        series: list,
        chips: true,
        hlines: [{ y: 1, color: C.red, dash: true, label: 'bound' }, { y: -1, color: C.red, dash: true }],
        range: (all) => { const r = linRange(all.concat([-1, 1])); return [Math.min(r[0], -1.1), Math.max(r[1], 1.1)]; },
      }));
    }
  }

  function buildStatusLegend() {
    const box = $('status-legend');
    const present = new Map();
    for (const run of RUNS) {
      const counts = run.summary.status_counts;
      for (const [k, v] of Object.entries(counts)) {
        if (!OK_STATUSES.includes(k)) present.set(k, (present.get(k) || []).concat([run.name + ' ' + v]));
      }
    }
    const stuck = RUNS.filter((r) => r.summary.stuck_steps > 0);
    if (!present.size && !stuck.length) {
      box.textContent = 'Every step of ' + (COMPARE ? 'both runs' : 'the run') + ' was ' +
        [...new Set(RUNS.flatMap((r) => Object.keys(r.summary.status_counts)))].join(' or ') + '.';
      return;
    }
    box.append('Marked under the time axes: ');
    for (const [k, runs] of present) {
      const s = el('span', 'item');
      const i = el('i');
      i.style.background = STATUS_COLORS[k] || C.gray;
      s.append(i, k + ' (' + runs.join(', ') + ' steps)');
      box.append(s);
    }
    if (stuck.length) {
      const s = el('span', 'item');
      const i = el('i');
      i.style.background = COMPARE ? hexWithAlpha(stuck[0].color, 0.2) : 'rgba(0,0,0,0.12)';
      const what = (r) => (COMPARE ? r.name + ': ' : '') + r.summary.stuck_steps + ' steps' +
        (r.summary.stuck_since !== null ? ', from t = ' + fmt(r.summary.stuck_since, 4) + ' s to the end' : '');
      s.append(i, 'stuck: shaded (' + stuck.map(what).join('; ') + ')');
      box.append(s);
    }
  }

  // ---------------------------------------------------------------------
  // Time: slider, buttons, keyboard, playback, #t= deep link.
  const state = { t: 0, playing: false, speed: 1 };
  const slider = $('slider');
  const marks = $('slider-marks');
  let hashTimer = null;
  // Whether the camera left its initial view (then the address keeps it).
  let viewMoved = false;

  function nearestRowTime(t) {
    // The time of the row nearest to t over all runs (slider and deep links
    // land on logged rows).
    let best = t, bd = Infinity;
    for (const run of RUNS) {
      const i = indexAt(run, t);
      for (const j of [i, i + 1]) {
        if (j >= 0 && j < run.n && Math.abs(run.t[j] - t) < bd) { bd = Math.abs(run.t[j] - t); best = run.t[j]; }
      }
    }
    return best;
  }

  function seek(t, snap) {
    let v = Math.max(0, Math.min(T_END, isFinite(t) ? t : 0));
    if (snap) v = nearestRowTime(v);
    state.t = v;
    slider.value = String(v);
    updateReadout();
    requestDraw();
    if (!state.playing) scheduleHash();
  }

  function scheduleHash() {
    clearTimeout(hashTimer);
    hashTimer = setTimeout(() => {
      let h = '#t=' + Number(state.t.toFixed(4)) + (COMPARE && layout === 'overlay' ? '&layout=overlay' : '');
      if (viewMoved) {
        const r = (v) => Number(v.toFixed(3));
        h += '&view=' + [cam.az, cam.el, cam.dist].concat(cam.target).map(r).join(',');
      }
      if (location.hash === h) return;
      try {
        history.replaceState(null, '', h);
      } catch (e) {
        // Some browsers refuse history changes for file:// pages.
      }
    }, 300);
  }

  function readHash() {
    const p = new URLSearchParams(location.hash.replace(/^#/, ''));
    if (p.get('layout') === 'overlay' && COMPARE) {
      layout = 'overlay';
      $('btn-layout').textContent = 'side by side';
    }
    // view=azimuth,elevation,distance,target x,y,z (rad, m): the camera.
    const v = (p.get('view') || '').split(',').map(parseFloat);
    if (v.length === 6 && v.every(isFinite)) {
      Object.assign(cam, { az: v[0], el: v[1], dist: v[2], target: v.slice(3) });
      viewMoved = true;
    }
    const t = parseFloat(p.get('t'));
    return isFinite(t) ? t : 0;
  }

  function updateReadout() {
    const run0 = RUNS[0];
    const i0 = indexAt(run0, state.t);
    $('time').textContent = 't = ' + state.t.toFixed(2) + ' s / ' + T_END.toFixed(2) + ' s' +
      (i0 >= 0 && !COMPARE ? ' · step ' + run0.step[i0] : '');
    const box = $('status');
    const key = RUNS.map((run) => {
      const i = indexAt(run, state.t);
      return [run.status[i], run.detail[i], run.stuck[i], state.t > run.t[run.n - 1] + SC.dt].join();
    }).join(';');
    for (const p of PLOTS) p.cursor(state.t);
    if (box.dataset.key === key) return;
    box.dataset.key = key;
    box.textContent = '';
    for (const run of RUNS) {
      const i = indexAt(run, state.t);
      if (i < 0) continue;
      const name = run.statuses[run.status[i]];
      const after = state.t > run.t[run.n - 1] + SC.dt;
      const cls = after ? 'bad' : OK_STATUSES.includes(name) ? 'ok' : name.includes('safe_stop') ? 'bad' : 'warn';
      const b = el('span', 'badge ' + cls, (COMPARE ? run.label + ': ' : '') + (after ? 'stopped' : name));
      const detail = run.details[run.detail[i]];
      b.title = detail ? detail : '';
      box.append(b);
      if (detail && !after && !COMPARE) box.append(el('span', 'detail', ' ' + detail));
      if (run.stuck[i] && !after) box.append(el('span', 'badge bad', 'stuck'));
    }
  }

  let drawPending = false;
  function requestDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => { drawPending = false; render(); });
  }

  // Playback: one animation-frame loop at a time (a loop ends when its
  // number is no longer the current one, e.g. after pause and play).
  let lastTs = null;
  let loop = 0;
  function tick(id, ts) {
    if (!state.playing || id !== loop) return;
    if (lastTs !== null) {
      const t = state.t + ((ts - lastTs) / 1000) * state.speed;
      if (t >= T_END) { seek(T_END); setPlaying(false); return; }
      seek(t);
    }
    lastTs = ts;
    requestAnimationFrame((next) => tick(id, next));
  }

  function setPlaying(on) {
    state.playing = on;
    $('btn-play').innerHTML = on ? '&#x275A;&#x275A;' : '&#x25B6;';
    lastTs = null;
    loop += 1;
    if (on) {
      if (state.t >= T_END - 1e-9) seek(0);
      const id = loop;
      requestAnimationFrame((ts) => tick(id, ts));
    } else {
      scheduleHash();
    }
  }

  function stepBy(k) {
    // One logged row of the first run forward or back.
    const run = RUNS[0];
    const i = indexAt(run, state.t);
    const j = Math.max(0, Math.min(run.n - 1, i + k));
    seek(run.t[j]);
  }

  function drawSliderMarks() {
    const css = marks.getBoundingClientRect();
    marks.width = Math.max(1, Math.round(css.width * DPR));
    marks.height = Math.max(1, Math.round(css.height * DPR));
    const g = marks.getContext('2d');
    g.setTransform(DPR, 0, 0, DPR, 0, 0);
    // The range input's thumb travels between half a thumb from each end.
    const inset = 8, w = css.width - 2 * inset;
    const h = css.height / RUNS.length;
    RUNS.forEach((run, r) => {
      spans(run, (i) => !OK_STATUSES.includes(run.statuses[run.status[i]]), (t0, t1, i) => {
        g.fillStyle = STATUS_COLORS[run.statuses[run.status[i]]] || C.gray;
        g.fillRect(inset + (t0 / T_END) * w, r * h, Math.max(1.5, ((t1 - t0) / T_END) * w), h);
      }, true);
    });
  }

  function bindTime() {
    slider.max = String(T_END);
    slider.addEventListener('input', () => seek(parseFloat(slider.value), true));
    $('btn-play').addEventListener('click', () => setPlaying(!state.playing));
    $('btn-first').addEventListener('click', () => seek(0));
    $('btn-last').addEventListener('click', () => seek(T_END));
    $('btn-prev').addEventListener('click', () => stepBy(-1));
    $('btn-next').addEventListener('click', () => stepBy(1));
    $('speed').addEventListener('change', (e) => { state.speed = parseFloat(e.target.value); });
    window.addEventListener('hashchange', () => seek(readHash(), true));
    document.addEventListener('keydown', (e) => {
      if (e.target && (e.target.tagName === 'SELECT' || e.target.tagName === 'INPUT')) return;
      if (e.key === ' ') { e.preventDefault(); setPlaying(!state.playing); }
      else if (e.key === 'ArrowRight') { e.preventDefault(); if (e.shiftKey) seek(state.t + 1, true); else stepBy(1); }
      else if (e.key === 'ArrowLeft') { e.preventDefault(); if (e.shiftKey) seek(state.t - 1, true); else stepBy(-1); }
      else if (e.key === 'Home') seek(0);
      else if (e.key === 'End') seek(T_END);
    });
  }

  // ---------------------------------------------------------------------
  // Sizes: the canvases follow their boxes at the screen's pixel density.
  function resize() {
    DPR = Math.min(window.devicePixelRatio || 1, 2);
    const r = $('view').getBoundingClientRect();
    W = Math.max(1, Math.round(r.width * DPR));
    H = Math.max(1, Math.round(r.height * DPR));
    glCanvas.width = W; glCanvas.height = H;
    overlay.width = W; overlay.height = H;
    for (const p of PLOTS) p.layout();
    drawSliderMarks();
    updateReadout();
    render();
  }

  function main() {
    buildHeader();
    buildLegend();
    buildStatusLegend();
    buildPlots();
    const boxes = sceneBoxes();
    SCENE = boxes.all;
    if (gl) {
      try {
        initGL();
        GRID = buildGrid(SCENE);
      } catch (e) {
        gl = null;
        $('gl-error').hidden = false;
        $('gl-error').textContent = 'The 3D view could not start: ' + e.message;
      }
    }
    const r = $('view').getBoundingClientRect();
    HOME = homeView(boxes.view, r.width / Math.max(1, r.height) / (COMPARE && layout === 'side' ? RUNS.length : 1));
    Object.assign(cam, copyView(HOME));
    bindCamera();
    bindTime();
    const t = readHash();
    state.t = Math.max(0, Math.min(T_END, nearestRowTime(t)));
    slider.value = String(state.t);
    window.addEventListener('resize', resize);
    // Draw at once (no waiting for an animation frame): the page is
    // complete when it has loaded.
    resize();
    // #…&play starts playing (e.g. for a presentation).
    if (new URLSearchParams(location.hash.replace(/^#/, '')).has('play')) setPlaying(true);
    document.body.dataset.webgl = gl ? '1' : '0';
    document.body.dataset.ready = '1';
  }

  main();
})();
