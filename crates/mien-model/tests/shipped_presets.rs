//! The bound on codes read from files (`MAX_CODE_SIGMA`) accepts every preset of the
//! shipped face-model bundles (`assets/models/*` with `"format": "mien-bundle"`) at every intensity the editor and the command line
//! offer (up to 10), written to a code file and read back. Prints the largest preset
//! distance from the prior mean, in prior standard deviations.

use std::path::Path;

use mien_model::{CodeFile, CodeSpace, MAX_CODE_SIGMA, Manifest};

#[test]
fn every_shipped_preset_up_to_intensity_10_passes_the_code_file_bound() {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models");
    let Ok(entries) = std::fs::read_dir(&models) else {
        println!("SKIPPED: {} is absent", models.display());
        return;
    };
    let mut bundles = 0;
    for entry in entries.flatten() {
        let path = entry.path().join("manifest.json");
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        // Networks (`"format": "mien-network"`, e.g. face-normals) have no codes or presets.
        let format = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v.get("format").and_then(|f| f.as_str()).map(str::to_owned));
        if format.as_deref() != Some("mien-bundle") {
            continue;
        }
        bundles += 1;
        let manifest = Manifest::parse(&text).unwrap();
        let space = CodeSpace::from_manifest(&manifest).unwrap();
        let mut largest = (0.0_f32, String::new());
        for preset in &manifest.presets {
            let mut one = space.prior_mean();
            one.apply_preset(preset, 1.0).unwrap();
            if one.max_sigma() > largest.0 {
                largest = (one.max_sigma(), preset.name.clone());
            }
            for intensity in [-2.0, 1.5, 2.0, 10.0] {
                let mut codes = space.prior_mean();
                codes.apply_preset(preset, intensity).unwrap();
                let file =
                    CodeFile::parse(&CodeFile::from_codes(&manifest.id, &codes).to_json()).unwrap();
                file.validate(&manifest).unwrap_or_else(|e| {
                    panic!(
                        "{}: preset {} at {intensity}: {e}",
                        manifest.id, preset.name
                    )
                });
                assert_eq!(file.codes(&manifest.id, &space).unwrap(), codes);
            }
        }
        println!(
            "{}: largest preset {:.2} sigma ({}), {:.1} at intensity 2; bound {MAX_CODE_SIGMA}",
            manifest.id,
            largest.0,
            largest.1,
            2.0 * largest.0
        );
        assert!(10.0 * largest.0 < MAX_CODE_SIGMA);
    }
    if bundles == 0 {
        println!("SKIPPED: no bundle under {}", models.display());
    }
}
