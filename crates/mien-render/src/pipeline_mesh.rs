//! Bind-group layouts and the render pipelines of `shaders/mesh.wgsl`: an opaque and an
//! overlay pipeline for the renderer's MSAA sample count and, when that is not 1, a
//! second pair for single-sample targets (the app's interactive preview renders into
//! those while a slider is dragged; see `RendererOptions`).
//!
//! Group 0: frame uniform (camera, lights, wire style). Group 1: one mesh slot (slot
//! uniform + six read-only storage buffers, pulled in the vertex stage). Group 2: the
//! normal map and its sampler.
//!
//! All pipelines draw triangle lists, counter-clockwise front faces, no culling (open
//! scans are two-sided), into `Depth32Float` with depth cleared to 1 and `Less` tests
//! (wgpu depth range 0..1, near = 0). The opaque pipeline writes depth; the overlay
//! pipeline alpha-blends with depth test on and depth write off, and is drawn after the
//! opaque primary.

use crate::{RenderError, RendererOptions};

/// Depth format of every target.
pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Storage buffers the vertex stage binds (indices, positions, normals, uvs, tangents,
/// scalars).
const VERTEX_STORAGE_BUFFERS: u32 = 6;

/// The pipelines of one MSAA sample count:
/// - `opaque` and `overlay`: indexed draws of the lean stages (`vs_lean`/`fs_lean`: only
///   position, normal and heatmap scalar are interpolated), each shared vertex shaded once
///   where the rasterizer caches them;
/// - `opaque_mapped`: the indexed full-featured stages (`vs_indexed`/`fs_main`), for a
///   primary mesh with a normal map;
/// - `opaque_wireframe`: the non-indexed vertex-pulling draw (`vs_main`/`fs_main`), for
///   the wireframe's per-corner barycentrics.
pub(crate) struct PipelinePair {
    pub sample_count: u32,
    /// The background gradient (`vs_background`/`fs_background`, no depth test).
    pub background: wgpu::RenderPipeline,
    pub opaque: wgpu::RenderPipeline,
    pub opaque_mapped: wgpu::RenderPipeline,
    pub opaque_wireframe: wgpu::RenderPipeline,
    pub overlay: wgpu::RenderPipeline,
}

pub(crate) struct MeshPipelines {
    pub frame_layout: wgpu::BindGroupLayout,
    pub slot_layout: wgpu::BindGroupLayout,
    pub texture_layout: wgpu::BindGroupLayout,
    /// `options.sample_count` first, then 1× when that differs.
    pub pairs: Vec<PipelinePair>,
}

impl MeshPipelines {
    /// The pipelines for targets with `sample_count` samples, if built.
    pub(crate) fn for_samples(&self, sample_count: u32) -> Option<&PipelinePair> {
        self.pairs.iter().find(|p| p.sample_count == sample_count)
    }

    /// The sample counts that have pipelines.
    pub(crate) fn sample_counts(&self) -> Vec<u32> {
        self.pairs.iter().map(|p| p.sample_count).collect()
    }
}

/// The depth test of every pipeline here (`DEPTH_FORMAT`, no stencil, no bias).
fn depth_state(write: bool, compare: wgpu::CompareFunction) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    }
}

/// `sample_count` samples, every sample written, no alpha-to-coverage.
fn multisample_state(sample_count: u32) -> wgpu::MultisampleState {
    wgpu::MultisampleState {
        count: sample_count,
        mask: !0,
        alpha_to_coverage_enabled: false,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl MeshPipelines {
    pub(crate) fn new(
        device: &wgpu::Device,
        options: &RendererOptions,
    ) -> Result<Self, RenderError> {
        let limits = device.limits();
        if limits.max_storage_buffers_per_shader_stage < VERTEX_STORAGE_BUFFERS {
            return Err(RenderError::Unsupported(format!(
                "the mesh pipeline needs {VERTEX_STORAGE_BUFFERS} storage buffers in the vertex stage, the device allows {}",
                limits.max_storage_buffers_per_shader_stage
            )));
        }
        if !matches!(options.sample_count, 1 | 4) {
            return Err(RenderError::Unsupported(format!(
                "sample_count {} (use 1 or 4)",
                options.sample_count
            )));
        }

        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mien frame"),
            entries: &[uniform_entry(0)],
        });
        let slot_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mien mesh slot"),
            entries: &[
                uniform_entry(0),
                storage_entry(1),
                storage_entry(2),
                storage_entry(3),
                storage_entry(4),
                storage_entry(5),
                storage_entry(6),
            ],
        });
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mien normal map"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mien mesh"),
            bind_group_layouts: &[
                Some(&frame_layout),
                Some(&slot_layout),
                Some(&texture_layout),
            ],
            immediate_size: 0,
        });
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../../shaders/mesh.wgsl").into()),
        });

        let make = |label: &str,
                    blend: Option<wgpu::BlendState>,
                    depth_write: bool,
                    sample_count: u32,
                    (vertex_entry, fragment_entry): (&str, &str)| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vertex_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    strip_index_format: None,
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: None,
                    unclipped_depth: false,
                    polygon_mode: wgpu::PolygonMode::Fill,
                    conservative: false,
                },
                depth_stencil: Some(depth_state(depth_write, wgpu::CompareFunction::Less)),
                multisample: multisample_state(sample_count),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fragment_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: options.color_format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // The background only reads the frame uniform.
        let background_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mien background"),
            bind_group_layouts: &[Some(&frame_layout)],
            immediate_size: 0,
        });
        let make_background = |sample_count: u32| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("mien background"),
                layout: Some(&background_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_background"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(depth_state(false, wgpu::CompareFunction::Always)),
                multisample: multisample_state(sample_count),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_background"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: options.color_format,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let mut counts = vec![options.sample_count];
        if options.sample_count != 1 {
            counts.push(1);
        }
        let pairs = counts
            .into_iter()
            .map(|sample_count| {
                let blend = Some(wgpu::BlendState::ALPHA_BLENDING);
                let lean = ("vs_lean", "fs_lean");
                PipelinePair {
                    sample_count,
                    background: make_background(sample_count),
                    opaque: make("mien mesh opaque", None, true, sample_count, lean),
                    opaque_mapped: make(
                        "mien mesh opaque normal-mapped",
                        None,
                        true,
                        sample_count,
                        ("vs_indexed", "fs_main"),
                    ),
                    opaque_wireframe: make(
                        "mien mesh opaque wireframe",
                        None,
                        true,
                        sample_count,
                        ("vs_main", "fs_main"),
                    ),
                    overlay: make("mien mesh overlay", blend, false, sample_count, lean),
                }
            })
            .collect();

        Ok(Self {
            frame_layout,
            slot_layout,
            texture_layout,
            pairs,
        })
    }
}
