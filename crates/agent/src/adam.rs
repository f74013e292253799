//! Adam with bias correction, and global gradient-norm clipping.
//!
//! Contract: `step` updates the parameters in place from one gradient of the same layout;
//! the moment estimates and the step count are state that saves and loads with the weights.

#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
    pub t: u64,
}

impl Adam {
    /// PyTorch's defaults except the learning rate.
    pub fn new(n_params: usize, lr: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; n_params],
            v: vec![0.0; n_params],
            t: 0,
        }
    }

    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        assert_eq!(params.len(), self.m.len());
        assert_eq!(grad.len(), self.m.len());
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        let step = self.lr / bc1;
        let inv_sqrt_bc2 = 1.0 / bc2.sqrt();
        let (b1, b2) = (self.beta1, self.beta2);
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grad)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            // Moments of parameters whose gradient stays zero (dead ReLU units) decay
            // geometrically into subnormals, where x86 arithmetic is about a hundred times
            // slower: after ~100k updates the optimizer took a third of training time.
            // Flushing them to zero is the same arithmetic on every platform (so native and
            // wasm32 stay bit-identical), unlike setting the CPU's flush-to-zero mode.
            *m = flush_subnormal(b1 * *m + (1.0 - b1) * g);
            *v = flush_subnormal(b2 * *v + (1.0 - b2) * g * g);
            *p -= step * *m / ((*v).sqrt() * inv_sqrt_bc2 + self.eps);
        }
    }
}

/// Zero for a subnormal (or zero) `x`, `x` otherwise; compiles to a compare and a blend.
#[inline(always)]
fn flush_subnormal(x: f32) -> f32 {
    if x.abs() < f32::MIN_POSITIVE { 0.0 } else { x }
}

/// Scales `grad` so its L2 norm is at most `max_norm`; returns the norm before clipping.
pub fn clip_grad_norm(grad: &mut [f32], max_norm: f32) -> f32 {
    let norm = grad.iter().map(|g| g * g).sum::<f32>().sqrt();
    if norm > max_norm && norm > 0.0 {
        let s = max_norm / norm;
        for g in grad.iter_mut() {
            *g *= s;
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_each_parameter_by_the_learning_rate() {
        // With bias correction, Adam's first step is lr * sign(g) (up to eps).
        let mut a = Adam::new(3, 0.01);
        let mut p = vec![1.0, 1.0, 1.0];
        a.step(&mut p, &[0.5, -2.0, 1e-3]);
        for (got, want) in p.iter().zip([0.99, 1.01, 0.99]) {
            assert!((got - want).abs() < 1e-4, "{p:?}");
        }
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut a = Adam::new(2, 0.05);
        let mut p = vec![3.0f32, -2.0];
        for _ in 0..2000 {
            let g = [2.0 * (p[0] - 1.0), 2.0 * (p[1] + 0.5)];
            a.step(&mut p, &g);
        }
        assert!(
            (p[0] - 1.0).abs() < 1e-2 && (p[1] + 0.5).abs() < 1e-2,
            "{p:?}"
        );
    }

    #[test]
    fn clipping_bounds_the_norm_and_keeps_the_direction() {
        let mut g = vec![3.0, 4.0];
        assert_eq!(clip_grad_norm(&mut g, 10.0), 5.0);
        assert_eq!(g, vec![3.0, 4.0]);
        assert_eq!(clip_grad_norm(&mut g, 1.0), 5.0);
        assert!((g[0] - 0.6).abs() < 1e-6 && (g[1] - 0.8).abs() < 1e-6);
    }

    #[test]
    fn moments_of_a_dead_unit_never_go_subnormal() {
        // A parameter whose gradient becomes zero (a dead ReLU unit) used to keep first and
        // second moments that decayed by 0.9 and 0.999 per step into subnormal floats, on
        // which x86 arithmetic is ~100x slower: a 500-episode training run spent a third of
        // its time here. 80,000 steps take the second moment from 1e-2 through 1e-38.
        let mut a = Adam::new(2, 1e-3);
        let mut p = vec![0.5f32, 0.5];
        a.step(&mut p, &[0.1, 0.1]);
        let before = p.clone();
        for _ in 0..80_000 {
            a.step(&mut p, &[0.0, 1e-3]);
        }
        for x in a.m.iter().chain(&a.v) {
            assert!(*x == 0.0 || x.is_normal(), "subnormal moment {x:e}");
        }
        assert_eq!(a.m[0], 0.0);
        assert_eq!(a.v[0], 0.0);
        // The dead parameter stopped where its gradient stopped moving it.
        assert!(p[0] < before[0] && p[0].is_finite());
    }
}
