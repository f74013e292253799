// The copilot's learner, off the page's main thread. This module worker imports the page's
// own WebAssembly module (its address comes in the query) and starts it; the module sees a
// worker and serves the learner's messages (crates/web/src/learner.rs) instead of a page.
try {
  const address = new URL(self.location.href).searchParams.get('module');
  if (!address) throw new Error('no module named');
  const module = await import(address);
  await module.default();
} catch (e) {
  self.postMessage({ kind: 'failed', message: `the learner could not load (${(e && e.message) || e})` });
}
