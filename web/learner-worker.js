// The copilot's learner, off the page's main thread. This module worker imports the page's
// own JavaScript and WebAssembly modules (their addresses come in the query) and starts
// them; the module sees a worker and serves the learner's messages
// (crates/web/src/learner.rs) instead of a page.
try {
  const query = new URL(self.location.href).searchParams;
  const [address, wasm] = [query.get('module'), query.get('wasm')];
  if (!address || !wasm) throw new Error('no module named');
  const module = await import(address);
  await module.default({ module_or_path: wasm });
} catch (e) {
  self.postMessage({ kind: 'failed', message: `the learner could not load (${(e && e.message) || e})` });
}
