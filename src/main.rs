//! The `palpate` command-line tool. Usage and exit codes: `docs/cli.md`.
fn main() {
    std::process::exit(palpate::cli::main());
}
