//! Spatial tiles: the survey cut into overlapping square tiles in plan, each sampled to a
//! fixed number of points in tile-local coordinates (translation invariant, scaled by the
//! block height), with its kNN graph.

use glam::Vec3;
use rand::Rng;

/// One tile: its square in plan and the indices of the points inside.
#[derive(Clone, Debug, PartialEq)]
pub struct Tile {
    /// Lower x, y corner.
    pub lo: [f32; 2],
    /// Upper x, y corner.
    pub hi: [f32; 2],
    /// Points inside.
    pub points: Vec<u32>,
    /// Whether the tile touches the survey's bounding box on each side (−x, +x, −y, +y).
    pub at_edge: [bool; 4],
}

impl Tile {
    /// True when (x, y) lies in the tile's core: the square less `margin` on each inner
    /// side (sides at the survey's edge keep everything).
    pub fn core_contains(&self, p: Vec3, margin: f32) -> bool {
        (self.at_edge[0] || p.x >= self.lo[0] + margin)
            && (self.at_edge[1] || p.x < self.hi[0] - margin)
            && (self.at_edge[2] || p.y >= self.lo[1] + margin)
            && (self.at_edge[3] || p.y < self.hi[1] - margin)
    }
}

/// Tiles of side `size` (m) whose neighbours overlap by `overlap` (m), covering all
/// points. Tiles without points are left out. Deterministic.
pub fn tiles(points: &[Vec3], size: f32, overlap: f32) -> Vec<Tile> {
    if points.is_empty() || size <= 0.0 {
        return Vec::new();
    }
    let step = (size - overlap).max(0.1 * size);
    let (mut min, mut max) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for p in points {
        min = min.min(*p);
        max = max.max(*p);
    }
    let nx = (((max.x - min.x - size) / step).ceil().max(0.0) as usize) + 1;
    let ny = (((max.y - min.y - size) / step).ceil().max(0.0) as usize) + 1;
    let mut out: Vec<Tile> = (0..nx * ny)
        .map(|t| {
            let (ix, iy) = (t % nx, t / nx);
            let lo = [min.x + ix as f32 * step, min.y + iy as f32 * step];
            Tile {
                lo,
                hi: [lo[0] + size, lo[1] + size],
                points: Vec::new(),
                at_edge: [ix == 0, ix == nx - 1, iy == 0, iy == ny - 1],
            }
        })
        .collect();
    let reach = (size / step).ceil() as usize;
    for (i, p) in points.iter().enumerate() {
        let (fx, fy) = ((p.x - min.x) / step, (p.y - min.y) / step);
        let (ix_hi, iy_hi) = ((fx.floor() as usize).min(nx - 1), (fy.floor() as usize).min(ny - 1));
        for iy in iy_hi.saturating_sub(reach)..=iy_hi {
            for ix in ix_hi.saturating_sub(reach)..=ix_hi {
                let t = &mut out[iy * nx + ix];
                let last_x = ix == nx - 1;
                let last_y = iy == ny - 1;
                if p.x >= t.lo[0] && (p.x < t.hi[0] || last_x) && p.y >= t.lo[1] && (p.y < t.hi[1] || last_y) {
                    t.points.push(i as u32);
                }
            }
        }
    }
    out.retain(|t| !t.points.is_empty());
    out
}

/// Indices of the points in each tile (see [`tiles`]).
pub fn tile_indices(points: &[Vec3], size: f32, overlap: f32) -> Vec<Vec<u32>> {
    tiles(points, size, overlap).into_iter().map(|t| t.points).collect()
}

/// One tile's sample, ready for the network.
#[derive(Clone, Debug, PartialEq)]
pub struct TileSample {
    /// Index of each sampled point in the source cloud.
    pub source: Vec<u32>,
    /// Tile-local coordinates divided by the reference height.
    pub local: Vec<Vec3>,
    /// Network inputs per point: [`super::SegmentConfig::INPUTS`], then the normal where
    /// normals were given.
    pub inputs: Vec<f32>,
    /// The tile centre (source frame) subtracted from the points.
    pub centre: Vec3,
    /// Nearest neighbours of each point, nearest first (indices into this sample, the
    /// point itself excluded), [`Self::knn_per_point`] per point.
    pub knn: Vec<u32>,
    /// Neighbours listed per point.
    pub knn_per_point: usize,
}

impl TileSample {
    /// The EdgeConv graphs as flattened row indices offset by `base`: the `k` nearest of
    /// each point, and every `dilation`-th of its `k · dilation` nearest.
    pub fn graphs(&self, k: usize, dilation: usize, base: i64) -> (Vec<i64>, Vec<i64>) {
        let w = self.knn_per_point.max(1);
        let d = dilation.max(1);
        let (mut near, mut wide) = (Vec::with_capacity(self.local.len() * k), Vec::with_capacity(self.local.len() * k));
        for row in self.knn.chunks(w) {
            for m in 0..k {
                near.push(base + row[m.min(w - 1)] as i64);
                wide.push(base + row[(m * d).min(w - 1)] as i64);
            }
        }
        (near, wide)
    }
}

/// Samples `n` of a tile's points (without replacement when it has enough, else every
/// point and then repeats), centres them on the tile's mean, scales by `ref_height` and
/// builds the kNN graph (`k` neighbours per point). `sensor_of(i)` is 0 for UAV, 1 for MBES, other for neither.
/// `normals` (one per point of `points`, or empty for none) are appended to the inputs.
#[allow(clippy::too_many_arguments)]
pub fn sample_tile(
    points: &[Vec3],
    normals: &[Vec3],
    sensor_of: &dyn Fn(usize) -> i32,
    tile: &[u32],
    n: usize,
    k: usize,
    ref_height: f32,
    rng: &mut impl Rng,
) -> TileSample {
    let mut source: Vec<u32> = Vec::with_capacity(n);
    if tile.len() >= n {
        // Partial Fisher–Yates.
        let mut pool = tile.to_vec();
        for i in 0..n {
            let j = rng.random_range(i..pool.len());
            pool.swap(i, j);
        }
        source.extend_from_slice(&pool[..n]);
    } else {
        source.extend_from_slice(tile);
        while source.len() < n {
            source.push(tile[rng.random_range(0..tile.len())]);
        }
    }
    let mut centre = Vec3::ZERO;
    for &i in tile {
        centre += points[i as usize];
    }
    centre /= tile.len().max(1) as f32;
    let local: Vec<Vec3> = source.iter().map(|&i| (points[i as usize] - centre) / ref_height).collect();
    let mut inputs = Vec::with_capacity(n * (super::SegmentConfig::INPUTS + 3));
    for (p, &i) in local.iter().zip(&source) {
        let s = sensor_of(i as usize);
        inputs.extend_from_slice(&[p.x, p.y, p.z, (s == 0) as i32 as f32, (s == 1) as i32 as f32]);
        if !normals.is_empty() {
            let v = normals.get(i as usize).copied().unwrap_or(Vec3::Z);
            inputs.extend_from_slice(&[v.x, v.y, v.z]);
        }
    }
    let knn = knn(&local, k);
    TileSample { source, local, inputs, centre, knn, knn_per_point: k }
}

/// The `k` nearest neighbours of every point, the point itself excluded, nearest first
/// (ties by the lower index); fewer points than `k + 1` repeat the nearest. Exactly the
/// neighbours of a brute-force search, found through a uniform grid: each point visits
/// shells of cells around its own until no unvisited cell can hold a nearer point.
pub fn knn(points: &[Vec3], k: usize) -> Vec<u32> {
    let n = points.len();
    let mut out = Vec::with_capacity(n * k);
    if n == 0 || k == 0 {
        return out;
    }
    let grid = KnnGrid::new(points, k);
    let mut best: Vec<(f32, u32)> = Vec::with_capacity(k + 1);
    for (i, &p) in points.iter().enumerate() {
        grid.nearest(points, i, p, k, &mut best);
        for m in 0..k {
            out.push(best.get(m).or(best.first()).map(|x| x.1).unwrap_or(i as u32));
        }
    }
    out
}

/// The points of a tile sorted into cubic cells, for [`knn`].
struct KnnGrid {
    /// Lower corner of the grid (tile-local units).
    lo: Vec3,
    /// Side of a cell (tile-local units).
    side: f32,
    /// Cells along x, y, z.
    dims: [usize; 3],
    /// Start of each cell's run in `items` (one more entry than cells).
    starts: Vec<u32>,
    /// Point indices, cell by cell, ascending within a cell.
    items: Vec<u32>,
}

impl KnnGrid {
    fn new(points: &[Vec3], k: usize) -> KnnGrid {
        let lo = points.iter().fold(Vec3::splat(f32::INFINITY), |a, &p| a.min(p));
        let hi = points.iter().fold(Vec3::splat(f32::NEG_INFINITY), |a, &p| a.max(p));
        let extent = (hi - lo).max(Vec3::splat(1e-6));
        // Points lie on surfaces: about k of them within three cells of one another on a
        // surface spanning the two largest extents.
        let mut e = extent.to_array();
        e.sort_by(|a, b| a.total_cmp(b));
        let area = e[1] * e[2];
        let mut side = ((k as f32 * area / points.len() as f32).sqrt() / 3.0).max(e[2] / 256.0).max(1e-6);
        let dims_of = |side: f32| extent.to_array().map(|x| ((x / side).floor() as usize + 1).min(256));
        // At most four cells a point.
        while dims_of(side).iter().product::<usize>() > 4 * points.len() + 8 {
            side *= 1.25;
        }
        let dims = dims_of(side);
        let cells = dims[0] * dims[1] * dims[2];
        let grid = KnnGrid { lo, side, dims, starts: Vec::new(), items: Vec::new() };
        let cell_of: Vec<usize> = points.iter().map(|&p| grid.index(grid.cell(p))).collect();
        let mut starts = vec![0u32; cells + 1];
        for &c in &cell_of {
            starts[c + 1] += 1;
        }
        for c in 0..cells {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; points.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        KnnGrid { starts, items, ..grid }
    }

    fn cell(&self, p: Vec3) -> [usize; 3] {
        let u = (p - self.lo) / self.side;
        let a = u.to_array();
        [0, 1, 2].map(|d| (a[d].max(0.0) as usize).min(self.dims[d] - 1))
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The `k` nearest of point `i` (at `p`) into `best`, by (squared distance, index).
    fn nearest(&self, points: &[Vec3], i: usize, p: Vec3, k: usize, best: &mut Vec<(f32, u32)>) {
        best.clear();
        let c = self.cell(p);
        let c = c.map(|x| x as i64);
        let dims = self.dims.map(|x| x as i64);
        let pa = p.to_array();
        let lo = self.lo.to_array();
        // A margin of a thousandth of a cell covers the rounding of cell boundaries.
        let margin = 1e-3 * f64::from(self.side);
        for r in 0i64.. {
            for z in (c[2] - r).max(0)..=(c[2] + r).min(dims[2] - 1) {
                for y in (c[1] - r).max(0)..=(c[1] + r).min(dims[1] - 1) {
                    let on_shell_zy = (z - c[2]).abs() == r || (y - c[1]).abs() == r;
                    let mut visit = |x: i64| {
                        if x < 0 || x >= dims[0] {
                            return;
                        }
                        let cell = self.index([x as usize, y as usize, z as usize]);
                        let (a, b) = (self.starts[cell] as usize, self.starts[cell + 1] as usize);
                        for &j in &self.items[a..b] {
                            if j as usize == i {
                                continue;
                            }
                            let d = p.distance_squared(points[j as usize]);
                            let before = |x: &(f32, u32)| x.0 < d || (x.0 == d && x.1 < j);
                            if best.len() < k {
                                let pos = best.partition_point(before);
                                best.insert(pos, (d, j));
                            } else if best.last().is_some_and(|l| d < l.0 || (d == l.0 && j < l.1)) {
                                let pos = best.partition_point(before);
                                best.insert(pos, (d, j));
                                best.pop();
                            }
                        }
                    };
                    if on_shell_zy {
                        for x in (c[0] - r).max(0)..=(c[0] + r).min(dims[0] - 1) {
                            visit(x);
                        }
                    } else {
                        visit(c[0] - r);
                        visit(c[0] + r);
                    }
                }
            }
            // The nearest any unvisited cell can be: the distance to the visited box's
            // sides that are not at the grid's edge.
            let mut bound = f64::INFINITY;
            for d in 0..3 {
                if c[d] - r > 0 {
                    let side = f64::from(lo[d]) + (c[d] - r) as f64 * f64::from(self.side);
                    bound = bound.min(f64::from(pa[d]) - side);
                }
                if c[d] + r < dims[d] - 1 {
                    let side = f64::from(lo[d]) + (c[d] + r + 1) as f64 * f64::from(self.side);
                    bound = bound.min(side - f64::from(pa[d]));
                }
            }
            if bound == f64::INFINITY {
                return;
            }
            let reach = (bound - margin).max(0.0);
            if best.len() == k && best.last().is_some_and(|l| f64::from(l.0) < reach * reach) {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn every_point_is_in_a_tile_and_tiles_overlap() {
        let pts: Vec<Vec3> = (0..400).map(|i| Vec3::new((i % 20) as f32 * 0.5, (i / 20) as f32 * 0.5, 0.0)).collect();
        let tiles = tile_indices(&pts, 4.0, 1.0);
        let mut seen = vec![0; pts.len()];
        for t in &tiles {
            for &i in t {
                seen[i as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c >= 1));
        assert!(seen.iter().any(|&c| c >= 2), "overlap");
    }

    /// The brute-force search [`knn`] must equal.
    fn knn_brute(points: &[Vec3], k: usize) -> Vec<u32> {
        let n = points.len();
        let mut out = Vec::with_capacity(n * k);
        let mut best: Vec<(f32, u32)> = Vec::with_capacity(k + 1);
        for i in 0..n {
            best.clear();
            let p = points[i];
            for (j, q) in points.iter().enumerate() {
                if j == i {
                    continue;
                }
                let d = p.distance_squared(*q);
                if best.len() < k {
                    best.push((d, j as u32));
                    if best.len() == k {
                        best.sort_by(|a, b| a.0.total_cmp(&b.0));
                    }
                } else if d < best[k - 1].0 {
                    let pos = best.partition_point(|x| x.0 <= d);
                    best.insert(pos, (d, j as u32));
                    best.pop();
                }
            }
            if best.len() < k {
                best.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
            for m in 0..k {
                out.push(best.get(m).or(best.first()).map(|x| x.1).unwrap_or(i as u32));
            }
        }
        out
    }

    #[test]
    fn knn_equals_brute_force() {
        use rand::Rng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (n, k) in [(1, 4), (3, 4), (50, 8), (700, 64), (2048, 64)] {
            // A wavy surface with repeated points (ties) and a few outliers.
            let mut pts: Vec<Vec3> = (0..n).map(|_| { let (x, y): (f32, f32) = (rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)); Vec3::new(x, y, 0.3 * (2.0 * x).sin()) }).collect();
            for i in (0..n).step_by(7).skip(1) {
                pts[i] = pts[i - 1];
            }
            if n > 10 {
                pts[5] = Vec3::new(40.0, -20.0, 9.0);
            }
            assert_eq!(knn(&pts, k), knn_brute(&pts, k), "n {n} k {k}");
        }
        let line: Vec<Vec3> = (0..300).map(|i| Vec3::new(0.0, 0.0, (i / 3) as f32 * 0.01)).collect();
        assert_eq!(knn(&line, 16), knn_brute(&line, 16));
    }

    #[test]
    fn knn_finds_the_neighbours() {
        let pts: Vec<Vec3> = (0..10).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect();
        let nn = knn(&pts, 2);
        assert_eq!(&nn[0..2], &[1, 2]);
        let mut mid = nn[10..12].to_vec();
        mid.sort();
        assert_eq!(mid, vec![4, 6]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let s = sample_tile(&pts, &[], &|_| 0, &[0, 1, 2], 5, 2, 1.0, &mut rng);
        assert_eq!(s.source.len(), 5);
        assert_eq!(s.knn.len(), 10);
        assert_eq!(s.inputs.len(), 5 * crate::segment::SegmentConfig::INPUTS);
        // Normals follow the position and sensor of each sampled point.
        let normals: Vec<Vec3> = (0..10).map(|i| Vec3::new(0.0, 0.1 * i as f32, 1.0)).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let s = sample_tile(&pts, &normals, &|_| 0, &[0, 1, 2], 5, 2, 1.0, &mut rng);
        let w = crate::segment::SegmentConfig::INPUTS + 3;
        assert_eq!(s.inputs.len(), 5 * w);
        for (row, &i) in s.inputs.chunks(w).zip(&s.source) {
            assert_eq!(&row[5..], &normals[i as usize].to_array());
        }
    }

    #[test]
    fn input_normals_point_upwards() {
        // A tilted plane: every normal has a non-negative z and is perpendicular to it.
        let pts: Vec<Vec3> = (0..100).map(|i| Vec3::new((i % 10) as f32, (i / 10) as f32, 0.5 * (i % 10) as f32)).collect();
        let n = crate::segment::config::input_normals(&pts);
        assert_eq!(n.len(), pts.len());
        let truth = Vec3::new(-0.5, 0.0, 1.0).normalize();
        assert!(n.iter().all(|v| v.z >= 0.0 && v.dot(truth) > 0.99), "{:?}", &n[..3]);
        assert!(crate::segment::config::input_normals(&pts[..2]).is_empty());
    }
}
