//! A test row's criteria table: one line per criterion and one column per controller, then the
//! cells' errors, every figure measured and the run folders.

use super::text::{escape, num, verdict_mark, with_unit};
use crate::scorecard::{Cell, Criterion, Scorecard, TestRow, Verdict};
use std::fmt::Write as _;

/// The criteria of one row: one line per criterion, one column per controller.
pub(super) fn criteria_table(h: &mut String, sc: &Scorecard, row: &TestRow) {
    let cells: Vec<Option<&Cell>> = (0..sc.controllers.len()).map(|k| sc.cell(row, k)).collect();
    // Criteria in first-seen order, matched across controllers by name and source.
    let mut crit: Vec<&Criterion> = Vec::new();
    for c in cells.iter().flatten().flat_map(|c| &c.criteria) {
        if !crit.iter().any(|x| x.name == c.name && x.source == c.source) {
            crit.push(c);
        }
    }
    h.push_str("<div class=\"wide\"><table class=\"criteria\">\n<thead><tr><th scope=\"col\">Criterion</th><th scope=\"col\">Source</th><th scope=\"col\">Required</th>");
    for c in &sc.controllers {
        let _ = write!(h, "<th scope=\"col\">{}</th>", escape(c));
    }
    h.push_str("</tr></thead>\n<tbody>\n<tr><th scope=\"row\" colspan=\"3\">Verdict</th>");
    for (k, cell) in cells.iter().enumerate() {
        let v = cell.map_or(Verdict::NotRun, |c| c.verdict);
        let key = cell.map(|c| c.key_figure.trim()).filter(|k| !k.is_empty()).unwrap_or("—");
        let _ = write!(
            h,
            "<td class=\"v v-{}\" data-controller=\"{}\"><span class=\"verdict\">{}</span><span class=\"key\">{}</span></td>",
            v.slug(),
            escape(&sc.controllers[k]),
            v.label(),
            escape(key)
        );
    }
    h.push_str("</tr>\n");
    for c in &crit {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{} {}</td>",
            escape(&c.name),
            escape(&c.source),
            c.relation.symbol(),
            escape(&with_unit(c.threshold, &c.unit))
        );
        for cell in &cells {
            let mine =
                cell.and_then(|cell| cell.criteria.iter().find(|x| x.name == c.name && x.source == c.source));
            match mine {
                Some(m) => {
                    let value = m.value.map_or("not measured".to_string(), |v| with_unit(v, &m.unit));
                    let own = if m.threshold != c.threshold || m.relation != c.relation {
                        format!(
                            " <span class=\"small\">(required {} {})</span>",
                            m.relation.symbol(),
                            escape(&with_unit(m.threshold, &m.unit))
                        )
                    } else {
                        String::new()
                    };
                    let _ =
                        write!(h, "<td class=\"num\">{} {}{own}</td>", escape(&value), verdict_mark(m.pass));
                }
                None => h.push_str("<td class=\"num\">—</td>"),
            }
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n</table></div>\n");
    // Errors, and every figure measured, for whoever wants the numbers behind the verdicts.
    for (k, cell) in cells.iter().enumerate() {
        if let Some(e) = cell.and_then(|c| c.error.as_deref()) {
            let _ = writeln!(
                h,
                "<p><b>{}</b>: error</p><p class=\"err\">{}</p>",
                escape(&sc.controllers[k]),
                escape(e)
            );
        }
    }
    let mut names: Vec<&str> = Vec::new();
    for c in cells.iter().flatten() {
        for n in c.figures.keys() {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    if !names.is_empty() {
        let _ = write!(h, "<details><summary>All measured figures ({})</summary><div class=\"wide\"><table class=\"figures\"><thead><tr><th scope=\"col\">Figure</th>", names.len());
        for c in &sc.controllers {
            let _ = write!(h, "<th scope=\"col\">{}</th>", escape(c));
        }
        h.push_str("</tr></thead><tbody>\n");
        for n in names {
            let _ = write!(h, "<tr><td>{}</td>", escape(n));
            for cell in &cells {
                match cell.and_then(|c| c.figures.get(n)) {
                    Some(v) => {
                        let _ = write!(h, "<td class=\"num\">{}</td>", escape(&num(*v)));
                    }
                    None => h.push_str("<td class=\"num\">—</td>"),
                }
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</tbody></table></div></details>\n");
    }
    let runs: Vec<String> = cells.iter().flatten().flat_map(|c| c.runs.iter().cloned()).collect();
    if !runs.is_empty() {
        let list: Vec<String> = runs.iter().map(|r| format!("<code>{}</code>", escape(r))).collect();
        let _ = writeln!(h, "<p class=\"small\">Run folders: {}</p>", list.join(", "));
    }
}
