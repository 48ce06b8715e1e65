//! The family-pattern language: which family names (SPEC §3: `Bii`, `BDoo`, ...) a pattern
//! selects. One implementation for `moonhop query --family`, `moonhop chain --families`,
//! `Database.query(name=...)`, `Database.family_names` and the chain search.
//!
//! A pattern always matches the **whole** name:
//!
//! - a glob: `*` any run of letters, `?` one letter, `[BC]` one of a class, `[!BC]` one letter
//!   outside it (ranges such as `[B-D]` allowed); every other character stands for itself, so a
//!   plain name selects exactly that family: `Doo` is `Doo`, not `BDoo`;
//! - a regular expression (Rust `regex` syntax) when it starts with `re:` or holds one of
//!   `^ $ . + ( ) | { } \` (a family name holds none of them), anchored at both ends:
//!   `re:Do` selects nothing (no family is called `Do`), `re:.*Do.*` every name containing `Do`,
//!   `re:B+ii` is `Bii`, `BBii`, ...;
//! - a list of patterns selects the names that any of them selects (`["Bii", "D*"]`; on the
//!   command line, the flag repeated).
//!
//! Refused, with the reason: an empty pattern or list, `re:` alone, a regex that does not
//! compile, an unclosed or empty class (`[BC`, `[]`, `[!]`), a `]` without its `[`.
//!
//! ```
//! use moonhop_families::pattern::FamilyPattern;
//! let p = FamilyPattern::new("*oo").unwrap();
//! assert!(p.is_match("BDoo") && !p.is_match("BDoi"));
//! assert!(!FamilyPattern::new("re:Do").unwrap().is_match("BDoo"));
//! assert!(FamilyPattern::new("D(o|i)o").unwrap().is_match("Dio"));
//! let any = FamilyPattern::any_of(&["Bii", "re:C+oo"]).unwrap();
//! assert_eq!(any.select(["Bii", "CCoo", "BCoo", "Bii"]), ["Bii", "CCoo"]);
//! assert!(FamilyPattern::new("[BC").is_err());
//! ```

use crate::error::{FamilyError, Result};
use regex::Regex;

/// Characters that make a pattern without `re:` a regular expression.
pub const REGEX_CHARS: &str = "^$.+()|{}\\";

/// A compiled family pattern (one or several alternatives), matching whole names.
#[derive(Debug, Clone)]
pub struct FamilyPattern {
    alternatives: Vec<Regex>,
}

fn refused(pattern: &str, reason: impl Into<String>) -> FamilyError {
    FamilyError::InvalidPattern { pattern: pattern.to_string(), reason: reason.into() }
}

/// The regex error's last line (its message; the first lines repeat the pattern).
fn one_line(e: &regex::Error) -> String {
    e.to_string().lines().last().unwrap_or("").trim().to_string()
}

/// Translates a glob into the body of a regex (without anchors).
fn glob_to_regex(pattern: &str) -> Result<String> {
    let mut re = String::new();
    let mut chars = pattern.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '*' => re.push_str(".*"),
            '?' => re.push('.'),
            '[' => {
                let mut class = String::from("[");
                if chars.peek() == Some(&'!') {
                    chars.next();
                    class.push('^');
                }
                let mut closed = false;
                for d in chars.by_ref() {
                    if d == ']' {
                        closed = true;
                        break;
                    }
                    // NOTE: `[`, `&&`, `~~` and `--` are set syntax inside a Rust regex class.
                    if matches!(d, '[' | '&' | '~') {
                        class.push('\\');
                    }
                    class.push(d);
                }
                if !closed || class == "[" || class == "[^" {
                    return Err(refused(pattern, "unclosed or empty [...] in glob"));
                }
                class.push(']');
                re.push_str(&class);
            }
            ']' => return Err(refused(pattern, "']' without '[' in glob")),
            c => re.push_str(&regex::escape(&c.to_string())),
        }
    }
    Ok(re)
}

impl FamilyPattern {
    /// Compiles one pattern (see the module docs).
    pub fn new(pattern: &str) -> Result<Self> {
        if pattern.is_empty() || pattern == "re:" {
            return Err(refused(pattern, "empty pattern: give a name, glob or regex"));
        }
        let body = match pattern.strip_prefix("re:") {
            Some(re) => re.to_string(),
            None if pattern.chars().any(|c| REGEX_CHARS.contains(c)) => pattern.to_string(),
            None => glob_to_regex(pattern)?,
        };
        // Checked alone first so that an unbalanced `)` cannot close the anchoring group.
        Regex::new(&body).map_err(|e| refused(pattern, one_line(&e)))?;
        let whole = Regex::new(&format!("^(?:{body})$")).map_err(|e| refused(pattern, one_line(&e)))?;
        Ok(Self { alternatives: vec![whole] })
    }

    /// Compiles a list of patterns: a name matches when any of them matches. An empty list is
    /// refused (it would select nothing, which is never what was meant).
    pub fn any_of<S: AsRef<str>>(patterns: &[S]) -> Result<Self> {
        if patterns.is_empty() {
            return Err(refused("[]", "empty list of patterns"));
        }
        let mut alternatives = Vec::with_capacity(patterns.len());
        for p in patterns {
            alternatives.extend(Self::new(p.as_ref())?.alternatives);
        }
        Ok(Self { alternatives })
    }

    /// Does the pattern select the whole of `name`?
    pub fn is_match(&self, name: &str) -> bool {
        self.alternatives.iter().any(|re| re.is_match(name))
    }

    /// The names it selects, sorted, each once.
    pub fn select<'a, I: IntoIterator<Item = &'a str>>(&self, names: I) -> Vec<String> {
        let mut out: Vec<String> = names.into_iter().filter(|n| self.is_match(n)).map(str::to_string).collect();
        out.sort();
        out.dedup();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(p: &str, name: &str) -> bool {
        FamilyPattern::new(p).unwrap().is_match(name)
    }

    #[test]
    fn globs_match_whole_names() {
        assert!(m("Doo", "Doo"));
        assert!(!m("Doo", "BDoo"));
        assert!(!m("Doo", "Dooo"));
        assert!(m("*oo", "BDoo") && !m("*oo", "BDoi"));
        assert!(m("B?oo", "BDoo") && !m("B?oo", "BDDoo"));
        assert!(m("[BC]Doo", "CDoo") && !m("[BC]Doo", "DDoo"));
        assert!(!m("[!BC]Doo", "CDoo") && m("[!BC]Doo", "ADoo"));
        assert!(m("[A-C]ii", "Bii") && !m("[A-C]ii", "Dii"));
        assert!(m("*", "BCDEoi"));
        // Set operators of Rust classes are plain characters in a glob class.
        assert!(m("[B&&C]ii", "Bii") && m("[B&&C]ii", "&ii") && !m("[B&&C]ii", "Dii"));
    }

    #[test]
    fn regexes_match_whole_names() {
        // The fix: `re:` used to be searched anywhere in the name by the CLI.
        assert!(!m("re:Do", "BDoo"));
        assert!(m("re:.*Do.*", "BDoo"));
        assert!(m("re:B+ii", "BBii") && !m("re:B+ii", "BBiio"));
        assert!(m("^B.*oo$", "BCDoo"));
        assert!(m("D(o|i)o", "Dio") && !m("D(o|i)o", "CDio"));
        // Alternation is anchored as a whole: neither side may match a part of the name.
        assert!(!m("re:B|Doo", "BDoo") && m("re:B|Doo", "B"));
        // An unbalanced `)` cannot escape the anchors.
        assert!(FamilyPattern::new("re:B)|(.*").is_err());
    }

    #[test]
    fn lists_take_any() {
        let p = FamilyPattern::any_of(&["Bii", "D*"]).unwrap();
        assert!(p.is_match("Bii") && p.is_match("Dio") && !p.is_match("BDoo"));
        assert_eq!(p.select(["Dio", "Bii", "Cii", "Dio"]), ["Bii", "Dio"]);
        assert!(FamilyPattern::any_of::<&str>(&[]).is_err());
        assert!(FamilyPattern::any_of(&["Bii", ""]).is_err());
    }

    #[test]
    fn bad_patterns_are_refused_in_one_line() {
        for bad in ["", "re:", "[BC", "(", "re:(", "]x", "[]", "[!]", "["] {
            match FamilyPattern::new(bad) {
                Err(e @ FamilyError::InvalidPattern { .. }) => {
                    let text = e.to_string();
                    assert!(!text.contains('\n') && text.contains("family pattern"), "{text}");
                }
                other => panic!("{bad}: {other:?}"),
            }
        }
    }
}
