//! Choosing an input source: `keyboard`, `wheel[:PROFILE]` (the first
//! connected wheel or gamepad, read through a profile; without one, the
//! profile whose device ids match, else `gamepad`), or
//! `script:FILE[:PROFILE]` (a replayed raw-event script, default profile
//! `g29`). The source is built on the control thread.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::input::gilrs_backend::{DeviceInfo, Devices, GilrsDevice};
use crate::input::keyboard::{KeyboardInput, KeyboardShared};
use crate::input::profile::{WheelProfile, find_profile, profile_files};
use crate::input::script::ScriptedDevice;
use crate::input::{DeviceInput, InputSource};
use crate::session::live::InputFactory;

/// An input source as the command line or the home screen names it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InputSpec {
    /// Arrow keys or WASD.
    Keyboard,
    /// A wheel or gamepad, with a profile name (or the matching one).
    Wheel(Option<String>),
    /// A raw-event script and the profile of the device it describes.
    Script(PathBuf, String),
}

impl InputSpec {
    /// Parses `keyboard`, `wheel[:PROFILE]` or `script:FILE[:PROFILE]`.
    ///
    /// # Errors
    /// Anything else.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (kind, rest) = s.split_once(':').map_or((s, None), |(k, r)| (k, Some(r)));
        match (kind, rest) {
            ("keyboard", None) => Ok(Self::Keyboard),
            ("wheel", p) => Ok(Self::Wheel(p.filter(|p| !p.is_empty()).map(str::to_owned))),
            ("script", Some(r)) if !r.is_empty() => {
                // FILE may contain ':' only if a profile follows.
                let (file, profile) = match r.rsplit_once(':') {
                    Some((f, p)) if !p.contains('/') && !p.ends_with(".csv") => (f, p),
                    _ => (r, "g29"),
                };
                Ok(Self::Script(PathBuf::from(file), profile.to_owned()))
            }
            _ => Err(format!("unknown input '{s}' (keyboard, wheel[:PROFILE] or script:FILE[:PROFILE])")),
        }
    }

    /// How the home screen and the HUD name it.
    #[must_use]
    pub fn label(&self) -> String {
        match self {
            Self::Keyboard => "Keyboard (arrows / WASD)".to_owned(),
            Self::Wheel(None) => "Wheel or gamepad (matching profile)".to_owned(),
            Self::Wheel(Some(p)) => format!("Wheel or gamepad, profile {p}"),
            Self::Script(f, p) => format!("Script {} ({p})", f.display()),
        }
    }
}

/// The profile for a device: the one named, else the first whose device
/// match fits, else `gamepad`.
///
/// # Errors
/// When the named profile does not load.
pub fn profile_for(assets_dir: &Path, named: Option<&str>, device: Option<&DeviceInfo>) -> Result<WheelProfile, String> {
    if let Some(n) = named {
        return find_profile(assets_dir, n).map(|(_, p)| p).map_err(|e| e.to_string());
    }
    if let Some(d) = device {
        for (_, path) in profile_files(assets_dir) {
            if let Ok(p) = WheelProfile::load(&path)
                && p.device.matches(d.vendor_id, d.product_id, &d.name)
            {
                return Ok(p);
            }
        }
    }
    find_profile(assets_dir, "gamepad").map(|(_, p)| p).map_err(|e| e.to_string())
}

/// Builds the factory the live loop calls on its thread. Files are read
/// here, so a bad script or profile is an error before the window opens.
///
/// # Errors
/// A missing or malformed script or profile.
pub fn factory(spec: &InputSpec, assets_dir: &Path, keyboard: &Arc<Mutex<KeyboardShared>>) -> Result<InputFactory, String> {
    match spec {
        InputSpec::Keyboard => {
            let shared = Arc::clone(keyboard);
            Ok(Box::new(move || Ok(Box::new(KeyboardInput::new(shared)) as Box<dyn InputSource>)))
        }
        InputSpec::Script(file, profile) => {
            let device = ScriptedDevice::open(file).map_err(|e| e.to_string())?;
            let profile = profile_for(assets_dir, Some(profile), None)?;
            Ok(Box::new(move || Ok(Box::new(DeviceInput::new(device, profile)) as Box<dyn InputSource>)))
        }
        InputSpec::Wheel(named) => {
            let named = named.clone();
            let dir = assets_dir.to_owned();
            Ok(Box::new(move || {
                let devices = Devices::open().map_err(|e| e.to_string())?;
                let list = devices.list();
                let first = list.iter().find(|d| d.connected).cloned();
                let profile = profile_for(&dir, named.as_deref(), first.as_ref())?;
                let mut device = GilrsDevice::open(devices, profile.device.clone()).map_err(|e| e.to_string())?;
                if profile.force_feedback.enabled {
                    device.enable_force();
                }
                Ok(Box::new(DeviceInput::new(device, profile)) as Box<dyn InputSource>)
            }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        assert_eq!(InputSpec::parse("keyboard"), Ok(InputSpec::Keyboard));
        assert_eq!(InputSpec::parse("wheel"), Ok(InputSpec::Wheel(None)));
        assert_eq!(InputSpec::parse("wheel:g920"), Ok(InputSpec::Wheel(Some("g920".into()))));
        assert_eq!(InputSpec::parse("script:a/b.csv"), Ok(InputSpec::Script("a/b.csv".into(), "g29".into())));
        assert_eq!(InputSpec::parse("script:a/b.csv:t300rs"), Ok(InputSpec::Script("a/b.csv".into(), "t300rs".into())));
        assert!(InputSpec::parse("mouse").unwrap_err().contains("unknown input 'mouse'"));
        assert!(InputSpec::parse("script:").is_err());
    }
}
