//! Locating an error in the scene text: the line and the dotted field path.

/// Line (1-based) of byte offset `pos`, and the key written on that line (or its section).
pub(super) fn locate_span(text: &str, pos: usize) -> (usize, String) {
    let pos = pos.min(text.len());
    let before = text.get(..pos).unwrap_or("");
    let line_no = before.matches('\n').count() + 1;
    let line = text.lines().nth(line_no - 1).unwrap_or("").trim();
    let field = if let Some((key, _)) = line.split_once('=') {
        let section = current_section(text, line_no);
        let key = key.trim().to_string();
        match section {
            Some(s) => format!("{s}.{key}"),
            None => key,
        }
    } else if line.starts_with('[') {
        line.trim_matches(|c| c == '[' || c == ']')
            .trim()
            .to_string()
    } else {
        String::from("?")
    };
    (line_no, field)
}

/// The `[section]` in force at 1-based line `line_no`.
fn current_section(text: &str, line_no: usize) -> Option<String> {
    text.lines()
        .take(line_no)
        .filter_map(|l| {
            let l = l.trim();
            (l.starts_with('[') && l.ends_with(']'))
                .then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        })
        .last()
}

/// 1-based line of `key` in `section` (None = top level), 0 if absent.
pub(super) fn find_key_line(text: &str, section: Option<&str>, key: &str) -> usize {
    let mut current: Option<String> = None;
    for (i, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if l.starts_with('[') && l.ends_with(']') {
            let name = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if section == Some(name.as_str()) && key.is_empty() {
                return i + 1;
            }
            current = Some(name);
            continue;
        }
        if let Some((k, _)) = l.split_once('=')
            && k.trim() == key
            && current.as_deref() == section
        {
            return i + 1;
        }
    }
    0
}

/// Line of a dotted field path (`wire.diameter_m`, or a section `wire`), falling back to the
/// section header, then to any line with the key.
pub(super) fn find_field_line(text: &str, field: &str) -> usize {
    let (section, key) = match field.rsplit_once('.') {
        Some((s, k)) => (Some(s), k),
        None => (None, field),
    };
    let line = find_key_line(text, section, key);
    if line != 0 {
        return line;
    }
    if let Some(s) = section {
        let header = find_key_line(text, Some(s), "");
        if header != 0 {
            return header;
        }
    }
    // A section name alone.
    let header = find_key_line(text, Some(field), "");
    if header != 0 {
        return header;
    }
    // Any occurrence of the key (e.g. unknown field whose table serde did not name).
    for (i, raw) in text.lines().enumerate() {
        if let Some((k, _)) = raw.trim().split_once('=')
            && k.trim() == key
        {
            return i + 1;
        }
    }
    0
}

/// `key` qualified with the section in force at `line` (if any and not already dotted).
pub(super) fn qualify(text: &str, line: usize, key: &str) -> String {
    if key.contains('.') || line == 0 {
        return key.to_string();
    }
    match current_section(text, line) {
        Some(s) if s != key => format!("{s}.{key}"),
        _ => key.to_string(),
    }
}

/// Pulls a field name out of a serde message (`unknown field `x``, `missing field `y``).
pub(super) fn field_from_message(message: &str) -> Option<String> {
    let start = message.find('`')?;
    let rest = message.get(start + 1..)?;
    let end = rest.find('`')?;
    let name = rest.get(..end)?.to_string();
    // For unknown fields, try to name the section in the text later; a bare key is fine.
    Some(name)
}
