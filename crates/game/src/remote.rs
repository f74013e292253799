//! Training somewhere else: the game flies with its copilot as the actor of a
//! [`sa_agent::dqn::Learner`] that runs in another thread (the page's worker), so no frame
//! waits for an update.
//!
//! Contract: with [`Game::train_remotely`], a finished learned episode owes the same
//! updates as ever (its length), but [`Game::frame`] makes none: the game waits between
//! episodes, as it waits for local training, until [`Game::finish_training`] brings the
//! learner's answer to the job [`Game::take_training_job`] handed out. The copilot then
//! flies as if it had trained itself (bit for bit: `dqn::split`), so the records, the
//! update counts and every later episode are those of local training; the test below
//! flies both ways and compares them. An answer that does not fit (no job out, or a message
//! the copilot refuses) changes nothing and is an error for the page to show.

use sa_agent::dqn::{ActingState, CheckpointError, Experience, SplitError};

use super::Game;

/// A finished episode's training, for the learner: what the copilot stored and how many
/// updates the episode owes.
pub struct TrainingJob {
    pub experience: Experience,
    pub updates: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    #[error("the learner answered, but no training was asked of it")]
    NoJob,
    #[error(transparent)]
    Refused(#[from] SplitError),
    #[error("the learner's whole state came while an episode's training was still owed")]
    Busy,
    #[error("the learner's whole state did not load: {0}")]
    State(#[from] CheckpointError),
}

impl Game {
    /// From now on the copilot trains elsewhere (see the module contract).
    pub fn train_remotely(&mut self) {
        self.remote = true;
        self.copilot.act_for_learner();
    }

    pub fn trains_remotely(&self) -> bool {
        self.remote
    }

    /// The finished episode's training, once: `None` while an episode runs, when it owes
    /// none, or once handed out.
    pub fn take_training_job(&mut self) -> Option<TrainingJob> {
        if !self.remote || self.pending_updates == 0 || self.job_out {
            return None;
        }
        self.job_out = true;
        Some(TrainingJob {
            experience: self.copilot.take_experience(),
            updates: self.pending_updates,
        })
    }

    /// Whether a job is out and its answer not yet in.
    pub fn awaiting_learner(&self) -> bool {
        self.job_out
    }

    /// The learner's answer to the job out (and its updates' mean loss): the copilot takes
    /// it, and the episode's training is done.
    pub fn finish_training(
        &mut self,
        state: ActingState,
        loss: Option<f32>,
    ) -> Result<(), RemoteError> {
        if !self.job_out {
            return Err(RemoteError::NoJob);
        }
        self.copilot.take_acting_state(state)?;
        self.job_out = false;
        self.pending_updates = 0;
        if loss.is_some() {
            self.last_loss = loss;
        }
        Ok(())
    }

    /// Drops the training owed to a learner that is gone (its copilot replaced, or its
    /// worker failed): the next episode does not wait for it.
    pub fn forget_training(&mut self) {
        self.job_out = false;
        self.pending_updates = 0;
    }
}

impl Game {
    /// The learner's whole state ([`sa_agent::dqn::Learner::checkpoint`]), between episodes:
    /// the actor keeps only what it flies with, so what is kept of the copilot at a block's
    /// end (its target network, optimizer and replay too) is taken from the learner first.
    pub fn take_learner_state(&mut self, checkpoint: &[u8]) -> Result<(), RemoteError> {
        if self.job_out || self.pending_updates > 0 {
            return Err(RemoteError::Busy);
        }
        Ok(self.copilot.restore(checkpoint)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Keys, Mode, shipped_copilot};
    use sa_agent::dqn::Learner;
    use sa_sim::{EnvConfig, SceneKind};

    fn game() -> Game {
        let env = EnvConfig::new(SceneKind::Lander).build().unwrap();
        let mut g = Game::with_env(
            env,
            Mode::HumanCopilot,
            0.6,
            shipped_copilot(SceneKind::Lander),
            7,
        )
        .unwrap();
        g.record_steps = true;
        g
    }

    /// The page's copilot trained on the main thread, in the frames' slices (frames of
    /// 27.7 ms at p99, 57.2 ms at 4x CPU throttle); in a worker it must make the same
    /// copilot, or the exported sessions stop replaying.
    #[test]
    fn a_copilot_trained_by_a_learner_elsewhere_flies_bit_for_bit_as_one_trained_here() {
        let mut here = game();
        let mut there = game();
        there.train_remotely();
        let (spec, state) = there.copilot().learner_parts();
        let mut learner = Learner::new(spec, &state).unwrap();
        let keys = |frame: u32| Keys {
            up: !frame.is_multiple_of(3),
            left: frame % 11 < 3,
            ..Keys::default()
        };
        let mut episodes = (Vec::new(), Vec::new());
        let mut updates = 0;
        for frame in 0..40_000u32 {
            let (a, b) = (
                here.frame(0.02, keys(frame), 64),
                there.frame(0.02, keys(frame), 64),
            );
            // The count when the episode ended, before its own training (`copilot_updates`).
            updates += a.updates;
            if let Some(r) = a.finished {
                episodes.0.push((r, here.copilot().updates()));
            }
            if let Some(r) = b.finished {
                episodes.1.push((r, there.copilot().updates()));
            }
            if let Some(job) = there.take_training_job() {
                // Through bytes, as a worker's messages go.
                let e = Experience::from_bytes(&job.experience.to_bytes()).unwrap();
                let s = learner.train(e, job.updates as usize).unwrap();
                there
                    .finish_training(ActingState::from_bytes(&s.to_bytes()).unwrap(), None)
                    .unwrap();
            }
            if episodes.0.len() >= 6 && here.training().pending == 0 {
                break;
            }
        }
        assert!(updates > 0, "the copilot learned in these episodes");
        assert_eq!(episodes.0.len(), episodes.1.len());
        assert_eq!(
            episodes.0, episodes.1,
            "the episodes and their update counts differ"
        );
        assert_eq!(
            here.steps, there.steps,
            "the running episode's steps differ"
        );
        assert_eq!(here.copilot().q_params(), there.copilot().q_params());
        assert_eq!(here.copilot().checkpoint(), learner.checkpoint());
        // The actor holds only what it flies with: a block's snapshot is made after it takes
        // the learner's whole state, and is then the local copilot's.
        there.take_learner_state(&learner.checkpoint()).unwrap();
        assert_eq!(here.copilot().checkpoint(), there.copilot().checkpoint());
    }

    #[test]
    fn an_answer_without_a_job_or_out_of_step_changes_nothing() {
        let mut g = game();
        g.train_remotely();
        let (spec, state) = g.copilot().learner_parts();
        let mut learner = Learner::new(spec, &state).unwrap();
        let nothing = shipped_copilot(SceneKind::Lander).take_experience();
        let stale = learner.train(nothing, 0).unwrap();
        assert!(matches!(
            g.finish_training(stale.clone(), None),
            Err(RemoteError::NoJob)
        ));
        let mut frame = 0;
        let job = loop {
            g.frame(0.02, Keys::default(), 64);
            if let Some(j) = g.take_training_job() {
                break j;
            }
            frame += 1;
            assert!(frame < 10_000, "an episode ends");
        };
        assert!(g.take_training_job().is_none(), "a job is handed out once");
        let before = g.copilot().q_params().to_vec();
        // An answer from before this episode's steps is refused.
        assert!(matches!(
            g.finish_training(stale, None),
            Err(RemoteError::Refused(SplitError::OutOfStep { .. }))
        ));
        assert!(g.awaiting_learner());
        assert!(ActingState::from_bytes(b"not a message").is_err());
        let s = learner.train(job.experience, job.updates as usize).unwrap();
        g.finish_training(s, None).unwrap();
        assert!(!g.awaiting_learner());
        assert_eq!(g.training().pending, 0);
        assert_eq!(before.len(), g.copilot().q_params().len());
    }

    /// The page's pause was padded to the training time it measured (25 s at 4x CPU
    /// throttle): with the training elsewhere, the pause is the study's, and what an episode
    /// waits past it for its training is counted in frame time, for the record.
    #[test]
    fn an_episode_that_waits_past_its_pause_for_training_counts_the_wait() {
        let mut g = game();
        g.train_remotely();
        g.between_episodes = 0.5;
        let (spec, state) = g.copilot().learner_parts();
        let mut learner = Learner::new(spec, &state).unwrap();
        let mut frames = 0;
        while g.pause_left().is_none() {
            g.frame(0.02, Keys::default(), 64);
            frames += 1;
            assert!(frames < 10_000, "an episode ends");
        }
        let job = g
            .take_training_job()
            .expect("a learned episode owes training");
        // 1.2 s of frames with the learner's answer not in: 0.5 s of pause, 0.7 s waited.
        for i in 0..12 {
            g.frame(0.1, Keys::default(), 64);
            let left = g.pause_left().expect("still between episodes");
            assert!(
                (left - (0.4 - 0.1 * f64::from(i)).max(0.0)).abs() < 1e-9,
                "{left}"
            );
        }
        let s = learner.train(job.experience, job.updates as usize).unwrap();
        g.finish_training(s, None).unwrap();
        g.frame(0.1, Keys::default(), 64);
        assert!(g.pause_left().is_none(), "the next episode started");
        // The frame that starts it counts too: it ran past the pause with training owed.
        assert!((g.waited_s() - 0.7).abs() < 1e-9, "{}", g.waited_s());
        g.restart_at(3);
        assert_eq!(g.waited_s(), 0.0);
    }
}
