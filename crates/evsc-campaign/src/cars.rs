//! The battery over several cars (`evsc campaign --cars compact,suv,van,sports`): the whole
//! campaign once per car, the plant on that car and the controllers on that car's parameter set,
//! and a scorecard with a car axis.
//!
//! The folder `campaign-cars-NNN/` holds one campaign folder per car (`<car>/`, as `evsc campaign`
//! writes it), `scorecard.json` ([`CarsScorecard`]: every car's scorecard and the car × controller
//! summary), `summary.png`/`.svg` (the summary matrix: a row per car, a cell per controller with
//! its passes of the judged tests) and `report.html` (the summary, then each car's scorecard).

use crate::spec::Campaign;
use crate::{check_rows, new_run_dir, plan, run_in, Options};
use anyhow::{Context, Result};
use evsc_report::html::{Figure, Section};
use evsc_report::scorecard::{Cell, Criterion, Relation, Scorecard, TestRow, Verdict};
use evsc_sim::params::SimParams;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// One car of the campaign: its name (a built-in car or a file's stem) and its parameter set.
#[derive(Clone, Debug)]
pub struct Car {
    pub name: String,
    pub params: SimParams,
}

impl Car {
    /// The car with its controllers calibrated the way a user onboards a car: the standard
    /// manoeuvres driven on its plant, logged by its sensors (`--sensors realistic`), fitted by
    /// `evsc calibrate` over its declared `[vehicle]`, the identified keys set. The plant is as it was.
    pub fn calibrated(name: String, params: &SimParams) -> Result<Car> {
        let logs: Vec<_> = evsc_calibrate::drive::drive(params, true)
            .map_err(|e| anyhow::anyhow!("car {name}: {e}"))?
            .into_iter()
            .map(|d| d.log)
            .collect();
        let cal = evsc_calibrate::calibrate(&logs, &evsc_calibrate::Declared::of(&params.core()))
            .map_err(|e| anyhow::anyhow!("car {name}: {e}"))?;
        let params =
            evsc_calibrate::output::apply(&cal, params).map_err(|e| anyhow::anyhow!("car {name}: {e}"))?;
        Ok(Car { name, params })
    }
}

/// One car's battery in the combined scorecard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarScorecard {
    pub car: String,
    /// The car's parameter set's road friction (the tests set their own).
    pub mu: f64,
    /// The car's folder, relative to the campaign's.
    pub folder: String,
    pub scorecard: Scorecard,
}

/// `scorecard.json` of a campaign over cars.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarsScorecard {
    pub campaign: String,
    /// True when interrupted: the cars after the interruption are missing, the one under way
    /// partial.
    pub partial: bool,
    pub controllers: Vec<String>,
    pub cars: Vec<CarScorecard>,
    /// The car × controller summary: a row per car, a cell per controller, passing when the
    /// controller passed every judged test on that car.
    pub summary: Scorecard,
    pub wall_time_s: f64,
    pub version: String,
}

/// What a campaign over cars left.
#[derive(Clone, Debug)]
pub struct CarsOutcome {
    pub dir: PathBuf,
    pub scorecard: CarsScorecard,
}

/// Runs `campaign` on every car in turn (each car's runs in parallel). Every car's tests are
/// planned and checked before anything runs. `progress(done, total)` counts runs over all cars
/// (the total grows as later cars are planned).
pub fn run_cars(
    campaign: &Campaign,
    cars: &[Car],
    opts: &Options,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<CarsOutcome> {
    anyhow::ensure!(!cars.is_empty(), "--cars names no car");
    let mut names = std::collections::HashSet::new();
    for c in cars {
        anyhow::ensure!(names.insert(crate::slug(&c.name)), "--cars names the car `{}` twice", c.name);
    }
    let started = std::time::Instant::now();
    let mut plans = Vec::with_capacity(cars.len());
    for c in cars {
        let rows = plan(campaign, &c.params).with_context(|| format!("car {}", c.name))?;
        check_rows(&rows, &c.params).with_context(|| format!("car {}", c.name))?;
        plans.push(rows);
    }
    let run_dir = new_run_dir(&opts.out, "campaign-cars")?;
    let dir = run_dir.path().to_path_buf();
    let mut done_cars = Vec::new();
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let result = (|| -> Result<()> {
        for (k, (c, rows)) in cars.iter().zip(&plans).enumerate() {
            if cancel.load(Ordering::Relaxed) {
                break;
            }
            let folder = crate::slug(&c.name);
            let car_dir = dir.join(&folder);
            std::fs::create_dir(&car_dir).with_context(|| format!("cannot create {}", car_dir.display()))?;
            let base = finished.load(Ordering::Relaxed);
            let left = cars.len() - k;
            let car_progress = |d: usize, t: usize| progress(base + d, base + t * left);
            let (scorecard, _) = run_in(
                campaign,
                &c.params,
                rows,
                &car_dir,
                opts,
                &car_progress,
                cancel,
                std::time::Instant::now(),
                &crate::registry,
            )
            .with_context(|| format!("car {}", c.name))?;
            finished
                .fetch_add(scorecard.tests.iter().map(|r| r.cells.len()).sum::<usize>(), Ordering::Relaxed);
            done_cars.push(CarScorecard { car: c.name.clone(), mu: c.params.road.mu, folder, scorecard });
        }
        Ok(())
    })();
    if let Err(e) = result {
        let part = run_dir.keep();
        return Err(e.context(format!("the cars' runs written so far are in {}", part.display())));
    }
    let partial = cancel.load(Ordering::Relaxed)
        || done_cars.len() < cars.len()
        || done_cars.iter().any(|c| c.scorecard.partial);
    let mut summary = summary(campaign, &done_cars, partial);
    summary.wall_time_s = started.elapsed().as_secs_f64();
    let scorecard = CarsScorecard {
        campaign: campaign.name.clone(),
        partial,
        controllers: campaign.controllers.clone(),
        cars: done_cars,
        summary,
        wall_time_s: started.elapsed().as_secs_f64(),
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    let written = (|| -> Result<()> {
        evsc_report::scorecard::save(&scorecard.summary, &dir.join("summary"))?;
        let sections: Vec<Section> = scorecard
            .cars
            .iter()
            .map(|c| {
                Ok(Section {
                    id: c.car.clone(),
                    title: format!("{}: the battery's scorecard", c.car),
                    intro: format!(
                        "The plant on the car {car}, the controllers on its parameter set. Every \
                         test with its criteria and figures: {folder}/report.html beside this page.",
                        car = c.car,
                        folder = c.folder
                    ),
                    figures: vec![Figure::from_file(
                        format!("{}: tests × controllers", c.car),
                        &dir.join(&c.folder).join("scorecard.svg"),
                    )?],
                })
            })
            .collect::<Result<_>>()?;
        evsc_report::html::write(&dir.join("report.html"), &scorecard.summary, &sections)?;
        // Last: a folder with a scorecard has everything else.
        evsc_report::run::write_json(&scorecard, &dir.join("scorecard.json"))?;
        Ok(())
    })();
    if let Err(e) = written {
        let part = run_dir.keep();
        return Err(e.context(format!("the runs written so far are in {}", part.display())));
    }
    Ok(CarsOutcome { dir: run_dir.finish()?, scorecard })
}

/// The car × controller matrix as a scorecard: a row per car, a cell per controller passing when
/// the controller passed every judged test on that car (its key figure "N/M passed").
pub fn summary(campaign: &Campaign, cars: &[CarScorecard], partial: bool) -> Scorecard {
    let tests = cars
        .iter()
        .map(|c| {
            let totals = c.scorecard.totals_in_order();
            let cells = totals
                .iter()
                .map(|t| {
                    let judged = t.judged();
                    let verdict = if t.error > 0 {
                        Verdict::Error
                    } else if t.not_run > 0 && t.pass + t.fail == 0 {
                        Verdict::NotRun
                    } else if t.pass == judged {
                        Verdict::Pass
                    } else {
                        Verdict::Fail
                    };
                    let figures = BTreeMap::from([
                        ("passed".to_string(), t.pass as f64),
                        ("failed".to_string(), t.fail as f64),
                        ("judged".to_string(), judged as f64),
                        ("errors".to_string(), t.error as f64),
                    ]);
                    Cell {
                        controller: t.controller.clone(),
                        verdict,
                        key_figure: t.passed_text(),
                        criteria: vec![Criterion::new(
                            "judged tests passed",
                            "the battery's criteria (docs/campaign.md)",
                            Relation::AtLeast,
                            judged as f64,
                            Some(t.pass as f64),
                            "tests",
                        )],
                        figures,
                        error: None,
                        runs: vec![c.folder.clone()],
                    }
                })
                .collect();
            TestRow {
                id: c.car.clone(),
                test: c.car.clone(),
                title: format!("car {}", c.car),
                conditions: format!("the {} battery on this car", campaign.name),
                mu: c.mu,
                key_figure: "judged tests passed".into(),
                cells,
            }
        })
        .collect();
    let mut sc = Scorecard {
        campaign: format!("{} over cars", campaign.name),
        partial,
        controllers: campaign.controllers.clone(),
        tests,
        totals: vec![],
        wall_time_s: 0.0,
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    sc.tally();
    sc
}
