//! The hinted (amortised O(1)) road projection agrees with a full search.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn hinted_projection_matches_brute_force_on_random_points() {
    let town = common::assets().town("town05").expect("town loads");
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut checked = 0;
    for (ri, road) in town.roads.iter().enumerate() {
        for _ in 0..2000 {
            let s = rng.random_range(0.0..road.length_m);
            let d = rng.random_range(-12.0..12.0);
            let (seg, t) = road.segment_at_s(s, 0);
            let p = road.segments[seg].offset_pose_at(t, d);
            let truth = road.project_brute_force(ri, p.x_m, p.y_m);
            // A hint off by one segment either way, as after a step across a joint.
            let n = road.segments.len();
            let hint = (seg + n + rng.random_range(0..3) - 1) % n;
            let fast = road.project_near(ri, hint, p.x_m, p.y_m);
            assert!((fast.dist2_m2 - truth.dist2_m2).abs() < 1e-6, "road {ri} s {s} d {d}: {fast:?} vs {truth:?}");
            assert!((fast.d_m - truth.d_m).abs() < 1e-6);
            let ds = (fast.s_m - truth.s_m).abs();
            assert!(ds < 1e-6 || (ds - road.length_m).abs() < 1e-6, "s {} vs {}", fast.s_m, truth.s_m);
            // And both recover the point's construction.
            assert!((truth.d_m - d).abs() < 1e-6, "d {} vs {d}", truth.d_m);
            checked += 1;
        }
    }
    assert_eq!(checked, 6000);
}

#[test]
fn a_far_hint_falls_back_to_the_full_search() {
    let town = common::assets().town("town05").expect("town loads");
    let road = &town.roads[0];
    let p = road.segments[0].offset_pose_at(100.0, -1.75);
    let fast = road.project_near(0, 4, p.x_m, p.y_m);
    assert_eq!(fast.segment, 0);
    assert!((fast.s_m - 100.0).abs() < 1e-9 && (fast.d_m + 1.75).abs() < 1e-9);
}

#[test]
fn lane_arc_length_round_trips_through_poses() {
    let town = common::assets().town("town05").expect("town loads");
    let cs = town.cross_section;
    for road in &town.roads {
        for lane in road.lane_numbers().collect::<Vec<_>>() {
            let total = road.lane_length_m(lane).expect("lane exists");
            // Lane length = reference length − offset × total turning (2π on a ring, left positive).
            let expected = road.length_m - cs.lane_offset_m(lane) * std::f64::consts::TAU;
            assert!((total - expected).abs() < 1e-6, "lane {lane}: {total} vs {expected}");
            let mut hint = 0;
            for k in 0..200 {
                let lane_s = total * f64::from(k) / 200.0;
                let (pose, seg) = road.lane_pose(lane, lane_s, hint).expect("pose");
                hint = seg;
                let proj = road.project_brute_force(0, pose.x_m, pose.y_m);
                assert!((proj.d_m - cs.lane_offset_m(lane)).abs() < 1e-6);
                let back = road.lane_s(lane, proj.segment, proj.t_m).expect("lane s");
                let diff = (back - lane_s).abs();
                assert!(diff < 1e-6 || (diff - total).abs() < 1e-6, "lane {lane}: {lane_s} -> {back}");
            }
        }
    }
}

#[test]
fn tracking_a_moving_point_with_hints_never_disagrees() {
    let town = common::assets().town("town05").expect("town loads");
    let road = &town.roads[2];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut proj = road.project_brute_force(2, road.segments[0].x0_m, road.segments[0].y0_m - 1.75);
    let mut s = 0.0;
    let mut d: f64 = -1.75;
    while s < 2.0 * road.length_m {
        s += 0.15;
        d = (d + rng.random_range(-0.05..0.05)).clamp(-6.5, 6.5);
        let (seg, t) = road.segment_at_s(s, proj.segment);
        let p = road.segments[seg].offset_pose_at(t, d);
        proj = road.project_near(2, proj.segment, p.x_m, p.y_m);
        let truth = road.project_brute_force(2, p.x_m, p.y_m);
        assert!((proj.d_m - truth.d_m).abs() < 1e-9 && (proj.dist2_m2 - truth.dist2_m2).abs() < 1e-9);
    }
}

#[test]
fn a_town_with_meaningless_numbers_is_refused_naming_them() {
    let dir = tempfile::tempdir().expect("tempdir");
    let shipped = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/towns/town05.toml")).expect("read");
    for (from, to, want) in [
        ("kerb_width_m = 0.2", "kerb_width_m = -0.2", "cross-section: kerb_width_m = -0.2 must be a number at least 0"),
        ("pavement_width_m = 3.0", "pavement_width_m = nan", "cross-section: pavement_width_m = NaN must be a number at least 0"),
        ("start_m = [0.0, 0.0]", "start_m = [nan, 0.0]", "road 'block-a': start_m and heading_deg must be finite numbers"),
    ] {
        assert!(shipped.contains(from), "{from}");
        let path = dir.path().join("town.toml");
        std::fs::write(&path, shipped.replacen(from, to, 1)).expect("write");
        let e = common::assets().town(path.to_str().expect("utf-8")).expect_err("refused").to_string();
        assert!(e.starts_with(&path.display().to_string()) && e.ends_with(want), "{e}");
    }
}
