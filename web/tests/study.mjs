// The study, end to end: three simulated participants walk through a short version of the
// paper's protocol (1 practice episode, 2 per condition) with scripted key presses; one, on
// a CPU throttled 4x (the page's main thread), reloads the page in the middle of a block and must
// lose nothing; another flies episodes long enough for the copilot to learn in the page's
// worker; each completes, exports
// and uploads to the reference receiver (`sa receive`); a fourth upload fails and the page
// offers the download; a short quadrotor study runs too, and the study comparing equation 3
// with intervention (each block recording its rule); bad study links are refused; the
// researcher page exports every session; and `sa analyze` reads the uploads and replays
// every episode bit for bit. Then what is sent as the study goes: each participant's pieces
// merged on the receiver, a number from its /assign, a second tab on one session refused, a
// participant who closes the tab mid-block leaving every finished episode on the receiver
// (and named a dropout by the analysis), and a browser without IndexedDB refused unless the
// study uploads.
//
//   node web/tests/study.mjs            (SA_BIN: the native `sa`, default target/release/sa)

import { chromium } from 'playwright-core';
import { mkdtemp, readFile, readdir } from 'node:fs/promises';
import { execFileSync } from 'node:child_process';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { SA, DIST, CHROMIUM, BASE_ARGS, WEBGL2_ARGS, serve, check, waitFor, open, throttle, startReceiver } from './common.mjs';

const study = (page) => page.evaluate(() => JSON.parse(window.saStudy()));

/// The serious and critical accessibility violations axe-core (from npm) finds on the page
/// as it is now.
async function axeViolations(page) {
  if (!(await page.evaluate(() => typeof window.axe === 'object'))) {
    await page.addScriptTag({ path: 'node_modules/axe-core/axe.min.js' });
  }
  const { found, passed } = await page.evaluate(async () => {
    const r = await window.axe.run(document, { resultTypes: ['violations'] });
    return { passed: r.passes.length, found: r.violations
      .map((v) => ({ id: v.id, impact: v.impact, nodes: v.nodes.map((n) => n.target.join(' ')).slice(0, 3) })) };
  });
  if (passed < 10) throw new Error(`axe-core checked almost nothing (${passed} rules passed)`);
  return found.filter((v) => v.impact === 'serious' || v.impact === 'critical');
}

/// P1's checks on each screen it meets: axe-core's serious and critical violations, where
/// the keyboard's focus is, and the questionnaire's scale on a 390-px phone.
const screensSeen = new Set();
const a11y = [];
async function screenChecks(page, s) {
  const st = s.stage.stage;
  const key = st === 'block' ? `block ${s.playing ? 'flying' : s.closing ? 'closing' : 'card'}` : st;
  if (screensSeen.has(key) || key === 'block closing') return null;
  if (key === 'block card') await page.waitForSelector('#study-start:not([disabled])', { timeout: 30000 });
  screensSeen.add(key);
  for (const v of await axeViolations(page)) a11y.push(`${key}: ${v.id} (${v.impact}) at ${v.nodes.join(', ')}`);
  const focused = await page.evaluate(() => {
    const e = document.activeElement;
    return e ? (e.id || `${e.tagName.toLowerCase()}[${e.getAttribute('name') ?? e.className}]`) : null;
  });
  const expected = { consent: 'study-consent', instructions: 'study-instructed', 'block card': 'study-start',
    'block flying': 'game', complete: 'study-json' }[key];
  if (key === 'questionnaire') {
    check(/^(fieldset|textarea)\[/.test(focused), `the questionnaire focuses its first question (${focused})`);
    // An arrow key still held from the last flight once chose an answer: none is chosen.
    await page.keyboard.press('ArrowUp');
    await page.keyboard.press('ArrowLeft');
    check(await page.$$eval('#study-form input[type=radio]:checked', (els) => els.length) === 0,
      'arrow keys pressed on the questionnaire choose no answer');
    // On a 390-px phone the seven points stay on one row, each a 44-px target.
    const size = page.viewportSize();
    await page.setViewportSize({ width: 390, height: 800 });
    const boxes = await page.$$eval('#study-form fieldset.likert', (sets) => sets.map((f) =>
      [...f.querySelectorAll('.scale label')].map((l) => { const r = l.getBoundingClientRect(); return [r.top, r.width, r.height]; })));
    await page.setViewportSize(size);
    const ok = boxes.every((row) => row.length === 7 && row.every(([t, w, h]) => t === row[0][0] && w >= 40 && h >= 44));
    check(ok, `on a 390-px phone each 7-point scale is one row of targets at least 40 x 44 px (${JSON.stringify(boxes[0]?.map(([, w, h]) => [Math.round(w), Math.round(h)]))})`);
  } else if (expected) {
    check(focused === expected, `the ${key} screen has the focus on #${expected} (${focused})`);
  }
  return null;
}

/// A receiver's session log (one JSON line per accepted piece, the header first) as one
/// session; a torn last line is left out, as the receiver leaves it out.
function readLog(text) {
  const lines = text.split('\n').slice(0, -1).map((l) => JSON.parse(l));
  const s = { ...lines[0].header, episodes: [], answers: [], copilots: [] };
  for (const l of lines) {
    if (l.header) for (const k of ['consented_at', 'instructed_at', 'completed_at']) s[k] = s[k] ?? l.header[k];
    s.episodes.push(...(l.episodes || []));
    s.answers.push(...(l.answers || []));
    s.copilots.push(...(l.copilots || []));
  }
  return s;
}


/// Plays through whatever stage the page is at until the study is complete. `onState` may
/// act on a state (the reload) and returns a new page to continue with, 'stop' to end the
/// walk there, or nothing.
async function walk(page, who, onState) {
  for (let guard = 0; guard < 400; guard++) {
    const s = await study(page);
    const next = onState ? await onState(page, s) : null;
    if (next === 'stop') return page;
    if (next) { page = next; continue; }
    const stage = s.stage.stage;
    if (stage === 'complete') return page;
    if (stage === 'consent') await page.click('#study-consent');
    else if (stage === 'instructions') await page.click('#study-instructed');
    else if (stage === 'questionnaire') {
      // Submitting with nothing answered is refused and says what is missing.
      await page.click('#study-submit');
      await waitFor(page, () => /Please answer/.test(document.querySelector('#study-form-error')?.textContent ?? ''), 'the missing-answers message');
      const names = await page.$$eval('#study-form input[type=radio]', (els) => [...new Set(els.map((e) => e.name))]);
      for (const [i, n] of names.entries()) await page.check(`input[name="${n}"][value="${1 + ((who + i) % 7)}"]`);
      const boxes = await page.$$('#study-form textarea');
      for (const b of boxes) await b.fill(`participant ${who}, notes, with "quotes"`);
      await page.click('#study-submit');
    } else if (stage === 'block' && s.closing) {
      // The block's last episode is over and the copilot trains; the next stage follows.
    } else if (stage === 'block' && !s.playing) {
      await page.waitForSelector('#study-start:not([disabled])', { timeout: 30000 });
      await page.click('#study-start');
    } else if (stage === 'block' && who === 3 && s.stage.block > 0 && s.order[s.stage.block - 1] === 'pilot-copilot') {
      // P3 leaves the assisted block to the copilot: its episodes run long (it hovers to
      // the time limit), so its replay passes the 1,000 steps learning waits for and it
      // trains in the page's worker.
      await page.waitForTimeout(250);
      continue;
    } else if (stage === 'block') {
      // Scripted flying: bursts of main engine and steering, different per participant.
      await page.keyboard.down('ArrowUp');
      if (who === 1) await page.keyboard.down('ArrowLeft');
      await page.waitForTimeout(150 + 40 * who);
      await page.keyboard.up('ArrowLeft');
      await page.keyboard.up('ArrowUp');
      await page.waitForTimeout(120);
      continue;
    }
    await page.waitForTimeout(100);
  }
  throw new Error(`participant ${who} did not finish`);
}

// The shipped studies are locked (a link carries only the participant); the test shortens
// them through its links, so it serves copies that open every field.
const opened = {};
for (const name of ['lander-paper', 'quadrotor-paper', 'lander-assist-rules', 'lander-diffusion']) {
  const def = JSON.parse(await readFile(join(DIST, 'studies', `${name}.json`), 'utf8'));
  opened[`/studies/${name}.json`] = JSON.stringify({ ...def, url_overrides: ['*'] });
  if (name === 'lander-paper') opened['/studies/lander-locked.json'] = JSON.stringify({ ...def, id: 'lander-locked' });
}
const server = await serve(opened);
const base = `http://127.0.0.1:${server.address().port}/sub/study/`;
const work = await mkdtemp(join(tmpdir(), 'sa-study-'));
const uploads = join(work, 'uploads');
const receiver = await startReceiver(uploads, `http://127.0.0.1:${server.address().port}`);
const browser = await chromium.launch({ executablePath: CHROMIUM, args: [...BASE_ARGS, ...WEBGL2_ARGS] });
// One browser profile for everyone, as on a lab machine: the researcher page must see every
// session stored there.
const ctx = await browser.newContext({ viewport: { width: 1000, height: 600 }, acceptDownloads: true });
const errors = [];
let failed = false;
try {
  const short = `study=lander-paper&practice=1&episodes=2&pause_blocks=0.3&pause_episodes=0.2&completion_code=TEST-CODE`;
  const orders = [];
  const learners = {};
  for (const who of [1, 2, 3]) {
    console.log(`\n== participant P${who}`);
    // P3's episodes are long enough for the copilot to learn (see `walk`).
    const steps = `&max_steps=${who === 3 ? 520 : 60}`;
    const url = `${base}?${short}${steps}&participant=P${who}&upload_url=${encodeURIComponent(receiver.url)}`;
    // P2's laptop is slow: its CPU throttled 4x (the page's main thread), and it reloads.
    let page = await open(ctx, url, errors, undefined, who === 2 ? (p) => throttle(p, 4) : null);
    let reloaded = false;
    page = await walk(page, who, async (p, s) => {
      if (who === 1) return screenChecks(p, s);
      // P2 reloads in the middle of its second test block, after its second episode there.
      if (who !== 2 || reloaded || s.stage.stage !== 'block' || s.stage.block !== 2 || s.stage.episode !== 1 || !s.playing) return null;
      await waitFor(p, () => JSON.parse(window.saStudy()).pending_writes === 0, 'the writes to commit');
      const before = await study(p);
      await p.reload();
      await waitFor(p, () => document.querySelector('#app.ready') && window.saStudy, 'the page to come back');
      const after = await study(p);
      check(after.resumed && after.visits === 2, `the reloaded page resumed the session (visit ${after.visits})`);
      check(after.episodes === before.episodes && after.answers === before.answers,
        `nothing recorded was lost (${after.episodes} episodes, ${after.answers} answers)`);
      check(after.stage.block === 2 && after.stage.episode === 1, `it continues at block 2, episode 2 (${JSON.stringify(after.stage)})`);
      reloaded = true;
      return p;
    });
    if (who === 2) check(reloaded, 'the reload happened');
    if (who === 1) {
      await screenChecks(page, await study(page));
      check(screensSeen.size === 6, `P1 met every screen: ${[...screensSeen].join(', ')}`);
      check(a11y.length === 0, `axe-core finds no serious or critical violation on them (${a11y.join(' | ')})`);
    }
    const s = await study(page);
    orders.push(s.order.join(' > '));
    learners[who] = s.learner_hash;
    check(s.episodes === 5, `all episodes recorded (${s.episodes})`);
    check(s.answers === 2, `block and final questionnaires answered (${s.answers})`);
    check(s.copilots === 1, `copilot weights kept after the one block it learns in, the assisted one (${s.copilots})`);
    check(/TEST-CODE/.test(await page.textContent('#study-card')), 'the completion code is shown');
    await waitFor(page, () => JSON.parse(window.saStudy()).upload === 'confirmed', 'the upload to be confirmed', 60000);
    check(true, 'the upload was confirmed by the receiver');
    const dl = page.waitForEvent('download');
    await page.click('#study-json');
    const file = join(work, `P${who}.json`);
    await (await dl).saveAs(file);
    const exported = JSON.parse(await readFile(file, 'utf8'));
    check(exported.episodes.length === 5 && exported.episodes[1].trajectory.obs.length === exported.episodes[1].length,
      'the JSON export holds every episode with its trajectory');
    await page.close();
  }
  // The authors' protocol: two blocks, so two orders.
  check(new Set(orders).size === 2, `counterbalanced orders differ: ${orders.join(' | ')}`);

  console.log('\n== the page and the native protocol: one copy');
  // Each exported session (P2's with its reload mid-block) played again natively from its
  // recorded keys: every record, the copilot kept at the block's end, and the learner the
  // page stored come out bit for bit.
  for (const who of [1, 2, 3]) {
    const out = execFileSync(SA, ['rehearse', '--replay', join(work, `P${who}.json`)]).toString().trim();
    const hash = (out.match(/learner ([0-9a-f]{16})/) || [])[1];
    check(/replay bit for bit/.test(out) && hash === learners[who],
      `P${who}: ${out} (the page stored learner ${learners[who]})`);
  }
  // The pause after an episode: the study's, in every condition and episode; the copilot's
  // training runs in the worker meanwhile, and what an episode waited past the pause for it
  // is recorded.
  const gaps = {};
  for (const who of [1, 2, 3]) {
    const exported = JSON.parse(await readFile(join(work, `P${who}.json`), 'utf8'));
    const eps = exported.episodes;
    check(eps.every((e) => Number.isFinite(e.learner_wait_ms) && e.learner_wait_ms >= 0),
      `P${who}: every episode records its wait for the learner (${eps.map((e) => e.learner_wait_ms.toFixed(0)).join(', ')} ms)`);
    for (let i = 1; i < eps.length; i++) {
      const [a, b] = [eps[i - 1], eps[i]];
      if (a.block !== b.block || (who === 2 && a.block === 2)) continue; // P2's reload gap is no pause
      const gap = b.started_at_ms - a.ended_at_ms;
      (gaps[a.condition] ??= []).push(gap - b.learner_wait_ms);
      // At most a few frames past the pause: the test runs beside the other browser tests.
      check(gap >= 200 - 20 && gap - b.learner_wait_ms <= 200 + 250,
        `P${who} ${a.condition} pause ${gap.toFixed(0)} ms, of which ${b.learner_wait_ms.toFixed(0)} ms waiting for the learner (the study's pause: 200 ms)`);
    }
    if (who === 3) {
      const learned = eps.filter((e) => e.learned);
      check(learned.length === 2 && learned.reduce((n, e) => n + e.length, 0) > 1000,
        `P3's assisted episodes passed the 1,000 steps learning waits for (${learned.map((e) => e.length).join(' + ')} steps)`);
    }
  }
  const mean = (xs) => xs.reduce((x, y) => x + y, 0) / xs.length;
  const means = Object.fromEntries(Object.entries(gaps).map(([c, xs]) => [c, mean(xs)]));
  console.log(`  | pause between episodes less the learner's wait, mean ms: ${JSON.stringify(means)}`);
  check(Math.abs(means['pilot'] - means['pilot-copilot']) < 100, 'the pauses alone and with the assistant are the same length');

  console.log('\n== the quadrotor study');
  const quad = `${base}?study=quadrotor-paper&practice=1&episodes=1&max_steps=40&pause_blocks=0.3&pause_episodes=0.2&participant=Q1` +
    `&upload_url=${encodeURIComponent(receiver.url)}`;
  let qpage = await open(ctx, quad, errors);
  qpage = await walk(qpage, 4);
  const qs = await study(qpage);
  check(qs.episodes === 4 && qs.answers === 2, `the quadrotor study completes (${qs.episodes} episodes, ${qs.answers} answers)`);
  const qdl = qpage.waitForEvent('download');
  await qpage.click('#study-json');
  const qfile = join(work, 'Q1.json');
  await (await qdl).saveAs(qfile);
  const qout = execFileSync(SA, ['rehearse', '--replay', qfile]).toString().trim();
  const qhash = (qout.match(/learner ([0-9a-f]{16})/) || [])[1];
  check(/replay bit for bit/.test(qout) && qhash === qs.learner_hash, `Q1: ${qout} (the page stored learner ${qs.learner_hash})`);
  await waitFor(qpage, () => JSON.parse(window.saStudy()).upload === 'confirmed', 'the quadrotor upload', 60000);
  await qpage.close();

  console.log('\n== the study comparing the two rules');
  // Alone, with equation 3 and with intervention, one short episode each: every assisted
  // episode names its rule, and the session replays natively bit for bit.
  const cmp = `${base}?study=lander-assist-rules&practice=0&episodes=1&max_steps=60&pause_blocks=0.3&pause_episodes=0.2&participant=C1`;
  let cpage = await open(ctx, cmp, errors);
  cpage = await walk(cpage, 5);
  const cs = await study(cpage);
  check(cs.episodes === 3, `the comparison study completes (${cs.episodes} episodes)`);
  const cdl = cpage.waitForEvent('download');
  await cpage.click('#study-json');
  const cfile = join(work, 'C1.json');
  await (await cdl).saveAs(cfile);
  const csession = JSON.parse(await readFile(cfile, 'utf8'));
  const rules = Object.fromEntries(csession.episodes.map((e) => [e.condition, e.sharing ?? null]));
  check(rules['pilot'] === null && rules['pilot-copilot'] === 'equation3' && rules['pilot-intervention'] === 'intervention-goal-average',
    `each block records its rule (${JSON.stringify(rules)})`);
  const cout = execFileSync(SA, ['rehearse', '--replay', cfile]).toString().trim();
  check(/replay bit for bit/.test(cout), `C1: ${cout}`);
  await cpage.close();

  console.log('\n== the diffusion study');
  // Alone and with the diffusion copilot, one episode each: the page fetches the model, the
  // assisted episode records the rule and the copilot's overrides, nothing learns, and the
  // session replays natively bit for bit.
  const dif = `${base}?study=lander-diffusion&practice=0&episodes=1&max_steps=120&pause_blocks=0.3&pause_episodes=0.2&participant=D1`;
  let dpage = await open(ctx, dif, errors);
  dpage = await walk(dpage, 6);
  const ds = await study(dpage);
  check(ds.episodes === 2, `the diffusion study completes (${ds.episodes} episodes)`);
  const ddl = dpage.waitForEvent('download');
  await dpage.click('#study-json');
  const dfile = join(work, 'D1.json');
  await (await ddl).saveAs(dfile);
  const dsession = JSON.parse(await readFile(dfile, 'utf8'));
  const helped = dsession.episodes.find((e) => e.condition === 'pilot-copilot');
  check(helped && helped.sharing === 'diffusion' && helped.overrides > 0 && !helped.learned,
    `the assisted episode records the diffusion rule and its overrides (${JSON.stringify({ sharing: helped?.sharing, overrides: helped?.overrides, learned: helped?.learned })})`);
  const dout = execFileSync(SA, ['rehearse', '--replay', dfile]).toString().trim();
  check(/replay bit for bit/.test(dout), `D1: ${dout}`);
  await dpage.close();

  console.log('\n== an upload that fails');
  const offline = `${base}?study=lander-paper&practice=0&episodes=1&conditions=pilot&max_steps=30&participant=P9` +
    `&upload=${encodeURIComponent(JSON.stringify({ url: 'http://127.0.0.1:9/upload', attempts: 2 }))}`;
  let page = await open(ctx, offline, errors);
  page = await walk(page, 9);
  await waitFor(page, () => JSON.parse(window.saStudy()).upload === 'failed', 'the upload to give up', 60000);
  check(/download/.test(await page.textContent('#study-upload')), 'a failed upload offers the download');
  await page.close();

  console.log('\n== bad study links');
  for (const [q, word] of [['study=lander-paper&episodes=0', 'episodes'], ['study=no-such-study', 'no-such-study'],
    ['study=lander-paper&alhpa=0.5', 'alhpa'], ['study=lander-locked&episodes=1', 'url_overrides']]) {
    const bad = await ctx.newPage();
    await bad.goto(`${base}?${q}`);
    await waitFor(bad, () => document.querySelector('#loading.fatal'), 'the error message');
    const text = await bad.textContent('#loading');
    check(text.includes(word) && /researcher/.test(text), `'${q}' is refused: ${text.slice(0, 120)}`);
    await bad.close();
  }

  console.log('\n== a preview link');
  // Any study, locked or not, at one practice episode and two per block, sending nothing.
  const ctxP = await browser.newContext({ viewport: { width: 1000, height: 600 } });
  let pv = await open(ctxP, `${base}?study=lander-locked&preview=1`, errors);
  check((await study(pv)).preview === true, 'a locked study opens as a preview, marked as one');
  pv = await walk(pv, 7, async (p, st) => (st.episodes >= 1 && !st.closing ? 'stop' : null));
  const ps = await study(pv);
  check(ps.stage.stage === 'block' && ps.stage.block === 1 && ps.episodes === 1,
    `after its one practice episode the preview is at the first test block (${JSON.stringify(ps.stage)})`);
  // The panel speaks of the block whose card is shown (it once kept the practice's words).
  const hint = await pv.textContent('#hud-hint');
  const expected = ps.order[0] === 'pilot' ? /^You fly alone: the assistant is off/ : /^The assistant shares control/;
  check(expected.test(hint), `beside the first test block's card the page speaks of that block, ${ps.order[0]} ("${hint}")`);
  check(ps.pieces_sent === null && /^lander-locked\/preview-/.test(ps.session_id),
    `the preview sends nothing and keeps a session of its own (${ps.session_id})`);
  await ctxP.close();

  console.log('\n== the researcher page');
  const r = await ctx.newPage();
  await r.goto(`${base}?researcher`);
  await r.waitForSelector('#all-json', { timeout: 30000 });
  const rows = await r.$$eval('#researcher tr', (els) => els.length - 1);
  check(rows === 7, `it lists the 7 stored sessions (${rows})`);
  const dl = r.waitForEvent('download');
  await r.click('#all-json');
  const all = join(work, 'all.json');
  await (await dl).saveAs(all);
  check(JSON.parse(await readFile(all, "utf8")).length === 7, "export all holds 7 sessions");
  await r.close();

  console.log('\n== the analysis');
  const stored = await readdir(join(uploads, 'lander-paper'));
  check(stored.filter((f) => f.endsWith('.json')).length === 3, `the receiver stored 3 uploads (${stored.join(', ')})`);
  // The screening for programs: a person's page in a headless browser shows that sign and
  // no other (its pieces came at the pace of play, its clock moved in frames, its presses
  // were a hand's, its inputs its own).
  const screened = execFileSync(SA, ['analyze', uploads, join(work, 'P1.json'), '--out', join(work, 'analysis-screened')]).toString();
  const section = screened.split('## Sessions that look flown by a program')[1]?.split('\n## ')[0] ?? '';
  const listed = section.split('\n').filter((l) => l.startsWith('- '));
  check(listed.length >= 4 && listed.every((l) => /: its browser names itself headless \(Headless\)$/.test(l)),
    `every session is suspect only for its headless browser (${listed.join(' | ')})`);
  check(/# lander/.test(screened) === false, 'without --include-suspect they are left out of the statistics');
  const approvals = (await readFile(join(work, 'analysis-screened', 'approvals.csv'), 'utf8')).trim().split('\n');
  check(approvals.length >= 1 + 4 && approvals.slice(1).every((l) => /,yes,yes,yes,review,|,no,yes,yes,incomplete,/.test(l)),
    `the approvals table has a row per participant, complete, verified, suspect (${approvals.slice(1).join(' | ')})`);
  const out = execFileSync(SA, ['analyze', '--include-suspect', uploads, join(work, 'P1.json'), '--out', join(work, 'analysis')]).toString();
  console.log(out.split('\n').filter((l) => /ANOVA|success rate:|crash rate:|Replayed/.test(l)).map((l) => `  | ${l}`).join('\n'));
  check(/# lander \(3 participants/.test(out), 'the analysis reads 3 participants (the duplicate export dropped)');
  check(/success rate: F\(1, 2\)|success rate: not computable/.test(out), 'it prints the repeated-measures ANOVA');
  check(/Replayed 12 test episodes through the simulator: 0 did not reproduce/.test(out),
    'every recorded lander episode replays natively to the same observations');
  check(/# quadrotor \(1 participant;/.test(out) && /Replayed 3 test episodes through the simulator: 0 did not reproduce/.test(out),
    'the quadrotor session is analysed on its own and replays too');
  check(/The copilot alone \(simulated\): success [0-9.]+, crash [0-9.]+ over 2 episodes/.test(out),
    'without a watch block the copilot alone comes from simulation on the assisted seeds');
  console.log('\n== sent as the study goes: the receiver\'s numbers, a second tab, a dropout');
  const sessionsDir = join(uploads, 'lander-paper', 'sessions');
  const merged = async (who) => {
    const files = (await readdir(sessionsDir).catch(() => [])).filter((f) => f.startsWith(`${who}-`));
    return files.length === 1 ? readLog(await readFile(join(sessionsDir, files[0]), 'utf8')) : null;
  };
  const tokens = new Set();
  for (const who of [1, 2, 3]) {
    const m = await merged(`P${who}`);
    check(m && m.episodes.length === 5 && m.answers.length === 2 && m.completed_at,
      `P${who}'s pieces merged into one complete session on the receiver (${m?.episodes.length} episodes)`);
    if (/^[0-9a-f]{32}$/.test(m?.token)) tokens.add(m.token);
  }
  check(tokens.size === 3, `each session carries its own 128-bit token from crypto.getRandomValues (${tokens.size} distinct)`);
  const ctx2 = await browser.newContext({ viewport: { width: 1000, height: 600 } });
  const assign = receiver.url.replace(/\/upload$/, '/assign');
  const going = `${base}?study=lander-paper&practice=1&episodes=2&max_steps=60&pause_blocks=0.3&pause_episodes=0.2` +
    `&upload_url=${encodeURIComponent(receiver.url)}&assign_url=${encodeURIComponent(assign)}`;
  let drop = await open(ctx2, `${going}&participant=D1`, errors);
  const d1 = await study(drop);
  check(d1.number_source === 'receiver', `the participant number came from the receiver's /assign (${JSON.stringify(d1.number_source)}, number ${d1.participant_number})`);
  const twin = await ctx2.newPage();
  await twin.goto(`${going}&participant=D1`);
  await waitFor(twin, () => document.querySelector('#loading.fatal'), 'the second tab to be refused');
  check(/already open in another tab/.test(await twin.textContent('#loading')), 'a second tab on the same session says it is open in another tab');
  await twin.close();
  drop = await walk(drop, 5, async (p, s) => (s.episodes >= 3 ? 'stop' : null));
  const finished = (await study(drop)).episodes;
  // Closed at once, mid-block, without waiting for anything.
  await drop.close();
  let kept = null;
  for (let i = 0; i < 50; i++) {
    kept = await merged('D1');
    if (kept && kept.episodes.length >= finished) break;
    await new Promise((r) => setTimeout(r, 200));
  }
  check(kept && kept.episodes.length === finished && !kept.completed_at,
    `the receiver has every finished episode of the participant who closed the tab (${kept?.episodes.length} of ${finished}), marked unfinished`);
  const dropout = execFileSync(SA, ['analyze', '--include-suspect', sessionsDir, '--out', join(work, 'analysis-dropout')]).toString();
  check(/lander-paper\/D1 dropped out/.test(dropout), 'sa analyze names the dropout');
  await ctx2.close();

  console.log('\n== a browser that cannot store the study');
  const ctx3 = await browser.newContext();
  await ctx3.addInitScript(() => Object.defineProperty(window, 'indexedDB', { get: () => undefined }));
  const noStore = await ctx3.newPage();
  await noStore.goto(`${base}?study=lander-paper&participant=N1`);
  await waitFor(noStore, () => document.querySelector('#loading.fatal'), 'the refusal');
  check(/cannot store the study/.test(await noStore.textContent('#loading')),
    'without IndexedDB and without an upload the study refuses to start');
  const sending = await open(ctx3, `${going}&participant=N2`, errors);
  check(/sent to the researcher as you go/.test(await sending.textContent('#study-card')),
    'without IndexedDB but with an upload it starts and says where the data goes');
  await ctx3.close();

  const unexpected = errors.filter((e) => !/upload|Failed to load resource|net::ERR|no-such-study|episodes|alhpa/.test(e));
  check(unexpected.length === 0, `no page errors (${unexpected.join(' | ')})`);
} catch (e) {
  console.error(e.message);
  failed = true;
} finally {
  await browser.close();
  receiver.child.kill();
  server.close();
}
process.exit(failed ? 1 : 0);
