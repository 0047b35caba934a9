'use strict';
// mbasic's browser viewer: joins a Janus streaming mountpoint (Debian's janus.js, the data
// channel unordered with no retransmits), hands every message (a sealed RTP datagram) to our
// decoder compiled to WebAssembly (web_viewer.hpp, wasm_api.cpp), and draws the head it
// deforms with WebGL 2 and the desktop renderer's own shaders (head_look.hpp).
//
// Everything comes in the address's fragment, which the browser never sends to any server:
//   #key=64 hex digits (the stream's pre-shared key; none: an unauthenticated stream)
//   &janus=URL (Janus's HTTP API; default this host's :8088/janus) &mountpoint=1 &pin=&secret=
//   &mode=phong|wireframe|flat|gouraud|textured &view=framed|camera
//   &report=/report/NAME (POST what was decoded: serve.py --report-dir) &frames=N (then stop)
//   &snapshot=N (with report: the canvas's pixels after the Nth frame)
//   &delay=MS (the reorder buffer: how long a datagram after a gap waits for the missing one;
//   default 33.3, the desktop decoder's --playout-delay)
// The key is taken out of the address bar once read.

const kModes = ['wireframe', 'flat', 'gouraud', 'textured', 'phong'];
const kPhong = 4, kTextured = 3;
const kReportPeriodMs = 1000;

const fragment = new URLSearchParams(location.hash.slice(1));
history.replaceState(null, '', location.pathname + location.search);
const options = {
  key: fragment.get('key') || '',
  janus: fragment.get('janus') || `${location.protocol}//${location.hostname}:8088/janus`,
  mountpoint: Number(fragment.get('mountpoint') || 1),
  pin: fragment.get('pin') || '',
  secret: fragment.get('secret') || '',
  mode: Math.max(0, kModes.indexOf(fragment.get('mode') || 'phong')),
  framed: (fragment.get('view') || 'framed') !== 'camera',
  report: fragment.get('report') || '',
  frames: Number(fragment.get('frames') || 0),
  snapshot: Number(fragment.get('snapshot') || 0),
  delay: Number(fragment.get('delay') || 33.3),
};
const kTickMs = 10;  // the reorder buffer's timer: a held datagram goes on within 10 ms of its time

const statusLine = document.getElementById('status');
function status(text) { statusLine.textContent = text; }
function fail(text) {
  status(`error: ${text}`);
  report({kind: 'error', message: String(text)});
  flushReport();
}

// ---- The report (tests, benchmarks): batched lines, POSTed once a second ----
let pending = [];
function report(line) { if (options.report) pending.push(typeof line === 'string' ? line : JSON.stringify(line)); }
function flushReport() {
  if (!options.report || pending.length === 0) return;
  const body = pending.join('\n') + '\n';
  pending = [];
  fetch(options.report, {method: 'POST', body, headers: {'Content-Type': 'text/plain'}}).catch(() => {});
}
let summaryLine = null;  // the viewer's counters, once it runs: reported with every flush
setInterval(() => {
  if (summaryLine) report(summaryLine());
  flushReport();
}, kReportPeriodMs);

// ---- WebGL 2 ----
class HeadView {
  constructor(canvas, wasm, viewer) {
    this.gl = canvas.getContext('webgl2', {antialias: true});
    if (!this.gl) throw new Error('this browser has no WebGL 2');
    this.canvas = canvas;
    this.wasm = wasm;
    this.viewer = viewer;
    this.programs = new Map();
    this.vertices = wasm._mb_vertex_count(viewer);
    this.textured = false;
    const gl = this.gl;
    const floats = (ptr, n) => new Float32Array(wasm.HEAPF32.buffer, ptr, n).slice();
    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    const attribute = (location, components, data, usage) => {
      const b = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, b);
      gl.bufferData(gl.ARRAY_BUFFER, data, usage);
      gl.enableVertexAttribArray(location);
      gl.vertexAttribPointer(location, components, gl.FLOAT, false, 0, 0);
      return b;
    };
    const n = this.vertices;
    this.position = attribute(0, 3, floats(wasm._mb_neutral_positions(viewer), 3 * n), gl.DYNAMIC_DRAW);
    this.normal = attribute(1, 3, floats(wasm._mb_normals(viewer), 3 * n), gl.DYNAMIC_DRAW);
    attribute(2, 3, floats(wasm._mb_colours(viewer), 3 * n), gl.STATIC_DRAW);
    attribute(3, 1, floats(wasm._mb_parts(viewer), n), gl.STATIC_DRAW);
    this.uvSeen = attribute(4, 3, new Float32Array(3 * n), gl.STATIC_DRAW);
    attribute(5, 3, floats(wasm._mb_neutral_positions(viewer), 3 * n), gl.STATIC_DRAW);
    this.partFirst = [0, 1, 2, 3, 4].map((k) => wasm._mb_part_first(viewer, k));
    this.triangles = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.triangles);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint32Array(wasm.HEAPU32.buffer, wasm._mb_triangles(viewer), this.partFirst[4]).slice(),
                  gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    // Wireframe: each edge once as lines (WebGL has no polygon mode), its own VAO.
    this.lineVao = gl.createVertexArray();
    gl.bindVertexArray(this.lineVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.position);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    this.edgeCount = wasm._mb_edge_index_count(viewer);
    this.edges = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.edges);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, new Uint32Array(wasm.HEAPU32.buffer, wasm._mb_edges(viewer), this.edgeCount).slice(),
                  gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    this.uploadPaint();
    this.photo = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.photo);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB8, 1, 1, 0, gl.RGB, gl.UNSIGNED_BYTE, new Uint8Array([128, 128, 128]));
  }

  // The skin's paint, with a ring of unpainted texels around it: WebGL has no border colour,
  // and clamping to the edge would smear the outermost texels beyond the regions' bounds.
  uploadPaint() {
    const gl = this.gl, wasm = this.wasm;
    const size = wasm._mb_paint_size(), padded = size + 2;
    const texels = new Uint8Array(wasm.HEAPU8.buffer, wasm._mb_paint_texels(this.viewer), 4 * size * size);
    const out = new Uint8Array(4 * padded * padded);
    for (let y = 0; y < size; ++y) out.set(texels.subarray(4 * y * size, 4 * (y + 1) * size), 4 * ((y + 1) * padded + 1));
    const look = new Float32Array(wasm.HEAPF32.buffer, wasm._mb_look(this.viewer), 16);
    // (x-y origin, texture units per mm) for the padded texture: one texel further out, and
    // size/padded of the units.
    const mmPerTexel = 1 / (look[2] * size), mmPerTexelY = 1 / (look[3] * size);
    this.paintFrame = [look[0] - mmPerTexel, look[1] - mmPerTexelY, look[2] * size / padded, look[3] * size / padded];
    this.paint = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.paint);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, padded, padded, 0, gl.RGBA, gl.UNSIGNED_BYTE, out);
    for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
    for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T]) gl.texParameteri(gl.TEXTURE_2D, p, gl.CLAMP_TO_EDGE);
  }

  program(mode, part) {
    const id = `${mode}/${part}`;
    if (this.programs.has(id)) return this.programs.get(id);
    const gl = this.gl, wasm = this.wasm;
    const compile = (type, vertex) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, wasm.UTF8ToString(wasm._mb_shader(this.viewer, vertex, mode, part)));
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`shader ${id}: ${gl.getShaderInfoLog(s)}`);
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, compile(gl.VERTEX_SHADER, 1));
    gl.attachShader(p, compile(gl.FRAGMENT_SHADER, 0));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`program ${id}: ${gl.getProgramInfoLog(p)}`);
    this.programs.set(id, p);
    return p;
  }

  // The speaker's neutral frame, once the carousel brought it: decoded here, mapped there.
  async takeNeutralFrame() {
    const wasm = this.wasm, v = this.viewer;
    const bytes = wasm._mb_neutral_jpeg_bytes(v);
    if (bytes === 0 || this.textured || this.texturing) return;
    this.texturing = true;
    const started = performance.now();
    const jpeg = new Uint8Array(wasm.HEAPU8.buffer, wasm._mb_neutral_jpeg(v), bytes).slice();
    const bitmap = await createImageBitmap(new Blob([jpeg], {type: 'image/jpeg'}));
    const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
    const ctx = canvas.getContext('2d', {willReadFrequently: true});  // a CPU canvas: its pixels read back at once
    ctx.drawImage(bitmap, 0, 0);
    const rgba = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
    const ptr = wasm._malloc(rgba.length);
    wasm.HEAPU8.set(rgba, ptr);
    const ok = wasm._mb_set_neutral_pixels(v, ptr, bitmap.width, bitmap.height);
    wasm._free(ptr);
    this.texturing = false;
    if (ok !== 0) {
      report({kind: 'texture', ok: false, message: wasm.UTF8ToString(wasm._mb_error(v))});
      return;
    }
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.uvSeen);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, new Float32Array(wasm.HEAPF32.buffer, wasm._mb_uv_seen(v), 3 * this.vertices));
    gl.bindTexture(gl.TEXTURE_2D, this.photo);
    // From the pixels already read (an ImageBitmap's upload went through the GPU process's
    // conversions: seconds of stall on SwiftShader under load); rows top first: v = 0 is the top.
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, bitmap.width, bitmap.height, 0, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(rgba.buffer));
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T]) gl.texParameteri(gl.TEXTURE_2D, p, gl.CLAMP_TO_EDGE);
    this.textured = true;
    report({kind: 'texture', ok: true, width: bitmap.width, height: bitmap.height, ms: performance.now() - started});
  }

  // The frame just drawn, RGBA rows top first, base64, in a report line of its own (readPixels:
  // the canvas's own encoders stalled headless Chromium's page for seconds here).
  snapshot(frame) {
    const gl = this.gl, w = this.canvas.width, h = this.canvas.height;
    const pixels = new Uint8Array(4 * w * h);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
    const rowBytes = 4 * w;
    let text = '';
    for (let y = h - 1; y >= 0; --y) text += String.fromCharCode(...pixels.subarray(y * rowBytes, (y + 1) * rowBytes));  // GL's rows bottom first
    flushReport();
    report({kind: 'snapshot', frame, width: w, height: h, rgba: btoa(text)});
    flushReport();
  }

  // Each program of a mode compiled and drawn once, unseen, before the stream: SwiftShader
  // (and any GL) builds a shader at its first draw, which would otherwise fall on the first
  // frames that count (as the desktop renderer's warm_up).
  warmUp(modes) {
    const gl = this.gl;
    const view = new Float32Array(32);
    for (const k of [0, 5, 10, 15, 16, 21, 26, 31]) view[k] = 1;
    const look = new Float32Array(this.wasm.HEAPF32.buffer, this.wasm._mb_look(this.viewer), 16).slice();
    for (const mode of modes) this.drawWith(mode, view, look, this.canvas.width, this.canvas.height);
    gl.finish();
  }

  // The latest frame: the deformed head from the decoder's memory, drawn in the mode.
  draw(mode, framed, dtS) {
    const gl = this.gl, wasm = this.wasm, v = this.viewer;
    const width = wasm._mb_camera_width(v), height = wasm._mb_camera_height(v);
    if (width === 0) return;
    if (this.canvas.width !== width || this.canvas.height !== height) this.canvas.width = width, this.canvas.height = height;
    const viewPtr = wasm._mb_view(v, framed ? 1 : 0, dtS);
    const view = new Float32Array(wasm.HEAPF32.buffer, viewPtr, 32).slice();
    const look = new Float32Array(wasm.HEAPF32.buffer, wasm._mb_look(v), 16).slice();
    const n = this.vertices;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.position);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, new Float32Array(wasm.HEAPF32.buffer, wasm._mb_positions(v), 3 * n));
    gl.bindBuffer(gl.ARRAY_BUFFER, this.normal);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, new Float32Array(wasm.HEAPF32.buffer, wasm._mb_normals(v), 3 * n));
    if (mode === kTextured && !this.textured) mode = kPhong;  // as the desktop decoder: phong until the frame comes
    this.drawWith(mode, view, look, width, height);
  }

  drawWith(mode, view, look, width, height) {
    const gl = this.gl;
    gl.viewport(0, 0, width, height);
    gl.enable(gl.DEPTH_TEST);
    if (mode === 0) gl.disable(gl.CULL_FACE);
    else gl.enable(gl.CULL_FACE);
    gl.clearColor(0.12, 0.13, 0.15, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D, this.paint);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.photo);
    const use = (part) => {
      const p = this.program(mode, part);
      gl.useProgram(p);
      const u = (name) => gl.getUniformLocation(p, name);
      gl.uniformMatrix4fv(u('u_model_view'), false, view.subarray(0, 16));
      gl.uniformMatrix4fv(u('u_projection'), false, view.subarray(16, 32));
      gl.uniform3f(u('u_flat_colour'), 0.75, 0.85, 0.75);
      gl.uniform3fv(u('u_eye_centre'), look.subarray(4, 10));
      gl.uniform2f(u('u_iris_pupil'), look[10], look[11]);
      gl.uniform1f(u('u_mouth_front_z'), look[12]);
      gl.uniform3fv(u('u_skin_tone'), look.subarray(13, 16));
      gl.uniform1i(u('u_texture'), 0);
      gl.uniform1i(u('u_paint'), 1);
      gl.uniform4fv(u('u_paint_frame'), this.paintFrame);
    };
    if (mode === 0) {
      use(0);
      gl.bindVertexArray(this.lineVao);
      gl.drawElements(gl.LINES, this.edgeCount, gl.UNSIGNED_INT, 0);
    } else {
      gl.bindVertexArray(this.vao);
      for (let part = 0; part < 4; ++part) {
        const count = this.partFirst[part + 1] - this.partFirst[part];
        if (count === 0) continue;
        use(part);
        gl.drawElements(gl.TRIANGLES, count, gl.UNSIGNED_INT, this.partFirst[part] * 4);
      }
    }
    gl.bindVertexArray(null);
  }
}

// ---- The stream ----
async function start() {
  const wasm = await createMbasicViewer();
  const [obj, annotation] = await Promise.all(['head.obj', 'head.annotation.json'].map(async (f) => {
    const r = await fetch(f);
    if (!r.ok) throw new Error(`${f}: ${r.status}`);
    return new Uint8Array(await r.arrayBuffer());
  }));
  const copy = (bytes) => {
    const p = wasm._malloc(bytes.length);
    wasm.HEAPU8.set(bytes, p);
    return p;
  };
  const objPtr = copy(obj), annotationPtr = copy(annotation);
  const viewer = wasm._mb_create(objPtr, obj.length, annotationPtr, annotation.length);
  wasm._free(objPtr), wasm._free(annotationPtr);
  const error = wasm.UTF8ToString(wasm._mb_error(viewer));
  if (error) throw new Error(`the head: ${error}`);
  const keyBytes = wasm.lengthBytesUTF8(options.key) + 1, keyPtr = wasm._malloc(keyBytes);
  wasm.stringToUTF8(options.key, keyPtr, keyBytes);
  const keyOk = wasm._mb_set_key(viewer, keyPtr);
  wasm._free(keyPtr);
  if (keyOk !== 0) throw new Error(`the key: ${wasm.UTF8ToString(wasm._mb_error(viewer))}`);

  const view = new HeadView(document.getElementById('view'), wasm, viewer);
  view.warmUp([...new Set([options.mode, kPhong])]);
  const modeSelect = document.getElementById('mode'), framingSelect = document.getElementById('framing');
  modeSelect.value = String(options.mode);
  framingSelect.value = options.framed ? 'framed' : 'camera';
  if (!(options.delay >= 0)) throw new Error(`the delay must be milliseconds >= 0: ${fragment.get('delay')}`);
  wasm._mb_set_playout_delay(viewer, options.delay);
  let lastDraw = -1, decodedCount = 0, done = false, snapped = false;
  const datagram = wasm._malloc(2048);
  const timings = {decode_ms: 0, render_ms: 0, frames: 0};

  function onDatagram(bytes) {
    if (done || bytes.length > 2048) return;
    wasm.HEAPU8.set(bytes, datagram);
    const t0 = performance.now();
    played(wasm._mb_datagram(viewer, datagram, bytes.length, t0), t0);
  }
  function onTick() {
    if (done) return;
    const t0 = performance.now();
    played(wasm._mb_tick(viewer, t0), t0);
  }
  // StreamOutcome's numbers (decoder/stream_player.hpp; wasm_api.cpp checks them).
  const kOutcomeNeutralFrame = 8, kOutcomeSession = 9;
  // After a call into the decoder (outcome: a StreamOutcome): what it decoded drawn once,
  // each frame reported.
  function played(outcome, t0) {
    const t1 = performance.now();
    const n = wasm._mb_frame_count(viewer);
    if (outcome === kOutcomeSession) report(wasm.UTF8ToString(wasm._mb_summary_json(viewer)));  // a session
    if (outcome === kOutcomeNeutralFrame || (n > 0 && !view.textured && wasm._mb_neutral_jpeg_bytes(viewer) > 0)) view.takeNeutralFrame();
    if (n === 0) return;
    const now = performance.now();
    view.draw(Number(modeSelect.value), framingSelect.value === 'framed', lastDraw < 0 ? -1 : (now - lastDraw) / 1000);
    if (options.report) view.gl.finish();  // measured: the draw done, not only queued
    const t2 = performance.now();
    lastDraw = now;
    decodedCount += n;
    timings.decode_ms += t1 - t0, timings.render_ms += t2 - t1, timings.frames += n;
    for (let k = 0; options.report && k < n; ++k) {
      // The state hash stays a string: 64 bits do not fit a JavaScript number.
      const text = wasm.UTF8ToString(wasm._mb_frame_line(viewer, k));
      const line = JSON.parse(text.replace(/"state_hash":(\d+)/, '"state_hash":"$1"'));
      line.decode_ms = (t1 - t0) / n, line.render_ms = (t2 - t1) / n;  // the call's, per frame
      line.ready_epoch_ms = performance.timeOrigin + t1;  // the parameters ready, on the wall clock
      report(JSON.stringify(line).replace(/"state_hash":"(\d+)"/, '"state_hash":$1'));
    }
    if (options.snapshot > 0 && !snapped && decodedCount >= options.snapshot) snapped = true, view.snapshot(decodedCount);
    status(`${decodedCount} frames, ${kModes[Number(modeSelect.value)]}${view.textured ? ', textured' : ''}`);
    if (options.frames > 0 && decodedCount >= options.frames) finish();
  }
  setInterval(onTick, kTickMs);
  summaryLine = () => {
    const summary = JSON.parse(wasm.UTF8ToString(wasm._mb_summary_json(viewer)));
    summary.mean_decode_ms = timings.frames ? timings.decode_ms / timings.frames : 0;
    summary.mean_render_ms = timings.frames ? timings.render_ms / timings.frames : 0;
    summary.textured = view.textured;
    summary.done = done;
    return summary;
  };
  function finish() {
    done = true;
    report(summaryLine());
    flushReport();
    status(`done: ${decodedCount} frames`);
  }
  window.mbasicFinish = finish;

  status('joining the mountpoint');
  Janus.init({debug: false, dependencies: Janus.useDefaultDependencies(), callback: () => {
    const janus = new Janus({
      server: options.janus,
      apisecret: options.secret || undefined,
      error: (e) => fail(`Janus: ${e}`),
      success: () => janus.attach({
        plugin: 'janus.plugin.streaming',
        // UDP-like: a late datagram is worth nothing to a face already drawn past it.
        dataChannelOptions: {ordered: false, maxRetransmits: 0},
        error: (e) => fail(`attach: ${e}`),
        success: (handle) => {
          view.handle = handle;
          handle.send({message: {request: 'watch', id: options.mountpoint, pin: options.pin}});
        },
        onmessage: (message, jsep) => {
          if (message.error) return fail(`watch: ${message.error}`);
          if (!jsep) return;
          view.handle.createAnswer({
            jsep,
            tracks: [{type: 'data'}],
            success: (answer) => view.handle.send({message: {request: 'start'}, jsep: answer}),
            error: (e) => fail(`answer: ${e}`),
          });
        },
        ondataopen: () => {
          status('receiving');
          report({kind: 'open', t_ms: performance.now()});
        },
        ondata: (data) => {
          if (data instanceof ArrayBuffer) onDatagram(new Uint8Array(data));
          else if (data instanceof Blob) data.arrayBuffer().then((b) => onDatagram(new Uint8Array(b)));
        },
      }),
    });
  }});
}

start().catch((e) => fail(e.message || e));
