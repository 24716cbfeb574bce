//! Between the compiler's byte spans and file names and LSP's positions (UTF-16 columns) and
//! URIs.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use lsp_types::{Position, Range, Uri};

/// The line starts of a text, to convert byte offsets to and from LSP positions.
#[derive(Debug)]
pub struct LineIndex<'t> {
    text: &'t str,
    starts: Vec<usize>,
}

impl<'t> LineIndex<'t> {
    /// Indexes `text`.
    pub fn new(text: &'t str) -> Self {
        let mut starts = vec![0];
        starts.extend(text.bytes().enumerate().filter(|&(_, b)| b == b'\n').map(|(i, _)| i + 1));
        Self { text, starts }
    }

    /// The position of a byte offset (clamped to the text, floored to a character boundary).
    pub fn position(&self, offset: usize) -> Position {
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let line = self.starts.partition_point(|&s| s <= offset).saturating_sub(1);
        let start = self.starts[line];
        let character = self.text[start..offset].encode_utf16().count();
        Position { line: to_u32(line), character: to_u32(character) }
    }

    /// The byte offset of a position; `None` past the last line. A column past the end of its
    /// line means the end of the line.
    pub fn offset(&self, p: Position) -> Option<usize> {
        let start = *self.starts.get(p.line as usize)?;
        let end = self.starts.get(p.line as usize + 1).map_or(self.text.len(), |&n| n - 1);
        let line = &self.text[start..end.max(start)];
        let mut units = 0usize;
        for (i, c) in line.char_indices() {
            if units >= p.character as usize {
                return Some(start + i);
            }
            units += c.len_utf16();
        }
        Some(start + line.len())
    }

    /// The range of a byte span.
    pub fn range(&self, start: u32, end: u32) -> Range {
        Range { start: self.position(start as usize), end: self.position(end as usize) }
    }

    /// The range of the whole text.
    pub fn whole(&self) -> Range {
        Range { start: Position::default(), end: self.position(self.text.len()) }
    }
}

fn to_u32(x: usize) -> u32 {
    u32::try_from(x).unwrap_or(u32::MAX)
}

/// The path a URI names: the decoded path of a `file:` URI, or the URI itself otherwise (an
/// unsaved `untitled:` buffer is compiled under that name).
pub fn path_of(uri: &Uri) -> PathBuf {
    match uri.as_str().strip_prefix("file://") {
        Some(rest) => {
            // `file://host/path`: only the path counts.
            let path = if rest.starts_with('/') { rest } else { rest.find('/').map_or("", |i| &rest[i..]) };
            PathBuf::from(percent_decode(path))
        }
        None => PathBuf::from(uri.as_str()),
    }
}

/// The `file:` URI of an absolute path (`None` for a relative one).
pub fn uri_of(path: &Path) -> Option<Uri> {
    let s = path.to_str()?;
    if !s.starts_with('/') {
        return Uri::from_str(s).ok().filter(|u| u.scheme().is_some());
    }
    let mut out = String::from("file://");
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            out.push(char::from(b));
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    Uri::from_str(&out).ok()
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (b, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_count_utf16_units_and_round_trip() {
        let text = "ab\nç😀d\n";
        let ix = LineIndex::new(text);
        // 'ç' is one UTF-16 unit (two bytes), '😀' two units (four bytes).
        assert_eq!(ix.position(9), Position { line: 1, character: 3 });
        assert_eq!(ix.offset(Position { line: 1, character: 3 }), Some(9));
        assert_eq!(ix.offset(Position { line: 1, character: 99 }), Some(10));
        assert_eq!(ix.offset(Position { line: 2, character: 0 }), Some(11));
        assert_eq!(ix.offset(Position { line: 3, character: 0 }), None);
        assert_eq!(ix.position(1000), Position { line: 2, character: 0 });
    }

    #[test]
    fn file_uris_round_trip_with_escapes() {
        let p = Path::new("/tmp/my dir/ä.seq");
        let uri = uri_of(p).expect("uri");
        assert_eq!(uri.as_str(), "file:///tmp/my%20dir/%C3%A4.seq");
        assert_eq!(path_of(&uri), p);
        let untitled = Uri::from_str("untitled:Untitled-1").expect("uri");
        assert_eq!(path_of(&untitled), Path::new("untitled:Untitled-1"));
    }
}
