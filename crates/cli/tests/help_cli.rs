//! The command line's help and usage errors: every command's `--help` succeeds and names its
//! main options; bad options and values exit 2 with one line naming them.

mod common;
use common::{run, text};

#[test]
fn every_command_has_a_help_naming_its_main_options() {
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["solve"],
            &[
                "<PROBLEM.json>",
                "--friction",
                "--mu",
                "--preset",
                "--settings",
            ],
        ),
        (
            &["check"],
            &["<RESULT.json>", "--tol", "--friction", "--mu"],
        ),
        (
            &["episode"],
            &[
                "--terrain",
                "--method",
                "--lookahead",
                "--cycles",
                "--oracle",
                "--warm",
                "--rescue",
            ],
        ),
        (
            &["eval"],
            &[
                "--terrains",
                "--method",
                "--jobs",
                "--out",
                "--budget-scale",
                "--authors",
                "--deadline",
            ],
        ),
        (&["terrain"], &["generate", "validate", "stances", "suite"]),
        (
            &["terrain", "generate"],
            &["--kind", "--seed", "--steps", "--slope-draw"],
        ),
        (&["terrain", "validate"], &["[TERRAIN]..."]),
        (&["terrain", "stances"], &["[TERRAIN]...", "--each"]),
        (&["terrain", "suite"], &["<MANIFEST>", "--out", "--split"]),
        (&["dataset"], &["generate", "merge"]),
        (
            &["dataset", "generate"],
            &["--terrains", "--kind", "--episodes", "--shard", "--dry-run"],
        ),
        (&["dataset", "merge"], &["--out", "[SHARD_DIR]..."]),
        (
            &["train"],
            &[
                "--data",
                "--out",
                "--epochs",
                "--hidden",
                "--mixture",
                "incremental",
            ],
        ),
        (
            &["train", "incremental"],
            &[
                "--data",
                "--terrains",
                "--out",
                "--iterations",
                "--members",
                "--epochs",
            ],
        ),
        (
            &["tables"],
            &[
                "--out",
                "--cs1",
                "--cs2",
                "--split",
                "--track",
                "--viability",
            ],
        ),
        (&["bench"], &["ground-truth"]),
        (
            &["bench", "ground-truth"],
            &["--cs1", "--cs2", "--lookahead", "--warm", "--out"],
        ),
        (
            &["serve"],
            &[
                "--addr",
                "--db",
                "--token",
                "LGRHP_TOKEN",
                "--oracle",
                "LGRHP_ORACLE_DIR",
                "--max-cycles",
            ],
        ),
    ];
    for (args, needles) in cases {
        let mut a = args.to_vec();
        a.push("--help");
        let out = run(&a);
        let help = text(&out.stdout);
        assert_eq!(out.status.code(), Some(0), "{a:?}: {}", text(&out.stderr));
        assert!(
            help.contains(&format!("Usage: lgrhp {}", args.join(" "))),
            "{a:?}: {help}"
        );
        for n in *needles {
            assert!(help.contains(n), "{a:?}: no {n} in\n{help}");
        }
    }
}

#[test]
fn no_arguments_print_the_help_on_stderr_and_exit_2() {
    let out = run(&[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    assert!(text(&out.stderr).contains("Usage: lgrhp <COMMAND>"));
    let out = run(&["--help"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stdout).contains("episode"));
}

/// Exit status 2 and one `lgrhp: ...` line on stderr containing every needle.
fn assert_usage_error(args: &[&str], needles: &[&str]) {
    let out = run(args);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(out.stdout.is_empty(), "{args:?}");
    assert_eq!(err.lines().count(), 1, "{args:?}: not one line: {err}");
    assert!(err.starts_with("lgrhp: "), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{err}` lacks `{n}`");
    }
}

#[test]
fn unknown_options_and_out_of_range_values_exit_2_naming_them() {
    let terrain = common::root().join("terrains/demo/flat.json");
    let terrain = terrain.to_str().unwrap();
    assert_usage_error(
        &["episode", "--terrain", terrain, "--bogus"],
        &["--bogus", "lgrhp episode --help"],
    );
    assert_usage_error(&["eval", "--terrains", terrain, "--frob", "1"], &["--frob"]);
    for mu in ["0", "1.5", "-0.3", "wet"] {
        assert_usage_error(
            &["episode", "--terrain", terrain, "--mu", mu],
            &["--mu", mu, "friction coefficient in (0, 1]"],
        );
        assert_usage_error(&["solve", "-", "--mu", mu], &["--mu", mu]);
    }
    assert_usage_error(
        &["eval", "--terrains", terrain, "--method", "short:2"],
        &["--method", "short:2"],
    );
    assert_usage_error(
        &["episode", "--terrain", terrain, "--cycles", "x"],
        &["--cycles", "`x`"],
    );
    assert_usage_error(
        &["episode", "--terrain", terrain, "--preset", "fast"],
        &["--preset", "fast"],
    );
    assert_usage_error(
        &["episode", "--terrain", terrain, "--slack", "1"],
        &["--slack", "(0, 1)"],
    );
    assert_usage_error(
        &["episode", "--terrain", terrain, "--warm", "hot"],
        &["--warm", "hot"],
    );
    assert_usage_error(
        &["dataset", "generate", "--out", "/tmp/x", "--shard", "1/x"],
        &["--shard 1/x"],
    );
    assert_usage_error(
        &["train", "--data", "d", "--out", "o", "--hidden", "256,wide"],
        &["--hidden", "wide"],
    );
    assert_usage_error(&["serve", "--addr", "localhost"], &["--addr", "HOST:PORT"]);
    assert_usage_error(&["serve", "--workers", "0"], &["--workers", "positive"]);
    assert_usage_error(
        &["serve", "--allow-origin", "example.com"],
        &["--allow-origin", "origin"],
    );
    assert_usage_error(
        &["tables", "--out", "/tmp/x", "--deadline"],
        &["--viability"],
    );
    assert_usage_error(&["frobnicate"], &["frobnicate"]);
    assert_usage_error(&["dataset"], &["generate or merge"]);
}

/// A repeated option: the last value counts; a list option (`--method`) accumulates.
#[test]
fn repeated_options() {
    assert_usage_error(
        &["solve", "-", "--mu", "0.5", "--mu", "2"],
        &["--mu", "`2`"],
    );
    // both flags' methods reach eval (it refuses ground-truth beside long:4 before any episode)
    assert_usage_error(
        &[
            "eval",
            "--terrains",
            "none",
            "--method",
            "long:4",
            "--method",
            "ground-truth",
        ],
        &["long-n4"],
    );
}
