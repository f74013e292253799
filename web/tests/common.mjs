// Helpers shared by the browser tests: the static server for `dist/` (under a sub-path, as
// on a static host), Chromium's flags, and small assertion and waiting helpers.

import { spawn } from 'node:child_process';
import { createServer } from 'node:http';
import { readFile } from 'node:fs/promises';
import { join, extname, resolve } from 'node:path';

export const DIST = resolve(process.env.SA_DIST ?? 'dist');
export const SA = resolve(process.env.SA_BIN ?? 'target/release/sa');
export const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';
export const BASE_ARGS = ['--headless', '--no-sandbox', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'];
const MIME = { '.html': 'text/html', '.js': 'text/javascript', '.wasm': 'application/wasm',
  '.css': 'text/css', '.json': 'application/json' };

// `overlay` maps paths under the site (e.g. '/studies/x.json') to bodies served instead of
// the built files: a test's own study definitions, without touching dist/.
export function serve(overlay = {}) {
  const server = createServer(async (req, res) => {
    const path = decodeURIComponent(new URL(req.url, 'http://x').pathname);
    // Served under a sub-path, as on a static host.
    let rel = path.replace(/^\/sub\/study\//, '/');
    if (rel.endsWith('/')) rel += 'index.html';
    try {
      const body = overlay[rel] ?? await readFile(join(DIST, rel));
      res.writeHead(200, { 'content-type': MIME[extname(rel)] ?? 'application/octet-stream' });
      res.end(body);
    } catch {
      res.writeHead(404); res.end('not found');
    }
  });
  return new Promise((ok) => server.listen(0, '127.0.0.1', () => ok(server)));
}

export function check(cond, what) {
  if (!cond) throw new Error(`FAILED: ${what}`);
  console.log(`  ok: ${what}`);
}

export async function waitFor(page, fn, what, timeout = 60000, arg = undefined) {
  try {
    await page.waitForFunction(fn, arg, { timeout, polling: 100 });
  } catch (e) {
    const fatal = await page.evaluate(() => document.querySelector('#loading')?.textContent);
    throw new Error(`timed out waiting for ${what} (page says: ${fatal})`);
  }
}

// `before(page)` runs before the page loads (a CPU throttle set from its first frame).
export async function open(browser, url, errors, viewport = { width: 1000, height: 600 }, before = null) {
  const page = await browser.newPage({ viewport, acceptDownloads: true });
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  if (before) await before(page);
  await page.goto(url);
  await waitFor(page, () => document.querySelector('#app.ready') || document.querySelector('#loading.fatal'), 'the game to start');
  const fatal = await page.evaluate(() => document.querySelector('#loading.fatal')?.textContent);
  if (fatal) throw new Error(`the page failed: ${fatal}`);
  return page;
}

// Throttles the page's main thread `rate` times (Chromium's Emulation.setCPUThrottlingRate;
// it holds across reloads). The command is sent to the page's workers too, which Chromium
// 156 accepts without slowing them (web/tests/slow-device.mjs measures it). Returns a
// function saying how many workers it was sent to.
export async function throttle(page, rate) {
  const cdp = await page.context().newCDPSession(page);
  await cdp.send('Emulation.setCPUThrottlingRate', { rate });
  let workers = 0;
  let id = 1;
  cdp.on('Target.attachedToTarget', ({ sessionId, targetInfo }) => {
    if (targetInfo.type !== 'worker') return;
    cdp.send('Target.sendMessageToTarget', { sessionId,
      message: JSON.stringify({ id: id++, method: 'Emulation.setCPUThrottlingRate', params: { rate } }) }).catch(() => {});
    workers += 1;
  });
  await cdp.send('Target.setAutoAttach', { autoAttach: true, waitForDebuggerOnStart: false, flatten: false });
  return () => workers;
}

// WebGL2 on SwiftShader: the flags of the browser tests' WebGL2 run.
export const WEBGL2_ARGS = ['--enable-unsafe-swiftshader'];

// The reference receiver (`sa receive`) on a free port, storing under `dir`.
export function startReceiver(dir, origin) {
  // --open: the test serves its own copies of the studies (every field opened to links);
  // --allow-origin: the test's site, the one whose pages may upload.
  const child = spawn(SA, ['receive', '--open', '--port', '0', '--dir', dir, '--allow-origin', origin], { stdio: ['ignore', 'pipe', 'inherit'] });
  return new Promise((ok, fail) => {
    let out = '';
    child.stdout.on('data', (d) => {
      out += d;
      const m = out.match(/at (http:\/\/\S+\/upload)/);
      if (m) ok({ child, url: m[1] });
    });
    child.on('exit', (code) => fail(new Error(`sa receive exited (${code})`)));
  });
}
