// Drives swarmrt's run page in headless Chromium and prints what it saw as one JSON
// object; the assertions are the Rust tests' (tests/e2e/view.rs, bench/view.py).
//
//   node drive.mjs PLAN_JSON
//
// PLAN: { url, width?, height?, steps?: [k…], click_miss?: bool, watch?: {agent, step},
//         screenshot?: file, screenshot_step?: k, pick?: agent, fps_seconds?: s, fps_speed?: x (4),
//         live?: bool, live_timeout_s?: s, wait_for_server?: bool }
import { chromium } from "playwright-core";

const plan = JSON.parse(process.argv[2]);
const out = { errors: [] };
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
try {
  const page = await browser.newPage({ viewport: { width: plan.width || 1400, height: plan.height || 900 } });
  page.on("pageerror", (e) => out.errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") out.errors.push(m.text()); });
  const requests = [];
  page.on("request", (r) => requests.push(r.url()));
  // A live run's server may not be up yet (the benchmark starts the browser first).
  for (let tries = 0; ; tries++) {
    try { await page.goto(plan.url); break; } catch (e) {
      if (!plan.wait_for_server || tries > 600) throw e;
      await new Promise((r) => setTimeout(r, 100));
    }
  }
  await page.waitForFunction(() => window.swarmView && window.swarmView.ready, null, { timeout: 60000, polling: 100 });
  if (plan.live) {
    // Steps arrive while the run runs, then the end.
    await page.waitForFunction(() => window.swarmView.steps >= 10, null, { timeout: 60000, polling: 250 });
    out.live_steps_seen = await page.evaluate(() => window.swarmView.steps);
    out.live_ended_then = await page.evaluate(() => window.swarmView.ended);
    await page.waitForFunction(() => window.swarmView.ended, null, { timeout: (plan.live_timeout_s || 60) * 1000, polling: 250 });
    out.live_final = await page.evaluate(() => ({ steps: window.swarmView.steps, step: window.swarmView.step, frames: window.swarmView.frames }));
  }
  const info = () => page.evaluate(() => ({ agents: window.swarmView.agents, steps: window.swarmView.steps, drawn: window.swarmView.drawn, step: window.swarmView.step }));
  Object.assign(out, await info());
  // What the canvas shows: pixels that are not the background.
  const lit = () => page.evaluate(() => {
    const c = document.getElementById("scene");
    const t = document.createElement("canvas"); t.width = c.width; t.height = c.height;
    const x = t.getContext("2d"); x.drawImage(c, 0, 0);
    const d = x.getImageData(0, 0, t.width, t.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 16) + Math.abs(d[i + 1] - 20) + Math.abs(d[i + 2] - 24) > 30) n++;
    return n;
  });
  // The colour drawn at agent i's place on screen.
  const pixelAt = (i) => page.evaluate((i) => {
    const s = window.swarmView.screen(i); if (!s) return null;
    const c = document.getElementById("scene"), r = c.getBoundingClientRect(), dpr = c.width / r.width;
    const t = document.createElement("canvas"); t.width = c.width; t.height = c.height;
    const x = t.getContext("2d"); x.drawImage(c, 0, 0);
    const d = x.getImageData(Math.round(s[0] * dpr), Math.round(s[1] * dpr), 1, 1).data;
    return [d[0], d[1], d[2]];
  }, i);
  out.lit_pixels = await lit();
  out.at_steps = [];
  for (const k of plan.steps || []) {
    await page.evaluate((k) => window.swarmView.setStep(k), k);
    out.at_steps.push(await page.evaluate((k) => ({
      step: window.swarmView.step,
      positions: Array.from({ length: window.swarmView.agents }, (_, i) => window.swarmView.position(i, k)),
      screen0: window.swarmView.screen(0),
    }), k));
  }
  if (plan.click_miss) {
    const m = await page.evaluate(() => window.swarmView.misses()[Math.floor(window.swarmView.misses().length / 2)]);
    if (m) {
      await page.evaluate(() => window.swarmView.setStep(0));
      const box = await page.locator("#timeline").boundingBox();
      const x = await page.evaluate((k) => window.swarmView.timelineX(k), m.step);
      const y = await page.evaluate(() => window.swarmView.laneY(2));
      await page.mouse.click(box.x + x, box.y + y);
      out.clicked_miss = { miss_step: m.step, step_after: await page.evaluate(() => window.swarmView.step) };
    }
  }
  if (plan.watch) {
    const { agent, step } = plan.watch;
    await page.evaluate((k) => window.swarmView.setStep(k), step);
    out.watched = {
      status: await page.evaluate(([i, k]) => window.swarmView.status(i, k), [agent, step]),
      pixel: await pixelAt(agent),
      frozen_colour: await page.evaluate(() => window.swarmView.colour("frozen")),
      on_time_colour: await page.evaluate(() => window.swarmView.colour("on time")),
    };
  }
  if (plan.fps_seconds) {
    await page.evaluate((v) => { window.swarmView.setStep(0); window.swarmView.play(v); }, plan.fps_speed || 4);
    const f0 = await page.evaluate(() => window.swarmView.frames);
    const t0 = Date.now();
    await page.waitForTimeout(plan.fps_seconds * 1000);
    const f1 = await page.evaluate(() => window.swarmView.frames);
    out.fps = (f1 - f0) / ((Date.now() - t0) / 1000);
    out.played_to = await page.evaluate(() => window.swarmView.step);
  }
  if (plan.screenshot) {
    await page.evaluate(() => { window.swarmView.pause(); });
    if (plan.screenshot_step != null) await page.evaluate((k) => window.swarmView.setStep(k), plan.screenshot_step);
    if (plan.pick != null) await page.evaluate((i) => window.swarmView.pick(i), plan.pick);
    await page.screenshot({ path: plan.screenshot });
  }
  out.outside_requests = requests.filter((u) => !u.startsWith("file:") && !u.startsWith("data:") && !u.startsWith(new URL(plan.url).origin)).length;
} catch (e) {
  out.errors.push(String(e));
} finally {
  await browser.close();
}
console.log(JSON.stringify(out));
