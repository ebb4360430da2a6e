//! The plant FMU: evsc's simulated vehicle (two-track body, Magic Formula tires with relaxation,
//! load transfer, motors) on a road of uniform friction, driven by the handwheel angle, the driver
//! torque and four additional torques held over each communication step.

use crate::vars::{self, Type, PLANT};
use crate::Model;
use evsc_sim::params::SimParams;
use evsc_sim::plant::{Input, Outputs, Plant};
use evsc_sim::road::Road;

pub struct PlantFmu {
    /// Defaults with every parameter set so far; the effective set after initialization.
    params: SimParams,
    vx0: f64,
    mu_road: f64,
    set: Vec<u32>,
    config_file: String,
    /// Inputs by value reference 0–5.
    inputs: [f64; 6],
    plant: Option<Plant>,
    out: Outputs,
}

impl Default for PlantFmu {
    fn default() -> Self {
        Self::new()
    }
}

/// The parameter field behind a Real parameter's value reference (vx0 and mu_road excepted).
fn real_param(p: &mut SimParams, vr: u32) -> Option<&mut f64> {
    let v = &mut p.vehicle;
    Some(match vr {
        302 => &mut v.mass,
        303 => &mut v.yaw_inertia,
        304 => &mut v.lf,
        305 => &mut v.lr,
        306 => &mut v.track,
        307 => &mut v.cg_height,
        308 => &mut v.wheel_radius,
        309 => &mut v.wheel_inertia,
        310 => &mut v.torque_add_max,
        311 => &mut v.steering_ratio,
        312 => &mut p.plant.step,
        _ => return None,
    })
}

fn name(vr: u32) -> &'static str {
    vars::find(PLANT, vr, Type::Real).map_or("?", |v| v.name)
}

impl PlantFmu {
    pub fn new() -> Self {
        let params = SimParams::default();
        PlantFmu {
            params,
            vx0: 20.0,
            mu_road: params.road.mu,
            set: Vec::new(),
            config_file: String::new(),
            inputs: [0.0; 6],
            plant: None,
            out: Outputs::default(),
        }
    }

    /// The plant input for the held FMU inputs: additional torques clipped to their range.
    fn input(&self) -> Input {
        self.input_with(&self.params)
    }

    fn input_with(&self, p: &SimParams) -> Input {
        let td = self.inputs[vars::P_TORQUE_DRIVER as usize];
        // The same range as the native runner's.
        let (lo, hi) = evsc_core::control::additional_torque_range(td, p.vehicle.torque_add_max);
        Input {
            handwheel: self.inputs[vars::P_HANDWHEEL as usize],
            torque_cmd: core::array::from_fn(|i| td + self.inputs[i].clamp(lo, hi)),
        }
    }

    /// The effective parameters (config file, then the values set) and the plant at the start.
    fn build(&self, start_time: f64) -> Result<(SimParams, Plant), String> {
        let mut p = if self.config_file.is_empty() {
            SimParams::default()
        } else {
            evsc_sim::params::load(Some(std::path::Path::new(&self.config_file)))
                .map_err(|e| format!("config_file: {e}"))?
                .plant_view()
        };
        let defaults = SimParams::default();
        for &vr in &self.set {
            let (mut from, mut start) = (self.params, defaults);
            if let (Some(dst), Some(src), Some(start)) =
                (real_param(&mut p, vr), real_param(&mut from, vr), real_param(&mut start, vr))
            {
                // A value left at its start value does not override the file: tools set them all.
                if *src != *start {
                    *dst = *src;
                }
            }
        }
        p.validate().map_err(|e| format!("invalid parameters: {e}"))?;
        if !(0.0..=100.0).contains(&self.vx0) {
            return Err(format!("parameter vx0 = {} is outside the allowed range [0, 100] m/s", self.vx0));
        }
        let (lo, hi) = evsc_core::params::MU_RANGE;
        if !(lo..=hi).contains(&self.mu_road) {
            return Err(format!(
                "parameter mu_road = {} is outside the allowed range [{lo}, {hi}]",
                self.mu_road
            ));
        }
        if let Some(k) = self.inputs.iter().position(|x| !x.is_finite()) {
            return Err(format!(
                "input {} = {} is not finite at initialization",
                name(k as u32),
                self.inputs[k]
            ));
        }
        let mut plant = Plant::new(&p, Road::Uniform { mu: self.mu_road }, self.vx0);
        plant.t = start_time;
        // The motors start at the commanded torque, as when the run begins in steady driving.
        plant.state.torque = self.input_with(&p).torque_cmd;
        Ok((p, plant))
    }

    fn state_output(&self, vr: u32) -> Option<f64> {
        let built;
        let (p, out) = match &self.plant {
            Some(p) => (p, self.out),
            None => {
                // Before initialization ends: the start state from the parameters and inputs so far.
                built = self.build(0.0).ok()?.1;
                let out = built.outputs(&self.input());
                (&built, out)
            }
        };
        let (s, o) = (&p.state, &out);
        Some(match vr {
            100 => s.vx,
            101 => s.vy,
            102 => s.yaw_rate,
            103 => o.ax,
            104 => o.ay,
            105 => o.delta_f,
            106..=109 => s.omega[(vr - 106) as usize],
            110 => o.mu.iter().copied().fold(f64::INFINITY, f64::min),
            111 => s.x,
            112 => s.y,
            113 => s.psi,
            114 => o.beta,
            115..=118 => o.slip[(vr - 115) as usize],
            _ => return None,
        })
    }
}

impl Model for PlantFmu {
    fn get_real(&self, vr: u32) -> Result<f64, String> {
        match vr {
            0..=5 => Ok(self.inputs[vr as usize]),
            100..=118 => Ok(self.state_output(vr).unwrap_or(f64::NAN)),
            300 => Ok(self.vx0),
            301 => Ok(self.mu_road),
            _ => {
                let mut p = self.params;
                real_param(&mut p, vr)
                    .map(|x| *x)
                    .ok_or_else(|| format!("no Real variable with value reference {vr}"))
            }
        }
    }

    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        if vr <= 5 {
            self.inputs[vr as usize] = value;
            return Ok(());
        }
        if !value.is_finite() {
            return Err(format!("parameter {} = {value} is not finite", name(vr)));
        }
        match vr {
            300 => self.vx0 = value,
            301 => self.mu_road = value,
            _ => {
                *real_param(&mut self.params, vr)
                    .ok_or_else(|| format!("no settable Real variable with value reference {vr}"))? = value
            }
        }
        self.set.push(vr);
        Ok(())
    }

    fn get_integer(&self, vr: u32) -> Result<i32, String> {
        Err(format!("no Integer variable with value reference {vr}"))
    }

    fn set_integer(&mut self, vr: u32, _: i32) -> Result<(), String> {
        Err(format!("no Integer variable with value reference {vr}"))
    }

    fn get_string(&self, vr: u32) -> Result<String, String> {
        match vr {
            vars::P_CONFIG => Ok(self.config_file.clone()),
            _ => Err(format!("no String variable with value reference {vr}")),
        }
    }

    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), String> {
        match vr {
            vars::P_CONFIG => {
                self.config_file = value.to_string();
                Ok(())
            }
            _ => Err(format!("no String variable with value reference {vr}")),
        }
    }

    fn initialize(&mut self, start_time: f64) -> Result<Option<String>, String> {
        let (p, plant) = self.build(start_time)?;
        self.params = p;
        self.out = plant.outputs(&self.input());
        self.plant = Some(plant);
        Ok(None)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<Option<String>, String> {
        if !(h.is_finite() && h > 0.0 && t.is_finite()) {
            return Err(format!("communication step from t = {t} by h = {h}: h must be positive and finite"));
        }
        if let Some(k) = self.inputs.iter().position(|x| !x.is_finite()) {
            return Err(format!(
                "input {} = {} is not finite; the step was not taken",
                name(k as u32),
                self.inputs[k]
            ));
        }
        let u = self.input();
        let step = self.params.plant.step;
        if h / step > 1e7 {
            return Err(format!(
                "a communication step of {h} s holds more than 1e7 integration steps of {step} s"
            ));
        }
        let n = ((h / step) - 1e-9).ceil().max(1.0) as usize;
        let plant = self.plant.as_mut().ok_or("the plant is not initialized")?;
        let before = plant.state;
        for _ in 0..n {
            plant.step_by(&u, h / n as f64);
        }
        if !plant.state.is_finite() {
            (plant.state, plant.t) = (before, t);
            return Err(format!(
                "the vehicle state became non-finite in the step from t = {t}; the step was undone"
            ));
        }
        plant.t = t + h;
        self.out = plant.outputs(&u);
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_file_that_is_a_device_is_refused_not_read_forever() {
        for m in [&mut PlantFmu::new() as &mut dyn Model, &mut crate::controller::ControllerFmu::new()] {
            let vr = if m.get_string(vars::P_CONFIG).is_ok() { vars::P_CONFIG } else { vars::C_CONFIG };
            m.set_string(vr, "/dev/zero").unwrap();
            let e = m.initialize(0.0).unwrap_err();
            assert_eq!(e, "config_file: cannot read /dev/zero: not a regular file but a character device");
        }
    }

    #[test]
    fn a_config_files_plant_car_is_the_fmus_car_and_its_parameters_set_it() {
        let d = std::env::temp_dir().join(format!("evsc-fmu-plant-car-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let f = d.join("p.toml");
        std::fs::write(&f, "[vehicle]\nmass = 1500.0\n[plant.vehicle]\nmass = 1980.0\ntrack_rear = 1.55\n")
            .unwrap();
        let mut fmu = PlantFmu::new();
        fmu.set_string(vars::P_CONFIG, f.to_str().unwrap()).unwrap();
        let (p, plant) = fmu.build(0.0).unwrap();
        // The plant FMU simulates the file's plant car, not its declared [vehicle].
        assert_eq!(
            (p.vehicle.mass, plant.car().vehicle.mass, plant.car().track_rear),
            (1980.0, 1980.0, 1.55)
        );
        // Its mass parameter sets that car.
        fmu.set_real(302, 2100.0).unwrap();
        let (_, plant) = fmu.build(0.0).unwrap();
        assert_eq!(plant.car().vehicle.mass, 2100.0);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
