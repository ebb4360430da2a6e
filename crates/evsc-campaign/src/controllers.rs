//! The controllers by name: what `--controller`, `--controllers`, campaign files and the Python
//! package accept.

use evsc_core::control::{Controller, Off};
use evsc_sim::params::SimParams;

/// Names of the controllers every build has.
pub const CONTROLLERS: [&str; 8] =
    ["off", "fixed", "adaptive", "esc", "fixed-clarabel", "adaptive-clarabel", "fixed-ipm", "adaptive-ipm"];

/// A name that is not a controller of this build.
#[derive(Debug, thiserror::Error)]
pub enum UnknownController {
    #[error("unknown controller `{0}`; available: {list}", list = available().join(", "))]
    Unknown(String),
    #[error(
        "controller `adaptive-ipopt` needs a build with IPOPT: cargo build --release --features ipopt \
         (Debian: apt-get install coinor-libipopt-dev); available here: {list}",
        list = available().join(", ")
    )]
    NeedsIpopt,
}

/// A controller by name: `off`; `esc`, the production-style ESC baseline (`docs/esc.md`);
/// `fixed` (the paper's controller B) or `adaptive` (controller A), the two-layer NMPC with the
/// Newton–Riccati PMP upper layer and the structured lower layer ([`HingeNewton`]);
/// `fixed-clarabel` / `adaptive-clarabel` solve the lower layer's dense QPs with Clarabel instead,
/// `fixed-ipm` / `adaptive-ipm` with the dense interior-point solver (the firmware's alternative);
/// in a build with the `ipopt` feature `adaptive-ipopt` is A with IPOPT as the upper layer.
///
/// With `estimation.enabled` every controller but `off` runs behind the estimator
/// ([`evsc_core::estimation::Estimated`]): on the speed, sideslip and friction it estimates from
/// the sensors rather than the measurement's own.
pub fn make(name: &str, p: &SimParams) -> Result<Box<dyn Controller + Send>, UnknownController> {
    let c = make_on_states(name, p)?;
    let core = p.core();
    // Every controller behind the plausibility checks (docs/reliability.md).
    if !p.estimation.enabled || name == "off" {
        return Ok(Box::new(Plausible::new(&core, Dyn(c), false)));
    }
    let observer = evsc_core::estimation::Observer::new(&core);
    let estimated = evsc_core::estimation::Estimated::new(&core, observer, Dyn(c));
    Ok(Box::new(Plausible::new(&core, estimated, true)))
}

use evsc_core::plausibility::Plausible;

/// A boxed controller as a [`Controller`] (the estimator's wrapper is generic over it).
struct Dyn(Box<dyn Controller + Send>);

impl Controller for Dyn {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn step(&mut self, m: &evsc_core::control::Measurement) -> evsc_core::control::Output {
        self.0.step(m)
    }
    fn step_held(&mut self, m: &evsc_core::control::Measurement, held: u16) -> evsc_core::control::Output {
        self.0.step_held(m, held)
    }
    fn idle(&mut self, m: &evsc_core::control::Measurement, held: u16) -> [f64; 4] {
        self.0.idle(m, held)
    }
    fn restart(&mut self) {
        self.0.restart()
    }
    fn confide(&mut self, c: &evsc_core::control::Confidence) {
        self.0.confide(c)
    }
}

/// The lower layer's solver.
enum Lower {
    Hinge,
    Clarabel,
    Ipm,
}

/// The controller by name on the measurement's states.
fn make_on_states(name: &str, p: &SimParams) -> Result<Box<dyn Controller + Send>, UnknownController> {
    use evsc_core::lower::hinge::HingeNewton;
    use evsc_core::lower::ipm::DenseIpm;
    use evsc_core::nmpc::{Mode, Nmpc};
    use evsc_core::upper::newton::NewtonSolver;
    let core = p.core();
    let upper = || NewtonSolver::from_params(&core);
    let clock = evsc_sim::runner::wall_clock;
    let nmpc = |mode, name: &'static str, lower: Lower| -> Box<dyn Controller + Send> {
        match lower {
            Lower::Hinge => Box::new(Nmpc::new(&core, mode, name, upper(), HingeNewton::default(), clock)),
            Lower::Clarabel => {
                Box::new(Nmpc::new(&core, mode, name, upper(), evsc_qp::Clarabel::default(), clock))
            }
            Lower::Ipm => Box::new(Nmpc::new(&core, mode, name, upper(), DenseIpm::default(), clock)),
        }
    };
    match name {
        "off" => Ok(Box::new(Off)),
        "esc" => Ok(Box::new(evsc_core::esc::Esc::new(&core))),
        "fixed" => Ok(nmpc(Mode::Fixed, "fixed", Lower::Hinge)),
        "adaptive" => Ok(nmpc(Mode::Adaptive, "adaptive", Lower::Hinge)),
        "fixed-clarabel" => Ok(nmpc(Mode::Fixed, "fixed-clarabel", Lower::Clarabel)),
        "adaptive-clarabel" => Ok(nmpc(Mode::Adaptive, "adaptive-clarabel", Lower::Clarabel)),
        "fixed-ipm" => Ok(nmpc(Mode::Fixed, "fixed-ipm", Lower::Ipm)),
        "adaptive-ipm" => Ok(nmpc(Mode::Adaptive, "adaptive-ipm", Lower::Ipm)),
        #[cfg(feature = "ipopt")]
        "adaptive-ipopt" => Ok(Box::new(Nmpc::new(
            &core,
            Mode::Adaptive,
            "adaptive-ipopt",
            evsc_ipopt::IpoptSolver::default(),
            HingeNewton::default(),
            clock,
        ))),
        #[cfg(not(feature = "ipopt"))]
        "adaptive-ipopt" => Err(UnknownController::NeedsIpopt),
        _ => Err(UnknownController::Unknown(name.to_string())),
    }
}

/// The controllers this build offers (`adaptive-ipopt` only with the `ipopt` feature).
pub fn available() -> Vec<&'static str> {
    let mut v = CONTROLLERS.to_vec();
    if cfg!(feature = "ipopt") {
        v.push("adaptive-ipopt");
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_controller_builds_and_unknown_names_list_them() {
        let p = SimParams::default();
        for n in available() {
            assert_eq!(make(n, &p).unwrap().name(), n);
        }
        let e = make("pid", &p).err().unwrap().to_string();
        assert!(e.contains("pid") && e.contains("adaptive"), "{e}");
    }
}
