//! `palpate fit-ar`: the command-line face of [`crate::analysis::fitar`].

use std::io::Write;
use std::path::Path;

use super::exit;
use crate::analysis::fitar::{self, FitMethod};

pub(super) fn fit_ar(
    file: &Path,
    order: usize,
    column: &str,
    method: FitMethod,
    json: bool,
) -> i32 {
    match fitar::fit_file(file, column, order, method) {
        Ok(report) => {
            if json {
                if !super::common::print_json_pretty("palpate fit-ar", &report) {
                    return exit::ERROR;
                }
            } else {
                print!("{report}");
            }
            let _ = std::io::stdout().flush();
            exit::OK
        }
        Err(e) => {
            eprintln!("palpate {e}");
            exit::USAGE
        }
    }
}
