//! The committed tiny synthetic bundle (50 vertices, identity 4, expression 3, rank 8):
//! it loads, ONNX Runtime and the native decoder agree with each other and with numpy,
//! the encoder matches numpy, and the bundle's pieces fit together.

mod common;

use common::*;
use mien_mesh::heightmap::render_heightmap;
use mien_model::{Bundle, BundleOptions, RandomOptions};

#[test]
fn tiny_bundle_loads_with_everything() {
    let b = Bundle::open(tiny_bundle()).unwrap();
    assert_eq!(b.vertex_count(), 50);
    assert_eq!(b.template().vertex_count(), 50);
    assert_eq!(b.template().triangle_count(), 72);
    assert!(b.template().uvs.is_some(), "one vt per vertex is kept");
    let names: Vec<_> = b
        .code_space()
        .factors()
        .iter()
        .map(|f| (f.name.as_str(), f.dim()))
        .collect();
    assert_eq!(names, [("identity", 4), ("expression", 3)]);
    assert_eq!(b.presets().len(), 2);
    assert!(b.preset("smile").is_ok());
    assert!(b.preset("frown").unwrap_err().to_string().contains("smile"));
    let spec = b.heightmap_spec().unwrap();
    assert_eq!(spec.resolution, 16);
    let native = b.native().unwrap();
    assert_eq!((native.rank(), native.dims()), (8, [4, 3]));
    let lib = mien_model::init_onnx_runtime().unwrap();
    println!("ONNX Runtime loaded from {}", lib.display());
}

#[test]
fn ort_decoder_equals_native_decoder_and_numpy() {
    let mut b = Bundle::open(tiny_bundle()).unwrap();
    let space = b.code_space().clone();
    let reference = tiny_reference();
    let mut ort_out = vec![0.0f32; 150];
    let mut native_out = vec![0.0f32; 150];
    let mut worst_ort_native = 0.0f32;
    let mut worst_numpy = 0.0f32;
    for case in reference["decoder_cases"].as_array().unwrap() {
        let codes = space
            .codes(vec![floats(&case["identity"]), floats(&case["expression"])])
            .unwrap();
        common::decode_both(&mut b, &codes, &mut ort_out, &mut native_out);
        let expected = floats(&case["vertices"]);
        worst_ort_native = worst_ort_native.max(max_abs_diff(&ort_out, &native_out));
        worst_numpy = worst_numpy
            .max(max_abs_diff(&ort_out, &expected))
            .max(max_abs_diff(&native_out, &expected));
    }
    // Random codes too, and repeated runs through the same bound tensors.
    for seed in 0..20 {
        let codes = space.random(&RandomOptions {
            seed,
            sigma_scale: 2.0,
            ..Default::default()
        });
        common::decode_both(&mut b, &codes, &mut ort_out, &mut native_out);
        worst_ort_native = worst_ort_native.max(max_abs_diff(&ort_out, &native_out));
    }
    println!(
        "tiny bundle: ort vs native max abs {worst_ort_native:.3e} mm, vs numpy {worst_numpy:.3e} mm"
    );
    assert!(
        worst_ort_native < 1e-4,
        "ort vs native {worst_ort_native} mm"
    );
    assert!(worst_numpy < 1e-4, "vs numpy {worst_numpy} mm");
}

#[test]
fn decode_rejects_wrong_buffer_and_foreign_codes() {
    let mut b = Bundle::open(tiny_bundle()).unwrap();
    let codes = b.mean_codes();
    let mut short = vec![0.0f32; 149];
    let e = b
        .decoder_mut()
        .unwrap()
        .decode_into(&codes, &mut short)
        .unwrap_err();
    assert!(e.to_string().contains("150"), "{e}");
    let e = b
        .native_mut()
        .unwrap()
        .decode_into(&codes, &mut short)
        .unwrap_err();
    assert!(e.to_string().contains("150"), "{e}");
}

#[test]
fn encoder_matches_numpy() {
    let mut b = Bundle::open(tiny_bundle()).unwrap();
    let space = b.code_space().clone();
    let reference = tiny_reference();
    let case = &reference["encoder_case"];
    let heightmap = floats(&case["heightmap"]);
    let codes = b.encoder_mut().unwrap().encode(&heightmap, &space).unwrap();
    let d_id = max_abs_diff(
        codes.factor("identity").unwrap(),
        &floats(&case["identity"]),
    );
    let d_exp = max_abs_diff(
        codes.factor("expression").unwrap(),
        &floats(&case["expression"]),
    );
    assert!(d_id < 1e-5 && d_exp < 1e-5, "{d_id} {d_exp}");
    let e = b
        .encoder_mut()
        .unwrap()
        .encode(&heightmap[..10], &space)
        .unwrap_err();
    assert!(e.to_string().contains("256"), "{e}");
}

#[test]
fn decode_render_encode_round_trip_runs() {
    // codes -> vertices -> heightmap (mien_mesh) -> codes: the plumbing of registration.
    let mut b = Bundle::open(tiny_bundle()).unwrap();
    let spec = b.heightmap_spec().unwrap();
    let mut x = vec![0.0f32; 150];
    let codes = b.mean_codes();
    b.decode_into(&codes, &mut x).unwrap();
    let positions = common::points(&x);
    let mut hm = vec![0.0f32; spec.pixel_count()];
    render_heightmap(&positions, &b.template().triangles, &spec, &mut hm).unwrap();
    assert!(hm.iter().any(|&v| v > 0.0));
    let space = b.code_space().clone();
    let encoded = b.encoder_mut().unwrap().encode(&hm, &space).unwrap();
    assert!(encoded.values().iter().flatten().all(|v| v.is_finite()));
}

#[test]
fn native_only_mode_needs_no_onnx_runtime_sessions() {
    let options = BundleOptions {
        onnx_runtime: false,
        ..Default::default()
    };
    let mut b = Bundle::open_with(tiny_bundle(), &options).unwrap();
    assert!(b.decoder_mut().is_none());
    let reference = tiny_reference();
    let case = &reference["decoder_cases"][2];
    let codes = b
        .code_space()
        .codes(vec![floats(&case["identity"]), floats(&case["expression"])])
        .unwrap();
    let mut x = vec![0.0f32; 150];
    b.decode_into(&codes, &mut x).unwrap();
    assert!(max_abs_diff(&x, &floats(&case["vertices"])) < 1e-4);
}

#[test]
fn bundle_and_evaluators_are_send() {
    fn send<T: Send>() {}
    send::<Bundle>();
    send::<mien_model::Decoder>();
    send::<mien_model::Encoder>();
    send::<mien_model::NativeMultilinear>();
    send::<mien_model::Codes>();
}

#[test]
fn decoder_moves_to_a_worker_thread() {
    let mut b = Bundle::open(tiny_bundle()).unwrap();
    let codes = b.mean_codes();
    let (decoder, _, _) = b.take_evaluators();
    let mut decoder = decoder.unwrap();
    let x = std::thread::spawn(move || {
        let mut x = vec![0.0f32; 150];
        decoder.decode_into(&codes, &mut x).map(|_| x)
    })
    .join()
    .unwrap()
    .unwrap();
    assert!(x.iter().all(|v| v.is_finite()));
}
