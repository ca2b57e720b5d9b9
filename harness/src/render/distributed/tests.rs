//! A distributed frame in one process (threads as ranks): the images of every file structure,
//! data-parallel over 2 and 3 parts and image-parallel over 2 and 3 shares, are the one-process
//! images bit for bit, LQ and HQ (two frames averaged), rays in packets and one by one.

use super::super::*;
use super::*;
use crate::conformance::{test_volume, VolumeKind};
use structures::accel::Query;
use structures::catalog::{self, Settings as BuildSettings, Visit};
use structures::volume::AnyVolume;
use structures::Voxel;

const FRAMES: u32 = 2;

fn view(dims: [usize; 3], quality: Quality, camera: &str, packets: bool) -> Settings {
    Settings {
        width: 40,
        height: 30,
        camera: Camera::named(camera, dims, [1.0; 3]).unwrap(),
        quality,
        spacing: [1.0; 3],
        counters: false,
        packets,
    }
}

fn until() -> Completion {
    Completion {
        max_rounds: 1000,
        wait: Duration::from_millis(5),
    }
}

/// How a structure renders: the whole volume on one process, a part with its group, or a
/// share of the tiles with its group.
enum Job {
    Whole,
    Part(PartOf, LocalGroup),
    Share(LocalGroup),
}

struct Render {
    s: Settings,
    query: Query,
    job: Job,
}

impl Visit for Render {
    type Out = Frame;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) -> Frame {
        acc.prepare(&self.query).unwrap();
        assert!(acc.wait_complete(Duration::from_secs(60)));
        let (s, u) = (self.s, until());
        let frames = if s.quality == Quality::Hq { FRAMES } else { 1 };
        match self.job {
            Job::Whole => render_progressive(&acc, &s, frames, u, |_, _| {}).frame,
            Job::Part(p, mut g) => {
                let mut next =
                    |k| render_parts_until_complete(&acc, &p, &s, k, u.max_rounds, u.wait, &mut g);
                let first = next(0);
                progressive_over(first, frames, next, |_, _| {}).frame
            }
            Job::Share(mut g) => {
                let share = Share {
                    rank: g.rank(),
                    ranks: g.size(),
                };
                let next = |k| {
                    render_share_until_complete(&acc, &s, k, share, u.max_rounds, u.wait, |_, _| {})
                };
                let first = next(0);
                let mut f = progressive_over(first, frames, next, |_, _| {}).frame;
                let mut words = pixel_words(&f, share);
                g.gather_pixels(&mut words);
                assemble(&mut f, &words);
                f
            }
        }
    }
}

fn same_image(got: &Frame, want: &Frame, what: &str) {
    assert_eq!(got.state, want.state, "{what}: pixel states differ");
    for (p, (a, b)) in got.rgb.iter().zip(&want.rgb).enumerate() {
        assert_eq!(
            a.map(f32::to_bits),
            b.map(f32::to_bits),
            "{what}: pixel {p} differs"
        );
    }
    assert_eq!((got.hits, got.missing), (want.hits, want.missing), "{what}");
}

#[test]
fn distributed_frames_are_the_one_process_frames_bit_for_bit() {
    let dims = [19, 17, 23];
    let volume = AnyVolume::from(test_volume::<u16>(dims, VolumeKind::Smooth, 11));
    let (lo, hi) = volume.value_range_f32();
    let query = Query::new(&[lo + 0.45 * (hi - lo)]).unwrap();
    let build = BuildSettings::default();
    for name in catalog::with_files() {
        for (quality, camera, packets) in [
            (Quality::Lq, "overview", true),
            (Quality::Hq, "zoom", true),
            (Quality::Hq, "overview", false),
        ] {
            let s = view(dims, quality, camera, packets);
            let render = |volume: AnyVolume, job| {
                catalog::build(name, volume, &build, Render { s, query, job }).unwrap()
            };
            let whole = render(volume.clone(), Job::Whole);
            assert!(
                whole.hits > 50,
                "{name}: the view shows the surface ({} hits)",
                whole.hits
            );
            for count in [2u32, 3] {
                let parts: Vec<Frame> = std::thread::scope(|sc| {
                    let handles: Vec<_> = LocalGroup::new(count as usize)
                        .into_iter()
                        .enumerate()
                        .map(|(r, g)| {
                            let p = PartOf::new(r as u32, count, dims).unwrap();
                            let piece = p.cut_any(&volume).unwrap();
                            sc.spawn(move || render(piece, Job::Part(p, g)))
                        })
                        .collect();
                    handles.into_iter().map(|h| h.join().unwrap()).collect()
                });
                for (r, f) in parts.iter().enumerate() {
                    same_image(f, &whole, &format!("{name} {quality:?} data {r}/{count}"));
                }
                let shares: Vec<Frame> = std::thread::scope(|sc| {
                    let handles: Vec<_> = LocalGroup::new(count as usize)
                        .into_iter()
                        .map(|g| {
                            let v = volume.clone();
                            sc.spawn(move || render(v, Job::Share(g)))
                        })
                        .collect();
                    handles.into_iter().map(|h| h.join().unwrap()).collect()
                });
                same_image(
                    &shares[0],
                    &whole,
                    &format!("{name} {quality:?} image {count}"),
                );
            }
        }
    }
}
