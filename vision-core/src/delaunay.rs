//! The triangulation-consistency predictor of paper 000 (section III-B, "Triangulation").
//!
//! Features on one rigid body keep their neighbourhood relations over a short motion. The
//! predictor builds the Delaunay triangulation of the features at time `t` (with spade), moves
//! its vertices to their positions at `t + 1`, and looks for edge intersections: a Delaunay edge
//! whose segment at `t + 1` intersects another edge of the same triangulation gets belief
//! [`VIOLATED`] (0), every other Delaunay edge gets [`CONSISTENT`] (1). Pairs of features that are
//! not joined by a Delaunay edge at `t` are not judged and not returned: the paper defines the
//! predictor on the edges only, and in its product of predictor beliefs a pair this predictor
//! does not judge keeps the factor 1.
//!
//! # What "intersects" means
//!
//! Two edges conflict when their closed segments at `t + 1` share a point other than the
//! position of a vertex they share. So a proper crossing conflicts, and so does a vertex that
//! lands exactly on another edge, two vertices that land on the same spot, and two edges of one
//! vertex that fold onto each other (collinear, same direction); two edges that only meet at
//! their common vertex do not. The test is exact: Shewchuk's adaptive orientation predicate
//! (the `robust` crate that spade uses) on the `f64` values of the `f32` inputs, and coordinate
//! comparisons, no tolerance.
//!
//! # Fast and exact
//!
//! Checking every edge against every other is `O(E²)`. Instead, pairs of edges with a common
//! vertex are checked per vertex (only edges whose directions have the same coordinate signs
//! can fold onto each other), and vertex-disjoint pairs on a uniform grid over the segments at
//! `t + 1`, with about one cell per edge. A short segment (bounding box over at most 4 cells) is
//! listed in every cell of its box, and two short ones are tested only in the cell of the
//! lower-left corner of their boxes' overlap, so once, and only when the boxes overlap (which
//! any two touching segments' boxes do). A long segment is listed in the cells it passes
//! through (row by row, widened by a relative margin far above rounding) and tested in every
//! cell it shares with another. The result is the same as the brute-force check, pair for pair
//! (a proptest checks it against an `O(E²)` oracle); with the short motions of tracked features
//! the work is about linear. The grid is made coarser while the listing would exceed
//! [`GRID_ENTRIES_PER_EDGE`] entries per edge, so wild motion (many long segments) degrades
//! towards the brute-force cost, never to more memory.
//!
//! A cheaper criterion, "no triangle flips orientation", is not used for the paper's semantics:
//! it is not equivalent to "no crossing". A hull vertex can fold into the neighbouring triangle
//! (its one triangle flips, no edge crosses), and a long strip of triangles can wrap over itself
//! with every triangle keeping its orientation. [`TriangulationParams::flipped_triangles`] adds
//! the flip test on top (off by default, as in the paper).
//!
//! # Degenerate input
//!
//! Fewer than two distinct points give no edge; two give one edge (consistent); collinear
//! points give the chain of edges along the line (spade's degenerate triangulation). A feature
//! at exactly the same position at `t` as an earlier one is not a vertex: it gets no edge and is
//! listed by [`TriangulationConsistency::duplicates`]. Non-finite coordinates, coordinates that
//! spade cannot triangulate exactly (magnitude below 2⁻¹⁴² but not zero) and mismatched slice
//! lengths are errors.
//!
//! # Example
//! ```
//! use vision_core::delaunay::{TriangulationConsistency, TriangulationParams, VIOLATED};
//! // A square with its centre; the centre jumps far outside between the frames.
//! let at_t = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [5.0, 5.0]];
//! let mut at_t1 = at_t;
//! at_t1[4] = [25.0, 5.0];
//! let mut predictor = TriangulationConsistency::new(TriangulationParams::default());
//! let mut edges = Vec::new();
//! predictor.edges(&at_t, &at_t1, &mut edges).unwrap();
//! assert_eq!(edges.len(), 8);
//! // The edges from the centre to the two left corners now cross the square's right side.
//! let broken = |i: u32, j: u32| edges.iter().any(|&e| e == (i, j, VIOLATED));
//! assert!(broken(0, 4) && broken(3, 4) && broken(1, 2));
//! ```

use core::cmp::Ordering;
use core::fmt;

use spade::{DelaunayTriangulation, Point2, Triangulation};
use std::vec::Vec;

/// Largest accepted coordinate magnitude (px). Fuzz finding: positions near `f32::MAX` made the
/// crossing grid's cell indices overflow.
pub const MAX_COORDINATE: f32 = 1e7;

/// Belief of an edge that crosses no other edge at `t + 1`.
pub const CONSISTENT: f32 = 1.0;
/// Belief of an edge that intersects another edge at `t + 1`.
pub const VIOLATED: f32 = 0.0;
/// Most grid entries (segment-in-cell listings) per edge before the grid is made coarser.
pub const GRID_ENTRIES_PER_EDGE: usize = 16;
/// The grid has about this many cells per edge at most.
const CELLS_PER_EDGE: f64 = 1.0;

/// Options of the predictor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TriangulationParams {
    /// Also mark the three edges of every Delaunay triangle whose orientation at `t + 1` is
    /// reversed or degenerate (a fold without a crossing, e.g. a hull vertex moving into its
    /// neighbour triangle). Default `false`: the paper's edge-intersection test only.
    pub flipped_triangles: bool,
}

/// Why the predictor could not run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DelaunayError {
    /// `at_t` and `at_t1` have different lengths.
    LengthMismatch {
        /// Length of `at_t`.
        at_t: usize,
        /// Length of `at_t1`.
        at_t1: usize,
    },
    /// A coordinate is NaN or infinite.
    NonFinite {
        /// Feature index.
        index: usize,
        /// `0` for `at_t`, `1` for `at_t1`.
        frame: u8,
    },
    /// A coordinate is beyond [`MAX_COORDINATE`] in magnitude: no image is that large, and the
    /// crossing grid would need more cells than it can index.
    OutOfRange {
        /// Feature index.
        index: usize,
        /// `0` for `at_t`, `1` for `at_t1`.
        frame: u8,
    },
    /// A coordinate is non-zero but smaller in magnitude than spade's exact predicates allow
    /// (`spade::MIN_ALLOWED_VALUE`, 2⁻¹⁴²).
    TooSmall {
        /// Feature index.
        index: usize,
    },
    /// More features than `u32` indices.
    TooMany {
        /// Number of features.
        len: usize,
    },
}

impl fmt::Display for DelaunayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LengthMismatch { at_t, at_t1 } => {
                write!(f, "triangulation: {at_t} positions at t but {at_t1} at t+1")
            }
            Self::NonFinite { index, frame } => write!(
                f,
                "triangulation: feature {index} has a non-finite position at t+{frame}"
            ),
            Self::OutOfRange { index, frame } => write!(
                f,
                "triangulation: feature {index} lies beyond {MAX_COORDINATE} px at t+{frame}"
            ),
            Self::TooSmall { index } => write!(
                f,
                "triangulation: feature {index} has a coordinate too small for exact predicates"
            ),
            Self::TooMany { len } => write!(f, "triangulation: {len} features exceed u32 indices"),
        }
    }
}

impl core::error::Error for DelaunayError {}

/// Axis-aligned box `[min_x, min_y, max_x, max_y]` of a segment.
type Bbox = [f64; 4];

/// Reusable triangulation-consistency predictor: owns the triangulation (cleared and refilled,
/// keeping spade's arrays), the grid and all scratch, so repeated calls reuse their buffers.
#[derive(Debug, Clone, Default)]
pub struct TriangulationConsistency {
    params: TriangulationParams,
    tri: DelaunayTriangulation<Point2<f64>>,
    /// Morton key (high 32 bits) and feature index (low 32 bits), sorted: the insertion order.
    order: Vec<u64>,
    /// Feature of each triangulation vertex, by vertex index.
    vertex_feature: Vec<u32>,
    /// Feature pair of each edge (`i < j`), indexed like spade's undirected edges.
    edge_ends: Vec<[u32; 2]>,
    violated: Vec<bool>,
    duplicates: Vec<u32>,
    /// Inner faces at `t`: features (counter-clockwise) and edge indices.
    faces: Vec<([u32; 3], [u32; 3])>,
    grid: SegmentGrid,
}

impl TriangulationConsistency {
    /// A predictor (buffers are sized at the first call).
    #[must_use]
    pub fn new(params: TriangulationParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// The options.
    #[must_use]
    pub fn params(&self) -> &TriangulationParams {
        &self.params
    }

    /// Features left out of the last triangulation because a feature with a smaller index had
    /// exactly the same position at `t` (ascending).
    #[must_use]
    pub fn duplicates(&self) -> &[u32] {
        &self.duplicates
    }

    /// Judges every Delaunay edge of the features at `t`: `out` is cleared and receives one
    /// `(i, j, belief)` per edge with `i < j` feature indices and belief [`CONSISTENT`] or
    /// [`VIOLATED`], in spade's edge order (deterministic for equal input).
    ///
    /// # Errors
    /// [`DelaunayError::LengthMismatch`], [`DelaunayError::NonFinite`],
    /// [`DelaunayError::TooSmall`], [`DelaunayError::TooMany`]; `out` is left empty.
    pub fn edges(
        &mut self,
        at_t: &[[f32; 2]],
        at_t1: &[[f32; 2]],
        out: &mut Vec<(u32, u32, f32)>,
    ) -> Result<(), DelaunayError> {
        out.clear();
        validate(at_t, at_t1)?;
        self.triangulate(at_t)?;
        let p1 = |i: u32| point(at_t1[i as usize]);
        self.grid
            .mark_conflicts(&self.edge_ends, &p1, &mut self.violated);
        if self.params.flipped_triangles {
            self.mark_flips(at_t1);
        }
        out.extend(
            self.edge_ends
                .iter()
                .zip(&self.violated)
                .map(|(&[i, j], &bad)| (i, j, if bad { VIOLATED } else { CONSISTENT })),
        );
        Ok(())
    }

    /// Builds the triangulation at `t` (inserting along a Morton curve, so each insertion's walk
    /// from the previous vertex is short) and fills `edge_ends`, `duplicates`, `faces`; clears
    /// `violated`.
    fn triangulate(&mut self, at_t: &[[f32; 2]]) -> Result<(), DelaunayError> {
        morton_order(at_t, &mut self.order);
        self.tri.clear();
        self.vertex_feature.clear();
        self.duplicates.clear();
        for &key in &self.order {
            let i = key as u32;
            let before = self.tri.num_vertices();
            let p = point(at_t[i as usize]);
            if self.tri.insert(Point2::new(p[0], p[1])).is_err() {
                // Validated before; only a coordinate spade cannot take gets here.
                return Err(DelaunayError::TooSmall { index: i as usize });
            }
            if self.tri.num_vertices() > before {
                self.vertex_feature.push(i);
            } else {
                // Same key order puts the smaller index first, which stays the vertex.
                self.duplicates.push(i);
            }
        }
        self.duplicates.sort_unstable();
        let feature =
            |v: spade::handles::VertexHandle<'_, Point2<f64>>| self.vertex_feature[v.fix().index()];
        self.edge_ends.clear();
        self.edge_ends.extend(self.tri.undirected_edges().map(|e| {
            let [a, b] = e.vertices();
            let (i, j) = (feature(a), feature(b));
            [i.min(j), i.max(j)]
        }));
        self.violated.clear();
        self.violated.resize(self.edge_ends.len(), false);
        self.faces.clear();
        if self.params.flipped_triangles {
            self.faces.extend(self.tri.inner_faces().map(|f| {
                let [a, b, c] = f.adjacent_edges();
                let [u, v, w] = f.vertices();
                let edge = |e: spade::handles::DirectedEdgeHandle<'_, Point2<f64>, (), (), ()>| {
                    e.as_undirected().index() as u32
                };
                (
                    [feature(u), feature(v), feature(w)],
                    [edge(a), edge(b), edge(c)],
                )
            }));
        }
        Ok(())
    }

    /// Marks the edges of every triangle that is not counter-clockwise at `t + 1` (spade's
    /// inner faces are counter-clockwise at `t`).
    fn mark_flips(&mut self, at_t1: &[[f32; 2]]) {
        for &([a, b, c], edges) in &self.faces {
            let (pa, pb, pc) = (
                point(at_t1[a as usize]),
                point(at_t1[b as usize]),
                point(at_t1[c as usize]),
            );
            if orient(pa, pb, pc) != Ordering::Greater {
                for e in edges {
                    self.violated[e as usize] = true;
                }
            }
        }
    }
}

/// Checks lengths and finiteness.
fn validate(at_t: &[[f32; 2]], at_t1: &[[f32; 2]]) -> Result<(), DelaunayError> {
    if at_t.len() != at_t1.len() {
        return Err(DelaunayError::LengthMismatch {
            at_t: at_t.len(),
            at_t1: at_t1.len(),
        });
    }
    if u32::try_from(at_t.len()).is_err() {
        return Err(DelaunayError::TooMany { len: at_t.len() });
    }
    for (frame, pts) in [(0u8, at_t), (1, at_t1)] {
        if let Some(index) = pts
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(DelaunayError::NonFinite { index, frame });
        }
        if let Some(index) = pts
            .iter()
            .position(|p| p[0].abs() > MAX_COORDINATE || p[1].abs() > MAX_COORDINATE)
        {
            return Err(DelaunayError::OutOfRange { index, frame });
        }
    }
    if let Some(index) = at_t
        .iter()
        .position(|p| p.iter().any(|&c| spade::validate_coordinate(c).is_err()))
    {
        return Err(DelaunayError::TooSmall { index });
    }
    Ok(())
}

/// Bits of each quantised coordinate in the Morton key.
const MORTON_BITS: u32 = 16;

/// Fills `order` with `(morton key << 32) | index` of every point, sorted.
fn morton_order(pts: &[[f32; 2]], order: &mut Vec<u64>) {
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    for p in pts {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let span = f64::from(hi[0]) - f64::from(lo[0]);
    let span = span.max(f64::from(hi[1]) - f64::from(lo[1]));
    let top = f64::from((1u32 << MORTON_BITS) - 1);
    let scale = if span > 0.0 { top / span } else { 0.0 };
    let quantise = |v: f32, o: f32| ((f64::from(v) - f64::from(o)) * scale).clamp(0.0, top) as u32;
    order.clear();
    order.extend(pts.iter().enumerate().map(|(i, p)| {
        let key = spread_bits(quantise(p[0], lo[0])) | (spread_bits(quantise(p[1], lo[1])) << 1);
        (u64::from(key) << 32) | i as u64
    }));
    order.sort_unstable();
}

/// Interleaves zeros between the low 16 bits of `v`.
#[inline]
fn spread_bits(v: u32) -> u32 {
    let mut v = v & 0xffff;
    v = (v | (v << 8)) & 0x00ff_00ff;
    v = (v | (v << 4)) & 0x0f0f_0f0f;
    v = (v | (v << 2)) & 0x3333_3333;
    (v | (v << 1)) & 0x5555_5555
}

#[inline]
fn point(p: [f32; 2]) -> [f64; 2] {
    [f64::from(p[0]), f64::from(p[1])]
}

/// Exact sign of the orientation of `(a, b, c)`: `Greater` when counter-clockwise (y up).
#[inline]
fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Ordering {
    let coord = |p: [f64; 2]| robust::Coord { x: p[0], y: p[1] };
    let d = robust::orient2d(coord(a), coord(b), coord(c));
    d.partial_cmp(&0.0).unwrap_or(Ordering::Equal)
}

/// `c` lies in the bounding box of `a`, `b` (with collinearity known, on the segment).
#[inline]
fn in_box(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> bool {
    a[0].min(b[0]) <= c[0]
        && c[0] <= a[0].max(b[0])
        && a[1].min(b[1]) <= c[1]
        && c[1] <= a[1].max(b[1])
}

/// Whether the closed segments `[p, q]` and `[r, s]` share a point.
fn segments_touch(p: [f64; 2], q: [f64; 2], r: [f64; 2], s: [f64; 2]) -> bool {
    let (o1, o2) = (orient(p, q, r), orient(p, q, s));
    let (o3, o4) = (orient(r, s, p), orient(r, s, q));
    let opposite =
        |a: Ordering, b: Ordering| a != Ordering::Equal && b != Ordering::Equal && a != b;
    if opposite(o1, o2) && opposite(o3, o4) {
        return true;
    }
    (o1 == Ordering::Equal && in_box(p, q, r))
        || (o2 == Ordering::Equal && in_box(p, q, s))
        || (o3 == Ordering::Equal && in_box(r, s, p))
        || (o4 == Ordering::Equal && in_box(r, s, q))
}

/// Whether `[v, x]` and `[v, y]` share a point other than `v`: both non-degenerate, collinear and
/// pointing the same way from `v`.
fn fold_onto(v: [f64; 2], x: [f64; 2], y: [f64; 2]) -> bool {
    if x == v || y == v {
        return false;
    }
    // Collinear and non-zero: the same direction iff each coordinate moves the same way (exact);
    // the comparisons first, as they reject most pairs without the orientation predicate.
    let dir = |a: f64, b: f64| a.partial_cmp(&b).unwrap_or(Ordering::Equal);
    dir(x[0], v[0]) == dir(y[0], v[0])
        && dir(x[1], v[1]) == dir(y[1], v[1])
        && orient(v, x, y) == Ordering::Equal
}

/// Whether edges `e` and `f` (feature pairs, distinct edges) conflict at the positions `pos`:
/// the definition, as the oracle uses it; the grid (vertex-disjoint pairs) and `mark_folds`
/// (pairs with a common vertex) split it.
#[cfg(test)]
fn conflict(e: [u32; 2], f: [u32; 2], pos: &impl Fn(u32) -> [f64; 2]) -> bool {
    let shared = if e[0] == f[0] || e[0] == f[1] {
        Some(e[0])
    } else if e[1] == f[0] || e[1] == f[1] {
        Some(e[1])
    } else {
        None
    };
    match shared {
        Some(v) => {
            let other = |g: [u32; 2]| if g[0] == v { g[1] } else { g[0] };
            fold_onto(pos(v), pos(other(e)), pos(other(f)))
        }
        None => segments_touch(pos(e[0]), pos(e[1]), pos(f[0]), pos(f[1])),
    }
}

/// The `O(E²)` oracle: marks every edge that conflicts with another one.
#[cfg(test)]
fn mark_conflicts_brute(edges: &[[u32; 2]], pos: &impl Fn(u32) -> [f64; 2], violated: &mut [bool]) {
    for a in 0..edges.len() {
        for b in a + 1..edges.len() {
            if conflict(edges[a], edges[b], pos) {
                violated[a] = true;
                violated[b] = true;
            }
        }
    }
}

/// Uniform grid over the segments at `t + 1`: a short segment listed in the cells of its box, a
/// long one in the cells it passes through (row by row, with a margin), as cell lists (CSR).
#[derive(Debug, Clone, Default)]
struct SegmentGrid {
    boxes: Vec<Bbox>,
    /// `(cell, segment)` listings, in segment order.
    spans: Vec<(u32, u32)>,
    /// Whether each segment is listed in every cell of its bounding box (short segments) rather
    /// than in the cells it passes through.
    boxed: Vec<bool>,
    /// Cell range `[c0, r0, c1, r1]` of each segment's bounding box.
    ranges: Vec<[u32; 4]>,
    /// `cell_start[c]..cell_start[c + 1]` indexes `items` for cell `c`.
    cell_start: Vec<usize>,
    items: Vec<u32>,
    /// `vertex_start[v]..vertex_start[v + 1]` indexes `vertex_edges` (direction class, edge) of
    /// vertex `v`.
    vertex_start: Vec<usize>,
    vertex_edges: Vec<(u8, u32)>,
}

/// Placement of the grid.
#[derive(Debug, Clone, Copy)]
struct GridFrame {
    origin: [f64; 2],
    cell: f64,
    /// `1 / cell` (a multiplication keeps the cell index monotone, as a division would).
    inv_cell: f64,
    cols: usize,
    rows: usize,
}

/// Relative slack of the row/column ranges a segment is listed in, far above the rounding of
/// the few operations that compute them, so the listing covers every cell the exact segment
/// touches.
const LIST_MARGIN_REL: f64 = 1e-9;
/// Segments whose bounding box covers at most this many cells are listed in all of them.
const BOX_LISTING_CELLS: usize = 4;

impl GridFrame {
    /// Column or row of coordinate `v` along `axis` (monotone; clamped to the grid).
    #[inline]
    fn index(&self, v: f64, axis: usize) -> u32 {
        let last = if axis == 0 { self.cols } else { self.rows } - 1;
        let k = (v - self.origin[axis]) * self.inv_cell;
        // Clamped in floating point, so the conversion is a plain truncation (the floor, as
        // `k ≥ 0`); negatives and NaN go to 0.
        if k >= 0.0 {
            k.min(last as f64) as u32
        } else {
            0
        }
    }
}

impl SegmentGrid {
    /// Sets `violated[e]` for every edge that conflicts with another (same result as the
    /// brute-force oracle).
    fn mark_conflicts(
        &mut self,
        edges: &[[u32; 2]],
        pos: &impl Fn(u32) -> [f64; 2],
        violated: &mut [bool],
    ) {
        if edges.len() < 2 {
            return;
        }
        self.boxes.clear();
        self.boxes.extend(edges.iter().map(|&[i, j]| {
            let (a, b) = (pos(i), pos(j));
            [
                a[0].min(b[0]),
                a[1].min(b[1]),
                a[0].max(b[0]),
                a[1].max(b[1]),
            ]
        }));
        let mut frame = self.frame();
        while !self.list(edges, pos, &frame, edges.len() * GRID_ENTRIES_PER_EDGE) {
            frame = coarser(frame);
        }
        for c in 0..frame.cols * frame.rows {
            let cell = &self.items[self.cell_start[c]..self.cell_start[c + 1]];
            let here = [(c % frame.cols) as u32, (c / frame.cols) as u32];
            for (k, &a) in cell.iter().enumerate() {
                let a = a as usize;
                let (ra, ea) = (self.ranges[a], edges[a]);
                for &b in &cell[k + 1..] {
                    let b = b as usize;
                    if violated[a] && violated[b] {
                        continue;
                    }
                    // Two box-listed segments share the cell of their box overlap's lower-left
                    // corner (cell indices are monotone, so it is the larger of their first
                    // cells): test them there only. A pair with a long segment is tested in
                    // each cell the two share (the answer is the same).
                    let rb = self.ranges[b];
                    if self.boxed[a]
                        && self.boxed[b]
                        && (ra[0].max(rb[0]) != here[0] || ra[1].max(rb[1]) != here[1])
                    {
                        continue;
                    }
                    let eb = edges[b];
                    if ea[0] == eb[0] || ea[0] == eb[1] || ea[1] == eb[0] || ea[1] == eb[1] {
                        continue; // edges of one vertex: `mark_folds`
                    }
                    let (ba, bb) = (self.boxes[a], self.boxes[b]);
                    if ba[0] > bb[2] || bb[0] > ba[2] || ba[1] > bb[3] || bb[1] > ba[3] {
                        continue;
                    }
                    if segments_touch(pos(ea[0]), pos(ea[1]), pos(eb[0]), pos(eb[1])) {
                        violated[a] = true;
                        violated[b] = true;
                    }
                }
            }
        }
        self.mark_folds(edges, pos, violated);
    }

    /// Marks pairs of edges of one vertex that fold onto each other at `t + 1`: per vertex, its
    /// edges grouped by the signs of their direction (a fold needs equal signs), and the
    /// collinearity test only within a group.
    fn mark_folds(
        &mut self,
        edges: &[[u32; 2]],
        pos: &impl Fn(u32) -> [f64; 2],
        violated: &mut [bool],
    ) {
        let vertices = edges.iter().map(|e| e[1] as usize + 1).max().unwrap_or(0);
        self.vertex_start.clear();
        self.vertex_start.resize(vertices + 1, 0);
        for e in edges {
            self.vertex_start[e[0] as usize + 1] += 1;
            self.vertex_start[e[1] as usize + 1] += 1;
        }
        for v in 0..vertices {
            self.vertex_start[v + 1] += self.vertex_start[v];
        }
        self.vertex_edges.clear();
        self.vertex_edges.resize(2 * edges.len(), (0, 0));
        for (k, e) in edges.iter().enumerate().rev() {
            for (v, other) in [(e[0], e[1]), (e[1], e[0])] {
                let (pv, po) = (pos(v), pos(other));
                let sign = |a: f64, b: f64| match a.partial_cmp(&b) {
                    Some(Ordering::Less) => 0u8,
                    Some(Ordering::Equal) | None => 1,
                    Some(Ordering::Greater) => 2,
                };
                let class = 3 * sign(po[0], pv[0]) + sign(po[1], pv[1]);
                let slot = &mut self.vertex_start[v as usize + 1];
                *slot -= 1;
                self.vertex_edges[*slot] = (class, k as u32);
            }
        }
        self.vertex_start.rotate_left(1);
        self.vertex_start[vertices] = self.vertex_edges.len();
        for v in 0..vertices {
            let list = &mut self.vertex_edges[self.vertex_start[v]..self.vertex_start[v + 1]];
            list.sort_unstable();
            // Class 4 (both signs equal) is a zero-length edge: it folds onto nothing.
            for (i, &(class, a)) in list.iter().enumerate() {
                if class == 4 {
                    continue;
                }
                for &(other_class, b) in &list[i + 1..] {
                    if other_class != class {
                        break;
                    }
                    let (a, b) = (a as usize, b as usize);
                    if violated[a] && violated[b] {
                        continue;
                    }
                    let end = |e: [u32; 2]| if e[0] == v as u32 { e[1] } else { e[0] };
                    if fold_onto(pos(v as u32), pos(end(edges[a])), pos(end(edges[b]))) {
                        violated[a] = true;
                        violated[b] = true;
                    }
                }
            }
        }
    }

    /// Grid over all boxes with about `CELLS_PER_EDGE` cells per segment.
    fn frame(&self) -> GridFrame {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for b in &self.boxes {
            lo = [lo[0].min(b[0]), lo[1].min(b[1])];
            hi = [hi[0].max(b[2]), hi[1].max(b[3])];
        }
        let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
        let target_cells = (self.boxes.len() as f64 * CELLS_PER_EDGE).max(1.0);
        // No more than `target_cells` cells along either side: a thin, long cloud (one side
        // many orders below the other) would otherwise get a cell far below its long side's
        // share, and a segment along it millions of cells (fuzz finding, a 10 s timeout).
        let cell = if w > 0.0 && h > 0.0 {
            (w * h / target_cells).sqrt()
        } else {
            0.0
        }
        .max(w.max(h) / target_cells);
        if !(cell > 0.0 && cell.is_finite()) {
            // Every endpoint at one spot: one cell, the brute-force check.
            return GridFrame {
                origin: lo,
                cell: 1.0,
                inv_cell: 1.0,
                cols: 1,
                rows: 1,
            };
        }
        let side = |len: f64| ((len / cell).floor() as usize).saturating_add(1);
        GridFrame {
            origin: lo,
            cell,
            inv_cell: 1.0 / cell,
            cols: side(w),
            rows: side(h),
        }
    }

    /// Lists every segment in the cells it passes through; `false` (nothing listed) when that
    /// takes more than `budget` entries on a grid of more than one cell.
    fn list(
        &mut self,
        edges: &[[u32; 2]],
        pos: &impl Fn(u32) -> [f64; 2],
        frame: &GridFrame,
        budget: usize,
    ) -> bool {
        self.spans.clear();
        self.boxed.clear();
        self.ranges.clear();
        let single = frame.cols * frame.rows == 1;
        for (s, &[i, j]) in edges.iter().enumerate() {
            let (a, b) = (pos(i), pos(j));
            let bx = self.boxes[s];
            let ([c0, r0], [c1, r1]) = (
                [frame.index(bx[0], 0), frame.index(bx[1], 1)],
                [frame.index(bx[2], 0), frame.index(bx[3], 1)],
            );
            // In usize: a box can span the whole u32 index range.
            let boxed = ((c1 - c0) as usize + 1).saturating_mul((r1 - r0) as usize + 1)
                <= BOX_LISTING_CELLS;
            self.boxed.push(boxed);
            self.ranges.push([c0, r0, c1, r1]);
            if boxed {
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        self.spans.push((r * frame.cols as u32 + c, s as u32));
                    }
                }
                continue;
            }
            let margin =
                LIST_MARGIN_REL * (frame.cell + a[0].abs() + a[1].abs() + b[0].abs() + b[1].abs());
            let (r0, r1) = (
                frame.index(bx[1] - margin, 1),
                frame.index(bx[3] + margin, 1),
            );
            for r in r0..=r1 {
                // The segment's x-range within this row (clamped to its box), widened.
                let (x_lo, x_hi) = if r0 == r1 || a[1] == b[1] {
                    (bx[0], bx[2])
                } else {
                    let row_lo = frame.origin[1] + f64::from(r) * frame.cell - margin;
                    let row_hi = row_lo + frame.cell + 2.0 * margin;
                    let x_at = |y: f64| {
                        a[0] + (y.clamp(bx[1], bx[3]) - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
                    };
                    let (xa, xb) = (x_at(row_lo), x_at(row_hi));
                    (xa.min(xb).max(bx[0]), xa.max(xb).min(bx[2]))
                };
                let (c0, c1) = (frame.index(x_lo - margin, 0), frame.index(x_hi + margin, 0));
                for c in c0..=c1 {
                    self.spans.push((r * frame.cols as u32 + c, s as u32));
                }
                // Give up on this grid as soon as it is over budget, not after the segment.
                if self.spans.len() > budget && !single {
                    return false;
                }
            }
            if self.spans.len() > budget && !single {
                return false;
            }
        }
        let cells = frame.cols * frame.rows;
        self.cell_start.clear();
        self.cell_start.resize(cells + 1, 0);
        for &(c, _) in &self.spans {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.items.clear();
        self.items.resize(self.spans.len(), 0);
        // Fill each cell from its end downwards; afterwards `cell_start[c + 1]` holds cell c's
        // start, so shift by one.
        for &(c, s) in self.spans.iter().rev() {
            let slot = &mut self.cell_start[c as usize + 1];
            *slot -= 1;
            self.items[*slot] = s;
        }
        self.cell_start.rotate_left(1);
        self.cell_start[cells] = self.spans.len();
        true
    }
}

/// The same grid with cells twice as large.
fn coarser(f: GridFrame) -> GridFrame {
    GridFrame {
        origin: f.origin,
        cell: f.cell * 2.0,
        inv_cell: f.inv_cell * 0.5,
        cols: f.cols.div_ceil(2),
        rows: f.rows.div_ceil(2),
    }
}

#[cfg(test)]
mod tests {
    /// Fuzz finding (feature_graph): coordinates near `f32::MAX` overflowed the grid indices.
    #[test]
    fn huge_coordinates_are_refused() {
        let mut p = TriangulationConsistency::new(TriangulationParams::default());
        let at_t = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]];
        let at_t1 = [[0.0, 0.0], [3.0e38, 0.0], [0.0, -3.0e38]];
        let mut out = Vec::new();
        assert_eq!(
            p.edges(&at_t, &at_t1, &mut out),
            Err(DelaunayError::OutOfRange { index: 1, frame: 1 })
        );
        assert!(out.is_empty());
    }

    use super::*;
    use proptest::prelude::*;
    use std::vec;

    fn run(
        at_t: &[[f32; 2]],
        at_t1: &[[f32; 2]],
        params: TriangulationParams,
    ) -> Vec<(u32, u32, f32)> {
        let mut p = TriangulationConsistency::new(params);
        let mut out = Vec::new();
        p.edges(at_t, at_t1, &mut out).unwrap();
        out
    }

    fn violated(edges: &[(u32, u32, f32)]) -> Vec<(u32, u32)> {
        let mut v: Vec<_> = edges
            .iter()
            .filter(|e| e.2 == VIOLATED)
            .map(|e| (e.0, e.1))
            .collect();
        v.sort_unstable();
        v
    }

    /// A jittered grid of `n` points (no duplicates, in general position).
    fn scatter(n: usize, seed: u64) -> Vec<[f32; 2]> {
        let mut s = seed | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f32 / (1u64 << 53) as f32
        };
        (0..n).map(|_| [640.0 * next(), 480.0 * next()]).collect()
    }

    #[test]
    fn rigid_motions_keep_every_edge() {
        let at_t = scatter(200, 3);
        let (s, c) = 0.3f32.sin_cos();
        let at_t1: Vec<[f32; 2]> = at_t
            .iter()
            .map(|p| {
                [
                    1.1 * (c * p[0] - s * p[1]) + 20.0,
                    1.1 * (s * p[0] + c * p[1]) - 7.0,
                ]
            })
            .collect();
        let edges = run(
            &at_t,
            &at_t1,
            TriangulationParams {
                flipped_triangles: true,
            },
        );
        assert!(edges.len() > 500);
        assert!(violated(&edges).is_empty());
        assert!(edges.iter().all(|e| e.0 < e.1));
    }

    #[test]
    fn a_mirrored_frame_flips_every_triangle_but_crosses_nothing() {
        let at_t = scatter(50, 5);
        let at_t1: Vec<[f32; 2]> = at_t.iter().map(|p| [-p[0], p[1]]).collect();
        assert!(violated(&run(&at_t, &at_t1, TriangulationParams::default())).is_empty());
        let with_flips = run(
            &at_t,
            &at_t1,
            TriangulationParams {
                flipped_triangles: true,
            },
        );
        assert_eq!(violated(&with_flips).len(), with_flips.len());
    }

    #[test]
    fn a_jumping_feature_breaks_its_edges_and_the_ones_it_crosses() {
        let at_t = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [5.0, 5.0],
        ];
        let mut at_t1 = at_t;
        at_t1[4] = [25.0, 5.0];
        let edges = run(&at_t, &at_t1, TriangulationParams::default());
        assert_eq!(violated(&edges), vec![(0, 4), (1, 2), (3, 4)]);
    }

    #[test]
    fn a_hull_vertex_folding_in_is_a_flip_not_a_crossing() {
        // Square plus an ear below its bottom side; the ear vertex moves into the square.
        let at_t = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [5.0, -3.0],
        ];
        let mut at_t1 = at_t;
        at_t1[4] = [5.0, 3.0];
        let plain = run(&at_t, &at_t1, TriangulationParams::default());
        assert!(violated(&plain).is_empty());
        let flips = run(
            &at_t,
            &at_t1,
            TriangulationParams {
                flipped_triangles: true,
            },
        );
        assert_eq!(violated(&flips), vec![(0, 1), (0, 4), (1, 4)]);
    }

    #[test]
    fn touching_and_folding_count_shared_endpoints_do_not() {
        let pos = |p: &'static [[f64; 2]]| move |i: u32| p[i as usize];
        // 0-1 horizontal; 2 lands exactly on it.
        let p = pos(&[[0.0, 0.0], [4.0, 0.0], [2.0, 0.0], [2.0, 3.0]]);
        assert!(conflict([0, 1], [2, 3], &p));
        // Shared endpoint 0, different directions: no conflict.
        let p = pos(&[[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]);
        assert!(!conflict([0, 1], [0, 2], &p));
        // Shared endpoint 0, collinear same way: fold.
        let p = pos(&[[0.0, 0.0], [4.0, 0.0], [2.0, 0.0]]);
        assert!(conflict([0, 1], [0, 2], &p));
        // Collinear opposite ways: meet at 0 only.
        let p = pos(&[[0.0, 0.0], [4.0, 0.0], [-2.0, 0.0]]);
        assert!(!conflict([0, 1], [0, 2], &p));
        // A degenerate edge (both ends at one spot) next to a shared endpoint.
        let p = pos(&[[0.0, 0.0], [0.0, 0.0], [3.0, 1.0]]);
        assert!(!conflict([0, 1], [0, 2], &p));
        // Two different features at one spot: their edges touch.
        let p = pos(&[[1.0, 1.0], [5.0, 1.0], [1.0, 1.0], [1.0, 5.0]]);
        assert!(conflict([0, 1], [2, 3], &p));
        // Disjoint parallel segments.
        let p = pos(&[[0.0, 0.0], [4.0, 0.0], [0.0, 1.0], [4.0, 1.0]]);
        assert!(!conflict([0, 1], [2, 3], &p));
        // Collinear, disjoint.
        let p = pos(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [4.0, 0.0]]);
        assert!(!conflict([0, 1], [2, 3], &p));
    }

    #[test]
    fn degenerate_inputs() {
        let params = TriangulationParams::default();
        assert!(run(&[], &[], params).is_empty());
        assert!(run(&[[1.0, 2.0]], &[[3.0, 4.0]], params).is_empty());
        assert_eq!(
            run(&[[0.0, 0.0], [1.0, 0.0]], &[[0.0, 0.0], [1.0, 0.0]], params),
            vec![(0, 1, 1.0)]
        );
        // Collinear: the chain along the line.
        let line: Vec<[f32; 2]> = (0..6).map(|i| [i as f32, 2.0 * i as f32]).collect();
        let mut edges: Vec<_> = run(&line, &line, params)
            .iter()
            .map(|e| (e.0, e.1))
            .collect();
        edges.sort_unstable();
        assert_eq!(edges, vec![(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]);
        // Collinear and reversed order at t + 1: the chain folds onto itself.
        let mut swapped = line.clone();
        swapped.swap(2, 3);
        assert!(!violated(&run(&line, &swapped, params)).is_empty());
        // All at one spot at t + 1.
        let spot = vec![[7.0f32, 7.0]; 5];
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.4]];
        let all = run(&square, &spot, params);
        assert_eq!(violated(&all).len(), all.len());
    }

    #[test]
    fn duplicates_are_listed_and_get_no_edges() {
        let at_t = [
            [0.0, 0.0],
            [4.0, 0.0],
            [0.0, 4.0],
            [4.0, 0.0],
            [4.0, 4.0],
            [0.0, 0.0],
        ];
        let mut p = TriangulationConsistency::new(TriangulationParams::default());
        let mut out = Vec::new();
        p.edges(&at_t, &at_t, &mut out).unwrap();
        assert_eq!(p.duplicates().len(), 2);
        assert_eq!(out.len(), 5);
        for &d in p.duplicates() {
            assert!(out.iter().all(|e| e.0 != d && e.1 != d));
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut p = TriangulationConsistency::new(TriangulationParams::default());
        let mut out = vec![(0, 0, 1.0)];
        let ok = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert_eq!(
            p.edges(&ok, &ok[..2], &mut out),
            Err(DelaunayError::LengthMismatch { at_t: 3, at_t1: 2 })
        );
        assert!(out.is_empty());
        let mut nan = ok;
        nan[1][1] = f32::NAN;
        assert_eq!(
            p.edges(&nan, &ok, &mut out),
            Err(DelaunayError::NonFinite { index: 1, frame: 0 })
        );
        let mut inf = ok;
        inf[2][0] = f32::INFINITY;
        assert_eq!(
            p.edges(&ok, &inf, &mut out),
            Err(DelaunayError::NonFinite { index: 2, frame: 1 })
        );
        let mut tiny = ok;
        tiny[2][0] = 1e-44;
        assert_eq!(
            p.edges(&tiny, &ok, &mut out),
            Err(DelaunayError::TooSmall { index: 2 })
        );
        // Still usable afterwards.
        p.edges(&ok, &ok, &mut out).unwrap();
        assert_eq!(out.len(), 3);
    }

    /// Runs the grid and the oracle on the Delaunay edges of `at_t` moved to `at_t1`.
    fn grid_equals_oracle(at_t: &[[f32; 2]], at_t1: &[[f32; 2]]) {
        let mut p = TriangulationConsistency::new(TriangulationParams::default());
        let mut out = Vec::new();
        p.edges(at_t, at_t1, &mut out).unwrap();
        let pos = |i: u32| point(at_t1[i as usize]);
        let mut oracle = vec![false; p.edge_ends.len()];
        mark_conflicts_brute(&p.edge_ends, &pos, &mut oracle);
        let fast: Vec<bool> = out.iter().map(|e| e.2 == VIOLATED).collect();
        assert_eq!(fast, oracle);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Small integer coordinates: many collinear, touching and coincident cases.
        #[test]
        fn grid_matches_brute_force_on_lattices(
            pts in prop::collection::vec(((0i8..12, 0i8..12), (-3i8..=3, -3i8..=3)), 3..80),
            jump in prop::collection::vec((0usize..80, (-12i8..24, -12i8..24)), 0..4),
        ) {
            let at_t: Vec<[f32; 2]> = pts.iter().map(|&((x, y), _)| [x.into(), y.into()]).collect();
            let mut at_t1: Vec<[f32; 2]> = pts
                .iter()
                .map(|&((x, y), (dx, dy))| [f32::from(x) + f32::from(dx) / 2.0, f32::from(y) + f32::from(dy) / 2.0])
                .collect();
            for (i, (x, y)) in jump {
                if let Some(p) = at_t1.get_mut(i) {
                    *p = [x.into(), y.into()];
                }
            }
            grid_equals_oracle(&at_t, &at_t1);
        }

        /// Real-valued scenes: small noise on a rigid motion plus a few far movers.
        #[test]
        fn grid_matches_brute_force_on_scatter(
            seed in any::<u64>(),
            n in 3usize..150,
            noise in 0.0f32..20.0,
            movers in prop::collection::vec((0usize..150, 0.0f32..640.0, 0.0f32..480.0), 0..6),
        ) {
            let at_t = scatter(n, seed);
            let jitter = scatter(n, seed ^ 0x9e37_79b9);
            let mut at_t1: Vec<[f32; 2]> = at_t
                .iter()
                .zip(&jitter)
                .map(|(p, j)| [p[0] + 3.0 + noise * (j[0] / 640.0 - 0.5), p[1] - 2.0 + noise * (j[1] / 480.0 - 0.5)])
                .collect();
            for (i, x, y) in movers {
                if let Some(p) = at_t1.get_mut(i) {
                    *p = [x, y];
                }
            }
            grid_equals_oracle(&at_t, &at_t1);
        }
    }

    /// Fuzz finding (feature_graph, a 10 s timeout): a cloud far longer than it is wide gave the
    /// segment grid cells sized for its area, so a segment along it spanned millions of cells.
    /// Such clouds are listed within the cell budget and agree with the oracle.
    #[test]
    fn thin_long_clouds_agree_with_the_oracle() {
        for spread in [1e-3f32, 1e-6, 0.0] {
            let at_t: Vec<[f32; 2]> = (0..40)
                .map(|i| [i as f32 * 2.5e5, (i % 3) as f32 * spread])
                .collect();
            let at_t1: Vec<[f32; 2]> = at_t
                .iter()
                .enumerate()
                .map(|(i, p)| [p[0] + if i % 7 == 0 { 4e5 } else { 1.0 }, p[1] + spread])
                .collect();
            grid_equals_oracle(&at_t, &at_t1);
        }
    }
}
