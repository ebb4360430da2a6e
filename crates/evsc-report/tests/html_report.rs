//! The HTML report: well-formed, complete, escaped and self-contained.

mod common;

use common::{scorecard, TempDir};
use evsc_report::html::{self, Figure, Section};
use evsc_report::plot::{self, Panel, Series, PALETTE};
use evsc_report::scorecard::Scorecard;
use scraper::{Html, Selector};

const CONTROLLERS: [&str; 4] = ["off", "fixed", "adaptive", "esc"];

fn sel(s: &str) -> Selector {
    Selector::parse(s).unwrap()
}

fn figure_svg(title: &str) -> String {
    let pts: Vec<(f64, f64)> = (0..50).map(|i| (i as f64 * 0.1, (i as f64 * 0.3).sin())).collect();
    plot::Figure {
        title: title.into(),
        columns: 1,
        panels: vec![Panel {
            title: "Yaw rate".into(),
            x_label: "time [s]".into(),
            y_label: "γ [rad/s]".into(),
            series: vec![Series::solid("γ", PALETTE[0], pts)],
            ..Panel::default()
        }],
        panel_size: (500, 300),
    }
    .to_svg()
    .unwrap()
}

/// One section per test kind (shared by its rows at each μ), one for a row of its own.
fn sections(sc: &Scorecard) -> Vec<Section> {
    let mut v = vec![Section {
        id: "fmvss126".into(),
        title: "FMVSS 126 sine with dwell".into(),
        intro: "The sine with dwell at 0.8 Hz.\n\nTwo paragraphs.".into(),
        figures: vec![
            Figure { caption: "Yaw rate, all controllers".into(), svg: figure_svg("one") },
            Figure { caption: "Second".into(), svg: figure_svg("two") },
        ],
    }];
    v.push(Section {
        id: sc.tests[1].id.clone(),
        title: String::new(),
        intro: "A row with a section of its own.".into(),
        figures: vec![Figure {
            caption: "prologue".into(),
            svg: format!("<?xml version=\"1.0\"?>\n{}", figure_svg("p")),
        }],
    });
    v.push(Section {
        id: "no-such-row".into(),
        title: "Notes".into(),
        intro: "Not tied to a row.".into(),
        figures: vec![],
    });
    v
}

fn parse(page: &str) -> Html {
    let doc = Html::parse_document(page);
    assert!(doc.errors.is_empty(), "parse errors: {:?}", doc.errors);
    doc
}

#[test]
fn every_test_row_and_controller_appears() {
    let sc = scorecard(16, &CONTROLLERS);
    let page = html::render(&sc, &sections(&sc));
    let doc = parse(&page);
    // The scorecard table: a header per controller, a row per test id, a cell per controller.
    let heads: Vec<String> =
        doc.select(&sel("table.scorecard thead th")).map(|t| t.text().collect::<String>()).collect();
    assert_eq!(heads[2..], CONTROLLERS.map(String::from));
    let rows: Vec<_> = doc.select(&sel("table.scorecard tbody tr")).collect();
    assert_eq!(rows.len(), sc.tests.len());
    for (tr, row) in rows.iter().zip(&sc.tests) {
        assert_eq!(tr.value().attr("data-test-id"), Some(row.id.as_str()));
        assert_eq!(tr.select(&sel("td.v")).count(), CONTROLLERS.len());
        // The row's link leads to an element of the page.
        let href = tr.select(&sel("a")).next().unwrap().value().attr("href").unwrap();
        let target = &href[1..];
        assert_eq!(doc.select(&sel(&format!("[id=\"{target}\"]"))).count(), 1, "{href}");
        // And its section shows it with a criteria table of every controller.
        let block = doc.select(&sel(&format!("section.test [data-test-id=\"{}\"]", row.id))).next();
        let block = block.unwrap_or_else(|| panic!("no section for {}", row.id));
        let th: Vec<String> =
            block.select(&sel("table.criteria thead th")).map(|t| t.text().collect::<String>()).collect();
        assert_eq!(th[3..], CONTROLLERS.map(String::from));
    }
    // Ids are unique.
    let mut ids: Vec<&str> = doc.select(&sel("[id]")).filter_map(|e| e.value().attr("id")).collect();
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n, "duplicate ids");
    // Rows of one test kind share the section passed for the kind; the row with its own keeps it.
    let fmvss = doc.select(&sel("section#fmvss126")).next().unwrap();
    let kinds = sc.tests.iter().filter(|r| r.test == "fmvss126").count();
    assert_eq!(fmvss.select(&sel("div.row")).count(), kinds);
    assert_eq!(fmvss.select(&sel("figure svg")).count(), 2);
    assert_eq!(fmvss.select(&sel("p")).filter(|p| p.text().any(|t| t == "Two paragraphs.")).count(), 1);
    assert!(doc.select(&sel(&format!("section[id=\"{}\"] svg", sc.tests[1].id))).next().is_some());
    assert!(doc.select(&sel("section#no-such-row")).next().is_some());
    // Totals per controller.
    let totals: Vec<_> = doc.select(&sel("table.totals tbody tr")).collect();
    assert_eq!(totals.len(), CONTROLLERS.len());
    // The criteria are in the cells' details.
    assert!(doc.select(&sel("table.scorecard td.v-pass details li")).count() > 0);
    assert!(page.contains("FMVSS 126 S5.2.1") && page.contains("≤ 0.35") && page.contains("≥ 1.83 m"));
    assert!(page.contains("non-finite state at t = 1.23 s"));
    // The prologue of the figure is gone; the ids of the inline pictures are their own.
    assert!(!page.contains("<?xml"));
}

#[test]
fn hostile_names_are_escaped() {
    let mut sc = scorecard(3, &CONTROLLERS);
    sc.campaign = "<script>alert('campaign')</script>".into();
    sc.controllers[1] = "<script>alert(\"c\")</script>&amp;".into();
    for row in &mut sc.tests {
        row.cells[1].controller = sc.controllers[1].clone();
    }
    sc.tests[0].title = "</td></tr></table><script>x</script>".into();
    sc.tests[0].conditions = "μ < 0.3 & \"wet\"".into();
    sc.tests[0].cells[0].key_figure = "<img src=x onerror=alert(1)>".into();
    sc.tests[0].cells[0].error = Some("<b>boom</b>".into());
    sc.tests[0].cells[0].criteria[0].name = "<i>ratio</i>".into();
    let secs = vec![Section {
        id: "\" onmouseover=\"x".into(),
        title: "<script>t</script>".into(),
        intro: "<script>i</script>".into(),
        figures: vec![Figure {
            caption: "<script>f</script>".into(),
            svg: "<svg><script>s</script></svg>".into(),
        }],
    }];
    let page = html::render(&sc, &secs);
    let doc = parse(&page);
    assert!(!page.to_lowercase().contains("<script"), "raw <script> in the page");
    assert!(!page.contains("<img") && !page.contains("onmouseover=\""));
    assert_eq!(doc.select(&sel("script, img")).count(), 0);
    // The names read back as written.
    let heads: Vec<String> =
        doc.select(&sel("table.scorecard thead th")).map(|t| t.text().collect::<String>()).collect();
    assert_eq!(heads[3], sc.controllers[1]);
    assert!(doc.root_element().text().any(|t| t.contains("μ < 0.3 & \"wet\"")));
    // The unsafe figure is left out, with a note.
    assert!(page.contains("is left out"));
}

#[test]
fn no_external_references() {
    let sc = scorecard(8, &CONTROLLERS);
    let page = html::render(&sc, &sections(&sc));
    let doc = parse(&page);
    // The only URL is the SVG namespace, in the xmlns attribute of the inline pictures.
    let svgs = doc.select(&sel("svg")).count();
    assert!(svgs >= 4, "{svgs}");
    let ns = "xmlns=\"http://www.w3.org/2000/svg\"";
    assert_eq!(page.matches(ns).count(), svgs);
    let rest = page.replace(ns, "");
    assert!(
        !rest.contains("http://") && !rest.contains("https://") && !rest.contains("//"),
        "an URL is left"
    );
    for e in doc.select(&sel("[href], [src], [xlink\\:href]")) {
        for a in ["href", "src", "xlink:href"] {
            if let Some(v) = e.value().attr(a) {
                assert!(v.starts_with('#'), "{a}={v}");
            }
        }
    }
    assert_eq!(doc.select(&sel("script, link, iframe, object, embed, img")).count(), 0);
    assert!(!page.contains("@import") && !page.contains("url("));
}

#[test]
fn partial_banner_lists_what_did_not_run() {
    let mut sc = scorecard(9, &CONTROLLERS);
    let doc = parse(&html::render(&sc, &[]));
    let banner = doc.select(&sel(".partial")).next().expect("no partial banner");
    let text: String = banner.text().collect();
    let missing = sc.not_run();
    assert!(!missing.is_empty());
    assert!(text.contains(&format!("{} of {} cells did not run", missing.len(), 9 * 4)), "{text}");
    assert!(text.contains(&missing[0].0.id));
    assert!(doc.select(&sel("title")).next().unwrap().text().any(|t| t.contains("partial")));
    sc.partial = false;
    let doc = parse(&html::render(&sc, &[]));
    assert!(doc.select(&sel(".partial")).next().is_none());
}

#[test]
fn empty_scorecard_renders_and_write_is_atomic() {
    let sc = Scorecard {
        campaign: String::new(),
        partial: false,
        controllers: vec![],
        tests: vec![],
        totals: vec![],
        wall_time_s: f64::NAN,
        version: String::new(),
    };
    parse(&html::render(&sc, &[]));
    // The parser does report errors, so an empty list above means something.
    assert!(!Html::parse_document("<!DOCTYPE html><p></div>").errors.is_empty());
    let d = TempDir::new("html-write");
    let p = d.path().join("report.html");
    let sc = scorecard(4, &CONTROLLERS);
    assert_eq!(html::write(&p, &sc, &sections(&sc)).unwrap(), p);
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    parse(&std::fs::read_to_string(&p).unwrap());
    let e = html::write(&d.path().join("missing").join("report.html"), &sc, &[]).unwrap_err();
    assert!(format!("{e:#}").contains("report.html"));
}
