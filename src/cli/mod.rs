//! The subcommands of `cellnav`, one module each.

pub mod acquire;
pub mod base;
pub mod calibrate;
pub mod capture;
pub mod demo;
pub mod flight_args;
pub mod gen_city;
pub mod info;
pub mod mission;
pub mod navigate;
pub mod numbers;
pub mod plan;
pub mod replay;
pub mod serve;
pub mod stream;
pub mod survey;
pub mod synth;
pub mod trace;
pub mod track;
