//! What a planner did: iterations, tree sizes, checks, time.

/// Counters of one planning query.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlannerStats {
    /// Iterations of the main loop (samples drawn).
    pub iterations: u64,
    /// Vertices in the tree rooted at the start.
    pub start_tree_size: usize,
    /// Vertices in the tree rooted at the goal (0 for single-tree planners).
    pub goal_tree_size: usize,
    /// Calls to the validity checker (`is_valid` and `clearance`), including those the motion
    /// validator made.
    pub validity_checks: u64,
    /// Calls to the motion validator.
    pub motion_checks: u64,
    /// Wall time of the query, in seconds.
    pub elapsed_s: f64,
}
