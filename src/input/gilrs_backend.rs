//! The one file that talks to gilrs: wheels, pedals and gamepads as raw
//! Linux codes and values through `gilrs-core`, gilrs's platform layer (it
//! reports every axis by its raw `ABS_*` code and device units, with no
//! gamepad layout in between — wheels aren't gamepads).

use gilrs_core::{EvCode, EventType};

use super::RawDevice;
use super::mapping::RawEvent;
use super::profile::DeviceMatch;

const EV_KEY: u32 = 0x01;
const EV_ABS: u32 = 0x03;

/// A device gilrs sees.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// gilrs's id for it.
    pub id: usize,
    /// Its name as the kernel reports it.
    pub name: String,
    /// USB vendor id.
    pub vendor_id: Option<u16>,
    /// USB product id.
    pub product_id: Option<u16>,
    /// Still plugged in.
    pub connected: bool,
    /// Axis codes with their declared raw range.
    pub axes: Vec<(u16, Option<(i32, i32)>)>,
    /// Button codes.
    pub buttons: Vec<u16>,
    /// The device node (`/dev/input/eventN`), for force feedback.
    pub devpath: String,
    /// gilrs thinks the device has force feedback.
    pub force_feedback: bool,
}

#[cfg(test)]
impl DeviceInfo {
    /// A connected device with these ids and no axes or buttons (unit tests).
    pub(crate) fn plugged(id: usize, name: &str, vendor_id: u16, product_id: u16) -> Self {
        Self {
            id,
            name: name.into(),
            vendor_id: Some(vendor_id),
            product_id: Some(product_id),
            connected: true,
            axes: Vec::new(),
            buttons: Vec::new(),
            devpath: String::new(),
            force_feedback: false,
        }
    }
}

/// Why gilrs could not start.
#[derive(Debug, thiserror::Error)]
#[error("cannot read input devices: {0}")]
pub struct GilrsError(String);

fn split(code: EvCode) -> (u32, u16) {
    let v = code.into_u32();
    (v >> 16, (v & 0xffff) as u16)
}

/// Converts one gilrs-core event into a raw event.
fn convert(ev: EventType) -> Option<RawEvent> {
    match ev {
        EventType::AxisValueChanged(value, code) => match split(code) {
            (EV_ABS, c) => Some(RawEvent::Axis { code: c, value: f64::from(value) }),
            _ => None,
        },
        EventType::ButtonPressed(code) | EventType::ButtonReleased(code) => match split(code) {
            (EV_KEY, c) => Some(RawEvent::Button { code: c, pressed: matches!(ev, EventType::ButtonPressed(_)) }),
            _ => None,
        },
        EventType::Connected => Some(RawEvent::Connected),
        EventType::Disconnected => Some(RawEvent::Disconnected),
        _ => None,
    }
}

/// The system's input devices.
pub struct Devices {
    gilrs: gilrs_core::Gilrs,
}

impl std::fmt::Debug for Devices {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Devices").finish_non_exhaustive()
    }
}

impl Devices {
    /// Starts reading devices (with none plugged in this is fine and empty).
    ///
    /// # Errors
    /// When the platform's input system cannot be opened.
    pub fn open() -> Result<Self, GilrsError> {
        gilrs_core::Gilrs::new().map(|gilrs| Self { gilrs }).map_err(|e| GilrsError(e.to_string()))
    }

    /// Every device seen so far (connected or not).
    #[must_use]
    pub fn list(&self) -> Vec<DeviceInfo> {
        use gilrs_core::LinuxGamepadExt as _;
        (0..self.gilrs.last_gamepad_hint())
            .filter_map(|id| {
                let g = self.gilrs.gamepad(id)?;
                let axes = g
                    .axes()
                    .iter()
                    .filter(|c| split(**c).0 == EV_ABS)
                    .map(|c| (split(*c).1, g.axis_info(*c).map(|i| (i.min, i.max))))
                    .collect();
                let buttons = g.buttons().iter().filter(|c| split(**c).0 == EV_KEY).map(|c| split(*c).1).collect();
                Some(DeviceInfo {
                    id,
                    name: g.name().to_owned(),
                    vendor_id: g.vendor_id(),
                    product_id: g.product_id(),
                    connected: g.is_connected(),
                    axes,
                    buttons,
                    devpath: g.devpath().display().to_string(),
                    force_feedback: g.is_ff_supported(),
                })
            })
            .collect()
    }

    /// Every event since the last call: `(device id, event)`.
    pub fn poll(&mut self) -> Vec<(usize, RawEvent)> {
        let mut out = Vec::new();
        while let Some(ev) = self.gilrs.next_event() {
            if let Some(r) = convert(ev.event) {
                out.push((ev.id, r));
            }
        }
        out
    }
}

/// One device read as a [`RawDevice`]: the first connected device that
/// matches the profile (or any device, if the profile matches none), and the
/// same device again after it is unplugged and plugged back in.
pub struct GilrsDevice {
    devices: Devices,
    matcher: DeviceMatch,
    id: Option<usize>,
    name: String,
    #[cfg(target_os = "linux")]
    force: Option<super::ffb_evdev::EvdevForce>,
    /// Why there is no force feedback, if there is none.
    pub force_note: Option<String>,
}

impl std::fmt::Debug for GilrsDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GilrsDevice").field("id", &self.id).field("name", &self.name).finish_non_exhaustive()
    }
}

impl GilrsDevice {
    /// Reads the device `matcher` describes.
    ///
    /// # Errors
    /// When no device is connected at all.
    pub fn open(devices: Devices, matcher: DeviceMatch) -> Result<Self, GilrsError> {
        let list = devices.list();
        let connected: Vec<&DeviceInfo> = list.iter().filter(|d| d.connected).collect();
        let pick = connected
            .iter()
            .find(|d| matcher.matches(d.vendor_id, d.product_id, &d.name))
            .or_else(|| connected.first())
            .ok_or_else(|| GilrsError("no wheel or gamepad is connected (use --input keyboard, or plug one in)".to_owned()))?;
        Ok(Self {
            id: Some(pick.id),
            name: pick.name.clone(),
            devices,
            matcher,
            #[cfg(target_os = "linux")]
            force: None,
            force_note: None,
        })
    }

    /// The device node (`/dev/input/eventN`) of the device read.
    #[must_use]
    pub fn devpath(&self) -> Option<String> {
        use gilrs_core::LinuxGamepadExt as _;
        Some(self.devices.gilrs.gamepad(self.id?)?.devpath().display().to_string())
    }

    /// Starts force feedback on the device (off, with a note, where it has
    /// none or its node cannot be written). `autocentre_before` is the
    /// wheel's own autocentre as its driver reports it, put back at exit.
    pub fn enable_force(&mut self, autocentre_before: Option<u16>) {
        #[cfg(target_os = "linux")]
        {
            let path = self.devpath();
            match path.map(|p| super::ffb_evdev::EvdevForce::open(std::path::Path::new(&p), autocentre_before)) {
                Some(Ok(f)) => self.force = Some(f),
                Some(Err(e)) => {
                    tracing::warn!("no force feedback: {e}");
                    self.force_note = Some(e.to_string());
                }
                None => self.force_note = Some("the device is gone".to_owned()),
            }
        }
        #[cfg(not(target_os = "linux"))]
        let _ = autocentre_before;
    }

    fn is_ours(&self, id: usize) -> bool {
        if self.id == Some(id) {
            return true;
        }
        self.devices.list().iter().any(|d| d.id == id && (d.name == self.name || self.matcher.matches(d.vendor_id, d.product_id, &d.name)))
    }
}

impl RawDevice for GilrsDevice {
    fn describe(&self) -> String {
        self.name.clone()
    }

    fn set_force(&mut self, force: f64) {
        #[cfg(target_os = "linux")]
        if let Some(f) = self.force.as_mut()
            && let Err(e) = f.set(force)
        {
            // An unplugged wheel: stop trying until it is opened again.
            tracing::warn!("force feedback stopped: {e}");
            self.force = None;
        }
        let _ = force;
    }

    fn events(&mut self, _t_s: f64, out: &mut Vec<RawEvent>) {
        for (id, ev) in self.devices.poll() {
            if ev == RawEvent::Connected && self.is_ours(id) {
                self.id = Some(id);
            }
            if self.id == Some(id) {
                out.push(ev);
            }
        }
    }
}
