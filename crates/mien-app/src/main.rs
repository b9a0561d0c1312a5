//! `mien`: the desktop editor for learned 3D face models, and its headless subcommands
//! (`mien list|generate|bake|random-codes`). See `mien --help`.
//!
//! Exit status: 0 on success, 2 on a usage error (anything the command line refuses, a
//! `--preset` or `--groups` name the model does not have), 1 on any other failure.
//! Errors are one line on stderr, `mien: error: ...`.

use std::process::ExitCode;

use mien_app::cli::{self, CliAction};
use mien_app::runtime;
use mien_app::ui::{self as app, AppOptions};

fn main() -> ExitCode {
    // Before any thread starts (it may set environment variables).
    runtime::prepare_process();
    let args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    let action = match cli::parse_args(args) {
        Ok(action) => action,
        Err(e) => {
            eprintln!("mien: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    let options = match action {
        CliAction::PrintHelp => {
            print!("{}", cli::help());
            return ExitCode::SUCCESS;
        }
        CliAction::PrintVersion => {
            println!("{}", cli::version());
            return ExitCode::SUCCESS;
        }
        CliAction::PrintToolHelp(usage) => {
            print!("{usage}");
            return ExitCode::SUCCESS;
        }
        CliAction::Tool(command) => return run_tool(&command),
        CliAction::Run(options) => options,
    };
    if let Err(e) = cli::check_start_preset(&options) {
        eprintln!("mien: error: {e}");
        return ExitCode::from(2);
    }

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

/// Runs a headless subcommand: report on stdout, error chain on stderr, exit 2 on a
/// usage error found while running, 1 on a failure (a panic is reported as an internal
/// error, never as a crash trace alone).
fn run_tool(command: &cli::ToolCommand) -> ExitCode {
    let result = std::panic::catch_unwind(|| {
        let mut stdout = std::io::stdout().lock();
        cli::run_tool(command, &mut stdout)
    });
    match result {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("mien: error: {e:#}");
            if cli::is_usage_error(&e) {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
        Err(_) => {
            eprintln!("mien: error: internal error (panic) while running the command");
            ExitCode::FAILURE
        }
    }
}
