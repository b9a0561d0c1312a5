//! The rules of docs/bundle-format.md that `Bundle::open` enforces.
//!
//! Each check returns the first broken rule as a [`ModelError`] naming the file and the
//! manifest field (`factors[1].prior.std[3]`, `graphs.decoder.inputs[0].shape`). Shapes
//! are `i64` lists, `-1` meaning dynamic; graph tensors are float32, native tensors
//! float32 or float16; lengths are in mm.

use std::path::Path;

use ort::value::{Outlet, TensorElementType, ValueType};

use crate::ModelError;
use crate::manifest::{FactorSpec, GraphSpec, Manifest, TensorDtype, TensorLocation, TensorSpec};

/// Manifest-only rules (no file access): format, units, factors, presets, graph
/// declarations, landmarks, heightmap and native shapes.
pub(crate) fn manifest(m: &Manifest, path: &Path) -> Result<(), ModelError> {
    let bad = |field: &str, message: String| ModelError::invalid(path, field, message);
    if m.format != "mien-bundle" {
        return Err(bad(
            "format",
            format!("expected \"mien-bundle\", found {:?}", m.format),
        ));
    }
    if m.format_version != 1 {
        return Err(bad(
            "format_version",
            format!(
                "this build reads format version 1, the bundle is version {}",
                m.format_version
            ),
        ));
    }
    if m.units != "mm" {
        return Err(bad(
            "units",
            format!(
                "expected \"mm\" (the only unit of format v1), found {:?}",
                m.units
            ),
        ));
    }
    if m.factors.is_empty() {
        return Err(bad("factors", "the model has no latent factor".into()));
    }
    for (i, f) in m.factors.iter().enumerate() {
        let field = format!("factors[{i}]");
        if f.name.is_empty() {
            return Err(bad(&format!("{field}.name"), "empty factor name".into()));
        }
        if m.factors[..i].iter().any(|g| g.name == f.name) {
            return Err(bad(
                &format!("{field}.name"),
                format!("factor {:?} is declared twice", f.name),
            ));
        }
        if f.dim == 0 {
            return Err(bad(
                &format!("{field}.dim"),
                format!("factor {:?} has dim 0; it must be > 0", f.name),
            ));
        }
        for (what, values) in [("mean", &f.prior.mean), ("std", &f.prior.std)] {
            let vfield = format!("{field}.prior.{what}");
            if values.len() != f.dim {
                return Err(bad(
                    &vfield,
                    format!(
                        "has {} values, but factor {:?} has dim {}",
                        values.len(),
                        f.name,
                        f.dim
                    ),
                ));
            }
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    &format!("{vfield}[{k}]"),
                    format!("is {}; priors must be finite numbers", values[k]),
                ));
            }
        }
        if let Some(k) = f.prior.std.iter().position(|&s| s <= 0.0) {
            return Err(bad(
                &format!("{field}.prior.std[{k}]"),
                format!("is {}; standard deviations must be > 0", f.prior.std[k]),
            ));
        }
        if let Some(names) = &f.component_names {
            component_names(f, names, &field, path)?;
        }
    }
    for (i, p) in m.presets.iter().enumerate() {
        let field = format!("presets[{i}]");
        let Some((_, f)) = m.factor(&p.factor) else {
            return Err(bad(
                &format!("{field}.factor"),
                format!(
                    "preset {:?} names unknown factor {:?}; the model has: {}",
                    p.name,
                    p.factor,
                    factor_names(m)
                ),
            ));
        };
        if p.code.len() != f.dim {
            return Err(bad(
                &format!("{field}.code"),
                format!(
                    "preset {:?} has {} values, but factor {:?} has dim {}",
                    p.name,
                    p.code.len(),
                    f.name,
                    f.dim
                ),
            ));
        }
        if let Some(k) = p.code.iter().position(|v| !v.is_finite()) {
            return Err(bad(
                &format!("{field}.code[{k}]"),
                format!("is {}; preset codes must be finite", p.code[k]),
            ));
        }
    }
    decoder_declaration(m, path)?;
    if let Some(enc) = &m.graphs.encoder {
        encoder_declaration(m, enc, path)?;
    }
    let n = m.template.vertex_count;
    if n == 0 {
        return Err(bad("template.vertex_count", "must be > 0".into()));
    }
    if let Some(k) = m.template.landmarks.iter().position(|&l| l >= n as u64) {
        return Err(bad(
            &format!("template.landmarks[{k}]"),
            format!(
                "vertex index {} is out of range (the template has {n} vertices)",
                m.template.landmarks[k]
            ),
        ));
    }
    if let Some(r) = &m.template.evaluation_region
        && r.vertex_count > n
    {
        return Err(bad(
            "template.evaluation_region.vertex_count",
            format!("{} exceeds the template's {n} vertices", r.vertex_count),
        ));
    }
    if let Some(h) = &m.heightmap {
        if h.resolution == 0 {
            return Err(bad("heightmap.resolution", "must be > 0".into()));
        }
        let finite = h.center_mm.iter().all(|c| c.is_finite())
            && h.extent_mm.is_finite()
            && h.z_near_mm.is_finite()
            && h.z_far_mm.is_finite();
        if !finite {
            return Err(bad(
                "heightmap",
                "all parameters must be finite numbers".into(),
            ));
        }
        if h.extent_mm <= 0.0 {
            return Err(bad(
                "heightmap.extent_mm",
                format!("is {}; must be > 0", h.extent_mm),
            ));
        }
        if h.z_near_mm == h.z_far_mm {
            return Err(bad(
                "heightmap.z_near_mm",
                "must differ from z_far_mm".into(),
            ));
        }
    }
    if let Some(native) = &m.native {
        native_declaration(m, native, path)?;
    }
    Ok(())
}

/// `factors[i].component_names`: exactly `dim` non-empty, unique names.
fn component_names(
    f: &FactorSpec,
    names: &[String],
    field: &str,
    path: &Path,
) -> Result<(), ModelError> {
    let field = format!("{field}.component_names");
    if names.len() != f.dim {
        return Err(ModelError::invalid(
            path,
            field,
            format!(
                "has {} names, but factor {:?} has dim {}",
                names.len(),
                f.name,
                f.dim
            ),
        ));
    }
    for (k, name) in names.iter().enumerate() {
        if name.trim().is_empty() {
            return Err(ModelError::invalid(
                path,
                format!("{field}[{k}]"),
                format!(
                    "is {name:?}; factor {:?} has an empty component name",
                    f.name
                ),
            ));
        }
        if let Some(first) = names[..k].iter().position(|n| n == name) {
            return Err(ModelError::invalid(
                path,
                format!("{field}[{k}]"),
                format!(
                    "{name:?} is also component {first}; factor {:?} names each component once",
                    f.name
                ),
            ));
        }
    }
    Ok(())
}

fn factor_names(m: &Manifest) -> String {
    m.factors
        .iter()
        .map(|f| f.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn decoder_declaration(m: &Manifest, path: &Path) -> Result<(), ModelError> {
    let dec = &m.graphs.decoder;
    if dec.inputs.len() != m.factors.len() {
        return Err(ModelError::invalid(
            path,
            "graphs.decoder.inputs",
            format!(
                "declares {} inputs, but the model has {} factors ({})",
                dec.inputs.len(),
                m.factors.len(),
                factor_names(m)
            ),
        ));
    }
    for (i, (t, f)) in dec.inputs.iter().zip(&m.factors).enumerate() {
        let field = format!("graphs.decoder.inputs[{i}]");
        if t.name != f.name {
            return Err(ModelError::invalid(
                path,
                format!("{field}.name"),
                format!(
                    "is {:?}; decoder inputs must be the factors in order, expected {:?}",
                    t.name, f.name
                ),
            ));
        }
        tensor_declaration(t, &[-1, f.dim as i64], &field, path)?;
    }
    if dec.outputs.len() != 1 {
        return Err(ModelError::invalid(
            path,
            "graphs.decoder.outputs",
            format!(
                "declares {} outputs; the decoder has exactly one (vertices)",
                dec.outputs.len()
            ),
        ));
    }
    let n = m.template.vertex_count as i64;
    tensor_declaration(
        &dec.outputs[0],
        &[-1, n, 3],
        "graphs.decoder.outputs[0]",
        path,
    )
}

fn encoder_declaration(m: &Manifest, enc: &GraphSpec, path: &Path) -> Result<(), ModelError> {
    let Some(h) = &m.heightmap else {
        return Err(ModelError::invalid(
            path,
            "heightmap",
            "is required when graphs.encoder is present".to_string(),
        ));
    };
    if enc.inputs.len() != 1 {
        return Err(ModelError::invalid(
            path,
            "graphs.encoder.inputs",
            format!(
                "declares {} inputs; the encoder has exactly one (the heightmap)",
                enc.inputs.len()
            ),
        ));
    }
    let r = h.resolution as i64;
    tensor_declaration(
        &enc.inputs[0],
        &[-1, 1, r, r],
        "graphs.encoder.inputs[0]",
        path,
    )?;
    for (i, t) in enc.outputs.iter().enumerate() {
        let field = format!("graphs.encoder.outputs[{i}]");
        let Some((_, f)) = m.factor(&t.name) else {
            return Err(ModelError::invalid(
                path,
                format!("{field}.name"),
                format!(
                    "encoder output {:?} is not a factor; the model has: {}",
                    t.name,
                    factor_names(m)
                ),
            ));
        };
        tensor_declaration(t, &[-1, f.dim as i64], &field, path)?;
    }
    if let Some(f) = m
        .factors
        .iter()
        .find(|f| !enc.outputs.iter().any(|t| t.name == f.name))
    {
        return Err(ModelError::invalid(
            path,
            "graphs.encoder.outputs",
            format!("has no output for factor {:?}", f.name),
        ));
    }
    Ok(())
}

fn tensor_declaration(
    t: &TensorSpec,
    expected: &[i64],
    field: &str,
    path: &Path,
) -> Result<(), ModelError> {
    if t.dtype != "float32" {
        return Err(ModelError::invalid(
            path,
            format!("{field}.dtype"),
            format!("is {:?}; expected \"float32\"", t.dtype),
        ));
    }
    if t.shape != expected {
        return Err(ModelError::invalid(
            path,
            format!("{field}.shape"),
            format!("{:?} is {:?}, expected {:?}", t.name, t.shape, expected),
        ));
    }
    Ok(())
}

fn native_declaration(
    m: &Manifest,
    native: &crate::manifest::NativeSpec,
    path: &Path,
) -> Result<(), ModelError> {
    if native.kind != "multilinear" {
        return Err(ModelError::invalid(
            path,
            "native.kind",
            format!("is {:?}; format v1 knows only \"multilinear\"", native.kind),
        ));
    }
    if m.factors.len() != 2 {
        return Err(ModelError::invalid(
            path,
            "native",
            format!(
                "the multilinear decoder needs exactly 2 factors, the model has {}",
                m.factors.len()
            ),
        ));
    }
    let t = &native.tensors;
    for (name, loc) in [("mean", &t.mean), ("basis", &t.basis), ("core", &t.core)] {
        tensor_dtype(name, loc, path)?;
    }
    let three_n = 3 * m.template.vertex_count as u64;
    if t.mean.shape != [three_n] {
        return Err(ModelError::invalid(
            path,
            "native.tensors.mean.shape",
            format!(
                "is {:?}, expected [{three_n}] (3 · vertex_count)",
                t.mean.shape
            ),
        ));
    }
    if t.basis.shape.len() != 2 || t.basis.shape[0] != three_n || t.basis.shape[1] == 0 {
        return Err(ModelError::invalid(
            path,
            "native.tensors.basis.shape",
            format!(
                "is {:?}, expected [{three_n}, rank] with rank > 0",
                t.basis.shape
            ),
        ));
    }
    let rank = t.basis.shape[1];
    let [d0, d1] = native.core_code_dims([m.factors[0].dim, m.factors[1].dim]);
    let (d0, d1) = (d0 as u64, d1 as u64);
    if t.core.shape != [rank, d0, d1] {
        let (a, b) = (&m.factors[0].name, &m.factors[1].name);
        let modes = if native.constant_terms {
            format!("rank, 1 + {a} dim, 1 + {b} dim: native.constant_terms is true")
        } else {
            format!("rank, {a} dim, {b} dim")
        };
        return Err(ModelError::invalid(
            path,
            "native.tensors.core.shape",
            format!(
                "is {:?}, expected [{rank}, {d0}, {d1}] ({modes})",
                t.core.shape
            ),
        ));
    }
    Ok(())
}

/// `native.tensors.<name>.dtype`: absent, `"float32"` or `"float16"`.
fn tensor_dtype(name: &str, loc: &TensorLocation, path: &Path) -> Result<(), ModelError> {
    match (&loc.dtype, loc.element_type()) {
        (Some(dtype), None) => Err(ModelError::invalid(
            path,
            format!("native.tensors.{name}.dtype"),
            format!(
                "is {dtype:?}; native tensors are {} (absent means \"float32\")",
                TensorDtype::NAMES
                    .iter()
                    .map(|n| format!("{n:?}"))
                    .collect::<Vec<_>>()
                    .join(" or ")
            ),
        )),
        _ => Ok(()),
    }
}

/// Compares the real inputs or outputs of an ONNX graph with the manifest declaration.
///
/// Names must match as sets (order is free: values are bound by name), element types must
/// be float32, ranks must match, and every static graph dimension must equal the declared
/// one (a declared `-1` requires a dynamic graph dimension).
pub(crate) fn graph_outlets(
    actual: &[Outlet],
    declared: &[TensorSpec],
    field: &str,
    path: &Path,
) -> Result<(), ModelError> {
    let mismatch = |message: String| ModelError::GraphMismatch {
        path: path.to_path_buf(),
        field: field.to_string(),
        message,
    };
    let names = |outlets: &[Outlet]| {
        outlets
            .iter()
            .map(|o| format!("{:?}", o.name()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if actual.len() != declared.len() {
        return Err(mismatch(format!(
            "the graph has {} ({}), the manifest declares {}",
            actual.len(),
            names(actual),
            declared.len()
        )));
    }
    for d in declared {
        let Some(o) = actual.iter().find(|o| o.name() == d.name) else {
            return Err(mismatch(format!(
                "the graph has no {:?}; it has {}",
                d.name,
                names(actual)
            )));
        };
        let ValueType::Tensor { ty, shape, .. } = o.dtype() else {
            return Err(mismatch(format!(
                "{:?} is not a tensor ({})",
                d.name,
                o.dtype()
            )));
        };
        if *ty != TensorElementType::Float32 {
            return Err(mismatch(format!(
                "{:?} has element type {ty}, expected float32",
                d.name
            )));
        }
        let dims: &[i64] = shape;
        let agree = dims.len() == d.shape.len()
            && dims
                .iter()
                .zip(&d.shape)
                .all(|(&g, &m)| if g < 0 { true } else { g == m });
        if !agree {
            return Err(mismatch(format!(
                "{:?} has shape {:?} in the graph (-1 = dynamic), the manifest declares {:?}",
                d.name, dims, d.shape
            )));
        }
    }
    Ok(())
}
