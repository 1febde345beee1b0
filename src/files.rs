//! What penumbra reads from and writes to the file system, and the rules that keep a user's
//! files safe: inputs are bounded regular files (a FIFO or `/dev/zero` is refused, never
//! read until memory runs out); outputs never land on an input or on each other, never
//! replace a device, pipe or socket with a file, and are written atomically (a temporary
//! file beside the target, renamed over it once complete), with the temporary removed
//! on error and on SIGINT, SIGTERM or SIGHUP.
//!
//! Identity is decided by the file system, not by spelling: two paths are the same file
//! when they name the same device and inode (a hard link, a symlink, `./x/../a.png`).

use std::fs::{File, Metadata, OpenOptions};
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Opens the regular file at `path` for reading, refusing anything that is not a regular
/// file and anything over `max_bytes`; the reader stops at `max_bytes + 1` bytes should
/// the file grow. `what` names the file in errors ("scene file"), which leave naming the
/// path to the caller. Returns the reader and the file's length.
pub fn open_bounded(
    path: &Path,
    max_bytes: u64,
    what: &str,
) -> Result<(io::Take<File>, u64), String> {
    let file = open_input(path).map_err(|e| format!("cannot open the {what}: {e}"))?;
    let meta = file
        .metadata()
        .map_err(|e| format!("cannot read the {what}: {e}"))?;
    if !meta.is_file() {
        return Err(format!(
            "the {what} is {}, not a regular file",
            kind_name(&meta)
        ));
    }
    if meta.len() > max_bytes {
        return Err(format!(
            "the {what} is {} bytes, over the limit of {max_bytes} bytes for a {what}",
            meta.len()
        ));
    }
    Ok((file.take(max_bytes + 1), meta.len()))
}

/// Reads the whole of a file that [`open_bounded`] accepts; errors as there.
pub fn read_bounded(path: &Path, max_bytes: u64, what: &str) -> Result<Vec<u8>, String> {
    let (mut reader, len) = open_bounded(path, max_bytes, what)?;
    let mut bytes = Vec::new();
    bytes
        .try_reserve_exact(len as usize)
        .map_err(|_| format!("cannot allocate {len} bytes for the {what}"))?;
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read the {what}: {e}"))?;
    if bytes.len() as u64 > max_bytes {
        return Err(format!("the {what} grew past {max_bytes} bytes"));
    }
    Ok(bytes)
}

/// Opens for reading without blocking: opening a FIFO for reading would otherwise wait
/// for a writer forever, before its type could even be checked.
fn open_input(path: &Path) -> io::Result<File> {
    let mut options = OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    options.open(path)
}

/// A file's type in words, for errors.
fn kind_name(meta: &Metadata) -> &'static str {
    let t = meta.file_type();
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
    }
    if t.is_dir() {
        "a directory"
    } else if t.is_file() {
        "a regular file"
    } else {
        "a special file"
    }
}

/// Where an output goes, decided from what is at its path now.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Target {
    /// A regular file (existing or new) at this canonical path, written atomically; a
    /// symlink is followed, so the link stays a link and its target gets the new content.
    File(PathBuf),
    /// A character device or a pipe (`/dev/null`, `/dev/stdout`): written through, as
    /// replacing it with a file would destroy it.
    Stream(PathBuf),
}

/// (device, inode): what makes two paths one file.
#[cfg(unix)]
type FileId = (u64, u64);
#[cfg(not(unix))]
type FileId = PathBuf;

fn file_id(path: &Path, meta: &Metadata) -> FileId {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let _ = path;
        (meta.dev(), meta.ino())
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
    }
}

/// Decides how `path` would be written, or why it must not be.
pub fn target(path: &Path) -> Result<Target, String> {
    let fail = |msg: &str| format!("{}: {msg}", path.display());
    match std::fs::metadata(path) {
        Ok(meta) if meta.is_file() => std::fs::canonicalize(path)
            .map(Target::File)
            .map_err(|e| fail(&format!("cannot resolve the path: {e}"))),
        Ok(meta) if is_stream(&meta) => Ok(Target::Stream(path.to_path_buf())),
        Ok(meta) => Err(fail(&format!(
            "is {}; penumbra writes only to regular files, character devices and pipes",
            kind_name(&meta)
        ))),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            if std::fs::symlink_metadata(path).is_ok() {
                return Err(fail(
                    "is a symbolic link to a missing file; refusing to replace the link",
                ));
            }
            let name = path.file_name().ok_or_else(|| fail("names no file"))?;
            let parent = match path.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            let dir = std::fs::canonicalize(parent).map_err(|e| {
                fail(&format!(
                    "its folder {} cannot be used: {e}",
                    parent.display()
                ))
            })?;
            if !dir.is_dir() {
                return Err(fail(&format!("{} is not a folder", parent.display())));
            }
            Ok(Target::File(dir.join(name)))
        }
        Err(e) => Err(fail(&format!("cannot inspect: {e}"))),
    }
}

fn is_stream(meta: &Metadata) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        t.is_char_device() || t.is_fifo()
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        false
    }
}

/// Checks, before any work, that every output can be written and destroys nothing:
/// no output is one of `inputs` (the scene file and every file it reads) or another
/// output, and every output's folder takes a new file. `outputs` pairs a flag name
/// (`-o`) with its path.
pub fn check_outputs(outputs: &[(&str, &Path)], inputs: &[PathBuf]) -> Result<(), String> {
    let input_ids: Vec<(FileId, &PathBuf)> = inputs
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok().map(|m| (file_id(p, &m), p)))
        .collect();
    let mut seen: Vec<(&str, PathBuf)> = Vec::new();
    for &(flag, path) in outputs {
        let fail = |msg: String| format!("{flag} {}: {msg}", path.display());
        let target = target(path).map_err(|e| format!("{flag} {e}"))?;
        let Target::File(canonical) = target else {
            continue;
        };
        if let Ok(meta) = std::fs::metadata(&canonical) {
            let id = file_id(&canonical, &meta);
            if let Some((_, input)) = input_ids.iter().find(|(i, _)| *i == id) {
                return Err(fail(format!(
                    "is {}, which this render reads; refusing to overwrite it",
                    input.display()
                )));
            }
        }
        if let Some((other, _)) = seen.iter().find(|(_, p)| *p == canonical) {
            return Err(fail(format!("is the same file as the output of {other}")));
        }
        probe_folder(&canonical).map_err(fail)?;
        seen.push((flag, canonical));
    }
    Ok(())
}

/// Creates and removes a file beside `target`, so that a read-only or full folder is found
/// before minutes of rendering rather than after.
fn probe_folder(target: &Path) -> Result<(), String> {
    let probe = sibling(target, "probe");
    let created = OpenOptions::new().write(true).create_new(true).open(&probe);
    match created {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(format!("its folder does not take new files: {e}")),
    }
}

/// `.NAME.PID.TAG` beside `path`: hidden, and unique to this process.
fn sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.{tag}", std::process::id()))
}

/// Temporary files being written now, removed by the signal handler before it exits.
static TEMPORARIES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn temporaries() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Makes SIGINT, SIGTERM and SIGHUP remove every temporary file of [`write_output`] and
/// exit with 128 + the signal number (130, 143, 129). An output being replaced keeps its
/// old content: only the rename makes a new one visible.
pub fn remove_temporaries_on_signal() -> Result<(), String> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
        .map_err(|e| format!("cannot install signal handlers: {e}"))?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            if let Some(signal) = signals.forever().next() {
                // Holding the lock to the end keeps a new temporary from being created
                // after the sweep.
                let list = temporaries();
                for path in list.iter() {
                    let _ = std::fs::remove_file(path);
                }
                std::process::exit(128 + signal);
            }
        })
        .map(|_| ())
        .map_err(|e| format!("cannot start the signal thread: {e}"))
}

/// Writes an output through `write`: atomically for a regular file (see [`Target::File`]),
/// straight through for a device or pipe. On any error a regular target is left as it
/// was and no temporary file stays behind.
pub fn write_output(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let target = target(path).map_err(io::Error::other)?;
    match target {
        Target::Stream(p) => {
            let mut w = BufWriter::new(open_stream(&p)?);
            write(&mut w)?;
            w.flush()
        }
        Target::File(p) => write_atomically(&p, write),
    }
}

/// Opens a device or pipe for writing. A FIFO with no reader is an error, not a hang.
fn open_stream(path: &Path) -> io::Result<File> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        let probe = OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path);
        if let Err(e) = probe {
            return Err(if e.raw_os_error() == Some(libc::ENXIO) {
                io::Error::other("the pipe has no reader")
            } else {
                e
            });
        }
        // The reader is there: this open does not wait. The probe stays open until then,
        // so the reader does not see an end of file in between.
        let file = OpenOptions::new().write(true).open(path);
        drop(probe);
        file
    }
    #[cfg(not(unix))]
    {
        OpenOptions::new().write(true).open(path)
    }
}

/// Runs `write` on a temporary file beside `path`, then renames it to `path`.
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let tmp = sibling(path, "tmp");
    let file = {
        let mut list = temporaries();
        let file = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        list.push(tmp.clone());
        file
    };
    let result = (|| {
        let mut w = BufWriter::new(file);
        write(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    let mut list = temporaries();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    list.retain(|p| *p != tmp);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> tempfile::TempDir {
        let prefix = format!("penumbra-files-{tag}-");
        tempfile::Builder::new().prefix(&prefix).tempdir().unwrap()
    }

    #[test]
    fn bounded_reads_refuse_large_and_special_files() {
        let d = dir("read");
        let f = d.path().join("a.txt");
        std::fs::write(&f, b"12345").unwrap();
        assert_eq!(read_bounded(&f, 5, "scene file").unwrap(), b"12345");
        let e = read_bounded(&f, 4, "scene file").unwrap_err();
        assert!(e.contains("5 bytes, over the limit of 4 bytes"), "{e}");
        let e = read_bounded(d.path(), 100, "mesh").unwrap_err();
        assert!(e.contains("is a directory"), "{e}");
        #[cfg(unix)]
        {
            let e = read_bounded(Path::new("/dev/zero"), 100, "mesh").unwrap_err();
            assert!(e.contains("a character device, not a regular file"), "{e}");
            let fifo = d.path().join("fifo");
            assert!(std::process::Command::new("mkfifo")
                .arg(&fifo)
                .status()
                .unwrap()
                .success());
            // Without O_NONBLOCK this open would wait for a writer forever.
            let e = read_bounded(&fifo, 100, "scene file").unwrap_err();
            assert!(e.contains("a FIFO, not a regular file"), "{e}");
        }
    }

    #[test]
    fn outputs_never_land_on_inputs_or_each_other() {
        let d = dir("ids");
        let scene = d.path().join("scene.png");
        std::fs::write(&scene, b"[camera]").unwrap();
        let inputs = [scene.clone()];
        let check = |outs: &[(&str, &Path)]| check_outputs(outs, &inputs);
        let e = check(&[("-o", &scene)]).unwrap_err();
        assert!(e.contains("which this render reads"), "{e}");
        // The same file spelt another way, through a symlink and through a hard link.
        let dotted = d.path().join("sub/../scene.png");
        std::fs::create_dir_all(d.path().join("sub")).unwrap();
        assert!(check(&[("-o", &dotted)]).is_err());
        #[cfg(unix)]
        {
            let link = d.path().join("link.png");
            std::os::unix::fs::symlink(&scene, &link).unwrap();
            assert!(check(&[("-o", &link)]).is_err());
            let hard = d.path().join("hard.png");
            std::fs::hard_link(&scene, &hard).unwrap();
            assert!(check(&[("-o", &hard)]).is_err());
        }
        let out = d.path().join("out.png");
        let e = check(&[
            ("-o", &out),
            ("--stats-json", &d.path().join("sub/../out.png")),
        ])
        .unwrap_err();
        assert!(e.contains("same file as the output of -o"), "{e}");
        assert!(check(&[("-o", &out), ("--stats-json", &d.path().join("s.json"))]).is_ok());
        let e = check(&[("-o", &d.path().join("missing/out.png"))]).unwrap_err();
        assert!(e.contains("cannot be used"), "{e}");
        let hidden = std::fs::read_dir(d.path())
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with('.')
            })
            .count();
        assert_eq!(hidden, 0, "the writability probes are removed");
    }

    #[cfg(unix)]
    #[test]
    fn devices_are_written_through_never_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let null = Path::new("/dev/null");
        assert_eq!(target(null).unwrap(), Target::Stream(null.into()));
        write_output(null, |w| w.write_all(b"{}")).unwrap();
        assert!(std::fs::metadata(null)
            .unwrap()
            .file_type()
            .is_char_device());
        let d = dir("dev");
        let fifo = d.path().join("fifo");
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        let e = write_output(&fifo, |w| w.write_all(b"x")).unwrap_err();
        assert!(e.to_string().contains("no reader"), "{e}");
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
        let e = target(d.path()).unwrap_err();
        assert!(e.contains("is a directory"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn a_symlinked_output_stays_a_link() {
        let d = dir("link");
        let real = d.path().join("real.png");
        std::fs::write(&real, b"old").unwrap();
        let link = d.path().join("link.png");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_output(&link, |w| w.write_all(b"new")).unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        let dangling = d.path().join("dangling.png");
        std::os::unix::fs::symlink(d.path().join("nowhere"), &dangling).unwrap();
        assert!(target(&dangling).unwrap_err().contains("missing file"));
    }

    #[test]
    fn failed_write_leaves_nothing_behind() {
        let d = dir("fail");
        let path = d.path().join("b.png");
        std::fs::write(&path, b"old").unwrap();
        let err = write_output(&path, |_| Err(io::Error::other("disk full")));
        assert!(err.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old", "target untouched");
        assert_eq!(
            std::fs::read_dir(d.path()).unwrap().count(),
            1,
            "no temporary left"
        );
        assert!(temporaries().is_empty());
    }
}
