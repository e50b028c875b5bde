//! Boykov–Kolmogorov s-t max-flow / min-cut (PAMI 2004) for general graphs ([`MaxFlow`]) and for
//! 4- or 8-connected pixel grids ([`GridMaxFlow`]), with exact `i32` capacities.
//!
//! Two search trees grow from the terminals, `S` from the source and `T` from the sink, through
//! arcs with residual capacity. When they touch, the path through both is augmented by its
//! bottleneck; the saturated arcs cut nodes off their trees (*orphans*), which the adoption stage
//! either re-attaches to a node of the same tree that still leads to its terminal, or frees. The
//! trees are kept between augmentations, which is what makes the algorithm fast on the short,
//! numerous paths of vision grids. As in Kolmogorov's reference implementation (`maxflow` 3.0x,
//! the one PyMaxflow wraps), every node carries a timestamp and its distance to its terminal:
//! growth re-hangs a node under a neighbour closer to the terminal, and adoption picks the closest
//! valid parent and checks a parent's origin only up to a node already verified at this timestamp.
//!
//! # Cut and energy
//!
//! Every node ends on the source side (label `0`) or the sink side (label `1`). The cut value of a
//! labelling is
//!
//! ```text
//! cut = Σ_{p on the sink side} cap_source(p) + Σ_{p on the source side} cap_sink(p)
//!     + Σ_{arcs p → q, p on the source side, q on the sink side} cap(p → q)
//! ```
//!
//! and the returned flow equals the smallest cut value exactly (terminal capacities are netted as
//! in the reference code: `min(cap_source, cap_sink)` is counted as flow up front). So with
//! `cap_source(p) = D_p(1)`, `cap_sink(p) = D_p(0)` and `cap = w_pq` on both arcs of each
//! neighbour pair, the flow is the minimum of the binary energy `Σ D_p(l_p) + Σ w_pq [l_p ≠ l_q]`,
//! and the labels are a minimiser. Nodes reachable from neither terminal at the end (free nodes)
//! belong to the source side, as in the reference code.
//!
//! # Capacities and limits
//!
//! Capacities are `i32`, at least 0. The two arcs of an edge share `cap + rev_cap` of residual
//! capacity, which must fit an `i32`; the accumulated terminal capacities of a node must each fit an
//! `i32`; the flow is an `i64` (it can exceed `i32` on large graphs). Violations are reported as
//! [`MaxFlowError::CapacityOverflow`]; nothing can overflow during the solve. Node and arc indices
//! are `u32` ([`MAX_NODES`], [`MAX_EDGES`]).
//!
//! # Speed and memory
//!
//! Arcs are stored in CSR order (the arcs leaving a node are contiguous), 12 bytes each, nodes in
//! 32 bytes. [`GridMaxFlow`] writes the grid's arcs straight into that layout, `K` slots per pixel
//! (`K` = 4 or 8, border slots are inert self-arcs), so an arc's reverse is found by arithmetic and
//! building allocates nothing once the buffers have seen the grid size. [`MaxFlow`] keeps the edges
//! as added and sorts them into CSR order (counting sort, `O(n + m)`) at each [`MaxFlow::solve`].
//! Both own every buffer: solving again at a size already seen allocates nothing.
//!
//! # Warm starts
//!
//! A video segmentation solves nearly the same grid every frame. [`GridMaxFlow::solve_grid_warm`]
//! starts from the neighbour-arc flows of an earlier solve ([`GridFlows`], shifted by an offset)
//! instead of zero. Any such flow within the arcs' capacities is a valid start: a node's
//! imbalance goes to its terminal arcs, after adding the same constant to both of them where
//! needed, which changes every cut's value by that constant and so not the minimum cut. The
//! result does not depend on the start: the flow is the minimum cut value, and the labels are
//! those of a cold solve, because the sink side — the nodes that can reach the sink in the final
//! residual graph — is the same for every maximum flow. A start close to the final flow only
//! saves augmentations.
//!
//! # Example
//! ```
//! use vision_core::maxflow::MaxFlow;
//! // s → 0 → 1 → t with a bottleneck of 2 between the nodes.
//! let mut g = MaxFlow::new();
//! let a = g.add_node()?;
//! let b = g.add_node()?;
//! g.add_tweights(a, 5, 0)?;
//! g.add_tweights(b, 0, 4)?;
//! g.add_edge(a, b, 2, 0)?;
//! assert_eq!(g.solve(), 2);
//! assert!(g.is_source_side(a)?);
//! assert!(!g.is_source_side(b)?);
//! # Ok::<(), vision_core::maxflow::MaxFlowError>(())
//! ```
//!
//! A binary segmentation of a 3×1 image with a Potts prior:
//! ```
//! use vision_core::maxflow::{Connectivity, Grid, GridMaxFlow, Pairwise};
//! // Pixel costs of label 1 (cap_source) and of label 0 (cap_sink).
//! let source = [9, 9, 0];
//! let sink = [0, 1, 9];
//! let grid = Grid {
//!     width: 3,
//!     height: 1,
//!     connectivity: Connectivity::Four,
//!     source: &source,
//!     sink: &sink,
//!     pairwise: Pairwise::Constant(3),
//! };
//! let mut solver = GridMaxFlow::new();
//! let mut labels = [0u8; 3];
//! // Labels 0, 0, 1: unaries 0 + 1 + 0, plus 3 for the one disagreeing pair.
//! let flow = solver.solve_grid(&grid, &mut labels)?;
//! assert_eq!((flow, labels), (4, [0, 0, 1]));
//! # Ok::<(), vision_core::maxflow::MaxFlowError>(())
//! ```

use alloc::vec::Vec;
use core::fmt;

/// Most nodes a graph may have (node indices and the active-queue links are `u32`, with three
/// values reserved as markers).
pub const MAX_NODES: usize = (1 << 31) - 1;

/// Most edges a graph may have: each edge is two arcs, and arc indices are `u32` below the
/// markers.
pub const MAX_EDGES: usize = (1 << 30) - 1;

/// Largest pairwise weight of a [`Grid`]: both arcs of a neighbour pair start with this capacity,
/// and their sum must fit an `i32`.
pub const MAX_PAIRWISE: i32 = i32::MAX / 2;

/// `parent`: the node is free (in no tree). `next`: the node is not in the active queue.
const NONE: u32 = u32::MAX;
/// `parent`: the node hangs directly from its terminal.
const TERMINAL: u32 = u32::MAX - 1;
/// `parent`: the node lost its parent arc and awaits adoption.
const ORPHAN: u32 = u32::MAX - 2;
/// Distance of a node whose origin is not a terminal.
const INFINITE_DIST: u32 = u32::MAX;

/// Why a graph could not be built or queried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum MaxFlowError {
    /// A node id is not below the node count.
    NodeOutOfRange {
        /// The offending id.
        node: usize,
        /// Number of nodes of the graph.
        node_count: usize,
    },
    /// An edge joins a node to itself (it never crosses a cut).
    SelfLoop {
        /// The node.
        node: usize,
    },
    /// A capacity is negative.
    NegativeCapacity {
        /// The node (for a [`Grid`], the pixel index `y * width + x`) the capacity belongs to; for
        /// an edge its first end.
        node: usize,
        /// The rejected capacity.
        value: i32,
    },
    /// Capacities at this node would overflow: an edge's `cap + rev_cap`, a node's accumulated
    /// terminal capacity, or a grid weight above [`MAX_PAIRWISE`].
    CapacityOverflow {
        /// The node (for an edge its first end; for a grid, the pixel index).
        node: usize,
    },
    /// More than [`MAX_NODES`] nodes.
    TooManyNodes {
        /// The requested node count (saturated at `usize::MAX`).
        requested: usize,
    },
    /// More than [`MAX_EDGES`] edges (for a grid: `K` arc slots per pixel exceed the arc limit).
    TooManyEdges {
        /// The requested edge count (saturated at `usize::MAX`).
        requested: usize,
    },
    /// A caller's buffer has the wrong length.
    BufferSize {
        /// Which buffer.
        buffer: &'static str,
        /// The length it must have.
        expected: usize,
        /// Its length.
        actual: usize,
    },
    /// Labels were asked for before the graph was solved (or after it changed).
    NotSolved,
}

impl fmt::Display for MaxFlowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NodeOutOfRange { node, node_count } => write!(
                f,
                "maxflow: node {node} out of range for a graph of {node_count} nodes"
            ),
            Self::SelfLoop { node } => write!(f, "maxflow: self-loop on node {node}"),
            Self::NegativeCapacity { node, value } => {
                write!(f, "maxflow: negative capacity {value} at node {node}")
            }
            Self::CapacityOverflow { node } => write!(
                f,
                "maxflow: capacities at node {node} overflow i32 (edge cap + rev_cap, \
                 accumulated terminal capacity, or grid weight above {MAX_PAIRWISE})"
            ),
            Self::TooManyNodes { requested } => write!(
                f,
                "maxflow: {requested} nodes requested, at most {MAX_NODES} supported"
            ),
            Self::TooManyEdges { requested } => write!(
                f,
                "maxflow: {requested} edges requested, at most {MAX_EDGES} supported"
            ),
            Self::BufferSize {
                buffer,
                expected,
                actual,
            } => write!(
                f,
                "maxflow: buffer `{buffer}` has length {actual}, expected {expected}"
            ),
            Self::NotSolved => write!(f, "maxflow: the graph has not been solved"),
        }
    }
}

impl core::error::Error for MaxFlowError {}

/// A node of the residual graph.
#[derive(Debug, Clone, Copy)]
struct Node {
    /// Its arcs are `arcs[first..end]`.
    first: u32,
    end: u32,
    /// Arc to the parent in its tree (from this node to the parent), or [`TERMINAL`],
    /// [`ORPHAN`], [`NONE`] (free).
    parent: u32,
    /// Next node of the active queue; [`NONE`] when not queued, the node itself when last.
    next: u32,
    /// Timestamp at which `dist` was last known right.
    ts: u32,
    /// Distance to its terminal along tree arcs.
    dist: u32,
    /// Residual terminal capacity: `> 0` from the source, `< 0` to the sink.
    tr_cap: i32,
    /// In the sink tree `T` (meaningful when `parent != NONE`).
    is_sink: bool,
}

impl Node {
    const EMPTY: Self = Self {
        first: 0,
        end: 0,
        parent: NONE,
        next: NONE,
        ts: 0,
        dist: 0,
        tr_cap: 0,
        is_sink: false,
    };
}

/// An arc of the residual graph.
#[derive(Debug, Clone, Copy)]
struct Arc {
    /// Node it points to.
    head: u32,
    /// The reverse arc.
    sister: u32,
    /// Residual capacity.
    r_cap: i32,
}

impl Arc {
    const EMPTY: Self = Self {
        head: 0,
        sister: 0,
        r_cap: 0,
    };
}

/// The Boykov–Kolmogorov solver over a residual graph in CSR order, with its queues.
#[derive(Debug, Clone, Default)]
struct Core {
    nodes: Vec<Node>,
    arcs: Vec<Arc>,
    /// FIFO of active nodes, linked through [`Node::next`].
    queue_first: u32,
    queue_last: u32,
    /// Orphans made by the last augmentation, processed last-in first-out (the reference code's
    /// front insertions).
    orphans: Vec<u32>,
    /// Orphans made while adopting one of `orphans`, processed first-in first-out.
    fifo: Vec<u32>,
    time: u32,
    /// Flow counted while the graph was built (netted terminal capacities).
    base_flow: i64,
    /// The max-flow value once solved.
    flow: Option<i64>,
}

impl Core {
    /// Number of nodes.
    fn len(&self) -> usize {
        self.nodes.len()
    }

    #[inline]
    fn set_active(&mut self, i: u32) {
        if self.nodes[i as usize].next == NONE {
            if self.queue_last == NONE {
                self.queue_first = i;
            } else {
                self.nodes[self.queue_last as usize].next = i;
            }
            self.queue_last = i;
            self.nodes[i as usize].next = i;
        }
    }

    /// Pops active nodes until one still in a tree; [`NONE`] when the queue is empty.
    #[inline]
    fn next_active(&mut self) -> u32 {
        loop {
            let i = self.queue_first;
            if i == NONE {
                return NONE;
            }
            let node = &mut self.nodes[i as usize];
            if node.next == i {
                self.queue_first = NONE;
                self.queue_last = NONE;
            } else {
                self.queue_first = node.next;
            }
            node.next = NONE;
            if node.parent != NONE {
                return i;
            }
        }
    }

    /// Advances the timestamp; on wrap-around every stamp is cleared, so no stale stamp can match.
    fn tick(&mut self) {
        if self.time == u32::MAX {
            for n in &mut self.nodes {
                n.ts = 0;
            }
            self.time = 0;
        }
        self.time += 1;
    }

    /// Runs the algorithm on the built graph (once; later calls return the same flow).
    fn solve(&mut self) -> i64 {
        if let Some(flow) = self.flow {
            return flow;
        }
        let flow = self.max_flow();
        self.flow = Some(flow);
        flow
    }

    fn max_flow(&mut self) -> i64 {
        let n = self.nodes.len();
        self.queue_first = NONE;
        self.queue_last = NONE;
        self.time = 0;
        self.orphans.clear();
        self.fifo.clear();
        // Every node is an orphan at most once at a time: these never reallocate mid-solve.
        self.orphans.reserve(n);
        self.fifo.reserve(n);
        for i in 0..n {
            let node = &mut self.nodes[i];
            node.next = NONE;
            node.ts = 0;
            node.dist = 1;
            if node.tr_cap == 0 {
                node.parent = NONE;
            } else {
                node.parent = TERMINAL;
                node.is_sink = node.tr_cap < 0;
                self.set_active(i as u32);
            }
        }

        let mut flow = self.base_flow;
        let mut current = NONE;
        loop {
            let mut i = current;
            if i != NONE {
                let node = &mut self.nodes[i as usize];
                node.next = NONE;
                if node.parent == NONE {
                    i = NONE;
                }
            }
            if i == NONE {
                i = self.next_active();
                if i == NONE {
                    break;
                }
            }
            let middle = self.grow(i);
            self.tick();
            if middle == NONE {
                current = NONE;
            } else {
                // Keep `i` out of the queue while it is the current node.
                self.nodes[i as usize].next = i;
                current = i;
                flow += i64::from(self.augment(middle));
                self.adopt();
            }
        }
        flow
    }

    /// Growth stage from the active node `i`: returns an arc from the source tree to the sink
    /// tree, or [`NONE`].
    #[inline]
    fn grow(&mut self, i: u32) -> u32 {
        // One copy per tree, so the residual test has no branch on the tree.
        if self.nodes[i as usize].is_sink {
            self.grow_tree::<true>(i)
        } else {
            self.grow_tree::<false>(i)
        }
    }

    #[inline(always)]
    fn grow_tree<const SINK: bool>(&mut self, i: u32) -> u32 {
        let Self {
            nodes,
            arcs,
            queue_first,
            queue_last,
            ..
        } = self;
        let ni = nodes[i as usize];
        let (ts, dist) = (ni.ts, ni.dist + 1);
        for a in ni.first..ni.end {
            let arc = arcs[a as usize];
            let residual = if SINK {
                arcs[arc.sister as usize].r_cap
            } else {
                arc.r_cap
            };
            if residual == 0 {
                continue;
            }
            let j = arc.head;
            let nj = &mut nodes[j as usize];
            if nj.parent == NONE {
                nj.is_sink = SINK;
                nj.parent = arc.sister;
                nj.ts = ts;
                nj.dist = dist;
                // set_active, inlined for the split borrow.
                if nj.next == NONE {
                    nj.next = j;
                    if *queue_last == NONE {
                        *queue_first = j;
                    } else {
                        nodes[*queue_last as usize].next = j;
                    }
                    *queue_last = j;
                }
            } else if nj.is_sink != SINK {
                return if SINK { arc.sister } else { a };
            } else if nj.ts <= ts && nj.dist > dist {
                // Re-hang `j` under `i`, which is closer to the terminal.
                nj.parent = arc.sister;
                nj.ts = ts;
                nj.dist = dist;
            }
        }
        NONE
    }

    /// Augments the path through `middle` (source tree → sink tree) by its bottleneck, queueing
    /// the nodes whose parent arc saturates as orphans. Returns the bottleneck.
    fn augment(&mut self, middle: u32) -> i32 {
        let Self {
            nodes,
            arcs,
            orphans,
            ..
        } = self;
        let mid = arcs[middle as usize];
        let tail = arcs[mid.sister as usize].head;

        let mut bottleneck = mid.r_cap;
        let mut i = tail;
        loop {
            let a = nodes[i as usize].parent;
            if a == TERMINAL {
                break;
            }
            let arc = arcs[a as usize];
            bottleneck = bottleneck.min(arcs[arc.sister as usize].r_cap);
            i = arc.head;
        }
        bottleneck = bottleneck.min(nodes[i as usize].tr_cap);
        let mut i = mid.head;
        loop {
            let a = nodes[i as usize].parent;
            if a == TERMINAL {
                break;
            }
            let arc = arcs[a as usize];
            bottleneck = bottleneck.min(arc.r_cap);
            i = arc.head;
        }
        bottleneck = bottleneck.min(-nodes[i as usize].tr_cap);

        arcs[mid.sister as usize].r_cap += bottleneck;
        arcs[middle as usize].r_cap -= bottleneck;
        let mut i = tail;
        loop {
            let a = nodes[i as usize].parent;
            if a == TERMINAL {
                break;
            }
            let arc = arcs[a as usize];
            arcs[a as usize].r_cap += bottleneck;
            let s = &mut arcs[arc.sister as usize];
            s.r_cap -= bottleneck;
            if s.r_cap == 0 {
                nodes[i as usize].parent = ORPHAN;
                orphans.push(i);
            }
            i = arc.head;
        }
        let root = &mut nodes[i as usize];
        root.tr_cap -= bottleneck;
        if root.tr_cap == 0 {
            root.parent = ORPHAN;
            orphans.push(i);
        }
        let mut i = mid.head;
        loop {
            let a = nodes[i as usize].parent;
            if a == TERMINAL {
                break;
            }
            let arc = arcs[a as usize];
            arcs[arc.sister as usize].r_cap += bottleneck;
            let p = &mut arcs[a as usize];
            p.r_cap -= bottleneck;
            if p.r_cap == 0 {
                nodes[i as usize].parent = ORPHAN;
                orphans.push(i);
            }
            i = arc.head;
        }
        let root = &mut nodes[i as usize];
        root.tr_cap += bottleneck;
        if root.tr_cap == 0 {
            root.parent = ORPHAN;
            orphans.push(i);
        }
        bottleneck
    }

    /// Adoption stage: every orphan of the last augmentation, each followed by the orphans its
    /// processing makes (breadth first), finds a new parent or becomes free.
    fn adopt(&mut self) {
        while let Some(o) = self.orphans.pop() {
            self.fifo.clear();
            self.process_orphan(o);
            let mut head = 0;
            while let Some(&q) = self.fifo.get(head) {
                head += 1;
                self.process_orphan(q);
            }
        }
    }

    /// Finds the orphan `i` the closest parent in its tree whose origin is the terminal, or frees
    /// it, activating its tree neighbours and orphaning its children.
    fn process_orphan(&mut self, i: u32) {
        let time = self.time;
        let Self {
            nodes, arcs, fifo, ..
        } = self;
        let ni = nodes[i as usize];
        let sink = ni.is_sink;
        let mut d_min = INFINITE_DIST;
        let mut a0_min = NONE;
        for a0 in ni.first..ni.end {
            let arc0 = arcs[a0 as usize];
            // Residual capacity from the neighbour towards `i` (source tree) or back (sink tree).
            let residual = if sink {
                arc0.r_cap
            } else {
                arcs[arc0.sister as usize].r_cap
            };
            if residual == 0 {
                continue;
            }
            let mut j = arc0.head;
            let nj = nodes[j as usize];
            if nj.is_sink != sink || nj.parent == NONE {
                continue;
            }
            // Walk towards the root until a terminal, an orphan, or a node checked at `time`.
            let mut d = 0u32;
            loop {
                let nj = &mut nodes[j as usize];
                if nj.ts == time {
                    d += nj.dist;
                    break;
                }
                let a = nj.parent;
                d += 1;
                if a == TERMINAL {
                    nj.ts = time;
                    nj.dist = 1;
                    break;
                }
                if a == ORPHAN || a == NONE {
                    d = INFINITE_DIST;
                    break;
                }
                j = arcs[a as usize].head;
            }
            if d == INFINITE_DIST {
                continue;
            }
            if d < d_min {
                a0_min = a0;
                d_min = d;
            }
            // Stamp the path, so later walks stop early.
            let mut j = arc0.head;
            while nodes[j as usize].ts != time {
                let nj = &mut nodes[j as usize];
                nj.ts = time;
                nj.dist = d;
                d -= 1;
                j = arcs[nj.parent as usize].head;
            }
        }

        if a0_min != NONE {
            let ni = &mut nodes[i as usize];
            ni.parent = a0_min;
            ni.ts = time;
            ni.dist = d_min + 1;
            return;
        }
        nodes[i as usize].parent = NONE;
        for a0 in ni.first..ni.end {
            let arc0 = arcs[a0 as usize];
            let j = arc0.head;
            let nj = nodes[j as usize];
            if nj.is_sink != sink || nj.parent == NONE {
                continue;
            }
            let residual = if sink {
                arc0.r_cap
            } else {
                arcs[arc0.sister as usize].r_cap
            };
            if residual > 0 {
                // set_active, inlined for the split borrow.
                if nj.next == NONE {
                    nodes[j as usize].next = j;
                    if self.queue_last == NONE {
                        self.queue_first = j;
                    } else {
                        nodes[self.queue_last as usize].next = j;
                    }
                    self.queue_last = j;
                }
            }
            let a = nj.parent;
            if a != TERMINAL && a != ORPHAN && arcs[a as usize].head == i {
                nodes[j as usize].parent = ORPHAN;
                fifo.push(j);
            }
        }
    }

    /// Source side after solving: in the source tree, or free.
    #[inline]
    fn is_source_side(&self, i: usize) -> bool {
        let n = &self.nodes[i];
        n.parent == NONE || !n.is_sink
    }

    /// Writes `0` (source side) or `1` (sink side) per node.
    fn labels(&self, out: &mut [u8]) -> Result<(), MaxFlowError> {
        if self.flow.is_none() {
            return Err(MaxFlowError::NotSolved);
        }
        if out.len() != self.nodes.len() {
            return Err(MaxFlowError::BufferSize {
                buffer: "labels",
                expected: self.nodes.len(),
                actual: out.len(),
            });
        }
        for (l, n) in out.iter_mut().zip(&self.nodes) {
            *l = u8::from(n.parent != NONE && n.is_sink);
        }
        Ok(())
    }
}

/// An edge as added to a [`MaxFlow`].
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: u32,
    b: u32,
    cap: i32,
    rev_cap: i32,
}

/// Max-flow / min-cut on a general directed graph: add nodes, terminal capacities and edges, then
/// [`solve`](Self::solve).
///
/// Nodes are `0..node_count()`. Terminal capacities accumulate over calls; so do parallel edges
/// (kept as separate arcs). The graph can be changed after solving and solved again (from
/// scratch); [`reset`](Self::reset) empties it and keeps the buffers.
#[derive(Debug, Clone, Default)]
pub struct MaxFlow {
    core: Core,
    edges: Vec<Edge>,
    /// Net terminal capacity per node (`> 0` from the source, `< 0` to the sink).
    terminal: Vec<i32>,
    /// `Σ min(cap_source, cap_sink)` netted away so far.
    terminal_flow: i64,
}

impl MaxFlow {
    /// An empty graph.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty graph with room for `nodes` nodes and `edges` edges before reallocating.
    #[must_use]
    pub fn with_capacity(nodes: usize, edges: usize) -> Self {
        let mut g = Self::new();
        g.terminal.reserve(nodes);
        g.edges.reserve(edges);
        g.core.nodes.reserve(nodes);
        g.core.arcs.reserve(edges.saturating_mul(2));
        g
    }

    /// Empties the graph and gives it `nodes` nodes without terminal capacities or edges, keeping
    /// the buffers.
    ///
    /// # Errors
    /// [`MaxFlowError::TooManyNodes`] above [`MAX_NODES`] (the graph is then empty).
    pub fn reset(&mut self, nodes: usize) -> Result<(), MaxFlowError> {
        self.edges.clear();
        self.terminal.clear();
        self.terminal_flow = 0;
        self.core.flow = None;
        if nodes > MAX_NODES {
            return Err(MaxFlowError::TooManyNodes { requested: nodes });
        }
        self.terminal.resize(nodes, 0);
        Ok(())
    }

    /// Number of nodes.
    #[must_use]
    pub fn node_count(&self) -> usize {
        self.terminal.len()
    }

    /// Number of edges added.
    #[must_use]
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// Adds a node; returns its id.
    ///
    /// # Errors
    /// [`MaxFlowError::TooManyNodes`] above [`MAX_NODES`].
    pub fn add_node(&mut self) -> Result<usize, MaxFlowError> {
        self.add_nodes(1)
    }

    /// Adds `count` nodes; returns the id of the first.
    ///
    /// # Errors
    /// [`MaxFlowError::TooManyNodes`] above [`MAX_NODES`] (no node is added).
    pub fn add_nodes(&mut self, count: usize) -> Result<usize, MaxFlowError> {
        let first = self.terminal.len();
        let requested = first.saturating_add(count);
        if requested > MAX_NODES {
            return Err(MaxFlowError::TooManyNodes { requested });
        }
        self.terminal.resize(requested, 0);
        self.core.flow = None;
        Ok(first)
    }

    fn check_node(&self, node: usize) -> Result<(), MaxFlowError> {
        let node_count = self.terminal.len();
        if node < node_count {
            Ok(())
        } else {
            Err(MaxFlowError::NodeOutOfRange { node, node_count })
        }
    }

    /// Adds capacity `cap_source` from the source to `node` and `cap_sink` from `node` to the
    /// sink.
    ///
    /// # Errors
    /// [`MaxFlowError::NodeOutOfRange`], [`MaxFlowError::NegativeCapacity`], and
    /// [`MaxFlowError::CapacityOverflow`] when the node's accumulated source or sink capacity
    /// would exceed `i32::MAX`. The graph is unchanged on error.
    pub fn add_tweights(
        &mut self,
        node: usize,
        cap_source: i32,
        cap_sink: i32,
    ) -> Result<(), MaxFlowError> {
        self.check_node(node)?;
        for value in [cap_source, cap_sink] {
            if value < 0 {
                return Err(MaxFlowError::NegativeCapacity { node, value });
            }
        }
        // Net as the reference code does: the common part is flow already.
        let t = i64::from(self.terminal[node]);
        let source = i64::from(cap_source) + t.max(0);
        let sink = i64::from(cap_sink) + (-t).max(0);
        let max = i64::from(i32::MAX);
        let flow = self.terminal_flow.checked_add(source.min(sink));
        match flow {
            Some(flow) if source <= max && sink <= max => {
                self.terminal_flow = flow;
                // Both in 0..=i32::MAX, so the difference fits.
                self.terminal[node] = (source - sink) as i32;
                self.core.flow = None;
                Ok(())
            }
            _ => Err(MaxFlowError::CapacityOverflow { node }),
        }
    }

    /// Adds the edge `a → b` with capacity `cap` and `b → a` with `rev_cap`.
    ///
    /// # Errors
    /// [`MaxFlowError::NodeOutOfRange`], [`MaxFlowError::SelfLoop`] for `a == b`,
    /// [`MaxFlowError::NegativeCapacity`], [`MaxFlowError::CapacityOverflow`] when
    /// `cap + rev_cap > i32::MAX`, [`MaxFlowError::TooManyEdges`]. The graph is unchanged on
    /// error.
    pub fn add_edge(
        &mut self,
        a: usize,
        b: usize,
        cap: i32,
        rev_cap: i32,
    ) -> Result<(), MaxFlowError> {
        self.check_node(a)?;
        self.check_node(b)?;
        if a == b {
            return Err(MaxFlowError::SelfLoop { node: a });
        }
        for value in [cap, rev_cap] {
            if value < 0 {
                return Err(MaxFlowError::NegativeCapacity { node: a, value });
            }
        }
        if cap.checked_add(rev_cap).is_none() {
            return Err(MaxFlowError::CapacityOverflow { node: a });
        }
        if self.edges.len() >= MAX_EDGES {
            return Err(MaxFlowError::TooManyEdges {
                requested: self.edges.len().saturating_add(1),
            });
        }
        // Below MAX_NODES, so they fit.
        self.edges.push(Edge {
            a: a as u32,
            b: b as u32,
            cap,
            rev_cap,
        });
        self.core.flow = None;
        Ok(())
    }

    /// Computes the maximum flow (equal to the minimum cut value, see the module docs) and the
    /// cut; returns the flow. Solving an unchanged graph again returns the stored flow.
    pub fn solve(&mut self) -> i64 {
        if let Some(flow) = self.core.flow {
            return flow;
        }
        self.build_csr();
        self.core.solve()
    }

    /// The flow of the last [`solve`](Self::solve), if the graph has not changed since.
    #[must_use]
    pub fn flow(&self) -> Option<i64> {
        self.core.flow
    }

    /// Whether `node` is on the source side of the minimum cut.
    ///
    /// # Errors
    /// [`MaxFlowError::NotSolved`] before [`solve`](Self::solve) or after a change,
    /// [`MaxFlowError::NodeOutOfRange`].
    pub fn is_source_side(&self, node: usize) -> Result<bool, MaxFlowError> {
        if self.core.flow.is_none() {
            return Err(MaxFlowError::NotSolved);
        }
        self.check_node(node)?;
        Ok(self.core.is_source_side(node))
    }

    /// Writes each node's side of the minimum cut: `0` source, `1` sink.
    ///
    /// # Errors
    /// [`MaxFlowError::NotSolved`], [`MaxFlowError::BufferSize`] unless
    /// `out.len() == node_count()`.
    pub fn labels(&self, out: &mut [u8]) -> Result<(), MaxFlowError> {
        self.core.labels(out)
    }

    /// Sorts the edges into CSR arcs (counting sort by tail) and loads the terminal capacities.
    fn build_csr(&mut self) {
        let n = self.terminal.len();
        let core = &mut self.core;
        core.nodes.clear();
        core.nodes.resize(n, Node::EMPTY);
        for e in &self.edges {
            core.nodes[e.a as usize].end += 1;
            core.nodes[e.b as usize].end += 1;
        }
        // `first` = prefix sum of degrees; `end` becomes the fill cursor, ending at the next
        // node's `first`. At most 2 * MAX_EDGES arcs, so u32 holds every sum.
        let mut sum = 0u32;
        for (node, &t) in core.nodes.iter_mut().zip(&self.terminal) {
            let degree = node.end;
            node.first = sum;
            node.end = sum;
            node.tr_cap = t;
            sum += degree;
        }
        core.arcs.clear();
        core.arcs.resize(sum as usize, Arc::EMPTY);
        for e in &self.edges {
            let fwd = core.nodes[e.a as usize].end;
            core.nodes[e.a as usize].end += 1;
            let rev = core.nodes[e.b as usize].end;
            core.nodes[e.b as usize].end += 1;
            core.arcs[fwd as usize] = Arc {
                head: e.b,
                sister: rev,
                r_cap: e.cap,
            };
            core.arcs[rev as usize] = Arc {
                head: e.a,
                sister: fwd,
                r_cap: e.rev_cap,
            };
        }
        core.base_flow = self.terminal_flow;
        core.flow = None;
    }
}

/// Neighbourhood of a [`Grid`] pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Connectivity {
    /// Left, right, up, down.
    #[default]
    Four,
    /// The four axial neighbours and the four diagonal ones.
    Eight,
}

impl Connectivity {
    /// Neighbours per pixel (arc slots per node).
    #[must_use]
    pub const fn neighbours(self) -> usize {
        match self {
            Self::Four => 4,
            Self::Eight => 8,
        }
    }
}

/// Arc slot `k` of a grid pixel points to `(x + dx, y + dy)`; slot `k ^ 1` is the opposite
/// direction, so the reverse of slot `k` at `p` is slot `k ^ 1` at the neighbour. The first four
/// are the 4-neighbourhood.
const GRID_DIRS: [(isize, isize); 8] = [
    (-1, 0),
    (1, 0),
    (0, -1),
    (0, 1),
    (-1, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
];

/// Pairwise (neighbour) weights of a [`Grid`]: the capacity of both arcs between two neighbours,
/// paid once when they end on different sides. Every weight is in `0..=MAX_PAIRWISE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pairwise<'a> {
    /// The same weight between every pair of neighbours (a Potts prior), diagonal ones included.
    Constant(i32),
    /// One weight per pixel and forward direction, each slice of `width * height` entries in
    /// row-major order. Entry `p = y * width + x` of `right` weighs the pair `(x, y)`–`(x + 1, y)`,
    /// of `down` `(x, y)`–`(x, y + 1)`, of `down_right` `(x, y)`–`(x + 1, y + 1)`, of `down_left`
    /// `(x, y)`–`(x − 1, y + 1)`. Entries naming a pixel outside the grid are not used (but must
    /// be valid weights too); the diagonal slices may be empty for [`Connectivity::Four`].
    PerPixel {
        /// Weights to the right neighbour.
        right: &'a [i32],
        /// Weights to the neighbour below.
        down: &'a [i32],
        /// Weights to the neighbour below right (8-connectivity).
        down_right: &'a [i32],
        /// Weights to the neighbour below left (8-connectivity).
        down_left: &'a [i32],
    },
}

/// A binary labelling problem on a `width` × `height` pixel grid, pixels in row-major order.
///
/// Pixel `p` on the sink side (label 1) pays `source[p]`, on the source side (label 0) pays
/// `sink[p]`; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid<'a> {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Neighbourhood.
    pub connectivity: Connectivity,
    /// Capacity from the source to each pixel, `>= 0`; `width * height` entries.
    pub source: &'a [i32],
    /// Capacity from each pixel to the sink, `>= 0`; `width * height` entries.
    pub sink: &'a [i32],
    /// Neighbour weights.
    pub pairwise: Pairwise<'a>,
}

/// Max-flow / min-cut on pixel grids, keeping its buffers across frames.
///
/// [`build`](Self::build) then [`solve`](Self::solve) and [`labels`](Self::labels), or
/// [`solve_grid`](Self::solve_grid) for all three.
#[derive(Debug, Clone, Default)]
pub struct GridMaxFlow {
    core: Core,
}

impl GridMaxFlow {
    /// A solver with no buffers yet.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the residual graph of `grid`.
    ///
    /// # Errors
    /// [`MaxFlowError::BufferSize`] for a unary or weight slice of the wrong length,
    /// [`MaxFlowError::NegativeCapacity`], [`MaxFlowError::CapacityOverflow`] for a weight above
    /// [`MAX_PAIRWISE`], [`MaxFlowError::TooManyNodes`] / [`MaxFlowError::TooManyEdges`]. The
    /// solver then holds an empty graph.
    pub fn build(&mut self, grid: &Grid<'_>) -> Result<(), MaxFlowError> {
        self.core.flow = None;
        let result = self.try_build(grid);
        if result.is_err() {
            self.core.nodes.clear();
            self.core.arcs.clear();
            self.core.base_flow = 0;
        }
        result
    }

    fn try_build(&mut self, grid: &Grid<'_>) -> Result<(), MaxFlowError> {
        let (w, h) = (grid.width, grid.height);
        let n = w.checked_mul(h).filter(|&n| n <= MAX_NODES);
        let n = n.ok_or(MaxFlowError::TooManyNodes {
            requested: w.saturating_mul(h),
        })?;
        let k = grid.connectivity.neighbours();
        // Each pair of arc slots is one edge.
        if n.saturating_mul(k) / 2 > MAX_EDGES {
            return Err(MaxFlowError::TooManyEdges {
                requested: n.saturating_mul(k) / 2,
            });
        }
        check_len("source", grid.source, n)?;
        check_len("sink", grid.sink, n)?;
        match grid.pairwise {
            Pairwise::Constant(weight) => check_weight(0, weight)?,
            Pairwise::PerPixel {
                right,
                down,
                down_right,
                down_left,
            } => {
                check_weights("right", right, n)?;
                check_weights("down", down, n)?;
                if k == 8 {
                    check_weights("down_right", down_right, n)?;
                    check_weights("down_left", down_left, n)?;
                }
            }
        }

        let core = &mut self.core;
        if core.nodes.len() != n {
            core.nodes.clear();
            core.nodes.resize(n, Node::EMPTY);
        }
        if core.arcs.len() != n * k {
            core.arcs.clear();
            core.arcs.resize(n * k, Arc::EMPTY);
        }
        let mut base_flow = 0i64;
        for (p, ((node, &src), &snk)) in core
            .nodes
            .iter_mut()
            .zip(grid.source)
            .zip(grid.sink)
            .enumerate()
        {
            if src < 0 || snk < 0 {
                let value = src.min(snk);
                return Err(MaxFlowError::NegativeCapacity { node: p, value });
            }
            base_flow += i64::from(src.min(snk));
            *node = Node {
                first: (p * k) as u32,
                end: (p * k + k) as u32,
                tr_cap: src - snk,
                ..Node::EMPTY
            };
        }
        core.base_flow = base_flow;
        if n == 0 {
            return Ok(());
        }

        let weight = |p: usize, dir: usize| -> i32 {
            match grid.pairwise {
                Pairwise::Constant(weight) => weight,
                Pairwise::PerPixel {
                    right,
                    down,
                    down_right,
                    down_left,
                } => match dir {
                    0 => right[p - 1],
                    1 => right[p],
                    2 => down[p - w],
                    3 => down[p],
                    4 => down_right[p - w - 1],
                    5 => down_right[p],
                    6 => down_left[p - w + 1],
                    _ => down_left[p],
                },
            }
        };
        for (y, row) in core.arcs.chunks_exact_mut(w * k).enumerate() {
            for (x, slots) in row.chunks_exact_mut(k).enumerate() {
                let p = y * w + x;
                for (dir, (slot, &(dx, dy))) in slots.iter_mut().zip(&GRID_DIRS).enumerate() {
                    let nx = x.wrapping_add_signed(dx);
                    let ny = y.wrapping_add_signed(dy);
                    *slot = if nx < w && ny < h {
                        let q = ny * w + nx;
                        Arc {
                            head: q as u32,
                            sister: (q * k + (dir ^ 1)) as u32,
                            r_cap: weight(p, dir),
                        }
                    } else {
                        // Inert: no capacity either way, its own reverse.
                        Arc {
                            head: p as u32,
                            sister: (p * k + dir) as u32,
                            r_cap: 0,
                        }
                    };
                }
            }
        }
        Ok(())
    }

    /// Solves the built graph; returns the max-flow value (the minimum energy). Solving again
    /// before the next [`build`](Self::build) returns the same flow.
    pub fn solve(&mut self) -> i64 {
        self.core.solve()
    }

    /// Writes each pixel's label: `0` source side, `1` sink side.
    ///
    /// # Errors
    /// [`MaxFlowError::NotSolved`], [`MaxFlowError::BufferSize`] unless `out` has one entry per
    /// pixel.
    pub fn labels(&self, out: &mut [u8]) -> Result<(), MaxFlowError> {
        self.core.labels(out)
    }

    /// Whether pixel `p` (row-major index) is on the source side.
    ///
    /// # Errors
    /// [`MaxFlowError::NotSolved`], [`MaxFlowError::NodeOutOfRange`].
    pub fn is_source_side(&self, p: usize) -> Result<bool, MaxFlowError> {
        if self.core.flow.is_none() {
            return Err(MaxFlowError::NotSolved);
        }
        let node_count = self.core.len();
        if p >= node_count {
            return Err(MaxFlowError::NodeOutOfRange {
                node: p,
                node_count,
            });
        }
        Ok(self.core.is_source_side(p))
    }

    /// Builds, solves and writes the labels; returns the flow.
    ///
    /// # Errors
    /// Those of [`build`](Self::build), and [`MaxFlowError::BufferSize`] for `labels` (checked
    /// before solving).
    pub fn solve_grid(&mut self, grid: &Grid<'_>, labels: &mut [u8]) -> Result<i64, MaxFlowError> {
        self.build(grid)?;
        check_len("labels", labels, self.core.len())?;
        let flow = self.solve();
        self.labels(labels)?;
        Ok(flow)
    }
}

/// Arc slots of [`GRID_DIRS`] that point forward in row-major order (right, down, down right,
/// down left), the ones a [`GridFlows`] stores.
const FORWARD_DIRS: [usize; 4] = [1, 3, 5, 7];

/// The neighbour-arc flows of a solved [`Grid`], to warm-start a later solve of a similar grid
/// ([`GridMaxFlow::solve_grid_warm`], module docs).
///
/// Per pixel, the flow on each forward arc (right, down, and for [`Connectivity::Eight`] down
/// right and down left; negative when it runs backwards), stored as `i16`: a flow beyond that
/// range is clamped, which only moves the start.
#[derive(Debug, Clone, Default)]
pub struct GridFlows {
    width: usize,
    height: usize,
    connectivity: Connectivity,
    flow: Vec<i16>,
}

impl GridFlows {
    /// No flows: a warm solve from it is a cold one.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// No flows, with room for grids of up to `pixels` pixels with `connectivity`, so that
    /// [`GridMaxFlow::solve_grid_warm`] never reallocates it for them.
    #[must_use]
    pub fn with_capacity(pixels: usize, connectivity: Connectivity) -> Self {
        Self {
            flow: Vec::with_capacity(pixels.saturating_mul(connectivity.neighbours() / 2)),
            connectivity,
            ..Self::default()
        }
    }

    /// Forgets the flows (keeps the buffer).
    pub fn clear(&mut self) {
        self.flow.clear();
        self.width = 0;
        self.height = 0;
    }

    /// Size `(width, height)` of the grid the flows are from; `(0, 0)` when empty.
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

impl GridMaxFlow {
    /// [`solve_grid`](Self::solve_grid) starting from the flows of an earlier solve: pixel
    /// `(x, y)` of `grid` starts with the flows `previous` holds for pixel
    /// `(x + offset[0], y + offset[1])` of its grid (none outside it, or when the connectivity
    /// differs), clipped to this grid's capacities. Returns the same flow and writes the same
    /// labels as `solve_grid` (module docs), then stores this solve's flows in `previous`.
    ///
    /// # Errors
    /// Those of [`solve_grid`](Self::solve_grid); `previous` is then unchanged.
    pub fn solve_grid_warm(
        &mut self,
        grid: &Grid<'_>,
        labels: &mut [u8],
        previous: &mut GridFlows,
        offset: [isize; 2],
    ) -> Result<i64, MaxFlowError> {
        self.build(grid)?;
        check_len("labels", labels, self.core.len())?;
        if previous.connectivity == grid.connectivity && !previous.flow.is_empty() {
            // A start whose imbalance overflows a node's terminal capacity is dropped.
            if !self.push_flows(grid, previous, offset) {
                self.build(grid)?;
            }
        }
        let flow = self.solve();
        self.labels(labels)?;
        self.save_flows(grid, previous);
        Ok(flow)
    }

    /// Pushes `previous`'s flows into the freshly built `grid` (see
    /// [`solve_grid_warm`](Self::solve_grid_warm)); `false` if a node's residual terminal
    /// capacity would leave `i32`.
    fn push_flows(&mut self, grid: &Grid<'_>, previous: &GridFlows, offset: [isize; 2]) -> bool {
        let (w, h) = (grid.width, grid.height);
        let k = grid.connectivity.neighbours();
        let half = k / 2;
        let (pw, ph) = (previous.width, previous.height);
        let Core { nodes, arcs, .. } = &mut self.core;
        for y in 0..h {
            let Some(py) = y.checked_add_signed(offset[1]).filter(|&py| py < ph) else {
                continue;
            };
            for x in 0..w {
                let Some(px) = x.checked_add_signed(offset[0]).filter(|&px| px < pw) else {
                    continue;
                };
                let p = y * w + x;
                let from = &previous.flow[(py * pw + px) * half..(py * pw + px + 1) * half];
                for (&dir, &f) in FORWARD_DIRS.iter().zip(from) {
                    if f == 0 {
                        continue;
                    }
                    let a = p * k + dir;
                    let arc = arcs[a];
                    let s = arc.sister as usize;
                    // Inert border slots are their own sister: nothing to push.
                    if s == a {
                        continue;
                    }
                    // Within the capacities: 0 <= residual of both arcs.
                    let f = i32::from(f).clamp(-arcs[s].r_cap, arc.r_cap);
                    let q = arc.head as usize;
                    let (Some(tp), Some(tq)) = (
                        nodes[p].tr_cap.checked_sub(f),
                        nodes[q].tr_cap.checked_add(f),
                    ) else {
                        return false;
                    };
                    arcs[a].r_cap -= f;
                    arcs[s].r_cap += f;
                    nodes[p].tr_cap = tp;
                    nodes[q].tr_cap = tq;
                }
            }
        }
        // Per node, min(cap_source, cap_sink + net outflow) = cap_source - max(tr_cap, 0) is
        // flow already (module docs; the cold build's min(cap_source, cap_sink)).
        let base = grid
            .source
            .iter()
            .zip(nodes.iter())
            .map(|(&src, node)| i64::from(src) - i64::from(node.tr_cap.max(0)))
            .sum();
        self.core.base_flow = base;
        true
    }

    /// Stores the solved grid's forward-arc flows in `out`.
    fn save_flows(&self, grid: &Grid<'_>, out: &mut GridFlows) {
        let k = grid.connectivity.neighbours();
        out.width = grid.width;
        out.height = grid.height;
        out.connectivity = grid.connectivity;
        let half = k / 2;
        let arcs = &self.core.arcs;
        out.flow.clear();
        out.flow.resize(arcs.len() / 2, 0);
        for (slots, flows) in arcs.chunks_exact(k).zip(out.flow.chunks_exact_mut(half)) {
            for (&dir, f) in FORWARD_DIRS[..half].iter().zip(flows) {
                let arc = slots[dir];
                // Both arcs of a pair start at the same capacity, so the flow is half their
                // residual difference (0 for an inert slot).
                let flow = (i64::from(arcs[arc.sister as usize].r_cap) - i64::from(arc.r_cap)) / 2;
                *f = flow.clamp(i64::from(i16::MIN), i64::from(i16::MAX)) as i16;
            }
        }
    }
}

fn check_len<T>(buffer: &'static str, s: &[T], expected: usize) -> Result<(), MaxFlowError> {
    if s.len() == expected {
        Ok(())
    } else {
        Err(MaxFlowError::BufferSize {
            buffer,
            expected,
            actual: s.len(),
        })
    }
}

fn check_weight(node: usize, value: i32) -> Result<(), MaxFlowError> {
    if value < 0 {
        Err(MaxFlowError::NegativeCapacity { node, value })
    } else if value > MAX_PAIRWISE {
        Err(MaxFlowError::CapacityOverflow { node })
    } else {
        Ok(())
    }
}

fn check_weights(buffer: &'static str, s: &[i32], n: usize) -> Result<(), MaxFlowError> {
    check_len(buffer, s, n)?;
    s.iter()
        .enumerate()
        .try_for_each(|(p, &value)| check_weight(p, value))
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;
    use proptest::prelude::*;

    /// A graph as plain lists, for the oracles.
    #[derive(Debug, Clone)]
    struct Instance {
        n: usize,
        /// `(node, cap_source, cap_sink)`, accumulating.
        terminals: Vec<(usize, i32, i32)>,
        /// `(a, b, cap, rev_cap)`.
        edges: Vec<(usize, usize, i32, i32)>,
    }

    impl Instance {
        /// Cut value of `sink_side(i)` (true: node `i` on the sink side).
        fn cut(&self, sink_side: impl Fn(usize) -> bool) -> i64 {
            let t: i64 = self
                .terminals
                .iter()
                .map(|&(i, s, t)| i64::from(if sink_side(i) { s } else { t }))
                .sum();
            let e: i64 = self
                .edges
                .iter()
                .map(|&(a, b, c, r)| match (sink_side(a), sink_side(b)) {
                    (false, true) => i64::from(c),
                    (true, false) => i64::from(r),
                    _ => 0,
                })
                .sum();
            t + e
        }

        /// Minimum over all `2^n` cuts.
        fn brute_force(&self) -> i64 {
            (0u32..1 << self.n)
                .map(|m| self.cut(|i| (m >> i) & 1 == 1))
                .min()
                .unwrap()
        }

        fn solver(&self) -> MaxFlow {
            let mut g = MaxFlow::new();
            g.add_nodes(self.n).unwrap();
            for &(i, s, t) in &self.terminals {
                g.add_tweights(i, s, t).unwrap();
            }
            for &(a, b, c, r) in &self.edges {
                g.add_edge(a, b, c, r).unwrap();
            }
            g
        }

        /// The instance of a grid problem, edges in the order of [`GRID_DIRS`]' forward half.
        fn from_grid(grid: &Grid<'_>) -> Self {
            let (w, h) = (grid.width, grid.height);
            let terminals = (0..w * h)
                .map(|p| (p, grid.source[p], grid.sink[p]))
                .collect();
            let mut edges = Vec::new();
            let dirs: &[(usize, isize, isize)] = match grid.connectivity {
                Connectivity::Four => &[(1, 1, 0), (3, 0, 1)],
                Connectivity::Eight => &[(1, 1, 0), (3, 0, 1), (5, 1, 1), (7, -1, 1)],
            };
            for y in 0..h {
                for x in 0..w {
                    for &(dir, dx, dy) in dirs {
                        let (nx, ny) = (x.wrapping_add_signed(dx), y + dy as usize);
                        if nx < w && ny < h {
                            let p = y * w + x;
                            let c = match grid.pairwise {
                                Pairwise::Constant(c) => c,
                                Pairwise::PerPixel {
                                    right,
                                    down,
                                    down_right,
                                    down_left,
                                } => [right, down, down_right, down_left][dir / 2][p],
                            };
                            edges.push((p, ny * w + nx, c, c));
                        }
                    }
                }
            }
            Self {
                n: w * h,
                terminals,
                edges,
            }
        }
    }

    /// Dinic's max-flow on `n` nodes plus a source `n` and a sink `n + 1`: an independent exact
    /// oracle for large instances.
    fn dinic(inst: &Instance) -> i64 {
        let (s, t) = (inst.n, inst.n + 1);
        let total = inst.n + 2;
        let mut to: Vec<usize> = Vec::new();
        let mut cap: Vec<i64> = Vec::new();
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); total];
        let mut add = |a: usize, b: usize, c: i64, r: i64| {
            adj[a].push(to.len());
            to.push(b);
            cap.push(c);
            adj[b].push(to.len());
            to.push(a);
            cap.push(r);
        };
        for &(i, cs, ct) in &inst.terminals {
            add(s, i, i64::from(cs), 0);
            add(i, t, i64::from(ct), 0);
        }
        for &(a, b, c, r) in &inst.edges {
            add(a, b, i64::from(c), i64::from(r));
        }
        let mut flow = 0;
        let mut level = vec![-1i64; total];
        let mut it = vec![0usize; total];
        let mut queue = Vec::with_capacity(total);
        let mut path: Vec<usize> = Vec::new();
        loop {
            level.fill(-1);
            level[s] = 0;
            queue.clear();
            queue.push(s);
            let mut head = 0;
            while head < queue.len() {
                let u = queue[head];
                head += 1;
                for &a in &adj[u] {
                    if cap[a] > 0 && level[to[a]] < 0 {
                        level[to[a]] = level[u] + 1;
                        queue.push(to[a]);
                    }
                }
            }
            if level[t] < 0 {
                return flow;
            }
            it.fill(0);
            path.clear();
            let mut u = s;
            loop {
                if u == t {
                    let b = path.iter().map(|&a| cap[a]).min().unwrap();
                    for &a in &path {
                        cap[a] -= b;
                        cap[a ^ 1] += b;
                    }
                    flow += b;
                    path.clear();
                    u = s;
                    continue;
                }
                let mut advanced = false;
                while it[u] < adj[u].len() {
                    let a = adj[u][it[u]];
                    if cap[a] > 0 && level[to[a]] == level[u] + 1 {
                        path.push(a);
                        u = to[a];
                        advanced = true;
                        break;
                    }
                    it[u] += 1;
                }
                if !advanced {
                    if u == s {
                        break;
                    }
                    level[u] = -1;
                    let a = path.pop().unwrap();
                    u = to[a ^ 1];
                    it[u] += 1;
                }
            }
        }
    }

    fn arb_instance(max_nodes: usize) -> impl Strategy<Value = Instance> {
        (1..=max_nodes).prop_flat_map(|n| {
            let terminals = proptest::collection::vec((0..n, 0..30i32, 0..30i32), 0..2 * n);
            let edges = proptest::collection::vec((0..n, 0..n, 0..20i32, 0..20i32), 0..4 * n);
            (terminals, edges).prop_map(move |(terminals, edges)| Instance {
                n,
                terminals,
                edges: edges.into_iter().filter(|e| e.0 != e.1).collect(),
            })
        })
    }

    /// `(width, height, connectivity, source, sink, per-pixel weights or None)`.
    type GridCase = (
        usize,
        usize,
        Connectivity,
        Vec<i32>,
        Vec<i32>,
        Option<[Vec<i32>; 4]>,
        i32,
    );

    fn arb_grid() -> impl Strategy<Value = GridCase> {
        (1usize..=4, 1usize..=3, any::<bool>(), any::<bool>()).prop_flat_map(
            |(w, h, eight, per_pixel)| {
                let n = w * h;
                let unary = || proptest::collection::vec(0..40i32, n);
                let weights = proptest::collection::vec(0..25i32, n);
                (
                    unary(),
                    unary(),
                    [weights.clone(), weights.clone(), weights.clone(), weights],
                    0..25i32,
                )
                    .prop_map(move |(source, sink, weights, c)| {
                        let per_pixel = per_pixel.then_some(weights);
                        let conn = if eight {
                            Connectivity::Eight
                        } else {
                            Connectivity::Four
                        };
                        (w, h, conn, source, sink, per_pixel, c)
                    })
            },
        )
    }

    fn grid_of(case: &GridCase) -> Grid<'_> {
        let (width, height, connectivity, source, sink, per_pixel, c) = case;
        Grid {
            width: *width,
            height: *height,
            connectivity: *connectivity,
            source,
            sink,
            pairwise: match per_pixel {
                Some([right, down, down_right, down_left]) => Pairwise::PerPixel {
                    right,
                    down,
                    down_right,
                    down_left,
                },
                None => Pairwise::Constant(*c),
            },
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn maxflow_flow_is_cut_of_labels_and_brute_force_min(inst in arb_instance(10)) {
            let mut g = inst.solver();
            let flow = g.solve();
            let mut labels = vec![0u8; inst.n];
            g.labels(&mut labels).unwrap();
            for (i, &l) in labels.iter().enumerate() {
                prop_assert_eq!(g.is_source_side(i).unwrap(), l == 0);
            }
            prop_assert_eq!(inst.cut(|i| labels[i] == 1), flow);
            prop_assert_eq!(inst.brute_force(), flow);
            prop_assert_eq!(dinic(&inst), flow);
            // Solving again from scratch gives the same cut.
            g.add_nodes(0).unwrap();
            prop_assert_eq!(g.solve(), flow);
            let mut again = vec![0u8; inst.n];
            g.labels(&mut again).unwrap();
            prop_assert_eq!(again, labels);
        }

        #[test]
        fn maxflow_grid_matches_general_graph_and_brute_force(case in arb_grid()) {
            let grid = grid_of(&case);
            let inst = Instance::from_grid(&grid);
            let mut solver = GridMaxFlow::new();
            let mut labels = vec![0u8; inst.n];
            let flow = solver.solve_grid(&grid, &mut labels).unwrap();
            prop_assert_eq!(inst.cut(|i| labels[i] == 1), flow);
            prop_assert_eq!(inst.brute_force(), flow);
            prop_assert_eq!(inst.solver().solve(), flow);
            for (p, &l) in labels.iter().enumerate() {
                prop_assert_eq!(solver.is_source_side(p).unwrap(), l == 0);
            }
            let mut again = vec![0u8; inst.n];
            prop_assert_eq!(solver.solve_grid(&grid, &mut again).unwrap(), flow);
            prop_assert_eq!(again, labels);
        }

        /// Any start gives the cold solve's flow and labels: flows of any size, shift and
        /// connectivity, beyond the capacities too, then the warm solve's own flows.
        #[test]
        fn maxflow_grid_warm_start_changes_nothing(
            case in arb_grid(),
            (pw, ph) in (1usize..=5, 1usize..=4),
            offset in [-2isize..=2, -2isize..=2],
            eight in any::<bool>(),
            start in proptest::collection::vec(-40i16..=40, 5 * 4 * 4),
        ) {
            let grid = grid_of(&case);
            let n = grid.width * grid.height;
            let mut cold = GridMaxFlow::new();
            let mut labels = vec![0u8; n];
            let flow = cold.solve_grid(&grid, &mut labels).unwrap();
            let connectivity = if eight { Connectivity::Eight } else { grid.connectivity };
            let half = connectivity.neighbours() / 2;
            let mut previous = GridFlows {
                width: pw,
                height: ph,
                connectivity,
                flow: start[..pw * ph * half].to_vec(),
            };
            let mut warm = GridMaxFlow::new();
            let mut warm_labels = vec![0u8; n];
            let warm_flow = warm
                .solve_grid_warm(&grid, &mut warm_labels, &mut previous, offset)
                .unwrap();
            prop_assert_eq!(warm_flow, flow);
            prop_assert_eq!(&warm_labels, &labels);
            prop_assert_eq!(previous.size(), (grid.width, grid.height));
            // From its own result: a maximum flow already.
            let again = warm
                .solve_grid_warm(&grid, &mut warm_labels, &mut previous, [0, 0])
                .unwrap();
            prop_assert_eq!(again, flow);
            prop_assert_eq!(&warm_labels, &labels);
        }
    }

    #[test]
    fn maxflow_grid_warm_start_overflow_falls_back_to_cold() {
        // A start pushing i16::MAX through each of a pixel's arcs into a node whose sink
        // capacity is near i32::MAX would overflow its terminal residual.
        let (w, h) = (3, 3);
        let source = vec![0; w * h];
        let mut sink = vec![0; w * h];
        sink[4] = i32::MAX;
        let grid = Grid {
            width: w,
            height: h,
            connectivity: Connectivity::Four,
            source: &source,
            sink: &sink,
            pairwise: Pairwise::Constant(MAX_PAIRWISE),
        };
        let mut flows = vec![0i16; w * h * 2];
        // Pixel 4's right and down arcs carry flow out of it: its tr_cap = -i32::MAX - 2 f.
        flows[4 * 2] = i16::MAX;
        flows[4 * 2 + 1] = i16::MAX;
        let mut previous = GridFlows {
            width: w,
            height: h,
            connectivity: Connectivity::Four,
            flow: flows,
        };
        let mut labels = vec![0u8; w * h];
        let cold = GridMaxFlow::new().solve_grid(&grid, &mut labels).unwrap();
        let mut warm_labels = vec![0u8; w * h];
        let warm = GridMaxFlow::new()
            .solve_grid_warm(&grid, &mut warm_labels, &mut previous, [0, 0])
            .unwrap();
        assert_eq!((warm, &warm_labels), (cold, &labels));
    }

    #[test]
    fn maxflow_textbook_example() {
        // CLRS figure 26.1 (flow 23), nodes 1..=4 inner, s and t as terminal capacities.
        let mut g = MaxFlow::with_capacity(4, 8);
        g.add_nodes(4).unwrap();
        g.add_tweights(0, 16, 0).unwrap();
        g.add_tweights(1, 13, 0).unwrap();
        g.add_tweights(2, 0, 20).unwrap();
        g.add_tweights(3, 0, 4).unwrap();
        g.add_edge(0, 2, 12, 0).unwrap();
        g.add_edge(1, 0, 4, 10).unwrap();
        g.add_edge(2, 1, 9, 0).unwrap();
        g.add_edge(1, 3, 14, 0).unwrap();
        g.add_edge(3, 2, 7, 0).unwrap();
        assert_eq!(g.solve(), 23);
        assert_eq!(g.flow(), Some(23));
    }

    #[test]
    fn maxflow_terminal_netting_and_free_nodes() {
        let mut g = MaxFlow::new();
        g.add_nodes(3).unwrap();
        g.add_tweights(0, 7, 3).unwrap();
        g.add_tweights(0, 0, 5).unwrap(); // net: source 7, sink 8
        assert_eq!(g.solve(), 7);
        assert!(!g.is_source_side(0).unwrap());
        // Node 1 and 2 are free: source side.
        assert!(g.is_source_side(1).unwrap() && g.is_source_side(2).unwrap());
        g.reset(2).unwrap();
        assert_eq!((g.node_count(), g.edge_count()), (2, 0));
        assert_eq!(g.solve(), 0);
    }

    #[test]
    fn maxflow_errors() {
        let mut g = MaxFlow::new();
        assert_eq!(g.is_source_side(0), Err(MaxFlowError::NotSolved));
        g.add_nodes(2).unwrap();
        assert_eq!(
            g.add_edge(0, 2, 1, 1),
            Err(MaxFlowError::NodeOutOfRange {
                node: 2,
                node_count: 2
            })
        );
        assert_eq!(
            g.add_edge(1, 1, 1, 1),
            Err(MaxFlowError::SelfLoop { node: 1 })
        );
        assert_eq!(
            g.add_edge(0, 1, -1, 1),
            Err(MaxFlowError::NegativeCapacity { node: 0, value: -1 })
        );
        assert_eq!(
            g.add_edge(0, 1, i32::MAX, 1),
            Err(MaxFlowError::CapacityOverflow { node: 0 })
        );
        assert_eq!(
            g.add_tweights(1, 0, -3),
            Err(MaxFlowError::NegativeCapacity { node: 1, value: -3 })
        );
        g.add_tweights(1, i32::MAX, 0).unwrap();
        assert_eq!(
            g.add_tweights(1, 1, 0),
            Err(MaxFlowError::CapacityOverflow { node: 1 })
        );
        assert_eq!(g.edge_count(), 0);
        assert_eq!(
            g.add_nodes(MAX_NODES),
            Err(MaxFlowError::TooManyNodes {
                requested: MAX_NODES + 2
            })
        );
        assert_eq!(g.solve(), 0);
        let mut labels = [0u8; 3];
        assert_eq!(
            g.labels(&mut labels),
            Err(MaxFlowError::BufferSize {
                buffer: "labels",
                expected: 2,
                actual: 3
            })
        );
        // Every error has a message.
        let e = MaxFlowError::BufferSize {
            buffer: "source",
            expected: 4,
            actual: 3,
        };
        assert_eq!(
            alloc::format!("{e}"),
            "maxflow: buffer `source` has length 3, expected 4"
        );
    }

    #[test]
    fn maxflow_grid_errors() {
        let (src, snk) = ([1, 2, 3, 4], [4, 3, 2, 1]);
        let good = Grid {
            width: 2,
            height: 2,
            connectivity: Connectivity::Eight,
            source: &src,
            sink: &snk,
            pairwise: Pairwise::Constant(1),
        };
        let mut solver = GridMaxFlow::new();
        assert_eq!(solver.labels(&mut [0; 4]), Err(MaxFlowError::NotSolved));
        let mut labels = [0u8; 4];
        let cases = [
            (
                Grid {
                    sink: &snk[..3],
                    ..good
                },
                MaxFlowError::BufferSize {
                    buffer: "sink",
                    expected: 4,
                    actual: 3,
                },
            ),
            (
                Grid {
                    source: &[1, -2, 3, 4],
                    ..good
                },
                MaxFlowError::NegativeCapacity { node: 1, value: -2 },
            ),
            (
                Grid {
                    pairwise: Pairwise::Constant(-1),
                    ..good
                },
                MaxFlowError::NegativeCapacity { node: 0, value: -1 },
            ),
            (
                Grid {
                    pairwise: Pairwise::Constant(MAX_PAIRWISE + 1),
                    ..good
                },
                MaxFlowError::CapacityOverflow { node: 0 },
            ),
            (
                Grid {
                    pairwise: Pairwise::PerPixel {
                        right: &[1; 4],
                        down: &[1; 4],
                        down_right: &[],
                        down_left: &[1; 4],
                    },
                    ..good
                },
                MaxFlowError::BufferSize {
                    buffer: "down_right",
                    expected: 4,
                    actual: 0,
                },
            ),
            (
                Grid {
                    width: usize::MAX,
                    ..good
                },
                MaxFlowError::TooManyNodes {
                    requested: usize::MAX,
                },
            ),
        ];
        for (grid, err) in cases {
            assert_eq!(solver.solve_grid(&grid, &mut labels), Err(err));
            assert_eq!(solver.labels(&mut labels), Err(MaxFlowError::NotSolved));
        }
        assert_eq!(
            solver.solve_grid(&good, &mut [0; 5]),
            Err(MaxFlowError::BufferSize {
                buffer: "labels",
                expected: 4,
                actual: 5
            })
        );
        // Diagonal slices may be empty with 4-connectivity.
        let four = Grid {
            connectivity: Connectivity::Four,
            pairwise: Pairwise::PerPixel {
                right: &[1; 4],
                down: &[1; 4],
                down_right: &[],
                down_left: &[],
            },
            ..good
        };
        assert!(solver.solve_grid(&four, &mut labels).is_ok());
        // An empty grid has no flow.
        let empty = Grid {
            width: 0,
            height: 0,
            source: &[],
            sink: &[],
            ..good
        };
        assert_eq!(solver.solve_grid(&empty, &mut []), Ok(0));
    }

    #[test]
    fn maxflow_reuse_across_sizes() {
        let mut solver = GridMaxFlow::new();
        let mut results = Vec::new();
        for round in 0..2 {
            for (w, h) in [(7, 5), (3, 9), (7, 5)] {
                let n = w * h;
                let source: Vec<i32> = (0..n).map(|p| ((p * 37 + 11) % 23) as i32).collect();
                let sink: Vec<i32> = (0..n).map(|p| ((p * 53 + 5) % 19) as i32).collect();
                let grid = Grid {
                    width: w,
                    height: h,
                    connectivity: Connectivity::Eight,
                    source: &source,
                    sink: &sink,
                    pairwise: Pairwise::Constant(4),
                };
                let mut labels = vec![0u8; n];
                let flow = solver.solve_grid(&grid, &mut labels).unwrap();
                assert_eq!(solver.solve(), flow);
                assert_eq!(Instance::from_grid(&grid).cut(|i| labels[i] == 1), flow);
                if round == 0 {
                    results.push((flow, labels));
                } else {
                    assert!(results.iter().any(|r| *r == (flow, labels.clone())));
                }
            }
        }
    }

    /// lowbias32 (Chris Wellons), the noise source of the noisy-disk instance.
    fn hash(mut x: u32) -> u32 {
        x ^= x >> 16;
        x = x.wrapping_mul(0x7feb_352d);
        x ^= x >> 15;
        x = x.wrapping_mul(0x846c_a68b);
        x ^ (x >> 16)
    }

    /// The noisy disk of issue 7 (also built by `benches/benches/maxflow.rs`,
    /// `examples/maxflow_grid.rs` and `benches/peers/maxflow_pymaxflow.py`): background 80, a
    /// disk of radius 120 at the centre of 170, plus noise that is the sum of the four bytes of
    /// a hash of the pixel index, centred and scaled by 3/8 (σ ≈ 55); unaries
    /// `round((I − μ)² / (2 σ²) · 10)` with σ = 60, label 1 = foreground (μ = 170).
    fn noisy_disk(w: usize, h: usize) -> (Vec<i32>, Vec<i32>) {
        const SEED: u32 = 0x6d61_7866;
        let mut source = vec![0; w * h];
        let mut sink = vec![0; w * h];
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let (dx, dy) = (x as i64 - (w / 2) as i64, y as i64 - (h / 2) as i64);
                let base = if dx * dx + dy * dy < 120 * 120 {
                    170
                } else {
                    80
                };
                let r = hash(SEED ^ p as u32).to_le_bytes();
                let sum: i32 = r.iter().map(|&b| i32::from(b)).sum();
                let i = (base + (((sum - 510) * 3) >> 3)).clamp(0, 255);
                let unary = |mu: i32| ((i - mu) * (i - mu) + 360) / 720;
                source[p] = unary(170);
                sink[p] = unary(80);
            }
        }
        (source, sink)
    }

    #[test]
    fn maxflow_noisy_disk_is_exact() {
        let (w, h) = (640, 480);
        let (source, sink) = noisy_disk(w, h);
        for connectivity in [Connectivity::Four, Connectivity::Eight] {
            let grid = Grid {
                width: w,
                height: h,
                connectivity,
                source: &source,
                sink: &sink,
                pairwise: Pairwise::Constant(10),
            };
            let mut solver = GridMaxFlow::new();
            let mut labels = vec![0u8; w * h];
            let flow = solver.solve_grid(&grid, &mut labels).unwrap();
            // The energy of the labelling, computed directly.
            let unary: i64 = (0..w * h)
                .map(|p| i64::from(if labels[p] == 1 { source[p] } else { sink[p] }))
                .sum();
            let mut disagree = 0i64;
            let dirs: &[(isize, usize)] = match connectivity {
                Connectivity::Four => &[(1, 0), (0, 1)],
                Connectivity::Eight => &[(1, 0), (0, 1), (1, 1), (-1, 1)],
            };
            for y in 0..h {
                for x in 0..w {
                    for &(dx, dy) in dirs {
                        let (nx, ny) = (x.wrapping_add_signed(dx), y + dy);
                        if nx < w && ny < h && labels[y * w + x] != labels[ny * w + nx] {
                            disagree += 1;
                        }
                    }
                }
            }
            assert_eq!(unary + 10 * disagree, flow, "{connectivity:?}");
            let inst = Instance::from_grid(&grid);
            assert_eq!(dinic(&inst), flow, "{connectivity:?}");
            // The disk is found: labels agree with the noise-free image almost everywhere.
            let wrong = (0..w * h)
                .filter(|&p| {
                    let (dx, dy) = ((p % w) as i64 - 320, (p / w) as i64 - 240);
                    (labels[p] == 1) != (dx * dx + dy * dy < 120 * 120)
                })
                .count();
            assert!(
                wrong < w * h / 100,
                "{connectivity:?}: {wrong} pixels wrong"
            );
            // Solving again with the same solver gives the same result.
            let mut again = vec![0u8; w * h];
            assert_eq!(solver.solve_grid(&grid, &mut again), Ok(flow));
            assert_eq!(again, labels);
            // So does a warm start from this solve's flows, shifted.
            let mut flows = GridFlows::new();
            for offset in [[0, 0], [3, -2], [0, 0]] {
                let warm = solver.solve_grid_warm(&grid, &mut again, &mut flows, offset);
                assert_eq!(warm, Ok(flow), "{connectivity:?} {offset:?}");
                assert_eq!(again, labels);
            }
        }
    }
}
