// Where the viewer's frame time goes in headless Chromium, factor by factor, in one run (see the
// README's "Web viewer"): against a running ptsil-server with the demo,
//   node test/frame_factors.mjs --url http://127.0.0.1:8080/ [--rounds 4] [--gl "FLAG ..."]
//     [--seconds 3] [--width 900 --height 600]
// prints (1) the splats at the default view: their sizes in pixels, the fragments they
// rasterise, the pixels they cover and the overdraw; (2) the GL's time for one frame (draw calls
// up to a one-pixel readPixels, which returns once the GL has drawn) for variants of the full
// set, each changing one thing, interleaved over --rounds rounds (median, p10-p90 over 8 frames a
// round); (3) the page orbiting on its own with the full set and with its own choice (the coarse
// subset while moving): frames per second from the requestAnimationFrame times, and the CPU
// time per frame of Chromium's processes (/proc).
import { readFileSync, readdirSync, mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";

const args = process.argv.slice(2);
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 && i + 1 < args.length ? args[i + 1] : fallback;
};
const url = option("--url", "http://127.0.0.1:8080/");
const rounds = parseInt(option("--rounds", "4"), 10);
const seconds = parseFloat(option("--seconds", "3"));
const glFlags = option("--gl", "--use-angle=swiftshader-webgl --enable-unsafe-swiftshader")
    .split(" ").filter((f) => f);

// CPU seconds (user + system) of Chromium's processes (the one with our profile directory and
// its descendants), by process type.
function chromiumCpu() {
  const procs = [];
  for (const pid of readdirSync("/proc").filter((d) => /^\d+$/.test(d))) {
    try {
      const cmd = readFileSync(`/proc/${pid}/cmdline`, "utf8");
      const stat = readFileSync(`/proc/${pid}/stat`, "utf8").split(") ")[1].split(" ");
      procs.push({ pid: Number(pid), ppid: Number(stat[1]), cmd,
                   cpu: (Number(stat[11]) + Number(stat[12])) / 100 });
    } catch (e) {
      /* gone */
    }
  }
  const ours = new Set(procs.filter((p) => p.cmd.includes(profile)).map((p) => p.pid));
  for (let grown = true; grown;) {
    grown = false;
    for (const p of procs) {
      if (!ours.has(p.pid) && ours.has(p.ppid)) {
        ours.add(p.pid);
        grown = true;
      }
    }
  }
  const by = {};
  for (const p of procs.filter((q) => ours.has(q.pid))) {
    const type = (p.cmd.match(/--type=([a-z-]+)/) || [null, "browser"])[1];
    by[type] = (by[type] || 0) + p.cpu;
  }
  return by;
}

const profile = mkdtempSync(join(tmpdir(), "ptsil-factors-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.PTSIL_CHROMIUM || "/usr/bin/chromium",
  headless: true,
  viewport: { width: parseInt(option("--width", "900"), 10), height: parseInt(option("--height", "600"), 10) },
  args: ["--headless", "--no-sandbox", "--disable-quic", "--no-first-run", ...glFlags],
});
try {
  const page = context.pages()[0] || (await context.newPage());
  page.on("pageerror", (e) => console.log(`page error: ${e.message}`));
  await page.goto(`${url}?dataset=demo`);
  await page.waitForFunction(() => window.ptsilViewer && window.ptsilViewer.settled() &&
                             window.ptsilViewer.rested(), null, { timeout: 30000 });
  const info = await page.evaluate(() => ({ gl: window.ptsilViewer.gl(), dpr: devicePixelRatio,
                                            w: innerWidth, h: innerHeight,
                                            points: window.ptsilViewer.state().points }));
  console.log(`${info.gl.renderer}; ${info.w}×${info.h} CSS px, devicePixelRatio ${info.dpr}, ` +
              `${info.points} points; Chromium ${glFlags.join(" ")}`);

  // (1) Fragments at the default view.
  const f = await page.evaluate(() => {
    const { THREE, renderer, camera, layers, cloud, draw } = window.ptsilViewer.internals();
    const gl = renderer.getContext();
    draw("full");
    const W = gl.drawingBufferWidth, H = gl.drawingBufferHeight;
    camera.aspect = W / H;
    camera.updateProjectionMatrix();
    camera.updateMatrixWorld();
    const scale = (H * 0.5) / Math.tan((camera.fov * Math.PI) / 360);
    const material = layers.points.material, fs = material.fragmentShader;
    const sizeFactor = material.uniforms.sizeFactor.value;
    const v = new THREE.Vector3(), sizes = [];
    let square = 0, round = 0;
    for (let i = 0; i < cloud.n; ++i) {
      v.set(cloud.xyz[3 * i], cloud.xyz[3 * i + 1], cloud.xyz[3 * i + 2]).applyMatrix4(camera.matrixWorldInverse);
      const px = Math.max(1, (sizeFactor * cloud.spacing * scale) / -v.z);
      sizes.push(px);
      square += Math.ceil(px) * Math.ceil(px);
      round += (Math.PI / 4) * px * px;
    }
    sizes.sort((a, b) => a - b);
    // Counted on the GPU: each fragment adds 1/255 to red (additive blending), the ink off.
    const shown = Object.fromEntries(Object.entries(layers).map(([k, l]) => [k, l.visible]));
    const ink = ["layer-silhouette", "layer-arcs", "layer-boundary", "layer-features"]
        .map((id) => [id, document.getElementById(id).checked]);
    for (const [id] of ink) document.getElementById(id).checked = false;
    layers.boundary.visible = layers.features.visible = false;
    const pixels = new Uint8Array(4 * W * H);
    const count = (depth, discard) => {
      material.fragmentShader = (discard ? fs : fs.replace("if (dot(c, c) > 1.0) discard;", ""))
          .replace(/gl_FragColor = [^;]*;/, "gl_FragColor = vec4(1.0 / 255.0, 0.0, 0.0, 1.0);");
      material.blending = THREE.AdditiveBlending;
      material.transparent = true;
      material.depthTest = material.depthWrite = depth;
      material.needsUpdate = true;
      renderer.setClearColor(0x000000, 1);
      draw("full");
      gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
      let covered = 0, sum = 0;
      for (let i = 0; i < W * H; ++i) {
        covered += pixels[4 * i] > 0;
        sum += pixels[4 * i];
      }
      return { covered, sum };
    };
    const all = count(false, true), squares = count(false, false), passing = count(true, true);
    material.fragmentShader = fs;
    material.blending = THREE.NormalBlending;
    material.transparent = false;
    material.depthTest = material.depthWrite = true;
    material.needsUpdate = true;
    renderer.setClearColor(0xf4f3ef, 1);
    for (const [id, on] of ink) document.getElementById(id).checked = on;
    for (const [k, on] of Object.entries(shown)) layers[k].visible = on;
    const q = (p) => sizes[Math.floor(p * (sizes.length - 1))];
    return { W, H, sizes: [q(0), q(0.1), q(0.5), q(0.9), q(1)], square, round, all, squares, passing };
  });
  console.log(`\n(1) the full set at the default view, ${f.W}×${f.H} drawing buffer:`);
  console.log(`  splat diameter px: min ${f.sizes[0].toFixed(1)}, p10 ${f.sizes[1].toFixed(1)}, ` +
              `median ${f.sizes[2].toFixed(1)}, p90 ${f.sizes[3].toFixed(1)}, max ${f.sizes[4].toFixed(1)}`);
  console.log(`  fragments rasterised ${f.squares.sum} (square sprites), ${f.all.sum} kept by the ` +
              `round splats' discard, ${f.passing.sum} passing the depth test in draw order`);
  console.log(`  pixels covered ${f.all.covered} of ${f.W * f.H} (${(100 * f.all.covered / (f.W * f.H)).toFixed(0)} %); ` +
              `overdraw ${(f.all.sum / f.all.covered).toFixed(1)} (round), ${(f.squares.sum / f.squares.covered).toFixed(1)} (square)`);

  // (2) The GL's time per frame, one factor at a time.
  const variants = [
    ["the full set, as drawn at rest", {}],
    ["1 px splats (fragments ≈ 1 per point)", { size1: true }],
    ["square splats (no discard)", { square: true }],
    ["unshaded (constant colour)", { flat: true }],
    ["no depth writes", { noDepthWrite: true }],
    ["no depth test or writes", { noDepth: true }],
    ["half resolution (¼ of the pixels)", { ratio: 0.5 }],
    ["a quarter of the points", { quarter: true }],
    ["no base splats (ink layers only)", { base: "none" }],
    ["the coarse subset of a moving frame", { base: "coarse" }],
  ];
  const times = await page.evaluate(async ([variants, rounds]) => {
    const { renderer, layers, cloud, draw } = window.ptsilViewer.internals();
    const gl = renderer.getContext();
    const pixel = new Uint8Array(4);
    const m = layers.points.material;
    const vs = m.vertexShader, fs = m.fragmentShader;
    const apply = (o) => {
      m.vertexShader = o.size1 ? vs.replace(/gl_PointSize = [^;]*;/, "gl_PointSize = 1.0;") : vs;
      m.fragmentShader = o.square ? fs.replace("if (dot(c, c) > 1.0) discard;", "")
          : o.flat ? fs.replace("color * vShade", "color") : fs;
      m.depthWrite = !(o.noDepthWrite || o.noDepth);
      m.depthTest = !o.noDepth;
      m.needsUpdate = true;
      layers.points.geometry.setDrawRange(0, o.quarter ? Math.floor(cloud.n / 4) : Infinity);
    };
    const frame = (o) => {
      const t0 = performance.now();
      if (o.ratio) draw(o.base || "full", o.ratio);
      else draw(o.base || "full");
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
      return performance.now() - t0;
    };
    const out = variants.map(() => []);
    for (let r = 0; r < rounds; ++r) {
      for (let k = 0; k < variants.length; ++k) {
        const o = variants[k][1];
        apply(o);
        frame(o); // compiles a changed shader
        for (let i = 0; i < 8; ++i) out[k].push(frame(o));
        await new Promise((resolve) => setTimeout(resolve, 20));
      }
    }
    apply({});
    draw("full");
    const q = (a, p) => a.slice().sort((x, y) => x - y)[Math.floor(p * (a.length - 1))];
    return out.map((a) => [q(a, 0.5), q(a, 0.1), q(a, 0.9)]);
  }, [variants, rounds]);
  console.log(`\n(2) the GL's time for one frame, ms (median, p10-p90 over ${rounds} interleaved rounds of 8):`);
  variants.forEach(([name], k) => {
    const [m, lo, hi] = times[k];
    console.log(`  ${name.padEnd(40)} ${m.toFixed(1).padStart(6)}  (${lo.toFixed(1)}-${hi.toFixed(1)})`);
  });

  // (3) Orbiting: the full set in every frame against the page's choice, interleaved.
  console.log(`\n(3) the page orbiting on its own for ${seconds} s (0.5° a frame), ${rounds} rounds:`);
  for (let r = 0; r < rounds; ++r) {
    for (const [name, count] of [["full set", 0], ["page's choice", null]]) {
      const c0 = chromiumCpu();
      const o = await page.evaluate(async ([count, seconds]) => {
        const chosen = window.ptsilViewer.motionSplats(count);
        const result = await window.ptsilViewer.spin(seconds);
        window.ptsilViewer.motionSplats(null);
        return { ...result, chosen: chosen.count };
      }, [count, seconds]);
      const c1 = chromiumCpu();
      const cpu = Object.keys(c1).sort().map((k) => `${k} ${((1000 * (c1[k] - (c0[k] || 0))) / o.frames).toFixed(1)}`);
      console.log(`  ${name.padEnd(14)} fps median ${o.fpsMedian.toFixed(1)}, p10 ${o.fpsP10.toFixed(1)}, ` +
                  `mean ${o.fpsMean.toFixed(1)} (${o.frames} frames; ${o.chosen ? `${o.coarsePoints} coarse points` : "10^5 points"}); ` +
                  `CPU ms per frame: ${cpu.join(", ")}`);
      await page.waitForFunction(() => window.ptsilViewer.rested(), null, { timeout: 20000 });
    }
  }
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
