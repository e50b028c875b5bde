//! Felzenszwalb–Huttenlocher efficient graph-based segmentation (IJCV 2004) with scikit-image's
//! semantics (`skimage.segmentation.felzenszwalb`).
//!
//! The image is smoothed by a Gaussian of standard deviation `sigma` (truncated at 4 σ, SciPy's
//! `reflect` border: `d c b a | a b c d | d c b a`), each channel separately. Pixels are the nodes
//! of an 8-connected grid graph; an edge weighs the Euclidean distance between the smoothed colours
//! of its two pixels, with channel values in `0..=255`. Edges are taken in increasing weight, and
//! the edge `(a, b)` joins the components `A ∋ a`, `B ∋ b` when
//!
//! ```text
//! w(a, b) < min(Int(A) + k/|A|, Int(B) + k/|B|)
//! ```
//!
//! where `Int(C)` is the largest edge weight inside `C` (its minimum spanning tree) and `k` is
//! [`FelzenszwalbParams::scale`]. Afterwards, walking the sorted edges once more, an edge whose
//! two components differ and one of them has fewer than [`FelzenszwalbParams::min_size`] pixels
//! joins them. Labels are dense, `0..n`, numbered in raster order of each segment's first pixel.
//!
//! Matching scikit-image 0.26 (`_felzenszwalb_cython`): it converts `u8` to `[0, 1]` and divides
//! `scale` by 255, which is the same test as here with colours in `0..=255` and `k = scale`; it
//! compares with `<` (the paper's reference code with `<=`), so with `scale = 0` nothing merges
//! before the `min_size` pass; colour images use the colour distance directly (not the paper's
//! intersection of per-channel segmentations); gray images are one channel. Differences: we smooth
//! and weigh in `f32` (scikit-image in `f64`), and edges of equal weight are taken in a fixed
//! order (row by row; per row the right, down, down-right, then down-left neighbours, each left
//! to right), where scikit-image's `argsort` leaves it to its quicksort, so segmentations can
//! differ where weights tie or lie within rounding of a threshold. On the 640×480 scene of
//! `benches/benches/felzenszwalb.rs` all 530 segments are the same as scikit-image's.
//!
//! Speed: edges are bucketed by the top 11 bits of their `f32` weight as they are made, and each
//! bucket is then sorted in cache by a stable LSD radix sort on the rest (exact: non-negative
//! floats order like their bit patterns). The union–find forest lays pixels out in 4×4 tiles so
//! that an edge's two ends mostly share a cache line, uses path halving and union by size, and
//! the `min_size` pass walks only the edges the first pass rejected (the others lie inside one
//! component) and stops once no small component is left. A [`Felzenszwalb`] owns every buffer, so
//! segmenting again at a size it has seen allocates nothing (and `labels` grows once).
//!
//! # Example
//! ```
//! use vision_core::felzenszwalb::{felzenszwalb_rgb, FelzenszwalbParams};
//! use vision_core::image::ImageView;
//! // 40×30: red left half, blue right half.
//! let (w, h) = (40, 30);
//! let img: Vec<[u8; 3]> = (0..w * h)
//!     .map(|i| if i % w < 20 { [255, 0, 0] } else { [0, 0, 255] })
//!     .collect();
//! let mut labels = Vec::new();
//! let params = FelzenszwalbParams::default(); // scale 100, sigma 0.8, min_size 50
//! let n = felzenszwalb_rgb(ImageView::new(w, h, w, &img).unwrap(), &params, &mut labels).unwrap();
//! assert_eq!(n, 2);
//! assert!((0..w * h).all(|i| labels[i] == u32::from(i % w >= 20)));
//! ```

use core::fmt;

use crate::image::{ImageView, Rgb8};
use crate::math::{exp, sqrtf};
use alloc::vec::Vec;

/// Parameters of the segmentation; the defaults are scikit-image's usual call
/// `felzenszwalb(image, scale=100, sigma=0.8, min_size=50)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FelzenszwalbParams {
    /// `k` of the paper, with colour channels in `0..=255` (the same number as scikit-image's
    /// `scale`): larger means fewer, larger segments. Finite, `>= 0` (default 100).
    pub scale: f32,
    /// Standard deviation of the Gaussian pre-smoothing, px; `0` smooths nothing. Finite, in
    /// `[0, MAX_SIGMA]` (default 0.8, the paper's and scikit-image's).
    pub sigma: f32,
    /// Segments smaller than this many pixels are merged into a neighbour afterwards; `0` and `1`
    /// merge nothing (default 50).
    pub min_size: usize,
}

impl Default for FelzenszwalbParams {
    fn default() -> Self {
        Self {
            scale: 100.0,
            sigma: 0.8,
            min_size: 50,
        }
    }
}

/// Largest accepted [`FelzenszwalbParams::sigma`], px: a kernel of radius `4 σ` = 4096 px is
/// already wider than any camera image.
pub const MAX_SIGMA: f32 = 1024.0;

/// Most pixels an image may have, counted after padding width and height to multiples of 4 (the
/// tiles of the union–find layout): a sorted edge keeps its node index and its direction (2 bits)
/// in 32 bits, and the edge count (below 4 per pixel) fits a `u32` counter.
pub const MAX_PIXELS: usize = 1 << 29;

/// Gaussian kernel half-width in standard deviations (SciPy's `truncate` default).
const TRUNCATE_SIGMAS: f64 = 4.0;

/// Weight bits below the top digit that buckets the edges (the top digit holds the exponent and
/// 3 mantissa bits: eighths of an octave; bit 31, the sign, is 0 for every weight).
const TOP_SHIFT: u32 = 20;
/// Buckets of the top digit.
const TOP_BUCKETS: usize = 1 << (31 - TOP_SHIFT);
/// Width of a digit of the in-bucket radix sort, and their count (covering the `TOP_SHIFT` bits).
const LOW_DIGIT_BITS: usize = 10;
const LOW_DIGITS: usize = (TOP_SHIFT as usize).div_ceil(LOW_DIGIT_BITS);
/// Buckets up to this many edges are insertion-sorted.
const INSERTION_SORT_MAX: usize = 32;

/// Marks a label not yet given (labels stay below [`MAX_PIXELS`]).
const NO_LABEL: u32 = u32::MAX;

/// Why an image could not be segmented.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FelzenszwalbError {
    /// A parameter is out of range (not finite, negative, or above its limit).
    BadParams {
        /// The field.
        field: &'static str,
    },
    /// The image has no pixels.
    Empty {
        /// Image `(width, height)`.
        size: (usize, usize),
    },
    /// The image has more than [`MAX_PIXELS`] pixels (with width and height rounded up to
    /// multiples of 4).
    TooLarge {
        /// Image `(width, height)`.
        size: (usize, usize),
    },
}

impl fmt::Display for FelzenszwalbError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams { field } => {
                write!(f, "felzenszwalb parameter `{field}` is out of range")
            }
            Self::Empty { size } => {
                write!(
                    f,
                    "felzenszwalb: the image is empty ({}x{})",
                    size.0, size.1
                )
            }
            Self::TooLarge { size } => write!(
                f,
                "felzenszwalb: the image {}x{} has more than {MAX_PIXELS} pixels",
                size.0, size.1
            ),
        }
    }
}

impl core::error::Error for FelzenszwalbError {}

impl FelzenszwalbParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`FelzenszwalbError::BadParams`] when `scale` is not finite or negative, or `sigma` is not
    /// finite, negative or above [`MAX_SIGMA`].
    pub fn validate(&self) -> Result<(), FelzenszwalbError> {
        if !(self.scale.is_finite() && self.scale >= 0.0) {
            return Err(FelzenszwalbError::BadParams { field: "scale" });
        }
        if !(self.sigma >= 0.0 && self.sigma <= MAX_SIGMA) {
            return Err(FelzenszwalbError::BadParams { field: "sigma" });
        }
        Ok(())
    }
}

/// Checks that a `width` × `height` image can be segmented (with its tile padding, see
/// [`Tiles`]); returns its pixel count.
fn validate_size(width: usize, height: usize) -> Result<usize, FelzenszwalbError> {
    let size = (width, height);
    if width == 0 || height == 0 {
        return Err(FelzenszwalbError::Empty { size });
    }
    let padded = width
        .checked_next_multiple_of(TILE_SIDE)
        .zip(height.checked_next_multiple_of(TILE_SIDE))
        .and_then(|(w, h)| w.checked_mul(h));
    match padded {
        Some(nodes) if nodes <= MAX_PIXELS => Ok(width * height),
        _ => Err(FelzenszwalbError::TooLarge { size }),
    }
}

/// SciPy's `reflect` border: index `i` of a line of `n` samples mirrored about the half-sample
/// points, repeatedly, so kernels wider than the image stay defined.
#[inline]
fn reflect(i: isize, n: usize) -> usize {
    let period = 2 * n as isize;
    let m = i.rem_euclid(period) as usize;
    if m < n {
        m
    } else {
        2 * n - 1 - m
    }
}

/// Reusable segmenter: owns the smoothed image, the edges and the union–find forest; once it has
/// seen an image size, segmenting again at that size allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Felzenszwalb {
    params: FelzenszwalbParams,
    /// Normalised Gaussian taps, `2 r + 1` of them, for `kernel_sigma`.
    kernel: Vec<f32>,
    kernel_sigma: Option<f32>,
    /// One source row with `r` mirrored pixels on each side, per channel.
    padded_row: Vec<f32>,
    /// Weights of one row of edges in one direction.
    row_weights: Vec<f32>,
    /// Horizontally smoothed image.
    horizontal: Vec<f32>,
    /// Smoothed image, planar (channel `c` of pixel `p` at `c * n + p`), colours in `0..=255`.
    smoothed: Vec<f32>,
    /// Edges: weight bits `<< 32 | node << 2 | direction` (node of the [`Tiles`] layout,
    /// direction of [`NEIGHBOURS`]), sorted by weight after `sort_edges`; `merge` then moves the
    /// ones its first pass rejects to the front.
    edges: Vec<u64>,
    edges_scratch: Vec<u64>,
    /// Where each top-digit bucket starts in `edges`, and one past the end.
    bucket_start: Vec<u32>,
    /// Write cursor of each bucket.
    bucket_next: Vec<u32>,
    /// Digit counts of the in-bucket sort, one table per digit.
    low_counts: Vec<u32>,
    /// The union–find forest, one node per pixel in the [`Tiles`] layout.
    parent: Vec<u32>,
    /// Size and threshold of each component, valid at its root.
    components: Vec<Component>,
    /// Label of each root (scratch of `label`).
    root_label: Vec<u32>,
}

/// A component of the forest, stored at its root.
#[derive(Debug, Clone, Copy)]
struct Component {
    /// Pixels.
    size: u32,
    /// `Int(C) + k/|C|`.
    threshold: f32,
}

impl Felzenszwalb {
    /// A segmenter (buffers are sized at the first image).
    #[must_use]
    pub fn new(params: FelzenszwalbParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &FelzenszwalbParams {
        &self.params
    }

    /// Replaces the parameters.
    pub fn set_params(&mut self, params: FelzenszwalbParams) {
        self.params = params;
    }

    /// The smoothed image of the last segmentation, planar: channel `c` of pixel `p = y * width +
    /// x` at `c * width * height + p` (3 channels after [`segment_rgb`](Self::segment_rgb), 1
    /// after [`segment_gray`](Self::segment_gray)), values in `0..=255`.
    #[must_use]
    pub fn smoothed(&self) -> &[f32] {
        &self.smoothed
    }

    /// Segments an RGB image: writes one label per pixel into `labels` (row-major, `width *
    /// height` of them, dense `0..n` in raster order of first appearance) and returns the
    /// segment count `n`.
    ///
    /// # Errors
    /// [`FelzenszwalbError::BadParams`], [`FelzenszwalbError::Empty`],
    /// [`FelzenszwalbError::TooLarge`]; `labels` is left alone then.
    pub fn segment_rgb(
        &mut self,
        img: ImageView<'_, Rgb8>,
        labels: &mut Vec<u32>,
    ) -> Result<usize, FelzenszwalbError> {
        self.params.validate()?;
        let (w, h) = (img.width(), img.height());
        validate_size(w, h)?;
        self.smooth::<3>(w, h, img.rows().map(<[Rgb8]>::as_flattened));
        Ok(self.segment_smoothed::<3>(w, h, labels))
    }

    /// Segments a gray image, as [`segment_rgb`](Self::segment_rgb) with one channel (edge
    /// weights are absolute differences).
    ///
    /// # Errors
    /// As [`segment_rgb`](Self::segment_rgb).
    pub fn segment_gray(
        &mut self,
        img: ImageView<'_, u8>,
        labels: &mut Vec<u32>,
    ) -> Result<usize, FelzenszwalbError> {
        self.params.validate()?;
        let (w, h) = (img.width(), img.height());
        validate_size(w, h)?;
        self.smooth::<1>(w, h, img.rows());
        Ok(self.segment_smoothed::<1>(w, h, labels))
    }

    /// Fills `kernel` with the taps of SciPy's `gaussian_filter` for `sigma` (radius
    /// `⌊4 σ + 0.5⌋`, weights `exp(-x² / 2σ²)` normalised to sum 1; one tap for `σ = 0`).
    fn make_kernel(&mut self, sigma: f32) {
        if self.kernel_sigma == Some(sigma) {
            return;
        }
        let sigma = f64::from(sigma);
        // In range after `validate`: at most 4 * MAX_SIGMA + 0.5.
        let radius = (TRUNCATE_SIGMAS * sigma + 0.5) as usize;
        self.kernel.clear();
        if radius == 0 {
            self.kernel.push(1.0);
        } else {
            let taps = || (0..=2 * radius).map(|i| i as f64 - radius as f64);
            let gauss = |x: f64| exp(-0.5 * x * x / (sigma * sigma));
            let sum: f64 = taps().map(gauss).sum();
            self.kernel.extend(taps().map(|x| (gauss(x) / sum) as f32));
        }
        self.kernel_sigma = Some(sigma as f32);
    }

    /// Separable Gaussian smoothing of `C`-channel rows (each `w * C` values, interleaved) into
    /// `smoothed` (planar).
    fn smooth<'a, const C: usize>(
        &mut self,
        w: usize,
        h: usize,
        rows: impl Iterator<Item = &'a [u8]>,
    ) {
        self.make_kernel(self.params.sigma);
        let taps = self.kernel.len();
        let r = taps / 2;
        let (n, pw) = (w * h, w + 2 * r);
        self.padded_row.resize(C * pw, 0.0);
        self.horizontal.resize(C * n, 0.0);
        self.smoothed.resize(C * n, 0.0);
        let kernel = &self.kernel[..];
        for (y, row) in rows.enumerate() {
            for x in 0..pw {
                let src = if (r..r + w).contains(&x) {
                    x - r
                } else {
                    reflect(x as isize - r as isize, w)
                };
                for (c, &v) in row[src * C..src * C + C].iter().enumerate() {
                    self.padded_row[c * pw + x] = f32::from(v);
                }
            }
            for (c, src) in self.padded_row.chunks_exact(pw).enumerate() {
                let out = &mut self.horizontal[c * n + y * w..c * n + (y + 1) * w];
                convolve_row(kernel, |t| &src[t..t + w], out);
            }
        }
        for (plane, out_plane) in self
            .horizontal
            .chunks_exact(n)
            .zip(self.smoothed.chunks_exact_mut(n))
        {
            for (y, out) in out_plane.chunks_exact_mut(w).enumerate() {
                convolve_row(
                    kernel,
                    |t| {
                        let sy = reflect(y as isize + t as isize - r as isize, h);
                        &plane[sy * w..(sy + 1) * w]
                    },
                    out,
                );
            }
        }
    }

    /// Builds, sorts and merges the edges of the smoothed `w` × `h` image; returns the count.
    fn segment_smoothed<const C: usize>(
        &mut self,
        w: usize,
        h: usize,
        labels: &mut Vec<u32>,
    ) -> usize {
        self.build_edges::<C>(w, h);
        self.sort_edges();
        self.merge(w, h);
        self.label(w, h, labels)
    }

    /// All 8-neighbour edges, bucketed by the top digit of their weight: one pass counts the
    /// buckets, a second one recomputes the weights (instead of storing them) and writes each
    /// edge straight into its bucket.
    fn build_edges<const C: usize>(&mut self, w: usize, h: usize) {
        let n = w * h;
        let m = (w - 1) * h + w * (h - 1) + 2 * (w - 1) * (h - 1);
        self.row_weights.resize(w, 0.0);
        self.bucket_start.clear();
        self.bucket_start.resize(TOP_BUCKETS + 1, 0);
        let planes: [&[f32]; C] = core::array::from_fn(|c| &self.smoothed[c * n..(c + 1) * n]);
        let counts = &mut self.bucket_start[1..];
        for_each_edge_row(&planes, w, h, &mut self.row_weights, |_, _, _, weights| {
            for &weight in weights {
                counts[top_digit(weight.to_bits())] += 1;
            }
        });
        for i in 1..=TOP_BUCKETS {
            self.bucket_start[i] += self.bucket_start[i - 1];
        }
        // Write cursors, one per bucket, from the bucket starts.
        self.bucket_next.clear();
        self.bucket_next
            .extend_from_slice(&self.bucket_start[..TOP_BUCKETS]);
        self.edges.resize(m, 0);
        let (edges, next) = (&mut self.edges[..], &mut self.bucket_next[..]);
        let tiles = Tiles::new(w);
        for_each_edge_row(
            &planes,
            w,
            h,
            &mut self.row_weights,
            |dir, y, x0, weights| {
                let row = tiles.node(0, y);
                for (x, &weight) in (x0..).zip(weights) {
                    let bits = weight.to_bits();
                    let node = row + tiles.column(x);
                    let slot = &mut next[top_digit(bits)];
                    edges[*slot as usize] = u64::from(bits) << 32 | (node as u64) << 2 | dir;
                    *slot += 1;
                }
            },
        );
    }

    /// Sorts each top-digit bucket by the rest of the weight bits, in cache: a stable LSD radix
    /// sort of [`LOW_DIGITS`] digits (insertion sort for short buckets).
    fn sort_edges(&mut self) {
        self.edges_scratch.resize(self.edges.len(), 0);
        self.low_counts.resize(LOW_DIGITS << LOW_DIGIT_BITS, 0);
        for b in 0..TOP_BUCKETS {
            let (start, end) = (
                self.bucket_start[b] as usize,
                self.bucket_start[b + 1] as usize,
            );
            let bucket = &mut self.edges[start..end];
            if bucket.len() <= INSERTION_SORT_MAX {
                insertion_sort_by_weight(bucket);
                continue;
            }
            let scratch = &mut self.edges_scratch[start..end];
            let counts = &mut self.low_counts[..];
            counts.fill(0);
            for &e in bucket.iter() {
                for d in 0..LOW_DIGITS {
                    counts[(d << LOW_DIGIT_BITS) + low_digit(e, d)] += 1;
                }
            }
            let mut in_scratch = false;
            for (d, counts) in counts.chunks_exact_mut(1 << LOW_DIGIT_BITS).enumerate() {
                if counts.iter().any(|&c| c as usize == bucket.len()) {
                    continue;
                }
                let mut sum = 0u32;
                for c in counts.iter_mut() {
                    let k = *c;
                    *c = sum;
                    sum += k;
                }
                let (src, dst) = if in_scratch {
                    (&*scratch, &mut *bucket)
                } else {
                    (&*bucket, &mut *scratch)
                };
                for &e in src {
                    let slot = &mut counts[low_digit(e, d)];
                    dst[*slot as usize] = e;
                    *slot += 1;
                }
                in_scratch = !in_scratch;
            }
            if in_scratch {
                bucket.copy_from_slice(scratch);
            }
        }
    }

    /// Kruskal-style merging in weight order with the adaptive threshold, then the `min_size`
    /// pass over the edges the first pass rejected.
    fn merge(&mut self, w: usize, h: usize) {
        let tiles = Tiles::new(w);
        let nodes = tiles.nodes(h);
        let k = self.params.scale;
        self.parent.clear();
        self.parent.extend(0..nodes as u32);
        self.components.clear();
        self.components.resize(
            nodes,
            Component {
                size: 1,
                threshold: k,
            },
        );
        let (parent, comps) = (&mut self.parent[..], &mut self.components[..]);
        let edges = &mut self.edges[..];
        let delta = tiles.neighbour_deltas();
        let ends = |e: u64| {
            let id = e as u32;
            let p = (id >> 2) as usize;
            (p, p.wrapping_add(delta[(id & 3) as usize][p & TILE_MASK]))
        };
        let min_size = self.params.min_size;
        let small = |s: u32| (s as usize) < min_size;
        // Components (of real pixels; the padding nodes of the tiles never join) below min_size.
        let mut small_count = if min_size > 1 { w * h } else { 0 };
        // Edges inside one component stay inside, so only the rejected ones can matter to the
        // `min_size` pass; they are moved to the front, in order.
        let mut rejected = 0;
        for i in 0..edges.len() {
            let e = edges[i];
            let (p, q) = ends(e);
            let a = find(parent, p);
            let b = find(parent, q);
            if a == b {
                continue;
            }
            let weight = f32::from_bits((e >> 32) as u32);
            let (ca, cb) = (comps[a], comps[b]);
            if weight < ca.threshold && weight < cb.threshold {
                let s = ca.size + cb.size;
                let root = union(parent, ca.size, cb.size, a, b);
                comps[root] = Component {
                    size: s,
                    threshold: weight + k / s as f32,
                };
                small_count -= usize::from(small(ca.size)) + usize::from(small(cb.size));
                small_count += usize::from(small(s));
            } else {
                edges[rejected] = e;
                rejected += 1;
            }
        }
        for &e in &edges[..rejected] {
            // Merging only grows components, so once none is small, no later edge merges.
            if small_count == 0 {
                break;
            }
            let (p, q) = ends(e);
            let a = find(parent, p);
            let b = find(parent, q);
            let (sa, sb) = (comps[a].size, comps[b].size);
            if a != b && (small(sa) || small(sb)) {
                let s = sa + sb;
                let root = union(parent, sa, sb, a, b);
                comps[root].size = s;
                small_count -= usize::from(small(sa)) + usize::from(small(sb));
                small_count += usize::from(small(s));
            }
        }
    }

    /// Dense labels in raster order of first appearance; returns the count.
    fn label(&mut self, w: usize, h: usize, labels: &mut Vec<u32>) -> usize {
        let tiles = Tiles::new(w);
        labels.clear();
        labels.resize(w * h, 0);
        // Label of each root node, given at the segment's first pixel.
        self.root_label.clear();
        self.root_label.resize(tiles.nodes(h), NO_LABEL);
        let mut next = 0u32;
        for (y, row) in labels.chunks_exact_mut(w).enumerate() {
            let base = tiles.node(0, y);
            for (x, l) in row.iter_mut().enumerate() {
                let root = find(&mut self.parent, base + tiles.column(x));
                if self.root_label[root] == NO_LABEL {
                    self.root_label[root] = next;
                    next += 1;
                }
                *l = self.root_label[root];
            }
        }
        next as usize
    }
}

/// Direction `d` of an edge leads from pixel `(x, y)` to `(x + dx, y + dy)`, `NEIGHBOURS[d] =
/// (dx, dy)`: right, down, down-right, and down-left (from the right end of the up-right pair).
const NEIGHBOURS: [(isize, isize); 4] = [(1, 0), (0, 1), (1, 1), (-1, 1)];

/// log2 of the tile side of the union–find layout.
const TILE_SHIFT: usize = 2;
const TILE_SIDE: usize = 1 << TILE_SHIFT;
/// Node index bits of the position inside a tile.
const TILE_MASK: usize = TILE_SIDE * TILE_SIDE - 1;

/// Node layout of the union–find forest: 4×4-pixel tiles, tiles and the pixels inside each
/// row-major, so that a pixel and most of its 8 neighbours share a cache line (16 `u32`
/// parents are 64 bytes). Merging visits edges in weight order, i.e. at random places in the
/// image, and much of its time goes to waiting for these lines (with plain rows the down
/// neighbour is always another line).
#[derive(Debug, Clone, Copy)]
struct Tiles {
    /// Tiles per tile row.
    across: usize,
}

impl Tiles {
    fn new(w: usize) -> Self {
        Self {
            across: w.div_ceil(TILE_SIDE),
        }
    }

    /// Nodes of an image `h` rows high (padded to whole tiles).
    fn nodes(self, h: usize) -> usize {
        self.across * h.div_ceil(TILE_SIDE) * TILE_SIDE * TILE_SIDE
    }

    /// Node of pixel `(x, y)`; `node(x, y) = node(0, y) + column(x)`.
    #[inline]
    fn node(self, x: usize, y: usize) -> usize {
        ((((y >> TILE_SHIFT) * self.across) << (2 * TILE_SHIFT))
            | ((y & (TILE_SIDE - 1)) << TILE_SHIFT))
            + self.column(x)
    }

    /// Node offset of column `x` from column 0 in the same row.
    #[inline]
    fn column(self, x: usize) -> usize {
        ((x >> TILE_SHIFT) << (2 * TILE_SHIFT)) | (x & (TILE_SIDE - 1))
    }

    /// `delta[d][node & TILE_MASK]` added (wrapping) to a node gives its neighbour in direction
    /// `d` ([`NEIGHBOURS`]).
    fn neighbour_deltas(self) -> [[usize; TILE_MASK + 1]; 4] {
        let side = TILE_SIDE as isize;
        let mut delta = [[0; TILE_MASK + 1]; 4];
        for (d, &(dx, dy)) in NEIGHBOURS.iter().enumerate() {
            for (local, slot) in delta[d].iter_mut().enumerate() {
                let (lx, ly) = (
                    (local & (TILE_SIDE - 1)) as isize,
                    (local >> TILE_SHIFT) as isize,
                );
                let (nx, ny) = (lx + dx, ly + dy);
                let tile_step = ny.div_euclid(side) * self.across as isize + nx.div_euclid(side);
                let to = tile_step * side * side + ny.rem_euclid(side) * side + nx.rem_euclid(side);
                *slot = (to - local as isize) as usize;
            }
        }
        delta
    }
}

/// Top digit (bucket) of a weight's bits.
#[inline]
fn top_digit(bits: u32) -> usize {
    (bits >> TOP_SHIFT) as usize
}

/// Digit `d` of the in-bucket sort of edge `e` (bits of the weight below the top digit).
#[inline]
fn low_digit(e: u64, d: usize) -> usize {
    (e >> (32 + d * LOW_DIGIT_BITS)) as usize & ((1 << LOW_DIGIT_BITS) - 1)
}

/// Stable insertion sort by weight (the upper 32 bits), for short buckets.
fn insertion_sort_by_weight(edges: &mut [u64]) {
    for i in 1..edges.len() {
        let e = edges[i];
        let mut j = i;
        while j > 0 && edges[j - 1] >> 32 > e >> 32 {
            edges[j] = edges[j - 1];
            j -= 1;
        }
        edges[j] = e;
    }
}

/// Calls `f(direction, y, x0, weights)` for every row of edges in each direction, in the
/// documented order: per image row `y`, right, down, down-right, down-left neighbours
/// ([`NEIGHBOURS`]); the weights belong to the edges from pixels `(x0, y), (x0 + 1, y), …`.
fn for_each_edge_row<const C: usize>(
    planes: &[&[f32]; C],
    w: usize,
    h: usize,
    row_weights: &mut [f32],
    mut f: impl FnMut(u64, usize, usize, &[f32]),
) {
    // `(direction, x of the first pixel, neighbour offset, count)`.
    let right = (0, 0, 1, w - 1);
    let below = [(1, 0, w, w), (2, 0, w + 1, w - 1), (3, 1, w - 1, w - 1)];
    for y in 0..h {
        let dirs = if y + 1 < h { &below[..] } else { &[][..] };
        for &(dir, dx, offset, count) in core::iter::once(&right).chain(dirs) {
            let a = y * w + dx;
            let weights = &mut row_weights[..count];
            weights.fill(0.0);
            for plane in planes {
                let (pa, pb) = (&plane[a..a + count], &plane[a + offset..a + offset + count]);
                for ((o, &u), &v) in weights.iter_mut().zip(pa).zip(pb) {
                    *o += (u - v) * (u - v);
                }
            }
            for o in weights.iter_mut() {
                *o = sqrtf(*o);
            }
            f(dir, y, dx, weights);
        }
    }
}

/// `out = Σ_t kernel[t] · src(t)`, every `src(t)` as long as `out`.
#[inline]
fn convolve_row<'s>(kernel: &[f32], src: impl Fn(usize) -> &'s [f32], out: &mut [f32]) {
    if let [only] = kernel {
        for (o, &s) in out.iter_mut().zip(src(0)) {
            *o = only * s;
        }
        return;
    }
    out.fill(0.0);
    for (t, &k) in kernel.iter().enumerate() {
        for (o, &s) in out.iter_mut().zip(src(t)) {
            *o += k * s;
        }
    }
}

/// Root of `x`'s tree, halving the path on the way.
#[inline]
fn find(parent: &mut [u32], mut x: usize) -> usize {
    loop {
        let p = parent[x] as usize;
        if p == x {
            return x;
        }
        let grand = parent[p];
        parent[x] = grand;
        x = grand as usize;
    }
}

/// Joins the trees of roots `a != b` (of `size_a` and `size_b` pixels), the smaller under the
/// larger; returns the new root.
#[inline]
fn union(parent: &mut [u32], size_a: u32, size_b: u32, a: usize, b: usize) -> usize {
    let (root, child) = if size_a < size_b { (b, a) } else { (a, b) };
    parent[child] = root as u32;
    root
}

/// Segments an RGB image once (a [`Felzenszwalb`] keeps its buffers between calls instead).
///
/// # Errors
/// As [`Felzenszwalb::segment_rgb`].
pub fn felzenszwalb_rgb(
    img: ImageView<'_, Rgb8>,
    params: &FelzenszwalbParams,
    labels: &mut Vec<u32>,
) -> Result<usize, FelzenszwalbError> {
    Felzenszwalb::new(*params).segment_rgb(img, labels)
}

/// Segments a gray image once (a [`Felzenszwalb`] keeps its buffers between calls instead).
///
/// # Errors
/// As [`Felzenszwalb::segment_gray`].
pub fn felzenszwalb_gray(
    img: ImageView<'_, u8>,
    params: &FelzenszwalbParams,
    labels: &mut Vec<u32>,
) -> Result<usize, FelzenszwalbError> {
    Felzenszwalb::new(*params).segment_gray(img, labels)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use alloc::vec;
    use proptest::prelude::*;
    use std::string::ToString;

    /// Smoothed values against the 2-D formula in `f64` (`f32` accumulation over `0..=255`).
    const SMOOTH_TOL: f64 = 1e-3;

    const RED: Rgb8 = [255, 0, 0];
    const BLUE: Rgb8 = [0, 0, 255];
    const BLACK: Rgb8 = [0, 0, 0];
    const WHITE: Rgb8 = [255, 255, 255];

    fn params(scale: f32, sigma: f32, min_size: usize) -> FelzenszwalbParams {
        FelzenszwalbParams {
            scale,
            sigma,
            min_size,
        }
    }

    fn image(w: usize, h: usize, f: impl Fn(usize, usize) -> Rgb8) -> Vec<Rgb8> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    fn segment(w: usize, h: usize, img: &[Rgb8], p: FelzenszwalbParams) -> (usize, Vec<u32>) {
        let mut labels = Vec::new();
        let n = felzenszwalb_rgb(ImageView::new(w, h, w, img).unwrap(), &p, &mut labels).unwrap();
        (n, labels)
    }

    /// Two halves, red left, blue right, 6×4.
    fn halves() -> Vec<Rgb8> {
        image(6, 4, |x, _| if x < 3 { RED } else { BLUE })
    }

    #[test]
    fn two_flat_colours_give_two_segments() {
        let halves_labels: Vec<u32> = (0..24).map(|i| u32::from(i % 6 >= 3)).collect();
        // Unsmoothed, the weights are 0 inside and |red - blue| = 360.6 across.
        let (n, labels) = segment(6, 4, &halves(), params(100.0, 0.0, 1));
        assert_eq!(n, 2);
        assert_eq!(labels, halves_labels);
        // k large enough to swallow the step (k/12 above 360.6 once a half is whole).
        assert_eq!(segment(6, 4, &halves(), params(10_000.0, 0.0, 1)).0, 1);
    }

    #[test]
    fn smoothed_step_by_hand() {
        // σ = 0.8 (taps 0.4987, 0.2283, 0.0219, 0.0004): the red share of columns 0, 1, 2 is
        // 0.9996, 0.9776, 0.7493, so horizontal and diagonal weights are 7.9 (columns 0-1),
        // 82.3 (1-2) and 179.8 (2-3) units; vertical ones are 0. Each column joins first (4 px,
        // threshold 100/4 = 25), then columns 0-1 (7.9 < 25; threshold 7.9 + 100/8); 82.3
        // passes no threshold, so the two columns at the step stay alone: 4 segments.
        let (n, labels) = segment(6, 4, &halves(), params(100.0, 0.8, 1));
        assert_eq!(n, 4);
        let row = [0, 0, 1, 2, 3, 3];
        assert_eq!(labels, (0..24).map(|i| row[i % 6]).collect::<Vec<u32>>());
        // min_size 5: the two 4-pixel columns join their sides at the 82.3 edges.
        let (n, labels) = segment(6, 4, &halves(), params(100.0, 0.8, 5));
        assert_eq!(n, 2);
        assert_eq!(
            labels,
            (0..24).map(|i| u32::from(i % 6 >= 3)).collect::<Vec<u32>>()
        );
        // Each half has 12 pixels: min_size 12 keeps both, 13 merges them.
        assert_eq!(segment(6, 4, &halves(), params(100.0, 0.8, 12)).0, 2);
        let (n, labels) = segment(6, 4, &halves(), params(100.0, 0.8, 13));
        assert_eq!(n, 1);
        assert!(labels.iter().all(|&l| l == 0));
    }

    #[test]
    fn scale_zero_merges_nothing_before_min_size() {
        // skimage compares with `<`, so a zero weight does not pass a zero threshold.
        let img = image(4, 3, |_, _| RED);
        let (n, labels) = segment(4, 3, &img, params(0.0, 0.0, 0));
        assert_eq!(n, 12);
        assert_eq!(labels, (0..12).collect::<Vec<u32>>());
        assert_eq!(segment(4, 3, &img, params(0.0, 0.0, 12)).0, 1);
    }

    #[test]
    fn stripes_are_one_segment_each() {
        // Vertical stripes 2 px wide: 4-connected and 8-connected alike, one segment per stripe.
        let (w, h) = (8, 5);
        let img = image(w, h, |x, _| if (x / 2) % 2 == 0 { BLACK } else { WHITE });
        let (n, labels) = segment(w, h, &img, params(1.0, 0.0, 0));
        assert_eq!(n, 4);
        assert_eq!(
            labels,
            (0..w * h).map(|i| (i % w / 2) as u32).collect::<Vec<_>>()
        );
    }

    #[test]
    fn checkerboards_join_diagonally() {
        // 8-connectivity: the cells of one colour touch at corners, so a checkerboard has two
        // segments (a 4-connected graph would give one per cell).
        for cell in [1, 4] {
            let w = 4 * cell;
            let img = image(w, w, |x, y| {
                if (x / cell + y / cell) % 2 == 0 {
                    BLACK
                } else {
                    WHITE
                }
            });
            let (n, labels) = segment(w, w, &img, params(1.0, 0.0, 0));
            assert_eq!(n, 2, "cell {cell}");
            let expected: Vec<u32> = (0..w * w)
                .map(|i| ((i % w / cell + i / w / cell) % 2) as u32)
                .collect();
            assert_eq!(labels, expected, "cell {cell}");
        }
    }

    #[test]
    fn gray_is_one_channel() {
        let (w, h) = (9, 7);
        let gray: Vec<u8> = (0..w * h)
            .map(|i| ((i * 37 + i / w * 11) % 256) as u8)
            .collect();
        let rgb: Vec<Rgb8> = gray.iter().map(|&g| [g, 0, 0]).collect();
        let p = params(50.0, 0.8, 3);
        let mut gl = Vec::new();
        let ng = felzenszwalb_gray(ImageView::new(w, h, w, &gray).unwrap(), &p, &mut gl).unwrap();
        let (nc, cl) = segment(w, h, &rgb, p);
        assert_eq!((ng, &gl), (nc, &cl));
        assert!(ng > 1);
    }

    #[test]
    fn strided_views_and_reuse_match_one_shot() {
        let (w, h, stride) = (11, 6, 14);
        let pixel = |x: usize, y: usize| [(x * 40) as u8, (y * 50) as u8, ((x ^ y) * 30) as u8];
        let packed = image(w, h, pixel);
        let padded = image(stride, h, |x, y| if x < w { pixel(x, y) } else { WHITE });
        let p = params(80.0, 0.8, 4);
        let expected = segment(w, h, &packed, p);
        let mut seg = Felzenszwalb::new(p);
        let mut labels = Vec::new();
        // A larger image first, so the buffers are reused at a smaller size.
        let big = image(20, 20, |x, y| pixel(y, x));
        let n_big = seg
            .segment_rgb(ImageView::new(20, 20, 20, &big).unwrap(), &mut labels)
            .unwrap();
        assert_eq!(
            (n_big, &labels),
            (segment(20, 20, &big, p).0, &segment(20, 20, &big, p).1)
        );
        let n = seg
            .segment_rgb(ImageView::new(w, h, stride, &padded).unwrap(), &mut labels)
            .unwrap();
        assert_eq!((n, labels), expected);
        assert_eq!(seg.params(), &p);
    }

    #[test]
    fn smoothing_matches_scipy_gaussian_filter() {
        // Includes images narrower than the kernel (radius 4 for σ = 1.1), where `reflect`
        // mirrors more than once.
        for (w, h, sigma) in [(9, 7, 0.8f32), (3, 2, 1.1), (1, 5, 0.8), (6, 6, 0.3)] {
            let img = image(w, h, |x, y| {
                [
                    (x * 29 + y * 7) as u8,
                    (y * 41) as u8,
                    ((x * y) % 5 * 50) as u8,
                ]
            });
            let mut seg = Felzenszwalb::new(params(1.0, sigma, 0));
            let mut labels = Vec::new();
            seg.segment_rgb(ImageView::new(w, h, w, &img).unwrap(), &mut labels)
                .unwrap();
            let s = f64::from(sigma);
            let r = (4.0 * s + 0.5) as isize;
            let g: Vec<f64> = (-r..=r)
                .map(|i| (-0.5 * (i * i) as f64 / (s * s)).exp())
                .collect();
            let total: f64 = g.iter().sum();
            for y in 0..h {
                for x in 0..w {
                    let mut v = [0.0f64; 3];
                    for j in -r..=r {
                        for i in -r..=r {
                            let gg = g[(i + r) as usize] * g[(j + r) as usize] / (total * total);
                            let px =
                                img[reflect(y as isize + j, h) * w + reflect(x as isize + i, w)];
                            for (acc, &ch) in v.iter_mut().zip(&px) {
                                *acc += gg * f64::from(ch);
                            }
                        }
                    }
                    for (c, &want) in v.iter().enumerate() {
                        let got = f64::from(seg.smoothed()[c * w * h + y * w + x]);
                        assert!(
                            (got - want).abs() < SMOOTH_TOL,
                            "{w}x{h} σ {sigma} ({x},{y},{c}): {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn tiles_number_pixels_and_neighbours() {
        for (w, h) in [(1, 1), (5, 3), (9, 9), (4, 8)] {
            let tiles = Tiles::new(w);
            let delta = tiles.neighbour_deltas();
            let mut seen = vec![false; tiles.nodes(h)];
            for y in 0..h {
                for x in 0..w {
                    let node = tiles.node(x, y);
                    assert!(!seen[node], "{w}x{h} ({x},{y})");
                    seen[node] = true;
                    assert_eq!(node, tiles.node(0, y) + tiles.column(x));
                    for (d, &(dx, dy)) in NEIGHBOURS.iter().enumerate() {
                        let (nx, ny) = (x as isize + dx, y as isize + dy);
                        if nx >= 0 && (nx as usize) < w && (ny as usize) < h {
                            assert_eq!(
                                node.wrapping_add(delta[d][node & TILE_MASK]),
                                tiles.node(nx as usize, ny as usize),
                                "{w}x{h} ({x},{y}) direction {d}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn reflect_is_scipy_reflect() {
        // d c b a | a b c d | d c b a
        let got: Vec<usize> = (-5..9).map(|i| reflect(i, 4)).collect();
        assert_eq!(got, [3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]);
        assert!((-3..4).all(|i| reflect(i, 1) == 0));
    }

    #[test]
    fn errors_are_reported() {
        let img = [RED; 4];
        let mut labels = vec![7u32];
        let view = ImageView::new(2, 2, 2, &img).unwrap();
        let bad = [
            (params(f32::NAN, 0.8, 5), "scale"),
            (params(-1.0, 0.8, 5), "scale"),
            (params(f32::INFINITY, 0.8, 5), "scale"),
            (params(100.0, f32::NAN, 5), "sigma"),
            (params(100.0, -0.1, 5), "sigma"),
            (params(100.0, f32::INFINITY, 5), "sigma"),
            (params(100.0, MAX_SIGMA * 2.0, 5), "sigma"),
        ];
        for (p, field) in bad {
            assert_eq!(
                felzenszwalb_rgb(view, &p, &mut labels),
                Err(FelzenszwalbError::BadParams { field })
            );
        }
        let p = FelzenszwalbParams::default();
        for (w, h) in [(0, 3), (3, 0), (0, 0)] {
            let empty = ImageView::new(w, h, w, &img[..0]).unwrap();
            assert_eq!(
                felzenszwalb_rgb(empty, &p, &mut labels),
                Err(FelzenszwalbError::Empty { size: (w, h) })
            );
            let gray = ImageView::new(w, h, w, &[0u8; 0][..]).unwrap();
            assert_eq!(
                felzenszwalb_gray(gray, &p, &mut labels),
                Err(FelzenszwalbError::Empty { size: (w, h) })
            );
        }
        assert_eq!(labels, [7], "labels untouched on error");
        assert_eq!(
            validate_size(1 << 15, (1 << 14) + 1),
            Err(FelzenszwalbError::TooLarge {
                size: (1 << 15, (1 << 14) + 1)
            })
        );
        assert!(validate_size(usize::MAX, 2).is_err());
        assert_eq!(validate_size(1 << 15, 1 << 14), Ok(MAX_PIXELS));
        // Width and height count rounded up to whole 4×4 tiles.
        assert_eq!(
            validate_size((1 << 15) - 3, 1 << 14),
            Ok(((1 << 15) - 3) << 14)
        );
        // (2^15 - 3)(2^14 + 1) < 2^29 pixels, but 2^15 (2^14 + 4) nodes.
        assert!(validate_size((1 << 15) - 3, (1 << 14) + 1).is_err());
        assert_eq!(
            FelzenszwalbError::BadParams { field: "scale" }.to_string(),
            "felzenszwalb parameter `scale` is out of range"
        );
        assert_eq!(
            FelzenszwalbError::Empty { size: (0, 3) }.to_string(),
            "felzenszwalb: the image is empty (0x3)"
        );
        assert!(FelzenszwalbParams::default().validate().is_ok());
        assert!(params(0.0, 0.0, 0).validate().is_ok());
    }

    #[test]
    fn single_pixel_and_single_row() {
        assert_eq!(
            segment(1, 1, &[RED], FelzenszwalbParams::default()),
            (1, vec![0])
        );
        let img = image(7, 1, |x, _| if x < 4 { RED } else { BLUE });
        assert_eq!(
            segment(7, 1, &img, params(100.0, 0.0, 0)).1,
            [0, 0, 0, 0, 1, 1, 1]
        );
        let img = image(1, 7, |_, y| if y < 4 { RED } else { BLUE });
        assert_eq!(
            segment(1, 7, &img, params(100.0, 0.0, 0)).1,
            [0, 0, 0, 0, 1, 1, 1]
        );
    }

    /// Euclidean distance of two colours, summed over channels in order as `build_edges` does.
    fn dist(a: &[f32], b: &[f32]) -> f32 {
        let mut d2 = 0.0;
        for (&x, &y) in a.iter().zip(b) {
            d2 += (x - y) * (x - y);
        }
        sqrtf(d2)
    }

    /// The algorithm spelled out: edges from the smoothed image in the same order, a stable
    /// comparison sort, a plain union–find (no rank, no compression), labels by first appearance.
    fn oracle(w: usize, h: usize, smoothed: &[f32], p: &FelzenszwalbParams) -> Vec<u32> {
        let n = w * h;
        let px = |x: usize, y: usize| {
            let p = y * w + x;
            [smoothed[p], smoothed[n + p], smoothed[2 * n + p]]
        };
        let mut edges: Vec<(f32, usize, usize)> = Vec::new();
        let mut add = |a: (usize, usize), b: (usize, usize)| {
            let weight = dist(&px(a.0, a.1), &px(b.0, b.1));
            edges.push((weight, a.1 * w + a.0, b.1 * w + b.0));
        };
        for y in 0..h {
            for x in 0..w - 1 {
                add((x, y), (x + 1, y));
            }
            if y + 1 < h {
                for x in 0..w {
                    add((x, y), (x, y + 1));
                }
                for x in 0..w - 1 {
                    add((x, y), (x + 1, y + 1));
                }
                for x in 0..w - 1 {
                    add((x + 1, y), (x, y + 1));
                }
            }
        }
        edges.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut parent: Vec<usize> = (0..n).collect();
        let root = |parent: &[usize], mut x: usize| {
            while parent[x] != x {
                x = parent[x];
            }
            x
        };
        let mut size = vec![1u32; n];
        let mut thr = vec![p.scale; n];
        for &(weight, a, b) in &edges {
            let (ra, rb) = (root(&parent, a), root(&parent, b));
            if ra != rb && weight < thr[ra] && weight < thr[rb] {
                parent[rb] = ra;
                size[ra] += size[rb];
                thr[ra] = weight + p.scale / size[ra] as f32;
            }
        }
        for &(_, a, b) in &edges {
            let (ra, rb) = (root(&parent, a), root(&parent, b));
            if ra != rb && ((size[ra] as usize) < p.min_size || (size[rb] as usize) < p.min_size) {
                parent[rb] = ra;
                size[ra] += size[rb];
            }
        }
        let mut label_of = vec![u32::MAX; n];
        let mut next = 0;
        (0..n)
            .map(|i| {
                let r = root(&parent, i);
                if label_of[r] == u32::MAX {
                    label_of[r] = next;
                    next += 1;
                }
                label_of[r]
            })
            .collect()
    }

    /// Whether every label's pixels form one 8-connected region.
    fn segments_connected(w: usize, h: usize, labels: &[u32], n: usize) -> bool {
        let mut seen = vec![false; w * h];
        let mut regions = 0;
        for start in 0..w * h {
            if seen[start] {
                continue;
            }
            regions += 1;
            seen[start] = true;
            let mut stack = vec![start];
            while let Some(i) = stack.pop() {
                let (x, y) = ((i % w) as isize, (i / w) as isize);
                for (dx, dy) in [
                    (-1, -1),
                    (0, -1),
                    (1, -1),
                    (-1, 0),
                    (1, 0),
                    (-1, 1),
                    (0, 1),
                    (1, 1),
                ] {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if !seen[j] && labels[j] == labels[i] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        regions == n
    }

    fn arb_image() -> impl Strategy<Value = (usize, usize, Vec<Rgb8>)> {
        (1usize..14, 1usize..14).prop_flat_map(|(w, h)| {
            let palette = [RED, BLUE, BLACK, WHITE, [120, 130, 140], [124, 128, 140]];
            let pixel = prop_oneof![proptest::sample::select(palette.to_vec()), any::<[u8; 3]>(),];
            (Just(w), Just(h), proptest::collection::vec(pixel, w * h))
        })
    }

    fn arb_params() -> impl Strategy<Value = FelzenszwalbParams> {
        (
            0.0f32..400.0,
            prop_oneof![Just(0.0f32), 0.0f32..1.5],
            0usize..30,
        )
            .prop_map(|(scale, sigma, min_size)| params(scale, sigma, min_size))
    }

    proptest! {
        #[test]
        fn labels_are_dense_connected_and_large_enough((w, h, img) in arb_image(), p in arb_params()) {
            let mut seg = Felzenszwalb::new(p);
            let mut labels = Vec::new();
            let n = seg.segment_rgb(ImageView::new(w, h, w, &img).unwrap(), &mut labels).unwrap();
            prop_assert_eq!(labels.len(), w * h);
            prop_assert!(n >= 1 && n <= w * h);
            // Dense and in raster order of first appearance: each new label is the next one.
            let mut next = 0;
            let mut sizes = vec![0usize; n];
            for &l in &labels {
                prop_assert!((l as usize) < n);
                prop_assert!(l <= next);
                if l == next {
                    next += 1;
                }
                sizes[l as usize] += 1;
            }
            prop_assert_eq!(next as usize, n);
            if w * h >= p.min_size {
                prop_assert!(sizes.iter().all(|&s| s >= p.min_size), "{:?}", sizes);
            }
            prop_assert!(segments_connected(w, h, &labels, n));
            prop_assert_eq!(&labels, &oracle(w, h, seg.smoothed(), &p));
        }

        #[test]
        fn constant_images_are_one_segment(w in 1usize..20, h in 1usize..20, c in any::<[u8; 3]>(),
                                            scale in 0.001f32..1000.0, sigma in 0.0f32..3.0, min_size in 0usize..50) {
            let img = vec![c; w * h];
            let (n, labels) = segment(w, h, &img, params(scale, sigma, min_size));
            prop_assert_eq!(n, 1);
            prop_assert!(labels.iter().all(|&l| l == 0));
        }
    }
}
