//! Text helpers of the page: HTML escaping, numbers with about four significant digits and their
//! units, the pass/fail mark.

/// `text` with `& < > " '` escaped, for element content and quoted attributes alike.
pub fn escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&#39;"),
            // Control characters are not allowed in HTML text.
            c if c.is_control() && c != '\n' && c != '\t' => s.push('\u{fffd}'),
            c => s.push(c),
        }
    }
    s
}

/// A number with about four significant digits, without trailing zeros.
pub(super) fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor();
    if !(-4.0..7.0).contains(&mag) {
        return format!("{v:.3e}");
    }
    let decimals = (3.0 - mag).clamp(0.0, 8.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A value with its unit ("-" and "" are dimensionless).
pub(super) fn with_unit(v: f64, unit: &str) -> String {
    match unit.trim() {
        "" | "-" => num(v),
        u => format!("{} {u}", num(v)),
    }
}

pub(super) fn verdict_mark(pass: bool) -> &'static str {
    if pass {
        "<span class=\"ok\">✓ pass</span>"
    } else {
        "<span class=\"no\">✗ fail</span>"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_well() {
        assert_eq!(num(0.123456), "0.1235");
        assert_eq!(num(74.0), "74");
        assert_eq!(num(1.83), "1.83");
        assert_eq!(num(-2.5e-6), "-2.500e-6");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(with_unit(1.5, "m"), "1.5 m");
        assert_eq!(with_unit(0.35, "-"), "0.35");
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(escape("<a href='x'>&\"</a>"), "&lt;a href=&#39;x&#39;&gt;&amp;&quot;&lt;/a&gt;");
    }
}
