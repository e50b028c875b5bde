//! Weighted undirected graphs, Stoer–Wagner global minimum cut and HCS clustering.
//!
//! In ipercept the nodes are tracked features and an edge weight says how consistently two features
//! move together; clusters of the graph are candidate rigid bodies, and features that fit no cluster
//! are tracking noise.
//!
//! - [`Graph`]: nodes `0..n`, non-negative finite weights, parallel edges summed.
//! - [`stoer_wagner`] / [`StoerWagner`]: exact global minimum cut. Small graphs by Stoer & Wagner
//!   (1997) over a dense matrix (`O(n³)` time, `O(n²)` memory); from [`CONTRACTION_MIN_NODES`]
//!   nodes by its generalisation of Nagamochi, Ono & Ibaraki (1994), which contracts every edge a
//!   capped maximum-adjacency ordering proves safe, not just one pair per ordering
//!   ([`MinCutAlgorithm`]). On the 500-feature graphs of paper 000 (20 000 edges) one cut takes
//!   0.5 ms instead of 32 ms.
//! - [`hcs`]: highly connected subgraphs clustering (Hartuv & Shamir 2000), generalised to weights.
//!
//! # Weighted HCS rule
//!
//! Hartuv & Shamir call a graph on `n` nodes *highly connected* when its edge connectivity exceeds
//! `n / 2`. With weights, a subgraph `H` with `n` nodes, `m` edges of total weight `W` and minimum
//! cut `λ(H)` is highly connected when
//!
//! ```text
//! λ(H) > connectivity · (n / 2) · (W / m)        (W / m = mean edge weight of H)
//! ```
//!
//! which for unit weights and `connectivity = 1` is the classic `λ(H) > n / 2`. The rule does not
//! change when all weights are scaled. Equality (up to [`HC_REL_TOL`]) is *not* highly connected, as
//! in the paper.
//!
//! On *local* graphs, where a node only has edges to nodes within some reach (the feature graphs
//! of paper 000 join features at most 160 px apart), `n / 2` outgrows every node's degree as the
//! graph grows, and HCS peels a large piece node by node, one minimum cut each, until it is small
//! enough. [`HcsRule::HalfMeanDegree`] compares the cut with half the mean weighted degree
//! instead,
//!
//! ```text
//! λ(H) > connectivity · W / n        (2 W / n = mean weighted degree of H)
//! ```
//!
//! the same as the classic rule on a complete graph with unit weights (`W / n = (n − 1) / 2`), but
//! independent of `n` on a graph of bounded reach. With [`HcsParams::peel_low_degree`], nodes
//! whose degree is itself at most the threshold are removed as noise before a piece is cut, the
//! lowest first, each removal updating the degrees and the threshold: Hartuv & Shamir's
//! low-degree heuristic, which replaces a minimum cut per such node by a degree update. It is
//! not exact (exact HCS would cut first where the minimum cut is, and a node may then meet the
//! smaller threshold of its side), but every returned cluster still passes the rule.
//!
//! # Example
//!
//! ```
//! use kinematics_core::graph::{hcs, stoer_wagner, Graph, HcsParams};
//!
//! // Two triangles joined by one weak edge.
//! let mut g = Graph::new(6);
//! for (a, b) in [(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5)] {
//!     g.add_edge(a, b, 1.0)?;
//! }
//! g.add_edge(2, 3, 0.1)?;
//!
//! let cut = stoer_wagner(&g).ok_or("fewer than two nodes")?;
//! assert!((cut.weight - 0.1).abs() < 1e-12);
//! assert_eq!(cut.side, [0, 1, 2]);
//!
//! let found = hcs(&g, &HcsParams::default())?;
//! assert_eq!(found.clusters, [vec![0, 1, 2], vec![3, 4, 5]]);
//! assert!(found.noise.is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use alloc::vec;
use alloc::vec::Vec;
use core::fmt;

/// Largest total edge weight a [`Graph`] accepts.
///
/// A quarter of `f64::MAX`, so that every partial sum the algorithms form, in whatever order,
/// stays finite.
pub const MAX_TOTAL_WEIGHT: f64 = f64::MAX / 4.0;

/// Relative margin by which a minimum cut must exceed the HCS threshold.
///
/// Keeps cases that are equal in exact arithmetic (e.g. a 4-cycle: cut 2 = n/2) on the "not highly
/// connected" side despite rounding in the weight sums.
pub const HC_REL_TOL: f64 = 1e-12;

/// Marks "no node" in the internal index arrays.
const NO_NODE: usize = usize::MAX;

/// Errors of the graph module.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum GraphError {
    /// A node id is not below the node count.
    NodeOutOfRange {
        /// The offending id.
        node: usize,
        /// Number of nodes of the graph.
        node_count: usize,
    },
    /// An edge joins a node to itself; self-loops never cross a cut and are rejected.
    SelfLoop {
        /// The node.
        node: usize,
    },
    /// An edge weight is NaN, infinite or negative.
    InvalidWeight {
        /// First end of the edge.
        a: usize,
        /// Second end of the edge.
        b: usize,
        /// The rejected weight.
        weight: f64,
    },
    /// Adding the edge would raise the total weight above [`MAX_TOTAL_WEIGHT`].
    TotalWeightOverflow {
        /// First end of the edge.
        a: usize,
        /// Second end of the edge.
        b: usize,
    },
    /// [`HcsParams::connectivity`] is NaN, infinite or negative.
    InvalidConnectivity {
        /// The rejected value.
        connectivity: f64,
    },
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NodeOutOfRange { node, node_count } => {
                write!(
                    f,
                    "node {node} out of range for a graph of {node_count} nodes"
                )
            }
            Self::SelfLoop { node } => write!(f, "self-loop on node {node}"),
            Self::InvalidWeight { a, b, weight } => write!(
                f,
                "edge ({a}, {b}) has weight {weight}; weights must be finite and non-negative"
            ),
            Self::TotalWeightOverflow { a, b } => write!(
                f,
                "edge ({a}, {b}) would raise the total weight above {MAX_TOTAL_WEIGHT:e}"
            ),
            Self::InvalidConnectivity { connectivity } => write!(
                f,
                "HCS connectivity {connectivity} must be finite and non-negative"
            ),
        }
    }
}

impl core::error::Error for GraphError {}

/// Weighted undirected graph over nodes `0..node_count`.
///
/// Weights are finite and non-negative; adding an edge that exists adds to its weight; zero-weight
/// edges are not stored (for cuts an edge of weight zero and no edge are the same). Adjacency lists
/// are kept sorted, so every iteration order is deterministic.
#[derive(Debug, Clone, Default)]
pub struct Graph {
    /// `adj[a]`: `(b, weight)` sorted by `b`; each edge appears in both lists.
    adj: Vec<Vec<(usize, f64)>>,
    edge_count: usize,
    total_weight: f64,
}

/// An induced subgraph with its nodes' ids in the parent graph.
#[derive(Debug, Clone)]
pub struct Subgraph {
    /// The subgraph, over local nodes `0..original_from_local.len()`.
    pub graph: Graph,
    /// `original_from_local[i]` is the parent graph's id of local node `i`; ascending.
    pub original_from_local: Vec<usize>,
}

impl Graph {
    /// Graph with `node_count` nodes and no edges.
    #[must_use]
    pub fn new(node_count: usize) -> Self {
        Self {
            adj: vec![Vec::new(); node_count],
            edge_count: 0,
            total_weight: 0.0,
        }
    }

    /// Adds `weight` to the undirected edge `(a, b)`, creating it if absent.
    ///
    /// A zero weight is accepted and changes nothing.
    ///
    /// # Errors
    ///
    /// [`GraphError::NodeOutOfRange`], [`GraphError::SelfLoop`] for `a == b`,
    /// [`GraphError::InvalidWeight`] for a NaN, infinite or negative weight, and
    /// [`GraphError::TotalWeightOverflow`]. The graph is unchanged on error.
    pub fn add_edge(&mut self, a: usize, b: usize, weight: f64) -> Result<(), GraphError> {
        let total = self.check_edge(a, b, weight)?;
        if weight == 0.0 {
            return Ok(());
        }
        self.total_weight = total;
        let created = add_half_edge(&mut self.adj[a], b, weight);
        add_half_edge(&mut self.adj[b], a, weight);
        if created {
            self.edge_count += 1;
        }
        Ok(())
    }

    /// Validates an edge and returns the total weight after adding it.
    fn check_edge(&self, a: usize, b: usize, weight: f64) -> Result<f64, GraphError> {
        let node_count = self.node_count();
        for node in [a, b] {
            if node >= node_count {
                return Err(GraphError::NodeOutOfRange { node, node_count });
            }
        }
        if a == b {
            return Err(GraphError::SelfLoop { node: a });
        }
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(GraphError::InvalidWeight { a, b, weight });
        }
        let total = self.total_weight + weight;
        if total > MAX_TOTAL_WEIGHT {
            return Err(GraphError::TotalWeightOverflow { a, b });
        }
        Ok(total)
    }

    /// Number of nodes.
    #[inline]
    #[must_use]
    pub fn node_count(&self) -> usize {
        self.adj.len()
    }

    /// Number of (undirected, distinct) edges with positive weight.
    #[inline]
    #[must_use]
    pub fn edge_count(&self) -> usize {
        self.edge_count
    }

    /// Sum of all edge weights.
    #[inline]
    #[must_use]
    pub fn total_weight(&self) -> f64 {
        self.total_weight
    }

    /// Weight of edge `(a, b)`; `None` if there is no such edge or a node is out of range.
    #[must_use]
    pub fn edge_weight(&self, a: usize, b: usize) -> Option<f64> {
        let list = self.adj.get(a)?;
        let i = list.binary_search_by_key(&b, |&(v, _)| v).ok()?;
        list.get(i).map(|&(_, w)| w)
    }

    /// Neighbours of `node` with the edge weights, by ascending id; empty for a node out of range.
    ///
    /// `.len()` is the degree.
    pub fn neighbours(&self, node: usize) -> impl ExactSizeIterator<Item = (usize, f64)> + '_ {
        self.adj
            .get(node)
            .map_or(&[][..], Vec::as_slice)
            .iter()
            .copied()
    }

    /// Every edge once as `(a, b, weight)` with `a < b`, in lexicographic order.
    pub fn edges(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        self.adj.iter().enumerate().flat_map(|(a, list)| {
            let above = list.partition_point(|&(b, _)| b <= a);
            list.get(above..)
                .unwrap_or_default()
                .iter()
                .map(move |&(b, w)| (a, b, w))
        })
    }

    /// Connected components (through edges of positive weight), each sorted, ordered by their
    /// smallest node. Isolated nodes are components of their own.
    #[must_use]
    pub fn connected_components(&self) -> Vec<Vec<usize>> {
        let n = self.node_count();
        let mut seen = vec![false; n];
        let mut stack = Vec::new();
        let mut components = Vec::new();
        for start in 0..n {
            if seen[start] {
                continue;
            }
            let mut component = Vec::new();
            flood(self, start, &mut seen, &mut stack, &mut component);
            component.sort_unstable();
            components.push(component);
        }
        components
    }

    /// Subgraph induced by `nodes` (duplicates ignored, any order), with local ids assigned in
    /// ascending order of the original ids.
    ///
    /// # Errors
    ///
    /// [`GraphError::NodeOutOfRange`] if a node is not in this graph.
    pub fn induced_subgraph(&self, nodes: &[usize]) -> Result<Subgraph, GraphError> {
        let node_count = self.node_count();
        let mut original_from_local = nodes.to_vec();
        original_from_local.sort_unstable();
        original_from_local.dedup();
        if let Some(&node) = original_from_local.last() {
            if node >= node_count {
                return Err(GraphError::NodeOutOfRange { node, node_count });
            }
        }
        let mut local_from_original = vec![NO_NODE; node_count];
        for (local, &original) in original_from_local.iter().enumerate() {
            local_from_original[original] = local;
        }
        let mut adj = Vec::with_capacity(original_from_local.len());
        let mut edge_count = 0;
        let mut total_weight = 0.0;
        for (local, &original) in original_from_local.iter().enumerate() {
            // Local ids are monotone in original ids, so the filtered list stays sorted.
            let list: Vec<(usize, f64)> = self.adj[original]
                .iter()
                .filter_map(|&(v, w)| {
                    let l = local_from_original[v];
                    (l != NO_NODE).then_some((l, w))
                })
                .collect();
            for &(_, w) in list.iter().filter(|&&(l, _)| l > local) {
                edge_count += 1;
                total_weight += w;
            }
            adj.push(list);
        }
        Ok(Subgraph {
            graph: Graph {
                adj,
                edge_count,
                total_weight,
            },
            original_from_local,
        })
    }
}

/// Adds `weight` to `other` in a sorted adjacency list; returns whether the entry is new.
fn add_half_edge(list: &mut Vec<(usize, f64)>, other: usize, weight: f64) -> bool {
    match list.binary_search_by_key(&other, |&(v, _)| v) {
        Ok(i) => {
            if let Some(entry) = list.get_mut(i) {
                entry.1 += weight;
            }
            false
        }
        Err(i) => {
            list.insert(i, (other, weight));
            true
        }
    }
}

/// Depth-first flood fill from `start`, appending the reached unseen nodes to `out`.
fn flood(
    graph: &Graph,
    start: usize,
    seen: &mut [bool],
    stack: &mut Vec<usize>,
    out: &mut Vec<usize>,
) {
    seen[start] = true;
    stack.clear();
    stack.push(start);
    while let Some(v) = stack.pop() {
        out.push(v);
        for &(u, _) in &graph.adj[v] {
            if !seen[u] {
                seen[u] = true;
                stack.push(u);
            }
        }
    }
}

/// A global minimum cut.
#[derive(Debug, Clone, PartialEq)]
pub struct MinCut {
    /// Total weight of the edges crossing the cut.
    pub weight: f64,
    /// Nodes of the side that contains node 0, sorted; never all nodes. For a disconnected graph
    /// this is exactly the connected component of node 0 and `weight` is 0.
    pub side: Vec<usize>,
}

impl MinCut {
    /// Nodes of the other side, sorted, for a graph of `node_count` nodes.
    #[must_use]
    pub fn other_side(&self, node_count: usize) -> Vec<usize> {
        let mut side = self.side.iter().copied().peekable();
        (0..node_count)
            .filter(|&v| {
                if side.peek() == Some(&v) {
                    side.next();
                    false
                } else {
                    true
                }
            })
            .collect()
    }
}

/// Global minimum cut of `graph` by Stoer–Wagner; `None` for fewer than two nodes.
///
/// Allocates its scratch on each call; use [`StoerWagner`] to reuse it.
///
/// # Panics
///
/// Only if the `n × n` matrix of `f64` cannot be allocated (as any allocation failure).
#[must_use]
pub fn stoer_wagner(graph: &Graph) -> Option<MinCut> {
    StoerWagner::new().min_cut(graph)
}

/// Stoer–Wagner minimum cut with reusable scratch buffers.
///
/// The dense algorithm ([`MinCutAlgorithm::Dense`]): each phase grows the maximum-adjacency order by a linear scan over a flat
/// `n × n` weight matrix, so a cut costs `O(n³)` time and `8 n²` bytes, independent of the edge count.
/// The scan starts each phase from slot 0 and takes the first maximum, so results are deterministic.
#[derive(Debug, Clone, Default)]
pub struct StoerWagner {
    /// Row-major `n × n` weights between the super-nodes in slots `0..k` (stride `n`).
    weights: Vec<f64>,
    /// Weight from each slot to the nodes already added in this phase; `-∞` once added.
    attach: Vec<f64>,
    /// Original nodes of each slot, as linked lists: `head`/`tail` per slot, `next` per node.
    head: Vec<usize>,
    tail: Vec<usize>,
    next: Vec<usize>,
    /// Flood-fill scratch.
    seen: Vec<bool>,
    stack: Vec<usize>,
    algorithm: MinCutAlgorithm,
    contraction: ContractionScratch,
    /// The input graph as rows (for [`min_cut`](Self::min_cut)).
    rows: Rows,
}

/// A graph over nodes `0..n` in compressed rows: row `a` is `targets[offsets[a]..offsets[a + 1]]`
/// with `weights`, every edge in both rows, targets ascending.
#[derive(Debug, Clone, Default)]
struct Rows {
    offsets: Vec<usize>,
    targets: Vec<usize>,
    weights: Vec<f64>,
}

impl Rows {
    fn node_count(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    fn row(&self, a: usize) -> (&[usize], &[f64]) {
        let range = self.offsets[a]..self.offsets[a + 1];
        (&self.targets[range.clone()], &self.weights[range])
    }

    fn load_graph(&mut self, graph: &Graph) {
        self.offsets.clear();
        self.targets.clear();
        self.weights.clear();
        self.offsets.push(0);
        for list in &graph.adj {
            for &(b, w) in list {
                self.targets.push(b);
                self.weights.push(w);
            }
            self.offsets.push(self.targets.len());
        }
    }

    /// Loads the subgraph of `parent` induced by `nodes` (sorted, distinct), node `i` being
    /// `nodes[i]`; returns its edge count and total weight. `local` is scratch of at least the
    /// parent's size holding `NO_NODE`, and is left so.
    fn load_induced(
        &mut self,
        parent: &Rows,
        nodes: &[usize],
        local: &mut [usize],
    ) -> (usize, f64) {
        for (i, &v) in nodes.iter().enumerate() {
            local[v] = i;
        }
        self.offsets.clear();
        self.targets.clear();
        self.weights.clear();
        self.offsets.push(0);
        let (mut edges, mut total) = (0, 0.0);
        for (i, &v) in nodes.iter().enumerate() {
            let (targets, weights) = parent.row(v);
            for (&u, &w) in targets.iter().zip(weights) {
                let j = local[u];
                if j != NO_NODE {
                    self.targets.push(j);
                    self.weights.push(w);
                    if j > i {
                        edges += 1;
                        total += w;
                    }
                }
            }
            self.offsets.push(self.targets.len());
        }
        for &v in nodes {
            local[v] = NO_NODE;
        }
        (edges, total)
    }

    /// Appends the nodes connected to node 0 to `out` (unsorted).
    fn flood_from_zero(&self, seen: &mut Vec<bool>, stack: &mut Vec<usize>, out: &mut Vec<usize>) {
        seen.clear();
        seen.resize(self.node_count(), false);
        seen[0] = true;
        stack.clear();
        stack.push(0);
        while let Some(v) = stack.pop() {
            out.push(v);
            for &u in self.row(v).0 {
                if !seen[u] {
                    seen[u] = true;
                    stack.push(u);
                }
            }
        }
    }
}

impl StoerWagner {
    /// Empty scratch; buffers grow on first use.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Empty scratch that runs `algorithm`.
    #[must_use]
    pub fn with_algorithm(algorithm: MinCutAlgorithm) -> Self {
        Self {
            algorithm,
            ..Self::default()
        }
    }

    /// Global minimum cut of `graph`; `None` for fewer than two nodes.
    ///
    /// # Panics
    ///
    /// Only if the `n × n` matrix of `f64` cannot be allocated (as any allocation failure).
    #[must_use]
    pub fn min_cut(&mut self, graph: &Graph) -> Option<MinCut> {
        let mut rows = core::mem::take(&mut self.rows);
        rows.load_graph(graph);
        let cut = self.min_cut_of_rows(&rows);
        self.rows = rows;
        cut
    }

    /// [`min_cut`](Self::min_cut) of a graph given as rows.
    fn min_cut_of_rows(&mut self, rows: &Rows) -> Option<MinCut> {
        let n = rows.node_count();
        if n < 2 {
            return None;
        }
        // A disconnected graph has a zero cut; answering it here keeps `side` one component.
        let mut component = Vec::new();
        rows.flood_from_zero(&mut self.seen, &mut self.stack, &mut component);
        if component.len() < n {
            component.sort_unstable();
            return Some(MinCut {
                weight: 0.0,
                side: component,
            });
        }
        let dense = match self.algorithm {
            MinCutAlgorithm::Auto => n < CONTRACTION_MIN_NODES,
            MinCutAlgorithm::Dense => true,
            MinCutAlgorithm::Contraction => false,
        };
        Some(if dense {
            self.dense_min_cut(rows)
        } else {
            self.contraction_min_cut(rows)
        })
    }

    /// Stoer–Wagner on a connected graph with at least two nodes.
    fn dense_min_cut(&mut self, rows: &Rows) -> MinCut {
        let n = rows.node_count();
        let w = &mut self.weights;
        w.clear();
        // Saturating: an unrepresentable size becomes an allocation failure, not a short matrix.
        w.resize(n.saturating_mul(n), 0.0);
        for a in 0..n {
            let (targets, weights) = rows.row(a);
            for (&b, &weight) in targets.iter().zip(weights) {
                w[a * n + b] = weight;
            }
        }
        self.head.clear();
        self.head.extend(0..n);
        self.tail.clear();
        self.tail.extend(0..n);
        self.next.clear();
        self.next.resize(n, NO_NODE);
        self.attach.clear();
        self.attach.resize(n, 0.0);

        let mut best_weight = f64::INFINITY;
        let mut best_side = Vec::new();
        let mut k = n;
        while k > 1 {
            // One phase: maximum-adjacency order from slot 0; `s`, `t` are the last two added.
            let attach = &mut self.attach[..k];
            attach.fill(0.0);
            attach[0] = f64::NEG_INFINITY;
            let (mut s, mut t) = (0, 0);
            let mut cut_of_phase = 0.0;
            for _ in 1..k {
                let (next, value) = add_and_argmax(attach, &w[t * n..t * n + k]);
                attach[next] = f64::NEG_INFINITY;
                s = t;
                t = next;
                cut_of_phase = value;
            }
            if cut_of_phase < best_weight {
                best_weight = cut_of_phase;
                best_side.clear();
                let mut v = self.head[t];
                while v != NO_NODE {
                    best_side.push(v);
                    v = self.next[v];
                }
            }

            // Merge t into s.
            for j in 0..k {
                w[s * n + j] += w[t * n + j];
            }
            w[s * n + s] = 0.0;
            for j in 0..k {
                w[j * n + s] = w[s * n + j];
            }
            self.next[self.tail[s]] = self.head[t];
            self.tail[s] = self.tail[t];

            // Move the last slot into t's place so the live slots stay 0..k-1.
            let last = k - 1;
            if t != last {
                w.copy_within(last * n..last * n + k, t * n);
                for j in 0..last {
                    w[j * n + t] = w[j * n + last];
                }
                w[t * n + t] = 0.0;
                self.head[t] = self.head[last];
                self.tail[t] = self.tail[last];
            }
            k -= 1;
        }

        MinCut {
            weight: best_weight,
            side: normalise_side(best_side, n, &mut self.seen),
        }
    }
}

/// Graphs with at least this many nodes are cut by [`StoerWagner`]'s contraction algorithm
/// ([`MinCutAlgorithm::Auto`]); smaller ones by the dense scan, which is faster there.
pub const CONTRACTION_MIN_NODES: usize = 48;

/// Which exact algorithm [`StoerWagner`] runs. All give the same minimum cut weight; when
/// several cuts share it they may report different sides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum MinCutAlgorithm {
    /// [`Dense`](Self::Dense) below [`CONTRACTION_MIN_NODES`] nodes, else
    /// [`Contraction`](Self::Contraction) (default).
    #[default]
    Auto,
    /// Stoer–Wagner as published: one maximum-adjacency phase per merged pair, over a dense
    /// matrix. `O(n³)` time, `8 n²` bytes.
    Dense,
    /// Nagamochi–Ono–Ibaraki: each maximum-adjacency ordering (run with a heap over adjacency
    /// lists) proves a lower bound on the connectivity of every edge it scans, and all edges whose
    /// bound reaches the best cut known so far are contracted at once, not just the last pair as in
    /// Stoer–Wagner. `O(m log m)` per ordering; a few orderings usually suffice.
    Contraction,
}

/// Scratch of [`MinCutAlgorithm::Contraction`]: the contracted graph in compressed rows.
#[derive(Debug, Clone, Default)]
struct ContractionScratch {
    /// Row `a` of the current graph is `targets[offsets[a]..offsets[a + 1]]` (with `weights`).
    offsets: Vec<usize>,
    targets: Vec<usize>,
    weights: Vec<f64>,
    /// Next round's rows, built from the current ones.
    next_offsets: Vec<usize>,
    next_targets: Vec<usize>,
    next_weights: Vec<f64>,
    /// Weighted degree of each current node.
    degree: Vec<f64>,
    ord: Ordering,
    /// New id of each current node's group, and the current nodes grouped by new id.
    new_id: Vec<usize>,
    group_start: Vec<usize>,
    grouped: Vec<usize>,
    /// Merging parallel edges: accumulated weight and last writer per new node.
    acc: Vec<f64>,
    acc_owner: Vec<usize>,
    touched: Vec<usize>,
}

/// A maximum-adjacency ordering with priorities capped at a bound (Nagamochi & Ibaraki's bounded
/// ordering, as in Henzinger, Noe, Schulz & Strash 2018). When `y` is reached from `x`, its new
/// capped attachment is a lower bound on the connectivity between `x` and `y` (the weight of every
/// cut separating them), so reaching the cap proves they are never separated by a cut lighter than
/// it. Capped nodes all have the top priority: they wait on a stack, not the heap.
#[derive(Debug, Clone, Default)]
struct Ordering {
    /// Attachment to the scanned prefix (uncapped).
    attach: Vec<f64>,
    scanned: Vec<bool>,
    order: Vec<usize>,
    /// Indexed binary max-heap of unscanned, uncapped nodes keyed by `attach` (ties: smaller
    /// node first), and each node's slot in it (`NO_NODE` when absent).
    heap: Vec<usize>,
    slot: Vec<usize>,
    /// Nodes whose attachment reached the cap, in the order they reached it.
    capped: Vec<usize>,
    /// Union–find over the nodes: the pairs proven at least as connected as the cap are merged.
    parent: Vec<usize>,
}

impl Ordering {
    /// Runs the ordering over the `k` nodes of the rows from node 0, merging in `parent` every
    /// pair proven at least `cap` apart. With the nodes' `degree`s it also tracks the cut between
    /// each proper prefix of the order and the rest (a running sum), and returns the prefix
    /// length and running weight of the lightest such cut below `cap`.
    fn run(
        &mut self,
        offsets: &[usize],
        targets: &[usize],
        weights: &[f64],
        cap: f64,
        degree: Option<&[f64]>,
    ) -> Option<(usize, f64)> {
        let k = offsets.len() - 1;
        self.attach.clear();
        self.attach.resize(k, 0.0);
        self.scanned.clear();
        self.scanned.resize(k, false);
        self.parent.clear();
        self.parent.extend(0..k);
        self.order.clear();
        self.heap.clear();
        self.slot.clear();
        self.slot.resize(k, NO_NODE);
        self.capped.clear();
        self.raise(0);
        let mut prefix_cut = 0.0;
        let mut best_prefix: Option<(usize, f64)> = None;
        loop {
            let x = if let Some(x) = self.capped.pop() {
                x
            } else if let Some(x) = self.pop_top() {
                x
            } else {
                break;
            };
            self.scanned[x] = true;
            self.order.push(x);
            if let Some(degree) = degree {
                if self.order.len() < k {
                    prefix_cut += degree[x] - 2.0 * self.attach[x];
                    if prefix_cut < best_prefix.map_or(cap, |(_, w)| w) {
                        best_prefix = Some((self.order.len(), prefix_cut));
                    }
                }
            }
            for e in offsets[x]..offsets[x + 1] {
                let y = targets[e];
                if self.scanned[y] {
                    continue;
                }
                let before = self.attach[y];
                let q = before + weights[e];
                self.attach[y] = q;
                if q >= cap {
                    let (rx, ry) = (find(&mut self.parent, x), find(&mut self.parent, y));
                    self.parent[rx.max(ry)] = rx.min(ry);
                    if before < cap {
                        self.remove(y);
                        self.capped.push(y);
                    }
                } else {
                    self.raise(y);
                }
            }
        }
        best_prefix
    }

    /// Whether `a` comes before `b` in the heap order.
    #[inline]
    fn above(&self, a: usize, b: usize) -> bool {
        let (x, y) = (self.attach[a], self.attach[b]);
        x > y || (x == y && a < b)
    }

    /// Moves the node in heap slot `i` up to its place.
    #[inline]
    fn sift_up(&mut self, mut i: usize) {
        let v = self.heap[i];
        while i > 0 {
            let parent = (i - 1) / 2;
            let p = self.heap[parent];
            if !self.above(v, p) {
                break;
            }
            self.heap[i] = p;
            self.slot[p] = i;
            i = parent;
        }
        self.heap[i] = v;
        self.slot[v] = i;
    }

    /// Inserts `v` or restores the order after its key grew.
    #[inline]
    fn raise(&mut self, v: usize) {
        let i = self.slot[v];
        if i == NO_NODE {
            self.heap.push(v);
            self.sift_up(self.heap.len() - 1);
        } else {
            self.sift_up(i);
        }
    }

    /// Takes `v` out of the heap, wherever it is.
    fn remove(&mut self, v: usize) {
        let i = self.slot[v];
        if i == NO_NODE {
            return;
        }
        self.slot[v] = NO_NODE;
        let Some(last) = self.heap.pop() else {
            return;
        };
        if last == v {
            return;
        }
        self.heap[i] = last;
        self.slot[last] = i;
        self.sift_up(i);
        self.sift_down(self.slot[last]);
    }

    /// Removes and returns the top node.
    fn pop_top(&mut self) -> Option<usize> {
        let top = *self.heap.first()?;
        self.remove(top);
        Some(top)
    }

    fn sift_down(&mut self, mut i: usize) {
        let v = self.heap[i];
        let len = self.heap.len();
        loop {
            let left = 2 * i + 1;
            if left >= len {
                break;
            }
            let right = left + 1;
            let child = if right < len && self.above(self.heap[right], self.heap[left]) {
                right
            } else {
                left
            };
            let c = self.heap[child];
            if !self.above(c, v) {
                break;
            }
            self.heap[i] = c;
            self.slot[c] = i;
            i = child;
        }
        self.heap[i] = v;
        self.slot[v] = i;
    }
}

fn find(parent: &mut [usize], mut v: usize) -> usize {
    while parent[v] != v {
        parent[v] = parent[parent[v]];
        v = parent[v];
    }
    v
}

impl StoerWagner {
    /// Contraction (Nagamochi–Ono–Ibaraki) minimum cut of a connected graph with at least two
    /// nodes; see [`MinCutAlgorithm::Contraction`].
    ///
    /// Invariant: `best_weight` is the exact weight of the cut `best_side` of the input graph, and
    /// two current nodes are only merged when every cut separating them weighs at least
    /// `best_weight`, so a minimum cut survives every contraction or `best_side` is one.
    fn contraction_min_cut(&mut self, rows: &Rows) -> MinCut {
        let n = rows.node_count();
        let c = &mut self.contraction;
        c.offsets.clone_from(&rows.offsets);
        c.targets.clone_from(&rows.targets);
        c.weights.clone_from(&rows.weights);
        // Members of each current node, as linked lists over the original nodes.
        let (head, tail, next) = (&mut self.head, &mut self.tail, &mut self.next);
        head.clear();
        head.extend(0..n);
        tail.clear();
        tail.extend(0..n);
        next.clear();
        next.resize(n, NO_NODE);
        let members = |head: &[usize], next: &[usize], a: usize, out: &mut Vec<usize>| {
            let mut v = head[a];
            while v != NO_NODE {
                out.push(v);
                v = next[v];
            }
        };

        let mut best_weight = f64::INFINITY;
        let mut best_side = Vec::new();
        let mut k = n;
        while k >= 2 {
            // Trivial cuts: one current node against the rest.
            c.degree.clear();
            for a in 0..k {
                let d: f64 = c.weights[c.offsets[a]..c.offsets[a + 1]].iter().sum();
                c.degree.push(d);
                if d < best_weight {
                    best_weight = d;
                    best_side.clear();
                    members(head, next, a, &mut best_side);
                }
            }
            if k == 2 {
                break;
            }

            // One capped ordering: merges what it proves at least `best_weight` connected, and
            // finds the lightest prefix cut (re-summed exactly below; the running sum may round).
            let best_prefix = c.ord.run(
                &c.offsets,
                &c.targets,
                &c.weights,
                best_weight,
                Some(&c.degree),
            );
            if let Some((len, _)) = best_prefix {
                // Exact weight of that prefix, summed from the rows (no cancellation).
                c.ord.scanned.fill(false);
                for &a in &c.ord.order[..len] {
                    c.ord.scanned[a] = true;
                }
                let mut exact = 0.0;
                for &a in &c.ord.order[..len] {
                    for e in c.offsets[a]..c.offsets[a + 1] {
                        if !c.ord.scanned[c.targets[e]] {
                            exact += c.weights[e];
                        }
                    }
                }
                if exact < best_weight {
                    best_weight = exact;
                    best_side.clear();
                    for &a in &c.ord.order[..len] {
                        members(head, next, a, &mut best_side);
                    }
                }
            }

            // Number the groups; without a merge (only possible through rounding, as the last
            // node's attachment is its degree) merge the last two nodes, as Stoer–Wagner would.
            let mut groups = number_groups(c, k);
            if groups == k {
                if let [.., s, t] = c.ord.order[..] {
                    c.ord.parent[s.max(t)] = s.min(t);
                }
                groups = number_groups(c, k);
            }

            // Group the current nodes by new id (counting sort, stable).
            c.group_start.clear();
            c.group_start.resize(groups + 1, 0);
            for a in 0..k {
                c.group_start[c.new_id[a] + 1] += 1;
            }
            for g in 0..groups {
                c.group_start[g + 1] += c.group_start[g];
            }
            c.grouped.clear();
            c.grouped.resize(k, 0);
            for a in 0..k {
                let g = c.new_id[a];
                c.grouped[c.group_start[g]] = a;
                c.group_start[g] += 1;
            }
            // Each start was advanced to the next group's start; shift back.
            for g in (1..=groups).rev() {
                c.group_start[g] = c.group_start[g - 1];
            }
            c.group_start[0] = 0;

            // Rows and member lists of the contracted graph.
            c.next_offsets.clear();
            c.next_targets.clear();
            c.next_weights.clear();
            c.next_offsets.push(0);
            c.acc.clear();
            c.acc.resize(groups, 0.0);
            c.acc_owner.clear();
            c.acc_owner.resize(groups, NO_NODE);
            let mut merged_head = Vec::with_capacity(groups);
            let mut merged_tail = Vec::with_capacity(groups);
            for g in 0..groups {
                c.touched.clear();
                let (mut h, mut t) = (NO_NODE, NO_NODE);
                for &a in &c.grouped[c.group_start[g]..c.group_start[g + 1]] {
                    if h == NO_NODE {
                        h = head[a];
                    } else {
                        next[t] = head[a];
                    }
                    t = tail[a];
                    for e in c.offsets[a]..c.offsets[a + 1] {
                        let other = c.new_id[c.targets[e]];
                        if other == g {
                            continue;
                        }
                        if c.acc_owner[other] != g {
                            c.acc_owner[other] = g;
                            c.acc[other] = 0.0;
                            c.touched.push(other);
                        }
                        c.acc[other] += c.weights[e];
                    }
                }
                merged_head.push(h);
                merged_tail.push(t);
                for &other in &c.touched {
                    c.next_targets.push(other);
                    c.next_weights.push(c.acc[other]);
                }
                c.next_offsets.push(c.next_targets.len());
            }
            *head = merged_head;
            *tail = merged_tail;
            core::mem::swap(&mut c.offsets, &mut c.next_offsets);
            core::mem::swap(&mut c.targets, &mut c.next_targets);
            core::mem::swap(&mut c.weights, &mut c.next_weights);
            k = groups;
        }
        MinCut {
            weight: best_weight,
            side: normalise_side(best_side, n, &mut self.seen),
        }
    }
}

/// Gives each union–find group of the `k` current nodes an id in order of first appearance;
/// returns the number of groups.
fn number_groups(c: &mut ContractionScratch, k: usize) -> usize {
    c.new_id.clear();
    c.new_id.resize(k, NO_NODE);
    let mut groups = 0;
    for a in 0..k {
        let r = find(&mut c.ord.parent, a);
        if c.new_id[r] == NO_NODE {
            c.new_id[r] = groups;
            groups += 1;
        }
        c.new_id[a] = c.new_id[r];
    }
    groups
}

/// The side of a cut that contains node 0, sorted.
fn normalise_side(mut side: Vec<usize>, n: usize, seen: &mut Vec<bool>) -> Vec<usize> {
    if !side.contains(&0) {
        seen.clear();
        seen.resize(n, false);
        for &v in &side {
            seen[v] = true;
        }
        side.clear();
        side.extend((0..n).filter(|&v| !seen[v]));
    }
    side.sort_unstable();
    side
}

/// Independent running maxima in [`add_and_argmax`]; breaks the compare-and-select dependency
/// chain so the scan is not latency bound.
const ARGMAX_LANES: usize = 4;

/// `attach += row`, returning the first index of the largest new value and that value.
///
/// Added slots hold `-∞` and stay there (row entries are finite), so the scan needs no mask. Each
/// lane keeps its first maximum and the reduction prefers the smaller index on ties, so the result
/// is exactly that of a sequential first-maximum scan.
#[inline]
fn add_and_argmax(attach: &mut [f64], row: &[f64]) -> (usize, f64) {
    let mut best = [f64::NEG_INFINITY; ARGMAX_LANES];
    let mut best_i = [0usize; ARGMAX_LANES];
    let mut a_chunks = attach.chunks_exact_mut(ARGMAX_LANES);
    let mut r_chunks = row.chunks_exact(ARGMAX_LANES);
    let mut base = 0;
    for (a, r) in (&mut a_chunks).zip(&mut r_chunks) {
        for lane in 0..ARGMAX_LANES {
            let v = a[lane] + r[lane];
            a[lane] = v;
            if v > best[lane] {
                best[lane] = v;
                best_i[lane] = base + lane;
            }
        }
        base += ARGMAX_LANES;
    }
    let a_tail = a_chunks.into_remainder();
    for (lane, (a, &r)) in a_tail.iter_mut().zip(r_chunks.remainder()).enumerate() {
        let v = *a + r;
        *a = v;
        if v > best[lane] {
            best[lane] = v;
            best_i[lane] = base + lane;
        }
    }
    let mut result = (best_i[0], best[0]);
    for lane in 1..ARGMAX_LANES {
        let (i, v) = (best_i[lane], best[lane]);
        if v > result.1 || (v == result.1 && i < result.0) {
            result = (i, v);
        }
    }
    result
}

/// The threshold a piece's minimum cut must exceed to be highly connected (see the
/// [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HcsRule {
    /// Hartuv & Shamir's, weighted: `λ > connectivity · (n / 2) · (W / m)`.
    #[default]
    HalfNodes,
    /// For graphs of bounded reach: `λ > connectivity · W / n`, half the mean weighted degree.
    HalfMeanDegree,
}

impl HcsRule {
    /// The threshold for a piece of `node_count` nodes and `edge_count` edges of total weight
    /// `total_weight` (`None` without edges: never highly connected).
    #[must_use]
    pub fn threshold(
        self,
        connectivity: f64,
        node_count: usize,
        edge_count: usize,
        total_weight: f64,
    ) -> Option<f64> {
        if edge_count == 0 || node_count == 0 {
            return None;
        }
        Some(match self {
            Self::HalfNodes => {
                connectivity * 0.5 * node_count as f64 * (total_weight / edge_count as f64)
            }
            Self::HalfMeanDegree => connectivity * total_weight / node_count as f64,
        })
    }
}

/// Parameters of [`hcs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HcsParams {
    /// Smallest cluster kept; smaller highly connected pieces are returned as noise. Values below 2
    /// act as 2: a single node is never a cluster. Default 3, the smallest size at which "highly
    /// connected" means more than "joined by an edge".
    pub min_cluster_size: usize,
    /// Factor on the HCS threshold (see the [module docs](self)); 1.0 (default) is Hartuv & Shamir's
    /// rule, larger values demand denser clusters, 0.0 accepts every connected piece.
    pub connectivity: f64,
    /// The threshold's form (default [`HcsRule::HalfNodes`], Hartuv & Shamir's).
    pub rule: HcsRule,
    /// Remove nodes whose degree is at most the threshold before cutting a piece (default
    /// false: exact HCS). See the [module docs](self).
    pub peel_low_degree: bool,
}

impl Default for HcsParams {
    fn default() -> Self {
        Self {
            min_cluster_size: 3,
            connectivity: 1.0,
            rule: HcsRule::HalfNodes,
            peel_low_degree: false,
        }
    }
}

impl HcsParams {
    /// Checks the parameters.
    ///
    /// # Errors
    ///
    /// [`GraphError::InvalidConnectivity`] if `connectivity` is NaN, infinite or negative.
    pub fn validate(&self) -> Result<(), GraphError> {
        let c = self.connectivity;
        if c.is_finite() && c >= 0.0 {
            Ok(())
        } else {
            Err(GraphError::InvalidConnectivity { connectivity: c })
        }
    }
}

/// Result of [`hcs`], in the graph's node ids.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Clusters {
    /// Clusters, each sorted, ordered by their first (smallest) node.
    pub clusters: Vec<Vec<usize>>,
    /// Nodes in no cluster, sorted.
    pub noise: Vec<usize>,
}

/// HCS clustering: splits `graph` along minimum cuts until every piece is highly connected
/// (rule in the [module docs](self)); pieces smaller than `min_cluster_size` become noise.
///
/// Connected components are separated first; the recursion runs on an explicit work stack. Every
/// node ends up in exactly one cluster or in `noise`. Deterministic. Worst case `O(n⁴)` (a min cut per
/// split, up to `n` splits); in practice a few cuts per cluster.
///
/// # Errors
///
/// [`GraphError::InvalidConnectivity`] from [`HcsParams::validate`].
pub fn hcs(graph: &Graph, params: &HcsParams) -> Result<Clusters, GraphError> {
    params.validate()?;
    let min_size = params.min_cluster_size.max(2);
    let mut cutter = StoerWagner::new();
    let mut parent = Rows::default();
    parent.load_graph(graph);
    let mut local = vec![NO_NODE; graph.node_count()];
    let mut rows = Rows::default();
    let mut peel = Peel::default();
    let mut out = Clusters::default();
    let mut work = graph.connected_components();
    work.reverse();
    while let Some(nodes) = work.pop() {
        if nodes.len() < min_size {
            // No piece of it can reach the minimum size.
            out.noise.extend_from_slice(&nodes);
            continue;
        }
        let (edge_count, total_weight) = rows.load_induced(&parent, &nodes, &mut local);
        if params.peel_low_degree && peel.run(&rows, edge_count, total_weight, params) {
            // Some nodes went: the rest, in its connected pieces, is new work.
            for (i, &v) in nodes.iter().enumerate() {
                if peel.removed[i] {
                    out.noise.push(v);
                }
            }
            let start = work.len();
            peel.remaining_components(&rows, |component| {
                work.push(component.iter().map(|&l| nodes[l]).collect());
            });
            work[start..].reverse();
            continue;
        }
        let Some(cut) = cutter.min_cut_of_rows(&rows) else {
            out.noise.extend_from_slice(&nodes);
            continue;
        };
        let n = nodes.len();
        if is_highly_connected(n, edge_count, total_weight, cut.weight, params) {
            out.clusters.push(nodes);
            continue;
        }
        // Both sides are ascending in local ids, hence in original ids.
        let other = cut.other_side(n);
        let to_original = |side: Vec<usize>| side.into_iter().map(|l| nodes[l]).collect();
        work.push(to_original(other));
        work.push(to_original(cut.side));
    }
    out.noise.sort_unstable();
    out.clusters.sort_unstable_by_key(|c| c.first().copied());
    Ok(out)
}

/// The weighted HCS rule of the module docs.
#[inline]
#[must_use]
fn is_highly_connected(
    node_count: usize,
    edge_count: usize,
    total_weight: f64,
    cut_weight: f64,
    params: &HcsParams,
) -> bool {
    params
        .rule
        .threshold(params.connectivity, node_count, edge_count, total_weight)
        .is_some_and(|threshold| exceeds(cut_weight, threshold))
}

/// Whether a cut or degree is above an HCS threshold, by more than [`HC_REL_TOL`].
#[inline]
fn exceeds(value: f64, threshold: f64) -> bool {
    value > threshold * (1.0 + HC_REL_TOL)
}

/// Scratch of the low-degree peeling of [`hcs`].
#[derive(Debug, Default)]
struct Peel {
    /// Weighted degree of each node among the nodes not removed.
    degree: Vec<f64>,
    removed: Vec<bool>,
    stack: Vec<usize>,
    component: Vec<usize>,
}

impl Peel {
    /// Removes, lowest degree first (ties: lowest id), every node whose degree is at most the
    /// threshold of the nodes left, until none is; `true` when any was removed (`removed`
    /// flags them). A piece's last node is never removed here.
    fn run(
        &mut self,
        rows: &Rows,
        edge_count: usize,
        total_weight: f64,
        params: &HcsParams,
    ) -> bool {
        let n = rows.node_count();
        self.removed.clear();
        self.removed.resize(n, false);
        self.degree.clear();
        self.degree
            .extend((0..n).map(|a| rows.row(a).1.iter().sum::<f64>()));
        let (mut left, mut edges, mut total) = (n, edge_count, total_weight);
        let mut any = false;
        while left > 1 {
            let Some(threshold) = params
                .rule
                .threshold(params.connectivity, left, edges, total)
            else {
                break;
            };
            let mut lowest: Option<(usize, f64)> = None;
            for (a, (&d, &gone)) in self.degree.iter().zip(&self.removed).enumerate() {
                if !gone && lowest.is_none_or(|(_, l)| d < l) {
                    lowest = Some((a, d));
                }
            }
            let Some((v, d)) = lowest else { break };
            if exceeds(d, threshold) {
                break;
            }
            self.removed[v] = true;
            any = true;
            left -= 1;
            let (targets, weights) = rows.row(v);
            for (&u, &w) in targets.iter().zip(weights) {
                if !self.removed[u] {
                    self.degree[u] -= w;
                    edges -= 1;
                    total -= w;
                }
            }
        }
        any
    }

    /// Calls `emit` with each connected component of the nodes not removed, sorted, in the
    /// order of their smallest node.
    fn remaining_components(&mut self, rows: &Rows, mut emit: impl FnMut(&[usize])) {
        let n = rows.node_count();
        let mut seen = core::mem::take(&mut self.removed);
        for start in 0..n {
            if seen[start] {
                continue;
            }
            seen[start] = true;
            self.component.clear();
            self.stack.clear();
            self.stack.push(start);
            while let Some(v) = self.stack.pop() {
                self.component.push(v);
                for &u in rows.row(v).0 {
                    if !seen[u] {
                        seen[u] = true;
                        self.stack.push(u);
                    }
                }
            }
            self.component.sort_unstable();
            emit(&self.component);
        }
        self.removed = seen;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::format;
    use proptest::prelude::*;
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// Absolute-plus-relative tolerance on cut weights (sums of at most ~50 weights below 10).
    const CUT_TOL: f64 = 1e-9;

    fn close(a: f64, b: f64) -> bool {
        crate::math::abs(a - b) <= CUT_TOL * (1.0 + crate::math::abs(a).max(crate::math::abs(b)))
    }

    fn hc(graph: &Graph, cut_weight: f64, params: &HcsParams) -> bool {
        is_highly_connected(
            graph.node_count(),
            graph.edge_count(),
            graph.total_weight(),
            cut_weight,
            params,
        )
    }

    fn graph_from(n: usize, edges: &[(usize, usize, f64)]) -> Graph {
        let mut g = Graph::new(n);
        for &(a, b, w) in edges {
            g.add_edge(a, b, w).unwrap();
        }
        g
    }

    /// Weight of the edges with exactly one end in `side`, from the raw edge list.
    fn cut_weight(n: usize, edges: &[(usize, usize, f64)], side: &[usize]) -> f64 {
        let mut inside = vec![false; n];
        for &v in side {
            inside[v] = true;
        }
        edges
            .iter()
            .filter(|&&(a, b, _)| inside[a] != inside[b])
            .map(|&(_, _, w)| w)
            .sum()
    }

    /// Minimum over all 2^(n-1) - 1 bipartitions (node 0 fixed on the side not in the mask).
    fn brute_force_min_cut(n: usize, edges: &[(usize, usize, f64)]) -> f64 {
        let mut best = f64::INFINITY;
        for mask in 1u32..(1 << (n - 1)) {
            let in_b = |v: usize| v > 0 && mask & (1 << (v - 1)) != 0;
            let w: f64 = edges
                .iter()
                .filter(|&&(a, b, _)| in_b(a) != in_b(b))
                .map(|&(_, _, w)| w)
                .sum();
            best = best.min(w);
        }
        best
    }

    fn weight_strategy() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(0.0),
            (1u8..=3).prop_map(f64::from),
            0.0f64..10.0,
            1e-6f64..1e-3,
        ]
    }

    /// Random graphs of 2..=max_n nodes: each pair present with a random density (so sparse and
    /// disconnected graphs are common), plus a few repeated edges to exercise weight summation.
    fn graph_strategy(max_n: usize) -> impl Strategy<Value = (usize, Vec<(usize, usize, f64)>)> {
        (2usize..=max_n, 0.0f64..=1.0).prop_flat_map(|(n, density)| {
            let pairs = n * (n - 1) / 2;
            (
                Just(n),
                proptest::collection::vec((0.0f64..1.0, weight_strategy()), pairs),
                proptest::collection::vec((0..n, 0..n, weight_strategy()), 0..4),
            )
                .prop_map(move |(n, cells, extra)| {
                    let mut edges = Vec::new();
                    let mut cell = cells.into_iter();
                    for a in 0..n {
                        for b in a + 1..n {
                            if let Some((u, w)) = cell.next() {
                                if u < density {
                                    edges.push((a, b, w));
                                }
                            }
                        }
                    }
                    edges.extend(extra.into_iter().filter(|&(a, b, _)| a != b));
                    (n, edges)
                })
        })
    }

    proptest! {
        #[test]
        fn stoer_wagner_matches_brute_force((n, edges) in graph_strategy(10)) {
            let g = graph_from(n, &edges);
            let cut = stoer_wagner(&g).unwrap();
            let brute = brute_force_min_cut(n, &edges);
            prop_assert!(close(cut.weight, brute), "sw {} brute {}", cut.weight, brute);
            prop_assert!(close(cut_weight(n, &edges, &cut.side), cut.weight));
            prop_assert!(!cut.side.is_empty() && cut.side.len() < n);
            prop_assert_eq!(cut.side[0], 0);
            prop_assert!(cut.side.windows(2).all(|p| p[0] < p[1]));
            let other = cut.other_side(n);
            prop_assert_eq!(other.len() + cut.side.len(), n);
            prop_assert!(other.iter().all(|v| cut.side.binary_search(v).is_err()));
        }

        #[test]
        fn contraction_matches_brute_force((n, edges) in graph_strategy(10)) {
            let g = graph_from(n, &edges);
            let cut = StoerWagner::with_algorithm(MinCutAlgorithm::Contraction)
                .min_cut(&g)
                .unwrap();
            let brute = brute_force_min_cut(n, &edges);
            prop_assert!(close(cut.weight, brute), "contraction {} brute {}", cut.weight, brute);
            prop_assert!(close(cut_weight(n, &edges, &cut.side), cut.weight));
            prop_assert!(!cut.side.is_empty() && cut.side.len() < n);
            prop_assert_eq!(cut.side[0], 0);
            prop_assert!(cut.side.windows(2).all(|p| p[0] < p[1]));
        }

        /// Larger graphs than brute force can check: the two algorithms agree on the weight, and
        /// each reported side weighs what is claimed.
        #[test]
        fn contraction_matches_dense((n, edges) in graph_strategy(80)) {
            let g = graph_from(n, &edges);
            let dense = StoerWagner::with_algorithm(MinCutAlgorithm::Dense).min_cut(&g).unwrap();
            let mut contraction = StoerWagner::with_algorithm(MinCutAlgorithm::Contraction);
            let _ = contraction.min_cut(&graph_from(n + 3, &edges));
            let cut = contraction.min_cut(&g).unwrap();
            prop_assert!(close(cut.weight, dense.weight), "contraction {} dense {}", cut.weight, dense.weight);
            prop_assert!(close(cut_weight(n, &edges, &cut.side), cut.weight));
            prop_assert!(!cut.side.is_empty() && cut.side.len() < n);
        }

        #[test]
        fn reused_scratch_gives_same_cut((n, edges) in graph_strategy(10)) {
            let g = graph_from(n, &edges);
            let mut big = Graph::new(12);
            for a in 0..12 {
                for b in a + 1..12 {
                    big.add_edge(a, b, 1.0).unwrap();
                }
            }
            let mut sw = StoerWagner::new();
            let _ = sw.min_cut(&big);
            prop_assert_eq!(sw.min_cut(&g), stoer_wagner(&g));
            prop_assert_eq!(sw.min_cut(&g), stoer_wagner(&g));
        }

        #[test]
        fn hcs_partitions_into_highly_connected_clusters(
            (n, edges) in graph_strategy(24),
            rule in prop_oneof![Just(HcsRule::HalfNodes), Just(HcsRule::HalfMeanDegree)],
            peel_low_degree in any::<bool>(),
        ) {
            let g = graph_from(n, &edges);
            let params = HcsParams { rule, peel_low_degree, ..HcsParams::default() };
            let found = hcs(&g, &params).unwrap();
            prop_assert_eq!(&found, &hcs(&g, &params).unwrap());
            let mut all: Vec<usize> = found.clusters.iter().flatten().copied().collect();
            all.extend(&found.noise);
            all.sort_unstable();
            prop_assert_eq!(all, (0..n).collect::<Vec<_>>());
            prop_assert!(found.noise.windows(2).all(|p| p[0] < p[1]));
            prop_assert!(found.clusters.windows(2).all(|p| p[0][0] < p[1][0]));
            for cluster in &found.clusters {
                prop_assert!(cluster.len() >= params.min_cluster_size);
                prop_assert!(cluster.windows(2).all(|p| p[0] < p[1]));
                let sub = g.induced_subgraph(cluster).unwrap();
                let cut = stoer_wagner(&sub.graph).unwrap();
                prop_assert!(hc(&sub.graph, cut.weight, &params));
            }
        }
    }

    /// HCS as published, with nothing but dense Stoer–Wagner cuts, and the low-degree peeling
    /// done naively (a fresh induced subgraph per removal): the oracle of [`hcs`]'s faster cuts,
    /// single-node steps and peeling.
    fn reference_hcs(graph: &Graph, params: &HcsParams) -> Clusters {
        let min_size = params.min_cluster_size.max(2);
        let mut cutter = StoerWagner::with_algorithm(MinCutAlgorithm::Dense);
        let mut out = Clusters::default();
        let mut work = graph.connected_components();
        while let Some(mut nodes) = work.pop() {
            if nodes.len() < min_size {
                out.noise.extend_from_slice(&nodes);
                continue;
            }
            if params.peel_low_degree {
                let before = nodes.len();
                while nodes.len() > 1 {
                    let sub = graph.induced_subgraph(&nodes).unwrap();
                    let Some(threshold) = params.rule.threshold(
                        params.connectivity,
                        nodes.len(),
                        sub.graph.edge_count(),
                        sub.graph.total_weight(),
                    ) else {
                        break;
                    };
                    let (v, d) = (0..nodes.len())
                        .map(|v| (v, sub.graph.neighbours(v).map(|(_, w)| w).sum::<f64>()))
                        .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
                    if exceeds(d, threshold) {
                        break;
                    }
                    out.noise.push(nodes.remove(v));
                }
                if nodes.len() < before {
                    let sub = graph.induced_subgraph(&nodes).unwrap();
                    let mut parts: Vec<Vec<usize>> = sub
                        .graph
                        .connected_components()
                        .into_iter()
                        .map(|c| c.into_iter().map(|l| sub.original_from_local[l]).collect())
                        .collect();
                    parts.reverse();
                    work.extend(parts);
                    continue;
                }
            }
            let sub = graph.induced_subgraph(&nodes).unwrap();
            let cut = cutter.min_cut(&sub.graph).unwrap();
            if hc(&sub.graph, cut.weight, params) {
                out.clusters.push(nodes);
            } else {
                let map = |side: Vec<usize>| -> Vec<usize> {
                    side.into_iter()
                        .map(|l| sub.original_from_local[l])
                        .collect()
                };
                work.push(map(cut.other_side(nodes.len())));
                work.push(map(cut.side));
            }
        }
        out.noise.sort_unstable();
        out.clusters.sort_unstable_by_key(|c| c.first().copied());
        out
    }

    /// Random points in a square, joined when closer than `reach` with a weight falling with the
    /// distance (continuous, so cuts are not tied), and blobs of them: the shape of the feature
    /// graphs of paper 000, whose weakest nodes HCS cuts off one by one.
    fn geometric_strategy() -> impl Strategy<Value = (usize, Vec<(usize, usize, f64)>)> {
        (20usize..140, 0.15f64..0.5, any::<u64>()).prop_map(|(n, reach, seed)| {
            let mut rng = Pcg64::seed_from_u64(seed);
            let points: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)])
                .collect();
            let mut edges = Vec::new();
            for a in 0..n {
                for b in a + 1..n {
                    let d = ((points[a][0] - points[b][0]).powi(2)
                        + (points[a][1] - points[b][1]).powi(2))
                    .sqrt();
                    if d < reach {
                        edges.push((a, b, (1.0 - d / reach) * rng.random_range(0.5..1.0)));
                    }
                }
            }
            (n, edges)
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn hcs_matches_the_published_algorithm(
            (n, edges) in geometric_strategy(),
            connectivity in prop_oneof![Just(0.5), Just(1.0)],
            rule in prop_oneof![Just(HcsRule::HalfNodes), Just(HcsRule::HalfMeanDegree)],
            peel_low_degree in any::<bool>(),
        ) {
            let g = graph_from(n, &edges);
            for min_cluster_size in [3, 5] {
                let params = HcsParams { min_cluster_size, connectivity, rule, peel_low_degree };
                prop_assert_eq!(hcs(&g, &params).unwrap(), reference_hcs(&g, &params));
            }
        }
    }

    proptest! {
        #[test]
        fn lane_argmax_matches_sequential_first_maximum(
            cells in proptest::collection::vec((0u8..4, 0u8..3, any::<bool>()), 1..23),
        ) {
            // Small integer values force ties; `added` slots hold -inf as in a phase.
            let mut attach: Vec<f64> = cells
                .iter()
                .map(|&(a, _, added)| if added { f64::NEG_INFINITY } else { f64::from(a) })
                .collect();
            prop_assume!(attach.iter().any(|v| v.is_finite()));
            let row: Vec<f64> = cells.iter().map(|&(_, r, _)| f64::from(r)).collect();
            let expected: Vec<f64> = attach.iter().zip(&row).map(|(a, r)| a + r).collect();
            let mut first_max = 0;
            for (i, &v) in expected.iter().enumerate() {
                if v > expected[first_max] {
                    first_max = i;
                }
            }
            let got = add_and_argmax(&mut attach, &row);
            prop_assert_eq!(got, (first_max, expected[first_max]));
            prop_assert_eq!(attach, expected);
        }
    }

    #[test]
    fn graph_accessors() {
        let mut g = Graph::new(4);
        g.add_edge(0, 1, 1.0).unwrap();
        g.add_edge(1, 0, 0.5).unwrap();
        g.add_edge(2, 1, 2.0).unwrap();
        g.add_edge(0, 3, 0.0).unwrap();
        assert_eq!(g.node_count(), 4);
        assert_eq!(g.edge_count(), 2);
        assert_eq!(g.total_weight(), 3.5);
        assert_eq!(g.edge_weight(0, 1), Some(1.5));
        assert_eq!(g.edge_weight(1, 0), Some(1.5));
        assert_eq!(g.edge_weight(0, 3), None);
        assert_eq!(g.edge_weight(9, 0), None);
        assert_eq!(g.neighbours(1).collect::<Vec<_>>(), [(0, 1.5), (2, 2.0)]);
        assert_eq!(g.neighbours(1).len(), 2);
        assert_eq!(g.neighbours(7).len(), 0);
        assert_eq!(g.edges().collect::<Vec<_>>(), [(0, 1, 1.5), (1, 2, 2.0)]);
        assert_eq!(g.connected_components(), [vec![0, 1, 2], vec![3]]);
    }

    #[test]
    fn bad_edges_are_rejected_and_leave_graph_unchanged() {
        let mut g = Graph::new(3);
        g.add_edge(0, 1, 1.0).unwrap();
        assert!(matches!(
            g.add_edge(0, 1, f64::NAN),
            Err(GraphError::InvalidWeight { a: 0, b: 1, weight }) if weight.is_nan()
        ));
        assert_eq!(
            g.add_edge(1, 2, -1.0),
            Err(GraphError::InvalidWeight {
                a: 1,
                b: 2,
                weight: -1.0
            })
        );
        assert!(matches!(
            g.add_edge(1, 2, f64::INFINITY),
            Err(GraphError::InvalidWeight { .. })
        ));
        assert_eq!(g.add_edge(2, 2, 1.0), Err(GraphError::SelfLoop { node: 2 }));
        assert_eq!(
            g.add_edge(0, 3, 1.0),
            Err(GraphError::NodeOutOfRange {
                node: 3,
                node_count: 3
            })
        );
        g.add_edge(1, 2, MAX_TOTAL_WEIGHT / 2.0).unwrap();
        assert_eq!(
            g.add_edge(0, 2, MAX_TOTAL_WEIGHT),
            Err(GraphError::TotalWeightOverflow { a: 0, b: 2 })
        );
        assert_eq!(g.edge_count(), 2);
        assert_eq!(g.edge_weight(0, 1), Some(1.0));
        assert_eq!(g.edge_weight(0, 2), None);
        let msg = format!(
            "{}",
            GraphError::InvalidWeight {
                a: 4,
                b: 7,
                weight: -2.0
            }
        );
        assert!(msg.contains("(4, 7)") && msg.contains("-2"), "{msg}");
    }

    #[test]
    fn induced_subgraph_maps_ids_and_weights() {
        let g = graph_from(
            5,
            &[
                (0, 1, 1.0),
                (1, 3, 2.0),
                (3, 4, 3.0),
                (0, 4, 4.0),
                (2, 3, 5.0),
            ],
        );
        let sub = g.induced_subgraph(&[4, 1, 3, 1]).unwrap();
        assert_eq!(sub.original_from_local, [1, 3, 4]);
        assert_eq!(sub.graph.node_count(), 3);
        assert_eq!(sub.graph.edge_count(), 2);
        assert_eq!(sub.graph.total_weight(), 5.0);
        assert_eq!(
            sub.graph.edges().collect::<Vec<_>>(),
            [(0, 1, 2.0), (1, 2, 3.0)]
        );
        assert_eq!(
            g.induced_subgraph(&[0, 5]).unwrap_err(),
            GraphError::NodeOutOfRange {
                node: 5,
                node_count: 5
            }
        );
        assert_eq!(g.induced_subgraph(&[]).unwrap().graph.node_count(), 0);
    }

    #[test]
    fn stoer_wagner_edge_cases() {
        assert_eq!(stoer_wagner(&Graph::new(0)), None);
        assert_eq!(stoer_wagner(&Graph::new(1)), None);
        // Two nodes, no edge: disconnected, zero cut.
        let cut = stoer_wagner(&Graph::new(2)).unwrap();
        assert_eq!((cut.weight, cut.side), (0.0, vec![0]));
        let cut = stoer_wagner(&graph_from(2, &[(0, 1, 2.5)])).unwrap();
        assert_eq!((cut.weight, cut.side), (2.5, vec![0]));
        // Disconnected: the side is exactly node 0's component.
        let g = graph_from(6, &[(0, 4, 1.0), (4, 5, 1.0), (1, 2, 9.0)]);
        let cut = stoer_wagner(&g).unwrap();
        assert_eq!((cut.weight, cut.side), (0.0, vec![0, 4, 5]));
    }

    #[test]
    fn stoer_wagner_paper_example() {
        // Stoer & Wagner (1997), Fig. 1 (nodes renumbered from 0): minimum cut 4, {3, 4, 7, 8}.
        let edges = [
            (0, 1, 2.0),
            (0, 4, 3.0),
            (1, 2, 3.0),
            (1, 4, 2.0),
            (1, 5, 2.0),
            (2, 3, 4.0),
            (2, 6, 2.0),
            (3, 6, 2.0),
            (3, 7, 2.0),
            (4, 5, 3.0),
            (5, 6, 1.0),
            (6, 7, 3.0),
        ];
        let cut = stoer_wagner(&graph_from(8, &edges)).unwrap();
        assert_eq!(cut.weight, 4.0);
        assert_eq!(cut.other_side(8), [2, 3, 6, 7]);
    }

    #[test]
    fn half_mean_degree_is_the_classic_rule_on_complete_graphs() {
        for n in [3usize, 10, 50] {
            let m = n * (n - 1) / 2;
            let half_nodes = HcsRule::HalfNodes.threshold(1.0, n, m, m as f64).unwrap();
            let half_degree = HcsRule::HalfMeanDegree
                .threshold(1.0, n, m, m as f64)
                .unwrap();
            assert!(close(half_nodes, n as f64 / 2.0), "{half_nodes}");
            assert!(close(half_degree, (n as f64 - 1.0) / 2.0), "{half_degree}");
        }
        assert_eq!(HcsRule::HalfMeanDegree.threshold(1.0, 4, 0, 0.0), None);
    }

    /// A 20 × 20 grid (4-neighbours, unit weights) is as uniform as a local graph gets: its
    /// minimum cut (2, at a corner) is above half its mean degree (1.9), so the mean-degree rule
    /// keeps it whole, with or without peeling, where `n / 2 = 200` sheds it node by node.
    #[test]
    fn the_mean_degree_rule_keeps_a_large_grid_whole() {
        let side = 20;
        let mut g = Graph::new(side * side);
        for y in 0..side {
            for x in 0..side {
                let v = y * side + x;
                if x + 1 < side {
                    g.add_edge(v, v + 1, 1.0).unwrap();
                }
                if y + 1 < side {
                    g.add_edge(v, v + side, 1.0).unwrap();
                }
            }
        }
        for peel_low_degree in [false, true] {
            let params = HcsParams {
                rule: HcsRule::HalfMeanDegree,
                peel_low_degree,
                ..HcsParams::default()
            };
            let found = hcs(&g, &params).unwrap();
            assert_eq!(found.clusters, [(0..side * side).collect::<Vec<_>>()]);
            assert!(found.noise.is_empty());
        }
        let classic = hcs(&g, &HcsParams::default()).unwrap();
        assert!(
            classic.clusters.iter().all(|c| c.len() < 10),
            "{:?}",
            classic.clusters
        );
    }

    #[test]
    fn hcs_edge_cases() {
        let params = HcsParams::default();
        assert_eq!(hcs(&Graph::new(0), &params).unwrap(), Clusters::default());
        let one = hcs(&Graph::new(1), &params).unwrap();
        assert!(one.clusters.is_empty());
        assert_eq!(one.noise, [0]);
        // A single edge is never a cluster, whatever the minimum size.
        let tiny = HcsParams {
            min_cluster_size: 0,
            ..params
        };
        let pair = hcs(&graph_from(2, &[(0, 1, 1.0)]), &tiny).unwrap();
        assert_eq!(pair.noise, [0, 1]);
        for connectivity in [f64::NAN, -1.0, f64::INFINITY] {
            let bad = HcsParams {
                connectivity,
                ..params
            };
            assert!(matches!(
                hcs(&Graph::new(3), &bad),
                Err(GraphError::InvalidConnectivity { .. })
            ));
        }
    }

    fn clique_edges(nodes: &[usize]) -> Vec<(usize, usize, f64)> {
        let mut edges = Vec::new();
        for (i, &a) in nodes.iter().enumerate() {
            for &b in &nodes[i + 1..] {
                edges.push((a, b, 1.0));
            }
        }
        edges
    }

    #[test]
    fn hcs_classic_unit_weights() {
        let params = HcsParams::default();
        // Two K4 (cut 3 > 4/2) joined by a bridge, plus a pendant node and an isolated one.
        let mut edges = clique_edges(&[0, 1, 2, 3]);
        edges.extend(clique_edges(&[4, 5, 6, 7]));
        edges.extend([(3, 4, 1.0), (7, 8, 1.0)]);
        let found = hcs(&graph_from(10, &edges), &params).unwrap();
        assert_eq!(found.clusters, [vec![0, 1, 2, 3], vec![4, 5, 6, 7]]);
        assert_eq!(found.noise, [8, 9]);

        // A 4-cycle: cut 2 is not > 4/2, and its halves are too small.
        let cycle = graph_from(4, &[(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (3, 0, 1.0)]);
        let found = hcs(&cycle, &params).unwrap();
        assert!(found.clusters.is_empty());
        assert_eq!(found.noise, [0, 1, 2, 3]);

        // K4 minus an edge: cut 2 is not > 2; a degree-2 node is cut off, the triangle stays.
        let diamond = graph_from(
            4,
            &[
                (0, 1, 1.0),
                (0, 2, 1.0),
                (1, 2, 1.0),
                (1, 3, 1.0),
                (2, 3, 1.0),
            ],
        );
        let found = hcs(&diamond, &params).unwrap();
        assert_eq!(found.clusters.len(), 1);
        assert_eq!(found.clusters[0].len(), 3);
        assert_eq!(found.noise.len(), 1);

        // Scaling all weights changes nothing.
        let scaled: Vec<_> = edges.iter().map(|&(a, b, w)| (a, b, 0.1 * w)).collect();
        let found = hcs(&graph_from(10, &scaled), &params).unwrap();
        assert_eq!(found.clusters, [vec![0, 1, 2, 3], vec![4, 5, 6, 7]]);

        // connectivity 0 keeps every connected piece of at least the minimum size.
        let loose = HcsParams {
            connectivity: 0.0,
            ..params
        };
        let found = hcs(&cycle, &loose).unwrap();
        assert_eq!(found.clusters, [vec![0, 1, 2, 3]]);
    }

    /// Planted-cluster scene: dense clusters with random weights, a few weak random links between
    /// each pair of clusters, isolated nodes, a noise pair and weakly attached stragglers; node ids
    /// shuffled. Returns the graph, the true clusters (sorted) and the true noise (sorted).
    fn planted_scene(seed: u64) -> (Graph, Vec<Vec<usize>>, Vec<usize>) {
        const P_INTRA: f64 = 0.95;
        let mut rng = Pcg64::seed_from_u64(seed);
        let sizes: Vec<usize> = (0..rng.random_range(3..=4))
            .map(|_| rng.random_range(8..=30))
            .collect();
        let clustered: usize = sizes.iter().sum();
        let (isolated, stragglers) = (3, 2);
        let n = clustered + isolated + 2 + stragglers;
        let mut ids: Vec<usize> = (0..n).collect();
        ids.shuffle(&mut rng);

        let mut edges = Vec::new();
        let mut clusters = Vec::new();
        let mut start = 0;
        for &size in &sizes {
            let members = &ids[start..start + size];
            for (i, &a) in members.iter().enumerate() {
                for &b in &members[i + 1..] {
                    if rng.random_bool(P_INTRA) {
                        edges.push((a, b, rng.random_range(0.5..1.5)));
                    }
                }
            }
            let mut sorted = members.to_vec();
            sorted.sort_unstable();
            clusters.push(sorted);
            start += size;
        }
        for i in 0..clusters.len() {
            for j in i + 1..clusters.len() {
                for _ in 0..rng.random_range(1..=2) {
                    let a = clusters[i][rng.random_range(0..clusters[i].len())];
                    let b = clusters[j][rng.random_range(0..clusters[j].len())];
                    edges.push((a, b, rng.random_range(0.05..0.2)));
                }
            }
        }
        let noise_ids = &ids[clustered..];
        // noise_ids[..isolated] stay isolated; then a pair; then stragglers hanging off clusters.
        edges.push((noise_ids[isolated], noise_ids[isolated + 1], 1.0));
        for &straggler in &noise_ids[isolated + 2..] {
            let c = &clusters[rng.random_range(0..clusters.len())];
            edges.push((
                straggler,
                c[rng.random_range(0..c.len())],
                rng.random_range(0.05..0.2),
            ));
        }
        let mut noise = noise_ids.to_vec();
        noise.sort_unstable();
        clusters.sort_unstable();
        (graph_from(n, &edges), clusters, noise)
    }

    #[test]
    fn hcs_recovers_planted_clusters() {
        let params = HcsParams::default();
        for seed in 0..8 {
            let (g, clusters, noise) = planted_scene(seed);
            // The planted clusters must themselves pass the rule, or the scene is not a fair test.
            for c in &clusters {
                let sub = g.induced_subgraph(c).unwrap();
                let cut = stoer_wagner(&sub.graph).unwrap();
                assert!(
                    hc(&sub.graph, cut.weight, &HcsParams::default()),
                    "seed {seed}"
                );
            }
            let found = hcs(&g, &params).unwrap();
            assert_eq!(found.clusters, clusters, "seed {seed}");
            assert_eq!(found.noise, noise, "seed {seed}");
        }
    }
}
