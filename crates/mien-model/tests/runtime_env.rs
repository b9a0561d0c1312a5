//! `init_onnx_runtime` with a wrong `ORT_DYLIB_PATH` gives an error that says what to do.
//! Its own test binary: the runtime is loaded once per process.

#[test]
fn wrong_ort_dylib_path_is_explained() {
    // SAFETY: this test binary has a single test and sets the variable before any thread
    // reads the environment.
    unsafe { std::env::set_var("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so.1.31.1") };
    let e = mien_model::init_onnx_runtime().unwrap_err().to_string();
    println!("{e}");
    assert!(
        e.contains("ORT_DYLIB_PATH is set to /nonexistent/libonnxruntime.so.1.31.1"),
        "{e}"
    );
    assert!(e.contains("scripts/setup.sh"), "{e}");
    // Cached: the second call gives the same answer without searching again.
    assert_eq!(mien_model::init_onnx_runtime().unwrap_err().to_string(), e);
    // Opening a bundle reports the same problem.
    let b = mien_model::Bundle::open(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/tiny-bundle"
    ));
    assert!(b.unwrap_err().to_string().contains("ORT_DYLIB_PATH"));
}
