// End to end: the release server on emulated devices, the dashboard in headless Chromium
// (WebGL2 through SwiftShader), driven as a user would through the app's published click
// targets (window.__gaitcast.targets) and keys, checked through the app's hook and the API:
//
// - Live: phase estimates AND predictions must appear (fails otherwise), a quality verdict on
//   both legs, the cursor readout, a PNG export (decoded and checked), a marked event, the
//   egui CPU time per frame at 1440x900 (in metrics.json);
// - Fitting: "Save left reference" is disabled and does nothing while the emulated subject
//   walks, and the server refuses the same request (409); then with the feet held still it
//   saves (no override), and the mount is cleared again;
// - Lacing: with the feet off the ground and laces preloaded the tare is stored; walking
//   again, "Tare right" is disabled and does nothing, and the server refuses the tare (409);
// - Sessions: records a session with a marked event, the subject carried over from Fitting;
// - Models: trains a model from that session in the UI; its held-out figures are shown and
//   it goes live and predicts;
// - Replay: pause (the replay clock stops), speed, scrub, and the end notice;
// - Layout at 1024x700, 1280x720, 1440x900 and 1920x1080: every control on screen.
//
// Waits follow the app (frames drawn, stream frames received: see untilApp), so a slow
// software renderer makes the test slower, not flaky; wall-clock limits only catch a stalled
// app or server. Screenshots of every step go to screenshots/, with metrics.json and the
// server log; the test fails when a view is blank or the app reports an error.
import assert from "node:assert/strict";
import fs from "node:fs";
import path from "node:path";
import { after, before, test } from "node:test";
import zlib from "node:zlib";

import { chromium } from "playwright-core";

import { api, CHROMIUM, CHROMIUM_ARGS, decodePng, hook, imageStats, post, REPO, SCREENSHOT_DIR, sleep, startServer, until } from "./run.mjs";

const VIEWS = ["Live", "Fitting", "Lacing", "Sessions", "Models"];
/** A view is blank when one colour covers more than this share of the screenshot. */
const MAX_DOMINANT_FRACTION = 0.97;
const MIN_DISTINCT_COLOURS = 12;
/** Seconds recorded for training (the last 20 % is held out for the evaluation). */
const RECORD_SECS = 14;

let server;
let browser;
let page;
const pageErrors = [];
const metrics = { views: {} };

before(async () => {
  fs.mkdirSync(SCREENSHOT_DIR, { recursive: true });
  server = await startServer();
  browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: CHROMIUM_ARGS });
  page = await browser.newPage({ viewport: { width: 1280, height: 720 }, deviceScaleFactor: 1, acceptDownloads: true });
  page.on("pageerror", (e) => pageErrors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error") pageErrors.push(`console: ${m.text()} (${m.location()?.url ?? "?"})`);
  });
});

after(async () => {
  if (server) fs.writeFileSync(path.join(SCREENSHOT_DIR, "server.log"), server.log());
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

/** Selected hook fields for failure messages. */
function brief(s) {
  if (!s) return "no hook";
  const { view, frames_drawn, frames_received, screen, foot_state, still, predicting, recording, replaying, errors } = s;
  return JSON.stringify({ view, frames_drawn, frames_received, screen, foot_state, still, predicting, recording, replaying, errors });
}

/**
 * Waits for `test(state)` on the app's hook, following the app's progress rather than the
 * clock: fails once the app has drawn more than `frames` frames, or received more than
 * `received` stream frames (100 Hz), since the wait began without it holding; `timeoutMs`
 * only bounds a stalled app. Returns the state that passed.
 */
async function untilApp(what, test, { frames, received, timeoutMs = 180_000 } = {}) {
  const start = Date.now();
  let first = null;
  let last = null;
  for (;;) {
    if (pageErrors.length) throw new Error(`${what}: page errors\n${pageErrors.join("\n")}`);
    const s = await hook(page);
    if (s) {
      first ??= s;
      last = s;
      if (test(s)) return s;
      const drawn = s.frames_drawn - first.frames_drawn;
      const got = s.frames_received - first.frames_received;
      if ((frames != null && drawn > frames) || (received != null && got > received)) {
        const secs = ((Date.now() - start) / 1000).toFixed(1);
        throw new Error(`${what}: not after ${drawn} frames drawn and ${got} received (${secs} s): ${brief(s)}`);
      }
    }
    if (Date.now() - start > timeoutMs) throw new Error(`${what}: the app stalled, ${timeoutMs} ms: ${brief(last)}`);
    await sleep(100);
  }
}

/** The hook once the app has drawn `n` more frames (it is published every few frames). */
async function afterFrames(n, what) {
  const f0 = (await hook(page))?.frames_drawn ?? 0;
  return untilApp(`${n} frame(s) drawn (${what})`, (s) => s.frames_drawn >= f0 + n);
}

/** A published click target, from a frame drawn after this call (so its layout is current). */
async function target(name) {
  await afterFrames(1, `layout for ${name}`);
  const s = await untilApp(`click target "${name}"`, (s) => s.targets?.[name], { frames: 15 });
  const [x, y, w, h] = s.targets[name];
  return { x, y, w, h, cx: x + w / 2, cy: y + h / 2, disabled: s.disabled.includes(name) };
}

/**
 * Clicks a published target: move there and let the app see the hover in a frame, then press
 * and release at once. egui counts a press and release as a click only within 0.8 s of each
 * other, so they must not straddle slow frames of a software renderer.
 */
async function clickTarget(name, fraction = 0.5) {
  const t = await target(name);
  await page.mouse.move(t.x + t.w * fraction, t.cy);
  await afterFrames(1, `hover ${name}`);
  await page.mouse.down();
  await page.mouse.up();
  await afterFrames(1, `click ${name}`);
  return t;
}

async function openView(index) {
  const name = VIEWS[index];
  await page.focus("#gaitcast_canvas");
  await page.keyboard.press(`Digit${index + 1}`);
  await untilApp(`view ${name}`, (s) => s.view === name, { frames: 10 });
  await afterFrames(3, `${name} laid out`);
  return name;
}

/** Resizes the page and waits until the app has drawn `frames` frames at that size. */
async function resize(width, height, frames = 3) {
  await page.setViewportSize({ width, height });
  const sized = (s) => s.screen?.[0] === width && s.screen?.[1] === height;
  await untilApp(`drawn at ${width}x${height}`, sized, { frames: 10 });
  return afterFrames(frames, `${width}x${height}`);
}

/** Screenshots the page as `name`.png and fails when it is (nearly) one colour. */
async function shoot(name) {
  // Under load SwiftShader may take tens of seconds for one frame of the Live view.
  const png = await page.screenshot({ path: path.join(SCREENSHOT_DIR, `${name}.png`), timeout: 120_000 });
  const stats = imageStats(png);
  const state = await hook(page);
  metrics.views[name] = { ...stats, fps: state.fps, frame_cpu: state.frame_cpu, latency_ms: state.latency_ms };
  assert.ok(
    stats.dominantFraction < MAX_DOMINANT_FRACTION && stats.distinctColours >= MIN_DISTINCT_COLOURS,
    `${name} view looks blank: ${JSON.stringify(stats)}`,
  );
  assertNoErrors(state, name);
  return state;
}

/** Every published control lies inside the screen (nothing pushed off to the right). */
function assertControlsOnScreen(state, where) {
  const [w, h] = state.screen;
  const outside = Object.entries(state.targets).filter(([, [x, y, tw, th]]) => x < 0 || y < 0 || x + tw > w + 0.5 || y + th > h + 0.5);
  assert.deepEqual(outside, [], `${where}: controls outside the ${w}x${h} screen`);
}

/**
 * A guarded action, refused twice: the dashboard keeps its button disabled (and clicking it
 * changes nothing), and the server answers 409 to the request the button would send.
 */
async function assertGuarded(name, request, unchanged) {
  const t = await clickTarget(name);
  assert.ok(t.disabled, `"${name}" is enabled although the guard should refuse it`);
  await afterFrames(6, `after clicking the disabled ${name}`);
  await unchanged();
  const answer = await post(server.url, request.path, request.body);
  assert.equal(answer.status, 409, `the server accepted ${request.path} ${JSON.stringify(request.body)} although its guard should refuse it: HTTP ${answer.status} ${answer.text.slice(0, 300)}`);
  assert.match(answer.text, request.reason, `the refusal says why: ${answer.text}`);
  await unchanged();
}

/** Clicks an emulator fault switch (a checkbox in Fitting/Lacing) and waits for `effect`. */
async function toggleFault(label, what, effect) {
  assert.equal((await api(server.url, "/api/status")).source, "emulator");
  await clickTarget(label);
  // The stillness window is 1 s of samples: allow 4 s of stream for the effect.
  return untilApp(`${label}: ${what}`, effect, { received: 400 });
}

test("a lab session through the dashboard: guarded fitting and lacing, record, train, replay", { timeout: 900_000 }, async () => {
  const t0 = Date.now();
  const step = (what) => console.log(`# ${((Date.now() - t0) / 1000).toFixed(1)} s: ${what}`);
  await page.goto(server.url + "/");
  const live = await until("connected with live frames", async () => {
    const loadError = await page.evaluate(() => window.__gaitcast_load_error ?? null);
    if (loadError) pageErrors.push(`load: ${loadError}`);
    const s = await hook(page);
    if (pageErrors.length) throw Object.assign(new Error(pageErrors.join("\n")), { fatal: true });
    return s?.connected && s.frames_received > 200 ? s : null;
  }, 90_000, 500);
  assertNoErrors(live, "start");
  // The renderer: wgpu on WebGPU where the browser has an adapter, else glow on WebGL2 (the
  // cheaper of eframe's painters there; headless Chromium here has no WebGPU adapter).
  const webgpu = await page.evaluate(async () => Boolean(await navigator.gpu?.requestAdapter().catch(() => null)));
  assert.equal(live.renderer, webgpu ? "wgpu" : "glow", `renderer ${live.renderer} with WebGPU ${webgpu ? "available" : "unavailable"}`);
  metrics.renderer = live.renderer;

  step("Live");
  // ---- Live: the server trains a first model from emulated walking at start; its phase and
  // predictions MUST appear (within 60 s of stream).
  const predicting = await untilApp(
    "phase estimates and predictions on both legs",
    (s) => s.last_phase?.left != null && s.last_phase?.right != null && s.predicting.left && s.predicting.right,
    { received: 6000 },
  );
  assert.ok(predicting.active_model_id, JSON.stringify(predicting));
  // The quality badge judges both legs once the estimator has a few strides.
  const judged = await untilApp(
    "a prediction-quality verdict on both legs",
    (s) => ["left", "right"].every((leg) => s.quality?.[leg]?.level && s.quality[leg].level !== "Unknown"),
    { received: 1000 },
  );
  for (const leg of ["left", "right"]) {
    const q = judged.quality[leg];
    assert.ok(["Green", "Amber", "Red"].includes(q.level), JSON.stringify(q));
    assert.ok(Number.isFinite(q.nis), `the fit statistic reaches the badge: ${JSON.stringify(q)}`);
    assert.ok(q.reason.length > 10, JSON.stringify(q));
  }
  metrics.quality_at_start = judged.quality;
  // egui CPU per frame of the Live view at 1440x900 with full history (BENCHMARKS.md has
  // the idle-machine figure from scripts' bench; this is what the e2e saw).
  const at1440 = await resize(1440, 900, 12);
  metrics.live_1440x900 = { frame_cpu: at1440.frame_cpu, frame_ui: at1440.frame_ui, fps: at1440.fps, history: at1440.history_len };
  await shoot("Live-1440x900");
  assertControlsOnScreen(at1440, "Live 1440x900");
  await resize(1280, 720);
  await shoot("Live");
  // Cursor readout of every series at the pointer.
  const plot = await target("plot left heel");
  await page.mouse.move(plot.cx, plot.cy);
  const { readout } = await untilApp("cursor readout", (s) => s.readout, { frames: 10 });
  assert.match(readout, /^t -\d\.\d\d s .*heel \S+ \(pred .*toe .*outer met\./, readout);
  // PNG export of the current view: a real PNG of the canvas, not blank.
  const downloaded = page.waitForEvent("download", { timeout: 180_000 });
  await clickTarget("Export PNG");
  await untilApp("PNG exported", (s) => s.exports >= 1, { frames: 20 });
  const download = await downloaded;
  const exported = fs.readFileSync(await download.path());
  const decoded = decodePng(exported);
  assert.ok(decoded.width >= 1000 && decoded.height >= 600, `${decoded.width}x${decoded.height}`);
  const exportStats = imageStats(exported);
  assert.ok(exportStats.distinctColours >= MIN_DISTINCT_COLOURS, JSON.stringify(exportStats));
  assert.match(download.suggestedFilename(), /^gaitcast-live-\d+\.png$/);
  // "Mark event" (key M) draws a marker; outside a recording it is not sent to the server.
  await page.keyboard.press("KeyM");
  await untilApp("event marked", (s) => s.event_marks >= 1, { frames: 10 });

  step("Fitting");
  // ---- Fitting: walking, the guard keeps the reference from being saved.
  await openView(1);
  await clickTarget("Subject");
  await page.keyboard.type("e2e01");
  await page.keyboard.press("Tab");
  await untilApp("subject typed", (s) => s.subject === "e2e01", { frames: 10 });
  await clickTarget("distance left");
  await page.keyboard.press("Control+A");
  await page.keyboard.type("12.5");
  await page.keyboard.press("Enter");
  await untilApp("walking: not still", (s) => s.still?.left === false, { received: 300 });
  const mountLeft = {
    path: "/api/calibration/mount",
    body: { leg: "left", subject: "e2e01", left_distance_above_ankle_cm: 12.5 },
    reason: /not still|angular velocity/,
  };
  await assertGuarded("Save left reference", mountLeft, async () => {
    assert.equal((await api(server.url, "/api/calibration")).left.mount, null, "saved while walking");
  });
  await shoot("Fitting-walking");
  // Feet held still (emulator): the same button now saves, with no override.
  await openView(2);
  await toggleFault("emulator: hold the feet off the ground", "feet off the ground", (s) => s.foot_state.left === "OffGround" && s.foot_state.right === "OffGround");
  await openView(1);
  await untilApp("still", (s) => s.still?.left === true, { received: 300 });
  const save = await clickTarget("Save left reference");
  assert.ok(!save.disabled, "Save is enabled standing still");
  const mounted = await until("mount reference saved", async () => {
    const c = await api(server.url, "/api/calibration");
    return c.left.mount ? c : null;
  }, 30_000);
  assert.equal(mounted.left.mount.distance_above_ankle_cm, 12.5);
  assert.deepEqual(mounted.overrides, [], "no override was needed");
  await shoot("Fitting");
  await clickTarget("Clear left mount");
  await until("mount cleared", async () => (await api(server.url, "/api/calibration")).left.mount === null, 30_000);

  step("Lacing");
  // ---- Lacing: feet off the ground, laces preloaded: one status, and the tare is accepted.
  await openView(2);
  const preloaded = await toggleFault(
    "emulator: lacing preload",
    "preload seen with the feet off the ground",
    (s) => s.raw_counts?.left?.[2] > 200 && s.foot_state.left === "OffGround",
  );
  // The tare averages the last half second on the server: let a second of preloaded stream pass.
  await untilApp("a second of preloaded samples", (s) => s.frames_received > preloaded.frames_received + 100);
  await shoot("Lacing");
  step("lacing: tare left");
  const tare = await clickTarget("Tare left");
  assert.ok(!tare.disabled, "Tare is enabled with the feet off the ground");
  const tared = await until("tare stored", async () => {
    const c = await api(server.url, "/api/calibration");
    return c.left.tare_taken_ms != null ? c : null;
  }, 30_000);
  assert.equal(tared.left.tare_counts.length, 4);
  assert.ok(tared.left.tare_counts[2] > 200, `the metatarsal preload is zeroed: ${tared.left.tare_counts}`);
  assert.deepEqual(tared.overrides, []);
  step("lacing: walking again, tare right refused");
  await clickTarget("emulator: lacing preload");
  await clickTarget("emulator: hold the feet off the ground");
  await untilApp("walking again", (s) => s.foot_state?.right === "Moving", { received: 400 });
  const tareRight = { path: "/api/calibration/tare", body: { leg: "right" }, reason: /not off the ground/ };
  await assertGuarded("Tare right", tareRight, async () => {
    assert.equal((await api(server.url, "/api/calibration")).right.tare_taken_ms, null, "tared while walking");
  });
  assertNoErrors(await hook(page), "lacing");

  step("Sessions");
  // ---- Sessions: record, with a marked event, the subject carried over from Fitting.
  await openView(3);
  await untilApp("subject carried over to the session form", (s) => s.session_subject === "e2e01", { frames: 10 });
  await clickTarget("Start recording");
  const recording = await untilApp("recording started", (s) => s.recording, { frames: 40 });
  const listed = await api(server.url, "/api/sessions");
  const row = listed.find((s) => s.id === recording.session_id);
  assert.equal(row?.status, "recording", JSON.stringify(listed));
  assert.equal(row.labels.subject, "e2e01", "subject carried over from Fitting");
  // A marked event during the recording goes to the server (an error would fail below).
  await page.keyboard.press("KeyM");
  await untilApp("event marked while recording", (s) => s.event_marks >= 2, { frames: 10 });
  await untilApp(`${RECORD_SECS} s recorded`, (s) => s.frames_received >= recording.frames_received + RECORD_SECS * 100);
  await shoot("Sessions");
  await clickTarget("Stop recording");
  await untilApp("recording stopped", (s) => s.recording === false, { frames: 40 });
  const done = await until("session complete on the server", async () => {
    const list = await api(server.url, "/api/sessions");
    const s = list.find((x) => x.id === recording.session_id);
    return s && s.status === "complete" ? s : null;
  }, 30_000);
  assert.ok(done.duration_secs > RECORD_SECS - 2, JSON.stringify(done));

  step("Models");
  // ---- Models: train from that session in the UI; the new model goes live and predicts.
  await openView(4);
  await clickTarget(`train ${recording.session_id}`);
  const before = (await hook(page)).active_model_id;
  await clickTarget("Train model");
  const trained = await until("the new model live", async () => {
    const s = await hook(page);
    return s?.active_model_id && s.active_model_id !== before && s.models >= 2 ? s : null;
  }, 180_000, 500);
  const models = await api(server.url, "/api/models");
  const model = models.find((m) => m.id === trained.active_model_id);
  assert.equal(model?.active, true, JSON.stringify(models));
  assert.deepEqual(model.sessions, [recording.session_id]);
  // Its held-out figures are stored and reach the Models view.
  const heel = model.eval?.channels?.heel_counts;
  assert.ok(heel && heel.nrmse > 0 && heel.nrmse < 1 && heel.coverage_2sigma >= 0 && heel.coverage_2sigma <= 1, JSON.stringify(model.eval));
  // A model trained by the server carries its ridge regressor, so at the default 100 ms
  // horizon it runs live, and is scored, as cip-trees (docs/method.md).
  assert.equal(model.eval.method, "cip-trees", JSON.stringify(model.eval));
  const shown = await untilApp("the new model's figures in the Models view", (s) => Number.isFinite(s.model_evals?.[trained.active_model_id]), { frames: 40 });
  assert.equal(shown.model_evals[trained.active_model_id], model.eval.mean.nrmse);
  metrics.trained_eval = model.eval.mean;
  await untilApp("predictions from the new model", (s) => s.predicting?.left && s.predicting?.right, { received: 3000 });
  await shoot("Models");

  step("Replay");
  // ---- Replay: pause, speed, scrub, end.
  await openView(3);
  await clickTarget(`Replay ${recording.session_id}`);
  await untilApp("replay running in the live view", (s) => s.replaying === recording.session_id && s.view === "Live", { frames: 40 });
  await afterFrames(3, "replay drawn");
  await shoot("Replay");
  await page.keyboard.press("Space");
  const paused = await untilApp("replay paused", (s) => s.replay_paused && s.paused, { frames: 10 });
  const still = await afterFrames(6, "paused replay");
  assert.equal(still.replay_position_secs, paused.replay_position_secs, "the replay clock stopped");
  await clickTarget("speed 4x");
  await untilApp("4x", (s) => s.replay_speed === 4, { frames: 10 });
  await clickTarget("Replay position", 0.5);
  const scrubbed = await untilApp(
    "scrubbed to the middle",
    (s) => Math.abs(s.replay_position_secs - done.duration_secs / 2) < done.duration_secs * 0.2,
    { frames: 10 },
  );
  assert.ok(scrubbed.history_len > 100, `history refilled: ${scrubbed.history_len}`);
  await page.keyboard.press("Space");
  // Half of the session left at 4x: a couple of seconds of replay clock.
  const { replay_notice: ended } = await untilApp("end notice", (s) => s.replay_notice, { timeoutMs: 120_000 });
  assert.match(ended, /ended/);

  step("Layout from 1024x700 to 1920x1080.");
  // ---- Layout from 1024x700 to 1920x1080: nothing off screen, nothing blank.
  await openView(0);
  for (const [w, h] of [[1024, 700], [1920, 1080]]) {
    const state = await resize(w, h);
    assertControlsOnScreen(state, `Live ${w}x${h}`);
    await shoot(`Live-${w}x${h}`);
  }

  const wasm = path.join(REPO, "static", "pkg", "gaitcast_web_bg.wasm");
  const js = path.join(REPO, "static", "pkg", "gaitcast_web.js");
  const wasmBytes = fs.readFileSync(wasm);
  metrics.bundle = {
    wasm_bytes: wasmBytes.length,
    wasm_gzip_bytes: zlib.gzipSync(wasmBytes, { level: 9 }).length,
    js_bytes: fs.statSync(js).size,
  };
  metrics.e2e_secs = (Date.now() - t0) / 1000;
  console.log(JSON.stringify(metrics, null, 2));
});
