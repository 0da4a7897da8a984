//! Datasets: round trips, crash recovery, corrupt inputs, re-record and
//! discard, and a Python (pyarrow) reader.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::path::Path;
use std::sync::Arc;

use una::dataset::parquet_io::{EpisodeIndices, encode_parquet};
use una::dataset::schema::episode_path;
use una::dataset::{DatasetError, EpisodeKind, EpisodeStart, Frame, Recorder, RecorderEvent, Store};
use una::drivers::Policy;
use una::env::{DrivingEnv, Env};
use una::session::{ActionSources, dataset_spec, frame_for_step, record_demonstration, world_pose};

fn tasks() -> Vec<Arc<una::sim::Task>> {
    vec![common::task("t1-straight"), common::task("t2-curve")]
}

fn start(driver: &str, scenario: &str, seed: u64) -> EpisodeStart {
    EpisodeStart { driver: driver.into(), scenario: scenario.into(), seed, kind: EpisodeKind::Demonstration }
}

/// Drives one episode by hand and returns the frames it pushed, with every
/// optional column both present and absent somewhere.
fn drive_and_push(rec: &mut Recorder, scenario: &str, seed: u64, max_frames: usize) -> Vec<Frame> {
    let task = common::task(scenario);
    let mut env = DrivingEnv::new(Arc::clone(&task));
    let mut driver = common::driver(&task, "steady");
    let dt = task.scenario.rates.control_dt_s();
    rec.begin_episode(start("steady", scenario, seed)).unwrap();
    let mut obs = env.reset(seed);
    driver.reset(seed);
    let mut pushed = Vec::new();
    for k in 0..max_frames {
        let pose = world_pose(env.world_mut());
        let a = driver.act(&obs);
        let step = env.step(&a);
        let src = ActionSources {
            human: Some(a),
            ai: k.is_multiple_of(3).then_some([0.1 * k as f32 % 1.0, -0.5]),
            intervention: k.is_multiple_of(2),
            raw_input: (k % 4 != 1).then_some([a[0], 0.5, 0.25, 1.0]),
        };
        let next = step.obs.clone();
        let mut frame = frame_for_step(k as u32, dt, obs, pose, &step, src);
        if k + 1 == max_frames {
            frame.truncated = true;
        }
        let done = frame.terminated || frame.truncated;
        pushed.push(frame.clone());
        rec.push(frame).unwrap();
        if done {
            break;
        }
        obs = next;
    }
    rec.end_episode("timeout").unwrap();
    pushed
}

/// Begins an episode and pushes `frames` copies of its first frame, leaving
/// it open (the caller drops the recorder, as a crash would).
fn begin_unfinished(rec: &mut Recorder, scenario: &str, seed: u64, frames: u32) {
    rec.begin_episode(start("steady", scenario, seed)).unwrap();
    let mut env = DrivingEnv::new(common::task(scenario));
    let obs = env.reset(seed);
    let pose = world_pose(env.world_mut());
    let step = env.step(&[0.0, 0.5]);
    let src = ActionSources { human: Some([0.0, 0.5]), ai: None, intervention: true, raw_input: None };
    for k in 0..frames {
        rec.push(frame_for_step(k, 0.05, obs.clone(), pose.clone(), &step, src)).unwrap();
    }
}

#[test]
fn round_trip_is_bit_identical_for_every_column() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    let a = drive_and_push(&mut rec, "t1-straight", 1, 150);
    let b = drive_and_push(&mut rec, "t2-curve", 2, 90);
    let events = rec.finish().unwrap();
    assert_eq!(events.iter().filter(|e| matches!(e, RecorderEvent::Saved(_))).count(), 2);
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().len(), 2);
    for (i, pushed) in [a, b].iter().enumerate() {
        let d = store.read_episode(i as u64).unwrap();
        assert_eq!(d.frames.len(), pushed.len());
        for (k, (got, want)) in d.frames.iter().zip(pushed).enumerate() {
            // Compare bit patterns so that -0.0 and NaN payloads would count too.
            let bits32 = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let bits64 = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits32(&got.observation), bits32(&want.observation), "frame {k}");
            assert_eq!(bits32(&got.action), bits32(&want.action));
            assert_eq!(got.action_human.map(|a| bits32(&a)), want.action_human.map(|a| bits32(&a)));
            assert_eq!(got.action_ai.map(|a| bits32(&a)), want.action_ai.map(|a| bits32(&a)));
            assert_eq!(got.raw_input.map(|a| bits32(&a)), want.raw_input.map(|a| bits32(&a)));
            assert_eq!(got.reward.to_bits(), want.reward.to_bits());
            assert_eq!(got.timestamp_s.to_bits(), want.timestamp_s.to_bits());
            assert_eq!(bits64(&got.vehicle), bits64(&want.vehicle));
            assert_eq!(got.traffic.len(), want.traffic.len());
            for (p, q) in got.traffic.iter().zip(&want.traffic) {
                assert_eq!(bits64(p), bits64(q));
            }
            assert_eq!((got.intervention, got.terminated, got.truncated), (want.intervention, want.terminated, want.truncated));
            assert_eq!(got, want);
        }
        let first = if i == 0 { 0 } else { store.episodes()[0].length as i64 };
        assert_eq!(d.index, (first..first + pushed.len() as i64).collect::<Vec<_>>());
        assert_eq!(d.frame_index, (0..pushed.len() as i64).collect::<Vec<_>>());
        assert!(d.episode_index.iter().all(|e| *e == i as i64));
        assert!(d.task_index.iter().all(|t| *t == i as i64), "t1 is task 0, t2 task 1");
    }
    store.validate().unwrap();
    assert_eq!(store.info().total_frames, store.episodes().iter().map(|e| e.length).sum::<u64>());
}

use common::python;

#[test]
fn python_pyarrow_reads_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    let task = common::task("t2-curve");
    let mut env = DrivingEnv::new(Arc::clone(&task));
    for (i, persona) in ["steady", "novice"].iter().enumerate() {
        let mut driver = common::driver(&task, persona);
        record_demonstration(&mut env, &mut driver, persona, &mut rec, 10 + i as u64, None).unwrap();
    }
    rec.finish().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let first = store.read_episode(1).unwrap();
    let probe = first.frames[3].observation[0];
    let vehicle_x = first.frames[3].vehicle[0];
    drop(store);
    let python = python();
    let script = r#"
import json, sys, pathlib
import pyarrow.parquet as pq, pyarrow.dataset as ds
root = pathlib.Path(sys.argv[1])
info = json.loads((root / "meta/info.json").read_text())
episodes = [json.loads(l) for l in (root / "meta/episodes.jsonl").read_text().splitlines() if l]
tasks = [json.loads(l) for l in (root / "meta/tasks.jsonl").read_text().splitlines() if l]
assert info["codebase_version"] == "v2.1" and info["total_episodes"] == len(episodes) == 2
table = ds.dataset(root / "data", format="parquet").to_table()
assert table.num_rows == info["total_frames"] == sum(e["length"] for e in episodes), (table.num_rows, info["total_frames"])
for e in episodes:
    t = pq.read_table(root / info["data_path"].format(episode_chunk=e["episode_index"] // info["chunks_size"], episode_index=e["episode_index"]))
    assert t.num_rows == e["length"]
    assert set(t.column("episode_index").to_pylist()) == {e["episode_index"]}
    assert t.column("task_index")[0].as_py() == e["task_index"] == [x["task_index"] for x in tasks if x["task"] == e["scenario"]][0]
    assert t.column("truncated")[-1].as_py() or t.column("terminated")[-1].as_py()
t = pq.read_table(root / "data/chunk-000/episode_000001.parquet")
row = t.slice(3, 1).to_pylist()[0]
assert len(row["observation.state"]) == info["features"]["observation.state"]["shape"][0] == 24
assert row["action.ai"] is None and len(row["action.human"]) == 2 and row["intervention"] is True
print(json.dumps({"obs0": row["observation.state"][0], "x": row["vehicle.state"][0], "traffic": len(row["traffic.pose"])}))
"#;
    let out = std::process::Command::new(&python).arg("-c").arg(script).arg(dir.path()).output();
    let out = out.unwrap_or_else(|e| panic!("cannot run {python}: {e} (scripts/test installs a Python with pyarrow)"));
    assert!(out.status.success(), "{python} failed (scripts/test installs pyarrow): {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["obs0"].as_f64().unwrap() as f32, probe);
    assert_eq!(v["x"].as_f64().unwrap(), vehicle_x);
    assert_eq!(v["traffic"], task.scenario.traffic.len());
}

#[test]
fn an_interrupted_episode_is_recovered_as_truncated_and_an_empty_one_is_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    {
        let mut rec = Recorder::open(dir.path(), &spec).unwrap();
        drive_and_push(&mut rec, "t1-straight", 1, 40);
        begin_unfinished(&mut rec, "t1-straight", 2, 25);
        // Dropped without ending the episode: as if the process died after a flush.
    }
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.recovery().recovered, vec![1]);
    let e = &store.episodes()[1];
    assert_eq!((e.outcome.as_str(), e.recovered, e.length), ("interrupted", true, 25));
    let d = store.read_episode(1).unwrap();
    assert!(d.frames.last().unwrap().truncated);
    store.validate().unwrap();
    drop(store);

    // An episode begun but without a frame leaves nothing behind.
    {
        let mut rec = Recorder::open(dir.path(), &spec).unwrap();
        rec.begin_episode(start("steady", "t2-curve", 3)).unwrap();
    }
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().len(), 2);
    assert_eq!(store.recovery().discarded_journals, 1);
    store.validate().unwrap();
}

#[test]
fn discard_and_rerecord_keep_indices_and_meta_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    drive_and_push(&mut rec, "t1-straight", 1, 30);
    drive_and_push(&mut rec, "t1-straight", 2, 31);
    // Start a third, throw it away.
    rec.begin_episode(start("steady", "t1-straight", 3)).unwrap();
    assert_eq!(rec.next_index(), 2);
    rec.discard_episode().unwrap();
    assert_eq!(rec.next_index(), 2);
    // Re-record the second.
    assert_eq!(rec.rerecord_last().unwrap(), 1);
    drive_and_push(&mut rec, "t2-curve", 9, 33);
    drive_and_push(&mut rec, "t1-straight", 4, 34);
    let events = rec.finish().unwrap();
    assert!(events.iter().any(|e| matches!(e, RecorderEvent::Removed(m) if m.seed == 2)));
    let store = Store::open(dir.path()).unwrap();
    let seeds: Vec<u64> = store.episodes().iter().map(|e| e.seed).collect();
    assert_eq!(seeds, vec![1, 9, 4]);
    let lengths: Vec<u64> = store.episodes().iter().map(|e| e.length).collect();
    assert_eq!(lengths, vec![30, 33, 34]);
    assert_eq!(store.info().total_frames, 97);
    assert_eq!(store.info().total_episodes, 3);
    let stats = std::fs::read_to_string(dir.path().join("meta/episodes_stats.jsonl")).unwrap();
    assert_eq!(stats.lines().count(), 3);
    assert!(!dir.path().join(episode_path(3)).exists());
    store.validate().unwrap();
    // Nothing is left to re-record on an empty dataset.
    let empty = tempfile::tempdir().unwrap();
    let mut rec = Recorder::open(empty.path(), &spec).unwrap();
    assert!(matches!(rec.rerecord_last(), Err(DatasetError::Recorder(_))));
}

#[test]
fn keep_up_bounds_how_far_the_writer_lags_behind() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    let mut saved = 0;
    for seed in 1..=6 {
        drive_and_push(&mut rec, "t1-straight", seed, 40);
        rec.keep_up(2).unwrap();
        saved += rec.poll_events().iter().filter(|e| matches!(e, RecorderEvent::Saved(_))).count();
        // Every episode but the last two calls' is on disk already.
        let ended = usize::try_from(seed).unwrap();
        assert!(saved >= ended.saturating_sub(2), "{saved} of {ended} episodes saved");
        assert!(Store::open_read(dir.path()).map(|s| s.episodes().len()).unwrap_or(0) >= saved);
    }
    rec.keep_up(0).unwrap();
    saved += rec.poll_events().iter().filter(|e| matches!(e, RecorderEvent::Saved(_))).count();
    assert_eq!(saved, 6, "with nothing behind, all are saved");
    rec.finish().unwrap();
}

#[test]
fn appending_checks_features_and_a_second_writer_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    assert!(matches!(Recorder::open(dir.path(), &spec), Err(DatasetError::Locked(_))));
    drive_and_push(&mut rec, "t1-straight", 1, 20);
    rec.finish().unwrap();
    // Same spec: appends.
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    assert_eq!(rec.next_index(), 1);
    drive_and_push(&mut rec, "t2-curve", 1, 20);
    rec.finish().unwrap();
    // Another observation layout, another rate, a changed scenario: refused.
    let mut other = spec.clone();
    other.observation_layout_hash ^= 1;
    assert!(matches!(Recorder::open(dir.path(), &other), Err(DatasetError::Mismatch { .. })));
    let mut other = spec.clone();
    other.fps = 10;
    assert!(matches!(Recorder::open(dir.path(), &other), Err(DatasetError::Mismatch { .. })));
    let mut other = spec.clone();
    other.scenarios.get_mut("t1-straight").unwrap().fingerprint = "0000000000000000".into();
    let err = Recorder::open(dir.path(), &other).unwrap_err();
    assert!(err.to_string().contains("t1-straight"), "{err}");
    // A frame with NaN never enters the dataset.
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    rec.begin_episode(start("steady", "t1-straight", 5)).unwrap();
    let bad = Frame { observation: vec![f32::NAN; 24], truncated: true, ..Frame::default() };
    let err = rec.push(bad).unwrap_err();
    assert!(err.to_string().contains("observation.state"), "{err}");
    rec.discard_episode().unwrap();
    rec.finish().unwrap();
    Store::open(dir.path()).unwrap().validate().unwrap();
}

#[test]
fn a_dataset_is_made_only_in_a_new_or_empty_folder() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let refused = |root: &Path| matches!(Recorder::open(root, &spec), Err(DatasetError::NotEmpty(_)));
    // Among other files (`--out .`, a run's folder): refused, nothing added.
    let busy = dir.path().join("busy");
    std::fs::create_dir_all(&busy).unwrap();
    std::fs::write(busy.join("notes.txt"), "mine").unwrap();
    assert!(refused(&busy));
    assert!(!busy.join("meta").exists() && !busy.join(".lock").exists());
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    assert!(refused(&file));
    // A dataset whose info.json is gone is not written over: its episodes stay.
    let lost = dir.path().join("lost");
    small_dataset(&lost);
    std::fs::remove_file(lost.join("meta/info.json")).unwrap();
    assert!(refused(&lost));
    assert!(lost.join("data/chunk-000/episode_000000.parquet").is_file());
    // What a creation cut short leaves, a new folder, an empty one: made.
    let cut = dir.path().join("cut");
    std::fs::create_dir_all(cut.join("meta")).unwrap();
    std::fs::write(cut.join(".lock"), "").unwrap();
    std::fs::write(cut.join("meta/info.json.tmp"), "{ half").unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    for root in [cut, dir.path().join("new/nested"), empty] {
        let mut rec = Recorder::open(&root, &spec).unwrap_or_else(|e| panic!("{}: {e}", root.display()));
        drive_and_push(&mut rec, "t1-straight", 1, 20);
        rec.finish().unwrap();
        Store::open(&root).unwrap().validate().unwrap();
    }
}

fn small_dataset(dir: &Path) {
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir, &spec).unwrap();
    drive_and_push(&mut rec, "t1-straight", 1, 60);
    drive_and_push(&mut rec, "t2-curve", 2, 60);
    rec.finish().unwrap();
}

fn validate(dir: &Path) -> Result<una::dataset::ValidationReport, DatasetError> {
    Store::open(dir)?.validate()
}

#[test]
fn corrupt_inputs_are_typed_errors_naming_the_file() {
    // Truncated Parquet.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let p = dir.path().join(episode_path(1));
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let err = validate(dir.path()).unwrap_err();
    assert!(matches!(err, DatasetError::Corrupt { .. }) && err.to_string().contains("episode_000001.parquet"), "{err}");

    // Garbage bytes.
    std::fs::write(&p, b"PAR1 this is not parquet at all PAR1").unwrap();
    let err = validate(dir.path()).unwrap_err();
    assert!(err.to_string().contains("episode_000001.parquet"), "{err}");

    // A file that decodes but holds NaN, or the wrong rows (in a dataset
    // whose log holds no CRC-32, which would refuse any changed file first).
    common::forget_crcs(dir.path());
    let mut frames = vec![Frame { observation: vec![0.0; 24], intervention: true, action_human: Some([0.0; 2]), ..Frame::default() }; 3];
    frames[1].observation[3] = f32::NAN;
    frames[2].truncated = true;
    let ix = EpisodeIndices { episode_index: 1, first_index: 60, task_index: 1 };
    std::fs::write(&p, encode_parquet(&frames, ix, None).unwrap()).unwrap();
    let err = validate(dir.path()).unwrap_err();
    assert!(err.to_string().contains("episode_000001.parquet"), "{err}");
    // (Its line says 3 frames, so that the NaN is what the reader meets.)
    let log = dir.path().join("meta/episodes.jsonl");
    let lines: Vec<String> = std::fs::read_to_string(&log).unwrap().lines().map(str::to_owned).collect();
    let mut second: serde_json::Value = serde_json::from_str(&lines[1]).unwrap();
    second["length"] = 3.into();
    std::fs::write(&log, format!("{}\n{second}\n", lines[0])).unwrap();
    // Nor does a human model learn from it: the fit names the file and row.
    let err = una::train::human::read_demonstrations(dir.path(), &[], 5).unwrap_err();
    assert!(err.to_string().contains("episode_000001.parquet: corrupt: row 1: NaN or infinity"), "{err}");

    // A missing episode file.
    std::fs::remove_file(&p).unwrap();
    let err = validate(dir.path()).unwrap_err();
    assert!(matches!(err, DatasetError::Io { .. }) && err.to_string().contains("episode_000001.parquet"), "{err}");

    // Missing meta.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    std::fs::remove_file(dir.path().join("meta/info.json")).unwrap();
    assert!(matches!(Store::open(dir.path()), Err(DatasetError::NotADataset(_))));

    // A newer major version.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let info_path = dir.path().join("meta/info.json");
    let text = std::fs::read_to_string(&info_path).unwrap();
    std::fs::write(&info_path, text.replace("\"format_version\": \"1.0\"", "\"format_version\": \"2.0\"")).unwrap();
    let err = Store::open(dir.path()).unwrap_err();
    assert!(matches!(err, DatasetError::NewerVersion { .. }) && err.to_string().contains("info.json"), "{err}");
    // Garbage meta.
    std::fs::write(&info_path, "{ not json").unwrap();
    assert!(matches!(Store::open(dir.path()), Err(DatasetError::Corrupt { .. })));

    // A malformed line in episodes.jsonl.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let ep = dir.path().join("meta/episodes.jsonl");
    let text = std::fs::read_to_string(&ep).unwrap();
    std::fs::write(&ep, text.replacen("\"length\"", "\"lenght\"", 1)).unwrap();
    let err = Store::open(dir.path()).unwrap_err();
    assert!(err.to_string().contains("episodes.jsonl") && err.to_string().contains("line 1"), "{err}");

    // Mismatched features in info.json are refused where data would be mixed in.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let info_path = dir.path().join("meta/info.json");
    let text = std::fs::read_to_string(&info_path).unwrap();
    std::fs::write(&info_path, text.replacen("\"speed\"", "\"velocity\"", 1)).unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let err = Recorder::open(dir.path(), &spec).unwrap_err();
    assert!(matches!(err, DatasetError::Mismatch { .. }), "{err}");
}

#[test]
fn a_crash_between_commit_steps_is_repaired_on_open() {
    let dir = tempfile::tempdir().unwrap();
    two_episodes_and_a_journal(dir.path());
    // As if the process died after writing episode 2's Parquet file but
    // before committing its line (its journal still there), with una's own
    // temporary files lying around.
    let orphan = dir.path().join(episode_path(2));
    std::fs::copy(dir.path().join(episode_path(1)), &orphan).unwrap();
    std::fs::write(dir.path().join("meta/info.json.tmp"), "half").unwrap();
    std::fs::write(dir.path().join("data/chunk-000/episode_000002.parquet.tmp"), "half").unwrap();
    // Files of someone else's, whatever their names: left alone.
    let theirs = ["meta/notes.tmp", "data/chunk-000/episode_000001.parquet.bak", "data/chunk-000/episode_2.parquet"];
    for f in theirs {
        std::fs::write(dir.path().join(f), "mine").unwrap();
    }
    // And stale derived meta: stats lost.
    std::fs::write(dir.path().join("meta/episodes_stats.jsonl"), "").unwrap();
    let store = Store::open(dir.path()).unwrap();
    assert!(!dir.path().join("meta/info.json.tmp").exists() && !dir.path().join("data/chunk-000/episode_000002.parquet.tmp").exists());
    assert_eq!(store.recovery().removed_files, 3);
    // The orphan was the interrupted commit: its journal made it again.
    assert_eq!(store.recovery().recovered, vec![2]);
    assert_eq!(store.episodes().iter().map(|e| e.seed).collect::<Vec<_>>(), vec![1, 2, 3]);
    for f in theirs {
        assert_eq!(std::fs::read_to_string(dir.path().join(f)).unwrap(), "mine", "{f}");
    }
    assert_eq!(std::fs::read_to_string(dir.path().join("meta/episodes_stats.jsonl")).unwrap().lines().count(), 3);
    store.validate().unwrap();
}

#[test]
fn validate_sees_flipped_bytes_nulls_a_zero_rate_and_lengths_that_wrap() {
    // 64 bytes flipped inside episode 1's data: the CRC-32 the log
    // recorded at commit no longer matches.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let path = dir.path().join(episode_path(1));
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5a;
    }
    std::fs::write(&path, &bytes).unwrap();
    let err = validate(dir.path()).unwrap_err().to_string();
    assert!(err.contains("episode_000001.parquet") && err.contains("when it was committed: the file changed since"), "{err}");

    // A null observation row, written by another tool (pyarrow) into a
    // file that carries no CRC (as an older una wrote them).
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    common::forget_crcs(dir.path());
    let script = r#"
import sys, pyarrow as pa, pyarrow.parquet as pq
p = sys.argv[1]
t = pq.read_table(p)
i = t.schema.get_field_index("observation.state")
col = t.column(i).combine_chunks()
rows = col.to_pylist()
rows[2] = None
field = pa.field("observation.state", col.type, nullable=True)
t = t.set_column(i, field, pa.array(rows, type=col.type))
pq.write_table(t, p)
"#;
    let path = dir.path().join(episode_path(0));
    let out = std::process::Command::new(python()).arg("-c").arg(script).arg(&path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let err = validate(dir.path()).unwrap_err().to_string();
    assert!(err.contains("episode_000000.parquet") && err.contains("column 'observation.state' holds a null at row 2"), "{err}");
    // Nor is it read for training.
    let err = Store::open_read(dir.path()).unwrap().human_frames(0).unwrap_err().to_string();
    assert!(err.contains("holds a null at row 2"), "{err}");

    // fps 0, and a length that would wrap the totals.
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let info = dir.path().join("meta/info.json");
    let text = std::fs::read_to_string(&info).unwrap();
    std::fs::write(&info, text.replacen("\"fps\": 20", "\"fps\": 0", 1)).unwrap();
    let err = Store::open_read(dir.path()).unwrap_err().to_string();
    assert!(err.contains("info.json") && err.contains("fps 0"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let log = dir.path().join("meta/episodes.jsonl");
    let text = std::fs::read_to_string(&log).unwrap();
    let first_len = serde_json::from_str::<serde_json::Value>(text.lines().next().unwrap()).unwrap()["length"].clone();
    let wrapped = text.replacen(&format!("\"length\":{first_len}"), &format!("\"length\":{}", u64::MAX), 1);
    assert_ne!(wrapped, text);
    std::fs::write(&log, wrapped).unwrap();
    let err = Store::open_read(dir.path()).unwrap_err().to_string();
    assert!(err.contains("episodes.jsonl") && err.contains("add up past 2^64"), "{err}");
}

#[test]
fn an_episode_of_another_width_than_info_json_is_named_not_read() {
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let path = dir.path().join(episode_path(1));
    let d = una::dataset::store::read_parquet(&path).unwrap();
    let ix = EpisodeIndices { episode_index: 1, first_index: d.index[0] as u64, task_index: d.task_index[0] as u64 };
    let narrow: Vec<Frame> = d.frames.into_iter().map(|mut f| (f.observation.pop(), f).1).collect();
    std::fs::write(&path, encode_parquet(&narrow, ix, None).unwrap()).unwrap();
    // With its CRC-32 in the log, the file is refused as changed since.
    let err = Store::open_read(dir.path()).unwrap().read_episode(1).unwrap_err().to_string();
    assert!(err.contains("episode_000001.parquet") && err.contains("the file changed since"), "{err}");
    // Without (as an older una wrote it), its width is.
    common::forget_crcs(dir.path());
    let store = Store::open_read(dir.path()).unwrap();
    for err in [store.human_frames(1).unwrap_err(), store.read_episode(1).unwrap_err()] {
        let err = err.to_string();
        assert!(err.contains("episode_000001.parquet") && err.contains("row 0: 23 observation entries, info.json says 24"), "{err}");
    }
}

/// Three committed episodes; returns their log's bytes.
fn three_episodes(dir: &Path) -> Vec<u8> {
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir, &spec).unwrap();
    for seed in 1..=3 {
        drive_and_push(&mut rec, "t1-straight", seed, 30);
    }
    rec.finish().unwrap();
    std::fs::read(dir.join("meta/episodes.jsonl")).unwrap()
}

#[test]
fn episode_files_the_log_lost_are_never_deleted_and_repair_indexes_them_again() {
    let log = |dir: &Path| dir.join("meta/episodes.jsonl");
    fn first_line(bytes: &[u8]) -> Vec<u8> {
        bytes[..=bytes.iter().position(|b| *b == b'\n').unwrap()].to_vec()
    }
    type Damage = fn(&Path, &[u8]);
    let cases: [(&str, Damage); 3] = [
        ("missing", |dir, _| std::fs::remove_file(dir.join("meta/episodes.jsonl")).unwrap()),
        ("emptied", |dir, _| std::fs::write(dir.join("meta/episodes.jsonl"), "").unwrap()),
        ("cut short", |dir, whole| std::fs::write(dir.join("meta/episodes.jsonl"), first_line(whole)).unwrap()),
    ];
    for (what, damage) in cases {
        let dir = tempfile::tempdir().unwrap();
        let whole = three_episodes(dir.path());
        damage(dir.path(), &whole);
        let before = common::file_bytes(dir.path());
        let lost = if what == "cut short" { 2 } else { 3 };
        // A writer refuses, naming what it found, and changes nothing.
        let err = Store::open(dir.path()).unwrap_err();
        assert!(matches!(err, DatasetError::Unindexed { count, .. } if count == lost), "{what}: {err}");
        let msg = err.to_string();
        assert!(
            msg.contains("not in meta/episodes.jsonl") && msg.contains("nothing was changed") && msg.contains("una dataset repair"),
            "{msg}"
        );
        assert!(Recorder::open(dir.path(), &dataset_spec(&tasks()).unwrap()).is_err(), "{what}: recording refuses too");
        assert_eq!(common::file_bytes(dir.path()), before, "{what}: nothing changed");
        // A reader reads what is indexed and sees the rest.
        let read = Store::open_read(dir.path()).unwrap();
        assert_eq!((read.episodes().len(), read.leftovers().unindexed.len()), (3 - lost, lost), "{what}");
        // The repair indexes every file again, line for line as before.
        let (store, report) = Store::repair(dir.path()).unwrap();
        assert_eq!((report.episodes, report.from_log + report.from_files), (3, 3), "{what}: {report:?}");
        assert_eq!(report.from_log, 3 - lost as u64, "{what}");
        store.validate().unwrap();
        drop(store);
        assert_eq!(std::fs::read(log(dir.path())).unwrap(), whole, "{what}: the log as it was");
        assert_logs_hold(dir.path(), &[0, 1, 2]);
    }
}

#[test]
fn a_file_no_record_indexes_is_named_and_the_repair_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    three_episodes(dir.path());
    // Episode 1 as an older una wrote it (no record in the file), and the
    // log lost.
    let path = dir.path().join(episode_path(1));
    let d = una::dataset::store::read_parquet(&path).unwrap();
    let ix = EpisodeIndices { episode_index: 1, first_index: d.index[0] as u64, task_index: d.task_index[0] as u64 };
    std::fs::write(&path, encode_parquet(&d.frames, ix, None).unwrap()).unwrap();
    std::fs::remove_file(dir.path().join("meta/episodes.jsonl")).unwrap();
    let before = common::file_bytes(dir.path());
    let err = Store::repair(dir.path()).unwrap_err();
    assert!(err.to_string().contains("episode_000001.parquet") && err.to_string().contains("cannot be indexed"), "{err}");
    assert_eq!(common::file_bytes(dir.path()), before);
    // A gap (a file deleted by hand) is named too.
    let dir = tempfile::tempdir().unwrap();
    three_episodes(dir.path());
    std::fs::remove_file(dir.path().join(episode_path(1))).unwrap();
    let err = Store::repair(dir.path()).unwrap_err();
    assert!(err.to_string().contains("episode_000001.parquet: corrupt: missing, with episode 2 after it"), "{err}");
}

#[test]
fn a_removal_leaves_its_marker_before_it_changes_the_log() {
    let dir = tempfile::tempdir().unwrap();
    three_episodes(dir.path());
    // The log cannot be rewritten (its temporary file's name is taken by a
    // folder): the removal stops after its marker, before the log changes.
    let mut store = Store::open(dir.path()).unwrap();
    let blocker = dir.path().join("meta/episodes_stats.jsonl.tmp");
    std::fs::create_dir(&blocker).unwrap();
    assert!(store.remove_last().is_err());
    drop(store);
    assert!(dir.path().join(".journal/episode_000002.removing").is_file(), "the marker is written first");
    std::fs::remove_dir(&blocker).unwrap();
    // The episode is still committed: the next open keeps it and drops the marker.
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().len(), 3);
    assert!(!dir.path().join(".journal/episode_000002.removing").exists());
    store.validate().unwrap();
    // A marker whose own write was cut short is removed too.
    drop(store);
    std::fs::write(dir.path().join(".journal/episode_000002.removing.tmp"), "").unwrap();
    let store = Store::open(dir.path()).unwrap();
    assert!(!dir.path().join(".journal/episode_000002.removing.tmp").exists());
    store.validate().unwrap();
}

#[test]
fn a_commit_cut_short_under_another_index_than_its_journals_is_recovered_once() {
    let dir = tempfile::tempdir().unwrap();
    two_episodes_and_a_journal(dir.path());
    // The journal of the third episode, named as a recorder that numbered
    // it ahead of the log would (episode 5), and its Parquet file written
    // at the index its commit gives it (2) before a crash.
    let journals = dir.path().join(".journal");
    std::fs::rename(journals.join("episode_000002.journal"), journals.join("episode_000005.journal")).unwrap();
    let recovered = tempfile::tempdir().unwrap();
    common::copy_dir(dir.path(), recovered.path());
    let store = Store::open(recovered.path()).unwrap();
    assert_eq!(store.recovery().recovered, vec![2]);
    drop(store);
    std::fs::copy(recovered.path().join(episode_path(2)), dir.path().join(episode_path(2))).unwrap();
    // The file's own record names the journal's episode: it is the cut
    // commit, made again from the journal, once.
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().iter().map(|e| e.seed).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert_eq!(store.recovery().removed_files, 1);
    store.validate().unwrap();
}

#[test]
fn a_removal_a_crash_cut_short_is_finished_on_open() {
    let dir = tempfile::tempdir().unwrap();
    let whole = three_episodes(dir.path());
    // As if re-recording crashed after the log dropped episode 2 but before
    // its file went: the removal marker says whose file it is.
    let two_lines: Vec<u8> = whole.split_inclusive(|b| *b == b'\n').take(2).flatten().copied().collect();
    std::fs::write(dir.path().join("meta/episodes.jsonl"), &two_lines).unwrap();
    std::fs::create_dir_all(dir.path().join(".journal")).unwrap();
    std::fs::write(dir.path().join(".journal/episode_000002.removing"), "").unwrap();
    let store = Store::open(dir.path()).unwrap();
    assert_eq!((store.episodes().len(), store.recovery().removed_files), (2, 1));
    assert!(!dir.path().join(episode_path(2)).exists() && !dir.path().join(".journal/episode_000002.removing").exists());
    store.validate().unwrap();
    // A marker whose removal never reached the log: the episode stays.
    drop(store);
    std::fs::write(dir.path().join(".journal/episode_000001.removing"), "").unwrap();
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().len(), 2);
    store.validate().unwrap();
}

/// The inode and bytes of a meta file.
fn meta_file(dir: &Path, name: &str) -> (u64, Vec<u8>) {
    use std::os::unix::fs::MetadataExt as _;
    let path = dir.join("meta").join(name);
    (std::fs::metadata(&path).unwrap().ino(), std::fs::read(&path).unwrap())
}

#[test]
fn a_commit_appends_one_line_to_each_log_instead_of_rewriting_it() {
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let logs = ["episodes.jsonl", "episodes_stats.jsonl"];
    let before: Vec<(u64, Vec<u8>)> = logs.iter().map(|name| meta_file(dir.path(), name)).collect();
    // Reopening a whole dataset leaves its logs alone, and the next commit
    // writes into the same files, after what they held.
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir.path(), &spec).unwrap();
    drive_and_push(&mut rec, "t1-straight", 3, 20);
    rec.finish().unwrap();
    for (name, (ino, bytes)) in logs.iter().zip(&before) {
        let (ino_after, bytes_after) = meta_file(dir.path(), name);
        assert_eq!(ino_after, *ino, "{name} was replaced, not appended to");
        assert!(bytes_after.starts_with(bytes) && bytes_after.len() > bytes.len(), "{name} changed before its end");
        let added = &bytes_after[bytes.len()..];
        assert_eq!(added.iter().filter(|&&b| b == b'\n').count(), 1, "{name}: one line per commit");
        assert!(added.ends_with(b"\n"));
    }
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().len(), 3);
    assert_eq!(store.info().total_episodes, 3);
    store.validate().unwrap();
}

/// The first `n` bytes of a meta file's line `k` (0-based), as a crash in
/// the middle of its append would leave them.
fn cut_line(dir: &Path, name: &str, k: usize, n: usize) -> Vec<u8> {
    let text = std::fs::read_to_string(dir.join("meta").join(name)).unwrap();
    text.lines().nth(k).unwrap().as_bytes()[..n].to_vec()
}

fn append(path: &Path, bytes: &[u8]) {
    use std::io::Write as _;
    std::fs::OpenOptions::new().append(true).open(path).unwrap().write_all(bytes).unwrap();
}

/// Two committed episodes (seeds 1 and 2) and a third (seed 3) that a
/// crash cut off, its journal left for the next open.
fn two_episodes_and_a_journal(dir: &Path) {
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(dir, &spec).unwrap();
    drive_and_push(&mut rec, "t1-straight", 1, 40);
    drive_and_push(&mut rec, "t2-curve", 2, 40);
    begin_unfinished(&mut rec, "t1-straight", 3, 25);
}

#[test]
fn a_commit_cut_off_mid_line_is_recovered_from_its_journal() {
    let dir = tempfile::tempdir().unwrap();
    two_episodes_and_a_journal(dir.path());
    // As if the process died while committing episode 2: its stats line is
    // whole, its episode line half written, its journal still there.
    let meta = dir.path().join("meta");
    let mut stats_line = std::fs::read_to_string(meta.join("episodes_stats.jsonl")).unwrap().lines().nth(1).unwrap().to_owned();
    stats_line.push('\n');
    append(&meta.join("episodes_stats.jsonl"), stats_line.as_bytes());
    append(&meta.join("episodes.jsonl"), &cut_line(dir.path(), "episodes.jsonl", 1, 120));
    // A reader meanwhile sees the two committed episodes (the cut line is a
    // commit in progress).
    assert_eq!(Store::open_read(dir.path()).unwrap().episodes().len(), 2);
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.recovery().recovered, vec![2]);
    assert_eq!(store.episodes().iter().map(|e| e.seed).collect::<Vec<_>>(), vec![1, 2, 3]);
    store.validate().unwrap();
    drop(store);
    assert_logs_hold(dir.path(), &[0, 1, 2]);
}

/// Each log ends with a newline and holds one line per episode, in order.
fn assert_logs_hold(dir: &Path, episodes: &[u64]) {
    for name in ["episodes.jsonl", "episodes_stats.jsonl"] {
        let text = std::fs::read_to_string(dir.join("meta").join(name)).unwrap();
        assert!(text.ends_with('\n'), "{name}");
        let indices: Vec<u64> =
            text.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["episode_index"].as_u64().unwrap()).collect();
        assert_eq!(indices, episodes, "{name}");
    }
}

#[test]
fn stats_lost_with_an_episode_to_recover_are_rebuilt_in_order() {
    let dir = tempfile::tempdir().unwrap();
    two_episodes_and_a_journal(dir.path());
    std::fs::write(dir.path().join("meta/episodes_stats.jsonl"), "").unwrap();
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.recovery().recovered, vec![2]);
    store.validate().unwrap();
    drop(store);
    assert_logs_hold(dir.path(), &[0, 1, 2]);
}

#[test]
fn a_cut_line_without_a_journal_is_an_error_and_a_whole_one_without_its_newline_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    small_dataset(dir.path());
    let path = dir.path().join("meta/episodes.jsonl");
    let whole = std::fs::read(&path).unwrap();
    // A hand edit that cut the last line: no journal says a commit was under
    // way, so it is reported (both ways of opening), and nothing is removed.
    append(&path, &cut_line(dir.path(), "episodes.jsonl", 0, 50));
    for err in [Store::open(dir.path()).unwrap_err(), Store::open_read(dir.path()).unwrap_err()] {
        assert!(matches!(err, DatasetError::Corrupt { .. }), "{err}");
        assert!(err.to_string().contains("episodes.jsonl") && err.to_string().contains("line 3"), "{err}");
    }
    assert!(dir.path().join(episode_path(0)).exists() && dir.path().join(episode_path(1)).exists());
    assert_eq!(std::fs::read(&path).unwrap()[..whole.len()], whole[..]);
    // A last line saved without its newline is a whole record: kept, and
    // the newline put back on open.
    std::fs::write(&path, &whole[..whole.len() - 1]).unwrap();
    assert_eq!(Store::open_read(dir.path()).unwrap().episodes().len(), 2);
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.episodes().len(), 2);
    store.validate().unwrap();
    drop(store);
    assert_eq!(std::fs::read(&path).unwrap(), whole);
}

#[test]
fn the_shipped_sample_validates_and_is_reproduced_by_its_recording_command() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let dir = tempfile::tempdir().unwrap();
    common::copy_dir(&shipped, dir.path());
    let store = Store::open(dir.path()).unwrap();
    let report = store.validate().unwrap();
    assert_eq!(report.episodes, 10);
    assert_eq!(store.info().una.drivers.len(), 5);
    assert_eq!(store.info().una.scenarios.len(), 2);
    // Re-record with the command of data/README.md, in its order.
    let fresh = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    let mut rec = Recorder::open(fresh.path(), &spec).unwrap();
    for task in tasks() {
        let mut env = DrivingEnv::new(Arc::clone(&task));
        for persona in una::drivers::PERSONA_NAMES {
            let mut driver = common::driver(&task, persona);
            record_demonstration(&mut env, &mut driver, persona, &mut rec, 7, None).unwrap();
        }
    }
    rec.finish().unwrap();
    let again = Store::open(fresh.path()).unwrap();
    assert_eq!(
        again.info().una.scenarios,
        store.info().una.scenarios,
        "scenario fingerprints changed: regenerate data/demos-sample (data/README.md)"
    );
    for e in store.episodes() {
        let a = store.read_episode(e.episode_index).unwrap();
        // The record each file carries holds its wall-clock start time.
        let b = una::dataset::parquet_io::DecodedEpisode { record: a.record.clone(), ..again.read_episode(e.episode_index).unwrap() };
        assert!(a == b, "episode {} differs from a fresh recording: regenerate data/demos-sample (data/README.md)", e.episode_index);
    }
}

#[test]
fn issue_crash_in_the_first_episode_of_a_new_dataset_is_recovered() {
    // Regression: a new dataset's info.json did not list its scenarios until
    // the first commit, so recovering a first episode cut by a crash failed.
    let dir = tempfile::tempdir().unwrap();
    let spec = dataset_spec(&tasks()).unwrap();
    {
        let mut rec = Recorder::open(dir.path(), &spec).unwrap();
        begin_unfinished(&mut rec, "t2-curve", 1, 5);
    }
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.recovery().recovered, vec![0]);
    assert_eq!(store.episodes()[0].scenario, "t2-curve");
    store.validate().unwrap();
}
