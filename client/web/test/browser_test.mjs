// Drives the viewer in Debian's headless Chromium (playwright-core, no browser download) against
// a running ptsil-server, and writes what the page held to --out for the C++ test
// (tests/browser/viewer_browser_test.cc) to check against GetSilhouette:
//   view METHOD ex ey ez id id ...      after each scripted orbit step, once the page settled
//   screenshot HITS SAMPLED DARK_FRACTION
//   idle FRAMES DRAWN                   frames drawn in a second without input, and before it
//   close CASE CODE REASON              the WebSocket's error cases
//   measure KEY VALUE                   fps while orbiting, the page's own time per frame and
//                                       per delta, where a frame's time goes, delta latency
// node browser_test.mjs --url URL --out FILE --client BIN --grpc HOST:PORT [--views 32]
//   [--screenshot FILE.png] [--delete DATASET] [--measure-seconds 5]
//   [--gl "FLAG ..."]              Chromium's GL flags (default: ANGLE on SwiftShader)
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
// WebGL without a GPU: ANGLE on SwiftShader, the GPU process and its compositor kept (no
// --disable-gpu, which composites in software and reads every WebGL frame back).
const glFlags = option("--gl", "--use-gl=angle --use-angle=swiftshader --enable-unsafe-swiftshader " +
                              "--ignore-gpu-blocklist --enable-gpu-rasterization").split(" ").filter((f) => f);
writeFileSync(out, "");
const emit = (line) => appendFileSync(out, line + "\n");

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
}, 170000);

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
  const state = await page.evaluate(() => window.ptsilViewer.state());
  const ids = state.streams[0].ids;
  const sample = ids.filter((_, k) => k % Math.max(1, Math.floor(ids.length / 400)) === 0);
  const projected = await page.evaluate((s) => window.ptsilViewer.project(s), sample);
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
  let hits = 0, inside = 0;
  for (const [px, py] of projected) {
    const x = Math.round(px), y = Math.round(py);
    if (x < 3 || y < 3 || x >= png.width - 3 || y >= png.height - 3) continue;
    ++inside;
    let found = false;
    for (let oy = -2; oy <= 2 && !found; ++oy) {
      for (let ox = -2; ox <= 2 && !found; ++ox) found = dark(x + ox, y + oy);
    }
    hits += found;
  }
  let darkCount = 0;
  for (let y = 0; y < png.height; ++y) for (let x = 0; x < png.width; ++x) darkCount += dark(x, y);
  emit(`screenshot ${hits} ${inside} ${(darkCount / (png.width * png.height)).toFixed(5)}`);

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
  emit("done");
} finally {
  clearTimeout(deadline);
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
