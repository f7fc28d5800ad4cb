//! The task and limit contract of the QP controller: a **task** yields an
//! error e and a Jacobian J with a gain and a weight; a **limit** yields a
//! fixed number of rows `G u ≤ h`. The controller only stacks what they
//! return (the way pink and mink structure theirs).
//!
//! A task of dimension d contributes `½ w ‖J u − (v* + K e)‖²` to the cost,
//! with `J` (d × ΔM) the rate of the task quantity in u (`ṡ = J u`), `v*`
//! its feed-forward rate and `K = gain` (1/s): if the task is realised,
//! `ė = −K e`. Its weight w is relative to the cost's `½ uᵀQu` (Q = the
//! controller's weights; the EE task of a soft QP has weight λ_δ). A limit
//! of r rows writes r rows of G (r × ΔM, row-major) and h every cycle; a row
//! that does not apply this cycle is written as `0 ≤ 1` (all zeros, h = 1),
//! so that the number of rows — and the solver's pattern — never changes.
//! Rows from limits are part of the QP that the certificate checks.
//!
//! Both see the cycle through a [`CycleContext`]: the configuration, the
//! kinematics at it, the target, and the collision world with the distances
//! of the cycle.

use std::fmt::Debug;

use crate::collision::CollisionWorld;
use crate::error::Result;
use crate::kinematics::Kinematics;
use crate::model::MobileManipulator;
use crate::target::Target;

/// What a task or a limit sees of the current cycle (all evaluated at q).
#[derive(Debug, Clone, Copy)]
pub struct CycleContext<'a> {
    /// The robot model.
    pub robot: &'a MobileManipulator,
    /// The configuration q.
    pub q: &'a [f64],
    /// Kinematics at q (frames, EE pose, J̄, point Jacobians).
    pub kinematics: &'a Kinematics,
    /// The EE target of the cycle.
    pub target: &'a Target,
    /// The obstacles and the distance reports at q.
    pub world: &'a CollisionWorld,
}

/// A task of the QP's cost (see the module docs).
pub trait QpTask: Debug + Send {
    /// A short name, used in diagnostics.
    fn name(&self) -> &str;

    /// Its dimension d (fixed).
    fn dim(&self) -> usize;

    /// The gain K (1/s, ≥ 0) applied to the error.
    fn gain(&self) -> f64;

    /// The weight w (> 0) of its term in the cost.
    fn weight(&self) -> f64;

    /// Writes the error `e` (d), the Jacobian `j` (d × ΔM, row-major, in the
    /// units of the task per unit of u) and the feed-forward rate `v` (d) at
    /// the cycle. Every output has been zeroed before the call. No
    /// allocation.
    fn evaluate(&mut self, ctx: &CycleContext, e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> Result<()>;
}

/// A limit: a fixed number of rows `G u ≤ h` (see the module docs).
pub trait QpLimit: Debug + Send {
    /// A short name, used in diagnostics.
    fn name(&self) -> &str;

    /// Its number of rows r (fixed for the controller's life).
    fn rows(&self) -> usize;

    /// Writes its rows: `g` (r × ΔM, row-major) and `h` (r). A row that does
    /// not apply this cycle is `0 ≤ 1`. No allocation.
    fn fill(&mut self, ctx: &CycleContext, g: &mut [f64], h: &mut [f64]) -> Result<()>;
}

/// How the QP combines the EE task with the added tasks
/// ([`crate::control::QpBuilder::add_task`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Priorities {
    /// One QP: the added tasks' terms join the EE task's in the cost
    /// (hard EE task: as an equality; soft: weighted by λ_δ).
    #[default]
    Weighted,
    /// Two strict levels, solved as two QPs per cycle: level 1 is the EE task
    /// with every limit (the QP without the added tasks); level 2 minimises
    /// the added tasks' cost subject to the same limits and to `J̄ η = J̄ η₁`,
    /// the EE velocity of level 1 — so the EE task's error is exactly that of
    /// level 1 alone, whatever the added tasks ask. Level 2 is solved by the
    /// active-set method; when it cannot be certified, the command is level
    /// 1's.
    Strict,
}
