//! How many participants a study needs: the power of its repeated-measures ANOVA (solo
//! against assisted, on success and on crash) for the effect its sessions show.
//!
//! Contract: two methods, each stated where its figures are printed.
//! - [`noncentral`]: the noncentral F for the observed effect (`stats::rm_anova_power`),
//!   for any sessions, real or rehearsed; what `sa analyze` reports.
//! - [`resampled`]: simulation over rehearsal draws: groups of N participants drawn with
//!   replacement from a pool of rehearsed participants, half from each counterbalanced order
//!   (the first order gets the odd one), each group tested as the analysis tests it; the
//!   power is the share of groups with p < 0.05. What `sa rehearse --power` prints.
//!
//! Both are pure and seeded; the statistics are those of [`sa_stats`].

use std::fmt::Write;

use serde::Serialize;

use super::StudyError;
use super::analysis::{ParticipantRates, SceneAnalysis, analyze};
use super::definition::Condition;
use super::record::Session;
use sa_sim::rng::SimRng;
use sa_stats::{Anova, participants_for_power, rm_anova, rm_anova_power};

/// The test level every power figure here is for.
pub const ALPHA: f64 = 0.05;
/// The power a researcher plans for.
pub const TARGET: f64 = 0.8;
/// The largest group [`noncentral`] searches.
pub const MAX_PARTICIPANTS: usize = 500;

/// The noncentral-F power of one measure's ANOVA.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Noncentral {
    pub measure: &'static str,
    pub participants: usize,
    /// The power at the sessions' own number of participants.
    pub power_here: f64,
    /// The fewest participants for [`TARGET`] power at [`ALPHA`], if at most
    /// [`MAX_PARTICIPANTS`] do.
    pub needed: Option<usize>,
}

/// The noncentral-F power of the analysis' two ANOVAs (see the module contract).
pub fn noncentral(a: &SceneAnalysis) -> Vec<Noncentral> {
    let n = a.anova_participants;
    [("success", &a.anova_success), ("crash", &a.anova_crash)]
        .into_iter()
        .filter_map(|(measure, anova)| {
            let anova = anova.as_ref()?;
            Some(Noncentral {
                measure,
                participants: n,
                power_here: rm_anova_power(anova, n, n, ALPHA),
                needed: participants_for_power(anova, n, TARGET, ALPHA, MAX_PARTICIPANTS),
            })
        })
        .collect()
}

/// One group size's resampled power.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PowerRow {
    pub participants: usize,
    pub success: f64,
    pub crash: f64,
    /// Both ANOVAs below [`ALPHA`] in the same group.
    pub both: f64,
}

/// Solo and assisted rates of each participant who flew both, grouped by condition order.
fn paired_by_order(pool: &[Session], a: &SceneAnalysis) -> Vec<Vec<[f64; 4]>> {
    let find = |p: &str, c: Condition| -> Option<&ParticipantRates> {
        a.rates
            .iter()
            .find(|r| r.participant == p && r.condition == c)
    };
    let mut orders: Vec<(Vec<Condition>, Vec<[f64; 4]>)> = Vec::new();
    for s in pool {
        let (Some(solo), Some(assisted)) = (
            find(&s.session_id, Condition::Pilot),
            find(&s.session_id, Condition::PilotCopilot),
        ) else {
            continue;
        };
        let row = [
            solo.success(),
            assisted.success(),
            solo.crash(),
            assisted.crash(),
        ];
        match orders.iter_mut().find(|(o, _)| *o == s.order) {
            Some((_, rows)) => rows.push(row),
            None => orders.push((s.order.clone(), vec![row])),
        }
    }
    orders.sort_by(|x, y| format!("{:?}", x.0).cmp(&format!("{:?}", y.0)));
    orders.into_iter().map(|(_, rows)| rows).collect()
}

/// Resampled power at each of `sizes` (see the module contract), `draws` groups each.
pub fn resampled(
    pool: &[Session],
    sizes: &[usize],
    draws: u32,
    seed: u64,
) -> Result<Vec<PowerRow>, StudyError> {
    let analyses = analyze(pool, 0);
    let [a] = analyses.as_slice() else {
        return Err(StudyError::Record(format!(
            "a power pool is one study's sessions, not {}",
            analyses.len()
        )));
    };
    let groups = paired_by_order(pool, a);
    if groups.is_empty() || groups.iter().any(Vec::is_empty) {
        return Err(StudyError::Record(
            "the power pool has no participant who flew both the solo and the assisted block"
                .into(),
        ));
    }
    let mut rng = SimRng::new(seed ^ 0x706f_7765);
    let below = |t: Option<Anova>| t.is_some_and(|t| t.p < ALPHA);
    Ok(sizes
        .iter()
        .map(|&n| {
            let (mut s, mut c, mut both) = (0u32, 0u32, 0u32);
            for _ in 0..draws {
                let mut rows = Vec::with_capacity(n);
                for k in 0..n {
                    let g = &groups[k % groups.len()];
                    rows.push(g[rng.int_inclusive(0, g.len() as i64 - 1) as usize]);
                }
                let success = rm_anova(&rows.iter().map(|r| vec![r[0], r[1]]).collect::<Vec<_>>());
                let crash = rm_anova(&rows.iter().map(|r| vec![r[2], r[3]]).collect::<Vec<_>>());
                let (bs, bc) = (below(success), below(crash));
                s += u32::from(bs);
                c += u32::from(bc);
                both += u32::from(bs && bc);
            }
            let share = |k: u32| f64::from(k) / f64::from(draws.max(1));
            PowerRow {
                participants: n,
                success: share(s),
                crash: share(c),
                both: share(both),
            }
        })
        .collect())
}

/// The resampled power as a Markdown table, with its method.
pub fn resampled_table(rows: &[PowerRow], pool: u32, draws: u32) -> String {
    let mut out = format!(
        "\nPower (RM-ANOVA at p < {ALPHA}): {draws} groups per size drawn with replacement from {pool} rehearsed participants on fresh seeds, half from each order\n\n| participants | success | crash | both |\n|---|---|---|---|\n"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {:.2} | {:.2} | {:.2} |",
            r.participants, r.success, r.crash, r.both
        );
    }
    out
}

/// What `sa rehearse` prints of one study's analysis: the rates by condition, how many
/// participants did better assisted, the ANOVAs and the noncentral power.
pub fn rehearsal_summary(a: &SceneAnalysis) -> String {
    let mut out = format!(
        "\n{} ({} participants)\n\n{}",
        a.studies.join(", "),
        a.participants.len(),
        super::tables::conditions_table(a)
    );
    if let Some(solo) = &a.solo_copilot {
        let n = f64::from(solo.counts.episodes.max(1));
        let _ = writeln!(
            out,
            "| copilot alone ({}) | | {} | {:.3} | {:.3} | |",
            solo.source,
            solo.counts.episodes,
            f64::from(solo.counts.successes) / n,
            f64::from(solo.counts.crashes) / n
        );
    }
    let better = better_assisted(a);
    let _ = writeln!(
        out,
        "\nAssisted success above solo for {} of {} participants, assisted crash below solo for {}; both for {}.",
        better.0, better.3, better.1, better.2
    );
    for (name, t) in [("success", &a.anova_success), ("crash", &a.anova_crash)] {
        match t {
            Some(t) => {
                let _ = writeln!(
                    out,
                    "RM-ANOVA on {name}: F({}, {}) = {:.2}, p = {:.2e}",
                    t.df_effect, t.df_error, t.f, t.p
                );
            }
            None => {
                let _ = writeln!(
                    out,
                    "RM-ANOVA on {name}: not defined (no variance left, or fewer than 2 participants)"
                );
            }
        }
    }
    for p in noncentral(a) {
        let _ = writeln!(
            out,
            "Power on {} at {} participants (noncentral F for this effect): {:.2}; {} for {:.0}% power",
            p.measure,
            p.participants,
            p.power_here,
            p.needed.map_or(
                format!("more than {MAX_PARTICIPANTS} participants"),
                |n| format!("{n} participants")
            ),
            100.0 * TARGET
        );
    }
    out
}

/// (success above solo, crash below solo, both, participants who flew both).
pub fn better_assisted(a: &SceneAnalysis) -> (usize, usize, usize, usize) {
    let find = |p: &str, c| {
        a.rates
            .iter()
            .find(|r| r.participant == p && r.condition == c)
    };
    let (mut s, mut c, mut both, mut n) = (0, 0, 0, 0);
    for p in &a.participants {
        let (Some(solo), Some(assisted)) =
            (find(p, Condition::Pilot), find(p, Condition::PilotCopilot))
        else {
            continue;
        };
        n += 1;
        let bs = assisted.success() > solo.success();
        let bc = assisted.crash() < solo.crash();
        s += usize::from(bs);
        c += usize::from(bc);
        both += usize::from(bs && bc);
    }
    (s, c, both, n)
}
