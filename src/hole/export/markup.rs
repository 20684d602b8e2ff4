//! Escaping text for markup, the one leaf the HTML report, its SVG plots and the WITSML
//! document share: the five XML special characters, and (for WITSML) the control characters
//! XML 1.0 does not allow.

/// Escapes text for HTML (and inline SVG) content and attribute values.
pub(crate) fn html(text: &str) -> String {
    escape(text, "&#39;", false)
}

/// Escapes text for XML content and attribute values; control characters, which an XML 1.0
/// document may not hold, become spaces.
pub(crate) fn xml(text: &str) -> String {
    escape(text, "&apos;", true)
}

fn escape(text: &str, apostrophe: &str, blank_controls: bool) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str(apostrophe),
            c if blank_controls && c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn html_and_xml_escape_the_specials_and_xml_blanks_controls() {
        let hostile = "a<b>&\"c'\u{7}";
        assert_eq!(html(hostile), "a&lt;b&gt;&amp;&quot;c&#39;\u{7}");
        assert_eq!(xml(hostile), "a&lt;b&gt;&amp;&quot;c&apos; ");
    }
}
