//! Wheel profiles: which raw axis and button codes a device reports for
//! steering, pedals and the app's commands, and how to turn raw values into
//! controls (range, inversion, dead zone, response curve, rotation range),
//! plus the force-feedback limits. A profile is a TOML file; presets ship in
//! `assets/wheels/`, and `una calibrate` saves new ones in the user's config
//! directory (`$XDG_CONFIG_HOME/una/wheels/`, else `~/.config/una/wheels/`).
//!
//! Codes are Linux input codes (`ABS_X`, `BTN_TRIGGER`, or numbers), as the
//! device reports them: wheels are not gamepads, so nothing here goes
//! through a gamepad layout.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::codes::{abs_code, abs_name, btn_code, btn_name};
use crate::config::{ConfigError, load_toml};

/// A Linux absolute-axis code (`ABS_*`), written by name in profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "CodeText", into = "CodeText")]
pub struct AxisCode(pub u16);

/// A Linux button code (`BTN_*`), written by name in profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "ButtonText", into = "ButtonText")]
pub struct ButtonCode(pub u16);

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum CodeText {
    Name(String),
    Number(u16),
}

#[derive(Serialize, Deserialize)]
#[serde(transparent)]
struct ButtonText(CodeText);

/// A code name in a profile that is no Linux input code.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodeError {
    /// Not an `ABS_*` name.
    #[error("unknown axis code '{0}' (ABS_X, ABS_Y, … or a number)")]
    Axis(String),
    /// Not a `BTN_*` name.
    #[error("unknown button code '{0}' (BTN_TRIGGER, … or a number)")]
    Button(String),
}

impl TryFrom<CodeText> for AxisCode {
    type Error = CodeError;
    fn try_from(t: CodeText) -> Result<Self, CodeError> {
        match t {
            CodeText::Number(n) => Ok(Self(n)),
            CodeText::Name(s) => abs_code(&s).map(Self).ok_or(CodeError::Axis(s)),
        }
    }
}

impl From<AxisCode> for CodeText {
    fn from(c: AxisCode) -> Self {
        Self::Name(abs_name(c.0))
    }
}

impl TryFrom<ButtonText> for ButtonCode {
    type Error = CodeError;
    fn try_from(t: ButtonText) -> Result<Self, CodeError> {
        match t.0 {
            CodeText::Number(n) => Ok(Self(n)),
            CodeText::Name(s) => btn_code(&s).map(Self).ok_or(CodeError::Button(s)),
        }
    }
}

impl From<ButtonCode> for ButtonText {
    fn from(c: ButtonCode) -> Self {
        Self(CodeText::Name(btn_name(c.0)))
    }
}

/// How one raw axis becomes a control value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisMap {
    /// The raw axis code.
    pub code: AxisCode,
    /// Raw values at the two ends of travel: full left and full right for
    /// steering, released and fully pressed for a pedal (before `invert`).
    pub range: [f64; 2],
    /// Flip the axis (pedals that report their maximum when released).
    #[serde(default)]
    pub invert: bool,
    /// Dead zone as a share of travel: around the centre for steering, at
    /// rest for pedals. The rest of the travel is rescaled to stay continuous.
    #[serde(default)]
    pub deadzone: f64,
    /// Response curve exponent: output = input^gamma (1 = linear, >1 finer
    /// control near rest or centre).
    #[serde(default = "one")]
    pub gamma: f64,
}

fn one() -> f64 {
    1.0
}

/// Which device a profile is for, to pick it automatically.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceMatch {
    /// USB vendor id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vendor_id: Option<u16>,
    /// USB product ids (any of them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub product_ids: Vec<u16>,
    /// A piece of the device name (case-insensitive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name_contains: Option<String>,
}

impl DeviceMatch {
    /// Whether a device with these ids and name is the one described.
    #[must_use]
    pub fn matches(&self, vendor: Option<u16>, product: Option<u16>, name: &str) -> bool {
        let ids = match (self.vendor_id, vendor) {
            (Some(v), Some(dv)) => v == dv && (self.product_ids.is_empty() || product.is_some_and(|p| self.product_ids.contains(&p))),
            (Some(_), None) => false,
            (None, _) => true,
        };
        let named = self.name_contains.as_ref().is_none_or(|n| name.to_lowercase().contains(&n.to_lowercase()));
        let anything = self.vendor_id.is_some() || self.name_contains.is_some();
        anything && ids && named
    }
}

/// Buttons bound to the app's commands.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ButtonMap {
    /// Held: the driver takes over from the co-driver.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub takeover: Option<ButtonCode>,
    /// Start the next episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<ButtonCode>,
    /// End the episode now and keep it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<ButtonCode>,
    /// Throw the episode in progress away.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discard: Option<ButtonCode>,
    /// Throw the last saved episode away and drive it again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rerecord: Option<ButtonCode>,
    /// Pause or resume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pause: Option<ButtonCode>,
    /// Next camera view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub view: Option<ButtonCode>,
}

/// Force-feedback settings and safety limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceFeedbackSettings {
    /// Use force feedback when the device has it.
    pub enabled: bool,
    /// Hard cap on the commanded force, as a share of the device's maximum.
    pub max_force: f64,
    /// Self-centring stiffness at standstill (force share per unit of wheel
    /// position, −1 … 1).
    pub centring_at_rest: f64,
    /// Self-centring stiffness at and above `reference_speed_mps`.
    pub centring: f64,
    /// Speed at which self-centring reaches `centring`.
    pub reference_speed_mps: f64,
    /// Size of the kerb / collision jolt (force share).
    pub jolt: f64,
    /// How long a jolt lasts, s.
    pub jolt_s: f64,
    /// Fastest change of the force, share per second (a ramp, never a step).
    pub ramp_per_s: f64,
}

impl Default for ForceFeedbackSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            max_force: 0.5,
            centring_at_rest: 0.05,
            centring: 0.6,
            reference_speed_mps: 15.0,
            jolt: 0.35,
            jolt_s: 0.12,
            ramp_per_s: 5.0,
        }
    }
}

/// Which pedal, if any, shares the throttle's axis. Logitech's drivers can
/// combine pedals (`combine_pedals` in sysfs, set by Oversteer): the
/// throttle's axis then reads `(255 + throttle − other) / 2` in raw units,
/// so its middle is both released, its pressed end full throttle and its
/// released end the other pedal fully pressed; the other pedal's own axis
/// reads a constant and is ignored.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CombinedPedals {
    /// Every pedal on its own axis.
    #[default]
    Off,
    /// The brake on the throttle's axis (`combine_pedals = 1`).
    Brake,
    /// The clutch on the throttle's axis (`new-lg4ff`'s `combine_pedals = 2`).
    Clutch,
}

impl CombinedPedals {
    /// Whether every pedal has its own axis.
    #[must_use]
    pub fn is_off(&self) -> bool {
        *self == Self::Off
    }

    /// The pedal that shares the throttle's axis, in words.
    #[must_use]
    pub fn pedal(self) -> &'static str {
        match self {
            Self::Off => "none",
            Self::Brake => "brake",
            Self::Clutch => "clutch",
        }
    }
}

/// A wheel (or gamepad) profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelProfile {
    /// Display name.
    pub name: String,
    /// The device it is for.
    #[serde(default)]
    pub device: DeviceMatch,
    /// The device's lock-to-lock rotation, degrees (900 for a G29 as shipped).
    pub rotation_deg: f64,
    /// Wheel rotation lock-to-lock that gives full steering in the
    /// simulator, degrees (default: `rotation_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steer_lock_deg: Option<f64>,
    /// Steering axis.
    pub steering: AxisMap,
    /// Throttle pedal.
    pub throttle: AxisMap,
    /// Brake pedal.
    pub brake: AxisMap,
    /// Clutch pedal, if any (recorded, not used by the simulator).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clutch: Option<AxisMap>,
    /// A pedal that shares the throttle's axis. Where the wheel's driver
    /// says (sysfs `combine_pedals`), its setting is used instead.
    #[serde(default, skip_serializing_if = "CombinedPedals::is_off")]
    pub combined_pedals: CombinedPedals,
    /// Buttons for the app's commands.
    #[serde(default)]
    pub buttons: ButtonMap,
    /// Force feedback.
    #[serde(default)]
    pub force_feedback: ForceFeedbackSettings,
}

/// The lock-to-lock rotations a wheel may have, degrees: a profile's, and
/// the range a driver reports (`hid-lg4ff` allows down to 40°).
pub const ROTATION_RANGE_DEG: std::ops::RangeInclusive<f64> = 40.0..=3600.0;

/// A wheel-profile value that is not usable; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// The lock-to-lock rotation is outside [`ROTATION_RANGE_DEG`].
    #[error("rotation_deg = {0} is outside {lo} … {hi}", lo = ROTATION_RANGE_DEG.start(), hi = ROTATION_RANGE_DEG.end())]
    Rotation(f64),
    /// The steering lock is not in 10° … the rotation.
    #[error("steer_lock_deg = {lock_deg} must be in 10 … rotation_deg ({rotation_deg})")]
    SteerLock {
        /// The steering lock.
        lock_deg: f64,
        /// The rotation.
        rotation_deg: f64,
    },
    /// An axis's range is not two different finite values.
    #[error("{axis}.range = {range:?} must be two different finite values")]
    Range {
        /// `steering`, `throttle`, `brake` or `clutch`.
        axis: &'static str,
        /// The range.
        range: [f64; 2],
    },
    /// An axis's dead zone is outside 0 … 0.5.
    #[error("{axis}.deadzone = {value} is outside 0 … 0.5")]
    Deadzone {
        /// The axis.
        axis: &'static str,
        /// The dead zone.
        value: f64,
    },
    /// An axis's response curve is outside 0.2 … 5.
    #[error("{axis}.gamma = {value} is outside 0.2 … 5")]
    Gamma {
        /// The axis.
        axis: &'static str,
        /// The exponent.
        value: f64,
    },
    /// Two controls read the same axis.
    #[error("{first} and {second} use the same axis {}", abs_name(.code.0))]
    SharedAxis {
        /// The first control.
        first: &'static str,
        /// The second.
        second: &'static str,
        /// The axis both read.
        code: AxisCode,
    },
    /// A force-feedback share is outside 0 … 1.
    #[error("force_feedback.{name} = {value} is outside 0 … 1")]
    ForceShare {
        /// `max_force`, `centring_at_rest`, `centring` or `jolt`.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The speed of full self-centring is not positive.
    #[error("force_feedback.reference_speed_mps = {0} must be positive")]
    ReferenceSpeed(f64),
    /// The jolt's length is outside 0 … 2 s.
    #[error("force_feedback.jolt_s = {0} is outside 0 … 2")]
    JoltTime(f64),
    /// The force's ramp rate is outside (0, 50].
    #[error("force_feedback.ramp_per_s = {0} must be in (0, 50]")]
    Ramp(f64),
}

impl WheelProfile {
    /// Checks every value; the message names the field.
    ///
    /// # Errors
    /// [`ProfileError`]: the first unusable value.
    pub fn validate(&self) -> Result<(), ProfileError> {
        if !(self.rotation_deg.is_finite() && ROTATION_RANGE_DEG.contains(&self.rotation_deg)) {
            return Err(ProfileError::Rotation(self.rotation_deg));
        }
        if let Some(l) = self.steer_lock_deg.filter(|l| !(l.is_finite() && *l >= 10.0 && *l <= self.rotation_deg)) {
            return Err(ProfileError::SteerLock { lock_deg: l, rotation_deg: self.rotation_deg });
        }
        let axes = [
            ("steering", Some(&self.steering)),
            ("throttle", Some(&self.throttle)),
            ("brake", Some(&self.brake)),
            ("clutch", self.clutch.as_ref()),
        ];
        for (name, a) in axes {
            let Some(a) = a else { continue };
            if !(a.range[0].is_finite() && a.range[1].is_finite()) || a.range[0] == a.range[1] {
                return Err(ProfileError::Range { axis: name, range: a.range });
            }
            if !(a.deadzone.is_finite() && (0.0..0.5).contains(&a.deadzone)) {
                return Err(ProfileError::Deadzone { axis: name, value: a.deadzone });
            }
            if !(a.gamma.is_finite() && (0.2..=5.0).contains(&a.gamma)) {
                return Err(ProfileError::Gamma { axis: name, value: a.gamma });
            }
        }
        for (i, (n, a)) in axes.iter().enumerate() {
            for (m, b) in &axes[i + 1..] {
                if let (Some(a), Some(b)) = (a, b)
                    && a.code == b.code
                {
                    return Err(ProfileError::SharedAxis { first: n, second: m, code: a.code });
                }
            }
        }
        let f = &self.force_feedback;
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        for (n, v) in [("max_force", f.max_force), ("centring_at_rest", f.centring_at_rest), ("centring", f.centring), ("jolt", f.jolt)] {
            if !unit(v) {
                return Err(ProfileError::ForceShare { name: n, value: v });
            }
        }
        if !(f.reference_speed_mps.is_finite() && f.reference_speed_mps > 0.0) {
            return Err(ProfileError::ReferenceSpeed(f.reference_speed_mps));
        }
        if !(f.jolt_s.is_finite() && (0.0..=2.0).contains(&f.jolt_s)) {
            return Err(ProfileError::JoltTime(f.jolt_s));
        }
        if !(f.ramp_per_s.is_finite() && f.ramp_per_s > 0.0 && f.ramp_per_s <= 50.0) {
            return Err(ProfileError::Ramp(f.ramp_per_s));
        }
        Ok(())
    }

    /// Wheel rotation lock-to-lock that gives full steering, degrees.
    #[must_use]
    pub fn steer_lock_deg(&self) -> f64 {
        self.steer_lock_deg.unwrap_or(self.rotation_deg)
    }

    /// The profile with each axis's raw range taken from what the device
    /// declares for that code (Linux absinfo: `(min, max)`), where it
    /// declares a usable one. For a profile that is not the device's own
    /// (the `gamepad` fallback for a device no profile is for), whose
    /// assumed ranges may not be the device's: a wheel reporting 0 … 65535
    /// read as −32768 … 32767 would sit at full right when centred.
    /// Inversion, dead zones and curves are kept.
    #[must_use]
    pub fn with_device_ranges(mut self, declared: &[(u16, Option<(i32, i32)>)]) -> Self {
        let range_of = |code: AxisCode| declared.iter().find(|(c, _)| *c == code.0).and_then(|(_, r)| *r).filter(|(lo, hi)| lo < hi);
        for a in [Some(&mut self.steering), Some(&mut self.throttle), Some(&mut self.brake), self.clutch.as_mut()].into_iter().flatten() {
            if let Some((lo, hi)) = range_of(a.code) {
                a.range = [f64::from(lo), f64::from(hi)];
            }
        }
        self
    }

    /// Reads and validates a profile file.
    ///
    /// # Errors
    /// When the file is missing, malformed or has unusable values.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p: Self = load_toml(path)?;
        p.validate().map_err(|e| ConfigError::Invalid { path: path.to_owned(), message: e.to_string() })?;
        Ok(p)
    }

    /// Writes the profile as TOML (atomically: a temporary file renamed).
    ///
    /// # Errors
    /// When the profile is invalid or the file cannot be written.
    pub fn save(&self, path: &Path) -> Result<(), ConfigError> {
        let invalid = |message: String| ConfigError::Invalid { path: path.to_owned(), message };
        self.validate().map_err(|e| invalid(e.to_string()))?;
        let text = toml::to_string(self).map_err(|e| invalid(e.to_string()))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| ConfigError::Read { path: dir.to_owned(), message: e.to_string() })?;
        }
        let tmp = path.with_extension("toml.tmp");
        let header = format!("# una wheel profile '{}' (una calibrate)\n", self.name);
        std::fs::write(&tmp, header + &text).map_err(|e| ConfigError::Read { path: tmp.clone(), message: e.to_string() })?;
        std::fs::rename(&tmp, path).map_err(|e| ConfigError::Read { path: path.to_owned(), message: e.to_string() })
    }
}

/// The user's wheel-profile folder: `$XDG_CONFIG_HOME/una/wheels`, else
/// `~/.config/una/wheels`.
#[must_use]
pub fn user_profile_dir() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("una").join("wheels"))
}

/// Every profile that can be named: the user's first (they shadow presets of
/// the same name), then the shipped presets. `(name, path)`, sorted by name.
#[must_use]
pub fn profile_files(assets_dir: &Path) -> Vec<(String, PathBuf)> {
    profile_files_in(user_profile_dir().into_iter().chain(std::iter::once(assets_dir.join("wheels"))))
}

fn profile_files_in(dirs: impl Iterator<Item = PathBuf>) -> Vec<(String, PathBuf)> {
    let mut out: Vec<(String, PathBuf)> = Vec::new();
    for dir in dirs {
        let Ok(rd) = std::fs::read_dir(&dir) else { continue };
        let mut here: Vec<(String, PathBuf)> = rd
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .filter_map(|p| Some((p.file_stem()?.to_string_lossy().into_owned(), p)))
            .filter(|(n, _)| !out.iter().any(|(m, _)| m == n))
            .collect();
        out.append(&mut here);
    }
    out.sort();
    out
}

/// Every profile a device can be read through, each file read once: the
/// user's own (`$XDG_CONFIG_HOME/una/wheels/`), then the shipped presets,
/// each folder's in name order. A file that does not load is kept aside
/// with its error, so that a broken calibration is reported instead of the
/// wheel being read, without a word, through a preset.
#[derive(Debug, Clone, Default)]
pub struct Profiles {
    loaded: Vec<(PathBuf, WheelProfile)>,
    broken: Vec<String>,
}

impl Profiles {
    /// The user's profiles and the presets of `assets_dir`.
    #[must_use]
    pub fn load(assets_dir: &Path) -> Self {
        Self::load_in(user_profile_dir().as_deref(), assets_dir)
    }

    /// [`Profiles::load`] with the user's folder given.
    #[must_use]
    pub fn load_in(user_dir: Option<&Path>, assets_dir: &Path) -> Self {
        let mut out = Self::default();
        let dirs = user_dir.map(Path::to_path_buf).into_iter().chain(std::iter::once(assets_dir.join("wheels")));
        for (_, path) in dirs.flat_map(|d| profile_files_in(std::iter::once(d))) {
            match WheelProfile::load(&path) {
                Ok(p) => out.loaded.push((path, p)),
                Err(e) => out.broken.push(e.to_string()),
            }
        }
        out
    }

    /// The first profile for this device (USB ids and name).
    #[must_use]
    pub fn matching(&self, vendor: Option<u16>, product: Option<u16>, name: &str) -> Option<&(PathBuf, WheelProfile)> {
        self.loaded.iter().find(|(_, p)| p.device.matches(vendor, product, name))
    }

    /// The files that did not load, each with what is wrong and where.
    #[must_use]
    pub fn broken(&self) -> &[String] {
        &self.broken
    }
}

/// Finds a profile by name (user folder, then `assets/wheels/`) or path.
///
/// # Errors
/// When it does not exist or does not load.
pub fn find_profile(assets_dir: &Path, name: &str) -> Result<(PathBuf, WheelProfile), ConfigError> {
    if name.ends_with(".toml") || name.contains('/') {
        let p = PathBuf::from(name);
        return WheelProfile::load(&p).map(|w| (p, w));
    }
    let files = profile_files(assets_dir);
    match files.iter().find(|(n, _)| n == name) {
        Some((_, p)) => WheelProfile::load(p).map(|w| (p.clone(), w)),
        None => Err(ConfigError::Unknown {
            kind: "wheel profile",
            name: name.to_owned(),
            path: assets_dir.join("wheels").join(format!("{name}.toml")),
            known: files.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", "),
        }),
    }
}
