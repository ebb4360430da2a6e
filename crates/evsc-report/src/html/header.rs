//! The top of the page: the title and meta line, the banner of a partial campaign with the cells
//! that did not run, and the table of contents.

use super::escape;
use super::plan::Planned;
use crate::scorecard::{wall_time_text, Scorecard, TestRow};
use std::fmt::Write as _;

pub(super) fn header(h: &mut String, sc: &Scorecard) {
    let _ = writeln!(
        h,
        "<header>\n<h1>evsc campaign <q>{}</q></h1>\n<p class=\"meta\">evsc {} · {} test rows × {} \
         controllers ({}) · wall time {}</p>",
        escape(&sc.campaign),
        escape(&sc.version),
        sc.tests.len(),
        sc.controllers.len(),
        escape(&sc.controllers.join(", ")),
        escape(&wall_time_text(sc.wall_time_s)),
    );
    if sc.partial {
        let missing = sc.not_run();
        let all = sc.tests.len() * sc.controllers.len();
        let _ = write!(
            h,
            "<div class=\"partial\" role=\"alert\"><strong>Partial campaign.</strong> It was interrupted: \
             {} of {all} cells did not run.",
            missing.len()
        );
        // Group the missing cells by row.
        let mut by_row: Vec<(&TestRow, Vec<&str>)> = Vec::new();
        for (row, c) in missing {
            match by_row.last_mut() {
                Some((r, cs)) if std::ptr::eq(*r, row) => cs.push(c),
                _ => by_row.push((row, vec![c])),
            }
        }
        if !by_row.is_empty() {
            h.push_str("<ul>");
            const SHOWN: usize = 40;
            for (row, cs) in by_row.iter().take(SHOWN) {
                let _ = write!(
                    h,
                    "<li>{} — {} <span class=\"small\">({})</span>: {}</li>",
                    escape(&row.title),
                    escape(&row.conditions),
                    escape(&row.id),
                    escape(&cs.join(", "))
                );
            }
            if by_row.len() > SHOWN {
                let _ = write!(h, "<li>… and {} more test rows</li>", by_row.len() - SHOWN);
            }
            h.push_str("</ul>");
        }
        h.push_str("</div>\n");
    }
    h.push_str("</header>\n");
}

pub(super) fn contents(h: &mut String, plan: &[Planned<'_>]) {
    h.push_str(
        "<nav id=\"contents\"><h2>Contents</h2><ol>\n<li><a href=\"#scorecard\">Scorecard</a></li>\n\
         <li><a href=\"#totals\">Totals per controller</a></li>\n",
    );
    for p in plan {
        let _ = writeln!(h, "<li><a href=\"#{}\">{}</a></li>", escape(&p.id), escape(&p.title));
    }
    h.push_str("</ol></nav>\n");
}
