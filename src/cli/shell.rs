//! `palpate completions SHELL` and `palpate man`: generated from the clap definitions, so they
//! always match the binary.

use std::io::Write;
use std::path::Path;

use clap::CommandFactory;

use super::{Cli, exit};

/// Prints the completion script for `shell` on stdout.
pub(super) fn completions(shell: clap_complete::Shell) -> i32 {
    let mut command = Cli::command();
    let mut out = std::io::stdout();
    clap_complete::generate(shell, &mut command, "palpate", &mut out);
    let _ = out.flush();
    exit::OK
}

/// Prints the man page (roff) on stdout, or writes `palpate.1` and one page per subcommand
/// (`palpate-netft.1`, `palpate-netft-stream.1`, …) into `out`.
pub(super) fn man(out: Option<&Path>) -> i32 {
    let command = Cli::command();
    match out {
        None => {
            let mut stdout = std::io::stdout();
            match clap_mangen::Man::new(command).render(&mut stdout) {
                Ok(()) => {
                    let _ = stdout.flush();
                    exit::OK
                }
                Err(e) => {
                    eprintln!("palpate man: {e}");
                    exit::ERROR
                }
            }
        }
        Some(dir) => {
            if let Err(e) = std::fs::create_dir_all(dir) {
                eprintln!("palpate man: {}: {e}", dir.display());
                return exit::ERROR;
            }
            match clap_mangen::generate_to(command, dir) {
                Ok(()) => {
                    println!("man pages: {}", dir.display());
                    exit::OK
                }
                Err(e) => {
                    eprintln!("palpate man: {}: {e}", dir.display());
                    exit::ERROR
                }
            }
        }
    }
}
