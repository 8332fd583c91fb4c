// End to end: the release server on emulated devices, the dashboard in headless Chromium
// (WebGL2 through SwiftShader), driven as a user would through the app's published click
// targets (window.__gaitcast.targets) and keys, checked through the app's hook and the API:
//
// - Live: phase estimates AND predictions must appear (fails otherwise), the cursor readout,
//   a PNG export (decoded and checked), a marked event, the egui CPU time per frame at
//   1440x900;
// - Fitting: "Save left reference" does nothing while the emulated subject walks (guarded),
//   then with the feet held still it saves (no override), and the mount is cleared again;
// - Lacing: with the feet off the ground and laces preloaded the status says so, the tare is
//   stored; walking again, the right tare is refused by the guard;
// - Sessions: records a session, the subject carried over from Fitting;
// - Models: trains a model from that session in the UI; it goes live and predicts;
// - Replay: pause (the replay clock stops), speed, scrub, and the end notice;
// - Layout at 1024x700 and 1920x1080.
// Screenshots of every step go to screenshots/; the test fails when a view is blank or the
// app reports an error.
import assert from "node:assert/strict";
import fs from "node:fs";
import path from "node:path";
import { after, before, test } from "node:test";
import zlib from "node:zlib";

import { chromium } from "playwright-core";

import { api, CHROMIUM, CHROMIUM_ARGS, decodePng, hook, imageStats, REPO, SCREENSHOT_DIR, sleep, startServer, until } from "./run.mjs";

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

async function target(name) {
  const state = await until(`click target "${name}"`, async () => {
    const s = await hook(page);
    return s?.targets?.[name] ? s : null;
  }, 10_000);
  const [x, y, w, h] = state.targets[name];
  return { x, y, w, h, cx: x + w / 2, cy: y + h / 2 };
}

/** Waits until the app has drawn at least one more frame (the hook is published every few). */
async function nextFrame(what) {
  const f0 = (await hook(page))?.frames_drawn ?? 0;
  await until(`a frame drawn (${what})`, async () => ((await hook(page))?.frames_drawn ?? 0) > f0, 30_000, 100);
}

/**
 * Clicks a published target as a hand does: move there, press, release, each seen by the app
 * in its own frame (software rendering under load draws about one frame a second, and a
 * press and release inside one frame can miss a widget laid out differently that frame).
 */
async function clickTarget(name, fraction = 0.5) {
  const t = await target(name);
  await page.mouse.move(t.x + t.w * fraction, t.cy);
  await nextFrame(`hover ${name}`);
  await page.mouse.down();
  await nextFrame(`press ${name}`);
  await page.mouse.up();
  await nextFrame(`release ${name}`);
}

async function openView(index) {
  const name = VIEWS[index];
  await page.focus("#gaitcast_canvas");
  await page.keyboard.press(`Digit${index + 1}`);
  await until(`view ${name}`, async () => (await hook(page))?.view === name, 10_000);
  await sleep(1000); // let plots fill and the fps meter settle
  return name;
}

/** Screenshots the page as `name`.png and fails when it is (nearly) one colour. */
async function shoot(name) {
  // Under load SwiftShader may take tens of seconds for one frame of the Live view.
  const png = await page.screenshot({ path: path.join(SCREENSHOT_DIR, `${name}.png`), timeout: 120_000 });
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

/** Clicks an emulator fault switch (a checkbox in Fitting/Lacing) and waits for `effect`. */
async function toggleFault(label, what, effect) {
  assert.equal((await api(server.url, "/api/status")).source, "emulator");
  await clickTarget(label);
  return until(`${label}: ${what}`, async () => {
    const s = await hook(page);
    return effect(s) ? s : null;
  }, 15_000);
}

test("a lab session through the dashboard: guarded fitting and lacing, record, train, replay", { timeout: 480_000 }, async () => {
  const t0 = Date.now();
  const step = (what) => console.log(`# ${((Date.now() - t0) / 1000).toFixed(1)} s: ${what}`);
  await page.goto(server.url + "/");
  const live = await until("connected with live frames", async () => {
    const loadError = await page.evaluate(() => window.__gaitcast_load_error ?? null);
    if (loadError) pageErrors.push(`load: ${loadError}`);
    const s = await hook(page);
    if (pageErrors.length) throw Object.assign(new Error(pageErrors.join("\n")), { fatal: true });
    return s?.connected && s.frames_received > 200 ? s : null;
  }, 60_000, 500);
  assertNoErrors(live, "start");

  step("Live");
  // ---- Live: the server trains a first model from emulated walking at start; its phase and
  // predictions MUST appear.
  const predicting = await until("phase estimates and predictions on both legs", async () => {
    const s = await hook(page);
    return s?.last_phase?.left != null && s?.last_phase?.right != null && s.predicting.left && s.predicting.right ? s : null;
  }, 60_000, 500);
  assert.ok(predicting.active_model_id, JSON.stringify(predicting));
  // The quality badge judges both legs once the estimator has a few strides.
  const judged = await until("a prediction-quality verdict on both legs", async () => {
    const s = await hook(page);
    return ["left", "right"].every((leg) => s?.quality?.[leg]?.level && s.quality[leg].level !== "Unknown") ? s : null;
  }, 20_000, 500);
  for (const leg of ["left", "right"]) {
    const q = judged.quality[leg];
    assert.ok(["Green", "Amber", "Red"].includes(q.level), JSON.stringify(q));
    assert.ok(Number.isFinite(q.nis), `the fit statistic reaches the badge: ${JSON.stringify(q)}`);
    assert.ok(q.reason.length > 10, JSON.stringify(q));
  }
  metrics.quality_at_start = judged.quality;
  await openView(0);
  // egui CPU per frame of the Live view at 1440x900 (BENCHMARKS.md).
  await page.setViewportSize({ width: 1440, height: 900 });
  await sleep(1500);
  const samples = [];
  for (let i = 0; i < 10; i++) {
    await sleep(500);
    const s = await hook(page);
    samples.push({ fps: s.fps, cpu: s.frame_cpu_ms, worst: s.worst_frame_interval_ms, history: s.history_len });
  }
  metrics.live_1440x900 = samples;
  await shoot("Live-1440x900");
  await page.setViewportSize({ width: 1280, height: 720 });
  await sleep(800);
  await shoot("Live");
  // Cursor readout of every series at the pointer.
  const plot = await target("plot left heel");
  await page.mouse.move(plot.cx, plot.cy);
  const readout = await until("cursor readout", async () => (await hook(page))?.readout, 5_000);
  assert.match(readout, /^t -\d\.\d\d s .*heel \S+ \(pred .*toe .*outer met\./, readout);
  // PNG export of the current view: a real PNG of the canvas, not blank.
  const [download] = await Promise.all([page.waitForEvent("download", { timeout: 90_000 }), clickTarget("Export PNG")]);
  const exported = fs.readFileSync(await download.path());
  const decoded = decodePng(exported);
  assert.ok(decoded.width >= 1000 && decoded.height >= 600, `${decoded.width}x${decoded.height}`);
  const exportStats = imageStats(exported);
  assert.ok(exportStats.distinctColours >= MIN_DISTINCT_COLOURS, JSON.stringify(exportStats));
  assert.match(download.suggestedFilename(), /^gaitcast-live-\d+\.png$/);
  // "Mark event" (key M) draws a marker; outside a recording it is not sent to the server.
  await page.keyboard.press("KeyM");
  await until("event marked", async () => (await hook(page))?.event_marks >= 1, 5_000);

  step("Fitting");
  // ---- Fitting: walking, the guard keeps the reference from being saved.
  await openView(1);
  await clickTarget("Subject");
  await page.keyboard.type("e2e01");
  await page.keyboard.press("Tab");
  await clickTarget("distance left");
  await page.keyboard.press("Control+A");
  await page.keyboard.type("12.5");
  await page.keyboard.press("Enter");
  await until("walking: not still", async () => (await hook(page))?.still?.left === false, 10_000);
  await clickTarget("Save left reference");
  await sleep(800);
  assert.equal((await api(server.url, "/api/calibration")).left.mount, null, "saved while walking");
  await shoot("Fitting-walking");
  // Feet held still (emulator): the same button now saves, with no override.
  await openView(2);
  await toggleFault("emulator: hold the feet off the ground", "feet off the ground", (s) => s.foot_state.left === "OffGround" && s.foot_state.right === "OffGround");
  await openView(1);
  await until("still", async () => (await hook(page))?.still?.left === true, 10_000);
  await clickTarget("Save left reference");
  const mounted = await until("mount reference saved", async () => {
    const c = await api(server.url, "/api/calibration");
    return c.left.mount ? c : null;
  }, 10_000);
  assert.equal(mounted.left.mount.distance_above_ankle_cm, 12.5);
  assert.deepEqual(mounted.overrides, [], "no override was needed");
  await shoot("Fitting");
  await clickTarget("Clear left mount");
  await until("mount cleared", async () => (await api(server.url, "/api/calibration")).left.mount === null, 10_000);

  step("Lacing");
  // ---- Lacing: feet off the ground, laces preloaded: one status, and the tare is accepted.
  await openView(2);
  await toggleFault("emulator: lacing preload", "preloaded", () => true);
  // The switch goes out at the end of the frame that saw the click; let it reach the
  // emulator and the preloaded samples fill the tare's half-second window.
  await sleep(3000);
  await nextFrame("preloaded samples drawn");
  await shoot("Lacing");
  step("lacing: tare left");
  await clickTarget("Tare left");
  const tared = await until("tare stored", async () => {
    const c = await api(server.url, "/api/calibration");
    return c.left.tare_taken_ms != null ? c : null;
  }, 10_000);
  assert.equal(tared.left.tare_counts.length, 4);
  assert.ok(tared.left.tare_counts[2] > 200, `the metatarsal preload is zeroed: ${tared.left.tare_counts}`);
  assert.deepEqual(tared.overrides, []);
  step("lacing: walking again, tare right refused");
  await clickTarget("emulator: lacing preload");
  await clickTarget("emulator: hold the feet off the ground");
  await until("walking again", async () => (await hook(page))?.foot_state?.right === "Moving", 15_000);
  await clickTarget("Tare right");
  await sleep(800);
  assert.equal((await api(server.url, "/api/calibration")).right.tare_taken_ms, null, "tared while walking");
  assertNoErrors(await hook(page), "lacing");

  step("Sessions");
  // ---- Sessions: record, with a marked event, the subject carried over from Fitting.
  await openView(3);
  await clickTarget("Start recording");
  const recording = await until("recording started", async () => {
    const s = await hook(page);
    return s?.recording ? s : null;
  }, 15_000);
  const listed = await api(server.url, "/api/sessions");
  const row = listed.find((s) => s.id === recording.session_id);
  assert.equal(row?.status, "recording", JSON.stringify(listed));
  assert.equal(row.labels.subject, "e2e01", "subject carried over from Fitting");
  await sleep(RECORD_SECS * 1000);
  await shoot("Sessions");
  await clickTarget("Stop recording");
  await until("recording stopped", async () => (await hook(page))?.recording === false, 15_000);
  const done = await until("session complete on the server", async () => {
    const list = await api(server.url, "/api/sessions");
    const s = list.find((x) => x.id === recording.session_id);
    return s && s.status === "complete" ? s : null;
  }, 15_000);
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
  }, 60_000, 500);
  const models = await api(server.url, "/api/models");
  const model = models.find((m) => m.id === trained.active_model_id);
  assert.equal(model?.active, true, JSON.stringify(models));
  assert.deepEqual(model.sessions, [recording.session_id]);
  // Its held-out figures are stored and reach the Models view.
  const heel = model.eval?.channels?.heel_counts;
  assert.ok(heel && heel.nrmse > 0 && heel.nrmse < 1 && heel.coverage_2sigma >= 0 && heel.coverage_2sigma <= 1, JSON.stringify(model.eval));
  const shown = await until("the new model's figures in the Models view", async () => {
    const s = await hook(page);
    return Number.isFinite(s?.model_evals?.[trained.active_model_id]) ? s : null;
  }, 10_000);
  assert.equal(shown.model_evals[trained.active_model_id], model.eval.mean.nrmse);
  metrics.trained_eval = model.eval.mean;
  await until("predictions from the new model", async () => {
    const s = await hook(page);
    return s?.predicting?.left && s?.predicting?.right ? s : null;
  }, 30_000, 500);
  await sleep(800);
  await shoot("Models");

  step("Replay");
  // ---- Replay: pause, speed, scrub, end.
  await openView(3);
  await clickTarget(`Replay ${recording.session_id}`);
  await until("replay running in the live view", async () => {
    const s = await hook(page);
    return s?.replaying === recording.session_id && s.view === "Live" ? s : null;
  }, 20_000);
  await sleep(1500);
  await shoot("Replay");
  await page.keyboard.press("Space");
  const paused = await until("replay paused", async () => {
    const s = await hook(page);
    return s?.replay_paused && s.paused ? s : null;
  }, 5_000);
  await sleep(1500);
  const still = await hook(page);
  assert.equal(still.replay_position_secs, paused.replay_position_secs, "the replay clock stopped");
  await clickTarget("speed 4x");
  await until("4x", async () => (await hook(page))?.replay_speed === 4, 5_000);
  await clickTarget("Replay position", 0.5);
  const scrubbed = await until("scrubbed to the middle", async () => {
    const s = await hook(page);
    return Math.abs(s.replay_position_secs - done.duration_secs / 2) < done.duration_secs * 0.2 ? s : null;
  }, 5_000);
  assert.ok(scrubbed.history_len > 100, `history refilled: ${scrubbed.history_len}`);
  await page.keyboard.press("Space");
  const ended = await until("end notice", async () => (await hook(page))?.replay_notice, 20_000);
  assert.match(ended, /ended/);

  step("Layout from 1024x700 to 1920x1080.");
  // ---- Layout from 1024x700 to 1920x1080.
  await openView(0);
  for (const [w, h] of [[1024, 700], [1920, 1080]]) {
    await page.setViewportSize({ width: w, height: h });
    await sleep(1200);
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
