//! Validation of ids that become file names (sessions, models, subjects, jobs).
//!
//! Rule (docs/recording-format.md): `^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$` and no `..`, so an id
//! can never name anything outside its folder.

/// Why an id was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum IdError {
    #[error("{kind} id is empty")]
    Empty { kind: &'static str },
    #[error("{kind} id {id:?} is longer than 128 characters")]
    TooLong { kind: &'static str, id: String },
    #[error("{kind} id {id:?} has character {ch:?} at byte {offset}; ids use A-Z a-z 0-9 _ . - and start with a letter or digit")]
    BadChar {
        kind: &'static str,
        id: String,
        ch: char,
        offset: usize,
    },
    #[error("{kind} id {id:?} contains \"..\"")]
    DotDot { kind: &'static str, id: String },
}

/// Checks `id` against the id rule; `kind` ("session", "model", ...) names it in the error.
pub fn validate_id(kind: &'static str, id: &str) -> Result<(), IdError> {
    if id.is_empty() {
        return Err(IdError::Empty { kind });
    }
    if id.len() > 128 {
        return Err(IdError::TooLong {
            kind,
            id: id.to_string(),
        });
    }
    for (offset, ch) in id.char_indices() {
        let allowed = ch.is_ascii_alphanumeric() || (offset > 0 && matches!(ch, '_' | '.' | '-'));
        if !allowed {
            return Err(IdError::BadChar {
                kind,
                id: id.to_string(),
                ch,
                offset,
            });
        }
    }
    if id.contains("..") {
        return Err(IdError::DotDot {
            kind,
            id: id.to_string(),
        });
    }
    Ok(())
}

/// Turns free text (a subject name, a timestamp) into a valid id fragment: disallowed
/// characters become `_`, at most `max_len` characters.
pub fn sanitize_fragment(text: &str, max_len: usize) -> String {
    let mut out: String = text
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .take(max_len)
        .collect();
    while out.starts_with('_') {
        out.remove(0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_ordinary_ids() {
        for id in ["a", "2026-12-14T18-30-00_s01", "model.v2", "A_b-c.d"] {
            assert_eq!(validate_id("session", id), Ok(()), "{id}");
        }
    }

    #[test]
    fn rejects_traversal_and_separators() {
        for id in [
            "", "..", "../etc", "a/b", "a\\b", ".hidden", "_x", "a..b", "x y", "é",
        ] {
            assert!(
                validate_id("session", id).is_err(),
                "{id:?} should be refused"
            );
        }
        assert!(validate_id("session", &"a".repeat(129)).is_err());
        assert!(validate_id("session", &"a".repeat(128)).is_ok());
    }

    #[test]
    fn sanitized_fragments_are_valid_ids() {
        for text in ["Subject 01", "../../x", "__a", "ünï"] {
            let frag = sanitize_fragment(text, 40);
            if !frag.is_empty() {
                assert_eq!(
                    validate_id("subject", &frag),
                    Ok(()),
                    "{text:?} -> {frag:?}"
                );
            }
        }
    }
}
