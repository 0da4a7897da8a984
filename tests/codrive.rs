//! Online-correction sessions at the wheel, headless: a trained una-sac
//! co-driver drives in real time, a replayed wheel script takes over for a
//! while, the takeover is recorded as corrections, and the training thread
//! keeps learning (and updates the run's human model from the takeover)
//! while the control loop runs.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use una::dataset::Store;
use una::env::Env;
use una::input::profile::WheelProfile;
use una::input::script::{ScriptedDevice, TimedEvent};
use una::input::{DeviceInput, InputSource, RawEvent};
use una::session::codrive::{CodriveConfig, CodriveSession, LiveEnv, TakeoverRule};
use una::session::live::InputFactory;
use una::sim::Task;
use una::train::codrive::{CodriveTraining, check_run, spawn};

/// A session driven by a replayed G29 script (`events`, raw values as the
/// wheel reports them) for driver "dana", recording into `corrections`.
fn g29_session(events: Vec<TimedEvent>, task: &Arc<Task>, countdown_s: f64, corrections: PathBuf) -> (InputFactory, CodriveConfig) {
    let profile = WheelProfile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml")).unwrap();
    let input: InputFactory =
        Box::new(move || Ok(Box::new(DeviceInput::new(ScriptedDevice::new("script".into(), events), profile)) as Box<dyn InputSource>));
    let cfg = CodriveConfig {
        task: Arc::clone(task),
        driver: "dana".into(),
        countdown_s,
        speed: 1.0,
        corrections,
        takeover: TakeoverRule::default(),
    };
    (input, cfg)
}

#[test]
fn a_live_takeover_is_recorded_and_trains_the_co_driver_and_the_human_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Trained with trust on and every episode a probe: the session at the
    // wheel keeps trust and never probes (the driver's takeovers count).
    common::tiny_una_run_with(d, &["--trust", "1", "--probe-share", "1"]);
    let task = common::task("t1-straight");
    assert_eq!(check_run(&d.join("run"), &task).unwrap(), "una-sac");
    // A bad run folder is refused with its name.
    assert!(check_run(&d.join("nowhere"), &task).unwrap_err().to_string().contains("nowhere"));

    // The driver floors it and steers hard right from 1 s to 4 s (G29 raw values).
    let ev = |t: f64, code: u16, value: f64| TimedEvent { t_s: t, event: RawEvent::Axis { code, value } };
    let events =
        vec![ev(0.0, 0, 32767.5), ev(0.0, 2, 255.0), ev(1.0, 0, 52000.0), ev(1.0, 2, 60.0), ev(4.0, 0, 32767.5), ev(4.0, 2, 255.0)];
    let (input, cfg) = g29_session(events, &task, 0.2, d.join("session/corrections"));
    let session = CodriveSession::start(cfg, input, "una-sac", 160).unwrap();
    let training = CodriveTraining { run: d.join("run"), out: d.join("session"), steps: 160, seed: 5, driver: "dana".into() };
    let worker = spawn(training, session.link()).unwrap();
    let t0 = Instant::now();
    let mut saw_intervention = false;
    while !session.is_finished() {
        assert!(t0.elapsed() < Duration::from_secs(90), "the session did not end");
        let s = session.status();
        saw_intervention |= s.intervening;
        std::thread::sleep(Duration::from_millis(10));
    }
    let trained = worker.join().unwrap();
    let status = session.status();
    assert!(trained.is_ok(), "{trained:?} {:?}", status.train_error);
    assert!(saw_intervention, "the HUD saw the takeover");
    assert_eq!(status.train_steps, 160);
    // The updates ran in the background, one at a time, and were taken in.
    assert!((1..=160).contains(&status.train_updates), "{} updates", status.train_updates);
    let saved = session.stop().unwrap();
    assert!(!saved.is_empty());

    // The corrections dataset: valid, kind correction, with the takeover's frames.
    let store = Store::open_read(&d.join("session/corrections")).unwrap();
    store.validate().unwrap();
    let meta = &store.episodes()[0];
    assert_eq!((meta.driver.as_str(), format!("{:?}", meta.kind).as_str()), ("dana", "Correction"));
    let frames = store.read_episode(0).unwrap().frames;
    let takeover: Vec<_> = frames.iter().filter(|f| f.intervention).collect();
    assert!(takeover.len() >= 10, "{} intervention frames", takeover.len());
    assert!(frames.iter().all(|f| f.action_ai.is_some() && f.action_human.is_some()));
    assert!(takeover.iter().any(|f| f.action[0] > 0.3 && f.action[1] > 0.3), "the driver's steering and throttle were applied");
    // The trainer: a run folder with config, metrics and a checkpoint; an
    // episode with takeovers and the human model's loss after learning from them.
    let session_dir = d.join("session");
    assert!(session_dir.join("config.json").is_file() && session_dir.join("checkpoint").is_dir());
    // Its checkpoint (written from a lowered thread) is complete: the
    // session's last step, and the run's updates with the session's.
    let meta = una::train::trainer::checkpoint::read_meta(&session_dir.join("checkpoint")).unwrap();
    let run_meta = una::train::trainer::checkpoint::read_meta(&d.join("run/checkpoint")).unwrap();
    assert_eq!(meta.step, 160);
    assert_eq!(meta.agent.updates, run_meta.agent.updates + status.train_updates);
    let metrics = std::fs::read_to_string(session_dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (rate, loss) = (col("intervention_rate"), col("human_loss"));
    let rows: Vec<Vec<String>> = metrics.lines().skip(1).map(|l| l.split(',').map(str::to_owned).collect()).collect();
    assert!(!rows.is_empty(), "at least one episode ended");
    let first = &rows[0];
    assert!(first[rate].parse::<f64>().unwrap() > 0.05, "intervention rate {}", first[rate]);
    assert!(rows.iter().all(|r| r[col("probe")] == "0"), "no probe episode at the wheel");
    assert!(rows.iter().any(|r| r[col("trust_d")].parse::<f64>().is_ok()), "trust is on");
    assert!(first[loss].parse::<f64>().is_ok_and(f64::is_finite), "the human model learned from the takeover: loss {}", first[loss]);
}

/// A co-driver that answers at once (no updates) drives every physics step:
/// its action, sent before the next physics step is due, starts the next
/// control step on schedule instead of the car holding the last action
/// for a physics step first; after the session's last step the car stops.
#[test]
fn an_action_in_time_drives_the_next_physics_step_without_a_held_one() {
    let dir = tempfile::tempdir().unwrap();
    let task = common::task("t1-straight");
    let ev = |code: u16, value: f64| TimedEvent { t_s: 0.0, event: RawEvent::Axis { code, value } };
    let events = vec![ev(0, 32767.5), ev(1, 255.0), ev(2, 255.0), ev(5, 255.0)];
    let (input, cfg) = g29_session(events, &task, 0.1, dir.path().join("corrections"));
    let steps = 30u64;
    let session = CodriveSession::start(cfg, input, "sac", steps).unwrap();
    let mut env = LiveEnv::Live(session.link());
    env.reset(3);
    let t0 = Instant::now();
    for _ in 0..steps {
        let s = env.step(&[0.0, 0.4]);
        assert!(!s.terminated && !s.truncated, "{:?}", s.info.outcome);
    }
    let wall = t0.elapsed().as_secs_f64();
    // After the session's last training step the car is parked (the trainer
    // would evaluate and save now): no physics steps holding its action.
    std::thread::sleep(Duration::from_millis(300));
    let status = session.status();
    assert_eq!(status.live.phase, una::session::live::Phase::Finished);
    let saved = session.stop().unwrap();
    assert_eq!(saved, vec![0]);
    let store = Store::open_read(&dir.path().join("corrections")).unwrap();
    let meta = &store.episodes()[0];
    assert_eq!((meta.outcome.as_str(), meta.length), ("interrupted", steps));
    let substeps = u64::from(task.scenario.rates.substeps());
    // Each control step's physics steps ran, at real time.
    assert!(status.live.ticks >= steps * substeps, "{} physics steps", status.live.ticks);
    assert!(wall >= 0.9 * steps as f64 * task.scenario.rates.control_dt_s(), "{wall} s");
    // Waiting for the trainer until the next physics step is due, the car
    // held the last action for none of them, or a stray one on a loaded
    // machine; taking only what was already there (the old loop), it held
    // one at every control step (and, not parked, 30 more in the 300 ms).
    assert!(status.held_ticks * 4 <= steps, "{} physics steps held over {steps} control steps", status.held_ticks);
}

/// A write that fails (here the corrections dataset's chunk folder is a
/// file) ends the session with what is safe, and the next open recovers
/// the correction episode from its journal.
#[test]
fn a_write_that_fails_ends_the_session_saying_what_is_safe() {
    let dir = tempfile::tempdir().unwrap();
    let task = common::task("t1-straight");
    let corrections = dir.path().join("corrections");
    common::dataset_that_cannot_commit(&corrections, &task);
    let ev = |code: u16, value: f64| TimedEvent { t_s: 0.0, event: RawEvent::Axis { code, value } };
    let (input, cfg) = g29_session(vec![ev(0, 32767.5), ev(2, 255.0)], &task, 0.1, corrections.clone());
    let steps = 20u64;
    let session = CodriveSession::start(cfg, input, "sac", steps).unwrap();
    let mut env = LiveEnv::Live(session.link());
    env.reset(3);
    for _ in 0..steps {
        env.step(&[0.0, 0.4]);
    }
    let e = session.stop().expect_err("the write failed").to_string();
    assert!(e.contains("chunk-000") && e.contains("recording stopped: 0 episodes saved into"), "{e}");
    assert!(e.contains("the one episode begun after them is recovered from its journal"), "{e}");
    std::fs::remove_file(corrections.join("data/chunk-000")).unwrap();
    let store = Store::open(&corrections).unwrap();
    store.validate().unwrap();
    assert_eq!(store.recovery().recovered, vec![0], "{:?}", store.recovery());
    assert_eq!(store.episodes()[0].length, steps);
}

/// Force feedback while co-driving, as in `una drive`: the wheel is pulled
/// toward the centre while the car drives (whoever has authority), never
/// above the profile's cap and only by a ramp, and is free in the
/// countdown, while the wheel is unplugged, after the last step and at the end.
#[test]
fn wheel_forces_centre_the_wheel_while_the_co_driver_drives_and_are_zero_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let task = common::task("t1-straight");
    // The wheel rests a little right of centre (below the takeover
    // threshold), pedals released; it is unplugged from 1.2 s to 1.6 s.
    let ev = |t: f64, code: u16, value: f64| TimedEvent { t_s: t, event: RawEvent::Axis { code, value } };
    let at_rest = |t: f64| vec![ev(t, 0, 32767.5 * 1.05), ev(t, 1, 255.0), ev(t, 2, 255.0), ev(t, 5, 255.0)];
    let mut events = at_rest(0.0);
    events.push(TimedEvent { t_s: 1.2, event: RawEvent::Disconnected });
    events.push(TimedEvent { t_s: 1.6, event: RawEvent::Connected });
    events.extend(at_rest(1.6));
    let profile = WheelProfile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml")).unwrap();
    let (cap, ramp) = (profile.force_feedback.max_force, profile.force_feedback.ramp_per_s);
    let forces = common::Forces::default();
    let input = common::force_recording_input(events, profile, &forces);
    let (_, cfg) = g29_session(Vec::new(), &task, 0.3, dir.path().join("corrections"));
    let steps = 50u64;
    let session = CodriveSession::start(cfg, input, "sac", steps).unwrap();
    let mut env = LiveEnv::Live(session.link());
    env.reset(3);
    for _ in 0..steps {
        let s = env.step(&[0.0, 0.4]);
        assert!(!s.terminated && !s.truncated, "{:?}", s.info.outcome);
    }
    std::thread::sleep(Duration::from_millis(200));
    let status = session.status();
    assert!(!status.intervening, "the wheel stayed below the takeover threshold");
    session.stop().unwrap();
    let f = forces.lock().unwrap().clone();
    let during = |a: f64, b: f64| f.iter().filter(|(t, _)| *t > a && *t < b).map(|(_, x)| *x).collect::<Vec<_>>();
    assert!(during(0.0, 0.3).iter().all(|x| *x == 0.0), "no force in the countdown");
    let driving = during(0.8, 1.2);
    assert!(!driving.is_empty() && driving.iter().all(|x| *x < -1e-3), "the wheel is pulled back left, toward the centre: {driving:?}");
    assert!(during(1.22, 1.6).iter().all(|x| *x == 0.0), "zero while the wheel is gone");
    let again = during(2.2, 2.6);
    assert!(!again.is_empty() && again.iter().all(|x| *x < -1e-3), "centring again once it is back: {again:?}");
    assert!(f.iter().all(|(_, x)| x.abs() <= cap + 1e-12), "never above the profile's cap");
    let step = ramp * task.scenario.rates.physics_dt_s() + 1e-9;
    assert!(f.windows(2).filter(|w| w[1].1.abs() > w[0].1.abs()).all(|w| (w[1].1 - w[0].1).abs() <= step), "force rises by a ramp");
    assert_eq!(f.last().map(|x| x.1), Some(0.0), "zero at the end");
}
