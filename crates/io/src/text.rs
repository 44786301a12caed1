//! Untrusted text made safe for where it is printed.
//!
//! A product label, an issuer, a key id, an inverter name: any string that came from a
//! file can hold a newline that forges a second line of output, or an ANSI escape that
//! rewrites the terminal. Every such string goes through [`safe`] before it reaches a
//! terminal, through [`xml`] into XML, through [`csv_field`] into CSV.

use std::borrow::Cow;
use std::fmt::Write as _;

/// True for characters shown as escapes: C0 and C1 controls, DEL, the Unicode format
/// characters that reorder or hide text (bidirectional marks and overrides, zero-width
/// characters), the line and paragraph separators, and the noncharacters (which XML 1.0
/// cannot carry).
fn is_unsafe(c: char) -> bool {
    let u = c as u32;
    c.is_control()
        || matches!(
            u,
            0x00AD | 0x061C | 0x180E | 0x200B..=0x200F | 0x2028..=0x202E | 0x2060..=0x2069
                | 0xFEFF | 0xFDD0..=0xFDEF
        )
        || u & 0xFFFE == 0xFFFE
}

/// `s` with every control or text-direction character shown as `\u{..}` (a backslash is
/// doubled, so the escaped form is unambiguous). Printable text is unchanged.
pub fn safe(s: &str) -> Cow<'_, str> {
    escape(s, true)
}

/// `s` with the characters [`safe`] names written as `\u{..}`; backslashes doubled when
/// `backslash` (so that the escaped form is unambiguous).
fn escape(s: &str, backslash: bool) -> Cow<'_, str> {
    let special = |c: char| is_unsafe(c) || (backslash && c == '\\');
    if !s.chars().any(special) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if !special(c) {
            out.push(c);
        } else if c == '\\' {
            out.push_str("\\\\");
        } else {
            let _ = write!(out, "\\u{{{:x}}}", c as u32);
        }
    }
    Cow::Owned(out)
}

/// Refuses a command line that holds control or text-direction characters in any
/// argument (tool, argument number and its escaped form in the message): such an argument
/// is never a meaningful value, and echoed in an error message it would reach the
/// terminal raw. With `--json`, also an argument that is not UTF-8: a JSON string cannot
/// name such a path exactly, and a path named approximately is another file.
pub fn check_args(
    args: impl IntoIterator<Item = std::ffi::OsString>,
) -> Result<(), UnsafeArgument> {
    let args: Vec<std::ffi::OsString> = args.into_iter().collect();
    let json = args.iter().skip(1).any(|a| a == "--json");
    for (i, a) in args.iter().enumerate().skip(1) {
        let lossy = a.to_string_lossy();
        if lossy.chars().any(is_unsafe) {
            return Err(UnsafeArgument {
                index: i,
                shown: safe(&lossy).into_owned(),
                reason: "holds a control or text-direction character",
            });
        }
        if json && a.to_str().is_none() {
            return Err(UnsafeArgument {
                index: i,
                shown: safe(&lossy).into_owned(),
                reason:
                    "is not UTF-8, which --json output cannot name exactly (U+FFFD marks the bytes)",
            });
        }
    }
    Ok(())
}

/// A command-line argument holding a control or text-direction character, or not UTF-8
/// where the output is JSON.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("argument {index} (\"{shown}\") {reason}")]
pub struct UnsafeArgument {
    /// Position on the command line (1 is the first argument after the tool).
    pub index: usize,
    /// The argument, escaped by [`safe`].
    pub shown: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

/// Pretty JSON of `v` for a terminal: the characters [`safe`] escapes are written as JSON
/// `\uXXXX` escapes (the same value, another spelling), so a JSON report cannot carry a
/// text-direction override or a line separator to the terminal either.
pub fn json<T: serde::Serialize + ?Sized>(v: &T) -> String {
    let text = serde_json::to_string_pretty(v).unwrap_or_default();
    // serde_json already escapes the C0 controls inside strings; the raw newlines and
    // spaces left are the layout's.
    let escape = |c: char| is_unsafe(c) && !matches!(c, '\n' | '\r' | '\t');
    if !text.chars().any(escape) {
        return text;
    }
    let mut out = String::with_capacity(text.len() + 16);
    for c in text.chars() {
        if escape(c) {
            let mut buf = [0u16; 2];
            for unit in c.encode_utf16(&mut buf) {
                let _ = write!(out, "\\u{:04x}", unit);
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// A message for the terminal, made one line of printable text whatever it holds: the
/// characters [`safe`] escapes are escaped, backslashes are left as they are (the parts of
/// the message that came from files were escaped already; this pass is the last guard).
pub fn line(s: &str) -> Cow<'_, str> {
    escape(s, false)
}

/// [`safe`] for a path.
pub fn path(p: &std::path::Path) -> String {
    safe(&p.to_string_lossy()).into_owned()
}

/// Text for an XML attribute or element: [`safe`] first (XML 1.0 cannot carry most control
/// characters even as character references), then the five XML metacharacters escaped.
pub fn xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in safe(s).chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// One CSV field per RFC 4180: quoted when it holds a comma, a quote, CR or LF (quotes
/// doubled), as is otherwise.
pub fn csv_field(s: &str) -> Cow<'_, str> {
    if s.contains([',', '"', '\r', '\n']) {
        Cow::Owned(format!("\"{}\"", s.replace('"', "\"\"")))
    } else {
        Cow::Borrowed(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-UTF-8 argument is refused only where the output is JSON (which cannot carry
    /// it); a control character always.
    #[test]
    fn arguments_a_json_output_cannot_name_are_refused() {
        use std::os::unix::ffi::OsStringExt;
        let os = |s: &str| std::ffi::OsString::from(s);
        let bad = std::ffi::OsString::from_vec(b"out-\xff.fmu".to_vec());
        let args = |v: Vec<std::ffi::OsString>| std::iter::once(os("tool")).chain(v);
        assert!(check_args(args(vec![os("--out"), bad.clone()])).is_ok());
        let e = check_args(args(vec![os("--out"), bad, os("--json")])).expect_err("refused");
        assert_eq!(e.index, 2);
        assert!(e.to_string().contains("is not UTF-8"), "{e}");
        let e = check_args(args(vec![os("a\u{1b}[31m")])).expect_err("refused");
        assert!(e.to_string().contains("control or text-direction"), "{e}");
    }

    #[test]
    fn controls_and_bidi_overrides_are_escaped_and_the_escape_is_unambiguous() {
        assert_eq!(safe("ACME GFM-10"), "ACME GFM-10");
        assert_eq!(safe("a\nvalid: b"), "a\\u{a}valid: b");
        assert_eq!(safe("\u{1b}[31mred"), "\\u{1b}[31mred");
        assert_eq!(safe("x\u{202e}y"), "x\\u{202e}y");
        assert_eq!(safe("\\u{a}"), "\\\\u{a}");
        assert_eq!(safe("\u{9b}"), "\\u{9b}");
        // The last guard leaves backslashes (already escaped parts stay readable).
        assert_eq!(line("a\\u{1b} \u{1b}"), "a\\u{1b} \\u{1b}");
    }

    #[test]
    fn json_for_a_terminal_escapes_what_safe_escapes_and_stays_the_same_value() {
        let v = serde_json::json!({"name": "a\u{202e}b\u{2028}c\u{ffff}\u{1b}"});
        let t = json(&v);
        assert!(!t.chars().any(|c| is_unsafe(c) && c != '\n'), "{t}");
        assert_eq!(serde_json::from_str::<serde_json::Value>(&t).unwrap(), v);
    }

    #[test]
    fn xml_text_has_no_control_characters_and_no_metacharacters() {
        assert!(!xml("\u{fffe}\u{ffff}\u{fdd0}").contains(['\u{fffe}', '\u{ffff}', '\u{fdd0}']));
        let x = xml("a<b>&\"'\u{0}\u{7}");
        assert_eq!(x, "a&lt;b&gt;&amp;&quot;&apos;\\u{0}\\u{7}");
        assert!(!x.chars().any(|c| c.is_control()));
    }

    #[test]
    fn csv_fields_are_quoted_per_rfc_4180() {
        assert_eq!(csv_field("IBR1_v_od"), "IBR1_v_od");
        assert_eq!(csv_field("A,1"), "\"A,1\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(csv_field("a\nb"), "\"a\nb\"");
    }
}
