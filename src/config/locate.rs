//! Where a config error is: byte offset → line/column, byte offset → field path
//! (`axis[1].soft_max_deg`) and field path → line, from toml's spanned document tree.
//! Knows nothing of the config's meaning.

use toml::de::{DeTable, DeValue};

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// One key of the document: its dotted path and the spans of the key and of its value.
struct Entry {
    path: String,
    key: std::ops::Range<usize>,
    value: std::ops::Range<usize>,
}

fn flatten(table: &DeTable<'_>, prefix: &str, out: &mut Vec<Entry>) {
    for (key, value) in table.iter() {
        let path = if prefix.is_empty() {
            key.get_ref().to_string()
        } else {
            format!("{prefix}.{}", key.get_ref())
        };
        out.push(Entry { path: path.clone(), key: key.span(), value: value.span() });
        flatten_value(value.get_ref(), &path, out);
    }
}

fn flatten_value(value: &DeValue<'_>, path: &str, out: &mut Vec<Entry>) {
    match value {
        DeValue::Table(t) => flatten(t, path, out),
        DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                let p = format!("{path}[{i}]");
                out.push(Entry { path: p.clone(), key: item.span(), value: item.span() });
                flatten_value(item.get_ref(), &p, out);
            }
        }
        _ => {}
    }
}

fn entries(text: &str) -> Vec<Entry> {
    let mut out = Vec::new();
    if let Ok(doc) = DeTable::parse(text) {
        flatten(doc.get_ref(), "", &mut out);
    }
    out
}

/// The path of the innermost key or value whose span contains `offset`.
pub fn path_at(text: &str, offset: usize) -> Option<String> {
    let mut best: Option<(usize, String)> = None;
    for e in entries(text) {
        for span in [&e.key, &e.value] {
            let hit = span.contains(&offset) || (span.is_empty() && span.start == offset);
            if hit && best.as_ref().is_none_or(|(len, _)| span.len() < *len) {
                best = Some((span.len(), e.path.clone()));
            }
        }
    }
    best.map(|(_, p)| p)
}

/// The line of the key `path`, or of its nearest present parent (a defaulted field has no line
/// of its own; its table does).
pub fn line_of_path(text: &str, path: &str) -> Option<usize> {
    let all = entries(text);
    let mut p = path;
    loop {
        if let Some(e) = all.iter().find(|e| e.path == p) {
            return Some(line_column(text, e.key.start).0);
        }
        let cut = p.rfind(['.', '['])?;
        p = &p[..cut];
    }
}
