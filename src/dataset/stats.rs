//! Per-episode feature statistics, as LeRobot's `meta/episodes_stats.jsonl`
//! keeps them: min, max, mean, std and count of every numeric feature.

use serde_json::{Value, json};

use super::parquet_io::EpisodeIndices;
use super::schema::Frame;

/// Running statistics of a vector feature.
#[derive(Debug, Clone)]
struct Acc {
    min: Vec<f64>,
    max: Vec<f64>,
    sum: Vec<f64>,
    sq: Vec<f64>,
    count: u64,
}

impl Acc {
    fn new(dim: usize) -> Self {
        Self { min: vec![f64::INFINITY; dim], max: vec![f64::NEG_INFINITY; dim], sum: vec![0.0; dim], sq: vec![0.0; dim], count: 0 }
    }

    fn push(&mut self, v: impl IntoIterator<Item = f64>) {
        for (i, x) in v.into_iter().enumerate().take(self.min.len()) {
            self.min[i] = self.min[i].min(x);
            self.max[i] = self.max[i].max(x);
            self.sum[i] += x;
            self.sq[i] += x * x;
        }
        self.count += 1;
    }

    fn finish(&self) -> Value {
        let n = self.count.max(1) as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let std: Vec<f64> = self.sq.iter().zip(&mean).map(|(q, m)| (q / n - m * m).max(0.0).sqrt()).collect();
        let fix = |v: &[f64]| v.iter().map(|x| if x.is_finite() { *x } else { 0.0 }).collect::<Vec<_>>();
        json!({ "min": fix(&self.min), "max": fix(&self.max), "mean": mean, "std": std, "count": [self.count] })
    }
}

/// One line of `episodes_stats.jsonl` for an episode.
#[must_use]
pub fn episode_stats(episode_index: u64, frames: &[Frame], ix: EpisodeIndices) -> Value {
    let obs_dim = frames.first().map_or(0, |f| f.observation.len());
    let mut obs = Acc::new(obs_dim);
    let mut action = Acc::new(2);
    let mut human = Acc::new(2);
    let mut ai = Acc::new(2);
    let mut raw = Acc::new(4);
    let mut vehicle = Acc::new(7);
    let mut scalars: Vec<(&str, Acc)> =
        ["index", "episode_index", "frame_index", "task_index", "timestamp", "reward", "intervention", "terminated", "truncated"]
            .into_iter()
            .map(|n| (n, Acc::new(1)))
            .collect();
    for (k, f) in frames.iter().enumerate() {
        obs.push(f.observation.iter().map(|v| f64::from(*v)));
        action.push(f.action.iter().map(|v| f64::from(*v)));
        if let Some(h) = f.action_human {
            human.push(h.iter().map(|v| f64::from(*v)));
        }
        if let Some(a) = f.action_ai {
            ai.push(a.iter().map(|v| f64::from(*v)));
        }
        if let Some(r) = f.raw_input {
            raw.push(r.iter().map(|v| f64::from(*v)));
        }
        vehicle.push(f.vehicle);
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        let values = [
            (ix.first_index + k as u64) as f64,
            ix.episode_index as f64,
            k as f64,
            ix.task_index as f64,
            f64::from(f.timestamp_s),
            f.reward,
            b(f.intervention),
            b(f.terminated),
            b(f.truncated),
        ];
        for ((_, acc), v) in scalars.iter_mut().zip(values) {
            acc.push([v]);
        }
    }
    let mut stats = serde_json::Map::new();
    stats.insert("observation.state".into(), obs.finish());
    stats.insert("action".into(), action.finish());
    stats.insert("action.human".into(), human.finish());
    stats.insert("action.ai".into(), ai.finish());
    stats.insert("input.raw".into(), raw.finish());
    stats.insert("vehicle.state".into(), vehicle.finish());
    for (name, acc) in &scalars {
        stats.insert((*name).into(), acc.finish());
    }
    json!({ "episode_index": episode_index, "stats": stats })
}
