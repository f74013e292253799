//! A whole study session flown natively by a simulated participant: what `sa rehearse`
//! runs, through the page's own protocol ([`super::protocol`]).
//!
//! Contract: [`rehearse`] walks the study's plan for one participant number exactly as the
//! page does (consent, instructions, the practice and the counterbalanced blocks with their
//! seeds, the copilot carried from block to block and learning where the study says, the
//! questionnaires, the copilot kept at the end of each block it learned in) and returns the
//! session in the format the page records and the receiver stores, marked as a rehearsal.
//! The participant's hands turn a simulated pilot's actions into held keys, which the game
//! reads through the one controls table; a pilot that holds nothing (an idle keyboard
//! participant) holds no key, so the paper's rule shares at alpha 0. Pauses cost no time:
//! the page clock in the record advances by the pause the protocol gives. Questionnaires are
//! answered by [`answer_rule`].

use super::protocol::{block_game, block_snapshot, episode_log, learns, pause_s, play_episode};
use super::{Game, Keys, input::keys_for_action};
use sa_agent::copilot::Copilot;
use sa_episode::pilots::keyboard::{Cohort, CohortError, KeyboardPilot};
use sa_episode::pilots::{OptimalPilot, Pilot, PilotError, PilotKind};
use sa_sim::Preset;
use sa_study::StudyDef;
use sa_study::definition::ItemKind;
use sa_study::plan::{Block, BlockKind, Plan, Stage};
use sa_study::record::{Answers, EpisodeLog, Platform, Session};

/// What turns a participant's intent into held keys, tick by tick.
pub trait Hands {
    /// An episode of `block` is about to start, with its seed.
    fn begin(&mut self, block: &Block, episode: u32, seed: u64);
    /// The keys held on this tick of `game`'s running episode.
    fn keys(&mut self, game: &Game) -> Keys;
}

/// A simulated pilot at the keys: each tick its action, held as that action's keys, or no
/// key while it holds none. Its episode randomness mixes the episode's seed with the
/// participant's own, so two participants of one cohort differ on the same episode.
pub struct PilotHands {
    pub who: Who,
    pub participant_seed: u64,
}

/// Who is at the keys.
pub enum Who {
    /// A keyboard participant, with its cohort (for the practice learning) and the number
    /// of practice episodes in the plan.
    Keyboard {
        pilot: Box<KeyboardPilot>,
        cohort: Cohort,
        practice: u32,
    },
    /// Any other simulated pilot.
    Pilot(Box<dyn Pilot + Send>),
}

impl PilotHands {
    fn pilot(&mut self) -> &mut dyn Pilot {
        match &mut self.who {
            Who::Keyboard { pilot, .. } => pilot.as_mut(),
            Who::Pilot(p) => p.as_mut(),
        }
    }
}

impl Hands for PilotHands {
    fn begin(&mut self, block: &Block, episode: u32, seed: u64) {
        if let Who::Keyboard {
            pilot,
            cohort,
            practice,
        } = &mut self.who
        {
            pilot.lapse_scale = match block.kind {
                BlockKind::Practice => KeyboardPilot::practice_scale(cohort, episode, *practice),
                BlockKind::Test => 1.0,
            };
        }
        let mixed = seed ^ self.participant_seed.rotate_left(17);
        self.pilot().reset(mixed);
    }

    fn keys(&mut self, game: &Game) -> Keys {
        let env = game.env();
        let (obs, goal, actions) = (env.observe(), env.goal(), env.spec().actions);
        let p = self.pilot();
        let a = p.act(&obs, &goal, actions);
        match p.holding() {
            true => keys_for_action(game.scene, a),
            false => Keys::default(),
        }
    }
}

/// How a rehearsed participant answers: every 7-point item with the share of the block's
/// episodes that succeeded, mapped onto 1-7 (`1 + round(6 x success)`); the final
/// questionnaire with the assisted blocks' success against the solo ones' (4 when equal,
/// one point per 1/6 of difference); free text left empty. A stated rule, not an opinion:
/// it lets the analysis run its questionnaire tables on a rehearsal.
pub fn answer_rule(def: &StudyDef, block: Option<&Block>, episodes: &[EpisodeLog]) -> Answers {
    let rate = |f: &dyn Fn(&EpisodeLog) -> bool| {
        let of: Vec<&EpisodeLog> = episodes.iter().filter(|e| f(e)).collect();
        match of.len() {
            0 => 0.0,
            n => of.iter().filter(|e| e.success).count() as f64 / n as f64,
        }
    };
    let (items, score) = match block {
        Some(b) => (
            &def.block_questions,
            1.0 + (6.0 * rate(&|e| e.block == b.index)).round(),
        ),
        None => {
            let test = |c: bool| {
                move |e: &EpisodeLog| e.block_kind == BlockKind::Test && e.condition.assisted() == c
            };
            let diff = rate(&test(true)) - rate(&test(false));
            (
                &def.final_questions,
                (4.0 + 6.0 * diff).round().clamp(1.0, 7.0),
            )
        }
    };
    Answers {
        after_block: block.map(|b| b.index),
        condition: block.map(|b| b.condition),
        at: String::new(),
        likert: items
            .iter()
            .filter(|i| i.kind == ItemKind::Likert7)
            .map(|i| (i.id.clone(), score as u8))
            .collect(),
        text: Default::default(),
    }
}

/// One simulated participant's whole session (see the module contract). `model` names the
/// participant model and its parameters, kept in the session's `rehearsal` field;
/// `started_at` stamps every wall-clock field (a rehearsal has no wall clock).
pub fn rehearse(
    def: &StudyDef,
    participant: &str,
    number: u64,
    model: &str,
    hands: &mut dyn Hands,
    copilot: Copilot,
    started_at: &str,
) -> Result<(Session, Copilot), RehearsalError> {
    let mut s = Session::new(
        def.clone(),
        participant.to_string(),
        number,
        Platform::default(),
        started_at.to_string(),
    );
    s.rehearsal = Some(model.to_string());
    s.consented_at = Some(started_at.to_string());
    s.instructed_at = Some(started_at.to_string());
    let plan = Plan::new(def, number);
    let mut copilot = Some(copilot);
    let mut clock_ms = 0.0;
    for b in &plan.blocks {
        let mut game = block_game(def, &plan, b.index, copilot.take().expect("handed on"))?;
        for ep in 0..b.episodes {
            let seed = plan.episode_seed(b, ep);
            hands.begin(b, ep, seed);
            let started = clock_ms;
            let (rec, steps) = play_episode(&mut game, ep, started, |g, _| hands.keys(g));
            clock_ms += f64::from(rec.steps) * 1e3 / f64::from(game.env().fps());
            let log = episode_log(
                def,
                participant,
                b,
                ep,
                &rec,
                steps,
                started,
                clock_ms,
                &game,
            );
            super::protocol::train_after_episode(&mut game);
            clock_ms += 1e3 * pause_s(def);
            s.episodes.push(log);
        }
        if learns(def, b) {
            s.copilots.push(block_snapshot(def, b.index, &game.copilot));
        }
        clock_ms += 1e3 * f64::from(def.pause_between_blocks_s);
        if b.questionnaire {
            let mut a = answer_rule(def, Some(b), &s.episodes);
            a.at = started_at.to_string();
            s.answers.push(a);
        }
        copilot = Some(game.into_copilot());
    }
    if !def.final_questions.is_empty() {
        let mut a = answer_rule(def, None, &s.episodes);
        a.at = started_at.to_string();
        s.answers.push(a);
    }
    debug_assert_eq!(
        s.stage(&plan, !def.final_questions.is_empty()),
        Stage::Complete
    );
    s.completed_at = Some(started_at.to_string());
    Ok((s, copilot.expect("handed back")))
}

/// A cohort of simulated participants: `keyboard[:key=value,...]` (see
/// [`sa_episode::pilots::keyboard`]) or one of the simulated pilots by name (`laggy`, `noisy`,
/// ...), which take no parameters.
#[derive(Clone, Debug, PartialEq)]
pub enum Model {
    Keyboard(Cohort),
    Pilot(PilotKind),
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Pilot(#[from] PilotError),
    #[error(transparent)]
    Cohort(#[from] CohortError),
    #[error("the {0} pilot takes no parameters (only keyboard does)")]
    NoParameters(String),
}

impl Model {
    pub fn parse(spec: &str) -> Result<Model, ModelError> {
        let (name, params) = spec.split_once(':').unwrap_or((spec, ""));
        match name.trim() {
            "keyboard" => Ok(Model::Keyboard(Cohort::parse(params)?)),
            other => {
                let kind: PilotKind = other.parse()?;
                if !params.trim().is_empty() {
                    return Err(ModelError::NoParameters(other.into()));
                }
                Ok(Model::Pilot(kind))
            }
        }
    }

    /// The hands of one participant of this cohort in `def`'s scene.
    pub fn hands(&self, def: &StudyDef, participant_seed: u64) -> Result<PilotHands, PilotError> {
        let scene = def.scene;
        let who = match self {
            Model::Keyboard(cohort) => Who::Keyboard {
                pilot: Box::new(KeyboardPilot::new(
                    OptimalPilot::shipped_for(scene, Preset::Paper),
                    cohort.draw(participant_seed, scene.spec().fps),
                    scene.spec().noop,
                )),
                cohort: cohort.clone(),
                practice: def.practice_episodes,
            },
            Model::Pilot(k) => Who::Pilot(k.make_for(scene, Preset::Paper)?),
        };
        Ok(PilotHands {
            who,
            participant_seed,
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RehearsalError {
    #[error(transparent)]
    Pilot(#[from] PilotError),
    #[error("the study's copilot cannot be built: {0}")]
    Copilot(String),
    #[error(
        "the study's copilot is the file '{0}', which only a page fetches; rehearse with \"copilot\": \"shipped\""
    )]
    CopilotFile(String),
    #[error("the study cannot be played: {0}")]
    Study(#[from] super::GameError),
}

/// Participant `index` of a rehearsal under `seed`: id `R` + index, participant number
/// `index` (so counterbalancing alternates as it does for numbered participants), its own
/// seed drawn from both.
pub fn participant(
    def: &StudyDef,
    model: &Model,
    model_spec: &str,
    seed: u64,
    index: u32,
) -> Result<Session, RehearsalError> {
    let mut h = sa_sim::hash::Fnv1a::default();
    h.bytes(&seed.to_le_bytes());
    h.bytes(&index.to_le_bytes());
    let mut hands = model.hands(def, h.finish())?;
    let copilot = super::solo::study_copilot(def)
        .map_err(|e| RehearsalError::Copilot(e.to_string()))?
        .ok_or_else(|| RehearsalError::CopilotFile(def.copilot.clone()))?;
    let (s, _) = rehearse(
        def,
        &format!("R{index:03}"),
        u64::from(index),
        &format!("{model_spec} (seed {seed})"),
        &mut hands,
        copilot,
        REHEARSAL_TIME,
    )?;
    Ok(s)
}

/// Participants `0..n` of a rehearsal under `seed`, in parallel on the cores, in
/// participant order; `done` is called as each finishes (a progress bar's tick).
#[cfg(not(target_arch = "wasm32"))]
pub fn cohort(
    def: &StudyDef,
    model: &Model,
    model_spec: &str,
    seed: u64,
    n: u32,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<Session>, RehearsalError> {
    use rayon::prelude::*;
    (0..n)
        .into_par_iter()
        .map(|i| {
            let s = participant(def, model, model_spec, seed, i);
            done();
            s
        })
        .collect()
}

/// The wall-clock stamp of every rehearsed session (a rehearsal has no wall clock; a fixed
/// stamp keeps its files reproducible).
pub const REHEARSAL_TIME: &str = "2000-01-01T00:00:00.000Z";
