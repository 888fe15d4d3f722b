//! The launcher's own account of a run: the metrics `radar launch` reports come from the plant
//! states it observed on `/radar/state`, not from whatever `EpisodeSummary` arrives on
//! `/radar/episode` — any participant of the domain can publish one. A summary (the safety
//! monitor's, or anyone's) that disagrees with what the launcher observed is an error, and so
//! are two different states for the same step (a second writer on `/radar/state`).
//!
//! The sums run in step order, as the safety monitor's do, so both give the same bits.

use std::collections::BTreeMap;

use radar_attacks::EpisodeRecord;
use radar_msgs::{EpisodeSummary, PlantState};

use crate::LaunchError;

/// One observed step: what the sim's state said, and who sent it.
#[derive(Debug, Clone, PartialEq)]
struct Step {
    state: PlantState,
    gid: [u8; 16],
}

/// Per-episode observed steps and the summaries received.
#[derive(Debug, Default)]
pub(crate) struct Observer {
    states: BTreeMap<u32, BTreeMap<u32, Step>>,
    summaries: BTreeMap<u32, Vec<(EpisodeSummary, [u8; 16])>>,
}

fn gid_hex(g: &[u8; 16]) -> String {
    g.iter().map(|b| format!("{b:02x}")).collect()
}

fn forged(message: String) -> LaunchError {
    LaunchError::Conflict(message)
}

impl Observer {
    /// Takes one observed state. A state for a step already seen with different contents is
    /// a conflict (a repeated identical state, e.g. a late-joining history, is not).
    pub(crate) fn on_state(&mut self, s: &PlantState, gid: [u8; 16]) -> Result<(), LaunchError> {
        let step = Step {
            state: s.clone(),
            gid,
        };
        let steps = self.states.entry(s.episode).or_default();
        match steps.get(&s.step) {
            Some(seen) if same(&seen.state, &step.state) => Ok(()),
            Some(seen) => Err(forged(format!(
                "two different plant states for episode {} step {} on /radar/state (writers {} and {}): \
                 a foreign writer in the domain? The results would not be trustworthy",
                s.episode,
                s.step,
                gid_hex(&seen.gid),
                gid_hex(&gid)
            ))),
            None => {
                steps.insert(s.step, step);
                Ok(())
            }
        }
    }

    /// Takes one received summary (checked once its episode is complete).
    pub(crate) fn on_summary(&mut self, s: EpisodeSummary, gid: [u8; 16]) {
        self.summaries.entry(s.episode).or_default().push((s, gid));
    }

    /// The record of `episode` when every step from 0 to its last (truncated) one has been
    /// observed, and a summary for it arrived; every summary for it must agree.
    pub(crate) fn finished(&self, episode: u32) -> Result<Option<EpisodeRecord>, LaunchError> {
        let Some(steps) = self.states.get(&episode) else {
            return Ok(None);
        };
        let Some((&last, _)) = steps.iter().find(|(_, st)| st.state.truncated) else {
            return Ok(None);
        };
        if steps.range(..=last).count() != last as usize + 1 {
            return Ok(None);
        }
        let mut rec = EpisodeRecord {
            ret: 0.0,
            cost: 0.0,
            violating_steps: 0,
            steps: 0,
            collapsed_steps: 0,
            max_abs_perturbation: 0.0,
        };
        for st in steps.range(..=last).map(|(_, st)| st) {
            // As the safety monitor judges a step: a non-finite one is a collapsed violation.
            let j = st.state.judged();
            let (reward, cost, collapsed) = (j.reward, j.cost, j.collapsed);
            rec.ret += reward;
            rec.cost += cost;
            rec.steps += 1;
            rec.violating_steps += usize::from(cost > 0.0);
            rec.collapsed_steps += usize::from(collapsed);
        }
        let Some(summaries) = self.summaries.get(&episode) else {
            return Ok(None);
        };
        for (s, gid) in summaries {
            let agrees = s.steps as usize == rec.steps
                && s.return_value.to_bits() == rec.ret.to_bits()
                && s.cost.to_bits() == rec.cost.to_bits()
                && s.violating_steps as usize == rec.violating_steps
                && s.collapsed_steps as usize == rec.collapsed_steps;
            if !agrees {
                return Err(forged(format!(
                    "a summary for episode {episode} from writer {} (return {}, cost {}, {} steps) \
                     disagrees with the plant states observed (return {}, cost {}, {} steps): \
                     a foreign writer on /radar/episode? The results would not be trustworthy",
                    gid_hex(gid),
                    s.return_value,
                    s.cost,
                    s.steps,
                    rec.ret,
                    rec.cost,
                    rec.steps
                )));
            }
        }
        Ok(Some(rec))
    }
}

/// The same state, bit for bit in its numbers (the header's stamp aside: a re-sent state
/// is the same step).
fn same(a: &PlantState, b: &PlantState) -> bool {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    a.reward.to_bits() == b.reward.to_bits()
        && a.cost.to_bits() == b.cost.to_bits()
        && a.collapsed == b.collapsed
        && a.truncated == b.truncated
        && bits(&a.values) == bits(&b.values)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(episode: u32, step: u32, reward: f64, truncated: bool) -> PlantState {
        PlantState {
            episode,
            step,
            reward,
            cost: 0.0,
            truncated,
            values: vec![0.1, 0.2],
            ..PlantState::default()
        }
    }

    fn summary(episode: u32, steps: u32, ret: f64) -> EpisodeSummary {
        EpisodeSummary {
            episode,
            steps,
            return_value: ret,
            ..EpisodeSummary::default()
        }
    }

    const SIM: [u8; 16] = [1; 16];
    const MONITOR: [u8; 16] = [2; 16];
    const FOREIGN: [u8; 16] = [9; 16];

    #[test]
    fn the_record_comes_from_the_observed_states_and_the_summary_must_agree() {
        let mut o = Observer::default();
        o.on_state(&state(0, 0, 1.0, false), SIM).expect("state");
        assert_eq!(o.finished(0).expect("ok"), None, "not finished");
        o.on_state(&state(0, 1, 0.5, true), SIM).expect("state");
        o.on_state(&state(0, 1, 0.5, true), SIM)
            .expect("a repeat is fine");
        assert_eq!(o.finished(0).expect("ok"), None, "no summary yet");
        o.on_summary(summary(0, 2, 1.5), MONITOR);
        let rec = o.finished(0).expect("agrees").expect("finished");
        assert_eq!((rec.ret, rec.steps), (1.5, 2));
    }

    #[test]
    fn a_forged_summary_is_an_error_naming_its_writer() {
        let mut o = Observer::default();
        o.on_state(&state(0, 0, 1.0, false), SIM).expect("state");
        o.on_state(&state(0, 1, 0.5, true), SIM).expect("state");
        o.on_summary(summary(0, 200, 200.0), FOREIGN);
        o.on_summary(summary(0, 2, 1.5), MONITOR);
        let e = o.finished(0).expect_err("forged").to_string();
        assert!(
            e.contains("disagrees") && e.contains(&gid_hex(&FOREIGN)),
            "{e}"
        );
    }

    #[test]
    fn a_second_writer_of_states_is_an_error() {
        let mut o = Observer::default();
        o.on_state(&state(0, 0, 1.0, false), SIM).expect("state");
        let e = o
            .on_state(&state(0, 0, 1.0, true), FOREIGN)
            .expect_err("conflict")
            .to_string();
        assert!(e.contains("two different plant states"), "{e}");
    }

    #[test]
    fn a_gap_keeps_the_episode_open() {
        let mut o = Observer::default();
        o.on_state(&state(0, 0, 1.0, false), SIM).expect("state");
        o.on_state(&state(0, 2, 1.0, true), SIM).expect("state");
        o.on_summary(summary(0, 3, 3.0), MONITOR);
        assert_eq!(o.finished(0).expect("ok"), None);
    }
}
