//! `mien`: the desktop editor for learned 3D face models. See `mien --help`.

use std::process::ExitCode;

use mien_app::app::{self, AppOptions};
use mien_app::cli::{self, CliAction};
use mien_app::runtime;

fn main() -> ExitCode {
    let action = match cli::parse_args(std::env::args_os().skip(1)) {
        Ok(action) => action,
        Err(e) => {
            eprintln!("mien: error: {e:#}\n\n{}", cli::USAGE);
            return ExitCode::from(2);
        }
    };
    let options = match action {
        CliAction::PrintHelp => {
            print!("{}", cli::USAGE);
            return ExitCode::SUCCESS;
        }
        CliAction::PrintVersion => {
            println!("mien {}", env!("CARGO_PKG_VERSION"));
            return ExitCode::SUCCESS;
        }
        CliAction::Run(options) => options,
    };

    let info = runtime::init(&runtime::InitOptions::default());
    for w in &info.warnings {
        log::warn!("{w}");
    }

    match app::run(AppOptions {
        cli: options,
        runtime: info,
        model: Default::default(),
    }) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mien: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
