//! What the wheel's kernel driver says about the wheel, read from sysfs:
//! the rotation range it is set to, whether it combines two pedals on one
//! axis, and its autocentre strength. A profile's preset values are only
//! what the wheel ships with; the driver (or Oversteer, which writes these
//! files) may have set others, and the steering axis always spans the range
//! the wheel is set to now.
//!
//! The files live in the wheel's HID device folder, which an event node
//! reaches as `/sys/class/input/eventN/device/device/`:
//!
//! | file | drivers | what |
//! |---|---|---|
//! | `range` | `hid-lg4ff`, `new-lg4ff`, `hid-logitech-hidpp` (G920/G923 Xbox), `hid-tmff2` | lock-to-lock rotation, degrees |
//! | `combine_pedals` | `hid-lg4ff` (0, 1), `new-lg4ff` (0, 1, 2) | 1: brake on the throttle's axis; 2: clutch on it |
//! | `autocenter` | `new-lg4ff` | the wheel's own centring spring, 0 … 65535 |
//!
//! A file that is not there is not an error (the driver has no such
//! setting); one that is there but does not read as a number is noted and
//! left out. Nothing here writes to sysfs.

use std::path::{Path, PathBuf};

use super::profile::{CombinedPedals, ROTATION_RANGE_DEG, WheelProfile};

/// The wheel's settings as its driver reports them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DriverState {
    /// The sysfs folder read (none: no event node to start from).
    pub folder: Option<PathBuf>,
    /// `range`: lock-to-lock rotation, degrees.
    pub range_deg: Option<f64>,
    /// `combine_pedals`, as read (0 off, 1 brake, 2 clutch on the throttle's axis).
    pub combine_pedals: Option<u8>,
    /// `autocenter`: the wheel's own centring, 0 … 65535.
    pub autocentre: Option<u16>,
    /// Files that are there but do not read as their setting.
    pub notes: Vec<String>,
}

/// The sysfs folder of the HID device behind an event node:
/// `SYS/class/input/eventN/device/device` for `/dev/input/eventN`.
#[must_use]
pub fn hid_folder(sys_root: &Path, event_node: &Path) -> Option<PathBuf> {
    let name = event_node.file_name()?.to_str()?;
    name.starts_with("event").then(|| sys_root.join("class/input").join(name).join("device/device"))
}

fn read_number(folder: &Path, file: &str, notes: &mut Vec<String>) -> Option<u64> {
    let path = folder.join(file);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
        Err(e) => {
            notes.push(format!("{}: {e}", path.display()));
            return None;
        }
    };
    match text.trim().parse::<u64>() {
        Ok(v) => Some(v),
        Err(_) => {
            notes.push(format!("{}: '{}' is not a number", path.display(), text.trim().escape_default()));
            None
        }
    }
}

impl DriverState {
    /// Reads the settings in a HID device's sysfs folder.
    #[must_use]
    pub fn read(folder: &Path) -> Self {
        let mut notes = Vec::new();
        let range_deg = read_number(folder, "range", &mut notes).map(|r| r as f64).filter(|r| {
            let ok = ROTATION_RANGE_DEG.contains(r);
            if !ok {
                let (lo, hi) = (ROTATION_RANGE_DEG.start(), ROTATION_RANGE_DEG.end());
                notes.push(format!("{}: {r}° is outside {lo} … {hi}: the profile's rotation is used", folder.join("range").display()));
            }
            ok
        });
        let combine_pedals = read_number(folder, "combine_pedals", &mut notes).map(|c| c.min(2) as u8);
        let autocentre = read_number(folder, "autocenter", &mut notes).map(|a| a.min(u64::from(u16::MAX)) as u16);
        Self { folder: Some(folder.to_owned()), range_deg, combine_pedals, autocentre, notes }
    }

    /// Reads the settings of the wheel behind `event_node` (`/dev/input/eventN`)
    /// under `sys_root` (`/sys`); nothing is known for another kind of path.
    #[must_use]
    pub fn of_event_node(sys_root: &Path, event_node: &Path) -> Self {
        hid_folder(sys_root, event_node).map_or_else(Self::default, |f| Self::read(&f))
    }

    /// Which pedal the driver puts on the throttle's axis, if it says.
    #[must_use]
    pub fn combined(&self) -> Option<CombinedPedals> {
        self.combine_pedals.map(|c| match c {
            0 => CombinedPedals::Off,
            1 => CombinedPedals::Brake,
            _ => CombinedPedals::Clutch,
        })
    }

    /// `profile` with what the driver says in place of the preset's: the
    /// rotation range (the steering lock shrunk to it where it was wider)
    /// and the pedal combination. Returns a line for each change.
    #[must_use]
    pub fn apply(&self, profile: &WheelProfile) -> (WheelProfile, Vec<String>) {
        let mut p = profile.clone();
        let mut changes = Vec::new();
        if let Some(r) = self.range_deg
            && r != p.rotation_deg
        {
            changes
                .push(format!("the wheel is set to {r}° lock to lock (its driver says so); the profile's {}° is not used", p.rotation_deg));
            p.rotation_deg = r;
            if p.steer_lock_deg.is_some_and(|l| l > r) {
                changes.push(format!("full steering is reached at full lock ({r}°)"));
                p.steer_lock_deg = Some(r);
            }
        }
        if let Some(c) = self.combined()
            && c != p.combined_pedals
        {
            if c != CombinedPedals::Off {
                changes.push(format!(
                    "the driver combines the {} with the throttle on one axis (combine_pedals = {}): read as one axis",
                    c.pedal(),
                    self.combine_pedals.unwrap_or(0)
                ));
            }
            p.combined_pedals = c;
        }
        (p, changes)
    }

    /// Lines for the calibration screen: what was read, and from where.
    #[must_use]
    pub fn describe(&self, profile_rotation_deg: Option<f64>) -> Vec<String> {
        let Some(folder) = &self.folder else {
            return vec!["The driver's settings cannot be read for this device (no event node).".to_owned()];
        };
        let mut out = Vec::new();
        out.push(match (self.range_deg, profile_rotation_deg) {
            (Some(r), Some(p)) if r != p => {
                format!("Rotation range: {r}° (read from the driver; the profile says {p}°, which is not used)")
            }
            (Some(r), _) => format!("Rotation range: {r}° (read from the driver)"),
            (None, Some(p)) => format!("Rotation range: the driver does not say; the profile's {p}° is used"),
            (None, None) => "Rotation range: the driver does not say; set it below".to_owned(),
        });
        out.push(match self.combined() {
            None => "Pedals: the driver does not combine pedals".to_owned(),
            Some(CombinedPedals::Off) => "Pedals: separate axes (combine_pedals = 0)".to_owned(),
            Some(c) => format!(
                "Pedals: the {} shares the throttle's axis (combine_pedals = {}). Driving reads it so; to calibrate the pedals one by one, switch it off first: `echo 0 | sudo tee {}` or Oversteer's \"combine pedals\"",
                c.pedal(),
                self.combine_pedals.unwrap_or(0),
                folder.join("combine_pedals").display()
            ),
        });
        if let Some(a) = self.autocentre {
            out.push(format!("Autocentre: {a} of 65535 (off while una's force feedback plays, put back at exit)"));
        }
        out.extend(self.notes.iter().cloned());
        out.push(format!("Read from {}", folder.display()));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sysfs tree laid out as the kernel lays it out: the event node's
    /// class entry and its `device` links are symbolic links into
    /// `devices/`, and the settings sit in the HID device's folder.
    fn sysfs(files: &[(&str, &str)]) -> (tempfile::TempDir, PathBuf) {
        let root = tempfile::tempdir().expect("temp dir");
        let hid = root.path().join("devices/pci0000:00/0000:00:14.0/usb1/1-2/1-2:1.0/0003:046D:C24F.0007");
        let input = hid.join("input/input21");
        let event = input.join("event7");
        std::fs::create_dir_all(&event).expect("mkdir");
        std::fs::create_dir_all(root.path().join("class/input")).expect("mkdir");
        let link = |to: &Path, at: &Path| std::os::unix::fs::symlink(to, at).expect("symlink");
        link(&event, &root.path().join("class/input/event7"));
        link(&input, &event.join("device"));
        link(&hid, &input.join("device"));
        for (name, text) in files {
            std::fs::write(hid.join(name), text).expect("write");
        }
        (root, hid)
    }

    fn g29() -> WheelProfile {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wheels/g29.toml");
        WheelProfile::load(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn hid_lg4ff_settings_are_read_through_the_event_node() {
        // hid-lg4ff: range, combine_pedals, alternate_modes, real_id.
        let (root, hid) = sysfs(&[("range", "540\n"), ("combine_pedals", "1\n"), ("alternate_modes", "native: G29 Racing Wheel *\n")]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        assert_eq!(s.folder.as_deref(), Some(root.path().join("class/input/event7/device/device").as_path()));
        assert_eq!((s.range_deg, s.combine_pedals, s.autocentre), (Some(540.0), Some(1), None));
        assert!(s.notes.is_empty(), "{:?}", s.notes);
        assert_eq!(std::fs::canonicalize(s.folder.unwrap_or_default()).ok(), std::fs::canonicalize(hid).ok());
    }

    #[test]
    fn new_lg4ff_and_hid_tmff2_settings() {
        // new-lg4ff adds autocenter and gain, and combine_pedals 2 (clutch).
        let (root, _) = sysfs(&[("range", "900\n"), ("combine_pedals", "2\n"), ("autocenter", "32768\n"), ("gain", "65535\n")]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        assert_eq!((s.range_deg, s.combined(), s.autocentre), (Some(900.0), Some(CombinedPedals::Clutch), Some(32768)));
        // hid-tmff2: range (900 at load), gain, spring_level …; no pedal setting.
        let (root, _) = sysfs(&[("range", "900\n"), ("gain", "40000\n"), ("spring_level", "30\n")]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        assert_eq!((s.range_deg, s.combined(), s.autocentre), (Some(900.0), None, None));
    }

    #[test]
    fn without_the_files_nothing_is_known_and_nothing_changes() {
        let (root, _) = sysfs(&[]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        assert_eq!((s.range_deg, s.combine_pedals, s.autocentre), (None, None, None));
        assert!(s.notes.is_empty());
        let p = g29();
        assert_eq!(s.apply(&p), (p.clone(), Vec::new()));
        // No such event node, or not an event node at all.
        assert_eq!(DriverState::of_event_node(root.path(), Path::new("/dev/input/event9")).range_deg, None);
        assert_eq!(DriverState::of_event_node(root.path(), Path::new("/dev/input/js0")), DriverState::default());
    }

    #[test]
    fn unreadable_values_are_noted_not_used() {
        let (root, _) = sysfs(&[("range", "wide\n"), ("combine_pedals", "\n"), ("autocenter", "-3")]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        assert_eq!((s.range_deg, s.combine_pedals, s.autocentre), (None, None, None));
        assert_eq!(s.notes.len(), 3, "{:?}", s.notes);
        assert!(s.notes[0].contains("range: 'wide' is not a number"), "{:?}", s.notes);
        let (root, _) = sysfs(&[("range", "20\n")]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        assert_eq!(s.range_deg, None);
        assert!(s.notes[0].contains("outside 40 … 3600"), "{:?}", s.notes);
    }

    #[test]
    fn the_wheels_range_and_pedal_mode_replace_the_presets() {
        let (root, _) = sysfs(&[("range", "360\n"), ("combine_pedals", "1\n")]);
        let s = DriverState::of_event_node(root.path(), Path::new("/dev/input/event7"));
        let (p, changes) = s.apply(&g29());
        assert_eq!((p.rotation_deg, p.steer_lock_deg, p.combined_pedals), (360.0, Some(360.0), CombinedPedals::Brake));
        assert_eq!(changes.len(), 3, "{changes:?}");
        // The steering then spans the wheel's real 360°: a quarter turn
        // right (90°) is half of full steer (reached at 180°).
        let quarter = super::super::mapping::steering(&p, 65535.0 * 0.75).map(|r| r.value);
        assert!(quarter.is_some_and(|v| (v - 0.5).abs() < 1e-6), "{quarter:?}");
        let lines = s.describe(Some(900.0)).join("\n");
        assert!(lines.contains("Rotation range: 360° (read from the driver; the profile says 900°"), "{lines}");
        assert!(
            lines.contains("the brake shares the throttle's axis (combine_pedals = 1)") && lines.contains("combine_pedals`"),
            "{lines}"
        );
    }
}
