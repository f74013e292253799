// The jsPsych plugin in the demo timeline (dist/jspsych/), as a participant runs it: jsPsych's
// consent and instructions, the plugin's practice and two counterbalanced blocks flown with
// scripted key presses, a reload in the last block (the timeline starts again: the blocks
// flown end at once with their stored records, the last resumes at its episode), the Likert
// items, the end. The exported jsPsych data then replays natively bit for bit and `sa
// analyze` reports it; the receiver (`sa receive`) got every episode as it was flown, the
// same records; bad plugin parameters end the trial with a message, not a blank canvas.
//
//   node web/tests/jspsych.mjs        (after trunk build; SA_BIN names the native sa)

import { chromium } from 'playwright-core';
import { execFileSync } from 'node:child_process';
import { mkdtemp, readFile, readdir, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { SA, DIST, CHROMIUM, BASE_ARGS, WEBGL2_ARGS, serve, check, waitFor, startReceiver } from './common.mjs';


// The shipped study is locked; the test shortens it through the page's address, so it
// serves a copy that opens every field (as the study test does), sending to a receiver.
const def = JSON.parse(await readFile(join(DIST, 'studies', 'lander-jspsych.json'), 'utf8'));
const work = await mkdtemp(join(tmpdir(), 'sa-jspsych-'));
const uploads = join(work, 'uploads');
const served = {};
const server = await serve(served);
const origin = `http://127.0.0.1:${server.address().port}`;
const receiver = await startReceiver(uploads, origin);
served['/studies/lander-jspsych.json'] = JSON.stringify({ ...def, url_overrides: ['*'], upload: { url: receiver.url } });
const base = `${origin}/sub/study/`;
const short = 'practice=1&episodes=2&max_steps=60&pause_episodes=0.2&pause_blocks=0.3';
const browser = await chromium.launch({ executablePath: CHROMIUM, args: [...BASE_ARGS, ...WEBGL2_ARGS] });
const errors = [];

const saState = (page) => page.evaluate(() => (window.saStudy ? JSON.parse(window.saStudy()) : null));
const trialType = (page) => page.evaluate(() => window.saJsPsych?.getCurrentTrial()?.type?.info?.name ?? null);

// An element of the trial just ended may go between finding and clicking it (jsPsych clears
// the display element, a block's card is replaced): the walk then looks again.
const gone = (e) => {
  if (/not attached|Timeout|detached|closed/.test(String(e))) return;
  throw e;
};

// Walks the timeline until `until(page)` says so (or its end): jsPsych's buttons, the
// Likert items, and the game's blocks flown with the arrow keys.
async function walk(page, until) {
  for (let guard = 0; guard < 600; guard++) {
    if (await page.evaluate(() => window.saData !== undefined)) return 'end';
    if (until && (await until(page))) return 'until';
    const type = await trialType(page);
    if (type === 'html-button-response') {
      await page.click('.jspsych-btn', { timeout: 3000 }).catch(gone);
    } else if (type === 'survey-likert') {
      try {
        const names = await page.$$eval('input[type=radio]', (els) => [...new Set(els.map((e) => e.name))]);
        for (const [i, n] of names.entries()) await page.check(`input[name="${n}"][value="${(i + 3) % 7}"]`, { timeout: 3000 });
        await page.click('#jspsych-survey-likert-next', { timeout: 3000 });
      } catch (e) { gone(e); }
    } else if (type === 'shared-autonomy') {
      const s = await saState(page);
      if (s && s.stage.stage === 'block' && !s.playing && !s.closing) {
        const start = await page.$('#study-start:not([disabled])');
        if (start) await start.click({ timeout: 3000 }).catch(gone);
      } else if (s && s.playing) {
        await page.keyboard.down('ArrowUp');
        await page.waitForTimeout(160);
        await page.keyboard.up('ArrowUp');
      }
    }
    await page.waitForTimeout(120);
  }
  throw new Error('the timeline did not end');
}

try {
  console.log('\n== the demo timeline, flown with a reload in its last block');
  const ctx = await browser.newContext({ viewport: { width: 1000, height: 650 }, acceptDownloads: true });
  const page = await ctx.newPage();
  page.on('pageerror', (e) => errors.push(String(e)));
  const url = `${base}jspsych/?participant=J1&${short}`;
  await page.goto(url);
  // Into the last block (block 2), one episode flown: then reload.
  await walk(page, async (p) => {
    const s = await saState(p);
    return s && s.stage.stage === 'block' && s.stage.block === 2 && s.stage.episode === 1;
  });
  const before = await saState(page);
  check(before.episodes === 4, `before the reload: practice, block 1 and one episode of block 2 are stored (${before.episodes} episodes)`);
  await page.reload();
  let resumed = null;
  const end = await walk(page, async (p) => {
    const s = await saState(p);
    if (s && s.stage.stage === 'block' && s.stage.block === 2 && resumed === null) resumed = s.stage.episode;
    return false;
  });
  check(end === 'end', 'the timeline runs to its end');
  check(resumed === 1, `after the reload the last block resumes at its second episode (episode index ${resumed})`);
  const data = JSON.parse(await page.evaluate(() => window.saData));
  const trials = data.filter((t) => t.trial_type === 'shared-autonomy');
  check(trials.length === 3 && trials.map((t) => t.sa_block).join() === '0,1,2',
    `the export after the reload holds the three blocks (${trials.map((t) => `${t.sa_block}${t.sa_resumed ? ' read back' : ''}`).join(', ')})`);
  check(trials[0].sa_resumed && trials[1].sa_resumed && !trials[2].sa_resumed,
    'the blocks flown before the reload are read back from the browser, the last is flown');
  check(trials.reduce((n, t) => n + t.sa_episodes, 0) === 5, 'every episode is in the export (1 + 2 + 2)');
  const visits = JSON.parse(trials[2].sa_piece).visits;
  check(visits === 2, `the session counts two visits, the first load and the reload, not one per trial (${visits})`);
  const conditions = trials.slice(1).map((t) => t.sa_condition).sort().join();
  check(conditions === 'pilot,pilot-copilot', `the two blocks are the study's two conditions (${conditions})`);
  check(data.filter((t) => t.trial_type === 'survey-likert').length >= 1, 'the Likert answers are in jsPsych\'s data');
  const file = join(work, 'jspsych-data.json');
  await writeFile(file, JSON.stringify(data));

  console.log('\n== the export, natively');
  const replay = execFileSync(SA, ['rehearse', '--replay', file]).toString().trim();
  check(/5 episodes .* replay bit for bit/.test(replay), `sa rehearse --replay: ${replay}`);
  const out = join(work, 'report');
  // Headless Chromium names itself so, which the screening flags: counted with --include-suspect.
  const report = execFileSync(SA, ['analyze', '--include-suspect', file, '--out', out]).toString();
  check(/# lander \(1 participant; studies: lander-jspsych\)/.test(report),
    'sa analyze reports the jsPsych session (1 participant, lander-jspsych)');
  const episodesCsv = await readFile(join(out, 'episodes.csv'), 'utf8');
  check(episodesCsv.trim().split('\n').length === 1 + 5, 'sa analyze counts its 5 episodes');

  console.log('\n== what the receiver got as the blocks were flown');
  // Every episode went to `sa receive` as it was flown (the study file's upload), so the
  // records do not depend on jsPsych's data at the end: the receiver's session log gives
  // the same episodes, replayed the same.
  const logs = join(uploads, 'lander-jspsych', 'sessions');
  let log = null;
  for (let i = 0; i < 100 && !log; i++) {
    const names = await readdir(logs).catch(() => []);
    const text = names.length ? await readFile(join(logs, names[0]), 'utf8') : '';
    if ((text.match(/"episode":/g) || []).length >= 5 && /"completed_at":"/.test(text)) log = join(logs, names[0]);
    else await new Promise((r) => setTimeout(r, 200));
  }
  check(log !== null, 'the receiver holds the session, complete, with its 5 episodes');
  const fromReceiver = execFileSync(SA, ['analyze', '--include-suspect', uploads, '--out', join(work, 'report-receiver')]).toString();
  check(/# lander \(1 participant; studies: lander-jspsych\)/.test(fromReceiver), 'sa analyze reads it from the receiver');
  const a = (await readFile(join(out, 'episodes.csv'), 'utf8'));
  const b = (await readFile(join(work, 'report-receiver', 'episodes.csv'), 'utf8'));
  check(a === b, 'the receiver\'s episodes are the jsPsych export\'s, row for row');

  console.log('\n== bad plugin parameters');
  for (const [q, word] of [['episodes=-1', 'episodes'], ['conditions=bogus', 'bogus'], ['study=no-such-study', 'no-such-study']]) {
    const p = await ctx.newPage();
    const failures = [];
    p.on('pageerror', (e) => failures.push(String(e)));
    await p.goto(`${base}jspsych/?participant=J9&${q}`);
    await p.click('.jspsych-btn');
    await p.click('.jspsych-btn');
    await waitFor(p, () => document.querySelector('.shared-autonomy-error'), `the message for ${q}`, 30000);
    const msg = await p.textContent('.shared-autonomy-error');
    check(msg.includes(word), `${q}: the trial ends with "${msg.slice(0, 140)}…"`);
    await p.waitForTimeout(200);
    check(failures.some((f) => f.includes('shared-autonomy')), `${q}: jsPsych's run rejects with the plugin's error`);
    await p.close();
  }
  const gz = execFileSync('sh', ['-c', `gzip -9c '${join(DIST, 'jspsych', 'plugin.js')}' | wc -c`]).toString().trim();
  console.log(`  the plugin: ${gz} bytes gzipped beside the page's wasm`);
  check(errors.length === 0, `no page errors (${errors.join(' | ')})`);
} finally {
  await browser.close();
  receiver.child.kill();
  server.close();
}
