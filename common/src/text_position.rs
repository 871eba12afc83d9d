//! Where a byte offset, or a TOML key, lies in a text file, for error messages that
//! name a line.

/// 1-based line and column (in characters) of byte `offset` in `text`.
///
/// ```
/// assert_eq!(pylonloc_common::text_position::line_column("a = 1\nbé = 2\n", 9), (2, 3));
/// ```
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Line and column of the dotted `key` (`stages.icp.params.fit.icp.metric`) in the
/// TOML `text`, however it writes the tables (`[a.b]`, inline, dotted keys); of the
/// deepest part of the path the text has, when it lacks the rest. `None` when the
/// text is no TOML or lacks even the first part.
///
/// ```
/// use pylonloc_common::text_position::locate_key;
/// let text = "gps = { rate_hz = 5 }\n[lidar]\nrate_hz = 10.0\n";
/// assert_eq!(locate_key(text, "lidar.rate_hz"), Some((3, 1)));
/// assert_eq!(locate_key(text, "gps.rate_hz"), Some((1, 9)));
/// assert_eq!(locate_key(text, "lidar.missing"), Some((2, 2)));
/// ```
pub fn locate_key(text: &str, key: &str) -> Option<(usize, usize)> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    let mut found = None;
    for part in key.split('.') {
        let Some((k, item)) = table.get_key_value(part) else {
            break;
        };
        found = k.span().or(found);
        match item.as_table_like() {
            Some(t) => table = t,
            None => break,
        }
    }
    found.map(|span| line_column(text, span.start))
}
