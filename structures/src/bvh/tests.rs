use super::*;
use crate::accel::NoStats;
use crate::reference::Reference;

fn volume(dims: [usize; 3]) -> Arc<Volume<u8>> {
    Arc::new(Volume::<u8>::from_fn(dims, |i, j, k| ((i * 7 + j * 13 + k * 29) % 97) as u8).unwrap())
}

/// The bvh of `v` by `builder` (default bricks), prepared for `q`.
fn prepared<T: Voxel>(v: &Arc<Volume<T>>, builder: BvhBuilder, q: &Query) -> BrickBvh<T> {
    let mut bvh = BrickBvh::build(
        v.clone(),
        BvhParams {
            builder,
            ..BvhParams::default()
        },
    )
    .unwrap();
    bvh.prepare(q).unwrap();
    bvh
}

#[test]
fn brick_ranges_cover_the_plus_one_layer() {
    let v = volume([19, 10, 7]);
    let bvh = BrickBvh::build(v.clone(), BvhParams::default()).unwrap();
    assert_eq!(bvh.brick_grid(), [3, 2, 1]);
    for idx in 0..bvh.ranges.len() {
        let b = bvh.brick_box(idx);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for k in b.lo[2]..=b.hi[2] {
            for j in b.lo[1]..=b.hi[1] {
                for i in b.lo[0]..=b.hi[0] {
                    let s = v.get(i as usize, j as usize, k as usize) as f32;
                    lo = lo.min(s);
                    hi = hi.max(s);
                }
            }
        }
        assert_eq!(bvh.ranges[idx], [lo, hi], "brick {idx} {b:?}");
    }
}

#[test]
fn next_up_is_the_next_float() {
    assert_eq!(next_up(1.0), 1.0 + f32::EPSILON);
    assert!(next_up(-1.0) > -1.0);
    assert!(next_up(0.0) > 0.0);
    assert_eq!(next_up(f32::INFINITY), f32::INFINITY);
}

#[test]
fn no_active_brick_misses_everything() {
    let v = volume([12, 9, 11]);
    for builder in [BvhBuilder::Ploc, BvhBuilder::Cwbvh] {
        let bvh = prepared(&v, builder, &Query::single(200.0));
        assert_eq!(bvh.rebuild_report().active_bricks, 0);
        let r = Ray::infinite(Vec3::new(-2.0, 4.0, 5.0), Vec3::new(1.0, 0.1, 0.05));
        assert_eq!(bvh.intersect(&r, &mut NoStats), Outcome::Miss);
        assert_eq!(bvh.occluded(&r, &mut NoStats), Visibility::Clear);
        let r = r.with_range(-5.0, 100.0);
        assert_eq!(bvh.intersect(&r, &mut NoStats), Outcome::Miss);
    }
}

/// Brick sizes that do and do not divide the cells, and rays whose range starts behind the
/// origin (the path that skips obvhs), against the reference.
#[test]
fn brick_sizes_and_negative_t_min_match_the_reference() {
    let v = volume([11, 8, 13]);
    let q = Query::new(&[40.0, 71.5]).unwrap();
    let mut reference = Reference::new(v.clone());
    reference.prepare(&q).unwrap();
    for brick_cells in [1, 3, 5] {
        for builder in [BvhBuilder::Ploc, BvhBuilder::Cwbvh] {
            let params = BvhParams {
                brick_cells,
                builder,
                ..BvhParams::default()
            };
            let mut bvh = BrickBvh::build(v.clone(), params).unwrap();
            bvh.prepare(&q).unwrap();
            let mut hits = 0;
            for n in 0..200 {
                let f = n as f32;
                let o = Vec3::new(5.0 + (f * 0.37).sin() * 4.0, 3.5, 6.0 + (f * 0.11).cos());
                let d = Vec3::new((f * 0.7).cos(), (f * 0.3).sin(), (f * 0.9).sin());
                let t_min = if n % 2 == 0 { -4.0 } else { 0.0 };
                let r = Ray::new(o, d, t_min, 50.0);
                let got = bvh.intersect(&r, &mut NoStats);
                assert_eq!(
                    got,
                    reference.intersect(&r, &mut NoStats),
                    "{brick_cells} {builder:?} {r:?}"
                );
                hits += got.hit().is_some() as u32;
            }
            assert!(hits > 100, "{hits} hits");
        }
    }
}

#[test]
fn exactly_one_active_brick() {
    // Zero everywhere but one sample in the middle of brick (1, 0, 0)'s interior.
    let v = Arc::new(
        Volume::<f32>::from_fn(
            [20, 6, 6],
            |i, j, k| {
                if (i, j, k) == (12, 3, 3) {
                    10.0
                } else {
                    0.0
                }
            },
        )
        .unwrap(),
    );
    let q = Query::single(5.0);
    let mut reference = Reference::new(v.clone());
    reference.prepare(&q).unwrap();
    for builder in [BvhBuilder::Ploc, BvhBuilder::Cwbvh] {
        let bvh = prepared(&v, builder, &q);
        assert_eq!(bvh.rebuild_report().active_bricks, 1);
        let mut hits = 0;
        for y in 0..20 {
            for z in 0..20 {
                let o = Vec3::new(-3.0, 2.0 + y as f32 * 0.1, 2.0 + z as f32 * 0.1);
                let r = Ray::infinite(o, Vec3::new(1.0, 0.013, -0.007));
                let got = bvh.intersect(&r, &mut NoStats);
                assert_eq!(got, reference.intersect(&r, &mut NoStats), "{r:?}");
                hits += got.hit().is_some() as u32;
            }
        }
        assert!(hits > 0);
    }
}
