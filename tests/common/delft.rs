//! The Delft towers that the planner's Delft tests, the ray-tracing tests and the benches share.

/// Six towers around the Delft buildings (local frame), used by the Delft tests and the benchmark.
pub fn delft_towers() -> Vec<planner::table::Transmitter> {
    [
        [-150.0, -110.0, 30.0],
        [150.0, -110.0, 28.0],
        [150.0, 110.0, 32.0],
        [-150.0, 110.0, 26.0],
        [0.0, -130.0, 35.0],
        [0.0, 130.0, 30.0],
    ]
    .iter()
    .enumerate()
    .map(|(i, p)| planner::table::Transmitter {
        pci: 10 + i as u16,
        pos: *p,
    })
    .collect()
}
