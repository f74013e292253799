//! The project's one FNV-1a, and the trajectory hash of the golden tests built on it: the
//! exact bits of every value.
//!
//! Floats are hashed by their bit patterns, so any change in the last bit of any observation
//! or reward changes the hash. That is the point: determinism is a feature we guard.

/// FNV-1a, 64-bit: the same on every platform, for golden hashes and stable ids.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(u64);

/// The golden tests' name for it: what they feed it is a trajectory.
pub type TrajectoryHash = Fnv1a;

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// The hash of `bytes` alone (the receiver's log names and assignment checksums).
    pub fn of(bytes: &[u8]) -> u64 {
        let mut h = Fnv1a::default();
        h.bytes(bytes);
        h.finish()
    }

    pub fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub fn f32(&mut self, v: f32) {
        self.bytes(&v.to_bits().to_le_bytes());
    }

    pub fn f32s(&mut self, vs: &[f32]) {
        for &v in vs {
            self.f32(v);
        }
    }

    pub fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    /// One step: its observation, the three reward parts and, at the end, the outcome's name.
    pub fn step(&mut self, step: &super::Step) {
        self.f32s(&step.obs);
        self.f32(step.reward.general);
        self.f32(step.reward.feedback);
        self.f32(step.reward.goal_shaping);
        if let Some(o) = step.outcome {
            self.bytes(o.name().as_bytes());
        }
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// Hashes one episode into `h`: reset with `seed`, then actions from `next` until the
/// outcome or `max_steps`; every observation, reward part and the outcome, bit for bit, and
/// the episode's length. The golden tests, the page and `sa hash` all hash through here.
pub fn hash_episode(
    h: &mut TrajectoryHash,
    env: &mut dyn super::Env,
    seed: u64,
    max_steps: usize,
    mut next: impl FnMut() -> usize,
) {
    hash_episode_with(h, env, seed, max_steps, |env| env.step(next()));
}

/// [`hash_episode`] with the caller stepping the scene (a continuous lander's throttles).
pub fn hash_episode_with(
    h: &mut TrajectoryHash,
    env: &mut dyn super::Env,
    seed: u64,
    max_steps: usize,
    mut step: impl FnMut(&mut dyn super::Env) -> super::Step,
) {
    h.f32s(&env.reset(seed));
    h.f32s(&env.goal());
    for _ in 0..max_steps {
        let step = step(env);
        h.step(&step);
        if step.outcome.is_some() {
            break;
        }
    }
    h.u32(env.steps());
}

/// Hashes one episode of a scene: reset with `seed`, then `actions` in order (stopping at the
/// outcome). The page and `sa hash` compute it with this same function, so equal hashes mean
/// equal trajectories.
pub fn episode_hash(scene: super::SceneKind, seed: u64, actions: &[usize]) -> u64 {
    let mut env = super::EnvConfig::new(scene)
        .build()
        .expect("a scene's defaults build");
    let mut h = TrajectoryHash::default();
    let mut it = actions.iter().copied();
    hash_episode(&mut h, env.as_mut(), seed, actions.len(), || {
        it.next().expect("at most actions.len() steps")
    });
    h.finish()
}

/// A part of an action list that is not an index.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("'{0}' is not an action index")]
pub struct NotAnAction(pub String);

/// Comma-separated action indices; an empty string is no actions.
pub fn parse_actions(s: &str) -> Result<Vec<usize>, NotAnAction> {
    s.split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(|p| p.parse().map_err(|_| NotAnAction(p.to_string())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::Fnv1a;

    /// The receiver kept a second FNV-1a of its own; both must be the published function
    /// (the 64-bit FNV-1a test vectors: the empty string, "a", "foobar").
    #[test]
    fn fnv1a_is_the_published_64_bit_function() {
        assert_eq!(Fnv1a::of(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(Fnv1a::of(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(Fnv1a::of(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
