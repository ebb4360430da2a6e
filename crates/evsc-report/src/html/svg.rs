//! Figures inlined into the page: an SVG text made self-contained and safe (prologue stripped,
//! ids prefixed, scripts and external references refused).

use super::escape;

/// Makes plotters' (or any simple) SVG text safe to inline: strips the XML prologue, doctype and
/// comments before `<svg`, prefixes every id (and the references to it) with `prefix` so ids of
/// two inline pictures cannot collide, and labels the picture for screen readers. Returns `None`
/// for anything that is not a plain `<svg>` element: a script, an external reference, embedded
/// HTML or CSS would break the page's promise to be self-contained.
pub fn inline_svg(svg: &str, prefix: &str, label: &str) -> Option<String> {
    let mut s = svg.trim_start_matches('\u{feff}').trim();
    loop {
        if s.starts_with("<?") {
            s = s[s.find("?>")? + 2..].trim_start();
        } else if s.starts_with("<!--") {
            s = s[s.find("-->")? + 3..].trim_start();
        } else if s.get(..9).is_some_and(|h| h.eq_ignore_ascii_case("<!doctype")) {
            s = s[s.find('>')? + 1..].trim_start();
        } else {
            break;
        }
    }
    let s = s.trim_end();
    let opens = s.starts_with("<svg") && s[4..].starts_with(|c: char| c.is_whitespace() || c == '>');
    if !opens || !s.ends_with("</svg>") {
        return None;
    }
    let lower = s.to_ascii_lowercase();
    let banned =
        ["<script", "<foreignobject", "<style", "<iframe", "<!entity", "<!doctype", "javascript:", "@import"];
    if banned.iter().any(|b| lower.contains(b)) {
        return None;
    }
    // Any URL but the namespaces is a reference out of the page.
    let bare =
        lower.replace("\"http://www.w3.org/2000/svg\"", "").replace("\"http://www.w3.org/1999/xlink\"", "");
    if bare.contains("://") {
        return None;
    }
    // Event-handler attributes (onload=…) run script.
    if attributes(&lower).any(|(_, name)| name.starts_with("on")) {
        return None;
    }
    let out = prefix_ids(s, &lower, prefix)?;
    let aria = format!("<svg role=\"img\" aria-label=\"{}\"", escape(label));
    Some(aria + &out[4..])
}

/// Every `name=` that the HTML parser could take for an attribute: a run of letters (and `:`,
/// `-`) after whitespace, `/` or a quote, then `=`. Yields (byte offset, lower-case name). Text
/// content can match too; that only errs on the side of caution.
fn attributes(lower: &str) -> impl Iterator<Item = (usize, &str)> + '_ {
    let b = lower.as_bytes();
    (1..b.len()).filter_map(move |i| {
        let sep = matches!(b[i - 1], b' ' | b'\t' | b'\n' | b'\r' | b'\x0c' | b'/' | b'"' | b'\'');
        if !sep || !b[i].is_ascii_alphabetic() {
            return None;
        }
        let len =
            b[i..].iter().take_while(|c| c.is_ascii_alphanumeric() || **c == b':' || **c == b'-').count();
        let after = lower[i + len..].trim_start_matches([' ', '\t', '\n', '\r']);
        after.starts_with('=').then(|| (i, &lower[i..i + len]))
    })
}

/// Rewrites `id="x"` to `id="<prefix>-x"`, and `url(#x)`, `href="#x"`, `xlink:href="#x"` alike.
/// Returns `None` when a reference points outside the picture (`href`, `src` or `url(` to
/// anything but a `#fragment`), or an attribute of these is unquoted.
fn prefix_ids(s: &str, lower: &str, prefix: &str) -> Option<String> {
    // (offset, what): attributes of interest and `url(`, in order.
    let mut refs: Vec<(usize, &str)> =
        attributes(lower).filter(|(_, n)| matches!(*n, "id" | "href" | "xlink:href" | "src")).collect();
    refs.extend(lower.match_indices("url(").map(|(i, _)| (i, "url(")));
    refs.sort_unstable_by_key(|r| r.0);
    let mut out = String::with_capacity(s.len() + 64);
    let mut pos = 0;
    for (at, what) in refs {
        if at < pos {
            continue;
        }
        if what == "url(" {
            let inner = s[at + 4..].trim_start_matches(['\'', '"', ' ']);
            let hash = s.len() - inner.len();
            if !inner.starts_with('#') {
                return None;
            }
            out.push_str(&s[pos..=hash]);
            out.push_str(prefix);
            out.push('-');
            pos = hash + 1;
            continue;
        }
        let eq = at + lower[at..].find('=')?;
        let after = s[eq + 1..].trim_start();
        let quote = after.chars().next().filter(|c| *c == '"' || *c == '\'')?;
        let value = s.len() - after.len() + 1;
        let end = value + s[value..].find(quote)?;
        out.push_str(&s[pos..value]);
        pos = value;
        if what == "id" {
            out.push_str(prefix);
            out.push('-');
        } else if s[value..end].starts_with('#') {
            out.push('#');
            out.push_str(prefix);
            out.push('-');
            pos = value + 1;
        } else if !s[value..end].trim().is_empty() {
            // href/src to anything but a fragment (a file, a URL, data) is not self-contained.
            return None;
        }
    }
    out.push_str(&s[pos..]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svg_prologue_is_stripped_and_ids_are_prefixed() {
        let svg = "<?xml version=\"1.0\"?>\n<!DOCTYPE svg PUBLIC \"x\" \"y\">\n<!-- c -->\n\
                   <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\"><defs><clipPath id=\"c1\">\
                   <rect/></clipPath></defs><g clip-path=\"url(#c1)\"><use href=\"#c1\" xlink:href='#c1'/>\
                   <text grid=\"1\">valid=\"x\"</text></g></svg>\n";
        let out = inline_svg(svg, "p", "a <b>").unwrap();
        assert!(out.starts_with("<svg role=\"img\" aria-label=\"a &lt;b&gt;\" xmlns="), "{out}");
        assert!(out.contains("id=\"p-c1\""));
        assert!(out.contains("url(#p-c1)"));
        assert!(out.contains("href=\"#p-c1\""));
        assert!(out.contains("xlink:href='#p-c1'"));
        assert!(out.contains("grid=\"1\""));
        assert!(!out.contains("<?xml") && !out.contains("DOCTYPE"));
    }

    #[test]
    fn unsafe_svg_is_refused() {
        for bad in [
            "<svg><script>alert(1)</script></svg>",
            "<svg onload=\"alert(1)\"></svg>",
            "<svg><rect x=\"1\"\nonclick=\"alert(1)\"/></svg>",
            "<svg><rect x=\"1\"onclick=\"alert(1)\"/></svg>",
            "<svg><image x=\"1\"href=\"file.png\"/></svg>",
            "<svg><image src=pic.png/></svg>",
            "<svg><a href=\"//example.org/\"/></svg>",
            "<svg><image href=\"https://example.org/x.png\"/></svg>",
            "<svg><rect fill=\"url(http://example.org/#p)\"/></svg>",
            "<svg><foreignObject><p>x</p></foreignObject></svg>",
            "<div>not svg</div>",
            "<svg><rect/>",
            "",
        ] {
            assert!(inline_svg(bad, "p", "").is_none(), "{bad}");
        }
        assert!(inline_svg("<svg><text>on the road = fine</text></svg>", "p", "").is_some());
    }
}
