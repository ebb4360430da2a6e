//! The page's outline: which sections it has, in what order, which test rows each shows, and
//! the unique element ids and anchors that link to them.

use super::Section;
use crate::scorecard::{Scorecard, TestRow};
use std::collections::{BTreeMap, HashSet};

/// Unique element ids: one per name, never two alike, never empty.
#[derive(Default)]
pub(super) struct Ids(HashSet<String>);

impl Ids {
    pub(super) fn take(&mut self, want: &str) -> String {
        // Whitespace is not allowed in an id; `#`, `%` and quotes would upset the links to it.
        let base: String = want
            .chars()
            .map(|c| if c.is_whitespace() || c.is_control() || "#%\"'<>&?/\\".contains(c) { '-' } else { c })
            .collect();
        let base = if base.is_empty() { "section".to_string() } else { base };
        let mut id = base.clone();
        let mut n = 2;
        while !self.0.insert(id.clone()) {
            id = format!("{base}-{n}");
            n += 1;
        }
        id
    }
}

/// One section of the page: its element id, its title and text, and the rows it shows.
pub(super) struct Planned<'a> {
    pub(super) id: String,
    pub(super) title: String,
    pub(super) section: Option<&'a Section>,
    /// Indices into `sc.tests`, with each row's own anchor.
    pub(super) rows: Vec<(usize, String)>,
}

/// Sections in the order of their first row; a section with no row comes last, so nothing the
/// caller passed is lost.
pub(super) fn plan_sections<'a>(sc: &Scorecard, sections: &'a [Section], ids: &mut Ids) -> Vec<Planned<'a>> {
    let mut plan: Vec<Planned<'a>> = Vec::new();
    // Which plan entry a Section went to, by its index.
    let mut placed: BTreeMap<usize, usize> = BTreeMap::new();
    let mut row_ids: Vec<String> = Vec::new();
    for (i, row) in sc.tests.iter().enumerate() {
        let found = sections
            .iter()
            .position(|s| s.id == row.id)
            .or_else(|| sections.iter().position(|s| s.id == row.test));
        match found.and_then(|k| placed.get(&k).map(|&p| (k, p))) {
            Some((_, p)) => plan[p].rows.push((i, String::new())),
            None => {
                let (title, section, want) = match found {
                    Some(k) => {
                        placed.insert(k, plan.len());
                        let s = &sections[k];
                        let t = if s.title.trim().is_empty() { row_title(row) } else { s.title.clone() };
                        (t, Some(s), s.id.clone())
                    }
                    None => (row_title(row), None, row.id.clone()),
                };
                let id = ids.take(&want);
                plan.push(Planned { id, title, section, rows: vec![(i, String::new())] });
            }
        }
        row_ids.push(String::new());
    }
    // Each row's anchor: the section's own id when the row is alone under its own id.
    for p in &mut plan {
        let alone = p.rows.len() == 1;
        for (i, anchor) in &mut p.rows {
            let row = &sc.tests[*i];
            let own = p.section.is_none_or(|s| s.id == row.id);
            *anchor = if alone && own { p.id.clone() } else { ids.take(&row.id) };
            row_ids[*i] = anchor.clone();
        }
    }
    for (k, s) in sections.iter().enumerate() {
        if !placed.contains_key(&k) {
            let title = if s.title.trim().is_empty() { s.id.clone() } else { s.title.clone() };
            plan.push(Planned { id: ids.take(&s.id), title, section: Some(s), rows: Vec::new() });
        }
    }
    plan
}

/// "title — conditions", or whichever of them there is.
pub(super) fn row_title(row: &TestRow) -> String {
    match (row.title.trim(), row.conditions.trim()) {
        ("", "") => row.id.clone(),
        (t, "") => t.to_string(),
        ("", c) => format!("{} — {c}", row.id),
        (t, c) => format!("{t} — {c}"),
    }
}

pub(super) fn row_anchor<'p>(plan: &'p [Planned<'_>], i: usize) -> Option<&'p str> {
    plan.iter().flat_map(|p| &p.rows).find(|(r, _)| *r == i).map(|(_, a)| a.as_str())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_unique_and_usable() {
        let mut ids = Ids::default();
        assert_eq!(ids.take("fmvss126-mu0.9"), "fmvss126-mu0.9");
        assert_eq!(ids.take("fmvss126-mu0.9"), "fmvss126-mu0.9-2");
        assert_eq!(ids.take("a b#c"), "a-b-c");
        assert_eq!(ids.take(""), "section");
    }
}
