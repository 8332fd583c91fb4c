// Browser benchmark of the Live view's frame cost: the release server on emulated devices,
// the dashboard in headless Chromium (WebGL2 through SwiftShader), Live view with a full 10 s
// history and predictions on both legs, at one window size. Prints the distribution of
// eframe's CPU time per frame (`frame_cpu`: egui pass, tessellation, WebGL submission, on the
// main thread) and of the dashboard's own UI code (`frame_ui`) over the last frames drawn, the
// frame rate, and the bundle size. With --profile it also prints the main thread's CPU profile
// (Chrome DevTools sampling profiler) by function, self and inclusive time.
//
// Each run also reports `frame_intake`: the stream frames (one sample per leg) the Live history
// took in per drawn frame. With --paused, each run then pauses the view (Space: the history
// takes in nothing) and measures the same number of frames again, so the frame cost splits into
// a fixed part (paused) and a part per sample taken in ((live - paused) / intake); the summary
// derives from these measured parts what frame_cpu would be at 60 fps (100 Hz stream: 5/3
// frames taken in per drawn frame). That figure is derived, not measured. With --profile or
// --trace too, the paused frames get a CPU profile or trace of their own.
//
// --trace <file>: also records a Chrome trace of all processes over each live measurement
// (<file>.<n>.json, for chrome://tracing or Perfetto) and prints per thread the time its
// top-level trace events took (which process is busy, and with what), and the median wall and
// thread (CPU) time of the page's main frames (`main_frame`, see mainFrames). --fill-probe: instead of
// the dashboard, draws a bare WebGL2 page at --size with N full-window blended textured quads
// and M small triangles (the cost of fill vs triangles in this browser), 5 s per setting.
//
// With --static a,b it compares dashboard bundles (each a folder like static/, with
// index.html and pkg/) in one sitting: one server per bundle, all running throughout, and
// --rounds rounds of one page per bundle in turn, so both see the same machine load; it
// prints each run, the median per bundle and the ratio of each bundle's median to the first's.
//
//   cargo build --release -p gaitcast
//   node tests/e2e/live_frame_bench.mjs [--size 1440x900] [--frames 120] [--profile]
//        [--static static,/tmp/other-static] [--rounds 3] [--paused] [--profile-out /tmp/p]
//        [--top 40] [--trace /tmp/t] [--fill-probe] [--pin]
import { spawnSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import zlib from "node:zlib";

import { chromium } from "playwright-core";

import { CHROMIUM, CHROMIUM_ARGS, hook, REPO, startServer, until } from "./run.mjs";

const arg = (name, fallback) => {
  const i = process.argv.indexOf(name);
  return i >= 0 ? process.argv[i + 1] : fallback;
};
const [width, height] = arg("--size", "1440x900").split("x").map(Number);
const frames = Number(arg("--frames", "120"));
const profiling = process.argv.includes("--profile");
const alsoPaused = process.argv.includes("--paused");
/** Stream frames per drawn frame at 60 fps of a 100 Hz stream. */
const INTAKE_AT_60_FPS = 100 / 60;
const staticDirs = arg("--static", path.join(REPO, "static")).split(",").map((d) => path.resolve(d));
const rounds = Number(arg("--rounds", "1"));
// --profile-out <file>: also write each raw CDP profile there (<file>.<n>.cpuprofile, for
// DevTools); --top N: rows per profile table.
const profileOut = arg("--profile-out", null);
const top = Number(arg("--top", "40"));
let profilesWritten = 0;
const traceOut = arg("--trace", null);
let tracesWritten = 0;
const TRACE_CATEGORIES = ["toplevel", "gpu", "viz", "cc", "benchmark", "disabled-by-default-devtools.timeline"];
const fillProbe = process.argv.includes("--fill-probe");
const pin = process.argv.includes("--pin");

/** Per thread of a Chrome trace: busy time of its complete events (overlaps merged) and the
 * event names taking longest. */
function summariseTrace(trace, top = 6) {
  const events = trace.traceEvents ?? trace;
  const threadName = new Map();
  const processName = new Map();
  for (const e of events) {
    if (e.ph === "M" && e.name === "thread_name") threadName.set(`${e.pid}/${e.tid}`, e.args.name);
    if (e.ph === "M" && e.name === "process_name") processName.set(e.pid, e.args.name);
  }
  const threads = new Map();
  for (const e of events.filter((x) => x.ph === "X" && x.dur != null).sort((a, b) => a.ts - b.ts)) {
    const key = `${e.pid}/${e.tid}`;
    const t = threads.get(key) ?? { busy: 0, end: 0, names: new Map(), pid: e.pid };
    const end = e.ts + e.dur;
    if (end > t.end) {
      t.busy += (end - Math.max(e.ts, t.end)) / 1000;
      t.end = end;
    }
    t.names.set(e.name, (t.names.get(e.name) ?? 0) + e.dur / 1000);
    threads.set(key, t);
  }
  return [...threads].sort((a, b) => b[1].busy - a[1].busy).slice(0, 8).map(([key, t]) => {
    const names = [...t.names].sort((a, b) => b[1] - a[1]).slice(0, top);
    return `${t.busy.toFixed(0).padStart(8)} ms busy  ${processName.get(t.pid) ?? "?"} / ${threadName.get(key) ?? key}\n` +
      names.map(([n, ms]) => `${ms.toFixed(1).padStart(14)} ms  ${n}`).join("\n");
  });
}

/**
 * The page's frames in a Chrome trace: per `ProxyMain::BeginMainFrame` on the renderer's main
 * thread (the rAF callbacks, where eframe runs the egui pass and paints, plus Blink's own
 * lifecycle), its wall time and its thread (CPU) time; medians in ms. Wall minus thread time is
 * waiting for a core: on this 2-core host SwiftShader's rasteriser threads compete for them.
 */
function mainFrames(trace) {
  const events = trace.traceEvents ?? trace;
  const renderer = new Set();
  for (const e of events) {
    if (e.ph === "M" && e.name === "thread_name" && e.args.name === "CrRendererMain") renderer.add(`${e.pid}/${e.tid}`);
  }
  const frames = events.filter((e) => e.ph === "X" && e.name === "ProxyMain::BeginMainFrame" && renderer.has(`${e.pid}/${e.tid}`));
  return {
    n: frames.length,
    wall_median_ms: median(frames.map((e) => e.dur / 1000)),
    thread_median_ms: median(frames.map((e) => (e.tdur ?? NaN) / 1000)),
  };
}

/** The WebGL2 fill probe page: `layers` full-window quads, `tris` small triangles per frame. */
const FILL_PROBE_PAGE = `<!DOCTYPE html><html><body style="margin:0"><canvas id="c" style="width:100vw;height:100vh;display:block"></canvas><script>
const c = document.getElementById("c"); c.width = innerWidth; c.height = innerHeight;
const gl = c.getContext("webgl2", { antialias: false });
const q = new URLSearchParams(location.hash.slice(1));
const layers = Number(q.get("layers") || 0), tris = Number(q.get("tris") || 0);
const sh = (type, src) => { const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s); return s; };
const pr = gl.createProgram();
gl.attachShader(pr, sh(gl.VERTEX_SHADER, "#version 300 es\\nin vec2 p; in vec4 col; out vec4 v; void main(){ v = col; gl_Position = vec4(p,0,1); }"));
gl.attachShader(pr, sh(gl.FRAGMENT_SHADER, "#version 300 es\\nprecision highp float; in vec4 v; uniform sampler2D t; out vec4 o; void main(){ vec4 c = v * texture(t, vec2(0.001)); float f = fract(52.98*fract(0.067*gl_FragCoord.x+0.0058*gl_FragCoord.y)); o = vec4(c.rgb + (f-0.5)*0.95/255.0, c.a); }"));
gl.linkProgram(pr); gl.useProgram(pr);
gl.bindTexture(gl.TEXTURE_2D, gl.createTexture());
gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, 2, 2, 0, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(16).fill(255));
gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
const data = [];
for (let l = 0; l < layers; l++) for (const [x, y] of [[-1,-1],[1,-1],[1,1],[-1,-1],[1,1],[-1,1]]) data.push(x, y, 0.2, 0.3, 0.4, 0.5);
for (let i = 0; i < tris; i++) { const x = -1 + 2 * (i % 700) / 700, y = -1 + 2 * Math.floor(i / 700) / (tris / 700 + 1); data.push(x, y, 1,0,0,1, x + 0.003, y, 1,0,0,1, x, y + 0.004, 1,0,0,1); }
gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer()); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(data), gl.STATIC_DRAW);
const lp = gl.getAttribLocation(pr, "p"), lc = gl.getAttribLocation(pr, "col");
gl.enableVertexAttribArray(lp); gl.vertexAttribPointer(lp, 2, gl.FLOAT, false, 24, 0);
gl.enableVertexAttribArray(lc); gl.vertexAttribPointer(lc, 4, gl.FLOAT, false, 24, 8);
gl.enable(gl.BLEND); gl.blendFunc(gl.ONE, gl.ONE_MINUS_SRC_ALPHA);
window.frames_drawn = 0;
const frame = () => { gl.clearColor(0.1,0.1,0.1,1); gl.clear(gl.COLOR_BUFFER_BIT); gl.drawArrays(gl.TRIANGLES, 0, data.length / 6); window.frames_drawn++; requestAnimationFrame(frame); };
requestAnimationFrame(frame);
</script></body></html>`;

/** Self and inclusive time per function name (ms) of a CDP CPU profile. */
function summarise(profile, top = 40) {
  const byId = new Map(profile.nodes.map((n) => [n.id, n]));
  const parent = new Map();
  for (const n of profile.nodes) for (const c of n.children ?? []) parent.set(c, n.id);
  const dt = (profile.endTime - profile.startTime) / 1000 / profile.samples.length;
  const hits = new Map();
  for (const id of profile.samples) hits.set(id, (hits.get(id) || 0) + 1);
  const self = new Map();
  const incl = new Map();
  const name = (n) => (n.callFrame.functionName || "(anonymous)").replace(/::h[0-9a-f]{16}/g, "");
  for (const [id, k] of hits) {
    const n = byId.get(id);
    self.set(name(n), (self.get(name(n)) || 0) + k * dt);
    const seen = new Set();
    for (let cur = id; cur != null; cur = parent.get(cur)) {
      const nm = name(byId.get(cur));
      if (!seen.has(nm)) incl.set(nm, (incl.get(nm) || 0) + k * dt);
      seen.add(nm);
    }
  }
  const rows = (m) => [...m].sort((a, b) => b[1] - a[1]).slice(0, top).map(([k, v]) => `${v.toFixed(1).padStart(9)} ms  ${k.slice(0, 160)}`);
  return { self: rows(self), inclusive: rows(incl) };
}

const median = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? (s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2) : NaN;
};

/** `frames` frames of the page as it is (frame_stats restarts on a size, view or pause change). */
async function framesOf(page, cdp, staticDir, label) {
  const first = await hook(page);
  const t0 = Date.now();
  // wait for `frames` frames since the stats restarted
  const done = await until(`${frames} frames`, async () => {
    const s = await hook(page);
    return s.frame_cpu?.n >= Math.min(frames, 240) && s.frames_drawn - first.frames_drawn >= frames ? s : null;
  }, 600_000, 250);
  const secs = (Date.now() - t0) / 1000;
  const profile = cdp ? (await cdp.send("Profiler.stop")).profile : null;
  const wasm = fs.readFileSync(path.join(staticDir, "pkg", "gaitcast_web_bg.wasm"));
  const result = {
    bundle: staticDir,
    size: `${width}x${height}`,
    frames: done.frames_drawn - first.frames_drawn,
    secs,
    fps: (done.frames_drawn - first.frames_drawn) / secs,
    frame_cpu: done.frame_cpu,
    frame_ui: done.frame_ui,
    frame_intake: done.frame_intake,
    renderer: done.renderer,
    history_len: done.history_len,
    errors: done.errors,
    loadavg: os.loadavg().map((x) => Number(x.toFixed(2))),
    wasm_bytes: wasm.length,
    wasm_gzip_bytes: zlib.gzipSync(wasm, { level: 9 }).length,
    js_bytes: fs.statSync(path.join(staticDir, "pkg", "gaitcast_web.js")).size,
  };
  console.log(label + " " + JSON.stringify(result, null, 2));
  if (profile) {
    if (profileOut) fs.writeFileSync(`${profileOut}.${profilesWritten++}.cpuprofile`, JSON.stringify(profile));
    const { self, inclusive } = summarise(profile, top);
    console.log(`--- main thread, self time over ${result.frames} frames ---\n${self.join("\n")}`);
    console.log(`--- inclusive ---\n${inclusive.join("\n")}`);
  }
  return result;
}

/**
 * --pin (a diagnostic): puts every thread of this bench's Chromium GPU process on CPU 1 and of
 * its renderers on CPU 0 (`taskset -a -p`), so the page's main thread does not wait for a core
 * that SwiftShader's rasteriser holds (frame_cpu is wall time). Only processes descended from
 * this script are touched.
 */
function pinChromium() {
  const parentOf = new Map();
  const cmdOf = new Map();
  for (const pid of fs.readdirSync("/proc").filter((d) => /^\d+$/.test(d))) {
    try {
      const stat = fs.readFileSync(`/proc/${pid}/stat`, "utf8");
      parentOf.set(Number(pid), Number(stat.slice(stat.lastIndexOf(")") + 2).split(" ")[1]));
      cmdOf.set(Number(pid), fs.readFileSync(`/proc/${pid}/cmdline`, "utf8"));
    } catch {
      // the process ended meanwhile
    }
  }
  const ours = (pid) => {
    for (let p = pid; p > 1; p = parentOf.get(p) ?? 0) if (p === process.pid) return true;
    return false;
  };
  const pinned = [];
  for (const [pid, cmd] of cmdOf) {
    if (!ours(pid)) continue;
    const cpu = cmd.includes("--type=gpu-process") ? "1" : cmd.includes("--type=renderer") ? "0" : null;
    if (cpu == null) continue;
    const r = spawnSync("taskset", ["-a", "-c", "-p", cpu, String(pid)], { encoding: "utf8" });
    if (r.status !== 0) throw new Error(`taskset on ${pid} failed: ${r.stderr}`);
    pinned.push(`${pid}->cpu${cpu}`);
  }
  console.log(`pinned ${pinned.join(" ")}`);
}

/**
 * `framesOf` with a CPU profile (--profile) and a Chrome trace (--trace) around it when asked;
 * the trace's busiest threads and main frames are printed, the label after the path unless
 * it is the live run.
 */
async function observedFrames(browser, page, staticDir, label) {
  const cdp = profiling ? await page.context().newCDPSession(page) : null;
  if (cdp) {
    await cdp.send("Profiler.enable");
    await cdp.send("Profiler.setSamplingInterval", { interval: 200 });
    await cdp.send("Profiler.start");
  }
  const tracePath = traceOut ? `${traceOut}.${tracesWritten++}.json` : null;
  if (tracePath) {
    await browser.startTracing(page, { path: tracePath, categories: TRACE_CATEGORIES });
  }
  const result = await framesOf(page, cdp, staticDir, label);
  if (tracePath) {
    await browser.stopTracing();
    const trace = JSON.parse(fs.readFileSync(tracePath, "utf8"));
    result.main_frame = mainFrames(trace);
    const tag = label === "live" ? "" : ` (${label})`;
    console.log(`--- trace ${tracePath}${tag}: busiest threads ---\n${summariseTrace(trace).join("\n")}`);
    console.log(`main frames${tag}: ${JSON.stringify(result.main_frame)}`);
  }
  return result;
}

/** One measurement: a fresh page on `server`, Live view, `frames` frames at the size. */
async function measure(browser, server, staticDir) {
  const page = await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
  try {
    await page.goto(server.url + "/");
    await until("predictions on both legs with a full history", async () => {
      const s = await hook(page);
      return s?.view === "Live" && s.predicting?.left && s.predicting?.right && s.history_len >= 990 ? s : null;
    }, 180_000, 500);
    if (pin) pinChromium();
    const result = await observedFrames(browser, page, staticDir, "live");
    if (alsoPaused) {
      await page.keyboard.press("Space");
      await until("paused", async () => ((await hook(page))?.paused ? true : null), 30_000, 100);
      result.paused = await observedFrames(browser, page, staticDir, "paused");
      if (!(result.paused.frame_intake?.max_ms === 0)) throw new Error("the paused view took in frames");
    }
    return result;
  } finally {
    await page.close();
  }
}

/**
 * Fixed and per-sample parts of frame_cpu and frame_ui from the live and paused runs (medians
 * over the runs), and what they give at 60 fps: fixed + per sample x 5/3 (DERIVED).
 */
function pausedSummary(runs) {
  const out = {};
  for (const key of ["frame_cpu", "frame_ui"]) {
    const live = median(runs.map((x) => x[key].median_ms));
    const paused = median(runs.map((x) => x.paused[key].median_ms));
    const intake = median(runs.map((x) => x.frame_intake.median_ms));
    const perFrame = intake > 0 ? (live - paused) / intake : NaN;
    out[`${key}_paused_median_ms`] = paused;
    out[`${key}_per_intake_frame_ms`] = perFrame;
    out[`${key}_derived_at_60fps_ms`] = paused + perFrame * INTAKE_AT_60_FPS;
  }
  out.paused_fps = median(runs.map((x) => x.paused.fps));
  return out;
}

/** Medians over the runs of the traced main frames' wall and thread time (live, and paused). */
function traceSummary(runs) {
  const out = {
    main_frame_wall_median_ms: median(runs.map((x) => x.main_frame.wall_median_ms)),
    main_frame_thread_median_ms: median(runs.map((x) => x.main_frame.thread_median_ms)),
  };
  if (alsoPaused) {
    out.paused_main_frame_wall_median_ms = median(runs.map((x) => x.paused.main_frame.wall_median_ms));
    out.paused_main_frame_thread_median_ms = median(runs.map((x) => x.paused.main_frame.thread_median_ms));
  }
  return out;
}

const servers = [];
const browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: CHROMIUM_ARGS });
if (fillProbe) {
  try {
    const file = path.join(os.tmpdir(), "gaitcast-fill-probe.html");
    fs.writeFileSync(file, FILL_PROBE_PAGE);
    for (const setting of ["layers=0", "layers=1", "layers=4", "layers=1&tris=40000", "layers=1&tris=80000"]) {
      const page = await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
      await page.goto(`file://${file}#${setting}`);
      await new Promise((r) => setTimeout(r, 1500));
      const f0 = await page.evaluate(() => window.frames_drawn);
      const t0 = Date.now();
      await new Promise((r) => setTimeout(r, 5000));
      const fps = (await page.evaluate(() => window.frames_drawn) - f0) / ((Date.now() - t0) / 1000);
      console.log(`${setting.padEnd(22)} ${fps.toFixed(2)} fps, ${(1000 / fps).toFixed(1)} ms per frame, load ${os.loadavg().map((x) => x.toFixed(2)).join(" ")}`);
      await page.close();
    }
  } finally {
    await browser.close();
  }
  process.exit(0);
}
try {
  for (const staticDir of staticDirs) servers.push(await startServer({ staticDir }));
  const results = staticDirs.map(() => []);
  for (let r = 0; r < rounds; r++) {
    for (const [i, staticDir] of staticDirs.entries()) {
      console.log(`# round ${r + 1}/${rounds}, bundle ${staticDir}, load ${os.loadavg().map((x) => x.toFixed(2)).join(" ")}`);
      results[i].push(await measure(browser, servers[i], staticDir));
    }
  }
  const summary = staticDirs.map((bundle, i) => ({
    bundle,
    runs: results[i].length,
    frame_cpu_median_ms: median(results[i].map((x) => x.frame_cpu.median_ms)),
    frame_cpu_p90_ms: median(results[i].map((x) => x.frame_cpu.p90_ms)),
    frame_ui_median_ms: median(results[i].map((x) => x.frame_ui.median_ms)),
    fps: median(results[i].map((x) => x.fps)),
    intake_median_frames: median(results[i].map((x) => x.frame_intake?.median_ms)),
    ...(alsoPaused ? pausedSummary(results[i]) : {}),
    ...(traceOut ? traceSummary(results[i]) : {}),
    wasm_bytes: results[i][0].wasm_bytes,
    wasm_gzip_bytes: results[i][0].wasm_gzip_bytes,
  }));
  for (const s of summary) {
    s.frame_cpu_ratio_to_first = s.frame_cpu_median_ms / summary[0].frame_cpu_median_ms;
    s.frame_ui_ratio_to_first = s.frame_ui_median_ms / summary[0].frame_ui_median_ms;
  }
  console.log("--- summary (medians over the runs) ---");
  console.log(JSON.stringify(summary, null, 2));
} finally {
  await browser.close();
  for (const server of servers) await server.stop();
}
