// Drives the viewer in Debian's headless Chromium (playwright-core, no browser download) against
// a running ptsil-server, and writes what the page held to --out for the C++ test
// (tests/browser/viewer_browser_test.cc) to check against GetSilhouette:
//   view METHOD ex ey ez id id ...      after each scripted orbit step, once the page settled
//   screenshot HITS SAMPLED DARK_FRACTION   visible silhouette points with ink within 2 px
//   occluded CLEAN TESTED VISIBLE HIDDEN GRAZING   hidden ones with no ink at their pixel
//   idle FRAMES DRAWN                   frames drawn in a second without input, and before it
//   close CASE CODE REASON              the WebSocket's error cases
//   measure KEY VALUE                   fps while orbiting, the page's own time per frame and
//                                       per delta, where a frame's time goes, delta latency
//   orbit METHOD ex ey ez id id ...     each view answered during the measured orbit (--orbit
//                                       frames, the page's own choice of splats)
//   progress STATE VALUE SHOWN          the picker's bar for --slow, each change, then
//   opened DATASET ex ey ez id id ...   the set the page held once it opened it
// node browser_test.mjs --url URL --out FILE --client BIN --grpc HOST:PORT [--views 32]
//   [--screenshot FILE.png] [--delete DATASET] [--measure-seconds 5]
//   [--slow DATASET --gate FILE]   pick DATASET while PREPROCESSING (held by the server until FILE
//                                  exists), then create FILE and follow the bar until it opens
//   [--orbit FRAMES]               the measured orbit's frames (default 150)
//   [--gl "FLAG ..."]              Chromium's GL flags (default: SwiftShader's WebGL, software
//                                  compositing)
// PTSIL_DEBUG=1 prints each hidden silhouette point found with ink at its pixel.
import { execFileSync } from "node:child_process";
import { mkdtempSync, readFileSync, rmSync, writeFileSync, appendFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";
import { PNG } from "pngjs";

const args = process.argv.slice(2);
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 && i + 1 < args.length ? args[i + 1] : fallback;
};
const url = option("--url");
const out = option("--out");
const clientBin = option("--client");
const grpc = option("--grpc");
const viewCount = parseInt(option("--views", "32"), 10);
const screenshot = option("--screenshot", join(tmpdir(), "ptsil-viewer.png"));
const deleted = option("--delete", "");
const measureSeconds = parseFloat(option("--measure-seconds", "5"));
const slow = option("--slow", "");
const gate = option("--gate", "");
const orbitFrames = parseInt(option("--orbit", "150"), 10);
// WebGL without a GPU as Chromium falls back to it: WebGL on SwiftShader (ANGLE), the page
// composited in software. (Compositing on SwiftShader too, --use-gl=angle --use-angle=swiftshader
// --ignore-gpu-blocklist, costs the GPU process 15-20 ms of CPU per frame against 3-5 ms: see
// the README.)
const glFlags = option("--gl", "--use-angle=swiftshader-webgl --enable-unsafe-swiftshader")
    .split(" ").filter((f) => f);
writeFileSync(out, "");
const emit = (line) => appendFileSync(out, line + "\n");

// GET /v1/datasets/NAME/points (layout in the README): the xyz and normal of every point.
async function fetchPoints(href) {
  const buf = await (await fetch(href)).arrayBuffer();
  const n = new DataView(buf).getUint32(8, true);
  return { n, xyz: new Float32Array(buf, 16, 3 * n), normal: new Float32Array(buf, 16 + 12 * n, 3 * n) };
}

// The median distance to the nearest other point over 200 points spread over the ids.
function medianSpacing(cloud) {
  const { n, xyz } = cloud;
  const d = [];
  for (let s = 0; s < 200; ++s) {
    const i = Math.floor((s * n) / 200);
    let best = Infinity;
    for (let j = 0; j < n; ++j) {
      if (j === i) continue;
      const dx = xyz[3 * j] - xyz[3 * i], dy = xyz[3 * j + 1] - xyz[3 * i + 1];
      const dz = xyz[3 * j + 2] - xyz[3 * i + 2];
      best = Math.min(best, dx * dx + dy * dy + dz * dz);
    }
    d.push(Math.sqrt(best));
  }
  return d.sort((a, b) => a - b)[100];
}

// "hidden", "visible" or "grazing" (see above): point `id` seen from `eye`.
function occlusion(cloud, eye, id, spacing) {
  const { n, xyz, normal } = cloud;
  const dx = xyz[3 * id] - eye[0], dy = xyz[3 * id + 1] - eye[1], dz = xyz[3 * id + 2] - eye[2];
  const len = Math.hypot(dx, dy, dz), ux = dx / len, uy = dy / len, uz = dz / len;
  const before = len - 10 * spacing;
  let near = 0, close = 0;
  for (let j = 0; j < n; ++j) {
    const qx = xyz[3 * j] - eye[0], qy = xyz[3 * j + 1] - eye[1], qz = xyz[3 * j + 2] - eye[2];
    const t = qx * ux + qy * uy + qz * uz;
    if (t <= 0 || t >= before) continue;
    const r2 = qx * qx + qy * qy + qz * qz - t * t;
    const across = Math.abs(normal[3 * j] * ux + normal[3 * j + 1] * uy + normal[3 * j + 2] * uz);
    if (r2 < spacing * spacing && across >= 0.3) ++near;
    if (r2 < 2.25 * spacing * spacing) ++close;
  }
  return near >= 3 ? "hidden" : close === 0 ? "visible" : "grazing";
}

const profile = mkdtempSync(join(tmpdir(), "ptsil-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.PTSIL_CHROMIUM || "/usr/bin/chromium",
  headless: true,
  viewport: { width: 900, height: 600 },
  args: [
    "--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    ...glFlags,
  ],
});
const deadline = setTimeout(() => {
  console.error("browser_test: over the time limit");
  process.exit(3);
}, 220000);

try {
  const page = context.pages()[0] || (await context.newPage());
  page.on("console", (m) => console.log(`page: ${m.text()}`));
  page.on("pageerror", (e) => console.log(`page error: ${e.message}`));
  await page.goto(`${url}?dataset=demo`);
  const settled = () => page.waitForFunction(() => window.ptsilViewer && window.ptsilViewer.settled(),
                                             null, { timeout: 20000, polling: 20 });
  await settled();
  const box = await page.locator("#view").boundingBox();
  const cx = box.x + box.width / 2, cy = box.y + box.height / 2;

  // A scripted orbit: real pointer drags on the canvas; after each the page must hold the
  // silhouette at the camera's eye. The last third runs SGS and thresholding side by side.
  for (let i = 0; i < viewCount; ++i) {
    if (i === Math.floor((2 * viewCount) / 3)) {
      await page.locator("#compare").check();
    }
    const dx = 28, dy = i % 8 < 4 ? 9 : -9;
    await page.mouse.move(cx, cy);
    await page.mouse.down();
    await page.mouse.move(cx + dx / 2, cy + dy / 2);
    await page.mouse.move(cx + dx, cy + dy);
    await page.mouse.up();
    await settled();
    const s = await page.evaluate(() => window.ptsilViewer.state());
    for (const st of s.streams) {
      if (st.error) throw new Error(`stream ${st.method}: ${st.error}`);
      emit(`view ${st.method} ${st.answeredEye.join(" ")} ${st.ids.join(" ")}`);
    }
  }

  // The silhouette is drawn: dark pixels near the projected silhouette points of the SGS view.
  await page.locator("#compare").uncheck();
  await settled();
  await page.evaluate(() => {
    for (const id of ["bar", "overlay", "caption0", "caption1"]) {
      document.getElementById(id).style.visibility = "hidden";
    }
  });
  await page.waitForTimeout(100);
  await page.waitForFunction(() => window.ptsilViewer.rested(), null, { timeout: 20000, polling: 20 });
  const state = await page.evaluate(() => window.ptsilViewer.state());
  const ids = state.streams[0].ids;
  const projected = await page.evaluate((s) => window.ptsilViewer.project(s), ids);
  await page.screenshot({ path: screenshot });
  await page.evaluate(() => {
    for (const id of ["bar", "overlay", "caption0", "caption1"]) {
      document.getElementById(id).style.visibility = "visible";
    }
  });
  const png = PNG.sync.read(readFileSync(screenshot));
  const dark = (x, y) => {
    if (x < 0 || y < 0 || x >= png.width || y >= png.height) return false;
    const o = 4 * (y * png.width + x);
    return png.data[o] < 90 && png.data[o + 1] < 90 && png.data[o + 2] < 90;
  };
  const inkWithin = (px, py, r) => {
    const x = Math.round(px), y = Math.round(py);
    for (let oy = -r; oy <= r; ++oy) {
      for (let ox = -r; ox <= r; ++ox) if (dark(x + ox, y + oy)) return true;
    }
    return false;
  };
  const onPicture = ([px, py]) => px >= 3 && py >= 3 && px < png.width - 3 && py < png.height - 3;

  // Which silhouette points the surface hides, from the geometry alone (the points and normals as
  // the server serves them, the eye the page answered): a point is hidden when the segment from
  // the eye to it crosses the surface more than 10 spacings before it, i.e. at least 3 points of
  // the cloud lie within one spacing of the segment there with their normals at least 0.3 along
  // it (not a face seen edge-on beside the ray); visible when no point lies within 1.5 spacings
  // there; the others (grazing rims) are left out.
  const cloud = await fetchPoints(new URL("v1/datasets/demo/points", url).href);
  const spacing = medianSpacing(cloud);
  const eyeAt = state.streams[0].answeredEye;
  const kind = ids.map((id) => occlusion(cloud, eyeAt, id, spacing));
  let hits = 0, inside = 0;
  ids.forEach((id, k) => {
    if (kind[k] !== "visible" || !onPicture(projected[k])) return;
    ++inside;
    hits += inkWithin(projected[k][0], projected[k][1], 2);
  });
  // A hidden point leaves no ink at its pixel (nor the 8 around it), where no silhouette point
  // that is not hidden lies within 6 px (its ink may be there, rightly).
  const shown = projected.filter((_, k) => kind[k] !== "hidden");
  let clean = 0, tested = 0;
  ids.forEach((id, k) => {
    if (kind[k] !== "hidden" || !onPicture(projected[k])) return;
    const [px, py] = projected[k];
    if (shown.some(([qx, qy]) => (qx - px) ** 2 + (qy - py) ** 2 < 36)) return;
    ++tested;
    const ok = !inkWithin(px, py, 1);
    clean += ok;
    if (!ok && process.env.PTSIL_DEBUG) {
      const o = 4 * (Math.round(py) * png.width + Math.round(px));
      const dmin = Math.min(...shown.map(([qx, qy]) => Math.hypot(qx - px, qy - py)));
      console.log(`ink at hidden ${id}: ${px.toFixed(1)} ${py.toFixed(1)} rgb ${png.data[o]} ${png.data[o + 1]} ${png.data[o + 2]} nearest shown ${dmin.toFixed(1)} px`);
    }
  });
  let darkCount = 0;
  for (let y = 0; y < png.height; ++y) for (let x = 0; x < png.width; ++x) darkCount += dark(x, y);
  emit(`screenshot ${hits} ${inside} ${(darkCount / (png.width * png.height)).toFixed(5)}`);
  const count = (what) => kind.filter((k) => k === what).length;
  emit(`occluded ${clean} ${tested} ${count("visible")} ${count("hidden")} ${count("grazing")}`);

  // Nothing changes, nothing is drawn: no frame in a second without input or deltas.
  const idle0 = (await page.evaluate(() => window.ptsilViewer.state())).drawn;
  await page.waitForTimeout(1000);
  const idle1 = (await page.evaluate(() => window.ptsilViewer.state())).drawn;
  emit(`idle ${idle1 - idle0} ${idle0}`);

  // Measured: a continuous orbit, the pointer dragged 3 px per event, as fast as the page takes
  // the events, for measureSeconds; fps is the page's own count of frames rendered per second.
  const before = await page.evaluate(() => window.ptsilViewer.state().streams[0].latencies);
  await page.mouse.move(cx - 150, cy);
  await page.mouse.down();
  const fpsSamples = [];
  const t0 = Date.now();
  let lastSample = t0;
  for (let k = 0; Date.now() - t0 < measureSeconds * 1000; ++k) {
    await page.mouse.move(cx - 150 + 3 * (k % 100), cy + 20 * Math.sin(k / 20));
    if (Date.now() - lastSample > 1100) {
      lastSample = Date.now();
      fpsSamples.push(await page.evaluate(() => window.ptsilViewer.state().fps));
    }
  }
  await page.mouse.up();
  await settled();
  const m = await page.evaluate(() => window.ptsilViewer.state());
  fpsSamples.sort((a, b) => a - b);
  const fpsMedian = fpsSamples.length ? fpsSamples[Math.floor(fpsSamples.length / 2)] : m.fps;
  emit(`measure fps_median ${fpsMedian.toFixed(1)}`);
  emit(`measure latency_p50_ms ${m.streams[0].latencyP50.toFixed(2)}`);
  emit(`measure latency_p99_ms ${m.streams[0].latencyP99.toFixed(2)}`);
  emit(`measure deltas ${m.streams[0].latencies - before}`);
  emit(`measure points ${m.points}`);
  emit(`measure drag_frame_ms_p50 ${m.frameMsP50.toFixed(2)}`);
  emit(`measure drag_frame_ms_p99 ${m.frameMsP99.toFixed(2)}`);

  // Measured: the page orbiting on its own (0.5° per frame, as fast as it draws, views sent and
  // deltas applied as when dragged), its own CPU time per frame and per delta, and where a
  // frame's time goes: the draw calls against the GL's work, with and without the 10^5 splats.
  const spun = await page.evaluate((s) => window.ptsilViewer.spin(s), measureSeconds);
  await settled();
  const after = await page.evaluate(() => window.ptsilViewer.state());
  emit(`measure spin_fps ${spun.fps.toFixed(1)}`);
  emit(`measure spin_frames ${spun.frames}`);
  emit(`measure spin_frame_ms_p50 ${spun.frameMsP50.toFixed(2)}`);
  emit(`measure spin_frame_ms_p99 ${spun.frameMsP99.toFixed(2)}`);
  emit(`measure delta_apply_ms_p50 ${after.streams[0].applyMsP50.toFixed(3)}`);
  emit(`measure delta_apply_ms_p99 ${after.streams[0].applyMsP99.toFixed(3)}`);
  const prof = await page.evaluate(() => window.ptsilViewer.profile(20));
  emit(`measure draw_ms ${prof.withSplats.drawMs.toFixed(2)}`);
  emit(`measure gl_ms ${prof.withSplats.glMs.toFixed(2)}`);
  emit(`measure draw_ms_without_splats ${prof.withoutSplats.drawMs.toFixed(2)}`);
  emit(`measure gl_ms_without_splats ${prof.withoutSplats.glMs.toFixed(2)}`);
  emit(`measure gl_ms_coarse ${prof.coarse.glMs.toFixed(2)}`);
  emit(`measure coarse_points ${prof.coarse.points}`);

  // Measured and checked: an orbit of orbitFrames frames, each moving the camera 0.5°, with the
  // page's own choice of splats (the coarse subset while moving, on SwiftShader); its frame rate
  // from the requestAnimationFrame times of the frames drawn, and every view answered during it
  // (checked against GetSilhouette by the C++ test). Then, for comparison in the same run, a
  // short orbit drawing the full set in every frame.
  await page.waitForFunction(() => window.ptsilViewer.rested(), null, { timeout: 20000, polling: 20 });
  const chosen = await page.evaluate(() => window.ptsilViewer.motionSplats());
  const orbit = await page.evaluate((f) => window.ptsilViewer.orbit(f), orbitFrames);
  for (const st of orbit.streams) {
    for (const v of st.views) emit(`orbit ${st.method} ${v.eye.join(" ")} ${v.ids.join(" ")}`);
  }
  emit(`measure orbit_frames ${orbit.frames}`);
  emit(`measure orbit_seconds ${orbit.seconds.toFixed(2)}`);
  emit(`measure orbit_fps_median ${orbit.fpsMedian.toFixed(1)}`);
  emit(`measure orbit_fps_p10 ${orbit.fpsP10.toFixed(1)}`);
  emit(`measure orbit_fps_mean ${orbit.fpsMean.toFixed(1)}`);
  emit(`measure orbit_frame_ms_p50 ${orbit.frameMsP50.toFixed(2)}`);
  emit(`measure orbit_coarse_points ${orbit.coarsePoints}`);
  emit(`measure orbit_views ${orbit.streams[0].views.length}`);
  emit(`measure full_frame_ms ${chosen.fullFrameMs.toFixed(1)}`);
  emit(`measure motion_splats ${chosen.count}`);
  const full = await page.evaluate(async () => {
    window.ptsilViewer.motionSplats(0);
    const r = await window.ptsilViewer.spin(2);
    window.ptsilViewer.motionSplats(null);
    return r;
  });
  emit(`measure full_orbit_fps_median ${full.fpsMedian.toFixed(1)}`);
  emit(`measure full_orbit_fps_mean ${full.fpsMean.toFixed(1)}`);
  emit(`measure full_orbit_frames ${full.frames}`);
  emit(`measure gl ${JSON.stringify(await page.evaluate(() => window.ptsilViewer.gl()))}`);

  // The WebSocket's error cases, from the page's own WebSocket API.
  const closeOf = (path, send, afterFirst) => page.evaluate(([path, send, afterFirst]) =>
    new Promise((resolve) => {
      const ws = new WebSocket(`ws://${location.host}${path}`, ["ptsil.v1"]);
      ws.binaryType = "arraybuffer";
      const bytes = (hex) => new Uint8Array(hex.match(/../g).map((h) => parseInt(h, 16)));
      ws.onopen = () => {
        if (send) ws.send(send.startsWith("hex:") ? bytes(send.slice(4)) : send);
      };
      ws.onmessage = () => {
        if (afterFirst) {
          window.__ptsilFirst = true;
          if (afterFirst.startsWith("hex:")) ws.send(bytes(afterFirst.slice(4)));
        }
      };
      ws.onclose = (e) => resolve({ code: e.code, reason: e.reason });
    }), [path, send, afterFirst]);
  // seq 1, eye (3, 0, 0.5): field 2 varint; field 3 { x: double, z: double }.
  const view = "hex:1001" + "1a12" + "09" + "0000000000000840" + "19" + "000000000000e03f";
  const text = await closeOf("/v1/datasets/demo/silhouettes", "hello", null);
  emit(`close text ${text.code} ${text.reason}`);
  const garbage = await closeOf("/v1/datasets/demo/silhouettes", view, "hex:ffffffff");
  emit(`close garbage ${garbage.code} ${garbage.reason}`);
  const unknown = await closeOf("/v1/datasets/nope/silhouettes", null, null);
  emit(`close unknown ${unknown.code} ${unknown.reason}`);
  if (deleted) {
    await page.evaluate(() => { window.__ptsilFirst = false; });
    const closing = closeOf(`/v1/datasets/${deleted}/silhouettes`, view, "first");
    await page.waitForFunction(() => window.__ptsilFirst === true, null, { timeout: 10000 });
    execFileSync(clientBin, ["--server", grpc, "delete", deleted], { stdio: "inherit" });
    const gone = await closing;
    emit(`close deleted ${gone.code} ${gone.reason}`);
  }

  // The picker's progress bar: a dataset still PREPROCESSING (the server holds it until the gate
  // file exists) is picked; its bar shows, then, once released, follows it until it opens.
  if (slow) {
    await page.waitForFunction((name) => Array.from(document.querySelectorAll("#dataset option"))
        .some((o) => o.value === name), slow, { timeout: 20000 });
    await page.selectOption("#dataset", slow);
    const bar = () => page.evaluate((name) => {
      const p = document.getElementById("progress");
      const o = Array.from(document.querySelectorAll("#dataset option")).find((x) => x.value === name);
      return { shown: getComputedStyle(p).display !== "none", value: p.value,
               text: o ? o.textContent : "", opened: window.ptsilViewer.state().dataset === name };
    }, slow);
    let b = await bar();
    emit(`progress ${b.text.includes("PREPROCESSING") ? "PREPROCESSING" : "other"} ${b.value} ${b.shown ? 1 : 0}`);
    writeFileSync(gate, "");
    let last = `${b.value} ${b.shown}`;
    const t0 = Date.now();
    while (!b.opened && Date.now() - t0 < 60000) {
      await page.waitForTimeout(20);
      b = await bar();
      if (`${b.value} ${b.shown}` !== last || b.opened) {
        last = `${b.value} ${b.shown}`;
        emit(`progress ${b.opened ? "opened" : b.text.includes("PREPROCESSING") ? "PREPROCESSING" : "other"} ${b.value} ${b.shown ? 1 : 0}`);
      }
    }
    await settled();
    const o = await page.evaluate(() => window.ptsilViewer.state());
    emit(`opened ${o.dataset} ${o.streams[0].answeredEye.join(" ")} ${o.streams[0].ids.join(" ")}`);
  }
  emit("done");
} finally {
  clearTimeout(deadline);
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
