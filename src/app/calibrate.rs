//! `una calibrate`: lists the devices gilrs sees, shows every raw axis and
//! button live, walks the user through steering, throttle, brake, clutch
//! and the takeover button ([`crate::input::calibrate`]), and saves a wheel
//! profile (TOML) in the user's config directory.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use egui::RichText;

use crate::input::calibrate::{Calibration, Step};
use crate::input::codes::{abs_name, btn_name};
use crate::input::gilrs_backend::{DeviceInfo, Devices};
use crate::input::mapping::RawEvent;
use crate::input::profile::{DeviceMatch, Profiles, ROTATION_RANGE_DEG, WheelProfile};
use crate::input::wheel_driver::DriverState;

/// What `una calibrate` was asked to do.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// Profile to start from (buttons, force feedback, rotation).
    pub base: Option<WheelProfile>,
    /// Name of the new profile.
    pub name: String,
    /// Folder it is saved in.
    pub out_dir: PathBuf,
    /// Assets folder whose presets say which profile reads each device
    /// today (none: not shown).
    pub assets_dir: Option<PathBuf>,
    /// Where sysfs is (`/sys`): the wheel driver's settings are read there.
    pub sys_root: PathBuf,
}

/// The calibration screen's state (independent of the device backend).
#[derive(Debug, Clone)]
pub struct CalibrateState {
    /// Devices to choose from.
    pub devices: Vec<DeviceInfo>,
    /// The chosen device's id.
    pub selected: Option<usize>,
    /// Latest raw value of each axis of the chosen device.
    pub axes: BTreeMap<u16, f64>,
    /// Buttons held.
    pub buttons: BTreeSet<u16>,
    /// The walk-through.
    pub calibration: Calibration,
    /// Profile name.
    pub name: String,
    /// Lock-to-lock rotation the user set on the wheel, degrees.
    pub rotation_deg: f64,
    /// Where settings not calibrated come from.
    pub base: Option<WheelProfile>,
    /// Folder the profile is saved in.
    pub out_dir: PathBuf,
    /// The last message.
    pub message: Option<String>,
    /// Where the profile was saved.
    pub saved: Option<PathBuf>,
    /// By device id, the profile `--input wheel` reads that device through
    /// today (a preset or the user's own); a device not here has none and
    /// is read as a gamepad.
    pub reads_as: BTreeMap<usize, String>,
    /// The user's profile files (or presets) that do not load, and where,
    /// which `--input wheel` refuses to start with.
    pub broken_profiles: Option<String>,
    /// Where sysfs is.
    pub sys_root: PathBuf,
    /// What the chosen device's driver says (rotation range, combined pedals).
    pub driver: DriverState,
}

impl CalibrateState {
    /// A fresh walk-through over `devices`.
    #[must_use]
    pub fn new(devices: Vec<DeviceInfo>, opts: &CalibrateOptions) -> Self {
        let selected = devices.iter().find(|d| d.connected).map(|d| d.id);
        let mut s = Self {
            devices,
            selected,
            axes: BTreeMap::new(),
            buttons: BTreeSet::new(),
            calibration: Calibration::new(BTreeMap::new()),
            name: opts.name.clone(),
            rotation_deg: opts.base.as_ref().map_or(900.0, |b| b.rotation_deg),
            base: opts.base.clone(),
            out_dir: opts.out_dir.clone(),
            message: None,
            saved: None,
            reads_as: BTreeMap::new(),
            broken_profiles: None,
            sys_root: opts.sys_root.clone(),
            driver: DriverState::default(),
        };
        s.restart();
        s
    }

    fn device(&self) -> Option<&DeviceInfo> {
        self.devices.iter().find(|d| Some(d.id) == self.selected)
    }

    /// Starts the walk-through over (on the chosen device's declared ranges
    /// and its driver's settings, read again).
    pub fn restart(&mut self) {
        let ranges = self
            .device()
            .map(|d| d.axes.iter().filter_map(|(c, r)| r.map(|(lo, hi)| (*c, (f64::from(lo), f64::from(hi))))).collect())
            .unwrap_or_default();
        self.driver = self.device().map(|d| DriverState::of_event_node(&self.sys_root, Path::new(&d.devpath))).unwrap_or_default();
        // The driver's range, else the profile's rotation as at the start
        // (not what another device's driver said).
        self.rotation_deg = self.driver.range_deg.unwrap_or_else(|| self.base.as_ref().map_or(900.0, |b| b.rotation_deg));
        self.calibration = Calibration::new(ranges);
        if let (Some(c), Some(folder)) = (self.driver.combined(), &self.driver.folder) {
            self.calibration.set_combined_pedals(c, &folder.join("combine_pedals").display().to_string());
        }
        for (c, v) in &self.axes {
            self.calibration.observe(RawEvent::Axis { code: *c, value: *v });
        }
        self.saved = None;
    }

    /// Takes an event from device `id` (others are ignored).
    pub fn observe(&mut self, id: usize, ev: RawEvent) {
        if Some(id) != self.selected {
            return;
        }
        match ev {
            RawEvent::Axis { code, value } => {
                self.axes.insert(code, value);
            }
            RawEvent::Button { code, pressed } => {
                if pressed {
                    self.buttons.insert(code);
                } else {
                    self.buttons.remove(&code);
                }
            }
            RawEvent::Disconnected => self.message = Some("the device was unplugged: plug it back in".to_owned()),
            RawEvent::Connected => self.message = None,
        }
        self.calibration.observe(ev);
    }

    fn save(&mut self) {
        let device = self.device().map_or_else(DeviceMatch::default, |d| DeviceMatch {
            vendor_id: d.vendor_id,
            product_ids: d.product_id.into_iter().collect(),
            name_contains: if d.vendor_id.is_none() { Some(d.name.clone()) } else { None },
        });
        let file = self.name.trim().to_lowercase().replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "-");
        let made = self.calibration.profile(self.name.trim(), self.rotation_deg, device, self.base.as_ref());
        match made {
            Ok(p) => {
                let path = self.out_dir.join(format!("{file}.toml"));
                match p.save(&path) {
                    Ok(()) => {
                        self.message = Some(format!("saved {} — use it with `una drive --input wheel:{file}`", path.display()));
                        self.saved = Some(path);
                    }
                    Err(e) => self.message = Some(format!("cannot save: {e}")),
                }
            }
            Err(e) => self.message = Some(e.to_string()),
        }
    }
}

/// Draws the calibration screen.
pub fn calibrate_ui(ui: &mut egui::Ui, st: &mut CalibrateState) {
    ui.heading("una calibrate — wheels and pedals");
    ui.add_space(6.0);
    if st.devices.is_empty() {
        ui.label("No wheel or gamepad found. Plug one in (it appears here), or drive with the keyboard: `una drive --input keyboard`.");
    }
    let mut restart = false;
    ui.horizontal(|ui| {
        let l = ui.label("Device");
        let name = st.device().map_or_else(|| "(none)".to_owned(), |d| d.name.clone());
        egui::ComboBox::from_id_salt("device")
            .selected_text(name)
            .width(360.0)
            .show_ui(ui, |ui| {
                for d in &st.devices {
                    let label = format!(
                        "{} [{:04x}:{:04x}]{}",
                        d.name,
                        d.vendor_id.unwrap_or(0),
                        d.product_id.unwrap_or(0),
                        if d.connected { "" } else { " (gone)" }
                    );
                    if ui.selectable_value(&mut st.selected, Some(d.id), label).clicked() {
                        restart = true;
                    }
                }
            })
            .response
            .labelled_by(l.id);
    });
    if let Some(d) = st.device() {
        match st.reads_as.get(&d.id) {
            Some(p) => ui.label(format!("Today `--input wheel` reads this device through the profile \"{p}\".")),
            None => ui.label("No profile is for this device yet: today `--input wheel` reads it as a gamepad."),
        };
    }
    if let Some(b) = &st.broken_profiles {
        ui.colored_label(ui.visuals().warn_fg_color, b);
    }
    if restart {
        st.axes.clear();
        st.restart();
    }
    if st.device().is_some() {
        ui.label(RichText::new("What the wheel's driver says").strong());
        for line in st.driver.describe(st.base.as_ref().map(|b| b.rotation_deg)) {
            ui.label(line);
        }
    }
    ui.separator();
    ui.columns(2, |cols| {
        let ui = &mut cols[0];
        ui.label(RichText::new("Raw axes").strong());
        let ranges: BTreeMap<u16, (i32, i32)> =
            st.device().map(|d| d.axes.iter().filter_map(|(c, r)| r.map(|r| (*c, r))).collect()).unwrap_or_default();
        for (code, v) in &st.axes {
            let (lo, hi) = ranges.get(code).map_or((0.0, 1.0), |(a, b)| (f64::from(*a), f64::from(*b)));
            let frac = if hi > lo { ((v - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 0.0 };
            ui.horizontal(|ui| {
                ui.monospace(format!("{:<12}", abs_name(*code)));
                ui.add(egui::ProgressBar::new(frac as f32).desired_width(180.0).text(format!("{v}")));
            });
        }
        ui.label(RichText::new("Buttons held").strong());
        let held: Vec<String> = st.buttons.iter().map(|b| btn_name(*b)).collect();
        ui.monospace(if held.is_empty() { "none".to_owned() } else { held.join(" ") });
        let ui = &mut cols[1];
        let step = st.calibration.step();
        ui.label(RichText::new(format!("Step: {step:?}")).strong());
        ui.label(step.instruction());
        if let Some(c) = st.calibration.candidate() {
            ui.label(format!("Detected {} (rest {}, now {}, {:.0}% of its range)", abs_name(c.code), c.rest, c.extreme, c.share * 100.0));
        }
        ui.horizontal(|ui| {
            if step != Step::Done && ui.button("Confirm").clicked() {
                match st.calibration.confirm() {
                    Ok(_) => st.message = None,
                    Err(e) => st.message = Some(e.to_string()),
                }
            }
            if matches!(step, Step::Clutch | Step::Takeover) && ui.button("Skip").clicked() {
                let _ = st.calibration.skip();
            }
            if ui.button("Start over").clicked() {
                st.restart();
            }
        });
        if step == Step::Done {
            ui.horizontal(|ui| {
                let l = ui.label("Name");
                ui.text_edit_singleline(&mut st.name).labelled_by(l.id);
            });
            ui.horizontal(|ui| {
                let l = ui.label("Rotation lock to lock (°)");
                ui.add(egui::DragValue::new(&mut st.rotation_deg).range(ROTATION_RANGE_DEG)).labelled_by(l.id);
            });
            if ui.button("Save profile").clicked() {
                st.save();
            }
        }
    });
    if let Some(m) = &st.message {
        ui.separator();
        ui.label(m);
    }
}

/// The `una calibrate` application.
pub struct CalibrateApp {
    devices: Option<Devices>,
    state: CalibrateState,
    saved: Arc<Mutex<Option<PathBuf>>>,
    assets_dir: Option<PathBuf>,
    /// The profile files as last read (at the start and after each save;
    /// none without an assets folder).
    profiles: Option<Profiles>,
}

/// By device id, the name of the profile that reads it today.
fn reads_as(profiles: Option<&Profiles>, devices: &[DeviceInfo]) -> BTreeMap<usize, String> {
    let Some(profiles) = profiles else { return BTreeMap::new() };
    devices.iter().filter_map(|d| profiles.matching(d.vendor_id, d.product_id, &d.name).map(|(_, p)| (d.id, p.name.clone()))).collect()
}

/// What `--input wheel` would refuse: the profile files that do not load.
fn broken_profiles_note(profiles: &Profiles) -> Option<String> {
    let b = profiles.broken();
    (!b.is_empty()).then(|| {
        let list = b.iter().map(|e| format!("wheel profile {e}")).collect::<Vec<_>>().join("\n");
        format!(
            "{list}\n`--input wheel` (una drive, una codrive) stops at this until it is fixed or removed; saving a calibration under its name replaces it."
        )
    })
}

impl CalibrateApp {
    /// Opens the input system (a failure is shown, not fatal).
    #[must_use]
    pub fn new(opts: CalibrateOptions, saved: Arc<Mutex<Option<PathBuf>>>) -> Self {
        let devices = Devices::open();
        let list = devices.as_ref().map(Devices::list).unwrap_or_default();
        let mut state = CalibrateState::new(list, &opts);
        if let Err(e) = &devices {
            state.message = Some(e.to_string());
        }
        let mut app = Self { devices: devices.ok(), state, saved, assets_dir: opts.assets_dir, profiles: None };
        app.reload_profiles();
        app
    }

    /// Reads the profile files (again) and what follows from them: which
    /// profile reads each device, and which files do not load.
    fn reload_profiles(&mut self) {
        self.profiles = self.assets_dir.as_deref().map(Profiles::load);
        self.state.reads_as = reads_as(self.profiles.as_ref(), &self.state.devices);
        self.state.broken_profiles = self.profiles.as_ref().and_then(broken_profiles_note);
    }
}

impl eframe::App for CalibrateApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if let Some(d) = &mut self.devices {
            for (id, ev) in d.poll() {
                if matches!(ev, RawEvent::Connected | RawEvent::Disconnected) {
                    self.state.devices = d.list();
                    self.state.reads_as = reads_as(self.profiles.as_ref(), &self.state.devices);
                    if self.state.selected.is_none() {
                        self.state.selected = self.state.devices.iter().find(|d| d.connected).map(|d| d.id);
                    }
                }
                self.state.observe(id, ev);
            }
        }
        let saved_before = self.state.saved.clone();
        egui::CentralPanel::default().show(ui, |ui| calibrate_ui(ui, &mut self.state));
        if self.state.saved != saved_before {
            // A new profile may be for the device, or may replace a broken one.
            self.reload_profiles();
        }
        if let Ok(mut s) = self.saved.lock() {
            s.clone_from(&self.state.saved);
        }
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(16));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_device_is_shown_with_the_profile_that_reads_it() {
        let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
        let device = DeviceInfo::plugged;
        let list = [device(1, "Logitech G920 Driving Force Racing Wheel", 0x046d, 0xc262), device(2, "Acme Racing Wheel", 0xfffe, 0x0001)];
        let r = reads_as(Some(&Profiles::load_in(None, &assets)), &list);
        assert_eq!(r.get(&1).map(String::as_str), Some("Logitech G920 / G923 (Xbox)"));
        assert!(!r.contains_key(&2), "{r:?}");
        assert!(reads_as(None, &list).is_empty());
    }

    #[test]
    fn a_broken_profile_is_named_on_the_calibrate_screen() {
        let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
        let user = tempfile::tempdir().expect("temp dir");
        assert_eq!(broken_profiles_note(&Profiles::load_in(Some(user.path()), &assets)), None);
        std::fs::write(user.path().join("mine.toml"), "name = \"mine\"\n[steering\n").expect("write");
        let note = broken_profiles_note(&Profiles::load_in(Some(user.path()), &assets)).unwrap_or_default();
        assert!(note.contains("mine.toml:2:") && note.contains("replaces it"), "{note}");
    }
}
