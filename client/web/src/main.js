// ptsil's browser viewer: picks a dataset, draws its points as splats (three.js), and streams
// silhouettes over the server's WebSocket while the camera orbits. Wire messages are the
// protobuf types generated from proto/ptsil/v1/ptsil.proto ("ptsil-wire", see build.mjs).
//
// Test hook: window.ptsilViewer (see the README's "Web viewer" section).

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { create, fromBinary, fromJson, toBinary } from "@bufbuild/protobuf";
import {
  Boundary,
  DatasetState,
  ListDatasetsResponseSchema,
  Method,
  SilhouetteDeltaSchema,
  ViewRequestSchema,
} from "ptsil-wire";

const $ = (id) => document.getElementById(id);
const FLAG_BOUNDARY = 2;
const FLAG_MULTI = 4;
const FEATURE_WEIGHT = 0.5; // a point with a sharp-feature weight at least this is drawn as one

// ---------------------------------------------------------------------------------------------
// Server access: the token (if the server asks for one) goes in the Authorization header for
// fetch and in the bearer.<base64url> subprotocol for the WebSocket, never in a URL.

let token = sessionStorage.getItem("ptsil_token") || "";

function base64url(text) {
  const bytes = new TextEncoder().encode(text);
  let s = "";
  for (const b of bytes) s += String.fromCharCode(b);
  return btoa(s).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
}

async function api(path) {
  const headers = token ? { Authorization: `Bearer ${token}` } : {};
  const res = await fetch(path, { headers });
  if (res.status === 401 || res.status === 403) $("tokenbox").style.display = "inline";
  if (!res.ok) {
    let message = `${res.status}`;
    try {
      const body = await res.json();
      message = `${res.status} ${body.code}: ${body.message}`;
    } catch (e) {
      /* not JSON */
    }
    throw new Error(message);
  }
  return res;
}

async function listDatasets() {
  const res = await api("/v1/datasets");
  return fromJson(ListDatasetsResponseSchema, await res.json()).datasets;
}

// GET /v1/datasets/NAME/points, layout in the README: 16-byte header, then float32 xyz, float32
// normals, float32 feature weights, uint8 flags.
async function loadPoints(name) {
  const res = await api(`/v1/datasets/${encodeURIComponent(name)}/points`);
  const buf = await res.arrayBuffer();
  const dv = new DataView(buf);
  const magic = String.fromCharCode(dv.getUint8(0), dv.getUint8(1), dv.getUint8(2), dv.getUint8(3));
  if (magic !== "PTSP" || dv.getUint32(4, true) !== 1) throw new Error("points: unknown layout");
  const n = dv.getUint32(8, true);
  if (buf.byteLength !== 16 + 29 * n) throw new Error(`points: ${buf.byteLength} bytes for ${n}`);
  return {
    n,
    xyz: new Float32Array(buf, 16, 3 * n),
    normal: new Float32Array(buf, 16 + 12 * n, 3 * n),
    feature: new Float32Array(buf, 16 + 24 * n, n),
    flags: new Uint8Array(buf, 16 + 28 * n, n),
  };
}

// ---------------------------------------------------------------------------------------------
// A set kept packed in the array the GPU draws from (an index buffer): `width` ids per item (1 for
// a point, 2 for an arc), each item's slot in a map, so adding and removing are O(1) (a removed
// item's slot takes the last item) and only the slots changed since the last upload are sent.

class PackedSet {
  constructor(width, capacity) {
    this.width = width;
    this.data = new Uint32Array(width * Math.max(64, capacity));
    this.keys = new Float64Array(Math.max(64, capacity));
    this.slot = new Map(); // key -> slot
    this.count = 0;
    this.lo = Infinity; // the slots changed since the last upload
    this.hi = -1;
  }

  get size() {
    return this.count;
  }

  add(key, a, b) {
    if (this.slot.has(key)) return;
    if (this.count === this.keys.length) this.grow();
    const s = this.count++;
    this.slot.set(key, s);
    this.keys[s] = key;
    this.data[s * this.width] = a;
    if (this.width === 2) this.data[s * 2 + 1] = b;
    this.touch(s);
  }

  delete(key) {
    const s = this.slot.get(key);
    if (s === undefined) return;
    this.slot.delete(key);
    const last = --this.count;
    if (s === last) return;
    const w = this.width;
    this.data.copyWithin(s * w, last * w, last * w + w);
    this.keys[s] = this.keys[last];
    this.slot.set(this.keys[s], s);
    this.touch(s);
  }

  clear() {
    this.slot.clear();
    this.count = 0;
  }

  touch(s) {
    if (s < this.lo) this.lo = s;
    if (s > this.hi) this.hi = s;
  }

  grow() {
    const data = new Uint32Array(this.data.length * 2);
    data.set(this.data);
    const keys = new Float64Array(this.keys.length * 2);
    keys.set(this.keys);
    this.data = data;
    this.keys = keys;
  }

  /// The ids, sorted (for the test hook).
  sorted() {
    return Array.from(this.data.subarray(0, this.count)).sort((a, b) => a - b);
  }

  /// Makes `geometry` draw the set: its index is this array, of which only the changed slots are
  /// uploaded; a grown array replaces the index (the old buffer is freed with a dispose).
  upload(geometry) {
    let index = geometry.getIndex();
    if (!index || index.array !== this.data) {
      if (index) geometry.dispose();
      index = new THREE.BufferAttribute(this.data, 1);
      index.setUsage(THREE.DynamicDrawUsage);
      geometry.setIndex(index);
    } else if (this.hi >= this.lo && this.lo < this.count) {
      const w = this.width;
      index.clearUpdateRanges();
      index.addUpdateRange(this.lo * w, (Math.min(this.hi, this.count - 1) - this.lo + 1) * w);
      index.needsUpdate = true;
    }
    geometry.setDrawRange(0, this.count * this.width);
    this.lo = Infinity;
    this.hi = -1;
  }
}

// A bounded list of recent samples (ms) and their percentiles.
class Samples {
  constructor(limit = 1000) {
    this.limit = limit;
    this.values = [];
  }

  push(v) {
    this.values.push(v);
    if (this.values.length > this.limit) this.values.shift();
  }

  get length() {
    return this.values.length;
  }

  percentile(f) {
    return percentile(this.values, f);
  }
}

// ---------------------------------------------------------------------------------------------
// One silhouette stream over the WebSocket: at most one view in flight; the held set is updated
// from each delta exactly as the proto says (clear on resync, remove, add), in place in the
// buffers the GPU draws.

class SilhouetteStream {
  constructor(dataset, points, options, onChange) {
    this.options = options; // {method, threshold, arcs, boundary}
    this.onChange = onChange;
    this.points = points;
    this.ids = new PackedSet(1, Math.min(points, 1 << 16));
    this.arcs = new PackedSet(2, Math.min(4 * points, 1 << 16)); // key p·points + q
    this.applyMs = new Samples(); // the time to apply each delta to the held set
    this.seq = 0;
    this.inFlight = null; // {seq, eye, t}
    this.lastSent = null;
    this.answeredEye = null;
    this.answeredSeq = -1;
    this.size = 0;
    this.coalesced = 0;
    this.latencies = new Samples();
    this.closed = null; // {code, reason}
    this.error = null;
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    const url = `${scheme}//${location.host}/v1/datasets/${encodeURIComponent(dataset)}/silhouettes`;
    const protocols = ["ptsil.v1"];
    if (token) protocols.push(`bearer.${base64url(token)}`);
    this.ws = new WebSocket(url, protocols);
    this.ws.binaryType = "arraybuffer";
    this.ws.onopen = () => onChange(this);
    this.ws.onmessage = (e) => this.receive(e.data);
    this.ws.onclose = (e) => {
      this.closed = { code: e.code, reason: e.reason };
      this.inFlight = null;
      onChange(this);
    };
  }

  get open() {
    return this.ws.readyState === WebSocket.OPEN && !this.closed;
  }

  // Sends `eye` unless a view is in flight or the options and eye equal the last one sent.
  maybeSend(eye, options) {
    if (!this.open || this.inFlight) return false;
    const same = this.lastSent && this.lastSent.eye.every((v, i) => v === eye[i]) &&
        this.lastSent.options === options;
    if (same) return false;
    this.seq += 1;
    const view = create(ViewRequestSchema, {
      seq: BigInt(this.seq),
      eye: { x: eye[0], y: eye[1], z: eye[2] },
      method: options.method,
      arcs: options.arcs,
      boundary: options.boundary,
    });
    if (options.method === Method.THRESHOLD) view.threshold = options.threshold;
    this.inFlight = { seq: this.seq, eye: eye.slice(), t: performance.now() };
    this.lastSent = { eye: eye.slice(), options };
    this.ws.send(toBinary(ViewRequestSchema, view));
    return true;
  }

  receive(data) {
    const t0 = performance.now();
    const d = fromBinary(SilhouetteDeltaSchema, new Uint8Array(data));
    if (d.resync) {
      this.ids.clear();
      this.arcs.clear();
    }
    for (const id of d.removed) this.ids.delete(id);
    for (const id of d.added) this.ids.add(id, id);
    const n = this.points;
    for (let i = 0; i + 1 < d.arcsRemoved.length; i += 2) {
      this.arcs.delete(d.arcsRemoved[i] * n + d.arcsRemoved[i + 1]);
    }
    for (let i = 0; i + 1 < d.arcsAdded.length; i += 2) {
      const p = d.arcsAdded[i], q = d.arcsAdded[i + 1];
      this.arcs.add(p * n + q, p, q);
    }
    this.applyMs.push(performance.now() - t0);
    if (this.ids.size !== Number(d.size)) {
      this.error = `delta ${d.seq}: holds ${this.ids.size} ids, the server says ${d.size}`;
    }
    const now = performance.now();
    if (this.inFlight && BigInt(this.inFlight.seq) === d.seq) {
      this.latencies.push(now - this.inFlight.t);
      this.answeredEye = this.inFlight.eye;
      this.answeredSeq = this.inFlight.seq;
      this.inFlight = null;
    }
    this.size = Number(d.size);
    this.coalesced += d.coalesced;
    this.onChange(this);
  }

  close() {
    this.ws.onclose = null;
    this.ws.onmessage = null;
    this.ws.close(1000);
  }
}

function percentile(values, f) {
  if (values.length === 0) return NaN;
  const s = values.slice().sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.max(0, Math.ceil(f * s.length) - 1))];
}

// ---------------------------------------------------------------------------------------------
// Drawing: round splats sized in world units (about the point spacing), shaded by the unoriented
// normal, writing depth; then silhouette points and arcs in dark ink, depth-tested against the
// splats after a lift of a few spacings toward the eye (`lift`), so the parts of the silhouette
// behind the surface stay hidden while those on the rim, where the splats beside them lie a
// little nearer, are drawn. (polygonOffset does not apply to points and lines, hence the lift.)

const canvas = $("view");
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, powerPreference: "high-performance" });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setClearColor(0xf4f3ef, 1);
renderer.autoClear = false;
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = false; // the camera stops where the pointer leaves it
controls.screenSpacePanning = true;

// The colour `hex` as the shaders write it (they output it unconverted).
function rawColor(hex) {
  return new THREE.Color().setRGB(((hex >> 16) & 255) / 255, ((hex >> 8) & 255) / 255,
                                  (hex & 255) / 255, THREE.LinearSRGBColorSpace);
}

// The lift of the ink layers toward the eye, in point spacings.
const LIFT_SPACINGS = 3;

function splatMaterial(color, sizeFactor, shaded, ink) {
  return new THREE.ShaderMaterial({
    uniforms: {
      color: { value: rawColor(color) },
      size: { value: 1 },
      scale: { value: 1 },
      sizeFactor: { value: sizeFactor },
      lift: { value: 0 },
    },
    vertexShader: `
      uniform float size; uniform float scale; uniform float sizeFactor; uniform float lift;
      varying float vShade;
      void main() {
        vec4 mv = modelViewMatrix * vec4(position, 1.0);
        mv.xyz += normalize(-mv.xyz) * lift;
        gl_Position = projectionMatrix * mv;
        gl_PointSize = max(${ink ? "2.5" : "1.0"}, sizeFactor * size * scale / -mv.z);
        vec3 n = normalMatrix * normal;
        float len = length(n);
        vShade = ${shaded ? "len > 0.0 ? 0.55 + 0.45 * abs(dot(n / len, normalize(-mv.xyz))) : 0.8" : "1.0"};
      }`,
    fragmentShader: `
      uniform vec3 color;
      varying float vShade;
      void main() {
        vec2 c = gl_PointCoord * 2.0 - 1.0;
        if (dot(c, c) > 1.0) discard;
        gl_FragColor = vec4(color * vShade, 1.0);
      }`,
    depthWrite: !ink,
  });
}

// Consensus arcs: line segments in ink, lifted like the silhouette points.
function arcMaterial() {
  return new THREE.ShaderMaterial({
    uniforms: { lift: { value: 0 } },
    vertexShader: `
      uniform float lift;
      void main() {
        vec4 mv = modelViewMatrix * vec4(position, 1.0);
        mv.xyz += normalize(-mv.xyz) * lift;
        gl_Position = projectionMatrix * mv;
      }`,
    fragmentShader: `void main() { gl_FragColor = vec4(0.0, 0.0, 0.0, 1.0); }`,
    depthWrite: false,
  });
}

const layers = {}; // name -> THREE object (or objects per view)
let cloud = null; // {name, n, xyz, ..., center, radius, geometry}
const views = []; // per viewport: {method, stream, sil, arcs, caption}
let compare = false;
let statusText = "";
let frames = 0, fps = 0, fpsT0 = performance.now();
let drawn = 0; // frames drawn since the page loaded
const frameMs = new Samples(); // the page's own time per rendered frame: uploads and draw calls

function subset(geometry, ids, material) {
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", geometry.getAttribute("position"));
  g.setAttribute("normal", geometry.getAttribute("normal"));
  g.setIndex(new THREE.BufferAttribute(new Uint32Array(ids), 1));
  return new THREE.Points(g, material);
}

function disposeCloud() {
  for (const v of views) v.stream && v.stream.close();
  views.length = 0;
  for (const obj of Object.values(layers)) {
    scene.remove(obj);
    obj.geometry.dispose();
  }
  for (const k of Object.keys(layers)) delete layers[k];
  layoutCaptions();
}

function makeView(index, method) {
  // No index until the stream's set is uploaded (PackedSet.upload gives it one).
  const silGeometry = new THREE.BufferGeometry();
  silGeometry.setAttribute("position", cloud.geometry.getAttribute("position"));
  silGeometry.setAttribute("normal", cloud.geometry.getAttribute("normal"));
  silGeometry.setDrawRange(0, 0);
  const sil = new THREE.Points(silGeometry, splatMaterial(0x111111, 1.6, false, true));
  sil.renderOrder = 2;
  const lineGeometry = new THREE.BufferGeometry();
  lineGeometry.setAttribute("position", cloud.geometry.getAttribute("position"));
  lineGeometry.setDrawRange(0, 0);
  const arcs = new THREE.LineSegments(lineGeometry, arcMaterial());
  arcs.renderOrder = 3;
  scene.add(sil, arcs);
  layers[`sil${index}`] = sil;
  layers[`arcs${index}`] = arcs;
  const view = { method, sil, arcs, stream: null, dirty: true, options: null };
  view.options = viewOptions(view);
  view.stream = new SilhouetteStream(cloud.name, cloud.n, view.options, () => {
    view.dirty = true;
    overlayDue = true;
  });
  views.push(view);
  layoutCaptions();
  return view;
}

// A view's stream options from the controls; a new object only when they changed, so a frame
// compares them by identity.
function viewOptions(view) {
  const o = {
    method: view.method,
    threshold: Math.min(0.99, Math.max(0.01, parseFloat($("threshold").value) || 0.1)),
    arcs: $("layer-arcs").checked,
    boundary: parseInt($("boundary").value, 10) || Boundary.NONE,
  };
  const old = view.options;
  const same = old && Object.keys(o).every((k) => o[k] === old[k]);
  return same ? old : o;
}

function refreshOptions() {
  for (const v of views) v.options = viewOptions(v);
}

// Uploads the slots of a view's index buffers that its stream's deltas changed.
function refreshView(view) {
  if (!view.dirty) return;
  view.dirty = false;
  view.stream.ids.upload(view.sil.geometry);
  view.stream.arcs.upload(view.arcs.geometry);
}

async function openDataset(name) {
  disposeCloud();
  statusText = `loading ${name}...`;
  const p = await loadPoints(name);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.BufferAttribute(p.xyz, 3));
  geometry.setAttribute("normal", new THREE.BufferAttribute(p.normal, 3));
  geometry.computeBoundingSphere();
  const sphere = geometry.boundingSphere;
  cloud = { name, ...p, geometry, center: sphere.center.clone(), radius: sphere.radius || 1 };
  // Splat size: about the mean spacing of n samples over the bounding sphere's surface.
  cloud.spacing = Math.sqrt((4 * Math.PI * cloud.radius * cloud.radius) / Math.max(1, p.n)) * 0.9;
  const boundary = [], features = [];
  for (let i = 0; i < p.n; ++i) {
    if (p.flags[i] & FLAG_BOUNDARY) boundary.push(i);
    if ((p.flags[i] & FLAG_MULTI) || p.feature[i] >= FEATURE_WEIGHT) features.push(i);
  }
  layers.points = new THREE.Points(geometry, splatMaterial(0xb9bcc2, 1.25, true, false));
  layers.boundary = subset(geometry, boundary, splatMaterial(0x1769d6, 1.5, true, false));
  layers.features = subset(geometry, features, splatMaterial(0xe07800, 1.5, true, false));
  layers.boundary.renderOrder = 1;
  layers.features.renderOrder = 1;
  scene.add(layers.points, layers.boundary, layers.features);
  camera.near = cloud.radius / 200;
  camera.far = cloud.radius * 200;
  controls.target.copy(cloud.center);
  const dir = new THREE.Vector3(1, -1.4, 0.8).normalize();
  camera.position.copy(cloud.center).addScaledVector(dir, cloud.radius * 2.6);
  camera.updateProjectionMatrix();
  controls.update();
  makeView(0, Method.SGS);
  if (compare) makeView(1, Method.THRESHOLD);
  applyLayers();
  statusText = "";
  const url = new URL(location.href);
  url.searchParams.set("dataset", name);
  history.replaceState(null, "", url);
}

function applyLayers() {
  needsRender = true;
  if (!cloud) return;
  layers.points.visible = $("layer-points").checked;
  layers.boundary.visible = $("layer-boundary").checked;
  layers.features.visible = $("layer-features").checked;
  for (const v of views) {
    v.sil.visible = $("layer-silhouette").checked;
    v.arcs.visible = $("layer-arcs").checked;
  }
}

function setCompare(on) {
  compare = on;
  $("compare").checked = on;
  if (!cloud) return;
  if (on && views.length === 1) makeView(1, Method.THRESHOLD);
  if (!on && views.length === 2) {
    const v = views.pop();
    v.stream.close();
    scene.remove(v.sil, v.arcs);
    v.sil.geometry.dispose();
    v.arcs.geometry.dispose();
    delete layers.sil1;
    delete layers.arcs1;
  }
  layoutCaptions();
  applyLayers();
}

function resize() {
  needsRender = true;
  const w = window.innerWidth, h = window.innerHeight;
  renderer.setSize(w, h, false);
  canvas.style.width = `${w}px`;
  canvas.style.height = `${h}px`;
  layoutCaptions();
}

// The captions above each viewport; laid out when the views, the window or the threshold
// change, never per frame (reading the bar's height forces a layout).
function layoutCaptions() {
  const top = `${$("bar").offsetHeight + 6}px`;
  for (let i = 0; i < 2; ++i) {
    const caption = $(`caption${i}`);
    const v = views[i];
    caption.style.display = v ? "block" : "none";
    if (!v) continue;
    caption.style.left = `${viewport(i).x + 10}px`;
    caption.style.top = top;
    caption.textContent = v.method === Method.SGS
        ? "SGS (paper §3)" : `normal thresholding, t = ${v.options.threshold}`;
  }
}

function viewport(index) {
  const w = window.innerWidth, h = window.innerHeight;
  const count = views.length || 1;
  const vw = Math.floor(w / count);
  return { x: index * vw, y: 0, w: vw, h };
}

function eye() {
  return [camera.position.x, camera.position.y, camera.position.z];
}

// Renders only when something changed (the camera, a delta, a layer, the window); `fps` counts
// the frames rendered over the last second.
let needsRender = true;
let spin = null; // the test hook's orbit, stepped each frame
const requestRender = () => {
  needsRender = true;
};
controls.addEventListener("change", requestRender);

// One frame: send the view if the camera moved, upload what deltas changed, and draw only if
// something changed. Its own CPU time (uploads and draw calls, not the GPU's work) goes to
// frameMs.
function frame() {
  requestAnimationFrame(frame);
  const now = performance.now();
  if (now - fpsT0 >= 1000) {
    fps = (frames * 1000) / (now - fpsT0);
    frames = 0;
    fpsT0 = now;
    overlayDue = true;
  }
  if (spin) spin.step(now);
  if (!cloud) {
    if (needsRender) {
      needsRender = false;
      renderer.setViewport(0, 0, window.innerWidth, window.innerHeight);
      renderer.setScissorTest(false);
      renderer.clear();
    }
    if (overlayDue) overlay();
    return;
  }
  const t0 = performance.now();
  const e = eye();
  for (const v of views) {
    v.stream.maybeSend(e, v.options);
    if (v.dirty) needsRender = true;
    refreshView(v);
  }
  if (needsRender) {
    needsRender = false;
    frames += 1;
    drawn += 1;
    draw();
    frameMs.push(performance.now() - t0);
  }
  if (overlayDue) overlay();
}

function draw() {
  renderer.setViewport(0, 0, window.innerWidth, window.innerHeight);
  renderer.setScissorTest(false);
  renderer.clear();
  const scale = (window.innerHeight * 0.5) / Math.tan((camera.fov * Math.PI) / 360);
  for (const obj of Object.values(layers)) {
    const u = obj.material.uniforms;
    if (u.size) {
      u.size.value = cloud.spacing;
      u.scale.value = scale * renderer.getPixelRatio();
    }
    if (obj.renderOrder >= 2) u.lift.value = LIFT_SPACINGS * cloud.spacing;
  }
  const silhouettes = $("layer-silhouette").checked, arcs = $("layer-arcs").checked;
  renderer.setScissorTest(true);
  views.forEach((v, i) => {
    const r = viewport(i);
    camera.aspect = r.w / r.h;
    camera.updateProjectionMatrix();
    renderer.setViewport(r.x, r.y, r.w, r.h);
    renderer.setScissor(r.x, r.y, r.w, r.h);
    for (const other of views) {
      other.sil.visible = other === v && silhouettes;
      other.arcs.visible = other === v && arcs;
    }
    renderer.render(scene, camera);
  });
}

// The overlay's text, at most every 250 ms (and when a stream changes state): its layout is the
// page's, not the canvas's, and need not follow each frame.
let overlayDue = true;
let overlayText = "";
setInterval(() => {
  overlayDue = true;
}, 250);

function overlay() {
  overlayDue = false;
  const lines = [`fps ${fps > 0 ? fps.toFixed(1) : "- (idle)"}`];
  for (const v of views) {
    const s = v.stream;
    const name = v.method === Method.SGS ? "SGS" : "threshold";
    lines.push(`${name.padEnd(9)} size ${String(s.size).padStart(6)}  arcs ${String(s.arcs.size).padStart(6)}  ` +
               `latency p50 ${s.latencies.percentile(0.5).toFixed(1)} p99 ` +
               `${s.latencies.percentile(0.99).toFixed(1)} ms  coalesced ${s.coalesced}`);
    if (s.closed && s.closed.code !== 1000) {
      lines.push(`${name} stream closed ${s.closed.code}: ${s.closed.reason}`);
    }
    if (s.error) lines.push(s.error);
  }
  if (statusText) lines.push(statusText);
  const text = lines.join("\n");
  if (text !== overlayText) {
    overlayText = text;
    $("overlay").textContent = text;
  }
}

// ---------------------------------------------------------------------------------------------
// The dataset picker: READY datasets open; one still preprocessing shows its progress until READY.

let datasets = [];
let waiting = null; // the name whose READY we wait for

async function refreshDatasets() {
  try {
    datasets = await listDatasets();
    $("status").textContent = "";
  } catch (e) {
    $("status").textContent = e.message;
    return;
  }
  const select = $("dataset");
  const current = select.value;
  const signature = datasets.map((d) => `${d.name}:${d.state}:${d.progress}`).join(",");
  const changed = signature !== select.dataset.signature;
  select.dataset.signature = signature;
  if (changed) select.textContent = "";
  for (const d of changed ? datasets : []) {
    const o = document.createElement("option");
    o.value = d.name;
    const state = DatasetState[d.state].replace("DATASET_STATE_", "");
    o.textContent = d.state === DatasetState.READY
        ? `${d.name} (${d.stats ? Number(d.stats.points) : 0} points)`
        : `${d.name} (${state} ${Math.round(100 * d.progress)}%)`;
    select.appendChild(o);
  }
  if (current && datasets.some((d) => d.name === current)) select.value = current;
  if (waiting) {
    const d = datasets.find((x) => x.name === waiting);
    $("progress").style.display = d && d.state !== DatasetState.READY ? "inline" : "none";
    if (d) $("progress").value = d.progress;
    if (d && d.state === DatasetState.READY) {
      const name = waiting;
      waiting = null;
      await openDataset(name);
    } else if (!d || d.state === DatasetState.FAILED) {
      $("status").textContent = d ? `${waiting} FAILED: ${d.failureReason}` : `${waiting} is gone`;
      waiting = null;
    }
  }
}

async function choose(name) {
  $("dataset").value = name;
  const d = datasets.find((x) => x.name === name);
  if (!d) return;
  if (d.state === DatasetState.READY) {
    waiting = null;
    $("progress").style.display = "none";
    await openDataset(name);
  } else {
    disposeCloud();
    cloud = null;
    waiting = name;
    $("progress").style.display = "inline";
    $("progress").value = d.progress;
    statusText = `${name} is ${DatasetState[d.state].replace("DATASET_STATE_", "")}`;
  }
}

$("dataset").addEventListener("change", (e) => choose(e.target.value).catch(showError));
for (const name of ["points", "silhouette", "arcs", "boundary", "features"]) {
  $(`layer-${name}`).addEventListener("change", applyLayers);
}
$("compare").addEventListener("change", (e) => setCompare(e.target.checked));
for (const id of ["layer-arcs", "threshold", "boundary"]) {
  $(id).addEventListener("change", () => {
    refreshOptions();
    layoutCaptions();
  });
}
$("token-use").addEventListener("click", () => {
  token = $("token").value.trim();
  sessionStorage.setItem("ptsil_token", token);
  start().catch(showError);
});
window.addEventListener("resize", resize);

function showError(e) {
  $("status").textContent = e.message || String(e);
}

async function start() {
  await refreshDatasets();
  const wanted = new URL(location.href).searchParams.get("dataset");
  const pick = datasets.find((d) => d.name === wanted) ||
               datasets.find((d) => d.name === "demo") || datasets[0];
  if (pick) await choose(pick.name);
}

// ---------------------------------------------------------------------------------------------
// The test hook.

window.ptsilViewer = {
  /// What the page holds: the dataset, the camera eye, and per stream the method, the eye and
  /// seq of the last answered view, its sorted ids, arc count, whether a view is in flight, and
  /// how it closed; plus fps and latency percentiles.
  state() {
    return {
      dataset: cloud ? cloud.name : null,
      points: cloud ? cloud.n : 0,
      eye: eye(),
      fps,
      drawn,
      frameMsP50: frameMs.percentile(0.5),
      frameMsP99: frameMs.percentile(0.99),
      streams: views.map((v) => ({
        method: v.method === Method.SGS ? "sgs" : "threshold",
        open: v.stream.open,
        inFlight: !!v.stream.inFlight,
        answeredEye: v.stream.answeredEye,
        answeredSeq: v.stream.answeredSeq,
        ids: v.stream.ids.sorted(),
        arcs: v.stream.arcs.size,
        size: v.stream.size,
        coalesced: v.stream.coalesced,
        latencyP50: v.stream.latencies.percentile(0.5),
        latencyP99: v.stream.latencies.percentile(0.99),
        latencies: v.stream.latencies.length,
        applyMsP50: v.stream.applyMs.percentile(0.5),
        applyMsP99: v.stream.applyMs.percentile(0.99),
        closed: v.stream.closed,
        error: v.stream.error,
      })),
    };
  },
  /// Orbits the camera about the vertical through the target by `degrees` per frame for
  /// `seconds`, as fast as the page draws; resolves to {frames, seconds, fps} and the page's
  /// own time per frame (frameMsP50, frameMsP99) over those frames.
  spin(seconds, degrees = 0.5) {
    return new Promise((resolve) => {
      frameMs.values.length = 0;
      const t0 = performance.now();
      let count = 0;
      spin = {
        step(now) {
          if (now - t0 >= seconds * 1000) {
            spin = null;
            const own = new Samples();
            own.values = frameMs.values.slice();
            resolve({ frames: count, seconds: (now - t0) / 1000, fps: (count * 1000) / (now - t0),
                      frameMsP50: own.percentile(0.5), frameMsP99: own.percentile(0.99) });
            return;
          }
          const a = (degrees * Math.PI) / 180, t = controls.target, p = camera.position;
          const x = p.x - t.x, y = p.y - t.y;
          p.x = t.x + x * Math.cos(a) - y * Math.sin(a);
          p.y = t.y + x * Math.sin(a) + y * Math.cos(a);
          camera.lookAt(t);
          controls.update();
          needsRender = true;
          count += 1;
        },
      };
    });
  },
  /// Where a frame's time goes: draws `count` frames back to back, each followed by a one-pixel
  /// readPixels (which waits until the GL has drawn the frame: gl.finish() does not, in
  /// Chromium), and returns the median ms of the draw calls (the page's CPU) and of the wait (the
  /// GL's rasterisation), with the splats on and off.
  profile(count = 20) {
    const gl = renderer.getContext();
    const pixel = new Uint8Array(4);
    const run = () => {
      const submit = [], wait = [];
      for (let i = 0; i < count; ++i) {
        const t0 = performance.now();
        draw();
        const t1 = performance.now();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
        submit.push(t1 - t0);
        wait.push(performance.now() - t1);
      }
      return { drawMs: percentile(submit, 0.5), glMs: percentile(wait, 0.5) };
    };
    const withSplats = run();
    const shown = layers.points.visible;
    layers.points.visible = false;
    const withoutSplats = run();
    layers.points.visible = shown;
    needsRender = true;
    return { withSplats, withoutSplats };
  },
  /// True when every stream has answered the camera's current eye.
  settled() {
    const e = eye();
    return cloud !== null && views.length > 0 && views.every((v) =>
        v.stream.open && !v.stream.inFlight && v.stream.answeredEye &&
        v.stream.answeredEye.every((x, i) => x === e[i]));
  },
  /// CSS-pixel positions of points `ids` in viewport `index` (0: SGS).
  project(ids, index = 0) {
    const r = viewport(index);
    camera.aspect = r.w / r.h;
    camera.updateProjectionMatrix();
    const v = new THREE.Vector3();
    return ids.map((id) => {
      v.set(cloud.xyz[3 * id], cloud.xyz[3 * id + 1], cloud.xyz[3 * id + 2]).project(camera);
      return [r.x + ((v.x + 1) / 2) * r.w, ((1 - v.y) / 2) * r.h];
    });
  },
  /// The WebGL context: its version and renderer (e.g. ANGLE on SwiftShader).
  gl() {
    const gl = renderer.getContext();
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    return {
      version: gl.getParameter(gl.VERSION),
      renderer: gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER),
    };
  },
  setCompare,
  choose,
  refreshDatasets,
};

resize();
requestAnimationFrame(frame);
setInterval(() => refreshDatasets().catch(showError), 1000);
start().catch(showError);
