//! The `palpate` command-line tool.
fn main() {
    eprintln!("palpate: the CLI arrives with issue 6");
    std::process::exit(2);
}
