//! Choosing an input source: `keyboard`, `wheel[:PROFILE]` (the first
//! connected wheel or gamepad, read through a profile; without one, the
//! profile whose device ids match, else `gamepad`), or
//! `script:FILE[:PROFILE]` (a replayed raw-event script, default profile
//! `g29`). The source is built on the control thread.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::config::ConfigError;
use crate::input::gilrs_backend::{DeviceInfo, Devices, GilrsDevice, GilrsError};
use crate::input::keyboard::{KeyboardInput, KeyboardShared};
use crate::input::profile::{Profiles, WheelProfile, find_profile};
use crate::input::script::{ScriptError, ScriptedDevice};
use crate::input::wheel_driver::DriverState;
use crate::input::{DeviceInput, InputSource};
use crate::session::live::{InputFactory, InputFactoryError};

/// An input that is not `keyboard`, `wheel[:PROFILE]` or
/// `script:FILE[:PROFILE]`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown input '{0}' (keyboard, wheel[:PROFILE] or script:FILE[:PROFILE])")]
pub struct UnknownInput(pub String);

/// Why an input source could not be made.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A profile does not load.
    #[error(transparent)]
    Profile(#[from] ConfigError),
    /// The script does not read.
    #[error(transparent)]
    Script(#[from] ScriptError),
    /// gilrs could not start.
    #[error(transparent)]
    Devices(#[from] GilrsError),
    /// A profile file among those `--input wheel` picks from does not load.
    #[error("wheel profile {first}{}: fix it, remove it, or name a profile with --input wheel:NAME", and_more(.others))]
    Broken {
        /// The first, with where and what is wrong.
        first: String,
        /// How many more.
        others: usize,
    },
}

/// ` (and N more)`, or nothing for none.
fn and_more(others: &usize) -> String {
    if *others == 0 { String::new() } else { format!(" (and {others} more)") }
}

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
    /// [`UnknownInput`] for anything else.
    pub fn parse(s: &str) -> Result<Self, UnknownInput> {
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
            _ => Err(UnknownInput(s.to_owned())),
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

/// The profile for a device: the one named, else the first of `profiles`
/// whose device match fits (the user's own before the presets), else
/// `gamepad` over the device's own declared axis ranges, with a line
/// saying so when a device was there that no profile is for.
///
/// # Errors
/// When the named profile does not load.
pub fn profile_for(
    assets_dir: &Path,
    profiles: &Profiles,
    named: Option<&str>,
    device: Option<&DeviceInfo>,
) -> Result<(WheelProfile, Option<String>), InputError> {
    if let Some(n) = named {
        return Ok((find_profile(assets_dir, n)?.1, None));
    }
    if let Some(d) = device
        && let Some((_, p)) = profiles.matching(d.vendor_id, d.product_id, &d.name)
    {
        return Ok((p.clone(), None));
    }
    let mut fallback = find_profile(assets_dir, "gamepad")?.1;
    if let Some(d) = device {
        fallback = fallback.with_device_ranges(&d.axes);
    }
    let notice = device.map(|d| {
        let ids = match (d.vendor_id, d.product_id) {
            (Some(v), Some(p)) => format!(" ({v:04x}:{p:04x})"),
            _ => String::new(),
        };
        format!(
            "no wheel profile is for '{}'{ids}: reading it as {} over its own axis ranges; map it with `una calibrate` (then it is picked up by itself)",
            d.name, fallback.name
        )
    });
    Ok((fallback, notice))
}

/// The device to drive with among those gilrs lists: the first connected
/// one that a profile names by its USB ids (a wheel with a preset or a
/// calibration), else the first connected one a profile names at all (by
/// its name, like a gamepad), else the first connected one — so a wheel is
/// chosen over a gamepad plugged in beside it.
#[must_use]
pub fn pick_device<'a>(profiles: &Profiles, list: &'a [DeviceInfo]) -> Option<&'a DeviceInfo> {
    let rank = |d: &DeviceInfo| match profiles.matching(d.vendor_id, d.product_id, &d.name) {
        Some((_, p)) if p.device.vendor_id.is_some() => 0,
        Some(_) => 1,
        None => 2,
    };
    list.iter().filter(|d| d.connected).min_by_key(|d| rank(d))
}

/// Builds the factory the live loop calls on its thread. Files are read
/// here, so a bad script or profile is an error before the window opens:
/// for `wheel` without a name, any profile in the user's folder or the
/// presets that does not load (a wheel must not be read, without a word,
/// through a preset because its calibration broke).
///
/// # Errors
/// A missing or malformed script or profile.
pub fn factory(spec: &InputSpec, assets_dir: &Path, keyboard: &Arc<Mutex<KeyboardShared>>) -> Result<InputFactory, InputError> {
    match spec {
        InputSpec::Keyboard => {
            let shared = Arc::clone(keyboard);
            Ok(Box::new(move || Ok(Box::new(KeyboardInput::new(shared)) as Box<dyn InputSource>)))
        }
        InputSpec::Script(file, profile) => {
            let device = ScriptedDevice::open(file)?;
            let (_, profile) = find_profile(assets_dir, profile)?;
            Ok(Box::new(move || Ok(Box::new(DeviceInput::new(device, profile)) as Box<dyn InputSource>)))
        }
        InputSpec::Wheel(named) => {
            let named = named.clone();
            let dir = assets_dir.to_owned();
            let profiles = usable_profiles(assets_dir, named.as_deref())?;
            Ok(Box::new(move || -> Result<Box<dyn InputSource>, InputFactoryError> {
                let devices = Devices::open()?;
                let list = devices.list();
                let first = pick_device(&profiles, &list).cloned();
                let (profile, notice) = profile_for(&dir, &profiles, named.as_deref(), first.as_ref())?;
                if let Some(n) = notice {
                    eprintln!("note: {n}");
                }
                let device = GilrsDevice::open(devices, profile.device.clone())?;
                let (device, profile) = with_driver_state(device, profile, Path::new("/sys"));
                Ok(Box::new(DeviceInput::new(device, profile)) as Box<dyn InputSource>)
            }))
        }
    }
}

/// The device and its profile as the wheel's driver has set it up (its
/// rotation range, combined pedals: [`DriverState`] under `sys_root`), with
/// force feedback started where the profile wants it. What the driver
/// changed is said on the log.
fn with_driver_state(mut device: GilrsDevice, profile: WheelProfile, sys_root: &Path) -> (GilrsDevice, WheelProfile) {
    let state = device.devpath().map(|p| DriverState::of_event_node(sys_root, Path::new(&p))).unwrap_or_default();
    let (profile, changes) = state.apply(&profile);
    for line in changes.iter().chain(&state.notes) {
        eprintln!("note: {line}");
    }
    if profile.force_feedback.enabled {
        device.enable_force(state.autocentre);
    }
    (device, profile)
}

/// Checks what can be checked of `spec` before a window opens (so that a
/// wrong input is reported first, also where there is no display): a
/// script that reads and its profile; the wheel profiles `--input wheel`
/// would pick from, or the one it names. The device itself is opened later.
///
/// # Errors
/// As [`factory`].
pub fn check(spec: &InputSpec, assets_dir: &Path) -> Result<(), InputError> {
    match spec {
        InputSpec::Keyboard => Ok(()),
        InputSpec::Script(file, profile) => {
            ScriptedDevice::open(file)?;
            find_profile(assets_dir, profile)?;
            Ok(())
        }
        InputSpec::Wheel(Some(named)) => {
            find_profile(assets_dir, named)?;
            Ok(())
        }
        InputSpec::Wheel(None) => usable_profiles(assets_dir, None).map(|_| ()),
    }
}

/// The profiles `--input wheel` picks its device from (and, without a
/// profile named, the device's profile: then every file must load; a named
/// profile is loaded on its own, and its errors are its own).
///
/// # Errors
/// As [`all_usable`].
fn usable_profiles(assets_dir: &Path, named: Option<&str>) -> Result<Profiles, InputError> {
    let profiles = Profiles::load(assets_dir);
    if named.is_some() { Ok(profiles) } else { all_usable(profiles) }
}

/// `profiles` if every file of them loads.
///
/// # Errors
/// The first profile file that does not load (where and what), and how
/// many more.
fn all_usable(profiles: Profiles) -> Result<Profiles, InputError> {
    match profiles.broken() {
        [] => Ok(profiles),
        [first, rest @ ..] => Err(InputError::Broken { first: first.clone(), others: rest.len() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device(name: &str, vendor: u16, product: u16) -> DeviceInfo {
        DeviceInfo::plugged(0, name, vendor, product)
    }

    #[test]
    fn a_wheel_is_chosen_over_a_gamepad_beside_it() {
        let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
        let pad = device("Microsoft X-Box 360 pad", 0x045e, 0x028e);
        let odd = device("Acme Joystick", 0xfffe, 0x0002);
        let mut g29 = device("Logitech G29 Driving Force Racing Wheel", 0x046d, 0xc24f);
        let profiles = Profiles::load_in(None, &assets);
        let name = |list: &[DeviceInfo]| pick_device(&profiles, list).map(|d| d.name.clone());
        assert_eq!(name(&[odd.clone(), pad.clone(), g29.clone()]).as_deref(), Some(g29.name.as_str()));
        assert_eq!(name(&[odd.clone(), pad.clone()]).as_deref(), Some(pad.name.as_str()));
        assert_eq!(name(std::slice::from_ref(&odd)).as_deref(), Some(odd.name.as_str()));
        // A wheel that is unplugged is not chosen.
        g29.connected = false;
        assert_eq!(name(&[g29, pad.clone()]).as_deref(), Some(pad.name.as_str()));
        assert!(name(&[]).is_none());
    }

    #[test]
    fn a_device_no_profile_is_for_is_read_as_a_gamepad_and_said_so() {
        let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
        let mut unknown = device("Acme Racing Wheel", 0xfffe, 0x0001);
        unknown.axes = vec![(0, Some((0, 65535))), (2, Some((0, 1023)))];
        let profiles = Profiles::load_in(None, &assets);
        let (p, notice) = profile_for(&assets, &profiles, None, Some(&unknown)).expect("the fallback loads");
        assert_eq!(p.name, "Gamepad (Xbox layout)");
        // Over the device's own ranges (absinfo), not the assumed −32768 … 32767.
        assert_eq!((p.steering.range, p.brake.range), ([0.0, 65535.0], [0.0, 1023.0]));
        let n = notice.unwrap_or_default();
        assert!(n.contains("'Acme Racing Wheel' (fffe:0001)") && n.contains("una calibrate"), "{n}");
        // Named, or no device at all: nothing to say.
        assert!(profile_for(&assets, &profiles, Some("t300rs"), Some(&unknown)).expect("t300rs").1.is_none());
        assert!(profile_for(&assets, &profiles, None, None).expect("gamepad").1.is_none());
    }

    #[test]
    fn a_broken_profile_of_the_users_is_an_error_not_a_silent_preset() {
        let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
        let user = tempfile::tempdir().expect("temp dir");
        let g29 = device("Logitech G29 Driving Force Racing Wheel", 0x046d, 0xc24f);
        let broken = user.path().join("my-g29.toml");
        std::fs::write(&broken, "name = \"my g29\"\nrotation_deg = \"lots\"\n").expect("write");
        let profiles = Profiles::load_in(Some(user.path()), &assets);
        // The broken calibration is named, with where it breaks …
        assert_eq!(profiles.broken().len(), 1);
        let e = all_usable(profiles.clone()).expect_err("a broken profile is an error").to_string();
        assert!(e.starts_with(&format!("wheel profile {}:2:", broken.display())) && e.contains("--input wheel:NAME"), "{e}");
        assert!(!e.contains('\n'), "one line: {e}");
        // … while the presets still load (the preset would have read the wheel).
        assert_eq!(
            profiles.matching(g29.vendor_id, g29.product_id, &g29.name).map(|(_, p)| p.name.as_str()),
            Some("Logitech G29 / G923 (PlayStation)")
        );
        // Fixed, nothing is in the way.
        std::fs::remove_file(&broken).expect("remove");
        assert!(all_usable(Profiles::load_in(Some(user.path()), &assets)).is_ok());
    }

    #[test]
    fn specs_parse() {
        assert_eq!(InputSpec::parse("keyboard"), Ok(InputSpec::Keyboard));
        assert_eq!(InputSpec::parse("wheel"), Ok(InputSpec::Wheel(None)));
        assert_eq!(InputSpec::parse("wheel:g920"), Ok(InputSpec::Wheel(Some("g920".into()))));
        assert_eq!(InputSpec::parse("script:a/b.csv"), Ok(InputSpec::Script("a/b.csv".into(), "g29".into())));
        assert_eq!(InputSpec::parse("script:a/b.csv:t300rs"), Ok(InputSpec::Script("a/b.csv".into(), "t300rs".into())));
        assert!(InputSpec::parse("mouse").unwrap_err().to_string().contains("unknown input 'mouse'"));
        assert!(InputSpec::parse("script:").is_err());
    }
}
