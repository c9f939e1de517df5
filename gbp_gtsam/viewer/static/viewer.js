// gbp_gtsam run viewer: replays a run's view data (docs/viewer.md) on a canvas.
// Self-contained: no network, no libraries. Exposes window.viewerState (what the last render
// drew) and window.viewer (setTime, select, play, bench, ...) for tests and the console.
(function () {
  "use strict";
  const T0 = performance.now();
  const $ = (id) => document.getElementById(id);
  const state = (window.viewerState = { ready: false, error: null, renders: 0 });

  // ---- decoding ------------------------------------------------------------------------
  function b64(s) {
    if (typeof Uint8Array.fromBase64 === "function") return Uint8Array.fromBase64(s);
    const bin = atob(s);
    const n = bin.length;
    const u = new Uint8Array(n);
    for (let i = 0; i < n; i++) u[i] = bin.charCodeAt(i);
    return u;
  }
  async function inflate(u8) {
    const stream = new Blob([u8]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }
  // A blob: {dtype, shape, scale, delta, data} (see gbp_gtsam/viewer/encoding.py).
  async function blob(b) {
    if (!b) return null;
    const raw = await inflate(b64(b.data));
    let a;
    if (b.dtype === "int32") a = new Int32Array(raw.buffer, raw.byteOffset, raw.byteLength >> 2);
    else if (b.dtype === "uint8") a = raw;
    else throw new Error("unknown blob dtype " + b.dtype);
    let stride = 1;
    for (let i = 1; i < b.shape.length; i++) stride *= b.shape[i];
    for (let d = 0; d < (b.delta || 0); d++) {
      for (let i = stride; i < a.length; i++) a[i] = a[i] + a[i - stride];
    }
    if (b.scale) {
      const f = new Float32Array(a.length);
      const s = 1 / b.scale;
      for (let i = 0; i < a.length; i++) f[i] = a[i] * s;
      return f;
    }
    return a;
  }
  function offsets(counts) {
    const o = new Int32Array(counts.length + 1);
    for (let i = 0; i < counts.length; i++) o[i + 1] = o[i] + counts[i];
    return o;
  }

  // ---- the run -------------------------------------------------------------------------
  const R = {}; // decoded run
  async function load() {
    const el = $("gbp-view-data");
    const data = JSON.parse(el.textContent);
    el.textContent = ""; // free the text
    if (data.format !== "gbp_gtsam.view") throw new Error("not gbp_gtsam view data");
    R.meta = data.meta;
    R.times = Float64Array.from(data.times);
    R.T = R.times.length;
    if (!R.T) throw new Error("the run recorded no timesteps (no robot was ever present)");
    R.radius = Float64Array.from(data.robots.radius);
    R.N = R.radius.length;
    R.start = data.robots.start;
    R.goal = data.robots.goal;
    R.spawnedAt = data.robots.spawned_at;
    R.status = new Array(R.N).fill(null);
    for (const s of data.robots.status || []) if (s && s.robot >= 0 && s.robot < R.N) R.status[s.robot] = s;
    R.paths = data.paths.map((p) => Float64Array.from(p.flat()));
    R.map = data.map;
    R.collisions = data.collisions || { inter_robot: [], environment: [] };
    const tr = data.trajectories;
    R.spans = await blob(tr.spans);
    R.S = R.spans.length / 3;
    R.spanOff = new Int32Array(R.S + 1);
    for (let s = 0; s < R.S; s++) R.spanOff[s + 1] = R.spanOff[s] + R.spans[3 * s + 2];
    R.robotSpans = Array.from({ length: R.N }, () => []);
    for (let s = 0; s < R.S; s++) R.robotSpans[R.spans[3 * s]].push(s);
    R.pos = await blob(tr.position);
    R.vel = tr.velocity ? await blob(tr.velocity) : null;
    const fr = data.frames;
    R.frames = null;
    if (fr) {
      const F = {};
      F.stride = fr.stride;
      F.K = fr.K;
      F.index = await blob(fr.index);
      F.hOff = offsets(await blob(fr.horizon.count));
      F.hRobot = await blob(fr.horizon.robot);
      F.hMean = await blob(fr.horizon.mean); // (K, H, 2)
      F.H = F.hRobot.length;
      F.links = null;
      if (fr.links) {
        F.lOff = offsets(await blob(fr.links.count));
        F.lPairs = await blob(fr.links.pairs);
        F.lUp = await blob(fr.links.up);
        F.rOff = offsets(await blob(fr.links.radio_off_count));
        F.rIds = await blob(fr.links.radio_off);
        F.links = true;
      }
      R.frames = F;
    }
    R.flagged = new Uint8Array(R.N);
    for (let j = 0; j < R.N; j++) {
      const st = R.status[j];
      if (st && st.flags && st.flags.length) R.flagged[j] = 1;
    }
    R.dt = R.meta.dt || (R.T > 1 ? R.times[1] - R.times[0] : 0.1);
    L.paths = R.N <= 200; // hundreds of global paths hide the map: off (toggle in Layers)
    R.extent = extent();
  }
  function extent() {
    if (R.map && R.map.bounds) {
      const b = R.map.bounds;
      return [b[0], b[1], b[2], b[3]];
    }
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    const p = R.pos;
    for (let i = 0; i < p.length; i += 2) {
      if (p[i] < x0) x0 = p[i];
      if (p[i] > x1) x1 = p[i];
      if (p[i + 1] < y0) y0 = p[i + 1];
      if (p[i + 1] > y1) y1 = p[i + 1];
    }
    for (const path of R.paths) {
      for (let i = 0; i < path.length; i += 2) {
        x0 = Math.min(x0, path[i]); x1 = Math.max(x1, path[i]);
        y0 = Math.min(y0, path[i + 1]); y1 = Math.max(y1, path[i + 1]);
      }
    }
    if (!isFinite(x0)) return [-10, 10, -10, 10];
    const m = 0.05 * Math.max(x1 - x0, y1 - y0, 1);
    return [x0 - m, x1 + m, y0 - m, y1 + m];
  }
  // data index of robot j at timestep i, or -1
  function at(j, i) {
    for (const s of R.robotSpans[j]) {
      const f = R.spans[3 * s + 1], c = R.spans[3 * s + 2];
      if (i >= f && i < f + c) return R.spanOff[s] + (i - f);
    }
    return -1;
  }
  function frameOf(i) {
    const F = R.frames;
    if (!F || !F.index.length) return -1;
    let lo = 0, hi = F.index.length - 1;
    if (F.index[0] > i) return -1;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (F.index[mid] <= i) lo = mid; else hi = mid - 1;
    }
    return i - F.index[lo] < F.stride ? lo : -1;
  }
  function indexOf(t) {
    let lo = 0, hi = R.T - 1;
    if (t <= R.times[0]) return 0;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (R.times[mid] <= t + 1e-9) lo = mid; else hi = mid - 1;
    }
    return lo;
  }

  // ---- colours -------------------------------------------------------------------------
  const NPAL = 48;
  const PAL = [], PAL_A = [];
  for (let i = 0; i < NPAL; i++) {
    const h = (i * 137.508) % 360, l = 36 + (i % 3) * 9;
    PAL.push(`hsl(${h.toFixed(1)},72%,${l}%)`);
    PAL_A.push(`hsla(${h.toFixed(1)},72%,${l}%,0.45)`);
  }
  const C = {
    bg: "#ffffff", outside: "#dfe2e6", obstacle: "#a9afb8", lane: "#5b9bd5", linkUp: "rgba(24,150,80,0.55)",
    linkDown: "rgba(235,120,10,0.95)", radioOff: "#8a9097", flagged: "#c000c0", collision: "#e01b24",
    selected: "#111111", outline: "rgba(20,25,30,0.85)",
  };

  // ---- view ----------------------------------------------------------------------------
  const canvas = $("view");
  const ctx = canvas.getContext("2d");
  const V = { cx: 0, cy: 0, scale: 1, W: 1, H: 1, dpr: 1 };
  const L = { map: true, lanes: true, paths: true, horizons: true, links: true, collisions: true, labels: true, trail: true };
  const P = { t: 0, i: 0, playing: false, speed: 1, selected: -1, hover: -1, last: 0 };
  let staticLayer = null, staticKey = "";

  function sx(x) { return (x - V.cx) * V.scale + V.W / 2; }
  function sy(y) { return V.H / 2 - (y - V.cy) * V.scale; }
  function wx(px) { return (px - V.W / 2) / V.scale + V.cx; }
  function wy(py) { return V.cy - (py - V.H / 2) / V.scale; }

  function resize() {
    const r = canvas.getBoundingClientRect();
    V.dpr = window.devicePixelRatio || 1;
    V.W = Math.max(1, r.width);
    V.H = Math.max(1, r.height);
    canvas.width = Math.round(V.W * V.dpr);
    canvas.height = Math.round(V.H * V.dpr);
  }
  function fitBox(b) {
    const w = Math.max(b[1] - b[0], 1e-6), h = Math.max(b[3] - b[2], 1e-6);
    V.cx = (b[0] + b[1]) / 2;
    V.cy = (b[2] + b[3]) / 2;
    V.scale = 0.96 * Math.min(V.W / w, V.H / h);
  }
  function fit() { fitBox(R.extent); requestRender(); }

  function drawStatic() {
    const key = [V.cx, V.cy, V.scale, V.W, V.H, V.dpr, L.map, L.lanes, L.paths].join(",");
    if (staticLayer && key === staticKey) return staticLayer;
    staticKey = key;
    if (!staticLayer) staticLayer = document.createElement("canvas");
    staticLayer.width = canvas.width;
    staticLayer.height = canvas.height;
    const g = staticLayer.getContext("2d");
    g.setTransform(V.dpr, 0, 0, V.dpr, 0, 0);
    g.fillStyle = C.bg;
    g.fillRect(0, 0, V.W, V.H);
    const m = R.map;
    if (m && L.map) {
      const b = m.bounds;
      if (m.walled) {
        g.fillStyle = C.outside;
        g.fillRect(0, 0, V.W, V.H);
        g.fillStyle = C.bg;
        g.fillRect(sx(b[0]), sy(b[3]), (b[1] - b[0]) * V.scale, (b[3] - b[2]) * V.scale);
      }
      g.fillStyle = C.obstacle;
      for (const o of m.boxes) { // snapped to whole pixels: adjacent boxes leave no seam
        const x0 = Math.floor(sx(o[0])), y0 = Math.floor(sy(o[3]));
        g.fillRect(x0, y0, Math.ceil(sx(o[1])) - x0, Math.ceil(sy(o[2])) - y0);
      }
      for (const poly of m.polygons) {
        g.beginPath();
        poly.forEach((v, k) => (k ? g.lineTo(sx(v[0]), sy(v[1])) : g.moveTo(sx(v[0]), sy(v[1]))));
        g.closePath();
        g.fill();
      }
      g.strokeStyle = "#7d848d";
      g.lineWidth = 1;
      g.strokeRect(sx(b[0]), sy(b[3]), (b[1] - b[0]) * V.scale, (b[3] - b[2]) * V.scale);
    }
    if (m && L.lanes && m.lanes && m.lanes.length) {
      g.strokeStyle = C.lane;
      g.lineWidth = 1;
      g.setLineDash([6, 4]);
      g.beginPath();
      for (const lane of m.lanes) {
        lane.forEach((v, k) => (k ? g.lineTo(sx(v[0]), sy(v[1])) : g.moveTo(sx(v[0]), sy(v[1]))));
      }
      g.stroke();
      g.setLineDash([]);
    }
    if (L.paths) {
      g.lineWidth = 1;
      g.setLineDash([4, 3]);
      for (let c = 0; c < NPAL; c++) {
        g.strokeStyle = PAL_A[c];
        g.beginPath();
        for (let j = c; j < R.N; j += NPAL) {
          const p = R.paths[j];
          for (let k = 0; k < p.length; k += 2) {
            if (k) g.lineTo(sx(p[k]), sy(p[k + 1])); else g.moveTo(sx(p[k]), sy(p[k + 1]));
          }
        }
        g.stroke();
      }
      g.setLineDash([]);
      // goals: small crosses
      g.lineWidth = 1.2;
      for (let c = 0; c < NPAL; c++) {
        g.strokeStyle = PAL_A[c];
        g.beginPath();
        for (let j = c; j < R.N; j += NPAL) {
          const q = R.goal[j];
          if (!q || q[0] === null) continue;
          const x = sx(q[0]), y = sy(q[1]);
          g.moveTo(x - 3, y - 3); g.lineTo(x + 3, y + 3); g.moveTo(x - 3, y + 3); g.lineTo(x + 3, y - 3);
        }
        g.stroke();
      }
    }
    return staticLayer;
  }

  function scaleBar() {
    const target = 110 / V.scale; // metres for ~110 px
    const p10 = Math.pow(10, Math.floor(Math.log10(target)));
    let len = p10;
    for (const f of [1, 2, 5, 10]) if (f * p10 <= target) len = f * p10;
    const px = len * V.scale;
    const x = 14, y = V.H - 16;
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.fillRect(x - 6, y - 20, px + 12, 28);
    ctx.strokeStyle = "#111";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x, y - 5); ctx.lineTo(x, y); ctx.lineTo(x + px, y); ctx.lineTo(x + px, y - 5);
    ctx.stroke();
    ctx.fillStyle = "#111";
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText((len >= 1 ? len.toFixed(0) : len.toPrecision(1)) + " m", x + px / 2, y - 8);
    ctx.textAlign = "left";
  }

  // what is on screen at timestep i (also used for hover and the info panel)
  const cur = { i: -1, ids: null, idx: null, n: 0, frame: -1, radioOff: null, contact: null };
  function collect(i) {
    if (cur.i === i && cur.ids) return cur;
    const ids = new Int32Array(R.N), idx = new Int32Array(R.N);
    let n = 0;
    for (let s = 0; s < R.S; s++) {
      const f = R.spans[3 * s + 1], c = R.spans[3 * s + 2];
      if (i >= f && i < f + c) { ids[n] = R.spans[3 * s]; idx[n] = R.spanOff[s] + (i - f); n++; }
    }
    const where = new Int32Array(R.N).fill(-1);
    for (let k = 0; k < n; k++) where[ids[k]] = idx[k];
    const frame = frameOf(i);
    const radioOff = new Uint8Array(R.N);
    const F = R.frames;
    if (frame >= 0 && F.links) for (let r = F.rOff[frame]; r < F.rOff[frame + 1]; r++) radioOff[F.rIds[r]] = 1;
    const t = R.times[i];
    const contact = new Uint8Array(R.N); // 1 robot contact, 2 environment, 3 both
    const events = [];
    const linger = Math.max(0.5, 3 * R.dt);
    for (const e of R.collisions.inter_robot) {
      if (t >= e[0] - 1e-9 && t <= e[1] + linger) { contact[e[2]] |= 1; contact[e[3]] |= 1; events.push(e); }
    }
    for (const e of R.collisions.environment) {
      if (t >= e[0] - 1e-9 && t <= e[1] + linger) { contact[e[2]] |= 2; events.push(e); }
    }
    Object.assign(cur, { i, ids, idx, n, where, frame, radioOff, contact, events });
    return cur;
  }

  function render() {
    const t0 = performance.now();
    const i = P.i;
    const c = collect(i);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(drawStatic(), 0, 0);
    ctx.setTransform(V.dpr, 0, 0, V.dpr, 0, 0);
    const pos = R.pos, F = R.frames;
    const st = {
      time: R.times[i], timeIndex: i, frameIndex: c.frame, frameTime: c.frame >= 0 ? R.times[F.index[c.frame]] : null,
      robotsPresent: c.n, robotsDrawn: 0, linksDrawn: 0, linksUp: 0, linksDown: 0, radioOff: 0,
      horizonsDrawn: 0, horizonPointsDrawn: 0, collisionsShown: 0, envCollisionsShown: 0, flaggedDrawn: 0,
    };
    const margin = 40;
    const visible = (x, y, r) => x > -r - margin && x < V.W + r + margin && y > -r - margin && y < V.H + r + margin;
    // trail of the selected robot
    const sel = P.selected;
    if (sel >= 0 && L.trail) {
      ctx.strokeStyle = PAL[sel % NPAL];
      ctx.lineWidth = 2;
      ctx.beginPath();
      let started = false;
      for (const s of R.robotSpans[sel]) {
        const f = R.spans[3 * s + 1], cnt = R.spans[3 * s + 2];
        const last = Math.min(f + cnt - 1, i);
        started = false;
        for (let k = f; k <= last; k++) {
          const d = 2 * (R.spanOff[s] + k - f);
          if (started) ctx.lineTo(sx(pos[d]), sy(pos[d + 1])); else { ctx.moveTo(sx(pos[d]), sy(pos[d + 1])); started = true; }
        }
      }
      ctx.stroke();
      const p = R.paths[sel];
      ctx.setLineDash([6, 4]);
      ctx.lineWidth = 2;
      ctx.beginPath();
      for (let k = 0; k < p.length; k += 2) { if (k) ctx.lineTo(sx(p[k]), sy(p[k + 1])); else ctx.moveTo(sx(p[k]), sy(p[k + 1])); }
      ctx.stroke();
      ctx.setLineDash([]);
    }
    // links (between the robots' positions now; the link set of the frame)
    if (F && F.links && c.frame >= 0 && L.links) {
      const up = new Path2D(), down = new Path2D();
      for (let l = F.lOff[c.frame]; l < F.lOff[c.frame + 1]; l++) {
        const a = F.lPairs[2 * l], b = F.lPairs[2 * l + 1];
        const da = c.where[a], db = c.where[b];
        if (da < 0 || db < 0) continue;
        const path = F.lUp[l] ? up : down;
        path.moveTo(sx(pos[2 * da]), sy(pos[2 * da + 1]));
        path.lineTo(sx(pos[2 * db]), sy(pos[2 * db + 1]));
        st.linksDrawn++;
        if (F.lUp[l]) st.linksUp++; else st.linksDown++;
      }
      ctx.lineWidth = 1;
      ctx.strokeStyle = C.linkUp;
      ctx.stroke(up);
      ctx.setLineDash([4, 3]);
      ctx.lineWidth = 1.4;
      ctx.strokeStyle = C.linkDown;
      ctx.stroke(down);
      ctx.setLineDash([]);
    }
    // horizons: means as dots joined by a thin line, in the robot's colour
    if (F && c.frame >= 0 && L.horizons) {
      const H = F.H, K = F.K, m = F.hMean;
      const lines = Array.from({ length: NPAL }, () => new Path2D());
      const dots = Array.from({ length: NPAL }, () => new Path2D());
      const dr = Math.max(1.2, Math.min(3, 0.25 * V.scale));
      const round = (F.hOff[c.frame + 1] - F.hOff[c.frame]) * K < 5000; // squares are cheaper
      for (let h = F.hOff[c.frame]; h < F.hOff[c.frame + 1]; h++) {
        const j = F.hRobot[h];
        if (c.where[j] < 0) continue;
        const x0 = sx(m[2 * h]), y0 = sy(m[2 * h + 1]);
        const xe = sx(m[2 * ((K - 1) * H + h)]), ye = sy(m[2 * ((K - 1) * H + h) + 1]);
        if (!visible(x0, y0, 0) && !visible(xe, ye, 0)) continue;
        const ln = lines[j % NPAL], dt = dots[j % NPAL];
        for (let k = 0; k < K; k++) {
          const q = 2 * (k * H + h);
          const x = sx(m[q]), y = sy(m[q + 1]);
          if (!k) { ln.moveTo(x, y); continue; }
          ln.lineTo(x, y);
          if (round) { dt.moveTo(x + dr, y); dt.arc(x, y, dr, 0, 6.2832); } else dt.rect(x - dr, y - dr, 2 * dr, 2 * dr);
        }
        st.horizonsDrawn++;
        st.horizonPointsDrawn += K;
      }
      // a horizon from an earlier frame (stride > 1) fades with its age
      const age = R.times[i] - R.times[F.index[c.frame]];
      ctx.globalAlpha = age > 1e-9 ? Math.max(0.3, 1 - age / (F.stride * R.dt)) : 1;
      ctx.lineWidth = 1;
      for (let k = 0; k < NPAL; k++) {
        ctx.strokeStyle = PAL_A[k];
        ctx.stroke(lines[k]);
        ctx.fillStyle = PAL[k];
        ctx.fill(dots[k]);
      }
      ctx.globalAlpha = 1;
    }
    // robots: true radius (at least 2 px), colour by id; radio off grey with a dashed ring
    const fills = Array.from({ length: NPAL }, () => new Path2D());
    const off = new Path2D(), outline = new Path2D(), flagged = new Path2D(), hit = new Path2D();
    const labels = [];
    for (let k = 0; k < c.n; k++) {
      const j = c.ids[k], d = 2 * c.idx[k];
      const x = sx(pos[d]), y = sy(pos[d + 1]);
      const r = Math.max(2, R.radius[j] * V.scale);
      if (!visible(x, y, r)) continue;
      st.robotsDrawn++;
      const target = c.radioOff[j] ? off : fills[j % NPAL];
      target.moveTo(x + r, y); target.arc(x, y, r, 0, 6.2832);
      outline.moveTo(x + r, y); outline.arc(x, y, r, 0, 6.2832);
      if (c.radioOff[j]) st.radioOff++;
      if (R.flagged[j]) { const q = r + 3; flagged.rect(x - q, y - q, 2 * q, 2 * q); st.flaggedDrawn++; }
      if (c.contact[j] && L.collisions) { hit.moveTo(x + r + 5, y); hit.arc(x, y, r + 5, 0, 6.2832); }
      if (L.labels && r >= 7) labels.push([x, y, j]);
    }
    for (let k = 0; k < NPAL; k++) { ctx.fillStyle = PAL[k]; ctx.fill(fills[k]); }
    ctx.fillStyle = C.radioOff;
    ctx.fill(off);
    ctx.lineWidth = 0.8;
    ctx.strokeStyle = C.outline;
    ctx.stroke(outline);
    if (st.radioOff) {
      ctx.save();
      ctx.setLineDash([2, 2]);
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = "#2b2f33";
      ctx.stroke(off);
      ctx.restore();
    }
    ctx.lineWidth = 1.6;
    ctx.strokeStyle = C.flagged;
    ctx.stroke(flagged);
    if (L.collisions) {
      ctx.lineWidth = 3;
      ctx.strokeStyle = C.collision;
      ctx.stroke(hit);
      ctx.fillStyle = "rgba(224,27,36,0.15)";
      ctx.fill(hit);
      for (const e of c.events) {
        if (e.length === 4) st.collisionsShown++; else st.envCollisionsShown++;
      }
    }
    if (labels.length) {
      ctx.font = "11px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillStyle = "#fff";
      for (const [x, y, j] of labels) ctx.fillText(String(j), x, y + 4);
      ctx.textAlign = "left";
    }
    for (const [j, ring, colour] of [[P.hover, 1.5, "#444"], [sel, 2.5, C.selected]]) {
      if (j < 0 || c.where[j] < 0) continue;
      const d = 2 * c.where[j];
      const r = Math.max(2, R.radius[j] * V.scale) + 2.5;
      ctx.lineWidth = ring;
      ctx.strokeStyle = colour;
      ctx.beginPath();
      ctx.arc(sx(pos[d]), sy(pos[d + 1]), r, 0, 6.2832);
      ctx.stroke();
    }
    scaleBar();
    Object.assign(state, st, {
      playing: P.playing, speed: P.speed, selected: sel >= 0 ? robotInfo(sel) : null,
      view: { cx: V.cx, cy: V.cy, scale: V.scale, width: V.W, height: V.H },
    });
    state.renders++;
    state.lastRenderMs = performance.now() - t0;
    hud(st);
    return state.lastRenderMs;
  }

  function hud(st) {
    const F = R.frames;
    let s = `t = ${st.time.toFixed(2)} s   robots ${st.robotsPresent}`;
    if (F && F.links) s += `   links ${st.linksUp} up / ${st.linksDown} down   radio off ${st.radioOff}`;
    if (st.collisionsShown || st.envCollisionsShown) s += `   contacts ${st.collisionsShown} robot / ${st.envCollisionsShown} env`;
    if (F && F.stride > 1 && st.frameTime !== null) s += `\nhorizons and links from t = ${st.frameTime.toFixed(2)} s (every ${F.stride} steps)`;
    if (!F) s += "\nno horizons or links recorded";
    $("hud").textContent = s;
    $("clock").textContent = `t = ${st.time.toFixed(2)} / ${R.times[R.T - 1].toFixed(1)} s  (${st.timeIndex}/${R.T - 1})`;
    $("slider").value = String(st.timeIndex);
  }

  // ---- robot info ------------------------------------------------------------------------
  function deviation(j, x, y) {
    const p = R.paths[j];
    if (!p || p.length < 2) return null;
    if (p.length === 2) return Math.hypot(x - p[0], y - p[1]);
    let best = Infinity;
    for (let k = 0; k + 3 < p.length; k += 2) {
      const ax = p[k], ay = p[k + 1], dx = p[k + 2] - ax, dy = p[k + 3] - ay;
      const dd = dx * dx + dy * dy;
      let u = dd > 0 ? ((x - ax) * dx + (y - ay) * dy) / dd : 0;
      u = Math.max(0, Math.min(1, u));
      best = Math.min(best, Math.hypot(x - ax - u * dx, y - ay - u * dy));
    }
    return best;
  }
  function robotInfo(j) {
    const c = collect(P.i);
    const d = c.where[j];
    const st = R.status[j];
    const out = { id: j, present: d >= 0, radius: R.radius[j], flags: st && st.flags ? st.flags.slice() : [],
      arrived: st ? st.arrived : null, arrivalTime: st ? st.arrival_time : null, maxSpeed: st ? st.max_speed : null,
      spawnedAt: R.spawnedAt[j] };
    if (d < 0) return out;
    out.x = R.pos[2 * d]; out.y = R.pos[2 * d + 1];
    if (R.vel) { out.vx = R.vel[2 * d]; out.vy = R.vel[2 * d + 1]; }
    else {
      const e = at(j, P.i + 1) >= 0 ? at(j, P.i + 1) : d, b = e === d ? Math.max(at(j, P.i - 1), 0) : d;
      out.vx = (R.pos[2 * e] - R.pos[2 * b]) / R.dt; out.vy = (R.pos[2 * e + 1] - R.pos[2 * b + 1]) / R.dt;
    }
    out.speed = Math.hypot(out.vx, out.vy);
    out.deviation = deviation(j, out.x, out.y);
    out.radioOff = !!c.radioOff[j];
    out.contact = !!c.contact[j];
    const F = R.frames;
    out.links = 0;
    if (F && F.links && c.frame >= 0) {
      for (let l = F.lOff[c.frame]; l < F.lOff[c.frame + 1]; l++) {
        if (F.lPairs[2 * l] === j || F.lPairs[2 * l + 1] === j) out.links++;
      }
    }
    return out;
  }
  const f2 = (v) => (v === null || v === undefined || !isFinite(v) ? "–" : Number(v).toFixed(2));
  function showInfo() {
    const j = P.selected >= 0 ? P.selected : P.hover;
    const body = $("info-body");
    if (j < 0) { body.className = "muted"; body.textContent = "Hover or click a robot."; return; }
    const o = robotInfo(j);
    body.className = "";
    const flags = o.flags.length ? o.flags.map((f) => `<span class="flag">${f}</span>`).join("")
      : (R.status[j] ? '<span class="flag ok">none</span>' : '<span class="muted">not recorded</span>');
    const rows = [
      ["robot", `${j}${P.selected === j ? " (selected)" : ""}`],
      ["status", o.present ? (o.contact ? "<b style='color:#e01b24'>in contact</b>" : "present") : "absent now"],
      ["flags", flags],
    ];
    if (o.present) {
      rows.push(["position", `${f2(o.x)}, ${f2(o.y)} m`], ["velocity", `${f2(o.vx)}, ${f2(o.vy)} m/s`],
        ["speed", `${f2(o.speed)} m/s`], ["path deviation", `${f2(o.deviation)} m`],
        ["radio", o.radioOff ? "<b>off</b>" : "on"], ["links", String(o.links)]);
    }
    rows.push(["radius", `${f2(o.radius)} m`], ["spawned at", `${f2(o.spawnedAt)} s`]);
    if (R.status[j]) rows.push(["arrived", o.arrived ? `yes, t = ${f2(o.arrivalTime)} s` : "no"], ["max speed", `${f2(o.maxSpeed)} m/s`]);
    const mine = R.collisions.inter_robot.filter((e) => e[2] === j || e[3] === j).length
      + R.collisions.environment.filter((e) => e[2] === j).length;
    rows.push(["collisions", String(mine)]);
    body.innerHTML = "<table>" + rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join("") + "</table>";
  }

  // ---- time ----------------------------------------------------------------------------
  let pending = false;
  function requestRender() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; render(); showInfo(); });
  }
  function setIndex(i) {
    P.i = Math.max(0, Math.min(R.T - 1, Math.round(i)));
    P.t = R.times[P.i];
    requestRender();
  }
  function setTime(t) { P.i = indexOf(t); P.t = Math.min(Math.max(t, R.times[0]), R.times[R.T - 1]); requestRender(); }
  function play() {
    if (P.i >= R.T - 1) setIndex(0);
    P.playing = true;
    P.last = performance.now();
    $("btn-play").textContent = "⏸";
    requestAnimationFrame(tick);
  }
  function pause() { P.playing = false; $("btn-play").textContent = "▶︎"; requestRender(); }
  function tick(now) {
    if (!P.playing) return;
    const dtw = Math.min(0.25, (now - P.last) / 1000);
    P.last = now;
    P.t += dtw * P.speed;
    if (P.t >= R.times[R.T - 1]) { P.t = R.times[R.T - 1]; P.i = R.T - 1; render(); showInfo(); pause(); return; }
    P.i = indexOf(P.t);
    render();
    showInfo();
    requestAnimationFrame(tick);
  }
  function step(n) { pause(); setIndex(P.i + n); }
  // the timestep of the next (dir 1) or previous (dir -1) stored frame of horizons and links
  function frameStep(dir) {
    const F = R.frames;
    if (!F || !F.index.length) return P.i;
    const f = frameOf(P.i);
    if (dir > 0) {
      for (let k = Math.max(f, 0); k < F.index.length; k++) if (F.index[k] > P.i) return F.index[k];
      return P.i;
    }
    for (let k = F.index.length - 1; k >= 0; k--) if (F.index[k] < P.i) return F.index[k];
    return P.i;
  }

  // ---- UI ------------------------------------------------------------------------------
  const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 4, 8, 16, 32, 64];
  function setupUI() {
    const m = R.meta, s = m.summary || {};
    $("title").textContent = [m.scenario, m.mode && m.mode.toUpperCase(), m.planner, m.solver].filter(Boolean).join(" · ") || "gbp_gtsam run";
    const parts = [`${R.N} robots`, `${R.T} timesteps (dt ${f2(R.dt)} s)`];
    if (s.robots_arrived !== undefined) parts.push(`${s.robots_arrived} arrived`);
    if (s.inter_robot_collisions !== undefined) parts.push(`collisions ${s.inter_robot_collisions} robot / ${s.environment_collisions} env`);
    if (s.ppd_rmse !== undefined && s.ppd_rmse !== null) parts.push(`PPD RMSE ${f2(s.ppd_rmse)} m`);
    if (m.gamma) parts.push(`radio off p = ${m.gamma}`);
    if (m.factors && m.factors.length) parts.push(`own factors: ${m.factors.join(", ")}`);
    $("summary").textContent = parts.join(" · ");
    const slider = $("slider");
    slider.max = String(R.T - 1);
    slider.addEventListener("input", () => { pause(); setIndex(+slider.value); });
    const sp = $("speed");
    for (const v of SPEEDS) { const o = document.createElement("option"); o.value = v; o.textContent = v + "×"; sp.appendChild(o); }
    sp.value = "1";
    sp.addEventListener("change", () => { P.speed = +sp.value; });
    $("btn-play").onclick = () => (P.playing ? pause() : play());
    $("btn-back").onclick = () => step(-1);
    $("btn-fwd").onclick = () => step(1);
    $("btn-start").onclick = () => { pause(); setIndex(0); };
    $("btn-fit").onclick = fit;
    const names = { map: "map", lanes: "lanes", paths: "global paths", horizons: "horizons", links: "links",
      collisions: "collisions", labels: "ids", trail: "selected trail" };
    const ll = $("layer-list");
    for (const k of Object.keys(names)) {
      const lab = document.createElement("label");
      const cb = document.createElement("input");
      cb.type = "checkbox"; cb.checked = L[k]; cb.id = "layer-" + k;
      cb.onchange = () => { L[k] = cb.checked; requestRender(); };
      lab.appendChild(cb); lab.appendChild(document.createTextNode(" " + names[k]));
      ll.appendChild(lab);
    }
    legend();
    events();
    ticks();
    const ro = new ResizeObserver(() => { const keep = V.scale; resize(); if (!state.ready) fitBox(R.extent); else V.scale = keep; ticks(); requestRender(); });
    ro.observe(canvas);
    // pan, zoom, hover, select
    let drag = null;
    canvas.addEventListener("pointerdown", (e) => { drag = { x: e.offsetX, y: e.offsetY, cx: V.cx, cy: V.cy, moved: false }; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener("pointermove", (e) => {
      if (drag) {
        const dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
        if (Math.abs(dx) + Math.abs(dy) > 3) { drag.moved = true; canvas.classList.add("dragging"); }
        if (drag.moved) { V.cx = drag.cx - dx / V.scale; V.cy = drag.cy + dy / V.scale; requestRender(); }
        return;
      }
      const h = pick(e.offsetX, e.offsetY);
      if (h !== P.hover) { P.hover = h; requestRender(); }
    });
    canvas.addEventListener("pointerup", (e) => {
      canvas.classList.remove("dragging");
      if (drag && !drag.moved) { const h = pick(e.offsetX, e.offsetY); P.selected = h; requestRender(); }
      drag = null;
    });
    canvas.addEventListener("pointerleave", () => { if (P.hover >= 0) { P.hover = -1; requestRender(); } });
    canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      const f = Math.exp(-e.deltaY * 0.0015);
      const x = wx(e.offsetX), y = wy(e.offsetY);
      V.scale = Math.max(1e-3, Math.min(1e5, V.scale * f));
      V.cx = x - (e.offsetX - V.W / 2) / V.scale;
      V.cy = y + (e.offsetY - V.H / 2) / V.scale;
      requestRender();
    }, { passive: false });
    canvas.addEventListener("dblclick", fit);
    window.addEventListener("keydown", (e) => {
      if (e.target && e.target.tagName === "SELECT") return;
      const big = e.shiftKey ? 10 : 1;
      if (e.key === " ") { e.preventDefault(); P.playing ? pause() : play(); }
      else if (e.key === "ArrowRight") { e.preventDefault(); step(big); }
      else if (e.key === "ArrowLeft") { e.preventDefault(); step(-big); }
      else if (e.key === "]" || e.key === "[") { pause(); setIndex(frameStep(e.key === "]" ? 1 : -1)); }
      else if (e.key === "Home") { pause(); setIndex(0); }
      else if (e.key === "End") { pause(); setIndex(R.T - 1); }
      else if (e.key === "+" || e.key === "=") { const k = Math.min(SPEEDS.length - 1, SPEEDS.indexOf(P.speed) + 1); P.speed = SPEEDS[k]; sp.value = String(P.speed); }
      else if (e.key === "-") { const k = Math.max(0, SPEEDS.indexOf(P.speed) - 1); P.speed = SPEEDS[k]; sp.value = String(P.speed); }
      else if (e.key === "f") fit();
      else if (e.key === "Escape") { P.selected = -1; requestRender(); }
    });
    window.addEventListener("hashchange", () => applyHash());
  }
  function pick(px, py) {
    const c = collect(P.i);
    const x = wx(px), y = wy(py);
    let best = -1, bd = Infinity;
    for (let k = 0; k < c.n; k++) {
      const j = c.ids[k], d = 2 * c.idx[k];
      const dist = Math.hypot(R.pos[d] - x, R.pos[d + 1] - y);
      const reach = Math.max(R.radius[j], 6 / V.scale);
      if (dist <= reach && dist < bd) { bd = dist; best = j; }
    }
    return best;
  }
  function swatch(draw) {
    const cv = document.createElement("canvas");
    cv.width = 28; cv.height = 14;
    const g = cv.getContext("2d");
    draw(g);
    return cv;
  }
  function legend() {
    const items = [
      ["robot (true radius, colour by id)", (g) => { g.fillStyle = PAL[3]; g.beginPath(); g.arc(14, 7, 5.5, 0, 7); g.fill(); g.strokeStyle = C.outline; g.stroke(); }],
      ["radio off", (g) => { g.fillStyle = C.radioOff; g.beginPath(); g.arc(14, 7, 5.5, 0, 7); g.fill(); g.setLineDash([2, 2]); g.strokeStyle = "#2b2f33"; g.lineWidth = 1.5; g.stroke(); }],
      ["flagged (see robot status)", (g) => { g.strokeStyle = C.flagged; g.lineWidth = 1.6; g.strokeRect(6, 1, 12, 12); }],
      ["collision (robot or environment)", (g) => { g.strokeStyle = C.collision; g.lineWidth = 3; g.beginPath(); g.arc(14, 7, 5, 0, 7); g.stroke(); }],
      ["link up (both radios on)", (g) => { g.strokeStyle = C.linkUp; g.lineWidth = 1.5; g.beginPath(); g.moveTo(2, 7); g.lineTo(26, 7); g.stroke(); }],
      ["link down (stale messages)", (g) => { g.strokeStyle = C.linkDown; g.setLineDash([4, 3]); g.lineWidth = 1.5; g.beginPath(); g.moveTo(2, 7); g.lineTo(26, 7); g.stroke(); }],
      ["horizon means", (g) => { g.fillStyle = PAL[5]; for (const x of [5, 11, 17, 23]) { g.beginPath(); g.arc(x, 7, 1.8, 0, 7); g.fill(); } }],
      ["global path (dashed), goal ×", (g) => { g.strokeStyle = PAL_A[7]; g.setLineDash([4, 3]); g.beginPath(); g.moveTo(2, 7); g.lineTo(18, 7); g.stroke(); g.setLineDash([]); g.beginPath(); g.moveTo(20, 4); g.lineTo(26, 10); g.moveTo(20, 10); g.lineTo(26, 4); g.stroke(); }],
      ["lane (structured planner)", (g) => { g.strokeStyle = C.lane; g.setLineDash([6, 4]); g.beginPath(); g.moveTo(2, 7); g.lineTo(26, 7); g.stroke(); }],
      ["obstacle", (g) => { g.fillStyle = C.obstacle; g.fillRect(4, 2, 20, 10); }],
      ["selected: trail (solid), path (dashed)", (g) => { g.strokeStyle = PAL[1]; g.lineWidth = 2; g.beginPath(); g.moveTo(2, 10); g.lineTo(14, 4); g.stroke(); g.setLineDash([4, 3]); g.beginPath(); g.moveTo(14, 4); g.lineTo(26, 4); g.stroke(); }],
    ];
    const box = $("legend-list");
    for (const [label, draw] of items) {
      const row = document.createElement("div");
      row.appendChild(swatch(draw));
      row.appendChild(document.createTextNode(label));
      box.appendChild(row);
    }
  }
  function events() {
    const box = $("event-list");
    const ev = R.collisions.inter_robot.map((e) => ({ t: e[0], text: `t=${e[0].toFixed(2)} s  robots ${e[2]} & ${e[3]}`, j: e[2] }))
      .concat(R.collisions.environment.map((e) => ({ t: e[0], text: `t=${e[0].toFixed(2)} s  robot ${e[2]} & obstacle`, j: e[2] })))
      .sort((a, b) => a.t - b.t);
    if (!ev.length) { box.textContent = "none"; return; }
    box.className = "";
    for (const e of ev.slice(0, 500)) {
      const a = document.createElement("a");
      a.textContent = e.text;
      a.onclick = () => { pause(); P.selected = e.j; setTime(e.t); };
      box.appendChild(a);
    }
    if (ev.length > 500) box.appendChild(document.createTextNode(`… ${ev.length - 500} more`));
  }
  function ticks() {
    const cv = $("ticks");
    const w = cv.clientWidth || 300;
    cv.width = w; cv.height = 10;
    const g = cv.getContext("2d");
    g.clearRect(0, 0, w, 10);
    const t0 = R.times[0], t1 = R.times[R.T - 1] || 1;
    const xs = (t) => 8 + ((t - t0) / Math.max(t1 - t0, 1e-9)) * (w - 16);
    g.fillStyle = C.collision;
    for (const e of R.collisions.inter_robot) g.fillRect(xs(e[0]) - 1, 0, 2, 10);
    g.fillStyle = "#8a4b00";
    for (const e of R.collisions.environment) g.fillRect(xs(e[0]) - 1, 0, 2, 6);
  }
  function applyHash() {
    const h = new URLSearchParams(location.hash.replace(/^#/, ""));
    if (h.has("view")) { const b = h.get("view").split(",").map(Number); if (b.length === 4 && b.every(isFinite)) fitBox(b); }
    if (h.has("robot")) { const j = +h.get("robot"); P.selected = j >= 0 && j < R.N ? j : -1; }
    if (h.has("speed")) { P.speed = +h.get("speed") || 1; $("speed").value = String(P.speed); }
    if (h.has("t")) setTime(+h.get("t")); else requestRender();
    if (h.get("play") === "1") play();
  }

  // ---- API for tests and the console ------------------------------------------------------
  function bench(n) {
    // render n frames spread over the run, synchronously; frame times in ms
    const times = [];
    for (let k = 0; k < n; k++) {
      P.i = Math.round((k * (R.T - 1)) / Math.max(n - 1, 1));
      const a = performance.now();
      render();
      times.push(performance.now() - a);
    }
    times.sort((a, b) => a - b);
    const mean = times.reduce((a, b) => a + b, 0) / times.length;
    return { frames: n, meanMs: mean, p95Ms: times[Math.floor(0.95 * (times.length - 1))], maxMs: times[times.length - 1] };
  }
  window.viewer = {
    setTime, setIndex, play, pause, step, fit, bench, render: () => render(),
    layers: L,
    select: (j) => { P.selected = j; requestRender(); },
    setView: (b) => { fitBox(b); requestRender(); },
    info: (j) => robotInfo(j),
  };

  // ---- start ---------------------------------------------------------------------------
  load().then(() => {
    resize();
    fitBox(R.extent);
    setupUI();
    setIndex(0);
    applyHash();
    render();
    $("loading").classList.add("hidden");
    state.ready = true;
    state.loadMs = performance.now() - T0;
    state.robots = R.N;
    state.timesteps = R.T;
    state.stride = R.frames ? R.frames.stride : null;
  }).catch((err) => {
    state.error = String(err && err.stack ? err.stack : err);
    const l = $("loading");
    l.classList.add("error");
    l.textContent = "Could not load this run: " + err;
  });
})();
