"use strict";
// swarmrt's run page: the swarm in WebGL 2 (positions and statuses in textures, so a
// frame costs a few uniforms whatever N is), a Canvas 2D timeline under it. The data is
// the page's own (a finished run, packed by swarmrt-view) or arrives from the live
// server (/feed, server-sent events). No library, no network but /feed.
(function () {
  const meta = JSON.parse(document.getElementById("meta").textContent);
  const N = meta.agents;
  const PALETTE = {
    0: [0.35, 0.78, 0.47], // on time
    1: [0.96, 0.62, 0.16], // late
    2: [0.95, 0.88, 0.35], // stale
    3: [0.30, 0.66, 1.00], // frozen
    4: [0.45, 0.45, 0.48], // dead
    5: [0.80, 0.45, 0.95], // respawned
    6: [0.95, 0.30, 0.35], // partitioned
  };
  const CAUSE_COLOURS = ["#f59e29", "#e0563b", "#d8c34a", "#4aa8ff", "#a77ce8", "#62c3b4", "#c0c0c0", "#ff7fb0"];
  const TRAIL = Math.max(2, Math.round(1 / meta.dt)); // a second of each agent's path
  const TEX_W = 4096;
  const TRAIL_SEGMENTS = 12000;

  // ---- the data: positions (steps × N × 3 floats), speeds, statuses ----
  let capacity = meta.steps; // steps the buffers hold
  let have = 0; // steps received
  let pos = new Float32Array(capacity * N * 3);
  let speed = new Float32Array(capacity * N);
  let status = new Uint8Array(capacity * N);
  const gamma = meta.gamma.slice();
  const path = meta.path.slice();
  let centroid = new Float32Array(capacity * 3);
  let ended = !meta.live;

  function grow(steps) {
    if (steps <= capacity) return;
    const c = Math.max(steps, capacity * 2);
    const p = new Float32Array(c * N * 3); p.set(pos); pos = p;
    const s = new Float32Array(c * N); s.set(speed); speed = s;
    const t = new Uint8Array(c * N); t.set(status); status = t;
    const m = new Float32Array(c * 3); m.set(centroid); centroid = m;
    capacity = c;
    makeTextures();
  }

  function computeCentroid(k) {
    let x = 0, y = 0, z = 0, n = 0;
    for (let i = 0; i < N; i++) {
      const st = status[k * N + i];
      if (st === 4 || st === 6) continue;
      const o = (k * N + i) * 3;
      x += pos[o]; y += pos[o + 1]; z += pos[o + 2]; n++;
    }
    const o = k * 3;
    if (n > 0) { centroid[o] = x / n; centroid[o + 1] = y / n; centroid[o + 2] = z / n; }
    else if (k > 0) { centroid.copyWithin(o, o - 3, o); }
  }

  async function unpack() {
    const b64 = document.getElementById("data").textContent.trim();
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
    const raw = new Uint8Array(await new Response(stream).arrayBuffer());
    const K = meta.steps, sc = meta.scale;
    // Zigzag-coded 16-bit differences, low bytes then high bytes (pack.rs, Planes).
    const unzig = (lo, hi) => { const z = lo | (hi << 8); return (z >>> 1) ^ -(z & 1); };
    const acc = new Int32Array(N * 4);
    const P = K * N * 3, V = K * N;
    for (let k = 0; k < K; k++) {
      for (let i = 0; i < N; i++) {
        for (let a = 0; a < 3; a++) {
          const x = (k * N + i) * 3 + a;
          acc[i * 4 + a] = (acc[i * 4 + a] + unzig(raw[x], raw[P + x])) & 0xffff;
          pos[x] = sc.min[a] + acc[i * 4 + a] * sc.step[a];
        }
      }
    }
    for (let k = 0; k < K; k++) {
      for (let i = 0; i < N; i++) {
        const x = k * N + i;
        acc[i * 4 + 3] = (acc[i * 4 + 3] + unzig(raw[2 * P + x], raw[2 * P + V + x])) & 0xffff;
        speed[x] = acc[i * 4 + 3] * sc.speed_step;
      }
    }
    const o = 2 * P + 2 * V;
    status.set(raw.subarray(o, o + K * N));
    have = K;
    for (let k = 0; k < K; k++) computeCentroid(k);
  }

  // ---- WebGL ----
  const canvas = document.getElementById("scene");
  const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true });
  const note = document.getElementById("note");
  if (!gl) { note.textContent = "this browser has no WebGL 2: the swarm cannot be drawn (the timeline still works)"; }

  const software = (() => {
    if (!gl) return false;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
    return /swiftshader|llvmpipe|software/i.test(String(name));
  })();

  function shader(type, src) {
    const s = gl.createShader(type);
    gl.shaderSource(s, src); gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  }
  function program(vs, fs) {
    const p = gl.createProgram();
    gl.attachShader(p, shader(gl.VERTEX_SHADER, vs));
    gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    return p;
  }
  const FETCH = `
    uniform highp sampler2D uPos; uniform highp usampler2D uStat; uniform int uN;
    ivec2 at(int k, int i) { int x = k * uN + i; return ivec2(x % ${TEX_W}, x / ${TEX_W}); }`;
  const PALETTE_GLSL = `uniform vec3 uPal[7];`;
  let agentsProg, trailProg, lineProg, posTex, statTex;
  if (gl) {
    agentsProg = program(`#version 300 es
      ${FETCH} ${PALETTE_GLSL}
      uniform mat4 uM; uniform int uK; uniform float uSize; uniform int uPick;
      out vec3 vCol; flat out int vRing;
      void main() {
        int i = gl_VertexID;
        vec3 p = texelFetch(uPos, at(uK, i), 0).xyz;
        uint s = texelFetch(uStat, at(uK, i), 0).r;
        vCol = uPal[min(int(s), 6)];
        gl_Position = uM * vec4(p, 1.0);
        // Agents out of the ordinary are drawn in front, so a frozen one is seen.
        if (s != 0u) gl_Position.z -= 0.002 * gl_Position.w;
        vRing = i == uPick ? 1 : 0;
        gl_PointSize = uSize * (i == uPick ? 1.8 : 1.0);
      }`, `#version 300 es
      precision mediump float; in vec3 vCol; flat in int vRing; out vec4 o;
      void main() {
        vec2 d = gl_PointCoord - 0.5; float r = length(d);
        if (r > 0.5) discard;
        o = vec4(vRing == 1 && r > 0.3 ? vec3(1.0) : vCol, 1.0);
      }`);
    trailProg = program(`#version 300 es
      ${FETCH} ${PALETTE_GLSL}
      uniform mat4 uM; uniform int uK; uniform int uL; uniform int uStride;
      out vec4 vCol;
      void main() {
        // One LINES draw: vertex v is an end of segment v / 2, of agent seg / (uL - 1).
        int seg = gl_VertexID / 2; int i = seg / (uL - 1);
        int j = seg % (uL - 1) + gl_VertexID % 2;
        int k = max(uK - (uL - 1 - j) * uStride, 0);
        vec3 p = texelFetch(uPos, at(k, i), 0).xyz;
        uint s = texelFetch(uStat, at(uK, i), 0).r;
        float a = float(j) / float(uL);
        vCol = vec4(uPal[min(int(s), 6)], 0.15 + 0.5 * a);
        gl_Position = uM * vec4(p, 1.0);
      }`, `#version 300 es
      precision mediump float; in vec4 vCol; out vec4 o; void main() { o = vCol; }`);
    lineProg = program(`#version 300 es
      uniform mat4 uM; in vec3 aP; uniform float uSize;
      void main() { gl_Position = uM * vec4(aP, 1.0); gl_PointSize = uSize; }`, `#version 300 es
      precision mediump float; uniform vec4 uC; uniform int uRing; out vec4 o;
      void main() {
        // Points drawn as rings (a picked agent's neighbours), or as they are.
        float r = length(gl_PointCoord - 0.5);
        if (uRing == 1 && (r > 0.5 || r < 0.36)) discard;
        o = uC;
      }`);
  }

  function makeTextures() {
    if (!gl) return;
    const rows = Math.ceil((capacity * N) / TEX_W);
    const max = gl.getParameter(gl.MAX_TEXTURE_SIZE);
    if (rows > max) { note.textContent = `too many agent-steps for this GPU's textures (${capacity * N})`; return; }
    if (posTex) { gl.deleteTexture(posTex); gl.deleteTexture(statTex); }
    posTex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, posTex);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, TEX_W, rows);
    statTex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, statTex);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.R8UI, TEX_W, rows);
    for (const t of [posTex, statTex]) {
      gl.bindTexture(gl.TEXTURE_2D, t);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    }
    upload(0, have);
  }

  // Steps received but not yet in the textures: written at the next frame drawn, in one
  // upload, rather than one upload per message.
  let dirtyFrom = Infinity, dirtyTo = -1;
  function pending(k) { dirtyFrom = Math.min(dirtyFrom, k); dirtyTo = Math.max(dirtyTo, k + 1); }
  function flush() {
    if (dirtyTo > dirtyFrom) upload(dirtyFrom, dirtyTo);
    dirtyFrom = Infinity; dirtyTo = -1;
  }

  // Writes steps [k0, k1) into the textures (texels k·N + i, in rows of TEX_W).
  function upload(k0, k1) {
    if (!gl || !posTex || k1 <= k0) return;
    const a = k0 * N, b = k1 * N;
    const rgba = new Float32Array((b - a) * 4);
    for (let x = a; x < b; x++) {
      rgba[(x - a) * 4] = pos[x * 3]; rgba[(x - a) * 4 + 1] = pos[x * 3 + 1];
      rgba[(x - a) * 4 + 2] = pos[x * 3 + 2]; rgba[(x - a) * 4 + 3] = 1;
    }
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    let x = a;
    while (x < b) {
      const row = Math.floor(x / TEX_W), col = x % TEX_W;
      const n = Math.min(TEX_W - col, b - x);
      gl.bindTexture(gl.TEXTURE_2D, posTex);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, col, row, n, 1, gl.RGBA, gl.FLOAT, rgba.subarray((x - a) * 4, (x - a + n) * 4));
      gl.bindTexture(gl.TEXTURE_2D, statTex);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, col, row, n, 1, gl.RED_INTEGER, gl.UNSIGNED_BYTE, status.subarray(x, x + n));
      x += n;
    }
  }

  // ---- the camera: orbit about a target, z up ----
  const cam = { yaw: -0.9, pitch: 0.55, dist: 30, target: [0, 0, 0], fov: 0.8 };
  let bounds = null;
  function fitBounds() {
    let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const upto = Math.max(have, 1) * N;
    for (let x = 0; x < upto; x++) for (let a = 0; a < 3; a++) {
      const v = pos[x * 3 + a]; if (v < lo[a]) lo[a] = v; if (v > hi[a]) hi[a] = v;
    }
    if (!isFinite(lo[0])) { lo = [-5, -5, -5]; hi = [5, 5, 5]; }
    bounds = { lo, hi };
  }
  function resetView(top) {
    fitBounds();
    const { lo, hi } = bounds;
    cam.target = [0, 1, 2].map((a) => (lo[a] + hi[a]) / 2);
    const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1);
    cam.dist = span * 1.3;
    cam.yaw = top ? -Math.PI / 2 : -0.9;
    cam.pitch = top ? Math.PI / 2 - 1e-3 : 0.55;
  }
  function matrix() {
    const w = canvas.width, h = canvas.height;
    const cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
    const eye = [cam.target[0] + cam.dist * cp * Math.cos(cam.yaw),
      cam.target[1] + cam.dist * cp * Math.sin(cam.yaw), cam.target[2] + cam.dist * sp];
    const f = norm(sub(cam.target, eye));
    const s = norm(cross(f, [0, 0, 1]));
    const u = cross(s, f);
    const view = [s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
      -dot(s, eye), -dot(u, eye), dot(f, eye), 1];
    const near = cam.dist / 100, far = cam.dist * 100, t = 1 / Math.tan(cam.fov / 2);
    const proj = [t * h / w, 0, 0, 0, 0, t, 0, 0, 0, 0, (far + near) / (near - far), -1,
      0, 0, 2 * far * near / (near - far), 0];
    return mul(proj, view);
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function mul(a, b) { // column-major 4×4: a·b
    const o = new Array(16).fill(0);
    for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) for (let k = 0; k < 4; k++) o[c * 4 + r] += a[k * 4 + r] * b[c * 4 + k];
    return o;
  }
  // Screen pixels (CSS) of world point p under matrix m, or null behind the eye.
  function project(m, p) {
    const x = m[0] * p[0] + m[4] * p[1] + m[8] * p[2] + m[12];
    const y = m[1] * p[0] + m[5] * p[1] + m[9] * p[2] + m[13];
    const w = m[3] * p[0] + m[7] * p[1] + m[11] * p[2] + m[15];
    if (w <= 0) return null;
    const r = canvas.getBoundingClientRect();
    return [(x / w + 1) / 2 * r.width, (1 - y / w) / 2 * r.height];
  }

  // ---- drawing ----
  let step = 0, playing = false, picked = -1, hovered = -1, frames = 0, drawn = 0;
  const lineBuf = gl && gl.createBuffer();
  function drawLines(m, data, mode, colour, size, ring) {
    gl.useProgram(lineProg);
    gl.uniform1i(gl.getUniformLocation(lineProg, "uRing"), ring ? 1 : 0);
    gl.uniformMatrix4fv(gl.getUniformLocation(lineProg, "uM"), false, m);
    gl.uniform4fv(gl.getUniformLocation(lineProg, "uC"), colour);
    gl.uniform1f(gl.getUniformLocation(lineProg, "uSize"), size || 1);
    gl.bindBuffer(gl.ARRAY_BUFFER, lineBuf);
    gl.bufferData(gl.ARRAY_BUFFER, data, gl.STREAM_DRAW);
    const loc = gl.getAttribLocation(lineProg, "aP");
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
    gl.drawArrays(mode, 0, data.length / 3);
    gl.disableVertexAttribArray(loc);
  }
  function grid(m) {
    const { lo, hi } = bounds;
    const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], 1);
    const cell = Math.pow(10, Math.floor(Math.log10(span / 4)));
    const x0 = Math.floor(lo[0] / cell) * cell, x1 = Math.ceil(hi[0] / cell) * cell;
    const y0 = Math.floor(lo[1] / cell) * cell, y1 = Math.ceil(hi[1] / cell) * cell;
    const z = lo[2], v = [];
    for (let x = x0; x <= x1 + 1e-9; x += cell) v.push(x, y0, z, x, y1, z);
    for (let y = y0; y <= y1 + 1e-9; y += cell) v.push(x0, y, z, x1, y, z);
    drawLines(m, new Float32Array(v), gl.LINES, [0.3, 0.34, 0.4, 0.5]);
  }
  function setPalette(p) {
    const loc = gl.getUniformLocation(p, "uPal");
    const flat = [];
    for (let s = 0; s < 7; s++) flat.push(...PALETTE[s]);
    gl.uniform3fv(loc, flat);
  }
  let textDrawn = 0;
  function draw() {
    frames++;
    // While a live run runs, the page's text and timeline change twice a second: each
    // change is laid out and painted again, in software on a machine without a GPU.
    const now = performance.now();
    if (!meta.live || ended || now - textDrawn >= 500) {
      textDrawn = now;
      if (meta.live) { slider.max = Math.max(have - 1, 0); slider.value = step; panel(); }
      drawTimeline();
    }
    if (!gl || !posTex || have === 0) return;
    flush();
    // A software renderer (no GPU) draws a live run's frames at half resolution: their
    // cost is per pixel, and the CPUs are the run's.
    const dpr = (window.devicePixelRatio || 1) * (software && meta.live && !ended ? 0.5 : 1);
    const r = canvas.getBoundingClientRect();
    const w = Math.max(1, Math.round(r.width * dpr)), h = Math.max(1, Math.round(r.height * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, w, h);
    gl.clearColor(0.063, 0.078, 0.094, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    const m = matrix();
    const k = Math.min(step, have - 1);
    grid(m);
    for (const p of [agentsProg, trailProg]) {
      gl.useProgram(p);
      gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, posTex);
      gl.uniform1i(gl.getUniformLocation(p, "uPos"), 0);
      gl.activeTexture(gl.TEXTURE1); gl.bindTexture(gl.TEXTURE_2D, statTex);
      gl.uniform1i(gl.getUniformLocation(p, "uStat"), 1);
      gl.uniform1i(gl.getUniformLocation(p, "uN"), N);
      gl.uniform1i(gl.getUniformLocation(p, "uK"), k);
      gl.uniformMatrix4fv(gl.getUniformLocation(p, "uM"), false, m);
      setPalette(p);
    }
    if (document.getElementById("trails").checked && k > 0) {
      gl.useProgram(trailProg);
      // A second of path, in at most TRAIL_SEGMENTS segments over all agents (every
      // stride-th step): a software renderer draws lines slowly, and one LINES draw
      // is cheaper there than one instance per agent.
      const stride = Math.max(1, Math.ceil(TRAIL / Math.max(4, Math.floor(TRAIL_SEGMENTS / N))));
      const L = Math.min(Math.floor(TRAIL / stride), Math.floor(k / stride)) + 1;
      gl.uniform1i(gl.getUniformLocation(trailProg, "uL"), L);
      gl.uniform1i(gl.getUniformLocation(trailProg, "uStride"), stride);
      if (L > 1) gl.drawArrays(gl.LINES, 0, N * (L - 1) * 2);
    }
    if (document.getElementById("centroid").checked) {
      drawLines(m, centroid.subarray(0, (k + 1) * 3), gl.LINE_STRIP, [1, 1, 1, 0.7]);
      drawLines(m, centroid.subarray(k * 3, k * 3 + 3), gl.POINTS, [1, 1, 1, 1], 9 * dpr);
    }
    if (picked >= 0) {
      const ring = [];
      for (const j of neighbours(picked, k)) ring.push(...at(k, j));
      if (ring.length) drawLines(m, new Float32Array(ring), gl.POINTS, [1, 1, 1, 0.8], 18 * dpr, true);
    }
    gl.enable(gl.DEPTH_TEST);
    gl.clear(gl.DEPTH_BUFFER_BIT);
    gl.useProgram(agentsProg);
    const size = Math.max(4, Math.min(10, 900 / Math.sqrt(N * 40))) * dpr;
    gl.uniform1f(gl.getUniformLocation(agentsProg, "uSize"), size);
    gl.uniform1i(gl.getUniformLocation(agentsProg, "uPick"), picked);
    gl.drawArrays(gl.POINTS, 0, N);
    drawn = N;
    gl.disable(gl.DEPTH_TEST);
  }

  function at(k, i) { const o = (k * N + i) * 3; return [pos[o], pos[o + 1], pos[o + 2]]; }
  // Agent i's neighbours at step k: the others within r of it, from the recorded
  // (true) positions.
  function neighbours(i, k) {
    const p = at(k, i), out = [];
    for (let j = 0; j < N; j++) {
      if (j === i || status[k * N + j] === 4 || status[k * N + j] === 6) continue;
      const q = at(k, j);
      if (Math.hypot(q[0] - p[0], q[1] - p[1], q[2] - p[2]) <= meta.r) out.push(j);
    }
    return out;
  }

  // ---- the panel: legend, picked agent, summary ----
  const statusName = {}; for (const [c, n] of meta.statuses) statusName[c] = n;
  const css = (s) => `rgb(${PALETTE[s].map((x) => Math.round(x * 255)).join(",")})`;
  function panel() {
    const k = Math.min(step, Math.max(have - 1, 0));
    const counts = new Array(7).fill(0);
    for (let i = 0; i < N; i++) counts[status[k * N + i]]++;
    document.getElementById("legend").innerHTML = meta.statuses.map(([c, n]) =>
      `<tr><td><span class="dot" style="background:${css(c)}"></span></td><td>${n}</td><td>${counts[c]}</td></tr>`).join("");
    const t = (k * meta.dt).toFixed(2);
    const g = gamma[k] == null ? "–" : gamma[k].toFixed(3);
    document.getElementById("clock").textContent = `step ${k} / ${Math.max(have - 1, 0)}${ended ? "" : " (live)"} · t = ${t} s · γ = ${g}`;
    const el = document.getElementById("picked");
    if (picked >= 0) el.textContent = describe(picked, k) + `\nneighbours: ${neighbours(picked, k).join(", ") || "none"}`;
  }
  function describe(i, k) {
    const p = at(k, i), st = meta.agent_stats[i] || {};
    return `agent ${i} · ${statusName[status[k * N + i]]}\n` +
      `p = (${p.map((x) => x.toFixed(2)).join(", ")}) m\n` +
      `speed ${speed[k * N + i].toFixed(2)} m/s\n` +
      `response p99 ${st.response_p99_ms == null ? "–" : st.response_p99_ms.toFixed(2) + " ms"} · misses ${st.misses || 0}`;
  }

  // ---- the timeline ----
  const tl = document.getElementById("timeline");
  const tctx = tl.getContext("2d");
  const LANES = [["γ (green) and S (white, to its max)", 0.3], ["step latency p99 per interval (log) against the budget", 0.27], ["late states per second, by cause", 0.23], ["faults", 0.2]];
  let hits = []; // clickable marks: [x, y, step]
  function xOf(k, w) { return 40 + (w - 50) * (k / Math.max(meta.steps - 1, 1)); }
  function kOf(x, w) { return Math.round((x - 40) / (w - 50) * Math.max(meta.steps - 1, 1)); }
  function drawTimeline() {
    const dpr = window.devicePixelRatio || 1;
    const r = tl.getBoundingClientRect();
    if (tl.width !== Math.round(r.width * dpr)) { tl.width = Math.round(r.width * dpr); tl.height = Math.round(r.height * dpr); }
    const c = tctx; c.setTransform(dpr, 0, 0, dpr, 0, 0);
    const w = r.width, h = r.height;
    c.fillStyle = "#0c0f12"; c.fillRect(0, 0, w, h);
    c.font = "10px system-ui"; hits = [];
    let y = 2;
    const lanes = LANES.map(([label, f]) => { const l = { y, h: h * f - 4, label }; y += h * f; return l; });
    for (const l of lanes) { c.fillStyle = "#6b7683"; c.fillText(l.label, 44, l.y + 10); c.strokeStyle = "#1f252c"; c.strokeRect(40, l.y, w - 50, l.h); }
    // γ and S
    const g = lanes[0];
    c.strokeStyle = "#59c778"; c.beginPath();
    let pen = false;
    for (let k = 0; k < have; k++) {
      if (gamma[k] == null) { pen = false; continue; }
      const x = xOf(k, w), yy = g.y + g.h * (1 - Math.max(0, gamma[k]));
      if (pen) c.lineTo(x, yy); else c.moveTo(x, yy); pen = true;
    }
    c.stroke();
    const smax = Math.max(...path.slice(0, Math.max(have, 1)), 1e-9);
    c.strokeStyle = "#cfd6de"; c.beginPath();
    for (let k = 0; k < Math.min(have, path.length); k++) { const x = xOf(k, w), yy = g.y + g.h * (1 - path[k] / smax); if (k) c.lineTo(x, yy); else c.moveTo(x, yy); }
    c.stroke();
    c.fillStyle = "#6b7683"; c.fillText("1", 30, g.y + 8); c.fillText("0", 30, g.y + g.h);
    if (path.length) c.fillText(`S = ${path[Math.min(step, path.length - 1)].toFixed(1)} m`, w - 120, g.y + 10);
    // latency
    const L = lanes[1], T = meta.steps * meta.dt;
    if (meta.latency.length) {
      const top = Math.max(meta.budget_ms * 4, ...meta.latency.map((i) => i.max_ms));
      const lo = 0.01, yOf = (ms) => L.y + L.h * (1 - Math.log(Math.max(ms, lo) / lo) / Math.log(top / lo));
      c.strokeStyle = "#e0563b"; c.setLineDash([4, 3]); c.beginPath();
      c.moveTo(40, yOf(meta.budget_ms)); c.lineTo(w - 10, yOf(meta.budget_ms)); c.stroke(); c.setLineDash([]);
      c.fillStyle = "#e0563b"; c.fillText(`budget ${meta.budget_ms} ms`, w - 110, yOf(meta.budget_ms) - 2);
      c.strokeStyle = "#4aa8ff"; c.beginPath();
      meta.latency.forEach((iv, n) => {
        const x0 = 40 + (w - 50) * iv.t / T, x1 = 40 + (w - 50) * (iv.t + iv.len) / T, yy = yOf(iv.p99_ms);
        if (n) c.lineTo(x0, yy); else c.moveTo(x0, yy); c.lineTo(x1, yy);
      });
      c.stroke();
    } else { c.fillStyle = "#4b5560"; c.fillText(meta.live && !ended ? "(written at the end of the run)" : "(no step latency: an in-process run)", 44, L.y + 24); }
    // late states per second by cause
    const B = lanes[2], causes = [...new Set(meta.late.flatMap((b) => Object.keys(b.causes)))].sort();
    const bmax = Math.max(1, ...meta.late.map((b) => Object.values(b.causes).reduce((a, x) => a + x, 0)));
    for (const b of meta.late) {
      let yy = B.y + B.h;
      const x0 = 40 + (w - 50) * b.t / T, bw = Math.max(2, (w - 50) / T - 1);
      causes.forEach((cause, n) => {
        const v = b.causes[cause] || 0, hh = B.h * v / bmax;
        c.fillStyle = CAUSE_COLOURS[n % CAUSE_COLOURS.length]; c.fillRect(x0, yy - hh, bw, hh); yy -= hh;
      });
    }
    causes.forEach((cause, n) => { c.fillStyle = CAUSE_COLOURS[n % CAUSE_COLOURS.length]; c.fillText(cause, w - 110 - 70 * n, B.y + 10); });
    for (const m of meta.misses) hits.push([xOf(m.step, w), B.y + B.h - 2, m.step]);
    // markers
    const F = lanes[3];
    const glyph = { kill: "✕", death: "†", respawn: "↻", rejoin: "+", freeze: "❄", thaw: "·", slow: "≈", stall: "…", law_error: "!", faulty: "!", break: "■" };
    c.font = "12px system-ui";
    for (const m of meta.markers) {
      const x = xOf(m.step, w), yy = F.y + F.h - 4;
      c.fillStyle = m.kind === "freeze" || m.kind === "thaw" ? "#4aa8ff" : m.kind === "respawn" || m.kind === "rejoin" ? "#c77dff" : "#f0a0a0";
      c.fillText(glyph[m.kind] || "•", x - 4, yy);
      hits.push([x, yy - 5, m.step]);
    }
    // the cursor
    const cx = xOf(Math.min(step, Math.max(have - 1, 0)), w);
    c.strokeStyle = "#ffffff"; c.beginPath(); c.moveTo(cx, 0); c.lineTo(cx, h); c.stroke();
  }
  tl.addEventListener("click", (e) => {
    const r = tl.getBoundingClientRect(), x = e.clientX - r.left, y = e.clientY - r.top;
    let best = null, bd = 8;
    for (const [hx, hy, k] of hits) { const d = Math.hypot(hx - x, (hy - y) / 3); if (d < bd) { bd = d; best = k; } }
    setStep(best != null ? best : kOf(x, r.width));
  });

  // ---- controls ----
  const slider = document.getElementById("slider");
  function setStep(k) {
    step = Math.max(0, Math.min(Math.round(k), Math.max(have - 1, 0)));
    slider.value = step; panel(); draw();
  }
  slider.addEventListener("input", () => setStep(+slider.value));
  const playBtn = document.getElementById("play");
  function setPlaying(p) { playing = p; playBtn.textContent = p ? "❚❚" : "▶"; last = performance.now(); acc = 0; if (p) schedule(); }
  playBtn.addEventListener("click", () => { if (!playing && step >= have - 1 && ended) setStep(0); setPlaying(!playing); });
  document.getElementById("top").addEventListener("click", () => { resetView(true); redraw(); });
  document.getElementById("reset").addEventListener("click", () => { resetView(false); redraw(); });
  for (const id of ["trails", "centroid"]) document.getElementById(id).addEventListener("change", redraw);
  window.addEventListener("keydown", (e) => {
    if (e.target.tagName === "SELECT") return;
    const n = e.shiftKey ? 10 : 1;
    if (e.key === " ") { setPlaying(!playing); e.preventDefault(); }
    else if (e.key === "ArrowRight") setStep(step + n);
    else if (e.key === "ArrowLeft") setStep(step - n);
    else if (e.key === "Home") setStep(0);
    else if (e.key === "End") setStep(have - 1);
    else if (e.key === "t") { resetView(true); redraw(); }
    else if (e.key === "r") { resetView(false); redraw(); }
  });
  let drag = null;
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, pan: e.button !== 0 || e.shiftKey, moved: false }; });
  window.addEventListener("mouseup", (e) => {
    if (drag && !drag.moved && e.target === canvas) { picked = nearest(e); panel(); redraw(); }
    drag = null;
  });
  canvas.addEventListener("mousemove", (e) => {
    if (drag) {
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
      drag.x = e.clientX; drag.y = e.clientY;
      if (drag.pan) {
        const s = cam.dist / canvas.getBoundingClientRect().height;
        const right = [-Math.sin(cam.yaw), Math.cos(cam.yaw), 0];
        const up = [-Math.sin(cam.pitch) * Math.cos(cam.yaw), -Math.sin(cam.pitch) * Math.sin(cam.yaw), Math.cos(cam.pitch)];
        for (let a = 0; a < 3; a++) cam.target[a] += (dx * right[a] - dy * up[a]) * s;
      } else {
        cam.yaw -= dx * 0.008; cam.pitch = Math.max(-1.55, Math.min(1.55, cam.pitch + dy * 0.008));
      }
      redraw(); return;
    }
    hovered = nearest(e);
    const tip = document.getElementById("tip");
    if (hovered < 0) { tip.hidden = true; return; }
    const r = canvas.getBoundingClientRect();
    tip.hidden = false; tip.textContent = describe(hovered, Math.min(step, have - 1));
    tip.style.left = (e.clientX - r.left + 14) + "px"; tip.style.top = (e.clientY - r.top + 10) + "px";
  });
  window.addEventListener("resize", redraw);
  canvas.addEventListener("mouseleave", () => { document.getElementById("tip").hidden = true; });
  canvas.addEventListener("wheel", (e) => { cam.dist *= Math.exp(e.deltaY * 0.001); e.preventDefault(); redraw(); }, { passive: false });
  function nearest(e) {
    if (have === 0) return -1;
    const r = canvas.getBoundingClientRect(), x = e.clientX - r.left, y = e.clientY - r.top;
    const m = matrix(), k = Math.min(step, have - 1);
    let best = -1, bd = 10;
    for (let i = 0; i < N; i++) {
      const s = project(m, at(k, i)); if (!s) continue;
      const d = Math.hypot(s[0] - x, s[1] - y); if (d < bd) { bd = d; best = i; }
    }
    return best;
  }

  // ---- playback: steps advance at dt × speed of wall time ----
  // A frame is drawn only when something changed; while a live run runs, at most
  // LIVE_FPS times a second, so that a browser on the run's own machine leaves its
  // CPUs to the agents.
  const LIVE_FPS = 10;
  let last = performance.now(), acc = 0, dirty = true, lastDraw = 0, queued = false, timer = 0;
  // A frame is asked for only when there is something to draw: an idle page costs nothing.
  function schedule() {
    if (queued || timer) return;
    const wait = meta.live && !ended && !playing ? 1000 / LIVE_FPS - (performance.now() - lastDraw) : 0;
    if (wait > 0) {
      timer = setTimeout(() => { timer = 0; schedule(); }, wait);
      return;
    }
    queued = true;
    requestAnimationFrame(frame);
  }
  function redraw() { dirty = true; schedule(); }
  function frame(now) {
    queued = false;
    if (playing) {
      acc += (now - last) / 1000 * (+document.getElementById("speed").value);
      const n = Math.floor(acc / meta.dt);
      if (n > 0) {
        acc -= n * meta.dt;
        if (step + n >= have - 1) { step = have - 1; if (ended) setPlaying(false); } else step += n;
        slider.value = step; panel(); dirty = true;
      }
    }
    last = now;
    if (dirty) { dirty = false; lastDraw = now; draw(); }
    if (playing) schedule();
  }

  // ---- the live feed ----
  function live() {
    const src = new EventSource("feed");
    src.addEventListener("step", (e) => {
      const d = JSON.parse(e.data), k = d.k;
      grow(k + 1);
      pos.set(d.p, k * N * 3); status.set(d.s, k * N);
      for (let i = 0; i < N; i++) speed[k * N + i] = d.v[i];
      gamma[k] = d.g; path[k] = d.path;
      computeCentroid(k);
      const first = have === 0;
      if (k + 1 > have) have = k + 1;
      pending(k);
      if (first) resetView(false);
      if (following) step = have - 1;
      redraw();
    });
    src.addEventListener("patch", (e) => {
      const d = JSON.parse(e.data);
      if (d.k < have) { status[d.k * N + d.a] = d.s; pending(d.k); redraw(); }
    });
    src.addEventListener("marker", (e) => meta.markers.push(JSON.parse(e.data)));
    src.addEventListener("miss", (e) => {
      const m = JSON.parse(e.data); meta.misses.push(m);
      const t = Math.floor(m.step * meta.dt);
      let b = meta.late.find((x) => x.t === t);
      if (!b) { b = { t, causes: {} }; meta.late.push(b); }
      b.causes[m.cause] = (b.causes[m.cause] || 0) + 1;
    });
    src.addEventListener("end", (e) => {
      const d = JSON.parse(e.data);
      ended = true; src.close();
      if (d.summary) { meta.summary = d.summary; document.getElementById("summary").textContent = d.summary.join("\n"); }
      if (d.latency) meta.latency = d.latency;
      note.textContent = "the run has ended";
      setStep(have - 1);
    });
    src.onerror = () => { if (!ended) note.textContent = "the live feed is not answering (the run may have ended)"; };
  }
  let following = true;
  slider.addEventListener("input", () => { following = +slider.value >= have - 1; });

  // ---- the hooks a test (or a curious user in the console) can call ----
  window.swarmView = {
    ready: false,
    agents: N,
    get steps() { return have; },
    get step() { return step; },
    get ended() { return ended; },
    get frames() { return frames; },
    get drawn() { return drawn; },
    setStep, play: (speedValue) => { document.getElementById("speed").value = String(speedValue); setPlaying(true); },
    pause: () => setPlaying(false),
    pick: (i) => { picked = i; panel(); draw(); },
    position: (i, k) => at(k == null ? step : k, i),
    status: (i, k) => statusName[status[(k == null ? step : k) * N + i]],
    colour: (name) => { const c = meta.statuses.find((s) => s[1] === name); return c ? PALETTE[c[0]].map((x) => Math.round(x * 255)) : null; },
    screen: (i) => project(matrix(), at(Math.min(step, have - 1), i)),
    markers: () => meta.markers,
    misses: () => meta.misses,
    timelineX: (k) => xOf(k, tl.getBoundingClientRect().width),
    laneY: (lane) => { const h = tl.getBoundingClientRect().height; let y = 2; for (let n = 0; n < lane; n++) y += h * LANES[n][1]; return y + h * LANES[lane][1] - 8; },
  };

  async function start() {
    document.getElementById("title").textContent = `${meta.name} · ${meta.engine} · ${meta.controller} · ${N} agents`;
    document.getElementById("summary").textContent = meta.summary.join("\n");
    document.getElementById("scenario").textContent = meta.scenario;
    if (meta.live) { live(); makeTextures(); }
    else { await unpack(); makeTextures(); }
    slider.max = Math.max(have - 1, 0);
    resetView(false);
    setStep(meta.live ? Math.max(have - 1, 0) : 0);
    window.swarmView.ready = true;
    schedule();
  }
  start().catch((e) => { note.textContent = "the page could not load its data: " + e; console.error(e); });
})();
