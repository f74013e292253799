// A jsPsych 8 timeline with the shared-autonomy plugin: jsPsych's consent and instructions,
// the study's practice and its two blocks (alone and with the copilot, in the order the
// study's counterbalancing gives this participant), a 7-point Likert item after each block,
// and the end. Try it at jspsych/?participant=P1 on the game's site. The study is
// lander-jspsych (the authors' protocol, its questionnaires left to the timeline); `study`,
// `practice`, `episodes`, `max_steps`, `pause_episodes`, `pause_blocks` and `conditions` in this page's
// address are passed on to every block as a study link's settings, which a study file
// opens with its `url_overrides` (the shipped ones open none).
import { initJsPsych } from 'jspsych';
import HtmlButtonResponse from '@jspsych/plugin-html-button-response';
import SurveyLikert from '@jspsych/plugin-survey-likert';
import SharedAutonomy from '../src/index.js';

const page = new URLSearchParams(location.search);
const settings = {};
for (const k of ['practice', 'episodes', 'max_steps', 'pause_episodes', 'pause_blocks', 'conditions']) {
  if (page.has(k)) settings[k] = page.get(k);
}
const study = page.get('study') ?? 'lander-jspsych';
const block = (n) => ({ type: SharedAutonomy, study, settings, block: n, game_url: '../' });
const scale = ['1<br>Strongly disagree', '2', '3', '4', '5', '6', '7<br>Strongly agree'];
const questions = (after) => ({
  type: SurveyLikert,
  preamble: '<p>About the block you just flew:</p>',
  questions: [
    { prompt: 'I felt in control of the spacecraft.', labels: scale, name: 'in_control', required: true },
    { prompt: 'The spacecraft did what I wanted.', labels: scale, name: 'did_what_i_wanted', required: true },
  ],
  data: { after_block: after },
});

const jsPsych = initJsPsych({
  on_finish: () => {
    const data = jsPsych.data.get().json();
    document.body.innerHTML =
      '<main style="max-width:40em;margin:3em auto;font-family:sans-serif"><h1>Thank you</h1>' +
      '<p>The study is complete. <button id="save">Download the data (JSON)</button></p></main>';
    document.getElementById('save').onclick = () => jsPsych.data.get().localSave('json', 'jspsych-data.json');
    window.saData = data;
  },
});
window.saJsPsych = jsPsych;

jsPsych.run([
  {
    type: HtmlButtonResponse,
    stimulus:
      '<h1>Flying with an assistant</h1><p>This study is about flying a simulated spacecraft ' +
      'with and without an automated assistant. It takes about 30 minutes. Your key presses ' +
      "and the game's state are recorded with a participant identifier, not your name. " +
      'Taking part is voluntary and you may stop at any time by closing the page.</p>',
    choices: ['I agree to take part'],
  },
  {
    type: HtmlButtonResponse,
    stimulus:
      '<h2>How to play</h2><p>Land the spacecraft gently between the two flags. The arrow ' +
      'keys fire the side engines (left, right) and the main engine (up); the down arrow ' +
      'tells the assistant you are happy with what it is doing. You will first practise ' +
      'alone, then fly two blocks: one alone and one with an assistant that shares control.</p>',
    choices: ['Start the practice'],
  },
  block(0),
  block(1),
  questions(1),
  block(2),
  questions(2),
]);
