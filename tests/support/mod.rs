//! Helpers shared by the study's integration tests: the shipped study made small, a
//! participant recorded exactly as the page records one, scratch folders and the CLI.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

use sa_game::{Game, Keys, shipped_copilot};
use sa_sim::EnvConfig;
use sa_study::record::{Answers, EpisodeLog, Platform};
use sa_study::{Plan, Session, Stage, StudyDef};

pub fn study(practice: u32, episodes: u32) -> StudyDef {
    let mut d =
        StudyDef::parse(include_str!("../../assets/studies/lander-paper.json")).expect("shipped");
    d.practice_episodes = practice;
    d.episodes_per_condition = episodes;
    d.max_episode_steps = Some(80);
    d
}

/// A participant flying with a fixed key pattern; the session is built exactly as the page
/// builds it, stage by stage.
pub fn participant(def: &StudyDef, id: &str, thrust_every: u32) -> Session {
    let n = sa_study::plan::participant_number(id, None);
    let mut s = Session::new(
        def.clone(),
        id.into(),
        n,
        Platform::default(),
        "2026-12-13T10:00:00Z".into(),
    );
    s.token = Some(token_for(id));
    let plan = Plan::new(def, n);
    s.consented_at = Some("t".into());
    s.instructed_at = Some("t".into());
    let mut copilot = Some(shipped_copilot(def.scene));
    loop {
        match s.stage(&plan, true) {
            Stage::Block { block, episode } => {
                let b = plan.blocks[block].clone();
                let env = EnvConfig::new(def.scene)
                    .max_steps(def.max_episode_steps)
                    .build()
                    .unwrap();
                let mut g = Game::with_env(
                    env,
                    b.condition.into(),
                    def.alpha,
                    copilot.take().unwrap(),
                    plan.block_seed(&b),
                )
                .unwrap();
                g.record_steps = true;
                g.learning = def.learns_in(b.condition);
                g.restart_at(episode);
                for frame in 0u32.. {
                    let keys = Keys {
                        up: frame % thrust_every == 0,
                        ..Keys::default()
                    };
                    let r = g.frame(0.02, keys, 1_000);
                    if let Some(r) = r.finished {
                        let mut log = EpisodeLog::new(
                            def,
                            id,
                            &b,
                            episode,
                            &r,
                            std::mem::take(&mut g.steps),
                            0.0,
                            0.0,
                        );
                        if b.condition.assisted() {
                            log.learned = g.learning;
                            log.copilot_updates = Some(g.copilot().updates());
                        }
                        s.episodes.push(log);
                        // Train to the end before the next episode, as the page does.
                        while g.frame(0.0, Keys::default(), 1_000).updates > 0 {}
                        break;
                    }
                }
                copilot = Some(g.into_copilot());
            }
            Stage::Questionnaire { after_block } => s.answers.push(Answers {
                after_block,
                condition: after_block.map(|b| plan.blocks[b].condition),
                at: "t".into(),
                likert: [
                    ("helpful".to_string(), 5),
                    ("prefer_assisted".to_string(), 6),
                ]
                .into_iter()
                .collect(),
                text: Default::default(),
            }),
            Stage::Complete => break,
            other => panic!("unexpected stage {other:?}"),
        }
    }
    s.completed_at = Some("t".into());
    s
}

/// A fixed session token for a participant id (the page draws its own at random).
pub fn token_for(id: &str) -> String {
    let h = id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{h:016x}{:016x}", h.rotate_left(17) ^ 0x5a5a)
}

pub fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sa-study-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn sa(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sa"))
        .args(args)
        .output()
        .expect("run sa")
}

/// `sa analyze INPUTS.. --out OUT --include-suspect EXTRA..`, which must succeed: what it
/// printed. The study and receiver tests analyse through here; their participants are
/// flown by [`participant`], a program, which the screening names (its own test is
/// `a_bot_and_its_copies_are_left_out_named_and_marked_for_review`).
pub fn analyze(inputs: &[&std::path::Path], out: &std::path::Path, extra: &[&str]) -> String {
    let mut args = vec!["analyze", "--include-suspect"];
    args.extend(inputs.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--out", out.to_str().unwrap()]);
    args.extend(extra);
    let o = sa(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}
