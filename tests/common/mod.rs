//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use una::config::Assets;
use una::drivers::{Policy, ScriptedDriver};
use una::env::{DrivingEnv, Env};
use una::sim::{Controls, Task};

/// `una ARGS` in `cwd`, with the repository's assets.
pub fn una_command(args: &[&str], cwd: &Path) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_una"));
    c.args(args).current_dir(cwd).env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"));
    c
}

/// [`una_command`], run to its end.
pub fn una(args: &[&str], cwd: &Path) -> std::process::Output {
    una_command(args, cwd).output().expect("run una")
}

pub fn assets() -> Assets {
    Assets::locate(Some(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets"))).expect("assets folder")
}

pub fn task(name: &str) -> Arc<Task> {
    assets().task(name).expect("shipped scenario loads")
}

pub fn driver(task: &Task, persona: &str) -> ScriptedDriver {
    let p = assets().persona(persona).expect("shipped persona loads");
    ScriptedDriver::new(p, task.scenario.rates.control_dt_s(), task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad())
}

/// A persona's drive of `task` with `seed`: the controls it chose at each
/// control step, the actions applied, and the outcome.
pub fn persona_drive(task: &Arc<Task>, persona: &str, seed: u64) -> (Vec<Controls>, Vec<[f32; 2]>, String) {
    let mut env = DrivingEnv::new(Arc::clone(task));
    let mut d = driver(task, persona);
    let mut obs = env.reset(seed);
    d.reset(seed);
    let (mut controls, mut actions) = (Vec::new(), Vec::new());
    loop {
        let a = d.act(&obs);
        controls.push(Controls::from_action(f64::from(a[0]), f64::from(a[1])));
        let step = env.step(&a);
        actions.push(step.info.applied_action);
        if step.terminated || step.truncated {
            return (controls, actions, step.info.outcome.map(|o| o.as_str().to_owned()).unwrap_or_default());
        }
        obs = step.obs;
    }
}

/// A tiny trained una-sac run on t1-straight (a human model fitted on the
/// shipped sample, 40 training steps of 16-wide networks) in `dir/run`.
pub fn tiny_una_run(dir: &Path) -> PathBuf {
    tiny_una_run_with(dir, &[])
}

/// [`tiny_una_run`] with more options for `una train`.
pub fn tiny_una_run_with(dir: &Path, extra: &[&str]) -> PathBuf {
    let una = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_una")).args(args).current_dir(dir).output().expect("una runs");
        assert!(out.status.success(), "una {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    let sample = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let sample = sample.to_str().expect("utf-8 path");
    una(&["fit-human", "--demos", sample, "--max-epochs", "3", "--out", "human"]);
    una(&[
        "train",
        "--method",
        "una-sac",
        "--scenario",
        "t1-straight",
        "--human",
        "human",
        "--demos",
        sample,
        "--steps",
        "40",
        "--learning-starts",
        "20",
        "--hidden",
        "16",
        "--batch-size",
        "16",
        "--seed",
        "3",
        "--out",
        "run",
    ]
    .iter()
    .chain(extra)
    .copied()
    .collect::<Vec<_>>());
    dir.join("run")
}

/// Every force an input source was sent: `(session time, force)`.
pub type Forces = Arc<std::sync::Mutex<Vec<(f64, f64)>>>;

/// A scripted device that keeps every force the loop sends it.
pub struct ForceRecorder {
    inner: una::input::script::ScriptedDevice,
    forces: Forces,
    t: f64,
}

impl una::input::RawDevice for ForceRecorder {
    fn describe(&self) -> String {
        "force recorder".into()
    }
    fn events(&mut self, t_s: f64, out: &mut Vec<una::input::RawEvent>) {
        self.t = t_s;
        self.inner.events(t_s, out);
    }
    fn set_force(&mut self, force: f64) {
        self.forces.lock().expect("forces").push((self.t, force));
    }
}

/// An input factory replaying `events` (raw values, read through
/// `profile`) that records the forces sent to the wheel into `forces`.
pub fn force_recording_input(
    events: Vec<una::input::script::TimedEvent>,
    profile: una::input::profile::WheelProfile,
    forces: &Forces,
) -> una::session::live::InputFactory {
    let forces = Arc::clone(forces);
    Box::new(move || {
        let dev = ForceRecorder { inner: una::input::script::ScriptedDevice::new("s".into(), events), forces, t: 0.0 };
        Ok(Box::new(una::input::DeviceInput::new(dev, profile)) as Box<dyn una::input::InputSource>)
    })
}

/// An empty dataset for `task` at `root` whose chunk folder is a file, so
/// that committing its first episode fails as a full disk would.
pub fn dataset_that_cannot_commit(root: &Path, task: &Arc<Task>) {
    let spec = una::session::dataset_spec(std::slice::from_ref(task)).expect("spec");
    una::dataset::Recorder::open(root, &spec).expect("a new dataset").finish().expect("closed");
    std::fs::create_dir_all(root.join("data")).expect("data/");
    std::fs::write(root.join("data/chunk-000"), "not a folder").expect("chunk-000 as a file");
}

/// A PNG's width, height and RGB pixels.
pub fn png_pixels(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).expect("a PNG file")));
    let mut reader = decoder.read_info().expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("a buffer size")];
    let info = reader.next_frame(&mut buf).expect("a PNG frame");
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    let px = buf[..info.buffer_size()].chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    (info.width, info.height, px)
}

/// Pixel checks of a figure: not blank, dark axes and text, and at least
/// `series` of the method colours.
pub fn check_figure(path: &Path, series: usize) {
    let (w, h, px) = png_pixels(path);
    assert!(w >= 400 && h >= 200, "{}: {w}x{h}", path.display());
    let white = px.iter().filter(|p| p.iter().all(|c| *c > 245)).count();
    let dark = px.iter().filter(|p| p.iter().all(|c| *c < 60)).count();
    let n = px.len() as f64;
    assert!((white as f64) < 0.97 * n, "{}: blank", path.display());
    assert!(dark as f64 > 0.002 * n, "{}: no axes or text", path.display());
    let colours: [[u8; 3]; 6] = [[214, 39, 40], [255, 127, 14], [31, 119, 180], [44, 160, 44], [148, 103, 189], [140, 86, 75]];
    let present = colours.iter().filter(|c| px.iter().filter(|p| *p == *c).count() > 20).count();
    assert!(present >= series, "{}: {present} method colours, expected {series}", path.display());
}

/// Every file under `root` (recursively), sorted.
pub fn files_under(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read_dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Every file under `root` with its bytes, by path (to show that a folder
/// was only read). A symbolic link stands for its target's name, and a
/// FIFO or a device for its kind (neither is read: one would block, the
/// other may never end).
pub fn file_bytes(root: &Path) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    let bytes = |p: &Path| {
        let m = std::fs::symlink_metadata(p).expect("metadata");
        if m.file_type().is_symlink() {
            format!("link to {}", std::fs::read_link(p).expect("link").display()).into_bytes()
        } else if m.is_file() {
            std::fs::read(p).expect("read")
        } else {
            format!("{:?}", m.file_type()).into_bytes()
        }
    };
    files_under(root).into_iter().map(|p| (p.clone(), bytes(&p))).collect()
}

/// Copies the folder `from` to `to`, recursively.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("file type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).expect("copy");
        }
    }
}

/// Takes the CRC-32s out of a dataset's episode log, as an older una wrote it.
pub fn forget_crcs(dataset: &Path) {
    let log = dataset.join("meta/episodes.jsonl");
    let lines: Vec<String> = std::fs::read_to_string(&log)
        .expect("read the log")
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("a log line");
            if let Some(o) = v.as_object_mut() {
                o.remove("crc32");
            }
            v.to_string()
        })
        .collect();
    std::fs::write(&log, lines.join("\n") + "\n").expect("write the log");
}

/// The Python with pyarrow and TensorBoard: scripts/test sets UNA_PYTHON to
/// its private environment.
#[allow(dead_code)] // not every test file reads with Python
pub fn python() -> String {
    let default_venv = std::env::var("HOME").map(|h| format!("{h}/.cache/una/venv/bin/python")).unwrap_or_default();
    std::env::var("UNA_PYTHON").unwrap_or_else(|_| if Path::new(&default_venv).is_file() { default_venv } else { "python3".into() })
}
