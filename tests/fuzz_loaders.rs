//! Random and mutated scene files, OBJ files and texture bytes: each loader ends in a
//! value or an error, never a panic, and quickly. A loader that panics fails the property;
//! one that loops or reads without bound fails its time check.

use penumbra::geometry::mesh::parse_obj;
use penumbra::texture::Texture;
use proptest::prelude::*;
use std::path::Path;
use std::time::{Duration, Instant};

/// Far above any of these inputs' parse time (microseconds), far below a hang.
const BOUND: Duration = Duration::from_secs(2);

const SCENE: &str = include_str!("../scenes/demo.toml");
const OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/1/1 4/2/1\nf -1 -2 -3\n";

/// An edit of `base`: bytes replaced, inserted or removed at a position, or a cut.
#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, Vec<u8>),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let bytes = prop::collection::vec(any::<u8>(), 1..8);
    // Bytes that matter to the grammars, so mutations reach past the first check.
    let tokens = prop::sample::select(vec![
        b"=".to_vec(),
        b"[".to_vec(),
        b"]".to_vec(),
        b"\n".to_vec(),
        b"-".to_vec(),
        b"1e39".to_vec(),
        b"nan".to_vec(),
        b"inf".to_vec(),
        b"\"".to_vec(),
        b"0".to_vec(),
        b"/".to_vec(),
        b"f ".to_vec(),
        b"v ".to_vec(),
        b"-99999999999".to_vec(),
        b"[[spheres]]\n".to_vec(),
        b"\xEF\xBB\xBF".to_vec(),
        b"\r\n".to_vec(),
    ]);
    let insert = prop_oneof![bytes.clone(), tokens];
    prop_oneof![
        (any::<usize>(), bytes).prop_map(|(i, b)| Edit::Replace(i, b)),
        (any::<usize>(), insert).prop_map(|(i, b)| Edit::Insert(i, b)),
        (any::<usize>(), 1..64usize).prop_map(|(i, n)| Edit::Remove(i, n)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

fn apply(base: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut v = base.to_vec();
    for e in edits {
        let at = |i: usize| if v.is_empty() { 0 } else { i % (v.len() + 1) };
        match e {
            Edit::Replace(i, b) => {
                let i = at(*i);
                let end = (i + b.len()).min(v.len());
                v.splice(i..end, b.iter().copied());
            }
            Edit::Insert(i, b) => {
                let i = at(*i);
                v.splice(i..i, b.iter().copied());
            }
            Edit::Remove(i, n) => {
                let i = at(*i);
                let end = (i + n).min(v.len());
                v.drain(i..end);
            }
            Edit::Truncate(i) => v.truncate(at(*i)),
        }
    }
    v
}

fn timed<T>(f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = f();
    assert!(start.elapsed() < BOUND, "took {:?}", start.elapsed());
    out
}

/// A small PNG and a PPM to mutate.
fn image_files() -> Vec<Vec<u8>> {
    let mut png = Vec::new();
    image::RgbImage::from_fn(5, 3, |x, y| image::Rgb([x as u8 * 40, y as u8 * 80, 7]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    vec![
        png,
        b"P6\n2 2\n255\n\x01\x02\x03\x04\x05\x06\x07\x08\x09\x0a\x0b\x0c".to_vec(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn mutated_scene_files_load_or_fail_cleanly(edits in prop::collection::vec(edit(), 1..6)) {
        let bytes = apply(SCENE.as_bytes(), &edits);
        let src = String::from_utf8_lossy(&bytes);
        // Paths resolve against a folder with no assets: texture and mesh lines fail, too.
        let result = timed(|| penumbra::scene::parse(&src, Path::new("fuzz/scene.toml")));
        if let Err(e) = result {
            prop_assert!(e.to_string().starts_with("fuzz/scene.toml"), "{e}");
        }
    }

    #[test]
    fn random_text_is_refused_cleanly(src in "\\PC{0,200}") {
        let _ = timed(|| penumbra::scene::parse(&src, Path::new("s.toml")));
        let _ = timed(|| parse_obj(&src));
    }

    #[test]
    fn mutated_obj_files_give_meshes_with_valid_indices(edits in prop::collection::vec(edit(), 1..6)) {
        let bytes = apply(OBJ.as_bytes(), &edits);
        if let Ok(mesh) = timed(|| parse_obj(&String::from_utf8_lossy(&bytes))) {
            for tri in &mesh.triangles {
                for c in tri {
                    prop_assert!((c.p as usize) < mesh.positions.len());
                    prop_assert!(c.t.is_none_or(|t| (t as usize) < mesh.uvs.len()));
                    prop_assert!(c.n.is_none_or(|n| (n as usize) < mesh.normals.len()));
                }
            }
            prop_assert!(mesh.positions.iter().all(|p| p.is_finite()));
        }
    }

    #[test]
    fn mutated_images_decode_or_fail_cleanly(
        which in 0..2usize,
        edits in prop::collection::vec(edit(), 1..4),
    ) {
        let bytes = apply(&image_files()[which], &edits);
        if let Ok(t) = timed(|| Texture::decode(bytes)) {
            prop_assert!(t.width() >= 1 && t.height() >= 1);
            prop_assert!(t.sample(penumbra::math::Point2::new(0.3, 0.7)).is_finite());
        }
    }
}
