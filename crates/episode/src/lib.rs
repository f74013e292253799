//! Pilots and the one episode step, in one crate because they need each other: a pilot
//! may be a copilot's network played through an episode (the optimal pilot's training), and
//! an episode asks its pilot for each action.
//!
//! Contract: [`episode::Episode::step`] is the only way a scene is stepped with a pilot and
//! a copilot: the page, the CLI, the experiments, the study's rehearsal and Python all call
//! it. [`shipped`] holds the trained networks by name, and [`golden`] the hashes that pin
//! the simulation and the learner bit for bit on every platform.

pub mod episode;
pub mod golden;
pub mod pilots;
pub mod shipped;
