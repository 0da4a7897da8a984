//! The `una` binary: results, `--json`, `--help`, and clear one-line errors
//! (never a panic) on bad input.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;
use common::{una, una_command};

use std::path::Path;
use std::process::{Command, Output};

/// `una ARGS` in `cwd`, on the source tree's assets.
/// `una` with no file it writes allowed past `kib` KiB, as a full disk
/// would fail a write (SIGXFSZ ignored: the write returns an error).
fn una_with_file_limit(kib: u32, args: &[&str], cwd: &Path) -> Output {
    Command::new("bash")
        .args(["-c", &format!("ulimit -f {kib}; trap '' XFSZ; exec \"$0\" \"$@\""), env!("CARGO_BIN_EXE_una")])
        .args(args)
        .current_dir(cwd)
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
        .output()
        .expect("run bash")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A failure: non-zero exit, exactly one line on stderr starting `error:`, no panic.
fn assert_clean_error(o: &Output, needle: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "expected failure, got success: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("error:"), "{err}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
}

#[test]
fn sim_prints_a_table_and_writes_config_episodes_and_trace() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = una(
        &["sim", "--scenario", "t1-straight", "--driver", "steady,sporty", "--episodes", "2", "--seed", "3", "--trace", "trace.csv"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("t1-straight") && out.contains("sporty") && out.contains("success"), "{out}");
    let run = dir.path().join("runs/sim");
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).expect("config.json")).expect("json");
    assert_eq!(config["seed"], 3);
    assert_eq!(config["scenarios"][0]["name"], "t1-straight");
    assert!(config["scenarios"][0]["reward"]["lane_keeping"].is_number());
    let episodes = std::fs::read_to_string(run.join("episodes.csv")).expect("episodes.csv");
    assert_eq!(episodes.lines().count(), 1 + 4);
    let trace = std::fs::read_to_string(dir.path().join("trace.csv")).expect("trace");
    let header = trace.lines().next().expect("header");
    assert!(header.starts_with("scenario,driver,episode,seed,step") && header.contains("r_lane_departure"));
    let cols = header.split(',').count();
    assert!(trace.lines().skip(1).all(|l| l.split(',').count() == cols));
    assert!(trace.lines().count() > 100);
    // A write that fails (a file-size limit, as a full disk) leaves no cut
    // trace and no results that say the simulation ran.
    let kib = (trace.len() / 2048).max(1) as u32;
    let args = ["sim", "--scenario", "t1-straight", "--driver", "steady,sporty", "--episodes", "2", "--trace", "cut.csv", "--out", "cut"];
    assert_clean_error(&una_with_file_limit(kib, &args, dir.path()), "cannot write the trace");
    for left in ["cut.csv", "cut.csv.tmp", "cut/episodes.csv", "cut/summary.json"] {
        assert!(!dir.path().join(left).exists(), "{left}");
    }
}

#[test]
fn a_reader_that_closes_the_output_ends_the_command_quietly() {
    use std::io::BufRead as _;
    use std::os::unix::process::ExitStatusExt as _;
    // `una sim | head -1`: the table is longer than a pipe holds.
    let dir = tempfile::tempdir().expect("tempdir");
    let mut child = una_command(&["sim", "--episodes", "200", "--out", "o"], dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("una runs");
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().expect("stdout")).read_line(&mut first).expect("a line");
    assert!(first.starts_with("scenario"), "{first}");
    let o = child.wait_with_output().expect("una ends");
    assert_eq!(o.status.signal(), Some(13), "ended by SIGPIPE, as `head` expects: {:?} {}", o.status, stderr(&o));
    assert!(stderr(&o).is_empty(), "no panic, no message: {}", stderr(&o));
}

#[test]
fn sim_json_is_one_document_and_deterministic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = || {
        let o = una(&["sim", "--scenarios", "t2-curve", "--drivers", "novice", "--episodes", "2", "--json", "--out", "o"], dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stdout is one JSON document");
        v
    };
    let (a, b) = (run(), run());
    assert_eq!(a["episodes"], b["episodes"]);
    assert_eq!(a["episodes"].as_array().map(Vec::len), Some(2));
    assert!(a["summary"][0]["success_rate"].is_number());
    assert!(dir.path().join("o/summary.json").is_file());
}

#[test]
fn every_subcommand_has_help() {
    let dir = tempfile::tempdir().expect("tempdir");
    for args in [&["--help"][..], &["sim", "--help"], &["bench", "--help"], &["bench", "sim", "--help"]] {
        let o = una(args, dir.path());
        assert!(o.status.success(), "{args:?}");
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage"), "{args:?}");
    }
}

#[test]
fn unknown_scenario_or_driver_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    assert_clean_error(&una(&["sim", "--scenario", "t9-nowhere"], dir.path()), "unknown scenario 't9-nowhere'");
    assert_clean_error(&una(&["sim", "--driver", "steady,ghost"], dir.path()), "unknown driver 'ghost'");
    let o = una(&["sim", "--scenario", "t9-nowhere"], dir.path());
    assert!(stderr(&o).contains("t1-straight"), "the error lists the known scenarios");
}

#[test]
fn a_missing_file_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    assert_clean_error(&una(&["sim", "--scenario", "no/such/file.toml"], dir.path()), "no/such/file.toml: cannot read");
    assert_clean_error(&una(&["sim", "--assets", "/no/such/assets"], dir.path()), "assets folder not found");
}

#[test]
fn malformed_toml_names_the_file_line_and_column() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("broken.toml"), "name = \"x\"\ntask_index = 0\ntime_limit_s = [oops\n").expect("write");
    assert_clean_error(&una(&["sim", "--scenario", "broken.toml"], dir.path()), "broken.toml:3:");
    // Valid TOML, wrong schema: a misspelt key.
    let shipped = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/drivers/steady.toml")).expect("read");
    std::fs::write(dir.path().join("typo.toml"), shipped.replace("reaction_delay_s", "reaction_dealy_s")).expect("write");
    assert_clean_error(&una(&["sim", "--driver", "./typo.toml"], dir.path()), "unknown field `reaction_dealy_s`");
    // Parses, but a value is meaningless.
    std::fs::write(dir.path().join("neg.toml"), shipped.replace("preferred_speed_mps = 11.0", "preferred_speed_mps = -3.0"))
        .expect("write");
    assert_clean_error(&una(&["sim", "--driver", "./neg.toml"], dir.path()), "preferred_speed_mps must be a positive number");
}

#[test]
fn a_scenario_that_does_not_fit_its_town_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let shipped = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/t1-straight.toml")).expect("read");
    std::fs::write(dir.path().join("bad-road.toml"), shipped.replace("road = \"block-a\"", "road = \"block-z\"")).expect("write");
    assert_clean_error(&una(&["sim", "--scenario", "bad-road.toml"], dir.path()), "road 'block-z' is not in town 'town05'");
    std::fs::write(dir.path().join("bad-lane.toml"), shipped.replacen("lane = -1", "lane = -5", 1)).expect("write");
    assert_clean_error(&una(&["sim", "--scenario", "bad-lane.toml"], dir.path()), "lane -5 does not exist");
    // Numbers that parse but mean nothing: a negative jitter or speed, an
    // infinite IDM speed, a NaN reward weight.
    for (from, to, want) in [
        ("jitter_d_m = 0.3", "jitter_d_m = -0.3", "start.jitter_d_m = -0.3 must be a number at least 0"),
        ("desired_speed_mps = 10.0", "desired_speed_mps = inf", "idm.desired_speed_mps = inf must be a number at least 0"),
        ("speed_tolerance_mps = 4.0", "speed_tolerance_mps = nan", "reward.speed_tolerance_mps must be a finite number"),
        // Numbers past any physical bound: a jitter of 1e308, a rate that
        // would loop for ever.
        ("jitter_heading_deg = 3.0", "jitter_heading_deg = 1e308", "start.jitter_heading_deg = 1e308 is more than 180"),
        ("physics_hz = 100", "physics_hz = 4294967280", "rates.physics_hz = 4294967280 is more than 10000"),
    ] {
        assert!(shipped.contains(from), "{from}");
        std::fs::write(dir.path().join("bad-number.toml"), shipped.replacen(from, to, 1)).expect("write");
        assert_clean_error(&una(&["sim", "--scenario", "bad-number.toml"], dir.path()), want);
    }
    // A scenario or town that is not a regular file (a device that never
    // ends, a FIFO that never opens) is refused before it is read.
    assert_clean_error(&una(&["sim", "--scenario", "/dev/zero"], dir.path()), "not a regular file");
    let fifo = dir.path().join("fifo.toml");
    assert!(Command::new("mkfifo").arg(&fifo).status().expect("mkfifo").success());
    assert_clean_error(&una(&["sim", "--scenario", "fifo.toml"], dir.path()), "not a regular file");
    std::os::unix::fs::symlink("/dev/zero", dir.path().join("zero.toml")).expect("symlink");
    assert_clean_error(&una(&["sim", "--scenario", "zero.toml"], dir.path()), "not a regular file");
    // A pacing too fine to mean anything.
    let record = ["record", "--headless", "--drivers", "steady", "--episodes", "1", "--out", "d", "--speed", "1e-300"];
    assert_clean_error(&una(&record, dir.path()), "--speed 1e-300 must be in 0.01 … 1000");
}

#[test]
fn bad_numbers_and_unwritable_outputs_are_clear_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    assert_clean_error(&una(&["sim", "--episodes", "0"], dir.path()), "--episodes must be at least 1");
    std::fs::write(dir.path().join("file"), "").expect("write");
    assert_clean_error(&una(&["sim", "--episodes", "1", "--out", "file/sub"], dir.path()), "cannot create the output folder");
    let o = una(&["sim", "--seed", "minus-one"], dir.path());
    assert!(!o.status.success() && !stderr(&o).contains("panicked"));
    // The largest seed: episode k's seed + k wraps around instead of overflowing.
    let max = u64::MAX.to_string();
    for cmd in [&["sim", "--driver", "steady"][..], &["record", "--headless", "--drivers", "steady", "--out", "max-seed"][..]] {
        let o = una(&[cmd, &["--scenario", "t1-straight", "--episodes", "2", "--seed", &max]].concat(), dir.path());
        assert!(o.status.success(), "{cmd:?}: {}", stderr(&o));
    }
}

#[test]
fn bench_sim_runs_briefly_and_reports_json() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = una(&["bench", "sim", "--scenario", "t1-straight", "--steps", "2000", "--repeats", "1", "--json"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(v[0]["env_steps_per_s"].as_f64().is_some_and(|x| x > 0.0));
    assert!(v[0]["baseline_brute_force_steps_per_s"].as_f64().is_some_and(|x| x > 0.0));
    // Zero counts are refused, not measured as something else.
    for (args, want) in [
        (&["bench", "update", "--rounds", "0"][..], "--rounds must be at least 1"),
        (&["bench", "methods", "--rounds", "0"][..], "--rounds must be at least 1"),
        (&["bench", "sim", "--repeats", "0"][..], "--steps and --repeats must be at least 1"),
    ] {
        assert_clean_error(&una(args, dir.path()), want);
    }
}

#[test]
fn record_then_inspect_a_dataset() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = una(
        &[
            "record",
            "--headless",
            "--drivers",
            "steady,sporty",
            "--scenario",
            "t1-straight",
            "--episodes",
            "2",
            "--seed",
            "7",
            "--out",
            "demos",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.lines().filter(|l| l.starts_with("saved episode")).count(), 4, "{out}");
    let v = una(&["dataset", "validate", "demos", "--json"], dir.path());
    assert!(v.status.success(), "{}", stderr(&v));
    let report: serde_json::Value = serde_json::from_slice(&v.stdout).expect("json");
    assert_eq!(report["report"]["episodes"], 4);
    let s = una(&["dataset", "stats", "demos", "--json"], dir.path());
    let rows: serde_json::Value = serde_json::from_slice(&s.stdout).expect("json");
    assert_eq!(rows.as_array().map(Vec::len), Some(2));
    assert!(rows[0]["mean_speed_mps"].as_f64().is_some_and(|v| v > 5.0));
    assert_eq!(rows[0]["intervention_share"], 1.0);
    let i = una(&["dataset", "info", "demos"], dir.path());
    assert!(String::from_utf8_lossy(&i.stdout).contains("observation.state"));
    // Appending more with the same command continues the indices.
    let o = una(
        &["record", "--headless", "--drivers", "all", "--scenario", "t2-curve", "--episodes", "1", "--out", "demos", "--json"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(doc["saved"][0]["episode_index"], 4);
    assert_eq!(doc["saved"].as_array().map(Vec::len), Some(5));
    let log = std::fs::read_to_string(dir.path().join("demos/meta/recordings.jsonl")).expect("recording log");
    assert_eq!(log.lines().count(), 2, "each invocation logs its config");
}

#[test]
fn a_dataset_being_recorded_into_is_read_as_it_stands_by_info_and_stats() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = una(&["record", "--headless", "--drivers", "steady", "--scenario", "t1-straight", "--episodes", "2", "--out", "d"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    // The lock a recording holds (`una drive`, `una record`), held here.
    let held = una::dataset::store::try_lock_folder(&dir.path().join("d")).expect("lock").expect("free");
    for what in ["info", "stats"] {
        let o = una(&["dataset", what, "d", "--json"], dir.path());
        assert!(o.status.success(), "{what}: {}", stderr(&o));
        assert!(stderr(&o).contains("another process is recording into it"), "{what}: {}", stderr(&o));
        let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        let episodes = if what == "info" { doc["info"]["total_episodes"].clone() } else { doc[0]["episodes"].clone() };
        assert_eq!(episodes, 2, "{what}: {doc}");
    }
    // Validation, which must see the whole dataset, waits for the recording.
    assert_clean_error(&una(&["dataset", "validate", "d"], dir.path()), "in use by another process");
    drop(held);
    let o = una(&["dataset", "stats", "d"], dir.path());
    assert!(o.status.success() && !stderr(&o).contains("recording into it"), "{}", stderr(&o));
}

#[test]
fn info_and_stats_never_change_a_dataset_and_repair_rebuilds_a_lost_log() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = una(&["record", "--headless", "--drivers", "steady", "--scenario", "t1-straight", "--episodes", "2", "--out", "d"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let d = dir.path().join("d");
    let log = std::fs::read(d.join("meta/episodes.jsonl")).expect("log");
    std::fs::remove_file(d.join("meta/episodes.jsonl")).expect("remove");
    let before = common::file_bytes(&d);
    for what in ["info", "stats"] {
        let o = una(&["dataset", what, "d"], dir.path());
        assert!(o.status.success(), "{what}: {}", stderr(&o));
        assert!(stderr(&o).contains("2 episode file(s) are not in meta/episodes.jsonl (`una dataset repair"), "{what}: {}", stderr(&o));
        assert_eq!(common::file_bytes(&d), before, "{what} changed the dataset");
    }
    // A writer refuses with one line, and every episode file is still there.
    assert_clean_error(&una(&["dataset", "validate", "d"], dir.path()), "nothing was changed; `una dataset repair");
    assert_eq!(common::file_bytes(&d), before);
    let o = una(&["dataset", "repair", "d"], dir.path());
    assert!(
        o.status.success() && stdout(&o).contains("2 episodes indexed (0 from the old log, 2 from the files' own records)"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(d.join("meta/episodes.jsonl")).expect("log"), log);
    let o = una(&["dataset", "validate", "d"], dir.path());
    assert!(o.status.success() && stdout(&o).contains("ok: 2 episodes"), "{}", stderr(&o));
}

#[test]
fn on_a_read_only_file_system_info_stats_and_validate_read_what_is_committed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = una(&["record", "--headless", "--drivers", "steady", "--scenario", "t1-straight", "--episodes", "2", "--out", "d"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    // An episode a crash left in its journal, which nothing can recover here.
    std::fs::create_dir_all(dir.path().join("d/.journal")).expect("mkdir");
    std::fs::write(dir.path().join("d/.journal/episode_000002.journal"), b"UNAJRNL").expect("write");
    // The dataset mounted read-only, in a mount namespace of the command's own.
    let read_only = |args: &[&str]| {
        let script = r#"d="$1"; shift; mount --bind "$d" "$d" && mount -o remount,ro,bind "$d" && exec "$@""#;
        Command::new("unshare")
            .args(["-m", "bash", "-c", script, "ro", "d", env!("CARGO_BIN_EXE_una")])
            .args(args)
            .current_dir(dir.path())
            .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
            .output()
            .expect("run unshare")
    };
    for what in ["info", "stats"] {
        let o = read_only(&["dataset", what, "d"]);
        assert!(o.status.success(), "{what}: {}", stderr(&o));
        assert!(stderr(&o).contains("1 journal(s) a crash left wait to be recovered"), "{what}: {}", stderr(&o));
    }
    let o = read_only(&["dataset", "validate", "d"]);
    assert!(o.status.success() && stdout(&o).contains("ok: 2 episodes"), "{}{}", stdout(&o), stderr(&o));
    assert!(stderr(&o).contains("read-only: not recovered: 1 journal(s) of interrupted episodes"), "{}", stderr(&o));
    // Writable again, validate recovers first (the journal holds no episode).
    let o = una(&["dataset", "validate", "d"], dir.path());
    assert!(o.status.success() && !dir.path().join("d/.journal/episode_000002.journal").exists(), "{}", stderr(&o));
}

#[test]
fn dataset_errors_are_one_line_and_name_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    assert_clean_error(&una(&["dataset", "validate", "nowhere"], dir.path()), "nowhere: not a dataset");
    let o = una(&["record", "--headless", "--drivers", "steady", "--scenario", "t1-straight", "--episodes", "1", "--out", "d"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let file = dir.path().join("d/data/chunk-000/episode_000000.parquet");
    std::fs::write(&file, b"garbage").expect("write");
    assert_clean_error(&una(&["dataset", "validate", "d"], dir.path()), "episode_000000.parquet: corrupt");
    // `una dataset` takes the folder as --dataset too, as render, script
    // and replay name it.
    assert_clean_error(&una(&["dataset", "validate", "--dataset", "d"], dir.path()), "episode_000000.parquet: corrupt");
    let o = una(&["dataset", "info", "--dataset", "d", "--json"], dir.path());
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(info["info"]["total_episodes"], 1, "{}", stderr(&o));
    let o = una(&["dataset", "stats", "d", "--dataset", "d"], dir.path());
    assert!(!o.status.success() && stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    assert_clean_error(&una(&["record", "--drivers", "steady"], dir.path()), "pass --headless");
    // `una replay` takes the dataset as its argument or as --dataset, as
    // `una render` does (its episode is checked before any window opens).
    for args in [&["replay", "d", "--episode", "5"][..], &["replay", "--dataset", "d", "--episode", "5"]] {
        assert_clean_error(&una(args, dir.path()), "d: no episode 5 (the dataset has 1)");
    }
    let o = una(&["replay", "d", "--dataset", "d"], dir.path());
    assert!(!o.status.success() && stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
}

#[test]
fn train_writes_its_run_folder_refuses_to_overwrite_and_resumes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base =
        ["train", "--env", "pendulum", "--learning-starts", "200", "--eval-every", "0", "--eval-episodes", "1", "--out", "run", "--json"];
    let o = una(&[&base[..], &["--steps", "220"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(doc["final_eval"]["mean_return"].is_number());
    for f in
        ["config.json", "metrics.csv", "eval.csv", "metrics.jsonl", "checkpoint/meta.json", "checkpoint/actor.bpk", "checkpoint/replay.bin"]
    {
        assert!(dir.path().join("run").join(f).is_file(), "{f}");
    }
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/config.json")).expect("config")).expect("json");
    assert_eq!(config["sac"]["batch_size"], 256);
    assert_clean_error(&una(&[&base[..], &["--steps", "240"]].concat(), dir.path()), "pass --resume");
    // A config.json gone bad does not stop a resume, which writes it whole
    // again with the checkpoint's configuration and the new --steps.
    std::fs::write(dir.path().join("run/config.json"), "{").expect("write");
    let o = una(&[&base[..], &["--steps", "240", "--resume"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/config.json")).expect("config")).expect("json");
    assert_eq!((config["steps"].as_u64(), config["sac"]["batch_size"].as_u64()), (Some(240), Some(256)));
    // Nor does it stop an evaluation, which takes the checkpoint's.
    std::fs::write(dir.path().join("run/config.json"), "{").expect("write");
    let o = una(&["eval", "--run", "run", "--episodes", "1", "--noise", "none", "--json"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!((doc["env"].as_str(), doc["step"].as_u64()), (Some("pendulum"), Some(240)), "{doc}");
    // A resume takes what the command line leaves out from the run: the
    // folder alone finishes it at its own --steps; a setting named that
    // differs from the run's is refused.
    let o = una(&["train", "--resume", "--out", "run", "--json"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(doc["final_eval"]["step"].as_u64(), Some(240), "{doc}");
    assert_clean_error(
        &una(&["train", "--resume", "--out", "run", "--eval-every", "7"], dir.path()),
        "eval_every: 0 in the checkpoint, 7 here",
    );
    assert_clean_error(&una(&["train", "--resume"], dir.path()), "--resume continues the run in --out DIR");
    assert_clean_error(
        &una(&["train", "--env", "pendulum", "--steps", "1", "--eval-episodes", "0", "--out", "z"], dir.path()),
        "--eval-episodes must be at least 1",
    );
    assert_clean_error(
        &una(&["train", "--scenario", "t1-straight,t2-curve", "--steps", "1", "--out", "y"], dir.path()),
        "train takes one --scenario, not 2",
    );
    // An episode without updates (before learning starts) logs no losses,
    // and sac, which has no σ_h, none at any step (blank in the CSV, null
    // in the JSON lines), rather than zeros a plot would show.
    let o = una(
        &[
            "train",
            "--env",
            "pendulum",
            "--learning-starts",
            "300",
            "--steps",
            "420",
            "--eval-every",
            "0",
            "--eval-episodes",
            "1",
            "--out",
            "warm",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("warm/metrics.csv")).expect("metrics");
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let col = |name: &str| rows[0].iter().position(|h| *h == name).expect(name);
    let (loss, alpha, sigma) = (col("critic_loss"), col("alpha"), col("sigma_h"));
    assert_eq!(rows.len(), 3, "two episodes: {csv}");
    assert_eq!((rows[1][loss], rows[1][alpha], rows[1][sigma]), ("", "", ""), "{csv}");
    assert!(rows[2][loss].parse::<f64>().is_ok_and(f64::is_finite) && rows[2][sigma].is_empty(), "{csv}");
    let first: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(dir.path().join("warm/metrics.jsonl")).expect("jsonl").lines().next().expect("a line"),
    )
    .expect("json");
    assert!(first["record"]["updates"]["critic_loss"].is_null() && first["record"]["sigma_h"].is_null(), "{first}");
    assert_clean_error(&una(&["train", "--env", "pendulum", "--device", "tpu", "--steps", "1"], dir.path()), "unknown device 'tpu'");
    assert_clean_error(&una(&["train", "--scenario", "nowhere", "--steps", "1", "--out", "x"], dir.path()), "unknown scenario");
}

#[test]
fn a_resume_that_cannot_write_leaves_the_runs_metrics_as_they_were() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = ["train", "--env", "pendulum", "--learning-starts", "200", "--eval-every", "0", "--eval-episodes", "1", "--out", "run"];
    let o = una(&[&base[..], &["--steps", "1000"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |name: &str| std::fs::read_to_string(dir.path().join("run").join(name)).expect(name);
    let (csv, jsonl) = (read("metrics.csv"), read("metrics.jsonl"));
    assert!(read("config.json").len() < 2048 && jsonl.len() > 2048, "the limit falls between config.json and metrics.jsonl");
    // A resume rewrites each metrics file with the rows up to its
    // checkpoint; a write that fails there (a 2 KiB file-size limit, as a
    // full disk) must not cut the history the run already has.
    let o = una_with_file_limit(2, &[&base[..], &["--steps", "1200", "--resume"]].concat(), dir.path());
    assert_clean_error(&o, "metrics.jsonl");
    assert!(read("metrics.csv") == csv && read("metrics.jsonl") == jsonl, "the metrics changed");
    let left: Vec<_> = std::fs::read_dir(dir.path().join("run")).expect("read").filter_map(Result::ok).map(|e| e.file_name()).collect();
    assert!(!left.iter().any(|n| n.to_string_lossy().ends_with(".tmp")), "{left:?}");
    // Without the limit the same resume goes on from the whole history.
    let o = una(&[&base[..], &["--steps", "1200", "--resume"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(read("metrics.csv").lines().count(), csv.lines().count() + 1, "one more episode of 200 steps");
}

#[test]
fn every_command_refuses_an_out_folder_holding_what_it_did_not_write() {
    let dir = tempfile::tempdir().expect("tempdir");
    // What a user keeps in a folder: a dataset of their own recordings.
    let theirs = dir.path().join("study");
    std::fs::create_dir_all(theirs.join("demos/meta")).expect("mkdir");
    std::fs::write(theirs.join("demos/meta/info.json"), "{}").expect("write");
    std::fs::write(theirs.join("notes.txt"), "five drivers, 2026-12-20").expect("write");
    let listing = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(d).expect("read").filter_map(Result::ok).map(|e| e.file_name().to_string_lossy().into()).collect();
        v.sort();
        v
    };
    let run = dir.path().join("run");
    let train = ["train", "--env", "pendulum", "--learning-starts", "200", "--eval-every", "0", "--eval-episodes", "1"];
    let o = una(&[&train[..], &["--steps", "220", "--out", "run"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let cases: [&[&str]; 8] = [
        // The pipeline starts over a recording it finds unfinished: here it
        // took the user's demos/ for one and deleted it.
        &["pipeline", "--out", "study"],
        &["experiment", "--out", "study"],
        // The benchmarks clear their scratch folder whole.
        &["bench", "input", "--seconds", "0.1", "--out", "study"],
        &["bench", "record", "--frames", "10", "--out", "study"],
        &["train", "--env", "pendulum", "--steps", "10", "--out", "study"],
        &["sim", "--episodes", "1", "--out", "study"],
        &["eval", "--run", "run", "--episodes", "1", "--out", "study"],
        // A run is another command's folder too.
        &["sim", "--episodes", "1", "--out", "run"],
    ];
    for args in cases {
        let at = if args.contains(&"run") && args[0] == "sim" { &run } else { &theirs };
        let before = listing(at);
        let o = una(args, dir.path());
        assert_clean_error(&o, "which is not");
        assert!(stderr(&o).contains("pass --out a new or empty folder"), "{args:?}: {}", stderr(&o));
        assert_eq!(listing(at), before, "{args:?} changed the folder");
    }
    assert_eq!(std::fs::read_to_string(theirs.join("demos/meta/info.json")).expect("kept"), "{}");
    // A run left with only its older checkpoint (a save cut short between
    // its two renames) is still a run: a new one is refused.
    std::fs::rename(run.join("checkpoint"), run.join("checkpoint.old")).expect("rename");
    assert_clean_error(&una(&["train", "--env", "pendulum", "--steps", "10", "--out", "run"], dir.path()), "a run is already there");
    // A command's own earlier results, and an empty folder, are taken.
    std::fs::create_dir_all(dir.path().join("empty")).expect("mkdir");
    for out in ["empty", "empty"] {
        let o = una(&["sim", "--episodes", "1", "--out", out], dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
    }
}

#[test]
fn eval_and_sim_hold_their_out_folder_while_they_compute() {
    let dir = tempfile::tempdir().expect("tempdir");
    let train = ["train", "--env", "pendulum", "--learning-starts", "200", "--eval-every", "0", "--eval-episodes", "1"];
    let o = una(&[&train[..], &["--steps", "220", "--out", "run"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let eval = ["eval", "--run", "run", "--episodes", "1", "--noise", "none", "--out", "ev"];
    let o = una(&eval, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read(dir.path().join("ev/eval.json")).expect("eval.json");
    // While another evaluation holds the folder (here this test, by its
    // lock), a second is refused at its start and leaves the first's files.
    let held = una::dataset::store::try_lock_folder(&dir.path().join("ev")).expect("lock").expect("free");
    assert_clean_error(&una(&[&eval[..], &["--seed", "7"]].concat(), dir.path()), "another `una eval` is running in this folder");
    assert_eq!(std::fs::read(dir.path().join("ev/eval.json")).expect("eval.json"), table);
    drop(held);
    // Its own earlier results (and the lock) are taken: the evaluation is redone.
    let o = una(&[&eval[..], &["--seed", "7"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(std::fs::read(dir.path().join("ev/eval.json")).expect("eval.json"), table);
    std::fs::create_dir_all(dir.path().join("sims")).expect("mkdir");
    let held = una::dataset::store::try_lock_folder(&dir.path().join("sims")).expect("lock").expect("free");
    assert_clean_error(&una(&["sim", "--episodes", "1", "--out", "sims"], dir.path()), "another `una sim` is running in this folder");
    drop(held);
    // An evaluation that fails before writing anything (a run folder without
    // its checkpoint) leaves no folder behind.
    std::fs::create_dir_all(dir.path().join("gone")).expect("mkdir");
    std::fs::copy(dir.path().join("run/config.json"), dir.path().join("gone/config.json")).expect("copy");
    assert_clean_error(&una(&["eval", "--run", "gone", "--episodes", "1", "--out", "fresh"], dir.path()), "no checkpoint here");
    assert!(!dir.path().join("fresh").exists(), "a failed evaluation left its folder");
}

#[test]
fn fit_human_on_the_shipped_sample_saves_a_model_with_per_driver_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    // Work on a copy: opening a dataset takes its lock.
    let copy = dir.path().join("demos");
    std::fs::create_dir_all(copy.join("meta")).expect("mkdir");
    for sub in ["meta", "data/chunk-000"] {
        std::fs::create_dir_all(copy.join(sub)).expect("mkdir");
        for e in std::fs::read_dir(sample.join(sub)).expect("read") {
            let e = e.expect("entry");
            std::fs::copy(e.path(), copy.join(sub).join(e.file_name())).expect("copy");
        }
    }
    let o = una(&["fit-human", "--demos", "demos", "--max-epochs", "3", "--out", "human", "--json"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(doc["meta"]["validation_loss_per_driver"].as_object().map(serde_json::Map::len), Some(5));
    assert!(dir.path().join("human/model.bpk").is_file() && dir.path().join("human/meta.json").is_file());
    // While another fit holds the folder (here this test, by its lock), a
    // second is refused and leaves the model as it was.
    let model = std::fs::read(dir.path().join("human/model.bpk")).expect("model");
    let held = una::dataset::store::try_lock_folder(&dir.path().join("human")).expect("lock").expect("free");
    assert_clean_error(
        &una(&["fit-human", "--demos", "demos", "--max-epochs", "1", "--seed", "2", "--out", "human"], dir.path()),
        "another `una fit-human` is running in this folder",
    );
    assert_eq!(std::fs::read(dir.path().join("human/model.bpk")).expect("model"), model);
    drop(held);
    assert_clean_error(&una(&["fit-human", "--demos", "nowhere"], dir.path()), "not a dataset");
    assert_clean_error(
        &una(&["fit-human", "--demos", "demos", "--drivers", "steady,ghost", "--out", "h2"], dir.path()),
        "no episode of driver 'ghost' (its drivers: cautious, distracted, novice, sporty, steady)",
    );
    // An output that cannot be written fails before the fit (no epoch printed).
    std::fs::write(dir.path().join("file"), "").expect("write");
    let o = una(&["fit-human", "--demos", "demos", "--max-epochs", "3", "--out", "file/sub"], dir.path());
    assert_clean_error(&o, "file/sub: cannot create the output folder");
    // No epochs would save the unfitted model as if it were fitted.
    assert_clean_error(
        &una(&["fit-human", "--demos", "demos", "--max-epochs", "0", "--out", "h0"], dir.path()),
        "--max-epochs must be at least 1",
    );
    assert!(!dir.path().join("h0").exists(), "nothing is saved");

    // Eq. 46's reference policy: a SAC run's actor (one Gaussian on the
    // observation) or another human model; a mixture actor, a run on another
    // observation layout and a missing folder are refused.
    let short = ["--steps", "150", "--learning-starts", "100", "--eval-every", "0", "--eval-episodes", "1"];
    for (method, out) in [("sac", "sac-run"), ("una-sac", "una-run")] {
        let mut args = vec!["train", "--method", method, "--scenario", "t1-straight", "--out", out];
        args.extend(short);
        if method == "una-sac" {
            args.extend(["--human", "human"]);
        }
        let o = una(&args, dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let mut pendulum = vec!["train", "--env", "pendulum", "--out", "pendulum-run"];
    pendulum.extend(short);
    assert!(una(&pendulum, dir.path()).status.success());
    for init in ["sac-run", "human"] {
        let o = una(&["fit-human", "--demos", "demos", "--max-epochs", "1", "--init", init, "--out", "h3", "--json"], dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
        let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        assert_eq!(doc["meta"]["reference"], init);
    }
    // Over a human model (h3, twice above), but not among other files.
    for other in ["sac-run", "sac-run/checkpoint", "demos"] {
        let o = una(&["fit-human", "--demos", "demos", "--max-epochs", "1", "--out", other], dir.path());
        assert_clean_error(&o, "neither a human model nor an empty folder");
    }
    assert!(!dir.path().join("sac-run/model.bpk").exists() && !dir.path().join("demos/meta.json").exists());
    // What a save cut short left (the weights, no meta.json yet) is fitted over.
    std::fs::create_dir_all(dir.path().join("cut")).expect("mkdir");
    std::fs::write(dir.path().join("cut/model.bpk"), "half").expect("write");
    let o = una(&["fit-human", "--demos", "demos", "--max-epochs", "1", "--out", "cut"], dir.path());
    assert!(o.status.success() && dir.path().join("cut/meta.json").is_file(), "{}", stderr(&o));
    let fit = |init: &str| una(&["fit-human", "--demos", "demos", "--max-epochs", "1", "--init", init, "--out", "h4"], dir.path());
    assert_clean_error(&fit("una-run"), "mixture");
    assert_clean_error(&fit("pendulum-run"), "observation layout");
    assert_clean_error(&fit("nowhere"), "neither a human model");
    assert!(!dir.path().join("h4").exists(), "a bad --init makes no model folder");
}

#[test]
fn una_sac_trains_with_corrections_and_evaluates_with_the_reference_rows() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let sample = sample.to_str().expect("utf-8 path");
    let o = una(&["fit-human", "--demos", sample, "--max-epochs", "3", "--out", "human"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let train = [
        "train",
        "--method",
        "una-sac",
        "--scenario",
        "t1-straight",
        "--human",
        "human",
        "--demos",
        sample,
        "--corrections",
        "scripted:steady",
        "--steps",
        "260",
        "--learning-starts",
        "200",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "--out",
        "una",
    ];
    let o = una(&train, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "config.json",
        "metrics.csv",
        "human/model.bpk",
        "corrections/meta/info.json",
        "checkpoint/human/model.bpk",
        "checkpoint/variance.bpk",
    ] {
        assert!(dir.path().join("una").join(f).is_file(), "{f}");
    }
    evaluates_with_the_reference_rows(dir.path());
    a_moved_study_finds_its_human_model(dir.path());
    bad_training_and_evaluation_input_is_refused(dir.path(), &train);
}

/// `una eval` of the una-sac run in `dir/una`: its rows, files and a write cut short.
fn evaluates_with_the_reference_rows(dir: &Path) {
    let o = una(&["eval", "--run", "una", "--episodes", "2", "--noise", "none,hn", "--json"], dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let rows: Vec<(String, String)> = doc["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| (r["row"].as_str().unwrap_or("").to_owned(), r["noise"].as_str().unwrap_or("").to_owned()))
        .collect();
    let want: Vec<(String, String)> =
        ["none", "hn"].iter().flat_map(|n| ["una-sac", "human-only", "ai-only"].map(|r| (r.to_owned(), (*n).to_owned()))).collect();
    assert_eq!(rows, want);
    assert!(doc["rows"][0]["success_rate"].is_number() && doc["rows"][0]["sigma_h"].is_number());
    // Who held authority: the human's weight in una-sac's executed mean, a share.
    let weight = doc["rows"][0]["human_weight"].as_f64().expect("human weight of the una-sac row");
    assert!(weight > 0.0 && weight < 1.0, "{weight}");
    assert!(doc["rows"][1]["human_weight"].is_null(), "the human-only row blends nothing");
    for f in ["eval.json", "eval.md", "steps.csv", "episodes.csv"] {
        assert!(dir.join("una/eval").join(f).is_file(), "{f}");
    }
    let steps = std::fs::read_to_string(dir.join("una/eval/steps.csv")).expect("steps.csv");
    assert!(steps.starts_with("row,noise,episode,step,v_ai,v_h,sigma_h,s_human,s_ai,human_weight,x_m,y_m") && steps.lines().count() > 10);
    assert!(steps.lines().any(|l| l.starts_with("una-sac,hn,")), "noise settings by their file names");
    // σ_k one column per component (una-sac's three), no list in a cell.
    let header = steps.lines().next().unwrap_or("");
    assert!(header.contains(",sigma_k_0,sigma_k_1,sigma_k_2,trust_delta,") && !steps.contains(';'), "{header}");
    let episodes = std::fs::read_to_string(dir.join("una/eval/episodes.csv")).expect("episodes.csv");
    assert!(episodes.starts_with("row,noise,episode,return,success,distance_m,steps,smoothness"));
    // One line per episode: 3 rows × 2 noise settings × the episodes asked for.
    let per_row = doc["rows"][0]["episodes"].as_u64().unwrap() as usize;
    assert_eq!(episodes.lines().count(), 1 + 6 * per_row);
    // A write that fails leaves no file written in part, and no eval.json
    // to say the evaluation is done.
    assert_clean_error(&una_with_file_limit(20, &["eval", "--run", "una", "--episodes", "2", "--out", "cut"], dir), "File too large");
    let left: Vec<_> =
        std::fs::read_dir(dir.join("cut")).map(|d| d.filter_map(Result::ok).map(|e| e.file_name()).collect()).unwrap_or_default();
    assert!(left.is_empty(), "{left:?}");
}

/// The run and its human model moved into a study folder, or the run copied
/// away from it: evaluation and resume find the model or ask for it.
fn a_moved_study_finds_its_human_model(dir: &Path) {
    // The run's --human was named relative to where it trained. Its
    // checkpoint also places it beside the run folder: a study folder moved
    // whole, or opened from another folder, still finds it.
    let study = dir.join("study");
    std::fs::create_dir_all(&study).expect("mkdir");
    for f in ["una", "human"] {
        std::fs::rename(dir.join(f), study.join(f)).expect("move into the study folder");
    }
    let o = una(&["eval", "--run", "study/una", "--episodes", "1", "--noise", "none", "--out", "moved", "--json"], dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let used = Path::new(doc["human"].as_str().expect("the human evaluated with"));
    assert_eq!(used.canonicalize().ok(), study.join("human").canonicalize().ok(), "the run's own human model");
    let run = study.join("una");
    let run = run.to_str().expect("utf-8 path");
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("mkdir");
    // A run folder copied away from its human model: found neither beside
    // it nor as named, the errors say to name it; named, the resume goes on.
    let alone = elsewhere.join("alone");
    let copied = std::process::Command::new("cp").arg("-r").arg(study.join("una")).arg(&alone).status().expect("cp");
    assert!(copied.success());
    let alone = alone.to_str().expect("utf-8 path");
    assert_clean_error(&una(&["eval", "--run", alone, "--episodes", "1", "--out", "e"], &elsewhere), "pass --human MODEL_DIR");
    assert_clean_error(&una(&["train", "--resume", "--out", alone, "--steps", "300"], &elsewhere), "the run's --human");
    let human = study.join("human");
    let o = una(&["train", "--resume", "--out", alone, "--steps", "300", "--human", human.to_str().expect("utf-8")], &elsewhere);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = una(&["train", "--resume", "--out", run, "--steps", "280"], &elsewhere);
    assert!(o.status.success(), "a resume from another folder finds the run's human model: {}", stderr(&o));
    for f in ["una", "human"] {
        std::fs::rename(study.join(f), dir.join(f)).expect("move back");
    }
}

/// Bad training and evaluation input next to the run in `dir/una`; `train`
/// is the command that trained it.
fn bad_training_and_evaluation_input_is_refused(dir: &Path, train: &[&str]) {
    assert_clean_error(
        &una(&["train", "--method", "una-sac", "--scenario", "t1-straight", "--steps", "10", "--out", "x"], dir),
        "needs --human",
    );
    let bad = [
        "train",
        "--method",
        "ula-sac",
        "--scenario",
        "t1-straight",
        "--human",
        "human",
        "--corrections",
        "wheel",
        "--steps",
        "10",
        "--out",
        "y",
    ];
    assert_clean_error(&una(&bad, dir), "expected scripted:<persona>");
    // A --demos that is not a dataset leaves no corrections dataset behind
    // to refuse the corrected command.
    let mut typo = train.to_vec();
    let at = typo.iter().position(|a| *a == "--demos").expect("--demos") + 1;
    typo[at] = "demoz";
    *typo.last_mut().expect("--out's value") = "typo";
    assert_clean_error(&una(&typo, dir), "demoz: not a dataset");
    assert!(!dir.join("typo/corrections").exists(), "a corrections dataset was left");
    assert_clean_error(&una(&["eval", "--run", "nowhere"], dir), "is this a run folder");
    assert_clean_error(&una(&["eval", "--run", "una", "--noise", "loud"], dir), "unknown noise setting");
    assert_clean_error(&una(&["eval", "--run", "una", "--noise", "hn,none,HN"], dir), "--noise names the HN setting twice");
    for std in ["nan", "-0.1", "inf"] {
        let arg = format!("--noise-std={std}");
        assert_clean_error(&una(&["eval", "--run", "una", &arg], dir), "--noise-std must be a number at least 0");
    }
    assert_clean_error(
        &una(&["train", "--method", "una-sac", "--scenario", "t1-straight", "--human", "nowhere", "--steps", "10", "--out", "z"], dir),
        "nowhere: no such human model folder",
    );
    // A folder that is not a human model (here: a run folder) says so.
    assert_clean_error(&una(&["eval", "--run", "una", "--human", "una", "--episodes", "1"], dir), "una: not a human model");
    // sac trains without a human, but the one it names is its evaluation's.
    assert_clean_error(
        &una(&["train", "--method", "sac", "--scenario", "t1-straight", "--human", "nowhere", "--steps", "10", "--out", "w"], dir),
        "nowhere: no such human model folder",
    );
    assert!(!dir.join("w").exists(), "a run folder was left behind");
}

/// The binary re-executes itself once with glibc's malloc settings for
/// training (see `src/main.rs`); a `GLIBC_TUNABLES` of the user's own stays.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn the_binary_runs_with_its_malloc_settings_unless_the_user_has_their_own() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (own, expect) in
        [(None, "glibc.malloc.mmap_threshold=33554432"), (Some("glibc.malloc.top_pad=1048576"), "glibc.malloc.top_pad=1048576")]
    {
        // A real-time recording runs long enough to be looked at.
        let mut c = Command::new(env!("CARGO_BIN_EXE_una"));
        c.args([
            "record",
            "--headless",
            "--scenario",
            "t1-straight",
            "--driver",
            "steady",
            "--episodes",
            "1",
            "--speed",
            "1",
            "--out",
            "rec",
        ]);
        c.current_dir(dir.path()).env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"));
        match own {
            Some(v) => c.env("GLIBC_TUNABLES", v),
            None => c.env_remove("GLIBC_TUNABLES"),
        };
        let mut child = c.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().expect("spawn una");
        let environ = format!("/proc/{}/environ", child.id());
        let mut seen = None;
        for _ in 0..100 {
            std::thread::sleep(std::time::Duration::from_millis(50));
            let env = std::fs::read(&environ).unwrap_or_default();
            let vars: Vec<String> = env.split(|b| *b == 0).map(|v| String::from_utf8_lossy(v).into_owned()).collect();
            // glibc may cut the value at its first separator once parsed.
            if let Some(v) = vars.iter().find_map(|v| v.strip_prefix("GLIBC_TUNABLES=")) {
                seen = Some(v.to_owned());
                break;
            }
        }
        let _ = child.kill();
        let _ = child.wait();
        let seen = seen.expect("the running una has GLIBC_TUNABLES");
        assert!(seen.starts_with(expect), "GLIBC_TUNABLES={seen}, expected {expect}…");
    }
}

#[test]
fn ctrl_c_while_training_writes_a_checkpoint_to_resume_from() {
    let dir = tempfile::tempdir().expect("tempdir");
    let args = [
        "train",
        "--env",
        "pendulum",
        "--learning-starts",
        "100",
        "--hidden",
        "32",
        "--batch-size",
        "32",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "--checkpoint-every",
        "0",
        "--out",
        "run",
    ];
    let child = Command::new(env!("CARGO_BIN_EXE_una"))
        .args(args)
        .args(["--steps", "1000000"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn una");
    // Once an episode with updates is logged (no periodic checkpoint: 0
    // means at the end only), as Ctrl-C would.
    let metrics = dir.path().join("run/metrics.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |t| t.lines().count()) < 3 {
        assert!(t0.elapsed().as_secs() < 120, "no episode logged");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(!dir.path().join("run/checkpoint").exists(), "no checkpoint before the signal");
    assert!(Command::new("kill").args(["-s", "INT", &child.id().to_string()]).status().expect("kill").success());
    let o = child.wait_with_output().expect("wait");
    assert_clean_error(&o, "; continue it with: una train --resume --out run");
    let err = stderr(&o);
    let step: u64 = err.split("interrupted at step ").nth(1).and_then(|r| r.split(':').next()).and_then(|n| n.parse().ok()).expect(&err);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/checkpoint/meta.json")).expect("meta")).expect("json");
    assert_eq!(meta["step"].as_u64(), Some(step), "the checkpoint is at the step the message names");
    assert!(step >= 400, "two episodes were done: {step}");
    // `--resume` with the folder alone: the rest is the run's.
    let more = (step + 20).to_string();
    let o = una(&["train", "--resume", "--out", "run", "--steps", &more], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/config.json")).expect("config")).expect("json");
    assert_eq!((&config["env"], &config["steps"]), (&serde_json::json!("pendulum"), &serde_json::json!(step + 20)));
    let sac = &config["sac"];
    assert_eq!((&sac["hidden"], &sac["batch_size"], &sac["learning_starts"]), (&32.into(), &32.into(), &100.into()), "{config}");
}

#[test]
fn a_resume_on_demonstrations_changed_since_the_run_started_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let record = ["record", "--headless", "--driver", "steady", "--scenario", "t1-straight", "--episodes", "1", "--out", "d"];
    let o = una(&record, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = una(&["fit-human", "--demos", "d", "--max-epochs", "3", "--out", "human"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let train = [
        "train",
        "--method",
        "una-sac",
        "--scenario",
        "t1-straight",
        "--human",
        "human",
        "--demos",
        "d",
        "--corrections",
        "scripted:steady",
        "--learning-starts",
        "20",
        "--hidden",
        "16",
        "--batch-size",
        "16",
        "--out",
        "run",
    ];
    let o = una(&[&train[..], &["--steps", "40"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let config = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run/config.json")).expect("config")).expect("json")
    };
    assert_eq!(config()["demos_version"]["episodes"], 1, "{}", config());
    // The same demonstrations: the resume goes on.
    let o = una(&["train", "--resume", "--out", "run", "--steps", "50"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    // One more recorded into them: refused, the run left at its step.
    let o = una(&record, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = una(&["train", "--resume", "--out", "run", "--steps", "60"], dir.path());
    assert_clean_error(&o, "the demonstrations changed since this run started (then 1 episodes");
    assert!(stderr(&o).contains("now 2 episodes"), "{}", stderr(&o));
    assert_eq!(config()["steps"], 50);
}

#[test]
fn outputs_that_are_not_regular_files_are_never_replaced_and_failed_prints_are_one_line() {
    use std::os::unix::fs::FileTypeExt as _;
    let dir = tempfile::tempdir().expect("tempdir");
    let sim = |trace: &str| una(&["sim", "--driver", "steady", "--episodes", "1", "--trace", trace, "--out", "s"], dir.path());
    // A device is written in place, never renamed over: /dev/full says so.
    let o = sim("/dev/full");
    assert_clean_error(&o, "No space left on device");
    assert!(std::fs::metadata("/dev/full").expect("/dev/full").file_type().is_char_device(), "still a device");
    std::fs::remove_dir_all(dir.path().join("s")).ok();
    let o = sim("/dev/null");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::metadata("/dev/null").expect("/dev/null").file_type().is_char_device());
    // A symbolic link: the file it names is written, the link stays.
    std::os::unix::fs::symlink("real.csv", dir.path().join("link.csv")).expect("symlink");
    std::fs::remove_dir_all(dir.path().join("s")).ok();
    let o = sim("link.csv");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(dir.path().join("link.csv")).expect("link").file_type().is_symlink());
    assert!(std::fs::read_to_string(dir.path().join("real.csv")).expect("real.csv").starts_with("scenario,"));
    // A FIFO is written in place, for the reader at its other end.
    let fifo = dir.path().join("trace.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().expect("mkfifo").success());
    // (The reader writes to a file: a pipe back to this test would fill
    // and stop it reading.)
    let got = std::fs::File::create(dir.path().join("got.csv")).expect("create");
    let mut reader = Command::new("cat").arg(&fifo).stdout(got).spawn().expect("cat");
    std::fs::remove_dir_all(dir.path().join("s")).ok();
    let o = sim("trace.fifo");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(reader.wait().expect("cat ends").success());
    let read = std::fs::read_to_string(dir.path().join("got.csv")).expect("got.csv");
    assert!(read.starts_with("scenario,") && read.lines().count() > 100, "the reader got the trace");
    assert!(std::fs::metadata(&fifo).expect("fifo").file_type().is_fifo(), "still a FIFO");
    // A folder is refused.
    std::fs::create_dir(dir.path().join("folder.csv")).expect("mkdir");
    std::fs::remove_dir_all(dir.path().join("s")).ok();
    assert_clean_error(&sim("folder.csv"), "not a regular file");
    // Standard output that cannot be written: one line, exit 1, no panic.
    let full = std::fs::File::options().write(true).open("/dev/full").expect("/dev/full");
    std::fs::remove_dir_all(dir.path().join("s")).ok();
    let o = una_command(&["sim", "--driver", "steady", "--episodes", "1", "--out", "s"], dir.path()).stdout(full).output().expect("run");
    assert_clean_error(&o, "cannot write to standard output: No space left on device");
    assert_eq!(o.status.code(), Some(1));
    // A write past the file-size limit: the same one line, not a SIGXFSZ kill.
    std::fs::remove_dir_all(dir.path().join("s")).ok();
    let o = Command::new("bash")
        .args(["-c", "ulimit -f 8; exec \"$0\" \"$@\"", env!("CARGO_BIN_EXE_una")])
        .args(["sim", "--driver", "steady", "--episodes", "3", "--trace", "big.csv", "--out", "s"])
        .current_dir(dir.path())
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
        .output()
        .expect("run bash");
    assert_clean_error(&o, "File too large");
}

#[test]
fn a_resume_whose_corrections_are_gone_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Its human model, fitted into dir/human.
    common::tiny_una_run(dir.path());
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let train = |steps: &str| {
        let args = ["train", "--method", "una-sac", "--scenario", "t1-straight", "--human", "human", "--demos"];
        let rest = ["--corrections", "scripted:steady", "--learning-starts", "20", "--hidden", "16", "--batch-size", "16"];
        let mut all: Vec<&str> = args.to_vec();
        all.push(sample.to_str().expect("utf-8"));
        all.extend(rest);
        all.extend(["--steps", steps, "--out", "corrected"]);
        una(&all, dir.path())
    };
    let o = train("800");
    assert!(o.status.success(), "{}", stderr(&o));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("corrected/checkpoint/meta.json")).expect("meta")).expect("json");
    let kept = meta["correction_episodes"].as_u64().expect("correction_episodes");
    assert!(kept >= 1, "the run recorded corrections: episode {}", meta["episode"]);
    // Removed (or emptied) since: the human model's updates would train on
    // without them, so the resume is refused, and the run left as it was.
    let corrections = dir.path().join("corrected/corrections");
    std::fs::remove_dir_all(&corrections).expect("remove");
    let before = common::file_bytes(&dir.path().join("corrected"));
    let o = una(&["train", "--resume", "--out", "corrected", "--steps", "900"], dir.path());
    assert_clean_error(&o, &format!("the checkpoint was written after {kept} correction episode(s), and they are gone"));
    assert_eq!(common::file_bytes(&dir.path().join("corrected")), before);
    assert!(!corrections.exists(), "no empty dataset is made in their place");
}

#[test]
fn a_write_that_fails_stops_the_recording_saying_what_is_safe_and_the_next_open_recovers_the_rest() {
    let dir = tempfile::tempdir().expect("tempdir");
    // A file-size limit of 200 KiB fails a write as a full disk would: the
    // stats log outgrows it after some dozens of episodes (each episode's
    // own files stay under it). SIGXFSZ is ignored, so the write returns
    // an error instead of killing the process.
    let args = ["record", "--headless", "--driver", "steady", "--scenario", "t1-straight", "--episodes", "200", "--out", "demos"];
    let o = una_with_file_limit(200, &args, dir.path());
    assert_clean_error(&o, "File too large");
    let err = stderr(&o);
    let number_after =
        |at: &str| -> u64 { err.split(at).nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).expect(&err) };
    let saved = number_after("recording stopped: ");
    let after = number_after("of the ");
    let lines = String::from_utf8_lossy(&o.stdout).lines().filter(|l| l.starts_with("saved episode")).count() as u64;
    assert!(err.contains(&format!("{saved} episodes saved into demos")) && saved == lines && saved >= 10, "{err}");
    assert!((1..=5).contains(&after), "the simulation runs at most 4 episodes ahead of the disk: {err}");
    // Without the limit: the episodes begun after the failure come back
    // from their journals, and the dataset validates.
    let o = una(&["dataset", "validate", "demos"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with(&format!("ok: {} episodes", saved + after)), "{out}");
    assert!(stderr(&o).contains(&format!("{after} episode(s) rebuilt from journals")), "{}", stderr(&o));
}

#[test]
fn ctrl_c_while_recording_saves_every_episode_begun() {
    use std::io::BufRead as _;
    let dir = tempfile::tempdir().expect("tempdir");
    // At 10x real time an episode takes about 2 s, so the signal lands in
    // the middle of the third.
    let args = ["record", "--headless", "--driver", "steady", "--scenario", "t1-straight", "--episodes", "1000", "--speed", "10"];
    let mut child = una_command(&args, dir.path())
        .args(["--out", "demos"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn una");
    let mut lines = std::io::BufReader::new(child.stdout.take().expect("stdout")).lines();
    let mut saved = 0;
    while saved < 2 {
        let line = lines.next().expect("a saved line before the end").expect("utf-8");
        saved += usize::from(line.starts_with("saved episode"));
    }
    assert!(Command::new("kill").args(["-s", "INT", &child.id().to_string()]).status().expect("kill").success());
    saved += lines.map_while(Result::ok).filter(|l| l.starts_with("saved episode")).count();
    let o = child.wait_with_output().expect("wait");
    assert_clean_error(&o, "the dataset is whole");
    let err = stderr(&o);
    assert!(err.contains(&format!("interrupted: {saved} episodes saved into demos")), "{err}");
    // The signal lands in an episode, which is cut off, unless the machine
    // is so busy that the saved lines above came an episode late and it
    // landed between two (the simulation runs ahead of the disk).
    let cut = err.contains(&format!("(episode {} cut off and saved as interrupted)", saved - 1));
    assert!(cut || !err.contains("cut off"), "{err}");
    // Every episode begun is in the dataset, the one cut off as interrupted,
    // and nothing is left to recover.
    let store = una::dataset::Store::open(&dir.path().join("demos")).expect("open");
    assert_eq!(store.episodes().len(), saved);
    assert!(store.recovery().recovered.is_empty());
    let outcomes: Vec<&str> = store.episodes().iter().map(|e| e.outcome.as_str()).collect();
    assert_eq!(outcomes.last() == Some(&"interrupted"), cut, "{outcomes:?}");
    assert!(!outcomes[..saved - 1].contains(&"interrupted"), "{outcomes:?}");
    store.validate().expect("valid");
}
