// A participant's slow laptop, measured (not part of scripts/test.sh: about five minutes).
// Chromium's CPU is throttled (Emulation.setCPUThrottlingRate, SA_THROTTLE, default 4) on
// the page's main thread; the same command is sent to the learner's worker, which Chromium
// 156 accepts without slowing it (the learner's times printed tell); a copy of `lander-paper` at 2 practice and 4 episodes per block is flown with
// scripted key presses at full episode length (the copilot learns once its replay holds
// 1,000 steps), with one reload in the middle of the first test block. Printed: every
// episode's pause, its wait for the learner and its real-time factor, the learner's time
// per episode, and the frames' work while the copilot trains against the others'. Checked:
// the session replays bit for bit (`sa rehearse --replay`) to the learner the page
// stored, every `realtime` is at least 0.97, the mean pause is at most 3 s and alone and
// assisted are within 10% of each other, the break after the reload is kept, and frames
// while the copilot trains have a p99 at most 1.2 times the others' (or at most 20 ms).
// Then free play with the diffusion copilot and with IDA at the same throttle, its frames'
// work printed against the 20 ms budget.
//
//   node web/tests/slow-device.mjs      (after `trunk build --release`; SA_BIN: the native `sa`)

import { chromium } from 'playwright-core';
import { mkdtemp, readFile } from 'node:fs/promises';
import { execFileSync } from 'node:child_process';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { SA, DIST, CHROMIUM, BASE_ARGS, WEBGL2_ARGS, serve, check, waitFor, open, throttle } from './common.mjs';

const RATE = Number(process.env.SA_THROTTLE ?? 4);
const study = (page) => page.evaluate(() => JSON.parse(window.saStudy()));
const state = (page) => page.evaluate(() => JSON.parse(window.saState()));

const def = JSON.parse(await readFile(join(DIST, 'studies', 'lander-paper.json'), 'utf8'));
const server = await serve({ '/studies/lander-paper.json': JSON.stringify({ ...def, url_overrides: ['*'] }) });
const base = `http://127.0.0.1:${server.address().port}/sub/study/`;
const browser = await chromium.launch({ executablePath: CHROMIUM, args: [...BASE_ARGS, ...WEBGL2_ARGS] });
const ctx = await browser.newContext({ viewport: { width: 1000, height: 600 }, acceptDownloads: true });
const work = await mkdtemp(join(tmpdir(), 'sa-slow-'));
const errors = [];
let failed = false;
try {
  const url = `${base}?study=lander-paper&practice=2&episodes=4&pause_blocks=3&participant=S1`;
  let throttled = () => 0;
  let page = await open(ctx, url, errors, undefined, async (p) => { throttled = await throttle(p, RATE); });
  let reloaded = false;
  let breakKept = null;
  const stats = [];
  const learnerMs = [];
  for (let guard = 0; guard < 20000; guard++) {
    const s = await study(page);
    const st = s.stage.stage;
    if (st === 'complete') break;
    if (!reloaded && st === 'block' && s.stage.block === 1 && s.stage.episode === 1 && s.playing) {
      // The frames and the learner's times so far, before the reload forgets them.
      stats.push(JSON.parse(await page.evaluate(() => window.saFrameStats())));
      learnerMs.push(...(await state(page)).learner_ms);
      await waitFor(page, () => JSON.parse(window.saStudy()).pending_writes === 0, 'the writes to commit');
      await page.reload();
      await waitFor(page, () => document.querySelector('#app.ready') && window.saStudy, 'the page to come back');
      reloaded = true;
      const after = await study(page);
      check(after.resumed && after.stage.block === 1 && after.stage.episode === 1, `the reload resumed at block 1, episode 2 (${JSON.stringify(after.stage)})`);
      continue;
    }
    if (st === 'consent') await page.click('#study-consent');
    else if (st === 'instructions') await page.click('#study-instructed');
    else if (st === 'questionnaire') {
      const names = await page.$$eval('#study-form input[type=radio]', (els) => [...new Set(els.map((e) => e.name))]);
      for (const n of names) await page.check(`input[name="${n}"][value="4"]`);
      await page.click('#study-submit');
    } else if (st === 'block' && !s.playing && !s.closing) {
      if (s.stage.episode === 0 && s.stage.block > 0) {
        // A block's card waits for its break before its button works, after the reload too.
        const disabled = await page.$eval('#study-start', (b) => b.disabled).catch(() => null);
        if (reloaded && breakKept === null && s.stage.block === 2) breakKept = disabled;
      }
      await page.waitForSelector('#study-start:not([disabled])', { timeout: 60000 });
      await page.click('#study-start');
    } else if (st === 'block' && s.playing) {
      await page.keyboard.down('ArrowUp');
      await page.waitForTimeout(180);
      await page.keyboard.up('ArrowUp');
      await page.waitForTimeout(160);
      continue;
    }
    await page.waitForTimeout(100);
  }
  stats.push(JSON.parse(await page.evaluate(() => window.saFrameStats())));
  learnerMs.push(...(await state(page)).learner_ms);
  const s = await study(page);
  check(s.stage.stage === 'complete', 'the study completed');
  const dl = page.waitForEvent('download');
  await page.click('#study-json');
  const file = join(work, 'S1.json');
  await (await dl).saveAs(file);
  const session = JSON.parse(await readFile(file, 'utf8'));
  const eps = session.episodes;

  console.log(`\n== ${RATE}x CPU throttle on the page's main thread (the command also sent to ${throttled()} worker(s))`);
  const gaps = {};
  for (let i = 0; i < eps.length; i++) {
    const e = eps[i];
    const prev = eps[i - 1];
    const gap = prev && prev.block === e.block ? e.started_at_ms - prev.ended_at_ms : null;
    const reloadGap = reloaded && e.block === 1 && e.episode === 1;
    if (gap !== null && !reloadGap) (gaps[e.condition] ??= []).push(gap);
    console.log(`  block ${e.block} ${e.condition.padEnd(13)} episode ${e.episode}: ${e.length} steps, ${e.outcome}, ` +
      `realtime ${e.realtime?.toFixed(3)}, pause before ${gap === null ? '-' : `${gap.toFixed(0)} ms`}${reloadGap ? ' (the reload)' : ''}, ` +
      `waited for the learner ${e.learner_wait_ms?.toFixed(0)} ms, updates ${e.copilot_updates ?? '-'}`);
  }
  const mean = (xs) => xs.reduce((x, y) => x + y, 0) / xs.length;
  const alone = mean(gaps['pilot'] ?? [NaN]);
  const assisted = mean(gaps['pilot-copilot'] ?? [NaN]);
  const all = mean([...(gaps['pilot'] ?? []), ...(gaps['pilot-copilot'] ?? [])]);
  console.log(`  learner per episode: ${learnerMs.map((m) => m.toFixed(0)).join(', ')} ms`);
  for (const f of stats) {
    console.log(`  frames ${f.frames}: work p99 ${f.work_p99_ms.toFixed(2)} ms; while training (${f.training_frames}) p99 ` +
      `${f.training_work_p99_ms.toFixed(2)} ms, others p99 ${f.other_work_p99_ms.toFixed(2)} ms; interval p99 ${f.interval_p99_ms.toFixed(1)} ms`);
  }

  const out = execFileSync(SA, ['rehearse', '--replay', file]).toString().trim();
  const hash = (out.match(/learner ([0-9a-f]{16})/) || [])[1];
  check(/replay bit for bit/.test(out) && hash === s.learner_hash, `${out} (the page stored learner ${s.learner_hash})`);
  check(eps.some((e) => e.learned) && eps.some((e, i) => i > 0 && e.copilot_updates > eps[i - 1].copilot_updates),
    'the copilot learned in the assisted block');
  const slowest = Math.min(...eps.map((e) => e.realtime ?? 1));
  check(slowest >= 0.97, `every episode's realtime is at least 0.97 (lowest ${slowest.toFixed(3)})`);
  check(all <= 3000, `the mean pause is at most 3 s (${all.toFixed(0)} ms)`);
  check(Math.abs(alone - assisted) <= 0.1 * Math.min(alone, assisted),
    `alone and assisted pauses are within 10% (${alone.toFixed(0)} and ${assisted.toFixed(0)} ms)`);
  check(breakKept === true, 'the block card after the reload waits for its break');
  for (const f of stats.filter((f) => f.training_frames > 0)) {
    check(f.training_work_p99_ms <= Math.max(20, 1.2 * f.other_work_p99_ms),
      `frames while the copilot trains: p99 ${f.training_work_p99_ms.toFixed(2)} ms against ${f.other_work_p99_ms.toFixed(2)} ms`);
  }
  // Free play with the diffusion copilot and with IDA at the same throttle: 25 and 30
  // denoising steps a tick on the main thread, printed against the 20 ms budget.
  for (const assist of ['diffusion', 'ida']) {
    const free = await open(ctx, `${base}?mode=laggy-copilot&assist=${assist}&seed=2`, errors, undefined,
      async (p) => { await throttle(p, RATE); });
    await free.waitForTimeout(4000);
    const f = JSON.parse(await free.evaluate(() => window.saFrameStats()));
    console.log(`  free play, assist=${assist}, ${RATE}x: ${f.frames} frames, work p50 ${f.work_p50_ms.toFixed(2)} ms, p99 ${f.work_p99_ms.toFixed(2)} ms, max ${f.work_max_ms.toFixed(2)} ms (budget 20 ms)`);
    await free.close();
  }
  const unexpected = errors.filter((e) => !/Failed to load resource|net::ERR/.test(e));
  check(unexpected.length === 0, `no page errors (${unexpected.join(' | ')})`);
} catch (e) {
  console.error(e.message);
  failed = true;
} finally {
  await browser.close();
  server.close();
}
process.exit(failed ? 1 : 0);
