//! Text that came from a device or a file, made safe to print: every control character
//! (ESC, BEL, CR, NUL, the C1 controls, DEL) and the Unicode direction overrides are
//! shown as escapes, so a reply or a file name can never move the cursor, retitle the
//! terminal (OSC), ring it, or reorder what the reader sees.

use std::fmt::Write;

/// Whether `c` must never reach a terminal as it is: the C0 and C1 control characters,
/// DEL, and the bidirectional formatting characters (which can make text read in an
/// order other than the bytes').
pub fn is_unsafe_char(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{200e}' | '\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// `text` with every unsafe character written as an escape: `\x1b` for a byte-sized
/// control, `\u{202e}` for the rest, and a backslash doubled so the rendering is
/// unambiguous. Printable text (any script) is kept as it is.
///
/// ```
/// assert_eq!(coincide_arm::escape_text("ok\x1b]0;pwned\x07"), "ok\\x1b]0;pwned\\x07");
/// assert_eq!(coincide_arm::escape_text("a\\b"), "a\\\\b");
/// assert_eq!(coincide_arm::escape_text("café 3.9 V"), "café 3.9 V");
/// ```
pub fn escape_text(text: &str) -> String {
    if !text.chars().any(|c| c == '\\' || is_unsafe_char(c)) {
        return text.to_string();
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if c == '\\' {
            out.push_str("\\\\");
        } else if is_unsafe_char(c) {
            let code = c as u32;
            if code <= 0xff {
                let _ = write!(out, "\\x{code:02x}");
            } else {
                let _ = write!(out, "\\u{{{code:x}}}");
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// `text` with every unsafe character written as an escape, as [`escape_text`] does,
/// but with backslashes left as they are: the last guard at the terminal, over messages
/// whose device text was already escaped where it was quoted. Escaping twice changes
/// nothing (`escape_controls(escape_controls(t)) == escape_controls(t)`).
///
/// ```
/// let once = coincide_arm::escape_text("\x1b]0;x\x07");
/// assert_eq!(coincide_arm::escape_controls(&once), once);
/// assert_eq!(coincide_arm::escape_controls("a\x1bb"), "a\\x1bb");
/// ```
pub fn escape_controls(text: &str) -> String {
    if !text.chars().any(is_unsafe_char) {
        return text.to_string();
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if is_unsafe_char(c) {
            let code = c as u32;
            if code <= 0xff {
                let _ = write!(out, "\\x{code:02x}");
            } else {
                let _ = write!(out, "\\u{{{code:x}}}");
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// Bytes from a device, decoded lossily and escaped: what a garbled reply looked like.
pub fn escape_bytes(bytes: &[u8]) -> String {
    escape_text(&String::from_utf8_lossy(bytes))
}

/// Checks a text from a settings file: at most `max_bytes`, and no control character
/// (NUL included: a C library would cut the text there, so it is refused, never cut),
/// except line ends and tabs where `multiline`.
pub fn check_text(
    parameter: &str,
    text: &str,
    max_bytes: usize,
    multiline: bool,
) -> Result<(), crate::ConfigError> {
    let bad = text
        .chars()
        .find(|&c| is_unsafe_char(c) && !(multiline && matches!(c, '\n' | '\t' | '\r')));
    if let Some(c) = bad {
        return Err(crate::ConfigError::OutOfRange {
            parameter: parameter.into(),
            value: format!("\"{}\"", escape_text(text)),
            valid: format!(
                "a text without control characters (it holds {})",
                escape_text(&c.to_string())
            ),
        });
    }
    if text.len() > max_bytes {
        return Err(crate::ConfigError::OutOfRange {
            parameter: parameter.into(),
            value: format!("a text of {} bytes", text.len()),
            valid: format!("at most {max_bytes} bytes"),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_and_direction_overrides_are_escaped() {
        assert_eq!(escape_text("\x1b[2J"), "\\x1b[2J");
        assert_eq!(escape_text("a\rb\nc\0"), "a\\x0db\\x0ac\\x00");
        assert_eq!(escape_text("\u{9b}31m"), "\\x9b31m", "C1 CSI");
        assert_eq!(escape_text("\u{7f}"), "\\x7f");
        assert_eq!(escape_text("abc\u{202e}fed"), "abc\\u{202e}fed");
        assert_eq!(escape_bytes(b"3.9,\xff1"), "3.9,\u{fffd}1");
        assert!(check_text("target.name", "T\0evil", 64, false).is_err());
        assert!(check_text("target.description", "two\nlines", 64, true).is_ok());
        assert!(check_text("target.name", "two\nlines", 64, false).is_err());
        assert!(check_text("target.name", "Teach T", 4, false).is_err());
        // Nothing unsafe survives, whatever the input.
        for c in (0u32..0x3000).filter_map(char::from_u32) {
            let e = escape_text(&c.to_string());
            assert!(!e.chars().any(is_unsafe_char), "{c:?} -> {e:?}");
        }
    }
}
