//! A bounding-volume tree (parry's `Bvh`) kept fit as its leaves move: the
//! broad phase of [`super::CollisionWorld`] (docs/broad-phase.md).
//!
//! Policy: a moved leaf gets its new box and the boxes on its path to the
//! root are recomputed (`refit_partial`, O(depth)); when more than an eighth
//! of the leaves moved, the whole tree is refitted in one pass (O(n)).
//! Refits keep every box tight but not the topology: leaves that were near
//! each other when the tree was built may have drifted apart. The tree is
//! rebuilt (binned SAH, O(n log n)) when
//!
//! * leaves inserted or removed since the last rebuild exceed a quarter of
//!   the leaves it was built with (the world's first update after its
//!   obstacles were added is such a rebuild), or
//! * its *query cost* — the expected number of nodes a box query of size
//!   [`QUERY_SIZE`] tests, `Σ_nodes Π_axes (extent + QUERY_SIZE)` up to a
//!   constant — has grown past [`DEGRADED`] times its value right after the
//!   last rebuild. The cost is evaluated (O(n)) after a bulk replacement,
//!   and otherwise once every max(16, n/64) updates that moved leaves, so
//!   that it costs O(1) per update amortised.
//!
//! Every operation reuses the tree's buffers and its parry workspace: after
//! the tree has held its largest number of leaves, nothing allocates.

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhWorkspace, TraversalAction};

use super::geometry::{gap_squared, overlaps};

/// Edge of the query box the tree quality is measured for (m): a robot body
/// inflated by a typical cutoff.
pub(crate) const QUERY_SIZE: f64 = 1.0;

/// A tree is rebuilt when its query cost exceeds this multiple of its cost
/// right after the last rebuild.
pub(crate) const DEGRADED: f64 = 1.5;

/// What the broad and narrow phases did: per-update counts (the last
/// [`super::CollisionWorld::update`]) and maintenance totals since the world
/// was built.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BroadPhaseStats {
    /// Last update: tree nodes whose box was tested (the obstacles' tree and
    /// the trees of the sets reached).
    pub nodes_tested: usize,
    /// Last update: candidate pairs (boxes within the cutoff, half-spaces,
    /// self-collision pairs) whose exact distance the narrow phase computed.
    pub exact_queries: usize,
    /// Last update: pairs within the cutoff (the reports).
    pub reports: usize,
    /// Since construction: refits of a tree (paths or whole).
    pub refits: u64,
    /// Since construction: full rebuilds of a tree.
    pub rebuilds: u64,
}

/// One tree with its maintenance state.
#[derive(Clone, Default)]
pub(crate) struct Tree {
    bvh: Bvh,
    workspace: BvhWorkspace,
    /// Leaves whose box was set since the last maintenance.
    changed: Vec<u32>,
    /// Leaves inserted or removed since the last rebuild.
    churn: usize,
    /// Leaf count and query cost right after the last rebuild.
    built_leaves: usize,
    built_cost: f64,
    /// Maintenances that moved leaves since the last quality check.
    since_check: usize,
    /// Leaves were inserted since the last whole refit.
    grown: bool,
}

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tree")
            .field("leaves", &self.bvh.leaf_count())
            .field("churn", &self.churn)
            .field("built_cost", &self.built_cost)
            .finish()
    }
}

impl Tree {
    pub(crate) fn leaf_count(&self) -> usize {
        self.bvh.leaf_count() as usize
    }

    /// Adds a leaf.
    pub(crate) fn insert(&mut self, leaf: u32, aabb: Aabb) {
        self.bvh.insert(aabb, leaf);
        self.churn += 1;
        self.grown = true;
        // Room for every leaf to move before a maintenance.
        let n = self.leaf_count();
        self.changed.reserve(n.saturating_sub(self.changed.len()));
    }

    /// Removes a leaf (no-op if absent).
    pub(crate) fn remove(&mut self, leaf: u32) {
        self.bvh.remove(leaf);
        self.churn += 1;
    }

    /// Sets a present leaf's box; the tree is consistent again after
    /// [`Tree::maintain`].
    pub(crate) fn set(&mut self, leaf: u32, aabb: Aabb) {
        let _ = self.bvh.insert_or_update_partially(aabb, leaf, 0.0);
        self.changed.push(leaf);
    }

    /// Refits what moved and rebuilds when the tree has degraded (see the
    /// module docs); `check_now` evaluates the quality whatever the period
    /// (after a bulk replacement).
    pub(crate) fn maintain(&mut self, check_now: bool, stats: &mut BroadPhaseStats) {
        let n = self.leaf_count();
        if n == 0 {
            self.changed.clear();
            self.churn = 0;
            self.built_leaves = 0;
            return;
        }
        if self.built_leaves == 0 || self.churn * 4 > self.built_leaves.max(4) {
            self.rebuild(stats);
        } else if !self.changed.is_empty() || self.grown {
            // A tree of one or two leaves is its root, which holds the
            // leaves' boxes: nothing to refit. After an insertion the whole
            // tree is refitted once (O(n), not per cycle), which also sizes
            // parry's refit buffer for the new leaf count.
            let moved = !self.changed.is_empty();
            if n > 2 && (self.grown || self.changed.len() * 8 >= n) {
                self.bvh.refit(&mut self.workspace);
            } else if moved {
                self.bvh.refit_partial(&[], &self.changed);
            }
            self.grown = false;
            if moved {
                stats.refits += 1;
                self.since_check += 1;
                if (check_now || self.since_check >= (n / 64).max(16)) && {
                    self.since_check = 0;
                    self.cost() > DEGRADED * self.built_cost
                } {
                    self.rebuild(stats);
                }
            }
        }
        self.changed.clear();
    }

    fn rebuild(&mut self, stats: &mut BroadPhaseStats) {
        // (A tree of one or two leaves is its root, holding the leaves'
        // boxes: parry leaves it as it is.)
        self.bvh.rebuild(&mut self.workspace, BvhBuildStrategy::Binned);
        // A whole refit once, so that the workspace's refit buffer is sized
        // before a cycle needs it.
        self.bvh.refit(&mut self.workspace);
        self.grown = false;
        stats.rebuilds += 1;
        self.churn = 0;
        self.since_check = 0;
        self.built_leaves = self.leaf_count();
        self.built_cost = self.cost();
    }

    /// The query cost `Σ_nodes Π_axes (extent + QUERY_SIZE)` (see the module docs).
    pub(crate) fn cost(&self) -> f64 {
        let mut c = 0.0;
        self.bvh.traverse(|node| {
            let e = node.maxs() - node.mins();
            c += (e.x + QUERY_SIZE) * (e.y + QUERY_SIZE) * (e.z + QUERY_SIZE);
            TraversalAction::Continue
        });
        c
    }

    /// Calls `leaf` with every leaf whose box overlaps `query`. The gap
    /// between `tight` and the box of every pruned node lowers `lower` (a
    /// lower bound on the distance to anything `tight` bounds), and every
    /// tested node counts in `tested`.
    #[inline]
    pub(crate) fn query(
        &self,
        query: &Aabb,
        tight: &Aabb,
        lower: &mut f64,
        tested: &mut usize,
        mut leaf: impl FnMut(u32),
    ) {
        let mut lower_squared = f64::INFINITY;
        self.bvh.traverse(|node| {
            *tested += 1;
            let b = node.aabb();
            if overlaps(&b, query) {
                if let Some(l) = node.leaf_data() {
                    leaf(l);
                }
                TraversalAction::Continue
            } else {
                lower_squared = lower_squared.min(gap_squared(&b, tight));
                TraversalAction::Prune
            }
        });
        *lower = lower.min(lower_squared.sqrt());
    }

    /// The leaf of least cost below `best`: `node_cost` bounds the cost of
    /// every leaf under a node from below, `leaf_cost` is the exact cost
    /// (`None`: not below the bound it is given).
    pub(crate) fn nearest(
        &self,
        best: f64,
        node_cost: impl Fn(&Aabb) -> f64,
        leaf_cost: impl Fn(u32, f64) -> Option<f64>,
    ) -> Option<(u32, f64)> {
        self.bvh.find_best(best, |node, _| node_cost(&node.aabb()), leaf_cost)
    }
}
