//! The lgrhp command line: solve planning cycles, run episodes and evaluations, generate terrains
//! and data, train oracles and serve the planner. The options are clap derives, one `Args` struct
//! per command beside the command.

use std::io::Read;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench_cmd;
mod data_cmd;
mod incremental_cmd;
mod parse;
mod provenance;
mod run_cmd;
mod serve_cmd;
mod solve_cmd;
mod tables_cmd;
mod terrain_cmd;
mod train_cmd;

/// lgrhp: online multi-contact receding-horizon planning for Talos.
#[derive(Parser)]
#[command(
    name = "lgrhp",
    version,
    arg_required_else_help = true,
    // a repeated option: the last one counts, as the hand-written parsers had it
    args_override_self = true,
    after_help = "Each command has its own help: lgrhp COMMAND --help.\n\n\
                  Exit status: 0 on success; 1 when `check` finds a violated plan, \
                  `terrain stances` an impossible step or `bench` a cycle without a passing plan; \
                  2 for bad input or a failed command (one `lgrhp: ...` line on stderr)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    Solve(solve_cmd::SolveArgs),
    Check(solve_cmd::CheckArgs),
    Episode(run_cmd::EpisodeArgs),
    Eval(run_cmd::EvalArgs),
    Terrain(terrain_cmd::TerrainArgs),
    Dataset(data_cmd::DatasetArgs),
    Train(train_cmd::TrainArgs),
    Tables(tables_cmd::TablesArgs),
    Bench(bench_cmd::BenchArgs),
    Serve(serve_cmd::ServeArgs),
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("lgrhp: {msg}");
    ExitCode::from(2)
}

fn read_input(path: &str) -> Result<String, String> {
    if path == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .map_err(|e| format!("cannot read stdin: {e}"))?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))
    }
}

fn parse_json<T: serde::de::DeserializeOwned>(path: &str, text: &str) -> Result<T, String> {
    serde_json::from_str(text).map_err(|e| {
        let hint = if text.contains("NaN") || text.contains("Infinity") {
            " (NaN and Infinity are not JSON numbers)"
        } else {
            ""
        };
        format!("{path}: invalid JSON: {e}{hint}")
    })
}

/// Prints a usage error as one `lgrhp: ...` line (help and version as clap does) and gives the
/// exit status: 0 for help and version, 2 otherwise.
fn usage_error(e: &clap::Error) -> ExitCode {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            return ExitCode::from(2);
        }
        _ => {}
    }
    let rendered = e.render().to_string();
    let msg = match (
        e.kind(),
        std::error::Error::source(e),
        e.get(ContextKind::InvalidArg),
    ) {
        // a value parser's own message, behind the option's name unless it names it already
        (ErrorKind::ValueValidation, Some(src), Some(ContextValue::String(arg))) => {
            let flag = arg.split([' ', '=']).next().unwrap_or(arg);
            let src = src.to_string();
            if src.starts_with(flag) {
                src
            } else {
                format!("{flag}: {src}")
            }
        }
        _ => one_line(&rendered),
    };
    // the (sub)command whose help explains it
    let mut cmd = <Cli as clap::CommandFactory>::command();
    let mut command = vec!["lgrhp".to_string()];
    for a in std::env::args().skip(1) {
        match cmd.find_subcommand(&a) {
            Some(sub) => {
                command.push(a);
                cmd = sub.clone();
            }
            None if !a.starts_with('-') && cmd.has_subcommands() => break,
            None => {}
        }
    }
    let command = command.join(" ");
    eprintln!("lgrhp: {msg} (see {command} --help)");
    ExitCode::from(2)
}

/// clap's message above its usage section, on one line without the `error: ` tag.
fn one_line(rendered: &str) -> String {
    let head = rendered.split("\nUsage:").next().unwrap_or(rendered);
    let head = head.split("\nFor more information").next().unwrap_or(head);
    let words: Vec<&str> = head
        .lines()
        .map(str::trim)
        // clap's `-- --bogus` tip does not apply to these commands
        .filter(|l| !l.is_empty() && !l.starts_with("tip: to pass"))
        .collect();
    words
        .join(" ")
        .trim_start_matches("error: ")
        .trim_end_matches('.')
        .to_string()
}

/// The command line as typed, for the reports and manifests that record it.
fn command_line() -> String {
    std::iter::once("lgrhp".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}

/// 0 on success; a failed command's one line and exit status 2.
fn status(r: Result<(), String>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

/// 0 when every check passed, 1 when one failed, 2 when the command failed.
fn verdict(r: Result<bool, String>) -> ExitCode {
    match r {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => fail(e),
    }
}

fn main() -> ExitCode {
    // log lines on stderr at the level LGRHP_LOG names (the solver's spans at debug and trace)
    lgrhp_server::init_logging();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => return usage_error(&e),
    };
    match cli.command {
        Command::Solve(a) => status(solve_cmd::solve(&a)),
        Command::Check(a) => verdict(solve_cmd::check(&a)),
        Command::Episode(a) => status(run_cmd::episode(&a)),
        Command::Eval(a) => status(run_cmd::eval(&a, command_line())),
        Command::Terrain(a) => status(terrain_cmd::run(a)),
        Command::Dataset(a) => status(data_cmd::run(a)),
        Command::Train(a) => status(train_cmd::run(a)),
        Command::Tables(a) => status(tables_cmd::run(a)),
        Command::Bench(a) => verdict(bench_cmd::run(a)),
        Command::Serve(a) => status(serve_cmd::run(a)),
    }
}
