//! Figures (native only): SVG charts drawn with plotters ([`plot`]) for the experiments
//! ([`experiments`]) and the study analysis ([`study`]).
//!
//! Contract: figures only read results the layers below computed; nothing here computes a
//! statistic. This crate is what keeps plotters out of the study, experiment and Python
//! builds.

pub mod experiments;
pub mod plot;
pub mod study;
