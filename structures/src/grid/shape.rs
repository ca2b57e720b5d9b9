//! The macrocell hierarchy's shape and the bricks' index tables.

use super::*;

/// The macrocell hierarchy's shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Shape {
    pub(super) cells: [u64; 3],
    pub(super) depth: u32,
    pub(super) r: [u64; 3],
    /// Cells per block of each level (level `depth - 1` is the cells themselves).
    pub(super) extent: Vec<[u64; 3]>,
    /// Blocks per axis of each macrocell level (`0..depth - 1`).
    pub(super) blocks: Vec<[u64; 3]>,
}

impl Shape {
    pub(super) fn new(cells: [u64; 3], depth: u32) -> Result<Shape, StructureError> {
        if !(2..=8).contains(&depth) {
            return Err(StructureError::Invalid(format!(
                "grid depth must be between 2 and 8, not {depth}"
            )));
        }
        let r: [u64; 3] = std::array::from_fn(|a| {
            let mut r = (cells[a] as f64).powf(1.0 / depth as f64).ceil().max(1.0) as u64;
            // Guard against floating point: the smallest r with r^depth ≥ n.
            while r > 1 && (r - 1).checked_pow(depth).is_some_and(|p| p >= cells[a]) {
                r -= 1;
            }
            while r.checked_pow(depth).is_some_and(|p| p < cells[a]) {
                r += 1;
            }
            r
        });
        let extent: Vec<[u64; 3]> = (0..depth)
            .map(|k| std::array::from_fn(|a| r[a].pow(depth - 1 - k)))
            .collect();
        let blocks = (0..depth - 1)
            .map(|k| std::array::from_fn(|a| cells[a].div_ceil(extent[k as usize][a])))
            .collect();
        Ok(Shape {
            cells,
            depth,
            r,
            extent,
            blocks,
        })
    }

    pub(super) fn level_len(&self, k: usize) -> usize {
        self.blocks[k].iter().product::<u64>() as usize
    }
}

/// The three index tables of the bricked layout.
#[derive(Clone, Debug)]
pub(super) struct Tables {
    pub(super) x: Vec<u64>,
    pub(super) y: Vec<u64>,
    pub(super) z: Vec<u64>,
    pub(super) bricks: [u64; 3],
    /// Samples per axis of a level-2 brick.
    pub(super) edge: usize,
    /// log2 of the samples in a level-2 brick.
    pub(super) shift: u32,
}

impl Tables {
    pub(super) fn new(dims: [usize; 3], l1: usize, l2: usize) -> Tables {
        let edge = l1 * l2;
        let bricks: [u64; 3] = std::array::from_fn(|a| dims[a].div_ceil(edge) as u64);
        let brick = (edge * edge * edge) as u64;
        let c1 = (l1 * l1 * l1) as u64;
        // Strides of (level-2 brick, level-1 brick, sample) per axis.
        let strides = [
            (brick, c1, 1u64),
            (bricks[0] * brick, l2 as u64 * c1, l1 as u64),
            (
                bricks[0] * bricks[1] * brick,
                (l2 * l2) as u64 * c1,
                (l1 * l1) as u64,
            ),
        ];
        let table = |a: usize| -> Vec<u64> {
            let (s2, s1, s0) = strides[a];
            (0..dims[a])
                .map(|i| {
                    let (b2, w) = (i / edge, i % edge);
                    let (b1, w0) = (w / l1, w % l1);
                    b2 as u64 * s2 + b1 as u64 * s1 + w0 as u64 * s0
                })
                .collect()
        };
        Tables {
            x: table(0),
            y: table(1),
            z: table(2),
            bricks,
            edge,
            shift: brick.trailing_zeros(),
        }
    }

    /// Samples in a level-2 brick.
    pub(super) fn brick_samples(&self) -> usize {
        1 << self.shift
    }

    #[inline(always)]
    pub(super) fn index(&self, i: usize, j: usize, k: usize) -> u64 {
        self.x[i] + self.y[j] + self.z[k]
    }

    pub(super) fn brick_count(&self) -> u64 {
        self.bricks.iter().product()
    }
}
