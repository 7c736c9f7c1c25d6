//! DAgger episodes sent where the policy fails (`demos collect --dagger ... --focus-failures`).
//!
//! In a task whose scene holds one of several objects per episode (`scene.spawn: one_of`, trash
//! sorting's 18), a policy that fails on a few of them gets few episodes of those few when every
//! episode draws its object uniformly: sorting's policy after four rounds failed most on the toy
//! ring, the black bag and the clear bag (what focused rounds gave it: README, Trash sorting).
//! Here each episode's object is drawn in proportion to the posterior mean of its failure rate
//! in this collection so far, (failures + 1) / (episodes + 2): every object starts at one half,
//! so each is tried, and those the policy keeps failing on are drawn more and more often, those
//! it masters less (but never not at all).

use aquabot_spec::task::Spawn;
use aquabot_spec::TaskSpec;
use aquabot_types::rng::Rng;

use crate::EngineError;

/// The objects of a collection and how the policy has fared with each so far.
#[derive(Clone, Debug)]
pub struct FailureFocus {
    names: Vec<String>,
    failed: Vec<u32>,
    succeeded: Vec<u32>,
}

/// The random stream the object draw takes from an episode's seed (its own, so the draw does
/// not shift the scene's or the speed gains' streams).
const STREAM: u64 = 0x0066_6f63_7573;

impl FailureFocus {
    /// The task's objects, each untried. The scene must draw one object per episode.
    pub fn new(spec: &TaskSpec) -> Result<Self, EngineError> {
        if spec.scene.spawn != Spawn::OneOf || spec.scene.objects.len() < 2 {
            return Err(EngineError::FocusNeedsOneOf(spec.name.clone()));
        }
        let n = spec.scene.objects.len();
        Ok(FailureFocus {
            names: spec.scene.objects.iter().map(|o| o.name.clone()).collect(),
            failed: vec![0; n],
            succeeded: vec![0; n],
        })
    }

    /// Each object's weight: the posterior mean of its failure rate under a uniform prior.
    pub fn weights(&self) -> Vec<f64> {
        self.failed
            .iter()
            .zip(&self.succeeded)
            .map(|(&f, &s)| (f64::from(f) + 1.0) / (f64::from(f + s) + 2.0))
            .collect()
    }

    /// The object the episode of `seed` holds, drawn by the weights (the same seed and outcomes
    /// so far give the same object, so a resumed collection draws as the first run did).
    pub fn pick(&self, seed: u64) -> &str {
        let w = self.weights();
        let mut u = Rng::derive(seed, STREAM).uniform() * w.iter().sum::<f64>();
        for (name, wi) in self.names.iter().zip(&w) {
            if u < *wi {
                return name;
            }
            u -= wi;
        }
        self.names.last().map(String::as_str).unwrap_or_default()
    }

    /// How an episode with `object` ended (an object not in the task is ignored).
    pub fn record(&mut self, object: &str, success: bool) {
        if let Some(i) = self.names.iter().position(|n| n == object) {
            if success {
                self.succeeded[i] += 1;
            } else {
                self.failed[i] += 1;
            }
        }
    }

    /// `(object, failures, episodes)` so far.
    pub fn tally(&self) -> Vec<(&str, u32, u32)> {
        self.names
            .iter()
            .zip(self.failed.iter().zip(&self.succeeded))
            .map(|(n, (&f, &s))| (n.as_str(), f, f + s))
            .collect()
    }
}

/// A one-of scene's objects dealt in turn: each run of as many episodes as there are objects
/// holds every object once, in an order of its own. Drawn independently per episode, 150
/// demonstrations of sorting's 18 objects gave the toy ring 4 and the round rock 12; dealt, each
/// gets 8 or 9.
#[derive(Clone, Debug)]
pub struct Deal {
    names: Vec<String>,
    seed: u64,
}

/// The random stream each run's order takes from the collection's seed.
const DEAL_STREAM: u64 = 0x0064_6561_6c74;

impl Deal {
    /// The task's objects, when its scene draws one of several per episode; None otherwise.
    pub fn new(spec: &TaskSpec, seed: u64) -> Option<Self> {
        (spec.scene.spawn == Spawn::OneOf && spec.scene.objects.len() > 1)
            .then(|| Deal { names: spec.scene.objects.iter().map(|o| o.name.clone()).collect(), seed })
    }

    /// The object of episode `k` (the same collection seed and `k`, the same object, so a
    /// resumed collection deals as the first run did).
    pub fn object(&self, k: u32) -> &str {
        let n = self.names.len();
        let (run, place) = (k as usize / n, k as usize % n);
        let mut rng = Rng::derive(aquabot_types::rng::trial_seed(self.seed, run as i64), DEAL_STREAM);
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, rng.below(i + 1));
        }
        &self.names[order[place]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorting() -> TaskSpec {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tasks/trash_sorting.yaml");
        aquabot_spec::load_task(std::path::Path::new(path)).unwrap().spec
    }

    #[test]
    fn objects_the_policy_fails_on_are_drawn_more_often_and_the_rest_still_sometimes() {
        let spec = sorting();
        let mut f = FailureFocus::new(&spec).unwrap();
        let n = spec.scene.objects.len();
        // Untried, every object is as likely: over many seeds each is drawn near 1/n of the time.
        let draws = 3600;
        let mut count = std::collections::HashMap::new();
        for s in 0..draws {
            *count.entry(f.pick(s).to_string()).or_insert(0u32) += 1;
        }
        assert_eq!(count.len(), n, "every object is drawn");
        assert!(count.values().all(|&c| (f64::from(c) - 200.0).abs() < 60.0), "{count:?}");
        // The ring failed 3 of 3, everything else succeeded 3 of 3: the ring's weight is 0.8,
        // the others' 0.2 each, so it is drawn 0.8 / (0.8 + 17 * 0.2) = 19 % of the time.
        for o in &spec.scene.objects {
            for _ in 0..3 {
                f.record(&o.name, o.name != "toy_ring");
            }
        }
        let ring = (0..draws).filter(|&s| f.pick(s) == "toy_ring").count() as f64 / draws as f64;
        assert!((ring - 0.8 / 4.2).abs() < 0.03, "{ring}");
        let others = (0..draws).filter(|&s| f.pick(s) == "rock_flat").count();
        assert!(others > 0, "an object the policy masters is still drawn");
        // The same seed and tally, the same object.
        assert_eq!(f.pick(7), f.clone().pick(7));
        assert_eq!(f.tally().iter().find(|t| t.0 == "toy_ring"), Some(&("toy_ring", 3, 3)));
        f.record("no_such_object", false);
        assert_eq!(f.tally().iter().map(|t| t.2).sum::<u32>(), 3 * n as u32);
    }

    #[test]
    fn a_deal_holds_every_object_once_in_each_run_in_orders_of_their_own() {
        let spec = sorting();
        let n = spec.scene.objects.len() as u32;
        let deal = Deal::new(&spec, 3).unwrap();
        let run = |r: u32| -> Vec<String> { (r * n..(r + 1) * n).map(|k| deal.object(k).to_string()).collect() };
        let mut names: Vec<String> = spec.scene.objects.iter().map(|o| o.name.clone()).collect();
        names.sort();
        for r in 0..3 {
            let mut held = run(r);
            held.sort();
            assert_eq!(held, names, "run {r} holds every object once");
        }
        assert_ne!(run(0), run(1), "each run is shuffled on its own");
        assert_ne!(run(0), (0..n).map(|k| Deal::new(&spec, 4).unwrap().object(k).to_string()).collect::<Vec<_>>());
        assert_eq!(deal.object(20), Deal::new(&spec, 3).unwrap().object(20), "the same seed deals the same");
        // 150 episodes: every object 8 or 9 times.
        let mut count = std::collections::HashMap::new();
        for k in 0..150 {
            *count.entry(deal.object(k)).or_insert(0) += 1;
        }
        assert!(count.values().all(|&c| c == 8 || c == 9), "{count:?}");
        let mut all = spec.clone();
        all.scene.spawn = Spawn::All;
        assert!(Deal::new(&all, 3).is_none(), "a scene of every object deals nothing");
    }

    #[test]
    fn a_scene_that_holds_every_object_is_refused() {
        let mut spec = sorting();
        spec.scene.spawn = Spawn::All;
        let e = FailureFocus::new(&spec).unwrap_err().to_string();
        assert!(e.contains("trash_sorting") && e.contains("spawn: one_of"), "{e}");
    }
}
