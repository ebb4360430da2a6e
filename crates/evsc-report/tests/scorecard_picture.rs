//! The scorecard's picture: written atomically as PNG and SVG, sized from its content.

mod common;

use common::{png_size, scorecard, TempDir};
use evsc_report::scorecard::{picture_size, save, svg};

const CONTROLLERS: [&str; 4] = ["off", "fixed", "adaptive", "esc"];

#[test]
fn picture_is_written_as_png_and_svg() {
    let d = TempDir::new("sc-files");
    let sc = scorecard(25, &["off", "fixed", "adaptive", "esc", "esc-mpc"]);
    let files = save(&sc, &d.path().join("scorecard")).unwrap();
    assert_eq!(files, [d.path().join("scorecard.png"), d.path().join("scorecard.svg")]);
    let (w, h) = png_size(&files[0]);
    assert_eq!((w, h), picture_size(&sc).unwrap());
    // Legible at 100 %: ~25 rows of at least 40 px, 5 columns of at least 120 px.
    assert!(h > 25 * 40 && w > 5 * 120, "{w} × {h}");
    let text = std::fs::read_to_string(&files[1]).unwrap();
    assert!(text.contains(&format!("width=\"{w}\"")) && text.contains(&format!("height=\"{h}\"")));
    for needle in ["PARTIAL", "passed", "FMVSS 126 sine with dwell — μ 0.9, 80 km/h, coasting", "esc-mpc"]
    {
        assert!(text.contains(needle), "the SVG lacks {needle}");
    }
    // Only the two files: no temporary left behind.
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 2);
    // Written for looking at by hand.
    if let Ok(out) = std::env::var("EVSC_SCORECARD_PNG") {
        std::fs::copy(&files[0], out).unwrap();
    }
}

#[test]
fn picture_grows_with_rows_and_controllers() {
    let (w5, h5) = picture_size(&scorecard(5, &CONTROLLERS)).unwrap();
    let (_, h10) = picture_size(&scorecard(10, &CONTROLLERS)).unwrap();
    let (w20, h20) = picture_size(&scorecard(20, &CONTROLLERS)).unwrap();
    assert!(h10 > h5 && h20 - h10 == 2 * (h10 - h5), "{h5} {h10} {h20}");
    let (w2, _) = picture_size(&scorecard(5, &CONTROLLERS[..2])).unwrap();
    assert!(w5 > w2);
    let d = TempDir::new("sc-grow");
    let small = save(&scorecard(5, &CONTROLLERS), &d.path().join("small")).unwrap();
    let large = save(&scorecard(20, &CONTROLLERS), &d.path().join("large")).unwrap();
    assert_eq!(png_size(&small[0]), (w5, h5));
    assert_eq!(png_size(&large[0]), (w20, h20));
}

#[test]
fn partial_marking_shows_only_when_partial() {
    let mut sc = scorecard(3, &CONTROLLERS);
    assert!(svg(&sc).unwrap().contains("PARTIAL"));
    sc.partial = false;
    assert!(!svg(&sc).unwrap().contains("PARTIAL"));
}

#[test]
fn totals_are_counted_when_missing_and_odd_input_draws() {
    let mut sc = scorecard(4, &CONTROLLERS);
    let text = svg(&sc).unwrap();
    let t = sc.totals_in_order();
    assert!(text.contains(&t[0].passed_text()));
    sc.tally();
    assert_eq!(sc.totals, t);
    // A cell missing, cells in another order, hostile and very long names, no rows at all.
    sc.tests[0].cells.pop();
    sc.tests[1].cells.reverse();
    sc.controllers[1] = "<script>alert(1)</script> & \"q\"".repeat(20);
    sc.tests[2].title = "x".repeat(2000);
    sc.tests[3].cells[0].key_figure = "∞ ".repeat(500);
    let (w, _) = picture_size(&sc).unwrap();
    assert!(w < 2400, "{w}");
    assert!(!svg(&sc).unwrap().contains("<script>"));
    sc.tests.clear();
    sc.controllers.clear();
    sc.totals.clear();
    assert!(picture_size(&sc).unwrap().0 > 0);
    let d = TempDir::new("sc-empty");
    assert_eq!(save(&sc, &d.path().join("empty")).unwrap().len(), 2);
}

#[test]
fn failure_names_the_path() {
    let d = TempDir::new("sc-missing");
    let base = d.path().join("no-such-folder").join("scorecard");
    let e = save(&scorecard(2, &CONTROLLERS), &base).unwrap_err();
    assert!(format!("{e:#}").contains("scorecard.png"), "{e:#}");
}

#[test]
fn a_huge_scorecard_draws_a_bounded_picture() {
    let sc = scorecard(2000, &CONTROLLERS);
    let (w, h) = picture_size(&sc).unwrap();
    assert!(h < 300 * 44 + 400, "{w} × {h}");
    assert!(svg(&sc).unwrap().contains("1700 more test rows"));
}
