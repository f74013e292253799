// Builds the demo timeline (jsPsych, two of its plugins and this one, bundled, no CDN) and the
// plugin alone (to weigh it) into OUT (default ../target/jspsych), which the game's site
// publishes under jspsych/ (web/index.html copies it).
import { build } from 'esbuild';
import { copyFile, mkdir } from 'node:fs/promises';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const out = process.argv[2] ?? join(here, '..', 'target', 'jspsych');
await mkdir(out, { recursive: true });
const common = { bundle: true, format: 'esm', minify: true, target: 'es2020', logLevel: 'warning' };
await build({ ...common, entryPoints: [join(here, 'demo', 'timeline.js')], outfile: join(out, 'timeline.js') });
await build({ ...common, entryPoints: [join(here, 'src', 'index.js')], outfile: join(out, 'plugin.js'), external: ['jspsych'] });
await copyFile(join(here, 'demo', 'index.html'), join(out, 'index.html'));
await copyFile(join(here, 'node_modules', 'jspsych', 'css', 'jspsych.css'), join(out, 'jspsych.css'));
console.log(`jsPsych demo and plugin built into ${out}`);
