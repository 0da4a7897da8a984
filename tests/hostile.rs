//! The hostile-input suite: the classes of bad input that a user, another
//! tool, a crash or a full disk hands `una`, built here from the shipped
//! files and from small recordings, fits and runs made at the start. Each
//! case runs the binary under a memory limit and a hang guard, and must end
//! with a non-zero exit and one `error:` line that names the file or value,
//! no panic, and every file outside the command's own output unchanged,
//! byte for byte.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// What a case may take: 8 GiB of address space, and a guard against a
/// hang far past what any case needs (a case that hangs is a failure; no
/// case is timed).
const MEMORY_KIB: u64 = 8 << 20;
const HANG_GUARD: Duration = Duration::from_secs(180);

/// `una ARGS` in `dir` under the memory limit, killed past the hang guard.
fn una_bounded(dir: &Path, args: &[String], stdout: Option<std::fs::File>) -> Output {
    let mut c = Command::new("bash");
    c.args(["-c", &format!("ulimit -v {MEMORY_KIB}; exec \"$0\" \"$@\""), env!("CARGO_BIN_EXE_una")])
        .args(args)
        .current_dir(dir)
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
        .stdin(Stdio::null())
        .stderr(Stdio::piped());
    c.stdout(stdout.map_or_else(Stdio::piped, Stdio::from));
    let mut child = c.spawn().expect("run una");
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > HANG_GUARD {
            let _ = child.kill();
            panic!("una {args:?} hung past {HANG_GUARD:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

/// One case: a folder made for it, the command, what its one line must
/// say, and the folders the command owns (its own output).
struct Case {
    name: String,
    dir: tempfile::TempDir,
    args: Vec<String>,
    needle: String,
    owns: Vec<&'static str>,
    stdout: Option<PathBuf>,
}

impl Case {
    fn new(name: impl Into<String>, args: &[&str], needle: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            dir: tempfile::tempdir().expect("temp dir"),
            args: args.iter().map(|a| (*a).to_owned()).collect(),
            needle: needle.into(),
            owns: Vec::new(),
            stdout: None,
        }
    }

    fn owning(mut self, folders: &[&'static str]) -> Self {
        self.owns.extend(folders);
        self
    }

    fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    /// Runs it and checks everything; returns what went wrong, if anything.
    fn check(self) -> Option<String> {
        let owned = |p: &Path| self.owns.iter().any(|o| p.starts_with(self.dir.path().join(o)));
        let snapshot = || common::file_bytes(self.dir.path()).into_iter().filter(|(p, _)| !owned(p)).collect::<Vec<_>>();
        let before = snapshot();
        let stdout = self.stdout.as_ref().map(|p| std::fs::File::options().write(true).open(p).expect("stdout"));
        let o = una_bounded(self.dir.path(), &self.args, stdout);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        let lines = err.trim_end().lines().count();
        let why = if o.status.success() {
            Some("exited 0".to_owned())
        } else if err.contains("panicked") {
            Some("panicked".to_owned())
        } else if lines != 1 || !err.starts_with("error:") {
            Some(format!("{lines} lines, not one error: line"))
        } else if !err.contains(&self.needle) {
            Some(format!("does not say '{}'", self.needle))
        } else if snapshot() != before {
            Some("changed files it does not own".to_owned())
        } else {
            None
        };
        why.map(|w| format!("{}: {w}: {err}", self.name))
    }
}

fn una(dir: &Path, args: &[&str]) {
    let args: Vec<String> = args.iter().map(|a| (*a).to_owned()).collect();
    let o = una_bounded(dir, &args, None);
    assert!(o.status.success(), "una {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// What the cases start from: a two-episode dataset, a fitted human model
/// and a short sac run with its checkpoint.
struct Fixtures {
    dir: tempfile::TempDir,
}

impl Fixtures {
    fn make() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        una(d, &["record", "--headless", "--drivers", "steady", "--scenario", "t1-straight", "--episodes", "2", "--out", "demos"]);
        una(d, &["fit-human", "--demos", "demos", "--max-epochs", "1", "--out", "human"]);
        let train = ["train", "--method", "sac", "--scenario", "t1-straight", "--steps", "30", "--learning-starts", "10"];
        una(d, &[&train[..], &["--hidden", "16", "--batch-size", "16", "--out", "run"]].concat());
        Self { dir }
    }

    /// Copies fixture `name` into the case's folder.
    fn into(&self, case: &Case, name: &str) {
        common::copy_dir(&self.dir.path().join(name), &case.path(name));
    }
}

fn edit_json(path: &Path, at: &str, value: serde_json::Value) {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    *v.pointer_mut(at).unwrap_or_else(|| panic!("{at} in {}", path.display())) = value;
    std::fs::write(path, v.to_string()).unwrap();
}

/// Damaged datasets, for the commands that check one (`validate`) and one
/// that learns from one (`fit-human`).
fn dataset_cases(fx: &Fixtures) -> Vec<Case> {
    type Damage = fn(&Path);
    let ep0 = "episode_000000.parquet";
    let unindexed = "not in meta/episodes.jsonl";
    // What each damage is, and what `validate` and `fit-human` say of it.
    let damages: Vec<(&str, Damage, &str, &str)> = vec![
        ("parquet cut in half", |d| cut(&d.join(EP0), 2), ep0, ep0),
        ("parquet with 64 flipped bytes", |d| flip(&d.join(EP0)), ep0, ep0),
        ("parquet emptied", |d| std::fs::write(d.join(EP0), "").unwrap(), ep0, ep0),
        ("episode log missing", |d| std::fs::remove_file(d.join("demos/meta/episodes.jsonl")).unwrap(), unindexed, unindexed),
        ("episode log emptied", |d| std::fs::write(d.join("demos/meta/episodes.jsonl"), "").unwrap(), unindexed, unindexed),
        ("episode log cut mid-line", |d| cut(&d.join("demos/meta/episodes.jsonl"), 3), "episodes.jsonl", "episodes.jsonl"),
        ("info.json cut", |d| cut(&d.join("demos/meta/info.json"), 2), "info.json", "info.json"),
        ("info.json fps 0", |d| edit_json(&d.join("demos/meta/info.json"), "/fps", 0.into()), "fps 0", "fps 0"),
        ("a length that wraps the totals", |d| edit_line(d, "/length", u64::MAX.into()), "2^64", "2^64"),
        ("an episode index out of order", |d| edit_line(d, "/episode_index", 7.into()), "episodes.jsonl", "episodes.jsonl"),
    ];
    let mut out = Vec::new();
    // Frames narrower or wider than info.json says, in a file whose line
    // holds its CRC-32 (refused as changed) and in one whose does not (as
    // an older una wrote them: refused by its width).
    for (what, width) in [("narrow", 23usize), ("wide", 25)] {
        for crc in [true, false] {
            let needle = if crc { "the file changed since" } else { "observation entries, info.json says 24" };
            let name = format!("fit-human: {what} frames ({width}), {}", if crc { "with its CRC-32" } else { "no CRC-32" });
            let case = Case::new(name, &["fit-human", "--demos", "demos", "--max-epochs", "1", "--out", "h2"], needle).owning(&["h2"]);
            fx.into(&case, "demos");
            reshape(&case.path(EP0), width);
            if !crc {
                common::forget_crcs(&case.path("demos"));
            }
            out.push(case);
        }
    }
    for (what, damage, validate, fit) in damages {
        let case = Case::new(format!("validate: {what}"), &["dataset", "validate", "demos"], validate);
        fx.into(&case, "demos");
        damage(case.dir.path());
        out.push(case);
        let fit_human = ["fit-human", "--demos", "demos", "--max-epochs", "1", "--out", "h2"];
        let case = Case::new(format!("fit-human: {what}"), &fit_human, fit).owning(&["h2"]);
        fx.into(&case, "demos");
        damage(case.dir.path());
        out.push(case);
    }
    out
}

/// The first episode file of the fixture dataset, from a case's folder.
const EP0: &str = "demos/data/chunk-000/episode_000000.parquet";

/// Rewrites an episode file with every observation `width` wide.
fn reshape(path: &Path, width: usize) {
    let d = una::dataset::store::read_parquet(path).unwrap();
    let ix = una::dataset::parquet_io::EpisodeIndices {
        episode_index: d.episode_index[0] as u64,
        first_index: d.index[0] as u64,
        task_index: d.task_index[0] as u64,
    };
    let frames: Vec<una::dataset::Frame> = d
        .frames
        .into_iter()
        .map(|mut f| {
            f.observation.resize(width, 0.5);
            f
        })
        .collect();
    std::fs::write(path, una::dataset::parquet_io::encode_parquet(&frames, ix, d.record.as_deref()).unwrap()).unwrap();
}

fn cut(path: &Path, part: usize) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..bytes.len() / part]).unwrap();
}

fn flip(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5a;
    }
    std::fs::write(path, bytes).unwrap();
}

/// Sets a field of the first line of the dataset's episode log.
fn edit_line(dir: &Path, at: &str, value: serde_json::Value) {
    let log = dir.join("demos/meta/episodes.jsonl");
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut v: serde_json::Value = serde_json::from_str(&lines[0]).unwrap();
    *v.pointer_mut(at).unwrap() = value;
    lines[0] = v.to_string();
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
}

/// Human models and checkpoints whose metadata asks for sizes that are 0,
/// huge or do not fit the task, and files that are not what they say.
fn model_cases(fx: &Fixtures) -> Vec<Case> {
    let mut out = Vec::new();
    let train_una = ["train", "--method", "una-sac", "--scenario", "t1-straight", "--human", "human", "--demos", "demos", "--steps", "20"];
    let model: [(&str, &str, serde_json::Value); 7] = [
        ("hidden 0", "/config/hidden", 0.into()),
        ("hidden 2^40", "/config/hidden", (1u64 << 40).into()),
        ("batch size 0", "/config/batch_size", 0.into()),
        ("obs_dim 0", "/obs_dim", 0.into()),
        ("obs_dim 23", "/obs_dim", 23.into()),
        ("act_dim 3", "/act_dim", 3.into()),
        ("a masked index past the observation", "/masked_indices", serde_json::json!([99])),
    ];
    for (what, at, value) in model {
        let case = Case::new(format!("human model: {what}"), &[&train_una[..], &["--out", "r"]].concat(), "human/meta.json").owning(&["r"]);
        fx.into(&case, "human");
        fx.into(&case, "demos");
        edit_json(&case.path("human/meta.json"), at, value);
        out.push(case);
    }
    let resume = ["train", "--resume", "--out", "run"];
    let checkpoint: [(&str, &str, serde_json::Value, &str); 6] = [
        ("hidden 0", "/config/sac/hidden", 0.into(), "hidden = 0"),
        ("batch size 0", "/config/sac/batch_size", 0.into(), "batch_size = 0"),
        ("hidden 2^40", "/config/sac/hidden", (1u64 << 40).into(), "more than this machine's"),
        ("replay capacity 2^40", "/config/sac/replay_capacity", (1u64 << 40).into(), "replay_capacity"),
        ("obs_dim 0", "/obs_dim", 0.into(), "obs_dim 0"),
        ("act_dim 0", "/act_dim", 0.into(), "act_dim 0"),
    ];
    for (what, at, value, needle) in checkpoint {
        let case = Case::new(format!("checkpoint: {what}"), &resume, needle);
        fx.into(&case, "run");
        edit_json(&case.path("run/checkpoint/meta.json"), at, value);
        out.push(case);
    }
    // A replay file whose header claims 2^40 transitions, or is cut short.
    let case = Case::new("checkpoint: replay.bin claims 2^40 transitions", &resume, "replay.bin");
    fx.into(&case, "run");
    let path = case.path("run/checkpoint/replay.bin");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[24..32].copy_from_slice(&(1u64 << 40).to_le_bytes());
    std::fs::write(&path, bytes).unwrap();
    out.push(case);
    let case = Case::new("checkpoint: replay.bin cut short", &resume, "replay.bin");
    fx.into(&case, "run");
    cut(&case.path("run/checkpoint/replay.bin"), 2);
    out.push(case);
    // Metadata that is a device or a FIFO: refused before it is read.
    let case =
        Case::new("human model: meta.json is /dev/zero", &[&train_una[..], &["--out", "r"]].concat(), "not a regular file").owning(&["r"]);
    fx.into(&case, "human");
    fx.into(&case, "demos");
    std::fs::remove_file(case.path("human/meta.json")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", case.path("human/meta.json")).unwrap();
    out.push(case);
    let case = Case::new("checkpoint: meta.json is a FIFO", &resume, "not a regular file");
    fx.into(&case, "run");
    std::fs::remove_file(case.path("run/checkpoint/meta.json")).unwrap();
    assert!(Command::new("mkfifo").arg(case.path("run/checkpoint/meta.json")).status().unwrap().success());
    out.push(case);
    out
}

/// Every number of a shipped config file made NaN, ±∞ or ±1e308 in turn,
/// line by line (of the traffic, the first car's only): a case each, with
/// the file saved as `bad.toml` in the case's folder and `prepare` adding
/// what the command needs beside it.
fn number_cases(kind: &str, shipped: &str, args: &[&str], owns: &[&'static str], prepare: &dyn Fn(&Case)) -> Vec<Case> {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(shipped)).unwrap();
    let mut out = Vec::new();
    let (mut section, mut traffic) = (String::new(), 0);
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            section = t.trim_matches(|c| c == '[' || c == ']').to_owned();
            traffic += usize::from(t == "[[traffic]]");
            continue;
        }
        let Some((key, rest)) = t.split_once(" = ") else { continue };
        let value = rest.split('#').next().unwrap_or("").trim();
        if value.parse::<f64>().is_err() || (section == "traffic" && traffic > 1) {
            continue;
        }
        for bad in ["nan", "inf", "-inf", "1e308", "-1e308"] {
            let field = if section.is_empty() { key.to_owned() } else { format!("{section}.{key}") };
            let case = Case::new(format!("{kind}: {field} = {bad}"), args, "bad.toml").owning(owns);
            let mut lines: Vec<&str> = text.lines().collect();
            let changed = format!("{key} = {bad}");
            lines[k] = &changed;
            std::fs::write(case.path("bad.toml"), lines.join("\n")).unwrap();
            prepare(&case);
            out.push(case);
        }
    }
    out
}

/// The config files a user writes (scenarios, their towns and vehicles,
/// drivers, wheel profiles, experiments), every number bad in turn, and
/// scenarios that are not files at all.
fn config_cases(fx: &Fixtures) -> Vec<Case> {
    let sim = ["sim", "--scenario", "bad.toml", "--driver", "steady", "--episodes", "1"];
    let shipped_scenario =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/t1-straight.toml")).unwrap();
    let scenario_using = |key: &'static str, shipped: String| {
        move |case: &Case| {
            let (from, to) = (format!("{key} = \"{}\"", if key == "town" { "town05" } else { "midsize" }), format!("{key} = \"bad.toml\""));
            assert!(shipped.contains(&from), "{from}");
            std::fs::write(case.path("sc.toml"), shipped.replacen(&from, &to, 1)).unwrap();
        }
    };
    let with_scenario = ["sim", "--scenario", "sc.toml", "--driver", "steady", "--episodes", "1"];
    let mut out = number_cases("scenario", "scenarios/t1-straight.toml", &sim, &["runs"], &|_| {});
    out.extend(number_cases("town", "towns/town05.toml", &with_scenario, &["runs"], &scenario_using("town", shipped_scenario.clone())));
    out.extend(number_cases("vehicle", "vehicles/midsize.toml", &with_scenario, &["runs"], &scenario_using("vehicle", shipped_scenario)));
    let persona = ["sim", "--scenario", "t1-straight", "--driver", "bad.toml", "--episodes", "1"];
    out.extend(number_cases("driver", "drivers/steady.toml", &persona, &["runs"], &|_| {}));
    let script = ["script", "--dataset", "demos", "--profile", "bad.toml", "--out", "s.csv"];
    out.extend(number_cases("wheel profile", "wheels/g29.toml", &script, &[], &|case| fx.into(case, "demos")));
    let experiment = ["experiment", "--config", "bad.toml", "--emit", "slurm", "--out", "x"];
    out.extend(number_cases("experiment", "experiments/paper.toml", &experiment, &["x"], &|_| {}));
    out.push(Case::new("scenario: /dev/zero", &["sim", "--scenario", "/dev/zero"], "not a regular file").owning(&["runs"]));
    let case = Case::new("scenario: a FIFO", &["sim", "--scenario", "fifo.toml"], "not a regular file").owning(&["runs"]);
    assert!(Command::new("mkfifo").arg(case.path("fifo.toml")).status().unwrap().success());
    out.push(case);
    let case = Case::new("scenario: a link to /dev/zero", &["sim", "--scenario", "zero.toml"], "not a regular file").owning(&["runs"]);
    std::os::unix::fs::symlink("/dev/zero", case.path("zero.toml")).unwrap();
    out.push(case);
    out
}

/// Outputs that are not regular files, and writes that fail.
fn output_cases() -> Vec<Case> {
    let sim = |trace: &str| ["sim", "--driver", "steady", "--episodes", "1", "--trace", trace, "--out", "s"].map(str::to_owned).to_vec();
    let mut out = Vec::new();
    let mut case = Case::new("output: --trace /dev/full", &[], "No space left on device").owning(&["s"]);
    case.args = sim("/dev/full");
    out.push(case);
    let mut case = Case::new("output: --trace a folder", &[], "not a regular file").owning(&["s"]);
    case.args = sim("folder.csv");
    std::fs::create_dir(case.path("folder.csv")).unwrap();
    out.push(case);
    let mut case = Case::new(
        "output: standard output is /dev/full",
        &["sim", "--driver", "steady", "--episodes", "1", "--out", "s"],
        "cannot write to standard output",
    )
    .owning(&["s"]);
    case.stdout = Some(PathBuf::from("/dev/full"));
    out.push(case);
    out
}

#[test]
fn every_hostile_input_is_a_one_line_error_that_changes_nothing_it_does_not_own() {
    let fx = Fixtures::make();
    let cases: Vec<Case> = dataset_cases(&fx).into_iter().chain(model_cases(&fx)).chain(config_cases(&fx)).chain(output_cases()).collect();
    let total = cases.len();
    let failures: Vec<String> = cases.into_iter().filter_map(Case::check).collect();
    assert!(failures.is_empty(), "{} of {total} cases failed:\n{}", failures.len(), failures.join("\n"));
    // The suite's size, as the README's Tests section counts it.
    assert_eq!(total, 622, "update the count in the README's Tests section");
}
