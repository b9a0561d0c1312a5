//! The bundle picker's view of a models folder: every sub-folder with a manifest is
//! listed with its id and factors, a broken manifest is listed with its problem (not
//! offered), and a session's model is found by id.

use std::path::PathBuf;

use mien_app::bundles::{find_bundle, list_bundles, listing};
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
    assert_eq!(
        l.factors,
        vec![("identity".to_owned(), 65), ("expression".to_owned(), 20)]
    );

    let dir = scratch();
    // A copy of the manifest under another folder name and id, a broken one, and a
    // folder without a manifest.
    let text = std::fs::read_to_string(shipped.join("manifest.json")).expect("manifest");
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
