//! Network and tiling configuration, saved as `config.json` beside the weights.

use serde::{Deserialize, Serialize};

/// Point-feature extractor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Backbone {
    /// DGCNN-style: three EdgeConv layers on a fixed kNN graph of the tile.
    EdgeConv,
    /// PointNet-style: shared per-point MLPs and a global max-pool (lighter, no neighbourhoods).
    PointNet,
}

/// How instances are formed from the network's outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Clustering {
    /// Every block point is moved by its predicted offset to the block centre; the moved
    /// points are grouped around density peaks (PointGroup-style voting).
    Offset,
    /// Neighbouring block points whose moved positions agree form regions; neighbouring
    /// regions merge while their mean moved positions agree.
    Regions,
    /// FPCC: centre-score peaks thinned by NMS, points joined by embedding distance.
    Embedding,
}

/// Everything that defines a model besides its weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SegmentConfig {
    /// Feature extractor.
    pub backbone: Backbone,
    /// Neighbours per point in the EdgeConv graph.
    pub k: usize,
    /// The second and third EdgeConv layers see every `dilation`-th of the `k · dilation`
    /// nearest points (a dilated graph: a wider view at the same cost).
    pub dilation: usize,
    /// Points sampled per tile.
    pub points_per_tile: usize,
    /// Tile side as a multiple of the reference block height.
    pub tile_size_h: f64,
    /// Overlap of neighbouring tiles as a multiple of the reference block height.
    pub tile_overlap_h: f64,
    /// Reference block height (m): coordinates are divided by it (the block scale is
    /// known from the catalog).
    pub ref_height_m: f64,
    /// Width of the EdgeConv / MLP layers.
    pub width: usize,
    /// Embedding dimension.
    pub embed_dim: usize,
    /// Partners per point in the pair loss.
    pub pairs_per_point: usize,
    /// Different blocks closer than this (× reference height) are pushed apart.
    pub push_radius_h: f64,
    /// Centre-score radius r of s* = clip(1 − (d/r)², 0, 1), × reference height.
    pub score_radius_h: f64,
    /// Inference: points with a centre score above this may be centres.
    pub centre_threshold: f32,
    /// Inference: NMS radius between centres, × reference height.
    pub nms_radius_h: f64,
    /// Inference: how instances are formed.
    pub clustering: Clustering,
    /// Offset clustering: moved points within this radius (× height) count to a point's density.
    pub vote_radius_h: f64,
    /// Offset clustering: a peak needs at least this many moved points within the vote radius.
    pub vote_min_density: usize,
    /// Offset clustering: peaks closer than this (× height) are one block.
    pub vote_nms_h: f64,
    /// Offset clustering: a moved point joins the nearest peak within this (× height).
    pub vote_join_h: f64,
    /// Region clustering: nearest block points each point may link to.
    pub region_neighbours: usize,
    /// Region clustering: … within this distance (× height).
    pub region_link_h: f64,
    /// Region clustering: linked points whose moved positions agree within this (× height) start in one region.
    pub region_agree_h: f64,
    /// Region clustering: linked regions whose mean moved positions agree within this (× height) merge.
    pub region_merge_h: f64,
    /// Weight of the offset loss.
    pub offset_weight: f64,
    /// Training: weight each block point's offset loss by 1/√(points of its block in the
    /// tile), scaled to a mean of 1 over the tile's block points, so that a block seen by
    /// few points counts about as much as a well-seen one.
    pub offset_balance: bool,
    /// Inputs add each point's surface normal (from its [`NORMAL_K`] nearest points of the
    /// full-resolution cloud, turned upwards), so that the network sees the local shape of
    /// points its tile sample leaves out.
    pub normals: bool,
    /// Inference: a point joins a centre within this 3D distance (× reference height).
    pub join_radius_h: f64,
    /// Inference: … and within this embedding distance (squared).
    pub join_embedding: f32,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            backbone: Backbone::EdgeConv,
            k: 16,
            dilation: 4,
            points_per_tile: 2048,
            tile_size_h: 3.0,
            tile_overlap_h: 1.0,
            ref_height_m: 2.0,
            width: 64,
            embed_dim: 32,
            pairs_per_point: 32,
            push_radius_h: 1.0,
            score_radius_h: 0.5,
            centre_threshold: 0.6,
            nms_radius_h: 0.4,
            clustering: Clustering::Offset,
            vote_radius_h: 0.1,
            vote_min_density: 10,
            vote_nms_h: 0.3,
            vote_join_h: 0.35,
            region_neighbours: 8,
            region_link_h: 0.15,
            region_agree_h: 0.08,
            region_merge_h: 0.5,
            offset_weight: 2.0,
            offset_balance: false,
            normals: false,
            join_radius_h: 0.8,
            join_embedding: 1.0,
        }
    }
}

/// Neighbours of the normals fed to the network ([`SegmentConfig::normals`]).
pub const NORMAL_K: usize = 12;

impl SegmentConfig {
    /// Input features per point without normals: x, y, z (tile-local, / reference height)
    /// and the sensor (UAV, MBES) one-hot.
    pub const INPUTS: usize = 5;

    /// Input features per point of this config: [`Self::INPUTS`], then the normal's x, y, z
    /// where [`Self::normals`] is set.
    pub fn inputs(&self) -> usize {
        Self::INPUTS + if self.normals { 3 } else { 0 }
    }
}

/// Normals for the network's input: PCA of the `NORMAL_K` nearest points, each turned to
/// point upwards (its sign is all a network can use consistently); empty where `points`
/// has fewer than 3.
pub fn input_normals(points: &[glam::Vec3]) -> Vec<glam::Vec3> {
    crate::pose::normals::estimate_normals(points, NORMAL_K).map(|n| n.into_iter().map(upwards).collect()).unwrap_or_default()
}

/// A normal turned to point upwards (z ≥ 0), as the network takes it.
pub fn upwards(v: glam::Vec3) -> glam::Vec3 {
    if v.z < 0.0 { -v } else { v }
}
