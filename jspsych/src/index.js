// jsPsych 8 plugin: one trial is one block of a shared-autonomy study (the lander or the
// quadrotor, flown alone or with the copilot that learns from the participant), drawn on the
// trial's display element by the game's own WebAssembly, loaded from where the game is
// hosted (`game_url`). Everything about the block (the study, its conditions, episodes,
// pauses, the copilot) is the game's study protocol: the trial names the study as a study
// link does and which block of its plan to fly. The copilot carries over from trial to
// trial in the browser's IndexedDB, each finished episode is committed there before the
// next starts (and sent to `sa receive` when the study file names an `upload` address), and a
// reload that re-runs the timeline resumes: blocks already flown end at once with their
// stored records, the block in progress continues at its episode.
//
// The trial's data is the block's records in the game's schema (`sa_piece`, which `sa
// analyze` and `sa rehearse --replay` read from a jsPsych JSON export), beside plain columns.

import { ParameterType } from 'jspsych';

const info = {
  name: 'shared-autonomy',
  version: '0.1.0',
  parameters: {
    /** The study: a file the game's site serves under `studies/` (`lander-jspsych` is
     * shipped), whose questionnaires are left to the timeline (none in the file). */
    study: { type: 'STRING', default: 'lander-jspsych' },
    /** Which block of the study's plan this trial flies, from 0 (the practice, when the
     * study has one). The timeline flies them in order. */
    block: { type: 'INT', default: undefined },
    /** The participant's id; by default the page's `PROLIFIC_PID` or `participant` URL
     * parameter, else one drawn and remembered by this browser. */
    participant: { type: 'STRING', default: null },
    /** The study's settings as a study link gives them (`episodes`, `practice`, `max_steps`,
     * `pause_episodes`, `pause_blocks`, `conditions`, `alpha`, ...), under the study file's
     * `url_overrides`: refused by name when unknown, out of range or locked, and the same
     * for every trial of one timeline. */
    settings: { type: 'OBJECT', default: {} },
    /** Where the game is hosted (its index.html's folder), relative to this page. */
    game_url: { type: 'STRING', default: '../' },
  },
  data: {
    sa_piece: { type: 'OBJECT' },
    sa_session_id: { type: 'STRING' },
    sa_block: { type: 'INT' },
    sa_block_kind: { type: 'STRING' },
    sa_condition: { type: 'STRING' },
    sa_episodes: { type: 'INT' },
    sa_successes: { type: 'INT' },
    sa_crashes: { type: 'INT' },
    sa_resumed: { type: 'BOOL' },
  },
};

function withTypes(spec) {
  const out = {};
  for (const [k, v] of Object.entries(spec)) out[k] = { ...v, type: ParameterType[v.type] };
  return out;
}

const PAGE_PARAMS = ['PROLIFIC_PID', 'STUDY_ID', 'SESSION_ID', 'pilot', 'number'];
const games = new Map();

/** The game at `gameUrl`: its module (started once), its files' URLs, its page's elements. */
function loadGame(gameUrl) {
  const base = new URL(gameUrl, document.baseURI).href.replace(/[^/]*$/, '');
  if (!games.has(base)) games.set(base, openGame(base));
  return games.get(base);
}

async function openGame(base) {
  const res = await fetch(`${base}index.html`);
  if (!res.ok) throw new Error(`the game's page ${base}index.html could not be loaded (HTTP ${res.status})`);
  const page = new DOMParser().parseFromString(await res.text(), 'text/html');
  const href = (selector, what) => {
    const el = page.querySelector(selector);
    if (!el) throw new Error(`the game's page names no ${what}`);
    return new URL(el.getAttribute('href'), `${base}index.html`).href;
  };
  const module = href('link[rel=modulepreload]', 'module');
  const wasm = href("link[rel=preload][type='application/wasm']", 'WebAssembly');
  const style = page.querySelector('link[rel=stylesheet]');
  if (style && !document.querySelector('link[data-shared-autonomy]')) {
    const link = document.createElement('link');
    link.rel = 'stylesheet';
    link.href = new URL(style.getAttribute('href'), `${base}index.html`).href;
    link.dataset.sharedAutonomy = '';
    document.head.appendChild(link);
  }
  globalThis.saEmbedded = true;
  const game = await import(module);
  await game.default({ module_or_path: wasm });
  const elements = ['loading', 'app'].map((id) => page.getElementById(id)).filter(Boolean);
  return { base, module, wasm, game, elements };
}

function query(trial) {
  const q = new URLSearchParams();
  q.set('study', String(trial.study));
  const page = new URLSearchParams(location.search);
  for (const k of PAGE_PARAMS) if (page.has(k)) q.set(k, page.get(k));
  const participant = trial.participant ?? page.get('participant');
  if (participant != null) q.set('participant', String(participant));
  const settings = trial.settings ?? {};
  if (typeof settings !== 'object' || Array.isArray(settings)) {
    throw new Error('settings must be an object of the study link\'s parameters');
  }
  for (const [k, v] of Object.entries(settings)) {
    q.set(k, typeof v === 'object' && v !== null ? JSON.stringify(v) : String(v));
  }
  return q.toString();
}

function escape(s) {
  return String(s).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' })[c]);
}

class SharedAutonomyPlugin {
  constructor(jsPsych) {
    this.jsPsych = jsPsych;
  }

  async trial(displayElement, trial, onLoad) {
    try {
      if (!Number.isInteger(trial.block) || trial.block < 0) {
        throw new Error(`block must be a whole number from 0 (got ${JSON.stringify(trial.block)})`);
      }
      const search = query(trial);
      const g = await loadGame(trial.game_url);
      const stage = document.createElement('div');
      stage.className = 'shared-autonomy-stage';
      stage.style.cssText = 'position:fixed;inset:0;z-index:10;text-align:left';
      for (const el of g.elements) stage.appendChild(document.importNode(el, true));
      displayElement.innerHTML = '';
      displayElement.appendChild(stage);
      onLoad?.();
      const json = await g.game.runBlock(search, trial.block, g.base, g.module, g.wasm);
      return JSON.parse(json);
    } catch (e) {
      const why = (e && e.message) || String(e);
      displayElement.innerHTML =
        `<div class="shared-autonomy-error" role="alert"><p>This part of the study could not run: ${escape(why)}</p>` +
        '<p>Please tell the researcher.</p></div>';
      throw new Error(`shared-autonomy (block ${trial.block}): ${why}`);
    }
  }
}

SharedAutonomyPlugin.info = { ...info, parameters: withTypes(info.parameters), data: withTypes(info.data) };

export default SharedAutonomyPlugin;
