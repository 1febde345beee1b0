//! Film files (`.pfilm`): the exact sums of one part of a render split by pass ranges, with
//! what it takes to check that parts belong together, and their merge.
//!
//! Every sample depends only on (seed, pixel, pass, dimension), and the film's sums are
//! integers ([`crate::film::Fixed`]), so parts rendered anywhere and merged hold the same
//! sums, bit for bit, as one render of all their passes: the same image, the same error
//! estimate. (Not so with adaptive sampling, which plans each part from its own passes:
//! the merge is as unbiased, but not the one-machine image; see [`crate::adaptive`].)
//!
//! The format, version 1 (integers little-endian):
//!
//! ```text
//! penumbra-film 1\n                 the magic line
//! {"penumbra": "0.1.0", ...}\n      the header: one line of JSON, a [`Header`]
//! sums                              the even passes' sums, then the odd passes', each
//!                                   width x height pixels, row-major from the top, of
//!                                   three i128 (R, G, B) in units of 2^-40
//! SHA-256                           32 bytes: the digest of everything before it
//! ```
//!
//! A truncated, damaged or edited file fails the length or digest check; a header edited
//! and re-digested still has to agree with itself (its ranges with its pass counts) and
//! with the other parts (scene hash, size, settings, version) to be merged.

use crate::files::write_output;
use crate::film::{Film, Fixed};
use crate::output::Provenance;
use crate::scene::RenderSettings;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Write};
use std::ops::Range;
use std::path::Path;

/// The first line of every film file.
const MAGIC: &[u8] = b"penumbra-film 1\n";
/// The longest header read (it holds the scene's file listing and settings).
const MAX_HEADER_BYTES: u64 = 16 << 20;
/// The largest film file read: the sums of the largest image, 2^26 pixels, are 6 GiB.
const MAX_FILE_BYTES: u64 = 1 << 40;
/// Bytes of one pixel's sums in one half.
const PIXEL_BYTES: u64 = 3 * 16;

/// What a film file says about its sums.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// The penumbra version that rendered it: others may sample differently.
    pub penumbra: String,
    /// The render it is a part of.
    #[serde(flatten)]
    pub provenance: Provenance,
    /// The pass ranges it holds, `[start, end)` in the render's pattern, sorted and
    /// disjoint.
    pub passes: Vec<[u32; 2]>,
    /// Rays traced for it.
    pub rays: u64,
    /// Samples dropped as NaN or infinite.
    pub invalid_samples: u64,
    /// Seconds of rendering it took (summed over the parts of a merge).
    pub seconds: f64,
}

impl Header {
    /// The header of a film of `range`, rendered as `provenance` says.
    pub fn new(provenance: Provenance, range: Range<u32>) -> Self {
        Self {
            penumbra: env!("CARGO_PKG_VERSION").to_string(),
            provenance,
            passes: vec![[range.start, range.end]],
            rays: 0,
            invalid_samples: 0,
            seconds: 0.0,
        }
    }

    /// Passes held.
    pub fn pass_count(&self) -> u32 {
        self.passes.iter().map(|[a, b]| b - a).sum()
    }

    /// The even and odd passes among them.
    fn half_passes(&self) -> [u32; 2] {
        let evens = |[a, b]: [u32; 2]| b.div_ceil(2) - a.div_ceil(2);
        let even: u32 = self.passes.iter().map(|r| evens(*r)).sum();
        [even, self.pass_count() - even]
    }

    /// "passes 0..16, 24..32 of 32 (missing 16..24)", or "all 32 passes".
    pub fn holds(&self) -> String {
        let target = self.provenance.settings.samples;
        let missing = gaps(&self.passes, target);
        if missing.is_empty() {
            return format!("all {target} passes");
        }
        format!(
            "passes {} of {target} (missing {})",
            ranges_text(&self.passes),
            ranges_text(&missing)
        )
    }

    /// Checks what a header read from a file must say of itself.
    fn check(&self) -> Result<(), String> {
        let p = &self.provenance;
        RenderSettings::check_size(p.width, p.height)?;
        let target = p.settings.samples;
        for w in self.passes.windows(2) {
            if w[0][1] > w[1][0] {
                return Err("its pass ranges are not sorted and disjoint".into());
            }
        }
        match self.passes.iter().find(|[a, b]| a >= b || *b > target) {
            Some([a, b]) => Err(format!(
                "pass range {a}..{b} is empty or outside the target's 0..{target}"
            )),
            None if self.passes.is_empty() => Err("it holds no passes".into()),
            None => Ok(()),
        }
    }

    /// Why a film of `self` cannot be merged with one of `other`, if it cannot.
    fn mismatch(&self, other: &Header) -> Option<String> {
        let (a, b) = (&self.provenance, &other.provenance);
        let (sa, sb) = (&a.settings, &b.settings);
        if self.penumbra != other.penumbra {
            return Some(format!(
                "it was rendered by penumbra {}, the first part by {}",
                self.penumbra, other.penumbra
            ));
        }
        if a.scene_hash != b.scene_hash {
            let how = crate::scene::source::differences(&b.sources, &a.sources);
            return Some(format!(
                "it is of another scene ({}: {})",
                a.scene,
                how.join("; ")
            ));
        }
        let differs = |what: &str, x: String, y: String| {
            (x != y).then(|| format!("its {what} is {x}, the first part's {y}"))
        };
        differs(
            "size",
            format!("{}x{}", a.width, a.height),
            format!("{}x{}", b.width, b.height),
        )
        .or_else(|| differs("sampler", sa.sampler.clone(), sb.sampler.clone()))
        .or_else(|| differs("seed", sa.seed.to_string(), sb.seed.to_string()))
        .or_else(|| differs("target", sa.samples.to_string(), sb.samples.to_string()))
        .or_else(|| {
            (sa != sb).then(|| {
                format!(
                    "its settings differ from the first part's ({})",
                    sa.differences(sb).join(", ")
                )
            })
        })
    }
}

/// The ranges of `0..target` that `held` (sorted, disjoint) leaves out.
fn gaps(held: &[[u32; 2]], target: u32) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    let mut at = 0;
    for &[a, b] in held {
        if a > at {
            out.push([at, a]);
        }
        at = at.max(b);
    }
    if at < target {
        out.push([at, target]);
    }
    out
}

fn ranges_text(ranges: &[[u32; 2]]) -> String {
    let parts: Vec<String> = ranges.iter().map(|[a, b]| format!("{a}..{b}")).collect();
    parts.join(", ")
}

/// Writes `film` with `header` to `path`, atomically.
pub fn write(path: &Path, header: &Header, film: &Film) -> Result<(), String> {
    write_output(path, |w| {
        let mut w = Digesting {
            inner: w,
            digest: Sha256::new(),
        };
        w.write_all(MAGIC)?;
        serde_json::to_writer(&mut w, header)?;
        w.write_all(b"\n")?;
        for half in film.sums() {
            for s in half {
                for c in s.0 {
                    w.write_all(&c.to_le_bytes())?;
                }
            }
        }
        let digest = w.digest.finalize();
        w.inner.write_all(&digest)
    })
    .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Reads the film file at `path`, checking its length, digest and header; errors name
/// the file.
pub fn read(path: &Path) -> Result<(Header, Film), String> {
    read_checked(path).map_err(|e| format!("{}: {e}", path.display()))
}

fn read_checked(path: &Path) -> Result<(Header, Film), String> {
    let (file, len) = crate::files::open_bounded(path, MAX_FILE_BYTES, "film file")?;
    let mut r = Digesting {
        inner: BufReader::new(file),
        digest: Sha256::new(),
    };
    let mut magic = [0u8; MAGIC.len()];
    r.read_exact(&mut magic)
        .ok()
        .filter(|_| magic == MAGIC)
        .ok_or("not a penumbra film file (no `penumbra-film 1` line)")?;
    let mut line = Vec::new();
    (&mut r)
        .take(MAX_HEADER_BYTES)
        .read_until(b'\n', &mut line)
        .map_err(|e| format!("cannot read: {e}"))?;
    if line.last() != Some(&b'\n') {
        return Err("truncated or overlong header".into());
    }
    let header: Header = serde_json::from_slice(&line).map_err(|e| format!("bad header: {e}"))?;
    header.check().map_err(|e| format!("bad header: {e}"))?;
    let p = &header.provenance;
    let pixels = p.width as u64 * p.height as u64;
    let expected = (MAGIC.len() + line.len()) as u64 + 2 * pixels * PIXEL_BYTES + 32;
    if len != expected {
        return Err(format!(
            "{} ({len} bytes; a film of {} x {} is {expected})",
            if len < expected {
                "truncated"
            } else {
                "has bytes past its end"
            },
            p.width,
            p.height
        ));
    }
    let read_half = |r: &mut Digesting<BufReader<io::Take<File>>>| -> Result<Vec<Fixed>, String> {
        let mut sums = Vec::new();
        sums.try_reserve_exact(pixels as usize)
            .map_err(|_| format!("cannot allocate a film of {} x {}", p.width, p.height))?;
        let mut buf = [0u8; PIXEL_BYTES as usize];
        for _ in 0..pixels {
            r.read_exact(&mut buf)
                .map_err(|e| format!("cannot read: {e}"))?;
            let c = |i: usize| i128::from_le_bytes(buf[16 * i..16 * i + 16].try_into().unwrap());
            sums.push(Fixed([c(0), c(1), c(2)]));
        }
        Ok(sums)
    };
    let sums = [read_half(&mut r)?, read_half(&mut r)?];
    let digest = r.digest.finalize();
    let mut recorded = [0u8; 32];
    r.inner
        .read_exact(&mut recorded)
        .map_err(|e| format!("cannot read: {e}"))?;
    if digest[..] != recorded {
        return Err("damaged or edited: its SHA-256 does not match its contents".into());
    }
    let next = header.passes.last().map_or(0, |r| r[1]);
    let film = Film::from_sums((p.width, p.height), sums, header.half_passes(), next)?
        .estimating(p.settings.error_estimate)?;
    Ok((header, film))
}

/// A merge of film files.
#[derive(Debug)]
pub struct Merged {
    /// The parts' header, its ranges, rays and seconds those of all of them.
    pub header: Header,
    /// The sum of their films.
    pub film: Film,
}

/// Reads and sums the film files at `paths`, refusing parts of another render and
/// overlapping parts; parts may leave gaps ([`Header::holds`] names them).
pub fn merge<P: AsRef<Path>>(paths: &[P]) -> Result<Merged, String> {
    let mut merged: Option<Merged> = None;
    let mut owners: Vec<([u32; 2], &Path)> = Vec::new();
    for path in paths.iter().map(AsRef::as_ref) {
        let (header, film) = read(path)?;
        for &range in &header.passes {
            if let Some((r, other)) = owners.iter().find(|(r, _)| overlaps(*r, range)) {
                return Err(format!(
                    "{} (passes {}) and {} (passes {}) overlap: each pass may be merged once",
                    other.display(),
                    ranges_text(&[*r]),
                    path.display(),
                    ranges_text(&[range])
                ));
            }
            owners.push((range, path));
        }
        match &mut merged {
            None => merged = Some(Merged { header, film }),
            Some(m) => {
                if let Some(why) = header.mismatch(&m.header) {
                    return Err(format!("{}: cannot be merged: {why}", path.display()));
                }
                m.film.absorb(&film)?;
                m.header.passes.extend(&header.passes);
                m.header.rays += header.rays;
                m.header.invalid_samples += header.invalid_samples;
                m.header.seconds += header.seconds;
            }
        }
    }
    let mut m = merged.ok_or("no film files to merge")?;
    m.header.passes = coalesced(std::mem::take(&mut m.header.passes));
    Ok(m)
}

fn overlaps(a: [u32; 2], b: [u32; 2]) -> bool {
    a[0] < b[1] && b[0] < a[1]
}

/// Sorted disjoint ranges, touching ones joined.
fn coalesced(mut ranges: Vec<[u32; 2]>) -> Vec<[u32; 2]> {
    ranges.sort_unstable();
    let mut out: Vec<[u32; 2]> = Vec::new();
    for r in ranges {
        match out.last_mut() {
            Some(last) if last[1] >= r[0] => last[1] = last[1].max(r[1]),
            _ => out.push(r),
        }
    }
    out
}

/// The `k`-th (0-based) of `n` shares of `target` passes, as even as they come: shares of
/// 10 passes in 3 are 0..3, 3..6, 6..10.
pub fn share(k: u32, n: u32, target: u32) -> Range<u32> {
    let at = |i: u32| (i as u64 * target as u64 / n.max(1) as u64) as u32;
    at(k)..at(k + 1)
}

/// A reader or writer that digests what passes through it.
struct Digesting<T> {
    inner: T,
    digest: Sha256,
}

impl<T: Read> Read for Digesting<T> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.digest.update(&buf[..n]);
        Ok(n)
    }
}

impl<T: BufRead> BufRead for Digesting<T> {
    fn fill_buf(&mut self) -> io::Result<&[u8]> {
        self.inner.fill_buf()
    }

    fn consume(&mut self, amt: usize) {
        if let Ok(buf) = self.inner.fill_buf() {
            self.digest.update(&buf[..amt]);
        }
        self.inner.consume(amt);
    }
}

impl<T: Write> Write for Digesting<T> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.digest.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_cover_the_target_without_overlap() {
        for (n, target) in [(1, 7), (3, 10), (7, 64), (4, 4), (5, 1000)] {
            let shares: Vec<Range<u32>> = (0..n).map(|k| share(k, n, target)).collect();
            assert_eq!(shares[0].start, 0);
            assert_eq!(shares.last().unwrap().end, target);
            assert!(shares.windows(2).all(|w| w[0].end == w[1].start));
            assert!(shares.iter().all(|s| !s.is_empty()));
        }
        assert_eq!(
            (0..3).map(|k| share(k, 3, 10)).collect::<Vec<_>>(),
            [0..3, 3..6, 6..10]
        );
    }

    #[test]
    fn halves_and_gaps_follow_the_ranges() {
        let mut h = Header::new(test_provenance(32), 5..9);
        assert_eq!(h.half_passes(), [2, 2], "6 and 8 even, 5 and 7 odd");
        h.passes = vec![[0, 16], [24, 32]];
        assert_eq!(h.half_passes(), [12, 12]);
        assert_eq!(h.holds(), "passes 0..16, 24..32 of 32 (missing 16..24)");
        h.passes = vec![[0, 32]];
        assert_eq!(h.holds(), "all 32 passes");
        assert_eq!(
            coalesced(vec![[8, 16], [0, 8], [20, 24]]),
            [[0, 16], [20, 24]]
        );
        h.passes = vec![[4, 2]];
        assert!(h.check().is_err());
        h.passes = vec![[0, 40]];
        assert!(h
            .check()
            .unwrap_err()
            .contains("outside the target's 0..32"));
    }

    fn test_provenance(samples: u32) -> Provenance {
        let src =
            "[render]\nwidth = 4\nheight = 2\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n";
        let scene = crate::scene::parse(src, Path::new("s.toml")).unwrap();
        let mut settings = crate::settings::Settings::from_scene(&scene);
        settings.samples = samples;
        Provenance::of(&scene, Path::new("s.toml"), &settings)
    }
}
