//! The totals part of the page: each controller's verdict counts and the paper's indices per
//! test row.

use super::text::{escape, num};
use crate::scorecard::Scorecard;
use std::fmt::Write as _;

pub(super) fn totals_section(h: &mut String, sc: &Scorecard) {
    let totals = sc.totals_in_order();
    h.push_str(
        "<section id=\"totals\">\n<h2>Totals per controller</h2>\n<table class=\"totals\">\n<thead><tr>\
         <th scope=\"col\">Controller</th><th scope=\"col\">Passed</th><th scope=\"col\">Pass</th>\
         <th scope=\"col\">Fail</th><th scope=\"col\">Info</th><th scope=\"col\">Error</th>\
         <th scope=\"col\">Not run</th></tr></thead>\n<tbody>\n",
    );
    for t in &totals {
        let _ = writeln!(
            h,
            "<tr><th scope=\"row\">{}</th><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            escape(&t.controller),
            escape(&t.passed_text()),
            t.pass,
            t.fail,
            t.info,
            t.error,
            t.not_run
        );
    }
    h.push_str("</tbody>\n</table>\n");
    // The paper's indices per test row, one column per controller.
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for t in &totals {
        for (row, ix) in &t.indices {
            for name in ix.keys() {
                if !keys.contains(&(row.as_str(), name.as_str())) {
                    keys.push((row, name));
                }
            }
        }
    }
    if !keys.is_empty() {
        h.push_str(
            "<h3 id=\"indices\">Indices (lower is better)</h3>\n<div class=\"wide\"><table class=\"indices\">\n\
             <thead><tr><th scope=\"col\">Test row</th><th scope=\"col\">Index</th>",
        );
        for t in &totals {
            let _ = write!(h, "<th scope=\"col\">{}</th>", escape(&t.controller));
        }
        h.push_str("</tr></thead>\n<tbody>\n");
        for (row, name) in keys {
            let _ = write!(h, "<tr><td>{}</td><td>{}</td>", escape(row), escape(name));
            for t in &totals {
                match t.indices.get(row).and_then(|ix| ix.get(name)) {
                    Some(v) => {
                        let _ = write!(h, "<td class=\"num\">{}</td>", escape(&num(*v)));
                    }
                    None => h.push_str("<td class=\"num\">—</td>"),
                }
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</tbody>\n</table></div>\n");
    }
    h.push_str("</section>\n");
}
