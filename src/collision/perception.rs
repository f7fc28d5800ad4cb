//! Perception-shaped inputs: voxel down-sampling of a point cloud and an
//! axis-aligned occupancy grid, feeding the set obstacles of a
//! [`super::CollisionWorld`] ([`super::ObstacleShape::Spheres`],
//! [`super::ObstacleShape::Boxes`]) through
//! [`super::CollisionWorld::set_spheres`] and
//! [`super::CollisionWorld::set_boxes`] once per frame.
//!
//! Both keep their buffers: after the largest frame, a frame allocates
//! nothing.

use super::ObstacleShape;
use crate::error::{Error, Result};

/// Voxel-grid down-sampling: one point per occupied voxel, the centroid of
/// the voxel's points, in the order of the voxel indices (x, then y, then z
/// index; deterministic whatever the input order's ties).
///
/// Every input point lies in its voxel and so within `√3 · voxel` of that
/// voxel's centroid: spheres of radius `r + √3 · voxel` around the
/// centroids contain the spheres of radius `r` around the input points (a
/// conservative choice of radius when the cloud samples surfaces).
#[derive(Debug, Clone, Default)]
pub struct VoxelFilter {
    keys: Vec<([i64; 3], u32)>,
    out: Vec<[f64; 3]>,
}

/// Largest |coordinate / voxel| accepted (voxel indices stay exact in f64).
const MAX_VOXEL_INDEX: f64 = 1e15;

impl VoxelFilter {
    /// An empty filter.
    pub fn new() -> Self {
        Self::default()
    }

    /// The down-sampled cloud of `points` for voxels of edge `voxel` (m,
    /// positive), valid until the next call. Allocation-free once the
    /// filter has seen as many points.
    pub fn downsample(&mut self, points: &[[f64; 3]], voxel: f64) -> Result<&[[f64; 3]]> {
        if !(voxel.is_finite() && voxel > 0.0) {
            return Err(Error::param("voxel", format!("must be positive, got {voxel}")));
        }
        if u32::try_from(points.len()).is_err() {
            return Err(Error::param("points", "more than 2³² points"));
        }
        self.keys.clear();
        for (i, p) in points.iter().enumerate() {
            let mut key = [0i64; 3];
            for (k, v) in key.iter_mut().zip(p) {
                let s = (v / voxel).floor();
                if s.is_nan() || s.abs() >= MAX_VOXEL_INDEX {
                    return Err(Error::param(
                        format!("points[{i}]"),
                        format!("must be finite and within 10¹⁵ voxels of the origin, got {p:?}"),
                    ));
                }
                *k = s as i64;
            }
            self.keys.push((key, i as u32));
        }
        self.keys.sort_unstable();
        self.out.clear();
        let mut start = 0;
        while start < self.keys.len() {
            let key = self.keys[start].0;
            let mut end = start;
            let mut sum = [0.0; 3];
            while end < self.keys.len() && self.keys[end].0 == key {
                let p = points[self.keys[end].1 as usize];
                for (s, v) in sum.iter_mut().zip(p) {
                    *s += v;
                }
                end += 1;
            }
            let n = (end - start) as f64;
            self.out.push(sum.map(|s| s / n));
            start = end;
        }
        Ok(&self.out)
    }
}

/// An axis-aligned occupancy grid in its own frame: cubic cells of edge
/// `cell`, cell (i, j, k) spanning `origin + cell · [i, i + 1] × [j, j + 1]
/// × [k, k + 1]`. As an obstacle, each occupied cell is a box
/// ([`OccupancyGrid::to_shape`]); the obstacle's pose is the grid frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// Minimum corner of cell (0, 0, 0), m.
    pub origin: [f64; 3],
    /// Cell edge, m.
    pub cell: f64,
    /// Number of cells along x, y and z.
    pub dims: [usize; 3],
    /// Occupancy of each cell, x fastest: cell (i, j, k) at
    /// `i + dims[0] · (j + dims[1] · k)`.
    pub occupied: Vec<bool>,
}

impl OccupancyGrid {
    /// A grid with every cell free.
    pub fn new(origin: [f64; 3], cell: f64, dims: [usize; 3]) -> Result<Self> {
        let n = dims
            .iter()
            .try_fold(1usize, |a, d| a.checked_mul(*d))
            .ok_or_else(|| Error::param("grid.dims", "too many cells"))?;
        let g = OccupancyGrid {
            origin,
            cell,
            dims,
            occupied: vec![false; n],
        };
        g.validate()?;
        Ok(g)
    }

    /// Checks the parameters (positive finite cell, finite origin, one flag
    /// per cell).
    pub fn validate(&self) -> Result<()> {
        if !(self.cell.is_finite() && self.cell > 0.0) {
            return Err(Error::param(
                "grid.cell",
                format!("must be positive, got {}", self.cell),
            ));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(Error::param("grid.origin", "must be finite"));
        }
        let n = self.dims.iter().try_fold(1usize, |a, d| a.checked_mul(*d));
        if n != Some(self.occupied.len()) {
            return Err(Error::param(
                "grid.occupied",
                format!("needs one flag per cell ({:?} cells)", self.dims),
            ));
        }
        Ok(())
    }

    /// The flat index of cell (i, j, k), if inside the grid.
    pub fn index(&self, ijk: [usize; 3]) -> Option<usize> {
        let [i, j, k] = ijk;
        (i < self.dims[0] && j < self.dims[1] && k < self.dims[2]).then(|| i + self.dims[0] * (j + self.dims[1] * k))
    }

    /// Marks the cells that contain a point (grid frame); points outside the
    /// grid are ignored. Returns how many points fell inside.
    pub fn mark_points(&mut self, points: &[[f64; 3]]) -> usize {
        let mut inside = 0;
        for p in points {
            let mut ijk = [0usize; 3];
            let mut ok = true;
            for a in 0..3 {
                let s = ((p[a] - self.origin[a]) / self.cell).floor();
                ok &= s >= 0.0 && s < self.dims[a] as f64;
                ijk[a] = if ok { s as usize } else { 0 };
            }
            if let Some(i) = ok.then(|| self.index(ijk)).flatten() {
                self.occupied[i] = true;
                inside += 1;
            }
        }
        inside
    }

    /// Half extents of a cell's box.
    pub fn half_extents(&self) -> [f64; 3] {
        [0.5 * self.cell; 3]
    }

    /// The centres of the occupied cells, in flat-index order, written over
    /// `out` (allocation-free once `out` has held as many).
    pub fn centres_into(&self, out: &mut Vec<[f64; 3]>) {
        out.clear();
        let [nx, ny, _] = self.dims;
        for (flat, _) in self.occupied.iter().enumerate().filter(|(_, o)| **o) {
            let (i, j, k) = (flat % nx, (flat / nx) % ny, flat / (nx * ny));
            let c = |a: usize, n: usize| self.origin[a] + (n as f64 + 0.5) * self.cell;
            out.push([c(0, i), c(1, j), c(2, k)]);
        }
    }

    /// The occupied cells as an [`ObstacleShape::Boxes`] set.
    pub fn to_shape(&self) -> ObstacleShape {
        let mut centres = Vec::new();
        self.centres_into(&mut centres);
        ObstacleShape::Boxes {
            half_extents: self.half_extents(),
            centres,
        }
    }
}
