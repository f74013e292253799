//! Pilots: whatever chooses the pilot's action each tick, from the full state including the
//! private goal. Simulated pilots stand in for people in experiments and tests.
//!
//! Contract: a pilot sees the observation and the goal and returns an action index of the
//! scene's action space. Any randomness comes from a generator it was given a seed for.

pub mod scripted;
pub mod simulated;

pub use scripted::{HeuristicLander, HeuristicQuadrotor};
pub use simulated::{LaggyPilot, Noise, NoisyPilot, NonePilot, Pilot, SensorPilot};
