// Builds the viewer: the wire messages generated from proto/ptsil/v1/ptsil.proto by protoc with
// protoc-gen-es, then src/main.js bundled with three.js by esbuild into OUT/viewer.js, and
// src/index.html copied to OUT/index.html.
//   node build.mjs --out DIR [--protoc PROTOC] [--proto-dir DIR]
import { execFileSync } from "node:child_process";
import { copyFileSync, mkdirSync, existsSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const args = process.argv.slice(2);
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 && i + 1 < args.length ? args[i + 1] : fallback;
};
const out = resolve(option("--out", join(here, "dist")));
const protoc = option("--protoc", "protoc");
const protoDir = resolve(option("--proto-dir", join(here, "../../proto")));

if (!existsSync(join(here, "node_modules", "esbuild"))) {
  console.error("client/web: node_modules is missing: run `npm ci` in client/web " +
                "(bash deploy/install-deps.sh does)");
  process.exit(1);
}
const { build } = await import("esbuild");

const gen = join(out, "gen");
mkdirSync(gen, { recursive: true });
execFileSync(protoc, [
  `--plugin=protoc-gen-es=${join(here, "node_modules", ".bin", "protoc-gen-es")}`,
  `--es_out=${gen}`, "--es_opt=target=ts", `-I${protoDir}`,
  join(protoDir, "ptsil", "v1", "ptsil.proto"),
], { stdio: "inherit" });

// "ptsil-wire" resolves to the generated module.
const wire = {
  name: "ptsil-wire",
  setup(b) {
    b.onResolve({ filter: /^ptsil-wire$/ }, () => ({ path: join(gen, "ptsil", "v1", "ptsil_pb.ts") }));
  },
};
await build({
  entryPoints: [join(here, "src", "main.js")],
  bundle: true,
  minify: true,
  format: "esm",
  target: "es2020",
  outfile: join(out, "viewer.js"),
  plugins: [wire],
  nodePaths: [join(here, "node_modules")],
  logLevel: "warning",
  legalComments: "none",
});
copyFileSync(join(here, "src", "index.html"), join(out, "index.html"));
console.log(`client/web: viewer built into ${out}`);
