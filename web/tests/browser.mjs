// Browser tests: the Trunk build in `dist/`, served on localhost, driven by Playwright in
// Debian's headless Chromium, once on WebGPU (SwiftShader) and once on the WebGL2 fallback.
//
//   node web/tests/browser.mjs [webgpu|webgl2]
//                                         (one backend, or both in turn; SA_BIN: the native
//                                          `sa`, default target/release/sa; scripts/test.sh
//                                          passes its test build, so the printed wasm/native
//                                          speed ratio is against that build)
//
// Prints the frame-time figures and time to first frame; exits non-zero on the first failure.

import { chromium } from 'playwright-core';
import { mkdtemp, writeFile } from 'node:fs/promises';
import { execFileSync } from 'node:child_process';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { SA, CHROMIUM, BASE_ARGS, serve, check, waitFor, open } from './common.mjs';

const BACKENDS = [
  // Headless Chromium shows a SwiftShader WebGPU canvas as blank in screenshots and in
  // toDataURL, so on WebGPU the test checks that frames are presented without errors and
  // reads pixels on the WebGL2 path only.
  { name: 'webgpu', expect: 'WebGPU', pixels: false,
    args: ['--enable-unsafe-webgpu', '--use-webgpu-adapter=swiftshader', '--enable-unsafe-swiftshader'] },
  { name: 'webgl2', expect: 'WebGL2', pixels: true, args: ['--enable-unsafe-swiftshader'] },
];

const state = (page) => page.evaluate(() => JSON.parse(window.saState()));

/// A PNG screenshot's RGBA pixels, decoded by the browser: { width, height, data }.
// The slowest frame's number and where its time went, as the page measured it.
function slowest(stats) {
  const f = stats.slowest_frame;
  if (!f) return 'no frame';
  const p = Object.entries(f.phases_ms).map(([k, v]) => `${k} ${v.toFixed(1)}`).join(', ');
  return `slowest frame #${f.index} ${f.work_ms.toFixed(1)} ms (${p})`;
}

async function decodePng(browser, png) {
  const p = await browser.newPage();
  const r = await p.evaluate(async (b64) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width; c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let bin = '';
    for (let i = 0; i < d.length; i += 8192) bin += String.fromCharCode(...d.subarray(i, i + 8192));
    return { width: c.width, height: c.height, b64: btoa(bin) };
  }, png.toString('base64'));
  await p.close();
  return { width: r.width, height: r.height, data: Buffer.from(r.b64, 'base64') };
}

/// Fraction of the canvas screenshot that is not the background colour.
async function nonBlankFraction(browser, png) {
  const { data: d } = await decodePng(browser, png);
  let lit = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i] + d[i + 1] + d[i + 2] > 120) lit++;
  return lit / (d.length / 4);
}

/// The lander's pixels (hull and legs, the only purple) in a canvas screenshot: how many, and
/// the topmost row they reach.
async function landerPixels(browser, png) {
  const { width, height, data: d } = await decodePng(browser, png);
  let count = 0, top = height;
  for (let i = 0; i < d.length; i += 4) {
    const [r, g, b] = [d[i], d[i + 1], d[i + 2]];
    if (b > 170 && b > r + 40 && r > g + 10 && r > 60) {
      count++;
      top = Math.min(top, Math.floor(i / 4 / width));
    }
  }
  return { count, top, height };
}

async function runBackend(backend, base, figures) {
  console.log(`\n== ${backend.name}`);
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: [...BASE_ARGS, ...backend.args] });
  const errors = [];
  try {
    // 1. It draws, on the expected backend.
    let page = await open(browser, `${base}?mode=human&seed=1`, errors);
    let s = await state(page);
    check(s.backend === backend.expect, `backend is ${backend.expect} (got ${s.backend})`);
    // Presenting starts at once; the wait allows for a machine busy starting other browsers.
    await waitFor(page, () => JSON.parse(window.saState()).presented > 10, 'frames to be presented', 15000);
    const presented = (await state(page)).presented;
    check(presented > 10, `frames are presented (${presented})`);
    if (backend.pixels) {
      const frac = await nonBlankFraction(browser, await page.locator('#game').screenshot());
      check(frac > 0.05, `the canvas is drawn (${(frac * 100).toFixed(1)}% lit pixels in a screenshot)`);
      // The lander starts at the top of Gymnasium's viewport: all of it must be on the
      // canvas from the first frames, below the time bar, on a laptop and on a phone.
      for (const viewport of [{ width: 900, height: 650 }, { width: 375, height: 667 }]) {
        const p = await open(browser, `${base}?mode=human&seed=1`, errors, viewport);
        const shot = await p.locator('#game').screenshot();
        const file = join(tmpdir(), `sa-lander-${viewport.width}x${viewport.height}.png`);
        await writeFile(file, shot);
        const px = await landerPixels(browser, shot);
        check(px.count > 40 && px.top > 2,
          `at ${viewport.width}x${viewport.height} the whole lander is on the canvas at the start (${px.count} pixels, topmost row ${px.top} of ${px.height}; ${file})`);
        // The banner sits over sky: nothing of the lander under it.
        const bannerBelow = await p.evaluate(() => {
          const b = document.querySelector('#banner').getBoundingClientRect();
          const c = document.querySelector('#game').getBoundingClientRect();
          return b.bottom - c.top;
        });
        check(px.top >= bannerBelow, `the banner (down to row ${bannerBelow.toFixed(0)}) covers none of the lander (topmost row ${px.top})`);
        if (viewport.width === 900) {
          // Main engine held for 4 s: the lander climbs far above the world's top; the view
          // keeps its scale and a marker under the time bar shows where it is, below the
          // banner.
          await p.locator('#game').focus();
          await p.keyboard.down('ArrowUp');
          await p.waitForTimeout(4000);
          const high = await landerPixels(browser, await p.locator('#game').screenshot());
          const y = (await state(p)).obs[1];
          await p.keyboard.up('ArrowUp');
          check(high.count > 20 && high.top >= bannerBelow,
            `a lander flown high (y ${y.toFixed(2)}) is still drawn, below the banner (${high.count} pixels, topmost row ${high.top})`);
        }
        await p.close();
      }
    }
    // The page's renderer on its own device, read back from an offscreen texture: the pixel
    // check that also works on WebGPU, whose headless canvas screenshots are blank.
    // Headless SwiftShader WebGPU rejects the readback's mapAsync ("A valid external Instance
    // reference no longer exists"), so it must succeed on WebGL2 and is reported on WebGPU.
    const readback = await page.evaluate(() => window.saPixelCheck());
    if (backend.pixels || !readback.startsWith('error')) {
      check(!readback.startsWith('error'), `the offscreen readback ran (${readback})`);
      const lit = JSON.parse(readback).lit_fraction;
      check(lit > 0.05, `the renderer draws on ${backend.expect} (${(lit * 100).toFixed(1)}% lit pixels read back)`);
    } else {
      console.log(`  known limitation: no pixel readback on headless SwiftShader WebGPU (${readback})`);
    }

    // 2. The up arrow fires the main engine: the change in vertical speed over the 40 ticks
    // from the moment the key goes down (or would), with and without it. Counted from the
    // press, since the game ticks from its first frame and a busy machine delays the press.
    // The change in vertical speed over the 40 ticks after `press` runs, and the state then.
    // On a busy machine the page may have ticked long before the press, so that the lander
    // reaches the ground inside the 40 ticks and a new episode starts (a free fall once read
    // +0.559): such a try is measured again on the page reloaded, after `release`.
    const change40 = async (p, press, release = async () => {}) => {
      for (let attempt = 0; attempt < 4; attempt++) {
        const before = await state(p);
        await press();
        await waitFor(p, (n) => JSON.parse(window.saState()).steps >= n, '40 ticks', 60000, before.steps + 40);
        const after = await state(p);
        if (after.episode === before.episode && after.outcomes.length === before.outcomes.length) {
          return { change: after.obs[3] - before.obs[3], after };
        }
        await release();
        await p.reload();
        await waitFor(p, () => document.querySelector('#app.ready'), 'the game to start again');
      }
      throw new Error('every try of the 40 ticks ran into the end of its episode');
    };
    const vyChange40 = async (hold) => {
      const p = await open(browser, `${base}?mode=human&seed=1`, errors);
      await p.locator('#game').focus();
      const { change } = await change40(p, async () => { if (hold) await p.keyboard.down('ArrowUp'); },
        async () => { if (hold) await p.keyboard.up('ArrowUp'); });
      if (hold) await p.keyboard.up('ArrowUp');
      await p.close();
      return change;
    };
    const [freeChange, thrustChange] = [await vyChange40(false), await vyChange40(true)];
    check(thrustChange > freeChange + 0.1,
      `the up arrow changes the motion (vy over 40 ticks ${freeChange.toFixed(3)} -> ${thrustChange.toFixed(3)})`);

    // 2a. The default mode (you with the copilot) waits for the pilot's first key, so the
    // copilot does not fly off alone while a visitor reads.
    {
      const p = await open(browser, `${base}?seed=1`, errors);
      await p.waitForTimeout(1500);
      const still = await state(p);
      const cue = await p.evaluate(() => {
        const e = document.querySelector('#countdown');
        return e.classList.contains('hidden') ? '' : e.textContent;
      });
      check(still.mode === 'human-copilot' && still.steps === 0 && /Press a key/.test(cue),
        `the default mode waits for a key (${still.steps} steps after 1.5 s; "${cue}")`);
      await p.locator('#game').focus();
      await p.keyboard.down('ArrowUp');
      await waitFor(p, () => JSON.parse(window.saState()).steps > 10, 'the flight to start', 20000);
      await p.keyboard.up('ArrowUp');
      const hidden = await p.evaluate(() => document.querySelector('#countdown').classList.contains('hidden'));
      check(hidden, 'a key starts the flight and the prompt goes');
      await p.close();
    }

    // 2b. A gamepad (a mocked navigator.getGamepads, standard mapping) through the same
    // controls table: d-pad up (button 12) fires the main engine.
    const padCtx = await browser.newContext();
    await padCtx.addInitScript(() => {
      window.__pad = {
        id: 'test pad', index: 0, connected: true, mapping: 'standard', timestamp: 0,
        axes: [0, 0, 0, 0], buttons: Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 })),
      };
      Object.setPrototypeOf(window.__pad, Gamepad.prototype);
      for (const b of window.__pad.buttons) Object.setPrototypeOf(b, GamepadButton.prototype);
      Object.defineProperty(navigator, 'getGamepads', { value: () => [window.__pad] });
    });
    const pp = await open(padCtx, `${base}?mode=human&seed=1`, errors);
    const pad = await change40(pp, () => pp.evaluate(() => { window.__pad.buttons[12].pressed = true; }));
    const padState = pad.after;
    check(pad.change > freeChange + 0.1 && padState.devices.includes('gamepad'),
      `a gamepad's d-pad up fires the main engine through the controls table (vy over 40 ticks ${freeChange.toFixed(3)} -> ${pad.change.toFixed(3)}; devices ${padState.devices})`);
    await padCtx.close();

    // 2c. A phone: on-screen buttons labelled with their controls, driven by pointer events,
    // so a held finger holds the main engine.
    const phone = await browser.newContext({ viewport: { width: 390, height: 800 }, isMobile: true, hasTouch: true });
    const tp = await open(phone, `${base}?mode=human&seed=1`, errors, { width: 390, height: 800 });
    const engine = tp.locator('#touch button[aria-label="main engine"]');
    check(await engine.isVisible(), 'a touch screen shows an on-screen "main engine" button');
    const labels = await tp.$$eval('#touch button', (bs) => bs.map((b) => b.getAttribute('aria-label')));
    check(labels.length === 4 && labels.includes('steer left'), `one button per control (${labels.join(', ')})`);
    const touch = await change40(tp, () => engine.dispatchEvent('pointerdown', { pointerId: 1, pointerType: 'touch', isPrimary: true }),
      () => engine.dispatchEvent('pointerup', { pointerId: 1, pointerType: 'touch', isPrimary: true }));
    const held = touch.after;
    check(touch.change > freeChange + 0.1 && held.devices.includes('touch') && (held.keys & 4) === 4,
      `holding the on-screen button fires the main engine (vy over 40 ticks ${touch.change.toFixed(3)}; devices ${held.devices})`);
    await engine.dispatchEvent('pointerup', { pointerId: 1, pointerType: 'touch', isPrimary: true });
    check(((await state(tp)).keys & 4) === 0, 'lifting the finger releases it');
    await phone.close();
    await page.close();

    // 3. The copilot alone lands or crashes, then trains after the episode; frame times meanwhile.
    page = await open(browser, `${base}?mode=copilot&seed=2`, errors);
    const before = (await state(page)).updates;
    await waitFor(page, () => JSON.parse(window.saState()).outcomes.length >= 1, 'an outcome', 90000);
    s = await state(page);
    check(['success', 'crash', 'out_of_bounds', 'landed_off_target', 'timeout'].includes(s.outcomes[0]),
      `the episode ends with an outcome (${s.outcomes[0]})`);
    await waitFor(page, (b) => { const t = JSON.parse(window.saState()); return t.updates > b && t.pending === 0; },
      'training to finish', 90000, before);
    s = await state(page);
    check(s.updates > before, `the copilot trained after the episode (${s.updates - before} updates)`);
    check(s.trains_in_worker && s.learner_ms.length > 0,
      `free play trains in the worker, off the page's thread (answers in ${s.learner_ms.map((m) => m.toFixed(0)).join(', ')} ms)`);
    const stats = JSON.parse(await page.evaluate(() => window.saFrameStats()));
    figures[backend.name] = stats;
    console.log(`  frames ${stats.frames}: work p50 ${stats.work_p50_ms.toFixed(2)} ms, p99 ${stats.work_p99_ms.toFixed(2)} ms, max ${stats.work_max_ms.toFixed(2)} ms; ` +
      `while training (${stats.training_frames} frames) p50 ${stats.training_work_p50_ms.toFixed(2)} ms, p99 ${stats.training_work_p99_ms.toFixed(2)} ms, max ${stats.training_work_max_ms.toFixed(2)} ms; ` +
      `interval p50 ${stats.interval_p50_ms.toFixed(1)} ms, p99 ${stats.interval_p99_ms.toFixed(1)} ms; first frame at ${stats.first_frame_ms.toFixed(0)} ms; ${slowest(stats)}`);

    // 4. Export gives files the native CLI loads.
    const dir = await mkdtemp(join(tmpdir(), 'sa-export-'));
    const downloads = [];
    page.on('download', (d) => downloads.push(d));
    await page.click('#export');
    await waitFor(page, () => /Exported/.test(document.querySelector('#message').textContent), 'the export');
    await page.waitForTimeout(300);
    check(downloads.length === 2, `export offers two files (${downloads.map((d) => d.suggestedFilename()).join(', ')})`);
    for (const d of downloads) await d.saveAs(join(dir, d.suggestedFilename()));
    const stem = join(dir, downloads[0].suggestedFilename().replace(/\.(safetensors|json)$/, ''));
    const input = Array(8).fill(0).concat([0, 1, 0, 0, 0, 0]).join(',');
    const q = JSON.parse(execFileSync(SA, ['copilot-q', '--weights', stem, `--input=${input}`]).toString());
    check(q.length === 6 && q.every(Number.isFinite), 'the native CLI loads the exported copilot');

    // 5. A corrupt file is refused with a message and changes nothing.
    const updatesBefore = (await state(page)).updates;
    await page.setInputFiles('#import', { name: 'broken.safetensors', mimeType: 'application/octet-stream', buffer: Buffer.from('not a weights file at all') });
    await waitFor(page, () => document.querySelector('#message.error'), 'the import error');
    const msg = await page.textContent('#message');
    check(/not loaded/.test(msg) && /unchanged/.test(msg), `a corrupt import shows: "${msg}"`);
    check((await state(page)).updates === updatesBefore, 'the copilot is unchanged after the bad import');

    // 6. Same seed, same actions: the page's trajectory hash equals the native one.
    const actions = Array.from({ length: 300 }, (_, i) => [4, 4, 3, 5, 1][i % 5]).join(',');
    const web = await page.evaluate((a) => window.saTrajectoryHash('lander', 7, a), actions);
    const native = execFileSync(SA, ['hash', '--scene', 'lander', '--seed', '7', `--actions=${actions}`]).toString().trim();
    check(web === native, `trajectory hash in the browser equals the native one (${web})`);

    // 7. Speed of the same work in the page (wasm32) and natively, measured now.
    if (backend.name === 'webgl2') {
      const web = JSON.parse(await page.evaluate(() => window.saSpeed(2)));
      const native = JSON.parse(execFileSync(SA, ['speed', '--seconds', '2', '--json']).toString());
      const ratio = (k) => (web[k] / native[k]).toFixed(2);
      figures.speed = { web, native };
      console.log(`  speed, wasm32 in the page / native (${SA}): lander steps ${web.lander_steps_per_s.toFixed(0)} / ${native.lander_steps_per_s.toFixed(0)} = ${ratio('lander_steps_per_s')}; ` +
        `quadrotor steps ${web.quadrotor_steps_per_s.toFixed(0)} / ${native.quadrotor_steps_per_s.toFixed(0)} = ${ratio('quadrotor_steps_per_s')}; ` +
        `copilot updates ${web.updates_per_s.toFixed(0)} / ${native.updates_per_s.toFixed(0)} = ${ratio('updates_per_s')}`);
      check(web.updates_per_s > 0 && web.lander_steps_per_s > 0, 'the page measured its speed');
    }
    await page.close();

    // 9. The Bayesian decoder: a simulated laggy pilot with the decoded copilot; the belief
    // moves off uniform and the frames stay within budget (printed, not timed).
    page = await open(browser, `${base}?mode=laggy-copilot&decoder=bayes&alpha=0.3&seed=2`, errors);
    await page.waitForTimeout(1500);
    s = await state(page);
    check(s.decoder === 'bayes', `decoder=bayes runs the Bayesian decoder (got ${s.decoder})`);
    const belief = s.belief || [];
    const top = Math.max(...belief.map((b) => b[1]));
    check(belief.length === 9 && top > 1 / 9 + 0.05, `the belief covers the nine pads and has moved (largest ${top.toFixed(3)})`);
    check(/Bayesian/.test(await page.textContent('#hud-copilot')), 'the HUD names the decoded copilot');
    const ds = JSON.parse(await page.evaluate(() => window.saFrameStats()));
    console.log(`  decoder=bayes, ${ds.frames} frames: work p50 ${ds.work_p50_ms.toFixed(2)} ms, p99 ${ds.work_p99_ms.toFixed(2)} ms, max ${ds.work_max_ms.toFixed(2)} ms (budget 20 ms); ${slowest(ds)}`);
    await page.close();

    // 9b. The LSTM decoder: one estimate of the pad's x, drawn as the belief, its frames
    // printed beside the Bayesian decoder's (the LSTM steps once per tick in the page).
    page = await open(browser, `${base}?mode=laggy-copilot&decoder=lstm&alpha=0.3&seed=2`, errors);
    await page.waitForTimeout(1500);
    s = await state(page);
    check(s.decoder === 'lstm', `decoder=lstm runs the LSTM decoder (got ${s.decoder})`);
    const estimate = (s.belief || [])[0];
    check((s.belief || []).length === 1 && Number.isFinite(estimate[0]) && Math.abs(estimate[0]) < 2,
      `the LSTM's estimate of the pad is one finite x (got ${JSON.stringify(s.belief)})`);
    check(/LSTM/.test(await page.textContent('#hud-copilot')), 'the HUD names the LSTM-decoded copilot');
    const ls = JSON.parse(await page.evaluate(() => window.saFrameStats()));
    console.log(`  decoder=lstm, ${ls.frames} frames: work p50 ${ls.work_p50_ms.toFixed(2)} ms, p99 ${ls.work_p99_ms.toFixed(2)} ms, max ${ls.work_max_ms.toFixed(2)} ms (budget 20 ms); ${slowest(ls)}`);
    figures[`decoders_${backend.name}`] = { bayes: ds, lstm: ls };
    await page.close();
    // 9c. The recurrent copilot: a fresh one assisting the laggy pilot, learning online;
    // its frames while training are printed against the 20 ms budget (not timed).
    page = await open(browser, `${base}?mode=laggy-copilot&copilot=recurrent&alpha=0.5&seed=2`, errors);
    await page.waitForTimeout(1500);
    // From scratch it learns once 1,000 steps are stored (about 20 s of flight).
    await waitFor(page, () => JSON.parse(window.saState()).updates > 0, 'the recurrent copilot to train', 120000);
    s = await state(page);
    check(s.recurrent === true, 'copilot=recurrent runs the recurrent copilot');
    check(/recurrent/.test(await page.textContent('#hud-copilot')), 'the HUD names the recurrent copilot');
    const rs = JSON.parse(await page.evaluate(() => window.saFrameStats()));
    console.log(`  copilot=recurrent, ${rs.frames} frames: work p50 ${rs.work_p50_ms.toFixed(2)} ms, p99 ${rs.work_p99_ms.toFixed(2)} ms, max ${rs.work_max_ms.toFixed(2)} ms; ` +
      `while training (${rs.training_frames} frames) p50 ${rs.training_work_p50_ms.toFixed(2)} ms, p99 ${rs.training_work_p99_ms.toFixed(2)} ms, max ${rs.training_work_max_ms.toFixed(2)} ms (budget 20 ms); ${slowest(rs)}`);
    figures[`recurrent_${backend.name}`] = rs;
    await page.close();

    // 9d. Intervention: no alpha, the HUD says so, and the copilot steps in only now and then.
    page = await open(browser, `${base}?mode=laggy-copilot&assist=intervention&seed=2`, errors);
    await page.waitForTimeout(1500);
    s = await state(page);
    check(/^intervention/.test(s.sharing), `assist=intervention shares by intervention (got ${s.sharing})`);
    check(/intervention/.test(await page.textContent('#hud-alpha')), 'the HUD shows no alpha under intervention');
    await page.close();
    // 9e. The diffusion copilot and IDA: no alpha (the HUD shows the level), the copilot's
    // action replaces the laggy pilot's now and then, nothing trains, and the frames' work
    // with 25 (diffusion) and 30 (IDA) denoising steps a tick is printed against the 20 ms
    // budget (slow-device.mjs measures them with the CPU throttled).
    for (const assist of ['diffusion', 'ida']) {
      page = await open(browser, `${base}?mode=laggy-copilot&assist=${assist}&seed=2`, errors);
      const s0 = await state(page);
      // The HUD says when the last tick's executed action was not the pilot's.
      await waitFor(page, () => document.querySelector('#hud-override').textContent === 'yes', `${assist} to act`, 30000);
      await page.waitForTimeout(2000);
      s = await state(page);
      check(s.sharing === assist, `assist=${assist} shares by ${assist} (got ${s.sharing}) and replaced the pilot's action (the HUD showed an override)`);
      check(/gamma/.test(await page.textContent('#hud-alpha')), `the HUD shows ${assist}'s level, not an alpha`);
      check(s.updates === s0.updates && s.pending === 0 && !s.trains_in_worker,
        `the diffusion copilot learns nothing online (${s0.updates} updates, then ${s.updates})`);
      const fs = JSON.parse(await page.evaluate(() => window.saFrameStats()));
      console.log(`  assist=${assist}, ${fs.frames} frames: work p50 ${fs.work_p50_ms.toFixed(2)} ms, p99 ${fs.work_p99_ms.toFixed(2)} ms, max ${fs.work_max_ms.toFixed(2)} ms (budget 20 ms); ${slowest(fs)}`);
      figures[`${assist}_${backend.name}`] = fs;
      await page.close();
    }
    for (const [q, name] of [['assist=bogus', 'assist'], ['assist=intervention&alpha=0.5', 'alpha'], ['copilot=lstm', 'copilot'],
      ['assist=diffusion&alpha=0.3', 'alpha'], ['assist=diffusion-7', 'assist']]) {
      const bad = await browser.newPage();
      await bad.goto(`${base}?${q}`);
      await waitFor(bad, () => document.querySelector('#loading.fatal'), 'the error message');
      check((await bad.textContent('#loading')).includes(`'${name}'`), `?${q} is refused naming '${name}'`);
      await bad.close();
    }
    const badDecoder = await browser.newPage();
    await badDecoder.goto(`${base}?scene=quadrotor&decoder=bayes`);
    await waitFor(badDecoder, () => document.querySelector('#loading.fatal'), 'the error message');
    check(/decoder/.test(await badDecoder.textContent('#loading')), 'a decoder the scene cannot have is reported');
    await badDecoder.close();

    // 8. A bad URL parameter is named on the page and nothing starts.
    const bad = await browser.newPage();
    await bad.goto(`${base}?alpha=2`);
    await waitFor(bad, () => document.querySelector('#loading.fatal'), 'the error message');
    check(/alpha/.test(await bad.textContent('#loading')), 'a bad URL parameter is reported');
    await bad.close();
    const misspelled = await browser.newPage();
    await misspelled.goto(`${base}?alhpa=0.5&mode=human`);
    await waitFor(misspelled, () => document.querySelector('#loading.fatal'), 'the error message');
    check(/alhpa.*did you mean 'alpha'/.test(await misspelled.textContent('#loading')),
      'a misspelled URL parameter is refused by name, with the nearest one suggested');
    await misspelled.close();

    // 11. The quadrotor's banner names the episode's target, with its colour, and says why
    // the episode ended. The optimal pilot knows the target (the page tells it, as the
    // banner tells a person) and lands this episode facing it (pinned natively by
    // the_optimal_pilot_lands_the_browser_tests_quadrotor_episode_facing_its_target).
    const quad = await open(browser, `${base}?scene=quadrotor&mode=optimal&seed=4`, errors);
    const task = await quad.textContent('#banner-task');
    const named = /^Land on the pad facing the (red chair|gray chair|white boards|door)\.$/.exec(task);
    check(named, `the quadrotor banner names the target ("${task}")`);
    const swatch = await quad.evaluate(() => getComputedStyle(document.getElementById('banner-swatch')).backgroundColor);
    check(/^rgb/.test(swatch) && swatch !== 'rgba(0, 0, 0, 0)', `the target's colour is shown (${swatch})`);
    await waitFor(quad, () => document.getElementById('banner-instruments').textContent.length > 0, 'the instruments');
    const instruments = await quad.textContent('#banner-instruments');
    check(/^altitude \d+\.\d\d m · heading \d{3}°$/.test(instruments), `the quadrotor's altitude and heading are shown ("${instruments}")`);
    await waitFor(quad, () => document.getElementById('banner-why').textContent.length > 0, 'the end of the episode', 60000);
    const why = await quad.textContent('#banner-why');
    check(named && why === `Landed on the pad facing the ${named[1]}.`, `a pilot that knows the target lands facing it, and the banner says so ("${why}")`);
    await quad.close();

    // 12. The quadrotor through its own camera (its default view, as in the paper): holding
    // the yaw key turns the room in the picture far more than the same time without it.
    if (backend.pixels) {
      const fpv = await open(browser, `${base}?scene=quadrotor&mode=human&seed=3`, errors);
      await fpv.locator('#game').focus();
      const shot = async () => decodePng(browser, await fpv.locator('#game').screenshot());
      const changed = (a, b) => {
        let n = 0;
        for (let i = 0; i < a.data.length; i += 4) {
          if (Math.abs(a.data[i] - b.data[i]) + Math.abs(a.data[i + 1] - b.data[i + 1]) + Math.abs(a.data[i + 2] - b.data[i + 2]) > 24) n++;
        }
        return n / (a.data.length / 4);
      };
      const still0 = await shot();
      await fpv.waitForTimeout(700);
      const still1 = await shot();
      await fpv.keyboard.down('KeyQ');
      await fpv.waitForTimeout(700);
      await fpv.keyboard.up('KeyQ');
      const turned = await shot();
      const [idle, yawed] = [changed(still0, still1), changed(still1, turned)];
      check(yawed > idle + 0.1, `yawing turns the first-person view (${(yawed * 100).toFixed(1)}% of pixels changed, ${(idle * 100).toFixed(1)}% without a key)`);
      const top = await open(browser, `${base}?scene=quadrotor&mode=human&seed=3&view=top`, errors);
      const map = await decodePng(browser, await top.locator('#game').screenshot());
      check(changed(map, still0) > 0.3, 'view=top shows the map instead');
      await top.close();
      await fpv.close();
    }

    // 10. The game's wasm cannot be fetched: the loading text says so and what to try.
    const noWasm = await browser.newPage();
    await noWasm.route('**/*.wasm', (route) => route.abort());
    await noWasm.goto(base);
    await waitFor(noWasm, () => document.querySelector('#loading.fatal'), 'the load-failure message');
    const failText = await noWasm.textContent('#loading');
    check(/could not start/.test(failText) && /Try reloading/.test(failText), `a failed wasm fetch is reported (${failText.slice(0, 80)}...)`);
    await noWasm.close();

    // 10b. The networks are files beside the wasm: one that cannot be fetched is named, and
    // nothing starts.
    const noNet = await browser.newPage();
    await noNet.route('**/copilots/*.safetensors', (route) => route.abort());
    await noNet.goto(base);
    await waitFor(noNet, () => document.querySelector('#loading.fatal'), 'the missing-network message');
    const netText = await noNet.textContent('#loading');
    check(/networks did not load/.test(netText) && /lander-noop\.safetensors/.test(netText), `a network that does not load is named (${netText.slice(0, 120)}...)`);
    await noNet.close();

    const unexpected = errors.filter((e) => !/alpha|decoder|not loaded|broken/.test(e));
    check(unexpected.length === 0, `no page errors (${unexpected.join(' | ')})`);
  } finally {
    await browser.close();
  }
}

// scripts/test.sh runs each backend in its own process, beside the study test: the checks
// mostly wait on the page's real-time frames, so three browsers share two cores.
const only = process.argv[2];
const chosen = only ? BACKENDS.filter((b) => b.name === only) : BACKENDS;
if (chosen.length === 0) {
  console.error(`unknown backend '${only}': webgpu or webgl2 (or none, for both)`);
  process.exit(2);
}
const server = await serve();
const base = `http://127.0.0.1:${server.address().port}/sub/study/`;
const figures = {};
let failed = false;
try {
  for (const b of chosen) await runBackend(b, base, figures);
} catch (e) {
  console.error(e.message);
  failed = true;
} finally {
  server.close();
}
await writeFile(join(tmpdir(), `sa-browser-figures${only ? `-${only}` : ''}.json`), JSON.stringify(figures, null, 2));
process.exit(failed ? 1 : 0);
