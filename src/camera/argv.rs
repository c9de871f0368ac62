//! The command camera's command-line template: splitting a configured line into argv the way a
//! POSIX shell splits words (quotes and backslashes only — no expansion, pipes or redirection;
//! no shell is ever run) and substituting the `{exposure_us}`, `{exposure_s}` and `{out}`
//! placeholders per frame. Running the program is `command`'s job.

use std::ffi::OsString;
use std::path::Path;

/// One piece of a word: literal text or a placeholder.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Piece {
    Text(String),
    /// `{exposure_us}`: the exposure in integer microseconds.
    ExposureUs,
    /// `{exposure_s}`: the exposure in seconds, shortest exact decimal (`0.01`).
    ExposureS,
    /// `{out}`: the path the program must write its image to.
    Out,
}

/// A parsed command line: words made of literal text and placeholders.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommandTemplate {
    words: Vec<Vec<Piece>>,
}

impl CommandTemplate {
    /// Parses `line`. Errors (as readable text) on unbalanced quotes, a trailing backslash,
    /// shell operators outside quotes, unknown placeholders, an empty command, or a command
    /// without `{out}` or without an exposure placeholder.
    pub fn parse(line: &str) -> Result<Self, String> {
        let words = split_words(line)?;
        if words.is_empty() {
            return Err("the command line is empty".into());
        }
        let words: Vec<Vec<Piece>> =
            words.iter().map(|w| parse_placeholders(w)).collect::<Result<_, _>>()?;
        if words[0].iter().any(|p| !matches!(p, Piece::Text(_))) {
            return Err("the program name (first word) may not contain a placeholder".into());
        }
        let has = |want: &Piece| words.iter().flatten().any(|p| p == want);
        if !has(&Piece::Out) {
            return Err("the command must contain {out}, the path it writes the image to".into());
        }
        if !has(&Piece::ExposureUs) && !has(&Piece::ExposureS) {
            return Err("the command must contain {exposure_us} or {exposure_s}".into());
        }
        Ok(Self { words })
    }

    /// The program (first word).
    pub fn program(&self) -> String {
        self.words[0] // ok: parse guarantees at least one word
            .iter()
            .map(|p| match p {
                Piece::Text(t) => t.as_str(),
                _ => "",
            })
            .collect()
    }

    /// argv for one frame (argv[0] is the program).
    pub fn render(&self, exposure_us: u32, out: &Path) -> Vec<OsString> {
        let exposure_s = format!("{}", f64::from(exposure_us) / 1e6);
        self.words
            .iter()
            .map(|word| {
                let mut arg = OsString::new();
                for piece in word {
                    match piece {
                        Piece::Text(t) => arg.push(t),
                        Piece::ExposureUs => arg.push(exposure_us.to_string()),
                        Piece::ExposureS => arg.push(&exposure_s),
                        Piece::Out => arg.push(out.as_os_str()),
                    }
                }
                arg
            })
            .collect()
    }
}

/// Splits like `sh` does for words: blanks separate; `'…'` is literal; `"…"` keeps blanks and
/// honours `\"`, `\\`, `` \` ``, `\$` and backslash-newline; a backslash outside quotes makes
/// the next character literal. Characters a shell would treat as operators or expansions
/// (`| & ; < > ( ) $` and backtick) are refused unquoted, since no shell runs the command.
fn split_words(line: &str) -> Result<Vec<String>, String> {
    let mut words = Vec::new();
    let mut cur = String::new();
    let mut in_word = false;
    let mut chars = line.chars().enumerate().peekable();
    while let Some((pos, c)) = chars.next() {
        match c {
            ' ' | '\t' | '\n' | '\r' => {
                if in_word {
                    words.push(std::mem::take(&mut cur));
                    in_word = false;
                }
            }
            '\'' => {
                in_word = true;
                loop {
                    match chars.next() {
                        Some((_, '\'')) => break,
                        Some((_, ch)) => cur.push(ch),
                        None => {
                            return Err(format!(
                                "unterminated single quote at character {}",
                                pos + 1
                            ))
                        }
                    }
                }
            }
            '"' => {
                in_word = true;
                loop {
                    match chars.next() {
                        Some((_, '"')) => break,
                        Some((_, '\\')) => match chars.next() {
                            Some((_, ch @ ('"' | '\\' | '$' | '`'))) => cur.push(ch),
                            Some((_, '\n')) => {}
                            Some((_, ch)) => {
                                cur.push('\\');
                                cur.push(ch);
                            }
                            None => {
                                return Err(format!(
                                    "unterminated double quote at character {}",
                                    pos + 1
                                ))
                            }
                        },
                        Some((p, ch @ ('$' | '`'))) => {
                            return Err(format!(
                                "`{ch}` at character {} would be expanded by a shell, but no shell \
                                 runs the command; escape it as \\{ch} or use single quotes",
                                p + 1
                            ))
                        }
                        Some((_, ch)) => cur.push(ch),
                        None => {
                            return Err(format!(
                                "unterminated double quote at character {}",
                                pos + 1
                            ))
                        }
                    }
                }
            }
            '\\' => match chars.next() {
                Some((_, '\n')) => {}
                Some((_, ch)) => {
                    in_word = true;
                    cur.push(ch);
                }
                None => return Err("trailing backslash at the end of the command".into()),
            },
            '|' | '&' | ';' | '<' | '>' | '(' | ')' | '$' | '`' => {
                return Err(format!(
                    "`{c}` at character {} is shell syntax, but the command runs without a shell; \
                     quote it, or run `sh -c '…'` explicitly if you need pipes or redirection",
                    pos + 1
                ))
            }
            _ => {
                in_word = true;
                cur.push(c);
            }
        }
    }
    if in_word {
        words.push(cur);
    }
    Ok(words)
}

/// Splits one word into text and placeholders; `{{` and `}}` stand for literal braces.
fn parse_placeholders(word: &str) -> Result<Vec<Piece>, String> {
    let mut pieces = Vec::new();
    let mut text = String::new();
    let mut rest = word;
    while let Some(c) = rest.chars().next() {
        if let Some(after) = rest.strip_prefix("{{") {
            text.push('{');
            rest = after;
        } else if let Some(after) = rest.strip_prefix("}}") {
            text.push('}');
            rest = after;
        } else if c == '{' {
            let Some(end) = rest.find('}') else {
                return Err(format!(
                    "unclosed `{{` in `{word}` (write `{{{{` for a literal brace)"
                ));
            };
            let piece = match &rest[1..end] {
                "exposure_us" => Piece::ExposureUs,
                "exposure_s" => Piece::ExposureS,
                "out" => Piece::Out,
                other => {
                    return Err(format!(
                        "unknown placeholder `{{{other}}}` in `{word}`; known: {{exposure_us}}, \
                         {{exposure_s}}, {{out}}"
                    ))
                }
            };
            if !text.is_empty() {
                pieces.push(Piece::Text(std::mem::take(&mut text)));
            }
            pieces.push(piece);
            rest = &rest[end + 1..];
        } else if c == '}' {
            return Err(format!("unmatched `}}` in `{word}` (write `}}}}` for a literal brace)"));
        } else {
            text.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    if !text.is_empty() || pieces.is_empty() {
        pieces.push(Piece::Text(text));
    }
    Ok(pieces)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(line: &str, t: u32, out: &str) -> Vec<String> {
        let tpl = CommandTemplate::parse(line).unwrap();
        tpl.render(t, Path::new(out)).into_iter().map(|s| s.into_string().unwrap()).collect()
    }

    #[test]
    fn splits_like_sh() {
        // Expected words written by hand from POSIX word-splitting rules.
        assert_eq!(split_words(r#"a  b	c"#).unwrap(), ["a", "b", "c"]);
        assert_eq!(split_words(r#"'a b' "c d" e\ f"#).unwrap(), ["a b", "c d", "e f"]);
        assert_eq!(split_words(r#"x'y'"z" '' """#).unwrap(), ["xyz", "", ""]);
        assert_eq!(split_words(r#""a\"b\\c\d""#).unwrap(), [r#"a"b\c\d"#]);
        assert_eq!(split_words(r#"'$HOME|x'"#).unwrap(), ["$HOME|x"]);
        assert_eq!(split_words("a \\\n b").unwrap(), ["a", "b"]);
    }

    #[test]
    fn split_errors_name_the_problem() {
        assert!(split_words("'abc").unwrap_err().contains("unterminated single quote"));
        assert!(split_words("\"abc").unwrap_err().contains("unterminated double quote"));
        assert!(split_words("abc\\").unwrap_err().contains("trailing backslash"));
        assert!(split_words("cam > out.png").unwrap_err().contains("without a shell"));
        assert!(split_words("cam $HOME").unwrap_err().contains("character 5"));
        assert!(split_words("\"a$b\"").unwrap_err().contains("expanded by a shell"));
    }

    #[test]
    fn substitutes_placeholders_inside_words() {
        let out = "/tmp/dir with space/f.png";
        assert_eq!(
            argv("cam --shutter={exposure_us} -t {exposure_s}s -o {out}", 12_500, out),
            ["cam", "--shutter=12500", "-t", "0.0125s", "-o", out]
        );
        assert_eq!(argv("cam {{x}} {out} {exposure_us}", 1, "o"), ["cam", "{x}", "o", "1"]);
        assert_eq!(argv("cam '{out}' {exposure_s}", 2_000_000, "p"), ["cam", "p", "2"]);
    }

    #[test]
    fn template_errors() {
        assert!(CommandTemplate::parse("").unwrap_err().contains("empty"));
        assert!(CommandTemplate::parse("cam {exposure_us}").unwrap_err().contains("{out}"));
        assert!(CommandTemplate::parse("cam {out}").unwrap_err().contains("exposure"));
        let e = CommandTemplate::parse("cam {gain} {out} {exposure_us}").unwrap_err();
        assert!(e.contains("unknown placeholder `{gain}`"), "{e}");
        assert!(CommandTemplate::parse("cam {out {exposure_us}").unwrap_err().contains("unclosed"));
        assert!(CommandTemplate::parse("cam } {out} {exposure_us}")
            .unwrap_err()
            .contains("unmatched"));
        assert!(CommandTemplate::parse("{out} {exposure_us}")
            .unwrap_err()
            .contains("program name"));
    }
}
