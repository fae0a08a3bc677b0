//! The cellnav planner: 3-D building maps, obstructed-LOS and multipath volumes, the paper's Algorithm 1
//! table, lambda_max feasibility, and the constrained shortest path over a 3-D grid.
