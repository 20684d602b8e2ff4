//! What kind of file a path names, in the words error messages use ("a FIFO", "a directory"),
//! for the places that must refuse the wrong kind before opening it (a FIFO blocks an open,
//! a device like /dev/full never ends a read).

use std::path::Path;

/// What is at `path` ("a regular file", "a directory", "a FIFO", "a socket", ...), symlinks
/// followed; `None` if nothing is or it cannot be inspected.
pub(crate) fn file_kind(path: &Path) -> Option<&'static str> {
    use std::os::unix::fs::FileTypeExt;
    let kind = std::fs::metadata(path).ok()?.file_type();
    Some(if kind.is_file() {
        "a regular file"
    } else if kind.is_dir() {
        "a directory"
    } else if kind.is_fifo() {
        "a FIFO"
    } else if kind.is_char_device() {
        "a character device"
    } else if kind.is_block_device() {
        "a block device"
    } else if kind.is_socket() {
        "a socket"
    } else {
        "something else"
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f");
        std::fs::write(&file, "x").unwrap();
        assert_eq!(file_kind(&file), Some("a regular file"));
        assert_eq!(file_kind(dir.path()), Some("a directory"));
        assert_eq!(file_kind(Path::new("/dev/null")), Some("a character device"));
        assert_eq!(file_kind(&dir.path().join("missing")), None);
    }
}
