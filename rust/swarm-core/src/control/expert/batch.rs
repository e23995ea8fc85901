//! The batched expert: one [`Expert`] per world of a [`BatchEnv`], acting on all of them in
//! one call (in parallel over worlds). Control over the batch, so it lives with the expert:
//! the env stage knows nothing of controllers.

use rayon::prelude::*;

use super::{Expert, ExpertConfig};
use crate::env::batch::BatchEnv;
use crate::env::SwarmEnv;
use crate::error::{ConfigError, EnvError};

/// One expert per world, acting on a [`BatchEnv`] (in parallel over worlds).
pub struct BatchExpert {
    experts: Vec<Expert>,
    actions: Vec<f32>,
}

impl BatchExpert {
    pub fn new(cfg: &ExpertConfig, batch: &BatchEnv) -> Result<Self, ConfigError> {
        // One fast-MPC model for all worlds (same scenario), not one per world.
        let mut experts: Vec<Expert> = Vec::with_capacity(batch.num_worlds());
        for e in 0..batch.num_worlds() {
            let model = experts.first().and_then(|e| e.fast_model().cloned());
            experts.push(Expert::new_sharing(
                cfg.clone(),
                batch.world(e),
                model.as_ref(),
            )?);
        }
        Ok(Self {
            actions: vec![0.0; 3 * batch.rows()],
            experts,
        })
    }

    /// The expert's actions for every row (rows × 3) for the batch's current state.
    pub fn act(&mut self, batch: &mut BatchEnv) -> Result<&[f32], EnvError> {
        let n3 = 3 * batch.n_drones();
        let run =
            |((ex, env), out): ((&mut Expert, &mut SwarmEnv), &mut [f32])| -> Result<(), EnvError> {
                out.copy_from_slice(ex.act(env)?);
                Ok(())
            };
        // A control step costs ~1 ms per world (12 MPC solves): parallel pays from 2 worlds.
        if self.experts.len() >= 2 {
            self.experts
                .par_iter_mut()
                .zip(batch.par_worlds_mut())
                .zip(self.actions.par_chunks_mut(n3))
                .try_for_each(run)?;
        } else {
            self.experts
                .iter_mut()
                .zip(batch.worlds_mut())
                .zip(self.actions.chunks_mut(n3))
                .try_for_each(run)?;
        }
        Ok(&self.actions)
    }
}
