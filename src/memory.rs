//! The memory budget of a render: what a run will allocate, worked out before it allocates,
//! and the limit the process lives under (an address-space `ulimit -v`, a cgroup's
//! `memory.max`, or the machine's memory), so that a render too large is refused at once
//! with the sizes named, rather than aborted by the allocator after minutes of work.
//!
//! The figures are upper bounds of the heap as each stage holds it; `--stats-json` reports
//! the estimate beside the measured peak resident size, and a test keeps the two close.

use crate::bvh::{Bvh, Plan};
use crate::output::ImageFormat;
use crate::scene::Scene;
use std::fmt;

/// A byte count that prints in binary units (`3.0 GiB`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Bytes(pub u64);

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
        let mut v = self.0 as f64;
        let mut unit = 0;
        while v >= 1024.0 && unit + 1 < UNITS.len() {
            v /= 1024.0;
            unit += 1;
        }
        if unit == 0 {
            write!(f, "{} B", self.0)
        } else {
            write!(f, "{v:.1} {}", UNITS[unit])
        }
    }
}

/// Film: two fixed-point RGB sums per pixel (even and odd passes), `i128` a channel, and
/// where it estimates its error, each sum's luminance (an `f64`).
pub const fn film_bytes_per_pixel(estimating: bool) -> u64 {
    if estimating {
        112
    } else {
        96
    }
}
/// The pass being rendered, and the resolved image: one `f32` RGB each.
pub const PASS_BYTES_PER_PIXEL: u64 = 12;

/// Process memory that no estimate item holds: code, stacks, allocator slack.
const BASELINE: u64 = 64 << 20;
/// What each worker thread costs in address space: its stack and the allocator arena
/// that glibc reserves for it (64 MiB of address space, little of it resident).
const PER_THREAD_ADDRESS_SPACE: u64 = 66 << 20;

/// The parts of a render's peak memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// (what, bytes), in the order they are allocated.
    pub parts: Vec<(&'static str, u64)>,
    /// The most held at any one time.
    pub peak: u64,
}

impl Estimate {
    /// The peak of a headless render of `scene` written as `format`, with the hierarchy's
    /// `plan` once it is made: its exact sizes, where before it only the bound of the plan
    /// and the least of the finished hierarchy (nothing) are known. The scene's own data
    /// stays throughout; then the plan with the finished hierarchy; then that with the
    /// film, pass buffer and adaptive sampling's state while rendering (the plan freed);
    /// then the film with the resolved and encoded image while writing (the pass buffer and
    /// hierarchy freed by then).
    pub fn render(scene: &Scene, format: ImageFormat, plan: Option<&Plan>) -> Self {
        let s = &scene.settings;
        let pixels = s.width as u64 * s.height as u64;
        let encode = match format {
            // sRGB bytes, and the compressed stream the encoder builds before writing.
            ImageFormat::Png => 6,
            // The little-endian copy, and the encoder's planar copy of it.
            ImageFormat::Exr => 24,
            ImageFormat::Pfm => 0,
        };
        let film = pixels * film_bytes_per_pixel(s.error_estimate);
        let scene_data = scene_bytes(scene);
        let (plan, hierarchy) = match plan {
            Some(p) => (p.bytes(), p.finished_bytes()),
            None => (Bvh::plan_bytes_bound(scene.primitives.len()), 0),
        };
        let (pass, resolved) = (pixels * PASS_BYTES_PER_PIXEL, pixels * PASS_BYTES_PER_PIXEL);
        let adaptive = if s.adaptive {
            pixels * crate::adaptive::BYTES_PER_PIXEL
        } else {
            0
        };
        let encoder = pixels * encode;
        let stages = [
            plan + hierarchy,
            hierarchy + film + pass + adaptive,
            film + resolved + encoder,
        ];
        let peak = BASELINE + scene_data + stages.into_iter().max().unwrap_or(0);
        let parts = vec![
            ("scene", scene_data),
            ("hierarchy build", plan),
            ("hierarchy", hierarchy),
            ("film", film),
            ("pass buffer", pass),
            ("adaptive sampling", adaptive),
            ("resolved image", resolved),
            ("encoder", encoder),
        ];
        Self { parts, peak }
    }

    /// Checks the peak against `limit`, counting `threads` workers' address space when
    /// the limit is one of address space. The error names every part.
    pub fn check(&self, limit: &Limit, threads: usize) -> Result<(), String> {
        let threads_cost = if limit.address_space {
            threads as u64 * PER_THREAD_ADDRESS_SPACE
        } else {
            0
        };
        let need = self.peak + threads_cost;
        if need <= limit.bytes {
            return Ok(());
        }
        let parts: Vec<String> = self
            .parts
            .iter()
            .filter(|p| p.1 > 0)
            .map(|(k, v)| format!("{k} {}", Bytes(*v)))
            .collect();
        Err(format!(
            "this render needs about {} at its peak ({}{}), over {} of {}; lower the resolution or raise the limit",
            Bytes(need),
            parts.join(", "),
            if threads_cost > 0 {
                format!(", {threads} threads {}", Bytes(threads_cost))
            } else {
                String::new()
            },
            limit.source,
            Bytes(limit.bytes),
        ))
    }
}

/// Heap bytes of the scene's primitives, triangle attributes and textures.
pub fn scene_bytes(scene: &Scene) -> u64 {
    let size = |n: usize, each: usize| (n * each) as u64;
    size(
        scene.primitives.len(),
        std::mem::size_of::<crate::geometry::Primitive>(),
    ) + size(
        scene.attributes.len(),
        std::mem::size_of::<crate::geometry::TriangleAttributes>(),
    ) + scene.textures.iter().map(|t| t.heap_bytes()).sum::<u64>()
}

/// The memory the process may use, and where that figure comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limit {
    /// Bytes.
    pub bytes: u64,
    /// Whether it limits address space (`ulimit -v`) rather than resident memory.
    pub address_space: bool,
    /// What sets it, for messages ("the cgroup's memory.max").
    pub source: String,
}

impl Limit {
    /// The tightest of the limits this process can see: `--max-memory` (given as
    /// `explicit`), `ulimit -v` and `ulimit -d`, the cgroup's `memory.max`, and the
    /// machine's physical memory. `None` where none can be read.
    pub fn current(explicit: Option<u64>) -> Option<Self> {
        let mut found: Vec<Limit> = Vec::new();
        let mut add = |bytes: Option<u64>, address_space: bool, source: &str| {
            if let Some(bytes) = bytes {
                found.push(Limit {
                    bytes,
                    address_space,
                    source: source.to_string(),
                });
            }
        };
        add(explicit, false, "the --max-memory limit");
        let limits = std::fs::read_to_string("/proc/self/limits").unwrap_or_default();
        add(
            rlimit(&limits, "Max address space"),
            true,
            "the address-space limit (ulimit -v)",
        );
        add(
            rlimit(&limits, "Max data size"),
            true,
            "the data-size limit (ulimit -d)",
        );
        add(cgroup_limit(), false, "the cgroup's memory limit");
        add(physical_memory(), false, "the machine's memory");
        found.into_iter().min_by_key(|l| l.bytes)
    }
}

/// The soft limit of `name` in `/proc/self/limits`, where it is not unlimited.
fn rlimit(limits: &str, name: &str) -> Option<u64> {
    let line = limits.lines().find(|l| l.starts_with(name))?;
    line[name.len()..].split_whitespace().next()?.parse().ok()
}

/// cgroup v2's `memory.max`, or v1's `memory.limit_in_bytes`, of this process's group.
fn cgroup_limit() -> Option<u64> {
    [
        "/sys/fs/cgroup/memory.max",
        "/sys/fs/cgroup/memory/memory.limit_in_bytes",
    ]
    .iter()
    .filter_map(|p| std::fs::read_to_string(p).ok())
    .filter_map(|s| s.trim().parse::<u64>().ok())
    // v1 reports "no limit" as a number near 2^63.
    .find(|&b| b < 1 << 60)
}

fn physical_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The peak resident set size of this process so far (`VmHWM`), where Linux reports it.
pub fn peak_resident() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Parses a size such as `4G`, `512M`, `4.5GiB` or `1000000` (bytes).
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{s}` is not a size; write e.g. 4G, 512M or 1000000"))?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1u64,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        other => return Err(format!("`{s}`: unknown unit `{other}`; use K, M, G or T")),
    };
    let bytes = value * scale as f64;
    if !(bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("`{s}` is not a usable size"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_print_in_binary_units() {
        assert_eq!(Bytes(512).to_string(), "512 B");
        assert_eq!(Bytes(3 << 30).to_string(), "3.0 GiB");
        assert_eq!(Bytes(1536 << 20).to_string(), "1.5 GiB");
    }

    #[test]
    fn sizes_parse_with_units() {
        assert_eq!(parse_size("4G").unwrap(), 4 << 30);
        assert_eq!(
            parse_size("4.5GiB").unwrap(),
            (4.5 * (1u64 << 30) as f64) as u64
        );
        assert_eq!(parse_size("1000").unwrap(), 1000);
        assert!(parse_size("lots").is_err());
        assert!(parse_size("4Q").unwrap_err().contains("unknown unit"));
        assert!(parse_size("0").is_err());
    }

    #[test]
    fn rlimits_are_read_from_proc_text() {
        let text = "Limit                     Soft Limit           Hard Limit           Units\n\
                    Max data size             unlimited            unlimited            bytes\n\
                    Max address space         4500000000           unlimited            bytes\n";
        assert_eq!(rlimit(text, "Max address space"), Some(4_500_000_000));
        assert_eq!(rlimit(text, "Max data size"), None);
    }

    #[test]
    fn an_8192_square_png_needs_its_film_resolve_and_encoder() {
        let src = "[render]\nwidth = 8192\nheight = 8192\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n";
        let scene = crate::scene::parse(src, std::path::Path::new("s.toml")).unwrap();
        let e = Estimate::render(&scene, ImageFormat::Png, None);
        let px = 8192u64 * 8192;
        // Film 112 B (sums 96 B, their luminance 16 B), then max(pass 12 B, resolve 12 B +
        // PNG 6 B) per pixel: 130 B, 8.1 GiB.
        assert_eq!(e.peak, BASELINE + px * 130);
        // A film that makes no estimate keeps no luminance: 114 B.
        let whole = src.replace("height = 8192\n", "height = 8192\nerror_estimate = false\n");
        let whole = crate::scene::parse(&whole, std::path::Path::new("s.toml")).unwrap();
        let w = Estimate::render(&whole, ImageFormat::Png, None);
        assert_eq!(w.peak, BASELINE + px * 114);
        let limit = Limit {
            bytes: 4_500_000_000,
            address_space: true,
            source: "the address-space limit (ulimit -v)".into(),
        };
        let err = e.check(&limit, 2).unwrap_err();
        assert!(err.contains("film 7.0 GiB"), "{err}");
        assert!(
            err.contains("over the address-space limit (ulimit -v) of 4.2 GiB"),
            "{err}"
        );
        // 8.1 GiB and two threads' 132 MiB of address space fit in 9 GiB.
        let roomy = Limit {
            bytes: 9 << 30,
            ..limit
        };
        assert!(e.check(&roomy, 2).is_ok());
    }
}
