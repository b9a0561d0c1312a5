//! The bundle picker's view of a models folder: every sub-folder with a manifest is
//! listed with its id and factors, a broken manifest is listed with its problem (not
//! offered), and a session's model is found by id.

use std::path::{Path, PathBuf};

use mien_app::model::bundles::{
    MODELS_DIR_VAR, find_bundle, list_bundles, listing, models_dir, models_dir_candidates,
    resolve_bundle,
};
use mien_app::model::find_default_bundle;

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-bundles-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

#[test]
fn the_models_folder_is_listed_with_ids_factors_and_problems() {
    let shipped = find_default_bundle().expect("assets/models/ict-mae");
    let l = listing(&shipped);
    assert_eq!(l.id, "ict-mae");
    assert!(l.problem.is_none(), "{:?}", l.problem);
    let text = std::fs::read_to_string(shipped.join("manifest.json")).expect("manifest");
    let m = mien_model::Manifest::parse(&text).expect("manifest parses");
    let dims: Vec<(String, usize)> = m.factors.iter().map(|f| (f.name.clone(), f.dim)).collect();
    assert_eq!(l.factors, dims);
    assert_eq!(
        l.factors
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>(),
        ["identity", "expression"]
    );

    let dir = scratch();
    // A copy of the manifest under another folder name and id, a broken one, and a
    // folder without a manifest.
    let renamed = text.replacen("\"id\": \"ict-mae\"", "\"id\": \"other-model\"", 1);
    assert_ne!(renamed, text, "the manifest has an id field");
    std::fs::create_dir_all(dir.join("b-other")).expect("dir");
    std::fs::write(dir.join("b-other/manifest.json"), renamed).expect("write");
    std::fs::create_dir_all(dir.join("a-broken")).expect("dir");
    std::fs::write(dir.join("a-broken/manifest.json"), "{ \"format\": ").expect("write");
    std::fs::create_dir_all(dir.join("c-empty")).expect("dir");

    let found = list_bundles(&dir);
    let ids: Vec<&str> = found.iter().map(|b| b.id.as_str()).collect();
    assert_eq!(ids, vec!["a-broken", "other-model"]);
    assert!(
        found[0]
            .problem
            .as_deref()
            .is_some_and(|p| p.contains("manifest.json"))
    );
    assert!(found[1].problem.is_none());
    assert!(found[1].label().starts_with("other-model"));

    // By id: the hint first, else the folder whose manifest has the id.
    assert_eq!(
        find_bundle("other-model", None, Some(&dir)),
        Some(dir.join("b-other"))
    );
    assert_eq!(
        find_bundle("ict-mae", Some(&shipped), Some(&dir)),
        Some(shipped.clone())
    );
    assert_eq!(find_bundle("ict-mae", None, Some(&dir)), None);
    assert_eq!(find_bundle("no-such", Some(&shipped), None), None);
    let _ = std::fs::remove_dir_all(dir);
}

/// The one search for `assets/models`: upward from the current directory (cargo runs
/// tests in the crate folder), from the executable, and last the source tree; a bundle
/// argument is resolved against it; `$MIEN_MODELS_DIR` overrides it.
#[test]
fn the_bundles_are_found_by_one_search() {
    let candidates = models_dir_candidates();
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models");
    assert_eq!(
        candidates.last(),
        Some(&source),
        "the source tree comes last"
    );
    let cwd_models = std::env::current_dir().expect("cwd").join("assets/models");
    assert_eq!(
        candidates.first(),
        Some(&cwd_models),
        "the current directory first"
    );

    let shipped = find_default_bundle().expect("assets/models/ict-mae");
    let models = models_dir().expect("assets/models");
    assert_eq!(shipped.parent(), Some(models.as_path()));
    assert_eq!(resolve_bundle(Path::new("ict-mae")), shipped);
    // Not found, or a path: returned as is (opening it names it in the error).
    assert_eq!(resolve_bundle(Path::new("no-such")), Path::new("no-such"));
    assert_eq!(
        resolve_bundle(Path::new("some/where/ict-mae")),
        Path::new("some/where/ict-mae")
    );

    let dir = std::env::temp_dir().join(format!("mien-models-dir-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("other")).expect("scratch");
    std::fs::copy(
        shipped.join("manifest.json"),
        dir.join("other/manifest.json"),
    )
    .expect("copy");
    // SAFETY: no other test of this binary reads or writes MIEN_MODELS_DIR's value in a
    // way that changes its outcome (the default bundle is still found further up).
    unsafe { std::env::set_var(MODELS_DIR_VAR, &dir) };
    let overridden = models_dir();
    let resolved = resolve_bundle(Path::new("other"));
    unsafe { std::env::remove_var(MODELS_DIR_VAR) };
    assert_eq!(overridden, Some(dir.clone()));
    assert_eq!(resolved, dir.join("other"));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_network_folder_is_not_listed_as_a_face_model() {
    let shipped = find_default_bundle().expect("assets/models/ict-mae");
    let text = std::fs::read_to_string(shipped.join("manifest.json")).expect("manifest");
    let dir = std::env::temp_dir().join(format!("mien-bundles-network-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("ict-mae")).expect("dir");
    std::fs::write(dir.join("ict-mae/manifest.json"), &text).expect("write");
    std::fs::create_dir_all(dir.join("face-normals")).expect("dir");
    std::fs::write(
        dir.join("face-normals/manifest.json"),
        r#"{"format": "mien-network", "format_version": 1, "id": "face-normals",
            "kind": "face_normals", "graph": "face_normals.onnx"}"#,
    )
    .expect("write");
    let found = list_bundles(&dir);
    let ids: Vec<&str> = found.iter().map(|b| b.id.as_str()).collect();
    assert_eq!(ids, vec!["ict-mae"]);
    assert!(found[0].problem.is_none(), "{:?}", found[0].problem);
    let _ = std::fs::remove_dir_all(dir);
}
