//! Same seed, same trace — and the trace of a fixed seed matches the digest
//! committed in `tests/golden/sim.digest`. Re-bless after an intended change
//! with `UNA_BLESS=1 cargo test --test determinism`.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use una::drivers::run_episode;
use una::env::DrivingEnv;
use una::env::observation::Fnv1a;

fn trace_digest(scenario: &str, persona: &str, seed: u64) -> u64 {
    let task = common::task(scenario);
    let mut env = DrivingEnv::new(std::sync::Arc::clone(&task));
    let mut driver = common::driver(&task, persona);
    let mut h = Fnv1a::new();
    run_episode(&mut env, &mut driver, seed, |action, step| {
        for a in action {
            h.write(&a.to_bits().to_le_bytes());
        }
        for o in &step.obs {
            h.write(&o.to_bits().to_le_bytes());
        }
        let i = &step.info;
        for v in [step.reward, i.x_m, i.y_m, i.yaw_rad, i.speed_mps, i.distance_m] {
            h.write(&v.to_bits().to_le_bytes());
        }
        h.write(&[u8::from(step.terminated), u8::from(step.truncated)]);
    });
    h.finish()
}

#[test]
fn same_seed_gives_an_identical_trace_and_other_seeds_differ() {
    let a = trace_digest("t2-curve", "novice", 3);
    let b = trace_digest("t2-curve", "novice", 3);
    let c = trace_digest("t2-curve", "novice", 4);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn trace_matches_the_committed_golden_digest() {
    let mut lines = Vec::new();
    for scenario in ["t1-straight", "t2-curve"] {
        for persona in ["steady", "distracted"] {
            lines.push(format!("{scenario} {persona} seed=1 {:016x}", trace_digest(scenario, persona, 1)));
        }
    }
    let text = lines.join("\n") + "\n";
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/sim.digest");
    if std::env::var_os("UNA_BLESS").is_some() {
        std::fs::write(&path, &text).expect("write golden digest");
    }
    let golden = std::fs::read_to_string(&path).expect("tests/golden/sim.digest exists (bless with UNA_BLESS=1)");
    assert_eq!(text, golden, "the simulation changed; if intended, re-bless with UNA_BLESS=1");
}
