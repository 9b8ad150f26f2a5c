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
    this.record = null; // the test hook's orbit: each answered view's eye and ids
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
      if (this.record) this.record.push({ eye: this.answeredEye, ids: this.ids.data.slice(0, this.ids.size) });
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

// A splat's colour, world size (sizeFactor × size), pixels per unit of size at unit depth
// (scale) and lift toward the eye.
function splatUniforms(color, sizeFactor) {
  return {
    color: { value: rawColor(color) },
    size: { value: 1 },
    scale: { value: 1 },
    sizeFactor: { value: sizeFactor },
    lift: { value: 0 },
  };
}

function splatMaterial(color, sizeFactor, shaded, ink) {
  return new THREE.ShaderMaterial({
    uniforms: splatUniforms(color, sizeFactor),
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

// While the camera moves, a coarse subset stands in for the base splats, drawn at a bounded
// resolution. Without a GPU, WebGL runs on SwiftShader (the CPU), which pays about a microsecond
// per point drawn whatever its size, plus its fragments: the 10^5 splats take 100-200 ms a
// frame there (see the README's "Web viewer"). `coarseOrder` orders the points so that every
// prefix is spread evenly over the surface; a moving frame draws the prefix that puts about
// MOTION_SPLATS of them in the view, as discs sized to cover the surface at the prefix's
// spacing, into a drawing buffer of at most MOTION_PIXELS pixels that the compositor scales up;
// REST_MS after the camera stopped, the full set is drawn once at the device's resolution.
// Where a full frame is fast (a GPU), every frame draws the full set (motionBudget below).
const MOTION_SPLATS = 1500;
const MOTION_PIXELS = 60000; // the drawing buffer's pixels while the camera moves
const REST_MS = 150;
const COARSE_COVER = 1.3; // coarse disc size over the base splats' at the prefix's mean spacing
const COARSE_MAX_PX = 64; // bounds the fragments of a point close to the eye

// A permutation of 0 … n−1 whose every prefix is spread evenly: level 0 holds one point per
// cell of a grid a quarter of the bounding box wide, each next level one point per cell of a
// grid twice as fine that no earlier point occupies, down to cells of `finest`; the points of a
// level (and the rest, last) in a fixed pseudo-random order.
function coarseOrder(xyz, n, lo, extent, finest) {
  let seed = 0x2545f491;
  const random = () => {
    seed = (seed + 0x6d2b79f5) | 0;
    let t = Math.imul(seed ^ (seed >>> 15), 1 | seed);
    t = (t + Math.imul(t ^ (t >>> 7), 61 | t)) ^ t;
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
  const shuffled = new Uint32Array(n);
  for (let i = 0; i < n; ++i) shuffled[i] = i;
  for (let i = n - 1; i > 0; --i) {
    const j = Math.floor(random() * (i + 1));
    const t = shuffled[i];
    shuffled[i] = shuffled[j];
    shuffled[j] = t;
  }
  const order = new Uint32Array(n);
  const taken = new Uint8Array(n);
  let count = 0;
  for (let cell = extent / 4; cell >= finest && count < n; cell /= 2) {
    const cells = new Set();
    const key = (i) => Math.floor((xyz[3 * i] - lo.x) / cell) +
        4096 * (Math.floor((xyz[3 * i + 1] - lo.y) / cell) +
                4096 * Math.floor((xyz[3 * i + 2] - lo.z) / cell));
    for (let k = 0; k < count; ++k) cells.add(key(order[k]));
    for (let k = 0; k < n; ++k) {
      const i = shuffled[k];
      if (taken[i]) continue;
      const c = key(i);
      if (cells.has(c)) continue;
      cells.add(c);
      taken[i] = 1;
      order[count++] = i;
    }
  }
  for (let k = 0; k < n; ++k) if (!taken[shuffled[k]]) order[count++] = shuffled[k];
  return order;
}

// The coarse frames' splats: discs in the plane of each point's normal (an ellipse on screen,
// thin where the surface is seen edge-on, so a few large ones neither bulge past the rim nor
// pile up on slanted parts), each fragment at the depth of its disc, so the ink layers are
// depth-tested against the surface as in a full frame.
function discMaterial(color, sizeFactor) {
  return new THREE.ShaderMaterial({
    // maxSize: the largest sprite in pixels; depthA, depthB: NDC z = (depthA z + depthB) / -z.
    uniforms: { ...splatUniforms(color, sizeFactor), maxSize: { value: 1024 }, depthA: { value: 0 },
                depthB: { value: 0 } },
    vertexShader: `
      uniform float size; uniform float scale; uniform float sizeFactor; uniform float maxSize;
      varying float vShade; varying vec3 vNormal; varying float vRadius; varying float vZ;
      void main() {
        vec4 mv = modelViewMatrix * vec4(position, 1.0);
        gl_Position = projectionMatrix * mv;
        float px = sizeFactor * size * scale / -mv.z;
        gl_PointSize = clamp(px, 1.0, maxSize);
        vec3 v = normalize(-mv.xyz);
        vec3 n = normalMatrix * normal;
        float len = length(n);
        n = len > 0.0 ? n / len : v;
        if (dot(n, v) < 0.0) n = -n;
        vShade = len > 0.0 ? 0.55 + 0.45 * dot(n, v) : 0.8;
        vNormal = n;
        vRadius = 0.5 * sizeFactor * size * gl_PointSize / max(px, 1e-6);
        vZ = mv.z;
      }`,
    fragmentShader: `
      uniform vec3 color; uniform float depthA; uniform float depthB;
      varying float vShade; varying vec3 vNormal; varying float vRadius; varying float vZ;
      void main() {
        vec2 c = vec2(gl_PointCoord.x * 2.0 - 1.0, 1.0 - gl_PointCoord.y * 2.0);
        float dz = -dot(vNormal.xy, c) / max(vNormal.z, 0.25);
        if (dot(c, c) + dz * dz > 1.0) discard;
        float z = vZ + dz * vRadius;
        gl_FragDepth = 0.5 * (depthA * z + depthB) / -z + 0.5;
        gl_FragColor = vec4(color * vShade, 1.0);
      }`,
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
let coarseDrawn = 0; // points of the coarse subset in the last moving frame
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
  const box = new THREE.Box3().setFromBufferAttribute(geometry.getAttribute("position"));
  const extent = Math.max(1e-9, ...box.getSize(new THREE.Vector3()).toArray());
  const coarse = new THREE.BufferGeometry();
  coarse.setAttribute("position", geometry.getAttribute("position"));
  coarse.setAttribute("normal", geometry.getAttribute("normal"));
  coarse.setIndex(new THREE.BufferAttribute(coarseOrder(p.xyz, p.n, box.min, extent, cloud.spacing), 1));
  layers.coarse = new THREE.Points(coarse, discMaterial(0xb9bcc2, 1.25 * COARSE_COVER));
  layers.coarse.visible = false;
  layers.boundary = subset(geometry, boundary, splatMaterial(0x1769d6, 1.5, true, false));
  layers.features = subset(geometry, features, splatMaterial(0xe07800, 1.5, true, false));
  layers.boundary.renderOrder = 1;
  layers.features.renderOrder = 1;
  scene.add(layers.points, layers.coarse, layers.boundary, layers.features);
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
  cloud.fullFrameMs = timeFullFrame();
  statusText = "";
  const url = new URL(location.href);
  url.searchParams.set("dataset", name);
  history.replaceState(null, "", url);
}

function applyLayers() {
  needsRender = true;
  if (!cloud) return;
  layers.points.visible = $("layer-points").checked;
  layers.coarse.visible = false;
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
let motionSplats = null; // the test hook's base splats per moving frame (0: the full set)
let lastMove = -Infinity; // when the camera last moved
let coarseShown = false; // the last frame drawn stood in the coarse subset
let drawTimes = null; // the test hook's orbit: requestAnimationFrame times of drawn frames
const requestRender = () => {
  needsRender = true;
};
const cameraMoved = () => {
  needsRender = true;
  lastMove = performance.now();
};
controls.addEventListener("change", cameraMoved);

// One frame: send the view if the camera moved, upload what deltas changed, and draw only if
// something changed. Its own CPU time (uploads and draw calls, not the GPU's work) goes to
// frameMs.
function frame(time) {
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
  const moving = motionBudget() > 0 && now - lastMove < REST_MS;
  if (coarseShown && !moving) needsRender = true; // at rest: the full set, once
  if (needsRender) {
    needsRender = false;
    frames += 1;
    drawn += 1;
    draw(moving ? "coarse" : "full");
    coarseShown = moving;
    frameMs.push(performance.now() - t0);
    if (drawTimes) drawTimes.push(time);
  }
  if (overlayDue) overlay();
}

// Base splats per moving frame: MOTION_SPLATS where a full frame is slow (SLOW_FRAME_MS or more
// of the GL's time when the dataset opened), else 0 (the full set, e.g. on a GPU).
const SLOW_FRAME_MS = 8;
function motionBudget() {
  if (motionSplats !== null) return motionSplats;
  return cloud && cloud.fullFrameMs >= SLOW_FRAME_MS ? MOTION_SPLATS : 0;
}

// The GL's time for one full frame: drawn twice (the first compiles the shaders), the second
// timed up to a one-pixel readPixels, which returns once the GL has drawn it.
function timeFullFrame() {
  const gl = renderer.getContext();
  const pixel = new Uint8Array(4);
  draw("full");
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
  const t0 = performance.now();
  draw("full");
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
  return performance.now() - t0;
}

// The drawing buffer's pixels per CSS pixel: the device's, and while the camera moves at most
// MOTION_PIXELS in all (the compositor scales the canvas up).
function pixelRatio(moving) {
  const device = window.devicePixelRatio || 1;
  if (!moving) return device;
  return Math.min(device, Math.sqrt(MOTION_PIXELS / (window.innerWidth * window.innerHeight)));
}

// The number of points of the coarse prefix that puts about `budget` of them in the view: the
// prefix's first 1024 points, spread evenly, tell what fraction of it the view holds.
function coarseCount(budget) {
  const order = layers.coarse.geometry.getIndex().array;
  const sample = Math.min(1024, cloud.n);
  const m = new THREE.Matrix4().multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
  const e = m.elements, xyz = cloud.xyz;
  let inside = 0;
  for (let k = 0; k < sample; ++k) {
    const i = 3 * order[k], x = xyz[i], y = xyz[i + 1], z = xyz[i + 2];
    const w = e[3] * x + e[7] * y + e[11] * z + e[15];
    if (w <= 0) continue;
    const cx = (e[0] * x + e[4] * y + e[8] * z + e[12]) / w;
    const cy = (e[1] * x + e[5] * y + e[9] * z + e[13]) / w;
    if (Math.abs(cx) <= 1 && Math.abs(cy) <= 1) ++inside;
  }
  return Math.min(cloud.n, Math.round((budget * sample) / Math.max(1, inside)));
}

// One frame; `base`: how the base splats are drawn: "full", "coarse" (the coarse subset stands
// in for them) or "none"; `ratio`: the drawing buffer's pixels per CSS pixel.
function draw(base = "full", ratio = pixelRatio(base === "coarse")) {
  const coarse = base === "coarse";
  if (renderer.getPixelRatio() !== ratio) renderer.setPixelRatio(ratio);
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
    // The ink, and in a coarse frame the boundary and feature splats too (the discs beside a
    // crease reach over it), lifted toward the eye.
    if (obj.renderOrder >= 2 || (obj.renderOrder === 1 && u.lift)) {
      u.lift.value = obj.renderOrder >= 2 || coarse ? LIFT_SPACINGS * cloud.spacing : 0;
    }
  }
  const points = $("layer-points").checked;
  layers.points.visible = points && base === "full";
  layers.coarse.visible = points && coarse;
  if (coarse) {
    camera.updateMatrixWorld();
    const count = coarseCount(motionBudget() / Math.max(1, views.length));
    const u = layers.coarse.material.uniforms;
    u.size.value = cloud.spacing * Math.sqrt(cloud.n / Math.max(1, count));
    u.maxSize.value = COARSE_MAX_PX * ratio;
    u.depthA.value = camera.projectionMatrix.elements[10];
    u.depthB.value = camera.projectionMatrix.elements[14];
    layers.coarse.geometry.setDrawRange(0, count);
    coarseDrawn = count;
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

function settled() {
  const e = eye();
  return cloud !== null && views.length > 0 && views.every((v) =>
      v.stream.open && !v.stream.inFlight && v.stream.answeredEye &&
      v.stream.answeredEye.every((x, i) => x === e[i]));
}

// spin() and orbit(): {seconds} or {frames}, `degrees` per frame, `record` the answered views.
function orbit({ seconds = Infinity, frames = Infinity, degrees, record = false }) {
  return new Promise((resolve) => {
    frameMs.values.length = 0;
    drawTimes = [];
    if (record) for (const v of views) v.stream.record = [];
    const t0 = performance.now();
    let count = 0;
    const finish = (now) => {
      const own = new Samples();
      own.values = frameMs.values.slice();
      const rates = [];
      for (let i = 1; i < drawTimes.length; ++i) rates.push(1000 / (drawTimes[i] - drawTimes[i - 1]));
      const result = {
        frames: count, seconds: (now - t0) / 1000, fps: (count * 1000) / (now - t0),
        frameMsP50: own.percentile(0.5), frameMsP99: own.percentile(0.99),
        fpsMedian: percentile(rates, 0.5), fpsP10: percentile(rates, 0.1),
        fpsMean: rates.length ? (1000 * rates.length) / (drawTimes[drawTimes.length - 1] - drawTimes[0]) : NaN,
        coarsePoints: coarseDrawn,
      };
      drawTimes = null;
      if (!record) return resolve(result);
      const wait = () => {
        if (!settled()) return setTimeout(wait, 10);
        result.streams = views.map((v) => {
          const answered = v.stream.record.map((a) => ({ eye: a.eye, ids: Array.from(a.ids).sort((x, y) => x - y) }));
          v.stream.record = null;
          return { method: v.method === Method.SGS ? "sgs" : "threshold", views: answered };
        });
        resolve(result);
      };
      wait();
    };
    spin = {
      step(now) {
        if (count >= frames || now - t0 >= seconds * 1000) {
          spin = null;
          finish(now);
          return;
        }
        const a = (degrees * Math.PI) / 180, t = controls.target, p = camera.position;
        const x = p.x - t.x, y = p.y - t.y;
        p.x = t.x + x * Math.cos(a) - y * Math.sin(a);
        p.y = t.y + x * Math.sin(a) + y * Math.cos(a);
        camera.lookAt(t);
        controls.update();
        cameraMoved();
        count += 1;
      },
    };
  });
}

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
    return orbit({ seconds, degrees });
  },
  /// Orbits as spin() does for `frames` drawn frames, each moving the camera, then waits until
  /// every stream has answered the last eye; resolves to spin()'s figures and the frame rate from
  /// the requestAnimationFrame times of those frames (the median, 10th percentile and mean of
  /// 1000 / interval), the coarse points drawn in the last frame, and per stream each view
  /// answered during the orbit ({eye, ids}, ids sorted).
  orbit(frames, degrees = 0.5) {
    return orbit({ frames, degrees, record: true });
  },
  /// Base splats per moving frame: `count` (0: the full set in every frame; null: the page's
  /// choice). Returns {count, fullFrameMs}: the number in use and the full frame's GL time that
  /// chose it.
  motionSplats(count) {
    if (count !== undefined) motionSplats = count;
    return { count: motionBudget(), fullFrameMs: cloud ? cloud.fullFrameMs : NaN };
  },
  /// Where a frame's time goes: draws `count` frames back to back, each followed by a one-pixel
  /// readPixels (which waits until the GL has drawn the frame: gl.finish() does not, in
  /// Chromium), and returns the median ms of the draw calls (the page's CPU) and of the wait (the
  /// GL's rasterisation), with the full set of splats, with the coarse subset of a moving frame
  /// and without base splats.
  profile(count = 20) {
    const gl = renderer.getContext();
    const pixel = new Uint8Array(4);
    const run = (base) => {
      const submit = [], wait = [];
      for (let i = 0; i < count; ++i) {
        const t0 = performance.now();
        draw(base);
        const t1 = performance.now();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
        submit.push(t1 - t0);
        wait.push(performance.now() - t1);
      }
      return { drawMs: percentile(submit, 0.5), glMs: percentile(wait, 0.5) };
    };
    const withSplats = run("full");
    const coarse = run("coarse");
    coarse.points = coarseDrawn;
    const withoutSplats = run("none");
    needsRender = true;
    return { withSplats, coarse, withoutSplats };
  },
  /// True when every stream has answered the camera's current eye.
  settled,
  /// True when the camera rests and the last frame drawn it with the full set of splats.
  rested() {
    return cloud !== null && !coarseShown && !needsRender;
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
  /// For measuring tools (test/frame_factors.mjs): three.js, the renderer, camera, layers, the
  /// open cloud and draw(base, ratio) with base "full", "coarse" or "none".
  internals() {
    return { THREE, renderer, camera, layers, cloud, draw };
  },
  setCompare,
  choose,
  refreshDatasets,
};

resize();
requestAnimationFrame(frame);
setInterval(() => refreshDatasets().catch(showError), 1000);
start().catch(showError);
