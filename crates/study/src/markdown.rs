//! Text from a record made safe for a Markdown report (its own file: the report, the
//! sessions section and the CLI all escape the same way, and it imports nothing).

/// Text from a record, safe inside a Markdown line or table cell: ids and item names come
/// from what participants' pages sent, so a newline could start a forged line and a `|` a
/// forged cell. Control characters are written as escapes (`\n`), Markdown's punctuation
/// is backslash-escaped, and `<` `>` `&` become entities.
pub fn md(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' | '`' | '*' | '_' | '[' | ']' | '#' | '|' | '~' => {
                out.push('\\');
                out.push(c);
            }
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            c if c.is_control() => out.extend(c.escape_default()),
            c => out.push(c),
        }
    }
    out
}

/// A p-value as the report prints it: three decimals, or two significant digits below 0.001.
pub fn fmt_p(p: f64) -> String {
    if p < 0.001 {
        format!("{p:.2e}")
    } else {
        format!("{p:.3}")
    }
}
