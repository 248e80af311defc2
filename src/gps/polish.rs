//! Polishing: after the first noise-free success, the controllers that succeed are rehearsed on
//! perturbed cells, and the one that succeeds most is kept.
//!
//! A controller that has just succeeded in its one noise-free rollout often succeeds only
//! there: executed on a cell that differs slightly, the part meets the entry a little elsewhere
//! and stops on the rim. The next iterations' controllers differ in exactly that. So each
//! successful controller is rehearsed, [`super::REHEARSALS`] executions perturbed as an
//! execution again is (from the `Rehearsal` stream, never the `Execution` stream it is judged
//! on), and [`Trainer::polish`] keeps the one rehearsed best, with the training state that
//! produced it.

use serde::{Deserialize, Serialize};

use super::{GpsError, Repeats, TrainError, Trainer};

/// What polishing did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polish {
    /// Iterations run after the first success.
    pub iterations: u64,
    /// Rollouts they and the rehearsals drew (all counted, the discarded iterations' too).
    pub rollouts: u64,
    /// Iterations of the kept controller's training (the first success's, or a later one's).
    pub kept_iterations: u64,
    /// Rehearsals of the kept controller that succeeded (of `rehearsals`).
    pub rehearsal_successes: u64,
    /// Rehearsals of each controller.
    pub rehearsals: u64,
}

impl Trainer {
    /// Rehearse the latest controller (`rehearse(trainer, candidate)`, candidate 0 first),
    /// then up to `max` iterations, rehearsing each controller that succeeds noise-free; keeps
    /// the one rehearsed best (ties: the earlier) and stops once one succeeds in every
    /// rehearsal. `on_iteration` sees the trainer after every iteration and returns false to
    /// stop (cancellation). Nothing happens (`None`) unless the latest controller succeeds. An
    /// iteration the policy search gives out on ([`GpsError::EtaDiverged`],
    /// [`GpsError::FitSingular`]) ends polishing; other errors are returned.
    pub fn polish(
        &mut self,
        max: usize,
        rehearse: &mut dyn FnMut(&Trainer, u64) -> Result<Repeats, TrainError>,
        on_iteration: &mut dyn FnMut(&Trainer) -> bool,
    ) -> Result<Option<Polish>, TrainError> {
        if max == 0 || !self.last_eval.as_ref().is_some_and(|e| e.success) {
            return Ok(None);
        }
        let start = (self.iterations.len() as u64, self.rollouts());
        let first = rehearse(self, 0)?;
        let mut drawn = first.repeats;
        let mut kept = (first.successes, first.repeats, self.clone());
        let mut candidate = 0;
        while kept.0 < kept.1 && self.iterations.len() as u64 - start.0 < max as u64 {
            let row = match self.iterate() {
                Ok(row) => row,
                Err(TrainError::Gps(
                    GpsError::EtaDiverged { .. } | GpsError::FitSingular { .. },
                )) => {
                    break;
                }
                Err(e) => return Err(e),
            };
            let go_on = on_iteration(self);
            if row.success {
                candidate += 1;
                let r = rehearse(self, candidate)?;
                drawn += r.repeats;
                if r.successes > kept.0 {
                    kept = (r.successes, r.repeats, self.clone());
                }
            }
            if !go_on {
                break;
            }
        }
        let iterations = self.iterations.len() as u64 - start.0;
        let rollouts = self.rollouts() - start.1 + drawn;
        let (rehearsal_successes, rehearsals, trainer) = kept;
        *self = trainer;
        Ok(Some(Polish {
            iterations,
            rollouts,
            kept_iterations: self.iterations.len() as u64,
            rehearsal_successes,
            rehearsals,
        }))
    }
}
