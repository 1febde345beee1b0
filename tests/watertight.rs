//! Watertightness: from inside a closed, finely triangulated and rotated box no ray escapes,
//! neither through shared edges nor through shared vertices, at any resolution tested.

mod common;
use penumbra::bvh::Bvh;
use penumbra::geometry::{Primitive, Shape, Triangle};
use penumbra::math::{Dir3, Point3, Ray};
use penumbra::sampling::rng::{hash_with, unit_pair};
use penumbra::sampling::warp::Cone;

/// The box's surface as `6 * k * k * 2` triangles. Each vertex is computed from its integer
/// lattice position alone, so a vertex shared by several faces is bit-identical in all of
/// them, as it would be in an indexed mesh.
fn closed_box(k: i32, scale: f32, offset: Point3) -> Vec<[Point3; 3]> {
    let rot = glam::Mat3::from_euler(glam::EulerRot::XYZ, 0.3, 0.7, -0.2);
    let vertex = |l: [i32; 3]| {
        rot * (Point3::new(l[0] as f32, l[1] as f32, l[2] as f32) * (2.0 / k as f32) - 1.0) * scale
            + offset
    };
    let mut tris = Vec::new();
    for axis in 0..3 {
        for side in [0, k] {
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..k {
                for j in 0..k {
                    let corner = |di: i32, dj: i32| {
                        let mut l = [0; 3];
                        l[axis] = side;
                        l[b] = i + di;
                        l[c] = j + dj;
                        vertex(l)
                    };
                    let (p00, p10, p11, p01) =
                        (corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1));
                    tris.push([p00, p10, p11]);
                    tris.push([p00, p11, p01]);
                }
            }
        }
    }
    tris
}

fn scene_toml(
    tris: &[[Point3; 3]],
    eye: Point3,
    look_at: Point3,
    width: u32,
    height: u32,
) -> String {
    let mut s = format!(
        "[render]\nwidth = {width}\nheight = {height}\nsamples = 1\nbackground = [1, 1, 1]\n\
         [camera]\neye = [{}, {}, {}]\nlook_at = [{}, {}, {}]\nfov = 150\n\
         [materials.black]\ncolor = [0, 0, 0]\n",
        eye.x, eye.y, eye.z, look_at.x, look_at.y, look_at.z
    );
    for t in tris {
        let v = t.map(|p| format!("[{}, {}, {}]", p.x, p.y, p.z));
        s += &format!(
            "[[triangles]]\nvertices = [{}, {}, {}]\nmaterial = \"black\"\n",
            v[0], v[1], v[2]
        );
    }
    s
}

#[test]
fn camera_inside_a_closed_box_sees_no_background() {
    // Far out the box is scaled up with the offset so that f32 still resolves its lattice.
    for (scale, offset) in [
        (1.0, Point3::ZERO),
        (1.0, Point3::new(1e4, -3e3, 7e2)),
        (1e3, Point3::new(-2e7, 1e7, 3e7)),
    ] {
        let tris = closed_box(6, scale, offset);
        let eye = offset + Point3::new(0.1, 0.2, -0.3) * scale;
        for (w, h) in [(64, 64), (257, 131), (500, 400)] {
            let img = common::render(common::scene(&scene_toml(
                &tris,
                eye,
                eye + Point3::new(0.3, -0.2, -1.0) * scale,
                w,
                h,
            )));
            let leaks = img.iter().filter(|c| c.x != 0.0).count();
            assert_eq!(leaks, 0, "{w}x{h} at offset {offset}: {leaks} rays escaped");
        }
    }
}

#[test]
fn random_rays_from_inside_always_hit() {
    let tris = closed_box(9, 1.0, Point3::new(-2.5, 1e3, 0.25));
    let prims: Vec<Primitive> = tris
        .iter()
        .map(|v| Primitive::new(Shape::Triangle(Triangle { v: *v }), 0))
        .collect();
    let bvh = Bvh::build(&prims, [0.0; 2]);
    let sphere = Cone { one_minus_cos: 2.0 };
    // Rays aimed exactly at lattice vertices and edges are the hard cases: aim half of them
    // at vertices of the mesh.
    let targets: Vec<Point3> = tris
        .iter()
        .flat_map(|t| [t[0], 0.5 * (t[0] + t[1])])
        .collect();
    for i in 0..200_000u64 {
        let [a, b] = unit_pair(hash_with(5, i));
        let [c, d] = unit_pair(hash_with(6, i));
        let origin = Point3::new(-2.5, 1e3, 0.25) + 0.8 * (Point3::new(a, b, c) - 0.5);
        let dir: Dir3 = if i % 2 == 0 {
            sphere.sample((d, a).into())
        } else {
            (targets[(i / 2) as usize % targets.len()] - origin).normalize()
        };
        assert!(
            bvh.intersect(&Ray::new(origin, dir), f32::INFINITY, &[])
                .is_some(),
            "ray {i} escaped"
        );
        assert!(
            bvh.occluded(&Ray::new(origin, dir), f32::INFINITY),
            "shadow ray {i} escaped"
        );
    }
}
