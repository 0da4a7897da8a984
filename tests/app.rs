//! The real app in a real X window (Xvfb) on software Vulkan: `una drive`
//! starts, drives one episode of t1-straight from a replayed wheel script,
//! records it into a dataset that `una dataset validate` accepts, and saves a
//! screenshot whose HUD and road are visible, checked by pixels.
#![cfg(feature = "app")]
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::process::Command;

use una::app::hud::{PANEL_COLOUR, THROTTLE_COLOUR};
use una::dataset::Store;
use una::input::profile::WheelProfile;
use una::input::script::{from_controls, to_text};
use una::render::Image;

fn una() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_una"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir()).env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"));
    c
}

/// `una ARGS` in `dir` with no display at all, `dir` as the config home;
/// its exit status and the first line of its stderr.
fn una_without_display(args: &[&str], dir: &Path) -> (std::process::ExitStatus, String) {
    let out =
        una().args(args).current_dir(dir).env("XDG_CONFIG_HOME", dir).env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status, err.lines().next().unwrap_or_default().to_owned())
}

/// The command of `una ARGS` in a fresh X server.
fn xvfb_command(args: &[&str], home: &Path) -> Command {
    let mut c = Command::new("xvfb-run");
    c.args(["-a", "-s", "-screen 0 1280x800x24", env!("CARGO_BIN_EXE_una")]).args(args);
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .env("XDG_CONFIG_HOME", home)
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"));
    c
}

const NO_XVFB: &str = "xvfb-run runs (scripts/system-deps installs the xvfb package)";

/// `una ARGS` in a fresh X server.
fn in_xvfb(args: &[&str], home: &Path) -> std::process::Output {
    xvfb_command(args, home).output().expect(NO_XVFB)
}

/// A tiny trained run to co-drive, a G29 script of `script` and the
/// session's folder: `(dir, run, out, input)`.
fn codrive_setup(script: &str) -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf, String) {
    let dir = tempfile::tempdir().unwrap();
    let run = common::tiny_una_run(dir.path());
    let file = dir.path().join("wheel.csv");
    std::fs::write(&file, script).unwrap();
    let out = dir.path().join("session");
    let input = format!("script:{}:g29", file.display());
    (dir, run, out, input)
}

/// `una codrive` of `run` into `out` with `input` for `steps` training steps.
fn codrive_args<'a>(run: &'a Path, out: &'a Path, input: &'a str, steps: &'a str, countdown: &'a str) -> Vec<&'a str> {
    let [run, out] = [run, out].map(|p| p.to_str().unwrap());
    vec!["codrive", "--run", run, "--out", out, "--driver", "dana", "--input", input, "--steps", steps, "--countdown", countdown]
}

fn share(img: &Image, x0: u32, y0: u32, x1: u32, y1: u32, f: impl Fn([u8; 4]) -> bool) -> f64 {
    let mut hit = 0u32;
    for y in y0..y1 {
        for x in x0..x1 {
            hit += u32::from(f(img.pixel(x, y)));
        }
    }
    f64::from(hit) / f64::from((x1 - x0) * (y1 - y0))
}

fn near(p: [u8; 4], c: [u8; 3], tol: i32) -> bool {
    (0..3).all(|i| (i32::from(p[i]) - i32::from(c[i])).abs() <= tol)
}

#[test]
fn the_app_drives_records_and_shows_the_hud_and_the_road() {
    let task = common::task("t1-straight");
    let (controls, actions, outcome) = common::persona_drive(&task, "steady", 1);
    let profile = WheelProfile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml")).unwrap();
    let countdown = 1.0;
    let half = 0.5 * task.scenario.rates.physics_dt_s();
    let events = from_controls(&profile, countdown + half, task.scenario.rates.control_dt_s(), &controls);
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("drive.csv");
    std::fs::write(&script, to_text(&events)).unwrap();
    let data = dir.path().join("demos");
    let shot = dir.path().join("shot.png");
    let input = format!("script:{}:g29", script.display());
    let out = in_xvfb(
        &[
            "drive",
            "--driver",
            "alice",
            "--scenario",
            "t1-straight",
            "--episodes",
            "1",
            "--seed",
            "1",
            "--dataset",
            data.to_str().unwrap(),
            "--input",
            &input,
            "--autostart",
            "--countdown",
            "1",
            "--speed",
            "4",
            "--screenshot",
            shot.to_str().unwrap(),
            "--screenshot-at",
            "2",
            "--exit-when-done",
        ],
        dir.path(),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "una drive failed: {stderr}\n{stdout}");
    assert!(stdout.contains("saved 1 episode(s)"), "{stdout}");
    // A clean drive logs no warnings or errors (Xvfb's quirks stay quiet).
    assert!(!stderr.contains("WARN") && !stderr.to_lowercase().contains("error"), "{stderr}");
    // The dataset: `una dataset validate` accepts it, and it holds the drive.
    let v = una().args(["dataset", "validate", data.to_str().unwrap()]).output().unwrap();
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    let store = Store::open_read(&data).unwrap();
    let meta = &store.episodes()[0];
    assert_eq!((meta.driver.as_str(), meta.outcome.as_str()), ("alice", outcome.as_str()));
    assert_eq!(meta.length as usize, actions.len());
    // The screenshot: the window's size, the road in the lower half, the
    // HUD's panels and its throttle bar.
    let img = Image::load_png(&shot).unwrap();
    assert_eq!((img.width, img.height), (1280, 720));
    let grey = |p: [u8; 4]| {
        let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
        (r - g).abs() < 12 && (g - b).abs() < 12 && (50..140).contains(&r)
    };
    let road = share(&img, 200, 400, 1080, 600, grey);
    assert!(road > 0.5, "road grey covers {road:.2} of the lower middle");
    let sky = share(&img, 300, 0, 980, 120, |p| p[2] > p[0] && p[2] > 150);
    assert!(sky > 0.5, "sky covers {sky:.2} of the top middle");
    let [pr, pg, pb, _] = PANEL_COLOUR.to_srgba_unmultiplied();
    let panel = share(&img, 12, 12, 160, 100, |p| near(p, [pr / 2, pg / 2, pb / 2], 40) || p[0] < 60 && p[1] < 60 && p[2] < 70);
    assert!(panel > 0.4, "the top-left HUD panel covers {panel:.2} of its corner");
    let text = share(&img, 12, 12, 160, 100, |p| p[0] > 200 && p[1] > 200 && p[2] > 200);
    assert!(text > 0.01, "text in the HUD panel: {text:.3}");
    let [tr, tg, tb, _] = THROTTLE_COLOUR.to_srgba_unmultiplied();
    let bar = share(&img, 400, 620, 880, 720, |p| near(p, [tr, tg, tb], 30));
    assert!(bar > 0.002, "the throttle bar is drawn: {bar:.4}");
}

#[test]
fn the_app_refuses_bad_input_before_opening_a_window() {
    let dir = tempfile::tempdir().unwrap();
    let busy = concat!(env!("CARGO_MANIFEST_DIR"), "/src");
    let cases: [(&[&str], &str); 5] = [
        (&["drive", "--autostart"], "--autostart needs --driver"),
        (&["drive", "--dataset", busy], "not an empty folder to make one in"),
        (&["drive", "--input", "mouse"], "unknown input 'mouse'"),
        (&["drive", "--driver", "a", "--input", "script:/nonexistent.csv"], "/nonexistent.csv"),
        (&["drive", "--scenario", "t9-nowhere"], "unknown scenario 't9-nowhere'"),
    ];
    for (args, want) in cases {
        let out = una().args(args).env("XDG_CONFIG_HOME", dir.path()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let first = err.lines().next().unwrap_or_default();
        assert!(!out.status.success() && first.starts_with("error: ") && first.contains(want), "{args:?}: {err}");
    }
    // No display at all: a clear error naming the headless way where there
    // is one, not a panic.
    for (args, want) in [(&["drive", "--driver", "a"][..], "`una record --headless`"), (&["calibrate"][..], "under `xvfb-run`")] {
        let (status, first) = una_without_display(args, dir.path());
        assert!(!status.success() && first.contains("no display") && first.ends_with(want), "{args:?}: {first}");
    }
    // A wrong input is reported before the missing display: fixing the
    // display would only lead to it.
    let missing = dir.path().join("missing.toml");
    let missing = missing.to_str().unwrap();
    let script = format!("script:{missing}.csv");
    let cases = [
        (["--input", "wheel:nowhere"], "unknown wheel profile 'nowhere'"),
        (["--input", &format!("wheel:{missing}")], missing),
        (["--input", &script], missing),
    ];
    for (input, want) in cases {
        let (status, first) = una_without_display(&[&["drive", "--driver", "a"][..], &input[..]].concat(), dir.path());
        assert!(!status.success() && first.starts_with("error: ") && first.contains(want), "{input:?}: {first}");
    }
    // A co-driving session writes a run's files: never into a folder of
    // other files (here the source tree's src/), whatever the display.
    let run = common::tiny_una_run(dir.path());
    let (status, first) = una_without_display(&["codrive", "--run", run.to_str().unwrap(), "--out", busy, "--driver", "a"], dir.path());
    assert!(!status.success() && first.contains("which is not a co-driving session's"), "{first}");
    assert!(!Path::new(busy).join("corrections").exists() && !Path::new(busy).join("config.json").exists());
}

#[test]
fn a_broken_wheel_profile_stops_input_wheel_with_a_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    // A calibration of the user's that no longer loads.
    let wheels = dir.path().join("una/wheels");
    std::fs::create_dir_all(&wheels).unwrap();
    std::fs::write(wheels.join("lab-g29.toml"), "name = \"lab g29\"\n[steering\n").unwrap();
    let want = format!("wheel profile {}:2:", wheels.join("lab-g29.toml").display());
    let run = common::tiny_una_run(dir.path());
    let data = dir.path().join("demos");
    let session = dir.path().join("session");
    let cases: [Vec<&str>; 2] = [
        vec!["drive", "--driver", "a", "--input", "wheel", "--autostart", "--exit-when-done", "--dataset", data.to_str().unwrap()],
        vec!["codrive", "--run", run.to_str().unwrap(), "--out", session.to_str().unwrap(), "--driver", "a", "--input", "wheel"],
    ];
    for args in cases {
        let out = in_xvfb(&args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err.lines().find(|l| l.starts_with("error: ")).unwrap_or_default();
        assert!(!out.status.success() && line.contains(&want) && line.contains("--input wheel:NAME"), "{args:?}: {err}");
    }
    // Nothing was started: no dataset, no session.
    assert!(!data.exists() && !session.exists());
}

#[test]
fn replay_shows_a_recorded_episode_with_its_input_bars() {
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("replay.png");
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let out = in_xvfb(
        &["replay", sample.to_str().unwrap(), "--episode", "0", "--speed", "8", "--screenshot", shot.to_str().unwrap(), "--at", "40"],
        dir.path(),
    );
    assert!(out.status.success(), "una replay failed: {}", String::from_utf8_lossy(&out.stderr));
    let img = Image::load_png(&shot).unwrap();
    // The recorded throttle (about 0.7 at frame 40) as a green bar in the panel.
    let [tr, tg, tb, _] = THROTTLE_COLOUR.to_srgba_unmultiplied();
    let bar = share(&img, 12, 560, 560, 700, |p| near(p, [tr, tg, tb], 30));
    assert!(bar > 0.01, "the throttle bar: {bar:.4}");
    let road = share(&img, 600, 250, 900, 330, |p| (i32::from(p[0]) - i32::from(p[2])).abs() < 12 && (40..150).contains(&p[0]));
    assert!(road > 0.3, "the road ahead: {road:.2}");
    // A bad episode is refused before a window opens.
    let out = una().args(["replay", sample.to_str().unwrap(), "--episode", "99"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no episode 99"), "{err}");
}

#[test]
fn codrive_shows_who_is_in_control_and_records_the_takeover() {
    // The driver steers right from 0.5 s of the session on (G29 raw values).
    // The script's clock is the session's, which also runs while the car
    // waits for a late co-driver (the trainer yields the CPU to the window
    // and the control loop), so the hold lasts well past the screenshot.
    let (dir, run, out_dir, input) = codrive_setup("t_s,event,code,value\n0,axis,ABS_X,32767\n0.5,axis,ABS_X,47000\n30,axis,ABS_X,32767\n");
    let shot = dir.path().join("codrive.png");
    let stats = dir.path().join("frames.json");
    let mut args = codrive_args(&run, &out_dir, &input, "80", "0.3");
    args.extend(["--screenshot", shot.to_str().unwrap(), "--screenshot-at", "1.2", "--exit-when-done"]);
    args.extend(["--frame-stats", stats.to_str().unwrap()]);
    let out = in_xvfb(&args, dir.path());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "una codrive failed: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("80 of 80 training steps"), "{stdout}");
    let store = Store::open_read(&out_dir.join("corrections")).unwrap();
    store.validate().unwrap();
    let frames = store.read_episode(0).unwrap().frames;
    assert!(frames.iter().filter(|f| f.intervention).count() >= 10, "the takeover is recorded");
    assert!(out_dir.join("checkpoint").is_dir() && out_dir.join("metrics.csv").is_file());
    // While the driver steers, the view has a yellow frame and the dashboard is up.
    let img = Image::load_png(&shot).unwrap();
    let yellow = share(&img, 0, 3, img.width, 9, |p| p[0] > 200 && p[1] > 200 && p[2] < 60);
    assert!(yellow > 0.8, "the intervention frame: {yellow:.2}");
    let [pr, pg, pb, _] = PANEL_COLOUR.to_srgba_unmultiplied();
    let dash = share(&img, 12, 140, 380, 460, |p| near(p, [pr / 2, pg / 2, pb / 2], 40) || p[0] < 60 && p[1] < 60 && p[2] < 70);
    assert!(dash > 0.3, "the dashboard panel: {dash:.2}");
    // Its curves, drawn into a layer of their own: tick labels and grid
    // lines in the plots' area, not an empty (or undrawn, black) rectangle.
    let light = share(&img, 30, 200, 370, 500, |p| p[0] > 100 && p[1] > 100 && p[2] > 100);
    assert!(light > 0.005, "the dashboard's plots: {light:.4}");
    // Drawn when an episode ends (and at the start), not every frame.
    let episodes: usize =
        stdout.split("interventions in ").nth(1).and_then(|t| t.split(" of ").nth(1)?.split(' ').next()?.parse().ok()).unwrap();
    let redraws: usize =
        stdout.split("dashboard curves drawn ").nth(1).and_then(|t| t.split(' ').next()?.parse().ok()).expect("the redraw count");
    assert!((1..=episodes + 2).contains(&redraws), "the curves were drawn {redraws} times for {episodes} episodes:\n{stdout}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(s["frames"].as_u64().unwrap_or(0) > 0, "{s}");
    // The phases the frames fell in, for telling a slow frame's cause.
    let marks: Vec<&str> = s["marks"].as_array().unwrap().iter().filter_map(|m| m["what"].as_str()).collect();
    let last = marks.last().copied().unwrap_or_default();
    assert!(marks.contains(&"episode 1: driving") && (last == "training done" || last.ends_with(": finished")), "{marks:?}");
    assert_eq!(s["slow_frames"].as_array().map(Vec::len), s["over_33ms"].as_u64().map(|n| n as usize), "{s}");
}

/// `una ARGS` in a fresh X server, started and left running.
fn spawn_in_xvfb(args: &[&str], home: &Path) -> std::process::Child {
    let mut c = xvfb_command(args, home);
    c.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().expect(NO_XVFB)
}

/// The `una` process among `pid`'s descendants (xvfb-run starts it).
fn una_below(pid: u32) -> Option<u32> {
    let una = std::fs::canonicalize(env!("CARGO_BIN_EXE_una")).ok()?;
    let mut todo = vec![pid];
    while let Some(p) = todo.pop() {
        if std::fs::read_link(format!("/proc/{p}/exe")).ok().as_ref() == Some(&una) {
            return Some(p);
        }
        for t in std::fs::read_dir(format!("/proc/{p}/task")).into_iter().flatten().flatten() {
            let kids = std::fs::read_to_string(t.path().join("children")).unwrap_or_default();
            todo.extend(kids.split_whitespace().filter_map(|k| k.parse::<u32>().ok()));
        }
    }
    None
}

/// Waits until `ready` holds, then sends SIGINT to the app (not to
/// xvfb-run), as Ctrl-C in its terminal would; returns its output.
fn interrupt_when(mut child: std::process::Child, ready: impl Fn() -> bool) -> std::process::Output {
    let start = std::time::Instant::now();
    while !ready() {
        assert!(child.try_wait().unwrap().is_none(), "the app ended before it could be interrupted");
        assert!(start.elapsed().as_secs() < 120, "timed out waiting for the app");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = una_below(child.id()).expect("the app's process");
    assert!(Command::new("kill").args(["-s", "INT", &pid.to_string()]).status().unwrap().success());
    child.wait_with_output().unwrap()
}

#[test]
fn ctrl_c_ends_a_drive_keeping_the_episode_in_progress() {
    let dir = tempfile::tempdir().unwrap();
    // The car stands (no throttle): the first episode runs to its timeout,
    // far longer than the wait for its frames.
    let script = dir.path().join("still.csv");
    std::fs::write(&script, "t_s,event,code,value\n0,axis,ABS_X,32767\n").unwrap();
    let data = dir.path().join("demos");
    let input = format!("script:{}:g29", script.display());
    let mut args = vec!["drive", "--driver", "alice", "--scenario", "t1-straight", "--episodes", "3"];
    args.extend(["--dataset", data.to_str().unwrap(), "--input", &input, "--autostart", "--countdown", "0.2"]);
    let journal = data.join(".journal/episode_000000.journal");
    let out = interrupt_when(spawn_in_xvfb(&args, dir.path()), || std::fs::metadata(&journal).is_ok_and(|m| m.len() > 4096));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "a clean error: {stderr}\n{stdout}");
    assert!(stderr.contains("error: interrupted: the session ended as Esc ends it"), "{stderr}");
    assert!(stdout.contains("saved 1 episode(s)"), "{stdout}");
    let v = una().args(["dataset", "validate", data.to_str().unwrap()]).output().unwrap();
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    let store = Store::open_read(&data).unwrap();
    let e = &store.episodes()[0];
    assert_eq!(e.outcome, "interrupted");
    assert!(e.length > 10, "{} frames", e.length);
    assert!(!journal.exists(), "the episode was committed, not left to recovery");
}

#[test]
fn ctrl_c_ends_a_codrive_session_with_its_checkpoint_and_corrections() {
    let (dir, run, out_dir, input) = codrive_setup("t_s,event,code,value\n0,axis,ABS_X,32767\n");
    let mut args = codrive_args(&run, &out_dir, &input, "1000000", "0.2");
    // Episodes of at most 45 / 4 s, however the tiny co-driver drives.
    args.extend(["--speed", "4"]);
    let metrics = out_dir.join("metrics.csv");
    let out = interrupt_when(spawn_in_xvfb(&args, dir.path()), || std::fs::read_to_string(&metrics).is_ok_and(|t| t.lines().count() >= 2));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "a clean error: {stderr}\n{stdout}");
    assert!(
        stderr.contains("error: interrupted at training step ") && stderr.contains(" of 1000000: the session ended as Esc ends it"),
        "{stderr}"
    );
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("checkpoint/meta.json")).unwrap()).unwrap();
    let step = meta["step"].as_u64().unwrap();
    assert!(step > 0 && step < 1_000_000, "the checkpoint at step {step}");
    let store = Store::open_read(&out_dir.join("corrections")).unwrap();
    store.validate().unwrap();
    assert!(!store.episodes().is_empty(), "the corrections are saved");
}
