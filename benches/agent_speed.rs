//! Minibatch gradient steps per second of the double-DQN update (batch 32, 14-64-64-6, one
//! core), next to PyTorch on one CPU thread doing the same update in the same run.
//!
//! Then the recurrent copilot's update (`--recurrent-window 8`, 16 LSTM units) as a ratio to
//! the feed-forward one, measured in the same run.
//!
//! `cargo bench --bench agent_speed`. PyTorch is looked for at `$TORCH_PYTHON`, then
//! `.venv/bin/python`; without it only our figure is printed.

#[path = "common/mod.rs"]
mod common;

use std::time::Instant;

use sa_experiments::speed;

const TORCH_LOOP: &str = r#"
import time, torch
torch.set_num_threads(1)
torch.manual_seed(0)
def net():
    return torch.nn.Sequential(torch.nn.Linear(14, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64),
                               torch.nn.ReLU(), torch.nn.Linear(64, 6))
q, tq = net(), net()
opt = torch.optim.Adam(q.parameters(), lr=1e-3)
N = 50000
s = torch.randn(N, 14); s2 = torch.randn(N, 14)
a = torch.randint(0, 6, (N,)); r = torch.randn(N); d = torch.zeros(N)
def step():
    i = torch.randint(0, N, (32,))
    with torch.no_grad():
        an = q(s2[i]).argmax(1, keepdim=True)
        y = r[i] + 0.99 * (1 - d[i]) * tq(s2[i]).gather(1, an).squeeze(1)
    qa = q(s[i]).gather(1, a[i].unsqueeze(1)).squeeze(1)
    loss = torch.nn.functional.smooth_l1_loss(qa, y)
    opt.zero_grad(); loss.backward()
    torch.nn.utils.clip_grad_norm_(q.parameters(), 10.0); opt.step()
for _ in range(200): step()
n, t = 0, time.perf_counter()
while time.perf_counter() - t < 3.0:
    for _ in range(100): step()
    n += 100
print(n / (time.perf_counter() - t))
"#;

fn torch_steps_per_second() -> Result<f64, String> {
    common::python_rate("TORCH_PYTHON", TORCH_LOOP)
}

fn main() {
    let mut dqn = speed::update_bench_dqn();
    let clock = Instant::now();
    let now = move || clock.elapsed().as_secs_f64();
    let ours = speed::update_rate(&mut dqn, &now, 3.0);
    println!("double-DQN update, batch 32, 14-64-64-6, ours:   {ours:>10.0} steps/s");
    match torch_steps_per_second() {
        Ok(t) => {
            println!("same update, PyTorch CPU, one thread:          {t:>10.0} steps/s");
            println!(
                "ratio ours / PyTorch:                          {:>10.1}x (target 10x)",
                ours / t
            );
        }
        Err(e) => println!("PyTorch not measured ({e})"),
    }
    let r = sa_agent::encoder::Recurrence {
        hidden: 16,
        window: 8,
        stride: 1,
    };
    let mut recurrent = speed::update_bench_learner(Some(r));
    let rec = speed::update_rate(&mut recurrent, &now, 3.0);
    let ff = speed::update_rate(&mut dqn, &now, 3.0);
    println!("recurrent update (LSTM 16 over 8 inputs):      {rec:>10.0} steps/s");
    println!(
        "ratio feed-forward / recurrent:                {:>10.1}x (same run)",
        ff / rec
    );
}
