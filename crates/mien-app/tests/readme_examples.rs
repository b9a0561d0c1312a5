//! The README's command-line examples, run as written: every line of its `sh` blocks that
//! starts with `mien ` runs with the real binary, in order, in one scratch folder (a later
//! example reads the code file an earlier one wrote), and must exit 0 and write its
//! `--out` file. Catches a README left behind by a changed flag or subcommand. They run
//! as from the repository root: the scratch folder links `assets/` (the example photo).

use std::path::Path;
use std::process::Command;

use mien_tests::repo_root;

/// The `mien ...` lines of the README's fenced `sh` blocks, comments stripped.
fn readme_examples(readme: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut in_sh = false;
    for line in readme.lines() {
        let trimmed = line.trim_start();
        if let Some(info) = trimmed.strip_prefix("```") {
            in_sh = !in_sh && info.trim() == "sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        let command = trimmed.split(" #").next().unwrap_or("").trim();
        if let Some(rest) = command.strip_prefix("mien ") {
            out.push(rest.split_whitespace().map(str::to_owned).collect());
        }
    }
    out
}

#[test]
fn the_readme_holds_cli_examples() {
    let examples = readme_examples(
        "```sh\nmien list x   # a comment\nscripts/run.sh\n```\n```\nmien not-sh\n```\n",
    );
    assert_eq!(examples, vec![vec!["list".to_owned(), "x".to_owned()]]);
    let readme = std::fs::read_to_string(repo_root().join("README.md")).expect("README.md");
    let subcommands: Vec<String> = readme_examples(&readme)
        .into_iter()
        .map(|e| e[0].clone())
        .collect();
    for sub in ["list", "random-codes", "generate", "bake"] {
        assert!(
            subcommands.iter().any(|s| s == sub),
            "README has no `mien {sub}` example: {subcommands:?}"
        );
    }
}

#[test]
fn every_readme_cli_example_runs_as_written() {
    let root = repo_root();
    if !root.join("assets/models/ict-mae/manifest.json").is_file() {
        println!("SKIPPED: assets/models/ict-mae is absent");
        return;
    }
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("mien-readme-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    // The examples run from the repository root, where `assets/examples/` is.
    #[cfg(unix)]
    std::os::unix::fs::symlink(root.join("assets"), dir.join("assets")).expect("assets link");
    for args in readme_examples(&readme) {
        let out = Command::new(env!("CARGO_BIN_EXE_mien"))
            .args(&args)
            .current_dir(&dir)
            .output()
            .expect("run mien");
        let shown = format!("mien {}", args.join(" "));
        assert!(
            out.status.success(),
            "README example `{shown}` exited {:?}:\n{}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        );
        if let Some(i) = args.iter().position(|a| a == "--out") {
            let file = dir.join(&args[i + 1]);
            let len = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
            assert!(
                len > 0,
                "README example `{shown}` wrote no {}",
                file.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
