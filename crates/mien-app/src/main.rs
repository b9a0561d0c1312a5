//! `mien`: the desktop editor for learned 3D face models, and its headless subcommands
//! (`mien list|generate|bake|random-codes`). See `mien --help`.

use std::process::ExitCode;

use mien_app::ui::{self as app, AppOptions};
use mien_app::cli::{self, CliAction};
use mien_app::runtime;

fn main() -> ExitCode {
    let args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    let subcommand = args
        .first()
        .and_then(|a| a.to_str())
        .is_some_and(|a| a == "help" || cli::tool_usage(a).is_some());
    let action = match cli::parse_args(args) {
        Ok(action) => action,
        // A subcommand's error already points to `mien help <SUBCOMMAND>`.
        Err(e) if subcommand => {
            eprintln!("mien: error: {e:#}");
            return ExitCode::from(2);
        }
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
        CliAction::PrintToolHelp(usage) => {
            print!("{usage}");
            return ExitCode::SUCCESS;
        }
        CliAction::Tool(command) => return run_tool(&command),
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

/// Runs a headless subcommand: report on stdout, error chain on stderr, exit 1 on failure
/// (a panic is reported as an internal error, never as a crash trace alone).
fn run_tool(command: &cli::ToolCommand) -> ExitCode {
    let result = std::panic::catch_unwind(|| {
        let mut stdout = std::io::stdout().lock();
        cli::run_tool(command, &mut stdout)
    });
    match result {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("mien: error: {e:#}");
            ExitCode::FAILURE
        }
        Err(_) => {
            eprintln!("mien: error: internal error (panic) while running the command");
            ExitCode::FAILURE
        }
    }
}
