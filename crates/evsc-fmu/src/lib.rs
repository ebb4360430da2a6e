//! # evsc-fmu
//!
//! evsc as FMI 2.0 (and FMI 3.0) co-simulation FMUs, so that the controller runs inside other simulators
//! (Simulink, OpenModelica, Dymola, dSPACE, FMPy) against their vehicles, and our plant against
//! other controllers.
//!
//! One shared library serves both FMUs: `fmi2Instantiate` picks the model by its GUID,
//! `fmi3InstantiateCoSimulation` by the same string as its instantiation token.
//!
//! * [`vars`] — the variables of each model: names, value references, units, causality (the one
//!   table the model description and the FFI both read);
//! * [`controller`] — the controller FMU: controllers off / B / A every `Ts`;
//! * [`plant`] — the plant FMU: the simulated vehicle;
//! * [`xml`] — `modelDescription.xml` for each;
//! * [`doc`] — `documentation/index.html` for each;
//! * [`ffi`] — the `fmi2…` C functions: state machine, logging, no panic across the boundary;
//! * [`ffi3`] — the `fmi3…` C functions (FMI 3.0 co-simulation), a thin layer over the same
//!   instances and models.

pub mod controller;
pub mod doc;
pub mod ffi;
pub mod ffi3;
pub mod plant;
pub mod vars;
pub mod xml;

/// The two FMUs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Controller,
    Plant,
}

impl Kind {
    /// `modelIdentifier`: the binary's file name in the archive and the model's name.
    pub fn model_identifier(self) -> &'static str {
        match self {
            Kind::Controller => "evsc_controller",
            Kind::Plant => "evsc_plant",
        }
    }

    /// The GUID: a hash of the model description and the crate version, so that it changes
    /// whenever the interface does and an FMU's description always matches its binary.
    pub fn guid(self) -> &'static str {
        static GUIDS: std::sync::OnceLock<[String; 2]> = std::sync::OnceLock::new();
        let g = GUIDS.get_or_init(|| [guid_of(Kind::Controller), guid_of(Kind::Plant)]);
        match self {
            Kind::Controller => &g[0],
            Kind::Plant => &g[1],
        }
    }

    pub fn from_guid(guid: &str) -> Option<Kind> {
        [Kind::Controller, Kind::Plant].into_iter().find(|k| k.guid() == guid)
    }
}

/// FNV-1a over the model description (written without its GUID) and the crate version, twice
/// with different offsets: any change of a variable, unit, start value or range gives a new GUID.
fn guid_of(kind: Kind) -> String {
    let text = format!("{} {}", env!("CARGO_PKG_VERSION"), xml::description(kind, ""));
    let fnv =
        |offset: u64| text.bytes().fold(offset, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3));
    let (a, b) = (fnv(0xcbf2_9ce4_8422_2325), fnv(0x6c62_272e_07bb_0142));
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

/// A model behind the FMI functions. Values are addressed by value reference; errors are
/// one-line messages for the FMI logger.
pub trait Model {
    fn get_real(&self, vr: u32) -> Result<f64, String>;
    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String>;
    fn get_integer(&self, vr: u32) -> Result<i32, String>;
    fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), String>;
    fn get_string(&self, vr: u32) -> Result<String, String>;
    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), String>;
    /// Applies the parameters (config file, then the values set) and prepares the run;
    /// `Ok(Some(msg))` is a warning for the logger.
    fn initialize(&mut self, start_time: f64) -> Result<Option<String>, String>;
    /// Advances from `t` by `h`; `Ok(Some(msg))` is a warning.
    fn do_step(&mut self, t: f64, h: f64) -> Result<Option<String>, String>;
}

/// A new model of this kind, with its parameters at their start values.
pub fn new_model(kind: Kind) -> Box<dyn Model> {
    match kind {
        Kind::Controller => Box::new(controller::ControllerFmu::new()),
        Kind::Plant => Box::new(plant::PlantFmu::new()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guids_are_well_formed_distinct_and_found() {
        for k in [Kind::Controller, Kind::Plant] {
            let g = k.guid();
            assert_eq!(g.len(), 38, "{g}");
            let groups: Vec<usize> =
                g.trim_matches(|c| c == '{' || c == '}').split('-').map(str::len).collect();
            assert_eq!(groups, [8, 4, 4, 4, 12], "{g}");
            assert_eq!(Kind::from_guid(g), Some(k));
        }
        assert_ne!(Kind::Controller.guid(), Kind::Plant.guid());
        assert_eq!(Kind::from_guid("{5f0b7c1e-2a4d-4c8e-9b61-e75c0a3d1f01}"), None);
    }
}
