//! The `penumbra` binary: everything lives in the library; this only hands over.
fn main() -> std::process::ExitCode {
    penumbra::cli::main()
}
