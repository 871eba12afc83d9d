//! Where a byte offset lies in a text file, for error messages that name a line.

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
