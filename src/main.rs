//! `sa`: the native command line; on wasm32, the page's entry point (Trunk builds this
//! binary for the browser). Argument parsing and I/O live here; the work is in the library.

#[cfg(target_arch = "wasm32")]
fn main() {
    sa_web::start();
}

#[cfg(not(target_arch = "wasm32"))]
mod cli;

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    cli::main()
}
