//! `mesh`: the baseline users pick — extract the iso-surface as triangles, trace them with a
//! triangle BVH (obvhs). Every [`Accelerator::prepare`] for new iso-values extracts the mesh
//! again and builds a new BVH: that is this structure's price, and [`MeshReport`] shows it.
//!
//! # Extraction: marching tetrahedra over Kuhn's decomposition
//!
//! Each cell is split into the six tetrahedra of Kuhn's (Freudenthal's) decomposition — the
//! monotone paths from corner `(0,0,0)` to `(1,1,1)` ([`extract::TETRAHEDRA`]). In each
//! tetrahedron the field is taken as the linear interpolation of its four corner values, whose
//! iso-surface is one triangle (one corner on its own side) or a quad split into two (two and
//! two). A sample is *above* when its value is strictly greater than the iso-value.
//!
//! * **No table, no ambiguity.** A tetrahedron has 16 sign cases and none is ambiguous, so no
//!   marching-cubes case table is needed and no face or interior ambiguity has to be resolved.
//!   The decomposition is the same in every cell and splits each face along the same diagonal
//!   from both sides, so the surface is closed across cells; every crossing on an edge is
//!   computed from its end points in a fixed order (below to above), so cells sharing an edge
//!   compute the same bits and the mesh has no cracks. Together with the watertight
//!   ray–triangle test, no ray slips between triangles.
//! * **Consequence for accuracy.** The surface is that of the piecewise *linear* interpolant on
//!   the tetrahedra, not of the trilinear field: the vertices lie on the trilinear surface's
//!   crossings of cell edges (and of face and body diagonals, where the linear interpolant
//!   differs from the trilinear one by up to a quarter of the corner values' spread), and the
//!   triangles between them are flat. Where the trilinear surface is ambiguous in a cell (a
//!   saddle) the tetrahedra pick one connectivity by the diagonal, which may differ from the
//!   trilinear topology; on smooth data this is rare. About twice as many triangles as marching
//!   cubes would give (up to 12 per cell).
//! * **Parallel**: layers of cells along z (rayon); within a layer, per row of cells the
//!   above-flags of the four sample rows, so a cell whose eight flags agree is skipped with a
//!   few integer operations. Multiple iso-values are extracted one after another.
//! * The mesh is a triangle soup: per triangle three vertices, the cell it came from and its
//!   iso index (49 bytes). Triangles face increasing values.
//!
//! # Tracing
//!
//! A BVH over the triangles' boxes (expanded by a margin of 1e-4 voxel) is built with obvhs:
//! PLOC's binary [`obvhs::bvh2::Bvh2`] (default) or the compressed 8-wide CWBVH
//! (`builder=cwbvh`), with obvhs's `fastest_build` preset (`leaf=N` for up to `N` triangles per
//! leaf). Triangles are reordered into the BVH's primitive order. A ray traverses with obvhs's
//! closest-hit traversal; at a leaf every triangle is tested with the watertight test of Woop,
//! Benthin and Wald (JCGT 2013; shear to the ray's dominant axis, edge functions in double
//! precision when one is exactly zero) and offered to one [`BestHit`](crate::accel::BestHit) with its cell and iso
//! index, so equal-t hits are broken by the same tie rule as elsewhere. The hit's normal is
//! [`volume_normal_at`] of the field at the hit point in the triangle's cell — the normal every
//! other structure shades with, so images are comparable. Rays obvhs cannot bound (passing
//! through the volume at `|t| > 1e26`) test every triangle.
//!
//! Counters: a cell test is a triangle test (a cell hit, a triangle hit); a node visit is a
//! leaf reached in the binary BVH (obvhs's inner-node tests are not observable there) and a
//! node tested in the CWBVH; a leaf is a leaf reached (binary) or a triangle handed out (CWBVH).
//!
//! # Measured (rm 512³ u8, iso 16, this 2-core VM, shared with other work)
//!
//! * **Extraction**: 19 068 948 triangles from 133 M cells; best of 3 1.71 s = 78 M cells/s on
//!   two threads (`cargo run --release --example mesh_figures -- rm512.nrrd 16`; 53–56 M cells/s
//!   before the rows of cells were skipped 32 at a time and the layers concatenated in
//!   parallel). The 100 M cells/s aimed at is not reached here.
//! * **BVH build** (same example): PLOC BVH2 6.4–10.5 s (1.9 GB), leaves of 4: 12.5 s
//!   (1.0 GB); CWBVH 16–20 s (425 MB, leaves of 3: 252 MB). The mesh itself is 934 MB.
//! * **Rays/s** (`RAYON_NUM_THREADS=1 isoaccel render … --image 640x480 --repeat 5`, warm,
//!   median of 3 runs alternating with treelet): BVH2 overview 1.01 M, zoom 0.50 M (treelet
//!   0.84 M and 0.31 M); CWBVH (one run) 1.44 M and 0.55 M. The default is BVH2: it is built
//!   in half the time, and an iso change is what this structure pays for.
//! * **Iso change** (`isoaccel experiment iso-sweep --size 512 --data rm --structures
//!   treelet,mesh`, 8 iso-values, 320×240 overview, two threads): mesh 7.9–8.7 s from
//!   `prepare` to the first complete image (extraction 2.0–2.4 s, build 5.5–6.3 s; 19.07 M
//!   triangles at every iso-value of the sweep: rm's two fluids meet in one interface), treelet
//!   0.10–0.68 s cold and 0.10–0.14 s warm: 41× (cold) to 66× (warm) treelet's latency. With
//!   the single-thread 640×480 rates above, mesh's faster frames repay that after about 130
//!   frames per iso-value on the overview and 21 on the zoom (twice as many with two render
//!   threads, whose frames take half the time).
//!
//! # Not bit-identical
//!
//! Hits approximate `reference`'s: the descriptor says so ([`Descriptor::exact`] is false), so
//! the bit-exact conformance lists leave `mesh` out and the harness compares it within a
//! tolerance instead (`harness::conformance::tolerance`).
//!
//! [`Descriptor::exact`]: crate::catalog::Descriptor::exact

pub mod extract;
pub mod ply;
#[cfg(test)]
mod tests;
mod trace;

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Vec3;
use obvhs::aabb::Aabb;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::cwbvh::CwBvh;
use obvhs::BvhBuildParams;

use crate::accel::{
    Accelerator, MemoryReport, Outcome, PrepareReport, Query, Stats, StructureError, Visibility,
};
use crate::cell::volume_normal_at;
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

pub use self::extract::{extract, Mesh};

/// Which obvhs hierarchy is built over the triangles (the brick BVH's choice).
pub use crate::bvh::BvhBuilder as MeshBuilder;

/// Parameters of the mesh structure.
#[derive(Clone, Copy, Debug)]
pub struct MeshParams {
    pub builder: MeshBuilder,
    /// Most triangles per BVH leaf (obvhs clamps the CWBVH's to 3).
    pub leaf: u32,
}

impl Default for MeshParams {
    fn default() -> Self {
        MeshParams {
            builder: MeshBuilder::Ploc,
            leaf: 1,
        }
    }
}

/// What the last [`Accelerator::prepare`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshReport {
    pub triangles: usize,
    /// Seconds the extraction took.
    pub extraction_seconds: f64,
    /// Seconds the BVH build took (boxes, obvhs's build, reordering the triangles).
    pub build_seconds: f64,
    /// Bytes of the mesh (vertices, cells, iso indices).
    pub mesh_bytes: u64,
    /// Bytes of the BVH (nodes and primitive indices).
    pub bvh_bytes: u64,
}

impl MeshReport {
    /// The report as named figures (for [`PrepareReport::details`]).
    pub fn details(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("triangles", self.triangles as f64),
            ("extraction_seconds", self.extraction_seconds),
            ("bvh_build_seconds", self.build_seconds),
            ("mesh_bytes", self.mesh_bytes as f64),
            ("bvh_bytes", self.bvh_bytes as f64),
        ]
    }
}

pub(crate) enum Tree {
    /// No triangle: every ray misses.
    Empty,
    Bvh2(Bvh2),
    Cwbvh(CwBvh),
}

/// The extracted iso-surface and its BVH.
pub struct MeshBvh<T: Voxel> {
    volume: Arc<Volume<T>>,
    params: MeshParams,
    /// Triangles in the BVH's primitive order.
    mesh: Mesh,
    tree: Tree,
    query: Query,
    report: MeshReport,
}

/// Margin by which triangle boxes are expanded (voxels).
const MARGIN: f32 = 1e-4;

impl<T: Voxel> MeshBvh<T> {
    /// The structure for `volume`, prepared for nothing yet (no triangles).
    pub fn new(volume: Arc<Volume<T>>, params: MeshParams) -> Result<MeshBvh<T>, StructureError> {
        if params.leaf == 0 {
            return Err(StructureError::Invalid(
                "parameter `leaf`: a leaf holds at least one triangle".into(),
            ));
        }
        if volume.dims().iter().any(|&d| d < 2) {
            return Err(StructureError::Invalid("the volume has no cells".into()));
        }
        Ok(MeshBvh {
            volume,
            params,
            mesh: Mesh::default(),
            tree: Tree::Empty,
            query: Query::single(0.0),
            report: MeshReport::default(),
        })
    }

    /// What the last `prepare` did.
    pub fn report(&self) -> &MeshReport {
        &self.report
    }

    /// The mesh of the last `prepare`, in the BVH's primitive order.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The volume.
    pub fn volume(&self) -> &Volume<T> {
        &self.volume
    }

    fn tree_bytes(&self) -> u64 {
        (match &self.tree {
            Tree::Empty => 0,
            Tree::Bvh2(t) => {
                t.nodes.len() * std::mem::size_of::<Bvh2Node>() + t.primitive_indices.len() * 4
            }
            Tree::Cwbvh(t) => {
                t.nodes.len() * std::mem::size_of::<CwBvhNode>() + t.primitive_indices.len() * 4
            }
        }) as u64
    }

    /// Build the BVH over `mesh` and keep both, the triangles in the BVH's order.
    fn build_tree(&mut self, mesh: Mesh) {
        if mesh.is_empty() {
            self.mesh = mesh;
            self.tree = Tree::Empty;
            return;
        }
        use rayon::prelude::*;
        let aabbs: Vec<Aabb> = mesh
            .triangles
            .par_iter()
            .map(|t| {
                let lo = t[0].min(t[1]).min(t[2]) - MARGIN;
                let hi = t[0].max(t[1]).max(t[2]) + MARGIN;
                Aabb::new(lo.into(), hi.into())
            })
            .collect();
        let build = BvhBuildParams {
            max_prims_per_leaf: self.params.leaf,
            ..BvhBuildParams::fastest_build()
        };
        let mut core = Duration::ZERO;
        let (tree, order) = match self.params.builder {
            MeshBuilder::Ploc => {
                let t = obvhs::bvh2::builder::build_bvh2(&aabbs, build, &mut core);
                let order = t.primitive_indices.clone();
                (Tree::Bvh2(t), order)
            }
            MeshBuilder::Cwbvh => {
                let t = obvhs::cwbvh::builder::build_cwbvh(&aabbs, build, &mut core);
                let order = t.primitive_indices.clone();
                (Tree::Cwbvh(t), order)
            }
        };
        drop(aabbs);
        self.mesh = Mesh {
            triangles: order
                .par_iter()
                .map(|&i| mesh.triangles[i as usize])
                .collect(),
            cells: order.par_iter().map(|&i| mesh.cells[i as usize]).collect(),
            isos: order.par_iter().map(|&i| mesh.isos[i as usize]).collect(),
        };
        self.tree = tree;
    }
}

impl<T: Voxel> Accelerator for MeshBvh<T> {
    crate::in_core::in_core_methods!("mesh", volume: volume, query: query);

    fn memory(&self) -> MemoryReport {
        crate::in_core::memory(&self.volume, self.mesh.bytes() + self.tree_bytes())
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        let start = Instant::now();
        self.query = *query;
        // The old mesh and tree go first: both at once would double the peak.
        self.mesh = Mesh::default();
        self.tree = Tree::Empty;
        let mesh = extract(&self.volume, query);
        let extracted = Instant::now();
        self.build_tree(mesh);
        let end = Instant::now();
        self.report = MeshReport {
            triangles: self.mesh.len(),
            extraction_seconds: (extracted - start).as_secs_f64(),
            build_seconds: (end - extracted).as_secs_f64(),
            mesh_bytes: self.mesh.bytes(),
            bvh_bytes: self.tree_bytes(),
        };
        Ok(PrepareReport {
            seconds: (end - start).as_secs_f64(),
            details: self.report.details(),
        })
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let best = stats.counted(|c| self.trace(ray, c, false));
        best.outcome(ray, |cell, p| Some(volume_normal_at(&self.volume, cell, p)))
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        let best = stats.counted(|c| self.trace(ray, c, true));
        best.visibility()
    }
}

/// Per-vertex normals of `mesh` over `volume`: the field's normal at each vertex in its
/// triangle's cell (what a hit there is shaded with).
pub fn vertex_normals<T: Voxel>(volume: &Volume<T>, mesh: &Mesh) -> Vec<[Vec3; 3]> {
    use rayon::prelude::*;
    mesh.triangles
        .par_iter()
        .zip(mesh.cells.par_iter())
        .map(|(t, &cell)| t.map(|p| volume_normal_at(volume, cell, p)))
        .collect()
}

crate::catalog::in_core_entry! {
    /// The catalog's entry for [`MeshBvh`].
    MeshKind for MeshBvh,
    crate::catalog::Descriptor {
        name: "mesh",
        summary: "the iso-surface extracted as triangles (marching tetrahedra) in prepare, \
                  traced with a triangle BVH (obvhs); approximate hits",
        params: &[
            MeshBuilder::PARAM,
            crate::catalog::ParamDoc::new("leaf", "1", "most triangles per BVH leaf"),
        ],
        variants: &[crate::catalog::Variant::params("cwbvh", "builder=cwbvh")],
        exact: false,
        ..crate::catalog::Descriptor::DEFAULT
    },
    |volume, s| {
        let d = MeshParams::default();
        let params = MeshParams {
            builder: MeshBuilder::of(&s.params, d.builder)?,
            leaf: s.params.get("leaf", d.leaf)?,
        };
        MeshBvh::new(volume.clone(), params)
    },
}
