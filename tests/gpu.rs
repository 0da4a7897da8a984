//! burn's wgpu device, in a build with the `gpu` feature: SAC's updates on
//! it give the numbers the CPU's give. Run with
//! `cargo test --release --features gpu --test gpu` (on Mesa's lavapipe
//! where the machine has no GPU: `mesa-vulkan-drivers`).
#![cfg(feature = "gpu")]

use rand::SeedableRng;
use una::train::device::{parse_device, training_device};
use una::train::{Agent, Batch, SacConfig};

fn close(a: f64, b: f64, what: &str) {
    let tol = 2e-3 * a.abs().max(b.abs()).max(1.0);
    assert!((a - b).abs() <= tol, "{what}: cpu {a} vs wgpu {b}");
}

#[test]
fn sac_updates_on_wgpu_match_the_cpu() {
    let gpu = parse_device("wgpu").unwrap_or_else(|e| panic!("{e}"));
    let cpu = training_device();
    let (obs, act, n) = (6, 2, 64);
    let cfg = SacConfig { hidden: 64, batch_size: n, ..SacConfig::default() };
    let mut on_cpu = Agent::new(obs, act, cfg.clone(), 1, &cpu);
    let dir = tempfile::tempdir().expect("temp dir");
    let state = on_cpu.save(dir.path()).expect("save");
    let mut on_gpu = Agent::new(obs, act, cfg, 1, &gpu);
    on_gpu.load(dir.path(), state).expect("the CPU agent loads onto wgpu");

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for update in 0..3 {
        let batch = Batch::uniform(&mut rng, n, obs, act);
        let a = on_cpu.update(&batch, None).expect("cpu update");
        let b = on_gpu.update(&batch, None).expect("wgpu update");
        close(a.critic_loss, b.critic_loss, &format!("critic loss, update {update}"));
        close(a.actor_loss, b.actor_loss, &format!("actor loss, update {update}"));
        close(a.entropy, b.entropy, &format!("entropy, update {update}"));
        close(a.alpha, b.alpha, &format!("alpha, update {update}"));
    }
    let (s, a) = (vec![0.2f32; obs], vec![0.1f32, -0.4]);
    close(on_cpu.q_value(&s, &a), on_gpu.q_value(&s, &a), "Q after three updates");
}
