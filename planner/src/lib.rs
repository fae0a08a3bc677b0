//! The cellnav planner: 3-D building maps, obstructed-LOS and multipath volumes, the paper's Algorithm 1
//! table, lambda_max feasibility, and the constrained shortest path over a 3-D grid.

pub mod building;
pub mod city_gen;
pub mod city_json_out;
pub mod error;
pub mod map;
mod map_boxes;
mod map_cityjson;
mod map_geojson;
pub mod map_vegetation;
pub mod mesh;
pub mod polygon;

pub use error::{Error, Result};
pub mod config;
pub mod exact;
pub mod feasibility;
pub mod font;
pub mod grid;
pub(crate) mod heap;
pub mod hull;
pub mod index;
pub mod lazy;
pub mod multipath;
pub mod planner;
pub mod render;
pub mod search;
pub mod search_petgraph;
pub mod table;
pub mod towers;
