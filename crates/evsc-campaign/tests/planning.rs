//! Campaign planning refuses what would run nothing, stays linear, and never names a run folder
//! like one of the campaign's own files (docs/reliability.md, the defects).

use evsc_campaign::spec::Campaign;
use evsc_sim::params::SimParams;

fn plan(text: &str) -> anyhow::Result<Vec<evsc_campaign::battery::Row>> {
    let c = Campaign::parse(text, "c.toml").map_err(|e| anyhow::anyhow!("{e}"))?;
    evsc_campaign::plan(&c, &SimParams::default())
}

#[test]
fn a_campaign_that_plans_no_run_is_refused_naming_the_tests() {
    let e = plan("name = \"x\"\ncontrollers = [\"off\"]\ntest = []\n").unwrap_err().to_string();
    assert!(e.contains("no tests") || e.contains("test"), "{e}");
    // Every level beyond what the car can do on ice: the step steer plans nothing.
    let text = "name = \"x\"\ncontrollers = [\"off\"]\n\
        [[test]]\nkind = \"scenario\"\nscenario = \"dlc-decel\"\n\
        [[test]]\nkind = \"step-steer\"\nmu = [0.2]\nay_g = [0.9, 1.2]\nnear_limit = 0.0\n";
    let e = plan(text).unwrap_err().to_string();
    assert!(e.contains("test[1] (step-steer)") && e.contains("plan no run"), "{e}");
}

#[test]
fn thousands_of_tests_plan_unique_folders() {
    let mut text = String::from("name = \"x\"\ncontrollers = [\"off\"]\n");
    for _ in 0..3000 {
        text.push_str("[[test]]\nkind = \"scenario\"\nscenario = \"step-steer\"\n");
    }
    let rows = plan(&text).unwrap();
    assert_eq!(rows.len(), 3000);
    let ids: std::collections::HashSet<&str> = rows.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids.len(), 3000, "every run folder its own");
    assert!(ids.contains("step-steer") && ids.contains("step-steer-2") && ids.contains("step-steer-3000"));
}

#[test]
fn a_test_named_like_the_campaigns_own_files_gets_another_folder() {
    let dir = std::env::temp_dir().join(format!("evsc-planning-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut ids = Vec::new();
    for name in ["scorecard", "scorecard.json", "Report.html"] {
        let s = evsc_sim::scenario::Scenario::builtin("step-steer").unwrap().to_toml();
        let f = dir.join(format!("{}.toml", name.replace('.', "_")));
        std::fs::write(&f, s.replace("name = \"step-steer\"", &format!("name = {name:?}"))).unwrap();
        let text = format!(
            "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"scenario\"\nscenario = {:?}\n",
            f.to_str().unwrap()
        );
        ids.push(plan(&text).unwrap()[0].id.clone());
    }
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(ids, ["test-scorecard", "test-scorecard.json", "test-Report.html"]);
}
