//! The files a scene was made from, each with the SHA-256 of the bytes the loader read, so
//! an image can record exactly which scene it shows and a later run can say how its scene
//! differs (`--settings-from` on an edited scene, a stale reference image).
//!
//! The record is a listing in `sha256sum` format, one `HEX  NAME` line per file, names
//! relative to the scene file's folder: `sha256sum -c` run there checks it by hand.

use sha2::{Digest, Sha256};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// One file read while loading a scene.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Source {
    /// Where it was read from, as the loader resolved it.
    pub path: PathBuf,
    /// SHA-256 of its bytes, lowercase hex.
    pub sha256: String,
}

impl Source {
    /// The record of `bytes`, read from `path`.
    pub fn new(path: &Path, bytes: &[u8]) -> Self {
        Self {
            path: path.to_path_buf(),
            sha256: hex(&Sha256::digest(bytes)),
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The `sha256sum` listing of `sources` (the scene file first), names relative to the
/// scene file's folder where they lie under it.
pub fn listing(sources: &[Source]) -> String {
    let dir = sources
        .first()
        .and_then(|s| s.path.parent())
        .unwrap_or(Path::new(""));
    sources
        .iter()
        .map(|s| {
            let name = s.path.strip_prefix(dir).unwrap_or(&s.path);
            format!("{}  {}\n", s.sha256, name.display())
        })
        .collect()
}

/// One hash for the whole scene: the SHA-256 of its [`listing`]. It changes when any file
/// the scene reads changes, or when the scene reads other files.
pub fn content_hash(sources: &[Source]) -> String {
    hex(&Sha256::digest(listing(sources).as_bytes()))
}

/// How the scene of a `recorded` listing differs from the one of `now`, one phrase per
/// file, in the listing's order; empty when they are the same. The scene files are
/// compared by content whatever their names, the other files by name.
pub fn differences(recorded: &str, now: &str) -> Vec<String> {
    let parse = |text: &str| -> Vec<(String, String)> {
        text.lines()
            .filter_map(|l| l.split_once("  "))
            .map(|(h, n)| (h.to_string(), n.to_string()))
            .collect()
    };
    let (then, now) = (parse(recorded), parse(now));
    if then.is_empty() {
        return vec!["the image records no scene files".to_string()];
    }
    let short = |h: &str| h.chars().take(12).collect::<String>();
    let mut out = Vec::new();
    match (then.first(), now.first()) {
        (Some((a, then)), Some((b, name))) if a != b => out.push(if then == name {
            format!(
                "the scene file {name} has changed (sha256 {} then, {} now)",
                short(a),
                short(b)
            )
        } else {
            format!(
                "the image was made from another scene file, {then} (sha256 {}), not {name} \
                 ({})",
                short(a),
                short(b)
            )
        }),
        _ => {}
    }
    let rest = |l: &[(String, String)]| l.iter().skip(1).cloned().collect::<Vec<_>>();
    let (then, now) = (rest(&then), rest(&now));
    for (hash, name) in &then {
        match now.iter().find(|(_, n)| n == name) {
            Some((h, _)) if h != hash => out.push(format!(
                "{name} has changed (sha256 {} then, {} now)",
                short(hash),
                short(h)
            )),
            Some(_) => {}
            None => out.push(format!("{name} is no longer read")),
        }
    }
    for (_, name) in now
        .iter()
        .filter(|(_, n)| !then.iter().any(|(_, m)| m == n))
    {
        out.push(format!("{name} was not read then"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sources(scene: &[u8], texture: &[u8]) -> Vec<Source> {
        vec![
            Source::new(Path::new("/s/scene.toml"), scene),
            Source::new(Path::new("/s/tex/a.png"), texture),
        ]
    }

    #[test]
    fn the_digest_is_sha256() {
        // The SHA-256 of "abc" (FIPS 180-2, appendix B.1).
        assert_eq!(
            Source::new(Path::new("x"), b"abc").sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn the_listing_names_files_relative_to_the_scene() {
        let l = listing(&sources(b"a", b"b"));
        let lines: Vec<&str> = l.lines().collect();
        assert!(lines[0].ends_with("  scene.toml"), "{l}");
        assert!(lines[1].ends_with("  tex/a.png"), "{l}");
        assert_eq!(lines[0].split_once("  ").unwrap().0.len(), 64);
    }

    #[test]
    fn differences_name_each_changed_file() {
        let base = listing(&sources(b"a", b"b"));
        assert!(differences(&base, &base).is_empty());
        assert_ne!(
            content_hash(&sources(b"a", b"b")),
            content_hash(&sources(b"a", b"c"))
        );
        let texture = differences(&base, &listing(&sources(b"a", b"c")));
        assert_eq!(texture.len(), 1, "{texture:?}");
        assert!(
            texture[0].starts_with("tex/a.png has changed"),
            "{texture:?}"
        );
        let scene = differences(&base, &listing(&sources(b"z", b"b")));
        assert!(
            scene[0].starts_with("the scene file scene.toml has changed"),
            "{scene:?}"
        );
        let other = [Source::new(Path::new("/s/other.toml"), b"z")];
        let renamed = differences(&base, &listing(&other));
        assert!(
            renamed[0].contains("another scene file, scene.toml"),
            "{renamed:?}"
        );
        let fewer = listing(&sources(b"a", b"b")[..1]);
        assert_eq!(differences(&base, &fewer), ["tex/a.png is no longer read"]);
        assert_eq!(differences(&fewer, &base), ["tex/a.png was not read then"]);
        assert_eq!(differences("", &base), ["the image records no scene files"]);
    }
}
