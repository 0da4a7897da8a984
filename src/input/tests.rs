//! Mapping tests for the shipped presets with raw values as those wheels
//! report them, the calibration walk-through, scripts and disconnects.

use std::path::Path;

use super::calibrate::{Calibration, Step};
use super::mapping::{Command, Mapper, RawEvent};
use super::profile::{DeviceMatch, Profiles, WheelProfile};
use super::script::{ScriptedDevice, TimedEvent, parse, to_text};
use super::{DeviceInput, InputSource};

fn preset(name: &str) -> WheelProfile {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels").join(format!("{name}.toml"));
    match WheelProfile::load(&path) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    }
}

fn axis(code: u16, value: f64) -> RawEvent {
    RawEvent::Axis { code, value }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

const ABS_X: u16 = 0;
const ABS_Y: u16 = 1;
const ABS_Z: u16 = 2;
const ABS_RZ: u16 = 5;

#[test]
fn g29_raw_values_map_to_controls() {
    let p = preset("g29");
    let mut m = Mapper::new(p);
    // Before the device reports anything: at rest.
    let c = m.state().controls();
    assert_eq!((c.steer, c.throttle, c.brake), (0.0, 0.0, 0.0));
    // Pedals report 255 when released (inverted): nothing pressed.
    for code in [ABS_Y, ABS_Z, ABS_RZ] {
        m.apply(axis(code, 255.0));
    }
    m.apply(axis(ABS_X, 32767.5));
    let c = m.state().controls();
    assert_eq!((c.steer, c.throttle, c.brake), (0.0, 0.0, 0.0));
    // Throttle fully down (0), brake half (127.5).
    m.apply(axis(ABS_Z, 0.0));
    m.apply(axis(ABS_RZ, 127.5));
    let s = m.state();
    assert!(close(s.controls().throttle, 1.0));
    assert!(close(s.controls().brake, (0.5 - 0.03) / 0.97), "dead zone rescales: {}", s.controls().brake);
    assert!(close(f64::from(s.raw_input()[2]), 0.5), "raw_input records pedal travel");
    // Inside the pedal dead zone (3% of travel): 0.
    m.apply(axis(ABS_RZ, 255.0 - 0.02 * 255.0));
    assert_eq!(m.state().controls().brake, 0.0);
    // Steering: 900° wheel, full steer at ±270° (steer_lock 540°):
    // a quarter turn right (90°) is a third of full steer.
    m.apply(axis(ABS_X, 32767.5 + 32767.5 * 90.0 / 450.0));
    assert!(close(m.state().controls().steer, 90.0 / 270.0), "{}", m.state().controls().steer);
    // Full left lock is past full steer: clamped to −1; 0 is full left.
    m.apply(axis(ABS_X, 0.0));
    assert_eq!(m.state().controls().steer, -1.0);
    assert!(close(f64::from(m.state().raw_input()[0]), -1.0));
}

#[test]
fn g920_and_t300rs_pedals_are_where_those_wheels_put_them() {
    let mut g = Mapper::new(preset("g920"));
    g.apply(axis(ABS_Y, 0.0)); // throttle floored (inverted)
    g.apply(axis(ABS_Z, 255.0)); // brake at rest
    let c = g.state().controls();
    assert!(close(c.throttle, 1.0) && c.brake == 0.0, "{c:?}");
    g.apply(axis(ABS_RZ, 0.0)); // clutch floored: recorded, not a control
    assert!(close(f64::from(g.state().raw_input()[3]), 1.0));
    assert!(close(g.state().controls().throttle, 1.0));

    let mut t = Mapper::new(preset("t300rs"));
    // 10-bit pedals (0–1023 under hid-tmff2 in the PS3 / PC mode) at their
    // maximum when released.
    for code in [ABS_Y, ABS_Z, ABS_RZ] {
        t.apply(axis(code, 1023.0));
    }
    assert_eq!(t.state().controls(), crate::sim::Controls::default());
    t.apply(axis(ABS_RZ, 0.0));
    t.apply(axis(ABS_Z, 511.5));
    t.apply(axis(ABS_X, 65535.0));
    let c = t.state().controls();
    assert!(close(c.brake, 1.0) && c.steer == 1.0 && close(c.throttle, (0.5 - 0.03) / 0.97), "{c:?}");
    // Only the PS3 / PC mode is read through it: the PS4 mode lays the pedals out otherwise.
    let ids = preset("t300rs").device;
    assert!(ids.matches(Some(0x044f), Some(0xb66e), "Thrustmaster T300RS Racing wheel"));
    assert!(!ids.matches(Some(0x044f), Some(0xb66d), "Thrustmaster T300RS Racing wheel"));
    // 900° (hid-tmff2's range at load), full steer at ±270°: 45° right = 1/6.
    assert_eq!(preset("t300rs").rotation_deg, 900.0);
    t.apply(axis(ABS_X, 32767.5 + 32767.5 * 45.0 / 450.0));
    assert!(close(t.state().controls().steer, 45.0 / 270.0));
}

#[test]
fn g27_and_g25_raw_values_map_to_controls() {
    let p = preset("g27");
    let (start, pause, takeover) = (p.buttons.start, p.buttons.pause, p.buttons.takeover);
    let mut m = Mapper::new(p);
    // At rest as hid-lg4ff reports it: the 14-bit wheel centred, the three
    // pedals at 255.
    m.apply(axis(ABS_X, 8191.5));
    for code in [ABS_Y, ABS_Z, ABS_RZ] {
        m.apply(axis(code, 255.0));
    }
    assert_eq!(m.state().controls(), crate::sim::Controls::default());
    // Throttle floored, brake untouched, clutch floored (recorded, not a control).
    m.apply(axis(ABS_Z, 0.0));
    m.apply(axis(ABS_Y, 0.0));
    let c = m.state().controls();
    assert!(close(c.throttle, 1.0) && c.brake == 0.0, "{c:?}");
    assert!(close(f64::from(m.state().raw_input()[3]), 1.0), "clutch travel");
    m.apply(axis(ABS_RZ, 0.0));
    assert!(close(m.state().controls().brake, 1.0));
    // 900° over 0–16383: a quarter turn left (90°) is a third of full steer;
    // a value past the 14 bits (a glitch) is clamped to full right.
    m.apply(axis(ABS_X, 8191.5 - 8191.5 * 90.0 / 450.0));
    assert!(close(m.state().controls().steer, -90.0 / 270.0), "{}", m.state().controls().steer);
    m.apply(axis(ABS_X, 65535.0));
    assert_eq!(m.state().controls().steer, 1.0);
    // Start and pause on the rim's top buttons (BTN_BASE, BTN_BASE2), the
    // takeover on the left paddle, as the wheel numbers them.
    assert_eq!((start.map(|b| b.0), pause.map(|b| b.0), takeover.map(|b| b.0)), (Some(0x126), Some(0x127), Some(0x125)));
    assert_eq!(m.apply(RawEvent::Button { code: 0x126, pressed: true }), Some(Command::Start));
    assert_eq!(m.apply(RawEvent::Button { code: 0x127, pressed: true }), Some(Command::Pause));
}

#[test]
fn driving_force_pro_pedals_are_y_and_rz_as_the_kernel_rewrites_them() {
    let p = preset("dfp");
    assert!(p.clutch.is_none(), "two pedals");
    assert!(p.device.matches(Some(0x046d), Some(0xc298), "Logitech Driving Force Pro"));
    assert!(!p.device.matches(Some(0x046d), Some(0xc294), "Logitech Driving Force"), "compatibility mode: another layout");
    let mut m = Mapper::new(p);
    m.apply(axis(ABS_X, 8191.5));
    m.apply(axis(ABS_Y, 255.0));
    m.apply(axis(ABS_RZ, 255.0));
    assert_eq!(m.state().controls(), crate::sim::Controls::default());
    m.apply(axis(ABS_Y, 0.0));
    m.apply(axis(ABS_RZ, 127.5));
    m.apply(axis(ABS_X, 16383.0));
    let c = m.state().controls();
    assert!(close(c.throttle, 1.0) && close(c.brake, (0.5 - 0.03) / 0.97) && c.steer == 1.0, "{c:?}");
    // ABS_Z is no pedal of this wheel.
    m.apply(axis(ABS_Z, 0.0));
    assert_eq!(m.state().controls(), c);
}

#[test]
fn nan_and_out_of_range_values_never_reach_the_simulator() {
    let mut m = Mapper::new(preset("g29"));
    m.apply(axis(ABS_Z, 100.0));
    let before = m.state().controls();
    // NaN and infinities are dropped: the axis keeps its last good value.
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        m.apply(axis(ABS_Z, v));
        m.apply(axis(ABS_X, v));
    }
    assert_eq!(m.state().controls(), before);
    assert_eq!(m.rejected(), 6);
    // Out of range (a glitching pot): clamped to the ends of travel.
    m.apply(axis(ABS_Z, -4000.0));
    m.apply(axis(ABS_RZ, 1.0e9));
    m.apply(axis(ABS_X, 1.0e7));
    let c = m.state().controls();
    assert_eq!((c.steer, c.throttle, c.brake), (1.0, 1.0, 0.0));
    for s in [m.state().controls().steer, m.state().controls().throttle, m.state().controls().brake] {
        assert!(s.is_finite());
    }
    // Axes the profile does not use are ignored.
    m.apply(axis(0x10, f64::NAN));
    assert_eq!(m.rejected(), 6);
}

#[test]
fn steering_dead_zone_and_curve() {
    let mut p = preset("gamepad");
    p.steering.gamma = 2.0;
    let mut m = Mapper::new(p);
    let half = 32767.5;
    let at = |m: &mut Mapper, frac: f64| {
        m.apply(axis(ABS_X, -0.5 + half * frac));
        m.state().controls().steer
    };
    assert_eq!(at(&mut m, 0.05), 0.0, "inside the 8% dead zone");
    assert!(at(&mut m, 0.09) > 0.0 && at(&mut m, 0.09) < 0.001);
    assert!(close(at(&mut m, 0.54), 0.25), "(0.46 / 0.92)² = 0.25");
    assert!(close(at(&mut m, -0.54), -0.25), "symmetric");
    assert!(close(at(&mut m, 1.0), 1.0));
}

#[test]
fn buttons_give_commands_on_press_and_takeover_while_held() {
    let p = preset("g29");
    let (start, takeover) = (p.buttons.start.map(|b| b.0).unwrap_or(0), p.buttons.takeover.map(|b| b.0).unwrap_or(0));
    let mut m = Mapper::new(p);
    assert_eq!(m.apply(RawEvent::Button { code: start, pressed: true }), Some(Command::Start));
    assert_eq!(m.apply(RawEvent::Button { code: start, pressed: true }), None, "a repeat is not a second press");
    assert_eq!(m.apply(RawEvent::Button { code: start, pressed: false }), None);
    assert_eq!(m.apply(RawEvent::Button { code: takeover, pressed: true }), None);
    assert!(m.state().takeover_held);
    m.apply(RawEvent::Button { code: takeover, pressed: false });
    assert!(!m.state().takeover_held);
}

#[test]
fn a_disconnect_drops_to_rest_and_says_so() {
    let p = preset("g29");
    let events = vec![
        TimedEvent { t_s: 0.0, event: axis(ABS_Z, 0.0) },
        TimedEvent { t_s: 0.0, event: axis(ABS_X, 65535.0) },
        TimedEvent { t_s: 1.0, event: RawEvent::Disconnected },
        TimedEvent { t_s: 2.0, event: RawEvent::Connected },
        TimedEvent { t_s: 2.0, event: axis(ABS_Z, 255.0) },
    ];
    let mut input = DeviceInput::new(ScriptedDevice::new("test".into(), events), p);
    let f = input.poll(0.5);
    assert!(f.connected && close(f.state.controls().throttle, 1.0));
    let f = input.poll(1.5);
    assert!(!f.connected, "the episode must pause");
    assert_eq!(f.state.controls(), crate::sim::Controls::default(), "nothing stale is applied");
    let f = input.poll(2.0);
    assert!(f.connected && f.state.controls().throttle == 0.0);
}

#[test]
fn scripts_round_trip_and_bad_lines_are_named() {
    let text =
        "t_s,event,code,value\n# comment\n0.0,axis,ABS_X,32767\n0.5,button,BTN_TRIGGER,1\n1,disconnect,,\n1.5,connect,,\n2,axis,5,nan\n";
    let ev = match parse(Path::new("s.csv"), text) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(ev.len(), 5);
    assert_eq!(ev[1].event, RawEvent::Button { code: 0x120, pressed: true });
    let again = parse(Path::new("s.csv"), &to_text(&ev)).unwrap_or_default();
    assert_eq!(again.len(), 5);
    assert_eq!(again[0], ev[0]);
    let errs = [
        ("0.0,axis,ABS_NOPE,1\n", "s.csv:1: unknown axis code 'ABS_NOPE'"),
        ("1.0,axis,ABS_X,1\n0.5,axis,ABS_X,2\n", "s.csv:2: time 0.5 is before"),
        ("0,button,BTN_TRIGGER,2\n", "s.csv:1: button value '2'"),
        ("0,axis,ABS_X\n", "s.csv:1: expected 4 fields"),
        ("x,axis,ABS_X,1\n", "s.csv:1: time 'x'"),
        ("0,wiggle,,\n", "s.csv:1: unknown event 'wiggle'"),
    ];
    for (t, want) in errs {
        match parse(Path::new("s.csv"), t) {
            Ok(_) => panic!("accepted {t:?}"),
            Err(e) => assert!(e.to_string().starts_with(want), "{e} vs {want}"),
        }
    }
}

#[test]
fn profiles_validate_and_round_trip() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    for name in ["g29", "g27", "dfp", "g920", "t300rs", "gamepad"] {
        let p = preset(name);
        let path = dir.path().join(format!("{name}.toml"));
        if let Err(e) = p.save(&path) {
            panic!("{e}");
        }
        assert_eq!(WheelProfile::load(&path).ok(), Some(p), "{name}");
    }
    let bad = [
        ("rotation_deg = 900.0\n", "rotation_deg = 20"),
        ("[throttle]\ncode = \"ABS_Z\"\nrange = [0.0, 255.0]\ndeadzone = 0.7\n", "throttle.deadzone = 0.7"),
        ("[brake]\ncode = \"ABS_Z\"\nrange = [0.0, 255.0]\n", "throttle and brake use the same axis ABS_Z"),
        ("[steering]\ncode = \"ABS_X\"\nrange = [5.0, 5.0]\n", "steering.range"),
    ];
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml")).unwrap_or_default();
    for (i, (patch, want)) in bad.iter().enumerate() {
        // Replace the section or key the patch names.
        let text = if let Some(rest) = patch.strip_prefix("rotation_deg = 900.0\n") {
            base.replace("rotation_deg = 900.0", "rotation_deg = 20.0") + rest
        } else {
            let section = &patch[..patch.find('\n').unwrap_or(0)];
            let start = base.find(section).unwrap_or(0);
            let end = base[start + 1..].find("\n[").map_or(base.len(), |e| start + 1 + e + 1);
            format!("{}{}{}", &base[..start], patch, &base[end..])
        };
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap_or_default();
        match WheelProfile::load(&path) {
            Ok(_) => panic!("accepted {patch}"),
            Err(e) => assert!(e.to_string().contains(want), "{e} lacks {want}"),
        }
    }
    // An unknown code names itself.
    let path = dir.path().join("badcode.toml");
    std::fs::write(&path, base.replace("code = \"ABS_X\"", "code = \"ABS_WHEELY\"")).unwrap_or_default();
    let e = WheelProfile::load(&path).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("badcode.toml:") && e.contains("unknown axis code 'ABS_WHEELY'"), "{e}");
}

#[test]
fn device_matching_by_ids_or_name() {
    let g29 = preset("g29").device;
    assert!(g29.matches(Some(0x046d), Some(0xc24f), "Logitech G29 Driving Force Racing Wheel"));
    assert!(g29.matches(Some(0x046d), Some(0xc266), "Logitech G923 Racing Wheel for PlayStation and PC"));
    assert!(!g29.matches(Some(0x046d), Some(0xc262), "Logitech G920"));
    assert!(!g29.matches(None, None, "whatever"));
    let g27 = preset("g27").device;
    assert!(g27.matches(Some(0x046d), Some(0xc29b), "G27 Racing Wheel"));
    assert!(g27.matches(Some(0x046d), Some(0xc299), "G25 Racing Wheel"));
    assert!(!g27.matches(Some(0x046d), Some(0xc294), "Driving Force EX"), "compatibility mode: another layout");
    assert!(preset("gamepad").device.matches(None, None, "Microsoft X-Box 360 pad"));
    assert!(!DeviceMatch::default().matches(Some(1), Some(2), "pad"));
}

#[test]
fn a_users_calibrated_profile_is_picked_for_its_device_before_the_preset() {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let (g29_ids, g29_name) = ((Some(0x046d), Some(0xc24f)), "Logitech G29 Driving Force Racing Wheel");
    let user = tempfile::tempdir().expect("temp dir");
    // No profile of the user's: the preset.
    let picked = Profiles::load_in(Some(user.path()), &assets).matching(g29_ids.0, g29_ids.1, g29_name).map(|(_, p)| p.name.clone());
    assert_eq!(picked.as_deref(), Some("Logitech G29 / G923 (PlayStation)"));
    // A calibration of the same wheel, under a name that sorts after the preset's.
    let mut mine = preset("g29");
    mine.name = "my wheel".into();
    mine.steering.deadzone = 0.05;
    mine.save(&user.path().join("zz-my-wheel.toml")).expect("save");
    let picked = Profiles::load_in(Some(user.path()), &assets).matching(g29_ids.0, g29_ids.1, g29_name).map(|(_, p)| p.name.clone());
    assert_eq!(picked.as_deref(), Some("my wheel"));
    // A wheel nothing is for gets no profile (the app then reads it as a gamepad and says so).
    assert!(Profiles::load_in(Some(user.path()), &assets).matching(Some(0x046d), Some(0xc29a), "Driving Force GT").is_none());
}

/// Walks the calibration with the raw values a G29 sends and checks that
/// the profile it makes maps like the shipped preset.
#[test]
fn calibrating_a_g29_gives_the_preset_mapping() {
    let ranges = [(ABS_X, (0.0, 65535.0)), (ABS_Y, (0.0, 255.0)), (ABS_Z, (0.0, 255.0)), (ABS_RZ, (0.0, 255.0))].into_iter().collect();
    let mut c = Calibration::new(ranges);
    let feed = |c: &mut Calibration, evs: &[(u16, f64)]| {
        for &(code, v) in evs {
            c.observe(axis(code, v));
        }
    };
    // Centre: small jitter around the middle; pedals at rest (255).
    feed(&mut c, &[(ABS_X, 32760.0), (ABS_Y, 255.0), (ABS_Z, 255.0), (ABS_RZ, 254.0), (ABS_RZ, 255.0)]);
    assert!(c.candidate().is_none());
    assert_eq!(c.confirm(), Ok(Step::Left));
    assert!(c.confirm().is_err(), "nothing moved yet");
    feed(&mut c, &[(ABS_X, 20000.0), (ABS_X, 5000.0), (ABS_X, 0.0), (ABS_RZ, 250.0)]);
    assert_eq!(c.candidate().map(|k| k.code), Some(ABS_X));
    assert_eq!(c.confirm(), Ok(Step::Right));
    // Swinging through the left half does not count as right.
    feed(&mut c, &[(ABS_X, 100.0), (ABS_X, 16000.0)]);
    assert!(c.confirm().is_err());
    feed(&mut c, &[(ABS_X, 40000.0), (ABS_X, 65535.0)]);
    assert_eq!(c.confirm(), Ok(Step::Throttle));
    feed(&mut c, &[(ABS_X, 32767.0), (ABS_Z, 200.0), (ABS_Z, 0.0)]);
    assert_eq!(c.candidate().map(|k| k.code), Some(ABS_Z));
    assert_eq!(c.confirm(), Ok(Step::Brake));
    feed(&mut c, &[(ABS_Z, 255.0), (ABS_RZ, 3.0)]);
    assert_eq!(c.candidate().map(|k| k.code), Some(ABS_RZ));
    assert_eq!(c.confirm(), Ok(Step::Clutch));
    feed(&mut c, &[(ABS_RZ, 255.0), (ABS_Y, 0.0)]);
    assert_eq!(c.confirm(), Ok(Step::Takeover));
    c.observe(RawEvent::Button { code: 0x125, pressed: true });
    assert_eq!(c.confirm(), Ok(Step::Done));
    let base = preset("g29");
    let made = match c.profile("my G29", 900.0, base.device.clone(), Some(&base)) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    };
    assert_eq!((made.steering.code, made.throttle.code, made.brake.code), (base.steering.code, base.throttle.code, base.brake.code));
    assert_eq!(made.clutch.as_ref().map(|a| a.code), base.clutch.as_ref().map(|a| a.code));
    assert!(made.throttle.invert && made.brake.invert && !made.steering.invert);
    assert_eq!(made.buttons.takeover.map(|b| b.0), Some(0x125));
    let (mut a, mut b) = (Mapper::new(made), Mapper::new(base));
    for ev in [axis(ABS_X, 12345.0), axis(ABS_Z, 40.0), axis(ABS_RZ, 200.0)] {
        a.apply(ev);
        b.apply(ev);
    }
    let (ca, cb) = (a.state().controls(), b.state().controls());
    assert!(
        close(ca.steer, cb.steer) && (ca.throttle - cb.throttle).abs() < 0.02 && (ca.brake - cb.brake).abs() < 0.02,
        "{ca:?} vs {cb:?}"
    );
}

#[test]
fn raw_values_invert_the_mapping() {
    use super::mapping::{pedal, pedal_raw, steering, steering_raw};
    for name in ["g29", "g27", "dfp", "g920", "t300rs", "gamepad"] {
        let p = preset(name);
        for v in [-1.0, -0.7, -0.2, 0.0, 0.05, 0.3, 0.99, 1.0] {
            let back = steering(&p, steering_raw(&p, v)).map_or(f64::NAN, |r| r.value);
            assert!(close(back, v), "{name} steer {v} → {back}");
            let pv: f64 = v.abs();
            let back = pedal(&p.brake, pedal_raw(&p.brake, pv)).map_or(f64::NAN, |r| r.value);
            assert!(close(back, pv), "{name} brake {pv} → {back}");
        }
    }
    let p = preset("g29");
    assert_eq!(pedal_raw(&p.throttle, 0.0), 255.0, "released is 255 on a G29");
    assert_eq!(steering_raw(&p, 0.0), 32767.5);
}

#[test]
fn combined_pedals_read_as_throttle_and_brake() {
    use super::profile::CombinedPedals;
    // hid-lg4ff with combine_pedals = 1 puts (255 + throttle − brake) / 2
    // on the throttle's axis (ABS_Z on a G29) and 127 on the brake's.
    let combined = |throttle: f64, brake: f64| ((255.0 + throttle - brake) / 2.0).floor();
    let mut p = preset("g29");
    p.combined_pedals = CombinedPedals::Brake;
    let mut m = Mapper::new(p.clone());
    let read = |m: &mut Mapper, raw: f64| {
        m.apply(axis(ABS_RZ, 127.0));
        m.apply(axis(ABS_Z, raw));
        let c = m.state().controls();
        (c.throttle, c.brake)
    };
    // Feet off: both released (not 49% each, as separate axes would read).
    assert_eq!(read(&mut m, combined(255.0, 255.0)), (0.0, 0.0));
    let (t, b) = read(&mut m, combined(0.0, 255.0));
    assert!(close(t, 1.0) && b == 0.0, "full throttle: {t} {b}");
    let (t, b) = read(&mut m, combined(255.0, 0.0));
    assert!(t == 0.0 && close(b, 1.0), "full brake: {t} {b}");
    // Half the brake's travel, through the brake's dead zone.
    let (t, b) = read(&mut m, 191.25);
    assert!(t == 0.0 && close(b, (0.5 - 0.03) / 0.97), "half brake: {t} {b}");
    assert!(close(f64::from(m.state().raw_input()[2]), 0.5), "raw_input records the brake's travel");
    // The brake's own axis is ignored while it is combined.
    m.apply(axis(ABS_RZ, 0.0));
    assert!(close(m.state().controls().brake, (0.5 - 0.03) / 0.97));
    // The same wheel read as separate pedals: 49% of each (the bug).
    let mut separate = Mapper::new(preset("g29"));
    separate.apply(axis(ABS_Z, 127.0));
    separate.apply(axis(ABS_RZ, 127.0));
    assert!(separate.state().controls().throttle > 0.45 && separate.state().controls().brake > 0.45);
    // new-lg4ff's combine_pedals = 2: the clutch on the throttle's axis,
    // the brake on its own.
    p.combined_pedals = CombinedPedals::Clutch;
    let mut m = Mapper::new(p);
    m.apply(axis(ABS_Z, combined(255.0, 0.0)));
    m.apply(axis(ABS_RZ, 0.0));
    let s = m.state();
    assert!(s.controls().throttle == 0.0 && close(s.controls().brake, 1.0) && close(s.axes[3].value, 1.0), "{s:?}");
    // NaN from the device is dropped, as on any axis.
    m.apply(axis(ABS_Z, f64::NAN));
    assert_eq!(m.rejected(), 1);
    assert!(close(m.state().axes[3].value, 1.0));
}

#[test]
fn the_gamepad_fallback_takes_the_devices_own_axis_ranges() {
    use super::mapping::steering;
    // An unknown wheel whose steering reports 0 … 65535 and pedals 0 … 1023.
    let declared = [(ABS_X, Some((0, 65535))), (ABS_Z, Some((0, 1023))), (ABS_RZ, Some((0, 1023))), (ABS_Y, None)];
    let assumed = preset("gamepad");
    let centred = |p: &WheelProfile| steering(p, 32767.5).map_or(f64::NAN, |r| r.value);
    assert!(centred(&assumed) > 0.9, "assumed −32768 … 32767: centred reads as full right");
    let p = assumed.clone().with_device_ranges(&declared);
    assert!(centred(&p).abs() < 1e-6, "{}", centred(&p));
    assert_eq!((p.throttle.range, p.brake.range), ([0.0, 1023.0], [0.0, 1023.0]));
    assert_eq!((p.steering.deadzone, p.steering.gamma), (assumed.steering.deadzone, assumed.steering.gamma));
    // An axis declared empty or not at all keeps the assumed range.
    let p = assumed.clone().with_device_ranges(&[(ABS_X, Some((5, 5)))]);
    assert_eq!(p.steering.range, assumed.steering.range);
}

#[test]
fn calibrating_combined_pedals_says_how_to_switch_them_off() {
    use super::profile::CombinedPedals;
    let mut c = Calibration::new([(ABS_X, (0.0, 65535.0)), (ABS_Z, (0.0, 255.0)), (ABS_RZ, (0.0, 255.0))].into_iter().collect());
    c.set_combined_pedals(CombinedPedals::Brake, "/sys/class/input/event7/device/device/combine_pedals");
    for ev in [axis(ABS_X, 32767.0), axis(ABS_Z, 127.0), axis(ABS_RZ, 127.0)] {
        c.observe(ev);
    }
    let _ = c.confirm();
    c.observe(axis(ABS_X, 0.0));
    let _ = c.confirm();
    c.observe(axis(ABS_X, 65535.0));
    let _ = c.confirm();
    assert_eq!(c.step(), Step::Throttle);
    c.observe(axis(ABS_Z, 0.0));
    let e = c.confirm().err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        e.contains("combines the brake with the throttle")
            && e.contains("echo 0 | sudo tee /sys/class/input/event7/device/device/combine_pedals"),
        "{e}"
    );
    assert_eq!(c.step(), Step::Throttle, "the step is not taken");
    // Switched off: the walk-through goes on.
    c.set_combined_pedals(CombinedPedals::Off, "");
    assert_eq!(c.confirm(), Ok(Step::Brake));
}

#[test]
fn every_rotation_a_driver_may_report_is_one_a_profile_may_have() {
    // hid-lg4ff sets a wheel down to 40°: a profile saved at the range its
    // driver reports must load.
    let mut p = preset("g29");
    for deg in [40.0, 60.0, 900.0, 3600.0] {
        p.rotation_deg = deg;
        p.steer_lock_deg = None;
        assert!(p.validate().is_ok(), "{deg}°: {:?}", p.validate());
    }
    for deg in [39.0, 3601.0, f64::NAN] {
        p.rotation_deg = deg;
        let e = p.validate().expect_err("refused").to_string();
        assert!(e.contains("is outside 40 … 3600"), "{e}");
    }
}
