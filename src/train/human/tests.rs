//! The human model's own tests: saves that refuse bad or mixed files,
//! refits that never lose the previous model, sizes checked before a build.

#![allow(clippy::expect_used)]

use super::*;

/// Multiplies every float parameter by NaN.
struct Poison;

impl burn::module::ModuleMapper for Poison {
    fn map_float<const D: usize>(&mut self, param: burn::module::Param<Tensor<D>>) -> burn::module::Param<Tensor<D>> {
        param.map(|t| t.mul_scalar(f32::NAN))
    }
}

#[test]
fn an_unfitted_model_saves_and_loads_with_no_validation_loss() {
    let device = super::super::device::training_device();
    let names: Vec<String> = (0..4).map(|i| format!("o{i}")).collect();
    let m = HumanModel::new(4, &names, "layout", HumanFitConfig { hidden: 16, ..HumanFitConfig::default() }, &device);
    let dir = tempfile::tempdir().expect("temp dir");
    m.save(dir.path()).expect("save");
    let text = std::fs::read_to_string(dir.path().join("meta.json")).expect("meta.json");
    assert!(text.contains("\"validation_loss\": null"), "{text}");
    let back = HumanModel::load(dir.path(), "layout", &device).expect("an unfitted model loads");
    assert!(back.meta.validation_loss.is_nan());
    assert_eq!(back.predict(&[0.1, 0.2, 0.3, 0.4], 1), m.predict(&[0.1, 0.2, 0.3, 0.4], 1));
}

#[test]
fn a_model_whose_network_holds_nan_is_refused_naming_the_file() {
    let device = super::super::device::training_device();
    let names: Vec<String> = (0..4).map(|i| format!("o{i}")).collect();
    let fit = HumanFitConfig { hidden: 16, ..HumanFitConfig::default() };
    let mut m = HumanModel::new(4, &names, "layout", fit, &device);
    let dir = tempfile::tempdir().expect("temp dir");
    m.save(dir.path()).expect("save");
    HumanModel::load(dir.path(), "layout", &device).expect("a sound model loads");
    m.net = m.net.clone().map(&mut Poison);
    m.save(dir.path()).expect("save");
    let e = HumanModel::load(dir.path(), "layout", &device).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("model.bpk") && e.contains("NaN"), "{e}");
}

#[test]
fn weights_and_metadata_of_two_saves_are_refused_together() {
    let device = super::super::device::training_device();
    let names: Vec<String> = (0..4).map(|i| format!("o{i}")).collect();
    let fit = |seed| HumanFitConfig { hidden: 16, seed, ..HumanFitConfig::default() };
    let (a, b) = (tempfile::tempdir().expect("temp dir"), tempfile::tempdir().expect("temp dir"));
    HumanModel::new(4, &names, "layout", fit(1), &device).save(a.path()).expect("save");
    HumanModel::new(4, &names, "layout", fit(2), &device).save(b.path()).expect("save");
    HumanModel::load(a.path(), "layout", &device).expect("a whole save loads");
    // What a refit killed between its two files leaves: the new
    // weights next to the old metadata.
    std::fs::copy(b.path().join("model.bpk"), a.path().join("model.bpk")).expect("copy");
    let e = HumanModel::load(a.path(), "layout", &device).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("model.bpk") && e.contains("cut short"), "{e}");
    // A model saved before the checksum (no `model_crc32`) still loads.
    let meta = a.path().join("meta.json");
    let mut old: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta).expect("meta")).expect("json");
    old.as_object_mut().expect("object").remove("model_crc32").expect("the save wrote one");
    std::fs::write(&meta, old.to_string()).expect("write");
    HumanModel::load(a.path(), "layout", &device).expect("an older model loads");
}

#[test]
fn a_refit_keeps_the_previous_model_until_the_new_one_is_whole() {
    let device = super::super::device::training_device();
    let names: Vec<String> = (0..4).map(|i| format!("o{i}")).collect();
    let fit = |seed| HumanFitConfig { hidden: 16, seed, ..HumanFitConfig::default() };
    let (a, b) = (HumanModel::new(4, &names, "layout", fit(1), &device), HumanModel::new(4, &names, "layout", fit(2), &device));
    let (da, db) = (tempfile::tempdir().expect("temp dir"), tempfile::tempdir().expect("temp dir"));
    a.save(da.path()).expect("save");
    b.save(db.path()).expect("save");
    let obs = [0.1, 0.2, 0.3, 0.4];
    let predicts = |dir: &Path| HumanModel::load(dir, "layout", &device).expect("loads").predict(&obs, 1);
    assert_ne!(a.predict(&obs, 1), b.predict(&obs, 1));
    assert!(!da.path().join(NEXT_WEIGHTS).exists(), "a whole save leaves no new weights aside");
    // Refit cut short before its commit: the new weights lie aside, the
    // old model is what loads.
    std::fs::copy(db.path().join("model.bpk"), da.path().join(NEXT_WEIGHTS)).expect("copy");
    assert_eq!(predicts(da.path()), a.predict(&obs, 1));
    // Cut short after its commit (meta.json replaced): the new one loads.
    std::fs::copy(db.path().join("meta.json"), da.path().join("meta.json")).expect("copy");
    assert_eq!(predicts(da.path()), b.predict(&obs, 1));
    // A later save first finishes that swap, so that a crash of its own
    // before its commit leaves the committed model whole.
    finish_save(da.path()).expect("finish");
    assert!(!da.path().join(NEXT_WEIGHTS).exists());
    assert_eq!(std::fs::read(da.path().join("model.bpk")).expect("model"), std::fs::read(db.path().join("model.bpk")).expect("b"));
    assert_eq!(predicts(da.path()), b.predict(&obs, 1));
    // A first save cut short after its commit: no model.bpk yet.
    let dc = tempfile::tempdir().expect("temp dir");
    b.save(dc.path()).expect("save");
    std::fs::rename(dc.path().join("model.bpk"), dc.path().join(NEXT_WEIGHTS)).expect("rename");
    assert_eq!(predicts(dc.path()), b.predict(&obs, 1));
    // Two saves in a row, the second cut short before its commit: the
    // first one stays what loads.
    let (dd, de) = (tempfile::tempdir().expect("temp dir"), tempfile::tempdir().expect("temp dir"));
    let c = HumanModel::new(4, &names, "layout", fit(3), &device);
    c.save(de.path()).expect("save");
    a.save(dd.path()).expect("save");
    b.save(dd.path()).expect("save");
    std::fs::copy(de.path().join("model.bpk"), dd.path().join(NEXT_WEIGHTS)).expect("copy");
    assert_eq!(predicts(dd.path()), b.predict(&obs, 1));
    assert_ne!(c.predict(&obs, 1), b.predict(&obs, 1));
    // A save whose commit fails (meta.json cannot be replaced: its
    // temporary file's name is taken by a folder) leaves the old model
    // whole: its weights are written aside, not over model.bpk.
    std::fs::create_dir(dd.path().join("meta.json.tmp")).expect("mkdir");
    assert!(c.save(dd.path()).is_err());
    assert_eq!(std::fs::read(dd.path().join("model.bpk")).expect("model"), std::fs::read(db.path().join("model.bpk")).expect("b"));
    assert_eq!(predicts(dd.path()), b.predict(&obs, 1));
}

#[test]
fn sizes_in_a_models_metadata_are_checked_before_it_is_built() {
    let device = super::super::device::training_device();
    let names: Vec<String> = (0..4).map(|i| format!("o{i}")).collect();
    let dir = tempfile::tempdir().expect("temp dir");
    HumanModel::new(4, &names, "layout", HumanFitConfig { hidden: 16, ..HumanFitConfig::default() }, &device)
        .save(dir.path())
        .expect("save");
    let meta = dir.path().join("meta.json");
    let good: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta).expect("meta")).expect("json");
    let cases: [(&str, serde_json::Value, &str); 5] = [
        ("/config/hidden", 0.into(), "hidden = 0"),
        ("/config/hidden", (1u64 << 40).into(), "more than this machine's"),
        ("/obs_dim", 0.into(), "obs_dim 0"),
        ("/act_dim", 3.into(), "act_dim 3"),
        ("/masked_indices", serde_json::json!([9]), "masked index 9 is past"),
    ];
    for (at, value, needle) in cases {
        let mut bad = good.clone();
        *bad.pointer_mut(at).expect(at) = value;
        std::fs::write(&meta, bad.to_string()).expect("write");
        let e = HumanModel::load(dir.path(), "layout", &device).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("meta.json") && e.contains(needle), "{at}: {e}");
    }
    // A driving model must have the driving layout's 24 inputs.
    let hash = format!("{:016x}", crate::env::observation_layout_hash());
    let mut bad = good.clone();
    bad["observation_layout_hash"] = hash.clone().into();
    std::fs::write(&meta, bad.to_string()).expect("write");
    let e = HumanModel::load(dir.path(), &hash, &device).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("obs_dim 4 / act_dim 2: this layout has 24 / 2"), "{e}");
}
