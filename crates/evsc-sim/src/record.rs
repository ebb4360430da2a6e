//! Recording upper-layer OCP instances from a closed-loop run, for the solver benchmark.
//!
//! The recorder rides along as the controller: each control step it builds the instance an
//! adaptive controller would solve (bench-independent reference filter, ξ, weights and slip limits
//! from the adaptive strategy, previous input = the first input of its own previous solution),
//! solves it with the PMP solver to carry that previous input forward, records it, and hands back
//! zero torque, so the car drives as uncontrolled.

use evsc_core::adaptive::requirements;
use evsc_core::control::{Controller, Measurement, Output};
use evsc_core::params::Params;
use evsc_core::reference::{Bicycle, YawReference};
use evsc_core::stability::stability_index;
use evsc_core::upper::pmp::PmpSolver;
use evsc_core::upper::Ocp;

pub struct Recorder {
    p: Params,
    reference: YawReference,
    solver: PmpSolver,
    u_prev: [f64; 4],
    /// Record from this time on [s].
    pub from: f64,
    pub instances: Vec<(f64, Ocp)>,
}

impl Recorder {
    pub fn new(p: &Params, period: f64, from: f64) -> Self {
        Recorder {
            p: *p,
            reference: YawReference::new(period),
            solver: PmpSolver::default(),
            u_prev: [0.0; 4],
            from,
            instances: Vec::new(),
        }
    }
}

impl Controller for Recorder {
    fn name(&self) -> &'static str {
        "off"
    }

    fn reset(&mut self) {
        self.reference.reset();
        self.solver.reset();
        self.u_prev = [0.0; 4];
        self.instances.clear();
    }

    fn step(&mut self, m: &Measurement) -> Output {
        let p = &self.p;
        let bike = Bicycle::from_params(&p.vehicle, &p.tire, m.vx);
        let gamma_ref = self.reference.step(&bike, m.vx, m.mu, m.delta_f);
        let xi =
            stability_index(&p.vehicle, &p.tire, &p.stability, m.vx, m.ax, m.delta_f, m.mu, m.vy, m.yaw_rate)
                .map_or(-2.0, |i| i.xi);
        let req = requirements(&p.adaptive, xi, m.ax, m.mu);
        let ocp = Ocp::from_measurement(
            m,
            &p.upper,
            gamma_ref,
            req.gamma_r,
            req.gamma_y,
            [req.kappa_front, req.kappa_rear],
            self.u_prev,
            evsc_core::nmpc::driver_slip(p, m),
        );
        self.solver.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
        if let Some(u) = self.solver.inputs(ocp.horizon()).first() {
            self.u_prev = [u[0], u[1], u[2], u[3]];
        }
        if m.t >= self.from {
            self.instances.push((m.t, ocp));
        }
        Output::default()
    }
}

/// Instances of `scenario` with the uncontrolled car, from `from` seconds until it spins (after a
/// spin the states are no longer ones a controller faces).
pub fn record(
    scenario: &crate::scenario::Scenario,
    params: &crate::params::SimParams,
    from: f64,
) -> Vec<(f64, Ocp)> {
    let mut rec = Recorder::new(&params.core(), scenario.control_period, from);
    let out = crate::runner::run(scenario, params, &mut rec, &mut |_| {});
    let end = out.spun_at.unwrap_or(f64::INFINITY);
    rec.instances.into_iter().filter(|(t, _)| *t < end).collect()
}

/// A recorded set as stored on disk.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct RecordedSet {
    /// Where the instances come from.
    pub source: String,
    pub instances: Vec<RecordedInstance>,
}

#[derive(serde::Serialize, serde::Deserialize)]
pub struct RecordedInstance {
    /// Time in the run [s].
    pub t: f64,
    pub ocp: Ocp,
}

/// The set shipped with the repository: dlc-decel, uncontrolled, from 4 s to the spin
/// (`evsc bench record-upper` regenerates it).
pub const SHIPPED: &str = include_str!("../data/upper_instances.json");

/// Parses a recorded set.
pub fn parse(text: &str) -> Result<RecordedSet, serde_json::Error> {
    serde_json::from_str(text)
}
