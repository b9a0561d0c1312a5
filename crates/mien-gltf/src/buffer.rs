//! The single binary buffer of a GLB and the accessors into it.
//!
//! Every buffer view starts on a 4-byte boundary (the largest component size used is
//! 4 bytes: `f32`/`u32`), one view per accessor, so no view needs a `byteStride`. Data is
//! little-endian as glTF requires. Values arrive here already in glTF units (metres,
//! top-left UV origin); this module does no conversion.

use glam::{Vec2, Vec3, Vec4};
use gltf_json as json;
use json::accessor::{ComponentType, GenericComponentType, Type};
use json::buffer::Target;
use json::validation::{Checked, USize64};
use json::{Accessor, Index, Root};
use serde_json::Value;

/// Component data that can be laid out in the binary buffer.
pub(crate) trait Element: Copy {
    const COMPONENT: ComponentType;
    const TYPE: Type;
    fn write(self, out: &mut Vec<u8>);
    /// Components as `f64`, for `min`/`max`.
    fn components(self) -> impl Iterator<Item = f64>;
}

impl Element for f32 {
    const COMPONENT: ComponentType = ComponentType::F32;
    const TYPE: Type = Type::Scalar;
    fn write(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn components(self) -> impl Iterator<Item = f64> {
        std::iter::once(self as f64)
    }
}

impl Element for Vec2 {
    const COMPONENT: ComponentType = ComponentType::F32;
    const TYPE: Type = Type::Vec2;
    fn write(self, out: &mut Vec<u8>) {
        for c in self.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    fn components(self) -> impl Iterator<Item = f64> {
        self.to_array().into_iter().map(f64::from)
    }
}

impl Element for Vec3 {
    const COMPONENT: ComponentType = ComponentType::F32;
    const TYPE: Type = Type::Vec3;
    fn write(self, out: &mut Vec<u8>) {
        for c in self.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    fn components(self) -> impl Iterator<Item = f64> {
        self.to_array().into_iter().map(f64::from)
    }
}

impl Element for Vec4 {
    const COMPONENT: ComponentType = ComponentType::F32;
    const TYPE: Type = Type::Vec4;
    fn write(self, out: &mut Vec<u8>) {
        for c in self.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    fn components(self) -> impl Iterator<Item = f64> {
        self.to_array().into_iter().map(f64::from)
    }
}

impl Element for u16 {
    const COMPONENT: ComponentType = ComponentType::U16;
    const TYPE: Type = Type::Scalar;
    fn write(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn components(self) -> impl Iterator<Item = f64> {
        std::iter::once(self as f64)
    }
}

impl Element for u32 {
    const COMPONENT: ComponentType = ComponentType::U32;
    const TYPE: Type = Type::Scalar;
    fn write(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn components(self) -> impl Iterator<Item = f64> {
        std::iter::once(self as f64)
    }
}

/// Per-component minimum and maximum of `values` (empty input gives empty arrays).
pub(crate) fn min_max<T: Element>(values: impl IntoIterator<Item = T>) -> (Vec<f64>, Vec<f64>) {
    let mut min: Vec<f64> = Vec::new();
    let mut max: Vec<f64> = Vec::new();
    for v in values {
        if min.is_empty() {
            min = v.components().collect();
            max = min.clone();
            continue;
        }
        for (i, c) in v.components().enumerate() {
            min[i] = min[i].min(c);
            max[i] = max[i].max(c);
        }
    }
    (min, max)
}

fn json_array(values: Vec<f64>) -> Value {
    Value::Array(values.into_iter().map(Value::from).collect())
}

/// The BIN chunk under construction.
#[derive(Debug, Default)]
pub(crate) struct BinBuffer {
    pub(crate) data: Vec<u8>,
}

impl BinBuffer {
    /// Reserves room for `bytes` more bytes.
    pub(crate) fn with_capacity(bytes: usize) -> Self {
        BinBuffer {
            data: Vec::with_capacity(bytes),
        }
    }

    /// Appends raw bytes as a new buffer view (padded with zeros to 4 bytes).
    pub(crate) fn push_bytes(
        &mut self,
        root: &mut Root,
        bytes: &[u8],
        target: Option<Target>,
    ) -> Index<json::buffer::View> {
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        self.view(root, offset, target)
    }

    /// Appends `values` as a new tightly packed buffer view.
    pub(crate) fn push_view<T: Element>(
        &mut self,
        root: &mut Root,
        values: impl IntoIterator<Item = T>,
        target: Option<Target>,
    ) -> Index<json::buffer::View> {
        let offset = self.data.len();
        for v in values {
            v.write(&mut self.data);
        }
        self.view(root, offset, target)
    }

    fn view(
        &mut self,
        root: &mut Root,
        offset: usize,
        target: Option<Target>,
    ) -> Index<json::buffer::View> {
        let length = self.data.len() - offset;
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(length),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Checked::Valid),
            extensions: None,
            extras: None,
        })
    }

    /// Appends `values` as a view and an accessor over it; `min`/`max` are written when
    /// `with_bounds` (required for POSITION and animation inputs).
    pub(crate) fn push_accessor<T: Element>(
        &mut self,
        root: &mut Root,
        values: &[T],
        target: Option<Target>,
        with_bounds: bool,
    ) -> Index<Accessor> {
        let view = self.push_view(root, values.iter().copied(), target);
        let (min, max) = if with_bounds {
            min_max(values.iter().copied())
        } else {
            (Vec::new(), Vec::new())
        };
        root.push(accessor::<T>(Some(view), values.len(), bounds(min, max)))
    }
}

/// `Some((min, max))` as JSON arrays when both are non-empty.
pub(crate) fn bounds(min: Vec<f64>, max: Vec<f64>) -> Option<(Value, Value)> {
    if min.is_empty() || max.is_empty() {
        None
    } else {
        Some((json_array(min), json_array(max)))
    }
}

/// An accessor of `count` elements of type `T` (sparse is set by the caller).
pub(crate) fn accessor<T: Element>(
    view: Option<Index<json::buffer::View>>,
    count: usize,
    bounds: Option<(Value, Value)>,
) -> Accessor {
    let (min, max) = match bounds {
        Some((min, max)) => (Some(min), Some(max)),
        None => (None, None),
    };
    Accessor {
        buffer_view: view,
        byte_offset: None,
        count: USize64::from(count),
        component_type: Checked::Valid(GenericComponentType(T::COMPONENT)),
        extensions: None,
        extras: None,
        type_: Checked::Valid(T::TYPE),
        min,
        max,
        name: None,
        normalized: false,
        sparse: None,
    }
}
