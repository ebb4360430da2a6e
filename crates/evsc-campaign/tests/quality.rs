//! Controllers A and B at the defaults in closed loop, on short versions of the battery's tests:
//! they keep the wheels rolling, do no harm to a healthy car, fade out smoothly at low speed and
//! do not chatter; and the built-in `paper` set still gives the paper's controller.
//!
//! Every run lifts the upper layer's wall-clock cap (`upper.max_time`), so that what a test sees
//! does not depend on how fast the machine (or a debug build) is.

use evsc_campaign::battery::{
    self, builtin_with, uniform, CHATTER_MAX, MU_SPLIT_BETA_MAX_DEG, WHEEL_SLIP_MAX_S,
};
use evsc_campaign::controllers::make;
use evsc_sim::indices::{summarize, Summary};
use evsc_sim::params::SimParams;
use evsc_sim::runner::{run, RunOutput};
use evsc_sim::scenario::Scenario;

fn uncapped(mut p: SimParams) -> SimParams {
    p.upper.max_time = 1.0;
    p
}

fn simulate(s: &Scenario, controller: &str, p: &SimParams) -> (RunOutput, Summary) {
    let mut c = make(controller, p).unwrap();
    let out = run(s, p, c.as_mut(), &mut |_| {});
    let sum = summarize(&out);
    (out, sum)
}

fn step_steer(ay_g: f64) -> Scenario {
    builtin_with(
        "step-steer",
        &[("road", uniform(0.9)), ("steering.angle_deg", None), ("steering.ay_g", Some(ay_g.into()))],
    )
    .unwrap()
}

#[test]
fn healthy_step_steer_the_controllers_stay_out_of_the_way() {
    let p = uncapped(SimParams::default());
    let s = step_steer(0.2);
    let (_, off) = simulate(&s, "off", &p);
    for c in ["fixed", "adaptive"] {
        let (_, sum) = simulate(&s, c, &p);
        for crit in battery::do_no_harm(&sum, &off) {
            assert!(crit.pass, "{c}: {crit:?}");
        }
        // The torque it adds is small against its authority on four wheels.
        let authority = 4.0 * p.vehicle.torque_add_max;
        assert!(sum.mean_abs_torque_add_nm < 0.05 * authority, "{c}: Σ|ΔT| {}", sum.mean_abs_torque_add_nm);
        assert!(sum.torque_oscillation.hf_share <= CHATTER_MAX, "{c}: {:?}", sum.torque_oscillation);
    }
}

#[test]
fn mu_split_braking_no_wheel_locks_and_the_car_stays_straight() {
    let p = uncapped(SimParams::default());
    let s = Scenario::builtin("mu-split-braking").unwrap();
    for c in ["fixed", "adaptive"] {
        let (out, sum) = simulate(&s, c, &p);
        assert!(sum.completed && !sum.spun, "{c}: {sum:?}");
        assert!(sum.longest_wheel_slip_s <= WHEEL_SLIP_MAX_S, "{c}: {}", sum.longest_wheel_slip_s);
        assert!(sum.max_abs_beta_deg <= MU_SPLIT_BETA_MAX_DEG, "{c}: {}", sum.max_abs_beta_deg);
        assert!(sum.torque_oscillation.hf_share <= CHATTER_MAX, "{c}: {:?}", sum.torque_oscillation);
        // The low-μ wheels really were braked into their limit: the loops had work to do.
        assert!(out.log.iter().any(|l| l.slip[1] < -0.1 || l.slip[3] < -0.1), "{c}: no slip to control");
    }
    // The paper's controller, without the slip loops, locks a low-μ wheel for much longer.
    let paper = uncapped(evsc_sim::params::builtin("paper").unwrap());
    let (_, sum) = simulate(&s, "adaptive", &paper);
    assert!(sum.longest_wheel_slip_s > 5.0 * WHEEL_SLIP_MAX_S, "paper set: {}", sum.longest_wheel_slip_s);
}

#[test]
fn the_fade_at_low_speed_is_continuous_and_moves_the_car_by_nothing() {
    let p = uncapped(SimParams::default());
    let s = Scenario::builtin("mu-split-braking").unwrap();
    let (lo, hi) = (p.lower.vx_active, p.lower.vx_full);
    assert!(hi > lo);
    for c in ["fixed", "adaptive"] {
        let (out, _) = simulate(&s, c, &p);
        let band: Vec<_> = out.log.iter().filter(|l| l.vx < hi + 0.5).collect();
        assert!(band.len() > 10, "{c}: the run never reached the fade band");
        // No torque step in or below the band beyond a quarter of the authority per period.
        let tmax = p.vehicle.torque_add_max;
        for w in band.windows(2) {
            for i in 0..4 {
                let jump = (w[1].torque_add[i] - w[0].torque_add[i]).abs();
                assert!(jump < 0.25 * tmax, "{c}: wheel {i} jumps {jump} N·m at {} m/s", w[1].vx);
            }
        }
        // Below the active speed only the slip loops act, and below `esc`'s slip speed nothing.
        assert!(lo > p.esc.vx_min);
        assert!(band.iter().filter(|l| l.vx < p.esc.vx_min - 0.05).all(|l| l.torque_add == [0.0; 4]));
        // The hand-back swings the car by nothing: sideslip range below vx_full under 2°.
        let slow = out.log.iter().filter(|l| l.vx < hi && l.vx > 0.3);
        let (bmin, bmax) = slow.fold((f64::MAX, f64::MIN), |(a, b), l| (a.min(l.beta), b.max(l.beta)));
        assert!((bmax - bmin).to_degrees() < 2.0, "{c}: β from {bmin} to {bmax} rad");
    }
}

#[test]
fn the_paper_set_still_gives_the_papers_controller() {
    let p = uncapped(evsc_sim::params::builtin("paper").unwrap());
    let s = Scenario::builtin("dlc-decel").unwrap();
    let (_, b) = simulate(&s, "fixed", &p);
    let (_, a) = simulate(&s, "adaptive", &p);
    // docs/experiments.md: Pγ 0.0091 (B) and 0.0308 (A), PVy 1.121 and 0.871.
    let near = |x: f64, want: f64| (x / want - 1.0).abs() < 0.02;
    assert!(near(b.indices.p_gamma, 0.0091) && near(a.indices.p_gamma, 0.0308), "{b:?}\n{a:?}");
    assert!(near(b.indices.p_vy, 1.121) && near(a.indices.p_vy, 0.871), "{b:?}\n{a:?}");
    // The paper's claim holds there: A trades yaw tracking for less lateral speed.
    assert!(a.indices.p_vy < b.indices.p_vy);
}
