// Helpers for the end-to-end test (and the marker scripts/test.sh looks for): start the
// release server on emulated devices, launch headless Chromium, read the app's test hook
// (window.__gaitcast), and judge screenshots.
//
// Run everything with `node --test tests/e2e/` after `cargo build --release -p gaitcast`.
import { spawn } from "node:child_process";
import fs from "node:fs";
import net from "node:net";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import zlib from "node:zlib";

export const E2E_DIR = path.dirname(fileURLToPath(import.meta.url));
export const REPO = path.resolve(E2E_DIR, "..", "..");
// $GAITCAST_E2E_SERVER: a server binary kept elsewhere (e.g. while target/ is being rebuilt).
export const SERVER_BIN = process.env.GAITCAST_E2E_SERVER || path.join(REPO, "target", "release", "gaitcast");
export const SCREENSHOT_DIR = path.join(E2E_DIR, "screenshots");
export const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

/** A TCP port that was free a moment ago. */
export async function freePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.unref();
    srv.on("error", reject);
    srv.listen(0, "127.0.0.1", () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/**
 * Starts `gaitcast serve` on emulated devices with a fresh recordings folder, serving the
 * dashboard from `staticDir` (default: $GAITCAST_E2E_STATIC, else the repository's static/, so a
 * bundle kept elsewhere can be tested while static/ is being rebuilt). Returns {url, port, recordings, proc, log(): string, stop()}.
 */
export async function startServer({ staticDir = process.env.GAITCAST_E2E_STATIC || path.join(REPO, "static") } = {}) {
  if (!fs.existsSync(SERVER_BIN)) {
    throw new Error(`${SERVER_BIN} is missing: run \`cargo build --release -p gaitcast\` first`);
  }
  if (!fs.existsSync(path.join(staticDir, "pkg", "gaitcast_web_bg.wasm"))) {
    throw new Error(`${staticDir}/pkg has no wasm bundle: the release build should have made it (server/build.rs)`);
  }
  const port = await freePort();
  const recordings = fs.mkdtempSync(path.join(os.tmpdir(), "gaitcast-e2e-"));
  const args = ["serve", "--port", String(port), "--recordings", recordings, "--static", staticDir];
  const proc = spawn(SERVER_BIN, args, { cwd: REPO, stdio: ["ignore", "pipe", "pipe"] });
  let output = "";
  const keep = (chunk) => {
    output += chunk.toString();
    if (output.length > 200_000) output = output.slice(-100_000);
  };
  proc.stdout.on("data", keep);
  proc.stderr.on("data", keep);
  let exited = null;
  proc.on("exit", (code, signal) => (exited = { code, signal }));
  const url = `http://127.0.0.1:${port}`;
  const deadline = Date.now() + 30_000;
  for (;;) {
    if (exited) throw new Error(`server exited early (${JSON.stringify(exited)}):\n${output}`);
    try {
      const res = await fetch(`${url}/api/status`);
      if (res.ok) break;
    } catch {
      // not listening yet
    }
    if (Date.now() > deadline) throw new Error(`server did not answer /api/status within 30 s:\n${output}`);
    await sleep(200);
  }
  return {
    url,
    port,
    recordings,
    proc,
    log: () => output,
    async stop() {
      if (!exited) {
        proc.kill("SIGINT");
        for (let i = 0; i < 50 && !exited; i++) await sleep(100);
        if (!exited) proc.kill("SIGKILL");
      }
      fs.rmSync(recordings, { recursive: true, force: true });
    },
  };
}

/** Chromium flags: headless, no network extras, WebGL2 through SwiftShader. */
export const CHROMIUM_ARGS = [
  "--no-sandbox",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
  "--use-angle=swiftshader",
  "--enable-unsafe-swiftshader",
  "--ignore-gpu-blocklist",
];

/** GET a JSON API path on the server. */
export async function api(url, pathname) {
  const res = await fetch(url + pathname);
  const text = await res.text();
  if (!res.ok) throw new Error(`GET ${pathname}: HTTP ${res.status} ${text}`);
  return JSON.parse(text);
}

/** POST a JSON body to an API path; returns {status, text} whatever the status. */
export async function post(url, pathname, body) {
  const res = await fetch(url + pathname, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  return { status: res.status, text: await res.text() };
}

/** Polls `fn` until it returns a truthy value or `timeoutMs` passes; errors with `.fatal` end it at once. */
export async function until(what, fn, timeoutMs = 20_000, everyMs = 250) {
  const deadline = Date.now() + timeoutMs;
  let last;
  for (;;) {
    try {
      last = await fn();
      if (last) return last;
    } catch (e) {
      if (e?.fatal) throw e;
      last = e;
    }
    if (Date.now() > deadline) throw new Error(`timed out after ${timeoutMs} ms waiting for ${what} (last: ${last})`);
    await sleep(everyMs);
  }
}

/** Decodes an 8-bit, non-interlaced RGB or RGBA PNG (what Chromium writes) to RGBA pixels. */
export function decodePng(buffer) {
  const signature = "89504e470d0a1a0a";
  if (buffer.subarray(0, 8).toString("hex") !== signature) throw new Error("not a PNG");
  let offset = 8;
  let width = 0, height = 0, colorType = 0, bitDepth = 0, interlace = 0;
  const idat = [];
  while (offset < buffer.length) {
    const length = buffer.readUInt32BE(offset);
    const type = buffer.subarray(offset + 4, offset + 8).toString("ascii");
    const data = buffer.subarray(offset + 8, offset + 8 + length);
    if (type === "IHDR") {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      bitDepth = data[8];
      colorType = data[9];
      interlace = data[12];
    } else if (type === "IDAT") {
      idat.push(data);
    } else if (type === "IEND") {
      break;
    }
    offset += 12 + length;
  }
  if (bitDepth !== 8 || interlace !== 0 || (colorType !== 2 && colorType !== 6)) {
    throw new Error(`unsupported PNG: depth ${bitDepth}, colour type ${colorType}, interlace ${interlace}`);
  }
  const channels = colorType === 6 ? 4 : 3;
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const pixels = Buffer.alloc(width * height * 4);
  let prev = Buffer.alloc(stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = Buffer.from(raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1)));
    for (let x = 0; x < stride; x++) {
      const a = x >= channels ? line[x - channels] : 0;
      const b = prev[x];
      const c = x >= channels ? prev[x - channels] : 0;
      let add = 0;
      if (filter === 1) add = a;
      else if (filter === 2) add = b;
      else if (filter === 3) add = (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        add = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      line[x] = (line[x] + add) & 0xff;
    }
    for (let x = 0; x < width; x++) {
      const o = (y * width + x) * 4;
      pixels[o] = line[x * channels];
      pixels[o + 1] = line[x * channels + 1];
      pixels[o + 2] = line[x * channels + 2];
      pixels[o + 3] = channels === 4 ? line[x * channels + 3] : 255;
    }
    prev = line;
  }
  return { width, height, pixels };
}

/**
 * How much a screenshot shows: the share of pixels in the most common colour and the number
 * of distinct colours (quantised to 5 bits per channel). A blank or failed view is one colour.
 */
export function imageStats(png) {
  const { width, height, pixels } = decodePng(png);
  const counts = new Map();
  for (let i = 0; i < pixels.length; i += 4) {
    const key = ((pixels[i] >> 3) << 10) | ((pixels[i + 1] >> 3) << 5) | (pixels[i + 2] >> 3);
    counts.set(key, (counts.get(key) || 0) + 1);
  }
  let dominant = 0;
  for (const n of counts.values()) dominant = Math.max(dominant, n);
  return { width, height, dominantFraction: dominant / (width * height), distinctColours: counts.size };
}

/** The app's test hook, or null before the app runs. */
export async function hook(page) {
  return page.evaluate(() => (window.__gaitcast ? JSON.parse(JSON.stringify(window.__gaitcast)) : null));
}
