use std::collections::HashMap;

use super::trace::Sheared;
use super::*;
use crate::accel::NoStats;
use crate::reference::Reference;

/// Distance from a centre off the sample grid: a sphere whose surface meets no sample.
fn sphere(dims: [usize; 3]) -> Arc<Volume<f32>> {
    let c = Vec3::new(6.3, 5.7, 5.1);
    Arc::new(
        Volume::<f32>::from_fn(dims, |i, j, k| {
            (Vec3::new(i as f32, j as f32, k as f32) - c).length()
        })
        .unwrap(),
    )
}

fn bits(v: Vec3) -> [u32; 3] {
    v.to_array().map(f32::to_bits)
}

fn prepared(v: Arc<Volume<f32>>, builder: MeshBuilder, iso: f32) -> MeshBvh<f32> {
    let mut m = MeshBvh::new(
        v,
        MeshParams {
            builder,
            ..MeshParams::default()
        },
    )
    .unwrap();
    m.prepare(&Query::single(iso)).unwrap();
    m
}

#[test]
fn the_mesh_is_closed_every_edge_in_two_triangles() {
    let v = sphere([14, 13, 12]);
    let mesh = extract(&v, &Query::single(4.2));
    assert!(mesh.len() > 100, "{} triangles", mesh.len());
    let mut edges: HashMap<([u32; 3], [u32; 3]), u32> = HashMap::new();
    for t in &mesh.triangles {
        for e in 0..3 {
            let (a, b) = (bits(t[e]), bits(t[(e + 1) % 3]));
            *edges
                .entry(if a < b { (a, b) } else { (b, a) })
                .or_default() += 1;
        }
    }
    let open: Vec<_> = edges.iter().filter(|(_, &n)| n != 2).collect();
    assert!(open.is_empty(), "{} edges not in two triangles", open.len());
}

#[test]
fn vertices_lie_in_their_cell_and_triangles_face_increasing_values() {
    let v = sphere([14, 13, 12]);
    let mesh = extract(&v, &Query::single(4.2));
    let mut facing = 0;
    for ((t, &cell), &iso) in mesh.triangles.iter().zip(&mesh.cells).zip(&mesh.isos) {
        assert_eq!(iso, 0);
        let lo = Vec3::from(cell.map(|c| c as f32));
        for p in t {
            assert!(
                p.cmpge(lo).all() && p.cmple(lo + 1.0).all(),
                "{p} outside {cell:?}"
            );
        }
        let n = (t[1] - t[0]).cross(t[2] - t[0]);
        let centre = (t[0] + t[1] + t[2]) / 3.0;
        if n.dot(volume_normal_at(&v, cell, centre)) > 0.0 {
            facing += 1;
        }
    }
    assert_eq!(facing, mesh.len());
}

#[test]
fn every_iso_value_of_a_query_is_extracted_with_its_index() {
    let v = sphere([14, 13, 12]);
    let q = Query::new(&[3.1, 4.2]).unwrap();
    let mesh = extract(&v, &q);
    let one = extract(&v, &Query::single(3.1)).len();
    let two = extract(&v, &Query::single(4.2)).len();
    assert_eq!(mesh.len(), one + two);
    assert_eq!(mesh.isos.iter().filter(|&&i| i == 1).count(), two);
}

/// On a linear field the tetrahedra's interpolant is the trilinear field: the mesh is the
/// surface itself, and hits agree with `reference` to rounding.
#[test]
fn a_linear_field_gives_reference_hits_to_rounding() {
    let v = Arc::new(
        Volume::<f32>::from_fn([9, 8, 7], |i, j, k| {
            i as f32 + 0.5 * j as f32 + 0.25 * k as f32
        })
        .unwrap(),
    );
    let q = Query::single(5.3);
    let mut r = Reference::new(v.clone());
    r.prepare(&q).unwrap();
    for builder in [MeshBuilder::Ploc, MeshBuilder::Cwbvh] {
        let m = prepared(v.clone(), builder, 5.3);
        let mut hits = 0;
        for n in 0..200 {
            let a = n as f32 * 0.37;
            let o = Vec3::new(-3.0, 3.5 + 2.0 * a.sin(), 3.0 + 2.0 * a.cos());
            let d = Vec3::new(1.0, 0.1 * (a * 1.3).sin(), 0.1 * (a * 0.7).cos());
            let ray = Ray::infinite(o, d);
            let want = r.intersect(&ray, &mut NoStats);
            let got = m.intersect(&ray, &mut NoStats);
            match (got.hit(), want.hit()) {
                (Some(g), Some(w)) => {
                    hits += 1;
                    assert!(
                        (g.t - w.t).abs() < 1e-4,
                        "{builder:?} ray {n}: {g:?} vs {w:?}"
                    );
                    assert!(g.normal.dot(w.normal) > 0.9999, "{g:?} vs {w:?}");
                }
                (None, None) => {}
                (g, w) => panic!("{builder:?} ray {n}: {g:?} vs {w:?}"),
            }
            assert_eq!(
                m.occluded(&ray, &mut NoStats) == Visibility::Occluded,
                want.hit().is_some()
            );
        }
        assert!(hits > 150, "{hits}");
    }
}

#[test]
fn sphere_hits_are_near_reference() {
    let v = sphere([14, 13, 12]);
    let q = Query::single(4.2);
    let mut r = Reference::new(v.clone());
    r.prepare(&q).unwrap();
    let m = prepared(v, MeshBuilder::Ploc, 4.2);
    let (mut agree, mut n, mut close, mut hits) = (0, 0, 0, 0);
    for a in 0..40 {
        for b in 0..40 {
            let o = Vec3::new(-5.0, 0.3 + a as f32 * 0.3, 0.2 + b as f32 * 0.29);
            let ray = Ray::infinite(o, Vec3::new(1.0, 0.02, -0.01));
            let (g, w) = (
                m.intersect(&ray, &mut NoStats),
                r.intersect(&ray, &mut NoStats),
            );
            n += 1;
            match (g.hit(), w.hit()) {
                (Some(g), Some(w)) => {
                    // Grazing rays on a sphere of radius 4 voxels see the flat triangles
                    // furthest from the curved surface.
                    assert!((g.t - w.t).abs() < 0.5, "{g:?} vs {w:?}");
                    close += ((g.t - w.t).abs() < 0.05) as u32;
                    hits += 1;
                    agree += 1;
                }
                (None, None) => agree += 1,
                _ => {}
            }
        }
    }
    // Only grazing rays at the silhouette may disagree.
    assert!(agree * 100 >= n * 98, "{agree} of {n}");
    assert!(
        close * 100 >= hits * 95,
        "{close} of {hits} within 0.05 voxel"
    );
}

/// A ray through the shared edge or the shared vertex of triangles meets one of them.
#[test]
fn the_triangle_test_is_watertight_on_shared_edges_and_vertices() {
    // A fan of six triangles around the origin in the plane z = 0.3.
    let c = Vec3::new(0.1, 0.2, 0.3);
    let ring: Vec<Vec3> = (0..6)
        .map(|n| {
            let a = n as f32 * std::f32::consts::TAU / 6.0 + 0.1;
            c + Vec3::new(a.cos(), a.sin(), 0.0)
        })
        .collect();
    let fan: Vec<[Vec3; 3]> = (0..6).map(|n| [c, ring[n], ring[(n + 1) % 6]]).collect();
    let dirs = [
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.3, -0.2, 1.0),
        Vec3::new(-0.7, 0.1, -0.4),
        Vec3::new(1e-3, 1e-4, -1.0),
    ];
    for d in dirs {
        // Through the shared vertex, and through points on each shared edge.
        let mut targets = vec![c];
        for r in &ring {
            for s in [0.1f32, 0.37, 0.5, 0.9] {
                targets.push(c + (*r - c) * s);
            }
        }
        for p in targets {
            let ray = Ray::infinite(p - d * 3.0, d);
            let s = Sheared::new(&ray);
            let hits: Vec<f32> = fan.iter().filter_map(|t| s.hit(t)).collect();
            assert!(!hits.is_empty(), "ray {d} through {p} slips through");
            for t in hits {
                assert!((t - 3.0).abs() < 1e-4, "{t}");
            }
        }
    }
    // Missing: beside the fan, and outside the ray's range.
    let ray = Ray::infinite(Vec3::new(5.0, 5.0, -1.0), Vec3::Z);
    assert!(fan.iter().all(|t| Sheared::new(&ray).hit(t).is_none()));
    let ray = Ray::new(c - Vec3::Z, Vec3::Z, 0.0, 0.5);
    assert!(fan.iter().all(|t| Sheared::new(&ray).hit(t).is_none()));
}

#[test]
fn an_empty_surface_misses_and_reports_nothing() {
    let v = sphere([10, 9, 8]);
    for builder in [MeshBuilder::Ploc, MeshBuilder::Cwbvh] {
        let m = prepared(v.clone(), builder, 100.0);
        assert_eq!(m.report().triangles, 0);
        let ray = Ray::infinite(Vec3::new(-1.0, 4.0, 4.0), Vec3::X);
        assert_eq!(m.intersect(&ray, &mut NoStats), Outcome::Miss);
        assert_eq!(m.occluded(&ray, &mut NoStats), Visibility::Clear);
    }
}

#[test]
fn prepare_reports_triangles_times_and_bytes() {
    let v = sphere([14, 13, 12]);
    let mut m = MeshBvh::new(v, MeshParams::default()).unwrap();
    let rep = m.prepare(&Query::single(4.2)).unwrap();
    let r = m.report().clone();
    assert!(r.triangles > 0);
    assert_eq!(r.mesh_bytes, 49 * r.triangles as u64);
    assert!(r.bvh_bytes > 0);
    assert!(rep.seconds >= r.extraction_seconds + r.build_seconds - 1e-9);
    let get = |k: &str| rep.details.iter().find(|(n, _)| *n == k).unwrap().1;
    assert_eq!(get("triangles"), r.triangles as f64);
    assert_eq!(
        m.memory().structure_bytes,
        r.mesh_bytes + r.bvh_bytes,
        "bytes in core are the mesh and the BVH"
    );
    // A new iso-value is a new mesh.
    m.prepare(&Query::single(3.1)).unwrap();
    assert_ne!(m.report().triangles, r.triangles);
}

/// Rays starting behind their origin (`t_min < 0`) and rays from inside the volume.
#[test]
fn rays_with_negative_t_min_and_from_inside() {
    let v = sphere([14, 13, 12]);
    let m = prepared(v.clone(), MeshBuilder::Ploc, 4.2);
    let mut r = Reference::new(v);
    r.prepare(&Query::single(4.2)).unwrap();
    for ray in [
        Ray::new(Vec3::new(6.3, 5.7, 5.1), Vec3::X, -100.0, 100.0),
        Ray::infinite(Vec3::new(6.3, 5.7, 5.1), Vec3::new(0.3, 1.0, 0.2)),
        Ray::new(Vec3::new(20.0, 5.5, 5.0), Vec3::X, -30.0, -1.0),
    ] {
        let g = m.intersect(&ray, &mut NoStats);
        let w = r.intersect(&ray, &mut NoStats);
        let (g, w) = (g.hit().unwrap(), w.hit().unwrap());
        assert!((g.t - w.t).abs() < 0.1, "{ray:?}: {g:?} vs {w:?}");
    }
}

#[test]
fn bad_parameters_are_errors() {
    let v = sphere([6, 6, 6]);
    assert!(MeshBvh::new(
        v.clone(),
        MeshParams {
            leaf: 0,
            ..MeshParams::default()
        }
    )
    .is_err());
    let s = crate::catalog::Settings::with_params("builder=octree").unwrap();
    let e = <MeshKind as crate::catalog::Structure>::build(&v, &s)
        .err()
        .unwrap();
    assert!(e.to_string().contains("builder"), "{e}");
}
