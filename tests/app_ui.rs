//! The app's egui panels with egui_kittest (no window, no GPU): the home
//! screen, the calibration walk-through and the driving HUD, driven through
//! their accessibility tree. The HUD only shows the live loop's data, whose
//! clock is the session's simulated clock, so a fixed status is a mocked
//! clock; the view's interpolation takes the wall clock as an argument.
#![cfg(feature = "app")]
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use una::app::calibrate::{CalibrateOptions, CalibrateState, calibrate_ui};
use una::app::drive::interpolated_frame;
use una::app::home::{DriverRoster, HomeAction, HomeState, home_ui};
use una::app::hud::{HudData, hud_ui};
use una::app::inputs::InputSpec;
use una::input::calibrate::Step;
use una::input::gilrs_backend::DeviceInfo;
use una::input::mapping::RawEvent;
use una::input::profile::WheelProfile;
use una::session::live::{LiveStatus, PauseReason, Phase};
use una::sim::{Controls, Pose2};

fn home_state() -> HomeState {
    HomeState {
        roster: DriverRoster { drivers: vec!["ann".into(), "ben".into()], unreadable: None },
        driver: String::new(),
        new_driver: String::new(),
        scenarios: vec!["t1-straight".into(), "t2-curve".into()],
        scenario: "t1-straight".into(),
        episodes: 10,
        dataset: "data/demos".into(),
        inputs: vec![InputSpec::Keyboard, InputSpec::Wheel(None)],
        input: 0,
        error: None,
    }
}

#[test]
fn home_creates_drivers_and_will_not_start_without_one() {
    let mut h = Harness::new_ui_state(
        |ui, s: &mut (HomeState, Option<HomeAction>)| {
            if let Some(a) = home_ui(ui, &mut s.0) {
                s.1 = Some(a);
            }
        },
        (home_state(), None),
    );
    h.run();
    h.get_by_label("Start recording").click();
    h.run();
    assert_eq!(h.state().1, None);
    assert!(h.query_by_label("choose or create a driver first").is_some());
    h.state_mut().0.new_driver = "  carla ".into();
    h.get_by_label("Create driver").click();
    h.run();
    assert_eq!(h.state().1, Some(HomeAction::SaveRoster));
    assert_eq!(h.state().0.roster.drivers, ["ann", "ben", "carla"]);
    assert_eq!(h.state().0.driver, "carla");
    // The same name again is refused.
    h.state_mut().0.new_driver = "ann".into();
    h.get_by_label("Create driver").click();
    h.run();
    assert!(h.query_by_label_contains("already a driver").is_some());
    h.get_by_label("Start recording").click();
    h.run();
    assert_eq!(h.state().1, Some(HomeAction::Start));
    // The chosen driver shows in the picker.
    assert!(h.query_by_value("carla").is_some(), "the picker shows the new driver");
}

fn status(phase: Phase) -> LiveStatus {
    let pose = Pose2 { x_m: 0.0, y_m: 0.0, yaw_rad: 0.0 };
    LiveStatus {
        phase,
        episode: 2,
        episodes: 5,
        saved: 1,
        recording: true,
        last_outcome: Some("success".into()),
        message: "saved episode 0 (success, 300 frames)".into(),
        speed_mps: 12.0,
        controls: Controls { steer: -0.25, throttle: 0.5, brake: 0.0 },
        lane_offset_m: 0.3,
        episode_time_s: 12.34,
        session_time_s: 40.0,
        input: "Logitech G29".into(),
        connected: true,
        takeover: false,
        ego: [pose, Pose2 { x_m: 1.0, y_m: 0.0, yaw_rad: 0.2 }],
        traffic: Vec::new(),
        ego_half_extents_m: (2.3, 0.9),
        trail: vec![[0.0, 0.0]],
        published: Instant::now(),
        step_wall_s: 0.01,
        ticks: 4000,
        view_presses: 0,
        error: None,
    }
}

fn hud_data(s: LiveStatus) -> HudData {
    HudData {
        driver: "ann".into(),
        scenario: "t1-straight".into(),
        view: "driver".into(),
        status: s,
        max_wheel_angle_deg: 40.0,
        authority: None,
    }
}

fn hud_harness(s: LiveStatus) -> Harness<'static> {
    let hud = hud_data(s);
    let mut h = Harness::builder().with_size(egui::vec2(1280.0, 720.0)).build_ui(move |ui| {
        let rect = ui.max_rect();
        hud_ui(ui, rect, &hud, None);
    });
    h.run();
    h
}

#[test]
fn the_hud_shows_the_drive() {
    let h = hud_harness(status(Phase::Driving));
    for label in [
        "Episode 2 of 5",
        "REC",
        "Time 12.3 s",
        "43 km/h",
        "Steering -10.0°",
        "Lane offset +0.30 m",
        "Last outcome: success",
        "Input: Logitech G29",
    ] {
        assert!(h.query_by_label(label).is_some(), "HUD lacks '{label}'");
    }
    assert!(h.query_by_label_contains("throttle 50%").is_some());
    assert!(h.query_by_label_contains("brake 0%").is_some());
    assert!(h.query_by_label_contains("saved episode 0").is_some());
    assert!(h.query_by_label_contains("PAUSED").is_none(), "no notice while driving");
}

#[test]
fn a_long_message_after_a_short_one_stays_on_one_line() {
    let message = std::sync::Arc::new(std::sync::Mutex::new("go".to_owned()));
    let shown = std::sync::Arc::clone(&message);
    let mut h = Harness::builder().with_size(egui::vec2(1280.0, 720.0)).build_ui(move |ui| {
        let mut s = status(Phase::Driving);
        s.message = shown.lock().unwrap().clone();
        let hud = hud_data(s);
        let rect = ui.max_rect();
        hud_ui(ui, rect, &hud, None);
    });
    h.run();
    let short = h.get_by_label("go").rect();
    *message.lock().unwrap() = "episode with seed 1000006: the co-driver drives, take over any time".to_owned();
    h.run();
    let long = h.get_by_label_contains("episode with seed 1000006").rect();
    assert!(long.height() < 1.5 * short.height(), "wrapped: {long:?} (one line: {short:?})");
    assert!(long.width() > 5.0 * short.width(), "{long:?}");
}

#[test]
fn the_hud_counts_down_pauses_and_shows_outcomes() {
    let h = hud_harness(status(Phase::Countdown(2.4)));
    assert!(h.query_by_label("3").is_some(), "2.4 s left shows 3");
    let mut s = status(Phase::Paused(PauseReason::Disconnected));
    s.connected = false;
    s.recording = false;
    let h = hud_harness(s);
    assert!(h.query_by_label_contains("disconnected — paused until it is back").is_some());
    assert!(h.query_by_label_contains("DISCONNECTED").is_some());
    assert!(h.query_by_label("not recording").is_some());
    let h = hud_harness(status(Phase::Outcome("collision".into(), 1.0)));
    assert!(h.query_by_label("COLLISION").is_some());
    let h = hud_harness(status(Phase::Finished));
    assert!(h.query_by_label_contains("Done: 1 episode(s) saved").is_some());
}

#[test]
fn the_view_interpolates_between_physics_steps_by_the_given_clock() {
    let s = status(Phase::Driving);
    let at = |ms: u64| interpolated_frame(&s, s.published + Duration::from_millis(ms)).ego;
    assert!((at(0).x_m - 0.0).abs() < 1e-9);
    assert!((at(5).x_m - 0.5).abs() < 1e-9 && (at(5).yaw_rad - 0.1).abs() < 1e-9);
    assert!((at(50).x_m - 1.0).abs() < 1e-9, "never past the newest step");
    let f = interpolated_frame(&s, s.published);
    assert_eq!(f.trails[0].0.len(), 2, "the trail ends at the car");
}

fn g29_device() -> DeviceInfo {
    DeviceInfo {
        id: 3,
        name: "Logitech G29 Driving Force Racing Wheel".into(),
        vendor_id: Some(0x046d),
        product_id: Some(0xc24f),
        connected: true,
        axes: vec![(0, Some((0, 65535))), (1, Some((0, 255))), (2, Some((0, 255))), (5, Some((0, 255)))],
        buttons: vec![0x120, 0x125],
        devpath: "/dev/input/event7".into(),
        force_feedback: true,
    }
}

#[test]
fn calibrate_shows_the_range_and_pedal_mode_the_wheels_driver_reports() {
    let dir = tempfile::tempdir().unwrap();
    // hid-lg4ff's files, where the event node's device folder reaches them.
    let hid = dir.path().join("sys/class/input/event7/device/device");
    std::fs::create_dir_all(&hid).unwrap();
    std::fs::write(hid.join("range"), "540\n").unwrap();
    std::fs::write(hid.join("combine_pedals"), "1\n").unwrap();
    let base = WheelProfile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml")).unwrap();
    let opts = CalibrateOptions {
        base: Some(base),
        name: "lab wheel".into(),
        out_dir: dir.path().join("wheels"),
        assets_dir: None,
        sys_root: dir.path().join("sys"),
    };
    let mut h = Harness::builder()
        .with_size(egui::vec2(1000.0, 800.0))
        .build_ui_state(|ui, s: &mut CalibrateState| calibrate_ui(ui, s), CalibrateState::new(vec![g29_device()], &opts));
    h.run();
    assert!(
        h.query_by_label_contains("Rotation range: 540° (read from the driver; the profile says 900°").is_some(),
        "the wheel's own range is shown"
    );
    assert!(h.query_by_label_contains("the brake shares the throttle's axis (combine_pedals = 1)").is_some(), "the pedal mode is shown");
    assert_eq!(h.state().rotation_deg, 540.0, "the rotation to save starts at the wheel's own range");
    for (code, value) in [(0, 32767.0), (1, 255.0), (2, 127.0), (5, 127.0)] {
        h.state_mut().observe(3, RawEvent::Axis { code, value });
    }
    h.run();
    h.get_by_label("Confirm").click();
    h.run();
    for v in [0.0, 65535.0] {
        h.state_mut().observe(3, RawEvent::Axis { code: 0, value: v });
        h.run();
        h.get_by_label("Confirm").click();
        h.run();
    }
    assert_eq!(h.state().calibration.step(), Step::Throttle);
    h.state_mut().observe(3, RawEvent::Axis { code: 2, value: 0.0 });
    h.run();
    h.get_by_label("Confirm").click();
    h.run();
    assert_eq!(h.state().calibration.step(), Step::Throttle, "combined pedals are not calibrated as one");
    assert!(h.query_by_label_contains("switch it off to calibrate the pedals one by one").is_some(), "it says how to switch them off");
    // Switched off (as Oversteer or the echo does) and started over: read again.
    std::fs::write(hid.join("combine_pedals"), "0\n").unwrap();
    h.get_by_label("Start over").click();
    h.run();
    assert!(h.query_by_label_contains("Pedals: separate axes (combine_pedals = 0)").is_some());
    // A range the driver no longer reports is not kept: the profile's again.
    std::fs::remove_file(hid.join("range")).unwrap();
    h.get_by_label("Start over").click();
    h.run();
    assert_eq!(h.state().rotation_deg, 900.0, "the profile's rotation once the driver reports none");
}

#[test]
fn calibration_walks_through_and_saves_a_profile() {
    let dir = tempfile::tempdir().unwrap();
    let opts = CalibrateOptions {
        base: None,
        name: "lab wheel".into(),
        out_dir: dir.path().to_owned(),
        assets_dir: None,
        sys_root: dir.path().join("no-sysfs"),
    };
    let mut h = Harness::builder()
        .with_size(egui::vec2(1000.0, 700.0))
        .build_ui_state(|ui, s: &mut CalibrateState| calibrate_ui(ui, s), CalibrateState::new(vec![g29_device()], &opts));
    let feed = |h: &mut Harness<'_, CalibrateState>, evs: &[(u16, f64)]| {
        for &(code, value) in evs {
            h.state_mut().observe(3, RawEvent::Axis { code, value });
        }
        h.run();
    };
    let confirm = |h: &mut Harness<'_, CalibrateState>| {
        h.get_by_label("Confirm").click();
        h.run();
    };
    feed(&mut h, &[(0, 32767.0), (1, 255.0), (2, 255.0), (5, 255.0)]);
    assert!(h.query_by_label_contains("No profile is for this device yet").is_some(), "nothing reads it yet");
    h.state_mut().reads_as.insert(3, "Logitech G29 / G923 (PlayStation)".into());
    h.run();
    assert!(h.query_by_label_contains("through the profile \"Logitech G29 / G923 (PlayStation)\"").is_some(), "the preset that reads it");
    h.state_mut().broken_profiles = Some("wheel profile /home/me/.config/una/wheels/old.toml:2:1: invalid table header".into());
    h.run();
    assert!(h.query_by_label_contains("old.toml:2:1: invalid table header").is_some(), "a profile that does not load is named");
    assert!(h.query_by_label_contains("Centre the wheel").is_some());
    assert!(h.query_by_label("ABS_X").is_none(), "axes are listed with padding");
    assert!(h.query_by_label_contains("ABS_RZ").is_some(), "every raw axis is shown live");
    confirm(&mut h);
    assert_eq!(h.state().calibration.step(), Step::Left);
    confirm(&mut h);
    assert!(h.query_by_label_contains("no axis moved far enough").is_some(), "nothing moved yet");
    feed(&mut h, &[(0, 0.0)]);
    assert!(h.query_by_label_contains("Detected ABS_X").is_some());
    confirm(&mut h);
    feed(&mut h, &[(0, 65535.0)]);
    confirm(&mut h);
    feed(&mut h, &[(0, 32767.0), (2, 0.0)]);
    assert!(h.query_by_label_contains("Detected ABS_Z").is_some());
    confirm(&mut h);
    feed(&mut h, &[(2, 255.0), (5, 0.0)]);
    confirm(&mut h);
    assert_eq!(h.state().calibration.step(), Step::Clutch);
    h.get_by_label("Skip").click();
    h.run();
    h.state_mut().observe(3, RawEvent::Button { code: 0x125, pressed: true });
    h.run();
    assert!(h.query_by_label_contains("BTN_PINKIE").is_some(), "held buttons are shown");
    confirm(&mut h);
    assert_eq!(h.state().calibration.step(), Step::Done);
    h.get_by_label("Save profile").click();
    h.run();
    let path = dir.path().join("lab-wheel.toml");
    assert_eq!(h.state().saved.as_deref(), Some(path.as_path()));
    let p = WheelProfile::load(&path).unwrap();
    assert_eq!((p.steering.code.0, p.throttle.code.0, p.brake.code.0), (0, 2, 5));
    assert!(p.throttle.invert && p.brake.invert && p.clutch.is_none());
    assert_eq!(p.buttons.takeover.map(|b| b.0), Some(0x125));
    assert_eq!((p.device.vendor_id, p.device.product_ids.as_slice()), (Some(0x046d), &[0xc24f][..]));
    assert!(Path::new(&path).is_file());
}

#[test]
fn replay_controls_play_step_and_scrub() {
    use una::app::replay::{ReplayState, replay_ui};
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let store = una::dataset::Store::open_read(&sample).unwrap();
    let meta = store.episodes()[0].clone();
    let frames = store.read_episode(0).unwrap().frames;
    let n = frames.len();
    let mut st = ReplayState::new(meta, frames, 0.05, 2.0);
    // Playback by a given clock: 1 s at 2× is 40 frames of 50 ms.
    st.advance(1.0);
    assert_eq!(st.index(), 40);
    st.playing = false;
    let mut h = Harness::builder().with_size(egui::vec2(800.0, 500.0)).build_ui_state(|ui, s: &mut ReplayState| replay_ui(ui, s, None), st);
    h.run();
    assert!(h.query_by_label_contains("Frame 40 of").is_some());
    assert!(h.query_by_label("Recorded inputs (device)").is_some(), "the sample was recorded with device values");
    h.get_by_label("Step forward").click();
    h.run();
    assert_eq!(h.state().index(), 41);
    assert!(h.query_by_label_contains("Frame 41 of").is_some());
    h.get_by_label("Step back").click();
    h.get_by_label("Step back").click();
    h.run();
    assert_eq!(h.state().index(), 39);
    h.get_by_label("Play").click();
    h.run();
    assert!(h.state().playing && h.query_by_label("Pause").is_some());
    // Playing to the end stops there.
    h.state_mut().advance(1e6);
    assert_eq!(h.state().index(), n - 1);
    assert!(!h.state().playing);
}

#[test]
fn the_dashboard_shows_training_progress() {
    use una::app::codrive::{dashboard_header_ui, dashboard_plots_ui};
    use una::session::codrive::{Authority, CodriveStatus, EpisodePoint};
    let ep = |k: u64, r: f64| EpisodePoint {
        episode: k,
        episode_return: r,
        success: Some(k.is_multiple_of(2)),
        intervention_rate: 0.1,
        sigma_h: 0.2,
        v_ai: 0.3,
        v_h: 0.4,
    };
    let status = CodriveStatus {
        live: status(Phase::Driving),
        intervening: true,
        ai_action: [0.1, 0.2],
        authority: Authority { method: "una-sac".into(), sigma_h: 0.2, ..Authority::default() },
        episodes: vec![ep(0, -5.0), ep(1, 3.0), ep(2, 8.0)],
        train_steps: 40,
        train_steps_total: 100,
        train_updates: 31,
        worst_wait_ms: 12.0,
        held_ticks: 3,
        train_error: None,
        train_done: false,
    };
    let mut h = Harness::builder().with_size(egui::vec2(500.0, 600.0)).build_ui(move |ui| {
        dashboard_header_ui(ui, &status);
        dashboard_plots_ui(ui, &status);
    });
    h.run();
    assert!(h.query_by_label("Training step 40 of 100 · 31 updates").is_some());
    assert!(h.query_by_label("Episodes 3 · 3 physics steps held").is_some());
    assert!(h.query_by_label("co-driver waited at most 12 ms").is_some());
}
