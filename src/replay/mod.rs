//! The scenario replay: plans, flies the shortest and the planned route through a simulated city at
//! signal level, and compares their position errors. (Being built: issue 8.)
