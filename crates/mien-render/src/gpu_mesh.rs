//! GPU copy of one mesh slot: storage buffers for vertex pulling plus the slot uniform.
//!
//! Buffers (all `STORAGE | COPY_DST`, tightly packed little-endian):
//! indices `u32 × 3m` (also `INDEX`, for the indexed draw), positions `f32 × 3n` (mm),
//! normals `f32 × 3n` (unit), uvs `f32 × 2n`, tangents `f32 × 4n` (xyz + sign w),
//! scalars `f32 × n`.
//! They are grow-only: a new mesh that fits reuses them, and the bind group is rebuilt
//! only when one was reallocated. Slider updates (`write_positions`, `write_scalars`) go
//! through `queue.write_buffer` into the existing buffers and never allocate, except the
//! first time normals have to be recomputed (the scratch vector is then reused).
//!
//! Missing attributes are filled by `mien-mesh`: area-weighted normals
//! ([`mien_mesh::normals::compute_vertex_normals`]) and MikkTSpace tangents
//! ([`mien_mesh::compute_tangents`]) when the mesh has UVs but no tangents.

use glam::{Vec3, Vec4};
use mien_mesh::TriangleMesh;

use crate::RenderError;
use crate::uniforms::SlotUniforms;

/// Smallest buffer we create: bindings must not be empty.
const MIN_BUFFER_BYTES: u64 = 16;

/// A storage buffer that only ever grows.
struct GrowBuffer {
    label: &'static str,
    /// Usages besides `STORAGE | COPY_DST`.
    extra_usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
    capacity: u64,
}

impl GrowBuffer {
    fn new(device: &wgpu::Device, label: &'static str, bytes: u64) -> Self {
        Self::with_usage(device, label, bytes, wgpu::BufferUsages::empty())
    }

    fn with_usage(
        device: &wgpu::Device,
        label: &'static str,
        bytes: u64,
        extra_usage: wgpu::BufferUsages,
    ) -> Self {
        let capacity = bytes
            .max(MIN_BUFFER_BYTES)
            .next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: capacity,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra_usage,
            mapped_at_creation: false,
        });
        Self {
            label,
            extra_usage,
            buffer,
            capacity,
        }
    }

    /// Makes room for `bytes`; returns true if the buffer was reallocated.
    fn ensure(
        &mut self,
        device: &wgpu::Device,
        bytes: u64,
        limit: u64,
    ) -> Result<bool, RenderError> {
        if bytes > limit {
            return Err(RenderError::MeshTooLarge {
                what: self.label,
                bytes,
                limit,
            });
        }
        if bytes <= self.capacity {
            return Ok(false);
        }
        // Grow by at least 50 % so a sequence of slightly larger meshes does not
        // reallocate every time.
        let grown = (self.capacity + self.capacity / 2).max(bytes).min(limit);
        *self = Self::with_usage(device, self.label, grown, self.extra_usage);
        Ok(true)
    }
}

/// Storage-buffer limit of the device (binding size and buffer size).
fn buffer_limit(device: &wgpu::Device) -> u64 {
    let limits = device.limits();
    limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size)
}

/// The mesh of one slot, resident on the GPU.
pub(crate) struct GpuMesh {
    vertex_count: usize,
    /// Kept for recomputing normals on `write_positions` without normals.
    triangles: Vec<[u32; 3]>,
    has_uv: bool,
    has_tangent: bool,
    tangents_computed: bool,
    scalars: Option<[f32; 3]>,
    scratch_normals: Vec<Vec3>,
    uniform: wgpu::Buffer,
    indices: GrowBuffer,
    positions: GrowBuffer,
    normals: GrowBuffer,
    uvs: GrowBuffer,
    tangents: GrowBuffer,
    scalar_buf: GrowBuffer,
    bind_group: wgpu::BindGroup,
}

impl GpuMesh {
    /// Uploads `mesh`, reusing `previous`'s buffers when they are large enough.
    pub(crate) fn upload(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        previous: Option<GpuMesh>,
        mesh: &TriangleMesh,
    ) -> Result<Self, RenderError> {
        mesh.validate()?;
        let n = mesh.positions.len();
        let limit = buffer_limit(device);
        let index_bytes = (mesh.triangles.len() * 12) as u64;
        let vec3_bytes = (n * 12) as u64;

        // Attributes the mesh lacks are computed here (normals, tangents) or flagged off.
        let mut normals_owned = Vec::new();
        let normals: &[Vec3] = match &mesh.normals {
            Some(nrm) => nrm,
            None => {
                normals_into(&mesh.positions, &mesh.triangles, &mut normals_owned)?;
                &normals_owned
            }
        };
        let mut tangents_computed = false;
        let tangents_owned: Vec<Vec4>;
        let tangents: Option<&[Vec4]> = match (&mesh.tangents, &mesh.uvs) {
            (Some(t), _) => Some(t),
            (None, Some(uvs)) => {
                tangents_computed = true;
                tangents_owned =
                    mien_mesh::compute_tangents(&mesh.positions, normals, uvs, &mesh.triangles)?;
                Some(&tangents_owned)
            }
            (None, None) => None,
        };
        let uv_bytes = mesh.uvs.as_ref().map_or(0, |u| (u.len() * 8) as u64);
        let tangent_bytes = tangents.map_or(0, |t| (t.len() * 16) as u64);
        let scalar_bytes = (n * 4) as u64;

        let (mut this, rebind) = match previous {
            Some(mut prev) => {
                let mut rebind = false;
                rebind |= prev.indices.ensure(device, index_bytes, limit)?;
                rebind |= prev.positions.ensure(device, vec3_bytes, limit)?;
                rebind |= prev.normals.ensure(device, vec3_bytes, limit)?;
                rebind |= prev.uvs.ensure(device, uv_bytes, limit)?;
                rebind |= prev.tangents.ensure(device, tangent_bytes, limit)?;
                rebind |= prev.scalar_buf.ensure(device, scalar_bytes, limit)?;
                (prev, rebind)
            }
            None => {
                for (what, bytes) in [
                    ("indices", index_bytes),
                    ("positions", vec3_bytes),
                    ("uvs", uv_bytes),
                    ("tangents", tangent_bytes),
                ] {
                    if bytes > limit {
                        return Err(RenderError::MeshTooLarge { what, bytes, limit });
                    }
                }
                let uniform = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("mien mesh slot uniform"),
                    size: size_of::<SlotUniforms>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let indices = GrowBuffer::with_usage(
                    device,
                    "indices",
                    index_bytes,
                    wgpu::BufferUsages::INDEX,
                );
                let positions = GrowBuffer::new(device, "positions", vec3_bytes);
                let normals_buf = GrowBuffer::new(device, "normals", vec3_bytes);
                let uvs = GrowBuffer::new(device, "uvs", uv_bytes);
                let tangents_buf = GrowBuffer::new(device, "tangents", tangent_bytes);
                let scalar_buf = GrowBuffer::new(device, "scalars", scalar_bytes);
                let bind_group = create_bind_group(
                    device,
                    layout,
                    &uniform,
                    &indices,
                    &positions,
                    &normals_buf,
                    &uvs,
                    &tangents_buf,
                    &scalar_buf,
                );
                let this = Self {
                    vertex_count: 0,
                    triangles: Vec::new(),
                    has_uv: false,
                    has_tangent: false,
                    tangents_computed: false,
                    scalars: None,
                    scratch_normals: Vec::new(),
                    uniform,
                    indices,
                    positions,
                    normals: normals_buf,
                    uvs,
                    tangents: tangents_buf,
                    scalar_buf,
                    bind_group,
                };
                (this, false)
            }
        };
        if rebind {
            this.bind_group = create_bind_group(
                device,
                layout,
                &this.uniform,
                &this.indices,
                &this.positions,
                &this.normals,
                &this.uvs,
                &this.tangents,
                &this.scalar_buf,
            );
        }

        queue.write_buffer(
            &this.indices.buffer,
            0,
            bytemuck::cast_slice(&mesh.triangles),
        );
        queue.write_buffer(
            &this.positions.buffer,
            0,
            bytemuck::cast_slice(&mesh.positions),
        );
        queue.write_buffer(&this.normals.buffer, 0, bytemuck::cast_slice(normals));
        if let Some(uvs) = &mesh.uvs {
            queue.write_buffer(&this.uvs.buffer, 0, bytemuck::cast_slice(uvs));
        }
        if let Some(t) = tangents {
            queue.write_buffer(&this.tangents.buffer, 0, bytemuck::cast_slice(t));
        }

        this.vertex_count = n;
        this.triangles.clear();
        this.triangles.extend_from_slice(&mesh.triangles);
        this.has_uv = mesh.uvs.is_some();
        this.has_tangent = tangents.is_some();
        this.tangents_computed = tangents_computed;
        this.scalars = None;
        Ok(this)
    }

    pub(crate) fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// The `u32` index buffer (`3m` valid entries) for the indexed draw.
    pub(crate) fn index_buffer(&self) -> &wgpu::Buffer {
        &self.indices.buffer
    }

    /// Number of vertices the non-indexed, vertex-pulling draw must emit, and of indices
    /// of the indexed draw.
    pub(crate) fn draw_vertex_count(&self) -> u32 {
        (self.triangles.len() * 3) as u32
    }

    pub(crate) fn has_uv(&self) -> bool {
        self.has_uv
    }

    pub(crate) fn has_tangent(&self) -> bool {
        self.has_tangent
    }

    pub(crate) fn tangents_computed(&self) -> bool {
        self.tangents_computed
    }

    /// The scalar mapping `[min, 1 / span, offset]` when scalars are set.
    pub(crate) fn scalar_mapping(&self) -> Option<[f32; 3]> {
        self.scalars
    }

    pub(crate) fn bind_group(&self) -> &wgpu::BindGroup {
        &self.bind_group
    }

    pub(crate) fn uniform(&self) -> &wgpu::Buffer {
        &self.uniform
    }

    /// Rewrites positions and normals in place. Empty `normals` recomputes them from the
    /// new positions (area-weighted) into a reused scratch vector.
    pub(crate) fn write_positions(
        &mut self,
        queue: &wgpu::Queue,
        positions: &[Vec3],
        normals: &[Vec3],
    ) -> Result<(), RenderError> {
        let n = self.vertex_count;
        if positions.len() != n {
            return Err(RenderError::VertexCountMismatch {
                what: "positions",
                expected: n,
                got: positions.len(),
            });
        }
        if !normals.is_empty() && normals.len() != n {
            return Err(RenderError::VertexCountMismatch {
                what: "normals",
                expected: n,
                got: normals.len(),
            });
        }
        queue.write_buffer(&self.positions.buffer, 0, bytemuck::cast_slice(positions));
        if normals.is_empty() {
            normals_into(positions, &self.triangles, &mut self.scratch_normals)?;
            queue.write_buffer(
                &self.normals.buffer,
                0,
                bytemuck::cast_slice(&self.scratch_normals),
            );
        } else {
            queue.write_buffer(&self.normals.buffer, 0, bytemuck::cast_slice(normals));
        }
        Ok(())
    }

    /// Writes per-vertex scalars and remembers the range; `None` turns them off.
    pub(crate) fn write_scalars(
        &mut self,
        queue: &wgpu::Queue,
        scalars: Option<(&[f32], &crate::ScalarRange)>,
    ) -> Result<(), RenderError> {
        match scalars {
            None => self.scalars = None,
            Some((values, range)) => {
                if values.len() != self.vertex_count {
                    return Err(RenderError::VertexCountMismatch {
                        what: "scalars",
                        expected: self.vertex_count,
                        got: values.len(),
                    });
                }
                queue.write_buffer(&self.scalar_buf.buffer, 0, bytemuck::cast_slice(values));
                self.scalars = Some(scalar_mapping(range));
            }
        }
        Ok(())
    }
}

/// Area-weighted vertex normals into `out`, resized to the vertex count (a reused `out`
/// does not allocate).
fn normals_into(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    out: &mut Vec<Vec3>,
) -> Result<(), RenderError> {
    out.resize(positions.len(), Vec3::ZERO);
    mien_mesh::normals::compute_vertex_normals(positions, triangles, out)?;
    Ok(())
}

/// `t = (s - min) · inv + offset`, the same as [`crate::ScalarRange::normalize`]: an
/// empty or non-finite range maps everything to the middle of the colour map.
fn scalar_mapping(range: &crate::ScalarRange) -> [f32; 3] {
    let span = range.max - range.min;
    if span.is_finite() && span > 0.0 && range.min.is_finite() {
        [range.min, 1.0 / span, 0.0]
    } else {
        [0.0, 0.0, 0.5]
    }
}

#[allow(clippy::too_many_arguments)]
fn create_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    uniform: &wgpu::Buffer,
    indices: &GrowBuffer,
    positions: &GrowBuffer,
    normals: &GrowBuffer,
    uvs: &GrowBuffer,
    tangents: &GrowBuffer,
    scalars: &GrowBuffer,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("mien mesh slot"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: indices.buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: positions.buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: normals.buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: uvs.buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: tangents.buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: scalars.buffer.as_entire_binding(),
            },
        ],
    })
}
