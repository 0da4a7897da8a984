//! A run's gradient updates: in each step, in order (reproducible from
//! the seed), or on a thread of their own beside a real-time environment
//! ([`Trainer::update_in_background`]).

use crate::env::Env;
use crate::train::agent::{Agent, HumanSource};
use crate::train::replay::Batch;
use crate::train::sac::{UpdateError, UpdateStats};

use super::Trainer;
use super::config::{EpisodeInfo, TrainError, TrainHuman};
use super::metrics::{UPDATE_ROW_EVERY, add_stats, mean_stats};

/// What a background update hands back.
pub(in crate::train) struct Learned {
    agent: Box<Agent>,
    /// The environment step it started at, and its updates' statistics.
    step: u64,
    result: Result<Vec<UpdateStats>, UpdateError>,
}

impl<E: Env + Clone> Trainer<E>
where
    E::Info: EpisodeInfo,
{
    /// The gradient updates of environment step `step` (counted from 1),
    /// once `learning_starts` steps are done and the replay holds data.
    pub(super) fn update(&mut self, step: u64) -> Result<(), TrainError> {
        if (step as usize) < self.cfg.sac.learning_starts || self.replay.is_empty() {
            return Ok(());
        }
        for _ in 0..self.cfg.sac.updates_per_step {
            self.replay.sample_into(self.cfg.sac.batch_size, &mut self.rng, &mut self.batch);
            let human = self.human.as_ref().map(|h| h as &dyn HumanSource);
            let u = self.agent.update(&self.batch, human).map_err(|error| TrainError::NonFinite { step, error })?;
            self.note_update(step, &u)?;
        }
        Ok(())
    }

    /// Starts the updates of environment step `step` on a thread of their
    /// own ([`Self::update_in_background`]) unless the last ones still run.
    pub(super) fn start_update(&mut self, step: u64) -> Result<(), TrainError> {
        if self.learner.is_some() || (step as usize) < self.cfg.sac.learning_starts || self.replay.is_empty() {
            return Ok(());
        }
        let human = match self.human.as_ref().map(TrainHuman::try_clone) {
            Some(None) => return self.update(step),
            Some(h) => h,
            None => None,
        };
        let batches: Vec<Batch> = (0..self.cfg.sac.updates_per_step)
            .map(|_| {
                let mut b = Batch::default();
                self.replay.sample_into(self.cfg.sac.batch_size, &mut self.rng, &mut b);
                b
            })
            .collect();
        let mut agent = Box::new(self.agent.learner_copy());
        let lowered = self.background_lowered;
        let spawned = std::thread::Builder::new().name("una-learner".into()).spawn(move || {
            if lowered {
                let _ = crate::train::run_in_background();
            }
            let mut stats = Vec::with_capacity(batches.len());
            for b in &batches {
                match agent.update(b, human.as_ref().map(|h| h as &dyn HumanSource)) {
                    Ok(u) => stats.push(u),
                    Err(e) => return Learned { agent, step, result: Err(e) },
                }
            }
            Learned { agent, step, result: Ok(stats) }
        });
        match spawned {
            Ok(h) => {
                self.learner = Some(h);
                Ok(())
            }
            // No thread to be had: this step's updates in line.
            Err(_) => self.update(step),
        }
    }

    /// Takes in the background update's networks and statistics once it
    /// has finished (with `wait`, waiting for it).
    pub(super) fn collect_update(&mut self, wait: bool) -> Result<(), TrainError> {
        let Some(h) = self.learner.take_if(|h| wait || h.is_finished()) else { return Ok(()) };
        let learned = h.join().map_err(|_| TrainError::Setup("the background update panicked".to_owned()))?;
        // A failed update's networks are not taken in: the agent keeps the
        // last good ones.
        let stats = learned.result.map_err(|error| TrainError::NonFinite { step: learned.step, error })?;
        self.agent.adopt(*learned.agent);
        for u in stats {
            self.note_update(learned.step, &u)?;
        }
        Ok(())
    }

    /// Adds an update's statistics to the episode's sums and to the window
    /// of `updates.csv`, writing the window's row when it is full.
    fn note_update(&mut self, step: u64, u: &UpdateStats) -> Result<(), TrainError> {
        add_stats(&mut self.sums.updates, u);
        self.sums.update_count += 1;
        add_stats(&mut self.window.sums, u);
        self.window.count += 1;
        if self.window.count >= UPDATE_ROW_EVERY {
            let window = std::mem::take(&mut self.window);
            if let Some(m) = self.metrics.as_mut() {
                m.updates(step, self.agent.updates(), &mean_stats(&window.sums, window.count))?;
            }
        }
        Ok(())
    }
}
