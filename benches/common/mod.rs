//! Shared by the benchmarks: runs a Python snippet that prints one number (a rate).

use std::process::Command;

/// Runs `code` with the Python at `$env_var`, else `.venv/bin/python`, and parses its output.
pub fn python_rate(env_var: &str, code: &str) -> Result<f64, String> {
    let python = std::env::var(env_var).unwrap_or_else(|_| ".venv/bin/python".into());
    let out = Command::new(&python)
        .args(["-c", code])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!(
            "{python}: {}",
            err.lines().last().unwrap_or("failed")
        ));
    }
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .map_err(|e| format!("unexpected output from {python}: {e}"))
}
