//! The live driving loop behind `una drive`, headless: replayed wheel input
//! (raw G29 values) drives episodes in real time or flat out, through the
//! same profile mapping a physical wheel uses, into a dataset.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use una::dataset::Store;
use una::input::profile::WheelProfile;
use una::input::script::{ScriptedDevice, TimedEvent, from_controls};
use una::input::{DeviceInput, InputSource, RawEvent};
use una::session::live::{InputFactory, LiveConfig, LiveSession, LiveSummary};
use una::sim::{Controls, Task};

const COUNTDOWN_S: f64 = 0.5;

fn g29() -> WheelProfile {
    WheelProfile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml")).expect("preset loads")
}

fn config(task: &Arc<Task>, dataset: &Path, episodes: u32) -> LiveConfig {
    LiveConfig {
        task: Arc::clone(task),
        driver: "tester".into(),
        episodes,
        seed: 11,
        countdown_s: COUNTDOWN_S,
        outcome_s: 0.2,
        speed: 0.0,
        dataset: dataset.to_owned(),
        autostart: true,
    }
}

fn scripted(events: Vec<TimedEvent>) -> InputFactory {
    Box::new(move || Ok(Box::new(DeviceInput::new(ScriptedDevice::new("script".into(), events), g29())) as Box<dyn InputSource>))
}

fn run(cfg: LiveConfig, input: InputFactory) -> LiveSummary {
    let s = LiveSession::start(cfg, input).expect("session starts");
    let t0 = Instant::now();
    while !s.is_finished() {
        assert!(t0.elapsed() < Duration::from_secs(120), "session did not finish");
        std::thread::sleep(Duration::from_millis(5));
    }
    s.stop().expect("session ends cleanly")
}

#[test]
fn replayed_wheel_input_records_the_drive_it_describes() {
    let task = common::task("t1-straight");
    let (controls, actions, outcome) = common::persona_drive(&task, "steady", 11);
    let dt = task.scenario.rates.control_dt_s();
    // Each control step's raw values arrive half a physics step before it.
    let half = 0.5 * task.scenario.rates.physics_dt_s();
    let events = from_controls(&g29(), COUNTDOWN_S + half, dt, &controls);
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos");
    let summary = run(config(&task, &data, 1), scripted(events));
    assert_eq!(summary.saved, vec![0]);
    let store = Store::open_read(&data).unwrap();
    store.validate().expect("the recorded dataset validates");
    let meta = &store.episodes()[0];
    assert_eq!((meta.driver.as_str(), meta.seed, meta.outcome.as_str()), ("tester", 11, outcome.as_str()));
    let ep = store.read_episode(0).unwrap();
    assert_eq!(ep.frames.len(), actions.len(), "one frame per control step, none in the countdown");
    let worst =
        ep.frames.iter().zip(&actions).map(|(f, a)| (f.action[0] - a[0]).abs().max((f.action[1] - a[1]).abs())).fold(0.0f32, f32::max);
    assert!(worst < 0.02, "recorded actions are the script's up to the wheel's resolution (worst {worst})");
    // The device positions are recorded too: pedal travel, not just controls.
    assert!(ep.frames.iter().all(|f| f.raw_input.is_some() && f.intervention && f.action_human.is_some()));
    assert!(ep.frames.iter().any(|f| f.raw_input.unwrap()[1] > 0.1), "throttle travel recorded");
    // The countdown and the episode both show in the log.
    assert!(summary.log.iter().any(|(t, m)| (t - COUNTDOWN_S).abs() < 0.02 && m.contains("episode 1 of 1 started")), "{:?}", summary.log);
}

#[test]
fn a_frame_records_the_pedals_as_they_were_at_its_last_physics_step() {
    let task = common::task("t1-straight");
    let rates = task.scenario.rates;
    let (dt, sub) = (rates.control_dt_s(), rates.physics_dt_s());
    // The throttle alternates between 0 and 0.8 every control step, each
    // change arriving 2.5 physics steps into the step: its first two
    // physics steps apply the old value, the last three the new one.
    let controls: Vec<Controls> = (0..40).map(|k| Controls::from_action(0.0, if k % 2 == 1 { 0.8 } else { 0.0 })).collect();
    let events = from_controls(&g29(), COUNTDOWN_S + 2.5 * sub, dt, &controls);
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos");
    run(config(&task, &data, 1), scripted(events));
    let ep = Store::open_read(&data).unwrap().read_episode(0).unwrap();
    assert!(ep.frames.len() > 40, "{} frames", ep.frames.len());
    for (k, f) in ep.frames.iter().enumerate().take(40).skip(1) {
        let throttle = f.raw_input.unwrap()[1];
        // The executed action is the mean over the step's physics steps
        // (0.6 of the new value); the device values are those of its last.
        let (raw_ok, mean_ok) = if k % 2 == 1 {
            (throttle > 0.75, (f.action[1] - 0.48).abs() < 0.03)
        } else {
            (throttle < 0.05, (f.action[1] - 0.32).abs() < 0.03)
        };
        assert!(raw_ok && mean_ok, "step {k}: raw throttle {throttle}, action {:?}", f.action);
    }
}

#[test]
fn a_disconnect_pauses_without_recording_and_resumes_when_the_wheel_is_back() {
    let task = common::task("t1-straight");
    let dt = task.scenario.rates.control_dt_s();
    let half = 0.5 * task.scenario.rates.physics_dt_s();
    // Light throttle, straight ahead, for 60 control steps.
    let drive = vec![Controls { steer: 0.0, throttle: 0.3, brake: 0.0 }; 60];
    let mut events = from_controls(&g29(), COUNTDOWN_S + half, dt, &drive);
    let (cut, back) = (COUNTDOWN_S + 1.0 + half, COUNTDOWN_S + 3.0 + half);
    events.retain(|e| e.t_s < cut);
    events.push(TimedEvent { t_s: cut, event: RawEvent::Disconnected });
    events.push(TimedEvent { t_s: back, event: RawEvent::Connected });
    // After the reconnect: brake until the end, then press End (BTN_TOP).
    let brake = from_controls(&g29(), back, dt, &[Controls { steer: 0.0, throttle: 0.0, brake: 1.0 }]);
    events.extend(brake);
    let end = back + 1.0;
    events.push(TimedEvent { t_s: end, event: RawEvent::Button { code: 0x123, pressed: true } });
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos");
    let summary = run(config(&task, &data, 1), scripted(events));
    let at = |what: &str| summary.log.iter().find(|(_, m)| m.contains(what)).map(|(t, _)| *t);
    let paused = at("disconnected").expect("the disconnect paused the episode");
    let resumed = at("back: driving on").expect("the reconnect resumed it");
    assert!((paused - (COUNTDOWN_S + 1.05)).abs() < 0.02, "paused at the end of the control step it happened in: {paused}");
    assert!((resumed - back).abs() < 0.02, "resumed at {resumed}");
    let store = Store::open_read(&data).unwrap();
    store.validate().unwrap();
    assert_eq!(store.episodes()[0].outcome, "interrupted");
    let ep = store.read_episode(0).unwrap();
    // Nothing is recorded while paused: frames cover the driving time only.
    let driving_s = (paused - COUNTDOWN_S) + (end - resumed);
    assert!((ep.frames.len() as f64 * dt - driving_s).abs() <= 2.0 * dt, "{} frames for {driving_s} s of driving", ep.frames.len());
    // The step the wheel vanished in applied nothing stale: zero controls.
    let k = ((cut - COUNTDOWN_S) / dt) as usize;
    assert!(ep.frames[k - 1].action[1] > 0.2, "throttle before the cut");
    assert_eq!(ep.frames[k].action, [0.0, 0.0], "no input while the wheel is gone");
    assert!(ep.frames.last().unwrap().action[1] < -0.9, "braking after the reconnect");
}

#[test]
fn wheel_buttons_discard_end_and_rerecord() {
    let task = common::task("t1-straight");
    let press = |t: f64, code: u16| {
        [
            TimedEvent { t_s: t, event: RawEvent::Button { code, pressed: true } },
            TimedEvent { t_s: t + 0.05, event: RawEvent::Button { code, pressed: false } },
        ]
    };
    let (rerecord, discard, end) = (0x121, 0x122, 0x123);
    let mut events = from_controls(&g29(), 0.0, 0.05, &[Controls { steer: 0.0, throttle: 0.2, brake: 0.0 }]);
    for (t, b) in [(1.0, discard), (2.0, end), (3.0, rerecord), (4.0, end), (5.0, end)] {
        events.extend(press(t, b));
    }
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos");
    let summary = run(LiveConfig { countdown_s: 0.2, ..config(&task, &data, 2) }, scripted(events));
    let log: Vec<&str> = summary.log.iter().map(|(_, m)| m.as_str()).collect();
    assert!(log.iter().any(|m| m.contains("episode 1 discarded")), "{log:?}");
    assert!(log.iter().any(|m| m.contains("re-recording episode 1 (dataset episode 0)")), "{log:?}");
    assert_eq!(summary.saved, vec![0, 1]);
    let store = Store::open_read(&data).unwrap();
    store.validate().unwrap();
    let eps = store.episodes();
    assert_eq!(eps.len(), 2, "the discarded and the re-recorded drives are gone");
    // Episode 0 is the re-recorded drive: from 3.0 + countdown to 4.0.
    let frames0 = store.read_episode(0).unwrap().frames.len() as f64;
    assert!((frames0 * 0.05 - 0.8).abs() <= 0.1, "{frames0} frames");
    assert_eq!((eps[0].seed, eps[1].seed), (11, 12), "re-recording drives the same seed again");
}

#[test]
fn bad_input_gives_errors_and_keeps_what_was_recorded() {
    let task = common::task("t1-straight");
    let dir = tempfile::tempdir().unwrap();
    // A dataset path that is a file.
    let file = dir.path().join("not-a-folder");
    std::fs::write(&file, "x").unwrap();
    let e = LiveSession::start(config(&task, &file, 1), scripted(Vec::new())).expect_err("refused").to_string();
    assert!(e.contains("not-a-folder"), "{e}");
    // No episodes to record.
    let e = LiveSession::start(config(&task, &dir.path().join("d0"), 0), scripted(Vec::new())).expect_err("refused").to_string();
    assert!(e.contains("--episodes"), "{e}");
    // An input device that cannot be opened: a clear error, the dataset intact.
    let data = dir.path().join("demos");
    let ok = run(
        LiveConfig { countdown_s: 0.1, ..config(&task, &data, 1) },
        scripted(vec![TimedEvent { t_s: 0.5, event: RawEvent::Button { code: 0x123, pressed: true } }]),
    );
    assert_eq!(ok.saved, vec![0]);
    let failing: InputFactory = Box::new(|| Err("no wheel or gamepad is connected".into()));
    let s = LiveSession::start(config(&task, &data, 1), failing).expect("the dataset opens");
    while !s.is_finished() {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(s.status().error.as_deref(), Some("no wheel or gamepad is connected"));
    assert!(s.stop().is_err());
    let store = Store::open_read(&data).unwrap();
    store.validate().unwrap();
    assert_eq!(store.episodes().len(), 1, "the earlier episode is still there");
    drop(store);
    // A write that fails (here the chunk folder is a file): the session
    // stops with what is safe, and the next open recovers the episode from
    // its journal.
    let blocked = dir.path().join("blocked");
    common::dataset_that_cannot_commit(&blocked, &task);
    let s = LiveSession::start(config(&task, &blocked, 2), scripted(Vec::new())).expect("the dataset opens");
    while !s.is_finished() {
        std::thread::sleep(Duration::from_millis(5));
    }
    let e = s.stop().expect_err("the write failed").to_string();
    assert!(e.contains("chunk-000") && e.contains("recording stopped: 0 episodes saved into"), "{e}");
    assert!(e.contains("recovered from") && e.contains("journal"), "{e}");
    std::fs::remove_file(blocked.join("data/chunk-000")).unwrap();
    let store = Store::open(&blocked).unwrap();
    store.validate().unwrap();
    assert!(!store.episodes().is_empty() && !store.recovery().recovered.is_empty(), "{:?}", store.recovery());
}

#[test]
fn real_time_pacing_holds_the_physics_rate() {
    let task = common::task("t1-straight");
    let dir = tempfile::tempdir().unwrap();
    let end = TimedEvent { t_s: 0.6, event: RawEvent::Button { code: 0x123, pressed: true } };
    let t0 = Instant::now();
    let s = run(LiveConfig { speed: 1.0, countdown_s: 0.2, ..config(&task, &dir.path().join("d"), 1) }, scripted(vec![end]));
    // 0.6 s of session at real time takes at least 0.6 s of wall time.
    assert!(t0.elapsed() >= Duration::from_millis(600), "{:?}", t0.elapsed());
    assert!(s.ticks >= 60);
}

#[test]
fn wheel_forces_centre_the_wheel_while_driving_and_are_zero_otherwise() {
    let task = common::task("t1-straight");
    // Throttle and the wheel held a quarter turn right; a disconnect from 2 s to 3 s; End at 4 s.
    let ev = |t: f64, code: u16, value: f64| TimedEvent { t_s: t, event: RawEvent::Axis { code, value } };
    let events = vec![
        ev(0.0, 2, 120.0),
        ev(0.0, 0, 32767.5 + 32767.5 * 90.0 / 450.0),
        TimedEvent { t_s: 2.0, event: RawEvent::Disconnected },
        TimedEvent { t_s: 3.0, event: RawEvent::Connected },
        ev(3.0, 2, 120.0),
        ev(3.0, 0, 32767.5 + 32767.5 * 90.0 / 450.0),
        TimedEvent { t_s: 4.0, event: RawEvent::Button { code: 0x123, pressed: true } },
    ];
    let forces = common::Forces::default();
    let input = common::force_recording_input(events, g29(), &forces);
    let dir = tempfile::tempdir().unwrap();
    run(config(&task, &dir.path().join("d"), 1), input);
    let f = forces.lock().unwrap().clone();
    let during = |a: f64, b: f64| f.iter().filter(|(t, _)| *t > a && *t < b).map(|(_, x)| *x).collect::<Vec<_>>();
    assert!(during(0.0, COUNTDOWN_S).iter().all(|x| *x == 0.0), "no force in the countdown");
    let driving = during(1.5, 2.0);
    assert!(!driving.is_empty() && driving.iter().all(|x| *x < -0.01), "the wheel is pulled back left, toward the centre");
    let cap = g29().force_feedback.max_force;
    assert!(f.iter().all(|(_, x)| x.abs() <= cap + 1e-12), "never above the profile's cap");
    assert!(during(2.02, 3.0).iter().all(|x| *x == 0.0), "zero while the wheel is gone");
    // Ramped, never a step: consecutive forces differ by at most ramp × dt.
    let step = g29().force_feedback.ramp_per_s * task.scenario.rates.physics_dt_s() + 1e-9;
    let rising = f.windows(2).filter(|w| w[1].1.abs() > w[0].1.abs()).all(|w| (w[1].1 - w[0].1).abs() <= step);
    assert!(rising, "force rises by a ramp");
    assert_eq!(f.last().map(|x| x.1), Some(0.0), "zero at the end");
}

#[test]
fn a_recorded_episode_replays_through_una_script_as_it_was_driven() {
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let store = Store::open_read(&sample).unwrap();
    let meta = store.episodes()[0].clone();
    let recorded = store.read_episode(0).unwrap().frames;
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("ep0.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_una"))
        .args(["script", "--dataset", sample.to_str().unwrap(), "--episode", "0", "--profile", "g29", "--countdown", "0.5"])
        // A bare file name: written where the command runs.
        .args(["--out", "ep0.csv"])
        .current_dir(dir.path())
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let task = common::task(&meta.scenario);
    let device = ScriptedDevice::open(&script).unwrap();
    let input: InputFactory = Box::new(move || Ok(Box::new(DeviceInput::new(device, g29())) as Box<dyn InputSource>));
    let data = dir.path().join("again");
    run(LiveConfig { seed: meta.seed, ..config(&task, &data, 1) }, input);
    let again = Store::open_read(&data).unwrap();
    assert_eq!(again.episodes()[0].outcome, meta.outcome);
    let frames = again.read_episode(0).unwrap().frames;
    assert_eq!(frames.len(), recorded.len());
    let worst = frames
        .iter()
        .zip(&recorded)
        .map(|(a, b)| (a.action[0] - b.action[0]).abs().max((a.action[1] - b.action[1]).abs()))
        .fold(0.0f32, f32::max);
    assert!(worst < 0.02, "the replay applies the recorded actions up to the wheel's resolution (worst {worst})");
    // A dataset that is not there is a one-line error.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_una"))
        .args(["script", "--dataset", "/nonexistent", "--out", "x.csv"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.lines().count() == 1 && err.contains("/nonexistent"), "{err}");
}
