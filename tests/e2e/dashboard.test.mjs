// End to end: the release server on emulated devices, the dashboard in headless Chromium
// (WebGL2 through SwiftShader). Opens every view, tares a shoe and records a short session
// through the UI (checked through the API), screenshots every view into screenshots/, and
// fails when a view is blank or the app reports an error.
import assert from "node:assert/strict";
import fs from "node:fs";
import path from "node:path";
import { after, before, test } from "node:test";
import zlib from "node:zlib";

import { chromium } from "playwright-core";

import { api, CHROMIUM, CHROMIUM_ARGS, hook, imageStats, REPO, SCREENSHOT_DIR, sleep, startServer, until } from "./run.mjs";

const VIEWS = ["Live", "Fitting", "Lacing", "Sessions", "Models"];
/** A view is blank when one colour covers more than this share of the screenshot. */
const MAX_DOMINANT_FRACTION = 0.97;
const MIN_DISTINCT_COLOURS = 12;

let server;
let browser;
let page;
const pageErrors = [];
const metrics = { views: {} };

before(async () => {
  fs.mkdirSync(SCREENSHOT_DIR, { recursive: true });
  server = await startServer();
  browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: CHROMIUM_ARGS });
  page = await browser.newPage({ viewport: { width: 1280, height: 720 }, deviceScaleFactor: 1 });
  page.on("pageerror", (e) => pageErrors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error") pageErrors.push(`console: ${m.text()} (${m.location()?.url ?? "?"})`);
  });
});

after(async () => {
  if (metrics.views.Live) {
    fs.writeFileSync(path.join(SCREENSHOT_DIR, "metrics.json"), JSON.stringify(metrics, null, 2));
  }
  await browser?.close();
  await server?.stop();
});

/** Fails with the app's own errors, page errors, and the server log tail. */
function assertNoErrors(state, where) {
  const problems = [...(state?.errors ?? []), ...pageErrors];
  assert.deepEqual(problems, [], `${where}: the dashboard reported errors\n--- server log tail ---\n${server.log().slice(-3000)}`);
}

async function clickTarget(name) {
  const state = await until(`click target "${name}"`, async () => {
    const s = await hook(page);
    return s?.targets?.[name] ? s : null;
  }, 10_000);
  const [x, y, w, h] = state.targets[name];
  await page.mouse.click(x + w / 2, y + h / 2);
}

async function openView(index) {
  const name = VIEWS[index];
  await page.focus("#gaitcast_canvas");
  await page.keyboard.press(`Digit${index + 1}`);
  await until(`view ${name}`, async () => (await hook(page))?.view === name, 10_000);
  await sleep(1500); // let plots fill and the fps meter settle
  return name;
}

/** Screenshots the page as `name`.png and fails when it is (nearly) one colour. */
async function shoot(name) {
  const png = await page.screenshot({ path: path.join(SCREENSHOT_DIR, `${name}.png`) });
  const stats = imageStats(png);
  const state = await hook(page);
  metrics.views[name] = { ...stats, fps: state.fps, frame_cpu_ms: state.frame_cpu_ms, latency_ms: state.latency_ms };
  assert.ok(
    stats.dominantFraction < MAX_DOMINANT_FRACTION && stats.distinctColours >= MIN_DISTINCT_COLOURS,
    `${name} view looks blank: ${JSON.stringify(stats)}`,
  );
  assertNoErrors(state, name);
  return state;
}

test("dashboard loads, streams, and every view works", { timeout: 300_000 }, async () => {
  await page.goto(server.url + "/");
  const live = await until("connected with live frames", async () => {
    const loadError = await page.evaluate(() => window.__gaitcast_load_error ?? null);
    if (loadError) pageErrors.push(`load: ${loadError}`);
    const s = await hook(page);
    if (pageErrors.length) throw Object.assign(new Error(pageErrors.join("\n")), { fatal: true });
    return s?.connected && s.frames_received > 200 ? s : null;
  }, 90_000, 500);
  assertNoErrors(live, "start");

  // Live: wait for a model (the server trains one from emulated walking at first start) so
  // the phase and predictions are drawn, but do not fail if it is slow: frames are enough.
  await until("a phase estimate", async () => (await hook(page))?.last_phase?.left != null, 60_000, 500).catch(() => {});
  await openView(0);
  // fps: sample the hook for 5 s on the live view (10 s history of 20+ channels at 100 Hz).
  const samples = [];
  for (let i = 0; i < 10; i++) {
    await sleep(500);
    const s = await hook(page);
    samples.push({ fps: s.fps, cpu: s.frame_cpu_ms, worst: s.worst_frame_interval_ms, history: s.history_len });
  }
  metrics.live_fps_samples = samples;
  await shoot("Live");

  await openView(1);
  await shoot("Fitting");

  await openView(2);
  await shoot("Lacing");
  const before = await api(server.url, "/api/calibration");
  await clickTarget("Tare left");
  const tared = await until("tare stored on the server", async () => {
    const c = await api(server.url, "/api/calibration");
    return c.left.tare_taken_ms != null && c.left.tare_taken_ms !== before.left.tare_taken_ms ? c : null;
  }, 15_000);
  assert.equal(tared.left.tare_counts.length, 4);
  assertNoErrors(await hook(page), "after tare");

  await openView(3);
  await clickTarget("Start recording");
  const recording = await until("recording started", async () => {
    const s = await hook(page);
    return s?.recording ? s : null;
  }, 15_000);
  const listed = await api(server.url, "/api/sessions");
  assert.ok(listed.some((s) => s.id === recording.session_id && s.status === "recording"), JSON.stringify(listed));
  await sleep(2500);
  await shoot("Sessions");
  await clickTarget("Stop recording");
  await until("recording stopped", async () => (await hook(page))?.recording === false, 15_000);
  const done = await until("session complete on the server", async () => {
    const list = await api(server.url, "/api/sessions");
    const s = list.find((x) => x.id === recording.session_id);
    return s && s.status === "complete" ? s : null;
  }, 15_000);
  assert.ok(done.frames > 100, `a 2.5 s recording should hold more than 100 frames: ${JSON.stringify(done)}`);
  assert.ok(done.duration_secs > 1.5, JSON.stringify(done));

  // Replay the recording into the live views (client side, 1x).
  await clickTarget(`Replay ${recording.session_id}`);
  await until("replay running in the live view", async () => {
    const s = await hook(page);
    return s?.replaying === recording.session_id && s.view === "Live" ? s : null;
  }, 20_000);
  await sleep(1500);
  await shoot("Replay");
  // A 2.5 s session may already have played out; stop it if not.
  if ((await hook(page))?.replaying) await clickTarget("Stop replay").catch(() => {});
  await until("replay stopped", async () => (await hook(page))?.replaying === null, 10_000);

  await openView(4);
  await shoot("Models");

  const wasm = path.join(REPO, "static", "pkg", "gaitcast_web_bg.wasm");
  const js = path.join(REPO, "static", "pkg", "gaitcast_web.js");
  const wasmBytes = fs.readFileSync(wasm);
  metrics.bundle = {
    wasm_bytes: wasmBytes.length,
    wasm_gzip_bytes: zlib.gzipSync(wasmBytes, { level: 9 }).length,
    js_bytes: fs.statSync(js).size,
  };
  console.log(JSON.stringify(metrics, null, 2));
});
