//! Fuzz target: the OBJ loader must never panic, hang or over-allocate on any input;
//! every byte string either loads into a mesh that passes `validate()` or gives an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mien_mesh::{LoadOptions, MeshFormat, load_mesh_from_bytes};

fuzz_target!(|data: &[u8]| {
    // Small limits keep each run fast; the limit checks themselves are under test too.
    let options = LoadOptions { max_triangles: 1 << 20, max_vertices: 1 << 20, ..LoadOptions::default() };
    if let Ok(loaded) = load_mesh_from_bytes(data, MeshFormat::Obj, &options) {
        assert!(loaded.mesh.validate().is_ok(), "loader returned an invalid mesh");
    }
});
