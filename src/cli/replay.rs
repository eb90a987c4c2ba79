//! `palpate replay`: a recorded real-time trial run again offline through the same host.

use std::path::Path;

use super::exit;

pub(super) fn replay(file: &Path, json: bool) -> i32 {
    match crate::rt::replay::replay_file(file) {
        Ok(report) => {
            if json {
                if !super::common::print_json_pretty("palpate replay", &report) {
                    return exit::ERROR;
                }
            } else {
                println!("{report}");
            }
            if report.matches {
                exit::OK
            } else {
                exit::REPLAY_MISMATCH
            }
        }
        Err(e) => {
            eprintln!("palpate: {e}");
            match e {
                crate::rt::replay::ReplayError::Io { .. } => exit::ERROR,
                _ => exit::USAGE,
            }
        }
    }
}
