//! The scorecard part of the page: the pass/fail picture and the table of test rows × controllers,
//! each cell with its verdict, key figure and criteria, and the totals row.

use super::plan::{row_anchor, Planned};
use super::svg::inline_svg;
use super::text::{escape, verdict_mark, with_unit};
use crate::scorecard::{Cell, Criterion, Scorecard, Verdict};
use std::fmt::Write as _;

fn criterion_text(c: &Criterion) -> String {
    let measured = match c.value {
        Some(v) => format!("measured <b>{}</b>", escape(&with_unit(v, &c.unit))),
        None => "<b>not measured</b>".into(),
    };
    format!(
        "{} <b>{}</b>: {measured}, required {} {} <span class=\"small\">— {}</span>",
        verdict_mark(c.pass),
        escape(&c.name),
        c.relation.symbol(),
        escape(&with_unit(c.threshold, &c.unit)),
        escape(&c.source)
    )
}

/// A cell of the scorecard table: verdict, key figure and the details.
fn cell_html(h: &mut String, controller: &str, cell: Option<&Cell>) {
    let verdict = cell.map_or(Verdict::NotRun, |c| c.verdict);
    let _ = write!(
        h,
        "<td class=\"v v-{}\" data-controller=\"{}\"><span class=\"verdict\">{}</span>",
        verdict.slug(),
        escape(controller),
        verdict.label()
    );
    let Some(cell) = cell else {
        h.push_str("<span class=\"key\">—</span></td>");
        return;
    };
    let key = if cell.key_figure.trim().is_empty() { "—" } else { cell.key_figure.trim() };
    let _ = write!(h, "<span class=\"key\">{}</span>", escape(key));
    if !cell.criteria.is_empty() || cell.error.is_some() {
        let what = match (cell.criteria.len(), &cell.error) {
            (0, _) => "error".to_string(),
            (1, _) => "1 criterion".to_string(),
            (n, _) => format!("{n} criteria"),
        };
        let _ = write!(h, "<details><summary>{what}</summary>");
        if let Some(e) = &cell.error {
            let _ = write!(h, "<p class=\"err\">{}</p>", escape(e));
        }
        if !cell.criteria.is_empty() {
            h.push_str("<ul class=\"crit\">");
            for c in &cell.criteria {
                let _ = write!(
                    h,
                    "<li class=\"c-{}\">{}</li>",
                    if c.pass { "pass" } else { "fail" },
                    criterion_text(c)
                );
            }
            h.push_str("</ul>");
        }
        h.push_str("</details>");
    }
    h.push_str("</td>");
}

pub(super) fn scorecard_section(h: &mut String, sc: &Scorecard, plan: &[Planned<'_>]) {
    h.push_str("<section id=\"scorecard\">\n<h2>Scorecard</h2>\n");
    match crate::scorecard::svg(sc).ok().and_then(|s| inline_svg(&s, "scorecard", "scorecard picture")) {
        Some(svg) => {
            let _ = writeln!(
                h,
                "<figure class=\"picture\"><div class=\"wide\">{svg}</div><figcaption>Pass/fail matrix: \
                 tests × controllers, each cell with its key figure.</figcaption></figure>"
            );
        }
        None => h.push_str("<p class=\"missing\">The scorecard picture could not be drawn.</p>\n"),
    }
    h.push_str("<div class=\"wide\"><table class=\"scorecard\">\n<thead><tr><th scope=\"col\">Test</th><th scope=\"col\">Conditions</th>");
    for c in &sc.controllers {
        let _ = write!(h, "<th scope=\"col\">{}</th>", escape(c));
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for (i, row) in sc.tests.iter().enumerate() {
        let anchor = row_anchor(plan, i).unwrap_or_default();
        let _ = write!(
            h,
            "<tr data-test-id=\"{}\"><th scope=\"row\"><a href=\"#{}\">{}</a><div class=\"id\">{}</div></th>\
             <td>{}<div class=\"small\">key figure: {}</div></td>",
            escape(&row.id),
            escape(anchor),
            escape(&row.title),
            escape(&row.id),
            escape(&row.conditions),
            escape(&row.key_figure),
        );
        for (k, c) in sc.controllers.iter().enumerate() {
            cell_html(h, c, sc.cell(row, k));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n<tfoot><tr><th scope=\"row\" colspan=\"2\">Total</th>");
    for t in sc.totals_in_order() {
        let _ = write!(h, "<td>{}</td>", escape(&t.passed_text()));
    }
    h.push_str("</tr></tfoot>\n</table></div>\n</section>\n");
}
