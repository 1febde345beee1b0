//! Wavefront OBJ meshes: a small line-by-line reader that keeps positions, texture
//! coordinates and normals indexed (a vertex shared by several faces is one value, so its
//! triangles meet bit-identically), fan-triangulates polygons, and reports every problem as
//! `file:line: what`.
//!
//! Why not tobj: it reports no line numbers, and an error that names the line is what a user
//! with a broken export needs. Materials come from the scene file, so `mtllib` and
//! `usemtl` are ignored (a missing `.mtl` file does not stop a load), as are groups,
//! smoothing groups, lines and points.
//!
//! Scene block:
//! ```toml
//! [[meshes]]
//! file = "assets/icosphere.obj"
//! scale = 1.0                 # uniform, > 0
//! rotate = [0.0, 30.0, 0.0]   # degrees about x, then y, then z
//! translate = [0.0, 1.0, 0.0]
//! material = "clay"
//! velocity = [0.0, 0.0, 0.0]  # optional, for motion blur
//! ```

use crate::math::{Dir3, Point2, Point3};
use crate::scene::Source;
use std::path::Path;

/// One corner of a face: indices into the mesh's position, uv and normal lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Corner {
    /// Position index.
    pub p: u32,
    /// Texture coordinate index.
    pub t: Option<u32>,
    /// Normal index.
    pub n: Option<u32>,
}

/// An indexed triangle mesh as read from an OBJ file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObjMesh {
    /// Vertex positions.
    pub positions: Vec<Point3>,
    /// Texture coordinates (u, v), (0, 0) at the image's bottom left.
    pub uvs: Vec<Point2>,
    /// Vertex normals (not necessarily unit length in the file; normalised here).
    pub normals: Vec<Dir3>,
    /// Triangles, counter-clockwise from the front.
    pub triangles: Vec<[Corner; 3]>,
}

/// The largest OBJ file read: about 20 million triangles of typical text. Larger files are
/// refused before they are read.
pub const MAX_OBJ_BYTES: u64 = 1 << 30;

/// Reads the OBJ file at `path`, with the record of the bytes read; errors read
/// `path:line: message`.
pub fn load_obj(path: &Path) -> Result<(ObjMesh, Source), String> {
    let bytes = crate::files::read_bounded(path, MAX_OBJ_BYTES, "mesh")
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    let mesh =
        parse_obj(&text).map_err(|(line, msg)| format!("{}:{line}: {msg}", path.display()))?;
    Ok((mesh, Source::new(path, &bytes)))
}

/// Parses OBJ source; an error carries its 1-based line number.
pub fn parse_obj(src: &str) -> Result<ObjMesh, (usize, String)> {
    let src = src.strip_prefix('\u{feff}').unwrap_or(src);
    let mut mesh = ObjMesh::default();
    let mut ignored_elements = 0usize;
    for (i, raw) in src.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        let fail = |msg: String| (line_no, msg);
        match keyword {
            "v" => mesh
                .positions
                .push(numbers::<3>(&mut words, "vertex").map_err(fail)?.into()),
            "vt" => {
                let [u, v] = numbers::<2>(&mut words, "texture coordinate").map_err(fail)?;
                if u.abs().max(v.abs()) > crate::texture::MAX_UV {
                    return Err(fail(format!(
                        "texture coordinate ({u}, {v}) is beyond ±{:e}, where no texel can be told apart",
                        crate::texture::MAX_UV
                    )));
                }
                mesh.uvs.push(Point2::new(u, v));
            }
            "vn" => {
                let n = Dir3::from(numbers::<3>(&mut words, "normal").map_err(fail)?);
                mesh.normals.push(n.normalize_or_zero());
            }
            "f" => {
                let corners = words
                    .map(|w| corner(w, &mesh))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(fail)?;
                if corners.len() < 3 {
                    return Err(fail(format!(
                        "a face needs at least 3 vertices, this one has {}",
                        corners.len()
                    )));
                }
                for k in 1..corners.len() - 1 {
                    mesh.triangles
                        .push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            "l" | "p" => ignored_elements += 1,
            _ => {}
        }
    }
    if mesh.triangles.is_empty() {
        let what = if ignored_elements > 0 {
            " (only lines or points)"
        } else {
            ""
        };
        return Err((
            src.lines().count().max(1),
            format!("the file has no faces{what}"),
        ));
    }
    Ok(mesh)
}

/// The next `N` numbers on the line, which must be finite (`nan`, `inf`, `1.#IND` refused).
fn numbers<const N: usize>(
    words: &mut std::str::SplitWhitespace,
    what: &str,
) -> Result<[f32; N], String> {
    let mut out = [0.0f32; N];
    for (k, slot) in out.iter_mut().enumerate() {
        let w = words
            .next()
            .ok_or_else(|| format!("{what} needs {N} numbers, found {k}"))?;
        let v: f64 = w
            .parse()
            .map_err(|_| format!("{what} coordinate `{w}` is not a number"))?;
        let v32 = v as f32;
        if !v32.is_finite() {
            return Err(format!(
                "{what} coordinate `{w}` is not a finite number in f32 range"
            ));
        }
        *slot = v32;
    }
    Ok(out)
}

/// One `p`, `p/t`, `p//n` or `p/t/n` face corner; negative indices count back from the last
/// element read so far, and 0 is not an index in OBJ.
fn corner(word: &str, mesh: &ObjMesh) -> Result<Corner, String> {
    let mut parts = word.split('/');
    let index = |part: Option<&str>, len: usize, what: &str| -> Result<Option<u32>, String> {
        let Some(s) = part.filter(|s| !s.is_empty()) else {
            return Ok(None);
        };
        let i: i64 = s.parse().map_err(|e: std::num::ParseIntError| {
            use std::num::IntErrorKind::{NegOverflow, PosOverflow};
            if matches!(e.kind(), PosOverflow | NegOverflow) {
                format!("face index `{s}` in `{word}` is too large for any mesh")
            } else {
                format!("face index `{s}` in `{word}` is not an integer")
            }
        })?;
        let resolved = match i {
            0 => return Err(format!("face index 0 in `{word}`: OBJ indices start at 1")),
            i if i > 0 => i - 1,
            i => len as i64 + i,
        };
        if resolved < 0 || resolved >= len as i64 {
            return Err(format!("face index {i} in `{word}` refers to {what} that does not exist ({len} defined so far)"));
        }
        Ok(Some(resolved as u32))
    };
    let p = index(parts.next(), mesh.positions.len(), "a vertex")?
        .ok_or_else(|| format!("face corner `{word}` has no vertex index"))?;
    let t = index(parts.next(), mesh.uvs.len(), "a texture coordinate")?;
    let n = index(parts.next(), mesh.normals.len(), "a normal")?;
    Ok(Corner { p, t, n })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quads_negative_indices_and_attributes() {
        let m = parse_obj(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 2\nf -4/1/1 -3/1/1 -2/1/1 -1/1/1\n",
        )
        .unwrap();
        assert_eq!(m.triangles.len(), 2);
        assert_eq!(m.triangles[1][2].p, 3);
        assert_eq!(m.normals[0], Dir3::Z, "normals are normalised");
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(parse_obj("v 0 0 0\nv nan 0 0\n").unwrap_err().0, 2);
        let message = |src: &str| parse_obj(src).unwrap_err().1;
        assert!(message("v 0 0 0\nv 1 0 0\nf 1 2\n").contains("at least 3"));
        assert!(message("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").contains("start at 1"));
        assert!(message("f -4 -3 -2").contains("does not exist"));
        assert!(message("v 0 0 0\nl 1 1\n").contains("only lines"));
        assert!(message("v 1e39 0 0\n").contains("finite"));
    }

    /// The fixtures under `tests/data/obj`, one per failure class seen in OBJ files written
    /// by other tools: each loads into the stated number of triangles or is refused with
    /// an error naming its file and line.
    #[test]
    fn every_fixture_loads_or_is_refused_at_its_line() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/obj");
        let load = |name: &str| load_obj(&dir.join(name)).map(|(m, _)| m);
        let loads = [
            ("box_quads.obj", 12), // six quads, relative indices, a face commented out
            ("bom_crlf.obj", 2),   // a byte order mark, CRLF, tabs and runs of spaces
            ("far_quads.obj", 4),  // near (14678, 9605)
            ("polygon.obj", 7),    // a hexagon and a pentagon, fan-triangulated
        ];
        for (name, triangles) in loads {
            let mesh = load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(mesh.triangles.len(), triangles, "{name}");
        }
        let refusals = [
            ("nan_vertex.obj", 3, "not a finite number"),
            ("inf_vertex.obj", 4, "not a finite number"),
            ("huge_vertex.obj", 8, "not a finite number in f32 range"),
            ("one_corner.obj", 4, "has 1"),
            ("two_corners.obj", 4, "has 2"),
            ("index_zero.obj", 4, "start at 1"),
            ("index_past_end.obj", 4, "does not exist (3 defined so far)"),
            (
                "negative_no_vertices.obj",
                2,
                "does not exist (0 defined so far)",
            ),
            ("index_too_large.obj", 4, "too large for any mesh"),
            ("lines_only.obj", 5, "no faces (only lines or points)"),
        ];
        for (name, line, why) in refusals {
            let e = load(name).unwrap_err();
            assert!(e.contains(&format!("{name}:{line}: ")), "{name}: {e}");
            assert!(e.contains(why), "{name}: {e}");
        }
        let e = load("missing.obj").unwrap_err();
        assert!(e.contains("missing.obj: cannot open the mesh"), "{e}");
    }
}
