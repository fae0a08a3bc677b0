//! The subcommands of `cellnav`, one module each.

pub mod acquire;
pub mod capture;
pub mod demo;
pub mod info;
pub mod navigate;
pub mod plan;
pub mod synth;
pub mod track;
