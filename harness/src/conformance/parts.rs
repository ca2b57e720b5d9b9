//! The data-parallel check: a structure built over the parts of a volume
//! ([`structures::part`]), each part traced on its own and the answers combined with the
//! reduction operators, gives the whole volume's outcomes bit for bit — single rays, packets
//! and shadow rays. This is what `render --distributed data` relies on, checked in one process.

use glam::Vec3;
use structures::accel::{Accelerator, Outcome, Query, Visibility};
use structures::catalog;
use structures::part::{self, HitRecord, PartOf};
use structures::volume::AnyVolume;
use structures::{Ray, Voxel};

use super::{
    occluded_complete, occluded_packet_complete, same_outcome, trace_complete,
    trace_packet_complete, visibility_of, Subject, TRACE_TRIES,
};

/// Rays that meet the slab faces of a decomposition of `dims` into `count` parts in the ways a
/// decomposition must get right: lying in a face (no z motion), starting on one, along z
/// through all of them, from origins whose z a shift would round, and grazing a face's edge.
/// Starts with whole packets ([`super::BUNDLE`] rays each): put these rays first.
pub fn face_rays(dims: [usize; 3], count: u32, rng: &mut super::Rng) -> Vec<Ray> {
    let hi = Vec3::new(
        (dims[0] - 1) as f32,
        (dims[1] - 1) as f32,
        (dims[2] - 1) as f32,
    );
    let mut rays = Vec::new();
    // First, whole packets (the packet path takes rays of one direction octant): from below
    // the volume, at z with low bits a shift would round, up through every face.
    for _ in 1..count {
        let base = Vec3::new(
            rng.range(-1.0, -0.1),
            rng.range(-1.0, -0.1),
            rng.range(-0.9, 0.9),
        );
        let aim = Vec3::new(
            rng.range(1.0, hi.x.max(1.5)),
            rng.range(1.0, hi.y.max(1.5)),
            hi.z,
        );
        for _ in 0..super::BUNDLE {
            let o = base
                + Vec3::new(
                    rng.range(0.0, 0.05),
                    rng.range(0.0, 0.05),
                    rng.range(0.0, 0.05),
                );
            let to = aim + Vec3::new(rng.range(0.0, 0.5), rng.range(0.0, 0.5), 0.0);
            rays.push(Ray::infinite(o, to - o));
        }
    }
    for index in 1..count {
        let p = PartOf::new(index, count, dims).expect("a valid decomposition");
        let z = p.owned_layers().0 as f32;
        for _ in 0..6 {
            let (x, y) = (rng.range(0.0, hi.x), rng.range(0.0, hi.y));
            let d = rng.direction();
            // In the face plane (dz = 0), from outside the volume.
            let flat = Vec3::new(d.x, d.y, 0.0).normalize_or(Vec3::X);
            rays.push(Ray::infinite(
                Vec3::new(x, y, z) - flat * (hi.x + hi.y),
                flat,
            ));
            // Starting on the face, either way along z.
            rays.push(Ray::infinite(Vec3::new(x, y, z), d));
            // Along z through every face, from below and above.
            rays.push(Ray::infinite(Vec3::new(x, y, -3.0), Vec3::Z));
            rays.push(Ray::infinite(Vec3::new(x, y, hi.z + 3.0), -Vec3::Z));
            // From just below the volume's bottom (a z with low bits that `z - shift`
            // would round away) to a random point: the frames must not round.
            let from = Vec3::new(
                rng.range(-1.0, hi.x + 1.0),
                rng.range(-1.0, hi.y + 1.0),
                rng.range(-0.9, 0.9),
            );
            let to = Vec3::new(
                rng.range(0.0, hi.x),
                rng.range(0.0, hi.y),
                rng.range(z, hi.z),
            );
            rays.push(Ray::infinite(from, to - from));
            // Through the face's edge on x = 0.
            rays.push(Ray::infinite(
                Vec3::new(-2.0, y, z - 2.0 * d.z.abs().max(0.1)),
                Vec3::new(2.0, 0.0, 2.0 * d.z.abs().max(0.1)),
            ));
        }
    }
    rays
}

/// Build `subject` over each of the `count` parts of `volume` and check that the combined
/// outcomes of `rays` are `want` (the whole volume's) bit for bit, for single rays, for packets
/// and for shadow rays (occluded exactly where `want` hits).
pub fn check_parts(
    subject: &Subject,
    volume: &AnyVolume,
    count: u32,
    query: &Query,
    rays: &[Ray],
    want: &[Outcome],
) -> Result<(), String> {
    let named = |e: String| format!("{} in {count} parts: {e}", subject.label);
    let n = rays.len();
    let mut single = vec![part::NONE; n];
    let mut packet = vec![part::NONE; n];
    let mut shadow = vec![0u32; n];
    let mut packet_shadow = vec![0u32; n];
    for index in 0..count {
        let p = PartOf::new(index, count, volume.dims()).map_err(|e| named(e.to_string()))?;
        let piece = p.cut_any(volume).map_err(|e| named(e.to_string()))?;
        let trace = TraceParts {
            part: p,
            query,
            rays,
            single: &mut single,
            packet: &mut packet,
            shadow: &mut shadow,
            packet_shadow: &mut packet_shadow,
        };
        let r = if subject.from_file {
            let tmp = catalog::TempFile::new(subject.name);
            catalog::write_file(subject.name, &piece, &tmp.0, &subject.settings)
                .map_err(|e| named(e.to_string()))?;
            let (d, head) = catalog::recognise(&tmp.0)
                .map_err(|e| named(e.to_string()))?
                .ok_or_else(|| named("its file is not recognised".into()))?;
            if head.meta.part != Some(p) {
                return Err(named(format!(
                    "its file names part {:?}, not {p:?}",
                    head.meta.part
                )));
            }
            catalog::open(d.name, &tmp.0, head.voxel, &subject.settings, trace)
        } else {
            catalog::build(subject.name, piece, &subject.settings, trace)
        };
        r.map_err(|e| named(e.to_string()))?
            .map_err(|e| named(format!("part {index}: {e}")))?;
    }
    for (i, w) in want.iter().enumerate() {
        let ray = || format!("ray {i} {:?}", rays[i]);
        for (path, words) in [("single rays", &single[i]), ("packets", &packet[i])] {
            let got = part::outcome_of(words)
                .ok_or_else(|| named(format!("{}: no part answered ({path})", ray())))?;
            same_outcome(&got, w).map_err(|e| named(format!("{} ({path}): {e}", ray())))?;
        }
        for (path, word) in [("single rays", shadow[i]), ("packets", packet_shadow[i])] {
            let vis = part::visibility_of(word);
            if vis != Some(visibility_of(w)) {
                return Err(named(format!(
                    "{}: the parts' shadow rays say {vis:?} ({path}), the volume's hit {w:?}",
                    ray()
                )));
            }
        }
    }
    Ok(())
}

/// Traces every ray against one part and combines the answers into the running records.
struct TraceParts<'a> {
    part: PartOf,
    query: &'a Query,
    rays: &'a [Ray],
    single: &'a mut [HitRecord],
    packet: &'a mut [HitRecord],
    shadow: &'a mut [u32],
    packet_shadow: &'a mut [u32],
}

impl catalog::Visit for TraceParts<'_> {
    type Out = Result<(), String>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) -> Self::Out {
        super::prepared(&mut acc, self.query)?;
        let p = self.part;
        // A ray that misses the part's slab is still given to the packet path, with an empty
        // range (so it misses there too): every lane of a packet shares the part's frame.
        let part_rays: Vec<Option<Ray>> = self.rays.iter().map(|r| p.ray(r)).collect();
        for (i, r) in part_rays.iter().enumerate() {
            let (o, v) = match r {
                Some(r) => (
                    p.outcome(trace_complete(&acc, r, TRACE_TRIES)),
                    occluded_complete(&acc, r, TRACE_TRIES),
                ),
                None => (Outcome::Miss, Visibility::Clear),
            };
            part::combine_hits(&part::record(&o), &mut self.single[i]);
            part::combine_visibility(part::visibility_word(v), &mut self.shadow[i]);
        }
        let lanes: Vec<Ray> = self.rays.iter().map(|r| p.lane(r)).collect();
        for (chunk, start) in lanes
            .chunks(super::BUNDLE)
            .zip((0..).step_by(super::BUNDLE))
        {
            let got = trace_packet_complete(&acc, chunk, TRACE_TRIES);
            let vis = occluded_packet_complete(&acc, chunk, TRACE_TRIES);
            for (m, (o, v)) in got.iter().zip(&vis).enumerate() {
                let i = start + m;
                if part_rays[i].is_none() && (*o != Outcome::Miss || *v != Visibility::Clear) {
                    return Err(format!(
                        "ray {i}: an empty range gave {o:?} / {v:?} in a packet"
                    ));
                }
                part::combine_hits(&part::record(&p.outcome(*o)), &mut self.packet[i]);
                part::combine_visibility(part::visibility_word(*v), &mut self.packet_shadow[i]);
            }
        }
        Ok(())
    }
}
