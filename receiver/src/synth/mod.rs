//! The LTE downlink signal generator: cells with known truth through a multipath channel plus noise.
