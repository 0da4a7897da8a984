//! The home screen of `una drive`: pick or create the driver (a study's
//! drivers are named profiles, kept in `$XDG_CONFIG_HOME/una/drivers.toml`
//! and merged with the drivers already in the dataset), the scenario, the
//! number of episodes, the dataset folder and the input device.

use std::path::{Path, PathBuf};

use egui::RichText;
use serde::{Deserialize, Serialize};

use super::inputs::InputSpec;
use crate::dataset::Store;

/// Why the roster was not saved.
#[derive(Debug, thiserror::Error)]
pub enum RosterError {
    /// Neither `XDG_CONFIG_HOME` nor `HOME` says where to.
    #[error("no config directory (set HOME or XDG_CONFIG_HOME)")]
    NoConfigDir,
    /// The roster saved before could not be read ([`DriverRoster::unreadable`]).
    #[error("{0} (the file is kept as it is: fix or remove it to save new drivers)")]
    Unreadable(String),
    /// The roster does not serialise.
    #[error(transparent)]
    Toml(#[from] toml::ser::Error),
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] crate::dataset::DatasetError),
}

/// The named drivers of a study.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DriverRoster {
    /// Driver names, in the order they were created.
    pub drivers: Vec<String>,
    /// Why the saved roster could not be read (a file gone bad, or one
    /// this user cannot read), as `FILE:LINE:COL: what`. Saving then
    /// refuses to replace that file, whose names would be lost.
    #[serde(skip)]
    pub unreadable: Option<String>,
}

impl DriverRoster {
    /// Where the roster lives.
    #[must_use]
    pub fn path() -> Option<PathBuf> {
        crate::input::profile::user_profile_dir().and_then(|d| d.parent().map(|p| p.join("drivers.toml")))
    }

    /// The saved roster plus every driver already in `dataset` (if it exists).
    #[must_use]
    pub fn load(dataset: &Path) -> Self {
        Self::load_from(Self::path().as_deref(), dataset)
    }

    /// [`DriverRoster::load`] with the roster's file at `path` (none: no
    /// config directory). A file that is missing is an empty roster; one
    /// that cannot be read or parsed is left alone and said so in
    /// [`DriverRoster::unreadable`].
    #[must_use]
    pub fn load_from(path: Option<&Path>, dataset: &Path) -> Self {
        let mut r = match path.map(|p| (p, std::fs::read_to_string(p))) {
            Some((p, Ok(text))) => {
                crate::config::parse_toml(p, &text).unwrap_or_else(|e| Self { drivers: Vec::new(), unreadable: Some(e.to_string()) })
            }
            Some((p, Err(e))) if e.kind() != std::io::ErrorKind::NotFound => {
                Self { drivers: Vec::new(), unreadable: Some(format!("{}: cannot read: {e}", p.display())) }
            }
            _ => Self::default(),
        };
        if let Ok(store) = Store::open_read(dataset) {
            for e in store.episodes() {
                r.add(&e.driver);
            }
        }
        r
    }

    /// Adds a name if it is new; returns whether it was.
    pub fn add(&mut self, name: &str) -> bool {
        let n = name.trim();
        if n.is_empty() || self.drivers.iter().any(|d| d == n) {
            return false;
        }
        self.drivers.push(n.to_owned());
        true
    }

    /// Saves the roster.
    ///
    /// # Errors
    /// When there is no config directory or it cannot be written.
    pub fn save(&self) -> Result<(), RosterError> {
        self.save_to(&Self::path().ok_or(RosterError::NoConfigDir)?)
    }

    /// Saves the roster into `path`, atomically (a temporary file renamed).
    ///
    /// # Errors
    /// When the file cannot be written, or the roster saved there before
    /// could not be read (it is kept as it is).
    pub fn save_to(&self, path: &Path) -> Result<(), RosterError> {
        if let Some(why) = &self.unreadable {
            return Err(RosterError::Unreadable(why.clone()));
        }
        let text = toml::to_string(self)?;
        Ok(crate::dataset::store::write_atomic(path, text.as_bytes())?)
    }
}

/// What the home screen holds.
#[derive(Debug, Clone, PartialEq)]
pub struct HomeState {
    /// Known drivers.
    pub roster: DriverRoster,
    /// The chosen driver.
    pub driver: String,
    /// A name typed for a new driver.
    pub new_driver: String,
    /// Scenario names.
    pub scenarios: Vec<String>,
    /// The chosen scenario.
    pub scenario: String,
    /// Episodes to record.
    pub episodes: u32,
    /// The dataset folder.
    pub dataset: String,
    /// Input sources to choose from.
    pub inputs: Vec<InputSpec>,
    /// The chosen one (index into `inputs`).
    pub input: usize,
    /// The last problem (shown in red).
    pub error: Option<String>,
}

/// What the user asked for on the home screen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HomeAction {
    /// Start recording.
    Start,
    /// Save the roster (a driver was created).
    SaveRoster,
}

/// Draws the home screen.
pub fn home_ui(ui: &mut egui::Ui, st: &mut HomeState) -> Option<HomeAction> {
    let mut action = None;
    ui.heading("una drive — record demonstrations");
    ui.add_space(8.0);
    egui::Grid::new("home-grid").num_columns(2).spacing([16.0, 10.0]).show(ui, |ui| {
        let l = ui.label("Driver");
        ui.horizontal(|ui| {
            egui::ComboBox::from_id_salt("driver")
                .selected_text(if st.driver.is_empty() { "(choose)" } else { st.driver.as_str() })
                .show_ui(ui, |ui| {
                    for d in &st.roster.drivers {
                        ui.selectable_value(&mut st.driver, d.clone(), d);
                    }
                })
                .response
                .labelled_by(l.id);
            let n = ui.label("New driver");
            ui.add(egui::TextEdit::singleline(&mut st.new_driver).hint_text("name").desired_width(140.0)).labelled_by(n.id);
            if ui.button("Create driver").clicked() {
                if st.roster.add(&st.new_driver) {
                    st.driver = st.new_driver.trim().to_owned();
                    st.new_driver.clear();
                    action = Some(HomeAction::SaveRoster);
                } else {
                    st.error = Some(format!("'{}' is empty or already a driver", st.new_driver.trim()));
                }
            }
        });
        ui.end_row();
        let l = ui.label("Scenario");
        egui::ComboBox::from_id_salt("scenario")
            .selected_text(st.scenario.as_str())
            .show_ui(ui, |ui| {
                for s in &st.scenarios {
                    ui.selectable_value(&mut st.scenario, s.clone(), s);
                }
            })
            .response
            .labelled_by(l.id);
        ui.end_row();
        let l = ui.label("Episodes");
        ui.add(egui::DragValue::new(&mut st.episodes).range(1..=1000)).labelled_by(l.id);
        ui.end_row();
        let l = ui.label("Dataset folder");
        ui.add(egui::TextEdit::singleline(&mut st.dataset).desired_width(320.0)).labelled_by(l.id);
        ui.end_row();
        let l = ui.label("Input");
        let chosen = st.inputs.get(st.input).map(InputSpec::label).unwrap_or_default();
        egui::ComboBox::from_id_salt("input")
            .selected_text(chosen)
            .width(320.0)
            .show_ui(ui, |ui| {
                for (i, spec) in st.inputs.iter().enumerate() {
                    ui.selectable_value(&mut st.input, i, spec.label());
                }
            })
            .response
            .labelled_by(l.id);
        ui.end_row();
    });
    ui.add_space(12.0);
    if ui.add(egui::Button::new(RichText::new("Start recording").size(20.0))).clicked() {
        if st.driver.trim().is_empty() {
            st.error = Some("choose or create a driver first".to_owned());
        } else if st.dataset.trim().is_empty() {
            st.error = Some("name a dataset folder".to_owned());
        } else {
            st.error = None;
            action = Some(HomeAction::Start);
        }
    }
    ui.add_space(8.0);
    ui.label(
        RichText::new("Keys: Enter start · Space pause · E end episode · Backspace discard · R re-record last · V camera · Esc quit")
            .weak(),
    );
    if let Some(e) = &st.error {
        ui.colored_label(egui::Color32::from_rgb(220, 60, 50), e);
    }
    action
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::DriverRoster;

    #[test]
    fn a_roster_round_trips_and_one_that_cannot_be_read_is_never_replaced() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("una/drivers.toml");
        let no_dataset = dir.path().join("no-dataset");
        let mut r = DriverRoster::load_from(Some(&path), &no_dataset);
        assert_eq!(r, DriverRoster::default(), "no file yet: an empty roster");
        assert!(r.add("ann") && r.add(" ben ") && !r.add("ann"));
        r.save_to(&path).expect("save");
        assert_eq!(DriverRoster::load_from(Some(&path), &no_dataset).drivers, ["ann", "ben"]);
        // A file gone bad is said so, line and column, and kept: a save,
        // which would write only the drivers it could read, is refused.
        let bad = "drivers = [\"ann\", \"ben\"\n";
        std::fs::write(&path, bad).expect("write");
        let mut r = DriverRoster::load_from(Some(&path), &no_dataset);
        let why = r.unreadable.clone().expect("unreadable");
        assert!(why.starts_with(&format!("{}:1:", path.display())) && why.contains("unclosed array"), "{why}");
        assert!(r.drivers.is_empty() && r.add("carla"));
        let e = r.save_to(&path).expect_err("refused").to_string();
        assert!(e.contains("kept as it is") && e.contains("drivers.toml"), "{e}");
        assert_eq!(std::fs::read_to_string(&path).expect("read"), bad);
        assert!(!path.with_extension("toml.tmp").exists());
    }
}
