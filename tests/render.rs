//! The renderer on a real adapter (lavapipe here): snapshots of every view of
//! both tasks against committed references, semantic pixel checks that do not
//! depend on the references, a recorded dataset frame drawn where the dataset
//! put the car, and `una render`'s errors.
//!
//! Re-bless the references after an intended change of the picture:
//! `UNA_BLESS=1 cargo test --test render`, then look at `tests/snapshots/`.

#![cfg(feature = "render")]
#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;
use common::una;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use una::config::Assets;
use una::dataset::Store;
use una::render::{Camera, FrameState, Gpu, Image, Offscreen, View};
use una::sim::Task;

const SNAP_W: u32 = 320;
const SNAP_H: u32 = 180;
/// A pixel differs when a channel is more than this apart…
const PIXEL_THRESHOLD: u8 = 16;
/// …and a snapshot fails when more than this share of pixels differ.
const MAX_DIFFERING_SHARE: f64 = 0.01;

fn assets() -> Assets {
    Assets::locate(Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))).unwrap()
}

/// A target without MSAA, so that the pictures are the same on a software
/// rasteriser and on a GPU (whose default is 4x).
fn offscreen(width: u32, height: u32) -> Offscreen {
    let gpu = Gpu::headless().expect("a graphics adapter (the test command installs Mesa's lavapipe)");
    Offscreen::with_samples(gpu, width, height, 1).unwrap()
}

fn snapshot_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots")
}

fn is_sky(p: [u8; 4]) -> bool {
    p[2] > 150 && i32::from(p[2]) > i32::from(p[0]) + 20
}

fn is_asphalt(p: [u8; 4]) -> bool {
    let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
    (40..=130).contains(&r) && (r - g).abs() < 14 && (g - b).abs() < 16
}

fn is_red(p: [u8; 4]) -> bool {
    p[0] > 150 && p[1] < 90 && p[2] < 90
}

fn is_green(p: [u8; 4]) -> bool {
    p[1] > 120 && i32::from(p[1]) > i32::from(p[0]) + 50 && i32::from(p[1]) > i32::from(p[2]) + 50
}

/// The ego's orange, lit or in shade, and not the yellow centre line.
fn is_ego_paint(p: [u8; 4]) -> bool {
    let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
    r >= 140 && 100 * r > 125 * g && g > b + 50
}

fn share(img: &Image, rows: std::ops::Range<u32>, pred: fn([u8; 4]) -> bool) -> f64 {
    let mut n = 0usize;
    let mut hit = 0usize;
    for y in rows {
        for x in 0..img.width {
            n += 1;
            hit += usize::from(pred(img.pixel(x, y)));
        }
    }
    hit as f64 / n.max(1) as f64
}

#[test]
fn every_view_of_both_tasks_matches_its_reference_snapshot() {
    let assets = assets();
    let mut target = offscreen(SNAP_W, SNAP_H);
    let bless = std::env::var_os("UNA_BLESS").is_some();
    let mut failures = Vec::new();
    for name in ["t1-straight", "t2-curve"] {
        let task = assets.task(name).unwrap();
        let frame = FrameState::at_start(&task, 0);
        for view in View::ALL {
            let (img, stats) = target.render(&task, view, &frame).unwrap();
            // The whole town is loaded; what the camera may see of it is drawn.
            assert!(target.renderer().scene_triangles() > 5_000, "{name}: {} triangles", target.renderer().scene_triangles());
            assert!(stats.triangles > 500, "{name} {view:?}: {} triangles drawn", stats.triangles);
            let path = snapshot_dir().join(format!("{name}-{}.png", view.as_str()));
            if bless {
                img.save_png(&path).unwrap();
                continue;
            }
            let reference =
                Image::load_png(&path).unwrap_or_else(|e| panic!("{e}; bless the references with UNA_BLESS=1 cargo test --test render"));
            let diff = img.diff(&reference, PIXEL_THRESHOLD).expect("same size");
            if diff.differing_share > MAX_DIFFERING_SHARE {
                let actual = std::env::temp_dir().join(format!("una-{name}-{}-actual.png", view.as_str()));
                img.save_png(&actual).unwrap();
                failures.push(format!(
                    "{}: {:.2}% of pixels differ (max delta {}), got {}",
                    path.display(),
                    100.0 * diff.differing_share,
                    diff.max_delta,
                    actual.display()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "snapshots differ:\n{}", failures.join("\n"));
}

#[test]
fn culling_draws_the_same_picture_with_fewer_triangles() {
    // Every view of both tasks, at the start and halfway along the route:
    // the picture with the unseen parts of the town skipped is the picture
    // of the whole town, pixel for pixel.
    let assets = assets();
    let mut target = offscreen(SNAP_W, SNAP_H);
    for name in ["t1-straight", "t2-curve"] {
        let task = assets.task(name).unwrap();
        let route = una::render::mesh::route_points(&task);
        for ego in [task.start_pose, route[route.len() / 2]] {
            let mut frame = FrameState::at_start(&task, 0);
            frame.ego = ego;
            for view in View::ALL {
                target.renderer_mut().set_culling(false);
                let (whole, all) = target.render(&task, view, &frame).unwrap();
                target.renderer_mut().set_culling(true);
                let (culled, drawn) = target.render(&task, view, &frame).unwrap();
                assert!(whole.rgba == culled.rgba, "{name} {view:?} at {ego:?}: culling changed the picture");
                assert!(
                    drawn.triangles < all.triangles * 3 / 4,
                    "{name} {view:?}: {} of {} triangles drawn with culling",
                    drawn.triangles,
                    all.triangles
                );
            }
        }
    }
}

/// Both tasks at their start (seed 0) drawn from `view` at 640×360, with
/// the target for more views of the same frame.
fn at_start(view: View, mut check: impl FnMut(&str, &Arc<Task>, &FrameState, Image, &mut Offscreen)) {
    let assets = assets();
    let mut target = offscreen(640, 360);
    for name in ["t1-straight", "t2-curve"] {
        let task = assets.task(name).unwrap();
        let frame = FrameState::at_start(&task, 0);
        let (img, _) = target.render(&task, view, &frame).unwrap();
        check(name, &task, &frame, img, &mut target);
    }
}

#[test]
fn bev_puts_the_red_target_and_green_start_where_they_project() {
    let (w, h) = (640, 360);
    at_start(View::Bev, |name, task, frame, img, _| {
        let cam = Camera::new(View::Bev, task, frame.ego, w, h);
        for (pose, pred, what) in
            [(task.target_pose, is_red as fn([u8; 4]) -> bool, "red target"), (task.start_pose, is_green, "green start")]
        {
            let (x, y) = cam.project([pose.x_m, pose.y_m, 0.0], w, h).unwrap();
            let p = img.pixel(x as u32, y as u32);
            assert!(pred(p), "{name}: the {what} marker's pixel ({x:.0}, {y:.0}) is {p:?}");
        }
        // The rest of the picture is not red or green: the markers are where they belong.
        assert!(share(&img, 0..h, is_red) < 0.02, "{name}: too much red");
    });
}

#[test]
fn driver_view_is_road_below_and_sky_above() {
    let h = 360;
    at_start(View::Driver, |name, task, frame, img, target| {
        let road = share(&img, h / 2..h, is_asphalt);
        let sky = share(&img, 0..h / 4, is_sky);
        assert!(road > 0.5, "{name}: lower half is {:.0}% road", 100.0 * road);
        assert!(sky > 0.5, "{name}: upper quarter is {:.0}% sky", 100.0 * sky);
        // The chase view shows the ego car; the driver's view does not (we sit in it).
        let (chase, _) = target.render(task, View::Chase, frame).unwrap();
        assert!(share(&chase, 0..h, is_ego_paint) > 0.01);
        assert!(share(&img, 0..h, is_ego_paint) < 0.001);
    });
}

fn sample_dataset() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample")
}

/// The first t2-curve episode of the shipped sample and a frame well into it.
fn recorded_t2() -> (u64, usize, Arc<Task>, una::dataset::schema::Frame, Vec<[f64; 2]>) {
    let store = Store::open_read(&sample_dataset()).unwrap();
    let meta = store.episodes().iter().find(|e| e.scenario == "t2-curve").expect("a t2 episode in the sample");
    let episode = store.read_episode(meta.episode_index).unwrap();
    let k = episode.frames.len() * 2 / 3;
    let trail = episode.frames[..=k].iter().map(|f| [f.vehicle[0], f.vehicle[1]]).collect();
    (meta.episode_index, k, assets().task("t2-curve").unwrap(), episode.frames[k].clone(), trail)
}

#[test]
fn a_recorded_frame_renders_with_the_car_where_the_dataset_put_it() {
    let (episode, k, task, frame, trail) = recorded_t2();
    let (w, h) = (1280, 720);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let o = Command::new(env!("CARGO_BIN_EXE_una"))
        .args(["render", "--dataset"])
        .arg(sample_dataset())
        .args(["--episode", &episode.to_string(), "--frame", &k.to_string(), "--view", "bev", "--out"])
        .arg(&out)
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("bev view of t2-curve"));
    let img = Image::load_png(&out).unwrap();
    assert_eq!((img.width, img.height), (w, h));
    let cam = Camera::new(View::Bev, &task, task.start_pose, w, h);
    let (x, y) = cam.project([frame.vehicle[0], frame.vehicle[1], 1.0], w, h).unwrap();
    let p = img.pixel(x as u32, y as u32);
    assert!(is_ego_paint(p), "the recorded car's pixel ({x:.0}, {y:.0}) is {p:?}");
    // It has left the start, where now only the marker and road are.
    let moved = (frame.vehicle[0] - task.start_pose.x_m).hypot(frame.vehicle[1] - task.start_pose.y_m);
    assert!(moved > 20.0, "the frame is {moved:.1} m from the start");
    let (sx, sy) = cam.project([task.start_pose.x_m, task.start_pose.y_m, 0.0], w, h).unwrap();
    assert!(!is_ego_paint(img.pixel(sx as u32, sy as u32)));
    // The trail is drawn: the halfway point of the driven path is trail-blue.
    let mid = trail[trail.len() / 2];
    let (tx, ty) = cam.project([mid[0], mid[1], 0.0], w, h).unwrap();
    let t = img.pixel(tx as u32, ty as u32);
    assert!(t[2] > 150 && t[2] > t[0] + 80, "trail pixel {t:?}");
    // The same frame through the library is the same picture.
    let mut target = offscreen(w, h);
    let state = FrameState::from_recorded(&task, &frame.vehicle, &frame.traffic, trail);
    let (lib, _) = target.render(&task, View::Bev, &state).unwrap();
    assert!(lib.diff(&img, PIXEL_THRESHOLD).unwrap().differing_share < MAX_DIFFERING_SHARE);
}

fn assert_clean_error(o: &std::process::Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err:?}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
}

#[test]
fn una_render_writes_a_png_of_the_requested_size_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let o = una(&["render", "--scenario", "t2-curve", "--view", "chase", "--width", "200", "--height", "120"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = Image::load_png(&dir.path().join("t2-curve-chase.png")).unwrap();
    assert_eq!((img.width, img.height), (200, 120));

    let sample = sample_dataset();
    let sample = sample.to_str().unwrap();
    // A usage error is clap's (with its hint line), never a panic.
    let o = una(&["render", "--view", "top"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && !err.contains("panicked") && err.contains("unknown view 'top'"), "{err}");
    assert_clean_error(&una(&["render", "--scenario", "t9-nowhere"], dir.path()), "t9-nowhere");
    assert_clean_error(&una(&["render", "--width", "0"], dir.path()), "frame size 0x720");
    assert_clean_error(&una(&["render", "--dataset", "no/such/dataset"], dir.path()), "no/such/dataset");
    assert_clean_error(&una(&["render", "--dataset", sample, "--episode", "99"], dir.path()), "no episode 99");
    assert_clean_error(&una(&["render", "--dataset", sample, "--frame", "100000"], dir.path()), "no frame 100000");
    assert_clean_error(&una(&["render", "--dataset", sample, "--scenario", "t2-curve"], dir.path()), "recorded in 't1-straight'");
    let o = Command::new(env!("CARGO_BIN_EXE_una"))
        .args(["render", "--out", "x.png"])
        .current_dir(dir.path())
        .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
        .env("UNA_ADAPTER", "no-such-gpu")
        .output()
        .unwrap();
    assert_clean_error(&o, "no graphics adapter matches UNA_ADAPTER='no-such-gpu'");
    assert!(!dir.path().join("x.png").exists());
}

#[test]
fn without_a_runtime_dir_the_binary_makes_a_private_one_and_mesa_stays_quiet() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let render = |runtime: Option<&Path>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_una"));
        c.args(["render", "--width", "64", "--height", "48", "--out", "x.png"])
            .current_dir(dir.path())
            .env("UNA_ASSETS", Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
            .env("TMPDIR", tmp.path());
        match runtime {
            Some(r) => c.env("XDG_RUNTIME_DIR", r),
            None => c.env_remove("XDG_RUNTIME_DIR"),
        };
        c.output().unwrap()
    };
    let private = || {
        std::fs::read_dir(tmp.path())
            .unwrap()
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with("una-runtime-"))
            .map(|e| e.path())
            .collect::<Vec<_>>()
    };
    // The user's own runtime folder is left alone.
    let own = tempfile::tempdir().unwrap();
    let o = render(Some(own.path()));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(private().is_empty(), "made one beside the user's own: {:?}", private());
    // Without one, Mesa's "XDG_RUNTIME_DIR is invalid or not set" lines do not appear.
    for _ in 0..2 {
        let o = render(None);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
        let made = private();
        assert_eq!(made.len(), 1, "{made:?}");
        let mode = std::fs::metadata(&made[0]).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o700, "{mode:o}");
    }
}
